"""Camera pose of a photo: from the fitted homography (calibrated camera) or by resection.

Frames (docs/ARCHITECTURE.md):

- **facade frame** (X, Y, Z): metres, X right along the facade as seen from outside, Y up,
  Z = distance from the facade plane along its normal, positive towards the viewer
  (``FacadePlane.to_plane`` gives (X, Y) and Z = d for surveyed E, N, H).
- **camera frame**: OpenCV (x right, y down, z forward). ``x_cam = R (P - C)``; ``R``
  rotates facade -> camera, ``C`` is the projection centre in facade metres. A camera
  outside the facade has ``C[2] > 0``: that is the distance ``D`` to the plane.
- photo pixels (u, v): raw, distorted; undistorted pixels: the same K without distortion.

Pose from a homography (Zhang 2000, sec. 3.1; Hartley & Zisserman 2003, sec. 8.8).
The plane Z = 0 maps to undistorted pixels by ``G = K [r1 r2 t]`` up to scale, with
``t = -R C``. So ``M = K^-1 G = s [r1 r2 t]``. With noise the first two columns are not
exactly orthogonal nor of equal length: the nearest pair of orthonormal columns is the
polar factor ``Q = U V^T`` of the thin SVD ``[m1 m2] = U S V^T`` (the orthogonal
Procrustes solution), ``s`` the mean singular value, and ``r3 = r1 x r2``. The sign of
``M`` is chosen so that the facade points lie in front of the camera (positive depth).
``S[0] / S[1]`` should be 1: a ratio far from it says the calibration (focal length,
principal point) does not belong to this photo.

Resection (space resection, collinearity equations): the six pose parameters (rotation
vector and C) by Levenberg-Marquardt on the reprojection residuals in *photo* pixels,
``v = distort(K R (P - C)) - uv`` with the Brown model of :class:`~rectify.camera.BrownCamera`,
started from OpenCV's ``solvePnP`` (SQPnP) on undistorted pixels. Statistics as in
:mod:`rectify.quality`: redundancy r = 2n - 6, sigma0 (pixels), the parameter covariance
sigma0^2 (J'WJ)^-1, local redundancy numbers, leave-one-out residuals by refitting, and the
F-test of point removal (data snooping, F(2, r - 2), Bonferroni over the points). Each
residual is also given in object space: the observed ray cut with the plane parallel to
the facade through the point (metres on the facade at that point's depth), the quantity
a homography's residuals measure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import CameraError, DegenerateError, PointsError, SettingsError
from rectify.homography import ProjectiveTransform
from rectify.lsq import levenberg_marquardt
from rectify.quality import SnoopingTest, data_snooping, residual_stats
from rectify.surface import PlaneSurface

__all__ = ["CameraPose", "Resection", "pose_from_homography", "resect", "MIN_RESECTION_POINTS"]

#: A resection needs 4 points (3 give up to four solutions); LOO needs 5, the blunder test r >= 3.
MIN_RESECTION_POINTS = 4
LOO_REFIT_MAX = 100
_MAX_ITER = 100


def _rotation(rvec: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(rvec, np.float64).reshape(3, 1))[0]


def _rvec(R: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(R, np.float64))[0].ravel()


@dataclass(frozen=True, eq=False)
class CameraPose:
    """Exterior orientation of one photo in the facade frame.

    R : (3, 3) facade -> camera rotation (rows: camera x right, y down, z forward)
    C : (3,) projection centre, facade metres (X, Y, Z); Z > 0 outside the facade
    camera : BrownCamera — the (calibrated) interior orientation
    source : "homography" or "resection"
    covariance : (6, 6) or None — of (rotation vector [rad], C [m]) for a resection
    notes : remarks for the report (an inconsistent calibration, a mirrored fit ...)
    """

    R: np.ndarray
    C: np.ndarray
    camera: BrownCamera
    source: str
    covariance: np.ndarray | None = None
    notes: tuple[str, ...] = ()

    def __post_init__(self):
        R = np.array(self.R, np.float64).reshape(3, 3)
        C = np.array(self.C, np.float64).reshape(3)
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-8) or np.linalg.det(R) < 0:
            raise CameraError("camera pose: R is not a rotation matrix")
        if not np.isfinite(C).all():
            raise CameraError(f"camera pose: the projection centre {C.tolist()} is not finite")
        for a in (R, C):
            a.flags.writeable = False
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "C", C)

    # ------------------------------------------------------------------ geometry
    @property
    def t(self) -> np.ndarray:
        """(3,) OpenCV translation ``tvec = -R C``."""
        return -self.R @ self.C

    @property
    def distance_m(self) -> float:
        """D: distance of the projection centre from the facade plane, metres (signed:
        negative when the camera stands behind the plane, i.e. the fit is mirrored)."""
        return float(self.C[2])

    @property
    def foot_xy(self) -> tuple[float, float]:
        """(X, Y) of the camera's foot point: the projection centre dropped onto the plane."""
        return float(self.C[0]), float(self.C[1])

    @property
    def look_angle_deg(self) -> float:
        """Angle between the optical axis and the facade normal (0 = square-on), degrees."""
        return float(np.degrees(np.arccos(np.clip(-self.R[2, 2], -1.0, 1.0))))

    def to_camera(self, XYZ) -> np.ndarray:
        """(N, 3) facade metres -> (N, 3) camera frame metres (z = depth along the axis)."""
        P = np.asarray(XYZ, np.float64).reshape(-1, 3)
        return (P - self.C) @ self.R.T

    def project(self, XYZ) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) facade metres -> (photo pixels (N, 2), depth z (N,) metres).

        Pixels behind the camera (z <= 0) are NaN. Distortion by the Brown model."""
        uu, z = self.project_undistorted(XYZ)
        out = np.full_like(uu, np.nan)
        ok = np.isfinite(uu).all(axis=1)
        if ok.any():
            out[ok] = self.camera.distort(uu[ok])
        return out, z

    def project_undistorted(self, XYZ) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) facade metres -> (undistorted pixels (N, 2), depth (N,)); NaN behind."""
        Pc = self.to_camera(XYZ)
        z = Pc[:, 2]
        K = self.camera.K
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = Pc[:, 0] / z, Pc[:, 1] / z
        uu = np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=1)
        uu[~(z > 0)] = np.nan
        return uu, z

    def rays(self, uu) -> np.ndarray:
        """(N, 2) undistorted pixels -> (N, 3) ray directions in the facade frame (z_cam = 1)."""
        uu = np.asarray(uu, np.float64).reshape(-1, 2)
        c = self.camera
        y = (uu[:, 1] - c.cy) / c.fy
        x = (uu[:, 0] - c.cx - c.skew * y) / c.fx
        return np.stack([x, y, np.ones_like(x)], axis=1) @ self.R

    def intersect(self, uu, Z=0.0) -> np.ndarray:
        """(N, 2) undistorted pixels -> (N, 2) facade (X, Y) where their rays cut the plane
        at height ``Z`` ((N,) or scalar metres off the facade); NaN for rays parallel to it
        or meeting it behind the camera."""
        d = self.rays(uu)
        Z = np.broadcast_to(np.asarray(Z, np.float64), (len(d),))
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (Z - self.C[2]) / d[:, 2]
        XY = self.C[:2] + s[:, None] * d[:, :2]
        XY[~(s > 0)] = np.nan
        return XY

    def plane_transform(self, Z: float = 0.0) -> ProjectiveTransform:
        """Undistorted pixels -> facade metres on the plane at height Z: the photo-plane
        this pose implies (``K [r1 r2 Z r3 + t]`` inverted)."""
        G = self.camera.K @ np.column_stack([self.R[:, 0], self.R[:, 1], Z * self.R[:, 2] + self.t])
        H = np.linalg.inv(G)
        return ProjectiveTransform(H / H[2, 2], front_sign=int(np.sign(H[2, 2])))

    def to_dict(self) -> dict:
        """JSON-ready summary (camera position in facade metres, distance, look angle)."""
        d = {
            "source": self.source,
            "camera_position_m": [float(x) for x in self.C],
            "distance_to_plane_m": self.distance_m,
            "foot_point_m": list(self.foot_xy),
            "look_angle_deg": self.look_angle_deg,
            "rotation": self.R.tolist(),
            "rotation_note": "rows: camera x (right), y (down), z (view) axes in facade X, Y, Z",
            "frame_note": "facade frame: X right, Y up, Z towards the camera (metres)",
            "notes": list(self.notes),
        }
        if self.covariance is not None:
            d["sigma_position_m"] = [float(math.sqrt(max(self.covariance[k, k], 0.0))) for k in (3, 4, 5)]
        return d


