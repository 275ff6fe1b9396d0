"""Tests of rectify.synthetic: the ground truth every other test relies on.

References are independent where possible: cv2.projectPoints for the projection,
the camera's own undistort and finite differences for the inverse and the GSD, and
the texture itself for the renderer.
"""

from __future__ import annotations

import csv
import math

import cv2
import numpy as np
import pytest

from rectify import synthetic as S
from rectify.errors import ImageError, PointsError, SettingsError

SMALL = (640, 480)


@pytest.fixture(scope="module")
def strong():
    """Oblique 12 x 8 m facade, strong lens, 640 x 480 photo, large targets."""
    return S.oblique_scene(
        yaw_deg=35, pitch_deg=6, roll_deg=3, image_size=SMALL, distortion="strong", target_radius_m=0.25
    )


@pytest.fixture(scope="module")
def mild():
    return S.oblique_scene(yaw_deg=-25, pitch_deg=-4, image_size=SMALL, distortion="mild", target_radius_m=0.25)


def facade_grid(shot, n=15):
    """Facade points whose projections lie inside the photo."""
    X, Y = np.meshgrid(np.linspace(0.2, 11.8, n), np.linspace(0.2, 7.8, n))
    XY = np.stack([X.ravel(), Y.ravel()], axis=1)
    uv, front = shot.project(XY)
    w, h = shot.camera.width, shot.camera.height
    inside = front & (uv[:, 0] > 0) & (uv[:, 0] < w - 1) & (uv[:, 1] > 0) & (uv[:, 1] < h - 1)
    return XY[inside]


# ---------------------------------------------------------------- geometry
@pytest.mark.parametrize("distortion", ["none", "mild", "strong"])
def test_project_matches_opencv(distortion):
    _, shot = S.oblique_scene(
        yaw_deg=30,
        pitch_deg=8,
        roll_deg=-5,
        image_size=SMALL,
        distortion=distortion,
        texture=S.facade_texture(1, 1, 10, targets={}),
    )
    XY = facade_grid(shot)
    XYZ = np.hstack([XY, np.zeros((len(XY), 1))])
    ref, _ = cv2.projectPoints(XYZ, shot.rvec, shot.tvec, shot.camera.K, shot.camera.dist_opencv)
    uv, front = shot.project(XY)
    assert front.all() and len(XY) > 100
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9, rtol=0)
    # off-plane points too (XYZ input)
    XYZ[:, 2] = np.linspace(-2, 2, len(XYZ))
    ref, _ = cv2.projectPoints(XYZ, shot.rvec, shot.tvec, shot.camera.K, shot.camera.dist_opencv)
    np.testing.assert_allclose(shot.project(XYZ)[0], ref.reshape(-1, 2), atol=1e-9, rtol=0)


def test_pose_conventions():
    cam = S.make_camera(400, 300, 500.0)
    shot = S.SyntheticShot.from_angles(cam, (6.0, 4.0, 10.0))
    # straight on: facade X right -> u right, facade Y up -> v up (decreasing)
    uv, front = shot.project([[6, 4], [7, 4], [6, 5]])
    assert front.all()
    np.testing.assert_allclose(uv[0], [cam.cx, cam.cy], atol=1e-12)
    assert uv[1, 0] > uv[0, 0] and uv[2, 1] < uv[0, 1]
    # a point behind the camera is flagged
    assert not shot.project([[6.0, 4.0, 12.0]])[1][0]
    # yaw toward +X: the facade centre, seen from the left, lies right of the principal point
    yawed = S.SyntheticShot.from_angles(cam, (6.0, 4.0, 10.0), yaw_deg=20)
    assert yawed.project([[6, 4]])[0][0, 0] < cam.cx  # the camera turned right, the point moves left
    looking = S.SyntheticShot.look_at(cam, (0.0, 1.6, 10.0), (6.0, 4.0))
    np.testing.assert_allclose(looking.project([[6, 4]])[0][0], [cam.cx, cam.cy], atol=1e-9)
    with pytest.raises(SettingsError):
        S.SyntheticShot.from_angles(cam, (6.0, 4.0, -1.0))


