"""rectify.formats.report_json and report_html: strict JSON, a self-contained visual page."""

from __future__ import annotations

import base64
import json
import math
import os
import re
import shutil
import subprocess

import cv2
import numpy as np
import pytest
from helpers import rot, spec_scene
from hypothesis import given, settings
from hypothesis import strategies as st

from rectify.camera import BrownCamera
from rectify.formats.report_json import report_json_text, to_jsonable, write_report_json
from rectify.grid import OutputGrid
from rectify.gsd_map import gsd_map
from rectify.homography import ProjectiveTransform
from rectify.report import pooled_judgement, solve_report
from rectify.settings import SolveSettings
from rectify.solution import solve
from rectify.surface import PlaneSurface
from rectify.writers.raster_view import downsample
from rectify.writers.report_html import render_report_html, write_report_html

W, H, F, D = 640, 480, 800.0, 10.0
EVIL = "<script>alert('x')</script>"


def frontal():
    """No-distortion camera square on to the facade at distance D: 1 px = D/F metres, v down = Y up."""
    cam = BrownCamera(width=W, height=H, fx=F, fy=F, cx=(W - 1) / 2, cy=(H - 1) / 2, name="test-cam", k1=-0.1, k2=0.02)
    s = D / F
    Hm = np.array([[s, 0, 4.0 - s * cam.cx], [0, -s, 3.0 + s * cam.cy], [0, 0, 1]])
    return cam, ProjectiveTransform(Hm)


def make_report(n_control=8, n_check=3, seed=0, verdict="fail"):
    """A report dict as rectify.solution builds it (spec schema), with exact pixel positions."""
    cam, T = frontal()
    rng = np.random.default_rng(seed)
    XY = rng.uniform([1.0, 1.0], [7.0, 5.0], (n_control + n_check, 2))
    uv = T.inverse(XY)
    tol = 0.012

    def entry(i, role):
        vx, vy = rng.normal(0, 0.004, 2)
        e = {
            "id": f"P{i}",
            "x_px": uv[i, 0],
            "y_px": uv[i, 1],
            "X": XY[i, 0],
            "Y": XY[i, 1],
            "residual_x_m": vx,
            "residual_y_m": vy,
            "residual_m": math.hypot(vx, vy),
        }
        e["verdict"] = "pass" if e["residual_m"] <= tol else "fail"
        if role == "control":
            e.update(loo_residual_m=1.4 * e["residual_m"], outlier=False, redundancy_number=0.7)
        return e

    control = [entry(i, "control") for i in range(n_control)]
    check = [entry(i, "check") for i in range(n_control, n_control + n_check)]
    control[0]["id"] = EVIL
    control[1].update(residual_x_m=0.03, residual_y_m=0.0, residual_m=0.03, outlier=True, verdict="fail")
    if n_check:
        check[0]["id"] = 'A&B "quoted"'
    rms = float(np.sqrt(np.mean([e["residual_m"] ** 2 for e in control])))
    return {
        "rectify_version": "0.1.0",
        "created": "2024-05-01T12:00:00+00:00",
        "points_file": "pts <1>.csv",
        "frame": "raw",
        "camera": {"name": "test-cam", "calibrated": True, "model": cam.to_dict(), "note": "Brown model"},
        "image": {"path": "/data/north<facade>.jpg", "width": W, "height": H, "exif_orientation": 1},
        "homography": T.as_list(),
        "n_control": n_control,
        "n_check": n_check,
        "redundancy": 2 * n_control - 8,
        "sigma0_m": 0.0041,
        "control": control,
        "check": check,
        "dropped": [
            {
                "id": "Q9",
                "x_px": 5.0,
                "y_px": 6.0,
                "X": 0.5,
                "Y": 0.5,
                "residual_x_m": 0.2,
                "residual_y_m": 0.0,
                "residual_m": 0.2,
                "verdict": "fail",
                "reason": "outside the photo",
                "loo_residual_m": 0.3,
            }
        ],
        "statistics": {"control": {}, "check": None},
        "rmse_control_m": rms,
        "rmse_check_m": 0.006 if n_check else None,
        "ce90_m": 1.5175 * rms,
        "nssda95_m": 1.7308 * rms,
        "scale": {"denominator": 50.0, "graphical_error_m": 0.01, "design_gsd_m": 0.005},
        "gsd_m": 0.005,
        "tolerance_m": tol,
        "tolerance_rule": "2.5 x GSD",
        "verdict": verdict,
        "warnings": ["data snooping flags P1 as a probable blunder", EVIL],
        "located": [{"id": "L1", "x_px": 10.0, "y_px": 20.0, "X": 1.0, "Y": 2.0, "sigma_X": 0.002, "sigma_Y": 0.003}],
        "plane": None,
        "raster": {
            "path": "north.tif",
            "gsd_m": 0.01,
            "extent": [0.0, 0.0, 8.0, 6.0],
            "width": 800,
            "height": 600,
            "files": ["north.tif"],
        },
        "interpolation": "cubic",
    }


