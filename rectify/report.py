"""Every report dict, built in one place as pure functions of the results.

- :func:`solve_report` -- one solved photo (``rectify solve``; keys documented in the README);
- :func:`raster_report` -- the solve report plus its raster, GSD map and interpolation
  (``rectify image``), and :func:`with_products`, the same with the files written and
  the warnings of writing them;
- :func:`ortho_report` -- a true orthophoto (``rectify ortho``), its raster in the same
  ``raster`` section and the drawing scale in the same ``scale`` section as ``rectify image``;
- :func:`geometric_section` -- the ``geometric`` key of a rectification from lines or distances;
- :func:`mosaic_report` -- several photos of one facade (rectify.mosaic);
- :func:`block_summary` -- the solve keys of a photo block adjusted as one (rectify.block);
- :func:`developed_report` -- a developed cylinder or cone (``rectify image --surface``).

A project run's report is :mod:`rectify.batch.report`.

A point appears in a report as the dict :func:`point_entry` makes of its
:class:`~rectify.results.PointResult`; :func:`rectify.formats.report_json.point_from_entry`
reads it back (for the writers that read a report file), so the pair round-trips.
Nothing here writes a file or changes a dict it is given.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math

import numpy as np

from rectify import __version__
from rectify.formats.report_json import POINT_ROLES
from rectify.quality import residual_stats
from rectify.resample.sampling import DEFAULT_INTERPOLATION
from rectify.results import LocatedPoint, PointResult
from rectify.solution import Solution
from rectify.spatial.control3d import relief_for_solution, within_relief_allowance
from rectify.specs import Judgement, judge


def created_now() -> str:
    """The ``created`` time of a report: now, UTC, to the second (ISO 8601)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


# ---------------------------------------------------------------------------- points
def point_entry(r: PointResult) -> dict:
    """The report entry of one point; its keys depend on the role (README, "Report")."""
    vx, vy = r.residual
    entry = {
        "id": r.id,
        "x_px": r.pixel[0],
        "y_px": r.pixel[1],
        "X": r.X,
        "Y": r.Y,
        "residual_x_m": vx,
        "residual_y_m": vy,
        "residual_m": r.residual_m,
        "verdict": r.verdict,
    }
    if r.out_of_plane_m is not None:
        entry["out_of_plane_m"] = r.out_of_plane_m
    if r.residual_px is not None:  # a resection's: its observations are photo pixels
        entry["residual_px"] = r.residual_px
    if r.role == "control":
        entry["loo_residual_m"] = r.loo_residual_m
        entry["outlier"] = r.outlier
        if r.tested:
            entry["test_statistic"] = r.test_statistic
        entry["redundancy_number"] = r.redundancy_number
    elif r.role == "dropped":
        entry.update(reason=r.reason, loo_residual_m=r.loo_residual_m)
    if r.photo is not None:
        entry["photo"] = r.photo
    return entry


def located_entry(p: LocatedPoint) -> dict:
    """The report entry of a located pixel (``note`` only when it does not see the facade);
    ``depth_m``: the plane off the wall it was located on (0: the wall plane)."""
    entry = {
        "id": p.id,
        "x_px": p.pixel[0],
        "y_px": p.pixel[1],
        "X": p.X,
        "Y": p.Y,
        "sigma_X": p.sigma_X,
        "sigma_Y": p.sigma_Y,
        "depth_m": p.depth_m,
    }
    if p.note is not None:
        entry["note"] = p.note
    return entry


# ---------------------------------------------------------------------------- one photo
def camera_section(cam) -> dict:
    """The ``camera`` section of a report: name, calibrated, the Brown model, a note."""
    return {
        "name": cam.name,
        "calibrated": cam.calibrated,
        "model": cam.to_dict() if cam.calibrated else None,
        "note": (
            "distortion corrected with the Brown model"
            if cam.calibrated and cam.has_distortion
            else "calibrated camera without distortion terms"
            if cam.calibrated
            else "no camera given: no distortion correction"
        ),
    }


