"""Tests for rectify.homography: known answers from synthetic camera poses, OpenCV as an
independent reference, Monte Carlo for the covariance, every degenerate input, round trips."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import facade_view
from hypothesis import given, settings
from hypothesis import strategies as st

from rectify.errors import DegenerateError, PointsError, RectifyError
from rectify.homography import ProjectiveTransform, apply_homography, dlt, hartley_normalisation

DATA = Path(__file__).parent / "data"
FACADE = (20.0, 12.0)  # metres
CORNERS = np.array([[0.0, 0.0], [FACADE[0], 0.0], [FACADE[0], FACADE[1]], [0.0, FACADE[1]]])


# ------------------------------------------------------------------ synthetic views
def random_view(rng):
    return facade_view(rng.uniform(-35, 35), rng.uniform(-25, 25), rng.uniform(-10, 10), rng.uniform(15, 30))


def project(H, XY):
    return apply_homography(H, np.asarray(XY, float))[0]


def spread_points(rng, n):
    """n >= 4 facade points: 4 near the corners, the rest anywhere on the facade."""
    inward = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]])
    XY = CORNERS + rng.uniform(0, 1.5, (4, 2)) * inward
    return np.vstack([XY, rng.uniform([0, 0], FACADE, (n - 4, 2))])


def normalised(params, src, dst):
    """params in the Hartley frames of src and dst, scaled to [2,2] = 1: all entries O(1)."""
    A = hartley_normalisation(dst) @ params @ np.linalg.inv(hartley_normalisation(src))
    return A / A[2, 2]


def f32(a):
    """Round to float32 values: OpenCV converts points to float32, so only such inputs
    make the comparison one of algorithms rather than of input rounding."""
    return np.asarray(a, np.float32).astype(float)


# ------------------------------------------------------------------ known answers
def test_recovers_known_homography_noise_free():
    rng = np.random.default_rng(1)
    for n in (4, 5, 6, 9, 15, 40):
        for _ in range(4):
            P, H = random_view(rng)
            XY = spread_points(rng, n)
            uv = project(H, XY)
            t, fit = ProjectiveTransform.fit(uv, XY)
            np.testing.assert_allclose(normalised(t.params, uv, XY), normalised(P, uv, XY), atol=1e-9)
            # element-wise, relative to the largest entry of its row (a7, a8 are 1/px, a3 m)
            assert np.all(np.abs(t.params - P) <= 1e-9 * np.abs(P).max(axis=1, keepdims=True))
            grid = rng.uniform([0, 0], FACADE, (50, 2))
            np.testing.assert_allclose(t(project(H, grid)), grid, atol=1e-9)
            assert fit.redundancy == 2 * n - 8
            assert t.orientation == 1 and t.front_sign == 1


def test_fronto_parallel_view_has_expected_parameters():
    # f = 3000 px at 20 m: 1/150 m per pixel, u right = X right, v down = Y down.
    P, H = facade_view(dist=20.0)
    uv = project(H, CORNERS)
    t = ProjectiveTransform.from_estimate(uv, CORNERS)
    a = t.params
    assert a[0, 0] == pytest.approx(20 / 3000, rel=1e-12)
    assert a[1, 1] == pytest.approx(-20 / 3000, rel=1e-12)
    assert abs(a[2, 0]) < 1e-15 and abs(a[2, 1]) < 1e-15
    assert t.orientation == 1


def test_recovers_real_graffiti_homography():
    fs = cv2.FileStorage(str(DATA / "H1to3p.xml"), cv2.FILE_STORAGE_READ)
    H13 = fs.getNode("H13").mat()
    fs.release()
    rng = np.random.default_rng(5)
    src = rng.uniform([0, 0], [799, 639], (12, 2))
    dst = project(H13, src)
    t = ProjectiveTransform.from_estimate(src, dst)
    np.testing.assert_allclose(t.params, H13 / H13[2, 2], rtol=1e-9, atol=1e-13)


def test_agrees_with_opencv_noise_free():
    rng = np.random.default_rng(2)
    for _ in range(30):
        P, H = random_view(rng)
        XY = f32(spread_points(rng, int(rng.integers(4, 12))))
        uv = f32(project(H, XY))
        t = ProjectiveTransform.from_estimate(uv, XY)
        Hcv, _ = cv2.findHomography(uv, XY, 0)
        Hcv = Hcv / Hcv[2, 2]
        np.testing.assert_allclose(normalised(t.params, uv, XY), normalised(Hcv, uv, XY), atol=1e-6)
        probe = np.vstack([uv, uv.mean(axis=0)])
        np.testing.assert_allclose(t(probe), ProjectiveTransform(Hcv)(probe), atol=1e-6 * FACADE[0])


def test_real_chessboard_agrees_with_opencv_and_distortion_matters():
    """Real photos (OpenCV left01..07, 25 mm squares): after undistortion the 54 corners fit
    a plane projectively to about 0.15 mm RMS; without it, several times worse."""
    fs = cv2.FileStorage(str(DATA / "left_intrinsics.yml"), cv2.FILE_STORAGE_READ)
    K, D = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat().ravel()
    fs.release()
    board = np.array([[0.025 * i, -0.025 * j] for j in range(6) for i in range(9)])
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-12)
    for k in (1, 3, 6):
        g = cv2.imread(str(DATA / f"left0{k}.jpg"), cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION)
        ok, c = cv2.findChessboardCorners(g, (9, 6))
        assert ok
        c = cv2.cornerSubPix(
            g, c.astype(np.float32), (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
        )
        raw = np.asarray(c, float).reshape(-1, 2)
        und = cv2.undistortPoints(raw.reshape(-1, 1, 2), K, D, P=K, criteria=crit).reshape(-1, 2)
        t = ProjectiveTransform.from_estimate(und, board)
        rms = np.sqrt(np.mean(np.sum(t.residuals(und, board) ** 2, axis=1)))
        t_raw = ProjectiveTransform.from_estimate(raw, board)
        rms_raw = np.sqrt(np.mean(np.sum(t_raw.residuals(raw, board) ** 2, axis=1)))
        assert rms < 0.25e-3 and rms_raw > 3 * rms
        und32, board32 = f32(und), f32(board)
        Hcv, _ = cv2.findHomography(und32, board32, 0)
        t32 = ProjectiveTransform.from_estimate(und32, board32)
        # OpenCV stops its refinement a little early: same minimum to 1 um, ours no higher. Ours
        # is at the minimum to the cost's rounding noise (eps * 0.2 m / 0.15 mm ~ 3e-13 relative);
        # OpenCV's early stop leaves its cost 1e-10 to 1e-7 above, and 1e-12 is a few times the
        # noise, so it holds even if OpenCV converged fully.
        np.testing.assert_allclose(t32(und), ProjectiveTransform(Hcv)(und), atol=1e-6)
        w = np.ones(len(und))
        assert _wss(t32.params, und32, board32, w) <= _wss(Hcv, und32, board32, w) * (1 + 1e-12)
        assert t.orientation == 1


# ------------------------------------------------------------------ least squares
def _dlt_params(uv, XY, w=None):
    Ts, Td = hartley_normalisation(uv), hartley_normalisation(XY)
    sw = np.ones((len(uv), 2)) if w is None else np.sqrt(np.column_stack([w, w]))
    Hn = dlt(apply_homography(Ts, uv)[0], apply_homography(Td, XY)[0], sw)
    return np.linalg.inv(Td) @ Hn @ Ts


def _wss(params, uv, XY, w):
    v = ProjectiveTransform(params).residuals(uv, XY)
    return float((w[:, None] * v * v).sum())


def test_minimises_object_space_residuals():
    """The estimate satisfies the normal equations J'Wv = 0 and has a weighted residual sum
    no larger than OpenCV's (which minimises the unweighted sum) or the DLT's."""
    rng = np.random.default_rng(3)
    for trial in range(20):
        P, H = random_view(rng)
        XY = spread_points(rng, 10)
        sig = rng.choice([0.002, 0.02], size=10)
        obs = f32(XY + rng.normal(size=XY.shape) * sig[:, None])
        uv = f32(project(H, XY) + rng.normal(0, 0.3, XY.shape))
        w = 1 / sig**2 if trial % 2 else np.ones(10)
        t = ProjectiveTransform.from_estimate(uv, obs, weights=w)
        v = t.residuals(uv, obs)
        J = t.jacobian_params(uv)
        grad = np.einsum("nik,ni,n->k", J, v, w)
        scale = np.sqrt(np.einsum("nik,n->k", J**2, w) * (w[:, None] * v * v).sum())
        # The LM stops once a step no longer lowers the cost measurably. The cost's rounding noise
        # is ~2 eps |q| / |v| relative (normalised q ~ 1.4, residuals v ~ 2e-3): ~3e-13, and a
        # minimum located to that noise has |grad_k| <= sqrt(3e-13) scale_k ~ 5e-7 scale_k
        # (800 random trials: at most 9e-8). A wrong weighting or Jacobian gives O(0.1) or more.
        assert np.all(np.abs(grad) <= 1e-6 * scale)
        Hcv, _ = cv2.findHomography(uv, obs, 0)
        ours = _wss(t.params, uv, obs, w)
        assert ours <= _wss(Hcv, uv, obs, w) * (1 + 1e-9)
        assert ours < _wss(_dlt_params(uv, obs, w), uv, obs, w)
        if trial % 2:  # weighted: strictly better than the unweighted OpenCV fit
            assert ours < _wss(Hcv, uv, obs, w) * (1 - 1e-6)


def test_weighted_fit_predicts_check_points_better_than_opencv():
    """With unequal precisions, weighting by 1/sigma^2 beats OpenCV's unweighted fit on
    independent check points; with equal precision the two are the same estimate."""
    rng = np.random.default_rng(4)
    err_ours, err_cv, err_eq = [], [], []
    for _ in range(150):
        P, H = random_view(rng)
        XY = spread_points(rng, 10)
        sig = np.where(np.arange(10) % 2, 0.002, 0.03)
        obs = f32(XY + rng.normal(size=XY.shape) * sig[:, None])
        uv = f32(project(H, XY))
        chk = rng.uniform([0, 0], FACADE, (20, 2))
        t = ProjectiveTransform.from_estimate(uv, obs, weights=1 / sig**2)
        Hcv, _ = cv2.findHomography(uv, obs, 0)
        t_eq = ProjectiveTransform.from_estimate(uv, obs)
        for e, tr in ((err_ours, t), (err_cv, ProjectiveTransform(Hcv)), (err_eq, t_eq)):
            e.append(np.sqrt(np.mean(np.sum((tr(project(H, chk)) - chk) ** 2, axis=1))))
    assert np.mean(err_ours) < 0.8 * np.mean(err_cv)
    # same estimate as OpenCV up to its early stop of the iteration
    np.testing.assert_allclose(err_eq, err_cv, rtol=3e-3)
    assert np.mean(err_eq) <= np.mean(err_cv) * (1 + 1e-4)


def test_covariance_matches_monte_carlo():
    """Parameter and located-point covariance against 400 noisy fits of one configuration,
    with unequal weights (which also checks the weight normalisation)."""
    rng = np.random.default_rng(6)
    P, H = facade_view(yaw=30, pitch=-15, roll=5, dist=25)
    XY = spread_points(rng, 8)
    uv = project(H, XY)
    sig = np.tile([0.002, 0.006], 4)
    w = 1 / sig**2
    probe_m = np.array([[10, 6], [0, 0], [20, 12], [26, 15.0]])  # the last is outside the points
    probe = project(H, probe_m)
    est, loc, covs, loc_covs, s0 = [], [], [], [], []
    for _ in range(400):
        t, fit = ProjectiveTransform.fit(uv, XY + rng.normal(size=XY.shape) * sig[:, None], weights=w)
        xy, c = t.locate(probe)
        est.append(t.params.ravel()[:8])
        loc.append(xy)
        covs.append(t.covariance)
        loc_covs.append(c)
        np.testing.assert_array_equal(fit.covariance, t.covariance)
        s0.append(fit.sigma0)
    est, loc = np.array(est), np.array(loc)
    Sigma = np.mean(covs, axis=0)  # E[sigma0^2] (J'WJ)^-1 = true covariance
    # Mahalanobis distance of the 8 parameters: mean 8 (s.e. 0.2 with 400 trials)
    d = est - P.ravel()[:8]
    m2 = np.einsum("ti,ij,tj->t", d, np.linalg.inv(Sigma), d)
    assert abs(m2.mean() / 8 - 1) < 0.12
    ratio_par = np.var(est, axis=0, ddof=1) / np.diag(Sigma)
    ratio_loc = np.var(loc, axis=0, ddof=1) / np.mean(loc_covs, axis=0)[:, [0, 1], [0, 1]]
    assert np.all(abs(ratio_par - 1) < 0.2), ratio_par
    assert np.all(abs(ratio_loc - 1) < 0.2), ratio_loc
    # sigma0 is metres for a weight equal to the mean weight
    assert np.mean(np.square(s0)) == pytest.approx(1 / np.mean(w), rel=0.1)
    # J_p Sigma J_p' in a1..a8 units equals the well-conditioned normalised propagation
    t_plain = ProjectiveTransform(t.params, covariance=t.covariance)
    np.testing.assert_allclose(t_plain.locate(probe)[1], t.locate(probe)[1], rtol=1e-6)


def test_weights_per_point_or_coordinate_and_scale_free():
    rng = np.random.default_rng(7)
    P, H = random_view(rng)
    XY = spread_points(rng, 9)
    uv = project(H, XY)
    obs = XY + rng.normal(0, 0.003, XY.shape)
    w = rng.uniform(0.5, 4, 9)
    a, fa = ProjectiveTransform.fit(uv, obs, weights=w)
    b, fb = ProjectiveTransform.fit(uv, obs, weights=np.column_stack([w, w]) * 1e4)
    # Two LM runs on the same cost (the weights differ by rounding only) each stop where the cost
    # stops decreasing measurably (relative rounding noise ~1e-13 with 3 mm residuals), which
    # locates every parameter to sqrt(1e-13 * redundancy) ~ 1e-6 of its standard deviation:
    # 300 random seeds differ by at most 1.1e-6 sd (4e-10, up to 1.2e-7, relative, so an rtol
    # would have to be loose for large parameters). Per-coordinate weights or a weight scale
    # that changed the estimate would move it by O(1) sd.
    sd = np.append(np.sqrt(np.diag(a.covariance)), 0.0).reshape(3, 3)
    assert np.all(np.abs(a.params - b.params) <= 1e-5 * sd)
    # sigma0 is flat at the minimum (second order in the parameters: < 1e-12 relative);
    # the covariance is first order (parameters to ~1e-7 relative: < 1e-7 seen).
    assert fa.sigma0 == pytest.approx(fb.sigma0, rel=1e-9)
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-6, atol=1e-30)
    assert fa.weights.mean() == pytest.approx(1.0)
    # unweighted sigma0 is the plain root mean square over the redundancy
    c, fc = ProjectiveTransform.fit(uv, obs)
    v = c.residuals(uv, obs)
    assert fc.sigma0 == pytest.approx(np.sqrt((v**2).sum() / (2 * 9 - 8)), rel=1e-12)


def test_exact_fit_of_four_points_has_no_statistics():
    P, H = facade_view(yaw=20)
    t, fit = ProjectiveTransform.fit(project(H, CORNERS), CORNERS + 0.01)
    assert fit.redundancy == 0 and fit.sigma0 is None and fit.covariance is None and t.covariance is None
    xy, cov = t.locate(project(H, CORNERS))
    assert cov is None
    np.testing.assert_allclose(xy, CORNERS + 0.01, atol=1e-10)


def test_residual_sign_is_computed_minus_observed():
    P, H = facade_view(yaw=10)
    XY = np.vstack([CORNERS, [[10, 6]]])
    uv = project(H, XY)
    obs = XY.copy()
    obs[4, 0] += 0.05  # observed too far right -> computed - observed < 0
    t = ProjectiveTransform.from_estimate(uv, obs)
    v = t.residuals(uv, obs)
    assert v[4, 0] < -0.01
    np.testing.assert_allclose(v, t(uv) - obs)


# ------------------------------------------------------------------ derivatives and geometry
def test_jacobians_match_finite_differences():
    P, H = facade_view(yaw=25, pitch=10, roll=3)
    t = ProjectiveTransform(P)
    uv = project(H, np.array([[1.0, 2.0], [15, 9], [19, 1]]))
    Jp = t.jacobian_points(uv)
    h = 1e-3
    for k in range(2):
        d = np.zeros(2)
        d[k] = h
        num = (t(uv + d) - t(uv - d)) / (2 * h)
        np.testing.assert_allclose(Jp[:, :, k], num, rtol=1e-6)
    Ja = t.jacobian_params(uv)
    for k in range(8):
        step = 1e-6 * max(abs(P.flat[k]), 1e-9)
        Pp, Pm = P.copy(), P.copy()
        Pp.flat[k] += step
        Pm.flat[k] -= step
        num = (ProjectiveTransform(Pp)(uv) - ProjectiveTransform(Pm)(uv)) / (2 * step)
        np.testing.assert_allclose(Ja[:, :, k], num, rtol=1e-5, atol=1e-9 * np.abs(num).max())


def test_horizon_in_front_and_inverse():
    P, H = facade_view(pitch=-40, dist=12)  # steep upward view: horizon near the photo
    t = ProjectiveTransform(P)
    a7, a8, one = t.horizon
    assert one == 1.0
    assert np.allclose(t.horizon, P[2])
    front = project(H, CORNERS)
    assert t.in_front(front).all()
    # a pixel beyond the horizon line
    on_line = np.array([0.0, -1.0 / a8]) if abs(a8) > abs(a7) else np.array([-1.0 / a7, 0.0])
    centre = front.mean(axis=0)
    behind = on_line + 0.5 * (on_line - centre)
    assert not t.in_front(behind[None])[0]
    # the inverse maps metres back to pixels, and knows which side is in front
    inv = t.inverse
    np.testing.assert_allclose(inv(CORNERS), front, rtol=1e-10)
    assert inv.in_front(CORNERS).all()
    np.testing.assert_allclose(inv.inverse.params, t.params, rtol=1e-10, atol=1e-16)
    # points are mapped even behind the horizon (callers mask)
    assert np.isfinite(t(behind[None])).all()


def test_photo_origin_behind_the_horizon():
    """When pixel (0, 0) is beyond the horizon line, a7 u + a8 v + 1 is negative in front;
    in_front, orientation and the inverse must follow the control points' side."""
    P, H = facade_view(yaw=35, pitch=10)
    uv = project(H, np.vstack([CORNERS, [[10, 6]]]))
    t0 = ProjectiveTransform(P)
    a7, a8, _ = t0.horizon
    on_line = -np.array([a7, a8]) / (a7**2 + a8**2)  # foot of the origin on the line
    beyond = on_line + 0.5 * (on_line - uv.mean(axis=0))
    shifted = uv - beyond  # pixel origin moved beyond the line
    XY = np.vstack([CORNERS, [[10, 6]]])
    t = ProjectiveTransform.from_estimate(shifted, XY)
    assert t.front_sign == -1
    assert t.in_front(shifted).all() and not t.in_front(np.zeros((1, 2)))[0]
    assert t.orientation == 1
    assert ProjectiveTransform.from_estimate(shifted, XY * [-1, 1]).orientation == -1
    inv = t.inverse
    assert inv.in_front(XY).all()
    np.testing.assert_allclose(inv(XY), shifted, atol=1e-6)
    # likewise for the facade origin beyond the facade line that maps to the horizon
    b7, b8, _ = inv.horizon
    foot = -np.array([b7, b8]) / (b7**2 + b8**2)
    XY2 = XY - (foot + 0.5 * (foot - XY.mean(axis=0)))
    t2 = ProjectiveTransform.from_estimate(uv, XY2)
    assert t2.front_sign == 1 and t2.inverse.front_sign == -1
    assert t2.inverse.in_front(XY2).all() and not t2.inverse.in_front(np.zeros((1, 2)))[0]


