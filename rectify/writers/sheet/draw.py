"""Drawing primitives of the PDF sheet (:mod:`rectify.writers.sheet.pdf`), on a reportlab canvas.

Every function works in paper millimetres: the page's canvas is scaled once
(:func:`start_page`), so a length here is a length on the printed sheet. Text uses Bitstream
Vera, the TrueType font shipped inside reportlab, embedded (subset) in the PDF: no system
font is needed and the sheet looks the same in every viewer.
"""

from __future__ import annotations

import math
import os
from datetime import UTC, datetime

from rectify.errors import SettingsError
from rectify.writers.sheet.layout import MM_PER_PT, Box

FONT, FONT_BOLD = "RectifySans", "RectifySans-Bold"
INK = (0.0, 0.0, 0.0)
CONTROL_RGB = (0.85, 0.0, 0.0)
CHECK_RGB = (0.0, 0.25, 0.85)
OUTLIER_RGB = (0.95, 0.45, 0.0)
RESIDUAL_RGB = (0.85, 0.0, 0.55)
ELEMENT_RGB = (0.0, 0.55, 0.45)
PASS_RGB, FAIL_RGB, NONE_RGB = (0.1, 0.55, 0.2), (0.8, 0.1, 0.1), (0.45, 0.45, 0.45)
PT_PER_MM = 1.0 / MM_PER_PT


def register_fonts() -> None:
    """Register Vera / Vera Bold (TrueType, from reportlab's own fonts folder) once."""
    import reportlab  # reportlab: ~0.1 s to import, only when a sheet is drawn (start-up of `rectify image`)
    from reportlab.pdfbase import pdfmetrics
    from reportlab.pdfbase.ttfonts import TTFont

    if FONT in pdfmetrics.getRegisteredFontNames():
        return
    folder = os.path.join(os.path.dirname(reportlab.__file__), "fonts")
    pdfmetrics.registerFont(TTFont(FONT, os.path.join(folder, "Vera.ttf")))
    pdfmetrics.registerFont(TTFont(FONT_BOLD, os.path.join(folder, "VeraBd.ttf")))


def creation_time(environ=os.environ) -> datetime:
    """The time a PDF is stamped with, in UTC: ``SOURCE_DATE_EPOCH`` (whole seconds since
    1970-01-01 UTC, the reproducible-builds convention) when it is set, else now.

    Raises SettingsError when ``SOURCE_DATE_EPOCH`` is set but is not a whole number of seconds
    (that convention asks a build to stop rather than guess).
    """
    raw = environ.get("SOURCE_DATE_EPOCH", "").strip()
    if not raw:
        return datetime.now(UTC)
    if not raw.isdigit() or len(raw) > 11:
        raise SettingsError(
            f"SOURCE_DATE_EPOCH must be whole seconds since 1970-01-01 UTC (e.g. 1767225600), got {raw!r}; "
            "unset it to stamp the PDF with the current time"
        )
    return datetime.fromtimestamp(int(raw), UTC)


def stamp_date(c, when: datetime) -> None:
    """Write ``when`` (aware datetime) as the /CreationDate and /ModDate of canvas ``c``'s PDF.

    The canvases are made in reportlab's invariant mode (no time-seeded document id, no
    comments), which alone would date every PDF 2000-01-01: the date is set here instead.
    """
    stamp = when.astimezone(UTC).strftime("D:%Y%m%d%H%M%S+00'00'")
    c.setDateFormatter(lambda *_ymdhms: stamp)


def start_page(c) -> None:
    """Scale the page so that one unit is one paper millimetre."""
    c.scale(PT_PER_MM, PT_PER_MM)
    c.setLineCap(0)
    c.setLineJoin(1)


def text_width(s: str, size_mm: float, bold: bool = False) -> float:
    from reportlab.pdfbase import pdfmetrics  # heavy third-party: see register_fonts

    return pdfmetrics.stringWidth(s, FONT_BOLD if bold else FONT, size_mm)


def text(
    c,
    s: str,
    x: float,
    y: float,
    size: float = 2.5,
    *,
    bold: bool = False,
    align: str = "left",
    rgb=INK,
    angle: float = 0.0,
    halo: bool = False,
) -> None:
    """One line of text at (x, y) mm (baseline); align left|centre|right; optional white halo
    (for labels over the photo)."""
    font = FONT_BOLD if bold else FONT
    w = text_width(s, size, bold=bold)
    dx = {"left": 0.0, "centre": -w / 2, "right": -w}[align]
    c.saveState()
    c.translate(x, y)
    if angle:
        c.rotate(angle)
    if halo:  # render mode is graphics state: keep it inside q ... Q
        c.saveState()
        c.setStrokeColorRGB(1, 1, 1)
        c.setLineWidth(0.25 * size)
        t = c.beginText(dx, 0)
        t.setFont(font, size)
        t.setTextRenderMode(1)
        t.textOut(s)
        c.drawText(t)
        c.restoreState()
    c.setFillColorRGB(*rgb)
    t = c.beginText(dx, 0)
    t.setFont(font, size)
    t.textOut(s)
    c.drawText(t)
    c.restoreState()