def _accuracy(control: list, check: list) -> dict:
    """statistics, RMSE, CE90 and NSSDA keys from (N, 2) residual lists (check points preferred)."""
    cstats = residual_stats(np.array(control, float).reshape(-1, 2))
    kstats = residual_stats(np.array(check, float).reshape(-1, 2)) if len(check) else None
    accuracy = kstats or cstats  # independent check points when there are any
    return {
        "statistics": {"control": cstats, "check": kstats},
        "rmse_control_m": cstats["rmse_r"],
        "rmse_check_m": None if kstats is None else kstats["rmse_r"],
        "accuracy_from": "check" if kstats else "control",
        "ce90_m": accuracy["ce90"],
        "nssda95_m": accuracy["nssda95"],
    }


def _scale_section(s) -> dict | None:
    den = s.denominator()
    return (
        None
        if den is None
        else {
            "denominator": den,
            "graphical_error_mm": s.graphical_error_mm,
            "graphical_error_m": s.egr_m(),
            "design_gsd_m": s.design_gsd_m(),
        }
    )


def photo_note_lines(path, notes) -> list[str]:
    """What reading a photo noticed (its header, its decoder), as lines of a report's notes."""
    return [f"photo {path}: {n}" for n in notes]


def _point_entries(sol: Solution, by_role: dict) -> dict:
    """The per-role point lists; points surveyed in 3D also say whether their distance from the
    facade plane is within the relief allowance (null when that is unknown)."""
    out = {role: [point_entry(r) for r in by_role[role]] for role in POINT_ROLES}
    if sol.points.plane is None:
        return out
    within = within_relief_allowance(sol)
    for entries in out.values():
        for e in entries:
            if "out_of_plane_m" in e and e["id"] in within:
                e["within_relief_allowance"] = within[e["id"]]
    return out


def _plane_section(points) -> dict | None:
    """The facade plane of 3D points, with the points that defined it and how they were chosen."""
    if points.plane is None:
        return None
    return {**points.plane.to_dict(), "defined_by": list(points.plane_ids), "method": points.plane_method}


_PIXELS_TO_METRES = (
    "maps undistorted photo pixels (u right, v down, centre of the top-left pixel = (0, 0)) to facade metres "
    "(X right, Y up)"
)
#: The ``homography_note`` of each ``model``.
_HOMOGRAPHY_NOTE = {
    "homography": _PIXELS_TO_METRES,
    "resection": _PIXELS_TO_METRES + " on the wall plane: the resected camera's K [r1 r2 t], inverted",
}


def solve_report(solution: Solution, relief: dict | None = None) -> dict:
    """The solve report of one photo as plain JSON-ready data (keys documented in the README).

    ``model`` says which fit every figure comes from: "homography" (the 8-parameter projective
    transform of the plane) or "resection" (the camera resected on 3D control; ``sigma0_px`` is
    then its sigma0 in pixels and ``sigma0_m`` that converted to facade metres, see
    :mod:`rectify.spatial.resection_fit`; the homography's figures are in ``resection.homography``
    for comparison).

    relief : the ``relief`` section when it is already computed (on the raster's extent, with
    the elements: :func:`raster_report`), else that of the control points' extent
    (:func:`rectify.spatial.control3d.relief_for_solution`)."""
    sol, adj, s = solution, solution.adjustment, solution.settings
    by_role = {role: sol.results_of(role) for role in POINT_ROLES}
    judged = sol.judgement
    image = {k: v for k, v in sol.image_info.items() if k != "notes"}
    photo_notes = photo_note_lines(image.get("path"), sol.image_info.get("notes", ()))
    return {
        "rectify_version": __version__,
        "created": created_now(),
        "points_file": sol.points.source,
        "frame": "raw",
        "camera": camera_section(sol.camera),
        "image": {"width": sol.image_size[0], "height": sol.image_size[1], **image},
        "model": sol.model,
        "homography": sol.transform.as_list(),
        "homography_note": _HOMOGRAPHY_NOTE[sol.model],
        "n_control": adj.n,
        "n_check": len(sol.check_ids),
        "redundancy": adj.redundancy,
        "sigma0_m": adj.sigma0_m,
        "sigma0_px": None if sol.resection is None else sol.resection.sigma0_px,
        **_point_entries(sol, by_role),
        **_accuracy([r.residual for r in by_role["control"]], [r.residual for r in by_role["check"]]),
        "scale": _scale_section(s),
        "gsd_m": s.reference_gsd_m(),
        "tolerance_m": sol.tolerance_m,
        "tolerance_rule": s.tolerance_text(),
        "verdict": judged.verdict,
        "specification": judged.section(s.spec_label()),
        "warnings": list(sol.warnings) + list(judged.warnings),
        "notes": list(adj.notes) + photo_notes,  # the photo's: load_inputs puts them in image_info
        "located": [located_entry(p) for p in sol.located],
        "plane": _plane_section(sol.points),
        "relief": relief_for_solution(sol) if relief is None else relief,
        "resection": sol.control3d,
    }