def test_mirrored_fit_is_allowed_but_reported():
    P, H = facade_view(yaw=15)
    XY = np.vstack([CORNERS, [[10, 6]]])
    uv = project(H, XY)
    t = ProjectiveTransform.from_estimate(uv, XY * [-1, 1])
    assert t.orientation == -1
    assert ProjectiveTransform.from_estimate(uv, XY).orientation == 1
    # a photo flipped upside down (rotated 180 deg) is not mirrored
    assert ProjectiveTransform.from_estimate(-uv, XY).orientation == 1


def test_single_point_call_and_shapes():
    t = ProjectiveTransform(facade_view()[0])
    uv = np.array([100.0, 200.0])
    assert t(uv).shape == (2,)
    np.testing.assert_allclose(t(uv), t(uv[None])[0])
    with pytest.raises(PointsError, match=r"\(N, 2\)"):
        ProjectiveTransform.from_estimate(np.zeros((5, 3)), np.zeros((5, 2)))
    with pytest.raises(PointsError, match="5 pixel positions but 4"):
        ProjectiveTransform.from_estimate(np.zeros((5, 2)), np.zeros((4, 2)))
    with pytest.raises(DegenerateError, match="singular"):
        ProjectiveTransform(np.array([[1, 2, 3], [2, 4, 6], [0, 0, 1.0]]))


