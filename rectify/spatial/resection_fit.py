"""The resection as the photo's adjustment: a :class:`~rectify.spatial.pose.Resection` turned into
the :class:`~rectify.quality.Adjustment` that every figure of the report is read from.

When 3D control chooses the resection (:func:`rectify.spatial.control3d.resection_for_solution`)
the photo-plane is the wall plane (Z = 0) of the resected camera: ``G = K [r1 r2 t]`` inverted
(:meth:`~rectify.spatial.pose.CameraPose.plane_transform`). The figures of the adjustment are
the resection's:

- **residuals** in facade metres at each point's own depth (the observed ray cut with the plane
  through the point parallel to the facade, minus its X, Y: what a homography's residuals
  measure on its plane), with the photo-pixel residuals beside them;
- **redundancy** 2n - 6, the local redundancy numbers, the leave-one-out residuals and the
  blunder test (data snooping) of the resection;
- **sigma0**: the resection's own is in pixels (``sigma0_px``, of an observation of unit
  weight). Its object-space figure is ``sigma0_m = sigma0_px x s``, with ``s`` the RMS local
  scale at the control points: metres per pixel on the plane through each point parallel to
  the facade, ``sqrt|det d(X, Y) / d(u, v)|`` of the ray cut there. It says what sigma0 of a
  homography says (the unit-weight error in metres on the facade), converted, not estimated again;
- **covariance**: the (8, 8) covariance of the wall homography's a1..a8 propagated from the
  (6, 6) covariance of the pose (rotation vector in radians, projection centre C in metres)
  through the Jacobian of a1..a8 by central differences. It has rank 6: with the camera known,
  a perspective view of a plane has the 6 degrees of freedom of the pose. ``Solution.locate``
  propagates it to located points (:meth:`~rectify.homography.ProjectiveTransform.locate`);
  :func:`locate_at_depth` does the same for points off the wall plane, from the pose.

Weights. The resection adjusts photo pixels. A point whose precision is stated (sigma_px of its
marking, sigma_m of its survey) weighs ``1 / (sigma_px^2 + (sigma_m / s_i)^2)`` in pixels, with
``s_i`` the local scale at that point (from an unweighted first resection): the object-space
sigma brought to the photo, as :func:`rectify.solution.point_weights` brings the pixel sigma to
the facade for the homography.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from rectify.camera import BrownCamera
from rectify.homography import ProjectiveTransform
from rectify.quality import Adjustment, DroppedPoint
from rectify.spatial.pose import MIN_RESECTION_POINTS, CameraPose, Resection, resect

__all__ = [
    "MIN_POINTS_AFTER_DROP",
    "local_scale",
    "pixel_weights",
    "wall_covariance",
    "wall_transform",
    "locate_at_depth",
    "locate_undistorted",
    "resect_dropping",
    "resection_adjustment",
    "resection_pixel_residuals",
]

#: ``--drop-outliers`` keeps at least this many points: redundancy 4, so that the reduced fit
#: still has its leave-one-out fits (4 points each) and the blunder test (r >= 3).
MIN_POINTS_AFTER_DROP = MIN_RESECTION_POINTS + 1
_STEP_RAD = 1e-6


def _params(pose: CameraPose) -> np.ndarray:
    """(6,) rotation vector (rad) and projection centre C (m): the order of the pose covariance."""
    return np.concatenate([cv2.Rodrigues(pose.R)[0].ravel(), pose.C])


def _pose(p: np.ndarray, camera: BrownCamera) -> CameraPose:
    return CameraPose(cv2.Rodrigues(np.asarray(p[:3], np.float64).reshape(3, 1))[0], p[3:], camera, "resection")


def _steps(pose: CameraPose) -> np.ndarray:
    """(6,) central-difference steps: 1e-6 rad, and 1e-6 of the camera's distance for C."""
    return np.array([_STEP_RAD] * 3 + [1e-6 * max(1.0, float(np.linalg.norm(pose.C)))] * 3)


def local_scale(pose: CameraPose, uu, Z) -> np.ndarray:
    """(N,) metres per pixel at (N, 2) undistorted pixels ``uu`` on the planes parallel to the
    facade at heights ``Z`` ((N,) metres): ``sqrt|det d(X, Y) / d(u, v)|`` of the ray cut."""
    uu = np.asarray(uu, np.float64).reshape(-1, 2)
    Z = np.broadcast_to(np.asarray(Z, np.float64), (len(uu),))
    out = np.empty(len(uu))
    for z in np.unique(Z):  # one plane transform per distinct depth (wall points share Z = 0)
        rows = Z == z
        J = pose.plane_transform(float(z)).jacobian_points(uu[rows])
        out[rows] = np.sqrt(np.abs(np.linalg.det(J)))
    return out


