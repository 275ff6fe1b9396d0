"""The report sections of a photo block: ``block`` (the adjustment: datum, sigma0, redundancy,
per photo, control and check points) and ``tie_points`` (count, per pair, residual RMS in pixels
and metres, the rejected pairs and why, the observations data snooping flags), plus the
per-photo records the spine's report and writers take (:class:`rectify.results.PointResult`)."""

from __future__ import annotations

import numpy as np

from rectify.block.overlap import MIN_CONTROL, SHIFT_TOL_PX
from rectify.block.solve import BlockSolution
from rectify.results import PointResult

#: The datum rule as the report states it.
DATUM_RULE = (
    f"at least {MIN_CONTROL} distinct control points, no three on a line, in every group of photos "
    "joined by ties; each photo's projective transform is then fixed through the ties"
)
#: Most flagged observations listed in the report (the largest test statistics first).
FLAGGED_SHOWN = 50


def _scale_m_per_px(fit, rows: np.ndarray) -> np.ndarray:
    """(n,) local metres per pixel sqrt|det dXY/duv| of each row's photo at its pixel."""
    out = np.empty(len(rows))
    for j in np.unique(fit.obs.photo[rows]):
        sel = fit.obs.photo[rows] == j
        J = fit.transforms[j].jacobian_points(fit.obs.uu[rows[sel]])
        out[sel] = np.sqrt(np.abs(np.linalg.det(J)))
    return out


def _rms(v: np.ndarray) -> float | None:
    """RMS per coordinate of (n, 2) residuals, None for none."""
    return float(np.sqrt(np.mean(v**2))) if len(v) else None


def _statistic(fit) -> np.ndarray:
    """(M,) the data-snooping F of every pixel row (active: in the fit; rejected: as added)."""
    out = np.array(fit.rejected_stat, float)
    if fit.snooping is not None:
        act = np.flatnonzero(fit.active)
        out[act] = fit.snooping.statistic[: len(act)]
    return out


def tie_points_section(sol: BlockSolution) -> dict:
    """The ``tie_points`` key: count, observations, the tie sigma, RMS in pixels (per
    coordinate) and metres, per pair, rejected pairs, and the flagged tie observations."""
    fit, names = sol.fit, [p.name for p in sol.photos]
    obs = fit.obs
    tie = obs.kind == "tie"
    rows = np.flatnonzero(tie & fit.active)
    v = fit.residual_px[rows]
    vm = v * _scale_m_per_px(fit, rows)[:, None]
    stat, flagged = _statistic(fit), fit.flagged_rows()
    act = tie & fit.active
    pairs = []
    for m in sol.pairs:
        both = set(obs.point[act & (obs.photo == m.a)].tolist()) & set(obs.point[act & (obs.photo == m.b)].tolist())
        sel = np.flatnonzero(act & np.isin(obs.photo, [m.a, m.b]) & np.isin(obs.point, list(both)))
        pairs.append(
            {
                "photos": [names[m.a], names[m.b]],
                "ties": len(both),
                "matches": int(m.n_matches),
                "guided": bool(m.guided),
                "rms_px": _rms(fit.residual_px[sel]),
                "rms_m": _rms(fit.residual_px[sel] * _scale_m_per_px(fit, sel)[:, None]) if len(sel) else None,
            }
        )
    worst = [i for i in np.argsort(-np.nan_to_num(stat, nan=-1.0)) if flagged[i] and tie[i]][:FLAGGED_SHOWN]
    return {
        "count": int(len(np.unique(obs.point[rows]))),
        "observations": int(len(rows)),
        "sigma_px": fit.tie_sigma_px,
        "rms_px": _rms(v),
        "rms_m": _rms(vm),
        "rejected_observations": int(np.count_nonzero(tie & ~fit.active)),
        "loo": _tie_loo(fit, rows, names),
        "pairs": pairs,
        "rejected_pairs": list(sol.rejected),
        "shift_tolerance_px": SHIFT_TOL_PX,
        "flagged": [
            {
                "id": obs.point_ids[obs.point[i]],
                "photo": names[obs.photo[i]],
                "residual_px": [float(x) for x in fit.residual_px[i]],
                "test_statistic": float(stat[i]),
                "in_fit": bool(fit.active[i]),
            }
            for i in worst
        ],
        "method": "SIFT on a reduced decode, ratio test and cross-check, MAGSAC++ pair homographies, bucketing, "
        "union-find tracks, guided matching around the first estimate, NCC refinement at full resolution",
    }


def _tie_loo(fit, rows: np.ndarray, names: list[str]) -> dict:
    """Leave-one-out of the tie observations in the fit: the RMS of their deleted residuals
    (pixels, per coordinate), how many could be tested, and the largest ones."""
    loo = fit.loo_px[rows]
    ok = np.isfinite(loo).all(axis=1)
    norm = np.where(ok, np.hypot(loo[:, 0], loo[:, 1]), -1.0)
    order = [k for k in np.argsort(-norm) if ok[k]][:FLAGGED_SHOWN]
    obs = fit.obs
    return {
        "tested": int(ok.sum()),
        "rms_px": _rms(loo[ok]),
        "largest": [
            {
                "id": obs.point_ids[obs.point[rows[k]]],
                "photo": names[obs.photo[rows[k]]],
                "loo_px": [float(x) for x in loo[k]],
            }
            for k in order
        ],
    }


