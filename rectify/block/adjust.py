"""The block adjustment: one weighted least-squares problem for all photos of a facade.

Unknowns: per photo j the 8 parameters of its projective transform G_j from the facade plane
to its undistorted pixels (the inverse of the photo-plane; h33 = 1, in Hartley-normalised
frames: the facade's from the control points, each photo's from its frame), and per point k
(a tie track or a control point) its facade position (X_k, Y_k). Observations, each divided
by its standard deviation so that the problem is in units of sigma:

    pixel of point k in photo j :   G_j(X_k, Y_k) - (u, v)_jk          sigma_px (stated, or the tie sigma)
    control point k surveyed    :   (X_k, Y_k) - (X, Y)_k               sigma_m (stated or DEFAULT_SIGMA_M)

Datum: the control coordinates (at least 4 points, no three on a line, in every connected
group of photos: :mod:`rectify.block.overlap`). The Jacobian is sparse (two photo blocks of
8 columns never share a row): ``scipy.optimize.least_squares`` with the analytic sparse
Jacobian first with a robust loss (Cauchy, scale :data:`ROBUST_SCALE` sigma), so tie blunders
do not pull the block; tie observations whose residual then exceeds :data:`REJECT_SIGMA`
robust sigma are rejected; then plain iterations of the rest give the statistics. The tie
sigma is one variance component, re-estimated from the tie residuals and their redundancy
(:data:`VCE_ROUNDS` rounds), so sigma0 says how well the control agrees with the ties.

Statistics (Gauss-Markov, whitened Jacobian A, N = A'A, partitioned into photos p and points
x with N_xx block diagonal): the reduced normal matrix S = N_pp - N_px N_xx^-1 N_xp
(8 x photos square) gives the photos' cofactors S^-1; each observation's cofactor block
Q_ll = A_i N^-1 A_i' is assembled from S^-1 and the 2 x 2 blocks of its point, so nothing
larger than S is ever inverted. sigma0^2 = v'v / r; the local redundancy r_i = tr(I - Q_ll);
data snooping with :func:`rectify.quality.data_snooping` (Omega - Omega_i = v_i' Q_vv^-1 v_i, exact
for the linearised model), Bonferroni over all observations, control and ties. A rejected
tie is tested as an added observation (Q = I + Q_ll), a tie whose every row was rejected as a
whole (:func:`rectify.block.locate.intersect`). Check points are located from all the photos that
see them by :mod:`rectify.block.locate`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import least_squares
from scipy.sparse.linalg import MatrixRankWarning, spsolve

from rectify.block.locate import intersect
from rectify.block.photos import BlockPhoto
from rectify.errors import DegenerateError
from rectify.homography import ProjectiveTransform, hartley_normalisation
from rectify.quality import SnoopingTest, data_snooping

#: Tie observations' starting standard deviation, pixels (re-estimated, see the module docstring).
TIE_SIGMA_PX = 0.3
#: Scale of the Cauchy loss, in sigma.
ROBUST_SCALE = 3.0
#: Tie observations beyond this many robust sigma after the robust solve are rejected.
REJECT_SIGMA = 6.0
#: Rounds of the tie variance component.
VCE_ROUNDS = 2


@dataclass(frozen=True, eq=False)
class Observations:
    """The block's observations as flat arrays (pixel rows: one per (photo, point)).

    photo, point : (M,) indices; uu : (M, 2) undistorted pixels; sigma_px : (M,);
    kind : (M,) "control" | "tie"; point_ids : (K,) names; control_XY : (K, 2) surveyed
    metres (NaN for ties); sigma_m : (K,) (NaN for ties).
    """

    photo: np.ndarray
    point: np.ndarray
    uu: np.ndarray
    sigma_px: np.ndarray
    kind: np.ndarray
    point_ids: list[str]
    control_XY: np.ndarray
    sigma_m: np.ndarray

    @property
    def is_control(self) -> np.ndarray:
        """(K,) bool: the point is a control point."""
        return np.isfinite(self.control_XY[:, 0])


def observations(photos: list[BlockPhoto], tracks: list[list[tuple[int, np.ndarray]]]) -> Observations:
    """Observations of the control points of every photo and of the tie tracks
    (each a list of (photo, undistorted pixel (2,)))."""
    ids: list[str] = []
    index: dict[str, int] = {}
    cXY, s_m = [], []
    ph, pt, uu, spx, kind = [], [], [], [], []
    for j, p in enumerate(photos):
        s_px, s_mm = p.control_sigmas()
        for c, u, sx, sm in zip(p.control, p.control_uu, s_px, s_mm):
            if c.id not in index:
                index[c.id] = len(ids)
                ids.append(c.id)
                cXY.append((c.X, c.Y))
                s_m.append(sm)
            ph.append(j)
            pt.append(index[c.id])
            uu.append(u)
            spx.append(sx)
            kind.append("control")
    for t, track in enumerate(tracks):
        k = len(ids)
        ids.append(f"t{t + 1}")
        cXY.append((np.nan, np.nan))
        s_m.append(np.nan)
        for j, u in track:
            ph.append(j)
            pt.append(k)
            uu.append(u)
            spx.append(TIE_SIGMA_PX)
            kind.append("tie")
    return Observations(
        np.array(ph, int),
        np.array(pt, int),
        np.array(uu, float).reshape(-1, 2),
        np.array(spx, float),
        np.array(kind),
        ids,
        np.array(cXY, float).reshape(-1, 2),
        np.array(s_m, float),
    )


@dataclass(frozen=True, eq=False)
class _Frames:
    """Normalisations: Tf (3, 3) facade metres -> normalised; Tp (P, 3, 3) pixels -> normalised."""

    Tf: np.ndarray
    Tp: np.ndarray


def _gn(h: np.ndarray, XY: np.ndarray):
    """Normalised pixels of normalised facade points through the 8 parameters h (M, 8) per row,
    with d/dh (M, 2, 8) and d/dXY (M, 2, 2)."""
    X, Y = XY[:, 0], XY[:, 1]
    w = h[:, 6] * X + h[:, 7] * Y + 1.0
    u = (h[:, 0] * X + h[:, 1] * Y + h[:, 2]) / w
    v = (h[:, 3] * X + h[:, 4] * Y + h[:, 5]) / w
    z, one = np.zeros_like(X), np.ones_like(X)
    du = np.stack([X, Y, one, z, z, z, -u * X, -u * Y], axis=1) / w[:, None]
    dv = np.stack([z, z, z, X, Y, one, -v * X, -v * Y], axis=1) / w[:, None]
    dxy = np.stack(
        [
            np.stack([(h[:, 0] - u * h[:, 6]) / w, (h[:, 1] - u * h[:, 7]) / w], axis=1),
            np.stack([(h[:, 3] - v * h[:, 6]) / w, (h[:, 4] - v * h[:, 7]) / w], axis=1),
        ],
        axis=1,
    )
    return np.column_stack([u, v]), np.stack([du, dv], axis=1), dxy


class _Problem:
    """The whitened residuals and sparse Jacobian of the block over the active pixel rows."""

    def __init__(self, obs: Observations, frames: _Frames, n_photos: int, active: np.ndarray, tie_sigma: float):
        self.obs, self.frames, self.P, self.K = obs, frames, n_photos, len(obs.point_ids)
        self.rows = np.flatnonzero(active)
        sigma = np.where(obs.kind == "tie", tie_sigma, obs.sigma_px)[self.rows]
        s_pix = frames.Tp[obs.photo[self.rows], 0, 0]  # normalised units per pixel
        self.w_pix = 1.0 / (sigma * s_pix)  # (m,) whitening of the normalised pixel residuals
        Tp = frames.Tp[obs.photo[self.rows]]
        u = obs.uu[self.rows]
        self.target = np.column_stack([Tp[:, 0, 0] * u[:, 0] + Tp[:, 0, 2], Tp[:, 1, 1] * u[:, 1] + Tp[:, 1, 2]])
        self.ctrl = np.flatnonzero(obs.is_control)
        sf = frames.Tf[0, 0]
        c = obs.control_XY[self.ctrl]
        self.ctrl_target = np.column_stack([sf * c[:, 0] + frames.Tf[0, 2], sf * c[:, 1] + frames.Tf[1, 2]])
        self.w_ctrl = 1.0 / (obs.sigma_m[self.ctrl] * sf)
        m, nc = len(self.rows), len(self.ctrl)
        j, k = obs.photo[self.rows], obs.point[self.rows]
        r = np.repeat(np.arange(2 * m), 10)
        pc = (8 * j[:, None] + np.arange(8)[None, :]).repeat(2, axis=0)
        xc = (8 * n_photos + 2 * k[:, None] + np.arange(2)[None, :]).repeat(2, axis=0)
        cols = np.concatenate([pc, xc], axis=1).ravel()
        r2 = 2 * m + np.arange(2 * nc)
        c2 = (8 * n_photos + 2 * self.ctrl[:, None] + np.arange(2)[None, :]).ravel()
        self.jrows, self.jcols = np.concatenate([r, r2]), np.concatenate([cols, c2])
        self.shape = (2 * m + 2 * nc, 8 * n_photos + 2 * self.K)

    def split(self, x: np.ndarray):
        return x[: 8 * self.P].reshape(self.P, 8), x[8 * self.P :].reshape(self.K, 2)

    def parts(self, x: np.ndarray):
        h, XY = self.split(x)
        j, k = self.obs.photo[self.rows], self.obs.point[self.rows]
        pred, dh, dxy = _gn(h[j], XY[k])
        return pred, dh, dxy, XY

    def residuals(self, x: np.ndarray) -> np.ndarray:
        pred, _, _, XY = self.parts(x)
        v_pix = (pred - self.target) * self.w_pix[:, None]
        v_ctrl = (XY[self.ctrl] - self.ctrl_target) * self.w_ctrl[:, None]
        return np.concatenate([v_pix.ravel(), v_ctrl.ravel()])

    def jacobian(self, x: np.ndarray) -> sp.csr_matrix:
        _, dh, dxy, _ = self.parts(x)
        blocks = np.concatenate([dh, dxy], axis=2) * self.w_pix[:, None, None]  # (m, 2, 10)
        vals = np.concatenate([blocks.ravel(), np.repeat(self.w_ctrl, 2)])
        return sp.csr_matrix((vals, (self.jrows, self.jcols)), shape=self.shape)


def frames_of(photos: list[BlockPhoto], obs: Observations) -> _Frames:
    """Hartley normalisations of the facade (control points) and of each photo's frame."""
    Tf = hartley_normalisation(obs.control_XY[obs.is_control])
    Tp = []
    for p in photos:
        w, h = p.size
        s = 2.0 / max(w, h)
        Tp.append(np.array([[s, 0.0, -s * (w - 1) / 2], [0.0, s, -s * (h - 1) / 2], [0.0, 0.0, 1.0]]))
    return _Frames(Tf, np.array(Tp))


