"""Paper, scale and tiling of a drawing sheet (the maths of :mod:`rectify.writers.sheet.pdf`).

Paper coordinates are millimetres with the origin at the bottom-left corner of the sheet,
x to the right and y up (PDF's convention, in mm instead of points). Facade coordinates
are metres, X right and Y up (docs/ARCHITECTURE.md). At a drawing scale 1:N one facade metre is
exactly ``1000 / N`` mm on paper; nothing here ever changes that factor: a facade that
does not fit the drawing area at 1:N is split over several sheets (:func:`tile_facade`).

Sheet layout (ISO 5457 margins: 20 mm on the left for binding, 10 mm elsewhere):

- ``border``: the frame line;
- ``band``: a strip along the bottom of the frame for the title block (ISO 7200 width,
  180 mm), the legend, the scale bar, the up arrow and the key plan;
- ``drawing``: the rest of the frame less a margin for the grid's tick labels; the
  facade (or one tile of it) is drawn here at scale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rectify.errors import SettingsError
from rectify.paper import oriented

MM_PER_PT = 25.4 / 72.0
MARGIN_LEFT_MM, MARGIN_MM = 20.0, 10.0  # ISO 5457: binding edge, other edges
LABEL_MARGIN_MM = 7.0  # room for the grid's tick labels around the drawing
TITLE_W_MM, TITLE_H_MM = 180.0, 62.0  # ISO 7200 title block width; our fields' height
SIDE_MIN_W_MM = 110.0  # legend, scale bar and key plan beside the title block
OVERLAP_MM = 10.0  # paper overlap between neighbouring sheets
MAX_SHEETS = 200


@dataclass(frozen=True)
class Box:
    """A rectangle on paper, mm: (x0, y0) bottom-left, (x1, y1) top-right."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0

    def inset(self, d: float) -> Box:
        return Box(self.x0 + d, self.y0 + d, self.x1 - d, self.y1 - d)


@dataclass(frozen=True)
class SheetFrame:
    """Where things go on one sheet; every box in paper mm (see the module docstring).

    ``side`` is the part of the band left of the title block (legend, scale bar, key plan);
    on a narrow sheet (A3 and A4 portrait) it is a strip above the title block instead, and
    ``spare`` the room left of the title block (key plan; None when under 40 mm wide).
    """

    width: float
    height: float
    border: Box
    band: Box
    title: Box
    side: Box
    drawing: Box
    spare: Box | None = None


def sheet_frame(width: float, height: float) -> SheetFrame:
    """The layout of a width x height mm sheet; SettingsError when it is too small to draw on."""
    border = Box(MARGIN_LEFT_MM, MARGIN_MM, width - MARGIN_MM, height - MARGIN_MM)
    if border.w < TITLE_W_MM:
        raise SettingsError(
            f"paper {width:g} x {height:g} mm is too narrow for the {TITLE_W_MM:g} mm title block; use A4 or larger"
        )
    title = Box(border.x1 - TITLE_W_MM, border.y0, border.x1, border.y0 + TITLE_H_MM)
    if title.x0 - border.x0 >= SIDE_MIN_W_MM:
        side = Box(border.x0, border.y0, title.x0, title.y1)
        band = Box(border.x0, border.y0, border.x1, title.y1)
        spare = None
    else:
        side = Box(border.x0, title.y1, border.x1, title.y1 + 34.0)
        band = Box(border.x0, border.y0, border.x1, side.y1)
        spare = Box(border.x0, border.y0, title.x0, title.y1) if title.x0 - border.x0 >= 40 else None
    drawing = Box(
        border.x0 + LABEL_MARGIN_MM, band.y1 + LABEL_MARGIN_MM, border.x1 - LABEL_MARGIN_MM, border.y1 - LABEL_MARGIN_MM
    )
    if drawing.w < 40 or drawing.h < 40:
        raise SettingsError(
            f"paper {width:g} x {height:g} mm leaves no room to draw beside the title block; use a larger paper"
        )
    return SheetFrame(width, height, border, band, title, side, drawing, spare)


