"""Drawing on the rectified preview (section 5): each click adds a vertex, in facade metres
through the raster's grid (:func:`rectify.app.elements.preview_to_facade`), to what is being
drawn -- an architectural element (section 6) or, on a stepped facade, a part in front of the
wall (:mod:`rectify.app.ui.surfaces`). Both are drawn on the preview the same way.
"""

from __future__ import annotations

import cv2
import numpy as np
import streamlit as st

from rectify.app import elements as app_elements
from rectify.app import state as sup
from rectify.app import surfaces as app_surfaces
from rectify.app.ui.session import PREVIEW_PX, message, project, ss
from rectify.app.ui.surfaces import add_part_click, part_controls, set_surface
from rectify.errors import RectifyError

try:  # the click component; without it the preview is only shown
    from streamlit_image_coordinates import streamlit_image_coordinates as image_clicks
except ImportError:  # pragma: no cover
    image_clicks = None

__all__ = ["set_elements", "close_element", "draw_shapes", "element_shapes", "preview_drawing", "take_press"]

ELEMENT_RGB = (220, 38, 38)
PART_RGB = (37, 99, 235)
VERTEX_RGB = (250, 204, 21)
#: What a click on the preview of a stepped facade draws.
TARGETS = ("stepped parts", "architectural elements")


def set_elements(f: dict, rows: list[dict]) -> None:
    """Replace the vertex table of ``f`` from outside its editor (it restarts from them)."""
    f["elements"] = [dict(r) for r in rows]
    ed = ss["rectify_editor"].setdefault(("el", f["id"]), {"ver": 0})
    ed["ver"] += 1
    ed["base"] = [dict(r) for r in rows]


def close_element(fid: str) -> None:
    """Button callback: the current element is done, the next click starts a new one."""
    f = project()["facades"][fid]
    cur = ss.get(f"el_id_{fid}") or ""
    ss[f"el_id_{fid}"] = app_elements.next_element_id(f.get("elements") or [], cur)
    message("info", f"Element {cur} closed; the next clicks draw {ss[f'el_id_{fid}']}.")


def element_shapes(elements) -> list[tuple[str, bool, np.ndarray, tuple]]:
    """(label, closed, (N, 2) facade metres, RGB) of each element of the vertex table."""
    groups: dict[str, tuple[str, list]] = {}
    for r in elements or ():
        if r.get("element") and r.get("X") is not None and r.get("Y") is not None:
            groups.setdefault(str(r["element"]), (r.get("kind") or "polygon", []))[1].append((r["X"], r["Y"]))
    return [(eid, kind == "polygon", np.array(xy, float), ELEMENT_RGB) for eid, (kind, xy) in groups.items()]


def part_shapes(surface: dict) -> list[tuple[str, bool, np.ndarray, tuple]]:
    """The stepped parts as shapes, labelled with their depth; the open one not closed yet."""
    return [
        (f"{p['id']} {p['depth_m']:+.2f} m", p["id"] != surface.get("open"), np.array(p["polygon"], float), PART_RGB)
        for p in surface.get("parts") or ()
        if p.get("polygon")
    ]