def test_homography_is_exact(strong):
    _, shot = strong
    XY = facade_grid(shot)
    uv_u, _ = shot.project_undistorted(XY)
    H = shot.homography_px_to_m()
    assert H[2, 2] == 1.0
    p = np.hstack([uv_u, np.ones((len(uv_u), 1))]) @ H.T
    np.testing.assert_allclose(p[:, :2] / p[:, 2:], XY, atol=1e-9, rtol=0)
    # via the camera's own undistortion of the distorted projection
    uv, _ = shot.project(XY)
    back = shot.camera.undistort(uv)
    p = np.hstack([back, np.ones((len(back), 1))]) @ H.T
    np.testing.assert_allclose(p[:, :2] / p[:, 2:], XY, atol=1e-7, rtol=0)
    np.testing.assert_allclose(
        H @ shot.homography_m_to_px() / (H @ shot.homography_m_to_px())[2, 2], np.eye(3), atol=1e-12
    )


def test_photo_to_facade_inverts_project(strong):
    _, shot = strong
    XY = facade_grid(shot)
    uv, _ = shot.project(XY)
    back, hit = shot.photo_to_facade(uv)
    assert hit.all()
    np.testing.assert_allclose(back, XY, atol=1e-8, rtol=0)


def test_grid_undistortion_equals_camera(strong):
    _, shot = strong
    us, vs = np.linspace(-0.4, 639.4, 97), np.linspace(-0.4, 479.4, 61)
    uv_u, ok = S.undistort_grid(shot.camera, us, vs)
    uu, vv = np.meshgrid(us, vs)
    ref = shot.camera.undistort(np.stack([uu.ravel(), vv.ravel()], axis=1))
    assert ok.all()
    np.testing.assert_allclose(uv_u, ref, atol=1e-8, rtol=0)


def test_gsd_truth():
    # frontal, no distortion: GSD = distance / focal everywhere
    cam = S.make_camera(400, 300, 1000.0)
    shot = S.SyntheticShot.from_angles(cam, (2.0, 1.5, 10.0))
    np.testing.assert_allclose(S.gsd_truth(shot, [[2.0, 1.5]]), [0.01], rtol=1e-12)
    # oblique and distorted: largest singular value of finite-difference d(XY)/d(uv)
    _, shot = S.oblique_scene(
        yaw_deg=40, image_size=SMALL, distortion="strong", texture=S.facade_texture(1, 1, 10, targets={})
    )
    XY = facade_grid(shot, 6)
    uv, _ = shot.project(XY)
    h = 1e-3
    J = np.stack(
        [(shot.photo_to_facade(uv + d)[0] - shot.photo_to_facade(uv - d)[0]) / (2 * h) for d in ([h, 0], [0, h])],
        axis=-1,
    )
    ref = np.linalg.svd(J, compute_uv=False)[:, 0]
    np.testing.assert_allclose(S.gsd_truth(shot, XY), ref, rtol=1e-6)
    # the near side of the facade is sampled finer than the far side
    g = S.gsd_truth(shot, [[0.5, 4.0], [11.5, 4.0]])
    assert g[0] < g[1]
    assert not np.allclose(S.gsd_truth(shot, XY, include_distortion=False), ref, rtol=1e-3)


def test_oblique_scene_fits_frame(strong):
    tex, shot = strong
    corners = [[0, 0], [tex.width_m, 0], [tex.width_m, tex.height_m], [0, tex.height_m]]
    uv, front = shot.project(corners)
    assert front.all()
    assert (uv[:, 0] > 0).all() and (uv[:, 0] < 639).all() and (uv[:, 1] > 0).all() and (uv[:, 1] < 479).all()
    assert shot.C[0] < tex.width_m / 2  # yaw > 0: the camera stands to the left


