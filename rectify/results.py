"""One record per point after the fit (:class:`PointResult`) and per located pixel
(:class:`LocatedPoint`): what the adjustment says of each, collected once, from the
adjustment to the writers (nothing is rejoined by id later)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rectify.camera import BrownCamera
from rectify.points import ControlPoint, PointSet
from rectify.quality import Adjustment

__all__ = ["PointResult", "LocatedPoint", "LocateRequest", "point_results", "finite_or_none"]


@dataclass(frozen=True)
class PointResult:
    """Everything known about one point after the fit, in one record from the adjustment
    to the writers (nothing is rejoined by id later).

    id : the point's id; role : "control" (in the fit), "check" (not in the fit) or
        "dropped" (a control point removed as a blunder by --drop-outliers)
    pixel : (u, v) raw photo pixels as measured; undistorted : (u, v) after removing the
        lens distortion (None when not known, e.g. read back from a report file)
    X, Y : the surveyed facade coordinates, metres
    residual : (vX, vY) metres, fitted - surveyed (a dropped point: in the fit that flagged it)
    residual_m : |v| metres, np.hypot of ``residual`` (given, not derived per record, so that
        100,000 records come from one vectorised np.hypot)
    verdict : "pass" | "fail" | "none" against the tolerance (a dropped point: its
        left-out residual)
    out_of_plane_m : distance off the fitted facade plane for 3D input, else None
    loo_residual_m : |v| with the point left out of the fit (control and dropped points;
        None when it cannot be computed)
    outlier : flagged by the blunder test; tested : the blunder test ran for this point's
        fit, and then test_statistic is its F (None when the point could not be tested)
    redundancy_number : local redundancy r_i of a control point (None for the others)
    reason : why a dropped point was removed
    sigma_px, sigma_m : the precision stated for the point (None: the default)
    photo : the mosaic photo the point belongs to (None for a single photo)
    residual_px : |v| in photo pixels, computed - observed, of the resected camera (None for
        a homography, whose observations are facade metres, and for a dropped point)
    """

    id: str
    role: str
    pixel: tuple[float, float]
    X: float
    Y: float
    residual: tuple[float, float]
    residual_m: float
    verdict: str
    undistorted: tuple[float, float] | None = None
    out_of_plane_m: float | None = None
    loo_residual_m: float | None = None
    outlier: bool = False
    tested: bool = False
    test_statistic: float | None = None
    redundancy_number: float | None = None
    reason: str | None = None
    sigma_px: float | None = None
    sigma_m: float | None = None
    photo: str | None = None
    residual_px: float | None = None


@dataclass(frozen=True)
class LocatedPoint:
    """A photo pixel mapped to the facade (``--locate``): pixel (u, v) raw photo pixels;
    X, Y metres where its ray cuts the plane ``depth_m`` metres off the wall plane (+ towards
    the camera; 0: on the wall plane) and their precision sigma_X, sigma_Y from the parameter
    covariance (None without redundancy, or off the wall plane of a homography); X, Y = None
    with a ``note`` when the pixel does not see the facade."""

    id: str
    pixel: tuple[float, float]
    X: float | None
    Y: float | None
    sigma_X: float | None = None
    sigma_Y: float | None = None
    note: str | None = None
    depth_m: float = 0.0


#: A pixel to locate: (id, u, v) raw photo pixels, optionally with its depth off the wall plane
#: in metres (+ towards the camera), (id, u, v, depth_m).
LocateRequest = tuple[str, float, float] | tuple[str, float, float, float]


def finite_or_none(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _norms(v) -> list[float]:
    """|v| of each row of (N, 2) ``v``, as Python floats."""
    v = np.asarray(v, float).reshape(-1, 2)
    return np.hypot(v[:, 0], v[:, 1]).tolist()


def _finite_list(x, n: int) -> list[float | None]:
    """(n,) ``x`` as Python floats, None where not finite (all None when ``x`` is None)."""
    if x is None:
        return [None] * n
    x = np.asarray(x, float).reshape(n)
    return [v if ok else None for v, ok in zip(x.tolist(), np.isfinite(x).tolist())]


def point_results(
    points: PointSet,
    camera: BrownCamera,
    adjustment: Adjustment,
    check_ids,
    check_residuals,
    verdict,
    residual_px: dict[str, float] | None = None,
) -> tuple[PointResult, ...]:
    """The records of every control, check and dropped point, in that order.

    adjustment : the fit (its rows are the control points it kept); check_ids (M,) and
    check_residuals (M, 2) metres; verdict : callable(|v| metres) -> "pass" | "fail" | "none";
    residual_px : id -> |v| photo pixels of a resection (None: not known).
    The per-point numbers are computed as arrays first (100,000 points in a fraction of a
    second); each record then only collects its row.
    """
    adj = adjustment
    by_id = {p.id: p for p in points}
    px = residual_px or {}

    def record(p: ControlPoint, role: str, v, norm: float, judged: float, **more) -> PointResult:
        """``norm`` = |v|; ``judged``: the |v| the verdict is about (a dropped point: its LOO)."""
        return PointResult(
            id=p.id,
            role=role,
            pixel=(p.u, p.v),
            X=p.X,
            Y=p.Y,
            residual=(v[0], v[1]),
            residual_m=norm,
            verdict=verdict(judged),
            out_of_plane_m=p.out_of_plane_m,
            sigma_px=p.sigma_px,
            sigma_m=p.sigma_m,
            residual_px=px.get(p.id) if role != "dropped" else None,
            **more,
        )

    n, snoop = adj.n, adj.snooping
    loo = adj.loo_residuals
    loo_m = (
        [None] * n
        if loo is None
        else _finite_list(np.where(np.isfinite(loo).all(axis=1), np.hypot(loo[:, 0], loo[:, 1]), np.nan), n)
    )
    stat = _finite_list(None if snoop is None else snoop.statistic, n)
    flagged = set(adj.flagged_ids)
    rows = zip(
        adj.ids,
        adj.residuals.tolist(),
        _norms(adj.residuals),
        adj.src_px.tolist(),
        loo_m,
        stat,
        np.asarray(adj.redundancy_numbers, float).tolist(),
    )
    out = [
        record(
            by_id[pid],
            "control",
            v,
            norm,
            norm,
            undistorted=tuple(uu),
            loo_residual_m=lo,
            outlier=pid in flagged,
            tested=snoop is not None,
            test_statistic=st,
            redundancy_number=rn,
        )
        for pid, v, norm, uu, lo, st, rn in rows
    ]
    check_ids = list(check_ids)
    if check_ids:
        uu = camera.undistort(np.array([[by_id[i].u, by_id[i].v] for i in check_ids], float), ids=check_ids)
        k_res = np.asarray(check_residuals, float).reshape(-1, 2)
        out += [
            record(by_id[pid], "check", v, norm, norm, undistorted=tuple(u))
            for pid, v, norm, u in zip(check_ids, k_res.tolist(), _norms(k_res), uu.tolist())
        ]
    for d in adj.dropped:
        loo_norm = float(np.hypot(*d.loo_residual_m))
        vx, vy = (float(x) for x in d.residual_m)
        out.append(
            record(
                by_id[d.id],
                "dropped",
                [vx, vy],
                float(np.hypot(vx, vy)),
                loo_norm,
                loo_residual_m=loo_norm,
                reason=d.describe(),
            )
        )
    return tuple(out)