def _require_calibrated(camera: BrownCamera | None) -> BrownCamera:
    if camera is None or not camera.calibrated:
        raise CameraError(
            "the camera pose needs a calibrated camera (--camera): with a nominal camera "
            "the focal length, and with it the distance to the facade, is unknown"
        )
    return camera


def pose_from_homography(surface: PlaneSurface, camera: BrownCamera, control_XY=None) -> CameraPose:
    """Camera pose from a photo-plane fit (see module docstring).

    surface : the facade plane of the fit (e.g. ``Solution.surface``, or
        ``PlaneSurface(adjustment.transform)``)
    camera : calibrated BrownCamera of the photo (same pixel frame as the fit)
    control_XY : (N, 2) facade metres of points that must lie in front of the camera
        (default: the facade origin)
    Raises CameraError for an uncalibrated camera.
    """
    camera = _require_calibrated(camera)
    M = surface.plane_in_camera(camera.K)
    U, S, Vt = np.linalg.svd(M[:, :2], full_matrices=False)
    Q = U @ Vt  # polar factor: orthonormal columns
    s = float(S.mean())
    r1, r2, t = Q[:, 0], Q[:, 1], M[:, 2] / s
    pts = np.zeros((1, 2)) if control_XY is None else np.asarray(control_XY, np.float64).reshape(-1, 2)
    # depth of each point: r1_z X + r2_z Y + t_z; flipping the sign of M flips all three
    depth = pts @ np.array([r1[2], r2[2]]) + t[2]
    if np.median(depth) < 0:
        r1, r2, t = -r1, -r2, -t
    R = np.column_stack([r1, r2, np.cross(r1, r2)])
    C = -R.T @ t
    notes = []
    ratio = float(S[0] / S[1])
    if ratio > 1.02:
        notes.append(
            f"the homography is not a perspective view of the plane with this calibration "
            f"(column norms differ by {100 * (ratio - 1):.1f} %): check the camera file belongs to "
            f"the photo and the control coordinates are in metres"
        )
    if C[2] < 0:
        notes.append(
            "the camera comes out behind the facade plane: the fit is mirrored "
            "(X runs right-to-left as seen in the photo)"
        )
    return CameraPose(R, C, camera, "homography", notes=tuple(notes))