@dataclass(frozen=True)
class Tile:
    """One sheet's part of the facade.

    number : 1-based sheet number, row by row from the top left; row, col : 0-based (row 0 on top)
    extent : (X0, Y0, X1, Y1) facade metres drawn on this sheet (including the overlaps)
    origin_mm : (x, y) paper mm of the facade point (X0, Y1), the tile's top-left corner
    """

    number: int
    row: int
    col: int
    extent: tuple[float, float, float, float]
    origin_mm: tuple[float, float]


@dataclass(frozen=True)
class Tiling:
    """The facade at 1:N on sheets of one size.

    scale : N; mm_per_m : 1000 / N (paper mm per facade metre, exact)
    frame : the layout of every sheet; rows, cols : sheets down and across
    tiles : (rows * cols) :class:`Tile`, by number; overlap_m : facade metres shown on both
    of two neighbouring sheets (``OVERLAP_MM`` on paper; 0 on a single sheet)
    facade : (X0, Y0, X1, Y1) metres of the whole facade
    """

    scale: float
    mm_per_m: float
    frame: SheetFrame
    rows: int
    cols: int
    tiles: tuple[Tile, ...]
    overlap_m: float
    facade: tuple[float, float, float, float]

    def to_paper(self, tile: Tile, X, Y):
        """Facade metres -> paper mm on ``tile``'s sheet (numbers or numpy arrays)."""
        return (
            tile.origin_mm[0] + (X - tile.extent[0]) * self.mm_per_m,
            tile.origin_mm[1] - (tile.extent[3] - Y) * self.mm_per_m,
        )

    def neighbours(self, tile: Tile) -> dict[str, Tile]:
        """The tiles right, left, above and below ``tile`` (keys "right", "left", "up", "down")."""
        out = {}
        for key, dr, dc in (("right", 0, 1), ("left", 0, -1), ("up", -1, 0), ("down", 1, 0)):
            r, c = tile.row + dr, tile.col + dc
            if 0 <= r < self.rows and 0 <= c < self.cols:
                out[key] = self.tiles[r * self.cols + c]
        return out


def _split(lo: float, hi: float, room_m: float, overlap_m: float) -> list[tuple[float, float]]:
    """Equal pieces of [lo, hi] of at most room_m each, neighbours overlapping by overlap_m."""
    length = hi - lo
    if length <= room_m * (1 + 1e-12):
        return [(lo, hi)]
    n = math.ceil((length - overlap_m) / (room_m - overlap_m) - 1e-12)
    piece = (length + (n - 1) * overlap_m) / n
    step = piece - overlap_m
    return [(lo + i * step, min(hi, lo + i * step + piece)) for i in range(n)]


def tile_facade(extent, scale: float, paper: tuple[float, float], orientation: str = "auto") -> Tiling:
    """Split the facade ``extent`` (X0, Y0, X1, Y1) m at 1:``scale`` over sheets of ``paper`` mm.

    orientation : "landscape", "portrait" or "auto" (the one needing fewer sheets; on a tie
    the one whose drawing area the facade fills best). The facade is never shrunk: each
    sheet shows at most its drawing area's worth of facade at 1:scale, neighbouring sheets
    overlap by ``OVERLAP_MM`` on paper, and each tile is centred in the drawing area.
    SettingsError when more than ``MAX_SHEETS`` sheets would be needed.
    """
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale >= 1):
        raise SettingsError(f"scale 1:{scale!r}: the denominator must be a number >= 1")
    X0, Y0, X1, Y1 = (float(v) for v in extent)
    if not (X1 > X0 and Y1 > Y0):
        raise SettingsError(f"facade extent {extent!r} is empty")
    if orientation == "auto":
        options = [_tiling((X0, Y0, X1, Y1), scale, oriented(paper, o)) for o in ("landscape", "portrait")]
        best = min(options, key=lambda t: (len(t.tiles), -_fill(t)))
    else:
        best = _tiling((X0, Y0, X1, Y1), scale, oriented(paper, orientation))
    if len(best.tiles) > MAX_SHEETS:
        raise SettingsError(
            f"the facade ({X1 - X0:.2f} x {Y1 - Y0:.2f} m) at 1:{scale:g} would need "
            f"{len(best.tiles)} sheets of {best.frame.width:g} x {best.frame.height:g} mm "
            f"(at most {MAX_SHEETS}); choose a smaller scale (larger N) or a larger paper"
        )
    return best


