"""The report of a mosaic: the combined solve report, the shared points' agreement between photos,
each photo's precision over the part it gave and the mosaic's source-GSD map."""

from __future__ import annotations

import numpy as np

from rectify.gsd_map import GsdMap
from rectify.mosaic.blending import SEAM_PX
from rectify.report import combined_report, mosaic_section, raster_report, with_products


def shared_points(parts, tolerance_m: float) -> tuple[list[dict], list[str]]:
    """Points with the same id (and the same X, Y) in two photos, each mapped through its
    own photo's solved transform: their facade positions should agree.

    Returns (entries, warnings). Entry: id, photos [a, b], X, Y (given), X_a, Y_a, X_b,
    Y_b (mapped), dX_m, dY_m, d_m = |(X_a, Y_a) - (X_b, Y_b)|, exceeds (d_m > tolerance_m).
    Points switched "off" are left out.
    """
    out, warn = [], []
    mapped = []
    for part in parts:
        pts = [p for p in part.solution.points if p.role != "off"]
        sol = part.solution
        uu = sol.camera.undistort(np.array([[p.u, p.v] for p in pts]).reshape(-1, 2), ids=[p.id for p in pts])
        XY = sol.transform(uu) if len(pts) else np.zeros((0, 2))
        mapped.append({p.id: (p, xy) for p, xy in zip(pts, XY)})
    for a in range(len(parts)):
        for b in range(a + 1, len(parts)):
            for pid in [k for k in mapped[a] if k in mapped[b]]:
                (pa, xa), (pb, xb) = mapped[a][pid], mapped[b][pid]
                if abs(pa.X - pb.X) > 1e-6 or abs(pa.Y - pb.Y) > 1e-6:
                    warn.append(
                        f"point {pid} has X, Y = {pa.X:.4f}, {pa.Y:.4f} in {parts[a].name} and "
                        f"{pb.X:.4f}, {pb.Y:.4f} in {parts[b].name}: not compared as a shared point; "
                        "rename one if they are different points, else correct the coordinates"
                    )
                    continue
                d = xa - xb
                out.append(
                    {
                        "id": pid,
                        "photos": [parts[a].name, parts[b].name],
                        "X": pa.X,
                        "Y": pa.Y,
                        "X_a": float(xa[0]),
                        "Y_a": float(xa[1]),
                        "X_b": float(xb[0]),
                        "Y_b": float(xb[1]),
                        "dX_m": float(d[0]),
                        "dY_m": float(d[1]),
                        "d_m": float(np.hypot(*d)),
                        "exceeds": bool(np.hypot(*d) > tolerance_m),
                    }
                )
    bad = [e for e in out if e["exceeds"]]
    if bad:
        warn.append(
            f"shared points disagree between photos by more than {tolerance_m * 1e3:.1f} mm: "
            + ", ".join(f"{e['id']} ({' / '.join(e['photos'])}: {e['d_m'] * 1e3:.1f} mm)" for e in bad)
            + "; check their marking in both photos"
        )
    return out, warn


def mosaic_report(parts, shares, lead, grid, raster, stem: str, gmap, gsd: float, blend, png_name: str) -> dict:
    """The mosaic's report before its products are written (files: the contribution map)."""
    base = raster_report(lead.solution, grid, raster, stem, gmap, reduced_by=lead.data_info["reduced_by"])
    report, reports = combined_report(base, [p.name for p in parts], [p.solution for p in parts])
    report["homography_note"] += (
        f"; the transform of photo {lead.name}, the one with the largest share of the "
        "mosaic (each photo's own is in mosaic.photos[i].report.homography)"
    )
    tol, tol_rule = lead.solution.tolerance_m, "the facade's tolerance"
    if tol is None:
        tol, tol_rule = 2.5 * gsd, "2.5 x the output GSD (no tolerance without a drawing scale)"
    shared, shared_warn = shared_points(parts, tol)
    report["warnings"] += shared_warn + [
        f"{p.name} contributes nothing to the mosaic: the other photos see its part of the facade better"
        for p, sh in zip(parts, shares)
        if sh == 0
    ]
    photos = [
        {
            "name": p.name,
            "image": p.inputs.image_info.get("path"),
            "colour": "#%02x%02x%02x" % p.colour,
            "share": sh,
            "reduced_by": p.data_info["reduced_by"],
        }
        for p, sh in zip(parts, shares)
    ]
    report["mosaic"] = mosaic_section(
        photos,
        reports,
        primary=lead.name,
        blend=blend,
        seam_px=SEAM_PX,
        contribution_png=png_name,
        shared=shared,
        tolerance_m=tol,
        tolerance_rule=tol_rule,
    )
    return with_products(report, [png_name])


def add_precision(mos: dict, parts, label, overlaps, reference: str) -> None:
    """Per photo sigma over the part it gave and its gains; the overlaps the gains came from."""
    step = parts[0].gmap.step_px
    rows = np.minimum(((np.arange(parts[0].gmap.shape[0]) + 0.5) * step).astype(int), label.shape[0] - 1)
    cols = np.minimum(((np.arange(parts[0].gmap.shape[1]) + 0.5) * step).astype(int), label.shape[1] - 1)
    cell_label = label[np.ix_(rows, cols)]
    for i, (part, entry) in enumerate(zip(parts, mos["photos"])):
        s = part.sigma[(cell_label == i) & np.isfinite(part.sigma)]
        entry["sigma_m"] = float(np.median(s)) if s.size else None
        entry["sigma_max_m"] = float(s.max()) if s.size else None
        entry["gain"] = [float(g) for g in (part.gain[::-1] if len(part.gain) == 3 else part.gain)]
    mos["exposure"] = {
        "reference": reference,
        "method": "per-photo, per-channel gains on the overlaps' means",
        "overlaps": [
            {
                "photos": [parts[o["a"]].name, parts[o["b"]].name],
                "pixels": o["pixels"],
                "ratio": o["ratio"][::-1] if len(o["ratio"]) == 3 else o["ratio"],
            }
            for o in overlaps
        ],
    }


def mosaic_gsd_map(parts, label, grid):
    """GsdMap of the mosaic: per coarse cell, the GSD of the photo whose label holds its centre."""
    g0 = parts[0].gmap
    rows = np.minimum(((np.arange(g0.shape[0]) + 0.5) * g0.step_px).astype(int), grid.height - 1)
    cols = np.minimum(((np.arange(g0.shape[1]) + 0.5) * g0.step_px).astype(int), grid.width - 1)
    cell_label = label[np.ix_(rows, cols)]
    values = np.full(g0.shape, np.nan)
    for i, part in enumerate(parts):
        values[cell_label == i] = part.gmap.values[cell_label == i]
    return GsdMap(values=values, transform=g0.transform, step_px=g0.step_px, cell_fraction=g0.cell_fraction)
