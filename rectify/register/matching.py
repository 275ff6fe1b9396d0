"""Tie points between a new photo and a plan's raster, by the block's matcher
(:mod:`rectify.block.ties`: SIFT on a reduced decode, ratio test and cross-check, MAGSAC with
a second hypothesis for a shift by a repeated element, bucketing, NCC refinement at full
resolution).

The plan's raster is the second "photo": a camera without distortion whose undistorted
pixels are its own, and a pixel (col, row) of it is the facade point at the centre of that
pixel of the plan's grid. The new photo is matched to it once unguided; each hypothesis of
that match (the first and, for a repeated facade, the second) is then matched again guided
by its own homography, and the one more ties confirm at full resolution is kept. Each tie is
weighted by its precision in plan pixels (:func:`_weights`).
"""

from __future__ import annotations

import cv2
import numpy as np

from rectify.block.ties import bucket, detect, pair_model, refine, to_gray
from rectify.camera import BrownCamera
from rectify.register.fit import Ties
from rectify.register.plan import Plan

__all__ = ["find_ties", "GUIDED_RADIUS_PX"]

#: Radius of the guided matching around a hypothesis' prediction, plan pixels.
GUIDED_RADIUS_PX = 12.0
#: Localisation of a SIFT keypoint, pixels of the decode it was found on (1 sigma).
SIFT_SIGMA_PX = 0.3
#: Precision of the normalised cross-correlation peak in the plan's raster, plan pixels (1 sigma).
NCC_SIGMA_PX = 0.1
#: Ties kept per bucket: one plane between two images takes denser ties than a block's pairs
#: (the transform's precision at the corners of the plan grows with them).
PER_CELL = 16


def _plan_xy(plan: Plan, colrow: np.ndarray) -> np.ndarray:
    t = plan.grid.transform
    return np.column_stack([t.c + t.a * (colrow[:, 0] + 0.5), t.f + t.e * (colrow[:, 1] + 0.5)])


def _confirmed(model, fn, fp, grays, camera: BrownCamera, plan_camera: BrownCamera, size):
    """(raw new px (K, 2), plan col/row (K, 2), matches) of a hypothesis after guided
    matching, bucketing and the full-resolution refinement; grays : the (new photo, plan)
    full-resolution grey images."""
    guided = pair_model(0, 1, fn, fp, predicted=model.H, radius_px=GUIDED_RADIUS_PX) or model
    kept = bucket(guided, fn, size, per_cell=PER_CELL)
    xa = fn.xy[kept.ia]
    gray_new, gray_plan = grays
    xb, ok, _ = refine(gray_new, gray_plan, camera, plan_camera, guided.H, xa, search=2.0 + 2.0 * fn.reduced_by)
    return xa[ok], xb[ok], guided.n_matches


def find_ties(image: np.ndarray, camera: BrownCamera, plan: Plan, mask: np.ndarray | None = None) -> Ties:
    """The :class:`Ties` of the new photo ``image`` (raw frame; its fitted ``camera``) with
    ``plan``; ``mask`` (H, W) bool of the photo, True where ties may be. No ties (an empty
    set) when the matcher finds no pair model: the caller refuses the photo."""
    plan_camera = BrownCamera.uncalibrated(plan.grid.width, plan.grid.height)
    fn = detect(image, camera, mask)
    fp = detect(plan.image, plan_camera, plan.valid)
    model = pair_model(0, 1, fn, fp)
    empty = Ties(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)), (), 0, "sift")
    if model is None:
        return empty
    size = (image.shape[1], image.shape[0])
    grays = (to_gray(image), to_gray(plan.image))
    best = None
    for hyp in (model, model.alternative):
        if hyp is None:
            continue
        found = _confirmed(hyp, fn, fp, grays, camera, plan_camera, size)
        if best is None or len(found[0]) > len(best[0]):
            best = found
    assert best is not None
    xa, xb, n_matches = best
    # SIFT gives one keypoint per orientation at a location: keep one tie per new-photo pixel
    _, first = np.unique(np.round(xa * 100.0).astype(np.int64), axis=0, return_index=True)
    xa, xb = xa[np.sort(first)], xb[np.sort(first)]
    if not len(xa):
        return empty
    uv = camera.undistort(xa)
    return Ties(xa, uv, _plan_xy(plan, xb), (), n_matches, "sift", _weights(uv, xb, fn.reduced_by))


def _weights(uv: np.ndarray, xb: np.ndarray, reduced_by: float) -> np.ndarray:
    """(K,) relative weights 1/sigma^2 of the ties, in plan pixels: the NCC peak in the plan plus
    the SIFT keypoint's localisation in the new photo carried to the plan by the local scale of
    the photo -> plan mapping (an oblique photo's far side is coarser and weighs less)."""
    if len(uv) < 4:
        return np.ones(len(uv))
    H, _ = cv2.findHomography(uv, xb, 0)
    if H is None:
        return np.ones(len(uv))
    w = uv @ H[2, :2] + H[2, 2]
    scale = np.sqrt(np.abs(np.linalg.det(H)) / np.abs(w) ** 3)  # plan pixels per photo pixel, locally
    sigma2 = NCC_SIGMA_PX**2 + (scale * SIFT_SIGMA_PX * reduced_by) ** 2
    return 1.0 / sigma2