def pixel_weights(pose: CameraPose, XYZ, uu, sigma_px, sigma_m) -> np.ndarray:
    """(N,) weights 1 / sigma^2 in pixels^-2 of points with stated precisions (module docstring).

    pose : a first (unweighted) resection's pose; XYZ : (N, 3) facade metres; uu : (N, 2)
    undistorted pixels; sigma_px, sigma_m : (N,) pixels and metres (defaults filled in)."""
    XYZ = np.asarray(XYZ, np.float64).reshape(-1, 3)
    s = local_scale(pose, uu, XYZ[:, 2])
    return 1.0 / (np.asarray(sigma_px, np.float64) ** 2 + (np.asarray(sigma_m, np.float64) / s) ** 2)


def _wall_params(p: np.ndarray, camera: BrownCamera) -> np.ndarray:
    """(8,) a1..a8 of the wall homography (undistorted px -> metres) of pose parameters ``p``."""
    return _pose(p, camera).plane_transform(0.0).coefficients


def wall_covariance(pose: CameraPose) -> np.ndarray | None:
    """(8, 8) covariance of the wall homography's a1..a8 from the pose's (6, 6) covariance
    (None without one: a resection without redundancy)."""
    if pose.covariance is None:
        return None
    p, h = _params(pose), _steps(pose)
    J = np.empty((8, 6))
    for k in range(6):
        e = np.zeros(6)
        e[k] = h[k]
        J[:, k] = (_wall_params(p + e, pose.camera) - _wall_params(p - e, pose.camera)) / (2 * h[k])
    return J @ pose.covariance @ J.T


def wall_transform(pose: CameraPose) -> ProjectiveTransform:
    """The photo-plane of the pose: undistorted pixels -> metres on the wall plane Z = 0, with the
    covariance of its parameters (:func:`wall_covariance`) when the pose has one."""
    t = pose.plane_transform(0.0)
    cov = wall_covariance(pose)
    return t if cov is None else t.with_covariance(cov)


def locate_at_depth(pose: CameraPose, uu, Z) -> tuple[np.ndarray, np.ndarray | None]:
    """Facade (X, Y) where the rays of (N, 2) undistorted pixels cut the planes at heights ``Z``
    ((N,) or scalar metres off the wall, + towards the camera), and their (N, 2, 2) covariance
    in m^2 propagated from the pose covariance (None without one). NaN for a ray that meets its
    plane behind the camera."""
    uu = np.asarray(uu, np.float64).reshape(-1, 2)
    Z = np.broadcast_to(np.asarray(Z, np.float64), (len(uu),))
    XY = pose.intersect(uu, Z)
    if pose.covariance is None:
        return XY, None
    p, h = _params(pose), _steps(pose)
    J = np.empty((len(uu), 2, 6))
    for k in range(6):
        e = np.zeros(6)
        e[k] = h[k]
        hi = _pose(p + e, pose.camera).intersect(uu, Z)
        lo = _pose(p - e, pose.camera).intersect(uu, Z)
        J[:, :, k] = (hi - lo) / (2 * h[k])
    return XY, np.einsum("nik,kl,njl->nij", J, pose.covariance, J)


def _sigma(cov) -> np.ndarray:
    """(N, 2) standard deviations of (N, 2, 2) covariances."""
    return np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0))


def locate_undistorted(
    transform: ProjectiveTransform, pose: CameraPose | None, uu, depth, ok
) -> tuple[np.ndarray, np.ndarray, list[str | None]]:
    """Located points of (N, 2) undistorted pixels ``uu`` at ``depth`` (N,) metres off the wall
    plane: on the wall plane (depth 0) by the photo-plane ``transform`` and its covariance, off
    it by the camera ``pose`` (:func:`locate_at_depth`; None: unknown). ``ok`` (N,) marks the
    pixels that could be undistorted (the others are left to the caller).

    Returns (XY (N, 2) m, sigma (N, 2) m, NaN where unknown, notes: why a pixel ``ok`` could
    not be located, else None).
    """
    n = len(uu)
    XY, sigma = np.full((n, 2), np.nan), np.full((n, 2), np.nan)
    notes: list[str | None] = [None] * n
    wall, off = ok & (depth == 0), ok & (depth != 0)
    front = np.zeros(n, bool)
    front[wall] = transform.in_front(uu[wall])
    if front.any():
        XY[front], cov = transform.locate(uu[front])
        if cov is not None:
            sigma[front] = _sigma(cov)
    for k in np.flatnonzero(wall & ~front):
        notes[k] = "above the facade's horizon: this pixel does not see the facade"
    if off.any() and pose is None:
        for k in np.flatnonzero(off):
            notes[k] = (
                f"a depth of {depth[k]:+.3f} m off the wall plane needs the camera pose, which is "
                "unknown without a calibrated camera (--camera)"
            )
    elif off.any() and pose is not None:
        xy, cov = locate_at_depth(pose, uu[off], depth[off])
        XY[off] = xy
        if cov is not None:
            sigma[off] = _sigma(cov)
        for k, good in zip(np.flatnonzero(off), np.isfinite(xy).all(axis=1)):
            if not good:
                notes[k] = (
                    f"this pixel's ray does not meet the plane {depth[k]:+.3f} m off the wall in front of the camera"
                )
    return XY, sigma, notes


