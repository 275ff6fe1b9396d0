"""Change detection on one grid (rectify.register.change): what is not a change (another
exposure, a brightness gradient, a one-pixel misregistration, the same raster) and what is."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from affine import Affine

from rectify.grid import OutputGrid
from rectify.register.change import detect_changes, normalise
from rectify.synthetic import facade_texture

GSD = 0.01
TEX = facade_texture(6.0, 4.0, 100.0, seed=2, labels=False)
PLAN = TEX.image
H, W = PLAN.shape[:2]
GRID = OutputGrid(Affine.translation(0.0, 4.0) @ Affine.scale(GSD, -GSD), W, H)
VALID = np.ones((H, W), bool)


def darker(img, gain=0.7, spread=0.4):
    g = gain * (1.0 + spread * (np.arange(W) / (W - 1) - 0.5))[None, :, None]
    return np.clip(np.rint(img * g), 0, 255).astype(np.uint8)


def later(shift=(0, 0)):
    """The plan re-sampled with a sub-pixel to one-pixel shift (a registration error) and blurred a little."""
    M = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
    img = cv2.warpAffine(PLAN, M, (W, H), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
    return cv2.GaussianBlur(img, (0, 0), 0.6)


def test_the_same_raster_has_no_change():
    r = detect_changes(PLAN, VALID, PLAN.copy(), VALID, GRID)
    assert r.polygons == () and not r.mask.any()


@pytest.mark.parametrize("shift", [(0.5, 0.0), (1.0, -0.7)])
def test_exposure_gradient_and_misregistration_are_no_change(shift):
    r = detect_changes(PLAN, VALID, darker(later(shift)), VALID, GRID)
    assert r.polygons == ()
    assert r.mask.mean() == 0


def test_normalisation_undoes_gain_and_gradient():
    new = darker(PLAN)
    norm, coef = normalise(new, PLAN, VALID)
    err = np.abs(norm - PLAN.astype(np.float32))
    assert np.median(err) < 1.5  # rounding of the darkened raster only
    assert coef.shape == (3, 7)


def test_a_painted_patch_is_one_polygon_with_its_area():
    new = later((0.4, 0.3)).copy()
    cv2.rectangle(new, (200, 150), (259, 199), (60, 80, 200), -1)  # 60 x 50 px of red paint
    cv2.line(new, (400, 60), (520, 120), (40, 200, 60), 6)  # a graffiti stroke
    r = detect_changes(PLAN, VALID, darker(new), VALID, GRID)
    assert len(r.polygons) == 2
    big = r.polygons[0]
    assert big["area_m2"] == pytest.approx(60 * 50 * GSD**2, rel=0.15)
    X, Y = big["centroid"]
    assert X == pytest.approx(2.3, abs=0.03) and Y == pytest.approx(4.0 - 1.75, abs=0.03)
    assert big["mean_difference"] > r.threshold
    assert big["mean_luminance_change"] < 0  # red paint on ochre plaster is darker
    truth = np.zeros((H, W), bool)
    truth[150:200, 200:260] = True
    assert (r.mask & truth).sum() / truth.sum() > 0.9


def test_minimum_area_drops_small_regions():
    new = PLAN.copy()
    cv2.rectangle(new, (100, 100), (109, 109), (0, 0, 255), -1)  # 100 px
    assert len(detect_changes(PLAN, VALID, new, VALID, GRID).polygons) == 1
    assert detect_changes(PLAN, VALID, new, VALID, GRID, min_area_m2=150 * GSD**2).polygons == ()


def test_only_the_common_area_is_compared():
    half = VALID.copy()
    half[:, W // 2 :] = False
    new = PLAN.copy()
    new[:, W // 2 :] = 0  # no photo there: not a change
    r = detect_changes(PLAN, VALID, new, half, GRID)
    assert r.polygons == () and r.common.sum() == half.sum()
