"""The lines CSV and the distances CSV of a rectification without surveyed coordinates
(:mod:`rectify.geometric`).

Files (comma, ';' or tab separated, header names case-insensitive, '#' comments, blank
lines skipped; a decimal comma is accepted with ';' or tab):

- lines ``id,x1_px,y1_px,x2_px,y2_px,direction`` (h | v, or horizontal | vertical):
  :func:`read_lines` / :func:`write_lines_csv`;
- distances ``from,to,distance_m[,sigma_m]`` (metres): :func:`read_distances`.

Pixels are raw photo pixels, centre of the top-left pixel = (0, 0). The marked points of a
distances rectification are a pixels CSV (:func:`rectify.formats.points_csv.read_pixels`).
"""

from __future__ import annotations

import csv
import re
from collections.abc import Sequence

from rectify.atomic import write_text_atomic
from rectify.bounds import MAX_FACADE_M, MAX_PIXEL, check_bounded
from rectify.errors import PointsError
from rectify.formats.text import excerpt, read_numbered_lines
from rectify.geometric.inputs import FacadeLine, MeasuredDistance, check_distance_pair
from rectify.ids import check_new_id

LINE_COLUMNS = ("id", "x1_px", "y1_px", "x2_px", "y2_px", "direction")
_DIRECTIONS = {"h": "h", "horizontal": "h", "v": "v", "vertical": "v"}
_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
_DECIMAL_COMMA = re.compile(r"[+-]?\d*,\d+([eE][+-]?\d+)?")


def _read_csv(path, required: Sequence[str], optional: Sequence[str], kind: str):
    """(file name, delimiter, [(line number, {column: text})]) of a small CSV; errors name file and line."""
    name, _, lines = read_numbered_lines(path, kind, content_error=PointsError, latin1_fallback=True)
    example = ",".join(required)
    if not lines:
        raise PointsError(f"{name}: the {kind} file is empty; it needs a header line {example} and one line per entry")
    hline, header = lines[0]
    delim = next((d for d in ",;\t" if d in header), ",")
    cols = [c.strip().lower() for c in next(csv.reader([header], delimiter=delim))]
    missing = [c for c in required if c not in cols]
    if missing:
        raise PointsError(
            f"{name}, line {hline}: column(s) {', '.join(missing)} missing; the header must name "
            f"{example}" + (f"[,{','.join(optional)}]" if optional else "")
        )
    rows = []
    for lineno, t in lines[1:]:
        values = [v.strip() for v in next(csv.reader([t], delimiter=delim))]
        if len(values) > len(cols) and any(values[len(cols) :]):
            raise PointsError(f"{name}, line {lineno}: {len(values)} values but the header names {len(cols)} columns")
        rows.append((lineno, dict(zip(cols, values + [""] * (len(cols) - len(values))))))
    if not rows:
        raise PointsError(f"{name}: the {kind} file has a header but no entries")
    return name, delim, rows


def _optional_num(name: str, delim: str, lineno: int, row: dict, col: str, positive: bool = False) -> float | None:
    """:func:`_num`, or None when the cell is empty."""
    return _num(name, delim, lineno, row, col, positive) if row.get(col, "") else None


def _num(name: str, delim: str, lineno: int, row: dict, col: str, positive: bool = False) -> float:
    s = row.get(col, "")
    if not s:
        raise PointsError(f"{name}, line {lineno}: column {col} is empty; give a value")
    if delim != "," and _DECIMAL_COMMA.fullmatch(s):
        s = s.replace(",", ".")
    if not _NUMBER.fullmatch(s):
        raise PointsError(f"{name}, line {lineno}: column {col} has {excerpt(s, 40)}, which is not a number")
    limit, unit = (MAX_PIXEL, "px") if col.endswith("_px") else (MAX_FACADE_M, "m")
    f = check_bounded(float(s), limit, f"{name}, line {lineno}: column {col}", PointsError, unit=unit)
    if positive and not f > 0:
        raise PointsError(f"{name}, line {lineno}: {col} must be positive, got {s}")
    return f


def read_lines(path) -> list[FacadeLine]:
    """Read a lines CSV ``id,x1_px,y1_px,x2_px,y2_px,direction`` (h|v, or horizontal|vertical)."""
    cols = list(LINE_COLUMNS)
    name, delim, rows = _read_csv(path, cols, [], "lines")
    out: list[FacadeLine] = []
    seen: dict[str, int] = {}
    for lineno, row in rows:
        lid = check_new_id(row["id"], seen, lineno, f"{name}, line {lineno}", "line")
        d = _DIRECTIONS.get(row["direction"].lower())
        if d is None:
            raise PointsError(
                f"{name}, line {lineno}: direction {excerpt(row['direction'], 40)} is unknown; write h "
                "(horizontal on the facade) or v (vertical)"
            )
        u1, v1, u2, v2 = (_num(name, delim, lineno, row, c) for c in cols[1:5])
        out.append(FacadeLine(lid, u1, v1, u2, v2, direction=d, line=lineno))
    return out


def read_distances(path) -> list[MeasuredDistance]:
    """Read a distances CSV ``from,to,distance_m[,sigma_m]`` (metres)."""
    name, delim, rows = _read_csv(path, ["from", "to", "distance_m"], ["sigma_m"], "distances")
    out: list[MeasuredDistance] = []
    seen: dict[frozenset[str], int] = {}
    for lineno, row in rows:
        a, b = row["from"], row["to"]
        check_distance_pair(a, b, seen, lineno, f"{name}, line {lineno}", "on line")
        out.append(
            MeasuredDistance(
                a,
                b,
                _num(name, delim, lineno, row, "distance_m", positive=True),
                _optional_num(name, delim, lineno, row, "sigma_m", positive=True),
                line=lineno,
            )
        )
    return out


def lines_csv_text(lines: Sequence[FacadeLine], decimals: int = 3) -> str:
    """The lines CSV that :func:`read_lines` reads (raw photo px)."""
    rows = [
        "# proposed by rectify lines; raw photo pixels, centre of the top-left pixel = (0, 0)",
        ",".join(LINE_COLUMNS),
    ]
    rows += [
        f"{ln.id},{ln.u1:.{decimals}f},{ln.v1:.{decimals}f},{ln.u2:.{decimals}f},{ln.v2:.{decimals}f},{ln.direction}"
        for ln in lines
    ]
    return "\n".join(rows) + "\n"


def write_lines_csv(path, lines: Sequence[FacadeLine], decimals: int = 3) -> str:
    """Write :func:`lines_csv_text` atomically; return the path."""
    return write_text_atomic(path, lines_csv_text(lines, decimals))
