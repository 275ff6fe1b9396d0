"""Tests for rectify.camera: forward model against OpenCV, inverse to convergence, folds.

References are independent of the code under test: cv2.projectPoints for the forward
model, cv2.undistortPoints (converged) for the inverse, and numeric derivatives for
the fold radius.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from rectify.camera import BrownCamera
from rectify.errors import CameraError, PointsError

# strong barrel that stays monotonic: g'(r) = 1 - 0.9 r² + 0.5 r⁴ > 0 for all r
STRONG = BrownCamera(4000, 3000, 3000.0, 3000.0, 1999.5, 1499.5, k1=-0.3, k2=0.1, p1=4e-4, p2=-3e-4, name="strong")
# Table 1 of the method paper, typed in here independently of rectify.formats.camera_files
PENTAX = BrownCamera(
    4288,
    2848,
    2860.0,
    2860.0,
    1944.79,
    1325.43,
    k1=-0.095007,
    k2=0.119014,
    k3=-0.250438,
    p1=0.000683,
    p2=0.000335,
    name="pentax-kx",
)
XIAOMI = BrownCamera(
    3840,
    2160,
    2532.0,
    2532.0,
    2004.76,
    1482.53,
    k1=0.120684,
    k2=-0.188559,
    k3=0.009318,
    p1=-0.000698,
    p2=0.001328,
    name="xiaomi-mi-4k",
)
HUAWEI = BrownCamera(
    7296,
    5472,
    9700.0,
    9700.0,
    3797.32,
    2783.57,
    k1=0.139159,
    k2=-0.722893,
    k3=-1.369630,
    p1=-0.000434,
    p2=0.001312,
    name="huawei-p20-pro",
)
CANON = BrownCamera(
    3872,
    2592,
    2831.0,
    2831.0,
    1938.57,
    1329.66,
    k1=-0.092700,
    k2=0.069329,
    k3=-0.026744,
    p1=0.000487,
    p2=0.000146,
    name="canon-eos-100d",
)


def frame_grid(cam: BrownCamera, n: int = 161) -> np.ndarray:
    """(N, 2) photo pixels on a grid over the whole frame, edges and corners included."""
    nv = max(3, round(n * cam.height / cam.width))
    uu, vv = np.meshgrid(np.linspace(0, cam.width - 1, n), np.linspace(0, cam.height - 1, nv))
    return np.stack([uu.ravel(), vv.ravel()], axis=1)


def g_radial(cam: BrownCamera, r):
    s = np.asarray(r) ** 2
    return r * (1 + cam.k1 * s + cam.k2 * s**2 + cam.k3 * s**3 + cam.k4 * s**4)


def opencv_project(cam: BrownCamera, xy: np.ndarray) -> np.ndarray:
    obj = np.column_stack([xy, np.ones(len(xy))])
    img, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), cam.K, cam.dist_opencv)
    return img.reshape(-1, 2)


# ---------------------------------------------------------------------------- forward model
@pytest.mark.parametrize("cam", [STRONG, PENTAX, XIAOMI, HUAWEI, CANON], ids=lambda c: c.name)
def test_distort_matches_opencv_project_points(cam):
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.8, 0.8, size=(2000, 2))
    ours = cam.distort(xy * [cam.fx, cam.fy] + [cam.cx, cam.cy])
    assert np.abs(ours - opencv_project(cam, xy)).max() < 1e-9


def test_distort_keeps_leading_shape_and_identity_without_distortion():
    cam = BrownCamera.uncalibrated(640, 480)
    grid = np.random.default_rng(2).uniform(0, 600, size=(4, 5, 2))
    assert cam.distort(grid).shape == (4, 5, 2)
    assert np.array_equal(cam.distort(grid), grid)
    assert np.allclose(cam.undistort(grid), grid, atol=0)


def test_skew_enters_as_in_metashape_b2():
    cam = BrownCamera(1000, 800, 900.0, 880.0, 500.0, 400.0, k1=0.05, skew=3.0)
    x, y = 0.2, -0.1
    s = x * x + y * y
    xd, yd = x * (1 + 0.05 * s), y * (1 + 0.05 * s)
    uv_u = [[900 * x + 3 * y + 500, 880 * y + 400]]
    assert np.allclose(cam.distort(uv_u), [[900 * xd + 3 * yd + 500, 880 * yd + 400]], atol=1e-12)


# ---------------------------------------------------------------------------- inverse model
def test_undistort_round_trip_over_whole_frame_strong_distortion():
    grid = frame_grid(STRONG, 321)
    und = STRONG.undistort(grid)
    err = np.hypot(*(STRONG.distort(und) - grid).T)
    assert err.max() < 1e-6  # the spec asks < 0.01 px; the solver gets ~1e-12
    # and against ground truth: undistorted points -> distort -> undistort recovers them
    rng = np.random.default_rng(3)
    truth = rng.uniform([-300, -300], [4300, 3300], size=(5000, 2))
    back = STRONG.undistort(STRONG.distort(truth))
    assert np.abs(back - truth).max() < 1e-6


def test_undistort_xiaomi_whole_frame_except_folded_top_left_corner():
    grid = frame_grid(XIAOMI, 385)
    ok = XIAOMI.valid_distorted(grid)
    # the fitted polynomial folds 2479 px from the principal point; the top-left corner is 2493 px away
    assert not ok[0] and ok.mean() > 0.999
    assert grid[~ok, 0].max() < 60 and grid[~ok, 1].max() < 60
    und = XIAOMI.undistort(grid[ok])
    assert np.hypot(*(XIAOMI.distort(und) - grid[ok]).T).max() < 1e-6
    assert "less than 0.1 %" in XIAOMI.coverage_warning()


def test_agrees_with_converged_opencv_and_beats_its_default_five_iterations():
    grid = frame_grid(STRONG, 201)
    ours = STRONG.undistort(grid)
    src = grid.reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 1000, 1e-15)
    cv_conv = cv2.undistortPoints(src, STRONG.K, STRONG.dist_opencv, None, None, STRONG.K, crit).reshape(-1, 2)
    cv_default = cv2.undistortPoints(src, STRONG.K, STRONG.dist_opencv, None, None, STRONG.K).reshape(-1, 2)
    assert np.abs(ours - cv_conv).max() < 1e-6
    err_ours = np.hypot(*(STRONG.distort(ours) - grid).T)
    err_default = np.hypot(*(STRONG.distort(cv_default) - grid).T)
    corners = [0, 200, len(grid) - 201, len(grid) - 1]
    assert err_default[corners].min() > 0.1  # measured ~0.25 px at the corners
    assert err_default.max() > 1e4 * err_ours.max()


def test_opencv_fixed_point_is_far_off_near_a_fold():
    # Xiaomi: OpenCV's fixed-point iteration converges slowly where g'(r) -> 0
    grid = frame_grid(XIAOMI, 161)
    grid = grid[XIAOMI.valid_distorted(grid)]
    ours = XIAOMI.undistort(grid)
    cv_default = cv2.undistortPoints(
        grid.reshape(-1, 1, 2), XIAOMI.K, XIAOMI.dist_opencv, None, None, XIAOMI.K
    ).reshape(-1, 2)
    assert np.hypot(*(XIAOMI.distort(ours) - grid).T).max() < 1e-6
    assert np.hypot(*(XIAOMI.distort(cv_default) - grid).T).max() > 1.0  # measured ~14 px


def test_undistort_refuses_nan_with_points_error():
    with pytest.raises(PointsError, match="'B'"):
        STRONG.undistort([[10.0, 10.0], [np.nan, 3.0]], ids=["A", "B"])
    with pytest.raises(PointsError, match="shape"):
        STRONG.undistort(np.zeros((3, 3)))


# ---------------------------------------------------------------------------- folding
def test_pentax_invertible_radius_is_where_g_prime_vanishes():
    r = PENTAX.invertible_radius
    assert r == pytest.approx(0.94054, abs=1e-4)
    h = 1e-6
    dg = lambda t: (g_radial(PENTAX, t + h) - g_radial(PENTAX, t - h)) / (2 * h)  # noqa: E731
    assert abs(dg(r)) < 1e-8
    assert dg(r - 0.01) > 0 > dg(r + 0.01)
    assert np.all(dg(np.linspace(0, r - 1e-3, 500)) > 0)  # first root: monotonic before it
    assert PENTAX.distorted_limit == pytest.approx(g_radial(PENTAX, r)) == pytest.approx(0.786, abs=1e-3)
    assert r * PENTAX.fx == pytest.approx(2689.9, abs=0.1)


def test_monotonic_lens_has_infinite_radius():
    assert math.isinf(STRONG.invertible_radius) and math.isinf(STRONG.distorted_limit)
    assert math.isinf(BrownCamera.uncalibrated(100, 80).invertible_radius)
    assert STRONG.coverage_warning() is None and CANON.coverage_warning() is None


def test_pentax_corners_refused_naming_the_points():
    pts = [[0.0, 0.0], [2000.0, 1300.0], [4287.0, 2847.0]]
    with pytest.raises(CameraError) as exc:
        PENTAX.undistort(pts, ids=["TL", "C", "BR"])
    msg = str(exc.value)
    assert "'TL'" in msg and "'BR'" in msg and "'C'" not in msg
    assert "remove" in msg.lower() and "covers the frame corners" in msg
    with pytest.raises(CameraError, match="#0"):
        PENTAX.undistort(pts)
    assert PENTAX.valid_distorted(pts).tolist() == [False, True, False]
    assert PENTAX.undistort(pts[1:2]).shape == (1, 2)


def test_pentax_coverage_warning_and_valid_undistorted():
    msg = PENTAX.coverage_warning()
    assert msg is not None and "pentax-kx" in msg and "folds" in msg and "masked" in msg
    assert "2248 px" in msg
    r = PENTAX.invertible_radius
    uv_u = [[PENTAX.cx + 0.9 * r * PENTAX.fx, PENTAX.cy], [PENTAX.cx + 1.01 * r * PENTAX.fx, PENTAX.cy]]
    assert PENTAX.valid_undistorted(uv_u).tolist() == [True, False]


def test_pentax_points_close_to_the_fold_are_recovered_on_the_right_branch():
    r = 0.97 * PENTAX.invertible_radius
    ang = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    truth = np.column_stack([PENTAX.cx + r * PENTAX.fx * np.cos(ang), PENTAX.cy + r * PENTAX.fy * np.sin(ang)])
    photo = PENTAX.distort(truth)
    assert PENTAX.valid_distorted(photo).all()
    assert np.abs(PENTAX.undistort(photo) - truth).max() < 1e-6


def test_pincushion_fold_beyond_frame_is_found():
    # g'(s) = 1 + 3*0.1 s - 5*0.5 s² has its first root at s = (0.3 + sqrt(0.09 + 10)) / 5
    cam = BrownCamera(1000, 1000, 1000.0, 1000.0, 499.5, 499.5, k1=0.1, k2=-0.5)
    s = (0.3 + math.sqrt(0.09 + 10.0)) / 5.0
    assert cam.invertible_radius == pytest.approx(math.sqrt(s), rel=1e-12)


def test_tangential_fold_is_masked_even_without_radial_fold():
    # only p1: det J = (1 + 2 p1 y)(1 + 6 p1 y) - 4 p1² x² < 0 for |x| > 1 / (2 p1) on y = 0
    cam = BrownCamera(1000, 1000, 1000.0, 1000.0, 499.5, 499.5, p1=0.3)
    assert math.isinf(cam.invertible_radius)
    uv_u = [[499.5 + 2.0 * 1000, 499.5], [499.5 + 0.5 * 1000, 499.5], [499.5 - 1.6 * 1000, 499.5]]
    assert cam.valid_undistorted(uv_u).tolist() == [False, True, True]


# ---------------------------------------------------------------------------- resize
def test_fit_to_image_scales_about_pixel_corners():
    cam = BrownCamera(
        4000,
        3000,
        3200.0,
        3190.0,
        2010.3,
        1488.8,
        k1=-0.12,
        k2=0.05,
        p1=3e-4,
        p2=-2e-4,
        skew=1.5,
        name="big",
        pixel_size_mm=0.004,
    )
    small = cam.fit_to_image(2000, 1500)
    rng = np.random.default_rng(4)
    scene = np.column_stack([rng.uniform(-0.5, 0.5, (500, 2)), np.ones(500)]) * rng.uniform(2, 30, (500, 1))
    xy = scene[:, :2] / scene[:, 2:]
    u_big = cam.distort((cam.K @ np.column_stack([xy, np.ones(500)]).T).T[:, :2])
    u_small = small.distort((small.K @ np.column_stack([xy, np.ones(500)]).T).T[:, :2])
    assert np.abs(u_small - ((u_big + 0.5) / 2 - 0.5)).max() < 1e-9
    assert small.pixel_size_mm == pytest.approx(0.008)
    assert cam.fit_to_image(4000, 3000) is cam


def test_fit_to_image_refuses_other_aspect_ratio():
    with pytest.raises(CameraError, match="2000x1000.*4000x3000"):
        STRONG.fit_to_image(2000, 1000)
    with pytest.raises(CameraError, match="rotated"):
        STRONG.fit_to_image(3000, 4000)
    assert PENTAX.fit_to_image(1024, 680).width == 1024  # 680.1 rounded by the resizer


# ---------------------------------------------------------------------------- property
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    k1=st.floats(-0.4, 0.4),
    k2=st.floats(-0.4, 0.4),
    k3=st.floats(-0.4, 0.4),
    k4=st.floats(-0.1, 0.1),
    p1=st.floats(-2e-3, 2e-3),
    p2=st.floats(-2e-3, 2e-3),
    skew=st.floats(-3, 3),
    f=st.floats(400, 6000),
    aspect=st.floats(0.98, 1.02),
    x=st.floats(-1.0, 1.0),
    y=st.floats(-0.8, 0.8),
)
def test_property_round_trip_inside_valid_region(k1, k2, k3, k4, p1, p2, skew, f, aspect, x, y):
    cam = BrownCamera(4000, 3000, f, f * aspect, 2003.0, 1497.0, k1=k1, k2=k2, k3=k3, k4=k4, p1=p1, p2=p2, skew=skew)
    uv_u = np.array([[cam.fx * x + skew * y + cam.cx, cam.fy * y + cam.cy]])
    assume(cam.valid_undistorted(uv_u)[0])
    uv = cam.distort(uv_u)
    assume(cam.valid_distorted(uv)[0])
    back = cam.undistort(uv)
    assert np.abs(back - uv_u).max() < 1e-6


# ---------------------------------------------------------------------------- value object
def test_opencv_view_and_flags():
    assert np.array_equal(STRONG.K, [[3000, 0, 1999.5], [0, 3000, 1499.5], [0, 0, 1]])
    assert STRONG.dist_opencv.tolist() == [-0.3, 0.1, 4e-4, -3e-4, 0.0]
    assert STRONG.has_distortion and not BrownCamera.uncalibrated(10, 8).has_distortion
    with pytest.raises(CameraError, match="k4"):
        BrownCamera(10, 8, 10.0, 10.0, 4.5, 3.5, k4=0.01).dist_opencv
    with pytest.raises(CameraError, match="skew"):
        BrownCamera(10, 8, 10.0, 10.0, 4.5, 3.5, skew=0.5).dist_opencv


def test_uncalibrated():
    cam = BrownCamera.uncalibrated(868, 600)
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.calibrated) == (868.0, 868.0, 433.5, 299.5, False)


@pytest.mark.parametrize(
    "kwargs, key",
    [
        (dict(fx=0.0), "fx"),
        (dict(cy=float("nan")), "cy"),
        (dict(width=0), "width"),
        (dict(height=10.5), "height"),
        (dict(k2=float("inf")), "k2"),
        (dict(pixel_size_mm=-1.0), "pixel_size_mm"),
    ],
)
def test_constructor_rejects_bad_values(kwargs, key):
    base = dict(width=100, height=80, fx=100.0, fy=100.0, cx=49.5, cy=39.5)
    with pytest.raises(CameraError, match=key):
        BrownCamera(**{**base, **kwargs})


def test_dict_round_trip_and_strict_keys():
    cam = BrownCamera(
        4000,
        3000,
        3200.1,
        3190.2,
        2010.3,
        1488.8,
        k1=-0.12,
        k2=0.05,
        k3=0.01,
        k4=-0.002,
        p1=3e-4,
        p2=-2e-4,
        skew=1.5,
        name="x",
        pixel_size_mm=0.004,
        focal_mm=12.0,
    )
    d = cam.to_dict()
    assert d["format"] == "rectify-camera" and d["version"] == 1
    assert BrownCamera.from_dict(d) == cam
    with pytest.raises(CameraError, match="'colour'"):
        BrownCamera.from_dict({**d, "colour": 1})
    for key, bad in [
        ("fx", "3200"),
        ("width", 4000.0),
        ("calibrated", "yes"),
        ("name", 3),
        ("k1", True),
        ("focal_mm", "12"),
    ]:
        with pytest.raises(CameraError, match=f"'{key}'"):
            BrownCamera.from_dict({**d, key: bad}, source="cam.json")
    with pytest.raises(CameraError, match="cam.json.*'fy'"):
        BrownCamera.from_dict({k: v for k, v in d.items() if k != "fy"}, source="cam.json")
    with pytest.raises(CameraError, match="version"):
        BrownCamera.from_dict({**d, "version": 2})


def test_radial_curve():
    r, dr = STRONG.radial_curve(50)
    assert r.shape == dr.shape == (50,) and r[0] == 0 and np.all(np.diff(r) > 0)
    # ends at the undistorted radius of the farthest corner
    corner_rd = math.hypot(1999.5, 1499.5) / 3000.0
    assert g_radial(STRONG, r[-1] / 3000.0) == pytest.approx(corner_rd, rel=1e-9)
    t = r[20] / 3000.0
    assert dr[20] == pytest.approx(3000.0 * t * (-0.3 * t**2 + 0.1 * t**4))
    r_p, _ = PENTAX.radial_curve()
    assert r_p[-1] >= PENTAX.invertible_radius * PENTAX.fx  # shows the fold


@pytest.mark.parametrize(
    "kwargs, fragments",
    [
        (dict(fx=1e-300), ["fx", "1e-300", "at least 1 px"]),
        (dict(fy=5e-324), ["fy", "at least 1 px"]),
        (dict(width=4000, height=3000, fx=18.0), ["fx", "at least 40 px", "in mm"]),
        (dict(cx=1e6), ["cx", "outside the 100 px frame"]),
        (dict(cy=-200.0), ["cy", "outside the 80 px frame"]),
        (dict(pixel_size_mm=1e-300), ["pixel_size_mm", "below"]),
        (dict(focal_mm=1e-9), ["focal_mm", "below"]),
    ],
)
def test_constructor_rejects_absurd_optics(kwargs, fragments):
    base = dict(width=100, height=80, fx=100.0, fy=100.0, cx=49.5, cy=39.5, name="lens")
    with pytest.raises(CameraError) as err:
        BrownCamera(**{**base, **kwargs})
    for fragment in fragments:
        assert fragment in str(err.value), (fragment, str(err.value))


def test_source_is_for_messages_only():
    a = BrownCamera(100, 80, 100.0, 100.0, 49.5, 39.5, name="lens", source="/cams/lens.json")
    b = BrownCamera(100, 80, 100.0, 100.0, 49.5, 39.5, name="lens")
    assert a == b and "source" not in a.to_dict()
    assert BrownCamera.from_dict(a.to_dict()) == a
    assert a.fit_to_image(50, 40).source == "/cams/lens.json"
    with pytest.raises(CameraError) as err:
        a.fit_to_image(80, 80, photo="/photos/square.jpg")
    msg = str(err.value)
    assert "/photos/square.jpg" in msg and "'lens' (read from /cams/lens.json)" in msg and "100x80" in msg
