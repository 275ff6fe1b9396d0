"""Adjustment statistics, leave-one-out residuals and data snooping for the facade fit.

Everything here is in facade metres and follows the paper's sign convention
v = computed - observed (eq. 7): ``transform(u, v) - (X, Y)``.

:func:`adjust` fits the projective transform to the control points and reports what a
surveyor checks: residuals, sigma0, redundancy, the parameter covariance, the local
redundancy numbers, leave-one-out residuals and a blunder test for every point.
:func:`drop_outliers` repeats it, removing the worst flagged point each time.
:func:`residual_stats` summarises residuals (control or check points) as RMSE, CE90 and
the NSSDA 95 % figure; :func:`check_residuals` gives the residuals of check points.

Blunder test (data snooping with estimated sigma0). For each point i the fit is repeated
without it. With Omega = v'Wv of the full fit and Omega_i that of the fit without i (the
same weights),

    F_i = ((Omega - Omega_i) / 2) / (Omega_i / (r - 2))   ~   F(2, r - 2)

under the null hypothesis "point i has no gross error": Omega - Omega_i is the share of
the weighted residual sum that point i alone explains (2 degrees of freedom, one per
coordinate) and Omega_i / (r - 2) an estimate of sigma0^2 that point i cannot spoil.
For a linear model Omega - Omega_i = v_i' Q_vv,ii^-1 v_i, the 2-D version of Pope's
normalised residual, but computed from the refit it is also exact for the non-linear
homography. The test needs r >= 3 (6 control points). With ``alpha`` the overall
(family-wise) significance, each point is tested at alpha / n (Bonferroni), so a clean
set of points is wrongly flagged with probability at most alpha.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from rectify.errors import DegenerateError, PointsError, SettingsError
from rectify.homography import ProjectiveTransform

__all__ = [
    "CE90_FACTOR",
    "NSSDA95_FACTOR",
    "Adjustment",
    "SnoopingTest",
    "DroppedPoint",
    "adjust",
    "drop_outliers",
    "residual_stats",
    "check_residuals",
    "data_snooping",
]

#: CE90 = 1.5175 x RMSE_r: radius holding 90 % of a circular normal error
#: (sqrt(-2 ln 0.1) / sqrt(2) = 1.5174).
CE90_FACTOR = 1.5175
#: NSSDA horizontal accuracy at 95 % = 1.7308 x RMSE_r (FGDC-STD-007.3-1998, circular
#: normal errors: 2.4477 / sqrt(2)). Sometimes mislabelled "CE90".
NSSDA95_FACTOR = 1.7308
#: Up to this many points, leave-one-out residuals come from refitting without each point.
LOO_REFIT_MAX = 100


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class SnoopingTest:
    """Outcome of the per-point blunder test (F-test of point removal, see module doc).

    statistic, p_value : (N,) — F_i and its upper-tail probability; NaN for a point whose
        removal leaves a degenerate configuration (it cannot be tested, see notes).
    flagged : (N,) bool — F_i > critical_value.
    """

    alpha: float  # overall significance (family-wise)
    alpha_point: float  # alpha / n, the level of each point's test
    dof: tuple[int, int]  # (2, r - 2)
    critical_value: float  # F quantile at 1 - alpha_point
    statistic: np.ndarray
    p_value: np.ndarray
    flagged: np.ndarray

    @property
    def worst(self) -> int | None:
        """Row of the most significant flagged point, or None if none is flagged."""
        if not self.flagged.any():
            return None
        return int(np.nanargmax(np.where(self.flagged, self.statistic, -np.inf)))


@dataclass(frozen=True)
class DroppedPoint:
    """A control point that :func:`drop_outliers` removed, with the evidence."""

    id: str
    round: int  # 1 for the first point removed
    residual_m: tuple[float, float]  # (vX, vY) in the fit that flagged it
    loo_residual_m: tuple[float, float]  # its residual when left out of the fit
    statistic: float  # F_i
    critical_value: float
    p_value: float

    def describe(self) -> str:
        return (
            f"point {self.id} removed as a blunder: F = {self.statistic:.1f} > "
            f"{self.critical_value:.1f} (p = {self.p_value:.2g}), left-out residual "
            f"{1000 * float(np.hypot(*self.loo_residual_m)):.1f} mm"
        )


@dataclass(frozen=True)
class Adjustment:
    """Least-squares fit of the control points with its statistics.

    Arrays are read-only. Shapes: N control points used in the fit. A resection on 3D control
    makes one too (:func:`rectify.spatial.resection_fit.resection_adjustment`): its figures are
    the resection's, as noted below.

    transform : the fitted ProjectiveTransform (undistorted pixels -> facade metres)
    ids : (N,) point ids; src_px (N, 2) pixels; dst_m (N, 2) metres
    weights : (N, 2) weights normalised to mean 1 (of a resection: of its photo pixels)
    residuals : (N, 2) m, v = computed - observed; residual_norm (N,) m, |v| (of a resection: on
        the plane through each point parallel to the facade)
    sigma0_m : a-posteriori sigma0 in metres (None when r = 0; of a resection: its sigma0 in
        pixels times the RMS local scale at the control points)
    redundancy : r = 2N - 8 (of a resection: 2N - 6)
    covariance : (8, 8) covariance of a1..a8 (None when r = 0; of a resection: propagated from
        the pose covariance, rank 6)
    redundancy_numbers : (N,) local redundancy r_i = tr(Q_vv,ii W_i), summing to r; a point
        with r_i near 0 controls nothing (its errors go straight into the result)
    loo_residuals : (N, 2) m, residual of each point in the fit without it (predicted -
        observed); None when N - 1 < 4. A row is NaN when the other points are degenerate.
    snooping : SnoopingTest, or None when r < 3
    dropped : points removed by :func:`drop_outliers`, in order
    notes : plain-language remarks for the report (why a test was not possible ...)
    cofactor_residuals : (N, 2, 2) diagonal blocks of the residual cofactor matrix Q_vv
        (unitless; zeros when r = 0; None for a transform not fitted to the points, and for a
        resection, whose cofactors are of its pixels)
    """

    transform: ProjectiveTransform
    ids: tuple[str, ...]
    src_px: np.ndarray
    dst_m: np.ndarray
    weights: np.ndarray
    residuals: np.ndarray
    residual_norm: np.ndarray
    sigma0_m: float | None
    redundancy: int
    covariance: np.ndarray | None
    redundancy_numbers: np.ndarray
    loo_residuals: np.ndarray | None
    snooping: SnoopingTest | None
    dropped: tuple[DroppedPoint, ...] = ()
    notes: tuple[str, ...] = ()
    cofactor_residuals: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.ids)

    @property
    def flagged_ids(self) -> tuple[str, ...]:
        if self.snooping is None:
            return ()
        return tuple(i for i, f in zip(self.ids, self.snooping.flagged) if f)

    def stats(self) -> dict:
        """:func:`residual_stats` of the control point residuals."""
        return residual_stats(self.residuals)


def f2_sf(x, m):
    """Survival function of the F(2, m) distribution, P(F > x) = (1 + 2x/m)^(-m/2).

    For 2 numerator degrees of freedom the F distribution has this closed form, which
    spares importing scipy.stats (~0.8 s of start-up for every run).
    """
    x = np.asarray(x, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.where(x > 0, (1.0 + 2.0 * np.maximum(x, 0.0) / m) ** (-m / 2.0), 1.0)
    return np.where(np.isnan(x), np.nan, out)


def f2_isf(a, m):
    """Inverse of :func:`f2_sf`: the x with P(F(2, m) > x) = a."""
    return 0.5 * m * (np.asarray(a, dtype=float) ** (-2.0 / m) - 1.0)


def _check_alpha(alpha: float) -> float:
    alpha = float(alpha)
    if not 0.0 < alpha < 1.0:
        raise SettingsError(f"significance level alpha must be between 0 and 1 (e.g. 0.001), got {alpha}")
    return alpha


def adjust(
    src_px, dst_m, ids: Sequence[str] | None = None, weights=None, *, alpha: float = 0.001, loo: str = "auto"
) -> Adjustment:
    """Fit the transform to N control points and compute the quality figures.

    Parameters
    ----------
    src_px : (N, 2) undistorted photo pixels; dst_m : (N, 2) facade metres.
    ids : N point ids (default "#1".."#N"); weights : (N,) or (N, 2) relative weights
        1/sigma^2 (see :meth:`ProjectiveTransform.from_estimate`).
    alpha : overall significance of the blunder test (Bonferroni over the points).
    loo : "refit" (fit again without each point: exact, N fits), "linear" (from the
        residual cofactors Q_vv of the one fit: exact for a linear model, within about
        0.1 % here; O(N)) or "auto" (refit up to LOO_REFIT_MAX points).

    Raises DegenerateError / PointsError as :meth:`ProjectiveTransform.from_estimate`.
    """
    alpha = _check_alpha(alpha)
    src = np.asarray(src_px, dtype=float)
    dst = np.asarray(dst_m, dtype=float)
    ids = None if ids is None else [str(i) for i in ids]
    t, fit = ProjectiveTransform.fit(src, dst, weights=weights, ids=ids)
    n = len(src)
    ids = tuple(ids) if ids is not None else tuple(f"#{i + 1}" for i in range(n))
    W = fit.weights
    r = fit.redundancy
    v = t(src) - dst
    omega = float((W * v * v).sum())
    notes: list[str] = []
    if t.orientation < 0:
        notes.append(
            "the fit is mirrored (X runs right-to-left as seen in the photo); "
            "check the sign of X or whether the photo was flipped"
        )
    Qvv = fit.cofactor_residuals
    r_i = np.einsum("nii->n", Qvv * W[:, None, :])

    if loo not in ("auto", "refit", "linear"):
        raise SettingsError(f"loo must be 'auto', 'refit' or 'linear', got {loo!r}")
    refit = loo == "refit" or (loo == "auto" and n <= LOO_REFIT_MAX)
    loo_v, omega_i = None, np.full(n, np.nan)
    if n - 1 < 4:
        notes.append(f"leave-one-out residuals need at least 5 control points; {n} given")
    elif refit:
        loo_v, omega_i = _loo_refit(src, dst, W, ids, notes)
    else:
        loo_v, omega_i = _loo_linear(v, W, Qvv, omega, ids, notes)
    snoop = None
    if r < 3:
        notes.append(
            f"the blunder test needs redundancy >= 3 (at least 6 control points); redundancy is {r} with {n} points"
        )
    else:
        snoop = data_snooping(omega, omega_i, r, n, alpha)
    return Adjustment(
        transform=t,
        ids=ids,
        src_px=_frozen(src),
        dst_m=_frozen(dst),
        weights=fit.weights,
        residuals=_frozen(v),
        residual_norm=_frozen(np.hypot(v[:, 0], v[:, 1])),
        sigma0_m=fit.sigma0,
        redundancy=r,
        covariance=fit.covariance,
        redundancy_numbers=_frozen(r_i),
        loo_residuals=None if loo_v is None else _frozen(loo_v),
        snooping=snoop,
        notes=tuple(notes),
        cofactor_residuals=fit.cofactor_residuals,
    )


def _loo_refit(src, dst, W, ids, notes: list) -> tuple[np.ndarray, np.ndarray]:
    """Leave-one-out residuals (N, 2) and v'Wv (N,) of the fits without each point, by refitting."""
    n = len(src)
    loo_v, omega_i = np.full((n, 2), np.nan), np.full(n, np.nan)
    for i in range(n):
        keep = np.arange(n) != i
        try:
            ti = ProjectiveTransform.from_estimate(
                src[keep], dst[keep], weights=W[keep], ids=[ids[k] for k in np.flatnonzero(keep)]
            )
        except DegenerateError as exc:
            notes.append(
                f"without point {ids[i]} the other points cannot fix the transform "
                f"({exc}); it cannot be checked or tested"
            )
            continue
        loo_v[i] = ti(src[i : i + 1])[0] - dst[i]
        vi = ti(src[keep]) - dst[keep]
        omega_i[i] = float((W[keep] * vi * vi).sum())
    return loo_v, omega_i


