"""Stepped planes (rectify.surface.stepped, rectify.spatial.stepped, rectify.actions.surfaces,
``rectify image --planes``) on the ray-cast relief facade (rectify.synthetic.relief): every
part at its true facade position, the wall behind a part nodata, bad parts refused."""

from __future__ import annotations

import json
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from helpers import assert_one_line_error, invoke

from rectify.actions.image import rectify_photo
from rectify.actions.inputs import load_inputs
from rectify.actions.surfaces import rectify_stepped
from rectify.cli import cli
from rectify.elements import Element, Elements
from rectify.errors import ElementsError
from rectify.formats.geojson import parts_from_geojson, read_planes_geojson
from rectify.geometry import points_in_polygon, segments_cross_polygon, self_intersection
from rectify.settings import RasterSettings, SolveSettings
from rectify.spatial.stepped import elements_on_parts, stepped_section
from rectify.surface import Surface
from rectify.surface.stepped import SteppedPart, SteppedSurface
from rectify.synthetic.relief import facade_to_world, relief_planes, relief_scene, relief_shot, world_plane
from rectify.synthetic.texture import find_targets

GSD = 0.005
CHECK = ("W3", "W9", "B4")
#: The output frame's origin in the scene: the leftmost (W1) and lowest (W2) wall points.
ORIGIN = np.array([0.4, 0.3])


@pytest.fixture(scope="module")
def relief(tmp_path_factory):
    d = tmp_path_factory.mktemp("relief")
    scene, wp, shot = relief_scene(), world_plane(30.0), relief_shot("moderate")
    cv2.imwrite(str(d / "photo.png"), scene.render(shot, supersample=2))
    (d / "cam.json").write_text(json.dumps(shot.camera.to_dict()))
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    uv, ENH = shot.project(XYZ)[0], facade_to_world(XYZ, wp)
    rows = ["id,E,N,H,x_px,y_px,role"] + [
        f"{i},{e[0]:.4f},{e[1]:.4f},{e[2]:.4f},{u[0]:.3f},{u[1]:.3f},{'check' if i in CHECK else 'control'}"
        for i, e, u in zip(ids, ENH, uv)
    ]
    (d / "pts.csv").write_text("\n".join(rows) + "\n")
    (d / "planes.geojson").write_text(json.dumps(relief_planes(scene, ORIGIN)))
    return d, scene


def _targets(out_png, report, scene):
    """{id: (found XY - true XY) metres} of the scene's targets on a written raster."""
    img = cv2.imread(str(out_png))
    x0, _, _, y1 = report["raster"]["extent"]
    ids = list(scene.targets)
    T = scene.target_xyz(ids)[:, :2] - ORIGIN
    approx = np.column_stack([(T[:, 0] - x0) / GSD - 0.5, (y1 - T[:, 1]) / GSD - 0.5])
    px = find_targets(img, approx, 0.08 / GSD, strict=False)
    XY = np.column_stack([x0 + (px[:, 0] + 0.5) * GSD, y1 - (px[:, 1] + 0.5) * GSD])
    return {i: XY[k] - T[k] for k, i in enumerate(ids)}