def start_vector(obs: Observations, frames: _Frames, transforms: list[ProjectiveTransform]) -> np.ndarray:
    """Starting values: each photo's first estimate, each tie at the mean of its mapped pixels."""
    P = len(transforms)
    h = np.zeros((P, 8))
    for j, t in enumerate(transforms):
        Gn = frames.Tp[j] @ np.linalg.inv(t.params) @ np.linalg.inv(frames.Tf)
        h[j] = (Gn / Gn[2, 2]).ravel()[:8]
    K = len(obs.point_ids)
    XY = np.zeros((K, 2))
    cnt = np.zeros(K)
    for j, t in enumerate(transforms):
        rows = obs.photo == j
        XY_j = t(obs.uu[rows])
        np.add.at(XY, obs.point[rows], XY_j)
        np.add.at(cnt, obs.point[rows], 1.0)
    XY /= np.maximum(cnt, 1.0)[:, None]
    XY[obs.is_control] = obs.control_XY[obs.is_control]
    XYn = XY * frames.Tf[0, 0] + frames.Tf[:2, 2]
    return np.concatenate([h.ravel(), XYn.ravel()])


def cofactors(J: sp.csr_matrix, P: int, K: int):
    """(Spp (8P, 8P), C_px (8P, 2K), C_xx (K, 2, 2)) blocks of (J'J)^-1 by the Schur complement."""
    N = (J.T @ J).tocsc()
    npar = 8 * P
    Npp = N[:npar, :npar].toarray()
    Npx = N[:npar, npar:].toarray()  # (8P, 2K): dense, one column pair per point
    Nxx = N[npar:, npar:]
    d = np.stack(
        [
            np.stack([Nxx.diagonal()[0::2], Nxx.diagonal(1)[0::2]], axis=1),
            np.stack([Nxx.diagonal(1)[0::2], Nxx.diagonal()[1::2]], axis=1),
        ],
        axis=1,
    )  # (K, 2, 2)
    if np.any(np.linalg.det(d) <= 0):
        raise DegenerateError("a point of the block is seen in too few photos to be located")
    Nxx_inv = np.linalg.inv(d)
    B = Npx.reshape(npar, K, 2)
    E = np.einsum("pkj,kji->pki", B, Nxx_inv).reshape(npar, 2 * K)  # N_px N_xx^-1
    S = Npp - E @ Npx.T
    try:
        Spp = np.linalg.inv(S)
    except np.linalg.LinAlgError:
        raise DegenerateError("the block's photos are not fixed by its ties and control") from None
    T = Spp @ E  # (8P, 2K)
    Cxx = Nxx_inv + np.einsum("pki,pkj->kij", E.reshape(npar, K, 2), T.reshape(npar, K, 2))
    return Spp, -T, Cxx


