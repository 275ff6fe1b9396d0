"""What each photo of a mosaic delivers: the precision of a located point, and its exposure.

Precision (:func:`precision_map`). A facade point (X, Y) taken from photo i is as good as
photo i locates it. Its predicted standard error, radial (sqrt(sigma_X^2 + sigma_Y^2)),
metres:

    sigma_i(X, Y)^2 = trace(J_p Sigma_p J_p')                 the fit: parameter covariance
                    + 2 (g_i(X, Y) * s_px)^2                  the image: one pixel's worth

J_p Sigma_p J_p' : :meth:`rectify.homography.ProjectiveTransform.locate` at the undistorted
    pixel H^-1 (X, Y) (sigma0^2 (J'WJ)^-1 propagated, so few or noisy control points give
    a large sigma, growing away from the points);
g_i : source GSD, metres per photo pixel in the worst direction (:mod:`rectify.gsd_map`);
s_px = hypot(PIXEL_SIGMA_PX, lens_rms_px): the precision of a pixel position as the
    resampled image carries it (PIXEL_SIGMA_PX, interpolation and pointing) and the lens
    model's residual where it is known (a calibration's reprojection RMS, pixels).

A photo without redundancy (an exact fit of 4 points) has no covariance: its precision
is unknown, sigma = inf, and it is used only where no other photo sees the facade.

Exposure (:func:`exposure_gains`). Every photo is resampled once more onto a grid
GAIN_STEP times coarser (linear, box-averaged by the resampler's antialiasing), its valid
mask eroded by one coarse pixel; on each pairwise overlap (pixels below 98 % of full
scale in both photos) the mean of each channel, m_ij for photo i on its overlap with
photo j. The gains g (one per photo and channel) minimise, in logarithms,

    sum_ij N_ij (log g_i + log m_ij - log g_j - log m_ji)^2  +  GAIN_PRIOR * N (log g_i)^2

with the reference photo's gain fixed to 1 (the one with the largest share, so the
mosaic keeps its exposure); N_ij is the overlap's pixel count, N the largest. The small
prior only pins photos that overlap no other. A photo whose gains are all within
GAIN_DEADBAND of 1 keeps gain 1 (a 1 % step is below what the eye sees on a facade, and
re-scaling would only re-quantise the photo). This is OpenCV's GainCompensator /
ChannelsCompensator model (the facade frame instead of the panorama's), solved exactly
for the ratios rather than with its sigma_N / sigma_g prior.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from affine import Affine

from rectify.grid import OutputGrid
from rectify.resample.resampler import Resampler

#: Precision of a pixel position in the resampled image (interpolation, pointing), photo pixels.
PIXEL_SIGMA_PX = 0.3
#: The exposure gains are estimated on a grid this many times coarser than the mosaic's.
GAIN_STEP = 8
#: Gains within this of 1 are not applied.
GAIN_DEADBAND = 0.01
#: Weight of log g = 0 relative to the largest overlap (pins photos that overlap no other).
GAIN_PRIOR = 1e-6
#: Overlap pixels at or above this fraction of full scale in either photo are left out.
_SATURATED = 0.98


def precision_map(solution, gmap, XY: np.ndarray, lens_rms_px: float | None = None) -> np.ndarray:
    """(N,) predicted radial sigma (metres) of a facade point at XY (N, 2) located from this
    photo; ``gmap`` values (N,) the photo's source GSD at those points (metres per pixel).
    inf where the fit has no covariance; NaN where the GSD is (the photo does not see XY)."""
    XY = np.asarray(XY, dtype=np.float64).reshape(-1, 2)
    gsd = np.asarray(gmap, dtype=np.float64).ravel()
    s_px = math.hypot(PIXEL_SIGMA_PX, float(lens_rms_px or 0.0))
    image = 2.0 * (gsd * s_px) ** 2
    transform = solution.transform
    uu = transform.inverse(XY)
    _, cov = transform.locate(np.atleast_2d(uu))
    if cov is None:
        return np.where(np.isfinite(gsd), np.inf, np.nan)
    fit = np.maximum(cov[:, 0, 0] + cov[:, 1, 1], 0.0)
    return np.sqrt(fit + image)


def coarse_grid(grid: OutputGrid, step: int = GAIN_STEP) -> OutputGrid:
    """The grid ``step`` times coarser, same top-left corner (covers at least the grid)."""
    return OutputGrid(grid.transform @ Affine.scale(step), -(-grid.width // step), -(-grid.height // step))


def _coarse_photo(image, solution, grid):
    """(data (h, w, C) float64, usable (h, w) bool) of one photo on the coarse grid."""
    camera = solution.camera if solution.camera.calibrated else None
    rs = Resampler(image, camera, solution.surface, grid, "linear", antialias="auto")
    t = rs.tile(0, 0, grid.height, grid.width)
    data, valid = t.data, t.valid
    data = data.astype(np.float64).reshape(grid.shape + (-1,))
    full = 1.0 if image.dtype == np.float32 else float(np.iinfo(image.dtype).max)
    valid = cv2.erode(valid.view(np.uint8), np.ones((3, 3), np.uint8), borderValue=1) > 0
    return data, valid & (data < _SATURATED * full).all(axis=2) & (data > 0).all(axis=2)


def exposure_gains(images, solutions, grid: OutputGrid, reference: int) -> tuple[np.ndarray, list[dict]]:
    """Gains (n_photos, C) float64 in the photos' channel order, and the overlaps used
    [{a, b, pixels, ratio (mean of a / mean of b per channel, before the gains)}]."""
    cg = coarse_grid(grid)
    coarse = [_coarse_photo(img, sol, cg) for img, sol in zip(images, solutions)]
    n, C = len(coarse), coarse[0][0].shape[2]
    rows, rhs, weights, overlaps = [], [], [], []
    for a in range(n):
        for b in range(a + 1, n):
            both = coarse[a][1] & coarse[b][1]
            N = int(both.sum())
            if N < 16:
                continue
            ma, mb = coarse[a][0][both].mean(axis=0), coarse[b][0][both].mean(axis=0)
            row = np.zeros(n)
            row[a], row[b] = 1.0, -1.0
            rows.append(row)
            rhs.append(np.log(mb) - np.log(ma))
            weights.append(float(N))
            overlaps.append({"a": a, "b": b, "pixels": N, "ratio": (ma / mb).tolist()})
    gains = np.ones((n, C))
    if not rows:
        return gains, overlaps
    prior = GAIN_PRIOR * max(weights)
    A = np.vstack(rows + [np.eye(n)[k] for k in range(n)])
    B = np.vstack(rhs + [np.zeros(C)] * n)
    w = np.sqrt(np.array(weights + [prior] * n))
    keep = np.arange(n) != reference  # log g_ref = 0: drop its column
    sol, *_ = np.linalg.lstsq(A[:, keep] * w[:, None], B * w[:, None], rcond=None)
    gains[keep] = np.exp(sol)
    gains[np.all(np.abs(gains - 1.0) < GAIN_DEADBAND, axis=1)] = 1.0
    return gains, overlaps
