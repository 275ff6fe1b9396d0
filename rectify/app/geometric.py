"""Plain, testable functions behind the app's geometric modes (no surveyed coordinates).

The app offers three ways to solve a facade: control points (:mod:`rectify.app.state`),
lines plus a known length, and tape distances (:mod:`rectify.geometric`). This module
turns the app's tables (rows of plain dicts, pixels in the photo as *displayed*) into the
library's inputs -- :class:`~rectify.geometric.inputs.FacadeLine`,
:class:`~rectify.geometric.inputs.KnownDistance`, :class:`~rectify.geometric.inputs.KnownRectangle`,
:class:`~rectify.geometric.inputs.MeasuredDistance`, all in the RAW photo frame, gathered in a
:class:`~rectify.actions.inputs.GeometricInputs` -- and solves them with the CLI's action
(:func:`rectify.actions.solve.geometric_solution`). Errors name the table and the row.

A facade (``f``, see :func:`rectify.app.state.new_facade`) keeps

- ``mode`` : "points" | "lines" | "distances";
- ``lines`` : rows {id, x1_px, y1_px, x2_px, y2_px, direction "h" | "v"}, display px;
- ``line_start`` : [u, v] display px of a first click still waiting for its second, or None;
- ``geo_scale`` : {kind "distance" | "rectangle", a, b, metres, ids "P1,P2,P3,P4", width, height};
- ``distances`` : rows {from, to, distance_m, sigma_m};

and the marked points (ids and pixels; X, Y not needed) are the rows of its points table.
"""

from __future__ import annotations

import math

import numpy as np

from rectify.actions.inputs import GeometricInputs, PhotoInputs
from rectify.actions.solve import geometric_solution
from rectify.app.state import cell_number, is_marked, next_free_id
from rectify.errors import PointsError, RectifyError, SettingsError
from rectify.formats.photo import lines_to_raw, pixels_to_raw, raw_to_display
from rectify.geometric.inputs import FacadeLine, KnownDistance, KnownRectangle, MeasuredDistance, check_distance_pair
from rectify.report import solve_report

MODES = {"points": "Control points", "lines": "Lines + known length", "distances": "Tape distances"}
LINE_COLUMNS = ("id", "x1_px", "y1_px", "x2_px", "y2_px", "direction")
DISTANCE_COLUMNS = ("from", "to", "distance_m", "sigma_m")
DIRECTIONS = {"h": "h", "horizontal": "h", "v": "v", "vertical": "v"}


def default_scale() -> dict:
    return {"kind": "distance", "a": "", "b": "", "metres": None, "ids": "", "width": None, "height": None}