def observation_cofactors(prob: _Problem, x: np.ndarray, Spp, Cpx, Cxx) -> np.ndarray:
    """(m + n_control, 2, 2) cofactors A_i N^-1 A_i' of each active pixel row, then each control coordinate pair."""
    _, dh, dxy, _ = prob.parts(x)
    w = prob.w_pix[:, None, None]
    A, B = dh * w, dxy * w
    j, k = prob.obs.photo[prob.rows], prob.obs.point[prob.rows]
    out = np.empty((len(j) + len(prob.ctrl), 2, 2))
    for jj in np.unique(j):
        sel = np.flatnonzero(j == jj)
        cp = Spp[8 * jj : 8 * jj + 8, 8 * jj : 8 * jj + 8]
        kk = k[sel]
        cols = 2 * kk[:, None] + np.arange(2)
        cpx = Cpx[8 * jj : 8 * jj + 8][:, cols].transpose(1, 0, 2)  # (n, 8, 2)
        As, Bs = A[sel], B[sel]
        q = np.einsum("nia,ab,njb->nij", As, cp, As)
        cross = np.einsum("nia,nab,njb->nij", As, cpx, Bs)
        q += cross + cross.transpose(0, 2, 1)
        q += np.einsum("nia,nab,njb->nij", Bs, Cxx[kk], Bs)
        out[sel] = q
    wc = prob.w_ctrl[:, None, None]
    out[len(j) :] = Cxx[prob.ctrl] * wc * wc.transpose(0, 2, 1)
    return out


