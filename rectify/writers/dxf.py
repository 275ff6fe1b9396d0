"""DXF photo-plane drawings of a rectified facade (ezdxf).

What :func:`write_facade_dxf` draws, in facade coordinates (X right, Y up; docs/ARCHITECTURE.md):

- ``$INSUNITS`` 6 (metres, default) or 4 (millimetres), ``$MEASUREMENT`` 1 (metric).
  In millimetres *everything* is multiplied by 1000 at the one place coordinates are
  written (:class:`_Sheet`): geometry, the image's size, text heights.
- ``RECT_IMAGE``: the rectified PNG/JPEG as an IMAGE underlay whose insertion point
  (the image's lower-left corner) is the grid's (X0, Y0) and whose pixel vectors are
  exactly (gsd, 0) and (0, gsd), so its size is (width x gsd, height x gsd): the GeoTIFF
  extent. The file is referenced by its name when it lies beside the DXF, by a path
  relative to the DXF otherwise, or by its absolute path on request (some CAD programs
  show only those at once). Transparency is switched on (PNG alpha = nodata).
- ``CONTROL``: each control point as a POINT (snappable), a circle and its id;
  ``CONTROL_OUTLIER``: control points flagged by data snooping ("id (outlier)") and
  points dropped as blunders ("id (dropped)"), the same symbols plus a cross, in red;
  ``CHECK``: check points as a POINT, a diamond and the id. Points over tolerance are
  drawn in orange.
- Above :data:`~rectify.writers.shown_points.POINT_CAP` points only the largest residuals and the
  flagged points are drawn, and a line under the scale bar says so (every point stays in the
  JSON report and the CSV).
- ``RESIDUALS``: one LINE per point from (X, Y) to (X + k vX, Y + k vY), v = fitted -
  surveyed, and a legend stating k (automatic: a "nice" 1/2/5 x 10^n so that the
  largest vector is drawn about 5 % of the facade size).
- ``FRAME``: the extent rectangle with its corner coordinates, a scale bar and a title
  block (facade, scale 1:N, GSD, RMSE control/check, tolerance, verdict, date).
- Elements (:mod:`rectify.elements`): a closed (polygon) or open (line) LWPOLYLINE on a
  layer named after the element's layer and its id as a TEXT at :meth:`Element.label_point`
  on the same layer. Layer names are sanitised (:func:`dxf_layer_names`): the characters
  ``<>/\\":;?*|=``` and control characters become ``_``, surrounding spaces are removed,
  at most 255 characters, case kept; names that would clash with rectify's layers,
  "0" or "Defpoints", or with another element layer ignoring case (DXF names are
  case-insensitive), get a suffix ``_2``, ``_3``. The original name is kept in the
  layer's description and in its XDATA.
- ``RELIEF_OUT_OF_TOLERANCE``: elements whose ``depth_m`` displaces them by more than the
  tolerance (the report's ``relief`` section, :func:`rectify.spatial.relief.element_checks`): their
  outline once more, in red, and a TEXT "id: relief d mm > tol mm" below the label point;
  both carry XDATA ``rectify:relief`` (id, depth_m, displacement_m, allowance_m,
  tolerance_m). The element itself stays on its own layer, unchanged.

XDATA (application "RECTIFY") makes the drawing readable by
:func:`rectify.formats.dxf_elements.read_dxf_elements`:
a marker string (``rectify:element``, ``rectify:label``, ``rectify:point``,
``rectify:residual``, ``rectify:layer``, ``rectify:relief``) followed by fields
``{ name, type, text... }`` (1002 braces; 1000 name; 1070 type: 0 text, 1 text given as
a JSON string because it holds control characters, 2 a JSON value such as a number; the
text is split into 1000 strings of at most 255 bytes). Elements carry id, layer, kind
and every property.

Every file is checked with ``doc.audit()`` before it is written (atomically).
"""

from __future__ import annotations

import datetime as _dt
import functools
import math
import os