# ------------------------------------------------------------------ degenerate input
def _good(n=6, seed=8):
    rng = np.random.default_rng(seed)
    P, H = facade_view(yaw=20, pitch=5)
    XY = spread_points(rng, n)
    return project(H, XY), XY, [f"P{i + 1}" for i in range(n)], H


def test_too_few_points():
    uv, XY, ids, _ = _good()
    with pytest.raises(DegenerateError, match="4 control points are needed, 3 given"):
        ProjectiveTransform.from_estimate(uv[:3], XY[:3], ids=ids[:3])


def test_nan_names_the_point():
    uv, XY, ids, _ = _good()
    XY[2, 1] = np.nan
    uv[4, 0] = np.inf
    with pytest.raises(DegenerateError, match=r"points P3, P5 have NaN"):
        ProjectiveTransform.from_estimate(uv, XY, ids=ids)


@pytest.mark.parametrize("side", ["pixel", "facade"])
def test_duplicate_positions_name_both_points(side):
    uv, XY, ids, _ = _good()
    if side == "pixel":
        uv[5] = uv[1]
    else:
        XY[5] = XY[1]
    with pytest.raises(DegenerateError, match=f"P2 and P6 have the same {side} position"):
        ProjectiveTransform.from_estimate(uv, XY, ids=ids)


