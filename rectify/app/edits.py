"""Plain, testable edits of a facade's points table (no Streamlit).

What the app does to the user's points when they import a file, save the point form,
or click in the loupe, written so that nothing changes that the user did not change:

- :func:`read_point_rows` reads a points file *with or without pixels*: our CSV
  ``id, X, Y[, role]`` (or ``E, N, H``), a QGIS ``.points`` file, and the full files
  with ``x_px, y_px`` (through :func:`rectify.formats.read_points`);
- :func:`merge_preview` / :func:`merge_rows`: an import merges by id (added, updated,
  removed) and is shown before it is applied;
- :func:`form_changes` / :func:`save_form`: the point form saves exactly the fields the
  user changed from what it showed, plus the marked pixel;
- :func:`move_point`: a click assigned to a point changes its pixel and nothing else;
- :func:`next_point` and :func:`predicted_pixel`: the next point to mark and where the
  current fit puts it in the photo (to move the loupe there).

Rows are those of :mod:`rectify.app.state` ({id, X, Y, role, x_px, y_px}, pixels in the
photo as displayed).
"""

from __future__ import annotations

import math

import numpy as np

from rectify.app.state import clean_rows, is_marked, rows_from_pointset
from rectify.app.survey3d import ENH_COLUMNS, is_3d, project_rows
from rectify.errors import PointsError
from rectify.formats import read_points
from rectify.formats.photo import raw_to_display
from rectify.formats.points_csv import read_points_table
from rectify.formats.qgis_points import is_qgis_table
from rectify.points import ROLES

FIELDS = ("X", "Y", "role", "x_px", "y_px", *ENH_COLUMNS)


# ---------------------------------------------------------------------------- reading
def read_point_rows(path, orientation: int = 1, raw_size=None, frame: str = "display") -> tuple[list[dict], list[str]]:
    """(rows, notes) of a points file, pixels optional.

    A file with pixels (``x_px, y_px``, or QGIS ``sourceX, sourceY`` that are not all 0)
    is read by :func:`rectify.formats.read_points` (pixels in ``frame``); a coordinates
    list -- ``id, X, Y[, role]``, ``id, E, N, H[, role]`` (X, Y from a plane fitted to
    E, N, H; X with a positive East component) or a QGIS file with mapX, mapY only --
    gives rows without pixels, to be marked one after another. PointsError names the
    file and line.
    """
    t = read_points_table(path)
    cols = set(t.columns)
    if is_qgis_table(t):
        sx, sy = ("sourcex", "sourcey") if "sourcex" in cols else ("pixelx", "pixely")
        if any(t.number(row, c, optional=True) not in (None, 0.0) for row in t.rows for c in (sx, sy)):
            return rows_from_pointset(read_points(path, min_control=0), orientation, raw_size, frame), []
        return _coordinate_rows(t, "mapx", "mapy"), []
    if {"x_px", "y_px"} <= cols:
        return rows_from_pointset(read_points(path, min_control=0), orientation, raw_size, frame), []
    if {"e", "n", "h"} <= cols and not {"x", "y"} <= cols:
        return _enh_rows(t)
    t.require_columns(
        ["id", "X", "Y"], alternatives=" (facade metres), or E, N, H (surveyed metres); x_px, y_px are optional"
    )
    return _coordinate_rows(t, "x", "y"), []


def _role(t, row) -> str:
    lineno, values, _ = row
    if "enable" in t.columns and "role" not in t.columns:  # QGIS: enable 0 = not used
        return "off" if (values.get("enable") or "1").strip().lower() in ("0", "false") else "control"
    role = (values.get("role") or "").strip().lower() or "control"
    if role not in ROLES:
        raise PointsError(
            f"{t.name}, line {lineno}: role {values['role']!r} is unknown; use one of "
            f"{', '.join(ROLES)} (or leave it empty for control)"
        )
    return role


def _coordinate_rows(t, xcol: str, ycol: str) -> list[dict]:
    if not t.rows:
        raise PointsError(f"{t.name}: the file has a header but no points; add one line per point")
    first: dict[str, int] = {}
    rows = []
    for k, row in enumerate(t.rows, 1):
        pid = t.point_id(row, first) if "id" in t.columns else f"p{k}"
        rows.append(
            {
                "id": pid,
                "X": t.number(row, xcol),
                "Y": t.number(row, ycol),
                "role": _role(t, row),
                "x_px": None,
                "y_px": None,
            }
        )
    return rows


