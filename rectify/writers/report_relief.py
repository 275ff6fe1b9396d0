"""The "Relief" section of the HTML report: the relief allowance map with the facade's
elements drawn over it, the summary sentence and the element checks.

:func:`relief_html` returns an ``(anchor, title, html)`` tuple for
:func:`rectify.writers.report_html.write_report_html`'s ``extra_sections``. The map is
recomputed from the report's ``relief`` section (foot point, D, tolerance, extent):
``allowance = tol D / rho`` on a grid of at most 480 px, coloured from red (little relief
allowed) to green, with rings at the reference depths of :data:`rectify.spatial.relief.REFERENCE_DEPTHS_M`
and the camera's foot point marked. Facade up is up (Y up), as on the photo-plane.
"""

from __future__ import annotations

from html import escape as esc

import numpy as np

from rectify.spatial.relief import REFERENCE_DEPTHS_M
from rectify.writers.raster_view import data_uri

__all__ = ["relief_html", "allowance_image"]

_W = 480


def allowance_image(section: dict, width: int = _W) -> tuple[np.ndarray, float]:
    """(BGR uint8 image of the allowance over the section's extent, metres per pixel)."""
    x0, y0, x1, y1 = section["extent_m"]
    s = (x1 - x0) / width
    h = max(1, int(round((y1 - y0) / s)))
    X = x0 + s * (np.arange(width) + 0.5)
    Y = y1 - s * (np.arange(h) + 0.5)
    fx, fy = section["foot_point_m"]
    rho = np.hypot(X[None, :] - fx, Y[:, None] - fy)
    with np.errstate(divide="ignore"):
        allow = section["tolerance_m"] * section["distance_m"] / rho
    # log scale between 1 cm and 1 m: red -> yellow -> green
    t = np.clip((np.log10(np.maximum(allow, 1e-6)) + 2.0) / 2.0, 0.0, 1.0)
    r = np.where(t < 0.5, 1.0, 2.0 * (1.0 - t))
    g = np.where(t < 0.5, 2.0 * t, 1.0)
    img = np.stack([0.25 * np.ones_like(t), g, r], axis=-1)
    return np.clip(np.rint(255 * (0.35 + 0.65 * img)), 0, 255).astype(np.uint8), s


def relief_html(section: dict | None, elements=None) -> tuple[str, str, str]:
    """The report section (see the module docstring); a plain statement without a pose."""
    head = '<section id="relief"><h2>Relief allowance</h2>'
    if not section or not section.get("pose_known"):
        note = (section or {}).get("note", "no relief allowance was computed")
        return "relief", "Relief", head + f"<p>{esc(note)}</p></section>"
    parts = [
        head,
        f"<p>{esc(section['sentence'])}.</p>",
        f"<p>Camera {section['distance_m']:.2f} m from the plane, foot point X = {section['foot_point_m'][0]:.2f} m, "
        f"Y = {section['foot_point_m'][1]:.2f} m, look angle {section['look_angle_deg']:.1f}&deg;; pose from "
        f"the {esc(section.get('source', 'fit'))}. Allowance = tolerance &times; D / &rho;, displacement = "
        f"&rho; &times; depth / D.</p>",
    ]
    if section.get("tolerance_m"):
        parts.append(_map_svg(section, elements))
    rows = [
        f'<tr class="{"fail" if c["verdict"] == "fail" else ""}"><td>{esc(c["id"])}</td><td>{esc(c["layer"])}</td>'
        f"<td>{1000 * c['depth_m']:.0f}</td><td>{1000 * c['displacement_m']:.1f}</td><td>{esc(c['verdict'])}</td></tr>"
        for c in section.get("elements", [])
    ]
    if rows:
        parts.append(
            '<table class="data"><tr><th>element</th><th>layer</th><th>depth mm</th>'
            "<th>displacement mm</th><th>verdict</th></tr>" + "".join(rows) + "</table>"
        )
    parts.append("</section>")
    return "relief", "Relief", "".join(parts)


def _map_svg(section: dict, elements) -> str:
    img, s = allowance_image(section)
    h, w = img.shape[:2]
    x0, _, _, y1 = section["extent_m"]
    fx, fy = section["foot_point_m"]

    def px(X, Y):
        return (X - x0) / s, (y1 - Y) / s

    out = [
        f'<svg viewBox="0 0 {w} {h}" width="{w}" height="{h}" xmlns="http://www.w3.org/2000/svg" '
        f'class="relief-map"><image href="{data_uri(img, "png")}" width="{w}" height="{h}"/>'
    ]
    cx, cy = px(fx, fy)
    for d in REFERENCE_DEPTHS_M:
        rr = section["tolerance_m"] * section["distance_m"] / d / s
        if rr < 2 * (w + h):
            out.append(
                f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="{rr:.1f}" fill="none" stroke="#333" '
                f'stroke-width="0.8" stroke-dasharray="4 3"><title>{100 * d:g} cm allowed inside</title>'
                f"</circle>"
            )
    flagged = set(section.get("elements_failed", []))
    for e in elements or ():
        pts = " ".join("%.1f,%.1f" % px(X, Y) for X, Y in e.coords)
        tag = "polygon" if e.kind == "polygon" else "polyline"
        col = "#c00" if e.id in flagged else "#1f3a93"
        out.append(
            f'<{tag} points="{pts}" fill="none" stroke="{col}" stroke-width="1.5"><title>{esc(e.id)}</title></{tag}>'
        )
    out.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="4" fill="#000"><title>camera foot point</title></circle>')
    out.append("</svg>")
    return "".join(out)