def test_duplicate_ids_and_bad_weights():
    uv, XY, ids, _ = _good()
    with pytest.raises(PointsError, match="duplicate point ids: P1"):
        ProjectiveTransform.from_estimate(uv, XY, ids=["P1"] + ids[1:5] + ["P1"])
    w = np.ones(6)
    w[3] = 0
    with pytest.raises(PointsError, match="points P4 have a zero"):
        ProjectiveTransform.from_estimate(uv, XY, weights=w, ids=ids)
    with pytest.raises(PointsError, match="weights must have shape"):
        ProjectiveTransform.from_estimate(uv, XY, weights=np.ones(5), ids=ids)


@pytest.mark.parametrize("side", ["pixel", "facade"])
def test_three_collinear_among_four(side):
    # collinear on one side only, so that the message names the right one
    P, H = facade_view(yaw=20)
    XY = np.array([[0, 0], [10, 3], [20, 0], [8, 10.0]])
    uv = project(H, XY)
    if side == "pixel":
        uv[1] = (uv[0] + uv[2]) / 2 + [0.0, 5.0]  # 5 px off a ~3000 px line
    else:
        XY[1] = [10, 0.02]  # 2 cm off a 20 m line
    with pytest.raises(DegenerateError, match=f"points A, B, C lie nearly on one straight line in the {side}"):
        ProjectiveTransform.from_estimate(uv, XY, ids=["A", "B", "C", "D"])


