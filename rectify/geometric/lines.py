"""Rectification from facade lines (part of :mod:`rectify.geometric`).

The user marks two or more lines that are horizontal on the facade and two or more
that are vertical (:func:`solve_from_lines`). In undistorted pixels (the camera's
distortion removed first) each family meets in a vanishing point, found by
least squares: with the lines as homogeneous vectors l_i (Hartley-normalised, unit
normal, each row scaled by the line's length so that its weight is length^2, the inverse
variance of its direction), the point v minimises sum (l_i . v)^2, |v| = 1 (SVD). The
residual of a line is the distance of its end points from the line through its midpoint
and the vanishing point, in pixels.

The facade -> photo homography is then G = [a h, b w, o] (Liebowitz & Zisserman 1998):
h and w are the images of the facade's X and Y points at infinity (the vanishing
points), o the image of the origin, a and b scale factors. The vanishing line h x w is
sent to infinity (affine rectification) and the two directions become the axes
(orthogonality). What is left is the aspect ratio and the scale:

- calibrated camera (K known): the directions d = K^-1 v are the facade axes in the
  camera frame; made exactly orthogonal (closest orthonormal pair, SVD) they give
  h = K r1, w = K r2 with a = b (the plane normal is n ~ K^T l_inf = r1 x r2), so the
  plane is rectified up to a similarity; one known distance fixes the scale.
- uncalibrated: a != b; a rectangle of known width and height, or two known distances
  in different directions, fix both.

Placement: with a known distance A-B, A is the origin; with a rectangle its lower-left
corner. X runs along the horizontal lines, to the right; Y up (as the photo is
*displayed*, ``orientation`` = EXIF tag); the result is never mirrored.
Uncertainty: Monte Carlo over the marked pixels (N(0, sigma_px) on every end point and
scale point, seeded) gives the covariance of a1..a8, so located points get sigma_X, sigma_Y.
:func:`solution_from_lines` wraps the result in a :class:`rectify.solution.Solution`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import NamedTuple, cast

import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import CameraError, DegenerateError, PointsError, SettingsError
from rectify.formats.photo import display_matrix
from rectify.geometric.inputs import FacadeLine, KnownDistance, KnownRectangle
from rectify.geometric.observations import line_observations, redundancy, scale_observations
from rectify.homography import ProjectiveTransform, hartley_normalisation
from rectify.points import ControlPoint, PointSet
from rectify.quality import Adjustment, check_residuals
from rectify.solution import Solution, SolveSettings

DEFAULT_SIGMA_PX = 1.0  # pixels: a line end or corner marked by hand
MC_SAMPLES = 200
MIN_LINE_PX = 5.0


# ============================================================================ lines -> homography
def vanishing_point(seg: np.ndarray, T: np.ndarray):
    """seg (N, 4) undistorted px -> (v (3,) homogeneous px, unit norm; residual_px (N,);
    conditioning s2/s1 of the line matrix: 0 when the lines coincide)."""
    n = len(seg)
    p1 = np.c_[seg[:, :2], np.ones(n)] @ T.T
    p2 = np.c_[seg[:, 2:], np.ones(n)] @ T.T
    L = np.cross(p1, p2)
    length = np.hypot(*(p2[:, :2] - p1[:, :2]).T)
    A = L / np.hypot(L[:, 0], L[:, 1])[:, None] * length[:, None]
    _, s, Vt = np.linalg.svd(A)
    v = np.linalg.solve(T, Vt[-1])
    v /= np.linalg.norm(v)
    mid = np.c_[(seg[:, :2] + seg[:, 2:]) / 2, np.ones(n)]
    through = np.cross(mid, v)  # the line through each midpoint and the vanishing point
    res = np.abs(np.einsum("ij,ij->i", through, np.c_[seg[:, :2], np.ones(n)])) / np.hypot(*through[:, :2].T)
    return v, res, float(s[1] / s[0])


def _dehom(G_inv: np.ndarray, uv: np.ndarray) -> np.ndarray:
    q = np.c_[uv, np.ones(len(uv))] @ G_inv.T
    return q[:, :2] / q[:, 2:]


def _facade_axes(vh: np.ndarray, vv: np.ndarray, K):
    """(h, w, orthogonality_deg): the images of the facade's X and Y points at infinity.
    Calibrated (K (3, 3)): the directions K^-1 v made exactly orthogonal (closest
    orthonormal pair, SVD), and their departure from 90 degrees; uncalibrated (K None):
    the vanishing points themselves, orthogonality None."""
    if K is None:
        return vh.copy(), vv.copy(), None
    Ki = np.linalg.inv(K)
    dh, dv = Ki @ vh, Ki @ vv
    dh, dv = dh / np.linalg.norm(dh), dv / np.linalg.norm(dv)
    ortho = 90.0 - math.degrees(math.acos(min(1.0, abs(float(dh @ dv)))))
    U, _, Vt = np.linalg.svd(np.column_stack([dh, dv]), full_matrices=False)
    R = U @ Vt  # closest orthonormal pair spanning the same plane
    return K @ R[:, 0], K @ R[:, 1], ortho


def _unmirrored_axes(h: np.ndarray, w: np.ndarray, o: np.ndarray, disp: np.ndarray):
    """(h, w) with signs such that +Y points up in the displayed photo at the origin pixel
    ``o`` and (X, Y) is not mirrored; disp : (2, 2) raw -> display directions."""
    axis = lambda vec: disp @ (vec[:2] - vec[2] * o[:2])  # noqa: E731 - image direction at o, displayed
    if axis(w)[1] > 0:  # +Y must point up in the displayed photo
        w = -w
    ex, ey = axis(h), axis(w)
    if ex[0] * ey[1] - ex[1] * ey[0] > 0:  # (X, Y) with v down: an unmirrored view has det < 0
        h = -h
    return h, w


def _aspect_scales(delta: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    """(sx, sy) fitting the known distances d (K,) to the affine facade offsets delta (K, 2)
    without a calibration: linear least squares on sx^2, sy^2, then Gauss-Newton on
    d_k - sqrt((sx dx)^2 + (sy dy)^2)."""
    M = delta**2 / (d**2)[:, None]
    sv = np.linalg.svd(M, compute_uv=False)
    if sv[-1] < 1e-3 * sv[0]:
        raise DegenerateError(
            "the known distances all run in one direction, so they cannot fix the aspect "
            "ratio; add one that is mostly horizontal and one mostly vertical"
        )
    s2 = np.linalg.lstsq(M, np.ones(len(d)), rcond=None)[0]
    if not (s2 > 0).all():
        raise DegenerateError(
            "the known distances contradict each other (no aspect ratio fits them); "
            "check the distances and their points"
        )
    sx, sy = np.sqrt(s2)
    for _ in range(10):
        pred = np.hypot(sx * delta[:, 0], sy * delta[:, 1])
        J = np.column_stack([sx * delta[:, 0] ** 2 / pred, sy * delta[:, 1] ** 2 / pred])
        step = np.linalg.lstsq(J, d - pred, rcond=None)[0]
        sx, sy = sx + step[0], sy + step[1]
        if np.abs(step).max() < 1e-12 * max(sx, sy):
            break
    return sx, sy


def _scale_by_distances(Gi: np.ndarray, pairs, K):
    """(H (3, 3) undistorted px -> m, scale residuals (K,) m) from the affinely rectified
    ``Gi`` and known distances [(a (2,), b (2,), d)] (undistorted px, metres)."""
    q = [(_dehom(Gi, a[None])[0], _dehom(Gi, b[None])[0], d) for a, b, d in pairs]
    delta = np.array([qb - qa for qa, qb, _ in q])
    d = np.array([x[2] for x in q])
    if K is not None:
        L = np.hypot(*delta.T)
        sx = sy = float(d @ L / (L @ L))
    else:
        if len(pairs) < 2:
            raise DegenerateError(
                "without a calibrated camera one known distance cannot fix the aspect ratio "
                "of the facade; give a rectangle of known width and height, a second "
                "distance in the other direction, or the camera calibration (--camera)"
            )
        sx, sy = _aspect_scales(delta, d)
    return np.diag([sx, sy, 1.0]) @ Gi, np.hypot(sx * delta[:, 0], sy * delta[:, 1]) - d


def _scale_by_rectangle(Gi: np.ndarray, corners: np.ndarray, W: float, Hh: float, K):
    """(H, corner residuals (4,) m, quadrant of each corner) from the affinely rectified
    ``Gi`` and a rectangle W x Hh metres with corners (4, 2) undistorted px."""
    q = _dehom(Gi, corners)
    ang = np.degrees(np.arctan2(*(q - q.mean(axis=0))[:, ::-1].T)) % 360.0
    quad = (ang // 90).astype(int)  # 0: upper right, 1: upper left, 2: lower left, 3: lower right
    if sorted(quad) != [0, 1, 2, 3]:
        raise DegenerateError(
            "the four rectangle corners do not form a rectangle with horizontal and vertical "
            "sides (as the lines define them); check the corners"
        )
    target = {0: (W, Hh), 1: (0.0, Hh), 2: (0.0, 0.0), 3: (W, 0.0)}
    XY = np.array([target[k] for k in quad])
    if K is not None:  # X = s x' + tx, Y = s y' + ty
        A = np.zeros((8, 3))
        A[:4, 0], A[:4, 1], A[4:, 0], A[4:, 2] = q[:, 0], 1.0, q[:, 1], 1.0
        s, tx, ty = np.linalg.lstsq(A, np.r_[XY[:, 0], XY[:, 1]], rcond=None)[0]
        sx = sy = s
    else:
        sx, tx = np.linalg.lstsq(np.c_[q[:, 0], np.ones(4)], XY[:, 0], rcond=None)[0]
        sy, ty = np.linalg.lstsq(np.c_[q[:, 1], np.ones(4)], XY[:, 1], rcond=None)[0]
    Hm = np.array([[sx, 0.0, tx], [0.0, sy, ty], [0.0, 0.0, 1.0]]) @ Gi
    return Hm, np.hypot(*(_dehom(Hm, corners) - XY).T), quad


def _lines_homography(hseg, vseg, K, scale, disp, ids=None):
    """The core, shared by the nominal solution and every Monte Carlo sample.

    hseg, vseg : (Nh, 4), (Nv, 4) undistorted px; K : (3, 3) or None (uncalibrated)
    scale : ("distance", [(a (2,), b (2,), d)]) or ("rectangle", corners (4, 2), W, H), undistorted px
    disp : (2, 2) raw -> display directions. Returns (H (3, 3) px -> m, details dict).
    """
    T = hartley_normalisation(np.vstack([hseg[:, :2], hseg[:, 2:], vseg[:, :2], vseg[:, 2:]]))
    vh, res_h, cond_h = vanishing_point(hseg, T)
    vv, res_v, cond_v = vanishing_point(vseg, T)
    for cond, fam in ((cond_h, "horizontal"), (cond_v, "vertical")):
        if cond < 1e-6:
            raise DegenerateError(
                f"the {fam} lines all lie on one straight line; mark lines at different "
                "heights (horizontal) or positions (vertical) of the facade"
            )
    Tvh, Tvv = T @ vh, T @ vv
    if np.linalg.norm(np.cross(Tvh / np.linalg.norm(Tvh), Tvv / np.linalg.norm(Tvv))) < 1e-3:
        raise DegenerateError(
            "the horizontal and the vertical lines meet in the same vanishing point; check the h/v labels of the lines"
        )
    h, w, ortho = _facade_axes(vh, vv, K)
    o = np.append(scale[1][0][0] if scale[0] == "distance" else np.mean(scale[1], axis=0), 1.0)
    h, w = _unmirrored_axes(h, w, o, disp)
    Gi = np.linalg.inv(np.column_stack([h, w, o]))
    info = {"vp_h": vh, "vp_v": vv, "residual_h_px": res_h, "residual_v_px": res_v, "orthogonality_deg": ortho}
    if scale[0] == "distance":
        Hm, info["scale_residuals_m"] = _scale_by_distances(Gi, scale[1], K)
    else:
        Hm, info["scale_residuals_m"], info["rectangle_order"] = _scale_by_rectangle(Gi, *scale[1:], K)
    if abs(Hm[2, 2]) < 1e-12 * np.abs(Hm).max():
        raise DegenerateError("the photo origin pixel lies on the facade's vanishing line; crop the photo")
    return Hm / Hm[2, 2], info


class LineRectification(NamedTuple):
    """Result of :func:`solve_from_lines`: ``transform`` (undistorted px -> facade m, with
    the Monte Carlo covariance of a1..a8), ``points`` (virtual control points: line end and
    scale points with their facade X, Y; exact by construction), ``info`` (for the report)."""

    transform: ProjectiveTransform
    points: PointSet
    info: dict


@dataclasses.dataclass(frozen=True)
class _Marks:
    """The marked pixels of a line rectification and how they make a homography.

    raw : (2 Nl + Ns, 2) raw px: every line's first ends, then its second ends, then the
    scale points; ids : their names; is_h : (Nl,) horizontal lines; kind : "distance" |
    "rectangle"; scale : the KnownDistance list or the KnownRectangle; pairs : per
    distance the indices of its two scale points; K : (3, 3) or None; disp : (2, 2)."""

    lines: list
    raw: np.ndarray
    ids: list
    is_h: np.ndarray
    kind: str
    scale: Sequence[KnownDistance] | KnownRectangle
    pairs: list
    K: np.ndarray | None
    disp: np.ndarray

    def homography(self, uu: np.ndarray, factor=None):
        """:func:`_lines_homography` of the undistorted marks uu (like ``raw``), the scale
        lengths multiplied by ``factor`` (per distance, or (width, height); None: 1)."""
        nl = len(self.lines)
        seg = np.c_[uu[:nl], uu[nl : 2 * nl]]
        s = uu[2 * nl :]
        sc: tuple
        if self.kind == "distance":
            dists = cast(Sequence[KnownDistance], self.scale)  # kind "distance": _scale_points gave a list of them
            f = np.ones(len(dists)) if factor is None else factor
            sc = (
                "distance",
                [(s[i], s[j], d.distance_m * f[k]) for k, ((i, j), d) in enumerate(zip(self.pairs, dists))],
            )
        else:
            rect = cast(KnownRectangle, self.scale)  # kind "rectangle": _scale_points gave the rectangle
            f = (1.0, 1.0) if factor is None else factor
            sc = ("rectangle", s, rect.width_m * f[0], rect.height_m * f[1])
        return _lines_homography(seg[self.is_h], seg[~self.is_h], self.K, sc, self.disp)

    def scale_factor(self, rng):
        """One Monte Carlo draw of the scale lengths' relative error (their stated sigma_m)."""
        if self.kind == "distance":
            dists = cast(Sequence[KnownDistance], self.scale)  # kind "distance": _scale_points gave a list of them
            return 1.0 + np.array([rng.normal(0.0, (d.sigma_m or 0.0) / d.distance_m) for d in dists])
        rect = cast(KnownRectangle, self.scale)  # kind "rectangle": _scale_points gave the rectangle
        s_m = rect.sigma_m or 0.0
        return 1.0 + rng.normal(0.0, 1.0, 2) * s_m / np.array([rect.width_m, rect.height_m])


