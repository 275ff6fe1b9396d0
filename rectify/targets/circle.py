"""Circular targets: sub-pixel ellipse fit and the image of the circle's centre.

A disc on the facade images (after the lens distortion is removed) as an ellipse, but the
centre of that ellipse is *not* the image of the disc's centre: perspective moves it
toward the vanishing line by up to a pixel on an oblique view. The image of the centre is
the pole of the facade's vanishing line l with respect to the imaged conic C (the centre
of a circle is the pole of the line at infinity, and poles and polars are projective):

    c ~ C^-1 l,     l = the horizon of the facade (a7, a8, 1) in undistorted pixels.

Only l is needed, not the whole homography, so a rough fit is enough (a 1 % error of the
horizon moves c by 1 % of the bias). Without a horizon the ellipse centre C^-1 (0, 0, 1)
is returned.

Edges: only the disc's edge is measured, against its own ring, so whatever lies behind the
target (masonry, dark or reflective glass, a white frame under half of it) does not move the
centre, and either polarity works. Grey profiles are sampled every 0.1 px along rays from
the start through the expected ellipse. The disc's level is the median of the inner half,
the ring's level the upper quartile of what each ray reaches beyond the disc (on rays where
the background matches the ring the ring shows its full level; on rays where it matches the
disc a thin blurred ring shows less). The edge on a ray is its first crossing of the mid
level going outward, and only where the profile goes on to show the ring, so a background
edge is never taken. Where the ring reaches less than 0.9 of its contrast (a thin ring
blurred into a background like the disc, which pulls the mid-level crossing inward), the
edge is refitted with a blurred disc + ring + local background profile model of that ray
(:func:`_ring_model_edges`). Edge points are undistorted with the camera, the conic is
fitted by algebraic least squares on Hartley-normalised points, points more than 3 MAD off
the conic are dropped (twice: a frame edge or a reflection crossing the ring leaves a few
outliers), and the fit is repeated. The whole is done twice, the second time from the first
fit's centre and ellipse.

Precision: each edge point is off the conic by its radial residual; for K independent
points the centre of a fitted circle has variance 2 s^2 / K per coordinate, with s the RMS
residual. Edge samples closer than :data:`EDGE_CORRELATION_PX` along the rim share their
pixels, so K counts at most one sample per that length of perimeter.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import CameraError
from rectify.targets.records import FOLD, NOT_FOUND, OUTSIDE, TOO_SMALL, Refinement, closest_in_gate
from rectify.targets.sampling import inside, sample

#: Perimeter length (pixels) that one independent edge sample spans.
EDGE_CORRELATION_PX = 1.5
#: Smallest disc radius measured, pixels.
MIN_RADIUS_PX = 3.0
#: Grey-level difference between disc and ring needed, 8-bit levels.
MIN_CONTRAST = 30.0
#: Precision floor, pixels (what a noise-free rendered disc still leaves; measured).
FLOOR_PX = 0.005


def _shape(radius) -> np.ndarray:
    """(2, 2) pixels: a float radius as r I, or a (2, 2) shape (image of the unit disc) as is."""
    A = np.asarray(radius, np.float64)
    return A * np.eye(2) if A.ndim == 0 else A.reshape(2, 2)


def _profiles(
    gray: np.ndarray, c: np.ndarray, A: np.ndarray, step_px: float = 0.1, apart_px: float = 0.7
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (n,), directions (k, 2) px per unit t, grey profiles (k, n)) along rays from ``c``
    through the ellipse {c + A x : |x| = 1}: ray i samples c + t dirs[i], t in [0.2, 1.8]
    (t = 1 on the ellipse), at most ``step_px`` apart, the rays ``apart_px`` apart on the rim."""
    major = float(np.linalg.svd(A, compute_uv=False)[0])
    perim = 2 * np.pi * math.sqrt(abs(np.linalg.det(A)))
    k = int(np.clip(perim / apart_px, 24, 720))
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    dirs = np.stack([np.cos(ang), np.sin(ang)], 1) @ A.T
    t = np.linspace(0.2, 1.8, int(np.clip(math.ceil(1.6 * major / step_px), 33, 241)) + 1)
    prof = sample(gray, c + t[None, :, None] * dirs[:, None, :])
    return t, dirs, prof