def _loo_linear(v, W, Qvv, omega: float, ids, notes: list) -> tuple[np.ndarray, np.ndarray]:
    """The same from the residual cofactors of the one fit (linear model): deleted residual
    W_i^-1 Q_vv,ii^-1 v_i, and removing the point lowers v'Wv by v_i' Q_vv,ii^-1 v_i. A
    point with a singular block (redundancy near 0) is essential: nothing else checks it."""
    n = len(v)
    loo_v, omega_i = np.full((n, 2), np.nan), np.full(n, np.nan)
    ok = np.linalg.det(Qvv * W[:, None, :]) > 1e-10
    Qi = np.linalg.inv(np.where(ok[:, None, None], Qvv, np.eye(2)))
    loo_v[ok] = (np.einsum("nij,nj->ni", Qi, v) / W)[ok]
    omega_i[ok] = omega - np.einsum("ni,nij,nj->n", v, Qi, v)[ok]
    for i in np.flatnonzero(~ok):
        notes.append(
            f"without point {ids[i]} the other points cannot fix the transform; it cannot be checked or tested"
        )
    return loo_v, omega_i


def data_snooping(omega: float, omega_i: np.ndarray, r: int, n: int, alpha: float) -> SnoopingTest:
    """The F-test of point removal (module docstring) for every point, Bonferroni over n.

    omega : weighted sum of squared residuals of the fit with all n points, redundancy r;
    omega_i : (n,) the same without point i (NaN: not computable); alpha : family-wise level.
    Also used by the resection (:func:`rectify.spatial.pose.resect`)."""
    d2 = r - 2
    diff = np.clip(omega - omega_i, 0.0, None)
    with np.errstate(divide="ignore", invalid="ignore"):
        F = np.where(omega_i > 0, (diff / 2) / (omega_i / d2), np.where(diff > 0, np.inf, 0.0))
    F = np.where(np.isnan(omega_i), np.nan, F)
    a_pt = alpha / n
    crit = float(f2_isf(a_pt, d2))
    p = f2_sf(F, d2)
    flagged = np.nan_to_num(F, nan=-1.0) > crit
    snoop = SnoopingTest(
        alpha=alpha,
        alpha_point=a_pt,
        dof=(2, d2),
        critical_value=crit,
        statistic=_frozen(F),
        p_value=_frozen(p),
        flagged=np.array(flagged, dtype=bool),
    )
    snoop.flagged.flags.writeable = False
    return snoop


