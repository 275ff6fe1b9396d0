"""The block adjustment on a rendered 40 m facade with ground truth (tests/block_scene.py):
check points against the truth and against per-photo solutions with four times the control,
tie residuals, the datum rule, an unconnected photo, and a planted tie blunder."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from block_scene import CONTROL, DENSE, STATIONS, block_photos, rendered
from test_block_ties import wrong_ties

from rectify.block.adjust import adjust_block
from rectify.block.locate import intersect
from rectify.block.report import tie_points_section
from rectify.block.solve import solve_block
from rectify.errors import PointsError
from rectify.points import PointSet
from rectify.solution import solve


def check_rmse(sol) -> float:
    v = np.array([c["XY"] - np.array(c["surveyed"]) for c in sol.checks.values()])
    return float(np.sqrt(np.mean(np.sum(v**2, axis=1))))


@pytest.fixture(scope="module")
def scene():
    return rendered()


@pytest.fixture(scope="module")
def block(scene):
    _, shots, imgs = scene
    return solve_block(block_photos(shots), imgs)


@pytest.fixture(scope="module")
def per_photo_rmse(scene):
    """Check RMSE of each photo solved alone with its share of 24 control points."""
    _, shots, _ = scene
    res = []
    for p in block_photos(shots, control=DENSE):
        assert len(p.control) >= 6
        res += list(solve(p.points, p.camera, p.size).check_residuals)
    return float(np.sqrt(np.mean(np.sum(np.array(res) ** 2, axis=1))))


def test_inner_photos_cannot_be_solved_alone(scene):
    _, shots, _ = scene
    photos = block_photos(shots)
    assert sum(len({c.id for p in photos for c in p.control}) for _ in [0]) == len(CONTROL) == 6
    assert all(1 <= len(p.control) <= 2 for p in photos[1:-1])


def test_block_with_six_control_points_meets_the_per_photo_accuracy(block, per_photo_rmse):
    rmse = check_rmse(block)
    assert rmse <= 1.5 * per_photo_rmse
    assert rmse < 0.012  # about one GSD (11 mm) over 40 m


def test_block_with_the_same_control_is_at_least_as_good(scene, per_photo_rmse):
    _, shots, imgs = scene
    dense = solve_block(block_photos(shots, control=DENSE), imgs)
    assert check_rmse(dense) <= 1.0 * per_photo_rmse


def test_adjusted_photos_match_the_true_cameras(block, scene):
    _, shots, _ = scene
    for t, s in zip(block.fit.transforms, shots):
        uv = np.array([[100.0, 100.0], [1100.0, 100.0], [600.0, 400.0], [1100.0, 700.0]])
        truth = s.photo_to_facade(s.camera.distort(uv))[0]
        assert np.abs(t(uv) - truth).max() < 0.03
        assert t.covariance is not None


def test_tie_residuals_and_statistics(block, scene):
    fit = block.fit
    tie = fit.active & (fit.obs.kind == "tie")
    rms = float(np.sqrt(np.mean(np.sum(fit.residual_px[tie] ** 2, axis=1)) / 2))
    assert rms <= 0.3
    assert 0.7 < fit.sigma0 < 1.3  # the tie variance component and the stated control sigmas agree
    assert fit.redundancy == fit.n_observations - fit.n_unknowns > 100
    red = fit.redundancy_px[fit.active]
    assert np.all((red >= -1e-9) & (red <= 2 + 1e-9))
    assert wrong_ties(block, scene[1]) == 0
    assert {tuple(r["photos"]) for r in block.rejected} >= {("p1", "p3")}  # windows of non-overlapping photos


def test_check_point_sigma_is_realistic(block):
    z = [(c["XY"] - np.array(c["surveyed"])) / np.sqrt(np.diag(c["cov"])) for c in block.checks.values()]
    assert 0.2 < float(np.sqrt(np.mean(np.square(z)))) < 3.0


def test_a_planted_tie_blunder_is_flagged(block, scene):
    fit = block.fit
    row = int(np.flatnonzero(fit.active & (fit.obs.kind == "tie"))[25])
    uu = fit.obs.uu.copy()
    uu[row] += (3.0, -2.0)  # 3.6 px, some 40 tie sigma: the robust loss rejects the tie
    again = adjust_block(block.photos, dataclasses.replace(fit.obs, uu=uu), fit.transforms)
    flagged = np.flatnonzero(again.flagged_rows())
    assert row in flagged and len(flagged) <= 8
    assert not again.active[row]
    assert not fit.flagged_rows()[row]


def test_the_datum_needs_four_control_points(scene):
    _, shots, imgs = scene
    three = {k: CONTROL[k] for k in ("C1", "C2", "C5")}
    with pytest.raises(PointsError, match=r"has 3 control point\(s\).*at least 4.*measure 1 more"):
        solve_block(block_photos(shots, control=three), imgs)


def test_an_unconnected_photo_is_refused_by_name(scene):
    _, shots, imgs = scene
    keep = [0, 2, 3]  # without the second photo the first overlaps none
    control = dict(CONTROL, C7=(20.0, 6.5))  # the third photo's: the last two keep a datum of their own
    photos = [block_photos(shots, control=control)[j] for j in keep]
    with pytest.raises(PointsError, match=r"^photo p1: no path of ties to the control.*measure 2 more"):
        solve_block(photos, [imgs[j] for j in keep])


def test_duplicate_photos_are_refused(scene):
    _, shots, imgs = scene
    photos = block_photos(shots)
    with pytest.raises(PointsError, match="p2 is given twice"):
        solve_block([photos[0], photos[1], photos[1]], [imgs[0], imgs[1], imgs[1]])


def test_stations_overlap_about_forty_percent():
    gaps = np.diff([x for x, _ in STATIONS])
    assert np.all(gaps < 10.0)


def test_control_on_one_line_is_refused(scene):
    _, shots, imgs = scene
    line = {f"L{i}": (x, 0.8) for i, x in enumerate((0.6, 14.0, 26.0, 39.4))}
    with pytest.raises(PointsError, match="lie nearly on one straight line"):
        solve_block(block_photos(shots, control=line), imgs)


def test_ties_lie_on_the_facade(block):
    fit = block.fit
    ties = fit.XY[~fit.obs.is_control]
    assert np.all((ties[:, 0] > -1.0) & (ties[:, 0] < 41.0) & (ties[:, 1] > -0.5) & (ties[:, 1] < 8.5))


def test_leave_one_out_of_the_control(block, scene):
    """A control point's left-out residual against an independent fit without it."""
    _, shots, imgs = scene
    fit = block.fit
    ids = [i for i, c in zip(fit.obs.point_ids, fit.obs.is_control) if c]
    k = ids.index("C3")  # the second photo's only control point
    loo = fit.control_loo_m[k]
    assert np.isfinite(loo).all() and np.hypot(*loo) >= np.hypot(*fit.control_residual_m[k])
    # the same marks with C3 as a check point: where the block puts it then is its left-out residual
    photos = [
        dataclasses.replace(
            p,
            points=PointSet(
                tuple(dataclasses.replace(c, role="check") if c.id == "C3" else c for c in p.points), p.points.source
            ),
        )
        for p in block.photos
    ]
    located = solve_block(photos, imgs).checks["C3"]["XY"] - np.array(CONTROL["C3"])
    assert np.hypot(*(located - loo)) < 0.1 * np.hypot(*loo) + 2e-4