def test_parts_in_their_true_position_and_hidden_wall_is_nodata(relief):
    d, scene = relief
    inputs = load_inputs(d / "pts.csv", d / "cam.json", image_path=d / "photo.png", points_frame="raw")
    raster = RasterSettings(gsd_m=GSD, formats=("tif", "png"))
    settings = SolveSettings.from_values(scale=50)
    parts = read_planes_geojson(d / "planes.geojson")
    report = rectify_stepped(inputs, d / "stepped", raster, settings, parts)
    assert report["surface"]["type"] == "stepped" and len(report["surface"]["parts"]) == 6
    html = (d / "stepped" / "photo.report.html").read_text(encoding="utf-8")
    assert '<section id="surface">' in html and '<section id="relief">' in html
    assert report["resection"]["used"] == "resection"  # the pose is the resected camera's
    w1 = next(p for p in report["control"] if p["id"] == "W1")
    assert np.allclose([w1["X"], w1["Y"]], scene.targets["W1"][:2] - ORIGIN, atol=1e-6)  # the frame
    assert report["verdict"] == "pass"  # balcony points inside their polygons are not off the plane
    assert all(abs(p["out_of_plane_m"]) < 0.004 for p in report["control"] + report["check"])
    err = _targets(d / "stepped" / "photo.png", report, scene)
    for i, e in err.items():
        limit = (1.5 * GSD if i.startswith("B") else GSD) + 0.004
        assert np.hypot(*e) <= limit, (i, e)
    # the planar photo-plane of the same photo misplaces the balcony fronts by far more: their
    # targets are not where they belong (the finder looks within a third of their radius)
    plane = rectify_photo(inputs, d / "plane", raster, settings)
    flat = _targets(d / "plane" / "photo.png", plane, scene)
    assert all(np.isnan(flat[i]).all() for i in ("B1", "B2", "B3", "B4"))
    assert np.hypot(*flat["W1"]) <= GSD + 0.004
    # the wall just right of the lower balcony (1 m proud, the camera to its left) is hidden
    rgba = cv2.imread(str(d / "stepped" / "photo.png"), cv2.IMREAD_UNCHANGED)
    x0, _, _, y1 = report["raster"]["extent"]

    def alpha(X, Y):
        return rgba[int((y1 - Y) / GSD), int((X - x0) / GSD), 3]

    X, Y = np.array([5.2, 5.6, 4.0]) - ORIGIN[0], 1.2 - ORIGIN[1]
    assert [alpha(x, Y) for x in X] == [0, 255, 255]


def test_stepped_surface_protocol_and_round_trip():
    R = np.eye(3)
    R[1, 1] = R[2, 2] = -1.0  # looking along -Z, image down = facade -Y
    K = np.array([[1000.0, 0, 500], [0, 1000.0, 400], [0, 0, 1]])
    s = SteppedSurface(K, R, [1.0, 1.0, 10.0], [SteppedPart("B", [[2, 0], [3, 0], [3, 1], [2, 1]], 1.0)])
    assert isinstance(s, Surface) and s.kind == "stepped"
    XY = np.array([[0.5, 0.5], [2.5, 0.5], [3.05, 0.5], [4.0, 0.5]])
    assert s.depth(XY).tolist() == [0.0, 1.0, 0.0, 0.0]
    assert s.visible(XY).tolist() == [True, True, False, True]  # (3.05, 0.5) lies behind the part
    uv = s.to_photo(XY)
    back = s.to_facade(uv)
    assert np.allclose(back[[0, 1, 3]], XY[[0, 1, 3]])
    assert s.depth(back[2:3])[0] == 1.0  # the hidden point's pixel shows the part in front of it
    _, J = s.to_photo_and_jacobian(XY[1:2])
    h = 1e-4
    num = (s.to_photo(XY[1:2] + [h, 0]) - s.to_photo(XY[1:2] - [h, 0])) / (2 * h)
    assert np.allclose(J[0, :, 0], num[0], rtol=1e-6)


def test_geometry_helpers():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert points_in_polygon([[0.5, 0.5], [1.5, 0.5]], sq).tolist() == [True, False]
    assert segments_cross_polygon([[0.5, 0.5], [2, 2]], [[1.5, 0.5], [3, 3]], sq).tolist() == [True, False]
    assert self_intersection(sq) is None
    assert self_intersection([[0, 0], [1, 1], [1, 0], [0, 1]]) is not None


def _fc(*features):
    return {"type": "FeatureCollection", "features": list(features)}


def _feat(ring, **props):
    return {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]}, "properties": props}


SQUARE = [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (_fc(_feat(SQUARE, id="A")), "features[0] (id 'A'): has no 'depth_m'"),
        (_fc(_feat(SQUARE, id="A", depth_m="1")), "depth_m '1' must be a number"),
        (_fc(_feat([[0, 0], [1, 1], [1, 0], [0, 1], [0, 0]], id="X", depth_m=0.5)), "intersects itself"),
        (_fc(_feat([[0, 0], [1, 0], [2, 0], [0, 0]], id="F", depth_m=0.5)), "has no area"),
        (_fc(_feat(SQUARE, depth_m=0.5)), "has no 'id'"),
        (_fc(_feat(SQUARE, id="A", depth_m=1), _feat(SQUARE, id="A", depth_m=2)), "both have id 'A'"),
    ],
)
def test_bad_parts_name_the_feature(data, needle):
    with pytest.raises(ElementsError, match=None) as exc:
        parts_from_geojson(data, source="planes.geojson")
    assert needle in str(exc.value) and str(exc.value).startswith("planes.geojson")


