"""What changed between two rasters on one grid (a plan and a later photo registered to it).

1. **Radiometric normalisation** (:func:`normalise`): per colour band the later raster is
   mapped onto the plan by a gain that varies smoothly over the facade (a quadratic surface:
   another exposure and uneven light, a brightness gradient) and an offset, fitted by least
   squares on the pixels both rasters see, with the pixels that do not fit (the changes)
   trimmed away and the fit repeated: a darker or unevenly lit day is not a change.
2. **A difference robust to small misregistration** (:func:`difference`): both rasters
   smoothed a little (Gaussian, :data:`BLUR_PX`), then at every pixel how far its colour lies
   outside the range of the other raster's colours within +-:data:`SHIFT_PX` pixels, band by
   band, taken both ways and the smaller kept: an edge shifted by up to a pixel (a
   registration error, a different viewpoint's blur) stays inside its neighbours' range, a
   change does not.
3. **A threshold from the data**: median + :data:`K_MAD` x 1.4826 x MAD of the difference on
   the common area (most of the facade is stable, so this is the noise of one raster against
   the other: the viewpoints' different blur and grain, the registration's residual), never
   below :data:`MIN_LEVEL` levels (clean rasters of one facade differ by almost nothing, and
   two identical ones have a MAD of zero).
4. **Regions**: an opening (3 x 3) removes speckle, a closing joins the strokes of one
   change, regions smaller than the minimum area are dropped, and each region's outline
   (``cv2.findContours``) becomes a change polygon in facade metres with its area and mean
   difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rectify.grid import OutputGrid

__all__ = ["ChangeResult", "detect_changes", "normalise", "difference", "K_MAD", "MIN_AREA_PX"]

#: Gaussian smoothing of both rasters before the difference, plan pixels (sigma).
BLUR_PX = 1.0
#: Largest misregistration the difference absorbs, plan pixels.
SHIFT_PX = 1
#: The threshold in robust standard deviations (1.4826 MAD) above the median difference.
K_MAD = 6.0
#: The threshold never drops below this colour distance (0-255 levels).
MIN_LEVEL = 10.0
#: Default minimum area of a change region, plan pixels.
MIN_AREA_PX = 64
#: Pixels sampled for the radiometric fit (at most).
SAMPLES = 200_000
#: Border of the common area left out of the statistics, pixels (resampling edges).
EDGE_PX = 3


@dataclass(frozen=True, eq=False)
class ChangeResult:
    """The changes between a plan and a later raster on its grid.

    mask : (H, W) bool, the changed pixels (after the minimum area); difference : (H, W)
    float32 colour distance after normalisation (NaN outside the common area); threshold :
    the level a change exceeds; common : (H, W) bool, where both rasters see the facade;
    normalised : (H, W, 3) uint8, the later raster normalised to the plan's radiometry;
    gain : (3, 7) per band the gain surface coefficients and the offset; polygons : one dict
    per change {id, area_m2, mean_difference, mean_luminance_change, centroid (X, Y) of its
    pixels, coords (K, 2) metres};
    min_area_m2 : the minimum area used; median, mad : the difference's statistics on the
    common area that the threshold comes from.
    """

    mask: np.ndarray
    difference: np.ndarray
    threshold: float
    common: np.ndarray
    normalised: np.ndarray
    gain: np.ndarray
    polygons: tuple[dict, ...]
    min_area_m2: float
    median: float
    mad: float

    @property
    def changed_m2(self) -> float:
        return float(sum(p["area_m2"] for p in self.polygons))


def _terms(x: np.ndarray, y: np.ndarray) -> list[np.ndarray]:
    """The quadratic surface's terms at normalised coordinates x, y in [-1, 1]."""
    return [np.ones_like(x), x, y, x * x, x * y, y * y]


def _coords(shape: tuple[int, int], rows, cols) -> tuple[np.ndarray, np.ndarray]:
    h, w = shape
    return 2.0 * cols / max(w - 1, 1) - 1.0, 2.0 * rows / max(h - 1, 1) - 1.0


