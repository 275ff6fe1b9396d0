"""The HTML report's sections of a registration and of a comparison (``rectify register``,
``rectify change``): the figures of the fit, the plan and the later state side by side, a
swipe and a blink view of the two on the common grid, and the change overlay with its
polygons (extra sections of :func:`rectify.writers.report_html.write_report_html`)."""

from __future__ import annotations

import cv2
import numpy as np

from rectify.writers.raster_view import data_uri, downsample
from rectify.writers.report_svg import esc

__all__ = ["registration_html", "change_html", "side_by_side_html", "swipe_html", "overlay_html"]

#: Longest side of the pictures, pixels.
SIDE_PX = 900
_NODATA = (200, 200, 200)
_CSS = (
    "<style>.rg-pair{display:flex;gap:8px;flex-wrap:wrap}.rg-pair figure{margin:0;flex:1 1 45%}"
    ".rg-pair img,.rg-swipe img,.rg-blink img{width:100%;display:block}"
    ".rg-swipe,.rg-blink{position:relative;max-width:SIDEpx}"
    ".rg-swipe img.top,.rg-blink img.top{position:absolute;left:0;top:0}"
    "@keyframes rgblink{0%,49%{opacity:1}50%,100%{opacity:0}}"
    ".rg-blink img.top{animation:rgblink 1.6s step-end infinite}"
    ".rg-blink:hover img.top{animation-play-state:paused}</style>"
)


def _small(image: np.ndarray, valid: np.ndarray | None) -> np.ndarray:
    img = downsample(np.asarray(image), SIDE_PX)
    if valid is not None:
        v = downsample(np.asarray(valid, bool).view(np.uint8), SIDE_PX, mask=True)
        img = img.copy()
        img[v == 0] = _NODATA
    return img


def _fmt(v, digits: int = 2, scale: float = 1.0, unit: str = "") -> str:
    if v is None or not np.isfinite(v):
        return "&ndash;"
    return f"{v * scale:.{digits}f}{unit}"


def side_by_side_html(a: np.ndarray, b: np.ndarray, labels=("plan", "later")) -> str:
    """Two pictures (uint8 BGR of one size) side by side with their captions."""
    return (
        '<div class="rg-pair">'
        + "".join(
            f'<figure><img alt="{esc(t)}" src="{data_uri(img, "jpg", 85)}"><figcaption>{esc(t)}</figcaption></figure>'
            for img, t in zip((a, b), labels)
        )
        + "</div>"
    )


def swipe_html(a: np.ndarray, b: np.ndarray, key: str) -> str:
    """A swipe view (a slider uncovers ``b`` over ``a``) and a blink view (the two alternate;
    hovering stops it) of two pictures of one size."""
    ua, ub = data_uri(a, "jpg", 85), data_uri(b, "jpg", 85)
    slider = (
        f'<input type="range" min="0" max="100" value="50" style="width:100%;max-width:{SIDE_PX}px" '
        f"oninput=\"document.getElementById('{key}').style.clipPath='inset(0 0 0 '+this.value+'%)'\">"
    )
    return (
        f'<h3>Swipe</h3><div class="rg-swipe"><img alt="plan" src="{ua}">'
        f'<img id="{key}" class="top" alt="later" src="{ub}" style="clip-path:inset(0 0 0 50%)"></div>{slider}'
        f'<p class="note">Left of the slider the plan, right of it the later state, on the same grid.</p>'
        f'<h3>Blink</h3><div class="rg-blink"><img alt="plan" src="{ua}"><img class="top" alt="later" src="{ub}">'
        '</div><p class="note">The plan and the later state alternate; hover to stop.</p>'
    )


def overlay_html(image: np.ndarray, change, grid_shape: tuple[int, int], extent) -> str:
    """The later state with the changed pixels tinted red and the change polygons outlined (SVG)."""
    img = image.astype(np.float32).copy()
    m = downsample(change.mask.view(np.uint8), SIDE_PX, mask=True) > 0
    img[m] = 0.5 * img[m] + 0.5 * np.array([40, 40, 255], np.float32)
    small = np.clip(img, 0, 255).astype(np.uint8)
    h, w = small.shape[:2]
    x0, y0, x1, y1 = extent
    polys = []
    for p in change.polygons:
        c = np.asarray(p["coords"])
        pts = " ".join(f"{(X - x0) / (x1 - x0) * w:.1f},{(y1 - Y) / (y1 - y0) * h:.1f}" for X, Y in c)
        cx, cy = c.mean(axis=0)
        polys.append(
            f'<polygon points="{pts}" fill="none" stroke="#ff0" stroke-width="2"><title>{esc(p["id"])}: '
            f'{p["area_m2"]:.3f} m²</title></polygon><text x="{(cx - x0) / (x1 - x0) * w:.1f}" '
            f'y="{(y1 - cy) / (y1 - y0) * h:.1f}" fill="#ff0" font-size="14">{esc(p["id"])}</text>'
        )
    return (
        f'<svg viewBox="0 0 {w} {h}" style="width:100%;max-width:{SIDE_PX}px" role="img" aria-label="changes">'
        f'<image href="{data_uri(small, "jpg", 85)}" width="{w}" height="{h}"/>{"".join(polys)}</svg>'
    )