def test_cli_planes_and_refusals(relief, tmp_path):
    d, _ = relief
    base = ["image", d / "photo.png", "--points", d / "pts.csv", "--camera", d / "cam.json", "--points-frame", "raw"]
    base += ["--scale", "1:50", "--gsd", "0.01"]
    ok = invoke(cli, *base, "--planes", d / "planes.geojson", "-o", tmp_path / "ok")
    assert ok.exit_code == 0, ok.output
    assert (tmp_path / "ok" / "photo.tif").exists()
    dxf = (tmp_path / "ok" / "photo.dxf").read_text(errors="replace")
    assert "STEPPED_PARTS" in dxf
    far = tmp_path / "far.geojson"
    far.write_text(json.dumps(_fc(_feat([[50, 50], [51, 50], [51, 51], [50, 51], [50, 50]], id="Z", depth_m=1.0))))
    bad = invoke(cli, *base, "--planes", far, "-o", tmp_path / "far")
    assert_one_line_error(bad, "part 'Z' lies outside the output extent")
    assert not (tmp_path / "far").exists()
    nodepth = tmp_path / "nodepth.geojson"
    nodepth.write_text(json.dumps(_fc(_feat(SQUARE, id="Q"))))
    bad = invoke(cli, *base, "--planes", nodepth, "-o", tmp_path / "nodepth")
    assert_one_line_error(bad, "nodepth.geojson", "(id 'Q'): has no 'depth_m'")
    assert not (tmp_path / "nodepth").exists()
    both = invoke(cli, *base, "--planes", d / "planes.geojson", "--surface", "cylinder", "-o", tmp_path / "both")
    assert_one_line_error(both, "--planes")


def test_elements_on_a_part_are_measured_from_it():
    s = SteppedSurface(
        np.eye(3), np.eye(3), [0.0, 0.0, 10.0], [SteppedPart("B", [[2, 0], [3, 0], [3, 1], [2, 1]], 1.0)]
    )
    rail = Element("rail", "railing", "line", np.array([[2.2, 0.9], [2.8, 0.9]]), {"depth_m": 1.05})
    sill = Element("sill", "sill", "line", np.array([[0.2, 0.9], [0.8, 0.9]]), {"depth_m": 0.05})
    out = elements_on_parts(Elements((rail, sill)), s)
    assert [e.properties["depth_m"] for e in out] == pytest.approx([0.05, 0.05])


def test_overlapping_parts_the_nearer_wins_and_the_report_says_so():
    near = SteppedPart("bay", [[1, 0], [3, 0], [3, 2], [1, 2]], 1.0)
    far = SteppedPart("pilaster", [[2, 0], [2.5, 0], [2.5, 3], [2, 3]], 0.3)
    s = SteppedSurface(np.eye(3), np.eye(3), [0.0, 0.0, 10.0], [near, far])
    assert s.depth([[2.2, 1.0], [2.2, 2.5]]).tolist() == [1.0, 0.3]
    notes = stepped_section(SimpleNamespace(stepped=s))["overlaps"]
    assert len(notes) == 1 and "'bay'" in notes[0] and "'pilaster'" in notes[0] and "nearer" in notes[0]


def test_a_cross_of_two_parts_overlaps():
    a = SteppedPart("h", [[0, 1], [3, 1], [3, 2], [0, 2]], 0.5)
    b = SteppedPart("v", [[1, 0], [2, 0], [2, 3], [1, 3]], 0.2)  # no corner of either inside the other
    s = SteppedSurface(np.eye(3), np.eye(3), [0.0, 0.0, 10.0], [a, b])
    assert len(stepped_section(SimpleNamespace(stepped=s))["overlaps"]) == 1