def normalise(new: np.ndarray, plan: np.ndarray, common: np.ndarray, rounds: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """(normalised (H, W, 3) float32, coefficients (3, 7)): ``new`` mapped band by band onto
    ``plan``'s radiometry as gain(x, y) * new + offset (module docstring), fitted on
    ``common`` (H, W) bool with the outliers (over 3 MAD) trimmed, ``rounds`` times."""
    rows, cols = np.nonzero(common)
    if len(rows) > SAMPLES:
        pick = np.random.default_rng(0).choice(len(rows), SAMPLES, replace=False)
        rows, cols = rows[pick], cols[pick]
    x, y = _coords(common.shape, rows.astype(float), cols.astype(float))
    T = np.column_stack(_terms(x, y))
    coef = np.zeros((3, 7))
    for b in range(3):
        a, p = new[rows, cols, b].astype(float), plan[rows, cols, b].astype(float)
        A = np.column_stack([T * a[:, None], np.ones_like(a)])
        keep = np.ones(len(a), bool)
        for _ in range(rounds):
            c, *_ = np.linalg.lstsq(A[keep], p[keep], rcond=None)
            r = A @ c - p
            mad = np.median(np.abs(r[keep] - np.median(r[keep]))) * 1.4826
            keep = np.abs(r) <= max(3.0 * mad, 2.0)
        coef[b] = c
    h, w = common.shape
    xs, ys = _coords((h, w), np.arange(h, dtype=float)[:, None], np.arange(w, dtype=float)[None, :])
    out = np.empty(new.shape, np.float32)
    terms = _terms(np.broadcast_to(xs, (h, w)), np.broadcast_to(ys, (h, w)))
    for b in range(3):
        gain = sum(c * t for c, t in zip(coef[b, :6], terms))
        out[:, :, b] = gain * new[:, :, b] + coef[b, 6]
    return out, coef


def _outside_range(a: np.ndarray, b: np.ndarray, shift: int) -> np.ndarray:
    """(H, W) colour distance of a(x) from the range [min, max] of b over the (2 shift + 1)^2
    pixels around x, band by band: 0 where a's value lies between b's neighbours' values, as
    it does for b shifted by up to ``shift`` pixels, sub-pixel shifts and blur included."""
    k = np.ones((2 * shift + 1, 2 * shift + 1), np.uint8)
    lo, hi = cv2.erode(b, k), cv2.dilate(b, k)
    excess = np.maximum(lo - a, 0.0) + np.maximum(a - hi, 0.0)
    return np.sqrt((excess * excess).sum(axis=2))


def difference(plan: np.ndarray, new: np.ndarray, shift: int = SHIFT_PX, blur: float = BLUR_PX) -> np.ndarray:
    """(H, W) float32: the misregistration-tolerant colour distance of two (H, W, 3) float
    rasters (module docstring), smoothed over about 2 pixels."""
    a = cv2.GaussianBlur(plan.astype(np.float32), (0, 0), blur)
    b = cv2.GaussianBlur(new.astype(np.float32), (0, 0), blur)
    d = np.minimum(_outside_range(a, b, shift), _outside_range(b, a, shift))
    return cv2.GaussianBlur(d, (0, 0), 1.0)


def _regions(flag: np.ndarray, min_px: int) -> np.ndarray:
    """(H, W) int32 labels of the change regions (0: none) of a raw ``flag`` mask."""
    opened = cv2.morphologyEx(flag.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    m = cv2.morphologyEx(opened, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7)))
    n, found, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    labels = np.asarray(found, np.int64)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_px
    lut = np.zeros(n, np.int32)
    lut[keep] = np.arange(1, keep.sum() + 1)
    return lut[labels]


def _centre(region: np.ndarray, t) -> tuple[float, float]:
    rows, cols = np.nonzero(region)
    return float(t.c + t.a * (cols.mean() + 0.5)), float(t.f + t.e * (rows.mean() + 0.5))


def _polygons(labels: np.ndarray, diff: np.ndarray, lum: np.ndarray, grid: OutputGrid) -> list[dict]:
    t = grid.transform
    out: list[dict] = []
    for k in range(1, int(labels.max()) + 1):
        region = labels == k
        contours, _ = cv2.findContours(region.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        c = max(contours, key=cv2.contourArea)
        c = cv2.approxPolyDP(c, 0.7, True).reshape(-1, 2).astype(float)
        if len(c) < 3:
            continue
        XY = np.column_stack([t.c + t.a * (c[:, 0] + 0.5), t.f + t.e * (c[:, 1] + 0.5)])
        out.append(
            {
                "id": f"C{len(out) + 1}",
                "area_m2": float(region.sum()) * grid.gsd**2,
                "mean_difference": float(np.nanmean(diff[region])),
                "mean_luminance_change": float(np.nanmean(lum[region])),
                "centroid": _centre(region, t),
                "coords": XY,
            }
        )
    out.sort(key=lambda p: -float(p["area_m2"]))
    return [dict(p, id=f"C{i + 1}") for i, p in enumerate(out)]


def detect_changes(
    plan: np.ndarray,
    plan_valid: np.ndarray,
    new: np.ndarray,
    new_valid: np.ndarray,
    grid: OutputGrid,
    *,
    min_area_m2: float | None = None,
    k_mad: float = K_MAD,
) -> ChangeResult:
    """The :class:`ChangeResult` of ``new`` against ``plan`` (both (H, W, 3) uint8 on ``grid``,
    with their (H, W) bool valid masks); ``min_area_m2`` default :data:`MIN_AREA_PX` pixels."""
    common = np.asarray(plan_valid, bool) & np.asarray(new_valid, bool)
    inner = cv2.erode(common.astype(np.uint8), np.ones((2 * EDGE_PX + 1,) * 2, np.uint8)) > 0
    min_m2 = MIN_AREA_PX * grid.gsd**2 if min_area_m2 is None else float(min_area_m2)
    if not inner.any():
        z = np.zeros(grid.shape, bool)
        nan = np.full(grid.shape, np.nan, np.float32)
        return ChangeResult(z, nan, float("nan"), common, new.copy(), np.zeros((3, 7)), (), min_m2, 0.0, 0.0)
    norm, coef = normalise(new, plan, inner)
    diff = difference(plan, norm)
    vals = diff[inner]
    med = float(np.median(vals))
    mad = float(np.median(np.abs(vals - med)))
    threshold = max(med + k_mad * 1.4826 * mad, MIN_LEVEL)
    labels = _regions((diff > threshold) & inner, max(1, int(np.ceil(min_m2 / grid.gsd**2))))
    weights = np.array([0.114, 0.587, 0.299])  # BGR luminance
    lum = (norm - plan.astype(np.float32)) @ weights
    polygons = _polygons(labels, diff, lum, grid)
    diff_out = np.where(common, diff, np.nan).astype(np.float32)
    normalised = np.clip(np.rint(norm), 0, 255).astype(np.uint8)
    return ChangeResult(labels > 0, diff_out, threshold, common, normalised, coef, tuple(polygons), min_m2, med, mad)
