"""The visual report (``<stem>.report.html``): one self-contained page to hand over.

Everything is inside the one file: images are base64 JPEG/PNG ``data:`` URIs, charts
are inline SVG (:mod:`rectify.writers.report_svg`; matplotlib is deliberately not used:
importing it costs about a second on a path that is benchmarked), no script, no
external stylesheet or font. Every string that comes from the user (point ids, file names, warnings) goes
through :func:`html.escape`.

Sections (element ids, linked from the contents line): ``summary`` (verdict and
figures), ``photo`` (points and residual vectors on the photo), ``residuals`` (bar
chart against the tolerance), ``distortion`` (radial curve of the camera),
``rectified`` (the output with its extent and a scale bar), ``gsd`` (GSD map),
``points`` (per-point table), ``warnings``.

Photos are reduced to at most 1600 px by point sampling to twice that size (a strided
view) and ``cv2.resize(INTER_AREA)`` (see :func:`downsample`): a 40 MP photo and a
40 MP output together take about 0.1 s.
"""

from __future__ import annotations

import functools
import math
import os
import time

import cv2
import numpy as np

from rectify import __version__
from rectify.atomic import write_text_atomic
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
from rectify.writers.report_svg import distortion_chart as _distortion
from rectify.writers.report_svg import esc
from rectify.writers.report_svg import finite as _finite
from rectify.writers.report_svg import fmt_tick as _fmt_tick
from rectify.writers.report_svg import framed_image as _framed_image
from rectify.writers.report_svg import nice_floor as _nice_floor
from rectify.writers.report_svg import point_marker as _marker
from rectify.writers.report_svg import report_points as _points
from rectify.writers.report_svg import residual_chart as _residual_chart
from rectify.writers.report_svg import ticks as _ticks

#: The largest residual vector is drawn about this share of the photo width.
VECTOR_SHARE = 0.08
_NODATA_GREY = 236


# ---------------------------------------------------------------------------- helpers
def _num(v, digits: int = 3, unit: str = "") -> str:
    if not _finite(v):
        return "&mdash;"
    return f"{float(v):.{digits}f}" + (f"&nbsp;{unit}" if unit else "")


#: Metres shown as millimetres.
_mm = functools.partial(millimetres, digits=2, missing="&mdash;", unit="&nbsp;mm")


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


# ---------------------------------------------------------------------------- sections
def _basis(report: dict, key: str, factor: float) -> str:
    """Which points an accuracy figure was computed from, recognised by its value."""
    value = report.get(key)
    for role in ("check", "control"):
        rmse = report.get(f"rmse_{role}_m")
        if _finite(value) and _finite(rmse) and abs(value - factor * rmse) <= 1e-9 * max(abs(value), 1e-12):
            return f" of the {role} points"
    return ""