def geometric_section(result) -> dict:
    """The ``geometric`` key of a rectification from lines (a LineRectification: its info,
    vanishing points, line and scale residuals, Monte Carlo) or from distances (a
    DistanceSolution: its info without the covariance, plus the distance table)."""
    info = result.info
    if hasattr(result, "residuals"):  # DistanceSolution
        return dict({k: v for k, v in info.items() if k != "covariance_m2"}, distances=result.residuals)
    return info


def geometric_report(solution: Solution, result) -> dict:
    """:func:`solve_report` plus the ``geometric`` key (:func:`geometric_section`)."""
    return with_extra(solve_report(solution), {"geometric": geometric_section(result)})


def with_extra(report: dict, extra: dict | None) -> dict:
    """``report`` with the keys of ``extra`` added (a geometric rectification's details).

    With a ``geometric`` section that states its redundancy, the top-level ``redundancy`` is
    that fit's (its lines, distances and scale), not the exact homography through its
    virtual points (0 by construction), and ``redundancy_from`` says so."""
    out = dict(report, **(extra or {}))
    geo = out.get("geometric")
    if isinstance(geo, dict) and isinstance(geo.get("redundancy"), int):
        out.update(redundancy=geo["redundancy"], redundancy_from="geometric")
    return out


# ---------------------------------------------------------------------------- raster
def raster_report(solution: Solution, grid, raster, stem: str, gmap, *, relief: dict | None = None, **extra) -> dict:
    """The solve report plus ``interpolation``, ``raster`` (path, gsd_m, extent, width,
    height, files = [], ``extra``) and ``gsd_map`` (:meth:`rectify.gsd_map.GsdMap.summary`
    against the design GSD, else the output GSD).

    relief : the ``relief`` section when the caller has computed it (with the elements:
    ``rectify image``), else the one over the raster's extent (computed once)."""
    relief = relief_for_solution(solution, grid.extent) if relief is None else relief
    report = solve_report(solution, relief)
    report["interpolation"] = raster.interpolation or DEFAULT_INTERPOLATION
    report["raster"] = raster_section(grid, raster, stem, **extra)
    report["gsd_map"] = gmap.summary(solution.settings.design_gsd_m() or grid.gsd)
    report["resolution"] = resolution_verdict(report)
    return report


def raster_section(grid, raster, stem: str, **extra) -> dict:
    """The ``raster`` section of a photo-plane or a developed surface: path (``<stem>.tif``, None
    without a GeoTIFF), gsd_m, extent, width, height, files (filled as they are written) and ``extra``."""
    x0, y0, x1, y1 = grid.extent
    return {
        "path": f"{stem}.tif" if "tif" in raster.formats else None,
        "gsd_m": grid.gsd,
        "extent": [x0, y0, x1, y1],
        "width": grid.width,
        "height": grid.height,
        "files": [],
        **extra,
    }