def _levels(t: np.ndarray, prof: np.ndarray) -> tuple[float, float, float]:
    """(disc level, ring level, spread of the disc) from ray profiles (:func:`_profiles`).

    The disc level is the median inside t <= 0.5. The ring is what each ray first meets
    beyond the disc: its level on one ray is the profile's extreme (away from the disc)
    within t in [0.6, 1.6]. Where the background behind the target matches the ring, the
    ray shows the ring's full level; where it matches the disc, a thin blurred ring shows
    less, so the ring level is the upper quartile of the rays' extremes (polarity: the
    sign of their median). The background itself never enters."""
    inner = prof[::2, t <= 0.5][:, ::2]  # a quarter of the samples: plenty for a median
    disc = float(np.median(inner))
    spread = float(np.subtract(*np.percentile(inner, [75, 25])))
    zone = prof[:, (t >= 0.6) & (t <= 1.6)] - disc
    extreme = zone[np.arange(len(zone)), np.argmax(np.abs(zone), axis=1)]
    sign = 1.0 if np.median(extreme) >= 0 else -1.0
    reach = np.maximum((sign * zone).max(axis=1), 0.0)  # how far each ray gets toward the ring
    return disc, disc + sign * float(np.percentile(reach, 75)), spread


def _edge_points(t: np.ndarray, dirs: np.ndarray, prof: np.ndarray, c: np.ndarray, disc: float, ring: float):
    """(K, 2) photo pixels of the disc's edge: on each ray, the first crossing of the mid
    level between disc and ring going outward from the disc, where the profile then goes on
    to show the ring (at least 0.3 of the way from the mid level to the ring within 0.4 of
    the radius or 2.5 px, what a blurred edge needs), so a background edge beyond the ring is
    never taken for the disc's. Where the ring shows less than 0.9 of its contrast (a thin
    ring, blurred into a background like the disc), the crossing is moved by
    :func:`_ring_model_edges`."""
    sgn = 1.0 if ring > disc else -1.0
    s = sgn * (prof - 0.5 * (disc + ring))  # < 0 on the disc side
    half = 0.5 * abs(ring - disc)
    minor = float(np.hypot(*dirs.T).min())  # px per unit t on the shortest ray
    look = max(2, int(round(max(0.4, 2.5 / max(minor, 1e-9)) / (t[1] - t[0]))))
    n = len(t)
    cross = (s[:, :-1] < 0) & (s[:, 1:] >= 0)
    j = np.argmax(cross, axis=1)  # the first crossing on each ray
    after = np.minimum(j[:, None] + 1 + np.arange(look)[None, :], n - 1)
    top = s[np.arange(len(s))[:, None], after].max(axis=1)
    # the ray starts on the disc, leaves it, and shows the ring beyond the crossing
    ok = cross.any(axis=1) & (s[:, 0] < 0) & (top >= 0.3 * half)
    rays, j = np.flatnonzero(ok), j[ok]
    a, b = s[rays, j], s[rays, j + 1]
    te = t[j] + a / (a - b) * (t[j + 1] - t[j])
    thin = top[ok] < 0.8 * half  # the ring reaches less than 0.9 of the contrast
    if thin.any():
        te[thin] = _ring_model_edges(t, dirs[rays[thin]], prof[rays[thin]], te[thin], disc, ring)
    keep = np.isfinite(te)
    return (c + te[keep, None] * dirs[rays[keep]]).reshape(-1, 2)