def test_leave_one_out_of_the_ties(block):
    """A tie observation's deleted residual is where the other observations of its point put it
    in that photo (the photos held as adjusted) minus where it was measured."""
    fit = block.fit
    obs = fit.obs
    rows = np.flatnonzero((obs.kind == "tie") & fit.active)
    seen = np.bincount(obs.point[rows], minlength=len(obs.point_ids))
    checked = 0
    for k in np.flatnonzero(seen >= 2)[:20]:
        rows_k = [int(r) for r in rows if obs.point[r] == k]
        i, others = rows_k[0], rows_k[1:]
        xy, _ = intersect(fit.transforms, [(int(obs.photo[r]), obs.uu[r], float(obs.sigma_px[r])) for r in others])
        expected = fit.transforms[int(obs.photo[i])].inverse(xy[None])[0] - obs.uu[i]
        assert np.isfinite(fit.loo_px[i]).all()
        assert np.hypot(*(fit.loo_px[i] - expected)) < 0.02 + 0.05 * np.hypot(*expected), (fit.loo_px[i], expected)
        assert np.hypot(*fit.loo_px[i]) >= np.hypot(*fit.residual_px[i]) - 1e-9
        checked += 1
    assert checked >= 5
    assert np.isnan(fit.loo_px[~fit.active]).all()
    section = tie_points_section(block)["loo"]
    assert section["tested"] >= checked and 0 < section["rms_px"] < 1.0 and section["largest"]