# ====================================================================== resection
def _check_inputs(XYZ, uv, ids, weights):
    P = np.asarray(XYZ, np.float64)
    q = np.asarray(uv, np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or q.shape != (len(P), 2):
        raise PointsError(f"resection needs (N, 3) facade points and (N, 2) photo pixels, got {P.shape} and {q.shape}")
    n = len(P)
    ids = [f"#{i + 1}" for i in range(n)] if ids is None else [str(i) for i in ids]
    if len(ids) != n or len(set(ids)) != n:
        raise PointsError(f"resection: {len(ids)} ids for {n} points, or an id used twice")
    bad = ~(np.isfinite(P).all(axis=1) & np.isfinite(q).all(axis=1))
    if bad.any():
        raise PointsError(f"points {', '.join(ids[i] for i in np.flatnonzero(bad))} have NaN coordinates")
    if n < MIN_RESECTION_POINTS:
        raise DegenerateError(
            f"a resection needs at least {MIN_RESECTION_POINTS} control points with E, N, H; {n} given"
        )
    s = np.linalg.svd(P - P.mean(axis=0), compute_uv=False)
    if s[1] <= 1e-3 * s[0]:
        raise DegenerateError(
            f"the control points {', '.join(ids)} lie on one line in 3D; a resection "
            "needs points spread over the facade"
        )
    if weights is None:
        W = np.ones((n, 2))
    else:
        W = np.asarray(weights, np.float64)
        W = np.column_stack([W, W]) if W.shape == (n,) else W
        if W.shape != (n, 2) or not (np.isfinite(W) & (W > 0)).all():
            raise PointsError(f"resection weights must be {n} positive numbers")
        W = W / W.mean()
    return P, q, ids, W


def _residuals(p: np.ndarray, P: np.ndarray, q: np.ndarray, camera: BrownCamera) -> np.ndarray:
    """(N, 2) photo-pixel residuals, computed - observed, for parameters (rvec, C)."""
    Pc = (P - p[3:]) @ _rotation(p[:3]).T
    z = Pc[:, 2]
    K = camera.K
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = Pc[:, 0] / z, Pc[:, 1] / z
    uu = np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=1)
    out = camera.distort(uu) - q
    out[~(z > 0)] = 1e6  # behind the camera: a huge residual, never a solution
    return out


