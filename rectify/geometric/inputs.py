"""Inputs of a rectification without surveyed coordinates (:mod:`rectify.geometric`):
marked lines, known distances and rectangles, measured distances; their file readers
and command-line parsers (the EXIF orientation of marked pixels: :mod:`rectify.photo`).

Files (comma, ';' or tab separated, header names case-insensitive, '#' comments):
lines ``id,x1_px,y1_px,x2_px,y2_px,direction`` (h | v), distances
``from,to,distance_m[,sigma_m]``, points ``id,x_px,y_px`` (:func:`rectify.points.read_pixels`).
Pixels are raw photo pixels, centre of the top-left pixel = (0, 0).
"""
from __future__ import annotations

import csv
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from rectify.errors import InputFileError, PointsError, SettingsError

MAX_FILE_BYTES = 5_000_000
_DIRECTIONS = {"h": "h", "horizontal": "h", "v": "v", "vertical": "v"}
_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")


# ============================================================================ inputs
@dataclass(frozen=True)
class FacadeLine:
    """A marked line: end points (u1, v1), (u2, v2) in raw photo pixels; direction "h"
    (horizontal on the facade) or "v" (vertical); line = line number in its file."""

    id: str
    u1: float
    v1: float
    u2: float
    v2: float
    direction: str
    line: int | None = None

    def __post_init__(self):
        if self.direction not in ("h", "v"):
            raise PointsError(f"line {self.id}: direction {self.direction!r} must be 'h' or 'v'")
        vals = (self.u1, self.v1, self.u2, self.v2)
        if not all(math.isfinite(float(x)) for x in vals):
            raise PointsError(f"line {self.id}: end points must be finite numbers")


@dataclass(frozen=True)
class KnownDistance:
    """Two photo points a, b (raw pixels) whose distance on the facade is distance_m."""

    a: tuple[float, float]
    b: tuple[float, float]
    distance_m: float
    sigma_m: float | None = None
    ids: tuple[str, str] = ("A", "B")


@dataclass(frozen=True)
class KnownRectangle:
    """Four photo points (raw pixels, any order) of a rectangle whose sides are horizontal
    and vertical on the facade (a window, a panel), width_m x height_m."""

    corners: tuple[tuple[float, float], ...]
    width_m: float
    height_m: float
    sigma_m: float | None = None
    ids: tuple[str, ...] = ("R1", "R2", "R3", "R4")


@dataclass(frozen=True)
class MeasuredDistance:
    """A taped or laser distance between two marked points; line = line in its file."""

    a: str
    b: str
    distance_m: float
    sigma_m: float | None = None
    line: int | None = None


# ============================================================================ files
def _read_csv(path, required: Sequence[str], optional: Sequence[str], kind: str):
    """(file name, [(line number, {column: text})]) of a small CSV; errors name file and line."""
    p = Path(os.fspath(path))
    name = str(p)
    try:
        if p.stat().st_size > MAX_FILE_BYTES:
            raise PointsError(f"{name}: far too large for a {kind} file; check that this is the right file")
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputFileError(f"{name}: {kind} file not found; check the path") from None
    except IsADirectoryError:
        raise InputFileError(f"{name}: is a folder, not a {kind} file") from None
    except OSError as err:
        raise InputFileError(f"{name}: cannot read the {kind} file ({err.strerror or err})") from None
    text = data.decode("utf-8-sig", errors="replace")
    lines = [(i, t) for i, t in enumerate(re.split(r"\r\n|\r|\n", text), 1)
             if t.strip() and not t.strip().startswith("#")]
    example = ",".join(required)
    if not lines:
        raise PointsError(f"{name}: the {kind} file is empty; it needs a header line {example} and one line per entry")
    hline, header = lines[0]
    delim = next((d for d in ",;\t" if d in header), ",")
    cols = [c.strip().lower() for c in next(csv.reader([header], delimiter=delim))]
    missing = [c for c in required if c not in cols]
    if missing:
        raise PointsError(f"{name}, line {hline}: column(s) {', '.join(missing)} missing; the header must name "
                          f"{example}" + (f"[,{','.join(optional)}]" if optional else ""))
    rows = []
    for lineno, t in lines[1:]:
        values = [v.strip() for v in next(csv.reader([t], delimiter=delim))]
        if len(values) > len(cols) and any(values[len(cols):]):
            raise PointsError(f"{name}, line {lineno}: {len(values)} values but the header names {len(cols)} columns")
        rows.append((lineno, dict(zip(cols, values + [""] * (len(cols) - len(values))))))
    if not rows:
        raise PointsError(f"{name}: the {kind} file has a header but no entries")
    return name, delim, rows