def resolution_verdict(report: dict) -> dict | None:
    """Whether the photo resolves the drawing scale: the share of the seen facade whose GSD
    (``gsd_map``) does not reach the design GSD, as a verdict to state beside the residuals'.

    Returns None when the report has no GSD map or no design GSD (no drawing scale), else
    {"verdict": "pass" | "fail", "sufficient": bool, "share_insufficient": 0..1, "design_gsd_m",
    "max_gsd_m", "text"} (the report's ``resolution`` section, see :func:`raster_report`)
    with text e.g. "resolution insufficient for 1:50 on 100 % of the facade (GSD 5.7-12.0 mm,
    design 5.0 mm)" or "resolution sufficient for 1:50".
    """
    g = report.get("gsd_map") or {}
    share, design = g.get("share_meeting_design"), g.get("design_gsd_m")
    if share is None or design is None:
        return None
    short = max(0.0, 1.0 - float(share))
    den = (report.get("scale") or {}).get("denominator")
    target = f"1:{den:g}" if den else f"a GSD of {design * 1e3:.1f} mm"
    ok = short <= 1e-9
    if ok:
        text = f"resolution sufficient for {target}"
    else:
        pct = f"{short * 100:.0f} %" if short >= 0.005 else "under 1 %"
        text = (
            f"resolution insufficient for {target} on {pct} of the facade (GSD {g['min_m'] * 1e3:.1f}-"
            f"{g['max_m'] * 1e3:.1f} mm, design {design * 1e3:.1f} mm)"
        )
    return {
        "verdict": "pass" if ok else "fail",
        "sufficient": ok,
        "share_insufficient": short,
        "design_gsd_m": float(design),
        "max_gsd_m": g.get("max_m"),
        "text": text,
    }


def with_products(report: dict, files=(), warnings=()) -> dict:
    """A new report: ``report`` with ``files`` added to ``raster.files`` and ``warnings``
    to its warnings (``report`` itself is not changed)."""
    out = dict(report, warnings=list(report["warnings"]) + list(warnings))
    out["raster"] = dict(report["raster"], files=list(report["raster"]["files"]) + list(files))
    return out


# ---------------------------------------------------------------------------- true orthophoto
#: How the facade frame of a true orthophoto is stated in its report.
ORTHO_PLANE_NOTE = (
    "facade frame in the survey system (E, N, H): X = x_axis, Y = y_axis, depth along normal "
    "(towards the viewer); the orthophoto looks along -normal"
)


def ortho_report(settings, plane, grid, ortho, stem: str, *, resection=None, surface=(), notes=()) -> dict:
    """The report of a true orthophoto (``rectify ortho``), without its files.

    settings : rectify.ortho.settings.OrthoSettings; plane : the facade frame (FacadePlane);
    grid : its OutputGrid; ortho : the rectify.ortho.mesh.OrthoRaster (image, valid, depth
    (h, w) metres off the plane, NaN where no data, stats); stem : the files' stem
    (``raster.path`` = ``<stem>.tif``); resection : the photo's resection section or None;
    surface : per control point {id, off_surface_m}; notes : sentences.

    ``raster`` {path, gsd_m, extent [X0, Y0, X1, Y1] m, width, height, files = []} and
    ``scale`` (None without a drawing scale) as :func:`raster_report` makes them;
    ``warnings`` empty, for :func:`with_products`.
    """
    d = ortho.depth[np.isfinite(ortho.depth)]
    x0, y0, x1, y1 = grid.extent
    return {
        "rectify_version": __version__,
        "created": created_now(),
        "kind": "true orthophoto",
        "source": {"mesh": settings.mesh, "cloud": settings.cloud, "photo": settings.photo, "points": settings.points},
        "plane": plane.to_dict(),
        "plane_note": ORTHO_PLANE_NOTE,
        "raster": {
            "path": f"{stem}.tif" if "tif" in settings.raster.formats else None,
            "gsd_m": grid.gsd,
            "extent": [x0, y0, x1, y1],
            "width": grid.width,
            "height": grid.height,
            "files": [],
        },
        "scale": _scale_section(settings.solve),
        "coverage": {"valid_fraction": float(ortho.valid.mean()), **ortho.stats},
        "depth_range_m": None if not len(d) else [float(d.min()), float(d.max())],
        "resection": resection,
        "control_surface": list(surface),
        "notes": list(notes),
        "warnings": [],
    }


# ---------------------------------------------------------------------------- mosaic
def _pooled_sigma0(reports) -> float | None:
    pooled = [(r["redundancy"], r["sigma0_m"]) for r in reports if r["sigma0_m"] is not None and r["redundancy"] > 0]
    return float(math.sqrt(sum(n * s * s for n, s in pooled) / sum(n for n, _ in pooled))) if pooled else None


