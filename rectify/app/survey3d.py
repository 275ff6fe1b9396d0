"""Points surveyed in 3D (E, N, H) in the app: the wall plane, which points define it, and
what the report says of each point's distance from it (plain, no Streamlit).

A row of the points table may carry ``E``, ``N``, ``H`` besides its facade ``X``, ``Y``. Its
X, Y are then the projection of E, N, H into the wall plane, made by :func:`project_rows`
when the user imports the points, edits an E, N or H, or picks the points that define the
plane (each an edit that can be undone). The solve reads them back with the E, N, H
(:func:`rectify.formats.points_csv.points_with_plane` checks that they agree), so the
report's plane, per-point distances, relief allowance and resection are those of the CLI.

The plane comes from control points only: the ones the user picked (``plane``, as the
CLI's ``--plane`` and the project key), else the control points within the wall band of a
robust fit. Check points never move it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rectify.errors import PointsError
from rectify.formats.points_csv import plane_points
from rectify.points import ControlPoint
from rectify.spatial.facade_plane import fit_facade_plane

__all__ = [
    "ENH_COLUMNS",
    "PICKER",
    "has_enh",
    "enh_of",
    "is_3d",
    "plane_choices",
    "project_rows",
    "enh_changed",
    "plane_columns",
    "plane_caption",
]

ENH_COLUMNS = ("E", "N", "H")
#: How the app's messages name the plane picker (the CLI's messages say --plane).
PICKER = "the wall-plane picker"


def has_enh(row: dict) -> bool:
    """True when the row gives all of E, N, H."""
    return all(row.get(c) is not None for c in ENH_COLUMNS)


def enh_of(row: dict) -> tuple[float, float, float] | None:
    """(E, N, H) of a row, or None when it does not give all three."""
    if not has_enh(row):
        return None
    return (float(row["E"]), float(row["N"]), float(row["H"]))


def is_3d(rows: Sequence[dict]) -> bool:
    """True when any row of the table is surveyed in E, N, H."""
    return any(has_enh(r) for r in rows)


def plane_choices(rows: Sequence[dict]) -> list[str]:
    """Ids the plane picker offers: the control points with E, N, H, in table order."""
    return [r["id"] for r in rows if r.get("id") and r.get("role", "control") == "control" and has_enh(r)]


def _enh_points(rows: Sequence[dict], source: str) -> list[ControlPoint]:
    """The rows with E, N, H as points (pixels 0: only the plane is wanted here)."""
    pts = []
    for i, r in enumerate(rows, 1):
        if not has_enh(r):
            continue
        if not r.get("id"):
            raise PointsError(f"{source}, row {i}: the id is empty; give every point a name")
        enh = enh_of(r)
        pts.append(ControlPoint(r["id"], 0.0, 0.0, 0.0, 0.0, role=r.get("role") or "control", line=i, enh=enh))
    return pts


def project_rows(rows: Sequence[dict], plane: Sequence[str] | None, source: str = "points table") -> list[dict]:
    """Copy of ``rows`` with the X, Y of every row surveyed in E, N, H set to its projection
    into the wall plane; rows without E, N, H are kept as they are.

    plane : the control points that define the plane (None: the robust fit to the control
    points). X runs with a positive East component (the photo's pixels are not used, so
    marking a point never moves the others). PointsError names a picked point that is
    unknown, not control, repeated, fewer than 3 or on one line, or rows that do not
    define a plane.
    """
    pts = _enh_points(rows, source)
    if not pts:
        return [dict(r) for r in rows]
    ENH = np.array([p.enh for p in pts], float)
    if len(pts) < 3:
        raise PointsError(
            f"{source}: {len(pts)} point(s) with E, N, H; a wall plane needs at least 3 control points surveyed in 3D"
        )
    used, _ = plane_points(pts, ENH, None if not plane else list(plane), source=source, named_by=PICKER)
    fitted = fit_facade_plane(ENH[used], ids=[p.id for p, k in zip(pts, used) if k], source=source)
    XY = fitted.to_plane(ENH)[0]
    by_id = {p.id: (float(x), float(y)) for p, (x, y) in zip(pts, XY)}
    out = []
    for r in rows:
        r = dict(r)
        if has_enh(r) and r.get("id") in by_id:
            r["X"], r["Y"] = by_id[r["id"]]
        out.append(r)
    return out


def enh_changed(before: Sequence[dict], after: Sequence[dict]) -> bool:
    """True when an edit changed any point's E, N, H or role, or added or removed a 3D point
    (the X, Y of the surveyed points must then be projected again)."""

    def key(rows):
        return {r.get("id"): (tuple(r.get(c) for c in ENH_COLUMNS), r.get("role")) for r in rows if has_enh(r)}

    return key(before) != key(after)


def plane_columns(report: dict) -> dict[str, dict]:
    """Per point id of a 3D solve report: the columns of the app's residual table that say
    whether it defines the wall plane, its distance from the plane (mm, towards the camera
    positive) and whether that is within the relief allowance. Empty without a plane."""
    plane = report.get("plane")
    if not plane:
        return {}
    defined = set(plane.get("defined_by") or ())
    out = {}
    for role in ("control", "check", "dropped"):
        for e in report.get(role) or ():
            if e.get("out_of_plane_m") is None:
                continue
            within = e.get("within_relief_allowance")
            out[e["id"]] = {
                "wall plane": "defines" if e["id"] in defined else "",
                "off plane (mm)": e["out_of_plane_m"] * 1e3,
                "relief": "—" if within is None else ("within allowance" if within else "BEYOND allowance"),
            }
    return out


def plane_caption(report: dict) -> str | None:
    """One line on the wall plane of a 3D solve report: how it was chosen and by which points."""
    plane = report.get("plane")
    if not plane:
        return None
    ids = ", ".join(plane.get("defined_by") or ())
    how = "picked" if plane.get("method") == "given" else plane.get("method") or "fit"
    rms = plane.get("rms_m")
    return f"Wall plane ({how}) from {ids}" + ("" if rms is None else f"; RMS off it {rms * 1e3:.1f} mm")
