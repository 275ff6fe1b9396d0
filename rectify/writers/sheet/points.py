"""The sheet's second page: point table, accuracy figures and the GSD picture (:mod:`rectify.writers.sheet.pdf`).

Same paper as the drawing sheets, paper millimetres (the canvas is scaled by
:func:`rectify.writers.sheet.draw.start_page`). The table runs on over more pages when it
is long; the GSD picture goes to the right of the table, or on its own page on a narrow
sheet. Above :data:`~rectify.writers.shown_points.POINT_CAP` points the table lists the points
the drawing shows, and says so under the figures.
"""

from __future__ import annotations

import numpy as np
from PIL import Image

from rectify.formats.report_json import Report
from rectify.spatial.relief import REFERENCE_DEPTHS_M
from rectify.writers.report_relief import allowance_image
from rectify.writers.sheet import draw as d
from rectify.writers.sheet.data import finite, point_flag, sheet_points
from rectify.writers.sheet.layout import Box, SheetFrame, grid_values, nice_ceil
from rectify.writers.shown_points import cap_note, density_cells, shown_points

COLUMNS = (
    ("id", 24.0, "left"),
    ("role", 16.0, "left"),
    ("X m", 18.0, "right"),
    ("Y m", 18.0, "right"),
    ("vX mm", 15.0, "right"),
    ("vY mm", 15.0, "right"),
    ("|v| mm", 15.0, "right"),
    ("LOO mm", 15.0, "right"),
    ("flag", 34.0, "left"),
)
ROW_MM = 4.2
TABLE_W = sum(w for _, w, _ in COLUMNS)
PICTURE_MIN_W = 100.0


def _mm(v, digits: int = 1) -> str:
    return "" if v is None else f"{v * 1000:.{digits}f}"


def _row(p) -> list[str]:
    vx, vy = p.residual
    return [
        p.id,
        p.role,
        f"{p.X:.3f}",
        f"{p.Y:.3f}",
        _mm(finite(vx)),
        _mm(finite(vy)),
        _mm(finite(p.residual_m)),
        _mm(finite(p.loo_residual_m)),
        point_flag(p),
    ]


def _stat_lines(report: Report) -> list[str]:
    st = report.get("statistics") or {}
    out = []
    s0 = report.get("sigma0_m")
    out.append(
        f"redundancy r = {report.get('redundancy', '-')}, a-posteriori sigma0 = "
        f"{'-' if s0 is None else f'{s0 * 1000:.2f} mm'}"
    )
    for role in ("control", "check"):
        s = st.get(role) or {}
        if s.get("n"):
            out.append(
                f"{role}: n = {s['n']}, RMSE X {_mm(s.get('rmse_x'), 2)}, Y {_mm(s.get('rmse_y'), 2)}, "
                f"radial {_mm(s.get('rmse_r'), 2)} mm, max |v| {_mm(s.get('max_r'), 2)} mm"
            )
    if report.get("ce90_m") is not None:
        out.append(
            f"CE90 {_mm(report.data['ce90_m'], 2)} mm, NSSDA 95 % {_mm(report.get('nssda95_m'), 2)} mm "
            f"(from {report.get('accuracy_from', '-')} points, circular normal errors assumed)"
        )
    for w in list(report.get("warnings") or [])[:4]:
        out.append(f"warning: {w}")
    return out


def _cap_lines(report: Report) -> list[str]:
    """The cap sentence in two lines when the sheet shows fewer points than the report has
    (:func:`rectify.writers.shown_points.shown_points`, applied by the caller too); else none."""
    note = cap_note(shown_points(sheet_points(report)))
    head, _, tail = note.partition("; ")
    return [head + ";", tail] if note else []


