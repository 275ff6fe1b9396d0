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

Edges: the grey profile along rays from the blob's centroid is sampled every 0.1 px, and
the edge is where it crosses the mid level between disc and ring (a blurred step edge
crosses its mid level at the edge). Edge points are undistorted with the camera, the conic
is fitted by algebraic least squares on Hartley-normalised points, points more than
3 MAD off the conic are dropped once, and the fit is repeated.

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


def _levels(gray: np.ndarray, c: np.ndarray, A: np.ndarray) -> tuple[float, float, float]:
    """(disc level, ring level, spread): medians inside 0.45 of the disc and on the ring at
    1.5, and the larger interquartile range of the two (a uniform disc and ring: small)."""
    ang = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    unit = np.stack([np.cos(ang), np.sin(ang)], -1) @ A.T
    rr = np.array([0.0, 0.25, 0.45])
    disc = sample(gray, c + rr[:, None, None] * unit[None])
    ring = sample(gray, c + 1.5 * unit)
    spread = max(float(np.subtract(*np.percentile(disc, [75, 25]))), float(np.subtract(*np.percentile(ring, [75, 25]))))
    return float(np.median(disc)), float(np.median(ring)), spread


def _blob(gray: np.ndarray, c: np.ndarray, A: np.ndarray, disc: float, ring: float):
    """(centroid (2,), second moments (2, 2)) of the disc's coverage within 1.6 of the
    expected ellipse around c (A: image of the unit disc)."""
    half = int(math.ceil(1.6 * np.linalg.svd(A, compute_uv=False)[0])) + 1
    c0, r0 = int(round(c[0])) - half, int(round(c[1])) - half
    sub = gray[r0 : r0 + 2 * half + 1, c0 : c0 + 2 * half + 1].astype(np.float64)
    pu, pv = np.meshgrid(np.arange(c0, c0 + sub.shape[1], dtype=float), np.arange(r0, r0 + sub.shape[0], dtype=float))
    cover = np.clip((sub - ring) / (disc - ring), 0.0, 1.0)
    Ai = np.linalg.inv(A)
    x = Ai[0, 0] * (pu - c[0]) + Ai[0, 1] * (pv - c[1])
    y = Ai[1, 0] * (pu - c[0]) + Ai[1, 1] * (pv - c[1])
    cover *= x * x + y * y <= 1.6**2
    m = cover.sum()
    if not m > 0:
        return None
    mu = np.array([(cover * pu).sum() / m, (cover * pv).sum() / m])
    du, dv = pu - mu[0], pv - mu[1]
    S = (
        np.array(
            [[(cover * du * du).sum(), (cover * du * dv).sum()], [(cover * du * dv).sum(), (cover * dv * dv).sum()]]
        )
        / m
    )
    return mu, S


