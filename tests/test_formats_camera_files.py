"""Tests for rectify.formats.camera_files: every reader against its vendor's formula, writer round trips,
and refusal of malformed or hostile files.

Each vendor formula is implemented here, independently of rectify, exactly as the vendor
documents it and in the vendor's pixel frame; the result is converted to OpenCV pixel
centres (top-left pixel centre = (0, 0)) and compared with ``BrownCamera.distort(K x)``.
Fixtures in tests/data/cameras/ were written by hand for these tests (no real camera):
metashape_frame.xml, agisoft_lens.xml, opencv_camera.xml (8 terms, rational ones zero)
and billion_laughs.xml (an entity-expansion bomb).
"""

from __future__ import annotations

import json
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rectify.formats.camera_files as camera_io
from rectify.camera import BrownCamera
from rectify.errors import CameraError, InputFileError, OutputError
from rectify.formats.camera_files import PRESETS, WRITE_FORMATS, read_camera, write_camera

DATA = Path(__file__).parent / "data"
CAMS = DATA / "cameras"


def scene_points(n=500, seed=0, half_angle=0.55):
    """(n, 2) normalised x = X/Z, y = Y/Z of random 3-D points in front of the camera."""
    rng = np.random.default_rng(seed)
    Z = rng.uniform(2.0, 50.0, n)
    X = rng.uniform(-half_angle, half_angle, n) * Z
    Y = rng.uniform(-half_angle * 0.7, half_angle * 0.7, n) * Z
    return np.column_stack([X / Z, Y / Z])


def ours(cam: BrownCamera, xy: np.ndarray) -> np.ndarray:
    """rectify: distort(K . [x, y, 1])."""
    uv_u = (cam.K @ np.column_stack([xy, np.ones(len(xy))]).T).T[:, :2]
    return cam.distort(uv_u)


# ---------------------------------------------------------------------------- vendor formulas
def metashape_project(p: dict, xy: np.ndarray) -> np.ndarray:
    """Metashape manual, appendix Camera models, frame; output in OpenCV pixel centres."""
    x, y = xy.T
    r2 = x * x + y * y
    radial = 1 + p["k1"] * r2 + p["k2"] * r2**2 + p["k3"] * r2**3 + p["k4"] * r2**4
    xp = x * radial + (p["p1"] * (r2 + 2 * x * x) + 2 * p["p2"] * x * y)
    yp = y * radial + (p["p2"] * (r2 + 2 * y * y) + 2 * p["p1"] * x * y)
    u = p["width"] * 0.5 + p["cx"] + xp * p["f"] + xp * p["b1"] + yp * p["b2"]
    v = p["height"] * 0.5 + p["cy"] + yp * p["f"]
    return np.column_stack([u, v]) - 0.5  # Metashape: top-left pixel centre is (0.5, 0.5)


def agisoft_lens_project(p: dict, xy: np.ndarray) -> np.ndarray:
    """Agisoft Lens 0.4 manual; (cx, cy) taken as OpenCV pixel coordinates (our decision)."""
    x, y = xy.T
    r2 = x * x + y * y
    radial = 1 + p["k1"] * r2 + p["k2"] * r2**2 + p["k3"] * r2**3
    xp = x * radial + p["p2"] * (r2 + 2 * x * x) + 2 * p["p1"] * x * y
    yp = y * radial + p["p1"] * (r2 + 2 * y * y) + 2 * p["p2"] * x * y
    return np.column_stack([p["cx"] + xp * p["fx"] + yp * p["skew"], p["cy"] + yp * p["fy"]])


def rectify_json_project(p: dict, xy: np.ndarray) -> np.ndarray:
    """The model the rectify JSON documents (OpenCV Brown + k4 r^8 + skew)."""
    x, y = xy.T
    r2 = x * x + y * y
    radial = 1 + p["k1"] * r2 + p["k2"] * r2**2 + p["k3"] * r2**3 + p["k4"] * r2**4
    xd = x * radial + 2 * p["p1"] * x * y + p["p2"] * (r2 + 2 * x * x)
    yd = y * radial + p["p1"] * (r2 + 2 * y * y) + 2 * p["p2"] * x * y
    return np.column_stack([p["fx"] * xd + p["skew"] * yd + p["cx"], p["fy"] * yd + p["cy"]])