from rectify.atomic import atomic_path
from rectify.errors import InputFileError, OutputError, SettingsError
from rectify.formats.dxf_xdata import (
    APPID,
    LAYER_CHECK,
    LAYER_CONTROL,
    LAYER_FRAME,
    LAYER_IMAGE,
    LAYER_OUTLIER,
    LAYER_PARTS,
    LAYER_RELIEF,
    LAYER_RESIDUALS,
    OWN_LAYERS,
    XDATA_MAX,
    dxf_layer_names,
    one_line,
    xdata_tags,
)
from rectify.formats.photo import read_header
from rectify.formats.report_json import Report
from rectify.grid import OutputGrid
from rectify.settings import DxfVersion
from rectify.writers.numbers import millimetres
from rectify.writers.shown_points import cap_note, shown_points

_LAYER_COLOURS = {
    LAYER_IMAGE: 7,
    LAYER_CONTROL: 3,
    LAYER_OUTLIER: 1,
    LAYER_CHECK: 5,
    LAYER_RESIDUALS: 6,
    LAYER_FRAME: 7,
    LAYER_RELIEF: 1,
}
_ELEMENT_COLOURS = (140, 4, 210, 92, 232, 172, 52, 112, 190, 62)  # none of the point colours
FAIL_COLOUR = 30  # orange: a point over tolerance
#: units -> ($INSUNITS code, drawing units per metre)
UNITS = {"m": (6, 1.0), "mm": (4, 1000.0)}
DXF_VERSIONS = tuple(m.value for m in DxfVersion)
# Paper sizes in millimetres at the drawing scale.
_TEXT_MM, _LABEL_MM, _MARK_MM, _GAP_MM = 2.5, 2.0, 1.5, 10.0


def _xdata(entity, marker: str, fields, what: str) -> None:
    tags = xdata_tags(marker, fields)
    size = sum(len(str(v).encode("utf-8")) + 4 for _, v in tags)
    if size > XDATA_MAX:
        raise OutputError(
            f"{what}: its properties take {size} bytes, more than the {XDATA_MAX} bytes a DXF "
            "entity can carry as XDATA; shorten them (the GeoJSON keeps them)"
        )
    entity.set_xdata(APPID, tags)


# ============================================================================ the drawing
def nice_number(x: float) -> float:
    """The largest 1, 2 or 5 x 10^n not above ``x`` > 0 (scale bars, exaggeration factors)."""
    e = math.floor(math.log10(x))
    m = max(s for s in (1, 2, 5, 10) if s <= x / 10**e * (1 + 1e-12))
    return m * 10.0**e


class _Sheet:
    """Writes into the modelspace; all arguments in facade metres (or paper mm for sizes)."""

    def __init__(self, doc, factor: float, m_per_mm: float):
        self.doc, self.msp, self.f, self.mpm = doc, doc.modelspace(), factor, m_per_mm

    def p(self, x, y):
        return (float(x) * self.f, float(y) * self.f)

    def h(self, paper_mm: float) -> float:
        """A paper size in mm -> drawing units."""
        return paper_mm * self.mpm * self.f

    def text(self, s, x, y, layer, size_mm=_TEXT_MM, align="LEFT", **attribs):
        from ezdxf.enums import TextEntityAlignment  # ezdxf: imported on demand, see build_facade_dxf

        t = self.msp.add_text(
            one_line(s), height=self.h(size_mm), dxfattribs={"layer": layer, "style": "RECTIFY", **attribs}
        )
        t.set_placement(self.p(x, y), align=TextEntityAlignment[align])
        return t

    def line(self, a, b, layer, **attribs):
        return self.msp.add_line(self.p(*a), self.p(*b), dxfattribs={"layer": layer, **attribs})

    def poly(self, xy, layer, closed, **attribs):
        return self.msp.add_lwpolyline(
            [self.p(x, y) for x, y in xy], close=closed, dxfattribs={"layer": layer, **attribs}
        )

    def rect(self, x0, y0, x1, y1, layer, **attribs):
        return self.poly([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], layer, True, **attribs)