def combined_report(base: dict, names, solutions) -> tuple[dict, list[dict]]:
    """The solve keys over several photos of one facade: (report, each photo's solve report).

    base : the raster report of the photo with the largest share; names : the photos'
    names, which tag their points (``photo``). Points, counts and redundancy are summed,
    sigma0 pooled, the statistics taken over all residuals; the verdict is the specification
    judged over the points of all photos (:func:`pooled_judgement`; the default: "fail" if any
    photo fails); warnings and notes are prefixed by the photo.
    """
    reports = [solve_report(sol) for sol in solutions]
    tagged = {
        role: [dataclasses.replace(r, photo=name) for name, sol in zip(names, solutions) for r in sol.results_of(role)]
        for role in POINT_ROLES
    }
    rep = dict(base)
    for role in POINT_ROLES:
        rep[role] = [point_entry(r) for r in tagged[role]]
    rep["located"] = [dict(e, photo=name) for name, r in zip(names, reports) for e in r["located"]]
    rep["n_control"] = sum(r["n_control"] for r in reports)
    rep["n_check"] = sum(r["n_check"] for r in reports)
    rep["redundancy"] = sum(r["redundancy"] for r in reports)
    rep["sigma0_m"] = _pooled_sigma0(reports)
    rep.update(_accuracy([r.residual for r in tagged["control"]], [r.residual for r in tagged["check"]]))
    pooled = pooled_judgement(solutions)
    rep["verdict"] = pooled.verdict
    rep["specification"] = pooled.section(solutions[0].settings.spec_label())
    # each photo's own warnings; the specification's are the facade's, judged over all photos
    rep["warnings"] = [f"{name}: {w}" for name, sol in zip(names, solutions) for w in sol.warnings]
    rep["warnings"] += list(pooled.warnings)
    rep["notes"] = [f"{name}: {n}" for name, r in zip(names, reports) for n in r["notes"]]
    return rep, reports


def pooled_judgement(solutions) -> Judgement:
    """Several photos of one facade judged as one delivery: the specification over the residuals
    of all their points (the default: "fail" when any point of any photo is over tolerance)."""
    first = solutions[0]
    inputs = [sol.judge_inputs() for sol in solutions]
    merged = {key: [x for one in inputs for x in one[key]] for key in inputs[0]}
    return judge(first.settings.spec, first.tolerance_m, **merged)


def mosaic_section(
    photos: list[dict],
    reports,
    *,
    primary: str,
    blend: str,
    seam_px: int,
    contribution_png: str,
    shared: list[dict],
    tolerance_m: float,
    tolerance_rule: str,
) -> dict:
    """The ``mosaic`` key. photos : per photo {name, image, colour, share, reduced_by};
    reports : each photo's solve report; shared : :func:`rectify.mosaic.shared_points` entries."""
    return {
        "photos": [
            dict(
                name=p["name"],
                image=p["image"],
                points_file=r["points_file"],
                colour=p["colour"],
                share=p["share"],
                n_control=r["n_control"],
                n_check=r["n_check"],
                rmse_control_m=r["rmse_control_m"],
                rmse_check_m=r["rmse_check_m"],
                verdict=r["verdict"],
                reduced_by=p["reduced_by"],
                report=r,
            )
            for p, r in zip(photos, reports)
        ],
        "primary": primary,
        "blend": blend,
        "seam_px": seam_px,
        "contribution_png": contribution_png,
        "shared_points": shared,
        "shared_rms_m": float(np.sqrt(np.mean([e["d_m"] ** 2 for e in shared]))) if shared else None,
        "shared_tolerance_m": float(tolerance_m),
        "shared_tolerance_rule": tolerance_rule,
    }