# ---------------------------------------------------------------- texture and targets
def test_texture_conventions_and_seed():
    tex = S.facade_texture(4.0, 3.0, px_per_m=50, seed=7)
    assert tex.image.shape == (150, 200, 3) and tex.image.dtype == np.uint8
    assert tex.transform @ (0, 0) == (0.0, 3.0) and tex.transform @ (200, 150) == (4.0, 0.0)
    XY = tex.target_xy()
    c, r = tex.xy_to_px(XY).T
    np.testing.assert_allclose(np.array([tex.transform @ (ci + 0.5, ri + 0.5) for ci, ri in zip(c, r)]), XY, atol=1e-12)
    assert len(tex.targets) >= 4 and list(tex.targets)[0] == "T01"
    # corner targets exist, all targets inside the facade
    assert XY[:, 0].min() < 0.5 and XY[:, 0].max() > 3.5 and XY[:, 1].min() < 0.5 and XY[:, 1].max() > 2.5
    assert np.array_equal(tex.image, S.facade_texture(4.0, 3.0, px_per_m=50, seed=7).image)
    assert not np.array_equal(tex.image, S.facade_texture(4.0, 3.0, px_per_m=50, seed=8).image)
    # fine detail: a facade, not a flat colour (neighbouring pixels differ)
    g = cv2.cvtColor(tex.image, cv2.COLOR_BGR2GRAY).astype(float)
    assert np.abs(np.diff(g, axis=1)).mean() > 2.0
    with pytest.raises(SettingsError):
        S.facade_texture(4.0, 3.0, targets={"X": (5.0, 1.0)})


def test_find_targets_subpixel_on_texture():
    rng = np.random.default_rng(1)
    targets = {f"A{i}": (0.4 + 0.5 * i + rng.uniform(0, 0.01), rng.uniform(0.4, 2.6)) for i in range(7)}
    tex = S.facade_texture(4.0, 3.0, px_per_m=100, targets=targets, target_radius_m=0.1)
    px = tex.xy_to_px(tex.target_xy())
    found = S.find_targets(tex.image, px + rng.uniform(-2, 2, px.shape), radius_px=10)
    assert np.hypot(*(found - px).T).max() < 0.05
    # no target on a plain patch of wall: refused, or NaN when not strict
    wall = np.array([[px[0, 0] + 25.0, px[0, 1]]])
    with pytest.raises(ImageError, match="no quadrant target"):
        S.find_targets(tex.image, wall, radius_px=10)
    assert np.isnan(S.find_targets(tex.image, wall, radius_px=10, strict=False)).all()


# ---------------------------------------------------------------- rendering
@pytest.mark.parametrize("scene", ["mild", "strong"])
def test_rendered_targets_land_on_projection(scene, request):
    tex, shot = request.getfixturevalue(scene)
    photo = shot.render(tex)
    assert photo.shape == (480, 640, 3) and photo.dtype == np.uint8
    XY = tex.target_xy()
    uv, front = shot.project(XY)
    radius = tex.target_radius_m / S.gsd_truth(shot, XY)
    inside = (
        front
        & (uv[:, 0] > 2 * radius)
        & (uv[:, 0] < 639 - 2 * radius)
        & (uv[:, 1] > 2 * radius)
        & (uv[:, 1] < 479 - 2 * radius)
    )
    assert inside.sum() >= 15
    found = S.find_targets(photo, uv[inside] + 0.7, radius[inside])
    err = np.hypot(*(found - uv[inside]).T)
    assert err.max() < 0.1, err
    # a test that can fail: the undistorted projection is far off under this lens
    uv_u, _ = shot.project_undistorted(XY[inside])
    assert np.hypot(*(found - uv_u).T).max() > 1.0


