"""The overview's view of a large photo: a zoom level and a centre, and the window they show.

Plain functions (no Streamlit). The view of a facade is ``{"zoom": z, "cx": u, "cy": v}``
(z = 1 shows the whole photo; ``cx``, ``cy`` in photo pixels as displayed). It shows the
*window* ``(x0, y0, w, h)`` of photo pixels: ``w = ceil(W / z)`` by ``h = ceil(H / z)``,
centred on (cx, cy) and shifted to stay inside the photo. The window is drawn edge to edge
in the overview image, so a click maps back by the loupe's rule (to half a shown pixel,
i.e. +-0.5 w / shown_w photo px).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from rectify.app import state as sup

#: The overview's zoom levels (1: the whole photo).
ZOOMS = (1, 2, 4, 8, 16)


def full_view(photo_size) -> dict:
    """The view of the whole photo (zoom 1, centred)."""
    W, H = (int(s) for s in photo_size)
    return {"zoom": 1, "cx": (W - 1) / 2.0, "cy": (H - 1) / 2.0}


def checked_view(view, photo_size) -> dict:
    """``view`` (or None) as a valid view of a photo of ``photo_size`` (W, H px): a known
    zoom level, the centre a number inside the photo; anything else is the whole photo."""
    W, H = (int(s) for s in photo_size)
    if not isinstance(view, dict) or view.get("zoom") not in ZOOMS:
        return full_view(photo_size)
    try:
        cx, cy = float(view["cx"]), float(view["cy"])
    except (KeyError, TypeError, ValueError):
        return full_view(photo_size)
    if not (math.isfinite(cx) and math.isfinite(cy)):
        return full_view(photo_size)
    return {"zoom": int(view["zoom"]), "cx": min(max(cx, 0.0), W - 1.0), "cy": min(max(cy, 0.0), H - 1.0)}


def window(view, photo_size) -> tuple[int, int, int, int]:
    """(x0, y0, w, h): the photo pixels the view shows (top-left pixel, size), inside the photo."""
    v = checked_view(view, photo_size)
    out = []
    for c, size in ((v["cx"], int(photo_size[0])), (v["cy"], int(photo_size[1]))):
        n = max(1, math.ceil(size / v["zoom"]))
        out.append((int(min(max(math.floor(c + 0.5) - n // 2, 0), size - n)), n))
    (x0, w), (y0, h) = out
    return x0, y0, w, h


def view_to_photo(d, shown_size, win) -> np.ndarray:
    """Clicked CSS pixels (N, 2) of the view's image shown at ``shown_size`` (w, h CSS px)
    -> photo pixels (N, 2) as displayed: u = x0 + (d + 0.5) * w / shown_w - 0.5."""
    x0, y0, w, h = win
    return sup.display_to_photo(d, shown_size, (w, h)) + (x0, y0)


def photo_to_view(uv, shown_size, win) -> np.ndarray:
    """Inverse of :func:`view_to_photo` (pixel-centre convention: round to get the CSS pixel)."""
    x0, y0, w, h = win
    return sup.photo_to_display(np.asarray(uv, float).reshape(-1, 2) - (x0, y0), shown_size, (w, h))


def zoomed(view, zoom: int, photo_size, centre=None) -> dict:
    """The view at another zoom level, around ``centre`` (photo px; None: where it was)."""
    v = checked_view(view, photo_size)
    if zoom not in ZOOMS:
        zoom = 1
    cx, cy = (v["cx"], v["cy"]) if centre is None else (float(centre[0]), float(centre[1]))
    return checked_view({"zoom": int(zoom), "cx": cx, "cy": cy}, photo_size)


def follow(view, box, photo_size) -> dict:
    """The view moved so that the photo box (x0, y0, x1, y1 px, e.g. the loupe) lies inside
    it: unchanged when it already does, else centred on the box."""
    v = checked_view(view, photo_size)
    x0, y0, w, h = window(v, photo_size)
    if box[0] >= x0 and box[1] >= y0 and box[2] <= x0 + w and box[3] <= y0 + h:
        return v
    return zoomed(v, v["zoom"], photo_size, ((box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0))


def view_image(display: np.ndarray, overview: np.ndarray, win, photo_size, shown_w: int, rgb) -> np.ndarray:
    """The 8-bit RGB image of the window ``win`` at ``shown_w`` px wide (area-averaged).

    display : (H, W[, C]) the photo as displayed; overview : the whole photo's RGB overview
    (the whole photo's window is drawn from it); rgb : callable, a crop of ``display`` ->
    8-bit RGB. A smaller window is cropped from ``display`` exactly and shrunk (or enlarged
    pixel by pixel when it has fewer pixels than ``shown_w``).
    """
    x0, y0, w, h = win
    W, H = (int(s) for s in photo_size)
    shown_w = max(1, int(shown_w))
    shown_h = max(1, round(h * shown_w / w))
    if (x0, y0, w, h) == (0, 0, W, H):  # the whole photo: its overview, edge to edge
        src = overview
    else:  # a window: the photo's own pixels, cropped exactly, then shrunk
        src = display[y0 : y0 + h, x0 : x0 + w]
        if src.shape[1] > shown_w:
            src = cv2.resize(src, (shown_w, shown_h), interpolation=cv2.INTER_AREA)
        src = rgb(src)
    if src.shape[1] == shown_w and src.shape[0] == shown_h:
        return np.ascontiguousarray(src)
    interp = cv2.INTER_AREA if src.shape[1] > shown_w else cv2.INTER_NEAREST
    return cv2.resize(src, (shown_w, shown_h), interpolation=interp)
