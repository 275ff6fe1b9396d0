"""The registration of a new photo to a plan: the weighted least-squares projective transform
from the new photo's undistorted pixels to the plan's facade metres, fitted to tie points,
with the statistics of a control-point solve.

1. Gross mismatches go first: a MAGSAC homography (OpenCV ``USAC_MAGSAC``) with a threshold
   of :data:`GROSS_PX` plan pixels keeps the ties one plane explains.
2. The weighted least-squares fit of :func:`rectify.quality.adjust` (Hartley DLT +
   Levenberg-Marquardt, sigma0 for a tie of mean weight, redundancy, residual cofactors; the
   ties' weights say how precisely each was measured) with data snooping: the flagged ties are removed and
   the fit repeated until none is flagged (:func:`_snoop`). A removed tie is not averaged in:
   it is where the facade may have changed, and the report lists it as a candidate for change.
3. The statistics decide whether the photo shows the plan's facade at all: at least
   :data:`MIN_TIES` stable ties spread over at least :data:`MIN_SPREAD` of the overlap and a
   sigma0 of at most :data:`MAX_SIGMA0_PX` plan pixels; otherwise :class:`RegistrationError`.
4. The predicted sigma map (:func:`sigma_map`): the parameter covariance propagated to the
   facade position of every node of a coarse grid over the plan, and check points measured
   again in the field (:func:`check_points`), which took no part in the fit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from affine import Affine

from rectify.errors import DegenerateError, RectifyError
from rectify.grid import OutputGrid
from rectify.homography import ProjectiveTransform
from rectify.quality import Adjustment, adjust, residual_stats

__all__ = [
    "Ties",
    "Registration",
    "RegistrationError",
    "SigmaMap",
    "fit_registration",
    "sigma_map",
    "check_points",
    "MIN_TIES",
    "MAX_SIGMA0_PX",
    "GROSS_PX",
]

#: Fewest stable ties a registration accepts (the block matcher's pair minimum).
MIN_TIES = 12
#: Largest sigma0 of the tie residuals, in plan pixels: a sub-pixel matcher on the plan's own
#: facade stays well below it; ties on another facade scatter far beyond.
MAX_SIGMA0_PX = 1.5
#: The MAGSAC threshold for gross mismatches, plan pixels.
GROSS_PX = 4.0
#: Smallest share of the overlap the stable ties' convex hull must cover.
MIN_SPREAD = 0.05
#: Coarse cell of the predicted sigma map, plan pixels.
SIGMA_STEP_PX = 16


class RegistrationError(RectifyError, ValueError):
    """The new photo cannot be registered to the plan (too few ties, a fit that fails its statistics)."""


@dataclass(frozen=True, eq=False)
class Ties:
    """Tie points between the new photo and the plan.

    new_px : (N, 2) raw pixels of the new photo; new_uv : (N, 2) the same undistorted;
    plan_xy : (N, 2) facade metres on the plan; ids : N names; n_matches : descriptor matches
    before the geometric filter; source : how they were found ("sift", "given"); weights :
    (N,) relative weights 1/sigma^2 of the ties' facade positions, or None for equal weights.
    """

    new_px: np.ndarray
    new_uv: np.ndarray
    plan_xy: np.ndarray
    ids: tuple[str, ...] = ()
    n_matches: int = 0
    source: str = "given"
    weights: np.ndarray | None = None

    def __post_init__(self):
        n = len(self.new_uv)
        if not self.ids:
            object.__setattr__(self, "ids", tuple(f"t{i + 1}" for i in range(n)))
        if not (len(self.new_px) == len(self.plan_xy) == len(self.ids) == n):
            raise ValueError("Ties: new_px, new_uv, plan_xy and ids must have one row per tie")
        if self.weights is not None and np.shape(self.weights) != (n,):
            raise ValueError("Ties: weights must have one value per tie")

    def __len__(self) -> int:
        return len(self.new_uv)


@dataclass(frozen=True, eq=False)
class SigmaMap:
    """The predicted precision of the registered position on a coarse grid over the plan.

    values : (h', w') metres, the semi-major axis of the 1-sigma error ellipse of a facade
    position from the transform's parameter covariance; NaN where the new photo does not see.
    transform : Affine of the coarse cell corners; step_px : plan pixels per cell side.
    """

    values: np.ndarray
    transform: Affine
    step_px: int

    def summary(self, gsd: float) -> dict:
        v = self.values[np.isfinite(self.values)]
        if not v.size:
            return {"median_m": None, "max_m": None, "median_gsd": None, "max_gsd": None}
        med, mx = float(np.median(v)), float(v.max())
        return {"median_m": med, "max_m": mx, "median_gsd": med / gsd, "max_gsd": mx / gsd}

    def full(self, grid: OutputGrid) -> np.ndarray:
        """(H, W) float32 on the plan's grid (bilinear between the cells, NaN where unseen)."""
        v = self.values.astype(np.float32)
        seen = np.isfinite(v).astype(np.float32)
        big = cv2.resize(np.nan_to_num(v), (grid.width, grid.height), interpolation=cv2.INTER_LINEAR)
        ok = cv2.resize(seen, (grid.width, grid.height), interpolation=cv2.INTER_NEAREST) > 0.5
        return np.where(ok, big, np.nan).astype(np.float32)