def _change_table(section: dict) -> str:
    rows = "".join(
        f"<tr><td>{esc(p['id'])}</td><td>{p['area_m2']:.4f}</td><td>{p['mean_difference']:.1f}</td>"
        f"<td>{p['mean_luminance_change']:+.1f}</td><td>{p['centroid'][0]:.3f}, {p['centroid'][1]:.3f}</td></tr>"
        for p in section.get("polygons", [])
    )
    head = (
        "<table><thead><tr><th>id</th><th>area m²</th><th>mean difference</th><th>luminance change</th>"
        "<th>centroid X, Y m</th></tr></thead><tbody>"
    )
    summary = (
        f"<p>{section.get('n', 0)} change polygons, {_fmt(section.get('changed_area_m2'), 3)} m² "
        f"({_fmt(section.get('changed_share'), 2, 100, ' %')} of the common area); threshold "
        f"{_fmt(section.get('threshold'), 1)} levels (median {_fmt(section.get('difference_median'), 1)} + "
        f"k &times; 1.4826 MAD {_fmt(section.get('difference_mad'), 1)}), minimum area "
        f"{_fmt(section.get('min_area_m2'), 4)} m².</p>"
    )
    return summary + (head + rows + "</tbody></table>" if rows else "<p>No change found.</p>")


def _pictures(plan, data, valid, change) -> str:
    a = _small(plan.image, plan.valid)
    b = _small(data, valid)
    if b.shape != a.shape:
        b = cv2.resize(b, (a.shape[1], a.shape[0]), interpolation=cv2.INTER_AREA)
    return (
        _CSS.replace("SIDE", str(SIDE_PX))
        + "<h3>Side by side</h3>"
        + side_by_side_html(a, b, ("plan", "later state, on the plan's grid"))
        + swipe_html(a, b, "rg-top")
        + "<h3>Changes</h3>"
        + overlay_html(b, change, plan.grid.shape, plan.grid.extent)
    )


def registration_html(report: dict, plan, data, valid, change) -> tuple[str, str, str]:
    """(anchor, title, ``<section>``) of a registration: its figures, the pictures, the changes."""
    r = report.get("registration") or {}
    ties, chk, ov, sm = r.get("ties") or {}, r.get("check") or {}, r.get("overlap") or {}, r.get("sigma_map") or {}
    rows = [
        ("plan", esc(r.get("plan"))),
        (
            "tie points",
            f"{ties.get('stable')} stable of {ties.get('n')} ({ties.get('rejected_gross')} gross, "
            f"{ties.get('rejected_snooping')} by data snooping: candidates for change)",
        ),
        ("sigma0", f"{_fmt(r.get('sigma0_px'))} plan px ({_fmt(r.get('sigma0_m'), 2, 1000, ' mm')})"),
        ("RMS of the tie residuals", f"{_fmt(r.get('rms_px'))} plan px"),
        ("predicted sigma", f"median {_fmt(sm.get('median_gsd'), 3)}, max {_fmt(sm.get('max_gsd'), 3)} plan px"),
        ("check points", f"{chk.get('n')}, RMSE {_fmt(chk.get('rmse_m'), 2, 1000, ' mm')}" if chk else "none given"),
        ("overlap", f"{_fmt(ov.get('share_of_plan'), 1, 100, ' %')} of the plan"),
    ]
    table = "<table><tbody>" + "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows) + "</tbody></table>"
    body = table + _pictures(plan, data, valid, change) + _change_table(report.get("change") or {})
    return (
        "registration",
        "Registration",
        f'<section id="registration"><h2>Registration to the plan</h2>{body}</section>',
    )


def change_html(report: dict, plan, data, valid, change) -> tuple[str, str, str]:
    """(anchor, title, ``<section>``) of a comparison of two photo-planes on one grid."""
    c = report.get("compared") or {}
    head = f"<p>Plan {esc(c.get('plan'))}, later {esc(c.get('later'))}.</p>"
    body = head + _pictures(plan, data, valid, change) + _change_table(report.get("change") or {})
    return "change", "Change", f'<section id="change"><h2>What changed</h2>{body}</section>'