def drop_outliers(
    src_px,
    dst_m,
    ids: Sequence[str] | None = None,
    weights=None,
    *,
    alpha: float = 0.001,
    min_points: int = 5,
    loo: str = "auto",
) -> Adjustment:
    """Adjust, remove the most significant flagged point, and repeat until none is flagged.

    Stops when no point is flagged, when the test is no longer possible (r < 3), or when
    removing the flagged point would leave fewer than ``min_points`` (default 5, so that
    r stays >= 2). Returns the :class:`Adjustment` of the remaining points; its
    ``dropped`` lists the removed points with the statistic that removed each, and its
    ``notes`` say why the search stopped early. ``alpha`` and ``loo`` as in :func:`adjust`.
    """
    if int(min_points) < 5:
        raise SettingsError(f"min_points must be at least 5 (redundancy 2), got {min_points}")
    src = np.asarray(src_px, dtype=float)
    dst = np.asarray(dst_m, dtype=float)
    n = len(src)
    all_ids = [str(i) for i in ids] if ids is not None else [f"#{i + 1}" for i in range(n)]
    if len(all_ids) != n:
        raise PointsError(f"{len(all_ids)} ids given for {n} points")
    w_all = None if weights is None else np.asarray(weights, dtype=float)
    keep = np.ones(n, dtype=bool)
    dropped: list[DroppedPoint] = []
    notes: list[str] = []
    while True:
        idx = np.flatnonzero(keep)
        adj = adjust(
            src[idx], dst[idx], [all_ids[k] for k in idx], None if w_all is None else w_all[idx], alpha=alpha, loo=loo
        )
        s = adj.snooping
        worst = s.worst if s is not None else None
        if s is None or worst is None:
            break
        if len(idx) - 1 < min_points:
            notes.append(
                f"point {adj.ids[worst]} is flagged (F = {s.statistic[worst]:.1f} > "
                f"{s.critical_value:.1f}) but kept: removing it would leave "
                f"{len(idx) - 1} points, fewer than {min_points}; measure more control points"
            )
            break
        # a flagged point has a finite F_i, which is computed from its leave-one-out residual
        loo_v = cast(np.ndarray, adj.loo_residuals)
        vx, vy = (float(x) for x in adj.residuals[worst])
        lx, ly = (float(x) for x in loo_v[worst])
        dropped.append(
            DroppedPoint(
                id=adj.ids[worst],
                round=len(dropped) + 1,
                residual_m=(vx, vy),
                loo_residual_m=(lx, ly),
                statistic=float(s.statistic[worst]),
                critical_value=s.critical_value,
                p_value=float(s.p_value[worst]),
            )
        )
        keep[idx[worst]] = False
    if dropped and len(dropped) > 0.2 * n:
        notes.append(
            f"{len(dropped)} of {n} control points were removed as blunders; that many "
            "suggests a systematic problem (wrong camera, points in the wrong frame, "
            "a non-planar facade) rather than isolated mistakes"
        )
    return dataclasses.replace(adj, dropped=tuple(dropped), notes=adj.notes + tuple(notes))