@dataclass(frozen=True, eq=False)
class BlockFit:
    """The adjusted block.

    transforms : per photo, undistorted pixels -> facade metres, with its (8, 8) covariance
    XY : (K, 2) adjusted facade metres of every point (obs.point_ids)
    residual_px : (M, 2) pixel residuals computed - observed of every pixel row (NaN: none)
    active : (M,) bool rows in the final fit (False: rejected tie rows)
    redundancy_px : (M,) local redundancy of each row (0 when rejected)
    control_residual_m : (Kc, 2) adjusted - surveyed of the control points (obs.is_control order)
    control_loo_m : (Kc, 2) leave-one-out residual of each control point's coordinates: where the
        block puts it without its surveyed X, Y minus the surveyed X, Y (NaN when nothing else fixes it)
    loo_px : (M, 2) leave-one-out residual of each pixel row in the final fit (tie and control
        observations): the deleted residual Q_vv^-1 v, where the block without that row puts the
        point in the photo minus where it was measured (NaN: rejected rows, or nothing else fixes it)
    sigma0 : a-posteriori sigma0 (unitless: 1 = as the stated precisions); redundancy : r
    tie_sigma_px : the estimated tie sigma; snooping : the test over active rows then control
        coordinate pairs; rejected_stat : (M,) F of the rejected rows (NaN for active ones)
    """

    obs: Observations
    transforms: list[ProjectiveTransform]
    XY: np.ndarray
    residual_px: np.ndarray
    active: np.ndarray
    redundancy_px: np.ndarray
    control_residual_m: np.ndarray
    control_loo_m: np.ndarray
    loo_px: np.ndarray
    sigma0: float | None
    redundancy: int
    n_observations: int
    n_unknowns: int
    tie_sigma_px: float
    snooping: SnoopingTest | None
    rejected_stat: np.ndarray
    iterations: int
    Spp: np.ndarray
    frames: _Frames

    def flagged_rows(self) -> np.ndarray:
        """(M,) bool: pixel rows flagged by data snooping (active) or failing it as added observations (rejected)."""
        out = np.zeros(len(self.active), bool)
        if self.snooping is None:
            return out
        act = np.flatnonzero(self.active)
        out[act] = self.snooping.flagged[: len(act)]
        crit = self.snooping.critical_value
        out |= np.nan_to_num(self.rejected_stat, nan=-1.0) > crit
        return out