def xml_params(path: Path) -> dict:
    root = ET.parse(path).getroot()  # trusted fixture; rectify itself uses defusedxml
    return {c.tag: float(c.text) for c in root if c.tag not in ("projection", "date")}


# ---------------------------------------------------------------------------- readers vs vendors
def test_metashape_reader_matches_metashape_formula():
    p = {"k4": 0.0, "b1": 0.0, "b2": 0.0, **xml_params(CAMS / "metashape_frame.xml")}
    cam = read_camera(CAMS / "metashape_frame.xml")
    assert (cam.width, cam.height) == (6000, 4000) and cam.k4 != 0 and cam.skew != 0
    xy = scene_points()
    assert np.abs(ours(cam, xy) - metashape_project(p, xy)).max() < 1e-6


def test_agisoft_lens_reader_matches_lens_formula():
    p = xml_params(CAMS / "agisoft_lens.xml")
    cam = read_camera(CAMS / "agisoft_lens.xml")
    xy = scene_points(seed=1)
    assert np.abs(ours(cam, xy) - agisoft_lens_project(p, xy)).max() < 1e-6


@pytest.mark.parametrize(
    "key, table",
    [
        ("pentax-kx", (4288, 2848, 2860, 1944.79, 1325.43, -0.095007, 0.119014, -0.250438, 0.000683, 0.000335)),
        ("huawei-p20-pro", (7296, 5472, 9700, 3797.32, 2783.57, 0.139159, -0.722893, -1.369630, -0.000434, 0.001312)),
        ("canon-eos-100d", (3872, 2592, 2831, 1938.57, 1329.66, -0.092700, 0.069329, -0.026744, 0.000487, 0.000146)),
        ("xiaomi-mi-4k", (3840, 2160, 2532, 2004.76, 1482.53, 0.120684, -0.188559, 0.009318, -0.000698, 0.001328)),
    ],
)
def test_presets_match_table1_with_agisoft_lens_formula(key, table):
    w, h, f, cx, cy, k1, k2, k3, P1, P2 = table
    p = dict(fx=f, fy=f, cx=cx, cy=cy, skew=0.0, k1=k1, k2=k2, k3=k3, p1=P1, p2=P2)
    cam = read_camera(f"preset:{key.upper()}")
    assert cam is PRESETS[key] and (cam.width, cam.height) == (w, h) and cam.name == f"preset:{key}"
    xy = scene_points(seed=2, half_angle=0.3)
    assert np.abs(ours(cam, xy) - agisoft_lens_project(p, xy)).max() < 1e-6


def test_preset_metadata_and_coverage():
    assert PRESETS["pentax-kx"].pixel_size_mm == pytest.approx(0.00549)
    assert PRESETS["huawei-p20-pro"].focal_mm == pytest.approx(3.95)
    assert "folds" in PRESETS["pentax-kx"].coverage_warning()
    assert PRESETS["canon-eos-100d"].coverage_warning() is None


def test_unknown_preset_lists_valid_names():
    with pytest.raises(InputFileError) as exc:
        read_camera("preset:nikon-d3")
    for key in PRESETS:
        assert f"preset:{key}" in str(exc.value)


OPENCV_YAML = """%YAML:1.0
---
image_width: {w}
image_height: {h}
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ {fx!r}, 0., {cx!r}, 0., {fy!r}, {cy!r}, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: {n}
   dt: d
   data: [ {dist} ]
"""


