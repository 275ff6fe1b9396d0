"""Which photo gives each output pixel of a mosaic: per photo a score map, per pixel the best-scored photo.

Each photo's score is cos(theta) / sigma on a coarse grid (:func:`score_inputs`), upsampled and
ramped down near the photo's border (:func:`score_map`); the label of an output pixel is the
photo with the highest score (:func:`label_map`). The formula and its terms are explained in
:mod:`rectify.mosaic.compose`.
"""

from __future__ import annotations

import cv2
import numpy as np

from rectify.actions.image import TILE
from rectify.gsd_map import gsd_map
from rectify.mosaic.quality import precision_map
from rectify.nodata import fill_nan
from rectify.resample.resampler import Resampler

#: Distance from a photo's valid edge over which its weight ramps from 0 to 1, output pixels.
FEATHER_PX = 32
#: Coarse cell of the GSD / obliquity maps, output pixels (both are smooth).
SCORE_STEP = 16


def view_cosine(camera, surface, XY) -> np.ndarray:
    """(N,) cos of the angle between the view ray and the facade normal at XY (N, 2) metres
    (``surface.view_cosine`` with the camera matrix). Exact for a calibrated camera; with a
    nominal K (no camera given) an approximation, which is all a preference needs.
    """
    return surface.view_cosine(np.asarray(camera.K, dtype=np.float64), XY)


def score_inputs(part, grid, lens_px) -> None:
    """The photo's coarse GSD map, predicted sigma and score quality cos(theta) / sigma."""
    sol = part.solution
    part.gmap = gsd_map(sol.camera, sol.surface, grid, SCORE_STEP)
    nh, nw = part.gmap.shape
    t = part.gmap.transform
    X, Y = np.meshgrid(t.c + t.a * (np.arange(nw) + 0.5), t.f + t.e * (np.arange(nh) + 0.5))
    XY = np.column_stack([X.ravel(), Y.ravel()])
    cos = view_cosine(sol.camera, sol.surface, XY)
    part.sigma = precision_map(sol, part.gmap.values, XY, lens_px).reshape(nh, nw)
    part.quality = cos.reshape(nh, nw) / part.sigma


def _upsample(coarse: np.ndarray, step: int, shape) -> np.ndarray:
    """Bilinear (H, W) float32 from cell values sampled at the cell centres: cv2.resize maps
    output pixel x to cell coordinate (x + 0.5) / step - 0.5, which is that sampling."""
    nh, nw = coarse.shape
    up = cv2.resize(coarse, (nw * step, nh * step), interpolation=cv2.INTER_LINEAR)
    return np.ascontiguousarray(up[: shape[0], : shape[1]])


def _valid_mask(part, grid) -> np.ndarray:
    """(H, W) uint8 255 where the photo sees the output pixel, from the resampler's maps
    (no interpolation of pixels: the mask does not depend on the source level)."""
    sol = part.solution
    camera = sol.camera if sol.camera.calibrated else None
    w, h = part.inputs.image_size
    probe = np.zeros((h, w), np.uint8)  # geometry only: never read (and never touched in memory)
    rs = Resampler(probe, camera, sol.surface, grid, "nearest", antialias="off")
    out = np.empty(grid.shape, np.uint8)
    for r0 in range(0, grid.height, TILE):
        for c0 in range(0, grid.width, TILE):
            th, tw = min(TILE, grid.height - r0), min(TILE, grid.width - c0)
            out[r0 : r0 + th, c0 : c0 + tw] = rs.maps(r0, c0, th, tw)[2]
    return out


def border_ramp(valid8: np.ndarray) -> np.ndarray:
    """min(1, distance to the nearest invalid pixel / FEATHER_PX), float32; 0 outside.
    The grid edge is not a photo edge: distanceTransform measures to zero pixels only."""
    dist = cv2.distanceTransform(valid8, cv2.DIST_L2, 5)
    return np.minimum(dist * (1.0 / FEATHER_PX), 1.0, out=dist)


def score_map(quality: np.ndarray, valid8: np.ndarray) -> np.ndarray:
    """(H, W) float32 score of one photo: quality (H, W) (cos(theta) / gsd, per metre) times
    the border ramp; -1 where the photo does not see the pixel (valid8 (H, W) uint8 0/255).
    A photo twice as good as its neighbour thus hands over FEATHER_PX / 2 inside its border."""
    score = quality.astype(np.float32, copy=True)
    score *= border_ramp(valid8)
    score[valid8 == 0] = -1.0
    return score


def label_map(parts, grid) -> tuple[np.ndarray, np.ndarray]:
    """(label (H, W) int16: index of the best-scored photo, -1 where no photo sees the
    facade; seen_by (H, W) uint8: how many photos see each output pixel, saturating)."""
    best = np.full(grid.shape, -1.0, np.float32)
    label = np.full(grid.shape, -1, np.int16)
    seen_by = np.zeros(grid.shape, np.uint8)
    for i, part in enumerate(parts):
        valid8 = _valid_mask(part, grid)
        cv2.add(seen_by, valid8 // 255, dst=seen_by)
        score = score_map(_upsample(fill_nan(part.quality), part.gmap.step_px, grid.shape), valid8)
        better = score > best
        best[better] = score[better]
        label[better] = i
    return label, seen_by
