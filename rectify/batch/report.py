"""The project report of a batch run (``project.report.json``): one row per facade, the
summary and the 3D model's outcome, from a :class:`rectify.batch.runner.ProjectRun`."""

from __future__ import annotations

from rectify import __version__
from rectify.report import created_now

__all__ = ["FACADE_STATUSES", "facade_row", "targets_found_automatically", "project_report"]

#: Statuses of a facade in a project run.
FACADE_STATUSES = ("ok", "skipped", "failed")


def facade_row(facade, result) -> dict:
    """One row of the project report: ``facade`` a rectify.batch.entries.FacadeEntry, ``result`` a
    rectify.batch.runner.FacadeResult. Lengths in metres; paths relative to OUTDIR (POSIX)."""
    r = result.report or {}  # a failed facade has no report
    g = r.get("gsd_map") or {}  # a report read back from an older run may lack these
    raster = r.get("raster") or {}
    scale = r.get("scale") or {}
    fid = facade.id
    has = set(result.files)
    link = lambda name: f"{fid}/{name}" if name in has else None  # noqa: E731
    return {
        "id": fid,
        "status": result.status,
        "error": result.error,
        "photos": len(facade.photos),
        "mosaic": facade.is_mosaic,
        "n_control": r.get("n_control"),
        "n_check": r.get("n_check"),
        "rmse_control_m": r.get("rmse_control_m"),
        "rmse_check_m": r.get("rmse_check_m"),
        "ce90_m": r.get("ce90_m"),
        "accuracy_from": r.get("accuracy_from"),
        "tolerance_m": r.get("tolerance_m"),
        "tolerance_rule": r.get("tolerance_rule"),
        "verdict": r.get("verdict"),
        "specification": (r.get("specification") or {}).get("name"),
        "gsd_m": raster.get("gsd_m"),
        "design_gsd_m": g.get("design_gsd_m", scale.get("design_gsd_m")),
        "share_meeting_design": g.get("share_meeting_design"),
        "report_json": link(f"{fid}.report.json"),
        "report_html": link(f"{fid}.report.html"),
        "raster": link(f"{fid}.tif"),
        "dxf": link(f"{fid}.dxf"),
        "files": [f"{fid}/{n}" for n in result.files],
        "warnings": len(r.get("warnings") or ()),
        "seconds": round(result.seconds, 3),
        "targets_auto": targets_found_automatically(r),
    }


def targets_found_automatically(report: dict) -> int | None:
    """How many targets of a facade's photos were measured automatically (rectify.targets),
    summed over a mosaic's photos; None when no photo had its targets measured."""
    photos = [p.get("report") or {} for p in (report.get("mosaic") or {}).get("photos", [])] or [report]
    counts = [((p.get("image") or {}).get("targets") or {}).get("automatic") for p in photos]
    found = [c for c in counts if c is not None]
    return sum(found) if found else None


def project_report(run) -> dict:
    """The project report dict of a rectify.batch.runner.ProjectRun (written as ``project.report.json``)."""
    p = run.project
    rows = [facade_row(f, r) for f, r in zip(p.facades, run.results)]
    count = lambda key, val: sum(1 for row in rows if row[key] == val)  # noqa: E731
    s = p.settings.solve
    return {
        "rectify_version": __version__,
        "created": created_now(),
        "project": {
            "name": p.settings.name,
            "file": p.path,
            "scale": s.scale,
            "tolerance": s.tolerance,
            "spec": s.spec.name,
            "graphical_error_mm": s.graphical_error_mm,
            "gsd_m": p.settings.raster.gsd_m,
        },
        "out_dir": run.out_dir,
        "summary": {
            "facades": len(rows),
            **{k: count("status", k) for k in FACADE_STATUSES},
            "pass": count("verdict", "pass"),
            "fail": count("verdict", "fail"),
            "not_verifiable": count("verdict", "not verifiable"),
        },
        "facades": rows,
        "model": run.model,
        "notes": list(p.notes),
    }