def _solve(prob: _Problem, x0: np.ndarray, loss: str):
    res = least_squares(
        prob.residuals,
        x0,
        jac=prob.jacobian,
        loss=loss,
        f_scale=ROBUST_SCALE,
        method="trf",
        tr_solver="lsmr",
        x_scale="jac",
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=200,
    )
    return res.x, int(res.nfev)


def _gauss_newton(prob: _Problem, x: np.ndarray, rounds: int = 8) -> np.ndarray:
    """Plain Gauss-Newton steps through the Schur complement's exact normal equations (the
    LSMR trust region stops short of the last digits the statistics need)."""
    for _ in range(rounds):
        J = prob.jacobian(x)
        r = prob.residuals(x)
        N = (J.T @ J).tocsc()
        g = J.T @ r
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", MatrixRankWarning)
                dx = spsolve(N, -g)
        except (RuntimeError, MatrixRankWarning):
            break
        if not np.isfinite(dx).all():
            break
        x = x + dx
        if np.linalg.norm(dx) < 1e-12 * (1 + np.linalg.norm(x)):
            break
    return x


def subset(obs: Observations, rows: np.ndarray, points: np.ndarray) -> Observations:
    """The observations of the pixel ``rows`` (M,) bool whose point is kept by ``points`` (K,)
    bool, the points renumbered in order."""
    new = np.cumsum(points) - 1
    keep = rows & points[obs.point]
    return Observations(
        obs.photo[keep],
        new[obs.point[keep]],
        obs.uu[keep],
        obs.sigma_px[keep],
        obs.kind[keep],
        [i for i, k in zip(obs.point_ids, points) if k],
        obs.control_XY[points],
        obs.sigma_m[points],
    )


