"""Camera pose from K^-1 H and by resection (rectify.spatial.pose), against synthetic ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from rectify.camera import BrownCamera
from rectify.errors import CameraError, DegenerateError
from rectify.homography import ProjectiveTransform
from rectify.quality import adjust, check_residuals, residual_stats
from rectify.spatial.pose import pose_from_homography, resect
from rectify.surface import PlaneSurface
from rectify.synthetic.relief import relief_scene, relief_shot


@pytest.fixture(scope="module")
def scene():
    return relief_scene()


@pytest.fixture(scope="module")
def shot():
    return relief_shot("moderate")


def _wall_ids(scene):
    return [i for i in scene.targets if i.startswith("W")]


def _observe(shot, XYZ, noise_px, rng):
    uv, _ = shot.project(XYZ)
    return uv + rng.normal(0.0, noise_px, uv.shape) if noise_px else uv


def test_pose_from_homography_matches_truth(scene, shot):
    ids = _wall_ids(scene)
    XYZ = scene.target_xyz(ids)
    uu = shot.camera.undistort(shot.project(XYZ)[0])
    H = ProjectiveTransform.from_estimate(uu, XYZ[:, :2])
    pose = pose_from_homography(PlaneSurface(H), shot.camera, XYZ[:, :2])
    assert np.allclose(pose.C, shot.C, atol=1e-6)
    assert np.allclose(pose.R, shot.R, atol=1e-9)
    assert pose.distance_m == pytest.approx(10.0, abs=1e-6)
    axis = shot.R[2]
    assert pose.look_angle_deg == pytest.approx(np.degrees(np.arccos(-axis[2])), abs=1e-6)
    assert pose.notes == ()


def test_pose_from_noisy_homography_is_orthonormal_and_close(scene, shot):
    rng = np.random.default_rng(1)
    ids = _wall_ids(scene)
    XYZ = scene.target_xyz(ids)
    uu = shot.camera.undistort(_observe(shot, XYZ, 0.3, rng))
    pose = pose_from_homography(
        PlaneSurface(ProjectiveTransform.from_estimate(uu, XYZ[:, :2])), shot.camera, XYZ[:, :2]
    )
    assert np.allclose(pose.R @ pose.R.T, np.eye(3), atol=1e-12) and np.linalg.det(pose.R) > 0
    assert np.linalg.norm(pose.C - shot.C) < 0.05  # 0.3 px noise at 10 m, f = 1500 px
    # the pose reproduces the plane: its homography maps the control pixels like the fit
    assert np.abs(pose.plane_transform()(uu) - XYZ[:, :2]).max() < 0.01


def test_pose_needs_a_calibrated_camera(shot):
    H = ProjectiveTransform(np.linalg.inv(shot.homography_m_to_px()))
    with pytest.raises(CameraError, match="calibrated camera"):
        pose_from_homography(PlaneSurface(H), BrownCamera.uncalibrated(1600, 1200))


def test_resection_exact_and_statistics(scene, shot):
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    res = resect(XYZ, _observe(shot, XYZ, 0.0, None), shot.camera, ids)
    assert np.allclose(res.pose.C, shot.C, atol=1e-7)
    assert np.allclose(res.pose.R, shot.R, atol=1e-9)
    assert res.redundancy == 2 * len(ids) - 6
    assert res.redundancy_numbers.sum() == pytest.approx(res.redundancy, rel=1e-6)
    rng = np.random.default_rng(2)
    noisy = resect(XYZ, _observe(shot, XYZ, 0.5, rng), shot.camera, ids)
    assert 0.25 < noisy.sigma0_px < 0.9  # estimates the 0.5 px of noise (22 dof)
    assert noisy.pose.covariance.shape == (6, 6)
    assert noisy.loo_residuals_m.shape == (len(ids), 2)
    assert noisy.flagged_ids == ()


def test_resection_flags_a_blunder(scene, shot):
    rng = np.random.default_rng(3)
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    uv = _observe(shot, XYZ, 0.3, rng)
    uv[ids.index("B2")] += (12.0, -8.0)
    res = resect(XYZ, uv, shot.camera, ids)
    assert res.flagged_ids == ("B2",)
    k = ids.index("B2")
    assert np.hypot(*res.loo_residuals_m[k]) > 0.08  # ~14 px at ~6.7 mm/px


def test_resection_refuses_degenerate_input(scene, shot):
    XYZ = scene.target_xyz(["W1", "W2", "W3"])
    with pytest.raises(DegenerateError, match="at least 4"):
        resect(XYZ, shot.project(XYZ)[0], shot.camera)
    line = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [2.0, 1.0, 0.0], [3.0, 1.0, 0.0]])
    with pytest.raises(DegenerateError, match="one line"):
        resect(line, shot.project(line)[0], shot.camera)
    with pytest.raises(CameraError):
        resect(scene.target_xyz(), shot.project(scene.target_xyz())[0], BrownCamera.uncalibrated(1600, 1200))


def _check_rmse(scene, shot, control, check, noise, seeds):
    """Aggregated check RMSE (m) of homography and resection over noisy trials."""
    Xc, Xk = scene.target_xyz(control), scene.target_xyz(check)
    vh, vr = [], []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        uc, uk = _observe(shot, Xc, noise, rng), _observe(shot, Xk, noise, rng)
        adj = adjust(shot.camera.undistort(uc), Xc[:, :2], control)
        vh.append(check_residuals(adj.transform, shot.camera.undistort(uk), Xk[:, :2]))
        vr.append(resect(Xc, uc, shot.camera, control, loo=False).object_residuals(Xk, uk))
    return residual_stats(np.concatenate(vh))["rmse_r"], residual_stats(np.concatenate(vr))["rmse_r"]


def test_resection_check_rmse_on_a_planar_set_is_not_worse(scene, shot):
    wall = _wall_ids(scene)
    control, check = wall[:7], wall[7:]
    rmse_h, rmse_r = _check_rmse(scene, shot, control, check, 0.3, range(30))
    print(f"planar control: check RMSE homography {1000 * rmse_h:.2f} mm, resection {1000 * rmse_r:.2f} mm")
    assert rmse_r <= 1.0 * rmse_h


def test_resection_check_rmse_with_off_plane_control_is_clearly_lower(scene, shot):
    control = ["W1", "W3", "W6", "W8", "W7", "B1", "B2", "B3", "B4"]
    check = ["W2", "W4", "W5", "W9", "W10"]
    rmse_h, rmse_r = _check_rmse(scene, shot, control, check, 0.3, range(10))
    print(f"off-plane control: check RMSE homography {1000 * rmse_h:.2f} mm, resection {1000 * rmse_r:.2f} mm")
    assert rmse_r < 0.3 * rmse_h
    assert rmse_h > 0.01  # the homography is biased by the balcony points (cm)
