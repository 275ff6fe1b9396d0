"""Tests for rectify.bounds and the hostile numbers of issue 16 (F1-F7): each ends with exit 2,
one line on stderr naming the file and the bound, no traceback, no warning."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from refusal import assert_refused, run_cli, assert_clean
from rectify.bounds import MAX_DISTORTION, NumberOutOfBounds, check_bounded, json_int
from rectify.camera import BrownCamera
from rectify.errors import CameraError, ElementsError
from rectify.formats.dxf_elements import read_dxf_elements

SAMPLES = Path(__file__).resolve().parent.parent / "samples"
CAMERA = json.loads((SAMPLES / "camera.json").read_text())
POINTS = SAMPLES / "facade_points.csv"
HUGE_INT = "9" * 5000
MAX_DOUBLE = "1.7976931348623157e308"


def solve_args(camera, points=POINTS):
    return ["solve", "--camera", camera, "--points", points, "--size", "2400x1600"]


def test_check_bounded_names_the_bound():
    assert check_bounded(3, 10, "x", CameraError) == 3.0
    with pytest.raises(CameraError, match=r"beyond the bound of ±1000 "):
        check_bounded(1e308, MAX_DISTORTION, "k1", CameraError)
    with pytest.raises(CameraError, match="not a finite number"):
        check_bounded(10 ** 400, 1e6, "w", CameraError)
    with pytest.raises(CameraError, match="must be a number"):
        check_bounded(True, 1e6, "w", CameraError)
    assert json_int("-12") == -12
    with pytest.raises(NumberOutOfBounds, match="5000 digits"):
        json_int(HUGE_INT)


def test_camera_fields_bounded():
    with pytest.raises(CameraError, match=r"k3 is .*beyond the bound of ±1000"):
        BrownCamera(100, 100, 100.0, 100.0, 50.0, 50.0, k3=2e3)
    with pytest.raises(CameraError, match=r"width is .*±1e\+06 px"):
        BrownCamera(2_000_000, 100, 100.0, 100.0, 50.0, 50.0)
    with pytest.raises(CameraError, match=r"cx is .*±1e\+06 px"):
        BrownCamera(100, 100, 100.0, 100.0, 5e6, 50.0)


# ------------------------------------------------------------------ F1: integers of > 4300 digits
def test_f1_camera_json_long_integer(tmp_path):
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps(CAMERA).replace('"width": 2400', f'"width": {HUGE_INT}'))
    assert_refused(solve_args(cam), cam, "5000 digits")


def test_f1_project_toml_long_integer(tmp_path):
    proj = tmp_path / "project.toml"
    proj.write_text(f"[project]\nscale = {HUGE_INT}\n")
    assert_refused(["batch", proj, "-o", tmp_path / "out"], proj, "4300 digits")
    nested = tmp_path / "nested.toml"
    nested.write_text("[project]\nscale = " + "[" * 100_000 + "\n")
    assert_refused(["batch", nested, "-o", tmp_path / "out"], nested, "cannot be read as a project")


def test_f1_geojson_long_integer(tmp_path, rectified_report):
    gj = tmp_path / "el.geojson"
    gj.write_text('{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"id":"w1",'
                  '"layer":"W"},"geometry":{"type":"Polygon","coordinates":[[[0,0],[' + HUGE_INT +
                  ',0],[1,1],[0,0]]]}}]}')
    assert_refused(["dxf", rectified_report, "--elements", gj, "-o", tmp_path / "x.dxf"], gj, "5000 digits")


# ------------------------------------------------------------------ F2: distortion 1.8e308
@pytest.mark.parametrize("kind", ["json", "metashape", "lens"])
def test_f2_huge_distortion_term(tmp_path, kind):
    if kind == "json":
        cam = tmp_path / "cam.json"
        cam.write_text(json.dumps(dict(CAMERA, k1=float(MAX_DOUBLE))))
    elif kind == "metashape":
        cam = tmp_path / "cam.xml"
        cam.write_text('<?xml version="1.0"?><calibration><projection>frame</projection><width>2400</width>'
                       f'<height>1600</height><f>2200</f><cx>0</cx><cy>0</cy><k1>{MAX_DOUBLE}</k1></calibration>')
    else:
        cam = tmp_path / "lens.xml"
        cam.write_text('<?xml version="1.0"?><calibration><width>2400</width><height>1600</height><fx>2200</fx>'
                       f'<fy>2200</fy><cx>1200</cx><cy>800</cy><p2>{MAX_DOUBLE}</p2></calibration>')
    assert_refused(solve_args(cam), cam, "beyond the bound of ±1000")


# ------------------------------------------------------------------ F3: OpenCV image_width 1e400
def test_f3_opencv_image_width_overflow(tmp_path):
    cam = tmp_path / "cam.yml"
    cam.write_text("%YAML:1.0\n---\nimage_width: 1e400\nimage_height: 1600\ncamera_matrix: !!opencv-matrix\n"
                   "   rows: 3\n   cols: 3\n   dt: d\n   data: [2200., 0., 1200., 0., 2200., 800., 0., 0., 1.]\n"
                   "distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n"
                   "   data: [0., 0., 0., 0., 0.]\n")
    assert_refused(solve_args(cam), cam, "image_width")
    cam.write_text(cam.read_text().replace("1e400", "3e7"))
    assert_refused(solve_args(cam), cam, "image_width", "±1e+06 px")


# ------------------------------------------------------------------ F4: GeoJSON vertex at -1e300
def test_f4_geojson_vertex_beyond_bound(tmp_path, rectified_report):
    gj = tmp_path / "el.geojson"
    gj.write_text('{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"id":"w1",'
                  '"layer":"W"},"geometry":{"type":"Polygon","coordinates":[[[0,0],[-1e300,0],[1,1],[0,0]]]}}]}')
    line = assert_refused(["dxf", rectified_report, "--elements", gj, "-o", tmp_path / "x.dxf"], gj,
                          "±1e+08 m", "features[0]")
    assert "-1e+300" in line


# ------------------------------------------------------------------ F5, F6: hostile DXF
def test_f5_tiny_dxf(tmp_path):
    dxf = tmp_path / "tiny.dxf"
    dxf.write_bytes(b"0\nSECTION\n2\nENTITIES\n0\nEOF\n")   # 27 bytes
    assert len(dxf.read_bytes()) == 27
    result, caught = run_cli("dxf", "--import", dxf, "--units", "m", "-o", tmp_path / "e.geojson")
    assert_clean(result, caught)
    for data in (b"0\nSECTION\n2\n", b"999\nxx\n0\nSECTION\n", b"\x00\xff" * 20, b"0\nEOF"):
        dxf.write_bytes(data)
        result, caught = run_cli("dxf", "--import", dxf, "--units", "m", "-o", tmp_path / "e.geojson")
        assert_clean(result, caught)


def test_f6_unknown_entity_and_repairs_stay_off_stderr(tmp_path):
    dxf = tmp_path / "odd.dxf"
    dxf.write_text("  0\nSECTION\n  2\nENTITIES\n  0\nFOOBAR\n  5\n1F\n 10\n1.0\n  0\nLWPOLYLINE\n  5\n20\n  8\nW\n"
                   " 90\n1e300\n 70\n1\n 10\n0\n 20\n0\n 10\n1\n 20\n0\n 10\n1\n 20\n1\n  0\nENDSEC\n  0\nEOF\n")
    result, caught = run_cli("dxf", "--import", dxf, "--units", "m", "-o", tmp_path / "e.geojson")
    assert_clean(result, caught)
    assert result.stderr == "" or result.exit_code == 2


def test_dxf_vertex_beyond_bound(tmp_path):
    import ezdxf

    doc = ezdxf.new()
    poly = doc.modelspace().add_lwpolyline([(0, 0), (1e200, 0), (1, 1)], close=True, dxfattribs={"layer": "W"})
    doc.saveas(tmp_path / "far.dxf")
    with pytest.raises(ElementsError, match=rf"entity {poly.dxf.handle} on layer W .*±1e\+08 m"):
        read_dxf_elements(tmp_path / "far.dxf", units="m")


@pytest.fixture(scope="module")
def rectified_report(tmp_path_factory):
    """A report.json from `rectify image` of the sample (for `rectify dxf REPORT`)."""
    out = tmp_path_factory.mktemp("rectified")
    result, _ = run_cli("image", SAMPLES / "facade.jpg", "--points", POINTS, "--camera", SAMPLES / "camera.json",
                        "--scale", "1:50", "--gsd", "0.02", "-o", out)
    assert result.exit_code == 0, result.output + result.stderr
    return next(out.glob("*.report.json"))
