"""The pictures of a mosaic: the contribution map (which photo where) and its HTML section
(:mod:`rectify.mosaic`)."""

from __future__ import annotations

import base64
import os
from html import escape

import cv2
import numpy as np

from rectify.errors import ImageError

#: Contribution map colours (RGB), one per photo (Okabe-Ito, colour-blind safe).
PALETTE = (
    (0, 114, 178),
    (230, 159, 0),
    (0, 158, 115),
    (204, 121, 167),
    (86, 180, 233),
    (213, 94, 0),
    (240, 228, 66),
    (0, 0, 0),
)
#: Largest side of the contribution map, pixels.
MAP_SIDE = 800


def contribution_png(label: np.ndarray, seen_by: np.ndarray, colours) -> bytes:
    """The contribution map as PNG bytes.

    label : (H, W) int, index of the photo each output pixel comes from, -1 for nodata
    seen_by : (H, W) int, how many photos see the pixel
    colours : RGB per photo (cycled when there are more photos than colours)
    Each pixel is drawn in its photo's colour, mixed 40 % with white where several photos
    see it (the overlap); seams (neighbours from different photos) black, nodata light
    grey (236); the longest side at most MAP_SIDE pixels.
    """
    h, w = label.shape
    f = min(1.0, MAP_SIDE / max(h, w))
    size = (max(1, round(w * f)), max(1, round(h * f)))
    small = cv2.resize(label.astype(np.int16), size, interpolation=cv2.INTER_NEAREST) if f < 1 else label
    many = (cv2.resize(seen_by.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) if f < 1 else seen_by) > 1
    img = np.full(small.shape + (3,), 236, np.uint8)
    for i in range(int(small.max()) + 1):
        colour = colours[i % len(colours)]
        img[(small == i) & ~many] = colour[::-1]  # BGR for OpenCV
        img[(small == i) & many] = tint(colour)[::-1]
    # seams: a 3 x 3 neighbourhood holding two photos (and no nodata)
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    lo = cv2.erode(small.astype(np.int16), cross)
    img[(cv2.dilate(small.astype(np.int16), cross) != lo) & (lo >= 0)] = 0
    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 BGR image
        raise ImageError("cannot encode the contribution map")
    return buf.tobytes()


def tint(colour) -> tuple[int, int, int]:
    """The overlap shade of a photo's RGB colour in :func:`contribution_png`."""
    r, g, b = (int(np.rint(0.6 * c + 0.4 * 255)) for c in colour)
    return r, g, b


def _gain(gain) -> str:
    """Exposure gains as text: one number when the channels agree to 0.1 %."""
    if not gain:
        return "&mdash;"
    g = [float(v) for v in gain]
    return f"{g[0]:.3f}" if max(g) - min(g) < 1e-3 else " / ".join(f"{v:.3f}" for v in g)


def contribution_section_html(report: dict, png: bytes | str | os.PathLike | None = None) -> str:
    """``<section id="mosaic">`` for the HTML report: the contribution map (``png``: its bytes
    or the ``<stem>.mosaic.png`` file, embedded), a per-photo table (colour, share, sigma
    over its part, exposure gain, points, RMSE, verdict) and the shared points' disagreement. Every string from the user is escaped."""
    if isinstance(png, (str, os.PathLike)):
        with open(png, "rb") as fh:
            png = fh.read()
    mos = report.get("mosaic") or {}
    mm = lambda v: "&mdash;" if v is None else f"{1e3 * float(v):.2f}&nbsp;mm"  # noqa: E731
    out = ['<section id="mosaic"><h2>Mosaic: which photo where</h2>']
    if png:
        uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
        out.append(
            f'<figure><img src="{uri}" alt="contribution map" style="max-width:100%">'
            f"<figcaption>Each output pixel in the colour of the photo it comes from (the smallest "
            f"predicted &sigma; of a located point, least oblique, away from the photo border); lighter: seen by several photos; black: "
            f"seams, blended over {escape(str(mos.get('seam_px', '')))} output pixels "
            f"({escape(str(mos.get('blend', '')))}). Facade-up is up.</figcaption></figure>"
        )
    rows = "".join(
        f'<tr><td><span class="sw" style="background:{escape(p.get("colour", ""))}"></span> '
        f"{escape(str(p.get('name')))}</td><td>{100 * float(p.get('share') or 0):.1f}&nbsp;%</td>"
        f"<td>{mm(p.get('sigma_m'))}</td><td>{_gain(p.get('gain'))}</td>"
        f"<td>{p.get('n_control')}</td><td>{p.get('n_check')}</td><td>{mm(p.get('rmse_control_m'))}</td>"
        f"<td>{mm(p.get('rmse_check_m'))}</td><td>{escape(str(p.get('verdict')))}</td></tr>"
        for p in mos.get("photos", [])
    )
    out.append(
        '<table class="data"><tr><th>photo</th><th>share</th><th>&sigma; there</th><th>gain</th><th>control</th><th>check</th>'
        f"<th>RMSE control</th><th>RMSE check</th><th>verdict</th></tr>{rows}</table>"
    )
    if mos.get("primary"):
        out.append(
            f'<p class="note">The photo, residual and points sections show photo '
            f"{escape(str(mos['primary']))} (the largest share) on its photo; the other photos' points "
            f"are listed as photo:id without pixel positions.</p>"
        )
    shared = mos.get("shared_points") or []
    if shared:
        body = "".join(
            f'<tr class="{"fail" if e.get("exceeds") else ""}"><td>{escape(str(e.get("id")))}</td>'
            f"<td>{escape(' / '.join(map(str, e.get('photos', []))))}</td><td>{mm(e.get('dX_m'))}</td>"
            f"<td>{mm(e.get('dY_m'))}</td><td>{mm(e.get('d_m'))}</td>"
            f"<td>{'exceeds' if e.get('exceeds') else 'ok'}</td></tr>"
            for e in shared
        )
        out.append(
            f"<h3>Points shared by two photos</h3><p>Each photo's pixel mapped through its own "
            f"transform; RMS disagreement {mm(mos.get('shared_rms_m'))}, tolerance "
            f"{mm(mos.get('shared_tolerance_m'))} ({escape(str(mos.get('shared_tolerance_rule', '')))}). "
            f'A disagreement shows as a step across the seam.</p><table class="data"><tr><th>id</th>'
            f"<th>photos</th><th>dX</th><th>dY</th><th>|d|</th><th></th></tr>{body}</table>"
        )
    else:
        out.append('<p class="note">No point is shared by two photos: the photos\' agreement is not checked.</p>')
    return "".join(out) + "</section>"