def _summary(report: dict, camera, gsd_summary) -> str:
    img = report.get("image") or {}
    cam = report.get("camera") or {}
    scale = report.get("scale") or {}
    raster = report.get("raster") or {}
    if camera is None:
        dist = "no &mdash; no camera given"
    elif getattr(camera, "has_distortion", False):
        dist = "yes (Brown model)"
    else:
        dist = "no &mdash; the calibration has no distortion terms"
    size = f"{img.get('width', '?')} &times; {img.get('height', '?')} px"
    rows = [
        (
            "Photo",
            f"{esc(os.path.basename(str(img.get('path') or '')) or '(in memory)')} ({size}, "
            f"EXIF orientation {esc(img.get('exif_orientation', 1))}, {esc(report.get('frame', 'raw'))} frame)",
        ),
        ("Control points file", esc(report.get("points_file"))),
        (
            "Camera",
            f"{esc(cam.get('name') or (getattr(camera, 'name', '') if camera else 'none'))}"
            f" &mdash; {'calibrated' if cam.get('calibrated', camera is not None) else 'not calibrated'}"
            + (f"<br><small>{esc(cam.get('note'))}</small>" if cam.get("note") else ""),
        ),
        ("Lens distortion corrected", dist),
        (
            "Points",
            f"{esc(report.get('n_control', len(report.get('control') or [])))} control, "
            f"{esc(report.get('n_check', len(report.get('check') or [])))} check, "
            f"{len(report.get('dropped') or [])} dropped",
        ),
        (
            "Transform",
            f"8-parameter projective, redundancy r = {esc(report.get('redundancy'))}, "
            f"&sigma;<sub>0</sub> = {_mm(report.get('sigma0_m'))}",
        ),
        ("RMSE control points", _mm(report.get("rmse_control_m"))),
        (
            "RMSE check points",
            _mm(report.get("rmse_check_m")) if report.get("rmse_check_m") is not None else "&mdash; (no check points)",
        ),
        (
            f"CE90 (circular error 90 %, 1.5175 &times; RMSE<sub>r</sub>{_basis(report, 'ce90_m', 1.5175)})",
            _mm(report.get("ce90_m")),
        ),
        (
            f"NSSDA horizontal accuracy at 95 % (1.7308 &times; RMSE<sub>r</sub>{_basis(report, 'nssda95_m', 1.7308)})",
            _mm(report.get("nssda95_m")),
        ),
    ]
    if scale:
        rows.append(
            (
                "Drawing scale",
                f"1:{float(scale.get('denominator', float('nan'))):g}, graphical error "
                f"{_mm(scale.get('graphical_error_m'))}, design GSD {_mm(scale.get('design_gsd_m'))}",
            )
        )
    rows.append(("Tolerance", f"{_mm(report.get('tolerance_m'))} &mdash; {esc(report.get('tolerance_rule'))}"))
    if raster:
        ext = raster.get("extent") or []
        rows.append(
            (
                "Rectified raster",
                f"{esc(os.path.basename(str(raster.get('path', ''))))}: "
                f"{esc(raster.get('width'))} &times; {esc(raster.get('height'))} px at GSD "
                f"{_mm(raster.get('gsd_m'), digits=3)}, extent "
                + ", ".join(_num(v, 3) for v in ext)
                + " m"
                + (f", {esc(report.get('interpolation'))} interpolation" if report.get("interpolation") else ""),
            )
        )
    if gsd_summary and gsd_summary.get("share_meeting_design") is not None:
        rows.append(
            (
                "Photo resolution (GSD map)",
                f"{100 * gsd_summary['share_meeting_design']:.1f} % of the seen facade meets the design GSD",
            )
        )
    verdict = str(report.get("verdict", "")).lower()
    n_fail = sum(1 for p in _points(report) if p.verdict == "fail")
    cls = "pass" if verdict == "pass" else "fail"
    if verdict == "pass":
        text = "PASS &mdash; the facade meets the tolerance"
    elif n_fail:
        text = f"FAIL &mdash; {n_fail} point{'s exceed' if n_fail != 1 else ' exceeds'} the tolerance"
    else:
        text = "FAIL &mdash; the facade does not meet the tolerance"
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    res = report.get("resolution")  # stated as plainly as the geometry's verdict
    res_banner = (
        f'<div class="verdict {"pass" if res["sufficient"] else "fail"}" id="resolution">'
        f"{esc(res['text'][0].upper() + res['text'][1:])}</div>"
        if res
        else ""
    )
    if res:
        text = text.replace("PASS &mdash;", "PASS for geometry &mdash;").replace(
            "FAIL &mdash;", "FAIL for geometry &mdash;"
        )
    return (
        f'<section id="summary"><div class="verdict {cls}" id="verdict">{text}'
        f"<span>tolerance {_mm(report.get('tolerance_m'))}</span></div>{res_banner}"
        f'<h2>Summary</h2><table class="kv">{body}</table></section>'
    )


def _photo_section(report: dict, photo, camera) -> str:
    """The photo with points and one residual vector per point."""
    img = report.get("image") or {}
    if img.get("width") and img.get("height"):  # raw size: the photo may be a reduced decode
        W_img, H_img = int(img["width"]), int(img["height"])
    elif photo is not None:
        H_img, W_img = photo.shape[:2]
    else:
        W_img, H_img = int(img.get("width") or 1000), int(img.get("height") or 750)
    u = W_img / 1000.0  # drawing unit: symbols scale with the photo
    pts = _points(report)
    shown = (report.get("mosaic") or {}).get("primary")
    if shown is not None:  # a mosaic: only the points measured on the photo shown here
        pts = [p for p in pts if p.photo in (None, shown)]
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
    for i, p in enumerate(pts):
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
    )
    return (
        f'<section id="photo"><h2>Photo, points and residual vectors</h2><figure>{"".join(parts)}'
        f"<figcaption>{caption}</figcaption></figure></section>"
    )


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