# ---------------------------------------------------------------------------- block
def block_summary(
    base: dict,
    control: list[PointResult],
    check: list[PointResult],
    *,
    n_control: int,
    redundancy: int,
    sigma0_m: float | None,
    tolerance_m: float | None,
    warnings: list[str],
    notes: list[str],
) -> dict:
    """The solve keys of a photo block (:mod:`rectify.block`) over ``base``, the raster report of
    its lead photo: ``control`` one entry per observation of a control point (tagged with its
    photo), ``check`` one entry per check point located by the whole block; counts, redundancy
    and sigma0 of the one adjustment; statistics, RMSE, CE90, NSSDA over these residuals; the
    verdict "fail" when any point fails the tolerance ("none" without one)."""
    rep = dict(base)
    rep["control"] = [point_entry(r) for r in control]
    rep["check"] = [point_entry(r) for r in check]
    rep["dropped"], rep["located"] = [], []
    rep["n_control"], rep["n_check"] = int(n_control), len(check)
    rep["redundancy"], rep["sigma0_m"] = int(redundancy), sigma0_m
    rep.update(_accuracy([r.residual for r in control], [r.residual for r in check]))
    verdicts = {r.verdict for r in control + check}
    rep["verdict"] = "none" if tolerance_m is None else "fail" if "fail" in verdicts else "pass"
    rep["warnings"], rep["notes"] = list(warnings), list(notes)
    return rep


# ---------------------------------------------------------------------------- developed surface
def developed_report(dev, settings, grid, raster, stem: str, gmap, image_size, image_info, arc: dict) -> dict:
    """The report of a developed cylinder or cone (``rectify image --surface``): the keys of
    :func:`raster_report` that apply (points in the developed frame, statistics, verdict,
    raster, GSD map, resolution) plus ``surface`` (the fit, the zero line, the developed arc)
    and ``resection``; ``homography`` is null (the mapping is not projective).

    dev : rectify.spatial.development.Development; settings : SolveSettings;
    arc : the developed arc (``arc_deg``, ``arc_m``, ``max_incidence_deg``)."""
    by_role = {role: dev.results_of(role) for role in POINT_ROLES}
    rule = settings.tolerance_rule()
    image = {k: v for k, v in image_info.items() if k != "notes"}
    res = dev.resection
    fit = dev.fit.to_dict()
    surface = dict(fit, zero=dev.zero, developed=arc, frame_note=_DEVELOPED_NOTE[dev.fit.kind])
    report = {
        "rectify_version": __version__,
        "created": created_now(),
        "points_file": None,
        "frame": "raw",
        "camera": camera_section(dev.camera),
        "image": {"width": image_size[0], "height": image_size[1], **image},
        "homography": None,
        "n_control": len(by_role["control"]),
        "n_check": len(by_role["check"]),
        "redundancy": dev.fit.redundancy,  # of the surface fit, whose sigma0 this is
        "sigma0_m": dev.fit.sigma0_m,
        **{role: [point_entry(r) for r in by_role[role]] for role in POINT_ROLES},
        **_accuracy(
            [r.residual for r in by_role["control"] if np.isfinite(r.residual_m)],
            [r.residual for r in by_role["check"] if np.isfinite(r.residual_m)],
        ),
        "scale": _scale_section(settings),
        "gsd_m": settings.reference_gsd_m(),
        "tolerance_m": dev.tolerance_m,
        "tolerance_rule": rule.describe(settings.egr_m(), settings.reference_gsd_m())
        if dev.tolerance_m is not None
        else rule.describe(),
        "verdict": dev.verdict,
        "warnings": list(dev.warnings),
        "notes": photo_note_lines(image.get("path"), image_info.get("notes", ())),
        "located": [],
        "plane": None,
        "surface": surface,
        "resection": dict(res.to_dict(), frame=dev.frame.to_dict()),
        "interpolation": raster.interpolation or DEFAULT_INTERPOLATION,
    }
    report["raster"] = raster_section(grid, raster, stem)
    report["gsd_map"] = gmap.summary(settings.design_gsd_m() or grid.gsd)
    report["resolution"] = resolution_verdict(report)
    return report


_DEVELOPED_NOTE = {
    "cylinder": "developed frame: X = radius x angle (metres along the arc from the zero line, to the "
    "right as seen from outside), Y = height along the axis (H of the axis point + distance along it)",
    "cone": "developed frame: the cone's sector, apex at (0, H of the apex); X to the right as seen "
    "from outside, Y = metres along the generator on the zero line",
}