def _phi(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normal CDF, normal density) at x (Abramowitz & Stegun 7.1.26 for erf, |error| < 2e-7)."""
    z = np.abs(x) / math.sqrt(2.0)
    k = 1.0 / (1.0 + 0.3275911 * z)
    poly = k * (0.254829592 + k * (-0.284496736 + k * (1.421413741 + k * (-1.453152027 + k * 1.061405429))))
    erf = 1.0 - poly * np.exp(-z * z)
    return 0.5 * (1.0 + np.sign(x) * erf), np.exp(-0.5 * x * x) / math.sqrt(2.0 * math.pi)


def _ring_model_edges(t, dirs, prof, te, disc: float, ring: float) -> np.ndarray:
    """(R,) t of the disc's edge on rays where a thin ring meets a background: each ray's
    profile (pixels x along it) fitted with a blurred disc, ring and local background,

        f(x) = disc + (ring - disc) Phi((x - e) / s) + (c - ring) Phi((x - e - w) / s),

    edge e, ring width w, background c and blur s per ray (disc and ring levels shared), by
    damped Gauss-Newton from the mid-level crossing; NaN where the fit fails (moved more
    than 1.5 px, or a blur or width out of range)."""
    L = np.hypot(*dirs.T)[:, None]  # px per unit t, per ray
    x = t[None, :] * L
    e0 = te * L[:, 0]
    win = (x >= e0[:, None] - 3.0) & (x <= e0[:, None] + 0.6 * L + 3.0)
    p = np.stack([e0, np.full_like(e0, 0.4 * L[:, 0]), np.full_like(e0, disc), np.ones_like(e0)], 1)
    last = np.where(win, x, -np.inf).argmax(1)
    p[:, 2] = prof[np.arange(len(prof)), last]  # the background: the end of the window
    d = ring - disc
    for _ in range(12):
        e, w, c, s = (p[:, k : k + 1] for k in range(4))
        u1, u2 = (x - e) / s, (x - e - w) / s
        F1, f1 = _phi(u1)
        F2, f2 = _phi(u2)
        r = np.where(win, prof - (disc + d * F1 + (c - ring) * F2), 0.0)
        J = (
            np.stack(
                [-(d * f1 + (c - ring) * f2) / s, -(c - ring) * f2 / s, F2, -(d * f1 * u1 + (c - ring) * f2 * u2) / s],
                -1,
            )
            * win[..., None]
        )
        N = np.einsum("rnk,rnl->rkl", J, J)
        N = N + 1e-3 * np.einsum("rkk->rk", N)[:, :, None] * np.eye(4) + 1e-9 * np.eye(4)
        p = p + np.linalg.solve(N, np.einsum("rnk,rn->rk", J, r)[..., None])[..., 0]
        p[:, 3] = np.clip(p[:, 3], 0.2, 4.0)
        p[:, 1] = np.maximum(p[:, 1], 0.2)
    bad = (np.abs(p[:, 0] - e0) > 1.5) | ~(p[:, 3] < 3.5) | ~(p[:, 1] < 0.9 * L[:, 0])
    return np.where(bad, np.nan, p[:, 0] / L[:, 0])


def ellipse_of(C: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(centre (2,), shape (2, 2)) of the ellipse x^T C x = 0: {centre + shape u : |u| = 1},
    shape symmetric positive definite; None when C is not a real ellipse."""
    M, b, f = C[:2, :2], C[:2, 2], C[2, 2]
    if np.linalg.det(M) <= 0:
        return None
    x0 = -np.linalg.solve(M, b)
    k = float(x0 @ M @ x0 - f)
    w, V = np.linalg.eigh(M / k) if k != 0 else (np.zeros(2), np.eye(2))
    if not np.all(w > 0):
        return None
    return x0, (V / np.sqrt(w)) @ V.T


def fit_conic(pts: np.ndarray) -> np.ndarray:
    """(3, 3) symmetric conic C (x^T C x = 0 in homogeneous pixels) fitted to (K, 2) points by
    algebraic least squares on Hartley-normalised coordinates."""
    m = pts.mean(0)
    s = math.sqrt(2.0) / max(np.sqrt(((pts - m) ** 2).sum(1)).mean(), 1e-12)
    x, y = (pts[:, 0] - m[0]) * s, (pts[:, 1] - m[1]) * s
    A = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], 1)
    a, b, c, d, e, f = np.linalg.svd(A, full_matrices=False)[2][-1]
    Cn = np.array([[a, b / 2, d / 2], [b / 2, c, e / 2], [d / 2, e / 2, f]])
    T = np.array([[s, 0, -s * m[0]], [0, s, -s * m[1]], [0, 0, 1.0]])
    return T.T @ Cn @ T


