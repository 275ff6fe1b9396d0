"""``mesh = ...`` / ``cloud = ...`` in a project facade: rectify batch writes its true orthophoto."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from test_formats_cloud import write_las

from rectify.batch.project import load_project
from rectify.batch.runner import run_project
from rectify.errors import SettingsError
from rectify.synthetic.relief import facade_to_world, relief_scene, relief_shot, world_plane


@pytest.fixture(scope="module")
def project_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("proj")
    scene, shot, wp = relief_scene(), relief_shot("mild"), world_plane(30.0)
    cv2.imwrite(str(d / "south.png"), scene.render(shot, supersample=1))
    (d / "cam.json").write_text(json.dumps(shot.camera.to_dict()))
    mesh = scene.mesh()
    mesh.vertices = facade_to_world(mesh.vertices, wp)
    mesh.export(d / "south.ply")
    P, rgb = scene.sample_cloud(300_000, seed=2)
    write_las(d / "south.las", facade_to_world(P, wp), rgb)
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    uv, ENH = shot.project(XYZ)[0], facade_to_world(XYZ, wp)
    (d / "south.csv").write_text(
        "id,x_px,y_px,E,N,H,role\n"
        + "\n".join(
            f"{i},{u[0]:.3f},{u[1]:.3f},{e[0]:.4f},{e[1]:.4f},{e[2]:.4f},{'check' if i == 'W9' else 'control'}"
            for i, u, e in zip(ids, uv, ENH)
            if i.startswith("W")
        )
        + "\n"
    )
    return d


def _toml(d, extra: str) -> str:
    path = d / f"p{abs(hash(extra))}.toml"
    path.write_text(f"""[project]
scale = "1:100"
formats = ["tif"]

[[camera]]
id = "c"
file = "cam.json"

[[facade]]
id = "south"
{extra}

[[facade.photo]]
image = "south.png"
points = "south.csv"
camera = "c"
points_frame = "raw"
""")
    return str(path)


@pytest.mark.parametrize("extra,depth", [('mesh = "south.ply"', True), ('cloud = "south.las"', True)])
def test_batch_writes_the_orthophoto_in_the_photo_plane_frame(project_dir, tmp_path, extra, depth):
    run = run_project(load_project(_toml(project_dir, extra)), tmp_path / "out", jobs=1)
    res = run.results[0]
    assert res.status == "ok", res.error
    files = set(res.report["raster"]["files"])
    assert {"south.tif", "south.ortho.tif", "south.ortho.depth.tif", "south.ortho.report.json"} <= files
    ortho = json.loads((tmp_path / "out" / "south" / "south.ortho.report.json").read_text())
    plane = res.report["plane"]
    assert np.allclose(ortho["plane"]["origin"], plane["origin"]) and np.allclose(
        ortho["plane"]["normal"], plane["normal"]
    )
    assert ortho["raster"]["extent"] == pytest.approx(res.report["raster"]["extent"])
    assert ortho["depth_range_m"][1] == pytest.approx(1.0, abs=0.01)


def test_mesh_and_cloud_together_are_refused(project_dir):
    with pytest.raises(SettingsError, match="not both"):
        load_project(_toml(project_dir, 'mesh = "south.ply"\ncloud = "south.las"'))
