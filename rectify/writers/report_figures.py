"""The figures of the visual report (:mod:`rectify.writers.report_html`) drawn from rasters:
the photo with its points and residual vectors (``photo``), the rectified output with its
extent and a scale bar (``rectified``), the GSD map (``gsd``); each a ``<section>``.

Photos are reduced to at most 1600 px by point sampling to twice that size (a strided
view) and ``cv2.resize(INTER_AREA)`` (see :func:`~rectify.writers.raster_view.downsample`).
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from rectify.gsd_map import chain_jacobian
from rectify.homography import ProjectiveTransform
from rectify.nodata import fill_nan
from rectify.surface import PlaneSurface
from rectify.writers.numbers import millimetres
from rectify.writers.raster_view import data_uri as _data_uri
from rectify.writers.raster_view import downsample
from rectify.writers.raster_view import to_uint8 as _to_u8
from rectify.writers.report_svg import C_FAIL as _C_FAIL
from rectify.writers.report_svg import C_PASS as _C_PASS
from rectify.writers.report_svg import esc
from rectify.writers.report_svg import finite as _finite
from rectify.writers.report_svg import fmt_tick as _fmt_tick
from rectify.writers.report_svg import framed_image as _framed_image
from rectify.writers.report_svg import nice_floor as _nice_floor
from rectify.writers.report_svg import point_marker as _marker
from rectify.writers.report_svg import ticks as _ticks
from rectify.writers.shown_points import cap_note, density_cells, shown_points

#: The largest residual vector is drawn about this share of the photo width.
VECTOR_SHARE = 0.08
_NODATA_GREY = 236


def num_html(v, digits: int = 3, unit: str = "") -> str:
    """``v`` with ``digits`` decimals (and ``unit`` after a no-break space); a dash when not a finite number."""
    if not _finite(v):
        return "&mdash;"
    return f"{float(v):.{digits}f}" + (f"&nbsp;{unit}" if unit else "")


#: Metres shown as millimetres.
mm_html = functools.partial(millimetres, digits=2, missing="&mdash;", unit="&nbsp;mm")


def _ramp(t: np.ndarray, stops) -> np.ndarray:
    """Colours (N, 3) RGB uint8 for t in [0, 1] along [(pos, (r, g, b)), ...]."""
    pos = [p for p, _ in stops]
    rgb = [np.interp(t, pos, [c[k] for _, c in stops]) for k in range(3)]
    return np.clip(np.stack(rgb, axis=-1), 0, 255).astype(np.uint8)


_RAMP_GOOD = [(0.0, (8, 64, 129)), (0.5, (43, 140, 190)), (1.0, (168, 221, 181))]
_RAMP_BAD = [(0.0, (254, 217, 118)), (0.5, (253, 141, 60)), (1.0, (165, 15, 21))]
_RAMP_SEQ = [
    (0.0, (68, 1, 84)),
    (0.25, (59, 82, 139)),
    (0.5, (33, 145, 140)),
    (0.75, (94, 201, 98)),
    (1.0, (253, 231, 37)),
]


def photo_section(report: dict, points: list, photo, camera) -> str:
    """The photo with ``points`` (:func:`~rectify.writers.report_svg.fitted_points` of ``report``)
    and one residual vector per point."""
    img = report.get("image") or {}
    if img.get("width") and img.get("height"):  # raw size: the photo may be a reduced decode
        W_img, H_img = int(img["width"]), int(img["height"])
    elif photo is not None:
        H_img, W_img = photo.shape[:2]
    else:
        W_img, H_img = int(img.get("width") or 1000), int(img.get("height") or 750)
    u = W_img / 1000.0  # drawing unit: symbols scale with the photo
    pts = points
    primary = (report.get("mosaic") or {}).get("primary")
    if primary is not None:  # a mosaic: only the points measured on the photo shown here
        pts = [p for p in pts if p.photo in (None, primary)]
    uv = np.array([p.pixel for p in pts], dtype=float).reshape(-1, 2)
    XY = np.array([(p.X, p.Y) for p in pts], dtype=float).reshape(-1, 2)
    v = np.array([p.residual for p in pts], dtype=float).reshape(-1, 2)
    how = "projected into the photo through the solved transform" + (" and the lens model" if camera else "")
    Hm = report.get("homography")
    if Hm is not None and len(pts):
        J = chain_jacobian(camera, PlaneSurface(ProjectiveTransform(Hm)), XY)[2]
        d = np.einsum("nij,nj->ni", J, v)
    else:  # no transform: facade orientation (X right, Y up)
        d = np.column_stack([v[:, 0], -v[:, 1]])
        how = "in facade orientation (no transform in the report)"
    d = np.where(np.isfinite(d), d, 0.0)
    lengths = np.hypot(d[:, 0], d[:, 1]) if len(d) else np.zeros(0)
    lmax = float(lengths.max()) if lengths.size else 0.0
    k = _nice_floor(VECTOR_SHARE * W_img / lmax) if lmax > 0 else 1.0
    parts = [
        f'<svg class="photo" viewBox="-0.5 -0.5 {W_img} {H_img}" xmlns="http://www.w3.org/2000/svg" '
        f'role="img" aria-label="photo with points">'
    ]
    if photo is not None:
        small = _to_u8(downsample(photo))
        parts.append(
            f'<image href="{_data_uri(small, "jpg", 82)}" x="-0.5" y="-0.5" width="{W_img}" '
            f'height="{H_img}" preserveAspectRatio="none"/>'
        )
    else:
        parts.append(f'<rect x="-0.5" y="-0.5" width="{W_img}" height="{H_img}" fill="#d9dde3"/>')
    vecs, marks, labels = [], [], []
    shown = shown_points(pts)
    drawn = {id(p) for p in shown.points}
    for i, p in enumerate(pts):
        if id(p) not in drawn:
            continue
        x, y = uv[i]
        if not (math.isfinite(x) and math.isfinite(y)):
            x = y = -1e6  # keep one vector per point even when a position is missing
        fail = p.verdict == "fail"
        col = _C_FAIL if fail else _C_PASS
        x2, y2 = x + k * d[i, 0], y + k * d[i, 1]
        vecs.append(
            f'<line class="resvec {"fail" if fail else "pass"}" data-id="{esc(p.id)}" '
            f'x1="{x:.2f}" y1="{y:.2f}" x2="{x2:.2f}" y2="{y2:.2f}" stroke="{col}"/>'
        )
        L = k * lengths[i]
        if L > 3 * u:  # arrowhead, at most 40 % of the vector
            hs = min(12 * u, 0.4 * L)
            ux, uy = (x2 - x) / L, (y2 - y) / L
            bx, by = x2 - hs * ux, y2 - hs * uy
            vecs.append(
                f'<polygon class="arrow" fill="{col}" points="{x2:.2f},{y2:.2f} '
                f"{bx - 0.45 * hs * uy:.2f},{by + 0.45 * hs * ux:.2f} {bx + 0.45 * hs * uy:.2f},"
                f'{by - 0.45 * hs * ux:.2f}"/>'
            )
        marks.append(
            f"<g>{_marker(p.role, x, y, 9 * u)}<title>{esc(p.id)} ({p.role}): |v| = "
            f"{p.residual_m * 1000:.2f} mm</title></g>"
        )
        if p.outlier:
            marks.append(f'<circle class="outlier" cx="{x:.2f}" cy="{y:.2f}" r="{18 * u:.2f}"/>')
        labels.append(
            f'<text x="{x + 11 * u:.2f}" y="{y - 8 * u:.2f}" font-size="{15 * u:.1f}"'
            f"{' class=' + chr(34) + 'bad' + chr(34) if fail or p.outlier else ''}>"
            f"{esc(p.id)}{' (outlier)' if p.outlier else ''}</text>"
        )
    parts += [
        '<g class="vectors">',
        *vecs,
        '</g><g class="marks">',
        *marks,
        '</g><g class="labels">',
        *labels,
        "</g></svg>",
    ]
    biggest = ""
    if lmax > 0:
        i = int(np.argmax(lengths))
        biggest = (
            f" The largest, {pts[i].residual_m * 1000:.2f} mm at point "
            f"{esc(pts[i].id)}, is drawn {100 * k * lmax / W_img:.1f} % of the photo width."
        )
    caption = (
        f'<span class="key"><svg viewBox="-10 -10 20 20" width="14" height="14">{_marker("control", 0, 0, 8)}'
        f'</svg> control point <svg viewBox="-10 -10 20 20" width="14" height="14">{_marker("check", 0, 0, 8)}'
        f'</svg> check point <b style="color:{_C_PASS}">&#x2014;</b> residual within tolerance '
        f'<b style="color:{_C_FAIL}">&#x2014;</b> beyond tolerance '
        f'<span style="color:{_C_FAIL}">&#9711;</span> outlier (data snooping)</span><br>'
        f"Residual vectors (computed &minus; given facade position) start at the marked pixel, {how}, "
        f"and are <b>exaggerated &times;{k:g}</b>.{biggest}"
        + ("" if photo is not None else " The photo was not available: points on a blank frame.")
        + (f" {esc(cap_note(shown))}" if shown.capped else "")
    )
    density = _density_figure(uv, np.array([p.residual_m for p in pts], float), W_img, H_img) if shown.capped else ""
    return (
        f'<section id="photo"><h2>Photo, points and residual vectors</h2><figure>{"".join(parts)}'
        f"<figcaption>{caption}</figcaption></figure>{density}</section>"
    )


#: Cells across the photo of the density pictures drawn above the point cap.
DENSITY_CELLS = 64


def _cells_png(values: np.ndarray, lo: float, hi: float) -> str:
    """A (rows, cols) grid of values as a PNG data URI on the sequential ramp; NaN transparent."""
    ok = np.isfinite(values)
    t = np.clip((np.where(ok, values, lo) - lo) / ((hi - lo) or 1.0), 0, 1)
    rgb = _ramp(t, _RAMP_SEQ)
    bgra = np.dstack([rgb[..., ::-1], np.where(ok, 255, 0).astype(np.uint8)])
    return _data_uri(np.ascontiguousarray(bgra), "png")


def _density_figure(uv: np.ndarray, res_m: np.ndarray, w: int, h: int) -> str:
    """Two pictures over the photo frame, for the points not drawn one by one: the number of
    points per cell and the median residual |v| (mm) of each cell's points."""
    cols = DENSITY_CELLS
    count, median = density_cells(uv, res_m * 1000, (-0.5, -0.5, w - 0.5, h - 0.5), cols)  # row 0 at the top
    rows = count.shape[0]
    figs = []
    for name, grid, unit in (("points per cell", count, "points"), ("median |v| per cell", median, "mm")):
        lo, hi = (float(np.nanmin(grid)), float(np.nanmax(grid))) if np.isfinite(grid).any() else (0.0, 1.0)
        figs.append(
            f'<figure class="density"><svg viewBox="0 0 {w} {h}" xmlns="http://www.w3.org/2000/svg" role="img" '
            f'aria-label="{name}"><rect width="{w}" height="{h}" fill="#d9dde3"/><image href="{_cells_png(grid, lo, hi)}" '
            f'width="{w}" height="{h}" preserveAspectRatio="none" style="image-rendering:pixelated"/></svg>'
            f"<figcaption>{name.capitalize()} ({cols} &times; {rows} cells over the photo): "
            f"{_fmt_tick(lo)} (dark) to {_fmt_tick(hi)} {unit} (yellow); grey: no point.</figcaption></figure>"
        )
    return f'<div class="gsdrow" id="density">{"".join(figs)}</div>'