def _check_lines(lines: list, sigma_px: float, source: str) -> tuple[int, int]:
    """(number of horizontal, vertical lines) after checking that there are 2 of each,
    none shorter than MIN_LINE_PX, and a positive sigma_px."""
    n_h = sum(ln.direction == "h" for ln in lines)
    n_v = len(lines) - n_h
    if n_h < 2 or n_v < 2:
        raise PointsError(
            f"{source + ': ' if source else ''}{n_h} horizontal and {n_v} vertical line(s) given; "
            "at least 2 of each are needed (lines that are horizontal and vertical on the facade)"
        )
    for ln in lines:
        if math.hypot(ln.u2 - ln.u1, ln.v2 - ln.v1) < MIN_LINE_PX:
            raise PointsError(
                f"line {ln.id}{f' (line {ln.line})' if ln.line else ''} is shorter than "
                f"{MIN_LINE_PX:g} px; mark the whole edge"
            )
    if not (sigma_px > 0):
        raise SettingsError(f"sigma_px must be positive, got {sigma_px}")
    return n_h, n_v


def _scale_points(
    scale_by,
) -> tuple[Sequence[KnownDistance] | KnownRectangle, str, np.ndarray, list[str], list[tuple[int, int]]]:
    """(scale, kind, points (Ns, 2) px, ids, pairs) of the scale input: each scale point
    once (two distances from A share A); pairs index the points of each distance."""
    if isinstance(scale_by, KnownDistance):
        scale_by = [scale_by]
    if isinstance(scale_by, KnownRectangle):
        sp = np.array(scale_by.corners, float).reshape(-1, 2)
        if sp.shape != (4, 2) or not (scale_by.width_m > 0 and scale_by.height_m > 0):
            raise SettingsError("a rectangle needs 4 corner pixels and a positive width and height (metres)")
        return scale_by, "rectangle", sp, list(scale_by.ids), []
    if not (isinstance(scale_by, (list, tuple)) and scale_by and all(isinstance(d, KnownDistance) for d in scale_by)):
        raise SettingsError("scale_by must be a KnownDistance, a list of them, or a KnownRectangle")
    if any(not (d.distance_m > 0) for d in scale_by):
        raise SettingsError("known distances must be positive (metres)")
    where: dict[str, int] = {}
    pts_sp: list[np.ndarray] = []
    pairs: list[tuple[int, int]] = []
    for d in scale_by:
        for pid, px in zip(d.ids, (d.a, d.b)):
            if pid in where and np.hypot(*(np.asarray(px, float) - pts_sp[where[pid]])) > 1e-9:
                raise SettingsError(f"scale point {pid!r} is given at two different pixels")
            if pid not in where:
                where[pid] = len(pts_sp)
                pts_sp.append(np.asarray(px, float))
        pairs.append((where[d.ids[0]], where[d.ids[1]]))
    return scale_by, "distance", np.array(pts_sp), list(where), pairs


