"""Inputs of a rectification without surveyed coordinates (:mod:`rectify.geometric`):
marked lines, known distances and rectangles, measured distances, and their command-line
parsers (the EXIF orientation of marked pixels: :mod:`rectify.formats.photo`).

Their files are read by :mod:`rectify.formats.lines_csv` (lines, distances) and
:func:`rectify.formats.points_csv.read_pixels` (points ``id,x_px,y_px``).
Pixels are raw photo pixels, centre of the top-left pixel = (0, 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rectify.errors import PointsError, SettingsError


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


# ============================================================================ checks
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
        raise PointsError(
            f"{where}: distance {a}-{b} is already given {earlier} {seen[key]}; give each pair "
            "once (average repeated measurements)"
        )
    seen[key] = here


def _pixel_lookup(pixels, ids: Sequence[str], what: str) -> list[tuple[float, float]]:
    table = {p[0]: (float(p[1]), float(p[2])) for p in pixels}
    missing = [i for i in ids if i not in table]
    if missing:
        raise SettingsError(
            f"{what}: point(s) {', '.join(missing)} are not in the points file; the points are "
            f"{', '.join(table) or 'none'}"
        )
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
        raise SettingsError(
            f"--distance {text!r}: expected A,B,METRES[,SIGMA_M] with A and B point ids, e.g. A,B,12.30"
        )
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
    return KnownRectangle(tuple(_pixel_lookup(pixels, parts[:4], f"--rectangle {text}")), w, h, ids=tuple(parts[:4]))