def _text(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return str(value).strip()


def _optional_number(value, where: str, col: str, *, positive: bool = False) -> float | None:
    """The number in a table cell, None when it is empty; PointsError names ``where`` and ``col``."""
    try:
        f = cell_number(value, 0, col)
    except PointsError:
        raise PointsError(f"{where}: {col} = {value!r} is not a number") from None
    if f is not None and positive and not f > 0:
        raise PointsError(f"{where}: {col} must be positive, got {f:g}")
    return f


def _number(value, where: str, col: str, *, positive: bool = False) -> float:
    """:func:`_optional_number` of a cell that must not be empty."""
    f = _optional_number(value, where, col, positive=positive)
    if f is None:
        raise PointsError(f"{where}: {col} is empty; give a value")
    return f


# ---------------------------------------------------------------------------- lines
def next_line_id(rows) -> str:
    """L<n>: the first free id from the number of rows + 1."""
    return next_free_id({r.get("id") for r in rows}, "L", len(rows) + 1)


def add_line_click(f: dict, uv, direction: str) -> dict | None:
    """Handler of a click in the loupe at ``uv`` (display px) while marking lines: the
    first click of a pair is kept in ``f["line_start"]``, the second makes a line row
    (display px, returned and appended to ``f["lines"]``); None after a first click."""
    d = DIRECTIONS.get(str(direction).strip().lower())
    if d is None:
        raise PointsError(f"line direction {direction!r}: use h (horizontal on the facade) or v (vertical)")
    u, v = (float(c) for c in np.asarray(uv, float).reshape(-1)[:2])
    start = f.get("line_start")
    if not start:
        f["line_start"] = [u, v]
        return None
    row = {
        "id": next_line_id(f.get("lines") or []),
        "x1_px": float(start[0]),
        "y1_px": float(start[1]),
        "x2_px": u,
        "y2_px": v,
        "direction": d,
    }
    f["lines"] = [dict(r) for r in f.get("lines") or []] + [row]
    f["line_start"] = None
    return row


def proposal_rows(lines, orientation: int, raw_size, existing=()) -> list[dict]:
    """Line rows (display px) of proposed lines (FacadeLine list in the RAW frame, e.g.
    :func:`rectify.geometric.detect.line_proposal`), with ids A1, A2, ... free in ``existing``."""
    w, h = (int(x) for x in raw_size)
    used = {r.get("id") for r in existing}
    rows = []
    for ln in lines:
        ends = raw_to_display(np.array([[ln.u1, ln.v1], [ln.u2, ln.v2]], float), orientation, w, h)
        pid = next_free_id(used, "A")
        used.add(pid)
        rows.append(
            {
                "id": pid,
                "x1_px": float(ends[0, 0]),
                "y1_px": float(ends[0, 1]),
                "x2_px": float(ends[1, 0]),
                "y2_px": float(ends[1, 1]),
                "direction": ln.direction,
            }
        )
    return rows


def clean_line_rows(records) -> list[dict]:
    """Table records -> line rows (blank rows dropped); PointsError names the row."""
    rows = []
    for i, rec in enumerate(records, 1):
        lid = _text(rec.get("id"))
        vals = [rec.get(c) for c in LINE_COLUMNS[1:5]]
        dtext = _text(rec.get("direction")).lower()
        if not lid and not dtext and all(_text(v) == "" for v in vals):
            continue
        where = f"lines table, row {i}"
        d = DIRECTIONS.get(dtext)
        if d is None:
            raise PointsError(
                f"{where}: direction {dtext or '(empty)'!r}; write h (horizontal on the facade) or v (vertical)"
            )
        nums = [_number(v, where, c) for v, c in zip(vals, LINE_COLUMNS[1:5])]
        rows.append({"id": lid, **dict(zip(LINE_COLUMNS[1:5], nums)), "direction": d})
    return rows


def lines_from_rows(rows, orientation: int = 1, raw_size=None) -> list:
    """FacadeLine list in the RAW frame from line rows in the display frame.

    PointsError names the row of an empty or repeated id."""
    out: list[FacadeLine] = []
    seen: dict[str, int] = {}
    for i, r in enumerate(rows, 1):
        lid = _text(r.get("id"))
        if not lid:
            raise PointsError(f"lines table, row {i}: the id is empty; give every line a name")
        if lid in seen:
            raise PointsError(f"lines table, row {i}: id {lid!r} is already used in row {seen[lid]}")
        seen[lid] = i
        u1, v1, u2, v2 = (float(r[c]) for c in LINE_COLUMNS[1:5])
        out.append(FacadeLine(lid, u1, v1, u2, v2, direction=r["direction"], line=i))
    return lines_to_raw(out, orientation, *(raw_size or (None, None)))


# ---------------------------------------------------------------------------- marked points, scale
def pixels_from_rows(rows, orientation: int = 1, raw_size=None) -> list[tuple[str, float, float]]:
    """(id, u, v) RAW px of the marked points of the points table (X, Y not needed)."""
    marked = [r for r in rows if r.get("id") and is_marked(r)]
    if not marked:
        return []
    return pixels_to_raw([(r["id"], r["x_px"], r["y_px"]) for r in marked], orientation, *(raw_size or (None, None)))


def _lookup(pixels, ids, what: str) -> list[tuple[float, float]]:
    table = {p[0]: (p[1], p[2]) for p in pixels}
    missing = [i for i in ids if i not in table]
    if missing:
        raise SettingsError(
            f"{what}: point(s) {', '.join(repr(i) for i in missing)} are not marked; the marked "
            f"points are {', '.join(table) or 'none'}"
        )
    return [table[i] for i in ids]


def scale_from_form(scale: dict, pixels):
    """KnownDistance or KnownRectangle from the scale form and the marked (raw) pixels."""
    kind = (scale or {}).get("kind", "distance")
    if kind == "distance":
        a, b = _text(scale.get("a")), _text(scale.get("b"))
        if not a or not b or a == b:
            raise SettingsError("known distance: name two different marked points (from, to)")
        d = _number(scale.get("metres"), "known distance", "metres", positive=True)
        pa, pb = _lookup(pixels, (a, b), f"known distance {a}-{b}")
        return KnownDistance(pa, pb, d, ids=(a, b))
    if kind == "rectangle":
        ids = [t.strip() for t in _text(scale.get("ids")).replace(";", ",").split(",") if t.strip()]
        if len(ids) != 4 or len(set(ids)) != 4:
            raise SettingsError(f"rectangle: give four different point ids (P1,P2,P3,P4), got {len(ids)}")
        w = _number(scale.get("width"), "rectangle", "width", positive=True)
        h = _number(scale.get("height"), "rectangle", "height", positive=True)
        return KnownRectangle(tuple(_lookup(pixels, ids, "rectangle")), w, h, ids=tuple(ids))
    raise SettingsError(f"scale {kind!r}: use a known distance or a rectangle")


# ---------------------------------------------------------------------------- distances
def distances_from_rows(records) -> list:
    """MeasuredDistance list from table records {from, to, distance_m, sigma_m}
    (blank rows dropped); PointsError names the row."""
    out: list[MeasuredDistance] = []
    seen: dict[frozenset[str], int] = {}
    for i, rec in enumerate(records, 1):
        a, b = _text(rec.get("from")), _text(rec.get("to"))
        if not a and not b and all(_text(rec.get(c)) == "" for c in DISTANCE_COLUMNS[2:]):
            continue
        where = f"distances table, row {i}"
        check_distance_pair(a, b, seen, i, where, "in row")
        out.append(
            MeasuredDistance(
                a,
                b,
                _number(rec.get("distance_m"), where, "distance_m", positive=True),
                _optional_number(rec.get("sigma_m"), where, "sigma_m", positive=True),
                line=i,
            )
        )
    return out


def distance_rows(measured) -> list[dict]:
    """Inverse of :func:`distances_from_rows`: table rows of MeasuredDistance objects."""
    return [
        {
            "from": d.a,
            "to": d.b,
            "distance_m": float(d.distance_m),
            "sigma_m": None if d.sigma_m is None else float(d.sigma_m),
        }
        for d in measured
    ]


# ---------------------------------------------------------------------------- solve
def geometric_inputs(f: dict) -> GeometricInputs:
    """The :class:`~rectify.actions.inputs.GeometricInputs` (RAW frame) of facade ``f`` in mode
    "lines" or "distances", from its tables; PointsError and SettingsError name the table and
    the row. The solve is the CLI's (:func:`rectify.actions.solve.geometric_solution`)."""
    w, h = (int(x) for x in f["raw_size"])
    orientation = int(f.get("orientation", 1))
    pixels = pixels_from_rows(f.get("rows") or [], orientation, (w, h))
    mode = f.get("mode", "points")
    if mode == "lines":
        lines = lines_from_rows(f.get("lines") or [], orientation, (w, h))
        scale = scale_from_form(f.get("geo_scale") or default_scale(), pixels)
        return GeometricInputs(pixels, lines, scale, orientation=orientation, source="lines table")
    if mode == "distances":
        measured = distances_from_rows(f.get("distances") or [])
        if len(measured) < 5:
            raise PointsError(
                f"distances table: {len(measured)} distance(s); four points need at least the four "
                "sides and one diagonal (better both)"
            )
        return GeometricInputs(pixels, distances=measured, orientation=orientation, source="distances table")
    raise SettingsError(f"mode {mode!r} is not geometric; use lines or distances")


def solve_geometric(f: dict, camera, settings, image_info: dict | None = None):
    """(Solution, report, extra report) of facade ``f`` in mode "lines" or "distances": the
    action's solve (:func:`rectify.actions.solve.geometric_solution`) of its
    :func:`geometric_inputs`; ``extra`` = {"geometric": ...} is what
    :func:`rectify.actions.image.rectify_solution` adds to the written report, ``report`` the
    solve report with it (:func:`rectify.report.solve_report`)."""
    geo_in = geometric_inputs(f)
    size = (int(f["raw_size"][0]), int(f["raw_size"][1]))
    inputs = PhotoInputs(points=None, camera=camera, image_size=size, image_info=dict(image_info or {}))
    sol, extra = geometric_solution(inputs, geo_in, settings)
    return sol, dict(solve_report(sol), **extra), extra


def distance_residual_rows(report: dict) -> list[dict]:
    """The residual table of a distance solution (mm) for the page."""
    rows = []
    for d in (report.get("geometric") or {}).get("distances") or []:
        nr = d.get("normalised_residual")
        rows.append(
            {
                "from": d["from"],
                "to": d["to"],
                "measured (m)": d["measured_m"],
                "adjusted (m)": d["adjusted_m"],
                "residual (mm)": d["residual_m"] * 1e3,
                "sigma (mm)": None if d.get("sigma_m") is None else d["sigma_m"] * 1e3,
                "normalised": nr,
            }
        )
    return rows


# ---------------------------------------------------------------------------- what the page says
#: CLI options named in library messages -> the app's own controls
APP_WORDS = {
    "--camera": "the camera choice in section 1",
    "--min-length": "the minimum line length",
    "--distance": "the known distance",
    "--rectangle": "the rectangle of known size",
    "--locate": "the located pixels",
    "--scale": "the drawing scale in the sidebar",
    "--tolerance": "the tolerance rule in the sidebar",
    "--gsd": "the output GSD in the sidebar",
    "--extent": "the extent in section 5",
    "--exclude-outliers": "the outlier option",
}


def app_words(text: str) -> str:
    """A library message with the CLI's option names replaced by the app's controls."""
    text = str(text)
    for flag, words in sorted(APP_WORDS.items(), key=lambda kv: -len(kv[0])):
        text = text.replace(flag, words)
    return text


def propagated_sigma(solution) -> tuple[float, str] | None:
    """(largest sigma of position in metres, point id) of the solved points located through
    the transform's covariance (Solution.locate), or None without a covariance."""
    pixels = [(p.id, p.u, p.v) for p in solution.points]
    try:
        located = solution.locate(pixels)
    except (RectifyError, ValueError, ArithmeticError):
        return None
    best = None
    for p in located:
        if p.sigma_X is None or p.sigma_Y is None:
            continue
        s = float(math.hypot(p.sigma_X, p.sigma_Y))
        if math.isfinite(s) and (best is None or s > best[0]):
            best = (s, p.id)
    return best


def honest_verdict(report: dict, solution=None) -> dict:
    """The verdict of a geometric solve as the page states it.

    Lines fix the directions; the scale (one distance, one rectangle) and a distance net
    without redundancy are not checked by anything: unless there are check points (or the
    distances have redundancy) the residuals are zero by construction, so there is no PASS:
    {"verified": False, "text": "not verified — no redundancy, no check points", "sigma_m"}.
    """
    g = report.get("geometric") or {}
    checks = int(report.get("n_check") or 0)
    redundancy = int(g.get("redundancy") or 0) if g.get("method") == "distances" else 0
    sigma = propagated_sigma(solution) if solution is not None else None
    out = {
        "verified": checks > 0 or redundancy > 0,
        "sigma_m": None if sigma is None else sigma[0],
        "sigma_id": None if sigma is None else sigma[1],
        "redundancy": redundancy,
        "n_check": checks,
    }
    out["text"] = (
        str(report.get("verdict") or "none").upper()
        if out["verified"]
        else "not verified — no redundancy, no check points"
    )
    out["sigma_text"] = "" if sigma is None else f"propagated σ up to {sigma[0] * 1e3:.1f} mm ({sigma[1]})"
    return out
