"""The drawing sheet of a rectified facade at a stated scale, as PDF.

``write_sheet_pdf`` draws, per sheet (:mod:`rectify.writers.sheet.layout` splits a facade
that does not fit into numbered sheets; it is never shrunk):

- the rectified image at true scale: one facade metre is exactly ``1000 / N`` mm on paper.
  The image is placed by its pixel-corner extent (the grid's ``Affine``, docs/ARCHITECTURE.md), so
  a pixel is ``gsd * 1000 / N`` mm wide;
- a vector overlay (not in the image): grid crosses and labelled ticks in facade metres,
  control and check symbols with ids, residual vectors at a stated exaggeration, drawn
  elements with ids, match lines where the next sheet begins;
- the band: legend, scale bar, up arrow, key plan (when split) and the title block
  (project, facade, date, scale, camera and calibration, points and RMSE, tolerance and
  rule, verdicts on geometry and resolution, software version).

Then a page with the point table (:mod:`rectify.writers.sheet.points`) and the GSD picture.
Fonts are TrueType, embedded (:mod:`rectify.writers.sheet.draw`).
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from datetime import datetime
from numbers import Real

import cv2
import numpy as np
from PIL import Image

from rectify import __version__
from rectify.atomic import atomic_path
from rectify.errors import InputFileError, OutputError, SettingsError
from rectify.formats.report_json import Report, grid_from_report, read_report
from rectify.paper import ORIENTATIONS, PAPER_SIZES_MM, oriented, parse_paper
from rectify.writers.sheet import draw as d
from rectify.writers.sheet.data import (
    check_scale,
    finite,
    raster_image_path,
    read_raster_image,
    report_gsd_map,
    sheet_points,
    title_fields,
)
from rectify.writers.sheet.layout import (
    Box,
    Tile,
    Tiling,
    grid_step_m,
    grid_values,
    residual_exaggeration,
    scale_bar_m,
    tile_facade,
)
from rectify.writers.sheet.points import draw_points_pages
from rectify.writers.shown_points import shown_points

JPEG_QUALITY = 92


@dataclass(frozen=True)
class Placement:
    """Where one sheet put its part of the image: pixel window and paper rectangle (mm)."""

    sheet: int
    cols: tuple[int, int]  # [c0, c1) image columns
    rows: tuple[int, int]  # [r0, r1) image rows
    box_mm: Box  # paper rectangle of those pixels' outer edges


@dataclass(frozen=True)
class SheetResult:
    """What :func:`write_sheet_pdf` wrote: path, tiling, number of pages, exaggeration, placements."""

    path: str
    tiling: Tiling
    pages: int
    exaggeration: float
    placements: tuple[Placement, ...]


def write_sheet_pdf(
    path,
    report: Report,
    image: np.ndarray,
    grid,
    *,
    scale: float,
    paper: tuple[float, float],
    orientation: str = "auto",
    paper_name: str = "",
    elements=None,
    project: str = "",
    facade: str = "",
    exaggeration: float | None = None,
    gsd=None,
    jpeg: bool = False,
) -> SheetResult:
    """Write the sheet(s) of one facade to ``path`` (atomically).

    report : the ``rectify image`` report (:class:`~rectify.formats.report_json.Report`);
    image : (h, w, 3|4) RGB(A) uint8, the rectified raster whose pixel grid is ``grid``
    (OutputGrid: pixel corners -> metres).
    scale : N of 1:N; paper : (w, h) mm (any order; ``orientation`` turns it); paper_name
    for the title block ("A3"). elements : Elements or None. exaggeration : residual
    factor, positive and finite (default: the largest residual draws 8 mm). gsd : GsdMap for the GSD picture
    (None: no picture). jpeg : embed the image as JPEG (quality 92) instead of lossless.
    """
    check_exaggeration(exaggeration)
    created = d.creation_time()  # a malformed SOURCE_DATE_EPOCH stops before anything is drawn
    tiling = tile_facade(grid.extent, scale, paper, orientation)
    points = shown_points(sheet_points(report)).points  # the largest |v| is among them: the same k
    k = exaggeration or residual_exaggeration(max((finite(p.residual_m) or 0.0 for p in points), default=0.0), scale)
    fields = title_fields(report)
    sheet_name = paper_name or f"{tiling.frame.width:g} x {tiling.frame.height:g} mm"
    sheet_name += " landscape" if tiling.frame.width > tiling.frame.height else " portrait"
    from reportlab import rl_config  # reportlab, ~0.1 s to import: only when a sheet is drawn (start-up)

    d.register_fonts()
    # reportlab's ASCII85 wrapping of images is pure Python without its optional C accelerator
    # (rl_accel) and adds a quarter to the size: write binary streams
    a85, rl_config.useA85 = rl_config.useA85, 0
    try:
        return _write(
            path,
            _Job(
                report,
                image,
                grid,
                tiling,
                points,
                k,
                fields,
                project,
                facade,
                sheet_name,
                gsd,
                jpeg,
                elements,
                created,
            ),
        )
    finally:
        rl_config.useA85 = a85


def check_exaggeration(exaggeration) -> None:
    """SettingsError unless ``exaggeration`` is None (automatic) or a positive finite number:
    a negative factor would draw the residual vectors reversed, nan or inf none at all."""
    if exaggeration is None:
        return
    if isinstance(exaggeration, bool) or not isinstance(exaggeration, Real) or not 0 < float(exaggeration) < math.inf:
        raise SettingsError(
            f"--exaggeration must be a positive finite number (residual vectors drawn K times their size), "
            f"got {exaggeration!r}; leave it out for the automatic factor"
        )


@dataclass(frozen=True)
class _Job:
    report: Report
    image: np.ndarray
    grid: object
    tiling: Tiling
    points: list
    k: float
    fields: dict
    project: str
    facade: str
    sheet_name: str
    gsd: object
    jpeg: bool
    elements: object
    created: datetime


def _write(path, job: _Job) -> SheetResult:
    from reportlab.pdfgen.canvas import Canvas  # heavy third-party: only when a sheet is drawn (start-up)

    placements = []
    tiling = job.tiling
    with atomic_path(path) as tmp, tempfile.TemporaryDirectory(prefix="rectify-sheet-") as scratch:
        c = Canvas(
            tmp,
            pagesize=(tiling.frame.width / d.MM_PER_PT, tiling.frame.height / d.MM_PER_PT),
            pageCompression=1,
            invariant=1,
            initialFontName=d.FONT,
            initialFontSize=2.5,
        )
        c.setTitle(f"{job.facade or 'facade'}: rectified photo-plane at 1:{tiling.scale:g}")
        c.setAuthor(job.project or "")
        c.setCreator(f"rectify {__version__}")
        d.stamp_date(c, job.created)
        n_pages = len(tiling.tiles)
        for tile in tiling.tiles:
            d.start_page(c)
            placements.append(_draw_image(c, tiling, tile, job.image, job.grid, job.jpeg, scratch))
            _draw_overlay(c, tiling, tile, job.points, job.elements, job.k)
            _draw_ticks(c, tiling, tile)
            _draw_match_lines(c, tiling, tile)
            d.rect(c, tiling.frame.border, 0.5)
            _draw_side(c, tiling, tile, job.k, job.elements)
            _draw_title(c, tiling, tile, job.fields, job.project, job.facade, job.sheet_name)
            c.showPage()
        title = f"{job.project + ': ' if job.project else ''}{job.facade or 'facade'} at 1:{tiling.scale:g}"
        n_pages += draw_points_pages(c, tiling.frame, job.report, job.points, job.gsd, title=title)
        c.save()
    return SheetResult(os.fspath(path), tiling, n_pages, job.k, tuple(placements))


def report_stem(report_path) -> str:
    name = os.path.basename(os.fspath(report_path))
    return name[: -len(".report.json")] if name.endswith(".report.json") else os.path.splitext(name)[0]


def sheet_from_report(
    report_path,
    out_path=None,
    *,
    paper="A3",
    orientation: str = "auto",
    scale=None,
    elements=None,
    project: str = "",
    facade: str | None = None,
    image_path=None,
    exaggeration: float | None = None,
) -> SheetResult:
    """Write the PDF sheet of an already rectified facade from its ``<stem>.report.json``.

    out_path : default ``<stem>.pdf`` beside the report. paper : "A0".."A4" or "WxHmm".
    scale : "1:N" or N (default: the report's drawing scale). elements : Elements or None.
    facade : the name in the title block (default: the report's stem). image_path : the
    underlay (default: the PNG, else JPEG, else GeoTIFF listed in the report, beside it).
    A JPEG underlay is embedded as JPEG, a PNG or GeoTIFF losslessly.
    Raises InputFileError / SettingsError (one line each) for bad input.
    """
    check_exaggeration(exaggeration)
    report_path = os.fspath(report_path)
    report = read_report(report_path)
    grid = grid_from_report(report)
    size = parse_paper(paper)
    if orientation not in ORIENTATIONS:
        oriented(size, orientation)  # raises the SettingsError naming the choices
    denominator = check_scale(report, scale)
    folder = os.path.dirname(os.path.abspath(report_path))
    image_file = os.fspath(image_path) if image_path else raster_image_path(report, folder, report_path)
    if not os.path.isfile(image_file):
        raise InputFileError(f"image {image_file}: no such file")
    image = read_raster_image(image_file, grid)
    stem = report_stem(report_path)
    out_path = os.fspath(out_path) if out_path else os.path.join(folder, f"{stem}.pdf")
    name = str(paper).strip().upper() if str(paper).strip().upper() in PAPER_SIZES_MM else ""
    return write_sheet_pdf(
        out_path,
        report,
        image,
        grid,
        scale=denominator,
        paper=size,
        orientation=orientation,
        paper_name=name,
        elements=elements,
        project=project or str(report.get("project") or ""),
        facade=facade or str(report.get("facade") or stem),
        exaggeration=exaggeration,
        gsd=report_gsd_map(report, grid),
        jpeg=os.path.splitext(image_file)[1].lower() in (".jpg", ".jpeg"),
    )


def facade_sheet_image(data: np.ndarray, valid: np.ndarray | None) -> np.ndarray:
    """(h, w, 3) RGB uint8 for the sheet from a rectified raster: data (h, w[, 3]) BGR or
    grey, uint8 or uint16; outside the photo (``valid`` False) paper white."""
    img = np.asarray(data)
    if img.dtype != np.uint8:
        img = (img.astype(np.float64) / np.iinfo(img.dtype).max * 255.0 + 0.5).astype(np.uint8)
    rgb = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB) if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    if valid is not None:
        rgb[~np.asarray(valid, bool)] = 255
    return rgb


def write_facade_sheet(
    path,
    report: Report,
    data: np.ndarray,
    valid,
    grid,
    *,
    paper="A3",
    orientation: str = "auto",
    project: str = "",
    facade: str = "",
    elements=None,
    gsd=None,
) -> SheetResult:
    """The sheet of a facade just rectified (``rectify batch``): ``data`` / ``valid`` as
    :func:`rectify.writers.products.write_products` has them, at the report's drawing scale,
    embedded as JPEG (quality 92) with the outside of the photo left paper white.
    SettingsError when the report has no drawing scale."""
    return write_sheet_pdf(
        path,
        report,
        facade_sheet_image(data, valid),
        grid,
        scale=check_scale(report, None),
        paper=parse_paper(paper),
        orientation=orientation,
        paper_name=str(paper).upper() if str(paper).upper() in PAPER_SIZES_MM else "",
        elements=elements,
        project=project,
        facade=facade,
        gsd=gsd,
        jpeg=True,
    )


# ============================================================================ the image
def _pixel_window(tile: Tile, grid) -> tuple[int, int, int, int]:
    """[c0, c1) x [r0, r1) image pixels covering the tile's extent."""
    t = grid.transform
    X0, Y0, X1, Y1 = tile.extent
    c0 = int(np.floor((X0 - t.c) / t.a + 1e-9))
    c1 = int(np.ceil((X1 - t.c) / t.a - 1e-9))
    r0 = int(np.floor((Y1 - t.f) / t.e + 1e-9))
    r1 = int(np.ceil((Y0 - t.f) / t.e - 1e-9))
    return max(0, c0), min(grid.width, c1), max(0, r0), min(grid.height, r1)


def _image_source(part: np.ndarray, jpeg: bool, scratch: str, number: int):
    """What drawImage takes: a JPEG file for ``jpeg`` (reportlab embeds a .jpg file as it is;
    given pixels it decodes, hashes and re-encodes them, 2 s for 40 MP), else the pixels."""
    if jpeg and part.shape[2] == 3:
        name = os.path.join(scratch, f"sheet{number}.jpg")
        if not cv2.imwrite(name, cv2.cvtColor(part, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]):
            raise OutputError(f"cannot write the temporary image {name}")
        return name
    from reportlab.lib.utils import ImageReader  # heavy third-party: only when a sheet is drawn (start-up)

    return ImageReader(Image.fromarray(part, "RGBA" if part.shape[2] == 4 else "RGB"))


def _draw_image(c, tiling: Tiling, tile: Tile, image: np.ndarray, grid, jpeg: bool, scratch: str) -> Placement:
    c0, c1, r0, r1 = _pixel_window(tile, grid)
    t = grid.transform
    # the window's outer pixel edges in facade metres, then on paper (exact scale)
    x0, y1 = tiling.to_paper(tile, t.c + c0 * t.a, t.f + r0 * t.e)
    x1, y0 = tiling.to_paper(tile, t.c + c1 * t.a, t.f + r1 * t.e)
    box = Box(x0, y0, x1, y1)
    part = np.ascontiguousarray(image[r0:r1, c0:c1])
    c.saveState()
    _clip_to_tile(c, tiling, tile)
    c.drawImage(
        _image_source(part, jpeg, scratch, tile.number),
        box.x0,
        box.y0,
        box.w,
        box.h,
        mask="auto" if part.shape[2] == 4 else None,
    )
    c.restoreState()
    return Placement(tile.number, (c0, c1), (r0, r1), box)


def _tile_box(tiling: Tiling, tile: Tile) -> Box:
    X0, Y0, X1, Y1 = tile.extent
    a, b = tiling.to_paper(tile, X0, Y0), tiling.to_paper(tile, X1, Y1)
    return Box(a[0], a[1], b[0], b[1])


def _clip_to_tile(c, tiling: Tiling, tile: Tile) -> None:
    b = _tile_box(tiling, tile)
    p = c.beginPath()
    p.rect(b.x0, b.y0, b.w, b.h)
    c.clipPath(p, stroke=0, fill=0)


# ============================================================================ the overlay
def _draw_overlay(c, tiling: Tiling, tile: Tile, points, elements, k: float) -> None:
    c.saveState()
    _clip_to_tile(c, tiling, tile)
    _draw_grid_crosses(c, tiling, tile)
    if elements is not None:
        _draw_elements(c, tiling, tile, elements)
    for p in points:
        x, y = tiling.to_paper(tile, p.X, p.Y)
        vx, vy = (finite(v) for v in p.residual)
        if vx is not None and vy is not None and finite(p.residual_m):
            xe, ye = tiling.to_paper(tile, p.X + k * vx, p.Y + k * vy)
            d.arrow(c, x, y, xe, ye, 0.25, d.RESIDUAL_RGB)
        d.point_symbol(c, p.role, x, y)
        d.text(
            c,
            p.id,
            x + 1.6,
            y + 1.2,
            2.0,
            halo=True,
            rgb={"control": d.CONTROL_RGB, "check": d.CHECK_RGB}.get(p.role, d.OUTLIER_RGB),
        )
    c.restoreState()


def _draw_grid_crosses(c, tiling: Tiling, tile: Tile) -> None:
    step = grid_step_m(tiling.scale)
    X0, Y0, X1, Y1 = tile.extent
    arm = 1.5
    for X in grid_values(X0, X1, step):
        for Y in grid_values(Y0, Y1, step):
            x, y = tiling.to_paper(tile, X, Y)
            d.haloed_line(c, x - arm, y, x + arm, y, 0.15)
            d.haloed_line(c, x, y - arm, x, y + arm, 0.15)


def _draw_elements(c, tiling: Tiling, tile: Tile, elements) -> None:
    for el in elements:
        xy = np.asarray(el.closed_coords, dtype=float)
        if len(xy) < 2:
            continue
        px, py = tiling.to_paper(tile, xy[:, 0], xy[:, 1])
        for width, rgb in ((0.55, (1, 1, 1)), (0.3, d.ELEMENT_RGB)):
            c.setLineWidth(width)
            c.setStrokeColorRGB(*rgb)
            path = c.beginPath()
            path.moveTo(px[0], py[0])
            for u, v in zip(px[1:], py[1:]):
                path.lineTo(u, v)
            c.drawPath(path, stroke=1, fill=0)
        lx, ly = tiling.to_paper(tile, *np.asarray(el.label_point(), dtype=float)[:2])
        d.text(c, el.id, lx, ly, 2.0, align="centre", halo=True, rgb=d.ELEMENT_RGB)


def _draw_ticks(c, tiling: Tiling, tile: Tile) -> None:
    """Neat line round the tile, ticks outward at every grid value, labels in metres."""
    b = _tile_box(tiling, tile)
    d.rect(c, b, 0.3)
    step = grid_step_m(tiling.scale)
    X0, Y0, X1, Y1 = tile.extent
    digits = 0 if step >= 1 else 1 if step >= 0.1 else 2
    for X in grid_values(X0, X1, step):
        x, _ = tiling.to_paper(tile, X, Y0)
        for y, s in ((b.y0, -1), (b.y1, 1)):
            d.line(c, x, y, x, y + 1.8 * s, 0.2)
            d.text(c, f"{X:.{digits}f}", x, y + (2.6 if s > 0 else -4.2), 2.0, align="centre")
    for Y in grid_values(Y0, Y1, step):
        _, y = tiling.to_paper(tile, X0, Y)
        for x, s in ((b.x0, -1), (b.x1, 1)):
            d.line(c, x, y, x + 1.8 * s, y, 0.2)
            d.text(c, f"{Y:.{digits}f}", x + 2.8 * s, y, 2.0, align="centre", angle=90)
    d.text(c, "X m", b.x1 + 4.5, b.y0 - 4.2, 2.0)
    d.text(c, "Y m", b.x0 - 3.5, b.y1 + 4.4, 2.0, align="centre")


def _draw_match_lines(c, tiling: Tiling, tile: Tile) -> None:
    """Dashed lines where each neighbouring sheet begins, with its number."""
    b = _tile_box(tiling, tile)
    dash = ([3, 1.5], 0)
    for key, other in tiling.neighbours(tile).items():
        X0, Y0, X1, Y1 = other.extent
        if key in ("right", "left"):
            x, _ = tiling.to_paper(tile, X0 if key == "right" else X1, Y0)
            d.line(c, x, b.y0, x, b.y1, 0.3, d.INK, dash)
            label = f"sheet {other.number} {'>' if key == 'right' else '<'}"
            d.text(
                c,
                label,
                x + (1.2 if key == "right" else -1.2),
                (b.y0 + b.y1) / 2 + (4 if key == "right" else -4),
                2.2,
                bold=True,
                halo=True,
                align="left" if key == "right" else "right",
            )
        else:
            _, y = tiling.to_paper(tile, X0, Y0 if key == "up" else Y1)
            d.line(c, b.x0, y, b.x1, y, 0.3, d.INK, dash)
            label = f"sheet {other.number} {'^' if key == 'up' else 'v'}"
            d.text(
                c,
                label,
                (b.x0 + b.x1) / 2,
                y + (1.2 if key == "up" else -3.0),
                2.2,
                bold=True,
                halo=True,
                align="centre",
            )


# ============================================================================ the band
def _draw_side(c, tiling: Tiling, tile: Tile, k: float, elements) -> None:
    """Legend, scale bar, up arrow and (when split) the key plan."""
    s = tiling.frame.side
    spare = tiling.frame.spare
    d.rect(c, s, 0.25)
    split = len(tiling.tiles) > 1
    key_w = min(60.0, 0.35 * s.w) if split and spare is None else 0.0
    legend = Box(s.x0, s.y0, s.x1 - key_w, s.y1)
    x, y = legend.x0 + 3, legend.y1 - 4.5
    d.text(c, "Legend", x, y, 2.4, bold=True)
    rows = [
        ("control", "control point (in the fit), id"),
        ("check", "check point (not in the fit), id"),
        ("dropped", "blunder dropped from the fit"),
    ]
    col_w = (legend.w - 6) / 2
    for i, (role, label) in enumerate(rows):
        yy = y - 4.5 - 4.0 * i
        d.point_symbol(c, role, x + 1.5, yy + 0.7)
        d.text(c, label, x + 4.5, yy, 2.0)
    yy = y - 4.5 - 4.0 * len(rows)
    d.arrow(c, x, yy + 0.7, x + 6, yy + 0.7, 0.25, d.RESIDUAL_RGB)
    d.text(
        c, f"residual (fitted - surveyed) x {k:g}: 1 mm drawn = {tiling.scale / k:g} mm on the facade", x + 8, yy, 2.0
    )
    yy -= 4.0
    d.haloed_line(c, x - 0.5, yy + 0.7, x + 2.5, yy + 0.7, 0.15)
    d.haloed_line(c, x + 1.0, yy - 0.8, x + 1.0, yy + 2.2, 0.15)
    d.text(c, f"grid {grid_step_m(tiling.scale):g} m, facade coordinates X, Y in metres", x + 4.5, yy, 2.0)
    if elements is not None:
        yy -= 4.0
        d.line(c, x - 0.5, yy + 0.7, x + 3.5, yy + 0.7, 0.3, d.ELEMENT_RGB)
        d.text(
            c,
            f"drawn element, id ({len(elements)} from {os.path.basename(elements.source) or 'file'})",
            x + 4.5,
            yy,
            2.0,
        )
    bar_x = x + col_w + 4 if legend.w > 150 else x
    bar_y = legend.y0 + 8.0
    length = d.scale_bar(
        c, bar_x, bar_y, scale_bar_m(tiling.scale, min(60.0, legend.w - 30)), tiling.mm_per_m, tiling.scale
    )
    d.up_arrow(c, min(bar_x + length + 14, legend.x1 - 6), bar_y, 10.0)
    if split:
        where = Box(s.x1 - key_w, s.y0, s.x1, s.y1) if spare is None else spare
        d.rect(c, where, 0.25)
        d.key_plan(c, where.inset(2), tiling.facade, tiling.tiles, tile.number)


def _verdict_rgb(v: str):
    return {"pass": d.PASS_RGB, "fail": d.FAIL_RGB}.get(v, d.NONE_RGB)


def _draw_title(c, tiling: Tiling, tile: Tile, f: dict, project: str, facade: str, sheet_name: str) -> None:
    t = tiling.frame.title
    d.rect(c, t, 0.5)
    rows = [12.0, 10.0, 10.0, 10.0, 12.0, 8.0]
    y = t.y1
    cells = []
    for h in rows:
        cells.append((y - h, y))
        y -= h

    def box(row, a, b):
        y0, y1 = cells[row]
        return Box(t.x0 + a, y0, t.x0 + b, y1)

    n = len(tiling.tiles)
    d.field(c, box(0, 0, 100), "project", project or "-", 3.6, bold=True)
    d.field(c, box(0, 100, 180), "facade", facade or "-", 3.6, bold=True)
    d.field(c, box(1, 0, 30), "scale", f"1:{tiling.scale:g}", 3.4, bold=True)
    d.field(c, box(1, 30, 85), "paper", sheet_name)
    d.field(c, box(1, 85, 130), "sheet", f"{tile.number} of {n}" + (" (+ point table)" if n else ""))
    d.field(c, box(1, 130, 180), "date of the report", f["date"] or "-")
    d.field(c, box(2, 0, 180), "camera and calibration", f["camera"], 2.3)
    d.field(c, box(3, 0, 55), "control points", f["control"], 2.3)
    d.field(c, box(3, 55, 110), "check points", f["check"], 2.3)
    d.field(c, box(3, 110, 180), "specification: statistic vs threshold", f["tolerance"], 2.3)
    d.field(c, box(4, 0, 45), "verdict: geometry", f["verdict"].upper(), 4.2, bold=True, rgb=_verdict_rgb(f["verdict"]))
    rv = f["resolution_verdict"]
    d.field(
        c,
        box(4, 45, 180),
        "resolution: no verdict in the report, stated" if rv is None else f"verdict: resolution  {rv.upper()}",
        f["resolution"],
        2.2,
        rgb=d.INK if rv is None else _verdict_rgb(rv),
    )
    d.field(c, box(5, 0, 70), "software", f"rectify {__version__} (report: rectify {f['report_version']})", 2.2)
    d.field(c, box(5, 70, 115), "raster GSD", f["gsd"], 2.2)
    d.field(
        c,
        box(5, 115, 180),
        "overlap between sheets",
        f"{tiling.overlap_m * tiling.mm_per_m:g} mm on paper" if n > 1 else "single sheet",
        2.2,
    )
