"""Inline SVG for the visual report (:mod:`rectify.writers.report_html`): axes and
ticks, point symbols, the residual bar chart, the radial distortion curve and an image
framed with metre axes and a scale bar.

Plain strings, no plotting library (matplotlib costs about a second to import on a
path that is benchmarked). Every user string (point ids, camera names) goes through
:func:`esc`. Chart coordinates are SVG user units (CSS px at 100 %).
"""

from __future__ import annotations

import html
import math
from typing import TypeGuard

import numpy as np

from rectify.formats.report_json import report_points as point_records
from rectify.writers.shown_points import cap_note, shown_points

NICE = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)
C_CONTROL, C_CHECK, C_PASS, C_FAIL = "#1d4ed8", "#c2410c", "#15803d", "#dc2626"


# ---------------------------------------------------------------------------- text and numbers
def esc(value) -> str:
    """HTML-escape anything (None -> empty)."""
    return html.escape("" if value is None else str(value), quote=True)


def finite(v: object) -> TypeGuard[float]:
    """Whether ``v`` is a finite real number (not a bool, None or a string); numpy scalars
    count, and the guard calls them float since they compute like one."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def nice_floor(x: float) -> float:
    """Largest 'nice' number (1, 1.5, 2, 2.5, 3, 4, 5, 6, 8 x 10^n) not above x > 0."""
    e = math.floor(math.log10(x))
    best = NICE[0] * 10.0**e
    for m in NICE:
        if m * 10.0**e <= x * (1 + 1e-12):
            best = m * 10.0**e
    return best


def ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """Round tick values covering [lo, hi] (1-2-5 steps, about n of them)."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(n, 1)
    e = math.floor(math.log10(raw))
    step = min((m * 10.0**e for m in (1, 2, 5, 10) if m * 10.0**e >= raw), default=raw)
    first = math.ceil(lo / step - 1e-9) * step
    out, t = [], first
    while t <= hi + 1e-9 * step:
        out.append(0.0 if abs(t) < 1e-12 * step else t)
        t += step
    return out


def fmt_tick(v: float) -> str:
    """A tick label: up to six significant digits."""
    return f"{v:.6g}"


def short_label(text, n: int = 14) -> str:
    """``text`` cut to ``n`` characters with an ellipsis (axis labels of point ids)."""
    text = "" if text is None else str(text)
    return text if len(text) <= n else text[: n - 1] + "\u2026"


def fitted_points(report: dict) -> list:
    """The control and check points of a solve report as records (rectify.results.PointResult),
    control points first."""
    return [p for p in point_records(report) if p.role != "dropped"]


# ---------------------------------------------------------------------------- symbols, axes, frames
def point_marker(role: str, x: float, y: float, size: float, cls: str = "") -> str:
    """SVG symbol of a point at (x, y), ``size`` user units: a triangle for a control
    point, a circle for a check point."""
    if role == "control":  # triangle: the survey symbol of a control point
        pts = f"{x:.2f},{y - size:.2f} {x + 0.87 * size:.2f},{y + 0.5 * size:.2f} {x - 0.87 * size:.2f},{y + 0.5 * size:.2f}"
        return f'<polygon class="pt control {cls}" points="{pts}"/>'
    return f'<circle class="pt check {cls}" cx="{x:.2f}" cy="{y:.2f}" r="{0.7 * size:.2f}"/>'


def axes(x0, x1, y0, y1, px0, px1, py0, py1, xlabel, ylabel, xticks=None, yticks=None) -> str:
    """Axes for a chart area (data x0..x1 -> px0..px1, y0..y1 -> py0..py1 with py0 at the bottom)."""
    sx = lambda v: px0 + (v - x0) / (x1 - x0) * (px1 - px0)  # noqa: E731
    sy = lambda v: py0 + (v - y0) / (y1 - y0) * (py1 - py0)  # noqa: E731
    out = [f'<rect class="plot" x="{px0}" y="{py1}" width="{px1 - px0}" height="{py0 - py1}"/>']
    for t in yticks if yticks is not None else ticks(y0, y1):
        out.append(
            f'<line class="grid" x1="{px0}" x2="{px1}" y1="{sy(t):.1f}" y2="{sy(t):.1f}"/>'
            f'<text class="tick" x="{px0 - 6}" y="{sy(t) + 4:.1f}" text-anchor="end">{fmt_tick(t)}</text>'
        )
    for t in xticks if xticks is not None else []:
        out.append(
            f'<line class="grid" y1="{py0}" y2="{py1}" x1="{sx(t):.1f}" x2="{sx(t):.1f}"/>'
            f'<text class="tick" x="{sx(t):.1f}" y="{py0 + 16}" text-anchor="middle">{fmt_tick(t)}</text>'
        )
    out.append(
        f'<text class="axis" x="{(px0 + px1) / 2}" y="{py0 + 34}" text-anchor="middle">{xlabel}</text>'
        f'<text class="axis" transform="translate({px0 - 44},{(py0 + py1) / 2}) rotate(-90)" '
        f'text-anchor="middle">{ylabel}</text>'
    )
    return "".join(out)


