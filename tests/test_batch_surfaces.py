"""Batch facades that are not one plane: the ``planes`` and ``surface`` keys of a project file
(rectify.batch.project) run through rectify.actions.surfaces, and their bad values."""

from __future__ import annotations

import json

import cv2
import pytest

from rectify.batch.project import load_project
from rectify.batch.runner import run_project
from rectify.errors import ElementsError, SettingsError
from rectify.synthetic.relief import facade_to_world, relief_planes, relief_scene, relief_shot, world_plane
from rectify.synthetic.tower import tower_camera, tower_points_csv, tower_scene


@pytest.fixture(scope="module")
def project_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("surfaces_proj")
    scene, shot, wp = relief_scene(), relief_shot("mild", size=(800, 600), f_px=700.0), world_plane(30.0)
    cv2.imwrite(str(d / "south.png"), scene.render(shot, supersample=1))
    (d / "cam.json").write_text(json.dumps(shot.camera.to_dict()))
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    uv, ENH = shot.project(XYZ)[0], facade_to_world(XYZ, wp)
    (d / "south.csv").write_text(
        "id,x_px,y_px,E,N,H,role\n"
        + "".join(
            f"{i},{u[0]:.3f},{u[1]:.3f},{e[0]:.4f},{e[1]:.4f},{e[2]:.4f},{'check' if i == 'W9' else 'control'}\n"
            for i, u, e in zip(ids, uv, ENH)
        )
    )
    (d / "south.planes.geojson").write_text(json.dumps(relief_planes(scene, (0.4, 0.3))))
    tower = tower_scene()
    cam, R, C = tower_camera(tower, size=(800, 600), f_px=700.0)
    cv2.imwrite(str(d / "tower.png"), tower.render(cam, R, C, supersample=1))
    (d / "tcam.json").write_text(json.dumps(cam.to_dict()))
    (d / "tower.csv").write_text(tower_points_csv(tower, cam, R, C))
    return d


def _toml(d, name, south_extra="", tower_extra='surface = "cylinder"\nzero = 180'):
    path = d / f"{name}.toml"
    path.write_text(
        f"""[project]
gsd = 0.02
tolerance = "10mm"
formats = ["tif"]
sheet = false

[[camera]]
id = "c"
file = "cam.json"

[[camera]]
id = "t"
file = "tcam.json"

[[facade]]
id = "south"
{south_extra}

[[facade.photo]]
image = "south.png"
points = "south.csv"
camera = "c"
points_frame = "raw"

[[facade]]
id = "tower"
{tower_extra}

[[facade.photo]]
image = "tower.png"
points = "tower.csv"
camera = "t"
points_frame = "raw"
"""
    )
    return str(path)


def test_batch_planes_and_surface_keys(project_dir, tmp_path):
    run = run_project(load_project(_toml(project_dir, "ok", 'planes = "south.planes.geojson"')), tmp_path / "o", jobs=1)
    results = list(run.results)
    assert all(r.status == "ok" for r in results), [r.error for r in results]
    south, tower = results
    assert south.report["surface"]["type"] == "stepped" and len(south.report["surface"]["parts"]) == 6
    assert tower.report["surface"]["type"] == "cylinder"
    assert abs(tower.report["surface"]["radius_m"] - 3.0) < 0.01
    assert (tmp_path / "o" / "tower" / "tower.tif").exists()


@pytest.mark.parametrize(
    ("south", "tower", "needle"),
    [
        ('axis = "vertical"', 'surface = "cylinder"', "goes with surface"),
        ("", 'surface = "sphere"', "'sphere' is not one of"),
        ("", 'surface = "cone"\nzero = true', "key 'zero'"),
        ('planes = "south.planes.geojson"\nsurface = "cylinder"', 'surface = "cylinder"', "leave 'surface' out"),
    ],
)
def test_bad_surface_keys_stop_the_load(project_dir, south, tower, needle):
    with pytest.raises(SettingsError, match=None) as exc:
        load_project(_toml(project_dir, "bad", south, tower))
    assert needle in str(exc.value)


def test_a_bad_planes_file_stops_the_load(project_dir):
    (project_dir / "bad.geojson").write_text(
        '{"type": "FeatureCollection", "features": [{"type": "Feature", '
        '"geometry": {"type": "Polygon", "coordinates": [[[0,0],[1,0],[1,1],'
        '[0,0]]]}, "properties": {"id": "P"}}]}'
    )
    with pytest.raises(ElementsError, match="bad.geojson: features\\[0\\] \\(id 'P'\\): has no 'depth_m'"):
        load_project(_toml(project_dir, "badfile", 'planes = "bad.geojson"'))