def _table_page(c, box: Box, rows: list[list[str]], first: int) -> int:
    """Draw rows[first:] that fit in box; return the index after the last drawn."""
    x = box.x0
    y = box.y1
    d.rect(c, Box(x, y - ROW_MM, x + TABLE_W, y), 0.2, fill=(0.88, 0.88, 0.88))
    cx = x
    for name, w, align in COLUMNS:
        tx = cx + 1.0 if align == "left" else cx + w - 1.0
        d.text(c, name, tx, y - ROW_MM + 1.3, 2.1, bold=True, align=align)
        cx += w
    y -= ROW_MM
    i = first
    while i < len(rows) and y - ROW_MM >= box.y0:
        if (i - first) % 2:
            d.rect(c, Box(x, y - ROW_MM, x + TABLE_W, y), 0, fill=(0.955, 0.955, 0.955), stroke=None)
        cx = x
        for (name, w, align), val in zip(COLUMNS, rows[i]):
            tx = cx + 1.0 if align == "left" else cx + w - 1.0
            rgb = d.FAIL_RGB if name == "flag" and val else d.INK
            d.text(c, val, tx, y - ROW_MM + 1.3, 2.0, align=align, rgb=rgb)
            cx += w
        y -= ROW_MM
        i += 1
    d.line(c, x, y, x + TABLE_W, y, 0.2)
    return i


def draw_points_pages(c, frame: SheetFrame, report: Report, points, gsd, *, title: str) -> int:
    """Point table, figures and GSD picture on as many pages as needed; returns the page count."""
    b = frame.border
    rows = [_row(p) for p in points]
    right = Box(b.x0 + 5 + TABLE_W + 10, b.y0 + 6, b.x1 - 5, b.y1 - 16)
    picture_here = gsd is not None and right.w >= PICTURE_MIN_W
    pages, i = 0, 0
    while True:
        d.start_page(c)
        d.rect(c, b, 0.5)
        part = f" (continued, {pages + 1})" if pages else ""
        d.text(c, f"Points, accuracy and resolution: {title}{part}", b.x0 + 5, b.y1 - 8, 3.4, bold=True)
        stats = _stat_lines(report) + _cap_lines(report) if pages == 0 else []
        top = b.y1 - 16
        for k, s in enumerate(stats):
            d.text(c, s, b.x0 + 5, top - k * 3.6, 2.2)
        table = Box(b.x0 + 5, b.y0 + 6, b.x0 + 5 + TABLE_W, top - len(stats) * 3.6 - 3)
        i = _table_page(c, table, rows, i)
        if pages == 0 and picture_here:
            gsd_picture(c, right, report, gsd, points)
        pages += 1
        c.showPage()
        if i >= len(rows):
            break
    if gsd is not None and not picture_here:
        d.start_page(c)
        d.rect(c, b, 0.5)
        d.text(c, f"Resolution: {title}", b.x0 + 5, b.y1 - 8, 3.4, bold=True)
        gsd_picture(c, Box(b.x0 + 5, b.y0 + 6, b.x1 - 5, b.y1 - 16), report, gsd, points)
        c.showPage()
        pages += 1
    relief = report.get("relief")
    if isinstance(relief, dict) and relief.get("pose_known") and relief.get("tolerance_m"):
        d.start_page(c)
        d.rect(c, b, 0.5)
        d.text(c, f"Relief allowance: {title}", b.x0 + 5, b.y1 - 8, 3.4, bold=True)
        relief_picture(c, Box(b.x0 + 5, b.y0 + 6, b.x1 - 5, b.y1 - 16), relief, points)
        c.showPage()
        pages += 1
    return pages + _density_page(c, frame, report, title)


#: Cells across the facade of the density pictures drawn above the point cap.
DENSITY_CELLS = 64