def _edge_points(gray, mu, S, disc, ring) -> np.ndarray:
    """(K, 2) sub-pixel edge points on rays from ``mu`` (moments ``S`` give the ellipse)."""
    # an ellipse of semi-axes a, b has second moments a^2 / 4, b^2 / 4 along its axes
    Si = np.linalg.inv(4.0 * S)
    perim = 2 * np.pi * math.sqrt(4.0 * math.sqrt(max(np.linalg.det(S), 1e-12)))
    k = int(np.clip(perim / 0.7, 24, 720))
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    d = np.stack([np.cos(ang), np.sin(ang)], 1)
    rad = 1.0 / np.sqrt(np.einsum("ki,ij,kj->k", d, Si, d))  # ellipse radius per ray
    t = np.linspace(0.55, 1.45, 91)  # along the ray, x radius
    pts = mu + (rad[:, None, None] * t[None, :, None]) * d[:, None, :]
    prof = sample(gray, pts)
    mid = 0.5 * (disc + ring)
    s = np.sign(disc - ring) * (prof - mid)  # > 0 inside the disc
    out = []
    for i in range(k):
        cross = np.flatnonzero((s[i, :-1] > 0) & (s[i, 1:] <= 0))
        if len(cross) != 1:
            continue  # no clean single edge
        j = cross[0]
        f = s[i, j] / (s[i, j] - s[i, j + 1])
        out.append(mu + rad[i] * (t[j] + f * (t[j + 1] - t[j])) * d[i])
    return np.array(out).reshape(-1, 2)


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
    """
    c = np.asarray(approx, np.float64)
    A = _shape(radius_px)
    major, minor = np.linalg.svd(A, compute_uv=False)
    if minor < MIN_RADIUS_PX:
        return Refinement.failed(TOO_SMALL)
    if not inside(gray.shape, c, 2.2 * major + 2):
        return Refinement.failed(OUTSIDE)
    disc, ring, spread = _levels(gray, c, A)
    if abs(disc - ring) < MIN_CONTRAST or spread > 0.25 * abs(disc - ring):
        return Refinement.failed(NOT_FOUND)
    for _ in range(3):  # centroid, twice re-centred
        blob = _blob(gray, c, A, disc, ring)
        if blob is None:
            return Refinement.failed(NOT_FOUND)
        c = blob[0]
        if not inside(gray.shape, c, 2.2 * major + 2):
            return Refinement.failed(OUTSIDE)
    mu, S = blob
    if np.hypot(*(mu - np.asarray(approx, float))) > 0.6 * major or not np.linalg.det(S) > 0:
        return Refinement.failed(NOT_FOUND)
    # a disc of radius 1 in A's units has moments A A^T / 4; far off means not this target
    ratio = np.sqrt(np.linalg.det(4.0 * S)) / abs(np.linalg.det(A))
    if not 0.4 < ratio < 2.5:
        return Refinement.failed(NOT_FOUND)
    edge = _edge_points(gray, mu, S, disc, ring)
    if len(edge) < 12:
        return Refinement.failed(NOT_FOUND)
    return _fit(edge, camera, horizon, abs(disc - ring))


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


def _fit(edge: np.ndarray, camera: BrownCamera | None, horizon, contrast: float) -> Refinement:
    """Conic fit of photo edge points, the centre's image and its precision."""
    lens = camera if camera is not None and camera.has_distortion else None  # None: no distortion to remove
    if lens is not None:
        try:
            edge_u = lens.undistort(edge)
        except CameraError:
            return Refinement.failed(FOLD)
    else:
        edge_u = edge
    C = fit_conic(edge_u)
    d = conic_distance(C, edge_u)
    keep = np.abs(d - np.median(d)) <= max(3.0 * 1.4826 * np.median(np.abs(d - np.median(d))), 0.05)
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
    quality = float(np.clip(contrast / 150.0, 0.0, 1.0) * keep.mean() * np.clip(1.0 - rms / 0.5, 0.0, 1.0))
    return Refinement(np.asarray(uv, float), var * np.eye(2), quality)


def disc_radius(gray: np.ndarray, centre, max_px: float) -> float | None:
    """Equivalent radius sqrt(a b) (pixels) of the disc at ``centre``, measured on the photo."""
    c = np.asarray(centre, np.float64)
    for r in (4.0, 8.0, 16.0, 32.0, 64.0, 128.0):
        if r > max_px:
            break
        ang = np.linspace(0, 2 * np.pi, 32, endpoint=False)
        disc = float(sample(gray, c[None])[0])
        ringv = sample(gray, c + r * np.stack([np.cos(ang), np.sin(ang)], -1))
        if np.all(np.abs(ringv - disc) > MIN_CONTRAST) and np.ptp(ringv) < 0.5 * abs(np.median(ringv) - disc):
            # the ring at r lies outside the disc: measure the disc from its moments
            ring = float(np.median(ringv))
            blob = _blob(gray, c, _shape(r / 1.6), disc, ring) if inside(gray.shape, c, r + 2) else None
            if blob is None:
                return None
            return float(2.0 * np.linalg.det(blob[1]) ** 0.25)
    return None