def _auto_exaggeration(points, size_m: float) -> float:
    # a point without a residual counts as NaN, as it does in a report just built (max() keeps
    # a leading NaN, and then the factor is 1)
    vmax = max((math.nan if p.residual_m is None else p.residual_m for p in points), default=0.0)
    if not vmax > 0:
        return 1.0
    return max(1.0, nice_number(0.05 * size_m / vmax))


def _layer_of(p) -> str:
    return LAYER_OUTLIER if p.role == "dropped" or p.outlier else LAYER_CHECK if p.role == "check" else LAYER_CONTROL


def _draw_points(sheet: _Sheet, points, k: float) -> None:
    """Each point (rectify.results.PointResult) as a POINT, its symbol, its id and its residual vector."""
    r = _MARK_MM * sheet.mpm
    for p in points:
        if not all(isinstance(c, (int, float)) and math.isfinite(c) for c in (p.X, p.Y)):
            continue  # e.g. a point of a geometric (lines / distances) solution without facade X, Y
        X, Y, layer = float(p.X), float(p.Y), _layer_of(p)
        extra = {"color": FAIL_COLOUR} if p.verdict == "fail" and layer != LAYER_OUTLIER else {}
        pt = sheet.msp.add_point(sheet.p(X, Y), dxfattribs={"layer": layer, **extra})
        status = "outlier" if p.role == "control" and p.outlier else p.role
        _xdata(pt, "point", [("id", p.id), ("role", status), ("verdict", p.verdict)], f"point {p.id}")
        if p.role == "check":
            sheet.poly([(X + r, Y), (X, Y + r), (X - r, Y), (X, Y - r)], layer, True, **extra)
        else:
            sheet.msp.add_circle(sheet.p(X, Y), r * sheet.f, dxfattribs={"layer": layer, **extra})
        if layer == LAYER_OUTLIER:
            sheet.line((X - r, Y - r), (X + r, Y + r), layer)
            sheet.line((X - r, Y + r), (X + r, Y - r), layer)
        label = p.id + (f" ({status})" if layer == LAYER_OUTLIER else "")
        sheet.text(label, X + 1.2 * r, Y + 1.2 * r, layer, _LABEL_MM, **extra)
        if None in p.residual:
            continue  # a report file with null for the residual: the point without its vector
        vx, vy = p.residual
        ln = sheet.line((X, Y), (X + k * vx, Y + k * vy), LAYER_RESIDUALS, **extra)
        _xdata(
            ln,
            "residual",
            [("id", p.id), ("role", status), ("vx_m", vx), ("vy_m", vy), ("exaggeration", k)],
            f"residual {p.id}",
        )


_mm = functools.partial(millimetres, unit=" mm")