def fit_text(
    c,
    s: str,
    box: Box,
    size: float = 2.5,
    *,
    bold: bool = False,
    min_size: float = 1.6,
    pad: float = 1.2,
    rgb=INK,
    top: float | None = None,
) -> None:
    """Text inside ``box``: wrapped to its width, shrunk down to min_size to fit its height.
    ``top`` : baseline of the first line (default: one line below the box's top)."""
    from reportlab.lib.utils import simpleSplit  # heavy third-party: see register_fonts

    font = FONT_BOLD if bold else FONT
    width = box.w - 2 * pad
    size_now = size
    while True:
        lines = simpleSplit(s, font, size_now, width)
        y_first = (box.y1 - pad - size_now * 0.8) if top is None else top
        if y_first - (len(lines) - 1) * size_now * 1.15 >= box.y0 + pad * 0.6 or size_now <= min_size:
            break
        size_now = max(min_size, size_now * 0.9)
    for k, line in enumerate(lines):
        y = y_first - k * size_now * 1.15
        if y < box.y0:
            break
        text(c, line, box.x0 + pad, y, size_now, bold=bold, rgb=rgb)


def rect(c, b: Box, width: float = 0.25, fill=None, stroke=INK) -> None:
    c.setLineWidth(width)
    if fill is not None:
        c.setFillColorRGB(*fill)
    if stroke is not None:
        c.setStrokeColorRGB(*stroke)
    c.rect(b.x0, b.y0, b.w, b.h, stroke=int(stroke is not None), fill=int(fill is not None))


def line(c, x0, y0, x1, y1, width: float = 0.25, rgb=INK, dash=None) -> None:
    c.setLineWidth(width)
    c.setStrokeColorRGB(*rgb)
    c.setDash(*(dash or ([], 0)))
    c.line(x0, y0, x1, y1)
    c.setDash([], 0)


def haloed_line(c, x0, y0, x1, y1, width: float = 0.18, rgb=INK) -> None:
    """A line readable on any photo: white under, coloured over."""
    line(c, x0, y0, x1, y1, width + 0.3, (1, 1, 1))
    line(c, x0, y0, x1, y1, width, rgb)


def arrow(c, x0, y0, x1, y1, width: float = 0.25, rgb=INK, head: float = 1.2) -> None:
    """A line from (x0, y0) to (x1, y1) with a filled head at the end (mm)."""
    L = math.hypot(x1 - x0, y1 - y0)
    if L < 1e-6:
        return
    ux, uy = (x1 - x0) / L, (y1 - y0) / L
    h = min(head, 0.6 * L)
    bx, by = x1 - ux * h, y1 - uy * h
    haloed_line(c, x0, y0, bx, by, width, rgb)
    c.setFillColorRGB(*rgb)
    c.setStrokeColorRGB(1, 1, 1)
    c.setLineWidth(0.1)
    p = c.beginPath()
    p.moveTo(x1, y1)
    p.lineTo(bx - uy * h * 0.4, by + ux * h * 0.4)
    p.lineTo(bx + uy * h * 0.4, by - ux * h * 0.4)
    p.close()
    c.drawPath(p, stroke=1, fill=1)


def point_symbol(c, role: str, x: float, y: float, size: float = 2.2) -> None:
    """Control: triangle; check: circle with a cross; dropped or outlier: a cross in a square."""
    c.setLineWidth(0.45)
    c.setStrokeColorRGB(1, 1, 1)
    for halo in (True, False):
        w = 0.6 if halo else 0.25
        rgb = (1, 1, 1) if halo else {"control": CONTROL_RGB, "check": CHECK_RGB}.get(role, OUTLIER_RGB)
        c.setLineWidth(w)
        c.setStrokeColorRGB(*rgb)
        r = size / 2
        if role == "control":
            p = c.beginPath()
            p.moveTo(x, y + r)
            p.lineTo(x - r * 0.866, y - r / 2)
            p.lineTo(x + r * 0.866, y - r / 2)
            p.close()
            c.drawPath(p, stroke=1, fill=0)
        elif role == "check":
            c.circle(x, y, r * 0.8, stroke=1, fill=0)
            c.line(x - r * 0.5, y, x + r * 0.5, y)
            c.line(x, y - r * 0.5, x, y + r * 0.5)
        else:
            c.rect(x - r * 0.7, y - r * 0.7, r * 1.4, r * 1.4, stroke=1, fill=0)
            c.line(x - r * 0.7, y - r * 0.7, x + r * 0.7, y + r * 0.7)
            c.line(x - r * 0.7, y + r * 0.7, x + r * 0.7, y - r * 0.7)
    c.setFillColorRGB(*{"control": CONTROL_RGB, "check": CHECK_RGB}.get(role, OUTLIER_RGB))
    c.circle(x, y, 0.18, stroke=0, fill=1)