def _jacobian(p, P, q, camera, scale):
    """(N, 2, 6) central differences; steps 1e-6 rad and 1e-6 x the scene size."""
    J = np.empty((len(P), 2, 6))
    for k in range(6):
        h = 1e-6 if k < 3 else 1e-6 * scale
        e = np.zeros(6)
        e[k] = h
        J[:, :, k] = (_residuals(p + e, P, q, camera) - _residuals(p - e, P, q, camera)) / (2 * h)
    return J


def _levenberg_marquardt(p0, P, q, camera, W, scale):
    sw = np.sqrt(W)

    def converged(p, step, lam, drop, cost):
        return bool(
            np.abs(step[:3]).max() < 1e-12
            and np.abs(step[3:]).max() < 1e-12 * scale
            or (lam <= 1e-2 and drop <= 1e-15 * max(cost, 1e-300))
        )

    return levenberg_marquardt(
        p0,
        lambda p: (_residuals(p, P, q, camera) * sw).ravel(),
        lambda p: (_jacobian(p, P, q, camera, scale) * sw[:, :, None]).reshape(-1, 6),
        converged,
        max_iter=_MAX_ITER,
        failure=f"the resection did not converge in {_MAX_ITER} iterations; check the control points for gross errors",
    )


def _start(P, q, camera: BrownCamera, ids) -> np.ndarray:
    """(rvec, C) from OpenCV's SQPnP on undistorted pixels (centred object points)."""
    uu = camera.undistort(q, ids=ids)
    c = P.mean(axis=0)
    Pc = np.ascontiguousarray(P - c, dtype=np.float64)
    ok, rvec, tvec = cv2.solvePnP(
        Pc, np.ascontiguousarray(uu, dtype=np.float64), camera.K, None, flags=cv2.SOLVEPNP_SQPNP
    )
    if not ok:
        raise DegenerateError(
            "OpenCV's solvePnP found no camera pose for these control points; check "
            "that the pixels belong to the E, N, H of the same points"
        )
    R = _rotation(rvec)
    C = -R.T @ tvec.ravel() + c
    return np.concatenate([rvec.ravel(), C])


def _fit(P, q, camera, ids, W, p0=None):
    scale = float(np.sqrt(((P - P.mean(axis=0)) ** 2).sum(axis=1).mean())) or 1.0
    if p0 is None:
        p0 = _start(P, q, camera, ids)
    p = _levenberg_marquardt(p0, P, q, camera, W, scale)
    Pc = (P - p[3:]) @ _rotation(p[:3]).T
    if (Pc[:, 2] <= 0).any():
        raise DegenerateError("the resected camera has control points behind it; check the points")
    return p, scale