def _num(name: str, delim: str, lineno: int, row: dict, col: str, optional: bool = False,
         positive: bool = False) -> float | None:
    s = row.get(col, "")
    if not s:
        if optional:
            return None
        raise PointsError(f"{name}, line {lineno}: column {col} is empty; give a value")
    if delim != "," and re.fullmatch(r"[+-]?\d*,\d+([eE][+-]?\d+)?", s):
        s = s.replace(",", ".")
    if not _NUMBER.fullmatch(s):
        raise PointsError(f"{name}, line {lineno}: column {col} has {s!r}, which is not a number")
    f = float(s)
    if positive and not f > 0:
        raise PointsError(f"{name}, line {lineno}: {col} must be positive, got {s}")
    return f


def read_lines(path) -> list[FacadeLine]:
    """Read a lines CSV ``id,x1_px,y1_px,x2_px,y2_px,direction`` (h|v, or horizontal|vertical)."""
    cols = ["id", "x1_px", "y1_px", "x2_px", "y2_px", "direction"]
    name, delim, rows = _read_csv(path, cols, [], "lines")
    out, seen = [], {}
    for lineno, row in rows:
        lid = row["id"]
        if not lid:
            raise PointsError(f"{name}, line {lineno}: the id is empty; give every line a name")
        if lid in seen:
            raise PointsError(f"{name}, line {lineno}: id {lid!r} was already used on line {seen[lid]}")
        seen[lid] = lineno
        d = _DIRECTIONS.get(row["direction"].lower())
        if d is None:
            raise PointsError(f"{name}, line {lineno}: direction {row['direction']!r} is unknown; write h "
                              "(horizontal on the facade) or v (vertical)")
        vals = [_num(name, delim, lineno, row, c) for c in cols[1:5]]
        out.append(FacadeLine(lid, *vals, direction=d, line=lineno))
    return out


def check_distance_pair(a: str, b: str, seen: dict, here, where: str, earlier: str) -> None:
    """Refuse a distance without two distinct points or given twice; record it in ``seen``.

    seen : frozenset({a, b}) -> where it was given (``here``: a line or row number);
    where : "file, line N" or "table, row N" for the message; earlier : "on line" or
    "in row", how the message names the first occurrence.
    """
    if not a or not b:
        raise PointsError(f"{where}: from and to must name two marked points")
    if a == b:
        raise PointsError(f"{where}: a distance from {a} to itself")
    key = frozenset((a, b))
    if key in seen:
        raise PointsError(f"{where}: distance {a}-{b} is already given {earlier} {seen[key]}; give each pair "
                          "once (average repeated measurements)")
    seen[key] = here


def read_distances(path) -> list[MeasuredDistance]:
    """Read a distances CSV ``from,to,distance_m[,sigma_m]`` (metres)."""
    name, delim, rows = _read_csv(path, ["from", "to", "distance_m"], ["sigma_m"], "distances")
    out, seen = [], {}
    for lineno, row in rows:
        a, b = row["from"], row["to"]
        check_distance_pair(a, b, seen, lineno, f"{name}, line {lineno}", "on line")
        out.append(MeasuredDistance(a, b, _num(name, delim, lineno, row, "distance_m", positive=True),
                                    _num(name, delim, lineno, row, "sigma_m", optional=True, positive=True),
                                    line=lineno))
    return out


def _pixel_lookup(pixels, ids: Sequence[str], what: str) -> list[tuple[float, float]]:
    table = {p[0]: (float(p[1]), float(p[2])) for p in pixels}
    missing = [i for i in ids if i not in table]
    if missing:
        raise SettingsError(f"{what}: point(s) {', '.join(missing)} are not in the points file; the points are "
                            f"{', '.join(table) or 'none'}")
    return [table[i] for i in ids]


def parse_known_distance(text: str, pixels) -> KnownDistance:
    """``"A,B,12.30[,SIGMA]"`` with A, B ids of ``pixels`` ((id, u, v) list) -> KnownDistance."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        d = float(parts[2])
        s = float(parts[3]) if len(parts) == 4 else None
        ok = len(parts) in (3, 4) and d > 0 and (s is None or s > 0)
    except (ValueError, IndexError):
        ok = False
    if not ok:
        raise SettingsError(f"--distance {text!r}: expected A,B,METRES[,SIGMA_M] with A and B point ids, "
                            "e.g. A,B,12.30")
    a, b = _pixel_lookup(pixels, parts[:2], f"--distance {text}")
    return KnownDistance(a, b, d, s, ids=(parts[0], parts[1]))


def parse_rectangle(text: str, pixels) -> KnownRectangle:
    """``"P1,P2,P3,P4,WIDTH,HEIGHT"`` (ids of ``pixels``, metres) -> KnownRectangle."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        w, h = float(parts[4]), float(parts[5])
        ok = len(parts) == 6 and w > 0 and h > 0
    except (ValueError, IndexError):
        ok = False
    if not ok:
        raise SettingsError(f"--rectangle {text!r}: expected P1,P2,P3,P4,WIDTH,HEIGHT (four point ids, metres)")
    return KnownRectangle(tuple(_pixel_lookup(pixels, parts[:4], f"--rectangle {text}")), w, h,
                          ids=tuple(parts[:4]))