def _draw_frame(sheet: _Sheet, report: Report, grid, facade: str, k: float, image_note: str | None, cap: str = ""):
    x0, y0, x1, y1 = grid.extent
    mpm = sheet.mpm
    sheet.rect(x0, y0, x1, y1, LAYER_FRAME)
    sheet.text(f"X {x0:.3f}  Y {y0:.3f}", x0, y0 - 1.0 * mpm, LAYER_FRAME, _LABEL_MM, align="TOP_LEFT")
    sheet.text(f"X {x1:.3f}  Y {y1:.3f}", x1, y1 + 1.0 * mpm, LAYER_FRAME, _LABEL_MM, align="BOTTOM_RIGHT")
    top = y0 - _GAP_MM * mpm
    # Scale bar: a 1/2/5 x 10^n length about a quarter of the facade, alternate segments filled.
    length = nice_number(0.25 * (x1 - x0))
    nseg = 4 if round(length / 10 ** math.floor(math.log10(length))) == 2 else 5
    seg, hb = length / nseg, 1.5 * mpm
    sheet.rect(x0, top - hb, x0 + length, top, LAYER_FRAME)
    for i in range(0, nseg, 2):
        a, b = x0 + i * seg, x0 + (i + 1) * seg
        sheet.msp.add_solid(
            [sheet.p(a, top - hb), sheet.p(b, top - hb), sheet.p(a, top), sheet.p(b, top)],
            dxfattribs={"layer": LAYER_FRAME},
        )
    for i in (0, nseg):
        value = i * seg
        sheet.text(
            f"{value:g} m" if i else "0", x0 + value, top - hb - 1.0 * mpm, LAYER_FRAME, _LABEL_MM, align="TOP_CENTER"
        )
    # Below it, one line each: the residual legend (on the residual layer, so that it hides
    # with the vectors) and a note on the image; then the title block. Stacked, so nothing
    # overlaps however narrow the facade is.
    y = top - hb - 6.0 * mpm
    sheet.text(
        f"Residual vectors (fitted - surveyed) exaggerated {k:g} x: 1 mm drawn as {k:g} mm",
        x0,
        y,
        LAYER_RESIDUALS,
        _LABEL_MM,
        align="TOP_LEFT",
    )
    if image_note:
        y -= 4.0 * mpm
        sheet.text(image_note, x0, y, LAYER_FRAME, _LABEL_MM, align="TOP_LEFT")
    if cap:  # more points than are drawn one by one: say which are
        y -= 4.0 * mpm
        sheet.text(cap, x0, y, LAYER_FRAME, _LABEL_MM, align="TOP_LEFT")
    top = y - 6.0 * mpm
    # Title block, right-aligned with the extent.
    den = report.scale_denominator
    n_ctl, n_chk = report.n_control, report.n_check
    rows = [
        ("Facade", facade),
        ("Scale", f"1:{den:g}" if den else "none given"),
        ("GSD", _mm(report.section("raster").get("gsd_m", grid.gsd))),
        ("RMSE control", f"{_mm(report.rmse_control_m)} ({n_ctl} points)"),
        ("RMSE check", f"{_mm(report.rmse_check_m)} ({n_chk} points)" if n_chk else "no check points"),
        (
            "Tolerance",
            f"{_mm(report.tolerance_m)} ({report.get('tolerance_rule', '')})"
            if report.tolerance_m is not None
            else "none",
        ),
        ("Verdict", str(report.verdict or "none").upper()),
        ("Residuals", f"exaggerated {k:g} x"),
        ("Units", ("millimetres" if sheet.f == 1000 else "metres") + ", facade plane: X right, Y up"),
        (
            "Date",
            str(report.get("created") or _dt.date.today().isoformat())[:10]
            + f"   rectify {report.get('rectify_version', '')}",
        ),
    ]
    width, row_h, col = 110 * mpm, 5 * mpm, 28 * mpm
    bx0, bx1, by1 = x1 - width, x1, top
    by0 = by1 - row_h * len(rows)
    sheet.rect(bx0, by0, bx1, by1, LAYER_FRAME)
    sheet.line((bx0 + col, by0), (bx0 + col, by1), LAYER_FRAME)
    for i, (label, shown) in enumerate(rows):
        y = by1 - (i + 0.5) * row_h
        if i:
            sheet.line((bx0, by1 - i * row_h), (bx1, by1 - i * row_h), LAYER_FRAME)
        sheet.text(label, bx0 + 1.5 * mpm, y, LAYER_FRAME, _TEXT_MM, align="MIDDLE_LEFT")
        sheet.text(
            shown,
            bx0 + col + 1.5 * mpm,
            y,
            LAYER_FRAME,
            _TEXT_MM,
            align="MIDDLE_LEFT",
            **({"color": 1} if label == "Verdict" and value == "FAIL" else {}),
        )
    return (min(x0, bx0), by0 - 2 * mpm, max(x1, bx1), y1 + 5 * mpm)


