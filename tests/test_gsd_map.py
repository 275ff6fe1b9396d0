"""rectify.gsd_map: effective photo resolution over the facade, against exact answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from affine import Affine

from rectify.camera import BrownCamera
from rectify.errors import SettingsError
from rectify.grid import OutputGrid
from rectify.gsd_map import chain_jacobian, gsd_at, gsd_map, photo_jacobian
from rectify.homography import ProjectiveTransform
from rectify.surface import PlaneSurface

W, H, F = 800, 600, 1000.0


def frontal(d: float, X0: float = 2.0, Y0: float = 1.5, f: float = F):
    """A pinhole camera at (X0, Y0, d) looking square at the facade, image up = facade up.

    u = cx + f (X - X0) / d, v = cy - f (Y - Y0) / d, so H: px -> m is affine, written by hand.
    """
    cam = BrownCamera(width=W, height=H, fx=f, fy=f, cx=(W - 1) / 2, cy=(H - 1) / 2, name="frontal")
    s = d / f
    Hm = np.array([[s, 0, X0 - s * cam.cx], [0, -s, Y0 + s * cam.cy], [0, 0, 1]])
    return cam, ProjectiveTransform(Hm)


def oblique(yaw_deg=40.0, distortion=True):
    """A yawed camera with Brown distortion: H built from K [r1 r2 t] (independent of rectify)."""
    kw = dict(k1=-0.18, k2=0.05, p1=4e-4, p2=-3e-4) if distortion else {}
    cam = BrownCamera(width=W, height=H, fx=F, fy=F * 1.01, cx=410.0, cy=290.0, name="oblique", **kw)
    a = math.radians(yaw_deg)
    target = np.array([3.0, 2.0, 0.0])
    view = np.array([math.sin(a), 0.05, -math.cos(a)])
    view /= np.linalg.norm(view)
    C = target - 8.0 * view
    z = view
    x = np.cross(z, [0, 1, 0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    K = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]])
    Hm2px = K @ np.column_stack([R[:, 0], R[:, 1], -R @ C])
    Hpx2m = np.linalg.inv(Hm2px)
    return cam, ProjectiveTransform(Hpx2m / Hpx2m[2, 2]), (R, C)


def test_frontal_camera_gsd_is_d_over_f_everywhere():
    d = 12.0
    cam, T = frontal(d)
    # the photo sees X in [2 - 0.5*W*d/f, ...]: a grid well inside the footprint
    grid = OutputGrid.from_extent(0.0, 0.0, 4.0, 3.0, 0.01)
    gm = gsd_map(cam, PlaneSurface(T), grid, step_px=16)
    assert gm.values.shape == (math.ceil(300 / 16), math.ceil(400 / 16))
    assert np.isfinite(gm.values).all()
    np.testing.assert_allclose(gm.values, d / F, rtol=1e-12)
    s = gm.summary(d / F)
    assert s["share_meeting_design"] == 1.0
    assert s["min_m"] == pytest.approx(d / F) and s["max_m"] == pytest.approx(d / F)
    assert gm.summary(0.99 * d / F)["share_meeting_design"] == 0.0
    assert gm.transform == grid.transform @ Affine.scale(16)


def test_unseen_facade_is_nan_and_the_frame_edge_is_exact():
    d = 10.0
    cam, T = frontal(d, X0=0.0, Y0=0.0)
    half_w = (W / 2) * d / F  # the photo spans X in [-4, 4] (to the pixel edge)
    grid = OutputGrid.from_extent(-8.0, -1.0, 8.0, 1.0, 0.05)
    gm = gsd_map(cam, PlaneSurface(T), grid, step_px=1)
    X = (grid.transform @ (np.arange(grid.width) + 0.5, np.zeros(grid.width)))[0]
    seen_cols = np.isfinite(gm.values[0])
    np.testing.assert_array_equal(seen_cols, np.abs(X) <= half_w + 1e-9)
    assert 0.45 < gm.seen_fraction < 0.55
    s = gm.summary(1.0)
    assert s["share_meeting_design"] == 1.0  # of the seen facade, not of the grid


def test_eq3_gsd_at_the_principal_point_of_a_tilted_view():
    """Paper 001 eq. 3, GSD = p R / (f cos theta), with p = 1 px: on the optical axis the worst
    direction is across the tilt axis."""
    cam, T, (R, C) = oblique(35.0, distortion=False)
    # the facade point on the optical axis: C + t z with Z = 0
    z = R[2]
    t = -C[2] / z[2]
    P = C + t * z
    theta = math.acos(abs(z[2]))  # angle between the view and the facade normal
    g = gsd_at(cam, PlaneSurface(T), P[None, :2])[0]
    # with fx != fy the worst direction uses the smaller focal length
    assert g == pytest.approx(t / (min(cam.fx, cam.fy) * math.cos(theta)), rel=2e-3)


def test_oblique_distorted_against_finite_differences():
    cam, T, _ = oblique(40.0)
    rng = np.random.default_rng(0)
    XY = rng.uniform([-3, -2], [9, 6], (400, 2))
    uv, J, seen = photo_jacobian(cam, PlaneSurface(T), XY)
    assert 50 < seen.sum() < 400  # some of these points are outside the frame

    def chain(p):  # XY -> undistorted px -> photo px, independently
        return cam.distort(T.inverse(p))

    h = 1e-4
    Jfd = np.stack(
        [(chain(XY + [h, 0]) - chain(XY - [h, 0])) / (2 * h), (chain(XY + [0, h]) - chain(XY - [0, h])) / (2 * h)],
        axis=2,
    )
    np.testing.assert_allclose(J[seen], Jfd[seen], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(uv[seen], chain(XY[seen]), atol=1e-9)
    g = gsd_at(cam, PlaneSurface(T), XY)
    truth = 1.0 / np.linalg.svd(Jfd[seen], compute_uv=False)[:, -1]
    np.testing.assert_allclose(g[seen], truth, rtol=1e-6)
    assert np.isnan(g[~seen]).all()


def test_against_synthetic_gsd_truth():
    S = pytest.importorskip("rectify.synthetic")
    _, shot = S.oblique_scene(yaw_deg=38.0, pitch_deg=6.0, distortion="moderate", image_size=(640, 480))
    T = ProjectiveTransform(shot.homography_px_to_m())
    grid = OutputGrid.from_extent(0.0, 0.0, 12.0, 8.0, 0.02)
    gm = gsd_map(shot.camera, PlaneSurface(T), grid, step_px=8)
    c = np.arange(gm.values.shape[1]) * 8 + 4
    r = np.arange(gm.values.shape[0]) * 8 + 4
    C, Rr = np.meshgrid(np.minimum(c, grid.width), np.minimum(r, grid.height))
    XY = np.column_stack([(grid.transform.c + grid.gsd * C).ravel(), (grid.transform.f - grid.gsd * Rr).ravel()])
    truth = S.gsd_truth(shot, XY).reshape(gm.values.shape)
    seen = np.isfinite(gm.values)
    assert seen.mean() > 0.9
    np.testing.assert_allclose(gm.values[seen], truth[seen], rtol=1e-6)
    # an oblique photo resolves its far side worse: the GSD grows along X
    assert gm.summary()["max_m"] > 1.5 * gm.summary()["min_m"]


def test_points_behind_the_camera_are_unseen():
    cam, T, (R, C) = oblique(70.0, distortion=False)
    # The camera stands at X ~ -4.5 looking toward +X: facade points at X = -200 and -50 are
    # behind it, although H^-1 maps them to finite pixels (on the far side of the horizon);
    # points far along +X run toward the vanishing point, which is inside the frame.
    XY = np.array([[-200.0, 2.0], [-50.0, 2.0], [500.0, 2.0], [1e5, 2.0]])
    uv, _, seen = photo_jacobian(cam, PlaneSurface(T), XY)
    np.testing.assert_array_equal(seen, [False, False, True, True])
    assert np.isnan(uv[:2]).all()
    uv_u, _, _ = chain_jacobian(cam, PlaneSurface(T), XY)  # unmasked: numbers for everything
    assert np.isfinite(uv_u).all()
    assert not T.in_front(uv_u[:2]).any() and T.in_front(uv_u[2:]).all()
    g = gsd_at(cam, PlaneSurface(T), XY)
    assert np.isnan(g[:2]).all() and g[3] > 100 * g[2] > 0  # resolution collapses toward the horizon


def test_camera_none_needs_the_photo_size_and_matches_no_distortion():
    cam, T = frontal(8.0)
    grid = OutputGrid.from_extent(0.5, 0.5, 3.5, 2.5, 0.05)
    with pytest.raises(SettingsError, match="photo size"):
        gsd_map(None, PlaneSurface(T), grid)
    a = gsd_map(None, PlaneSurface(T), grid, image_size=(W, H))
    b = gsd_map(cam, PlaneSurface(T), grid)
    np.testing.assert_array_equal(a.values, b.values)


def test_cell_fraction_weights_partial_edge_cells():
    cam, T = frontal(8.0)
    grid = OutputGrid.from_extent(0.5, 0.5, 0.5 + 0.01 * 70, 0.5 + 0.01 * 45, 0.01)  # 70 x 45 px
    gm = gsd_map(cam, PlaneSurface(T), grid, step_px=32)
    assert gm.values.shape == (2, 3)
    np.testing.assert_allclose(gm.cell_fraction, np.outer([1, 13 / 32], [1, 1, 6 / 32]))
    assert gm.extent == pytest.approx(grid.extent)
    with pytest.raises(SettingsError):
        gsd_map(cam, PlaneSurface(T), grid, step_px=0)
    with pytest.raises(SettingsError):
        gm.summary(-1.0)


def test_summary_when_nothing_is_seen():
    cam, T = frontal(8.0, X0=0.0, Y0=0.0)
    grid = OutputGrid.from_extent(100.0, 100.0, 101.0, 101.0, 0.1)
    s = gsd_map(cam, PlaneSurface(T), grid).summary(0.01)
    assert s == {"design_gsd_m": 0.01, "share_meeting_design": None, "min_m": None, "median_m": None, "max_m": None}