def _monte_carlo(marks: _Marks, uu: np.ndarray, undistort, sigma_px: float, n_samples: int, seed: int):
    """(samples (S, 8) of a1..a8, number of degenerate draws): N(0, sigma_px) on every
    marked pixel and the scale lengths' stated sigma, seeded."""
    rng = np.random.default_rng(seed)
    samples: list[np.ndarray] = []
    failed = 0
    if n_samples <= 0:
        return samples, failed
    raw = marks.raw
    noisy = raw[None] + rng.normal(0.0, sigma_px, (n_samples,) + raw.shape)
    try:
        noisy_uu = undistort(noisy.reshape(-1, 2)).reshape(noisy.shape)
    except CameraError:  # a sample beyond the fold: perturb the undistorted points instead
        noisy_uu = uu[None] + (noisy - raw[None])
    for k in range(n_samples):
        factor = marks.scale_factor(rng)
        try:
            Hk, _ = marks.homography(noisy_uu[k], factor)
        except DegenerateError:
            failed += 1
            continue
        samples.append(Hk.ravel()[:8])
    return samples, failed


def solve_from_lines(
    lines: Sequence[FacadeLine],
    camera: BrownCamera | None,
    image_size: tuple[int, int],
    scale_by,
    *,
    sigma_px: float = DEFAULT_SIGMA_PX,
    n_samples: int = MC_SAMPLES,
    seed: int = 0,
    orientation: int = 1,
    source: str = "",
) -> LineRectification:
    """Rectify a facade from horizontal and vertical lines plus a scale.

    lines : at least 2 with direction "h" and 2 with "v", raw photo pixels
    camera : calibration (distortion removed, K used when ``camera.calibrated``) or None
    image_size : (width, height) of the photo; scale_by : KnownDistance, a list of
        KnownDistance (the first one's A is the origin), or KnownRectangle
    sigma_px : marking precision of every end point and scale point (Monte Carlo), pixels
    n_samples, seed : Monte Carlo samples (0: no covariance) and random seed
    orientation : EXIF orientation of the photo: "up" is up as displayed
    Raises PointsError (too few or too short lines), DegenerateError (configuration),
    SettingsError (scale), CameraError (points beyond the calibration).
    """
    w_img, h_img = (int(x) for x in image_size)
    cam = camera.fit_to_image(w_img, h_img) if camera is not None else None
    lines = list(lines)
    n_h, n_v = _check_lines(lines, sigma_px, source)
    scale, kind, sp, sp_ids, pairs = _scale_points(scale_by)
    raw_lines = np.array([[ln.u1, ln.v1, ln.u2, ln.v2] for ln in lines], float)
    marks = _Marks(
        lines=lines,
        raw=np.vstack([raw_lines[:, :2], raw_lines[:, 2:], sp]),
        ids=[f"{ln.id}.1" for ln in lines] + [f"{ln.id}.2" for ln in lines] + sp_ids,
        is_h=np.array([ln.direction == "h" for ln in lines]),
        kind=kind,
        scale=scale,
        pairs=pairs,
        K=cam.K if cam is not None and cam.calibrated else None,
        disp=display_matrix(orientation),
    )

    def undistort(pts, ids=None):
        return pts if cam is None or not cam.has_distortion else cam.undistort(pts, ids=ids)

    uu = undistort(marks.raw, marks.ids)
    H, det = marks.homography(uu)
    den = np.c_[uu, np.ones(len(uu))] @ H[2]
    if not ((den > 0).all() or (den < 0).all()):
        raise DegenerateError(
            "the vanishing line of the facade crosses the marked lines; check the h/v labels "
            "and that all lines lie on the facade plane"
        )
    transform = ProjectiveTransform(H, front_sign=int(np.sign(den[0])))
    samples, failed = _monte_carlo(marks, uu, undistort, sigma_px, n_samples, seed)
    if len(samples) >= 20:
        transform = ProjectiveTransform(
            H, covariance=np.cov(np.array(samples), rowvar=False), front_sign=transform.front_sign
        )
    XY = transform(uu)
    pts = tuple(
        ControlPoint(pid, float(p[0]), float(p[1]), float(q[0]), float(q[1]))
        for pid, p, q in zip(marks.ids, marks.raw, XY)
    )
    try:
        points = PointSet(pts, source=source)
    except PointsError as err:
        raise PointsError(f"{err} (scale point ids must differ from each other)") from None
    info = _lines_info(marks, uu, det, (n_h, n_v), sigma_px, (len(samples), failed, n_samples, seed), sp_ids, XY)
    return LineRectification(transform, points, info)


