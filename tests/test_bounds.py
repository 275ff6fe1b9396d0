"""Tests for rectify.bounds and hostile numbers (F1-F7): each ends with exit 2,
one line on stderr naming the file and the bound, no traceback, no warning."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from refusal import assert_clean, assert_refused, run_cli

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
        check_bounded(10**400, 1e6, "w", CameraError)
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
    with pytest.raises(CameraError, match=r"cx is .*±1e\+07 px"):
        BrownCamera(100, 100, 100.0, 100.0, 5e7, 50.0)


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
    gj.write_text(
        '{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"id":"w1",'
        '"layer":"W"},"geometry":{"type":"Polygon","coordinates":[[[0,0],[' + HUGE_INT + ",0],[1,1],[0,0]]]}}]}"
    )
    assert_refused(["dxf", rectified_report, "--elements", gj, "-o", tmp_path / "x.dxf"], gj, "5000 digits")


# ------------------------------------------------------------------ F2: distortion 1.8e308
@pytest.mark.parametrize("kind", ["json", "metashape", "lens"])
def test_f2_huge_distortion_term(tmp_path, kind):
    if kind == "json":
        cam = tmp_path / "cam.json"
        cam.write_text(json.dumps(dict(CAMERA, k1=float(MAX_DOUBLE))))
    elif kind == "metashape":
        cam = tmp_path / "cam.xml"
        cam.write_text(
            '<?xml version="1.0"?><calibration><projection>frame</projection><width>2400</width>'
            f"<height>1600</height><f>2200</f><cx>0</cx><cy>0</cy><k1>{MAX_DOUBLE}</k1></calibration>"
        )
    else:
        cam = tmp_path / "lens.xml"
        cam.write_text(
            '<?xml version="1.0"?><calibration><width>2400</width><height>1600</height><fx>2200</fx>'
            f"<fy>2200</fy><cx>1200</cx><cy>800</cy><p2>{MAX_DOUBLE}</p2></calibration>"
        )
    assert_refused(solve_args(cam), cam, "beyond the bound of ±1000")


# ------------------------------------------------------------------ F3: OpenCV image_width 1e400
def test_f3_opencv_image_width_overflow(tmp_path):
    cam = tmp_path / "cam.yml"
    cam.write_text(
        "%YAML:1.0\n---\nimage_width: 1e400\nimage_height: 1600\ncamera_matrix: !!opencv-matrix\n"
        "   rows: 3\n   cols: 3\n   dt: d\n   data: [2200., 0., 1200., 0., 2200., 800., 0., 0., 1.]\n"
        "distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n"
        "   data: [0., 0., 0., 0., 0.]\n"
    )
    assert_refused(solve_args(cam), cam, "image_width")
    cam.write_text(cam.read_text().replace("1e400", "3e7"))
    assert_refused(solve_args(cam), cam, "image_width", "±1e+06 px")


# ------------------------------------------------------------------ F4: GeoJSON vertex at -1e300
def test_f4_geojson_vertex_beyond_bound(tmp_path, rectified_report):
    gj = tmp_path / "el.geojson"
    gj.write_text(
        '{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"id":"w1",'
        '"layer":"W"},"geometry":{"type":"Polygon","coordinates":[[[0,0],[-1e300,0],[1,1],[0,0]]]}}]}'
    )
    line = assert_refused(
        ["dxf", rectified_report, "--elements", gj, "-o", tmp_path / "x.dxf"], gj, "±1e+07 m", "features[0]"
    )
    assert "-1e+300" in line


# ------------------------------------------------------------------ F5, F6: hostile DXF
def test_f5_tiny_dxf(tmp_path):
    dxf = tmp_path / "tiny.dxf"
    dxf.write_bytes(b"0\nSECTION\n2\nENTITIES\n0\nEOF\n")  # 27 bytes
    assert len(dxf.read_bytes()) == 27
    result, caught = run_cli("dxf", "--import", dxf, "--units", "m", "-o", tmp_path / "e.geojson")
    assert_clean(result, caught)
    for data in (b"0\nSECTION\n2\n", b"999\nxx\n0\nSECTION\n", b"\x00\xff" * 20, b"0\nEOF"):
        dxf.write_bytes(data)
        result, caught = run_cli("dxf", "--import", dxf, "--units", "m", "-o", tmp_path / "e.geojson")
        assert_clean(result, caught)


def test_f6_unknown_entity_and_repairs_stay_off_stderr(tmp_path):
    dxf = tmp_path / "odd.dxf"
    dxf.write_text(
        "  0\nSECTION\n  2\nENTITIES\n  0\nFOOBAR\n  5\n1F\n 10\n1.0\n  0\nLWPOLYLINE\n  5\n20\n  8\nW\n"
        " 90\n1e300\n 70\n1\n 10\n0\n 20\n0\n 10\n1\n 20\n0\n 10\n1\n 20\n1\n  0\nENDSEC\n  0\nEOF\n"
    )
    result, caught = run_cli("dxf", "--import", dxf, "--units", "m", "-o", tmp_path / "e.geojson")
    assert_clean(result, caught)
    assert result.stderr == "" or result.exit_code == 2


def test_dxf_vertex_beyond_bound(tmp_path):
    import ezdxf

    doc = ezdxf.new()
    poly = doc.modelspace().add_lwpolyline([(0, 0), (1e200, 0), (1, 1)], close=True, dxfattribs={"layer": "W"})
    doc.saveas(tmp_path / "far.dxf")
    with pytest.raises(ElementsError, match=rf"entity {poly.dxf.handle} on layer W .*±1e\+07 m"):
        read_dxf_elements(tmp_path / "far.dxf", units="m")


@pytest.fixture(scope="module")
def rectified_report(tmp_path_factory):
    """A report.json from `rectify image` of the sample (for `rectify dxf REPORT`)."""
    out = tmp_path_factory.mktemp("rectified")
    result, _ = run_cli(
        "image",
        SAMPLES / "facade.jpg",
        "--points",
        POINTS,
        "--camera",
        SAMPLES / "camera.json",
        "--scale",
        "1:50",
        "--gsd",
        "0.02",
        "-o",
        out,
    )
    assert result.exit_code == 0, result.output + result.stderr
    return next(out.glob("*.report.json"))


# ------------------------------------------------------------------ F7: coordinates around 1e200
@pytest.mark.parametrize(
    "name, text, fragment",
    [
        (
            "far.csv",
            "id,x_px,y_px,X,Y\na,100,100,0,0\nb,900,100,10,0\nc,900,700,1e200,8e200\nd,100,700,0,8\n",
            "line 4: column X is 1e+200, beyond the bound of ±1e+07 m",
        ),
        (
            "far3d.csv",
            "id,x_px,y_px,E,N,H\na,100,100,0,0,0\nb,900,100,1e9,0,0\nc,900,700,10,0,8\nd,100,700,0,0,8\n",
            "line 3: column E is 1000000000.0, beyond the bound of ±1e+08 m",
        ),
        (
            "far.points",
            "mapX,mapY,sourceX,sourceY,enable\n0,0,100,-100,1\n1e200,0,900,-100,1\n10,8,900,-700,1\n0,8,100,-700,1\n",
            "line 3: column mapX is 1e+200",
        ),
        (
            "px.csv",
            "id,x_px,y_px,X,Y\na,100,100,0,0\nb,9e7,100,10,0\nc,900,700,10,8\nd,100,700,0,8\n",
            "column x_px is 90000000.0, beyond the bound of ±1e+07 px",
        ),
        # duplicate positions: the message names the file and the lines, not only the points
        (
            "dup.points",
            "mapX,mapY,sourceX,sourceY,enable\n0,0,100,-100,1\n10,0,900,-100,1\n10,8,900,-700,1\n"
            "0,8,100,-700,1\n5,4,100,-700,1\n",
            "control points p4 and p5 (lines 5 and 6) have the same pixel position",
        ),
        (
            "dup.csv",
            "id,x_px,y_px,X,Y\na,100,100,0,0\nb,900,100,10,0\nc,900,700,10,8\nd,100,700,0,8\ne,500,400,0,8\n",
            "control points d and e (lines 5 and 6) have the same facade position",
        ),
    ],
)
def test_f7_coordinates_bounded_and_duplicates_named(tmp_path, name, text, fragment):
    pts = tmp_path / name
    pts.write_text(text)
    line = assert_refused(["solve", "--points", pts, "--size", "2400x1600"], pts, fragment)
    assert line.startswith(f"rectify: error: {pts}")


def test_site_coordinates_with_zone_prefix_solve(tmp_path):
    """ETRS89/UTM eastings with the zone number in front (32 500 000 m) are within the bounds and solve."""
    pts = tmp_path / "utm.csv"
    rows = [
        ("a", 100, 100, 0, 0),
        ("b", 900, 100, 9, 0),
        ("c", 900, 700, 9, 10),
        ("d", 100, 700, 0, 10),
        ("e", 500, 400, 4.5, 5),
    ]
    pts.write_text(
        "id,x_px,y_px,E,N,H\n"
        + "".join(f"{i},{u},{v},{32_512_345.25 + x!r},{5_801_234.5!r},{40.0 + y!r}\n" for i, u, v, x, y in rows)
    )
    result, caught = run_cli("solve", "--points", pts, "--size", "2400x1600")
    assert_clean(result, caught, codes=(0,))


def test_lines_and_distances_bounded(tmp_path):
    from rectify.errors import PointsError
    from rectify.formats.lines_csv import read_distances, read_lines

    lines = tmp_path / "lines.csv"
    lines.write_text("id,x1_px,y1_px,x2_px,y2_px,direction\nl1,0,0,1e400,0,h\n")
    with pytest.raises(PointsError, match=r"lines.csv, line 2: column x2_px is inf, not a finite number"):
        read_lines(lines)
    dist = tmp_path / "dist.csv"
    dist.write_text("from,to,distance_m\na,b,5e7\n")
    with pytest.raises(PointsError, match=r"dist.csv, line 2: column distance_m .*±1e\+07 m"):
        read_distances(dist)


def test_shapefile_vertex_bounded(tmp_path):
    import shapefile as pyshp

    stem = tmp_path / "far_polygons"
    with pyshp.Writer(str(stem), shapeType=pyshp.POLYGON) as w:
        w.field("id", "C")
        w.field("layer", "C")
        w.poly([[(0, 0), (3e7, 0), (1, 1), (0, 0)]])
        w.record("w1", "W")
    from rectify.formats.shapefile import read_shapefile

    with pytest.raises(ElementsError, match=r"record 0 \(id 'w1'\): a vertex lies beyond the bound of ±1e\+07 m"):
        read_shapefile(str(stem) + ".shp")