def framed_image(
    uri: str, w: float, h: float, extent, overlay: str = "", scalebar: bool = True, label: str = ""
) -> str:
    """An image drawn w x h (display px) in a frame with metre axes; ``extent`` (x0, y0, x1, y1) or None."""
    ml, mb, mt, mr = 58, 42, 8, 12
    out = [
        f'<svg class="framed" width="{w + ml + mr:.0f}" viewBox="0 0 {w + ml + mr:.1f} {h + mt + mb:.1f}" xmlns="http://www.w3.org/2000/svg" '
        f'role="img" aria-label="{esc(label)}">',
        f'<image href="{uri}" x="{ml}" y="{mt}" width="{w:.1f}" height="{h:.1f}" preserveAspectRatio="none"/>',
        f'<rect class="frame" x="{ml}" y="{mt}" width="{w}" height="{h}"/>',
    ]
    if extent is not None:
        x0, y0, x1, y1 = (float(v) for v in extent)
        sx = lambda X: ml + (X - x0) / (x1 - x0) * w  # noqa: E731
        sy = lambda Y: mt + (y1 - Y) / (y1 - y0) * h  # noqa: E731
        for t in ticks(x0, x1, 6):
            out.append(
                f'<line class="tk" x1="{sx(t):.1f}" x2="{sx(t):.1f}" y1="{mt + h}" y2="{mt + h + 5}"/>'
                f'<text class="tick" x="{sx(t):.1f}" y="{mt + h + 18}" text-anchor="middle">{fmt_tick(t)}</text>'
            )
        for t in ticks(y0, y1, 5):
            out.append(
                f'<line class="tk" x1="{ml - 5}" x2="{ml}" y1="{sy(t):.1f}" y2="{sy(t):.1f}"/>'
                f'<text class="tick" x="{ml - 8}" y="{sy(t) + 4:.1f}" text-anchor="end">{fmt_tick(t)}</text>'
            )
        out.append(
            f'<text class="axis" x="{ml + w / 2}" y="{mt + h + 36}" text-anchor="middle">X (m)</text>'
            f'<text class="axis" transform="translate(14,{mt + h / 2}) rotate(-90)" text-anchor="middle">'
            f"Y (m)</text>"
        )
        out.append(overlay)
        if scalebar:
            length = nice_floor(0.2 * (x1 - x0))
            L = length / (x1 - x0) * w
            bx, by = ml + 14, mt + h - 16
            unit = (
                f"{length:g} m"
                if length >= 1
                else f"{length * 100:g} cm"
                if length >= 0.01
                else f"{length * 1000:g} mm"
            )
            out.append(
                f'<rect class="sbbg" x="{bx - 6}" y="{by - 20}" width="{L + 12}" height="30" rx="3"/>'
                f'<rect x="{bx}" y="{by}" width="{L / 2:.1f}" height="6" fill="#111"/>'
                f'<rect x="{bx + L / 2:.1f}" y="{by}" width="{L / 2:.1f}" height="6" fill="#fff" stroke="#111"/>'
                f'<text class="sbt" x="{bx + L / 2:.1f}" y="{by - 5}" text-anchor="middle">{unit}</text>'
            )
    out.append("</svg>")
    return "".join(out)