def _lines_info(marks: _Marks, uu: np.ndarray, det: dict, counts, sigma_px: float, mc, sp_ids, XY) -> dict:
    """The report section of a line rectification: per-line residuals, vanishing points,
    scale residuals, the observations with their facade residuals and the redundancy
    (:mod:`rectify.geometric.observations`), the a-posteriori sigma of the marks, Monte Carlo
    counts, warnings. counts : (n_h, n_v); mc : (samples, failed, n_samples, seed);
    XY : (2 Nl + Ns, 2) facade metres of the marks."""
    lines, is_h, nl = marks.lines, marks.is_h, len(marks.lines)
    n_h, n_v = counts
    n_used, failed, n_samples, seed = mc
    res = np.r_[det["residual_h_px"], det["residual_v_px"]]
    order = np.r_[np.flatnonzero(is_h), np.flatnonzero(~is_h)]
    per_line: list[dict | None] = [None] * nl
    for r, i in zip(res, order):
        ln = lines[i]
        per_line[i] = {
            "id": ln.id,
            "direction": ln.direction,
            "length_px": float(np.hypot(*(uu[i] - uu[nl + i]))),
            "residual_px": float(r),
        }
    dof = n_h + n_v - 4  # each family's vanishing point takes 2
    # a line's end point residual is (e1 - e2) / 2 of the end points' offsets: variance sigma^2 / 2
    sigma_est = float(np.sqrt(2.0 * (res**2).sum() / dof)) if dof > 0 else None
    scale_res = det["scale_residuals_m"]
    n_scale = len(scale_res) if marks.kind == "distance" else len(sp_ids)
    red = redundancy(n_h, n_v, marks.kind, n_scale, marks.K is not None)
    return {
        "method": "lines",
        "calibrated": marks.K is not None,
        "n_lines": {"h": int(n_h), "v": int(n_v)},
        "vanishing_points": {"h": det["vp_h"].tolist(), "v": det["vp_v"].tolist()},
        "vanishing_points_note": "homogeneous undistorted pixels (unit norm); third component 0 = at infinity",
        "lines": per_line,
        "line_rms_px": {
            "h": float(np.sqrt(np.mean(det["residual_h_px"] ** 2))),
            "v": float(np.sqrt(np.mean(det["residual_v_px"] ** 2))),
        },
        "orthogonality_deg": det["orthogonality_deg"],
        "scale": {"kind": marks.kind, "ids": sp_ids, "residuals_m": scale_res.tolist()},
        "observations": line_observations(lines, is_h, XY[: 2 * nl])
        + scale_observations(marks.kind, marks.scale, sp_ids, marks.pairs, scale_res),
        "redundancy": red["total"],
        "redundancy_by": {"lines": red["lines"], "scale": red["scale"]},
        "sigma_px": float(sigma_px),
        "sigma_px_estimated": sigma_est,
        "monte_carlo": {"samples": n_used, "failed": failed, "seed": seed},
        "warnings": _lines_warnings(
            sigma_est, dof, sigma_px, det["orthogonality_deg"], failed, n_samples, marks.K is None
        ),
    }