@pytest.fixture
def parts():
    cam, T = frontal()
    rng = np.random.default_rng(1)
    photo = cv2.GaussianBlur(rng.integers(0, 255, (H, W, 3), dtype=np.uint8), (0, 0), 3)
    grid = OutputGrid.from_extent(0.0, 0.0, 8.0, 6.0, 0.01)
    rect = np.full(grid.shape + (3,), 180, np.uint8)
    valid = np.ones(grid.shape, bool)
    valid[:, :40] = False
    return cam, T, photo, grid, (rect, valid), gsd_map(cam, PlaneSurface(T), grid)


# ------------------------------------------------------------------------------ JSON
def test_json_converts_numpy_and_nan(tmp_path):
    rep = {
        "a": np.float64(1.5),
        "b": np.int32(3),
        "c": np.array([[1.0, np.nan], [np.inf, 2]]),
        "d": (np.bool_(True), None),
        "e": float("nan"),
        "f": {"g": np.float32(0.25)},
        7: "seven",
    }
    path = write_report_json(tmp_path / "r.json", rep)
    text = open(path, encoding="utf-8").read()
    assert "NaN" not in text and "Infinity" not in text
    back = json.loads(text)
    assert back == {
        "a": 1.5,
        "b": 3,
        "c": [[1.0, None], [None, 2.0]],
        "d": [True, None],
        "e": None,
        "f": {"g": 0.25},
        "7": "seven",
    }
    assert text.startswith('{\n  "a": 1.5')  # indent 2
    assert os.listdir(tmp_path) == ["r.json"]


def test_json_full_report_round_trip_and_refuses_unknown_types(tmp_path):
    rep = make_report()
    back = json.loads(report_json_text(rep))
    assert back["control"][0]["id"] == EVIL and len(back["homography"]) == 3
    assert back["rmse_check_m"] == 0.006
    with pytest.raises(TypeError, match="object"):
        to_jsonable({"x": object()})
    with pytest.raises(TypeError):
        write_report_json(tmp_path / "bad.json", {"x": object()})
    assert os.listdir(tmp_path) == []  # nothing half-written