def _rejected_rows(obs: Observations, prob: _Problem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows (M,) bool, points (K,) bool): the tie rows whose |v| exceeds REJECT_SIGMA robust
    sigma after the robust solve, and the points kept (a tie left with fewer than two rows goes)."""
    r = prob.residuals(x)[: 2 * len(prob.rows)].reshape(-1, 2)
    norm = np.hypot(r[:, 0], r[:, 1])
    tie = obs.kind == "tie"
    # sigma per coordinate from the median of |v| (Rayleigh: median = sigma sqrt(2 ln 2))
    robust = float(np.median(norm[tie])) / np.sqrt(2.0 * np.log(2.0)) if tie.any() else 1.0
    bad = tie & (norm > REJECT_SIGMA * max(robust, 1e-9))
    count = np.bincount(obs.point[~bad], minlength=len(obs.point_ids))
    points = obs.is_control | (count >= 2)
    return bad | ~points[obs.point], points


def adjust_block(
    photos: list[BlockPhoto], obs: Observations, transforms: list[ProjectiveTransform], alpha: float = 0.001
) -> BlockFit:
    """Adjust the block (module docstring) from the first estimates ``transforms`` (one per photo)."""
    P = len(photos)
    frames = frames_of(photos, obs)
    x_all = start_vector(obs, frames, transforms)
    prob = _Problem(obs, frames, P, np.ones(len(obs.photo), bool), TIE_SIGMA_PX)
    x_all, nfev = _solve(prob, x_all, "cauchy")
    bad, points = _rejected_rows(obs, prob, x_all)
    fin = subset(obs, ~bad, points)
    h, XYn = x_all[: 8 * P], x_all[8 * P :].reshape(-1, 2)
    x = np.concatenate([h, XYn[points].ravel()])
    tie_sigma = TIE_SIGMA_PX
    for _ in range(VCE_ROUNDS + 1):
        prob = _Problem(fin, frames, P, np.ones(len(fin.photo), bool), tie_sigma)
        x = _gauss_newton(prob, x)
        Spp, Cpx, Cxx = cofactors(prob.jacobian(x), P, len(fin.point_ids))
        Q = observation_cofactors(prob, x, Spp, Cpx, Cxx)
        rn = 2.0 - np.einsum("nii->n", Q[: len(fin.photo)])
        vt = prob.residuals(x)[: 2 * len(fin.photo)].reshape(-1, 2)
        tie = fin.kind == "tie"
        r_tie = rn[tie].sum()
        if not tie.any() or r_tie <= 0:
            break
        factor = float(np.sqrt((vt[tie] ** 2).sum() / r_tie))
        if abs(factor - 1.0) < 0.01:
            break
        tie_sigma *= factor
    XYn[points] = x[8 * P :].reshape(-1, 2)
    x_all = np.concatenate([x[: 8 * P], XYn.ravel()])
    cof = (Spp, Cpx, Cxx, Q)
    return _statistics(photos, obs, fin, frames, prob, x, x_all, ~bad, points, cof, tie_sigma, nfev, alpha)


def _statistics(photos, obs, fin, frames, prob, x, x_all, active, points, cof, tie_sigma, nfev, alpha) -> BlockFit:
    """The :class:`BlockFit` of the final plain iteration (``fin``: its observations, a subset of ``obs``)."""
    Spp, Cpx, Cxx, Q = cof
    P, K = len(photos), len(fin.point_ids)
    v = prob.residuals(x)
    n_obs, n_unk = len(v), 8 * P + 2 * K
    r = n_obs - n_unk
    omega = float(v @ v)
    s0sq = omega / r if r > 0 else None
    vb = v.reshape(-1, 2)
    Qvv = np.eye(2)[None] - Q
    snoop = None
    if r >= 3:
        ok = np.linalg.det(Qvv) > 1e-10
        Qi = np.linalg.inv(np.where(ok[:, None, None], Qvv, np.eye(2)))
        omega_i = np.where(ok, omega - np.einsum("ni,nij,nj->n", vb, Qi, vb), np.nan)
        snoop = data_snooping(omega, omega_i, r, len(vb), alpha)
    h, XYn = x_all[: 8 * P].reshape(P, 8), x_all[8 * P :].reshape(-1, 2)
    XY = (XYn - frames.Tf[:2, 2]) / frames.Tf[0, 0]
    cov_scale = s0sq or 0.0
    transforms = [
        _photo_transform(h[j], frames, j, Spp[8 * j : 8 * j + 8, 8 * j : 8 * j + 8] * cov_scale) for j in range(P)
    ]
    # pixel residuals of every row, in the final fit or not, through the adjusted photos
    pred = _Problem(obs, frames, P, np.ones(len(obs.photo), bool), tie_sigma).parts(x_all)[0]
    Tp = frames.Tp[obs.photo]
    uu_pred = np.column_stack([(pred[:, 0] - Tp[:, 0, 2]) / Tp[:, 0, 0], (pred[:, 1] - Tp[:, 1, 2]) / Tp[:, 1, 1]])
    rows = np.flatnonzero(active)
    red = np.zeros(len(obs.photo))
    red[rows] = np.einsum("nii->n", Qvv[: len(rows)])
    rej = np.full(len(obs.photo), np.nan)
    late = ~active & points[obs.point]  # rejected rows whose point is in the final fit
    if s0sq and late.any():
        sub = subset(obs, late, points)
        sp_ = _Problem(sub, frames, P, np.ones(len(sub.photo), bool), tie_sigma)
        Qr = observation_cofactors(sp_, x, Spp, Cpx, Cxx)[: len(sub.photo)]
        vr = sp_.residuals(x)[: 2 * len(sub.photo)].reshape(-1, 2)
        rej[late] = np.einsum("ni,nij,nj->n", vr, np.linalg.inv(np.eye(2)[None] + Qr), vr) / 2.0 / s0sq
    if s0sq:
        for k in np.flatnonzero(~points):  # ties whose every row was rejected: tested as a whole
            rows_k = np.flatnonzero(obs.point == k)
            seen = [(int(obs.photo[i]), obs.uu[i], tie_sigma) for i in rows_k]
            xy, omega_k = intersect(transforms, seen)
            XY[k] = xy
            rej[rows_k] = omega_k / max(2 * len(rows_k) - 2, 1) / s0sq
    return BlockFit(
        obs=obs,
        transforms=transforms,
        XY=XY,
        residual_px=uu_pred - obs.uu,
        active=active,
        redundancy_px=red,
        control_residual_m=XY[obs.is_control] - obs.control_XY[obs.is_control],
        control_loo_m=_control_loo(Qvv[len(fin.photo) :], vb[len(fin.photo) :], fin.sigma_m[fin.is_control]),
        loo_px=_rows_loo(
            Qvv[: len(fin.photo)],
            vb[: len(fin.photo)],
            np.where(fin.kind == "tie", tie_sigma, fin.sigma_px),  # the sigma each row was whitened by
            rows,
            len(obs.photo),
        ),
        sigma0=None if s0sq is None else float(np.sqrt(s0sq)),
        redundancy=int(r),
        n_observations=int(n_obs),
        n_unknowns=int(n_unk),
        tie_sigma_px=float(tie_sigma),
        snooping=snoop,
        rejected_stat=rej,
        iterations=nfev,
        Spp=Spp * cov_scale,
        frames=frames,
    )


def _control_loo(Qvv: np.ndarray, v: np.ndarray, sigma_m: np.ndarray) -> np.ndarray:
    """(Kc, 2) metres: the deleted residuals Q_vv^-1 v of the control coordinate pairs (whitened
    Qvv (Kc, 2, 2) and v (Kc, 2)) scaled back by their sigma_m (Kc,); exact for the linearised model."""
    ok = np.linalg.det(Qvv) > 1e-10
    Qi = np.linalg.inv(np.where(ok[:, None, None], Qvv, np.eye(2)))
    loo = np.einsum("nij,nj->ni", Qi, v) * sigma_m[:, None]
    return np.where(ok[:, None], loo, np.nan)


def _rows_loo(Qvv: np.ndarray, v: np.ndarray, sigma_px: np.ndarray, rows: np.ndarray, m: int) -> np.ndarray:
    """(m, 2) pixels: the deleted residuals of the pixel rows in the final fit (whitened Qvv
    (R, 2, 2) and v (R, 2) of those rows, the sigma_px (R,) they were whitened by, their indices ``rows`` among the m
    rows of the block), NaN elsewhere and where nothing else fixes the row (a singular block)."""
    out = np.full((m, 2), np.nan)
    out[rows] = _control_loo(Qvv, v, sigma_px)
    return out


def _h_to_params(h: np.ndarray, frames: _Frames, j: int) -> np.ndarray:
    """a1..a8 of the photo-plane (undistorted px -> metres) of normalised parameters h (8,)."""
    Gn = np.append(h, 1.0).reshape(3, 3)
    Hm = np.linalg.inv(frames.Tf) @ np.linalg.inv(Gn) @ frames.Tp[j]
    return (Hm / Hm[2, 2]).ravel()[:8]


def _photo_transform(h: np.ndarray, frames: _Frames, j: int, cov_h: np.ndarray) -> ProjectiveTransform:
    """The photo's ProjectiveTransform with the covariance of a1..a8 propagated from that of h."""
    a0 = _h_to_params(h, frames, j)
    Jac = np.empty((8, 8))
    for i in range(8):
        step = 1e-7 * max(1.0, abs(h[i]))
        hp, hm = h.copy(), h.copy()
        hp[i] += step
        hm[i] -= step
        Jac[:, i] = (_h_to_params(hp, frames, j) - _h_to_params(hm, frames, j)) / (2 * step)
    cov = Jac @ cov_h @ Jac.T if np.any(cov_h) else None
    return ProjectiveTransform(np.append(a0, 1.0).reshape(3, 3), covariance=cov)