def _lines_warnings(
    sigma_est, dof: int, sigma_px: float, ortho, failed: int, n_samples: int, uncalibrated: bool
) -> list[str]:
    """Sentences for the user: lines that miss their vanishing points, calibrated
    directions far from orthogonal, fragile Monte Carlo, no calibration."""
    warnings = []
    if sigma_est is not None and dof >= 4 and sigma_est > 3.0 * sigma_px:
        warnings.append(
            f"the lines miss their vanishing points by more than sigma_px = {sigma_px:g} px suggests "
            f"(estimated {sigma_est:.2f} px): a line is mislabelled, not straight on the facade, or "
            "the lens distortion is not corrected"
        )
    if ortho is not None and abs(ortho) > 3.0:
        warnings.append(
            f"with the calibration the horizontal and vertical lines are {90 - ortho:.1f} "
            "degrees apart instead of 90: check the lines, their labels and the calibration"
        )
    if failed > 0.05 * max(1, n_samples):
        warnings.append(
            f"{failed} of {n_samples} Monte Carlo samples were degenerate: the geometry is fragile; "
            "mark longer lines farther apart"
        )
    if uncalibrated:
        warnings.append(
            "no calibrated camera: lens distortion is not removed and the aspect ratio comes from the scale input only"
        )
    return warnings