def scale_bar(c, x: float, y: float, length_m: float, mm_per_m: float, scale: float) -> float:
    """A scale bar of length_m facade metres with its left end at (x, y) mm; returns its width, mm.

    Four or five alternating black and white parts, labelled in metres, the scale written below."""
    L = length_m * mm_per_m
    lead = round(length_m / 10 ** math.floor(math.log10(length_m)))
    n = 4 if lead == 2 else 5  # parts of 1-2-5 lengths: 2 m in 0.5 m, 5 m in 1 m
    h = 1.6
    c.setLineWidth(0.2)
    c.setStrokeColorRGB(*INK)
    for k in range(n):
        c.setFillColorRGB(*((0, 0, 0) if k % 2 == 0 else (1, 1, 1)))
        c.rect(x + k * L / n, y, L / n, h, stroke=1, fill=1)
    for k in range(n + 1):
        text(c, f"{length_m * k / n:g}", x + k * L / n, y + h + 0.9, 1.8 if 0 < k < n else 2.0, align="centre")
    text(c, "m", x + L + 2.0, y + h + 0.9, 2.0)
    text(c, f"scale 1:{scale:g}  (1 m = {mm_per_m:g} mm)", x, y - 3.0, 2.0)
    return L


def up_arrow(c, x: float, y: float, h: float = 10.0) -> None:
    """The facade's up direction (+Y), the "north arrow" of an elevation."""
    c.setFillColorRGB(*INK)
    c.setStrokeColorRGB(*INK)
    c.setLineWidth(0.25)
    p = c.beginPath()
    p.moveTo(x, y + h)
    p.lineTo(x - h * 0.22, y + h * 0.35)
    p.lineTo(x, y + h * 0.5)
    p.close()
    c.drawPath(p, stroke=1, fill=1)
    p = c.beginPath()
    p.moveTo(x, y + h)
    p.lineTo(x + h * 0.22, y + h * 0.35)
    p.lineTo(x, y + h * 0.5)
    p.close()
    c.drawPath(p, stroke=1, fill=0)
    c.line(x, y, x, y + h * 0.5)
    text(c, "up (+Y)", x, y - 2.6, 2.0, align="centre")


def key_plan(c, box: Box, facade, tiles, current: int) -> None:
    """The facade outline split into its sheets, numbered, the current one shaded."""
    X0, Y0, X1, Y1 = facade
    k = min((box.w - 2) / (X1 - X0), (box.h - 5) / (Y1 - Y0))
    ox = box.x0 + (box.w - (X1 - X0) * k) / 2
    oy = box.y0 + 1.0

    def p(X, Y):
        return ox + (X - X0) * k, oy + (Y - Y0) * k

    for t in tiles:
        a, b = p(t.extent[0], t.extent[1]), p(t.extent[2], t.extent[3])
        fill = (0.75, 0.75, 0.75) if t.number == current else None
        rect(c, Box(a[0], a[1], b[0], b[1]), 0.15, fill=fill)
        text(
            c, str(t.number), (a[0] + b[0]) / 2, (a[1] + b[1]) / 2 - 0.7, 2.0, align="centre", bold=t.number == current
        )
    a, b = p(X0, Y0), p(X1, Y1)
    rect(c, Box(a[0], a[1], b[0], b[1]), 0.35)
    text(c, "key plan (sheets)", box.x0 + box.w / 2, box.y1 - 2.4, 2.0, align="centre", bold=True)


def field(c, b: Box, label: str, value: str, size: float = 2.6, *, bold: bool = False, rgb=INK) -> None:
    """One title-block cell: its frame, a small label on top, the value below (wrapped to fit)."""
    rect(c, b, 0.2)
    text(c, label, b.x0 + 1.2, b.y1 - 2.0, 1.6, rgb=(0.35, 0.35, 0.35))
    fit_text(c, value, Box(b.x0, b.y0, b.x1, b.y1 - 2.2), size, bold=bold, rgb=rgb)


def colour_ramp(t: float) -> tuple[float, float, float]:
    """0..1 -> green, yellow, red (the GSD picture: at or under design, then coarser)."""
    t = min(1.0, max(0.0, float(t)))
    stops = [(0.0, (0.16, 0.6, 0.25)), (0.5, (0.98, 0.85, 0.2)), (1.0, (0.82, 0.12, 0.1))]
    for (t0, c0), (t1, c1) in zip(stops, stops[1:]):
        if t <= t1:
            f = (t - t0) / (t1 - t0)
            return (c0[0] + (c1[0] - c0[0]) * f, c0[1] + (c1[1] - c0[1]) * f, c0[2] + (c1[2] - c0[2]) * f)
    return stops[-1][1]
