"""Tests for rectify.quality: blunder detection and its false-alarm rate, leave-one-out
residuals against explicit refits, the residual cofactors, statistics by hand."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import facade_view
from scipy import stats

from rectify.errors import SettingsError
from rectify.homography import ProjectiveTransform, apply_homography
from rectify.quality import (
    CE90_FACTOR,
    NSSDA95_FACTOR,
    adjust,
    check_residuals,
    drop_outliers,
    residual_stats,
)

FACADE = (20.0, 12.0)
CORNERS = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 12.0], [0.0, 12.0]])


def metres_to_pixels(rng, f=3000.0):
    """(3, 3) homography facade metres -> pixels of a random pinhole view from outside."""
    roll, pitch, yaw = rng.uniform(-10, 10), rng.uniform(-25, 25), rng.uniform(-35, 35)
    return facade_view(yaw, pitch, roll, rng.uniform(15, 30), f=f)[1]


def scene(rng, n=10, sigma=0.002):
    """(uv (n,2) exact pixels, XY (n,2) true metres, observed XY with N(0, sigma) noise, ids)."""
    H = metres_to_pixels(rng)
    XY = np.vstack(
        [
            CORNERS + rng.uniform(0, 1.5, (4, 2)) * [[1, 1], [-1, 1], [-1, -1], [1, -1]],
            rng.uniform([0, 0], FACADE, (n - 4, 2)),
        ]
    )
    uv = apply_homography(H, XY)[0]
    return uv, XY, XY + rng.normal(0, 1, XY.shape) * sigma, [f"P{i + 1}" for i in range(n)]


# ------------------------------------------------------------------ blunders
def test_gross_blunder_is_flagged_and_dropped():
    rng = np.random.default_rng(10)
    for trial in range(20):
        uv, XY, obs, ids = scene(rng)
        j = trial % 10
        direction = rng.normal(size=2)
        obs[j] += 0.3 * direction / np.linalg.norm(direction)
        first = adjust(uv, obs, ids)
        assert first.snooping.worst == j
        assert first.flagged_ids[0] == ids[j] or ids[j] in first.flagged_ids
        res = drop_outliers(uv, obs, ids)
        assert [d.id for d in res.dropped] == [ids[j]]
        d = res.dropped[0]
        assert d.statistic > d.critical_value and d.p_value < 0.001 / 10 and d.round == 1
        assert np.hypot(*d.loo_residual_m) == pytest.approx(0.3, abs=0.03)
        assert res.n == 9 and res.flagged_ids == ()
        assert res.sigma0_m == pytest.approx(0.002, rel=0.6)
        assert ids[j] in d.describe() and "removed" in d.describe()


def test_clean_data_false_alarm_rate_matches_alpha():
    """200 clean networks of 10 points with unequal, correctly stated precisions.

    Each point's statistic follows F(2, r-2): the share of point tests beyond the level
    0.02 is 0.02 (2000 tests: 40 +- 6), the p-values are uniform, and the family-wise
    test at alpha = 0.001 (Bonferroni) raises at most a few alarms in 200 networks.
    """
    rng = np.random.default_rng(11)
    p_values, alarms = [], 0
    for _ in range(200):
        uv, XY, _, ids = scene(rng)
        sig = rng.choice([0.002, 0.005], size=10)
        obs = XY + rng.normal(size=XY.shape) * sig[:, None]
        adj = adjust(uv, obs, ids, weights=1 / sig**2, alpha=0.001)
        assert adj.snooping.dof == (2, 10) and adj.snooping.alpha_point == pytest.approx(1e-4)
        alarms += bool(adj.snooping.flagged.any())
        p_values.append(adj.snooping.p_value)
    p = np.concatenate(p_values)
    assert 20 <= np.sum(p < 0.02) <= 62
    assert stats.kstest(p, "uniform").pvalue > 1e-3
    assert alarms <= 2


def test_misstated_precision_is_not_tested_as_blunder_but_inflates_sigma0():
    # the test uses the estimated sigma0, so a wrong a-priori scale changes nothing
    rng = np.random.default_rng(12)
    uv, XY, obs, ids = scene(rng, sigma=0.01)
    a = adjust(uv, obs, ids, weights=np.full(10, 1 / 0.002**2))
    b = adjust(uv, obs, ids)
    np.testing.assert_allclose(a.snooping.statistic, b.snooping.statistic, rtol=1e-9)
    assert a.sigma0_m == pytest.approx(b.sigma0_m)


def test_drop_outliers_stops_before_too_few_points():
    rng = np.random.default_rng(13)
    uv, XY, obs, ids = scene(rng, n=7)
    obs[4] += [0.4, -0.2]
    kept = drop_outliers(uv, obs, ids, min_points=7)
    assert kept.dropped == () and kept.n == 7
    assert "P5 is flagged" in " ".join(kept.notes) and "fewer than 7" in " ".join(kept.notes)
    res = drop_outliers(uv, obs, ids)  # default: may go down to 5 points
    assert [d.id for d in res.dropped] == ["P5"] and res.n == 6 and res.flagged_ids == ()
    # with 5 points left the test is no longer possible, and the adjustment says so
    five = drop_outliers(uv[:5], obs[:5], ids[:5])
    assert five.dropped == () and five.snooping is None
    assert any("redundancy >= 3" in s for s in five.notes)


def test_settings_are_checked():
    rng = np.random.default_rng(14)
    uv, _, obs, ids = scene(rng)
    with pytest.raises(SettingsError, match="alpha"):
        adjust(uv, obs, ids, alpha=1.5)
    with pytest.raises(SettingsError, match="min_points"):
        drop_outliers(uv, obs, ids, min_points=4)


# ------------------------------------------------------------------ leave-one-out, cofactors
def test_loo_residuals_equal_explicit_refit():
    rng = np.random.default_rng(15)
    uv, XY, obs, ids = scene(rng, n=8)
    w = rng.uniform(0.5, 3, 8)
    adj = adjust(uv, obs, ids, weights=w)
    for i in range(8):
        keep = np.arange(8) != i
        t = ProjectiveTransform.from_estimate(uv[keep], obs[keep], weights=w[keep])
        # adjust() refits with the weights normalised over all 8 points, this with 7: the same
        # cost, two LM runs, each locating the minimum to ~1e-6 of the parameters' standard
        # deviations (see test_homography's scale-free test), so the predictions agree to ~1e-6
        # of their standard deviation (seen: up to 1.7e-10 m against 1.4-6.8 mm; 1e-12 m was one machine's).
        xy, cov = t.locate(uv[i : i + 1])
        np.testing.assert_allclose(adj.loo_residuals[i], xy[0] - obs[i], atol=1e-5 * np.sqrt(np.trace(cov[0])))


def test_cofactors_linearise_the_refits():
    """Q_vv from the fit predicts the refits: the left-out residual is W_i^-1 Q_vv,ii^-1 v_i
    and the drop of the weighted residual sum is v_i' Q_vv,ii^-1 v_i (exact for a linear
    model); the local redundancy numbers add up to r."""
    rng = np.random.default_rng(16)
    uv, XY, obs, ids = scene(rng, n=10)
    w = rng.uniform(0.5, 3, 10)
    adj = adjust(uv, obs, ids, weights=w)
    Q = adj.cofactor_residuals
    W = adj.weights
    v = adj.residuals
    Qi = np.linalg.inv(Q)
    loo_lin = np.einsum("nij,nj->ni", Qi, v) / W
    np.testing.assert_allclose(loo_lin, adj.loo_residuals, atol=2e-3 * np.abs(adj.loo_residuals).max())
    drop = np.einsum("ni,nij,nj->n", v, Qi, v)
    omega = (W * v * v).sum()
    F_lin = (drop / 2) / ((omega - drop) / (adj.redundancy - 2))
    np.testing.assert_allclose(F_lin, adj.snooping.statistic, rtol=1e-3)
    assert adj.redundancy_numbers.sum() == pytest.approx(adj.redundancy, rel=1e-9)
    assert np.all((adj.redundancy_numbers > 0) & (adj.redundancy_numbers < 2))


def test_linear_leave_one_out_agrees_with_refits_and_scales():
    rng = np.random.default_rng(22)
    uv, XY, obs, ids = scene(rng, n=12)
    obs[3] += [0.05, 0.0]
    a = adjust(uv, obs, ids, loo="refit")
    b = adjust(uv, obs, ids, loo="linear")
    np.testing.assert_allclose(b.loo_residuals, a.loo_residuals, atol=1e-3 * np.abs(a.loo_residuals).max())
    np.testing.assert_allclose(b.snooping.statistic, a.snooping.statistic, rtol=5e-3)
    assert a.flagged_ids == b.flagged_ids == ("P4",)
    # "auto" switches to the linear form for many points: 400 points stay fast
    uv, XY, obs, ids = scene(rng, n=400)
    big = adjust(uv, obs, ids)
    assert big.loo_residuals.shape == (400, 2) and big.snooping.dof == (2, 790)
    with pytest.raises(SettingsError, match="loo"):
        adjust(uv, obs, ids, loo="fast")


def test_small_networks_say_what_is_missing():
    rng = np.random.default_rng(17)
    uv, XY, obs, ids = scene(rng, n=6)
    four = adjust(uv[:4], obs[:4], ids[:4])
    assert four.loo_residuals is None and four.snooping is None and four.sigma0_m is None
    assert any("at least 5 control points" in s for s in four.notes)
    five = adjust(uv[:5], obs[:5], ids[:5])
    assert five.loo_residuals.shape == (5, 2) and np.isfinite(five.loo_residuals).all()
    assert five.snooping is None and five.redundancy == 2
    assert any("redundancy is 2 with 5 points" in s for s in five.notes)


def test_point_that_cannot_be_left_out():
    # without D (or E) the other four have three collinear points: that point is essential
    rng = np.random.default_rng(18)
    H = metres_to_pixels(rng)
    XY = np.array([[0, 0], [10, 0], [20, 0], [0, 12], [20, 12.0]])
    uv = apply_homography(H, XY)[0]
    for loo in ("refit", "linear"):
        adj = adjust(uv, XY + rng.normal(0, 0.002, XY.shape), list("ABCDE"), loo=loo)
        bad = ~np.isfinite(adj.loo_residuals).all(axis=1)
        assert list(bad) == [False, False, False, True, True]
        assert any("without point D" in s for s in adj.notes)
        # one direction of D's error is checked by nothing: its cofactor block is singular
        assert np.linalg.det(adj.cofactor_residuals[3]) == pytest.approx(0, abs=1e-9)


def test_mirrored_fit_gets_a_note_and_arrays_are_read_only():
    rng = np.random.default_rng(19)
    uv, XY, obs, ids = scene(rng, n=6)
    adj = adjust(uv, obs * [-1, 1], ids)
    assert adj.transform.orientation == -1 and any("mirrored" in s for s in adj.notes)
    with pytest.raises(ValueError):
        adj.residuals[0, 0] = 1.0


# ------------------------------------------------------------------ statistics
def test_residual_stats_by_hand():
    v = np.array([[3.0, 4.0], [0.0, 0.0], [-3.0, -4.0]]) * 1e-3
    s = residual_stats(v)
    assert s["n"] == 3
    assert s["mean_x"] == pytest.approx(0) and s["mean_y"] == pytest.approx(0)
    assert s["mean_r"] == pytest.approx(10 / 3 * 1e-3)
    assert s["std_x"] == pytest.approx(3e-3) and s["std_y"] == pytest.approx(4e-3)
    assert s["std_r"] == pytest.approx(np.sqrt(75 / 9) * 1e-3)
    assert s["rmse_x"] == pytest.approx(np.sqrt(6) * 1e-3)
    assert s["rmse_y"] == pytest.approx(np.sqrt(32 / 3) * 1e-3)
    assert s["rmse_r"] == pytest.approx(np.sqrt(50 / 3) * 1e-3)
    assert s["max_r"] == pytest.approx(5e-3)
    assert s["ce90"] == pytest.approx(1.5175 * s["rmse_r"])
    assert s["nssda95"] == pytest.approx(1.7308 * s["rmse_r"])
    one = residual_stats([[1e-3, 0.0]])
    assert one["std_x"] is None and one["rmse_r"] == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="no residuals"):
        residual_stats(np.zeros((0, 2)))


def test_ce90_and_nssda_constants():
    # circular normal error with sigma per axis: RMSE_r = sqrt(2) sigma
    assert CE90_FACTOR == pytest.approx(np.sqrt(stats.chi2.ppf(0.90, 2) / 2), abs=1e-4)
    assert NSSDA95_FACTOR == pytest.approx(np.sqrt(stats.chi2.ppf(0.95, 2) / 2), abs=1e-4)
    rng = np.random.default_rng(20)
    e = rng.normal(0, 0.004, (200_000, 2))
    s = residual_stats(e)
    r = np.hypot(e[:, 0], e[:, 1])
    assert np.mean(r <= s["ce90"]) == pytest.approx(0.90, abs=0.003)
    assert np.mean(r <= s["nssda95"]) == pytest.approx(0.95, abs=0.003)


def test_check_points_are_independent_of_the_fit():
    rng = np.random.default_rng(21)
    H = metres_to_pixels(rng)
    XY = np.vstack([CORNERS, rng.uniform([0, 0], FACADE, (8, 2))])
    obs = XY + rng.normal(0, 0.002, XY.shape)
    uv = apply_homography(H, XY)[0]
    adj = adjust(uv[:8], obs[:8])
    v = check_residuals(adj.transform, uv[8:], obs[8:])
    np.testing.assert_allclose(v, adj.transform(uv[8:]) - obs[8:])
    assert residual_stats(v)["n"] == 4
    with pytest.raises(ValueError, match="check points"):
        check_residuals(adj.transform, uv[8:], obs[9:])


def test_closed_form_f2_matches_scipy():
    from scipy import stats

    from rectify.quality import f2_isf, f2_sf

    for m in (1, 2, 3, 7, 20, 200):
        x = np.array([0.0, 0.01, 0.5, 3.0, 40.0, 1e4])
        np.testing.assert_allclose(f2_sf(x, m), stats.f.sf(x, 2, m), rtol=1e-10, atol=1e-300)
        for a in (0.05, 1e-3, 1e-6):
            assert f2_isf(a, m) == pytest.approx(stats.f.isf(a, 2, m), rel=1e-9)