def _draw_elements(sheet: _Sheet, elements) -> None:
    names = dxf_layer_names(elements.layers)
    for i, (orig, name) in enumerate(names.items()):
        layer = sheet.doc.layers.add(name, color=_ELEMENT_COLOURS[i % len(_ELEMENT_COLOURS)])
        layer.description = one_line(orig)
        _xdata(layer, "layer", [("layer", orig)], f"layer {orig}")
    for e in elements:
        name = names[e.layer]
        pl = sheet.poly(e.coords, name, e.kind == "polygon")
        _xdata(
            pl,
            "element",
            [("id", e.id), ("layer", e.layer), ("kind", e.kind), *e.properties.items()],
            f"element {e.id}",
        )
        lx, ly = e.label_point()
        t = sheet.text(e.id, lx, ly, name, _TEXT_MM, align="MIDDLE_CENTER")
        _xdata(t, "label", [("id", e.id)], f"element {e.id}")


def _draw_parts(sheet: _Sheet, report: Report) -> None:
    """The parts of a stepped facade (report["surface"]["parts"]) on LAYER_PARTS, labelled with
    their id and depth."""
    parts = (report.get("surface") or {}).get("parts") or ()
    if not parts:
        return
    sheet.doc.layers.add(LAYER_PARTS, color=4)
    for part in parts:
        xy = part["polygon"]
        pl = sheet.poly(xy, LAYER_PARTS, True)
        _xdata(pl, "part", [("id", part["id"]), ("depth_m", part["depth_m"])], f"part {part['id']}")
        cx, cy = (sum(v) / len(xy) for v in zip(*xy))
        t = sheet.text(f"{part['id']} {part['depth_m']:+.3f} m", cx, cy, LAYER_PARTS, _LABEL_MM, align="MIDDLE_CENTER")
        _xdata(t, "label", [("id", part["id"])], f"part {part['id']}")


def _draw_relief_flags(sheet: _Sheet, report: Report, elements) -> None:
    """Elements out of tolerance by their depth (report["relief"]["elements"]) on LAYER_RELIEF."""
    relief = report.section("relief")
    failed = {c["id"]: c for c in relief.get("elements") or () if c.get("verdict") == "fail"}
    tol = relief.get("tolerance_m")
    for e in elements:
        check = failed.get(e.id)
        if check is None:
            continue
        fields = [
            ("id", e.id),
            ("depth_m", check["depth_m"]),
            ("displacement_m", check["displacement_m"]),
            ("allowance_m", check.get("allowance_m")),
            ("tolerance_m", tol),
        ]
        pl = sheet.poly(e.coords, LAYER_RELIEF, e.kind == "polygon")
        _xdata(pl, "relief", fields, f"element {e.id}")
        lx, ly = e.label_point()
        text = f"{e.id}: relief {millimetres(check['displacement_m'])} mm > {millimetres(tol)} mm"
        t = sheet.text(
            one_line(text), lx, ly - 1.5 * _TEXT_MM * sheet.mpm, LAYER_RELIEF, _LABEL_MM, align="MIDDLE_CENTER"
        )
        _xdata(t, "relief", fields, f"element {e.id}")