def test_all_points_on_one_line():
    P, H = facade_view(yaw=20)
    XY = np.column_stack([np.linspace(0, 20, 7), 0.05 * np.sin(np.arange(7))])
    with pytest.raises(DegenerateError, match="all 7 control points lie nearly on one straight line"):
        ProjectiveTransform.from_estimate(project(H, XY), XY)


def test_near_singular_configuration():
    # 4 points on one line plus 1 off it fix only 7 of the 8 parameters
    P, H = facade_view(yaw=20)
    XY = np.array([[0, 0], [5, 0], [11, 0], [20, 0], [7, 8.0]])
    with pytest.raises(DegenerateError, match="spread the control points over the facade"):
        ProjectiveTransform.from_estimate(project(H, XY), XY)


def test_points_on_both_sides_of_the_horizon():
    # a transform that folds the photo: exact data, so the fit finds it
    P = np.array([[0.005, 0.0, 0.0], [0.0, -0.005, 12.0], [1 / 4000, 0.0, 1.0]])  # horizon u = -4000
    uv = np.array([[0, 0], [3000, 0], [3000, 2000], [0, 2000], [1500, 1000], [-6000, 800.0]])
    XY = ProjectiveTransform(P)(uv)
    ids = ["a", "b", "c", "d", "e", "far"]
    with pytest.raises(DegenerateError, match=r"folds the photo between points a, b, c, d, e and far"):
        ProjectiveTransform.from_estimate(uv, XY, ids=ids)


def test_errors_are_rectify_errors():
    assert issubclass(DegenerateError, RectifyError) and issubclass(DegenerateError, ValueError)


# ------------------------------------------------------------------ properties
@settings(max_examples=60, deadline=None)
@given(
    yaw=st.floats(-50, 50),
    pitch=st.floats(-40, 40),
    roll=st.floats(-180, 180),
    dist=st.floats(3, 80),
    pts=st.lists(st.tuples(st.floats(0, 3999), st.floats(0, 2999)), min_size=1, max_size=20),
)
def test_inverse_of_forward_is_identity(yaw, pitch, roll, dist, pts):
    t = ProjectiveTransform(facade_view(yaw, pitch, roll, dist)[0])
    uv = np.array(pts)
    uv = uv[t.in_front(uv)]
    back = t.inverse(t(uv))
    np.testing.assert_allclose(back, uv, atol=1e-7 * (1 + np.abs(uv).max(initial=0)))