def check_residuals(transform: ProjectiveTransform, check_px, check_m) -> np.ndarray:
    """(N, 2) m residuals of check points, transform(check_px) - check_m.

    check_px : (N, 2) undistorted pixels; check_m : (N, 2) facade metres. The points
    took no part in the fit, so these residuals are an independent accuracy measure.
    """
    px = np.asarray(check_px, dtype=float)
    m = np.asarray(check_m, dtype=float)
    if px.ndim != 2 or px.shape[1] != 2 or px.shape != m.shape:
        raise PointsError(f"check points need (N, 2) pixels and metres, got {px.shape} and {m.shape}")
    return transform(px) - m


def residual_stats(residuals) -> dict:
    """Summary of (N, 2) residuals in metres (control or check points).

    Keys (all metres except n):

    - ``n``: number of points
    - ``mean_x``, ``mean_y``: mean of vX, vY (a systematic shift shows here)
    - ``mean_r``: mean of |v|
    - ``std_x``, ``std_y``, ``std_r``: sample standard deviation (divisor n - 1) of vX,
      vY and |v|; None when n < 2
    - ``rmse_x``, ``rmse_y``: sqrt(mean(v^2)) per axis
    - ``rmse_r``: sqrt(rmse_x^2 + rmse_y^2), the planimetric RMSE
    - ``max_r``: largest |v|
    - ``ce90``: 1.5175 x rmse_r, circular error at 90 % confidence
    - ``nssda95``: 1.7308 x rmse_r, NSSDA horizontal accuracy at 95 % confidence

    ce90 and nssda95 assume circular normal errors (rmse_x close to rmse_y) with no bias.
    For control points the RMSE divides by n, not by the redundancy, and so
    underestimates the error: use sigma0 or check points for accuracy statements.
    """
    v = np.asarray(residuals, dtype=float)
    if v.ndim != 2 or v.shape[1] != 2:
        raise PointsError(f"residuals must have shape (N, 2), got {v.shape}")
    if len(v) == 0:
        raise PointsError("no residuals to summarise: no points of this kind were given")
    if not np.isfinite(v).all():
        raise PointsError("residuals contain NaN or infinite values")
    n = len(v)
    r = np.hypot(v[:, 0], v[:, 1])
    rmse_x = float(np.sqrt(np.mean(v[:, 0] ** 2)))
    rmse_y = float(np.sqrt(np.mean(v[:, 1] ** 2)))
    rmse_r = float(np.hypot(rmse_x, rmse_y))

    def std(a):
        return float(np.std(a, ddof=1)) if n >= 2 else None

    return {
        "n": n,
        "mean_x": float(v[:, 0].mean()),
        "mean_y": float(v[:, 1].mean()),
        "mean_r": float(r.mean()),
        "std_x": std(v[:, 0]),
        "std_y": std(v[:, 1]),
        "std_r": std(r),
        "rmse_x": rmse_x,
        "rmse_y": rmse_y,
        "rmse_r": rmse_r,
        "max_r": float(r.max()),
        "ce90": CE90_FACTOR * rmse_r,
        "nssda95": NSSDA95_FACTOR * rmse_r,
    }