def _fill(t: Tiling) -> float:
    X0, Y0, X1, Y1 = t.tiles[0].extent
    d = t.frame.drawing
    return min((X1 - X0) * t.mm_per_m / d.w, (Y1 - Y0) * t.mm_per_m / d.h)


def _tiling(extent, scale: float, size: tuple[float, float]) -> Tiling:
    frame = sheet_frame(*size)
    mm_per_m = 1000.0 / scale
    d = frame.drawing
    room_x, room_y = d.w / mm_per_m, d.h / mm_per_m
    X0, Y0, X1, Y1 = extent
    fits = (X1 - X0) <= room_x * (1 + 1e-12) and (Y1 - Y0) <= room_y * (1 + 1e-12)
    overlap = 0.0 if fits else OVERLAP_MM / mm_per_m
    if overlap >= 0.5 * min(room_x, room_y):
        raise SettingsError(f"paper {size[0]:g} x {size[1]:g} mm is too small to split the facade on")
    cols = _split(X0, X1, room_x, overlap)
    rows = _split(Y0, Y1, room_y, overlap)[::-1]  # row 0 is the top of the facade
    tiles: list[Tile] = []
    for r, (ty0, ty1) in enumerate(rows):
        for c, (tx0, tx1) in enumerate(cols):
            w_mm, h_mm = (tx1 - tx0) * mm_per_m, (ty1 - ty0) * mm_per_m
            origin = (d.x0 + 0.5 * (d.w - w_mm), d.y1 - 0.5 * (d.h - h_mm))
            tiles.append(Tile(len(tiles) + 1, r, c, (tx0, ty0, tx1, ty1), origin))
    return Tiling(float(scale), mm_per_m, frame, len(rows), len(cols), tuple(tiles), overlap, tuple(extent))


# ============================================================================ nice numbers
def nice_floor(x: float) -> float:
    """The largest 1, 2 or 5 x 10^n not above x > 0."""
    e = math.floor(math.log10(x))
    m = max(s for s in (1, 2, 5, 10) if s <= x / 10**e * (1 + 1e-12))
    return m * 10.0**e


def nice_ceil(x: float) -> float:
    """The smallest 1, 2 or 5 x 10^n not below x > 0."""
    e = math.floor(math.log10(x))
    m = min(s for s in (1, 2, 5, 10) if s >= x / 10**e * (1 - 1e-12))
    return m * 10.0**e


def grid_step_m(scale: float, min_spacing_mm: float = 20.0) -> float:
    """Grid spacing in facade metres: the smallest 1-2-5 step at least min_spacing_mm apart on paper."""
    return nice_ceil(min_spacing_mm * scale / 1000.0)


def grid_values(lo: float, hi: float, step: float) -> list[float]:
    """Multiples of step in [lo, hi] (rounded to the step's decimals)."""
    k0, k1 = math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9)
    digits = max(0, -math.floor(math.log10(step)) + 1)
    return [round(k * step, digits) for k in range(k0, k1 + 1)]


def scale_bar_m(scale: float, max_mm: float = 60.0) -> float:
    """Length of the scale bar, facade metres: a 1-2-5 length at most max_mm on paper."""
    return nice_floor(max_mm * scale / 1000.0)


def residual_exaggeration(max_residual_m: float, scale: float, target_mm: float = 8.0) -> float:
    """Factor k (1-2-5, >= 1) so that the largest residual vector draws at most target_mm long."""
    if not (max_residual_m > 0):
        return 1.0
    return max(1.0, nice_floor(target_mm * scale / 1000.0 / max_residual_m))