@dataclass(frozen=True, eq=False)
class Registration:
    """A fitted registration.

    transform : undistorted new-photo pixels -> plan facade metres; adjustment : the
    :class:`rectify.quality.Adjustment` of the stable ties; ties : all ties; stable : (N,) bool,
    the ties of the final fit; gross : (N,) bool, removed by MAGSAC; snooped : ids removed by
    data snooping, in order; sigma : :class:`SigmaMap`; gsd : the plan's GSD, metres;
    duplicate : (N,) bool, a tie at the position of an earlier one (not used, not a candidate).
    """

    transform: ProjectiveTransform
    adjustment: Adjustment
    ties: Ties
    stable: np.ndarray
    gross: np.ndarray
    snooped: tuple[str, ...]
    sigma: SigmaMap
    gsd: float
    duplicate: np.ndarray
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def sigma0_px(self) -> float | None:
        s = self.adjustment.sigma0_m
        return None if s is None else s / self.gsd

    @property
    def rms_px(self) -> float:
        v = self.adjustment.residuals
        return float(np.sqrt(np.mean(np.sum(v * v, axis=1)))) / self.gsd

    @property
    def candidates(self) -> np.ndarray:
        """Indices of the ties the fit rejected (candidates for change)."""
        return np.flatnonzero(~self.stable & ~self.duplicate)


def _unique(ties: Ties) -> np.ndarray:
    """(N,) bool: the first of ties at the same new-photo pixel (to 0.01 px) or plan position."""
    keep = np.ones(len(ties), bool)
    for pts, scale in ((ties.new_uv, 100.0), (ties.plan_xy, 1e5)):
        _, first = np.unique(np.round(pts * scale).astype(np.int64), axis=0, return_index=True)
        k = np.zeros(len(ties), bool)
        k[first] = True
        keep &= k
    return keep


def _gross(ties: Ties, grid: OutputGrid, use: np.ndarray) -> np.ndarray:
    """(N,) bool, True for a tie MAGSAC rejects (GROSS_PX plan pixels) among ``use``."""
    out = ~use.copy()
    idx = np.flatnonzero(use)
    if len(idx) < MIN_TIES:
        return out
    src = ties.new_uv[idx].astype(np.float64)
    dst = grid.xy_to_colrow(ties.plan_xy[idx])
    H, inl = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, GROSS_PX, maxIters=10000, confidence=0.9999)
    if H is None or inl is None:
        out[idx] = True
        return out
    out[idx[~inl.ravel().astype(bool)]] = True
    return out


def _snoop(ties: Ties, use: np.ndarray, alpha: float) -> tuple[Adjustment, np.ndarray, list[str]]:
    """The adjustment of the ties ``use`` after data snooping: flagged ties removed (the worst
    one per round, all flagged ones at once while more than 50 remain) until none is flagged."""
    use = use.copy()
    snooped: list[str] = []
    while True:
        idx = np.flatnonzero(use)
        w = None if ties.weights is None else ties.weights[idx]
        adj = adjust(ties.new_uv[idx], ties.plan_xy[idx], [ties.ids[k] for k in idx], w, alpha=alpha, loo="linear")
        s = adj.snooping
        if s is None or s.worst is None or len(idx) <= MIN_TIES:
            return adj, use, snooped
        flagged = np.flatnonzero(s.flagged) if len(idx) > 50 else np.array([s.worst])
        if len(idx) - len(flagged) < MIN_TIES:
            flagged = np.array([s.worst])
        snooped += [ties.ids[idx[k]] for k in flagged]
        use[idx[flagged]] = False


def _hull_share(xy: np.ndarray, overlap_m2: float) -> float:
    if len(xy) < 3 or overlap_m2 <= 0:
        return 0.0
    hull = cv2.convexHull(xy.astype(np.float32))
    return float(cv2.contourArea(hull)) / overlap_m2