# ============================================================================ solution
def solution_from_lines(
    rect: LineRectification,
    camera: BrownCamera | None,
    image_size,
    settings=None,
    *,
    check: PointSet | None = None,
    image_info: dict | None = None,
    locate=None,
):
    """A :class:`rectify.solution.Solution` for a line-based rectification, so that the usual
    report, raster and verdict follow. The virtual control points have zero residuals by
    construction (reported as such, redundancy 0); accuracy comes from ``check`` points
    (facade X, Y in the same datum), precision from the Monte Carlo covariance (``locate``).
    ``report["geometric"] = rect.info`` is added by :func:`geometric_report`.
    """
    settings = settings or SolveSettings()
    w, h = (int(x) for x in image_size)
    cam = camera.fit_to_image(w, h) if camera is not None else BrownCamera.uncalibrated(w, h)
    pts = rect.points.points + (tuple(p for p in check if p.role == "check") if check is not None else ())
    points = PointSet(pts, source=rect.points.source)
    points.check_inside(w, h)
    tol = settings.tolerance_m()
    t = rect.transform
    ctrl = points.control
    uu = cam.undistort(points.uv("control"), ids=[p.id for p in ctrl])
    v = t(uu) - points.XY("control")
    adj = Adjustment(
        transform=t,
        ids=tuple(p.id for p in ctrl),
        src_px=uu,
        dst_m=points.XY("control"),
        weights=np.ones((len(ctrl), 2)),
        residuals=v,
        residual_norm=np.hypot(*v.T),
        sigma0_m=None,
        redundancy=0,
        covariance=t.covariance,
        redundancy_numbers=np.zeros(len(ctrl)),
        loo_residuals=None,
        snooping=None,
        notes=(
            "control points are virtual (line end points and scale points mapped by the line-based "
            "transform): their residuals are zero by construction",
        ),
    )
    k_ids = tuple(p.id for p in points.check)
    k_res = (
        check_residuals(t, cam.undistort(points.uv("check"), ids=list(k_ids)), points.XY("check"))
        if k_ids
        else np.zeros((0, 2))
    )
    warnings = list(rect.info.get("warnings", []))
    if not k_ids:
        warnings.append(
            "no check points: the residuals of the virtual control points are zero by construction, "
            "so the verdict says nothing about accuracy; see sigma_X, sigma_Y of located points"
        )
    sol = Solution(
        points=points,
        camera=cam,
        image_size=(w, h),
        settings=settings,
        adjustment=adj,
        check_ids=k_ids,
        check_residuals=k_res,
        tolerance_m=tol,
        warnings=tuple(warnings),
        image_info=dict(image_info or {}),
    )
    if locate:
        sol = dataclasses.replace(sol, located=tuple(sol.locate(locate)))
    return sol
