"""The HTML report's section on a facade that is not one plane: the fitted cylinder or cone
(radius, axis, sigma, the developed arc, each point's distance from the surface) or the parts
of a stepped wall (id, depth, area), from the report's ``surface`` section."""

from __future__ import annotations

from html import escape as esc

__all__ = ["surface_html"]


def _mm(v) -> str:
    return "&ndash;" if v is None else f"{1000 * v:.1f}"


def _developed(s: dict) -> list[str]:
    arc = s.get("developed") or {}
    out = [
        f"<p>A {esc(s['type'])} fitted to {len(s['points'])} control points in E, N, H by least squares: "
        f"radius {s['radius_m']:.4f} m (&sigma; {_mm(s['sigma_radius_m'])} mm), axis {esc(s['axis_mode'])} "
        f"(tilt {s['axis_tilt_deg']:.3f}&deg;), &sigma;0 {_mm(s['sigma0_m'])} mm, RMS of the control from the "
        f"surface {_mm(s['rms_from_surface_m'])} mm.</p>",
    ]
    if s["type"] == "cone":
        out.append(f"<p>Half-angle {s['half_angle_deg']:.3f}&deg;.</p>")
    zero = s.get("zero") or {}
    where = f"point {esc(zero['point'])}, " if zero.get("point") else ""
    out.append(
        f"<p>Developed frame: {esc(s.get('frame_note', ''))}. Zero line: {where}azimuth "
        f"{zero.get('azimuth_deg', 0.0):.2f}&deg;.</p>"
    )
    if arc.get("arc_deg"):
        a0, a1 = arc["arc_deg"]
        out.append(
            f"<p>Developed from {a0:.1f}&deg; to {a1:.1f}&deg; ({arc['arc_m']:.3f} m of arc), where the view "
            f"meets the wall within {arc['max_incidence_deg']:g}&deg; of its normal; nodata beyond.</p>"
        )
    rows = "".join(f"<tr><td>{esc(p['id'])}</td><td>{_mm(p['distance_m'])}</td></tr>" for p in s["points"])
    out.append(f'<table class="data"><tr><th>point</th><th>distance from the surface mm</th></tr>{rows}</table>')
    return out


def _stepped(s: dict) -> list[str]:
    rows = "".join(
        f"<tr><td>{esc(p['id'])}</td><td>{1000 * p['depth_m']:+.0f}</td><td>{p['area_m2']:.2f}</td></tr>"
        for p in s["parts"]
    )
    out = [
        f"<p>{len(s['parts'])} part(s) in front of the wall or set back, each shown at its true position; "
        "the wall behind a nearer part is nodata.</p>",
        f'<table class="data"><tr><th>part</th><th>depth mm</th><th>area m&sup2;</th></tr>{rows}</table>',
    ]
    out += [f"<p>{esc(n)}</p>" for n in s.get("overlaps") or ()]
    return out


def surface_html(section: dict | None) -> tuple[str, str, str] | None:
    """(anchor, title, HTML) of the ``surface`` section, None for a plain plane."""
    if not section or section.get("type") not in ("stepped", "cylinder", "cone"):
        return None
    body = _stepped(section) if section["type"] == "stepped" else _developed(section)
    return "surface", "Surface", '<section id="surface"><h2>Surface</h2>' + "".join(body) + "</section>"
