"""Relief allowance and 3D control for a solved photo: the report's ``relief`` and
``resection`` sections.

- :func:`solution_pose`: the camera pose of a solved photo: from the homography when the
  camera is calibrated (:func:`rectify.spatial.pose.pose_from_homography`), else None (unknown).
- :func:`relief_for_solution`: the ``relief`` section (:func:`rectify.spatial.relief.relief_section`)
  over the output extent (default: the control and check points' box).
- :func:`resection_for_solution`: with a calibrated camera and control points surveyed in
  3D (E, N, H), the camera is resected on the points as they are (off the plane too) and
  the photo-plane is the projection of that camera onto the facade plane. Both fits are
  compared on the same data; the resection is chosen when the control points are not
  coplanar within the tolerance (a point 10 cm proud would otherwise enter the homography
  as if it lay on the plane and bias it).

Facade frame: (X, Y) of :mod:`rectify.points` (the plane fitted to E, N, H), Z = the
point's signed distance from that plane (``out_of_plane_m``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rectify.errors import RectifyError
from rectify.homography import ProjectiveTransform
from rectify.quality import residual_stats
from rectify.spatial.pose import MIN_RESECTION_POINTS, CameraPose, Resection, pose_from_homography, resect
from rectify.spatial.relief import ReliefAllowance, relief_section

__all__ = ["Control3D", "solution_pose", "relief_for_solution", "resection_for_solution", "control_extent"]


def control_extent(solution, margin: float = 0.05) -> tuple[float, float, float, float]:
    """Box of the control and check points' X, Y plus ``margin`` of its larger side."""
    XY = np.array([(p.X, p.Y) for p in solution.points if p.role != "off"], float)
    lo, hi = XY.min(axis=0), XY.max(axis=0)
    pad = margin * float(max(hi - lo))
    return float(lo[0] - pad), float(lo[1] - pad), float(hi[0] + pad), float(hi[1] + pad)


def solution_pose(solution) -> CameraPose | None:
    """The pose from the photo's homography, or None without a calibrated camera."""
    if not solution.camera.calibrated:
        return None
    XY = np.array([(p.X, p.Y) for p in solution.points.control], float)
    return pose_from_homography(solution.surface, solution.camera, XY)


def relief_for_solution(solution, extent=None, elements=None, pose: CameraPose | None = None) -> dict:
    """The report's ``relief`` section for a solved photo (see :mod:`rectify.spatial.relief`)."""
    pose = pose if pose is not None else solution_pose(solution)
    return relief_section(
        pose,
        solution.tolerance_m,
        extent or control_extent(solution),
        elements,
        camera_calibrated=solution.camera.calibrated,
    )


def within_relief_allowance(solution, pose: CameraPose | None = None) -> dict[str, bool | None]:
    """Per point id surveyed in 3D: is its distance from the facade plane within the relief
    allowance at its facade position (True / False), or unknown (None: no pose, an
    uncalibrated camera or no tolerance)? Points not surveyed in 3D are not listed."""
    pts = [p for p in solution.points if p.out_of_plane_m is not None]
    if not pts:
        return {}
    pose = pose if pose is not None else solution_pose(solution)
    if pose is None or not solution.camera.calibrated or not pose.distance_m > 0 or solution.tolerance_m is None:
        return {p.id: None for p in pts}
    allowance = ReliefAllowance(pose, solution.tolerance_m).allowance([(p.X, p.Y) for p in pts])
    return {p.id: bool(abs(p.out_of_plane_m) <= a) for p, a in zip(pts, allowance)}


@dataclass(frozen=True, eq=False)
class Control3D:
    """section : the report's ``resection`` dict; resection : Resection; transform : the
    photo-plane of the resected camera (undistorted px -> facade metres); chosen : bool."""

    section: dict
    resection: Resection | None  # None when the resection failed (``section`` says why)
    transform: ProjectiveTransform | None
    chosen: bool


def _xyz(points) -> np.ndarray:
    return np.array([(p.X, p.Y, p.out_of_plane_m) for p in points], float)


def resection_for_solution(solution, alpha: float = 0.001) -> Control3D | None:
    """Resect the camera on 3D control and compare with the homography (None when the camera
    is not calibrated, the points are not 3D, or fewer than 4 control points are used)."""
    pts = solution.points
    used = set(solution.adjustment.ids)
    control = [p for p in pts.control if p.id in used]
    if (
        not solution.camera.calibrated
        or pts.plane is None
        or len(control) < MIN_RESECTION_POINTS
        or any(p.out_of_plane_m is None for p in control)
    ):
        return None
    cam = solution.camera
    try:
        res = resect(_xyz(control), [(p.u, p.v) for p in control], cam, [p.id for p in control], alpha=alpha)
    except RectifyError as exc:
        return Control3D({"used": "homography", "reason": f"the resection failed: {exc}"}, None, None, False)
    check = [p for p in pts.check]
    res_check = (
        res.object_residuals(_xyz(check), [(p.u, p.v) for p in check], [p.id for p in check])
        if check
        else np.zeros((0, 2))
    )
    off = max(abs(p.out_of_plane_m) for p in control)
    tol = solution.tolerance_m
    limit = tol if tol is not None else 2.0 * (solution.adjustment.sigma0_m or 0.0)
    chosen = off > limit
    h_check = solution.check_residuals
    section = {
        "used": "resection" if chosen else "homography",
        "reason": (
            f"the control points are up to {1000 * off:.1f} mm off the plane, more than the "
            f"{'tolerance' if tol is not None else '2 sigma0 limit'} of {1000 * limit:.1f} mm: the "
            "camera is resected in 3D and the photo-plane is its projection onto the plane"
        )
        if chosen
        else (
            f"the control points are coplanar within {1000 * limit:.1f} mm (largest {1000 * off:.1f} mm): "
            "the homography of the plane is used"
        ),
        "max_out_of_plane_m": off,
        "homography": {
            "rmse_control_m": residual_stats(solution.adjustment.residuals)["rmse_r"],
            "rmse_check_m": residual_stats(h_check)["rmse_r"] if len(h_check) else None,
        },
        "resection": dict(
            res.to_dict(),
            rmse_check_m=residual_stats(res_check)["rmse_r"] if len(check) else None,
            check=[{"id": p.id, "residual_m": float(np.hypot(*v))} for p, v in zip(check, res_check)],
        ),
    }
    return Control3D(section, res, res.pose.plane_transform(0.0), chosen)