def _rectified(report: dict, rectified) -> str:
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
    if extent is not None:
        x0, y0, x1, y1 = extent
        ml, mt = 58, 8
        items = []
        for p in _points(report):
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
        + (f" at {_mm(raster.get('gsd_m'), digits=3)} per pixel" if raster.get("gsd_m") else "")
        + (
            ", extent X "
            + _num(extent[0], 3)
            + " to "
            + _num(extent[2], 3)
            + " m, Y "
            + _num(extent[1], 3)
            + " to "
            + _num(extent[3], 3)
            + " m"
            if extent
            else ""
        )
        + ". Facade-up is up; grey: no photo (transparent in the GeoTIFF and PNG). Symbols: the given "
        "positions of the control and check points."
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


def _gsd(gsd, report: dict, valid=None) -> tuple[str, dict | None]:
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


def _table(head: list[str], rows: list[list[str]], classes: list[str] | None = None) -> str:
    """A data table; cells are already escaped / formatted."""
    classes = classes or [""] * len(rows)
    return (
        '<table class="data"><tr>'
        + "".join(f"<th>{h}</th>" for h in head)
        + "</tr>"
        + "".join(f'<tr class="{c}">' + "".join(f"<td>{x}</td>" for x in r) + "</tr>" for r, c in zip(rows, classes))
        + "</table>"
    )


def _points_table(report: dict) -> str:
    rows, classes = [], []
    pts = _points(report)
    by_photo = any(p.photo is not None for p in pts)  # a mosaic: say which photo each point is on
    mm = functools.partial(millimetres, digits=2, missing="&mdash;")
    for p in pts:
        rows.append(
            [esc(p.id)]
            + ([esc(p.photo)] if by_photo else [])
            + [
                p.role,
                _num(p.pixel[0], 2),
                _num(p.pixel[1], 2),
                _num(p.X, 4),
                _num(p.Y, 4),
                mm(p.residual[0]),
                mm(p.residual[1]),
                mm(p.residual_m),
                mm(p.loo_residual_m),
                "yes" if p.outlier else "",
                esc(p.verdict),
            ]
        )
        classes.append("fail" if p.verdict == "fail" else "")
    out = [
        '<section id="points"><h2>Points</h2>',
        _table(
            ["id"]
            + (["photo"] if by_photo else [])
            + [
                "role",
                "x (px)",
                "y (px)",
                "X (m)",
                "Y (m)",
                "v<sub>X</sub> (mm)",
                "v<sub>Y</sub> (mm)",
                "|v| (mm)",
                "LOO (mm)",
                "outlier",
                "verdict",
            ],
            rows,
            classes,
        ),
    ]
    if report.get("dropped"):
        out += [
            "<h3>Dropped points</h3>",
            _table(["id", "reason"], [[esc(d.get("id")), esc(d.get("reason"))] for d in report["dropped"]]),
        ]
    if report.get("located"):
        sig = lambda v: _num(v * 1000, 2) if _finite(v) else "&mdash;"  # noqa: E731
        out += [
            "<h3>Located points</h3>",
            _table(
                ["id", "x (px)", "y (px)", "X (m)", "Y (m)", "&sigma;<sub>X</sub> (mm)", "&sigma;<sub>Y</sub> (mm)"],
                [
                    [
                        esc(p.get("id")),
                        _num(p.get("x_px"), 2),
                        _num(p.get("y_px"), 2),
                        _num(p.get("X"), 4),
                        _num(p.get("Y"), 4),
                        sig(p.get("sigma_X")),
                        sig(p.get("sigma_Y")),
                    ]
                    for p in report["located"]
                ],
            ),
        ]
    return "".join(out) + "</section>"


def _warnings(report: dict) -> str:
    ws = report.get("warnings") or []
    items = "".join(f"<li>{esc(w)}</li>" for w in ws) or "<li class='none'>No warnings.</li>"
    return f'<section id="warnings"><h2>Warnings</h2><ul class="warn">{items}</ul></section>'


