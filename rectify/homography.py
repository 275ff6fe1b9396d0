"""The 8-parameter projective transform from photo pixels to facade metres.

Model (method paper, eq. 3), from undistorted photo pixels (u, v) to facade metres (X, Y)::

    X = (a1 u + a2 v + a3) / (a7 u + a8 v + 1)
    Y = (a4 u + a5 v + a6) / (a7 u + a8 v + 1)

    params = [[a1, a2, a3],
              [a4, a5, a6],
              [a7, a8, 1 ]]

Pixels follow OpenCV (u right, v down, centre of the top-left pixel at (0, 0)); facade
metres have X right as seen from outside and Y up.

Estimation (:meth:`ProjectiveTransform.from_estimate`):

1. Hartley normalisation of both point sets (centroid to the origin, mean distance
   sqrt(2)), so that every parameter is of order one.
2. Direct linear transform (the linearised eq. 4: A x = L with the observed X, Y moved
   into A) solved by SVD, as the starting value.
3. Levenberg-Marquardt on the object-space residuals v = computed - observed (eq. 7),
   weighted by the relative weights 1/sigma^2. The DLT minimises an algebraic error
   that overweights points far from the horizon line; the least-squares estimate of
   eqs. 5-6 is only reached by iterating the non-linear equations. The iteration runs
   in the normalised parameters h (with h33 = 1), where the normal matrix is well
   conditioned, and the result is expressed as a1..a8 at the end. An isotropic
   normalisation of the object side only rescales the cost, so the minimiser is the
   same as in metres.

Statistics (:class:`FitStatistics`, returned with the transform by
:meth:`ProjectiveTransform.fit`; Gauss-Markov model, weights normalised to mean 1 so that sigma0 is metres
for an observation of average weight): redundancy r = 2n - 8, sigma0 = sqrt(v'Wv / r),
parameter covariance sigma0^2 (J'WJ)^-1 and the residual cofactor blocks
Q_vv = W^-1 - J (J'WJ)^-1 J' used by data snooping (:mod:`rectify.quality`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import NamedTuple

import numpy as np

from rectify.errors import DegenerateError, PointsError
from rectify.lsq import levenberg_marquardt

__all__ = [
    "ProjectiveTransform",
    "FitStatistics",
    "COLLINEAR_TOL",
    "COND_MAX",
    "hartley_normalisation",
    "apply_homography",
    "dlt",
]

#: Three points count as collinear when the distance of one from the line through the
#: other two is below this fraction of their longest side (and likewise for the spread
#: of all points across their main direction). At 1 % the fit of 4 points amplifies
#: measurement errors a hundredfold; nothing useful comes from such a configuration.
COLLINEAR_TOL = 1e-2
#: Two positions count as duplicates when closer than this fraction of the points' spread.
DUPLICATE_TOL = 1e-6
#: Largest accepted condition number of the column-equilibrated normal matrix in the
#: normalised parameters. Well spread points give 10-1000 (random ones up to ~1e5); one that fixes
#: fewer than 8 parameters (4 collinear points plus one) gives 1e13 or more; 1e8
#: is reached when such a configuration is off by 1 mm in 15 m.
COND_MAX = 1e8

_MAX_ITER = 100


def _points(a, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise PointsError(f"{name} must have shape (N, 2), got {arr.shape}")
    return arr


def _id_list(ids: Sequence[str] | None, n: int) -> list[str]:
    if ids is None:
        return [f"#{i + 1}" for i in range(n)]
    ids = [str(i) for i in ids]
    if len(ids) != n:
        raise PointsError(f"{len(ids)} ids given for {n} points")
    return ids


def _names(ids: Sequence[str], mask) -> str:
    return ", ".join(str(ids[int(i)]) for i in np.flatnonzero(mask))


def hartley_normalisation(pts: np.ndarray) -> np.ndarray:
    """(3, 3) similarity moving the centroid of ``pts`` (N, 2) to the origin and the
    mean distance from it to sqrt(2) (Hartley 1997)."""
    c = pts.mean(axis=0)
    d = np.sqrt(((pts - c) ** 2).sum(axis=1)).mean()
    s = np.sqrt(2.0) / d if d > 0 else 1.0
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def apply_homography(H: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map (N, 2) points by the (3, 3) matrix H; return (N, 2) images and (N,) denominators."""
    w = H[2, 0] * pts[:, 0] + H[2, 1] * pts[:, 1] + H[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (H[0, 0] * pts[:, 0] + H[0, 1] * pts[:, 1] + H[0, 2]) / w
        y = (H[1, 0] * pts[:, 0] + H[1, 1] * pts[:, 1] + H[1, 2]) / w
    return np.column_stack([x, y]), w


def _jac_h(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(N, 2, 8) derivatives of the mapped points by h11..h32 (h33 = 1 held fixed)."""
    XY, w = apply_homography(H, pts)
    u, v = pts[:, 0] / w, pts[:, 1] / w
    one = 1.0 / w
    zero = np.zeros_like(u)
    X, Y = XY[:, 0], XY[:, 1]
    jx = np.stack([u, v, one, zero, zero, zero, -X * u, -X * v], axis=1)
    jy = np.stack([zero, zero, zero, u, v, one, -Y * u, -Y * v], axis=1)
    return np.stack([jx, jy], axis=1)


def _h_matrix(h8: np.ndarray) -> np.ndarray:
    return np.append(h8, 1.0).reshape(3, 3)


def dlt(p: np.ndarray, q: np.ndarray, sw: np.ndarray) -> np.ndarray:
    """Weighted DLT on normalised points p -> q; sw (N, 2) square-root weights per row."""
    n = len(p)
    A = np.zeros((2 * n, 9))
    A[0::2, 0:2], A[0::2, 2] = p, 1.0
    A[0::2, 6:8], A[0::2, 8] = -q[:, :1] * p, -q[:, 0]
    A[1::2, 3:5], A[1::2, 5] = p, 1.0
    A[1::2, 6:8], A[1::2, 8] = -q[:, 1:] * p, -q[:, 1]
    A *= sw.reshape(-1, 1)
    # Only V is needed: the full SVD would also build U, (2N, 2N), 320 GB for 100,000 points.
    # The thin one gives min(2N, 9) rows of V': zero rows complete 4 points' 8 equations.
    if len(A) < 9:
        A = np.vstack([A, np.zeros((9 - len(A), 9))])
    H = np.linalg.svd(A, full_matrices=False)[2][-1].reshape(3, 3)
    if abs(H[2, 2]) < 1e-12 * np.abs(H).max():
        # The points' centroid maps to infinity: they cannot all be in front of the camera.
        raise DegenerateError(
            "the control points do not determine a transform that keeps them all in "
            "front of the camera; check the coordinates of the control points"
        )
    return H / H[2, 2]


def _levenberg_marquardt(H0: np.ndarray, p: np.ndarray, q: np.ndarray, sw: np.ndarray) -> np.ndarray:
    """Minimise sum((sw * (H(p) - q))^2) over h11..h32 (normalised coordinates)."""

    def converged(h, step, lam, drop, cost):
        # A tiny decrease only means convergence for a (nearly) Gauss-Newton step; a
        # heavily damped step may be small because of the damping.
        return bool(np.linalg.norm(step) <= 1e-14 * (1.0 + np.linalg.norm(h)) or (lam <= 1e-2 and drop <= 1e-16 * cost))

    h = levenberg_marquardt(
        H0.ravel()[:8],
        lambda h: ((apply_homography(_h_matrix(h), p)[0] - q) * sw).ravel(),
        lambda h: (_jac_h(_h_matrix(h), p) * sw[:, :, None]).reshape(-1, 8),
        converged,
        max_iter=_MAX_ITER,
        failure=f"the least-squares adjustment did not converge in {_MAX_ITER} iterations; "
        "check the control points for gross errors",
    )
    return _h_matrix(h)


class ProjectiveTransform:
    """Projective transform from undistorted photo pixels (u, v) to facade metres (X, Y).

    Parameters
    ----------
    params : (3, 3) float — [[a1, a2, a3], [a4, a5, a6], [a7, a8, 1]]; scaled so that
        params[2, 2] == 1 (refused if it is zero).
    covariance : (8, 8) float or None — covariance of a1..a8 (their units: m/px, m,
        1/px ...), as estimated by :meth:`from_estimate`.
    front_sign : +1 or -1 — sign of the denominator a7 u + a8 v + 1 on the part of the
        photo in front of the camera (the side where the control points are). +1 when
        the photo origin is in front, which is the case for every photo that shows the
        facade up to its corner pixel.

    normalised_covariance : (T_src (3, 3), T_dst (3, 3), cov_h (8, 8)) or None — the
        covariance of the parameters in the Hartley-normalised frames of the fit, so that
        :meth:`locate` propagates it in well-conditioned units (set by :meth:`fit`).

    An immutable value: the statistics of a fit are in the :class:`FitStatistics` that
    :meth:`fit` returns with it.
    """

    def __init__(self, params, *, covariance=None, front_sign: int = 1, normalised_covariance=None):
        P = np.array(params, dtype=float)
        if P.shape != (3, 3) or not np.isfinite(P).all():
            raise DegenerateError(f"a projective transform needs a finite (3, 3) matrix, got shape {P.shape}")
        if P[2, 2] == 0:
            raise DegenerateError("params[2, 2] is zero: the 8-parameter form a7 u + a8 v + 1 cannot hold it")
        if np.linalg.matrix_rank(P / np.abs(P).max()) < 3:
            raise DegenerateError("the transform matrix is singular: it maps the photo onto a line")
        self.params = P / P[2, 2]
        self.params.flags.writeable = False
        self.front_sign = 1 if front_sign >= 0 else -1
        if covariance is not None:
            covariance = np.array(covariance, dtype=float)
            if covariance.shape != (8, 8):
                raise ValueError(f"covariance must have shape (8, 8), got {covariance.shape}")
            covariance.flags.writeable = False
        self.covariance = covariance
        # (T_src, T_dst, covariance of h in normalised units): propagation of the
        # covariance to located points in well-conditioned units.
        self._normalised: tuple[np.ndarray, np.ndarray, np.ndarray] | None = normalised_covariance

    def __repr__(self) -> str:
        a = self.params.ravel()[:8]
        return "ProjectiveTransform(a1..a8=[" + ", ".join(f"{x:.6g}" for x in a) + "])"

    @property
    def coefficients(self) -> np.ndarray:
        """(8,) a1..a8, the parameters the covariance is about (a copy)."""
        return self.params.ravel()[:8].copy()

    def as_list(self) -> list[list[float]]:
        """The (3, 3) params as nested Python floats (the ``homography`` of a report)."""
        return self.params.tolist()

    def with_covariance(self, covariance) -> ProjectiveTransform:
        """The same mapping with another (8, 8) parameter covariance (propagated plainly in a1..a8)."""
        return ProjectiveTransform(self.params, covariance=covariance, front_sign=self.front_sign)

    def conjugate(self, T_src: np.ndarray, T_dst: np.ndarray) -> ProjectiveTransform:
        """The transform between frames changed by (3, 3) T_src (source) and T_dst (target):
        T_dst H T_src^-1, scaled to h33 = 1 (no covariance)."""
        Hn = T_dst @ self.params @ np.linalg.inv(T_src)
        return ProjectiveTransform(Hn / Hn[2, 2])

    def map_line(self, line) -> np.ndarray:
        """(3,) the image H^-T l of the source-frame line l = (a, b, c), a x + b y + c = 0
        (not normalised). The facade's line at infinity (0, 0, 1) of a metres -> pixels
        transform maps to its vanishing line."""
        return np.linalg.inv(self.params).T @ np.asarray(line, dtype=float)

    # ------------------------------------------------------------------ mapping
    def __call__(self, uv) -> np.ndarray:
        """Map (N, 2) or (2,) undistorted pixels to facade metres (same shape).

        Points on the far side of the horizon (see :meth:`in_front`) are mapped all the
        same (they come out on the other side of the facade); callers mask them.
        """
        pts = np.asarray(uv, dtype=float)
        XY = apply_homography(self.params, np.atleast_2d(pts))[0]
        return XY[0] if pts.ndim == 1 else XY

    def residuals(self, src_px, dst_m) -> np.ndarray:
        """(N, 2) metres: computed minus observed, self(src_px) - dst_m (paper eq. 7)."""
        return self(_points(src_px, "src_px")) - _points(dst_m, "dst_m")

    @property
    def inverse(self) -> ProjectiveTransform:
        """The transform from facade metres back to undistorted pixels (no covariance)."""
        Hi = np.linalg.inv(self.params)
        # H [u,v,1] = w [X,Y,1]  =>  H^-1 [X,Y,1] = [u,v,1] / w: the inverse denominator has
        # the sign of 1/(w c) with c the element that is scaled to 1.
        return ProjectiveTransform(Hi, front_sign=self.front_sign * int(np.sign(Hi[2, 2])))

    @property
    def horizon(self) -> np.ndarray:
        """(3,) coefficients (a7, a8, 1) of the horizon line a7 u + a8 v + 1 = 0 in pixels:
        the image of the facade plane's line at infinity."""
        return self.params[2].copy()

    def denominator(self, uv) -> np.ndarray:
        """(N,) a7 u + a8 v + 1 for (N, 2) pixels."""
        pts = np.atleast_2d(np.asarray(uv, dtype=float))
        return pts @ self.params[2, :2] + 1.0

    def in_front(self, uv) -> np.ndarray:
        """(N,) bool: the pixel lies on the control points' side of the horizon line."""
        return self.front_sign * self.denominator(uv) > 0

    @property
    def orientation(self) -> int:
        """+1 for an ordinary photo of the facade from outside, -1 for a mirrored fit.

        With v down and Y up an ordinary view has det d(X,Y)/d(u,v) < 0. That determinant
        is det(params) / w^3, so its sign on the front side is sign(det params) * front_sign.
        -1 means the points were entered mirrored (X reversed, photo flipped, seen from
        inside through glass ...); the fit is valid but probably not what was meant.
        """
        return -int(np.sign(np.linalg.det(self.params))) * self.front_sign

    # ---------------------------------------------------------------- derivatives
    def jacobian_params(self, uv) -> np.ndarray:
        """(N, 2, 8) derivatives of (X, Y) by a1..a8 at (N, 2) pixels."""
        return _jac_h(self.params, np.atleast_2d(np.asarray(uv, dtype=float)))

    def jacobian_points(self, uv) -> np.ndarray:
        """(N, 2, 2) d(X, Y)/d(u, v) in metres per pixel at (N, 2) pixels."""
        pts = np.atleast_2d(np.asarray(uv, dtype=float))
        P = self.params
        XY, w = apply_homography(P, pts)
        J = np.empty((len(pts), 2, 2))
        for row in range(2):
            for col in range(2):
                J[:, row, col] = (P[row, col] - XY[:, row] * P[2, col]) / w
        return J

    def locate(self, uv) -> tuple[np.ndarray, np.ndarray | None]:
        """Facade position and its precision for (N, 2) pixels.

        Returns (XY (N, 2) metres, cov (N, 2, 2) m^2) with cov = J_p Sigma J_p' propagated
        from the parameter covariance only (add the pixel measurement error yourself with
        :meth:`jacobian_points`). cov is None when the transform has no covariance (exact
        fit of 4 points, or built from params).
        """
        pts = np.atleast_2d(np.asarray(uv, dtype=float))
        XY = apply_homography(self.params, pts)[0]
        if self.covariance is None:
            return XY, None
        if self._normalised is not None:
            Ts, Td, cov_h = self._normalised
            Hn = Td @ self.params @ np.linalg.inv(Ts)
            J = _jac_h(Hn / Hn[2, 2], apply_homography(Ts, pts)[0])
            cov = np.einsum("nik,kl,njl->nij", J, cov_h, J) / Td[0, 0] ** 2
        else:
            J = self.jacobian_params(pts)
            cov = np.einsum("nik,kl,njl->nij", J, self.covariance, J)
        return XY, cov

    # ------------------------------------------------------------------ estimation
    @classmethod
    def from_estimate(cls, src_px, dst_m, weights=None, ids: Sequence[str] | None = None) -> ProjectiveTransform:
        """The transform of :meth:`fit` without its statistics (same parameters and errors)."""
        return cls.fit(src_px, dst_m, weights=weights, ids=ids)[0]

    @classmethod
    def fit(
        cls, src_px, dst_m, weights=None, ids: Sequence[str] | None = None
    ) -> tuple[ProjectiveTransform, FitStatistics]:
        """Least-squares projective transform from N >= 4 control points, with its statistics.

        Parameters
        ----------
        src_px : (N, 2) float — undistorted photo pixels (u, v).
        dst_m : (N, 2) float — facade metres (X, Y).
        weights : (N,) or (N, 2) float, optional — relative weights 1/sigma^2, per point
            or per coordinate; normalised to mean 1 (over all 2N coordinates).
        ids : N point names, used in error messages (default "#1".."#N").

        Returns
        -------
        (transform, statistics) : the transform (with the parameter covariance when
            r > 0) and its :class:`FitStatistics`.

        Raises
        ------
        DegenerateError
            fewer than 4 points, NaN/inf, duplicate positions, three collinear points
            among 4, all points nearly on a line, near-singular normal equations, control
            points on both sides of the horizon line, no convergence.
        PointsError
            wrong shapes, duplicate ids, non-positive weights.
        """
        src, dst, W, names = _check_inputs(src_px, dst_m, weights, ids)
        fit = _estimate(src, dst, W, names)
        H = np.linalg.inv(fit.Td) @ fit.Hn @ fit.Ts
        c = H[2, 2]
        if abs(c) < 1e-12 * np.abs(H).max():
            raise DegenerateError(
                "the photo origin pixel (0, 0) lies on the horizon line, which the form "
                "a7 u + a8 v + 1 cannot express; crop the photo or choose other control points"
            )
        t = cls(H, front_sign=int(np.sign(c)))
        stats, normalised = _statistics(t, fit, src, dst, W)
        if stats.covariance is not None:
            t = cls(t.params, covariance=stats.covariance, front_sign=t.front_sign, normalised_covariance=normalised)
        return t, stats


@dataclass(frozen=True, eq=False)
class FitStatistics:
    """The Gauss-Markov statistics of one fit of :meth:`ProjectiveTransform.fit` (arrays read-only).

    redundancy : r = 2N - 8
    weights : (N, 2) the relative weights, normalised to mean 1
    cofactor_residuals : (N, 2, 2) diagonal blocks of Q_vv (unitless; the residual
        covariance is sigma0^2 Q_vv; zeros when r = 0)
    sigma0 : a-posteriori sigma0 in metres for an observation of mean weight (None when r = 0)
    covariance : (8, 8) covariance of a1..a8 (None when r = 0)
    """

    redundancy: int
    weights: np.ndarray
    cofactor_residuals: np.ndarray
    sigma0: float | None = None
    covariance: np.ndarray | None = None


class _Fit(NamedTuple):
    """A fit in normalised coordinates: Hn maps Ts-normalised pixels p (N, 2) to
    Td-normalised metres; J (N, 2, 8) its Jacobian at p and N (8, 8) the weighted normal matrix."""

    Hn: np.ndarray
    Ts: np.ndarray
    Td: np.ndarray
    J: np.ndarray
    N: np.ndarray


def _check_inputs(
    src_px, dst_m, weights, ids: Sequence[str] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """(src (N, 2), dst (N, 2), weights (N, 2) of mean 1, ids) after checking shapes, the
    number of points, ids, finite coordinates, weights and duplicate positions."""
    src, dst = _points(src_px, "src_px"), _points(dst_m, "dst_m")
    n = len(src)
    if len(dst) != n:
        raise PointsError(f"{n} pixel positions but {len(dst)} facade positions given")
    if n < 4:
        raise DegenerateError(f"4 control points are needed, {n} given; measure more control points")
    ids = _id_list(ids, n)
    if len(set(ids)) != n:
        dup = sorted(k for k, c in Counter(ids).items() if c > 1)
        raise PointsError(f"duplicate point ids: {', '.join(dup)}; give every point its own id")
    bad = ~(np.isfinite(src).all(axis=1) & np.isfinite(dst).all(axis=1))
    if bad.any():
        raise DegenerateError(f"points {_names(ids, bad)} have NaN or infinite coordinates; fix or remove them")
    W = _weights(weights, n, ids)
    for pts, what in ((src, "pixel"), (dst, "facade")):
        _check_duplicates(pts, ids, what)
    return src, dst, W, ids


def _estimate(src: np.ndarray, dst: np.ndarray, W: np.ndarray, ids: list[str]) -> _Fit:
    """Hartley normalisation, weighted DLT, Levenberg-Marquardt; DegenerateError for
    collinear points, near-singular normal equations or a fold between the points."""
    n = len(src)
    Ts, Td = hartley_normalisation(src), hartley_normalisation(dst)
    p, q = apply_homography(Ts, src)[0], apply_homography(Td, dst)[0]
    for pts, what in ((p, "pixel"), (q, "facade")):
        _check_collinear(pts, ids, what)
    sw = np.sqrt(W)
    Hn = _levenberg_marquardt(dlt(p, q, sw), p, q, sw)
    J = _jac_h(Hn, p)
    Jw = (J * sw[:, :, None]).reshape(-1, 8)
    N = Jw.T @ Jw
    d = 1.0 / np.sqrt(np.diag(N))
    if not np.isfinite(d).all() or np.linalg.cond(N * np.outer(d, d)) > COND_MAX:
        raise DegenerateError(
            f"the {n} control points do not determine the 8 parameters (near-singular normal "
            "equations: most of them lie close to one line); spread the control points over "
            "the facade, with 4 of them near its corners"
        )
    w_n = p @ Hn[2, :2] + 1.0  # denominators; +1 at the centroid by construction
    if (w_n <= 0).any():
        raise DegenerateError(
            f"the best-fitting transform folds the photo between points {_names(ids, w_n > 0)} "
            f"and {_names(ids, w_n <= 0)}: they lie on both sides of its horizon line, which no "
            "photo can show; check these points for swapped or mistyped coordinates"
        )
    return _Fit(Hn, Ts, Td, J, N)


def _statistics(t: ProjectiveTransform, fit: _Fit, src: np.ndarray, dst: np.ndarray, W: np.ndarray):
    """The Gauss-Markov statistics of the fit ``t``: redundancy, weights, residual cofactor
    blocks Q_vv and, with redundancy, sigma0 and the covariance of a1..a8. Returns
    (FitStatistics, (T_src, T_dst, normalised covariance) or None)."""
    r = 2 * len(src) - 8
    v = t(src) - dst
    Qxx = np.linalg.inv(fit.N)
    # Q_vv diagonal blocks: W^-1 - J Qxx J'; invariant to the scale of J, so unitless.
    JQJ = np.einsum("nik,kl,njl->nij", fit.J, Qxx, fit.J)
    Qvv = -JQJ
    Qvv[:, 0, 0] += 1.0 / W[:, 0]
    Qvv[:, 1, 1] += 1.0 / W[:, 1]
    cofactors = Qvv if r > 0 else np.zeros_like(Qvv)
    for a in (W, cofactors):
        a.flags.writeable = False
    if r <= 0:
        return FitStatistics(redundancy=r, weights=W, cofactor_residuals=cofactors), None
    sigma0 = float(np.sqrt((W * v * v).sum() / r))
    s_d = fit.Td[0, 0]
    cov_h = (sigma0 * s_d) ** 2 * Qxx  # normalised-object units
    G = _dparams_dh(fit.Hn, fit.Ts, fit.Td)
    cov = G @ cov_h @ G.T
    cov = 0.5 * (cov + cov.T)
    cov.flags.writeable = False
    stats = FitStatistics(redundancy=r, weights=W, cofactor_residuals=cofactors, sigma0=sigma0, covariance=cov)
    return stats, (fit.Ts, fit.Td, cov_h)


def _weights(weights, n: int, ids: list[str]) -> np.ndarray:
    """(N, 2) weights normalised to mean 1."""
    if weights is None:
        return np.ones((n, 2))
    w = np.asarray(weights, dtype=float)
    if w.shape == (n,):
        w = np.column_stack([w, w])
    if w.shape != (n, 2):
        raise PointsError(f"weights must have shape ({n},) or ({n}, 2), got {w.shape}")
    bad = ~(np.isfinite(w) & (w > 0)).all(axis=1)
    if bad.any():
        raise PointsError(
            f"points {_names(ids, bad)} have a zero, negative or missing weight; give a positive "
            "precision, or set their role to 'off' to leave them out"
        )
    return w / w.mean()


def _check_duplicates(pts: np.ndarray, ids: list[str], what: str) -> None:
    spread = np.sqrt(((pts - pts.mean(axis=0)) ** 2).sum(axis=1).mean())
    # scipy.spatial is imported only for large sets: its import costs ~0.6 s of start-up
    # and a handful of surveyed points needs no k-d tree.
    tol = DUPLICATE_TOL * max(spread, 1e-300)
    if len(pts) <= 2000:
        d2 = ((pts[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
        a, b = np.nonzero(np.triu(d2 <= tol * tol, k=1))
        pairs = sorted(zip(a.tolist(), b.tolist()))
    else:
        from scipy.spatial import cKDTree

        pairs = sorted(cKDTree(pts).query_pairs(tol))
    if pairs:
        names = "; ".join(f"{ids[a]} and {ids[b]}" for a, b in pairs[:10])
        raise DegenerateError(
            f"points {names} have the same {what} position; remove the duplicate or fix its coordinates"
        )


def _check_collinear(p: np.ndarray, ids: list[str], what: str) -> None:
    """Collinearity in normalised coordinates (p): every triple for 4 points, the spread
    of all points across their main direction otherwise."""
    n = len(p)
    if n == 4:
        for tri in combinations(range(4), 3):
            a, b, c = p[list(tri)]
            area2 = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
            longest = max(np.sum((b - a) ** 2), np.sum((c - a) ** 2), np.sum((c - b) ** 2))
            # area2 / longest is the distance of the third point from the longest side,
            # relative to that side's length.
            if area2 <= COLLINEAR_TOL * longest:
                names = ", ".join(ids[k] for k in tri)
                raise DegenerateError(
                    f"points {names} lie nearly on one straight line in the {what} coordinates, so 4 "
                    "points cannot fix the transform; move one of them off that line or add control points"
                )
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    if s[1] <= COLLINEAR_TOL * s[0]:
        raise DegenerateError(
            f"all {n} control points lie nearly on one straight line in the {what} coordinates; "
            "spread the control points over the facade, with 4 of them near its corners"
        )


def _dparams_dh(Hn: np.ndarray, Ts: np.ndarray, Td: np.ndarray) -> np.ndarray:
    """(8, 8) Jacobian of a1..a8 (of M / M33, M = Td^-1 Hn Ts) by the normalised h11..h32."""
    Tdi = np.linalg.inv(Td)
    M = Tdi @ Hn @ Ts
    m33 = M[2, 2]
    G = np.empty((8, 8))
    for k in range(8):
        E = np.zeros((3, 3))
        E.flat[k] = 1.0
        dM = Tdi @ E @ Ts
        G[:, k] = (dM / m33 - M * dM[2, 2] / m33**2).ravel()[:8]
    return G