def _display_size(w: int, h: int, max_w: float = 950, max_h: float = 620) -> tuple[float, float]:
    f = min(max_w / w, max_h / h)
    return w * f, h * f


def _extent_of(report: dict, rectified) -> tuple | None:
    ext = (report.get("raster") or {}).get("extent")
    if ext is not None and len(ext) == 4:
        return tuple(float(v) for v in ext)
    if rectified is not None and len(rectified) > 2 and rectified[2] is not None:
        g = rectified[2]
        if hasattr(g, "extent"):
            return tuple(g.extent)
    return None


def rectified_section(report: dict, points: list, rectified) -> str:
    head = '<section id="rectified"><h2>Rectified facade</h2>'
    if rectified is None:
        return head + '<p class="note">No rectified image in this run (solve only).</p></section>'
    data, valid = rectified[0], rectified[1]
    small = _to_u8(downsample(np.asarray(data)))
    if small.ndim == 2:
        small = cv2.cvtColor(small, cv2.COLOR_GRAY2BGR)
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        v = downsample(valid.view(np.uint8), mask=True)
        small = small.copy()
        small[v == 0] = _NODATA_GREY
    w, h = _display_size(small.shape[1], small.shape[0])
    extent = _extent_of(report, rectified)
    overlay = ""
    shown = shown_points(points)
    if extent is not None:
        x0, y0, x1, y1 = extent
        ml, mt = 58, 8
        items = []
        for p in shown.points:
            X, Y = p.X, p.Y
            if _finite(X) and _finite(Y) and x0 <= X <= x1 and y0 <= Y <= y1:
                px, py = ml + (X - x0) / (x1 - x0) * w, mt + (y1 - Y) / (y1 - y0) * h
                items.append(f"<g>{_marker(p.role, px, py, 9)}<title>{esc(p.id)}</title></g>")
        overlay = '<g class="marks">' + "".join(items) + "</g>"
    svg = _framed_image(_data_uri(small, "jpg", 85), w, h, extent, overlay, label="rectified facade")
    raster = report.get("raster") or {}
    cap = (
        f"Output grid {esc(raster.get('width', np.shape(data)[1]))} &times; "
        f"{esc(raster.get('height', np.shape(data)[0]))} px"
        + (f" at {mm_html(raster.get('gsd_m'), digits=3)} per pixel" if raster.get("gsd_m") else "")
        + (
            ", extent X "
            + num_html(extent[0], 3)
            + " to "
            + num_html(extent[2], 3)
            + " m, Y "
            + num_html(extent[1], 3)
            + " to "
            + num_html(extent[3], 3)
            + " m"
            if extent
            else ""
        )
        + ". Facade-up is up; grey: no photo (transparent in the GeoTIFF and PNG). Symbols: the given "
        "positions of the control and check points." + (f" {esc(cap_note(shown))}" if shown.capped else "")
    )
    return head + f"<figure>{svg}<figcaption>{cap}</figcaption></figure></section>"