def test_frontal_render_one_to_one():
    tex = S.facade_texture(4.0, 3.0, px_per_m=100, seed=3)
    cam = S.make_camera(400, 300, 1000.0, cx=199.5, cy=149.5)  # 10 m away: 1 cm = 1 photo px = 1 texture px
    shot = S.SyntheticShot.from_angles(cam, (2.0, 1.5, 10.0))
    exact = shot.render(tex, supersample=1)
    assert np.abs(exact.astype(int) - tex.image).max() <= 1  # pixel centres coincide
    photo = shot.render(tex, supersample=3).astype(float)
    r = np.corrcoef(photo.ravel(), tex.image.astype(float).ravel())[0, 1]
    assert r > 0.99
    # shifted by half a pixel it no longer matches exactly: the test can fail
    off = S.SyntheticShot.from_angles(cam, (2.005, 1.5, 10.0)).render(tex, supersample=1)
    assert np.abs(off.astype(int) - tex.image).max() > 20


def test_render_background_and_chunks():
    tex, shot = S.frontal_scene(4.0, 3.0, image_size=(160, 120), distortion="mild", fill=0.6)
    whole = shot.render(tex, supersample=2)
    chunked = shot.render(tex, supersample=2, max_samples=160 * 4 * 3)  # 3 rows per chunk
    assert np.abs(whole.astype(int) - chunked).max() <= 1  # float32 maps may round a sample differently
    assert tuple(whole[0, 80]) == S.SKY_BGR and tuple(whole[-1, 80]) == S.GROUND_BGR
    with pytest.raises(SettingsError):
        shot.render(tex, supersample=0)


def test_fine_texture_does_not_alias():
    """A texture 6x finer than the photo renders like a coarse one (mip-mapping)."""
    kw = dict(yaw_deg=30, image_size=(320, 240), distortion="none", target_radius_m=0.4)
    fine, shot = S.oblique_scene(px_per_m=150, **kw)
    coarse, _ = S.oblique_scene(px_per_m=50, **kw)
    a, b = shot.render(fine).astype(float), shot.render(coarse).astype(float)
    assert np.corrcoef(a.ravel(), b.ravel())[0, 1] > 0.95


# ---------------------------------------------------------------- points
def test_make_points_and_csv(strong, tmp_path):
    tex, shot = strong
    ids = ["T08", "T09", "T10", "T14", "T15", "T16"]
    rows = S.make_points(shot, ids, ["control"] * 4 + ["check"] * 2, texture=tex)
    uv, _ = shot.project(tex.target_xy(ids))
    assert [r["id"] for r in rows] == ids and [r["role"] for r in rows][-1] == "check"
    np.testing.assert_allclose([[r["x_px"], r["y_px"]] for r in rows], uv, atol=0)
    noisy = S.make_points(shot, ids, "control", noise_px=0.5, noise_m=0.002, seed=4, texture=tex)
    d = np.array([[r["X"] - r["X_true"], r["Y"] - r["Y_true"]] for r in noisy])
    assert 0 < np.abs(d).max() < 0.01
    assert noisy == S.make_points(shot, ids, "control", noise_px=0.5, noise_m=0.002, seed=4, texture=tex)
    path = S.write_points_csv(tmp_path / "p.csv", rows)
    with open(path, newline="") as fh:
        back = list(csv.DictReader(fh))
    assert list(back[0]) == ["id", "x_px", "y_px", "X", "Y", "role"]
    assert [float(b["x_px"]) for b in back] == [r["x_px"] for r in rows]  # exact repr
    with pytest.raises(PointsError, match="outside"):
        S.make_points(shot, [[30.0, 4.0]], "control")
    with pytest.raises(PointsError, match="not in front"):
        S.make_points(shot, [[-60.0, 4.0]], "control")
    with pytest.raises(PointsError):
        S.make_points(shot, ids, "control")  # target ids without the texture