def _density_page(c, frame: SheetFrame, report: Report, title: str) -> int:
    """Above the point cap, a page with the density of all points over the facade and the
    median |v| per cell (the points not drawn one by one); returns the pages drawn (0 or 1)."""
    pts = sheet_points(report)
    if not shown_points(pts).capped:
        return 0
    xy = np.array([(p.X, p.Y) for p in pts], float)
    res = np.array([np.nan if finite(p.residual_m) is None else p.residual_m * 1000 for p in pts], float)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = np.where(hi - lo > 0, 0.0, 0.5)  # a line of points still gets an area
    extent = (lo[0] - pad[0], lo[1] - pad[1], hi[0] + pad[0], hi[1] + pad[1])
    count, median = density_cells(xy, res, extent, DENSITY_CELLS)
    b = frame.border
    d.start_page(c)
    d.rect(c, b, 0.5)
    d.text(c, f"Point density and residuals: {title}", b.x0 + 5, b.y1 - 8, 3.4, bold=True)
    d.text(c, cap_note(shown_points(pts)), b.x0 + 5, b.y1 - 13, 2.2)
    mid = (b.x0 + b.x1) / 2
    _cells_picture(c, Box(b.x0 + 12, b.y0 + 10, mid - 6, b.y1 - 20), count, extent, "points per cell", "points")
    _cells_picture(c, Box(mid + 10, b.y0 + 10, b.x1 - 6, b.y1 - 20), median, extent, "median |v| per cell", "mm")
    c.showPage()
    return 1


def _cells_picture(c, box: Box, cells: np.ndarray, extent, name: str, unit: str) -> None:
    """``cells`` (rows, cols; row 0 at Y0, NaN: no point) as a small image over ``extent`` metres
    on the sequential ramp, with metre ticks and its range."""
    from reportlab.lib.utils import ImageReader  # reportlab, ~0.1 s to import: only when drawn (start-up)

    X0, Y0, X1, Y1 = extent
    k = min(box.w / (X1 - X0), (box.h - 12) / (Y1 - Y0))
    ox, oy = box.x0, box.y1 - 6 - (Y1 - Y0) * k

    def p(X, Y):
        return ox + (X - X0) * k, oy + (Y - Y0) * k

    seen = np.isfinite(cells)
    lo, hi = (float(np.nanmin(cells)), float(np.nanmax(cells))) if seen.any() else (0.0, 1.0)
    ramp = np.array([d.colour_ramp(x) for x in np.linspace(0, 1, 256)]) * 255
    t = np.clip((np.where(seen, cells, lo) - lo) / ((hi - lo) or 1.0), 0, 1)
    rgb = np.full(cells.shape + (3,), 217, np.uint8)
    rgb[seen] = np.round(ramp[np.round(t[seen] * 255).astype(int)]).astype(np.uint8)
    a, b = p(X0, Y0), p(X1, Y1)
    c.drawImage(
        ImageReader(Image.fromarray(np.ascontiguousarray(rgb[::-1]), "RGB")), a[0], a[1], b[0] - a[0], b[1] - a[1]
    )
    _axes(c, p, extent, k)
    d.text(c, f"{name[0].upper()}{name[1:]}", box.x0, box.y1 - 3, 2.6, bold=True)
    d.text(c, f"{lo:.3g} (green) to {hi:.3g} {unit} (red); grey: no point", a[0], a[1] - 8, 2.0)


def _axes(c, p, extent, k: float) -> None:
    """Frame and metre ticks (about 15 mm apart) of a small facade picture; p: metres -> mm."""
    X0, Y0, X1, Y1 = extent
    a, b = p(X0, Y0), p(X1, Y1)
    d.rect(c, Box(a[0], a[1], b[0], b[1]), 0.25)
    step = nice_ceil(15.0 / k)
    for X in grid_values(X0, X1, step):
        x, _ = p(X, Y0)
        d.line(c, x, a[1], x, a[1] - 1.5, 0.2)
        d.text(c, f"{X:g}", x, a[1] - 4.0, 1.9, align="centre")
    for Y in grid_values(Y0, Y1, step):
        _, y = p(X0, Y)
        d.line(c, a[0], y, a[0] - 1.5, y, 0.2)
        d.text(c, f"{Y:g}", a[0] - 2.5, y - 0.7, 1.9, align="right")


def _gsd_t(v: float, lo: float, hi: float, design: float | None) -> float:
    """Colour position 0..1: with a design GSD, green up to it, yellow to red up to twice it."""
    if design:
        return 0.0 if v <= design * (1 + 1e-9) else 0.5 + 0.5 * min(1.0, v / design - 1.0)
    return 0.0 if hi <= lo else (v - lo) / (hi - lo)