def _gsd_colours(v: np.ndarray, lo: float, hi: float, dmm: float | None) -> np.ndarray:
    """RGB for GSD values v (mm): a cool ramp up to the design GSD, a warm one beyond it."""
    if dmm is not None and lo <= dmm:
        good = v <= dmm * (1 + 1e-9)
        tg = np.clip((v - lo) / max(dmm - lo, 1e-12), 0, 1)
        tb = np.clip((v - dmm) / max(hi - dmm, 1e-12), 0, 1)
        return np.where(good[..., None], _ramp(tg, _RAMP_GOOD), _ramp(tb, _RAMP_BAD))
    return _ramp(np.clip((v - lo) / (hi - lo), 0, 1), _RAMP_BAD if dmm is not None else _RAMP_SEQ)


def gsd_section(gsd, report: dict, valid=None) -> tuple[str, dict | None]:
    head = '<section id="gsd"><h2>Photo resolution over the facade (GSD map)</h2>'
    if gsd is None:
        return head + '<p class="note">No GSD map in this run.</p></section>', None
    design = (report.get("scale") or {}).get("design_gsd_m") or (report.get("gsd_map") or {}).get("design_gsd_m")
    summ = gsd.summary(design)
    vals = np.asarray(gsd.values, float) * 1000.0  # mm per photo pixel
    seen = np.isfinite(vals)
    if not seen.any():
        return head + '<p class="note">The photo sees none of the output grid.</p></section>', summ
    lo, hi = float(vals[seen].min()), float(vals[seen].max())
    if hi - lo < 1e-9 * max(hi, 1e-12):
        hi = lo + max(1e-6, 1e-3 * lo)
    dmm = float(design) * 1000.0 if design else None
    nh, nw = vals.shape
    gw, gh = gsd.cell_fraction[0].sum() * gsd.step_px, gsd.cell_fraction[:, 0].sum() * gsd.step_px
    w, h = _display_size(gw, gh, 770, 480)
    size = (max(1, round(w)), max(1, round(h)))
    # The GSD is smooth: sample the values (not the colours) bilinearly at each display
    # pixel's position on the coarse grid (cell centres at (k + 0.5) step), after filling
    # unseen cells next to seen ones, so that neither the map nor its edge is blocky.
    mx = ((np.arange(size[0]) + 0.5) * gw / size[0] / gsd.step_px - 0.5).astype(np.float32)
    my = ((np.arange(size[1]) + 0.5) * gh / size[1] / gsd.step_px - 0.5).astype(np.float32)
    mx, my = np.meshgrid(mx, my)
    v = cv2.remap(fill_nan(vals, rounds=4), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    if valid is not None and np.shape(valid) == (round(gh), round(gw)):
        up_seen = downsample(np.asarray(valid, bool).view(np.uint8), max(size), mask=True)
        up_seen = cv2.resize(up_seen, size, interpolation=cv2.INTER_NEAREST) > 0
    else:
        up_seen = cv2.remap(seen.astype(np.uint8), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE) > 0
    rgba = np.zeros(v.shape + (4,), np.uint8)
    rgba[..., :3] = _gsd_colours(v, lo, hi, dmm)[..., ::-1]
    rgba[..., 3] = np.where(up_seen, 255, 0)
    svg = _framed_image(_data_uri(rgba, "png"), w, h, gsd.extent, scalebar=False, label="GSD map")
    # legend: a vertical colour bar, the design value marked
    n = 64
    cols = _gsd_colours(np.linspace(lo, hi, n), lo, hi, dmm)
    LH, top = 240, 12
    sy = lambda x: top + LH - (x - lo) / (hi - lo) * LH  # noqa: E731
    leg = [
        f'<svg class="legend" viewBox="0 0 150 {LH + 40}" xmlns="http://www.w3.org/2000/svg" role="img" '
        f'aria-label="GSD legend">'
    ]
    for i, c in enumerate(cols):
        y0 = top + LH - (i + 1) * LH / n
        leg.append(
            f'<rect x="10" y="{y0:.2f}" width="22" height="{LH / n + 0.6:.2f}" fill="rgb({c[0]},{c[1]},{c[2]})"/>'
        )
    for tk in _ticks(lo, hi, 5):
        if dmm is not None and abs(tk - dmm) < 0.07 * (hi - lo):
            continue  # the design label takes this place
        leg.append(
            f'<line class="tk" x1="32" x2="37" y1="{sy(tk):.1f}" y2="{sy(tk):.1f}"/>'
            f'<text class="tick" x="40" y="{sy(tk) + 4:.1f}">{_fmt_tick(tk)}</text>'
        )
    if dmm is not None and lo <= dmm <= hi:
        leg.append(
            f'<line class="design" x1="4" x2="40" y1="{sy(dmm):.1f}" y2="{sy(dmm):.1f}"/>'
            f'<text class="designt" x="42" y="{sy(dmm) + 4:.1f}">{dmm:.3g} design</text>'
        )
    leg.append(f'<text class="axis" x="10" y="{LH + top + 22}">mm per photo pixel</text></svg>')
    share = summ.get("share_meeting_design")
    text = (
        f"<b>{100 * share:.1f} %</b> of the facade seen by the photo meets the design GSD of {dmm:.3g} mm "
        if share is not None
        else "No design GSD (no drawing scale given). "
    )
    cap = (
        text + f"(effective photo resolution, worst direction, 1/&sigma;<sub>min</sub> of d(photo px)/d(X, Y): "
        f"min {lo:.3g}, median {summ['median_m'] * 1000:.3g}, max {hi:.3g} mm per photo pixel; cells of "
        f"{gsd.step_px} output pixels, interpolated; transparent: not seen). The planning formula is GSD = p R / (f cos &theta;)."
    )
    return (
        head + f'<figure><div class="gsdrow">{svg}{"".join(leg)}</div><figcaption>{cap}</figcaption>'
        f"</figure></section>",
        summ,
    )
