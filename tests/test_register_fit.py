"""The registration fit (rectify.register.fit): a known projective transform recovered from
noisy ties with mismatches, its statistics, and the refusals."""

from __future__ import annotations

import numpy as np
import pytest
from affine import Affine

from rectify.grid import OutputGrid
from rectify.homography import ProjectiveTransform
from rectify.register.fit import MAX_SIGMA0_PX, RegistrationError, Ties, check_points, fit_registration

GSD = 0.01
GRID = OutputGrid(Affine.translation(0.0, 6.0) @ Affine.scale(GSD, -GSD), 800, 600)
#: the truth: undistorted pixels of a 1200 x 900 photo -> facade metres (an oblique view)
TRUE = ProjectiveTransform([[0.0062, 0.0004, 0.2], [0.0003, -0.0071, 6.1], [4e-5, 1e-5, 1.0]])


def ties(n=300, noise_px=0.1, outliers=0, seed=0):
    rng = np.random.default_rng(seed)
    uv = rng.uniform([20, 20], [1180, 880], (n + outliers, 2))
    XY = TRUE(uv) + rng.normal(0.0, noise_px * GSD, (n + outliers, 2))
    XY[n:] += rng.uniform(0.03, 0.2, (outliers, 2)) * rng.choice([-1, 1], (outliers, 2))  # mismatches
    return Ties(uv, uv, XY)


def _error_px(t: ProjectiveTransform) -> float:
    uv = np.mgrid[0:1200:50, 0:900:50].reshape(2, -1).T.astype(float)
    return float(np.abs(t(uv) - TRUE(uv)).max()) / GSD


def test_recovers_the_transform_and_rejects_the_mismatches():
    reg = fit_registration(ties(outliers=25), GRID, photo_size=(1200, 900))
    assert _error_px(reg.transform) < 0.05  # 300 ties of 0.1 px: the transform is good to a few hundredths
    assert set(reg.candidates) == set(range(300, 325))  # every mismatch, nothing else, is a candidate for change
    assert reg.stable[:300].all()
    assert reg.sigma0_px == pytest.approx(0.1, rel=0.15)
    assert reg.rms_px == pytest.approx(0.1 * np.sqrt(2), rel=0.15)


def test_snooping_removes_a_small_blunder_that_magsac_keeps():
    t = ties(noise_px=0.05)
    xy = t.plan_xy.copy()
    xy[7] += [1.2 * GSD, 0.0]  # 1.2 px: inside MAGSAC's threshold, far beyond 0.05 px noise
    reg = fit_registration(Ties(t.new_px, t.new_uv, xy), GRID)
    assert not reg.gross[7] and "t8" in reg.snooped
    assert list(reg.candidates) == [7]


def test_sigma_map_predicts_the_error():
    # the predicted sigma against the spread of the transforms of 40 noise draws
    errs = []
    for seed in range(40):
        reg = fit_registration(ties(n=60, noise_px=0.3, seed=seed), GRID)
        errs.append(reg.transform(np.array([[600.0, 450.0]]))[0] - TRUE(np.array([[600.0, 450.0]]))[0])
    measured = np.sqrt(np.mean(np.sum(np.square(errs), axis=1)) / 2)
    sig = reg.sigma
    cell = sig.values[sig.values.shape[0] // 2, sig.values.shape[1] // 2]
    # the semi-major axis bounds the per-axis sigma; both of the same order
    assert 0.5 * measured < cell < 3.0 * measured
    full = sig.full(GRID)
    assert full.shape == GRID.shape and np.isfinite(full).mean() > 0.5


def test_check_points():
    uv = np.array([[100.0, 100.0], [1100.0, 800.0], [600.0, 400.0]])
    XY = TRUE(uv) + [[0.002, 0.0], [0.0, -0.002], [0.0, 0.0]]
    c = check_points(TRUE, uv, XY, ["K1", "K2", "K3"])
    assert c["n"] == 3 and c["rmse_m"] == pytest.approx(np.sqrt(2 * 0.002**2 / 3), rel=1e-6)
    assert c["points"][0]["vX_m"] == pytest.approx(-0.002)


def test_too_few_ties_refused():
    with pytest.raises(RegistrationError, match="at least 12"):
        fit_registration(ties(n=8), GRID, what="new.jpg")


def test_random_ties_refused():
    rng = np.random.default_rng(3)
    uv = rng.uniform(0, 1000, (200, 2))
    XY = rng.uniform(0, 6, (200, 2))
    with pytest.raises(RegistrationError, match="new.jpg"):
        fit_registration(Ties(uv, uv, XY), GRID, what="new.jpg")


def test_a_fit_that_fails_its_statistics_is_refused():
    # consistent with one plane only to ~3 px: no sub-pixel matcher on the same facade does that
    with pytest.raises(RegistrationError, match="fails its statistics"):
        fit_registration(ties(noise_px=2.2 * MAX_SIGMA0_PX), GRID)


def test_ties_in_one_corner_refused():
    t = ties(n=3000)
    near = np.flatnonzero((t.new_uv[:, 0] < 150) & (t.new_uv[:, 1] < 150))
    assert len(near) > 30
    with pytest.raises(RegistrationError, match="% of the overlap"):
        fit_registration(Ties(t.new_px[near], t.new_uv[near], t.plan_xy[near]), GRID)


def test_weights_favour_the_precise_ties():
    rng = np.random.default_rng(5)
    uv = rng.uniform([20, 20], [1180, 880], (300, 2))
    sigma = np.where(np.arange(300) % 2 == 0, 0.05, 1.0)  # every other tie ten times worse
    XY = TRUE(uv) + rng.normal(0.0, 1.0, (300, 2)) * (sigma * GSD)[:, None]
    equal = fit_registration(Ties(uv, uv, XY), GRID)
    weighted = fit_registration(Ties(uv, uv, XY, weights=1.0 / sigma**2), GRID)
    assert _error_px(weighted.transform) < 0.5 * _error_px(equal.transform)
