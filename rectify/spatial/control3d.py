"""Relief allowance and 3D control for a solved photo: the report's ``relief`` and
``resection`` sections.

- :func:`solution_pose`: the camera pose of a solved photo: the resected pose when the
  resection is its model, else from the homography when the camera is calibrated
  (:func:`rectify.spatial.pose.pose_from_homography`), else None (unknown).
- :func:`relief_for_solution`: the ``relief`` section (:func:`rectify.spatial.relief.relief_section`)
  over the output extent (default: the control and check points' box).
- :func:`resection_for_solution`: with a calibrated camera and control points surveyed in
  3D (E, N, H), the camera is resected on the points as they are (off the plane too) and
  the photo-plane is the projection of that camera onto the facade plane. Both fits are
  compared on the same data; the resection is chosen when the control points are not
  coplanar within the tolerance (a point 10 cm proud would otherwise enter the homography
  as if it lay on the plane and bias it). Then the resection is the photo's model: its
  adjustment (:mod:`rectify.spatial.resection_fit`) replaces the homography's, and the
  homography's figures stay in the section only as a comparison.
- :func:`relief_allowances`, :func:`within_relief_allowance`: per point surveyed in 3D, the
  relief allowance at its position and whether its distance from the plane is within it.

Facade frame: (X, Y) of :mod:`rectify.points` (the plane fitted to E, N, H), Z = the
point's signed distance from that plane (``out_of_plane_m``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rectify.errors import RectifyError
from rectify.quality import Adjustment, residual_stats
from rectify.spatial.pose import MIN_RESECTION_POINTS, CameraPose, Resection, pose_from_homography, resect
from rectify.spatial.relief import ReliefAllowance, relief_section
from rectify.spatial.resection_fit import pixel_weights, resect_dropping, resection_adjustment

__all__ = [
    "Control3D",
    "solution_pose",
    "relief_for_solution",
    "relief_allowances",
    "within_relief_allowance",
    "resection_for_solution",
    "control_extent",
]


def control_extent(solution, margin: float = 0.05) -> tuple[float, float, float, float]:
    """Box of the control and check points' X, Y plus ``margin`` of its larger side."""
    XY = np.array([(p.X, p.Y) for p in solution.points if p.role != "off"], float)
    lo, hi = XY.min(axis=0), XY.max(axis=0)
    pad = margin * float(max(hi - lo))
    return float(lo[0] - pad), float(lo[1] - pad), float(hi[0] + pad), float(hi[1] + pad)


def solution_pose(solution) -> CameraPose | None:
    """The camera pose of a solved photo: the resected pose when the resection is its model, else
    the pose from the photo's homography; None without a calibrated camera."""
    if not solution.camera.calibrated:
        return None
    if solution.resection is not None:
        return solution.resection.pose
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


def relief_allowances(solution, pose: CameraPose | None = None) -> dict[str, float | None]:
    """Per point id surveyed in 3D: the relief allowance tol x D / rho at its facade position
    (metres; inf at the foot point), or None when it is unknown (no pose, an uncalibrated camera
    or no tolerance). Points not surveyed in 3D are not listed."""
    pts = [p for p in solution.points if p.out_of_plane_m is not None]
    if not pts:
        return {}
    pose = pose if pose is not None else solution_pose(solution)
    if pose is None or not solution.camera.calibrated or not pose.distance_m > 0 or solution.tolerance_m is None:
        return {p.id: None for p in pts}
    allowance = ReliefAllowance(pose, solution.tolerance_m).allowance([(p.X, p.Y) for p in pts])
    return {p.id: float(a) for p, a in zip(pts, allowance)}


def within_relief_allowance(solution, pose: CameraPose | None = None) -> dict[str, bool | None]:
    """Per point id surveyed in 3D: is its distance from the facade plane within the relief
    allowance at its facade position (True / False), or unknown (None: no pose, an
    uncalibrated camera or no tolerance)? Points not surveyed in 3D are not listed."""
    out_of_plane = {p.id: p.out_of_plane_m for p in solution.points if p.out_of_plane_m is not None}
    return {
        pid: None if a is None else bool(abs(out_of_plane[pid]) <= a)
        for pid, a in relief_allowances(solution, pose).items()
    }


@dataclass(frozen=True, eq=False)
class Control3D:
    """The resection of a photo's 3D control and whether it is the photo's model.

    section : the report's ``resection`` dict; resection : Resection of the control points kept
    (None when it failed: ``section`` says why); chosen : bool; adjustment : the resection as the
    photo's adjustment (:func:`rectify.spatial.resection_fit.resection_adjustment`);
    check_residuals : (M, 2) metres of the check points at their own depth under the resected pose.
    """

    section: dict
    resection: Resection | None
    chosen: bool
    adjustment: Adjustment | None = None
    check_residuals: np.ndarray | None = None