def conic_distance(C: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(K,) approximate geometric distance (pixels) of points from the conic: Q / |grad Q|."""
    X = np.column_stack([pts, np.ones(len(pts))])
    q = np.einsum("ki,ij,kj->k", X, C, X)
    g = 2.0 * (X @ C)[:, :2]
    return q / np.maximum(np.hypot(g[:, 0], g[:, 1]), 1e-300)


def centre_image(C: np.ndarray, horizon: np.ndarray | None) -> np.ndarray | None:
    """(2,) image of the circle's centre: the pole C^-1 l of the horizon l (3,), or the
    ellipse centre C^-1 (0, 0, 1) without a horizon. None when C is not an ellipse."""
    if np.linalg.det(C[:2, :2]) <= 0:
        return None
    line = np.array([0.0, 0.0, 1.0]) if horizon is None else np.asarray(horizon, np.float64)
    p = np.linalg.solve(C, line)
    if abs(p[2]) < 1e-12 * np.abs(p).max():
        return None
    return p[:2] / p[2]


def refine_circle(
    gray: np.ndarray, approx, radius_px, camera: BrownCamera | None = None, horizon: np.ndarray | None = None
) -> Refinement:
    """Image of the centre of the circular target near ``approx``.

    gray : (H, W) float32 grey photo (raw frame); approx : (u, v) within about r/2
    radius_px : approximate disc radius in this photo, pixels, or the (2, 2) image of the
        unit disc (an ellipse {uv + A x : |x| = 1}, as predicted from the fit)
    camera : undistorts the edge points (None: no distortion); horizon : (3,) the facade's
        vanishing line in undistorted pixels, for the perspective correction

    Either polarity (dark disc on a light ring or light on dark); only the disc's edge is
    measured, against the ring, so whatever lies behind the target (glass, a frame edge
    through it, a reflection) does not move the centre. Two passes: rays from ``approx``
    through the expected ellipse, then from the first fit's centre through its ellipse.
    """
    c = np.asarray(approx, np.float64)
    A = _shape(radius_px)
    major, minor = np.linalg.svd(A, compute_uv=False)
    if minor < MIN_RADIUS_PX:
        return Refinement.failed(TOO_SMALL)
    if not inside(gray.shape, c, 1.8 * major + 2):
        return Refinement.failed(OUTSIDE)
    first = _disc_edge(gray, c, A, coarse=True)
    if first is None:
        return Refinement.failed(NOT_FOUND)
    c, shape = first[1]  # the first fit, in photo pixels: where the second pass's rays start
    if not inside(gray.shape, c, 1.8 * major + 2):
        return Refinement.failed(OUTSIDE)
    second = _disc_edge(gray, c, shape)
    if second is None:
        return Refinement.failed(NOT_FOUND)
    edge, (centre, shape), contrast, rays = second
    # the disc found must be the expected one: its centre near the start, its size near the prediction
    ratio = math.sqrt(abs(np.linalg.det(shape)) / abs(np.linalg.det(A)))
    if np.hypot(*(centre - np.asarray(approx, float))) > 0.6 * major or not 0.63 < ratio < 1.6:
        return Refinement.failed(NOT_FOUND)
    return _fit(edge, camera, horizon, contrast, rays)


def _disc_edge(gray: np.ndarray, c: np.ndarray, A: np.ndarray, coarse: bool = False):
    """One pass of :func:`refine_circle` from ``c`` through the ellipse ``A`` (2, 2): (edge
    points (K, 2), (centre (2,), shape (2, 2)) of the ellipse through them in photo pixels,
    contrast, rays cast), or None when there is no clean disc of about that size there.
    ``coarse``: samples 0.25 px apart on rays 2 px apart, enough to re-centre."""
    t, dirs, prof = _profiles(gray, c, A, *((0.25, 2.0) if coarse else (0.1, 0.7)))
    disc, ring, spread = _levels(t, prof)
    if abs(disc - ring) < MIN_CONTRAST or spread > 0.25 * abs(disc - ring):
        return None
    edge = _edge_points(t, dirs, prof, c, disc, ring)
    if len(edge) < max(12, 0.5 * len(dirs)):
        return None  # no clean edge all round: not a disc of this size
    seen = ellipse_of(fit_conic(edge))
    return None if seen is None else (edge, seen, abs(disc - ring), len(dirs))


def search_circle(gray: np.ndarray, predicted, half: int, shape, gate, camera=None, horizon=None) -> Refinement:
    """Find the circular target in a window of half-size ``half`` around ``predicted``:
    blobs of the expected area in an Otsu threshold of the window (both polarities), each
    refined; the one closest to the prediction (``gate``: squared Mahalanobis distance)
    wins, and a second one within the 3-sigma gate makes the result "ambiguous"."""
    A = _shape(shape)
    area = math.pi * abs(np.linalg.det(A))
    h, w = gray.shape
    u0, v0 = max(0, int(predicted[0]) - half), max(0, int(predicted[1]) - half)
    sub = gray[v0 : min(h, int(predicted[1]) + half + 1), u0 : min(w, int(predicted[0]) + half + 1)]
    if min(sub.shape) < 8:
        return Refinement.failed(NOT_FOUND)
    sub8 = np.clip(sub, 0, 255).astype(np.uint8)
    _, binary = cv2.threshold(sub8, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    found: list[Refinement] = []
    for mask in (binary, 255 - binary):
        n, _, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for k in range(1, n):
            if 0.4 * area <= stats[k, cv2.CC_STAT_AREA] <= 2.5 * area:
                ref = refine_circle(gray, cents[k] + (u0, v0), A, camera, horizon)
                if ref.uv is not None and all(
                    np.hypot(*(ref.uv - f.uv)) > 0.5 * np.sqrt(area / math.pi) for f in found
                ):
                    found.append(ref)
    return closest_in_gate(found, gate)


def _fit(edge: np.ndarray, camera: BrownCamera | None, horizon, contrast: float, rays: int) -> Refinement:
    """Conic fit of photo edge points, the centre's image and its precision (``rays``: how
    many rays were cast, for the quality)."""
    lens = camera if camera is not None and camera.has_distortion else None  # None: no distortion to remove
    if lens is not None:
        try:
            edge_u = lens.undistort(edge)
        except CameraError:
            return Refinement.failed(FOLD)
    else:
        edge_u = edge
    keep = np.ones(len(edge_u), bool)
    for _ in range(2):  # drop the points more than 3 MAD off the conic, twice
        C = fit_conic(edge_u[keep])
        d = conic_distance(C, edge_u)
        med = np.median(d[keep])
        keep = np.abs(d - med) <= max(3.0 * 1.4826 * np.median(np.abs(d[keep] - med)), 0.05)
        if keep.sum() < 12:
            return Refinement.failed(NOT_FOUND)
    C = fit_conic(edge_u[keep])
    d = conic_distance(C, edge_u[keep])
    cu = centre_image(C, horizon)
    if cu is None:
        return Refinement.failed(NOT_FOUND)
    uv = lens.distort(cu[None])[0] if lens is not None else cu
    span = np.ptp(edge_u[keep], axis=0).max()
    k_eff = min(keep.sum(), math.pi * span / EDGE_CORRELATION_PX)
    rms = float(np.sqrt(np.mean(d * d)))
    var = 2.0 * rms * rms / k_eff + FLOOR_PX**2
    quality = float(np.clip(contrast / 150.0, 0.0, 1.0) * keep.sum() / rays * np.clip(1.0 - rms / 0.5, 0.0, 1.0))
    return Refinement(np.asarray(uv, float), var * np.eye(2), quality)


def disc_radius(gray: np.ndarray, centre, max_px: float) -> float | None:
    """Equivalent radius sqrt(a b) (pixels) of the disc at ``centre``, measured on the photo:
    on 32 rays, where the grey first departs from the centre's by :data:`MIN_CONTRAST`; their
    median sizes a first circle, which :func:`refine_circle` then measures. None when no disc."""
    c = np.asarray(centre, np.float64)
    if not inside(gray.shape, c, 2):
        return None
    ang = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    r = np.arange(1.0, max(2.0, max_px), 0.5)
    prof = sample(gray, c + r[None, :, None] * np.stack([np.cos(ang), np.sin(ang)], 1)[:, None, :])
    centre_level = float(np.median(sample(gray, c + 0.7 * np.stack([np.cos(ang), np.sin(ang)], 1))))
    away = np.abs(prof - centre_level) > MIN_CONTRAST
    hit = away.any(axis=1)
    if hit.mean() < 0.75:
        return None
    first = r[np.argmax(away[hit], axis=1)]
    r0 = float(np.median(first)) - 0.25  # the crossing lies before the first sample past it
    if r0 < MIN_RADIUS_PX or 1.8 * r0 + 2 > max_px + 2:
        return None
    ref = refine_circle(gray, c, r0)
    if ref.uv is None:
        return None
    found = _disc_edge(gray, ref.uv, _shape(r0))
    return None if found is None else float(math.sqrt(abs(np.linalg.det(found[1][1]))))