def build_facade_dxf(
    report: Report,
    grid,
    image_path: str | None,
    dxf_path: str,
    *,
    elements=None,
    units: str = "m",
    absolute_image_path: bool = False,
    residual_exaggeration: float | None = None,
    dxfversion: str = "R2010",
    facade: str | None = None,
    underlays=(),
):
    """The drawing of :func:`write_facade_dxf` as an ezdxf document (not saved)."""
    import ezdxf  # heavy (about 0.3 s to import): only when a drawing is made
    from ezdxf import zoom

    if units not in UNITS:
        raise SettingsError(f"DXF units {units!r}: use 'm' or 'mm'")
    if dxfversion not in DXF_VERSIONS:
        raise SettingsError(f"DXF version {dxfversion!r}: use one of {', '.join(DXF_VERSIONS)}")
    if not isinstance(grid, OutputGrid):
        raise SettingsError(f"the DXF needs the raster's OutputGrid, got {type(grid).__name__}")
    points = report.points
    x0, y0, x1, y1 = grid.extent
    size_m = max(x1 - x0, y1 - y0)
    if residual_exaggeration is None:
        k = _auto_exaggeration(points, size_m)
    elif not (
        isinstance(residual_exaggeration, (int, float))
        and math.isfinite(residual_exaggeration)
        and residual_exaggeration > 0
    ):
        raise SettingsError(f"residual exaggeration {residual_exaggeration!r}: must be a positive number")
    else:
        k = float(residual_exaggeration)
    code, factor = UNITS[units]
    den = report.scale_denominator
    # Metres per millimetre of paper: the drawing scale, or a facade spread over ~250 mm.
    m_per_mm = den / 1000.0 if den else size_m / 250.0

    doc = ezdxf.new(dxfversion, units=code)
    doc.header["$MEASUREMENT"] = 1
    doc.header["$LUNITS"] = 2
    doc.header["$LUPREC"] = 4 if units == "m" else 1
    doc.appids.add(APPID)
    doc.styles.add("RECTIFY", font="arial.ttf")
    for name in OWN_LAYERS:
        doc.layers.add(name, color=_LAYER_COLOURS[name])
    sheet = _Sheet(doc, factor, m_per_mm)
    facade = facade or os.path.splitext(os.path.basename(dxf_path))[0]

    note = None
    if image_path is not None:
        _add_image(sheet, grid, image_path, dxf_path, absolute_image_path, units)
    else:
        note = "No image underlay (no PNG or JPEG of the raster was given)"
    for path, layer in underlays:  # more rasters on the same grid (a plan and its later state), one layer each
        sheet.doc.layers.add(layer, color=_LAYER_COLOURS[LAYER_IMAGE])
        _add_image(sheet, grid, path, dxf_path, absolute_image_path, units, layer=layer)
    shown = shown_points(points)
    _draw_points(sheet, shown.points, k)
    bounds = _draw_frame(sheet, report, grid, facade, k, note, cap_note(shown))
    _draw_parts(sheet, report)
    if elements is not None and len(elements):
        _draw_elements(sheet, elements)
        _draw_relief_flags(sheet, report, elements)
    lo, hi = sheet.p(bounds[0], bounds[1]), sheet.p(bounds[2], bounds[3])
    # ezdxf copies the modelspace extents into $EXTMIN / $EXTMAX when it saves.
    sheet.msp.dxf.extmin = (*lo, 0.0)
    sheet.msp.dxf.extmax = (*hi, 0.0)
    zoom.window(sheet.msp, lo, hi)
    return doc


def _add_image(
    sheet: _Sheet, grid, image_path: str, dxf_path: str, absolute: bool, units: str, layer: str = LAYER_IMAGE
) -> None:
    from ezdxf.math import Vec3  # ezdxf: imported on demand, see build_facade_dxf

    image_path = os.fspath(image_path)
    if not os.path.isfile(image_path):
        raise InputFileError(f"underlay image {image_path}: no such file; write the PNG/JPEG of the raster first")
    w, h, _ = read_header(image_path, max_pixels=math.inf)
    if (w, h) != (grid.width, grid.height):
        raise InputFileError(
            f"underlay image {image_path} is {w}x{h} px but the raster grid is "
            f"{grid.width}x{grid.height} px: it is not this raster's image"
        )
    folder = os.path.dirname(os.path.abspath(dxf_path))
    full = os.path.abspath(image_path)
    if absolute:
        name = full
    elif os.path.dirname(full) == folder:
        name = os.path.basename(full)
    else:
        try:
            name = os.path.relpath(full, folder)
        except ValueError:  # another drive (Windows): only an absolute path can reach it
            name = full
    g = grid.gsd * sheet.f
    x0, y0, _, _ = grid.extent
    sheet.doc.set_raster_variables(frame=0, quality=1, units=units)
    image_def = sheet.doc.add_image_def(
        filename=name, size_in_pixel=(grid.width, grid.height), name=os.path.splitext(os.path.basename(full))[0]
    )
    image_def.dxf.pixel_size = (g, g)
    image = sheet.msp.add_image(
        image_def,
        insert=sheet.p(x0, y0),
        size_in_units=(grid.width * g, grid.height * g),
        dxfattribs={"layer": layer},
    )
    # add_image derives the pixel vectors by division and a rotation (cos 90 deg != 0):
    # state them exactly, so the image lands on the GeoTIFF grid to the last bit.
    image.dxf.u_pixel = Vec3(g, 0.0, 0.0)
    image.dxf.v_pixel = Vec3(0.0, g, 0.0)
    image.dxf.flags = image.SHOW_IMAGE | image.SHOW_IMAGE_WHEN_NOT_ALIGNED | image.USE_TRANSPARENCY