_CSS = """
*{box-sizing:border-box}body{margin:0;background:#eef0f3;color:#1f2933;
font:14px/1.5 "Segoe UI",system-ui,-apple-system,Roboto,"DejaVu Sans","Helvetica Neue",Arial,sans-serif}
main{max-width:1120px;margin:24px auto;background:#fff;padding:28px 44px 36px;box-shadow:0 1px 4px rgba(0,0,0,.12)}
header{border-bottom:3px solid #1f2933;padding-bottom:10px;margin-bottom:6px}
h1{font-size:24px;margin:0 0 2px}h2{font-size:18px;margin:30px 0 10px;padding-bottom:4px;border-bottom:1px solid #d5dae1}
h3{font-size:15px;margin:18px 0 6px}.meta{color:#52606d;font-size:12.5px}
nav{font-size:12.5px;margin:8px 0 0}nav a{color:#1d4ed8;text-decoration:none;margin-right:14px}
.verdict{display:flex;justify-content:space-between;align-items:center;color:#fff;font-size:22px;font-weight:700;
padding:14px 20px;border-radius:6px;margin:18px 0 0;letter-spacing:.02em}.verdict span{font-size:14px;font-weight:500}
.verdict.pass{background:#15803d}.verdict.fail{background:#b91c1c}
table{border-collapse:collapse;width:100%}table.kv th{text-align:left;font-weight:600;color:#3e4c59;width:38%;
padding:5px 10px 5px 0;vertical-align:top}table.kv td{padding:5px 0}table.kv tr{border-bottom:1px solid #edf0f3}
table.data{font-size:12.5px;font-variant-numeric:tabular-nums}table.data th{background:#f1f4f7;text-align:right;
padding:5px 7px;border-bottom:2px solid #cbd2d9;white-space:nowrap}table.data td{text-align:right;padding:3px 7px;
border-bottom:1px solid #edf0f3}table.data td:first-child,table.data th:first-child,table.data td:nth-child(2),table.data th:nth-child(2){text-align:left}
table.data tr.fail td{background:#fdecec}table.data tr.fail td:last-child{color:#b91c1c;font-weight:700}
figure{margin:0}figcaption{color:#52606d;font-size:12.5px;margin-top:6px}svg{display:block;max-width:100%;height:auto}
svg.photo{width:100%;background:#222}
.gsdrow{display:flex;gap:12px;align-items:flex-start}.gsdrow svg.framed{flex:0 1 auto;min-width:0}
svg.legend{flex:0 0 150px;width:150px}
.pt{vector-effect:non-scaling-stroke;stroke-width:1.5px;stroke:#fff}.pt.control{fill:#1d4ed8}
.pt.check{fill:#f97316}.resvec{vector-effect:non-scaling-stroke;stroke-width:2.5px}
.outlier{fill:none;stroke:#dc2626;stroke-width:2.5px;stroke-dasharray:5 3;vector-effect:non-scaling-stroke}
.labels text{fill:#fff;paint-order:stroke;stroke:#000;stroke-width:3px;stroke-linejoin:round;font-weight:600;
vector-effect:non-scaling-stroke}.labels text.bad{fill:#fecaca}
.key svg{display:inline;vertical-align:-2px}.plot{fill:#fbfcfd;stroke:#9aa5b1}.grid{stroke:#e4e7eb}
.tick{font-size:11px;fill:#52606d}.axis{font-size:12px;fill:#1f2933}
.bar.control{fill:#1d4ed8}.bar.check{fill:#ea7a1e}.bar.fail{stroke:#b91c1c;stroke-width:2}.loo{fill:#111}
.tol{stroke:#b91c1c;stroke-width:2;stroke-dasharray:7 4}.tolt{fill:#b91c1c;font-size:12px;font-weight:600}.halo{paint-order:stroke;stroke:#fff;stroke-width:4px;stroke-linejoin:round}
text.bad,b.bad{fill:#b91c1c;color:#b91c1c;font-weight:700}.curve{fill:none;stroke:#1d4ed8;stroke-width:2.2}
.zero{stroke:#7b8794;stroke-width:1}.frame{fill:none;stroke:#3e4c59}.tk{stroke:#3e4c59}
.sbbg{fill:rgba(255,255,255,.85)}.sbt{font-size:12px;font-weight:600}.framed .pt{stroke-width:1px}
.design{stroke:#111;stroke-width:2}.designt{font-size:11px;font-weight:700}
.sw{display:inline-block;width:11px;height:11px;vertical-align:-1px;border-radius:2px}.sw.fail{border:2px solid #b91c1c}
.note{background:#f7f8fa;border-left:4px solid #9aa5b1;padding:8px 12px}ul.warn li{margin:3px 0}
ul.warn li.none{color:#52606d;list-style:none;margin-left:-20px}
footer{margin-top:30px;color:#7b8794;font-size:11.5px;border-top:1px solid #d5dae1;padding-top:8px}
@media print{body{background:#fff}main{box-shadow:none;margin:0;max-width:none;padding:0}
section{break-inside:avoid}nav{display:none}}
"""