# The text report_json_text writes in one pass (a list of 50+ flat records through the C
# encoder, the rest directly) must be the text json.dumps(to_jsonable(...), indent=2) writes.
_TRICKY = st.sampled_from(
    [
        ", ",
        "a, ",
        "}, {",
        "x}, {y",
        '", "',
        '"}, {"',
        "\\",
        '\\"',
        "\n",
        "\u00e9",
        "\u20ac",
        "\U0001f600",
        "\x00",
        "\u2028",
        "id",
        "residual_m",
    ]
)
_text = st.one_of(_TRICKY, st.text(max_size=6))
_scalar = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.floats(),
    _text,
    st.floats().map(np.float64),
    st.integers(-1000, 1000).map(np.int32),
    st.booleans().map(np.bool_),
)
_plain = st.one_of(st.none(), st.booleans(), st.integers(-(10**30), 10**30), st.floats(allow_nan=False), _text)
_record = st.one_of(
    st.dictionaries(_text, _plain, min_size=1, max_size=6),  # the C encoder's case
    st.dictionaries(st.one_of(_text, st.integers(0, 3)), _scalar, max_size=6),
)
_records = st.lists(_record, min_size=1, max_size=4).map(lambda rs: rs * (50 // len(rs) + 1))  # 50+ records
_value = st.recursive(
    _scalar,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.tuples(inner, inner), st.dictionaries(_text, inner, max_size=4)
    ),
    max_leaves=12,
)


def _reference_text(obj) -> str:
    return json.dumps(to_jsonable(obj), indent=2, ensure_ascii=False, allow_nan=False) + "\n"


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.dictionaries(_text, st.one_of(_value, _records), max_size=5))
def test_json_text_equals_the_standard_encoder(report):
    assert report_json_text(report) == _reference_text(report)


def test_json_text_of_a_solve_report_equals_the_standard_encoder():
    rep = make_report(n_control=120, n_check=40)
    rep["control"][7]["id"] = 'a, "}, {"b": ", '  # a string holding the separators
    rep["check"][3]["residual_m"] = float("nan")  # a NaN: null, the list the slow way
    rep["extra"] = [{"id": f"p{i}", "v": np.float64(i / 7), "ok": bool(i % 2)} for i in range(60)]
    assert report_json_text(rep) == _reference_text(rep)
    assert json.loads(report_json_text(rep))["control"][7]["id"] == 'a, "}, {"b": ", '


# ------------------------------------------------------------------------------ HTML
SECTIONS = ("summary", "verdict", "photo", "residuals", "distortion", "rectified", "gsd", "points", "warnings")


def test_page_has_every_section_and_is_self_contained(tmp_path, parts):
    cam, T, photo, grid, rect, gm = parts
    rep = make_report()
    path = write_report_html(tmp_path / "r.html", rep, photo=photo, camera=cam, rectified=rect, gsd=gm)
    page = open(path, encoding="utf-8").read()
    for sid in SECTIONS:
        assert f'id="{sid}"' in page, sid
    # embedded pictures only: every src/href is a data: URI or an anchor
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert refs and all(r.startswith(("data:", "#")) for r in refs), [
        r[:40] for r in refs if not r.startswith(("data:", "#"))
    ]
    images = re.findall(r'href="data:image/(jpeg|png);base64,([^"]+)"', page)
    assert len(images) == 3  # photo, rectified, GSD map
    for _kind, b64 in images:
        img = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_UNCHANGED)
        assert img is not None and max(img.shape[:2]) <= 1600
    assert "<script" not in page.lower() and "url(" not in page and "@import" not in page
    assert "&lt;script&gt;" in page and "A&amp;B &quot;quoted&quot;" in page
    assert "north&lt;facade&gt;.jpg" in page and "pts &lt;1&gt;.csv" in page
    # verdict prominent and coloured; accuracy figures labelled
    assert 'class="verdict fail"' in page and "FAIL" in page
    assert "CE90" in page and "1.5175" in page and "NSSDA" in page and "1.7308" in page
    assert "2.5 x GSD" in page and "12.00&nbsp;mm" in page
    assert "meets the design GSD" in page
    assert os.listdir(tmp_path) == ["r.html"]