def draw_shapes(img: np.ndarray, shapes, raster: dict) -> np.ndarray:
    """The ``shapes`` (label, closed, (N, 2) facade metres, RGB) drawn on an RGB copy of the
    preview ``img`` of the raster ``raster`` (the report's section)."""
    out = np.ascontiguousarray(img[..., :3].copy())
    size = (out.shape[1], out.shape[0])
    for label, closed, xy, rgb in shapes:
        px = np.round(app_elements.facade_to_preview(xy, size, raster) * 16).astype(np.int32)
        cv2.polylines(out, [px.reshape(-1, 1, 2)], closed and len(px) > 2, rgb, 2, cv2.LINE_AA, 4)
        for q in px:
            cv2.circle(out, tuple(int(c) for c in q), 3 * 16, VERTEX_RGB, -1, cv2.LINE_AA, 4)
        at = (int(px[0][0]) // 16 + 5, int(px[0][1]) // 16 - 5)
        cv2.putText(out, label, at, cv2.FONT_HERSHEY_SIMPLEX, 0.5, rgb, 1, cv2.LINE_AA)
    return out


def _element_controls(fid: str) -> None:
    st.markdown(
        "**Draw architectural elements**: each click on the preview adds a vertex to the current "
        "element (section 6 lists them); *Close element* starts the next one."
    )
    ss.setdefault(f"el_layer_{fid}", "windows")
    c1, c2, c3, c4 = st.columns(4)
    c1.text_input("Element id", key=f"el_id_{fid}")
    c2.text_input("Layer", key=f"el_layer_{fid}")
    c3.selectbox("Kind", app_elements.ELEMENT_KINDS, key=f"el_kind_{fid}")
    c4.button("Close element", key=f"el_close_{fid}", on_click=close_element, args=(fid,))


def _add_element_vertex(f: dict, XY) -> None:
    fid = f["id"]
    try:
        set_elements(
            f,
            app_elements.add_vertex(
                f.get("elements") or [],
                ss.get(f"el_id_{fid}") or "",
                ss.get(f"el_layer_{fid}") or "elements",
                ss.get(f"el_kind_{fid}") or "polygon",
                XY,
            ),
        )
    except RectifyError as e:
        message("error", f"Element: {e}")


def preview_drawing(f: dict, res: dict) -> None:
    """The rectified preview; a click adds a vertex to the current element, or on a stepped
    facade (when chosen) a corner to the part being drawn."""
    fid = f["id"]
    ras = res["report"]["raster"]
    ss.setdefault(f"el_id_{fid}", app_elements.next_element_id(f.get("elements") or []))
    surface = app_surfaces.surface_of(f)
    target = TARGETS[1]
    if surface["kind"] == "stepped" and (res["report"].get("surface") or {}).get("type") not in ("cylinder", "cone"):
        target = st.radio("Clicks on the preview draw", TARGETS, horizontal=True, key=f"draw_target_{fid}")
    if target == TARGETS[0]:
        part_controls(f)
    else:
        _element_controls(fid)
    shown = draw_shapes(res["preview"], element_shapes(f.get("elements")) + part_shapes(surface), ras)
    width = int(ss.get("preview_width", PREVIEW_PX))  # the component does not shrink to its column
    if shown.shape[1] > width:
        shown = cv2.resize(shown, (width, round(shown.shape[0] * width / shown.shape[1])), interpolation=cv2.INTER_AREA)
    if image_clicks is None:
        st.image(shown, caption="Rectified facade (preview)", width="content")
        return
    value = image_clicks(
        shown,
        width="content",
        key=f"preview_{fid}",
        image_format="JPEG",
        jpeg_quality=88,
        cursor="crosshair",
        click_and_drag=True,
    )
    st.caption("A click adds a corner; drag a corner (a yellow dot) to move it.")
    press = sup.take_drag(ss["rectify_clicks"], f"preview_{fid}", value)
    if press:
        take_press(f, press, ras, parts=target == TARGETS[0])
        st.rerun()


#: CSS pixels a press may move and still be a click; and how near a corner a drag must start.
CLICK_PX, GRAB_PX = 3.0, 10.0


def take_press(f: dict, press, raster: dict, parts: bool) -> None:
    """A press and release on the preview: a click adds a corner (to the part being drawn, or
    a vertex to the current element); a drag that starts on a corner of a part (or a vertex
    of an element) moves it to where the button was released."""
    x1, y1, x2, y2, w, h = press
    if np.hypot(x2 - x1, y2 - y1) <= CLICK_PX:  # where the button went down: the pixel clicked
        (add_part_click if parts else _add_element_vertex)(
            f, app_elements.preview_to_facade([[x1, y1]], (w, h), raster)[0]
        )
        return
    XY = app_elements.preview_to_facade([[x2, y2]], (w, h), raster)[0]
    surface = app_surfaces.surface_of(f)
    if parts:
        groups = {p["id"]: p["polygon"] for p in surface.get("parts") or ()}
    else:
        groups = {i: [(r["X"], r["Y"])] for i, r in enumerate(f.get("elements") or ()) if r.get("X") is not None}
    px = {
        k: app_elements.facade_to_preview(np.asarray(v, float).reshape(-1, 2), (w, h), raster)
        for k, v in groups.items()
    }
    hit = app_elements.nearest_vertex(px, (x1, y1), GRAB_PX)
    if hit is None:
        message("info", "Preview: a drag moves a corner; start it on one (a yellow dot).")
        return
    try:
        if parts:
            set_surface(f, app_surfaces.move_part_corner(surface, hit[0], hit[1], XY, f"facade {f['id']}"))
        else:
            set_elements(f, app_elements.move_vertex(f.get("elements") or [], hit[0], XY))
    except RectifyError as e:
        message("error", f"Moving the corner: {e}; it stays where it was.")