def render_report_html(
    report: dict,
    *,
    photo: np.ndarray | None = None,
    camera=None,
    rectified=None,
    gsd=None,
    title: str | None = None,
    extra_sections=(),
) -> str:
    """The report page as a string (see :func:`write_report_html`)."""
    img = report.get("image") or {}
    name = title or os.path.splitext(os.path.basename(str(img.get("path") or report.get("points_file") or "")))[0]
    photo_html = _photo_section(report, photo, camera)
    gsd_html, gsd_summary = _gsd(gsd, report, None if rectified is None else rectified[1])
    nav = "".join(
        f'<a href="#{k}">{v}</a>'
        for k, v in (
            ("summary", "Summary"),
            ("photo", "Photo"),
            ("residuals", "Residuals"),
            ("distortion", "Distortion"),
            ("rectified", "Rectified"),
            ("gsd", "GSD map"),
            *((a, t) for a, t, _ in extra_sections),
            ("points", "Points"),
            ("warnings", "Warnings"),
        )
    )
    created = report.get("created") or time.strftime("%Y-%m-%dT%H:%M:%S")
    return "".join(
        [
            '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>Rectification report &ndash; {esc(name)}</title><style>{_CSS}</style></head><body><main>",
            f'<header><h1>Rectification report &ndash; {esc(name)}</h1><div class="meta">rectify '
            f"{esc(report.get('rectify_version', __version__))} &middot; {esc(created)} &middot; facade plane "
            f"coordinates X right, Y up, metres</div><nav>{nav}</nav></header>",
            _summary(report, camera, gsd_summary),
            photo_html,
            _residual_chart(report),
            _distortion(camera),
            _rectified(report, rectified),
            gsd_html,
            *(h for _, _, h in extra_sections),
            _points_table(report),
            _warnings(report),
            f"<footer>Written by rectify {esc(__version__)}. Residuals are computed &minus; given facade coordinates. "
            f"CE90 and NSSDA figures assume circular normal errors (NSSDA, FGDC-STD-007.3-1998).</footer>",
            "</main></body></html>\n",
        ]
    )


def write_report_html(
    path,
    report: dict,
    *,
    photo: np.ndarray | None = None,
    camera=None,
    rectified=None,
    gsd=None,
    title: str | None = None,
    extra_sections=(),
) -> str:
    """Write the self-contained HTML report; return the path.

    Parameters
    ----------
    path : str or PathLike -- the ``.html`` file, written atomically.
    report : dict -- the solve report (schema in the shared spec); missing keys show as dashes.
    photo : (H, W[, 3]) uint8/uint16 BGR -- the raw photo at full size (reduced here), or None.
    camera : BrownCamera or None -- lens model used for the residual-vector projection and the
        distortion curve; None means no distortion correction.
    rectified : (data (h, w[, 3]), valid (h, w) bool or None[, grid]) or None -- the output raster;
        its extent comes from ``report["raster"]["extent"]`` (else from the optional grid).
    gsd : GsdMap or None -- from :func:`rectify.gsd_map.gsd_map`.
    title : heading; default the photo's file stem.
    extra_sections : (anchor, nav title, ``<section id=anchor>`` html) tuples inserted before
        the points table (the mosaic's contribution map, for one).
    """
    return write_text_atomic(
        path,
        render_report_html(
            report, photo=photo, camera=camera, rectified=rectified, gsd=gsd, title=title, extra_sections=extra_sections
        ),
    )