@dataclass(frozen=True, eq=False)
class Resection:
    """A least-squares space resection with its statistics (arrays read-only).

    pose : CameraPose (source "resection", with covariance when r > 0)
    ids : (N,); XYZ : (N, 3) facade metres; uv : (N, 2) photo pixels
    residuals_px : (N, 2) computed - observed photo pixels; residual_norm_px (N,)
    residuals_m : (N, 2) object-space residuals on the plane through each point parallel
        to the facade (observed ray cut minus the point's X, Y), metres
    sigma0_px : a-posteriori sigma0 in pixels (None when r = 0); redundancy r = 2N - 6
    redundancy_numbers : (N,) local redundancy per point (sums to r)
    loo_residuals_px, loo_residuals_m : (N, 2) of each point in the fit without it, or None
    snooping : SnoopingTest or None (r < 3); notes : tuple of str
    """

    pose: CameraPose
    ids: tuple[str, ...]
    XYZ: np.ndarray
    uv: np.ndarray
    residuals_px: np.ndarray
    residual_norm_px: np.ndarray
    residuals_m: np.ndarray
    sigma0_px: float | None
    redundancy: int
    redundancy_numbers: np.ndarray
    loo_residuals_px: np.ndarray | None
    loo_residuals_m: np.ndarray | None
    snooping: SnoopingTest | None
    notes: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return len(self.ids)

    @property
    def flagged_ids(self) -> tuple[str, ...]:
        if self.snooping is None:
            return ()
        return tuple(i for i, f in zip(self.ids, self.snooping.flagged) if f)

    def object_residuals(self, XYZ, uv, ids=None) -> np.ndarray:
        """(M, 2) metres: object-space residuals of other points (check points) under this pose."""
        uu = self.pose.camera.undistort(np.asarray(uv, np.float64).reshape(-1, 2), ids=ids)
        P = np.asarray(XYZ, np.float64).reshape(-1, 3)
        return self.pose.intersect(uu, P[:, 2]) - P[:, :2]

    def stats(self) -> dict:
        """:func:`rectify.quality.residual_stats` of the object-space residuals (metres)."""
        return residual_stats(self.residuals_m)

    def to_dict(self) -> dict:
        """JSON-ready: the pose, sigma0, per-point residuals, LOO and the blunder test."""
        points = []
        for k, pid in enumerate(self.ids):
            e = {
                "id": pid,
                "residual_px": float(self.residual_norm_px[k]),
                "residual_x_m": float(self.residuals_m[k, 0]),
                "residual_y_m": float(self.residuals_m[k, 1]),
                "residual_m": float(np.hypot(*self.residuals_m[k])),
                "Z_m": float(self.XYZ[k, 2]),
                "redundancy_number": float(self.redundancy_numbers[k]),
            }
            if self.loo_residuals_m is not None and np.isfinite(self.loo_residuals_m[k]).all():
                e["loo_residual_m"] = float(np.hypot(*self.loo_residuals_m[k]))
            if self.snooping is not None and np.isfinite(self.snooping.statistic[k]):
                e["test_statistic"] = float(self.snooping.statistic[k])
                e["outlier"] = bool(self.snooping.flagged[k])
            points.append(e)
        return {
            "pose": self.pose.to_dict(),
            "n_control": self.n,
            "redundancy": self.redundancy,
            "sigma0_px": self.sigma0_px,
            "statistics": self.stats(),
            "control": points,
            "flagged": list(self.flagged_ids),
            "notes": list(self.notes),
        }


def _frozen(a):
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def _loo(P, q, camera, ids, W, p_full):
    """Leave-one-out residuals (px and m) and v'Wv of each reduced fit."""
    n = len(P)
    loo_px, loo_m = np.full((n, 2), np.nan), np.full((n, 2), np.nan)
    omega_i = np.full(n, np.nan)
    notes = []
    for i in range(n):
        keep = np.arange(n) != i
        try:
            pi, _ = _fit(P[keep], q[keep], camera, [ids[k] for k in np.flatnonzero(keep)], W[keep], p_full)
        except DegenerateError as exc:
            notes.append(f"without point {ids[i]} the other points cannot fix the camera ({exc})")
            continue
        loo_px[i] = _residuals(pi, P[i : i + 1], q[i : i + 1], camera)[0]
        vi = _residuals(pi, P[keep], q[keep], camera)
        omega_i[i] = float((W[keep] * vi * vi).sum())
        pose_i = CameraPose(_rotation(pi[:3]), pi[3:], camera, "resection")
        loo_m[i] = pose_i.intersect(camera.undistort(q[i : i + 1]), P[i, 2])[0] - P[i, :2]
    return loo_px, loo_m, omega_i, notes