def fit_registration(
    ties: Ties,
    grid: OutputGrid,
    *,
    alpha: float = 0.001,
    overlap_m2: float | None = None,
    photo_size: tuple[int, int] | None = None,
    camera=None,
    what: str = "the new photo",
) -> Registration:
    """The :class:`Registration` of ``ties`` on the plan's ``grid`` (module docstring).

    overlap_m2 : the area of the plan the new photo covers (default the grid's), for the
    spread test; photo_size, camera : the new photo's (width, height) and BrownCamera (None:
    no distortion), for the sigma map's seen cells. Raises :class:`RegistrationError` naming
    ``what`` when the ties do not register the photo.
    """
    gsd = grid.gsd
    if len(ties) < MIN_TIES:
        raise RegistrationError(
            f"{what}: {len(ties)} tie points with the plan, at least {MIN_TIES} are needed: it does not "
            "show the plan's facade (or too little of it)"
        )
    use = _unique(ties)
    gross = _gross(ties, grid, use) & use
    use &= ~gross
    if use.sum() < MIN_TIES:
        raise RegistrationError(
            f"{what}: only {int(use.sum())} of {len(ties)} tie points agree on one facade plane (at least "
            f"{MIN_TIES} needed): it does not show the plan's facade"
        )
    try:
        adj, stable, snooped = _snoop(ties, use, alpha)
    except DegenerateError as exc:
        raise RegistrationError(f"{what}: the tie points do not fix the transform ({exc})") from None
    _check_statistics(adj, stable, ties, grid, overlap_m2, what)
    t = adj.transform
    sig = sigma_map(t, grid, photo_size=photo_size, camera=camera)
    return Registration(t, adj, ties, stable, gross, tuple(snooped), sig, gsd, ~_unique(ties), tuple(adj.notes))


def _check_statistics(adj: Adjustment, stable, ties: Ties, grid: OutputGrid, overlap_m2, what: str) -> None:
    gsd = grid.gsd
    n = int(stable.sum())
    s0 = adj.sigma0_m
    x0, y0, x1, y1 = grid.extent
    area = overlap_m2 if overlap_m2 is not None else (x1 - x0) * (y1 - y0)
    spread = _hull_share(ties.plan_xy[stable], area)
    if n < MIN_TIES:
        raise RegistrationError(f"{what}: {n} stable tie points after the blunder test, at least {MIN_TIES} needed")
    if s0 is None or s0 / gsd > MAX_SIGMA0_PX:
        shown = "-" if s0 is None else f"{s0 / gsd:.2f}"
        raise RegistrationError(
            f"{what}: the fit to {n} tie points fails its statistics (sigma0 {shown} plan pixels, at most "
            f"{MAX_SIGMA0_PX:g} expected): it does not show the plan's facade, or not as one plane"
        )
    if spread < MIN_SPREAD:
        raise RegistrationError(
            f"{what}: the {n} stable tie points cover {100 * spread:.1f} % of the overlap with the plan (at "
            f"least {100 * MIN_SPREAD:g} % needed): too small a part of the facade to register it"
        )


def sigma_map(
    transform: ProjectiveTransform,
    grid: OutputGrid,
    *,
    step_px: int = SIGMA_STEP_PX,
    photo_size: tuple[int, int] | None = None,
    camera=None,
) -> SigmaMap:
    """The :class:`SigmaMap` of ``transform`` (with its covariance) over ``grid``: NaN at nodes
    behind the new photo's horizon or outside its frame (``photo_size``, raw pixels through
    ``camera``'s distortion when given)."""
    step = int(step_px)
    nw, nh = -(-grid.width // step), -(-grid.height // step)
    t = grid.transform
    cc = np.minimum((np.arange(nw) + 0.5) * step, grid.width - 0.5)
    rc = np.minimum((np.arange(nh) + 0.5) * step, grid.height - 0.5)
    C, R = np.meshgrid(cc, rc)
    XY = np.column_stack([(t.a * C + t.c).ravel(), (t.e * R + t.f).ravel()])
    inv = transform.inverse
    uv = inv(XY)
    seen = inv.in_front(XY)
    if photo_size is not None:
        raw = camera.distort(uv) if camera is not None and getattr(camera, "calibrated", False) else uv
        w, h = photo_size
        seen &= (raw[:, 0] >= -0.5) & (raw[:, 0] <= w - 0.5) & (raw[:, 1] >= -0.5) & (raw[:, 1] <= h - 0.5)
    values = np.full(len(XY), np.nan)
    _, cov = transform.locate(uv)
    if cov is not None:
        lam = np.linalg.eigvalsh(cov)[:, -1]
        values = np.where(seen, np.sqrt(np.clip(lam, 0.0, None)), np.nan)
    return SigmaMap(values.reshape(nh, nw), t @ Affine.scale(step), step)


def check_points(transform: ProjectiveTransform, uv, XY, ids) -> dict:
    """The check points' residuals (transform(uv) - XY, metres) as the ``check`` part of the
    registration section: one entry per point and their :func:`residual_stats`."""
    uv, XY = np.asarray(uv, float).reshape(-1, 2), np.asarray(XY, float).reshape(-1, 2)
    v = transform(uv) - XY
    points = [
        {
            "id": str(i),
            "X": float(p[0]),
            "Y": float(p[1]),
            "vX_m": float(r[0]),
            "vY_m": float(r[1]),
            "residual_m": float(np.hypot(*r)),
        }
        for i, p, r in zip(ids, XY, v)
    ]
    stats = residual_stats(v)
    return {"n": len(points), "rmse_m": stats["rmse_r"], "statistics": stats, "points": points}
