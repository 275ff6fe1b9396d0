"""True orthophoto of a mesh coloured from a resected photo (rectify.ortho.mesh), against the
ray-cast synthetic facade with relief; side by side with the planar photo-plane."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from rectify.grid import OutputGrid
from rectify.homography import ProjectiveTransform
from rectify.ortho.mesh import mesh_ortho
from rectify.quality import residual_stats
from rectify.spatial.pose import pose_from_homography, resect
from rectify.spatial.relief import ReliefAllowance
from rectify.surface import PlaneSurface
from rectify.synthetic import find_targets
from rectify.synthetic.relief import relief_scene, relief_shot

GSD = 0.005
ARTIFACTS = Path(os.environ.get("RECTIFY_TEST_ARTIFACTS") or Path(__file__).parent / "artifacts") / "relief"
CONTROL = ["W1", "W3", "W6", "W8", "W2", "W7", "W4", "W5", "B1", "B3"]
CHECK = ["B2", "B4", "W9", "W10"]


@pytest.fixture(scope="module")
def case():
    scene, shot = relief_scene(), relief_shot("moderate")
    photo = scene.render(shot, supersample=2)
    rng = np.random.default_rng(7)
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    uv = shot.project(XYZ)[0] + rng.normal(0.0, 0.2, (len(ids), 2))  # marking noise
    by = dict(zip(ids, range(len(ids))))
    c = [by[i] for i in CONTROL]
    res = resect(XYZ[c], uv[c], shot.camera, CONTROL)
    k = [by[i] for i in CHECK]
    check_rmse = residual_stats(res.object_residuals(XYZ[k], uv[k]))["rmse_r"]
    mesh = scene.mesh()
    grid = OutputGrid.from_extent(0.0, 0.0, 8.0, 6.0, GSD)
    ortho = mesh_ortho(np.asarray(mesh.vertices), np.asarray(mesh.faces), grid, photo=photo, pose=res.pose)
    return scene, shot, photo, res, check_rmse, grid, ortho, uv, by


def _locate(image, grid, XY, radius_m):
    approx = grid.xy_to_colrow(XY)
    found = find_targets(image, approx, radius_m / grid.gsd)
    t = grid.transform
    return np.column_stack([t.c + t.a * (found[:, 0] + 0.5), t.f + t.e * (found[:, 1] + 0.5)])


def test_balcony_targets_land_within_one_gsd_plus_control_error(case):
    scene, _, _, res, check_rmse, grid, ortho, _, _ = case
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    got = _locate(ortho.image, grid, XYZ[:, :2], scene.texture.target_radius_m)
    err = np.hypot(*(got - XYZ[:, :2]).T)
    for i, e in zip(ids, err):
        print(f"ortho {i}: {1000 * e:.2f} mm")
    print(f"resection sigma0 {res.sigma0_px:.2f} px, check RMSE {1000 * check_rmse:.2f} mm")
    assert err.max() <= GSD + 2 * check_rmse
    balcony = [k for k, i in enumerate(ids) if i.startswith("B")]
    assert err[balcony].max() <= GSD + 2 * check_rmse


def test_planar_photo_plane_misplaces_balcony_targets_by_depth_rho_over_d(case):
    """The same photo rectified onto the wall plane only (the photo-plane: a flat mesh, the
    pose from the homography of the wall targets): balcony-front targets move by depth x rho / D."""
    scene, shot, photo, _, _, grid, ortho, uv, by = case
    wall = [i for i in scene.targets if i.startswith("W")]
    Xw = scene.target_xyz(wall)
    uw = shot.camera.undistort(uv[[by[i] for i in wall]])
    H = ProjectiveTransform.from_estimate(uw, Xw[:, :2])
    pose = pose_from_homography(PlaneSurface(H), shot.camera, Xw[:, :2])
    flat_V = np.array([[0, 0, 0], [8, 0, 0], [8, 6, 0], [0, 6, 0]], float)
    plane_img = mesh_ortho(flat_V, np.array([[0, 1, 2], [0, 2, 3]]), grid, photo=photo, pose=pose, visibility=False)
    balcony = [i for i in scene.targets if i.startswith("B")]
    Xb = scene.target_xyz(balcony)
    drawn = H(shot.camera.undistort(shot.project(Xb)[0]))
    got_plane = _locate(plane_img.image, grid, drawn, scene.texture.target_radius_m)
    got_ortho = _locate(ortho.image, grid, Xb[:, :2], scene.texture.target_radius_m)
    measured = np.hypot(*(got_plane - Xb[:, :2]).T)
    predicted = ReliefAllowance(pose, None).displacement(got_plane, Xb[:, 2])
    ortho_err = np.hypot(*(got_ortho - Xb[:, :2]).T)
    rows = [
        "| target | depth (m) | photo-plane error (mm) | depth x rho / D (mm) | orthophoto error (mm) |",
        "| --- | --- | --- | --- | --- |",
    ]
    rows += [
        f"| {i} | {z:.2f} | {1000 * m:.1f} | {1000 * p:.1f} | {1000 * o:.2f} |"
        for i, z, m, p, o in zip(balcony, Xb[:, 2], measured, predicted, ortho_err)
    ]
    print("\n".join(rows))
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / "balcony_targets.md").write_text("\n".join(rows) + "\n")
    side = np.concatenate(
        [
            np.where(plane_img.valid[..., None], plane_img.image, 255),
            np.full((grid.height, 8, 3), 255, np.uint8),
            np.where(ortho.valid[..., None], ortho.image, 255),
        ],
        axis=1,
    )
    cv2.imwrite(str(ARTIFACTS / "photo_plane_vs_orthophoto.jpg"), side)
    assert np.all(np.abs(measured / predicted - 1) < 0.10)
    assert measured.min() > 20 * GSD and ortho_err.max() < GSD


def test_unseen_parts_are_nodata_by_ray_casting_truth(case):
    scene, shot, _, _, _, grid, ortho, _, _ = case
    rng = np.random.default_rng(0)
    rows = rng.integers(0, grid.height, 20000)
    cols = rng.integers(0, grid.width, 20000)
    X = grid.transform.c + GSD * (cols + 0.5)
    Y = grid.transform.f - GSD * (rows + 0.5)
    Z = scene.surface_z(np.column_stack([X, Y]))
    P = np.column_stack([X, Y, Z])
    d = P - shot.C
    t, _, _ = scene.cast(shot.C, d)
    seen_truth = t >= 1.0 - 1e-3  # the first hit is the point itself (t = 1)
    agree = np.mean(seen_truth == ortho.valid[rows, cols])
    hidden = ~seen_truth
    print(f"visibility agrees with ray casting at {100 * agree:.2f} % of pixels; {100 * hidden.mean():.1f} % hidden")
    assert hidden.mean() > 0.02 and agree > 0.99
    assert ortho.stats["occluded_pixels"] > 0


def test_depth_raster_matches_the_surface(case):
    scene, _, _, _, _, grid, ortho, _, _ = case
    X, Y = grid.pixel_centres()
    truth = scene.surface_z(np.column_stack([X.ravel(), Y.ravel()])).reshape(X.shape)
    ok = np.abs(ortho.depth - truth) < 1e-3
    assert ortho.depth.dtype == np.float32
    assert ok.mean() > 0.995  # all but pixel centres on an edge of a reveal or balcony
