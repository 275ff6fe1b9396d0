"""The report of a registration (``rectify register``) and of a comparison (``rectify change``):
the ``registration`` and ``change`` sections and the report around them, with the same
``raster`` and ``scale`` sections as the plan's so that the writers and readers of a
photo-plane read it."""

from __future__ import annotations

import datetime as _dt

import numpy as np

from rectify import __version__
from rectify.grid import OutputGrid
from rectify.register.change import ChangeResult
from rectify.register.fit import MAX_SIGMA0_PX, MIN_TIES, Registration
from rectify.register.plan import Plan
from rectify.report import camera_section

__all__ = ["registration_section", "change_section", "registration_report", "change_report", "CANDIDATES_SHOWN"]

#: Most candidates for change listed one by one in the report (the largest residuals first).
CANDIDATES_SHOWN = 200


def _candidates(reg: Registration) -> list[dict]:
    """The ties the fit rejected, with their plan position and their residual in the final fit."""
    idx = reg.candidates
    if not len(idx):
        return []
    t = reg.ties
    v = reg.transform(t.new_uv[idx]) - t.plan_xy[idx]
    r = np.hypot(v[:, 0], v[:, 1])
    order = np.argsort(-r)[:CANDIDATES_SHOWN]
    return [
        {
            "id": t.ids[idx[k]],
            "X": float(t.plan_xy[idx[k], 0]),
            "Y": float(t.plan_xy[idx[k], 1]),
            "residual_m": float(r[k]),
            "rejected_by": "magsac" if reg.gross[idx[k]] else "data snooping",
        }
        for k in order
    ]


def registration_section(plan: Plan, reg: Registration, *, overlap: dict, check: dict | None = None) -> dict:
    """The ``registration`` section: the plan, the ties, sigma0 (m and plan pixels), the RMS of
    the tie residuals, the predicted sigma map, the check points, the overlap and the
    candidates for change."""
    adj = reg.adjustment
    n = len(reg.ties)
    stable = int(reg.stable.sum())
    return {
        "plan": plan.path,
        "plan_raster": plan.raster_path,
        "plan_camera": plan.camera_name,
        "ties": {
            "n": n,
            "stable": stable,
            "rejected_gross": int(reg.gross.sum()),
            "rejected_snooping": len(reg.snooped),
            "duplicates": int(reg.duplicate.sum()),
            "matches": int(reg.ties.n_matches),
            "source": reg.ties.source,
            "min_needed": MIN_TIES,
        },
        "redundancy": adj.redundancy,
        "sigma0_m": adj.sigma0_m,
        "sigma0_px": reg.sigma0_px,
        "sigma0_max_px": MAX_SIGMA0_PX,
        "rms_m": reg.rms_px * reg.gsd,
        "rms_px": reg.rms_px,
        "statistics": adj.stats(),
        "sigma_map": reg.sigma.summary(reg.gsd),
        "check": check,
        "rmse_check_m": None if check is None else check["rmse_m"],
        "overlap": overlap,
        "candidates_for_change": _candidates(reg),
        "transform": reg.transform.as_list(),
        "transform_note": "maps undistorted pixels of the new photo to the plan's facade metres",
        "notes": list(reg.notes),
    }


def change_section(result: ChangeResult, grid: OutputGrid) -> dict:
    """The ``change`` section: the threshold and the statistics it came from, the minimum
    area, and one entry per change polygon (area, mean difference, centroid)."""
    common_m2 = float(result.common.sum()) * grid.gsd**2
    return {
        "threshold": result.threshold,
        "difference_median": result.median,
        "difference_mad": result.mad,
        "difference_note": "colour distance (0-255 levels) outside the range of the other raster within 1 pixel, "
        "after a radiometric normalisation fitted on the stable area",
        "min_area_m2": result.min_area_m2,
        "common_area_m2": common_m2,
        "changed_area_m2": result.changed_m2,
        "changed_share": result.changed_m2 / common_m2 if common_m2 > 0 else None,
        "n": len(result.polygons),
        "polygons": [
            {
                "id": p["id"],
                "area_m2": p["area_m2"],
                "mean_difference": p["mean_difference"],
                "mean_luminance_change": p["mean_luminance_change"],
                "centroid": list(p["centroid"]),
            }
            for p in result.polygons
        ],
        "radiometry": {
            "gain_offset": result.gain.tolist(),
            "note": "per band B, G, R: a quadratic gain "
            "surface (1, x, y, x^2, xy, y^2 over the grid in [-1, 1]) and an offset",
        },
    }


def _raster(grid: OutputGrid, stem: str, tif: bool) -> dict:
    x0, y0, x1, y1 = grid.extent
    return {
        "path": f"{stem}.tif" if tif else None,
        "gsd_m": grid.gsd,
        "extent": [x0, y0, x1, y1],
        "width": grid.width,
        "height": grid.height,
        "files": [],
    }


def registration_report(
    plan: Plan,
    reg: Registration,
    change: ChangeResult,
    *,
    camera,
    image: dict,
    stem: str,
    tif: bool,
    overlap: dict,
    check: dict | None = None,
    notes=(),
) -> dict:
    """The report of ``rectify register``: the new photo's camera and image, its transform to
    the plan's frame (``homography``), the plan's ``raster`` grid and drawing ``scale``, and
    the ``registration`` and ``change`` sections."""
    sec = registration_section(plan, reg, overlap=overlap, check=check)
    return {
        "rectify_version": __version__,
        "created": _created(),
        "kind": "registration",
        "camera": camera_section(camera),
        "image": image,
        "homography": reg.transform.as_list(),
        "homography_note": "maps undistorted photo pixels (u right, v down, centre of the top-left "
        "pixel = (0, 0)) to the plan's facade metres (X right, Y up)",
        "sigma0_m": reg.adjustment.sigma0_m,
        "rmse_check_m": sec["rmse_check_m"],
        "scale": plan.report.get("scale"),
        "raster": _raster(plan.grid, stem, tif),
        "registration": sec,
        "change": change_section(change, plan.grid),
        "warnings": [],
        "notes": list(notes),
    }


def change_report(a: Plan, b: Plan, change: ChangeResult, *, stem: str) -> dict:
    """The report of ``rectify change``: the two photo-planes compared and the ``change`` section."""
    return {
        "rectify_version": __version__,
        "created": _created(),
        "kind": "change",
        "compared": {"plan": a.path, "later": b.path},
        "scale": a.report.get("scale"),
        "raster": _raster(a.grid, stem, False),
        "change": change_section(change, a.grid),
        "warnings": [],
        "notes": [],
    }


def _created() -> str:
    return _dt.datetime.now().astimezone().isoformat(timespec="seconds")
