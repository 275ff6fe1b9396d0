"""Architectural elements drawn on the app's rectified preview (plain, no Streamlit): the
preview's pixels <-> facade metres through the raster's grid, and the element rows."""

from __future__ import annotations

import re

import numpy as np

from rectify.app.state import display_to_photo, next_free_id, photo_to_display
from rectify.errors import SettingsError

__all__ = ["ELEMENT_KINDS", "preview_to_facade", "facade_to_preview", "add_vertex", "next_element_id"]


def _xy(a) -> np.ndarray:
    """(N, 2) float of one point (2,) or of points (N, 2)."""
    arr = np.asarray(a, dtype=np.float64)
    return arr[None, :] if arr.shape == (2,) else arr


def preview_to_facade(d, shown_size, raster: dict) -> np.ndarray:
    """Clicked CSS pixels (N, 2) of the rectified preview shown at ``shown_size`` (w, h CSS
    px) -> facade metres (N, 2) X right, Y up.

    raster : the report's ``raster`` {extent [X0, Y0, X1, Y1] outer pixel edges, gsd_m,
    width, height}. The preview (any reduction of the raster) covers the raster edge to
    edge, so :func:`display_to_photo` gives raster pixels (c, r), centre of the top-left
    pixel = (0, 0), and X = X0 + (c + 0.5) gsd, Y = Y1 - (r + 0.5) gsd (the grid's
    affine, :class:`rectify.grid.OutputGrid`).
    """
    x0, _, _, y1 = (float(v) for v in raster["extent"])
    g = float(raster["gsd_m"])
    cr = display_to_photo(d, shown_size, (int(raster["width"]), int(raster["height"])))
    return np.column_stack([x0 + (cr[:, 0] + 0.5) * g, y1 - (cr[:, 1] + 0.5) * g])


def facade_to_preview(XY, shown_size, raster: dict) -> np.ndarray:
    """Inverse of :func:`preview_to_facade`: facade metres (N, 2) -> CSS pixel coordinates
    (N, 2) of the shown preview, pixel-centre convention."""
    x0, _, _, y1 = (float(v) for v in raster["extent"])
    g = float(raster["gsd_m"])
    XY = _xy(XY)
    cr = np.column_stack([(XY[:, 0] - x0) / g - 0.5, (y1 - XY[:, 1]) / g - 0.5])
    return photo_to_display(cr, shown_size, (int(raster["width"]), int(raster["height"])))


ELEMENT_KINDS = ("polygon", "line")


def add_vertex(elements, element: str, layer: str, kind: str, XY) -> list[dict]:
    """Copy of the vertex table ``elements`` with a vertex (X, Y metres) appended to
    ``element`` (the table's rows {element, layer, kind, X, Y})."""
    eid = str(element).strip()
    if not eid:
        raise SettingsError("give the element an id before drawing it")
    if kind not in ELEMENT_KINDS:
        raise SettingsError(f"element kind {kind!r}: use polygon or line")
    X, Y = (float(c) for c in _xy(XY)[0])
    return [dict(r) for r in elements] + [
        {"element": eid, "layer": str(layer).strip() or "elements", "kind": kind, "X": X, "Y": Y}
    ]


def next_element_id(elements, current: str = "") -> str:
    """The id after ``current`` (W1 -> W2) not used in the table, else E1, E2, ..."""
    used = {str(r.get("element")) for r in elements}
    m = re.fullmatch(r"(.*?)(\d+)", str(current).strip())
    head, k, width = (m.group(1), int(m.group(2)) + 1, len(m.group(2))) if m else ("E", 1, 1)
    return next_free_id(used, head, k, width)


def nearest_vertex(groups, at, radius: float):
    """(key, index) of the vertex nearest to ``at`` among ``groups`` ({key: (N, 2) points}, in
    the same pixels as ``at``) when it is within ``radius``, else None."""
    best, found = float(radius), None
    for key, pts in groups.items():
        pts = np.asarray(pts, float).reshape(-1, 2)
        if not len(pts):
            continue
        d = np.hypot(*(pts - np.asarray(at, float).reshape(2)).T)
        i = int(np.argmin(d))
        if d[i] <= best:
            best, found = float(d[i]), (key, i)
    return found


def move_vertex(elements, index: int, XY) -> list[dict]:
    """Copy of the vertex table ``elements`` with row ``index`` moved to (X, Y) metres."""
    X, Y = (float(c) for c in _xy(XY)[0])
    out = [dict(r) for r in elements]
    out[index].update(X=X, Y=Y)
    return out
