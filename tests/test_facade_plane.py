"""Tests for rectify.spatial.facade_plane: synthetic facades with a known pose and photos of them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rectify.errors import PointsError, RectifyError
from rectify.spatial.facade_plane import (
    HORIZONTAL_COS,
    FacadePlane,
    facade_plane_from_xy,
    fit_facade_plane,
    robust_wall_points,
)
from rectify.synthetic.relief import facade_to_world, relief_scene, world_plane

UP = np.array([0.0, 0.0, 1.0])
EAST = np.array([1.0, 0.0, 0.0])
NORTH = np.array([0.0, 1.0, 0.0])
# A building-wide survey system: total-station coordinates with a false origin.
SITE = np.array([1000.0, 2000.0, 100.0])


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def wall_axes(azimuth_deg, lean_deg=0.0):
    """True (x, y, n) of a facade: x horizontal at ``azimuth_deg`` (clockwise from north),
    y its line of steepest ascent leaning ``lean_deg`` from vertical, n = x × y."""
    a = np.radians(azimuth_deg)
    x = np.array([np.sin(a), np.cos(a), 0.0])
    out = np.cross(x, UP)  # horizontal, perpendicular to x
    t = np.radians(lean_deg)
    y = np.cos(t) * UP + np.sin(t) * out
    return x, y, np.cross(x, y)


def facade_points(x, y, n=12, seed=0, width=20.0, height=12.0):
    rng = np.random.default_rng(seed)
    XY = np.c_[rng.uniform(0, width, n), rng.uniform(0, height, n)]
    origin = SITE + rng.uniform(-50, 50, 3)
    return origin + XY[:, :1] * x + XY[:, 1:] * y, XY


def look_at(centre, target, image_up, f=1500.0, size=(4000, 3000), roll_deg=0.0):
    """Pinhole camera -> function world (N, 3) -> photo pixels (N, 2) (u right, v down)."""
    z = unit(np.asarray(target, float) - centre)
    yd = -unit(image_up - (image_up @ z) * z)  # image down
    xr = np.cross(yd, z)  # image right; (xr, yd, z) right-handed
    r = np.radians(roll_deg)
    xr, yd = np.cos(r) * xr + np.sin(r) * yd, -np.sin(r) * xr + np.cos(r) * yd
    R = np.stack([xr, yd, z])
    cx, cy = (size[0] - 1) / 2, (size[1] - 1) / 2

    def project(P):
        c = (np.asarray(P, float) - centre) @ R.T
        assert (c[:, 2] > 0).all(), "synthetic points behind the camera"
        return np.c_[f * c[:, 0] / c[:, 2] + cx, f * c[:, 1] / c[:, 2] + cy]

    return project


def photo_from_side(P, normal, side=+1, distance=25.0, offset=(0.0, 0.0, 0.0)):
    """Photo pixels of P taken from the side ``side * normal`` of the facade, upright."""
    centre_pts = P.mean(axis=0)
    cam = centre_pts + side * distance * normal + np.asarray(offset)
    return look_at(cam, centre_pts, UP)(P), cam


def close(a, b, tol=1e-9):
    np.testing.assert_allclose(a, b, rtol=0, atol=tol)


# --------------------------------------------------------------------- vertical walls


@pytest.mark.parametrize("azimuth", [0.0, 30.0, 90.0, 135.0, 180.0, 251.3, 359.0])
def test_vertical_wall_photographed_from_outside(azimuth):
    x, y, n = wall_axes(azimuth)
    P, XY = facade_points(x, y, seed=int(azimuth))
    uv, cam = photo_from_side(P, n, +1)
    plane = fit_facade_plane(P, uv)
    close(plane.x_axis, x)
    close(plane.y_axis, UP)
    close(plane.normal, n)
    got, d = plane.to_plane(P)
    close(got, XY - XY.min(axis=0))  # rigid motion: the origin moves to (min X, min Y)
    close(d, 0.0)
    assert plane.rms_m < 1e-9 and plane.max_abs_m < 1e-9 and plane.n_points == len(P)
    assert (plane.normal @ (cam - plane.origin)) > 0, "normal points towards the viewer"
    assert plane.inclination_deg == pytest.approx(90.0, abs=1e-7)


@pytest.mark.parametrize("azimuth", [0.0, 77.0, 200.0])
def test_vertical_wall_photographed_from_inside_is_not_mirrored(azimuth):
    x, y, n = wall_axes(azimuth)
    P, XY = facade_points(x, y, seed=3)
    uv, cam = photo_from_side(P, n, -1)
    plane = fit_facade_plane(P, uv)
    close(plane.x_axis, -x)  # as seen from the camera's side, X runs the other way
    close(plane.normal, -n)
    got, _ = plane.to_plane(P)
    close(got, np.c_[XY[:, 0].max() - XY[:, 0], XY[:, 1] - XY[:, 1].min()])
    assert (plane.normal @ (cam - plane.origin)) > 0


@pytest.mark.parametrize("side", [+1, -1])
@pytest.mark.parametrize("roll", [0.0, 90.0, -90.0, 180.0])
def test_x_runs_left_to_right_in_the_photo(side, roll):
    """On a horizontal row of points X increases with u, whichever side and camera roll."""
    x, y, n = wall_axes(40.0)
    XY = np.array([[0, 2], [3, 2], [7, 2], [12, 2], [16, 2], [2, 9], [10, 8]], float)
    P = SITE + XY[:, :1] * x + XY[:, 1:] * y
    centre = P.mean(axis=0)
    # Oblique, close camera: strong perspective.
    cam = centre + side * 9.0 * n + 6.0 * x + 1.5 * UP
    uv = look_at(cam, centre, UP, roll_deg=roll)(P)
    plane = fit_facade_plane(P, uv)
    X = plane.to_plane(P)[0][:5, 0]
    if roll == 0.0:
        order = np.argsort(uv[:5, 0])  # left to right in the photo
        assert (np.diff(X[order]) > 0).all()
    # rolling the camera never mirrors: the same axes for every roll
    ref = fit_facade_plane(P, look_at(cam, centre, UP)(P))
    close(plane.x_axis, ref.x_axis)
    assert np.sign(plane.x_axis @ x) == side


def test_without_photo_x_points_east_and_order_does_not_matter():
    for azimuth in (10.0, 100.0, 170.0, 190.0, 280.0, 350.0):
        x, y, n = wall_axes(azimuth)
        P, _ = facade_points(x, y, seed=5)
        plane = fit_facade_plane(P)
        assert plane.x_axis @ EAST > 0
        again = fit_facade_plane(P[::-1])
        close(again.x_axis, plane.x_axis)
        close(again.origin, plane.origin)
    x, y, n = wall_axes(180.0)  # runs exactly north-south: X points north
    P, _ = facade_points(x, y, seed=6)
    plane = fit_facade_plane(P)
    close(plane.x_axis, NORTH)


def test_near_vertical_wall_keeps_y_in_the_fitted_plane():
    x, y, n = wall_axes(60.0, lean_deg=1.0)
    P, XY = facade_points(x, y, seed=8)
    uv, _ = photo_from_side(P, n)
    plane = fit_facade_plane(P, uv)
    close(plane.y_axis, y)  # up projected into the leaning plane, not (0, 0, 1)
    assert abs(plane.x_axis @ UP) < 1e-12
    close(plane.to_plane(P)[0], XY - XY.min(axis=0))


# --------------------------------------------------------------- tilted planes, roofs


@pytest.mark.parametrize("lean", [-30.0, 20.0, 45.0, 70.0, 75.0])
def test_tilted_plane_y_runs_up_the_steepest_line(lean):
    x, y, n = wall_axes(123.0, lean_deg=lean)
    assert abs(n @ UP) < HORIZONTAL_COS
    P, XY = facade_points(x, y, seed=11)
    uv, _ = photo_from_side(P, n)
    plane = fit_facade_plane(P, uv)
    close(plane.x_axis, x)
    close(plane.y_axis, y)
    assert abs(plane.x_axis @ UP) < 1e-12, "X is horizontal"
    close(plane.to_plane(P)[0], XY - XY.min(axis=0))
    assert plane.inclination_deg == pytest.approx(90.0 - abs(lean), abs=1e-7)


def test_roof_seen_from_above_uses_east_and_north():
    tilt = np.radians(8.0)  # slopes gently up to the east: the steepest
    x, y = np.array([np.cos(tilt), 0.0, np.sin(tilt)]), NORTH  # line is not Y here
    assert abs(np.cross(x, y) @ UP) > HORIZONTAL_COS
    P, XY = facade_points(x, y, seed=12)
    n = np.cross(x, y)
    centre = P.mean(axis=0)
    uv = look_at(centre + 40 * UP, centre, NORTH)(P)  # drone looking down, north up in the photo
    plane = fit_facade_plane(P, uv)
    close(plane.x_axis, x)
    close(plane.y_axis, NORTH)
    close(plane.normal, n)
    close(plane.to_plane(P)[0], XY - XY.min(axis=0))
    # the same roof seen from below (a ceiling) is not mirrored either: X flips, Y stays north
    below = fit_facade_plane(P, look_at(centre - 10 * UP, centre, NORTH)(P))
    close(below.x_axis, -x)
    close(below.y_axis, NORTH)
    assert below.normal @ UP < 0
    assert fit_facade_plane(P).x_axis @ EAST > 0


def test_roof_with_skew_slope_projects_east():
    """Roof normal not in a cardinal plane: X is East projected, Y at right angles, north."""
    n = unit([0.12, -0.09, 1.0])
    assert abs(n @ UP) > HORIZONTAL_COS
    x = unit(EAST - (EAST @ n) * n)
    y = np.cross(n, x)
    assert y @ NORTH > 0
    P, XY = facade_points(x, y, seed=13)
    plane = fit_facade_plane(P)
    close(plane.x_axis, x)
    close(plane.y_axis, y)
    close(plane.normal, n)
    close(plane.to_plane(P)[0], XY - XY.min(axis=0))


# ------------------------------------------------------------ out-of-plane distances


def test_known_offsets_from_the_plane_are_recovered():
    x, y, n = wall_axes(210.0)
    P, XY = facade_points(x, y, n=15, seed=21)
    rng = np.random.default_rng(2)
    d = rng.normal(0, 0.02, len(P))
    # Remove the part of d that a plane could absorb (span of 1, X, Y): the
    # least-squares plane is then exactly the true one and d is the residual.
    A = np.c_[np.ones(len(P)), XY]
    d -= A @ np.linalg.lstsq(A, d, rcond=None)[0]
    uv, _ = photo_from_side(P, n)
    plane = fit_facade_plane(P + d[:, None] * n, uv)
    close(plane.normal, n)
    got_xy, got_d = plane.to_plane(P + d[:, None] * n)
    close(got_d, d)
    close(got_xy, XY - XY.min(axis=0))
    assert plane.rms_m == pytest.approx(np.sqrt(np.mean(d**2)), rel=1e-9)
    assert plane.max_abs_m == pytest.approx(np.abs(d).max(), rel=1e-9)
    # and to_world puts them back where they were
    close(plane.to_world(got_xy, got_d), P + d[:, None] * n)


def test_utm_sized_coordinates():
    x, y, n = wall_axes(33.0)
    P, XY = facade_points(x, y, seed=4)
    P = P + np.array([512_345.0, 5_123_456.0, 300.0])
    plane = fit_facade_plane(P, photo_from_side(P, n)[0])
    close(plane.to_plane(P)[0], XY - XY.min(axis=0), tol=1e-7)


# ---------------------------------------------------------------- degenerate input


@pytest.mark.parametrize(
    "ENH, match",
    [
        (np.zeros((2, 3)), "at least 3"),
        (np.c_[np.arange(5.0), 2 * np.arange(5.0), np.full(5, 3.0)], "collinear"),
        (np.ones((4, 3)), "collinear"),
        (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 1]]), "NaN"),
        (np.zeros((4, 2)), "shape"),
        (np.random.default_rng(1).normal(size=(30, 3)), "do not lie on a plane"),
    ],
)
def test_degenerate_points_are_refused(ENH, match):
    with pytest.raises(PointsError, match=match) as info:
        fit_facade_plane(ENH, ids=[f"q{i}" for i in range(len(ENH))] if len(ENH) == 5 else None, source="wall.csv")
    assert isinstance(info.value, RectifyError) and "wall.csv" in str(info.value)
    if "collinear" in match and len(ENH) == 5:
        assert "q0" in str(info.value) and "q4" in str(info.value)


def test_bad_photo_positions_are_refused():
    x, y, n = wall_axes(0.0)
    P, _ = facade_points(x, y, n=5)
    with pytest.raises(PointsError, match="collinear"):
        fit_facade_plane(P, np.c_[np.arange(5.0), np.arange(5.0)])
    with pytest.raises(PointsError, match="4 photo positions for 5"):
        fit_facade_plane(P, np.zeros((4, 2)))


# -------------------------------------------------------------- round trips, dicts


@st.composite
def planes(draw):
    azimuth = draw(st.floats(0, 360))
    lean = draw(st.floats(-89, 89))
    x, y, n = wall_axes(azimuth, lean)
    origin = np.array([draw(st.floats(-1e4, 1e4)) for _ in range(3)])
    return FacadePlane(origin, x, y, n)


@settings(max_examples=60, deadline=None)
@given(planes(), st.lists(st.tuples(st.floats(-500, 500), st.floats(-500, 500)), min_size=1, max_size=20))
def test_to_world_to_plane_round_trip(plane, xy):
    XY = np.array(xy, float)
    P = plane.to_world(XY)
    back, d = plane.to_plane(P)
    close(back, XY, tol=1e-8)
    close(d, 0.0, tol=1e-8)
    close(plane.to_world(back), P, tol=1e-8)


def test_to_dict_from_dict_round_trip():
    x, y, n = wall_axes(47.0, 3.0)
    P, _ = facade_points(x, y, seed=9)
    plane = fit_facade_plane(P + np.random.default_rng(0).normal(0, 0.003, P.shape))
    d = plane.to_dict()
    assert set(d) >= {"origin", "x_axis", "y_axis", "normal", "rms_m", "max_abs_m"}
    assert all(isinstance(d[k], list) and len(d[k]) == 3 for k in ("origin", "x_axis", "y_axis", "normal"))
    assert FacadePlane.from_dict(d) == plane
    hash(plane)
    with pytest.raises(PointsError, match="unknown key"):
        FacadePlane.from_dict({**d, "nromal": [0, 0, 1]}, source="project.toml")
    with pytest.raises(PointsError, match="orthonormal"):
        FacadePlane.from_dict({**d, "normal": [0.0, 0.0, 1.0]})
    with pytest.raises(PointsError, match="missing"):
        FacadePlane.from_dict({k: v for k, v in d.items() if k != "origin"})


def test_plane_arrays_are_read_only_copies():
    x, y, n = wall_axes(0.0)
    origin = np.zeros(3)
    plane = FacadePlane(origin, x, y, n)
    origin[0] = 5.0
    assert plane.origin[0] == 0.0
    with pytest.raises(ValueError):
        plane.origin[0] = 1.0


def test_plane_from_xy_recovers_the_fitted_plane_and_flags_misfits():
    x, y, n = wall_axes(300.0, 2.0)
    P, _ = facade_points(x, y, seed=14)
    P = P + np.random.default_rng(3).normal(0, 0.005, P.shape)
    ref = fit_facade_plane(P)
    XY, d = ref.to_plane(P)
    got, misfit = facade_plane_from_xy(P, XY)
    close(misfit, 0.0, tol=1e-9)
    for k in ("origin", "x_axis", "y_axis", "normal"):
        close(getattr(got, k), getattr(ref, k), tol=1e-9)
    assert got.rms_m == pytest.approx(ref.rms_m, rel=1e-9)
    bad = XY.copy()
    bad[4] += [0.0, 0.05]  # one X, Y edited by 5 cm
    _, misfit = facade_plane_from_xy(P, bad)
    assert int(np.argmax(misfit)) == 4 and misfit[4] > 0.03
    with pytest.raises(PointsError, match="collinear"):
        facade_plane_from_xy(P[:4], np.c_[np.arange(4.0), np.zeros(4)])


def _relief_enh(noise_m=0.001, seed=0):
    """ids and (N, 3) E, N, H of the relief scene's targets: 10 on the wall, 4 on balcony fronts
    0.5 and 1.0 m proud, with survey noise."""
    scene = relief_scene()
    ids = list(scene.targets)
    ENH = facade_to_world(scene.target_xyz(ids), world_plane(30.0))
    return ids, ENH + np.random.default_rng(seed).normal(0, noise_m, ENH.shape)


def test_robust_fit_keeps_the_wall_plane_that_least_squares_tilts():
    ids, ENH = _relief_enh()
    wall = np.array([i.startswith("W") for i in ids])
    keep = robust_wall_points(ENH)
    assert keep.tolist() == wall.tolist()  # the balcony fronts are outside the band
    robust = fit_facade_plane(ENH[keep])
    d_wall = robust.to_plane(ENH[wall])[1]
    assert np.abs(d_wall).max() < 0.004  # wall points within a few mm (1 mm survey noise)
    plain = fit_facade_plane(ENH)  # least squares to all control: pulled by the balconies
    assert np.abs(plain.to_plane(ENH[wall])[1]).max() > 0.1
    truth = fit_facade_plane(ENH[wall])
    assert robust == truth  # bit for bit the plane of the wall points


def test_robust_fit_keeps_every_point_of_a_flat_wall_and_few_points():
    ids, ENH = _relief_enh(noise_m=0.003, seed=2)
    wall = ENH[[i.startswith("W") for i in ids]]
    assert robust_wall_points(wall).all()
    assert robust_wall_points(ENH[:4]).all()  # no redundancy: nothing to tell


def test_from_dict_reads_a_report_plane_with_defined_by_and_method():
    ids, ENH = _relief_enh()
    plane = fit_facade_plane(ENH[:10])
    d = {**plane.to_dict(), "defined_by": ids[:10], "method": "robust fit"}
    assert FacadePlane.from_dict(d) == plane


@settings(max_examples=40, deadline=None)
@given(
    azimuth=st.floats(0, 359),
    tilt=st.floats(-0.2, 0.2),
    depths=st.lists(st.floats(-1.5, 1.5), min_size=2, max_size=6),
)
def test_plane_from_xy_is_exact_with_points_off_the_plane(azimuth, tilt, depths):
    """X, Y that are the projections of balcony points (off the plane) recover the plane
    exactly: the orthogonal-Procrustes shortcut alone tilts it towards them."""
    wp = world_plane(azimuth)
    n = np.asarray(wp.normal, float)
    x = np.asarray(wp.x_axis, float)
    y = np.cos(tilt) * np.asarray(wp.y_axis, float) + np.sin(tilt) * n  # a leaning wall
    n = np.cross(x, y)
    rng = np.random.default_rng(len(depths))
    XY = np.r_[[[0, 0], [12, 0], [12, 9], [0, 9]], rng.uniform(0, 10, (len(depths), 2))]
    Z = np.r_[np.zeros(4), depths]
    ENH = np.asarray(wp.origin) + XY[:, :1] * x + XY[:, 1:] * y + Z[:, None] * n
    fit = np.r_[np.ones(4, bool), np.zeros(len(depths), bool)]
    plane, misfit = facade_plane_from_xy(ENH, XY, fit)
    assert misfit.max() < 1e-9
    assert abs(abs(float(plane.normal @ n)) - 1.0) < 1e-12
    assert np.allclose(plane.to_plane(ENH)[1], Z, atol=1e-9)