@pytest.mark.parametrize("n", [4, 5, 8, 12, 14])
def test_opencv_yaml_reader_matches_project_points(tmp_path, n):
    d = np.zeros(n)
    d[: min(n, 5)] = [-0.21, 0.16, -1.3e-4, 2.0e-3, -0.05][: min(n, 5)]
    f = tmp_path / "cam.yml"
    f.write_text(
        OPENCV_YAML.format(
            w=1920, h=1080, fx=1809.2, fy=1782.8, cx=962.6, cy=495.8, n=n, dist=", ".join(repr(float(v)) for v in d)
        )
    )
    cam = read_camera(f)
    K = np.array([[1809.2, 0, 962.6], [0, 1782.8, 495.8], [0, 0, 1]])
    xy = scene_points(seed=3)
    ref, _ = cv2.projectPoints(np.column_stack([xy, np.ones(len(xy))]), np.zeros(3), np.zeros(3), K, d)
    assert np.abs(ours(cam, xy) - ref.reshape(-1, 2)).max() < 1e-6


def test_opencv_xml_fixture_matches_project_points():
    cam = read_camera(CAMS / "opencv_camera.xml")
    fs = cv2.FileStorage(str(CAMS / "opencv_camera.xml"), cv2.FILE_STORAGE_READ)
    K, D = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    xy = scene_points(seed=4)
    ref, _ = cv2.projectPoints(np.column_stack([xy, np.ones(len(xy))]), np.zeros(3), np.zeros(3), K, D)
    assert np.abs(ours(cam, xy) - ref.reshape(-1, 2)).max() < 1e-6
    assert (cam.width, cam.height) == (1920, 1080)