def resect(
    XYZ,
    uv,
    camera: BrownCamera,
    ids: Sequence[str] | None = None,
    weights=None,
    *,
    alpha: float = 0.001,
    loo: bool = True,
) -> Resection:
    """Resect the camera from N >= 4 control points known in 3D.

    XYZ : (N, 3) facade frame metres (X, Y, Z off the plane) — e.g. ``plane.to_plane(ENH)``
    uv : (N, 2) raw photo pixels (distorted); camera : calibrated BrownCamera of the photo
    weights : (N,) or (N, 2) relative weights 1/sigma_px^2 (default equal)
    alpha : family-wise significance of the blunder test; loo : compute leave-one-out fits

    Raises CameraError (no calibration, points beyond the fold), DegenerateError (fewer
    than 4 points, collinear points, no convergence), PointsError (shapes, NaN).
    """
    camera = _require_calibrated(camera)
    if not 0.0 < float(alpha) < 1.0:
        raise SettingsError(f"significance level alpha must be between 0 and 1, got {alpha}")
    P, q, ids, W = _check_inputs(XYZ, uv, ids, weights)
    n = len(P)
    p, scale = _fit(P, q, camera, ids, W)
    v = _residuals(p, P, q, camera)
    omega = float((W * v * v).sum())
    r = 2 * n - 6
    J = _jacobian(p, P, q, camera, scale)
    Jw = (J * np.sqrt(W)[:, :, None]).reshape(-1, 6)
    N = Jw.T @ Jw
    notes = []
    try:
        Qxx = np.linalg.inv(N)
    except np.linalg.LinAlgError:
        raise DegenerateError("the control points do not fix the camera (singular normal equations)") from None
    sigma0 = float(np.sqrt(omega / r)) if r > 0 else None
    cov = None if sigma0 is None else sigma0**2 * Qxx
    JQJ = np.einsum("nik,kl,njl->nij", J, Qxx, J)
    Qvv = -JQJ
    Qvv[:, 0, 0] += 1.0 / W[:, 0]
    Qvv[:, 1, 1] += 1.0 / W[:, 1]
    r_i = np.einsum("nii->n", Qvv * W[:, None, :])
    pose = CameraPose(_rotation(p[:3]), p[3:], camera, "resection", covariance=cov)
    uu = camera.undistort(q, ids=ids)
    v_m = pose.intersect(uu, P[:, 2]) - P[:, :2]
    loo_px = loo_m = None
    snoop = None
    if loo and n - 1 >= MIN_RESECTION_POINTS and n <= LOO_REFIT_MAX:
        loo_px, loo_m, omega_i, more = _loo(P, q, camera, ids, W, p)
        notes += more
        if r >= 3:
            snoop = data_snooping(omega, omega_i, r, n, float(alpha))
    if snoop is None:
        notes.append(
            f"the blunder test needs redundancy >= 3 (5 control points) and the leave-one-out "
            f"fits; redundancy is {r} with {n} points"
        )
    return Resection(
        pose=pose,
        ids=tuple(ids),
        XYZ=_frozen(P),
        uv=_frozen(q),
        residuals_px=_frozen(v),
        residual_norm_px=_frozen(np.hypot(v[:, 0], v[:, 1])),
        residuals_m=_frozen(v_m),
        sigma0_px=sigma0,
        redundancy=r,
        redundancy_numbers=_frozen(r_i),
        loo_residuals_px=None if loo_px is None else _frozen(loo_px),
        loo_residuals_m=None if loo_m is None else _frozen(loo_m),
        snooping=snoop,
        notes=tuple(notes),
    )