def _enh_rows(t) -> tuple[list[dict], list[str]]:
    t.require_columns(["id", "E", "N", "H"])
    if not t.rows:
        raise PointsError(f"{t.name}: the file has a header but no points; add one line per point")
    first: dict[str, int] = {}
    rows = [
        {
            "id": t.point_id(row, first),
            "X": None,
            "Y": None,
            "role": _role(t, row),
            "x_px": None,
            "y_px": None,
            **{c: t.number(row, c.lower()) for c in ENH_COLUMNS},
        }
        for row in t.rows
    ]
    rows = project_rows(rows, None, source=t.name)
    note = (
        f"{t.name}: X, Y are the points' coordinates in the wall plane of the control points "
        "(a robust fit; pick the wall points under the table to choose them); X runs with a positive "
        "East component: if the facade faces south that is to the right, otherwise check the drawing's direction"
    )
    return rows, [note]


# ---------------------------------------------------------------------------- merging an import
def merge_preview(current, incoming) -> dict:
    """What an import would change: {"added": [ids], "updated": [(id, {field: (old, new)})],
    "removed": [ids of current points the file does not list], "unchanged": [ids]}.

    A field the file leaves empty (e.g. the pixels of a coordinates list) is not a change."""
    old = {r["id"]: r for r in current}
    out: dict[str, list] = {"added": [], "updated": [], "removed": [], "unchanged": []}
    for r in incoming:
        o = old.get(r["id"])
        if o is None:
            out["added"].append(r["id"])
            continue
        diff = {k: (o.get(k), r.get(k)) for k in FIELDS if r.get(k) is not None and r.get(k) != o.get(k)}
        (out["updated"].append((r["id"], diff)) if diff else out["unchanged"].append(r["id"]))
    new_ids = {r["id"] for r in incoming}
    out["removed"] = [r["id"] for r in current if r["id"] not in new_ids]
    return out


def merge_rows(current, incoming, remove_missing: bool = False, plane=None) -> list[dict]:
    """The rows after an import merged by id: updated rows keep their place and take the
    file's non-empty fields, new rows follow in file order; rows the file does not list
    stay unless ``remove_missing``. Points surveyed in E, N, H merged into a table that
    had points are projected again into one wall plane (``plane``: the picked points)."""
    new = {r["id"]: r for r in incoming}
    rows = []
    for r in current:
        if r["id"] not in new:
            if not remove_missing:
                rows.append(dict(r))
            continue
        rows.append({**r, **{k: v for k, v in new[r["id"]].items() if v is not None}})
    have = {r["id"] for r in current}
    rows += [dict(r) for r in incoming if r["id"] not in have]
    if current and is_3d(rows):
        rows = project_rows(rows, [p for p in plane or () if p in {r["id"] for r in rows}] or None)
    return rows


def describe_merge(preview: dict) -> str:
    """One line for the confirm box: '3 added (T15, ...), 2 updated, 1 removed (T02)'."""

    def ids(xs):
        return "" if not xs else " (" + ", ".join(xs[:8]) + (", …" if len(xs) > 8 else "") + ")"

    up = [i for i, _ in preview["updated"]]
    return (
        f"{len(preview['added'])} added{ids(preview['added'])}, {len(up)} updated{ids(up)}, "
        f"{len(preview['removed'])} not in the file{ids(preview['removed'])}, "
        f"{len(preview['unchanged'])} unchanged"
    )


# ---------------------------------------------------------------------------- the point form, clicks
def form_prefill(rows, pid: str | None) -> dict:
    """What the point form shows for point ``pid``: its id, role, X, Y (a new point: control, empty)."""
    row = next((r for r in rows if pid and r["id"] == pid), None)
    if row is None:
        return {"id": pid or "", "role": "control", "X": None, "Y": None}
    return {"id": row["id"], "role": row["role"], "X": row["X"], "Y": row["Y"]}