def test_one_residual_vector_per_point_scaled_to_8_percent(parts):
    cam, T, photo, grid, rect, gm = parts
    rep = make_report(n_control=9, n_check=4)
    page = render_report_html(rep, photo=photo, camera=None, rectified=rect, gsd=gm)
    lines = re.findall(
        r'<line class="resvec (pass|fail)" data-id="([^"]*)" x1="([-\d.]+)" y1="([-\d.]+)" '
        r'x2="([-\d.]+)" y2="([-\d.]+)"',
        page,
    )
    assert len(lines) == 13 == len(rep["control"]) + len(rep["check"])
    vec = np.array([[float(x2) - float(x1), float(y2) - float(y1)] for _, _, x1, y1, x2, y2 in lines])
    lengths = np.hypot(vec[:, 0], vec[:, 1])
    assert 0.06 * W <= lengths.max() <= 0.0801 * W
    k = float(re.search(r"exaggerated &times;([\d.]+)", page).group(1))
    # frontal camera, no distortion: d(px)/d(m) = (F/D) diag(1, -1), so a residual (vX, vY) is
    # drawn as k F/D (vX, -vY): X to the right, Y up on the photo
    pts = rep["control"] + rep["check"]
    expect = k * F / D * np.array([[e["residual_x_m"], -e["residual_y_m"]] for e in pts])
    np.testing.assert_allclose(vec, expect, atol=0.02)
    assert [v for v, *_ in lines].count("fail") == sum(e["verdict"] == "fail" for e in pts)
    assert page.count('class="outlier"') == 1
    assert "No camera given: no distortion correction" in page


def test_vectors_are_projected_through_an_oblique_transform():
    """A rolled, oblique view: d(px)/d(m) is neither diagonal nor symmetric; the drawn vector must
    equal the directional derivative of H^-1 along the residual (finite differences, independent)."""
    Rz, Ry = rot("z", 20), rot("y", 35)
    K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1]])
    flip = np.diag([1.0, -1.0, 1.0])  # facade Y up, camera y down
    Rm = Rz @ Ry @ flip
    m2px = K @ np.column_stack([Rm[:, 0], Rm[:, 1], [-4.0, 3.0, 12.0]])
    T = ProjectiveTransform(np.linalg.inv(m2px) / np.linalg.inv(m2px)[2, 2])
    rep = make_report()
    for e in rep["control"] + rep["check"]:
        e["x_px"], e["y_px"] = T.inverse(np.array([e["X"], e["Y"]]))
    rep["homography"] = T.as_list()
    page = render_report_html(rep, camera=None)
    lines = re.findall(
        r'class="resvec [a-z]+" data-id="[^"]*" x1="([-\d.]+)" y1="([-\d.]+)" '
        r'x2="([-\d.]+)" y2="([-\d.]+)"',
        page,
    )
    vec = np.array([[float(x2) - float(x1), float(y2) - float(y1)] for x1, y1, x2, y2 in lines])
    k = float(re.search(r"exaggerated &times;([\d.]+)", page).group(1))
    pts = rep["control"] + rep["check"]
    XY = np.array([[e["X"], e["Y"]] for e in pts])
    v = np.array([[e["residual_x_m"], e["residual_y_m"]] for e in pts])
    h = 1e-3
    expect = k * (T.inverse(XY + h * v) - T.inverse(XY - h * v)) / (2 * h)
    np.testing.assert_allclose(vec, expect, atol=0.02)


def test_vectors_follow_the_lens_model(parts):
    cam, T, photo, grid, rect, gm = parts
    rep = make_report()
    a = render_report_html(rep, photo=photo, camera=cam)
    b = render_report_html(rep, photo=photo, camera=None)

    def vecs(page):
        return np.array(
            [
                [float(x) for x in m]
                for m in re.findall(
                    r'class="resvec [a-z]+" data-id="[^"]*" x1="([-\d.]+)" y1="([-\d.]+)" x2="([-\d.]+)" y2="([-\d.]+)"',
                    page,
                )
            ]
        )

    va, vb = vecs(a), vecs(b)
    assert va.shape == vb.shape and not np.allclose(va, vb)  # barrel distortion shrinks the edges
    assert 'aria-label="radial distortion curve"' in a