def write_facade_dxf(
    path,
    report: Report,
    grid,
    image_path: str | None,
    *,
    elements=None,
    units: str = "m",
    absolute_image_path: bool = False,
    residual_exaggeration: float | None = None,
    dxfversion: str = "R2010",
    facade: str | None = None,
    underlays=(),
) -> str:
    """Write the DXF photo-plane drawing of one rectified facade; return ``path``.

    report : the image report (rectify.formats.report_json.Report: its points; scale,
        rmse_*, tolerance_m, verdict, created; see the spec).
    grid : rectify.grid.OutputGrid of the raster (``grid.transform`` is the GeoTIFF's).
    image_path : the PNG/JPEG of that raster (same pixel size as ``grid``) or None for
        no underlay.
    elements : rectify.elements.Elements or None.
    units : "m" ($INSUNITS 6) or "mm" ($INSUNITS 4; all coordinates and sizes x 1000).
    absolute_image_path : reference the image by its absolute path.
    residual_exaggeration : k for the residual vectors (None: automatic).
    dxfversion : "R2010" (default), "R2013" or "R2018".
    facade : name in the title block (default: the DXF's file stem).
    underlays : (image path, layer name) pairs: more images of rasters on ``grid``, each on
        its own layer (the plan under a registered photo).

    The drawing is audited before it is written; any audit error is a bug and raises
    OutputError. Written under a temporary name and renamed.
    """
    path = os.fspath(path)
    doc = build_facade_dxf(
        report,
        grid,
        image_path,
        path,
        elements=elements,
        units=units,
        absolute_image_path=absolute_image_path,
        residual_exaggeration=residual_exaggeration,
        dxfversion=dxfversion,
        facade=facade,
        underlays=underlays,
    )
    auditor = doc.audit()
    if auditor.has_errors:
        raise OutputError(
            f"cannot write {path}: the DXF fails its audit ("
            + "; ".join(str(e.message) for e in auditor.errors[:3])
            + ")"
        )
    with atomic_path(path) as tmp:
        doc.saveas(tmp)
    return path


def retarget_underlay(path, old_folder: str, new_folder: str) -> str:
    """Point the absolute image underlay references of the DXF ``path`` that lie in
    ``old_folder`` at the same names in ``new_folder`` (a drawing written in a staging
    folder, then installed: rectify.writers.staging); rewritten atomically; return ``path``."""
    import ezdxf  # heavy: see build_facade_dxf

    path = os.fspath(path)
    doc = ezdxf.readfile(path)
    old = os.path.join(os.path.abspath(old_folder), "")
    changed = False
    for imagedef in doc.objects.query("IMAGEDEF"):
        name = imagedef.dxf.filename
        if name.startswith(old):
            imagedef.dxf.filename = os.path.join(new_folder, name[len(old) :])
            changed = True
    if changed:
        with atomic_path(path) as tmp:
            doc.saveas(tmp)
    return path