def test_points_csv_reads_with_rectify_points(strong, tmp_path):
    formats = pytest.importorskip("rectify.formats")
    tex, shot = strong
    rows = S.make_points(shot, tex.targets, "control", texture=tex, require_inside=False)
    rows = [r for r in rows if 0 <= r["x_px"] <= 639 and 0 <= r["y_px"] <= 479]
    ps = formats.read_points(S.write_points_csv(tmp_path / "p.csv", rows, decimals_px=4, decimals_m=4))
    np.testing.assert_allclose(ps.XY(), [[r["X"], r["Y"]] for r in rows], atol=1e-4)
    np.testing.assert_allclose(ps.uv(), [[r["x_px"], r["y_px"]] for r in rows], atol=1e-4)
    assert math.isclose(ps.uv()[0, 0], rows[0]["x_px"], abs_tol=1e-4)


# ---------------------------------------------------------------- other cameras
def test_distortion_jacobian_with_k4_and_skew():
    from rectify.camera import BrownCamera

    cam = BrownCamera(
        width=800,
        height=600,
        fx=700.0,
        fy=690.0,
        cx=400.3,
        cy=301.0,
        k1=-0.3,
        k2=0.1,
        k3=-0.01,
        k4=0.002,
        p1=1e-3,
        p2=-2e-3,
        skew=3.0,
    )
    uv = np.random.default_rng(0).uniform(0, 800, (50, 2))
    h = 1e-4
    ref = np.stack([(cam.distort(uv + d) - cam.distort(uv - d)) / (2 * h) for d in ([h, 0], [0, h])], axis=-1)
    np.testing.assert_allclose(S.distortion_jacobian(cam, uv), ref, atol=1e-7)


class DistortOnly:
    """A duck-typed camera: attributes and distort() only (no undistort, no validity)."""

    def __init__(self, cam):
        self._cam = cam
        for k in ("width", "height", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"):
            setattr(self, k, getattr(cam, k))

    def distort(self, uv_u):
        return self._cam.distort(uv_u)


def test_duck_typed_camera(strong):
    tex, shot = strong
    duck = S.SyntheticShot(DistortOnly(shot.camera), shot.R, shot.C)
    XY = facade_grid(shot, 8)
    uv, _ = duck.project(XY)
    np.testing.assert_allclose(uv, shot.project(XY)[0], atol=1e-12)
    back, hit = duck.photo_to_facade(uv)
    assert hit.all()
    np.testing.assert_allclose(back, XY, atol=1e-8)
    np.testing.assert_allclose(S.gsd_truth(duck, XY), S.gsd_truth(shot, XY), rtol=1e-12)


# ---------------------------------------------------------------- the shipped sample
def test_shipped_sample_is_consistent():
    """samples/ (made by samples/make_sample.py) agrees with its own truth.json."""
    import json
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "samples"
    if not (folder / "truth.json").exists():
        pytest.skip("samples/ not generated")
    truth = json.loads((folder / "truth.json").read_text())
    assert truth["synthetic"] is True
    from rectify.formats.camera_files import read_camera

    cam = read_camera(folder / "camera.json")
    assert "synthetic" in cam.name and (cam.width, cam.height) == (2400, 1600)
    assert (folder / "facade.jpg").stat().st_size < 2 * 1024 * 1024
    shot = S.SyntheticShot(cam, truth["pose"]["R"], truth["pose"]["C_m"])
    np.testing.assert_allclose(shot.homography_px_to_m(), truth["homography_px_to_m"], rtol=1e-12, atol=1e-15)
    with open(folder / "facade_points.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    roles = [r["role"] for r in rows]
    assert roles.count("control") >= 8 and roles.count("check") >= 6
    ids = [r["id"] for r in rows]
    XY = np.array([[truth["targets"][i]["X"], truth["targets"][i]["Y"]] for i in ids])
    uv = np.array([[float(r["x_px"]), float(r["y_px"])] for r in rows])
    assert np.hypot(*(uv - shot.project(XY)[0]).T).max() < 0.1  # measured target centres
    dXY = np.array([[float(r["X"]), float(r["Y"])] for r in rows]) - XY
    assert 0 < np.abs(dXY).max() < 0.01  # simulated survey noise, ~2 mm