def test_minimal_report_without_pictures(tmp_path):
    rep = make_report(n_control=4, n_check=0, verdict="pass")
    for key in ("raster", "scale", "located", "dropped", "homography"):
        rep.pop(key)
    rep["warnings"] = []
    page = render_report_html(rep)
    for sid in SECTIONS:
        assert f'id="{sid}"' in page, sid
    assert 'class="verdict pass"' in page and "No warnings." in page
    assert "no check points" in page and "No rectified image" in page and "No GSD map" in page
    assert page.count('class="resvec') == 4


def test_large_photo_is_reduced(tmp_path, parts):
    """A 40 MP photo and a 40 MP output: the page stays small (everything downsampled).
    How fast it is written is measured in bench/, not asserted here (shared, noisy machines)."""
    cam, T, *_ = parts
    big = np.zeros((5472, 7296, 3), np.uint8)
    big[::64] = 255
    assert downsample(big).shape == (1200, 1600, 3)
    rep = make_report()
    rep["image"].update(width=7296, height=5472)
    write_report_html(tmp_path / "r.html", rep, photo=big, camera=None, rectified=(big, None))
    assert os.path.getsize(tmp_path / "r.html") < 4e6


CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)


@pytest.mark.skipif(CHROMIUM is None, reason="Debian chromium is not installed")
def test_chromium_renders_a_non_blank_page(tmp_path, parts):
    cam, T, photo, grid, rect, gm = parts
    page = write_report_html(tmp_path / "r.html", make_report(), photo=photo, camera=cam, rectified=rect, gsd=gm)
    shot = tmp_path / "shot.png"
    subprocess.run(
        [
            CHROMIUM,
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1200,1800",
            f"--screenshot={shot}",
            f"file://{page}",
        ],
        capture_output=True,
        timeout=120,
        check=False,
    )
    img = cv2.imread(str(shot))
    assert img is not None, "chromium wrote no screenshot"
    assert img.std() > 20  # not a blank page
    fail_red = np.all(np.abs(img.astype(int) - [28, 28, 185]) < 12, axis=2)  # BGR of #b91c1c
    assert fail_red.sum() > 5000  # the FAIL banner is rendered


# ---------------------------------------------------------------------------- survey specifications
def _spec_report(n_check, spec, scale="1:50"):

    pts, cam = spec_scene(n_check)
    return solve_report(solve(pts, cam, (2000, 1500), SolveSettings.from_values(scale=scale, spec=spec)))


def test_html_banner_and_summary_name_the_specification():
    page = render_report_html(_spec_report(6, "eckstein-III"), camera=None)
    banner = re.search(r'<div class="verdict (\w+)" id="verdict">(.*?)</div>', page).groups()
    assert banner[0] == "pass" and "meets Eckstein stage III (deformation-true survey)" in banner[1]
    assert "largest |v|" in banner[1] and "25.00&nbsp;mm" in banner[1]
    assert "<th>Specification</th>" in page and "largest |v| of the check points" in page


def test_html_banner_says_not_verifiable():
    page = render_report_html(_spec_report(2, "din18710-OGL3"), camera=None)
    cls, text = re.search(r'<div class="verdict (\w+)" id="verdict">(.*?)<span>', page).groups()
    assert cls == "unknown" and text.startswith("NOT VERIFIABLE") and "2 check points" in text
    assert "PASS" not in text


def test_mosaic_is_judged_on_the_check_points_of_all_photos():

    settings = SolveSettings.from_values(scale="1:50", spec="custom:20mm:rmse")
    sols = [solve(*spec_scene(2, seed=s), (2000, 1500), settings) for s in (1, 2)]
    assert [s.verdict for s in sols] == ["not verifiable"] * 2  # two check points each ...
    pooled = pooled_judgement(sols)
    assert pooled.n_check == 4 and pooled.verdict == "pass"  # ... four for the facade
    check = np.array([r.residual for s in sols for r in s.results_of("check")])
    assert pooled.value_m == pytest.approx(np.sqrt(np.mean(np.sum(check**2, axis=1))))
