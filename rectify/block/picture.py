"""The block picture (``<stem>.block.png``) and its HTML report section: the predicted sigma of a
located point over the facade (from the photo that gives each part of the mosaic, its block
covariance plus one pixel of its GSD: :func:`rectify.mosaic.quality.precision_map`), each
photo's footprint in its mosaic colour, the tie points, the control points (triangles) and the
check points (circles, red when beyond the tolerance). Facade-up is up."""

from __future__ import annotations

import base64
from html import escape

import cv2
import numpy as np

#: Width of the picture, pixels.
WIDTH_PX = 1400
#: Colour ramp of the sigma map (OpenCV's), and its range: 0 to this many times the median sigma.
COLORMAP = cv2.COLORMAP_VIRIDIS
RANGE_X_MEDIAN = 3.0


def _border(size: tuple[int, int], n: int = 64) -> np.ndarray:
    """(4n, 2) raw pixels around a photo's frame, clockwise from the top-left corner."""
    w, h = size
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    top = np.c_[t * (w - 1), np.zeros(n)]
    right = np.c_[np.full(n, w - 1.0), t * (h - 1)]
    bottom = np.c_[(1 - t) * (w - 1), np.full(n, h - 1.0)]
    left = np.c_[np.zeros(n), (1 - t) * (h - 1)]
    return np.vstack([top, right, bottom, left])


def sigma_cells(parts, label: np.ndarray) -> np.ndarray:
    """(nh, nw) predicted sigma (metres) per coarse cell of the mosaic's score grid: that of the
    photo whose label holds the cell centre (NaN where no photo gives it)."""
    g0 = parts[0].gmap
    rows = np.minimum(((np.arange(g0.shape[0]) + 0.5) * g0.step_px).astype(int), label.shape[0] - 1)
    cols = np.minimum(((np.arange(g0.shape[1]) + 0.5) * g0.step_px).astype(int), label.shape[1] - 1)
    cell_label = label[np.ix_(rows, cols)]
    out = np.full(g0.shape, np.nan)
    for i, part in enumerate(parts):
        out[cell_label == i] = part.sigma[cell_label == i]
    return out


def block_png(sol, parts, label: np.ndarray, grid, tolerance_m: float | None) -> tuple[bytes, dict]:
    """(PNG bytes, summary {sigma_median_m, sigma_max_m, range_m}) of the block picture."""
    sigma = sigma_cells(parts, label)
    finite = np.isfinite(sigma) & (sigma < np.inf)
    x0, y0, x1, y1 = grid.extent
    scale = WIDTH_PX / (x1 - x0)  # picture pixels per metre
    H = max(1, int(round((y1 - y0) * scale)))
    top = max(float(np.median(sigma[finite])) * RANGE_X_MEDIAN, 1e-9) if finite.any() else 1.0
    norm = np.where(finite, np.clip(sigma / top, 0.0, 1.0) * 255, 0).astype(np.uint8)
    img = cv2.applyColorMap(cv2.resize(norm, (WIDTH_PX, H), interpolation=cv2.INTER_NEAREST), COLORMAP)
    mask = cv2.resize(finite.astype(np.uint8), (WIDTH_PX, H), interpolation=cv2.INTER_NEAREST) > 0
    img[~mask] = (255, 255, 255)

    def px(XY) -> np.ndarray:
        XY = np.asarray(XY, float).reshape(-1, 2)
        cols = np.column_stack([(XY[:, 0] - x0) * scale, (y1 - XY[:, 1]) * scale])
        return np.asarray(np.rint(cols), dtype=np.int32)

    for part, p in zip(parts, sol.photos):
        uu = p.camera.undistort(_border(p.size)[p.camera.valid_distorted(_border(p.size))])
        fp = part.solution.surface.footprint(uu)
        if len(fp):
            b, g, r = part.colour[2], part.colour[1], part.colour[0]
            cv2.polylines(img, [px(fp)], True, (int(b), int(g), int(r)), 2, cv2.LINE_AA)
    fit = sol.fit
    ties = fit.XY[~fit.obs.is_control & np.isfinite(fit.XY[:, 0])]
    for q in px(ties):
        cv2.circle(img, (int(q[0]), int(q[1])), 1, (255, 255, 255), -1)
    for q in px(fit.obs.control_XY[fit.obs.is_control]):
        tri = np.array([[q[0], q[1] - 8], [q[0] - 7, q[1] + 5], [q[0] + 7, q[1] + 5]], np.int32)
        cv2.fillPoly(img, [tri], (0, 0, 230))
        cv2.polylines(img, [tri], True, (255, 255, 255), 1, cv2.LINE_AA)
    for e in sol.checks.values():
        d = float(np.hypot(*(np.asarray(e["XY"]) - np.asarray(e["surveyed"]))))
        bad = tolerance_m is not None and d > tolerance_m
        q = px(e["surveyed"])[0]
        cv2.circle(img, (int(q[0]), int(q[1])), 6, (0, 0, 255) if bad else (255, 255, 255), 2, cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img)
    summary = {
        "sigma_median_m": float(np.median(sigma[finite])) if finite.any() else None,
        "sigma_max_m": float(sigma[finite].max()) if finite.any() else None,
        "range_m": [0.0, top],
    }
    return bytes(buf), summary


def block_section_html(report: dict, png: bytes) -> str:
    """``<section id="block">``: the picture, the adjustment's figures and the pairs of photos."""
    b, t = report.get("block") or {}, report.get("tie_points") or {}
    mm = lambda v: "&mdash;" if v is None else f"{1e3 * float(v):.2f}&nbsp;mm"  # noqa: E731
    px = lambda v: "&mdash;" if v is None else f"{float(v):.2f}&nbsp;px"  # noqa: E731
    pic = b.get("picture") or {}
    s0 = "&mdash;" if b.get("sigma0") is None else f"{float(b['sigma0']):.2f}"
    uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
    out = [
        '<section id="block"><h2>Block adjustment</h2>',
        f'<figure><img src="{uri}" alt="block picture" style="max-width:100%"><figcaption>Predicted '
        f"&sigma; of a located point over the facade (0 to {mm((pic.get('range_m') or [0, None])[1])}, "
        "dark to light), each photo's footprint in its colour, tie points (dots), control points "
        "(triangles), check points (circles; red beyond the tolerance). Facade-up is up.</figcaption></figure>",
        f"<p>{escape(str(b.get('n_photos')))} photos adjusted together: &sigma;0 "
        f"{s0}, redundancy "
        f"{escape(str(b.get('redundancy')))}, {escape(str(t.get('count')))} tie points "
        f"(RMS {px(t.get('rms_px'))}, {mm(t.get('rms_m'))}), check RMSE {mm(b.get('rmse_check_m'))}. "
        f"Datum: {escape(str(b.get('datum', '')))}.</p>",
    ]
    rows = "".join(
        f"<tr><td>{escape(' - '.join(p['photos']))}</td><td>{p['ties']}</td><td>{px(p.get('rms_px'))}</td>"
        f"<td>{mm(p.get('rms_m'))}</td></tr>"
        for p in t.get("pairs", [])
    )
    out.append(
        f'<table class="data"><tr><th>pair</th><th>ties</th><th>RMS</th><th>RMS on the facade</th></tr>{rows}</table>'
    )
    for r in t.get("rejected_pairs", []):
        out.append(f'<p class="note">Pair {escape(" - ".join(r["photos"]))} rejected: {escape(r["reason"])}</p>')
    return "".join(out) + "</section>"