def gsd_picture(c, box: Box, report: Report, gsd, points) -> None:
    """The GSD map as coloured cells in facade metres, with its colour key and the points."""
    from reportlab.lib.utils import ImageReader  # reportlab, ~0.1 s to import: only when drawn (start-up)

    design = (report.get("gsd_map") or {}).get("design_gsd_m") or (report.get("scale") or {}).get("design_gsd_m")
    vals = gsd.values
    seen = np.isfinite(vals)
    if not seen.any():
        d.text(c, "the GSD map is empty: the photo sees none of the raster", box.x0, box.y1 - 5, 2.4)
        return
    lo, hi = float(np.nanmin(vals)), float(np.nanmax(vals))
    X0, Y0, X1, Y1 = gsd.extent
    d.text(c, "Photo resolution over the facade (GSD map)", box.x0, box.y1 - 4, 2.8, bold=True)
    d.fit_text(
        c,
        "effective GSD of the photo, worst direction (1 / smallest singular value of "
        "d(photo px)/d(X, Y)), per cell of the output raster",
        Box(box.x0 - 1.2, box.y1 - 14, box.x1, box.y1 - 5),
        2.1,
    )
    area = Box(box.x0 + 8, box.y0 + 22, box.x1 - 2, box.y1 - 16)
    k = min(area.w / (X1 - X0), area.h / (Y1 - Y0))
    ox, oy = area.x0, area.y1 - (Y1 - Y0) * k

    def p(X, Y):
        return ox + (X - X0) * k, oy + (Y - Y0) * k

    # the map as a small image, one pixel per cell (viewers draw it without smoothing)
    rgb = np.full(vals.shape + (3,), 217, np.uint8)
    t_cells = np.vectorize(lambda v: _gsd_t(float(v), lo, hi, design))(np.where(seen, vals, lo))
    ramp = np.array([d.colour_ramp(x) for x in np.linspace(0, 1, 256)]) * 255
    rgb[seen] = np.round(ramp[np.round(t_cells[seen] * 255).astype(int)]).astype(np.uint8)
    a, b = p(X0, Y0), p(X1, Y1)
    # the last row and column of cells may be partly outside the grid: stretch the image
    # over the cells' full extent and clip it to the grid's
    t = gsd.transform
    h, w = vals.shape
    c.saveState()
    clip = c.beginPath()
    clip.rect(a[0], a[1], b[0] - a[0], b[1] - a[1])
    c.clipPath(clip, stroke=0, fill=0)
    full = p(t.c + w * t.a, t.f + h * t.e)
    c.drawImage(ImageReader(Image.fromarray(rgb, "RGB")), a[0], full[1], full[0] - a[0], b[1] - full[1])
    c.restoreState()
    a, b = p(X0, Y0), p(X1, Y1)
    d.text(c, "X m", b[0] + 1.0, a[1] - 4.0, 1.9)
    d.text(c, "Y m", a[0] - 2.5, b[1] + 1.5, 1.9, align="right")
    _axes(c, p, (X0, Y0, X1, Y1), k)
    for q in points:
        x, y = p(q.X, q.Y)
        d.point_symbol(c, q.role, x, y, 1.6)
    _gsd_key(c, Box(area.x0, box.y0, area.x1, a[1] - 6), lo, hi, design, report)


