"""Quadrant (checker) targets: the sub-pixel saddle point and its precision.

A quadrant target's centre is where two straight edges cross. The pattern is point
symmetric about that crossing, a projective map and a smooth lens keep it so locally, and
a Gaussian blur keeps the symmetry, so the crossing is where every image gradient g at
a pixel p is orthogonal to p - q (Foerstner 1987; the equation of ``cv2.cornerSubPix``):

    q = N^-1 sum_p w_p g_p g_p^T p,     N = sum_p w_p g_p g_p^T,

summed over the *integer* pixels of a blurred patch (no interpolation, so no resampling
bias), with a smooth biweight window w centred on q, iterated to a fixed point.

Precision. q is a function of the grey values; linearised, the fixed-point equation
F(q, g) = sum_p w_p g_p g_p^T (p - q) = 0 gives dq = N^-1 sum_p w_p (e_p I + g_p (p - q)^T) dg_p
with e_p = g_p^T (p - q), and dg is the blur and the central difference applied to the
noise dI. So dq is a linear functional of dI, computed exactly (the adjoint of difference
and blur applied to the coefficient maps), and its covariance for white noise of the level
measured around the target (:func:`noise_level`) is sigma_n^2 F F^T, plus a floor
:data:`FLOOR_PX_WINDOW` / window for what a noise-free image still leaves (pixel discretisation; measured
on rendered targets). tests/test_targets_quadrant.py checks it against the observed error.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from rectify.targets.records import NOT_FOUND, OUTSIDE, Refinement, closest_in_gate
from rectify.targets.sampling import inside, quadrant_score

#: Largest weight window, pixels: over a wider one the lens bends the edges enough to break
#: the point symmetry (measured on the OpenCV chessboard views, k1 = -0.29), and on a
#: checkerboard the neighbouring corners come in.
MAX_WINDOW_PX = 8.0
#: Precision floor: what remains on a noise-free rendered target (pixel discretisation of
#: the edges), FLOOR_PX_WINDOW / window radius pixels (measured on rendered targets: about
#: 0.02 px at a 3 px window, 0.009 px at 8 px).
FLOOR_PX_WINDOW = 0.07
_IMMERKAER = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float64)
#: A quadrant target shows at least this share of its ring contrast in the 2nd harmonic
#: (1/pi = 0.32 for square-on quadrants; |sin a| / pi when the view shears them to angle a).
MIN_SHARE = 0.18
#: ... and at least this grey-level span (8-bit levels).
MIN_CONTRAST = 30.0
_MAX_ITER = 60


def window_radius(radius_px: float) -> float:
    """Radius of the weight window for a target of this radius (pixels): 0.75 r (inside the
    target), at least 2.5 px, at most :data:`MAX_WINDOW_PX`."""
    return float(np.clip(0.75 * radius_px, 2.5, MAX_WINDOW_PX))


def blur_sigma(radius_px: float) -> float:
    """Gaussian blur for a target of this radius (pixels): 0.16 of the window, 0.8 to 1.5 px."""
    return float(np.clip(0.16 * window_radius(radius_px), 0.8, 1.5))


def _reach(radius_px: float) -> tuple[float, float, int]:
    """(how far the centre may move, blur, patch half-size) for a target of this radius."""
    rho = window_radius(radius_px)
    move = max(2.0, min(0.5 * radius_px, rho))
    return move, blur_sigma(radius_px), int(math.ceil(rho + move)) + 1


def margin_px(radius_px: float) -> float:
    """How far from the photo's edge a target's centre must be for :func:`refine_saddle`."""
    move, sigma, half = _reach(radius_px)
    return half + 3 * sigma + 2


def _patch(gray: np.ndarray, centre, half: int, sigma: float):
    """Blurred patch around ``centre``: (gx, gy, u0, v0) with gradients by central differences."""
    c0, r0 = int(round(centre[0])) - half, int(round(centre[1])) - half
    pad = int(math.ceil(3 * sigma)) + 1
    h, w = gray.shape
    if c0 - pad < 0 or r0 - pad < 0 or c0 + 2 * half + 1 + pad > w or r0 + 2 * half + 1 + pad > h:
        return None
    sub = gray[r0 - pad : r0 + 2 * half + 1 + pad, c0 - pad : c0 + 2 * half + 1 + pad]
    sm = cv2.GaussianBlur(sub, (0, 0), sigma)
    gx = cv2.Sobel(sm, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)[pad:-pad, pad:-pad].astype(np.float64)
    gy = cv2.Sobel(sm, cv2.CV_32F, 0, 1, ksize=1, scale=0.5)[pad:-pad, pad:-pad].astype(np.float64)
    return gx, gy, c0, r0


def refine_saddle(gray: np.ndarray, approx, radius_px: float) -> Refinement:
    """Sub-pixel centre of the quadrant target near ``approx``.

    gray : (H, W) float32 grey photo; approx : (u, v) within about radius/3 of the centre
    radius_px : the target's radius in this photo (the window stays inside 0.75 of it)
    returns a Refinement with uv, the covariance (px^2) and quality = 2nd-harmonic share x pi.
    """
    q = np.asarray(approx, np.float64).copy()
    rho = window_radius(radius_px)
    move, sigma, half = _reach(radius_px)
    if not inside(gray.shape, q, margin_px(radius_px)):
        return Refinement.failed(OUTSIDE)
    patch = _patch(gray, q, half, sigma)
    if patch is None:
        return Refinement.failed(OUTSIDE)
    gx, gy, c0, r0 = patch
    pu, pv = np.meshgrid(np.arange(c0, c0 + gx.shape[1], dtype=float), np.arange(r0, r0 + gx.shape[0], dtype=float))
    start = q.copy()
    for _ in range(_MAX_ITER):
        wt = np.maximum(0.0, 1.0 - ((pu - q[0]) ** 2 + (pv - q[1]) ** 2) / (rho * rho)) ** 2
        axx, axy, ayy = (wt * gx * gx).sum(), (wt * gx * gy).sum(), (wt * gy * gy).sum()
        bx = (wt * (gx * gx * pu + gx * gy * pv)).sum()
        by = (wt * (gx * gy * pu + gy * gy * pv)).sum()
        det = axx * ayy - axy * axy
        if not det > 1e-9 * (axx + ayy) ** 2:
            return Refinement.failed(NOT_FOUND)
        qn = np.array([(ayy * bx - axy * by) / det, (axx * by - axy * bx) / det])
        step = float(np.hypot(*(qn - q)))
        q = qn
        if np.hypot(*(q - start)) > move:
            return Refinement.failed(NOT_FOUND)
        if step < 1e-6:
            break
    else:
        return Refinement.failed(NOT_FOUND)
    span, share = quadrant_score(gray, q, max(1.5, 0.6 * radius_px))
    if span < MIN_CONTRAST or share < MIN_SHARE:
        return Refinement.failed(NOT_FOUND)
    N = np.array([[axx, axy], [axy, ayy]])
    cov = _propagated_cov(gray, N, wt, gx, gy, pu - q[0], pv - q[1], c0, r0, sigma)
    cov = cov + (FLOOR_PX_WINDOW / rho) ** 2 * np.eye(2)
    return Refinement(q, 0.5 * (cov + cov.T), float(np.clip(share * np.pi, 0.0, 1.0)))


def _propagated_cov(gray, N, wt, gx, gy, du, dv, c0, r0, sigma) -> np.ndarray:
    """(2, 2) px^2: white photo noise propagated linearly through blur, gradient and the
    normal equations (see the module docstring)."""
    # dF = sum_p w_p (e_p I + g_p (p - q)^T) dg_p  =>  dq = N^-1 dF; coefficient maps of dg
    e = gx * du + gy * dv
    Ni = np.linalg.inv(N)
    cx = wt * (e + gx * du), wt * (gx * dv)  # d(F_x) / d(gx), d(F_x) / d(gy)
    cy = wt * (gy * du), wt * (e + gy * dv)  # d(F_y) / d(gx), d(F_y) / d(gy)
    rows = []
    for a, b in ((Ni[0, 0], Ni[0, 1]), (Ni[1, 0], Ni[1, 1])):
        kx, ky = a * cx[0] + b * cy[0], a * cx[1] + b * cy[1]  # coefficients of gx, gy in dq
        # adjoint of (central difference o Gaussian blur): -D^T then the symmetric blur
        f = -cv2.Sobel(kx, cv2.CV_64F, 1, 0, ksize=1, scale=0.5) - cv2.Sobel(ky, cv2.CV_64F, 0, 1, ksize=1, scale=0.5)
        rows.append(cv2.GaussianBlur(f, (0, 0), sigma).ravel())
    F = np.stack(rows)
    noise = noise_level(gray, (c0 + gx.shape[1] // 2, r0 + gx.shape[0] // 2), max(gx.shape))
    cov = noise * noise * (F @ F.T)
    return 0.5 * (cov + cov.T)


def noise_level(gray: np.ndarray, centre, size: int) -> float:
    """Robust grey-level noise (1 sigma) around ``centre`` (Immerkaer's Laplacian-difference
    mask, median absolute response, so edges in the window do not count)."""
    half = max(8, int(size))
    h, w = gray.shape
    c0, r0 = max(0, int(centre[0]) - half), max(0, int(centre[1]) - half)
    sub = gray[r0 : min(h, int(centre[1]) + half + 1), c0 : min(w, int(centre[0]) + half + 1)].astype(np.float64)
    if min(sub.shape) < 3:
        return 0.0
    resp = cv2.filter2D(sub, cv2.CV_64F, _IMMERKAER)[1:-1, 1:-1]
    return float(1.4826 * np.median(np.abs(resp)) / 6.0)


def saddle_candidates(gray: np.ndarray, centre, half: int, radius_px: float, limit: int = 6) -> list[np.ndarray]:
    """Integer-pixel positions of the strongest saddle points in a (2 half + 1)^2 window.

    Saddle strength: -det(Hessian) of the blurred patch (positive at an X junction, where
    the two second derivatives have opposite signs), local maxima only, at least 0.1 of
    the strongest, strongest first.
    """
    sigma = max(1.0, 0.25 * radius_px)
    patch_half = int(half + math.ceil(3 * sigma) + 2)
    h, w = gray.shape
    c0, r0 = int(round(centre[0])) - patch_half, int(round(centre[1])) - patch_half
    c0, r0 = max(0, c0), max(0, r0)
    sub = gray[r0 : min(h, r0 + 2 * patch_half + 1), c0 : min(w, c0 + 2 * patch_half + 1)]
    if min(sub.shape) < 5:
        return []
    sm = cv2.GaussianBlur(sub, (0, 0), sigma)
    ixx = cv2.Sobel(sm, cv2.CV_32F, 2, 0, ksize=3)
    iyy = cv2.Sobel(sm, cv2.CV_32F, 0, 2, ksize=3)
    ixy = cv2.Sobel(sm, cv2.CV_32F, 1, 1, ksize=3)
    s = np.maximum(ixy * ixy - ixx * iyy, 0.0)
    peak = cv2.dilate(s, np.ones((3, 3), np.uint8))
    vv, uu = np.nonzero((s >= peak) & (s > 0.1 * s.max()) & (s > 0))
    order = np.argsort(-s[vv, uu])
    out: list[np.ndarray] = []
    for k in order:
        p = np.array([uu[k] + c0, vv[k] + r0], float)
        if (
            abs(p[0] - centre[0]) <= half
            and abs(p[1] - centre[1]) <= half
            and all(np.hypot(*(p - o)) > 0.5 * radius_px for o in out)
        ):
            out.append(p)
        if len(out) >= limit:
            break
    return out


def search_saddle(gray: np.ndarray, predicted, half: int, radius_px: float, gate) -> Refinement:
    """Find the quadrant target in a window of half-size ``half`` around ``predicted``.

    gate : callable(uv) -> squared Mahalanobis distance from the prediction. The target
    closest to the prediction wins; a second distinct target within the 3-sigma gate makes
    the result "ambiguous".
    """
    found: list[Refinement] = []
    for cand in saddle_candidates(gray, predicted, half, radius_px):
        ref = refine_saddle(gray, cand, radius_px)
        if ref.uv is not None and all(np.hypot(*(ref.uv - f.uv)) > 0.5 * radius_px for f in found):
            found.append(ref)
    return closest_in_gate(found, gate)


def ring_radius(gray: np.ndarray, centre, max_px: float) -> float | None:
    """Largest radius (pixels) out to which a ring around ``centre`` still shows the
    quadrant pattern: the size of a quadrant target measured on the photo, or None."""
    best = None
    r = 2.0
    while r <= max_px:
        span, share = quadrant_score(gray, centre, r)
        if span >= MIN_CONTRAST and share >= 0.2:
            best = r
        elif best is not None or r > 8.0:
            break  # the pattern ended (or never started near the centre)
        r *= 1.15
    return best