def form_changes(shown: dict, typed: dict) -> dict:
    """The fields of the form the user changed: typed values differing from those shown."""
    out = {}
    for k in ("role", "X", "Y"):
        t = typed.get(k)
        if t is None or (isinstance(t, float) and math.isnan(t)):
            continue
        if t != shown.get(k):
            out[k] = float(t) if k in ("X", "Y") else t
    return out


def save_form(rows, shown: dict, typed: dict, uv=None) -> list[dict]:
    """Copy of ``rows`` after the point form was saved.

    shown : the values the form was drawn with (:func:`form_prefill` of the id shown);
    typed : the values in the form when it was submitted {id, role, X, Y}; uv : the marked
    pixel or None. A new id makes a new row with what the form holds; an existing point
    gets exactly the fields the user changed from what the form showed (never a role or a
    coordinate it did not show) and the pixel. An existing id typed over another point's
    values is refused (PointsError), so that the form can show that point's values first.
    """
    pid = str(typed.get("id") or "").strip()
    if not pid:
        raise PointsError("give the point an id before saving it")
    rows = [dict(r) for r in rows]
    row = next((r for r in rows if r["id"] == pid), None)
    if row is None:
        role = typed.get("role") or "control"
        if role not in ROLES:
            raise PointsError(f"point {pid}: role {role!r} is unknown; use one of {', '.join(ROLES)}")
        row = {"id": pid, "X": None, "Y": None, "role": role, "x_px": None, "y_px": None}
        for k in ("X", "Y"):
            if typed.get(k) is not None:
                row[k] = float(typed[k])
        rows.append(row)
    elif shown.get("id") != pid:  # the form showed another point's values: nothing it did not show
        raise PointsError(
            f"point {pid} exists already: the form now shows its values; change what you mean to change and save again"
        )
    else:
        row.update(form_changes(shown, typed))
    if uv is not None:
        row["x_px"], row["y_px"] = (float(c) for c in np.asarray(uv, float).reshape(-1)[:2])
    return clean_rows(rows)


def move_point(rows, pid: str, uv) -> list[dict]:
    """Copy of ``rows`` with the pixel of point ``pid`` set to ``uv``: nothing else changes."""
    if not any(r["id"] == pid for r in rows):
        raise PointsError(f"point {pid!r} is not in the points table")
    u, v = (float(c) for c in np.asarray(uv, float).reshape(-1)[:2])
    return [({**r, "x_px": u, "y_px": v} if r["id"] == pid else dict(r)) for r in rows]


def nudge_point(rows, pid: str, dx: float, dy: float) -> list[dict]:
    """Copy of ``rows`` with the marked pixel of point ``pid`` moved by (dx, dy) display pixels
    (the keyboard's 0.1 px nudge); PointsError when the point is not marked."""
    row = next((r for r in rows if r["id"] == pid), None)
    if row is None or not is_marked(row):
        raise PointsError(f"point {pid!r} has no pixel to nudge; mark it in the loupe first")
    return move_point(rows, pid, (row["x_px"] + float(dx), row["y_px"] + float(dy)))


def next_point(rows, after: str | None = None) -> str | None:
    """The id of the next point to mark: the first one with X, Y but no pixel (after
    ``after`` in table order when given, wrapping around), or None when all are marked."""
    todo = [r["id"] for r in rows if not is_marked(r) and r.get("X") is not None and r.get("Y") is not None]
    if not todo:
        return None
    ids = [r["id"] for r in rows]
    if after in ids:
        k = ids.index(after)
        later = [i for i in todo if ids.index(i) > k]
        if later:
            return later[0]
    return todo[0]


def predicted_pixel(solution, XY, orientation: int = 1) -> np.ndarray | None:
    """Where the current fit puts facade point ``XY`` (metres) in the photo as displayed
    (u, v), through the transform's inverse and the camera's distortion; None when it is
    not in front of the camera or outside the photo."""
    XY = np.asarray(XY, float).reshape(1, 2)
    try:
        raw = solution.camera.distort(solution.transform.inverse(XY))[0]
    except (ValueError, ArithmeticError, PointsError):
        return None
    w, h = solution.image_size
    if not np.all(np.isfinite(raw)) or not (-0.5 <= raw[0] <= w - 0.5 and -0.5 <= raw[1] <= h - 0.5):
        return None
    return raw_to_display(raw[None, :], orientation, w, h)[0]
