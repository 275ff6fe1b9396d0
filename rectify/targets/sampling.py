"""Small image-sampling helpers shared by the target refiners.

Pixels (u, v): u right, v down, the centre of the top-left pixel is (0, 0) (OpenCV), in
the photo's raw frame. Grey values are float32 in the photo's own range (0-255 for 8 bit).
"""

from __future__ import annotations

import cv2
import numpy as np

from rectify.errors import ImageError


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 grey image of a grey, BGR or BGRA photo (8 or 16 bit, or float)."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[:, :, :3]
    if img.ndim == 3 and img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    elif img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim != 2:
        raise ImageError(f"expected a grey or BGR photo, got an array of shape {np.shape(image)}")
    gray = img.astype(np.float32)
    if img.dtype == np.uint16:
        gray *= 255.0 / 65535.0  # thresholds below are in 8-bit grey levels
    return gray


def sample(gray: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Bilinear grey values at (..., 2) float pixels (u, v); border pixels are replicated."""
    pts = np.asarray(pts, np.float64)
    flat = pts.reshape(-1, 2)
    mx = flat[:, 0].astype(np.float32).reshape(1, -1)
    my = flat[:, 1].astype(np.float32).reshape(1, -1)
    # cv2.remap takes at most SHRT_MAX columns per row of the map
    out = np.empty(len(flat), np.float64)
    step = 30000
    for k in range(0, len(flat), step):
        out[k : k + step] = cv2.remap(
            gray, mx[:, k : k + step], my[:, k : k + step], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        ).ravel()
    return out.reshape(pts.shape[:-1])


def ring(gray: np.ndarray, centre, radius: float, n: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """(angles (n,), grey values (n,)) on a circle of ``radius`` px around ``centre``."""
    ang = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    c = np.asarray(centre, np.float64)
    pts = np.stack([c[0] + radius * np.cos(ang), c[1] + radius * np.sin(ang)], axis=1)
    return ang, sample(gray, pts)


def quadrant_score(gray: np.ndarray, centre, radius: float) -> tuple[float, float]:
    """(contrast, share): the grey span on a ring around ``centre`` and the share of it in the
    second angular harmonic (1/pi = 0.32 for a clean quadrant target, near 0 for a disc)."""
    ang, vals = ring(gray, centre, radius, 48)
    span = float(vals.max() - vals.min())
    a2 = float(abs(np.mean(vals * np.exp(2j * ang))))
    return span, (a2 / span if span > 0 else 0.0)


def inside(shape: tuple[int, ...], uv, margin: float) -> bool:
    """The pixel lies at least ``margin`` pixels inside an image of this (H, W, ...) shape."""
    h, w = shape[:2]
    u, v = float(uv[0]), float(uv[1])
    return margin - 0.5 <= u <= w - 0.5 - margin and margin - 0.5 <= v <= h - 0.5 - margin


def footprint_span(gray: np.ndarray, centre, shape: np.ndarray) -> float:
    """Grey span (95th minus 5th percentile, grey levels) inside the ellipse
    {centre + shape x : |x| <= 1} (``shape`` (2, 2) pixels), sampled on a polar grid."""
    rr = np.sqrt((np.arange(8) + 0.5) / 8)[:, None, None]  # equal-area rings
    ang = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    unit = np.stack([np.cos(ang), np.sin(ang)], -1) @ np.asarray(shape, np.float64).T
    vals = sample(gray, np.asarray(centre, np.float64) + rr * unit[None])
    return float(np.subtract(*np.percentile(vals, [95, 5])))