def resect_dropping(
    XYZ,
    uv,
    camera: BrownCamera,
    ids: Sequence[str],
    weights=None,
    *,
    alpha: float = 0.001,
    drop: bool = False,
) -> tuple[Resection, np.ndarray | None, tuple[DroppedPoint, ...], tuple[str, ...]]:
    """The resection of N control points, with ``drop``: remove the most significant flagged
    point and resect again until none is flagged (as :func:`rectify.quality.drop_outliers` does
    for the homography), keeping at least :data:`MIN_POINTS_AFTER_DROP` points.

    XYZ : (N, 3) facade metres; uv : (N, 2) raw photo pixels; weights : (N,) pixel weights or None.
    Returns (resection of the kept points, their weights or None, the dropped points in order
    with the evidence in metres, notes on why the search stopped early).
    """
    P = np.asarray(XYZ, np.float64).reshape(-1, 3)
    q = np.asarray(uv, np.float64).reshape(-1, 2)
    ids = [str(i) for i in ids]
    w = None if weights is None else np.asarray(weights, np.float64)
    keep = np.ones(len(P), bool)
    dropped: list[DroppedPoint] = []
    notes: list[str] = []
    while True:
        idx = np.flatnonzero(keep)
        res = resect(P[idx], q[idx], camera, [ids[k] for k in idx], None if w is None else w[idx], alpha=alpha)
        s = res.snooping
        worst = None if s is None or not drop else s.worst
        if s is None or worst is None:
            break
        if len(idx) - 1 < MIN_POINTS_AFTER_DROP:
            notes.append(
                f"point {res.ids[worst]} is flagged (F = {s.statistic[worst]:.1f} > {s.critical_value:.1f}) "
                f"but kept: removing it would leave {len(idx) - 1} points, fewer than {MIN_POINTS_AFTER_DROP} "
                "for a resection that can still be tested; measure more control points"
            )
            break
        loo = res.loo_residuals_m
        assert loo is not None  # a flagged point's F comes from its leave-one-out fit
        dropped.append(
            DroppedPoint(
                id=res.ids[worst],
                round=len(dropped) + 1,
                residual_m=(float(res.residuals_m[worst, 0]), float(res.residuals_m[worst, 1])),
                loo_residual_m=(float(loo[worst, 0]), float(loo[worst, 1])),
                statistic=float(s.statistic[worst]),
                critical_value=s.critical_value,
                p_value=float(s.p_value[worst]),
            )
        )
        keep[idx[worst]] = False
    if dropped and len(dropped) > 0.2 * len(P):
        notes.append(
            f"{len(dropped)} of {len(P)} control points were removed as blunders; that many suggests a "
            "systematic problem (wrong camera, points in the wrong frame) rather than isolated mistakes"
        )
    return res, None if w is None else w[keep], tuple(dropped), tuple(notes)


def resection_adjustment(
    res: Resection, uu, weights=None, *, dropped: tuple[DroppedPoint, ...] = (), notes: tuple[str, ...] = ()
) -> Adjustment:
    """The :class:`~rectify.quality.Adjustment` of a resection (module docstring).

    res : the resection of the control points kept; uu : (N, 2) their undistorted pixels;
    weights : (N,) the pixel weights it used (None: equal); dropped, notes : of
    :func:`resect_dropping`. ``cofactor_residuals`` is None (the resection's are in pixels).
    """
    uu = np.asarray(uu, np.float64).reshape(-1, 2)
    s = local_scale(res.pose, uu, res.XYZ[:, 2])
    sigma0_m = None if res.sigma0_px is None else float(res.sigma0_px * np.sqrt(np.mean(s**2)))
    W = np.ones((res.n, 2)) if weights is None else np.repeat(np.asarray(weights, np.float64)[:, None], 2, axis=1)
    transform = wall_transform(res.pose)
    v = res.residuals_m
    return Adjustment(
        transform=transform,
        ids=res.ids,
        src_px=_frozen(uu),
        dst_m=_frozen(res.XYZ[:, :2]),
        weights=_frozen(W / W.mean()),
        residuals=v,
        residual_norm=_frozen(np.hypot(v[:, 0], v[:, 1])),
        sigma0_m=sigma0_m,
        redundancy=res.redundancy,
        covariance=transform.covariance,
        redundancy_numbers=res.redundancy_numbers,
        loo_residuals=res.loo_residuals_m,
        snooping=res.snooping,
        dropped=dropped,
        notes=res.notes + notes,
    )


def resection_pixel_residuals(res: Resection, check) -> dict[str, float]:
    """id -> |v| photo pixels (computed - observed) under the resected pose: the control points
    of ``res`` and the ``check`` points (:class:`~rectify.points.ControlPoint` with X, Y,
    out_of_plane_m and raw pixels u, v)."""
    out = dict(zip(res.ids, res.residual_norm_px.tolist()))
    check = list(check)
    if check:
        XYZ = np.array([(p.X, p.Y, p.out_of_plane_m) for p in check], np.float64)
        v = res.pose.project(XYZ)[0] - np.array([(p.u, p.v) for p in check], np.float64)
        out.update(zip((p.id for p in check), np.hypot(v[:, 0], v[:, 1]).tolist()))
    return out


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a
