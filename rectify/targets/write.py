"""Writing an automatic target measurement: the points CSV and the printed table.

The points CSV is the one :func:`rectify.formats.read_points` reads:
``id,x_px,y_px,X,Y,role,sigma_px,sigma_m``, pixels in the frame the caller converted the
result to (centre of the top-left pixel = (0, 0)). Found targets keep the role of the coordinate list, and their sigma_px
(from the refinement) weights them in the adjustment. Suspects are written with role
``off`` (measured, not used: set the role back to use one), and every target not found is
listed in a ``#`` comment line with the reason, so nothing is dropped silently.
"""

from __future__ import annotations

import json
import math

from rectify.atomic import write_text_atomic
from rectify.formats.points_csv import POINT_COLUMNS, points_csv_text
from rectify.targets.measure import TargetResult
from rectify.targets.records import FOUND, SUSPECT, TargetRecord


def result_csv_text(result: TargetResult, photo: str = "", frame: str = "raw") -> str:
    """The points CSV of a measurement (module docstring): found and suspect targets as
    points, the others in comment lines after them."""
    seen = "the stored pixel grid (raw)" if frame == "raw" else "the photo as displayed (EXIF orientation applied)"
    comments = (
        f"# rectify targets{': ' + photo if photo else ''}. x_px, y_px: pixels of {seen}, centre of the "
        "top-left pixel = (0, 0). sigma_px: precision of the automatic measurement.",
        "# suspects (found too far from the prediction) have role off; targets not found are listed below.",
    )
    rows = [
        {
            "id": r.id,
            "x_px": r.u,
            "y_px": r.v,
            "X": float(r.coord.X),
            "Y": float(r.coord.Y),
            "role": r.coord.role if r.status == FOUND else "off",
            "sigma_px": r.sigma_px,
            "sigma_m": r.coord.sigma_m,
        }
        for r in result.records
        if r.status in (FOUND, SUSPECT)
    ]
    footer = [
        f"# suspect {r.id}: {r.reason}" if r.status == SUSPECT else f"# not measured {r.id}: {r.reason}{_where(r)}"
        for r in result.records
        if r.status != FOUND
    ]
    return points_csv_text(rows, POINT_COLUMNS, comments=comments, footer=footer)


def _where(r: TargetRecord) -> str:
    """ " (predicted at u, v px, sigma s px)" for a record with a prediction, else ""."""
    if r.predicted is None:
        return ""
    sig = "" if r.predicted_sigma_px is None else f", sigma {r.predicted_sigma_px:.2f} px"
    return f" (predicted at {r.predicted[0]:.1f}, {r.predicted[1]:.1f} px{sig})"


def result_json_text(result: TargetResult, photo: str = "", frame: str = "raw") -> str:
    """The measurement as JSON: the photo, the frame of its pixels, the counts, the targets'
    radius (metres) and the fit's RMS (px), one row per target (:meth:`TargetRecord.row`:
    pixel, sigma_px, status, the reason of a target not found, where it was predicted), and
    the notes. NaN is written as null."""

    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return x

    data = {
        "photo": photo,
        "frame": frame,
        "counts": result.counts,
        "target_radius_m": result.target_radius_m,
        "rms_px": result.rms_px,
        "targets": [r.row() for r in result.records],
        "notes": list(result.notes),
    }
    return json.dumps(clean(data), indent=1, allow_nan=False) + "\n"


def write_json(result: TargetResult, path, photo: str = "", frame: str = "raw") -> str:
    """Write :func:`result_json_text` atomically; return the path."""
    return write_text_atomic(path, result_json_text(result, photo, frame))


def write_points(result: TargetResult, path, photo: str = "", frame: str = "raw") -> str:
    """Write :func:`result_csv_text` atomically; return the path. ``frame`` names the frame
    the result's pixels are in ("raw" or "display"), for the header comment."""
    return write_text_atomic(path, result_csv_text(result, photo, frame))


def table_lines(result: TargetResult) -> list[str]:
    """The printed table: one line per target (found / suspect / not found) with its sigma
    (px, from the refinement's residuals) or the reason it was not found and where it was
    predicted, and a summary."""
    out = [f"{'id':<10} {'status':<9} {'kind':<9} {'x_px':>10} {'y_px':>10} {'sigma_px':>8} {'quality':>7}  note"]
    for r in result.records:
        status = "not found" if r.status == "rejected" else r.status
        xy = ("", "") if r.u is None else (f"{r.u:.2f}", f"{r.v:.2f}")
        sig = "" if r.sigma_px is None else f"{r.sigma_px:.3f}"
        q = "" if r.quality is None else f"{r.quality:.2f}"
        note = (r.reason + (_where(r) if r.status != SUSPECT else "")) or ("seed" if r.source == "seed" else "")
        out.append(f"{r.id:<10} {status:<9} {r.kind or '':<9} {xy[0]:>10} {xy[1]:>10} {sig:>8} {q:>7}  {note}")
    c = result.counts
    out.append(
        f"{c['found']} found ({c['automatic']} automatically), {c['suspect']} suspect, "
        f"{c['rejected']} not found, of {len(result.records)} targets"
        + ("" if result.rms_px is None else f"; fit RMS {result.rms_px:.2f} px")
    )
    return out
