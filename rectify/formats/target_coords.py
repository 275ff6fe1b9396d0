"""The coordinate list of the targets and the seed pixels of an automatic measurement.

Coordinates file (CSV, header first, '#' lines and blank lines skipped, ',' ';' or tab):
``id, X, Y`` (facade metres) plus optional ``role`` (control [default], check, off),
``marker`` (the coded marker's id, a whole number), ``sigma_m``. Pixel columns, if any,
are ignored: this is the list of what to look for. How marker ids join the list without
a ``marker`` column is :class:`rectify.targets.coords.MarkerRule`.

Seed file: ``id, x_px, y_px`` (raw photo pixels, centre of the top-left pixel = (0, 0))
plus optional ``sigma_px``, for targets marked by hand (or from a previous solve).

Both are read through :func:`rectify.formats.text.read_numbered_lines` (size cap, no
binary); a file that is not UTF-8 is read as Latin-1, as the points CSV is.
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Collection
from typing import Literal, overload

from rectify.errors import PointsError
from rectify.formats.text import read_numbered_lines
from rectify.targets.records import TargetCoord

ROLES = ("control", "check", "off")


def _rows(path, kind: str) -> tuple[str, list[str], list[tuple[int, dict[str, str]]]]:
    """(name, lower-case header, [(line, column -> text)]) of a small CSV file of ``kind``."""
    name, _, lines = read_numbered_lines(
        path, kind, content_error=PointsError, latin1_fallback=True, hint="give the CSV file"
    )
    if not lines:
        raise PointsError(f"{name}: the file is empty; it needs a header line such as id,X,Y and one line per point")
    head_line, head = lines[0]
    delim = next((d for d in ",;\t" if d in head), ",")
    cols = [c.strip().lower() for c in next(csv.reader([head], delimiter=delim))]
    rows = []
    for lineno, t in lines[1:]:
        vals = [v.strip() for v in next(csv.reader([t], delimiter=delim))]
        rows.append((lineno, dict(zip(cols, vals + [""] * (len(cols) - len(vals))))))
    return name, cols, rows


def _need(name: str, cols: list[str], required: tuple[str, ...], what: str) -> None:
    missing = [c for c in required if c.lower() not in cols]
    if missing:
        found = ", ".join(cols) or "none"
        raise PointsError(
            f"{name}, header line: column(s) {', '.join(missing)} missing (found {found}); "
            f"a {what} needs {', '.join(required)}; fix the header line"
        )


@overload
def _num(name: str, lineno: int, col: str, text: str, optional: Literal[False] = False) -> float: ...
@overload
def _num(name: str, lineno: int, col: str, text: str, optional: bool) -> float | None: ...


def _num(name: str, lineno: int, col: str, text: str, optional: bool = False) -> float | None:
    if not text and optional:
        return None
    try:
        f = float(text.replace(",", ".") if re.fullmatch(r"[+-]?\d*,\d+", text) else text)
    except ValueError:
        raise PointsError(f"{name}, line {lineno}: column {col} has {text!r}, which is not a number") from None
    if not math.isfinite(f):
        raise PointsError(f"{name}, line {lineno}: column {col} is {text!r}; give a finite number")
    return f


def _ids(name: str, rows) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for lineno, r in rows:
        pid = r.get("id", "")
        if not pid:
            raise PointsError(f"{name}, line {lineno}: the id is empty; give every point a name")
        if pid in seen:
            raise PointsError(
                f"{name}, line {lineno}: id {pid!r} was already used on line {seen[pid]}; ids must be unique"
            )
        seen[pid] = lineno
        out.append(pid)
    return out


def read_coordinates(path) -> list[TargetCoord]:
    """Read a coordinates file (module docstring); PointsError naming file and line."""
    name, cols, rows = _rows(path, "coordinates")
    _need(name, cols, ("id", "X", "Y"), "coordinates file")
    if not rows:
        raise PointsError(f"{name}: the file has a header but no points; add one line per target")
    out: list[TargetCoord] = []
    markers: dict[int, str] = {}
    for (lineno, r), pid in zip(rows, _ids(name, rows)):
        role = (r.get("role") or "control").lower()
        if role not in ROLES:
            raise PointsError(f"{name}, line {lineno}: role {r['role']!r} is unknown; use one of {', '.join(ROLES)}")
        marker = None
        if r.get("marker"):
            if not re.fullmatch(r"\d+", r["marker"]):
                raise PointsError(
                    f"{name}, line {lineno}: marker {r['marker']!r} must be a whole number (the "
                    "coded marker's id) or empty"
                )
            marker = int(r["marker"])
            if marker in markers:
                raise PointsError(
                    f"{name}, line {lineno}: marker {marker} is already given to point "
                    f"{markers[marker]}; each marker belongs to one point"
                )
            markers[marker] = pid
        sigma_m = _num(name, lineno, "sigma_m", r.get("sigma_m", ""), optional=True)
        if sigma_m is not None and sigma_m <= 0:
            raise PointsError(f"{name}, line {lineno}: sigma_m must be positive or empty")
        out.append(
            TargetCoord(
                pid,
                _num(name, lineno, "X", r.get("x", "")),
                _num(name, lineno, "Y", r.get("y", "")),
                role,
                marker,
                sigma_m,
                lineno,
            )
        )
    return out


def read_seeds(
    path, listed_in: tuple[str, Collection[str]] | None = None
) -> list[tuple[str, float, float, float | None]]:
    """Read seed pixels: [(id, u, v, sigma_px or None)], raw photo pixels.

    listed_in : (the coordinates file's name, its target ids): a seed whose id is not among
    them is refused with its line and both files named."""
    name, cols, rows = _rows(path, "seed")
    _need(name, cols, ("id", "x_px", "y_px"), "seed file")
    if not rows:
        raise PointsError(f"{name}: the file has a header but no seeds; mark at least four targets")
    out: list[tuple[str, float, float, float | None]] = []
    for (lineno, r), pid in zip(rows, _ids(name, rows)):
        if listed_in is not None and pid not in listed_in[1]:
            raise PointsError(
                f"{name}, line {lineno}: seed {pid} is not in the coordinates file {listed_in[0]}; seeds name "
                f"targets of it: correct the id, or add the target to {os.path.basename(listed_in[0])}"
            )
        s = _num(name, lineno, "sigma_px", r.get("sigma_px", ""), optional=True)
        if s is not None and s <= 0:
            raise PointsError(f"{name}, line {lineno}: sigma_px must be positive or empty")
        u = _num(name, lineno, "x_px", r.get("x_px", ""))
        out.append((pid, u, _num(name, lineno, "y_px", r.get("y_px", "")), s))
    return out