# ---------------------------------------------------------------------------- charts (report sections)
def residual_chart(report: dict, points: list) -> str:
    """Section ``residuals``: |v| per point (mm) as bars against the tolerance line, with
    the leave-one-out residuals and outliers marked (``points``: :func:`fitted_points` of
    ``report``); above the cap, only the points
    :func:`~rectify.writers.shown_points.shown_points` keeps, with the cap stated."""
    shown = shown_points(points)
    pts = shown.points
    tol = report.get("tolerance_m")
    if not pts:
        return '<section id="residuals"><h2>Residuals</h2><p>No points.</p></section>'
    n = len(pts)
    W, Hh = min(1030, max(560, 90 + 40 * n)), 330
    px0, px1, py0, py1 = 64, W - 16, Hh - 78, 18
    res = [p.residual_m * 1000 for p in pts]
    loo = [p.loo_residual_m for p in pts]
    top = max(res + [float(x) * 1000 for x in loo if finite(x)] + ([float(tol) * 1000] if finite(tol) else []))
    top = (top or 1.0) * 1.12
    tick_values = ticks(0.0, top)
    sy = lambda v: py0 + v / top * (py1 - py0)  # noqa: E731
    bw = (px1 - px0) / n
    out = [
        f'<svg class="chart" width="{W}" viewBox="0 0 {W} {Hh}" xmlns="http://www.w3.org/2000/svg" role="img" '
        f'aria-label="residual bar chart">',
        axes(0, n, 0, top, px0, px1, py0, py1, "", "residual |v| (mm)", yticks=tick_values),
    ]
    every = max(1, math.ceil(n / 60))
    for i, (p, r) in enumerate(zip(pts, res)):
        x = px0 + i * bw
        fail = p.verdict == "fail"
        out.append(
            f'<rect class="bar {p.role}{" fail" if fail else ""}" x="{x + 0.15 * bw:.1f}" y="{sy(r):.1f}" '
            f'width="{0.7 * bw:.1f}" height="{py0 - sy(r):.1f}"><title>{esc(p.id)}: {r:.2f} mm'
            f"</title></rect>"
        )
        if finite(loo[i]):
            yl = sy(float(loo[i]) * 1000)
            out.append(f'<path class="loo" d="M{x + 0.5 * bw:.1f} {yl - 4:.1f} l4 4 l-4 4 l-4 -4 z"/>')
        if p.outlier:
            out.append(f'<text class="bad" x="{x + 0.5 * bw:.1f}" y="{sy(r) - 5:.1f}" text-anchor="middle">!</text>')
        if i % every == 0:
            out.append(
                f'<text class="tick" transform="translate({x + 0.5 * bw + 3:.1f},{py0 + 8}) rotate(-60)" '
                f'text-anchor="end">{esc(short_label(p.id))}</text>'
            )
    if finite(tol):
        yt = sy(float(tol) * 1000)
        out.append(
            f'<line class="tol" x1="{px0}" x2="{px1}" y1="{yt:.1f}" y2="{yt:.1f}"/>'
            f'<text class="tolt halo" x="{px1 - 4}" y="{yt - 5:.1f}" text-anchor="end">tolerance '
            f"{float(tol) * 1000:.2f} mm</text>"
        )
    out.append("</svg>")
    key = (
        f'<span class="sw" style="background:{C_CONTROL}"></span> control point '
        f'<span class="sw" style="background:{C_CHECK}"></span> check point '
        f'<span class="sw fail"></span> beyond tolerance &#9670; leave-one-out residual of a control point '
        f'(its residual when left out of the fit) &nbsp;<b class="bad">!</b> outlier'
    )
    return (
        f'<section id="residuals"><h2>Residuals against the tolerance</h2><figure>{"".join(out)}'
        f"<figcaption>{key}. Dashed line: tolerance ({esc(report.get('tolerance_rule'))})."
        f"{' ' + esc(cap_note(shown)) if shown.capped else ''}</figcaption>"
        f"</figure></section>"
    )


def distortion_chart(camera) -> str:
    """Section ``distortion``: the camera's radial distortion (px) against the radius out
    to the frame corner, and its parameters; a note without camera or distortion."""
    head = '<section id="distortion"><h2>Lens distortion</h2>'
    if camera is None:
        return head + '<p class="note">No camera given: no distortion correction.</p></section>'
    coeffs = ", ".join(
        f"{k} = {getattr(camera, k, 0.0):.6g}" for k in ("k1", "k2", "k3", "k4", "p1", "p2") if getattr(camera, k, 0.0)
    )
    params = (
        f"{esc(getattr(camera, 'name', ''))}: {camera.width} &times; {camera.height} px, "
        f"f<sub>x</sub> = {camera.fx:.2f}, f<sub>y</sub> = {camera.fy:.2f}, c<sub>x</sub> = {camera.cx:.2f}, "
        f"c<sub>y</sub> = {camera.cy:.2f} px" + (f"; {coeffs}" if coeffs else "")
    )
    if not getattr(camera, "has_distortion", False):
        return (
            head
            + f'<p class="note">The camera has no distortion terms: nothing to correct.</p><p>{params}</p></section>'
        )
    r, dr = camera.radial_curve()
    r, dr = np.asarray(r, float), np.asarray(dr, float)
    W, Hh = 640, 300
    px0, px1, py0, py1 = 64, W - 16, Hh - 48, 14
    lo, hi = min(0.0, float(dr.min())), max(0.0, float(dr.max()))
    pad = 0.08 * (hi - lo or 1.0)
    lo, hi = lo - pad, hi + pad
    xt = ticks(0, float(r[-1]))
    x1 = max(float(r[-1]), 1e-9)
    sx = lambda v: px0 + v / x1 * (px1 - px0)  # noqa: E731
    sy = lambda v: py0 + (v - lo) / (hi - lo) * (py1 - py0)  # noqa: E731
    path = "M" + " L".join(f"{sx(a):.1f} {sy(b):.1f}" for a, b in zip(r, dr))
    svg = (
        f'<svg class="chart" width="{W}" viewBox="0 0 {W} {Hh}" xmlns="http://www.w3.org/2000/svg" role="img" '
        f'aria-label="radial distortion curve">'
        + axes(
            0,
            x1,
            lo,
            hi,
            px0,
            px1,
            py0,
            py1,
            "radius from the principal point (px)",
            "radial distortion (px)",
            xticks=xt,
            yticks=ticks(lo, hi),
        )
        + f'<line class="zero" x1="{px0}" x2="{px1}" y1="{sy(0):.1f}" y2="{sy(0):.1f}"/>'
        + f'<path class="curve" d="{path}"/></svg>'
    )
    return (
        head + f"<figure>{svg}<figcaption>Radial displacement r(k<sub>1</sub>r&sup2; + k<sub>2</sub>r&#8308; + "
        f"k<sub>3</sub>r&#8310; + k<sub>4</sub>r&#8312;) out to the frame corner: {dr[-1]:.1f} px there. "
        f"{params}.</figcaption></figure></section>"
    )