def _gsd_key(c, box: Box, lo: float, hi: float, design, report: Report) -> None:
    n = 6
    y = box.y1 - 5
    x = box.x0
    if design:
        stops = [design] + [design * (1 + f) for f in (0.25, 0.5, 1.0)]
        labels = [
            f"<= {design * 1000:.1f} mm (design)",
            f"{stops[1] * 1000:.1f}",
            f"{stops[2] * 1000:.1f}",
            f">= {stops[3] * 1000:.1f} mm",
        ]
    else:
        stops = [lo + (hi - lo) * f / (n - 1) for f in range(n)]
        labels = [f"{s * 1000:.1f}" for s in stops]
        labels[-1] += " mm"
    sw = min(24.0, (box.w - 4) / len(stops))
    for s, label in zip(stops, labels):
        d.rect(c, Box(x, y, x + sw - 1, y + 3), 0.1, fill=d.colour_ramp(_gsd_t(s, lo, hi, design)))
        d.text(c, label, x, y - 3.0, 1.8)
        x += sw
    d.rect(c, Box(x + 2, y, x + 6, y + 3), 0.1, fill=(0.85, 0.85, 0.85))
    d.text(c, "not seen", x + 7, y + 0.8, 1.8)
    g = report.get("gsd_map") or {}
    if g.get("median_m") is not None:
        share = g.get("share_meeting_design")
        txt = f"min {g['min_m'] * 1000:.1f}, median {g['median_m'] * 1000:.1f}, max {g['max_m'] * 1000:.1f} mm" + (
            "" if share is None else f"; {100 * share:.0f} % of the seen facade at or under the design GSD"
        )
        d.text(c, txt, box.x0, y - 7.5, 2.0)


def relief_picture(c, box: Box, section: dict, points) -> None:
    """The report's relief allowance (tolerance x D / rho) over the facade, with the camera's
    foot point and rings at the reference depths (:func:`rectify.writers.report_relief.allowance_image`)."""
    from reportlab.lib.utils import ImageReader  # reportlab, ~0.1 s to import: only when drawn (start-up)

    d.fit_text(
        c,
        f"{section.get('sentence', '')}. Camera {section['distance_m']:.2f} m from the plane, "
        f"look angle {section.get('look_angle_deg', 0.0):.1f} deg; allowance = tolerance x D / rho "
        "(how far off the plane a detail may stand and stay within the tolerance); dashed rings: "
        "the allowance is the depth written on them.",
        Box(box.x0 - 1.2, box.y1 - 16, box.x1, box.y1),
        2.2,
    )
    bgr, _ = allowance_image(section, 600)
    X0, Y0, X1, Y1 = section["extent_m"]
    area = Box(box.x0 + 8, box.y0 + 14, box.x1 - 2, box.y1 - 20)
    k = min(area.w / (X1 - X0), area.h / (Y1 - Y0))
    ox, oy = area.x0, area.y1 - (Y1 - Y0) * k

    def p(X, Y):
        return ox + (X - X0) * k, oy + (Y - Y0) * k

    a, b = p(X0, Y0), p(X1, Y1)
    c.drawImage(
        ImageReader(Image.fromarray(np.ascontiguousarray(bgr[:, :, ::-1]), "RGB")), a[0], a[1], b[0] - a[0], b[1] - a[1]
    )
    c.saveState()
    clip = c.beginPath()
    clip.rect(a[0], a[1], b[0] - a[0], b[1] - a[1])
    c.clipPath(clip, stroke=0, fill=0)
    fx, fy = section["foot_point_m"]
    cx, cy = p(fx, fy)
    for depth in REFERENCE_DEPTHS_M:
        r = section["tolerance_m"] * section["distance_m"] / depth * k
        if r < 2 * (area.w + area.h):
            c.setDash([2, 1.2], 0)
            c.setLineWidth(0.2)
            c.setStrokeColorRGB(0.2, 0.2, 0.2)
            c.circle(cx, cy, r, stroke=1, fill=0)
            c.setDash([], 0)
            d.text(c, f"{100 * depth:g} cm", cx + r * 0.7071, cy + r * 0.7071, 1.9, halo=True)
    c.setFillColorRGB(0, 0, 0)
    c.circle(cx, cy, 0.9, stroke=0, fill=1)
    d.text(c, "camera foot point", cx + 1.5, cy - 0.7, 1.9, halo=True)
    for q in points:
        x, y = p(q.X, q.Y)
        d.point_symbol(c, q.role, x, y, 1.6)
    c.restoreState()
    _axes(c, p, (X0, Y0, X1, Y1), k)
    d.text(
        c,
        "colour: red = little relief allowed (1 cm), yellow, green = 1 m or more (log scale)",
        area.x0,
        a[1] - 9.0,
        2.0,
    )