def control_results(sol: BlockSolution, j: int, verdict) -> list[PointResult]:
    """The control observations of photo j as records: residual = its adjusted transform at the
    measured pixel minus the surveyed position (metres), as for a single photo."""
    fit, p = sol.fit, sol.photos[j]
    if not p.control:
        return []
    rows = np.flatnonzero((fit.obs.photo == j) & (fit.obs.kind == "control"))
    stat, flagged = _statistic(fit), fit.flagged_rows()
    v = fit.transforms[j](p.control_uu) - p.points.XY("control")
    ctrl = [i for i, c in zip(fit.obs.point_ids, fit.obs.is_control) if c]
    loo = {pid: float(np.hypot(*d)) for pid, d in zip(ctrl, fit.control_loo_m) if np.isfinite(d).all()}
    out = []
    for c, uu, vv, row in zip(p.control, p.control_uu, v, rows):
        norm = float(np.hypot(*vv))
        out.append(
            PointResult(
                id=c.id,
                role="control",
                pixel=(c.u, c.v),
                X=c.X,
                Y=c.Y,
                residual=(float(vv[0]), float(vv[1])),
                residual_m=norm,
                verdict=verdict(norm),
                undistorted=(float(uu[0]), float(uu[1])),
                loo_residual_m=loo.get(c.id),
                outlier=bool(flagged[row]),
                tested=fit.snooping is not None,
                test_statistic=float(stat[row]) if np.isfinite(stat[row]) else None,
                redundancy_number=float(fit.redundancy_px[row]),
                sigma_px=c.sigma_px,
                sigma_m=c.sigma_m,
                photo=p.name,
            )
        )
    return out


def check_results(sol: BlockSolution, verdict) -> list[PointResult]:
    """One record per check point, located by the block from every photo that sees it."""
    first: dict = {}
    for p in sol.photos:
        for c in p.check:
            first.setdefault(c.id, (p, c))
    out = []
    for pid, e in sol.checks.items():
        p, c = first[pid]
        vv = np.asarray(e["XY"]) - np.asarray(e["surveyed"])
        norm = float(np.hypot(*vv))
        out.append(
            PointResult(
                id=pid,
                role="check",
                pixel=(c.u, c.v),
                X=c.X,
                Y=c.Y,
                residual=(float(vv[0]), float(vv[1])),
                residual_m=norm,
                verdict=verdict(norm),
                sigma_px=c.sigma_px,
                sigma_m=c.sigma_m,
                photo=p.name,
            )
        )
    return out


def block_section(sol: BlockSolution) -> dict:
    """The ``block`` key: the model, the datum rule, the adjustment's statistics, per photo
    its points and ties, the control points' adjusted coordinates and the check points located."""
    fit, names = sol.fit, [p.name for p in sol.photos]
    obs = fit.obs
    ctrl_ids = [i for i, c in zip(obs.point_ids, obs.is_control) if c]
    seen = {pid: [names[j] for j in np.unique(obs.photo[obs.point == k])] for k, pid in enumerate(obs.point_ids)}
    photos = []
    for j, p in enumerate(sol.photos):
        rows = np.flatnonzero((obs.photo == j) & fit.active)
        photos.append(
            {
                "name": p.name,
                "n_control": len(p.control),
                "n_check": len(p.check),
                "tie_observations": int(np.count_nonzero(obs.kind[rows] == "tie")),
                "rms_px": _rms(fit.residual_px[rows]),
                "reduced_by": float(sol.reduced_by[j]) if sol.reduced_by else None,
            }
        )
    checks = []
    for pid, e in sol.checks.items():
        sx, sy = (float(np.sqrt(max(d, 0.0))) for d in np.diag(e["cov"]))
        vv = np.asarray(e["XY"]) - np.asarray(e["surveyed"])
        checks.append(
            {
                "id": pid,
                "photos": e["photos"],
                "X": float(e["surveyed"][0]),
                "Y": float(e["surveyed"][1]),
                "X_located": float(e["XY"][0]),
                "Y_located": float(e["XY"][1]),
                "sigma_X_m": sx,
                "sigma_Y_m": sy,
                "residual_m": float(np.hypot(*vv)),
            }
        )
    rmse = float(np.sqrt(np.mean([c["residual_m"] ** 2 for c in checks]))) if checks else None
    return {
        "model": "per photo a projective transform of the undistorted photo onto the facade plane; "
        "tie points' facade X, Y as unknowns; control pixels and coordinates with their stated precisions",
        "datum": DATUM_RULE,
        "solver": "scipy.optimize.least_squares (trf, sparse Jacobian, Cauchy loss) for the tie blunders, "
        "then plain Gauss-Newton iterations; statistics through the Schur complement",
        "sigma0": fit.sigma0,
        "redundancy": fit.redundancy,
        "n_observations": fit.n_observations,
        "n_unknowns": fit.n_unknowns,
        "n_photos": len(sol.photos),
        "first_estimate_control_rms_px": sol.estimate.control_rms_px,
        "snooping": None
        if fit.snooping is None
        else {
            "alpha": fit.snooping.alpha,
            "critical_value": fit.snooping.critical_value,
            "dof": list(fit.snooping.dof),
        },
        "photos": photos,
        "control": [
            {
                "id": pid,
                "photos": seen[pid],
                "X": float(obs.control_XY[k, 0]),
                "Y": float(obs.control_XY[k, 1]),
                "X_adjusted": float(fit.XY[k, 0]),
                "Y_adjusted": float(fit.XY[k, 1]),
                "loo_residual_m": float(np.hypot(*d)) if np.isfinite(d).all() else None,
            }
            for k, pid, d in zip(np.flatnonzero(obs.is_control), ctrl_ids, fit.control_loo_m)
        ],
        "check": checks,
        "rmse_check_m": rmse,
    }