def _xyz(points) -> np.ndarray:
    return np.array([(p.X, p.Y, p.out_of_plane_m) for p in points], float)


def _usable(solution) -> bool:
    """A calibrated camera, a facade plane, and enough control points, all surveyed in 3D."""
    pts = solution.points
    control = pts.control
    return bool(
        solution.camera.calibrated
        and pts.plane is not None
        and len(control) >= MIN_RESECTION_POINTS
        and all(p.out_of_plane_m is not None for p in control)
    )


def resection_for_solution(solution, alpha: float = 0.001, precision=None, drop: bool = False) -> Control3D | None:
    """Resect the camera on 3D control and compare with the homography of ``solution`` (None when
    the camera is not calibrated, the points are not 3D, or fewer than 4 control points are given).

    precision : (sigma_px (N,), sigma_m (N,)) of the control points with the defaults filled
    in, or None for equal weights (no point states one); drop : remove blunders
    (:func:`rectify.spatial.resection_fit.resect_dropping`)."""
    if not _usable(solution):
        return None
    control, check = list(solution.points.control), list(solution.points.check)
    cam, ids = solution.camera, [p.id for p in control]
    XYZ, uv = _xyz(control), np.array([(p.u, p.v) for p in control], float)
    try:
        weights = None
        if precision is not None:
            first = resect(XYZ, uv, cam, ids, alpha=alpha, loo=False)
            weights = pixel_weights(first.pose, XYZ, cam.undistort(uv, ids=ids), *precision)
        res, w, dropped, notes = resect_dropping(XYZ, uv, cam, ids, weights, alpha=alpha, drop=drop)
    except RectifyError as exc:
        return Control3D({"used": "homography", "reason": f"the resection failed: {exc}"}, None, False)
    kept = [control[ids.index(i)] for i in res.ids]
    adj = resection_adjustment(res, cam.undistort(res.uv, ids=list(res.ids)), w, dropped=dropped, notes=notes)
    k_xyz, k_uv = _xyz(check), np.array([(p.u, p.v) for p in check], float).reshape(-1, 2)
    k_res = res.object_residuals(k_xyz, k_uv, [p.id for p in check]) if check else np.zeros((0, 2))
    k_px = res.pose.project(k_xyz)[0] - k_uv if check else np.zeros((0, 2))
    off = max(abs(p.out_of_plane_m) for p in kept)
    tol = solution.tolerance_m
    limit = tol if tol is not None else 2.0 * (solution.adjustment.sigma0_m or 0.0)
    chosen = off > limit
    section = {
        "used": "resection" if chosen else "homography",
        "reason": _reason(chosen, off, limit, tol is not None),
        "max_out_of_plane_m": off,
        "homography": _homography_figures(solution),
        "resection": dict(
            res.to_dict(),
            sigma0_m=adj.sigma0_m,
            rmse_check_m=residual_stats(k_res)["rmse_r"] if check else None,
            check=[
                {"id": p.id, "residual_m": float(np.hypot(*v)), "residual_px": float(np.hypot(*d))}
                for p, v, d in zip(check, k_res, k_px)
            ],
            dropped=[d.id for d in dropped],
        ),
    }
    return Control3D(section, res, chosen, adj, k_res)


def _reason(chosen: bool, off: float, limit: float, by_tolerance: bool) -> str:
    if not chosen:
        return (
            f"the control points are coplanar within {1000 * limit:.1f} mm (largest {1000 * off:.1f} mm): "
            "the homography of the plane is used"
        )
    return (
        f"the control points are up to {1000 * off:.1f} mm off the plane, more than the "
        f"{'tolerance' if by_tolerance else '2 sigma0 limit'} of {1000 * limit:.1f} mm: the "
        "camera is resected in 3D; every residual, sigma0, the located points and the verdict come from "
        "the resection, and the photo-plane is its projection onto the wall plane, K [r1 r2 t]"
    )


def _homography_figures(solution) -> dict:
    """The homography's own figures on the same points, kept beside the resection for comparison."""
    adj, h_check = solution.adjustment, solution.check_residuals
    return {
        "rmse_control_m": residual_stats(adj.residuals)["rmse_r"],
        "rmse_check_m": residual_stats(h_check)["rmse_r"] if len(h_check) else None,
        "sigma0_m": adj.sigma0_m,
        "redundancy": adj.redundancy,
        "n_control": adj.n,
    }