def test_opencv_json_filestorage_is_read(tmp_path):
    fs = cv2.FileStorage(".json", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", np.array([[500.0, 0, 320], [0, 501.0, 240], [0, 0, 1]]))
    fs.write("distortion_coefficients", np.array([[0.1, -0.05, 0.001, 0.002, 0.01]]))
    (tmp_path / "c.json").write_text(fs.releaseAndGetString())
    cam = read_camera(tmp_path / "c.json")
    assert (cam.fy, cam.k3, cam.p2) == (501.0, 0.01, 0.002)


def test_rectify_json_reader_matches_documented_model(tmp_path):
    p = dict(
        format="rectify-camera",
        version=1,
        width=5000,
        height=3500,
        fx=3900.5,
        fy=3898.25,
        cx=2490.0,
        cy=1760.5,
        k1=-0.1,
        k2=0.04,
        k3=-0.01,
        k4=0.002,
        p1=2e-4,
        p2=-1e-4,
        skew=1.25,
        name="cam A",
    )
    (tmp_path / "a.txt").write_text(json.dumps(p))
    cam = read_camera(tmp_path / "a.txt")
    assert cam.name == "cam A"
    xy = scene_points(seed=5)
    assert np.abs(ours(cam, xy) - rectify_json_project(p, xy)).max() < 1e-6


def test_left_intrinsics_yml():
    cam = read_camera(DATA / "left_intrinsics.yml")
    assert (cam.width, cam.height) == (640, 480)
    assert cam.fx == pytest.approx(5.3591573396163199e02, rel=1e-15)
    assert cam.cy == pytest.approx(2.3557082909788173e02, rel=1e-15)
    assert cam.dist_opencv.tolist() == pytest.approx(
        [
            -2.6637260909660682e-01,
            -3.8588898922304653e-02,
            1.7831947042852964e-03,
            -2.8122100441115472e-04,
            2.3839153080878486e-01,
        ],
        rel=1e-15,
    )


def test_format_comes_from_content_not_extension(tmp_path):
    (tmp_path / "really_metashape.yml").write_bytes((CAMS / "metashape_frame.xml").read_bytes())
    (tmp_path / "really_yaml.xml").write_bytes((DATA / "left_intrinsics.yml").read_bytes())
    assert read_camera(tmp_path / "really_metashape.yml").k4 == 0.0044
    assert read_camera(tmp_path / "really_yaml.xml").width == 640


# ---------------------------------------------------------------------------- writers
def test_written_metashape_file_obeys_metashape_formula(tmp_path):
    cam = BrownCamera(
        5472,
        3648,
        3650.5,
        3648.25,
        2741.0,
        1819.5,
        k1=-0.05,
        k2=0.02,
        k3=-0.003,
        k4=0.0007,
        p1=1.5e-4,
        p2=-2.5e-4,
        skew=0.8,
    )
    path = write_camera(cam, tmp_path / "m.xml", "metashape-xml")
    p = xml_params(path)
    xy = scene_points(seed=6)
    assert np.abs(ours(cam, xy) - metashape_project(p, xy)).max() < 1e-6


def test_written_opencv_files_are_plain_filestorage(tmp_path):
    cam = read_camera(DATA / "left_intrinsics.yml")
    for fmt, name in (("opencv-yaml", "c.yml"), ("opencv-xml", "c.xml")):
        path = write_camera(cam, tmp_path / name, fmt)
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        assert np.array_equal(fs.getNode("camera_matrix").mat(), cam.K)
        assert np.array_equal(fs.getNode("distortion_coefficients").mat().ravel(), cam.dist_opencv)
        assert int(fs.getNode("image_width").real()) == 640 and int(fs.getNode("image_height").real()) == 480


def _close(a: BrownCamera, b: BrownCamera):
    for key in ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4", "p1", "p2", "skew"):
        assert getattr(b, key) == pytest.approx(getattr(a, key), rel=1e-12, abs=1e-9), key
    assert (a.width, a.height) == (b.width, b.height)


@settings(max_examples=40, deadline=None)
@given(
    w=st.integers(100, 9000),
    aspect=st.floats(0.5, 1.0),
    f=st.floats(100, 20000),
    fy_ratio=st.floats(0.95, 1.05),
    cx=st.floats(-0.1, 0.1),
    cy=st.floats(-0.1, 0.1),
    k=st.lists(st.floats(-1, 1), min_size=4, max_size=4),
    p=st.lists(st.floats(-0.01, 0.01), min_size=2, max_size=2),
    skew=st.floats(-5, 5),
    fmt=st.sampled_from(WRITE_FORMATS),
)
def test_write_read_round_trip(w, aspect, f, fy_ratio, cx, cy, k, p, skew, fmt):
    h = max(1, int(w * aspect))
    opencv = fmt.startswith("opencv")
    cam = BrownCamera(
        w,
        h,
        f,
        f * fy_ratio,
        (w - 1) / 2 + cx * w,
        (h - 1) / 2 + cy * h,
        k1=k[0],
        k2=k[1],
        k3=k[2],
        k4=0.0 if opencv else k[3] * 0.1,
        p1=p[0],
        p2=p[1],
        skew=0.0 if opencv else skew,
        name="written",
        pixel_size_mm=0.0043,
    )
    with tempfile.TemporaryDirectory() as d:
        path = write_camera(cam, Path(d) / "cam.out", fmt)
        back = read_camera(path)
        assert os.listdir(d) == ["cam.out"]  # no temporary file left behind
    _close(cam, back)
    if fmt == "json":
        assert back == cam  # exact, name and metadata included


def test_writer_format_from_extension_and_replace(tmp_path):
    cam = PRESETS["canon-eos-100d"]
    target = tmp_path / "c.yaml"
    target.write_text("old content")
    write_camera(cam, target)
    assert target.read_text().startswith("%YAML")
    write_camera(cam, tmp_path / "c.json")
    assert json.loads((tmp_path / "c.json").read_text())["format"] == "rectify-camera"
    write_camera(cam, tmp_path / "c.xml")
    assert "<opencv_storage>" in (tmp_path / "c.xml").read_text()


def test_writer_refusals(tmp_path):
    cam = PRESETS["canon-eos-100d"]
    with pytest.raises(OutputError, match="json, opencv-yaml, opencv-xml, metashape-xml"):
        write_camera(cam, tmp_path / "c.txt")
    with pytest.raises(OutputError, match="'dxf'"):
        write_camera(cam, tmp_path / "c.json", "dxf")
    with pytest.raises(OutputError, match="no_such_dir"):
        write_camera(cam, tmp_path / "no_such_dir" / "c.json")
    k4 = BrownCamera(100, 80, 100.0, 100.0, 49.5, 39.5, k4=0.01)
    with pytest.raises(CameraError, match="metashape-xml"):
        write_camera(k4, tmp_path / "c.yml", "opencv-yaml")
    assert sorted(os.listdir(tmp_path)) == []


# ---------------------------------------------------------------------------- malformed input
GOOD_MS = (CAMS / "metashape_frame.xml").read_text()
GOOD_YML = OPENCV_YAML.format(w=640, h=480, fx=500.0, fy=500.0, cx=319.5, cy=239.5, n=5, dist="0.1, 0, 0, 0, 0")


@pytest.mark.parametrize(
    "name, text, exc, words",
    [
        ("no_k.yml", GOOD_YML.split("camera_matrix")[0], CameraError, "camera_matrix"),
        ("no_d.yml", GOOD_YML.split("distortion_coefficients")[0], CameraError, "distortion_coefficients"),
        ("abc.yml", GOOD_YML.replace("0.1, 0,", "0.1, abc,"), CameraError, "not a number"),
        ("nan.yml", GOOD_YML.replace("0.1, 0,", "0.1, .nan,"), CameraError, "NaN"),
        ("six.yml", GOOD_YML.replace("cols: 5", "cols: 6").replace("0.1, 0,", "0.1, 0, 0,"), CameraError, "6 terms"),
        (
            "rational.yml",
            GOOD_YML.replace("cols: 5", "cols: 8").replace("0.1, 0, 0, 0, 0 ]", "0.1, 0, 0, 0, 0, 0.2, 0, 0 ]"),
            CameraError,
            "RATIONAL",
        ),
        ("kbad.yml", GOOD_YML.replace("0., 0., 1. ]", "0., 0., 2. ]"), CameraError, "camera matrix"),
        ("wfloat.yml", GOOD_YML.replace("image_width: 640", "image_width: 640.5"), CameraError, "image_width"),
        ("broken.yml", GOOD_YML.replace("data: [ 0.1, 0, 0, 0, 0 ]", "data: [ 0.1, 0 0"), CameraError, "parse"),
        ("abc.xml", GOOD_MS.replace("<f>4104.25</f>", "<f>abc</f>"), CameraError, "<f>"),
        ("nan.xml", GOOD_MS.replace("<k1>-0.0851</k1>", "<k1>nan</k1>"), CameraError, "<k1>"),
        ("p3.xml", GOOD_MS.replace("<date>", "<p3>0.1</p3><date>"), CameraError, "P3"),
        ("k5.xml", GOOD_MS.replace("<date>", "<k5>0.1</k5><date>"), CameraError, "<k5>"),
        ("fisheye.xml", GOOD_MS.replace(">frame<", ">fisheye<"), CameraError, "fisheye"),
        ("now.xml", GOOD_MS.replace("<width>6000</width>", ""), CameraError, "<width>"),
        ("twice.xml", GOOD_MS.replace("<date>", "<k1>0</k1><date>"), CameraError, "twice"),
        ("both.xml", GOOD_MS.replace("<date>", "<fx>1</fx><date>"), CameraError, "both"),
        ("cut.xml", GOOD_MS[:200], CameraError, "malformed XML"),
        ("root.xml", "<?xml version='1.0'?><camera><f>1</f></camera>", InputFileError, "<camera>"),
        (
            "nan.json",
            '{"format": "rectify-camera", "version": 1, "width": 10, "height": 8, "fx": NaN}',
            CameraError,
            "NaN",
        ),
        (
            "key.json",
            '{"format": "rectify-camera", "version": 1, "width": 10, "height": 8, "fx": 9, "fy": 9,'
            ' "cx": 4.5, "cy": 3.5, "kappa": 1}',
            CameraError,
            "'kappa'",
        ),
        ("hello.txt", "hello world\n", InputFileError, "supported"),
    ],
)
def test_malformed_files_name_the_file(tmp_path, name, text, exc, words):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(exc) as err:
        read_camera(path)
    assert name in str(err.value) and words in str(err.value)


def test_xml_bomb_is_refused_quickly():
    with pytest.raises(CameraError, match="billion_laughs.xml.*entities"):
        read_camera(CAMS / "billion_laughs.xml")


def test_binary_missing_folder_and_oversize(tmp_path, monkeypatch):
    png = tmp_path / "photo.xml"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(InputFileError, match="photo.xml.*unknown calibration format"):
        read_camera(png)
    with pytest.raises(InputFileError, match="nope.yml.*not found"):
        read_camera(tmp_path / "nope.yml")
    with pytest.raises(InputFileError, match="folder"):
        read_camera(tmp_path)
    monkeypatch.setattr(camera_io, "MAX_FILE_BYTES", 100)
    with pytest.raises(InputFileError, match="too large"):
        read_camera(DATA / "left_intrinsics.yml")


def test_opencv_without_size_needs_image_size(tmp_path):
    path = tmp_path / "nosize.yml"
    path.write_text(GOOD_YML.replace("image_width: 640\nimage_height: 480\n", ""))
    with pytest.raises(CameraError, match="nosize.yml.*image_size"):
        read_camera(path)
    cam = read_camera(path, image_size=(640, 480))
    assert (cam.width, cam.height, cam.k1) == (640, 480, 0.1)


def test_every_reader_refuses_a_tiny_focal_length_by_file_and_key(tmp_path):
    """1e-300 px passed the bounds and overflowed the normalised coordinates into numpy
    warnings and a misleading 'beyond where the calibration is valid'."""
    cam = BrownCamera(1600, 1200, 1300.0, 1300.0, 812.0, 590.0, k1=-0.2, name="good")
    cases = []
    d = cam.to_dict()
    d["fx"] = 1e-300
    (tmp_path / "ours.json").write_text(json.dumps(d))
    cases.append(("ours.json", "fx"))
    write_camera(cam, tmp_path / "ms.xml", "metashape-xml")
    text = (tmp_path / "ms.xml").read_text()
    (tmp_path / "ms.xml").write_text(text.replace(f"<f>{cam.fy!r}</f>", "<f>1e-320</f>"))
    cases.append(("ms.xml", "<f>"))
    (tmp_path / "lens.xml").write_text(
        "<calibration><projection>frame</projection><width>1600</width><height>1200</height>"
        "<fx>5e-324</fx><fy>1300</fy><cx>812</cx><cy>590</cy></calibration>"
    )
    cases.append(("lens.xml", "<fx>"))
    for fmt, name in (("opencv-yaml", "cv.yml"), ("opencv-xml", "cv.xml")):
        write_camera(cam, tmp_path / name, fmt)
        text = (tmp_path / name).read_text()
        (tmp_path / name).write_text(text.replace("1300.", "1e-300", 1))
        cases.append((name, "camera_matrix fx"))
    for name, key in cases:
        with pytest.raises(CameraError) as err:
            read_camera(tmp_path / name)
        msg = str(err.value)
        assert msg.startswith(str(tmp_path / name)) and key in msg and "at least 16 px" in msg, msg


def test_read_camera_keeps_the_file_as_source(tmp_path):
    cam = BrownCamera(1600, 1200, 1300.0, 1300.0, 812.0, 590.0, name="my lens")
    for fmt, name in (("json", "c.json"), ("opencv-yaml", "c.yml"), ("metashape-xml", "c.xml")):
        write_camera(cam, tmp_path / name, fmt)
        assert read_camera(tmp_path / name).source == str(tmp_path / name)
    assert read_camera(tmp_path / "c.json").name == "my lens"
    assert PRESETS["pentax-kx"].source == ""
