"""Section 2 of the app's page: the overview, the loupe, the quality strip and the point form.

A click on the overview places the loupe; a click in the loupe marks a point. With a
coordinates list (X, Y without pixels) the click goes straight to the *next point*
(:func:`rectify.app.edits.next_point`): its pixel is set and nothing else, and once four
points are solved the loupe moves to where the fit predicts the next one
(:func:`advance_loupe`), so marking is one click per point. Without a next point the
click is *pending* and the point form gives it an id and X, Y; the form saves exactly the
fields the user changed from what it showed (:func:`rectify.app.edits.save_form`).
"""

from __future__ import annotations

from typing import cast

import cv2
import numpy as np
import streamlit as st

from rectify.app import edits
from rectify.app import state as sup
from rectify.app import view as vw
from rectify.app.geometric import honest_verdict
from rectify.app.ui.modes import handle_line_click, line_click_controls, live_geometric
from rectify.app.ui.pages import live_quality
from rectify.app.ui.session import (
    LOUPE_PX,
    OVERVIEW_PX,
    ROLES,
    ZOOMS,
    facade,
    message,
    photo_data,
    project,
    set_rows,
    ss,
    wkey,
)
from rectify.errors import RectifyError
from rectify.formats.photo import display_to_raw, raw_to_display
from rectify.report import resolution_verdict
from rectify.writers.raster_view import to_uint8

try:  # the click component; without it the app still works from the table
    from streamlit_image_coordinates import streamlit_image_coordinates as image_clicks
except ImportError:  # pragma: no cover
    image_clicks = None

COLOURS = {"control": (29, 78, 216), "check": (194, 65, 12), "off": (120, 120, 120)}


def draw_marks(img: np.ndarray, to_img, f: dict, vectors=None, loupe=None, scale: float = 1.0) -> np.ndarray:
    """Markers of the points (and residual vectors, loupe frame) on an RGB copy.

    to_img : callable (N, 2) display photo px -> (N, 2) pixels of ``img`` (centre convention).
    """
    out = np.ascontiguousarray(img.copy())
    size = max(4, int(round(6 * scale)))
    fix = lambda p: tuple(int(round(c * 16)) for c in p)  # noqa: E731  (cv2 shift=4: 1/16 px)
    if loupe is not None:
        a = to_img(np.array([[loupe.x0 - 0.5, loupe.y0 - 0.5]]))[0]
        b = to_img(np.array([[loupe.x0 + loupe.n - 0.5, loupe.y0 + loupe.n - 0.5]]))[0]
        cv2.rectangle(out, fix(a), fix(b), (250, 204, 21), 2, cv2.LINE_AA, 4)
    for r in f["rows"]:
        if not sup.is_marked(r):
            continue
        p = to_img(np.array([[r["x_px"], r["y_px"]]]))[0]
        c = COLOURS.get(r["role"], COLOURS["off"])
        q = fix(p)
        cv2.circle(out, q, size * 16, c, max(1, round(scale * 0.8)), cv2.LINE_AA, 4)
        cv2.line(out, (q[0] - 2 * size * 16, q[1]), (q[0] + 2 * size * 16, q[1]), c, 1, cv2.LINE_AA, 4)
        cv2.line(out, (q[0], q[1] - 2 * size * 16), (q[0], q[1] + 2 * size * 16), c, 1, cv2.LINE_AA, 4)
        cv2.putText(
            out,
            r["id"],
            (int(p[0]) + size + 3, int(p[1]) - size - 3),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4 * max(scale, 1.0),
            c,
            max(1, round(scale * 0.8)),
            cv2.LINE_AA,
        )
    for v in vectors or ():
        a, b = to_img(np.array([v["start"], v["end"]]))
        colour = (21, 128, 61) if v["verdict"] != "fail" else (220, 38, 38)
        cv2.arrowedLine(out, fix(a), fix(b), colour, max(2, round(scale)), cv2.LINE_AA, 4, 0.25)
    draw_lines(out, to_img, f, fix, size, scale)
    if f.get("pending"):
        p = fix(to_img(np.array([f["pending"]]))[0])
        cv2.drawMarker(out, (p[0] // 16, p[1] // 16), (239, 68, 68), cv2.MARKER_CROSS, 3 * size, 2)
    return out


def draw_lines(out, to_img, f: dict, fix, size: int, scale: float) -> None:
    """The marked lines (and a line's first end) in lines mode, in place on ``out``."""
    if f.get("mode") != "lines":
        return
    for ln in f.get("lines") or ():
        if None in (ln.get("x1_px"), ln.get("y1_px"), ln.get("x2_px"), ln.get("y2_px")):
            continue
        a, b = to_img(np.array([[ln["x1_px"], ln["y1_px"]], [ln["x2_px"], ln["y2_px"]]], float))
        c = (8, 145, 178) if ln.get("direction") == "h" else (147, 51, 234)
        cv2.line(out, fix(a), fix(b), c, max(1, round(scale)), cv2.LINE_AA, 4)
    if f.get("line_start"):
        p = fix(to_img(np.array([f["line_start"]]))[0])
        cv2.drawMarker(out, (p[0] // 16, p[1] // 16), (8, 145, 178), cv2.MARKER_TILTED_CROSS, 3 * size, 2)


def rgb8(img: np.ndarray) -> np.ndarray:
    img = to_uint8(img)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB) if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


# ---------------------------------------------------------------------------- the section
def section_marking(f: dict, pdata: dict, report, vectors) -> None:
    """Section 2: the overview with the point form under it, beside the loupe and the quality
    strip (all of it in view together at 1366 x 768), then the next-point controls."""
    st.subheader("2 · Mark points" + (" and lines" if f.get("mode") == "lines" else ""))
    shown_w = int(ss.get("overview_width", OVERVIEW_PX))
    # the loupe's column keeps its 400 px at 1366 x 768; the overview takes the rest
    # (the group no wider than both at their size: the overview fills its column, never enlarged)
    left, right = st.columns([max(shown_w - 100, 200), LOUPE_PX + 40], width=shown_w + LOUPE_PX + 60)
    loupe = sup.Loupe(**f["loupe"]) if f.get("loupe") else None
    with left:
        overview(f, pdata, vectors, loupe, shown_w)
        point_form(f)  # beside the loupe: both in view at 1366 x 768
    with right:
        quality_strip(report, f)
        nxt = next((r for r in f["rows"] if r["id"] == f.get("next")), None) if ss.get("one_click", True) else None
        if nxt is not None and f.get("mode", "points") == "points":
            st.caption(f"Next click in the loupe marks **{nxt['id']}** (X {nxt['X']:.3f}, Y {nxt['Y']:.3f} m)")
        ss.setdefault("loupe_zoom", 10)
        if loupe is None:
            st.info("Click the overview to open the loupe there.")
        else:
            loupe_view(f, pdata, loupe, int(ss["loupe_zoom"]))
        overview_zoom(f, pdata, loupe)
        c1, c2 = st.columns([3, 2])
        c1.select_slider("Loupe zoom", ZOOMS, key="loupe_zoom")
        c2.checkbox(
            "Sub-pixel corner", key="refine", help="Refine the click to the corner / target centre (cv2.cornerSubPix)"
        )
        if f.get("mode") == "lines":
            line_click_controls(f)
    keyboard_row(f)  # full width: the buttons' labels and shortcuts are not cut
    next_point_box(f)


def take_clicks(f: dict, pdata: dict) -> None:
    """The clicks of the overview and the loupe since the last run, handled before anything
    is drawn: the run that follows a click draws its result (one run per click). The image a
    click was made on is the one the facade's view and loupe still describe."""
    W, H = pdata["size"]
    click = sup.take_click(ss["rectify_clicks"], f"overview_{f['id']}", ss.get(f"overview_{f['id']}"))
    if click:
        win = vw.window(f.get("view"), (W, H))
        centre = vw.view_to_photo(click[:2], click[2:], win)[0]
        sup.place_loupe(f, centre, (W, H), ss.get("loupe_zoom", 10), LOUPE_PX)
        view = vw.checked_view(f.get("view"), (W, H))
        if view["zoom"] > 1:  # zoomed in: the click also pans the view there
            f["view"] = vw.zoomed(view, view["zoom"], (W, H), centre)
    if not f.get("loupe"):
        return
    key = loupe_key(f)
    click = sup.take_click(ss["rectify_clicks"], key, ss.get(key))
    if click:
        uv = sup.loupe_to_photo(click[:2], click[2:], sup.Loupe(**f["loupe"]))[0]
        handle_loupe_click(f, uv, refine=bool(ss.get("refine", False)))


def loupe_key(f: dict) -> str:
    """The loupe component's key: one component, redrawn in place when the loupe moves (no new
    frame to load per click); a click it keeps returning is handled once (its time stamp)."""
    return f"loupe_{f['id']}"


def live_of(f: dict):
    """(solution, report, notes, vectors, error) of the facade's current inputs, solved once
    per change of them (the page and the marking panel share it)."""
    cam = f["camera"]
    key = repr(
        (
            f["id"],
            f["rows"],
            f.get("mode"),
            f.get("lines"),
            f.get("distances"),
            f.get("geo_scale"),
            cam.get("kind"),
            cam.get("preset"),
            cam.get("file_name"),
            len(cam.get("file_bytes") or b""),
            f.get("photo_token"),
            f.get("raw_size"),
            f.get("gsd_m"),
            project()["settings"],
        )
    )
    cached = ss.get("rectify_live")
    if cached and cached[0] == key:
        return cached[1]
    result = (live_quality if f.get("mode", "points") == "points" else live_geometric)(f)
    ss["rectify_live"] = (key, result)
    return result


#: The nudge buttons: (label, key, dx, dy, shortcut) in display pixels.
NUDGES = (
    ("← 0.1 px", "left", -0.1, 0.0, "Alt+Left"),
    ("→ 0.1 px", "right", 0.1, 0.0, "Alt+Right"),
    ("↑ 0.1 px", "up", 0.0, -0.1, "Alt+Up"),
    ("↓ 0.1 px", "down", 0.0, 0.1, "Alt+Down"),
)


def nudge(fid: str, dx: float, dy: float) -> None:
    """Button callback: the point marked last moves by (dx, dy) display pixels (one undo step)."""
    f = project()["facades"][fid]
    pid = f.get("last_marked")
    if not pid:
        message("info", "Nudge: mark a point in the loupe first; the arrows then move it by 0.1 px.")
        return
    try:
        set_rows(f, edits.nudge_point(f["rows"], str(pid), dx, dy))
    except RectifyError as e:
        message("warning", f"Nudge: {e}")


def skip_to_next(fid: str) -> None:
    """Button callback: the next loupe click marks the point after the current one."""
    f = project()["facades"][fid]
    nxt = edits.next_point(f["rows"], after=f.get("next"))
    if nxt:
        f["next"], f["advance"] = nxt, True


def keyboard_row(f: dict) -> None:
    """Keyboard shortcuts where the user marks: Alt+arrows nudge the point marked last by 0.1 px,
    Alt+N goes to the next point (Alt+Z / Alt+Y undo and redo, in the sidebar)."""
    # never disabled: a loupe click reruns only the marking panel, so a state drawn here could be old
    cols = st.columns(len(NUDGES) + 1)
    for col, (label, key, dx, dy, keys) in zip(cols, NUDGES):
        col.button(
            label,
            key=f"nudge_{key}_{f['id']}",
            on_click=nudge,
            args=(f["id"], dx, dy),
            shortcut=keys,
            help="Move the point marked last by 0.1 px (as displayed)",
        )
    cols[-1].button(
        "Next point",
        key=f"skip_{f['id']}",
        on_click=skip_to_next,
        args=(f["id"],),
        shortcut="Alt+N",
        help="The next loupe click marks the following point",
    )


def overview(f: dict, pdata: dict, vectors, loupe, shown_w: int) -> None:
    """The overview of the facade's view (the whole photo, or a zoomed-in window that follows
    the loupe), drawn at ``shown_w`` CSS px (smaller when the column is narrower)."""
    W, H = pdata["size"]
    view = vw.checked_view(f.get("view"), (W, H))
    if loupe is not None:  # the loupe moved by a click, a prediction or "show in loupe": still in view
        view = vw.follow(view, (loupe.x0, loupe.y0, loupe.x0 + loupe.n, loupe.y0 + loupe.n), (W, H))
    f["view"] = None if view["zoom"] == 1 else view
    win = vw.window(view, (W, H))
    base = view_base(pdata, win, shown_w)
    to_ov = lambda uv: vw.photo_to_view(uv, (base.shape[1], base.shape[0]), win)  # noqa: E731
    shown = draw_marks(base, to_ov, f, vectors, loupe, scale=1.0)
    if image_clicks is None:
        st.image(shown, width="content")
        st.warning("streamlit-image-coordinates is not installed: enter pixels in the points table.")
    else:
        image_clicks(  # the column's width: the clicks map by the width the browser reports
            shown, width="stretch", key=f"overview_{f['id']}", image_format="JPEG", jpeg_quality=88, cursor="crosshair"
        )
    shows = (
        f"{W} × {H} px" if view["zoom"] == 1 else f"{win[2]} × {win[3]} px from ({win[0]}, {win[1]}), {view['zoom']}×"
    )
    st.caption(f"Click the photo to place the loupe · overview of {shows}")


def overview_zoom(f: dict, pdata: dict, loupe) -> None:
    """The overview's zoom level (kept in the facade's view): zoomed in around the loupe."""
    W, H = pdata["size"]
    view = vw.checked_view(f.get("view"), (W, H))
    zoom = st.radio(
        "Overview zoom",
        vw.ZOOMS,
        index=vw.ZOOMS.index(view["zoom"]),
        format_func=lambda z: "whole photo" if z == 1 else f"{z}×",
        horizontal=True,
        key=wkey(f"ov_zoom_{f['id']}_{view['zoom']}"),
        help="Zoomed in, a click on the overview places the loupe and pans the view there",
    )
    if zoom != view["zoom"]:
        centre = None if loupe is None else (loupe.x0 + loupe.n / 2 - 0.5, loupe.y0 + loupe.n / 2 - 0.5)
        view = vw.zoomed(view, zoom, (W, H), centre)
        f["view"] = None if view["zoom"] == 1 else view
        st.rerun(scope="fragment")  # the overview above is drawn again at the new zoom


def view_base(pdata: dict, win, shown_w: int) -> np.ndarray:
    """The overview image of window ``win`` at ``shown_w`` px, without marks: made once per
    photo, window and width and kept with the decoded photo (a click redraws only the marks)."""
    key = (tuple(win), int(shown_w))
    views = pdata.setdefault("views", {})
    if key not in views:
        if len(views) >= 8:  # a few views of one photo, not every one the user ever panned to
            views.pop(next(iter(views)))
        views[key] = vw.view_image(pdata["display"], pdata["overview"], win, pdata["size"], shown_w, rgb8)
    return views[key]


def loupe_view(f: dict, pdata: dict, loupe, zoom: int) -> None:
    W, H = pdata["size"]
    if loupe.k != zoom:
        loupe = sup.place_loupe(f, (loupe.x0 + loupe.n // 2, loupe.y0 + loupe.n // 2), (W, H), zoom, LOUPE_PX)
    big = loupe_base(pdata, loupe)
    to_lp = lambda uv: sup.photo_to_loupe(uv, (loupe.size, loupe.size), loupe)  # noqa: E731
    big = draw_marks(big, to_lp, f, None, None, scale=1.5)
    caption = (
        f"Loupe: {loupe.n} × {loupe.n} photo px from ({loupe.x0}, {loupe.y0}), enlarged {loupe.k}× "
        f"— a click places the point to 1/{loupe.k} px."
    )
    if image_clicks is None:
        st.image(big, width="content")
        st.caption(caption)
        return
    # sent as JPEG: a fifth of the PNG's bytes and encoded in a few ms; the clicks are the same
    image_clicks(big, width=loupe.size, key=loupe_key(f), image_format="JPEG", jpeg_quality=92, cursor="crosshair")
    st.caption(caption)


def loupe_base(pdata: dict, loupe) -> np.ndarray:
    """The enlarged crop under the loupe with its pixel grid, without marks (kept with the
    decoded photo for the loupe's last few places: a click that does not move it redraws
    only the marks)."""
    key = (loupe.x0, loupe.y0, loupe.n, loupe.k)
    crops = pdata.setdefault("loupes", {})
    if key not in crops:
        if len(crops) >= 4:
            crops.pop(next(iter(crops)))
        crops[key] = sup.enlarge(rgb8(sup.loupe_crop(pdata["display"], loupe)), loupe.k, grid=True)
    return crops[key]


def quality_strip(report, f: dict) -> None:
    """Verdict, RMSE of control and check points and the worst point, where the user marks."""
    if report is None:
        n = sum(sup.is_complete(r) and r["role"] == "control" for r in f["rows"])
        st.caption(f"Quality: {n} control point(s) marked with X, Y; 4 needed" if n < 4 else "Quality: —")
        return
    worst = max(report.get("control", []) + report.get("check", []), key=lambda e: e["residual_m"], default=None)
    colour = {"pass": "green", "fail": "red"}.get(report.get("verdict"), "orange")
    verdict = str(report.get("verdict") or "none").upper()
    if f.get("mode", "points") != "points" and not honest_verdict(report)["verified"]:
        colour, verdict = "orange", "NOT VERIFIED"
    done = (ss["rectify_results"].get(f["id"]) or {}).get("report")
    res = resolution_verdict(done) if done else None
    if res is not None and not res["sufficient"]:
        verdict += " for geometry · resolution insufficient"
    text = (
        f":{colour}-background[**{verdict}**] · RMSE control {report['rmse_control_m'] * 1e3:.1f} mm"
        + (f" · check {report['rmse_check_m'] * 1e3:.1f} mm" if report.get("rmse_check_m") is not None else "")
        + (f" · worst {worst['id']} {worst['residual_m'] * 1e3:.1f} mm" if worst else "")
        + f" · r = {report.get('redundancy')}"
        + (" · camera resected in 3D" if report.get("model") == "resection" else "")
        + (f" · {report['specification']['text']}" if report.get("specification") else "")
    )
    st.markdown(text)


# ---------------------------------------------------------------------------- clicks
def handle_loupe_click(f: dict, uv, refine: bool = False) -> None:
    """A click in the loupe at ``uv`` (display photo px): refined to the corner on the raw
    photo on request; then it marks the next point (its pixel only), or a line end, or
    becomes the pending pixel of the point form."""
    uv = np.asarray(uv, float)
    if refine:
        w, h = f["raw_size"]
        try:
            raw = display_to_raw([uv], f["orientation"], w, h)[0]
            pdata = cast(dict, photo_data(f))  # a loupe click comes from the photo section_marking shows
            raw = sup.refine_corner(pdata["photo"].image, raw)
            uv = raw_to_display([raw], f["orientation"], w, h)[0]
        except RectifyError as e:
            message("warning", f"Refinement: {e}")
    try:
        if handle_line_click(f, uv):
            return
    except RectifyError as e:
        message("error", f"Line: {e}")
        return
    target = f.get("next")
    if target and any(r["id"] == target for r in f["rows"]) and ss.get("one_click", True):
        set_rows(f, edits.move_point(f["rows"], target, uv))
        f["last_marked"] = target
        f["pending"] = None
        f["next"] = edits.next_point(f["rows"], after=target)
        f["advance"] = True
        message(
            "success",
            f"Point {target} marked at ({uv[0]:.2f}, {uv[1]:.2f})"
            + (f"; next: {f['next']}." if f["next"] else "; all points are marked."),
        )
        return
    todo = sup.place_pending(f, uv)
    ss.pop("rectify_form", None)  # the form is drawn anew, prefilled with the point to mark
    if todo is not None:
        ss["rectify_form_next"] = todo["id"]


def advance_loupe(f: dict, sol, size) -> None:
    """After a point was marked: the loupe moves to the fit's prediction of the next point."""
    if not f.pop("advance", False) or sol is None or not f.get("next"):
        return
    row = next((r for r in f["rows"] if r["id"] == f["next"]), None)
    if row is None or row.get("X") is None or row.get("Y") is None:
        return
    uv = edits.predicted_pixel(sol, (row["X"], row["Y"]), f.get("orientation", 1))
    if uv is not None:
        sup.place_loupe(f, uv, size, ss.get("loupe_zoom", 10), LOUPE_PX)


def next_point_box(f: dict) -> None:
    """Which point the next loupe click marks (a coordinates list: one click per point)."""
    if f.get("mode", "points") != "points":
        return
    with_xy = [r["id"] for r in f["rows"] if r.get("X") is not None and r.get("Y") is not None]
    if not with_xy:
        f["next"] = None
        return
    if f.get("next") not in with_xy:
        f["next"] = edits.next_point(f["rows"])
    options = ["(a new point: use the form)"] + with_xy
    marked = {r["id"] for r in f["rows"] if sup.is_marked(r)}
    cur = f.get("next")
    choice = st.selectbox(
        "Next loupe click marks",
        options,
        index=options.index(cur) if cur else 0,
        key=f"next_{f['id']}_{cur}_{ss.get('rectify_gen', 0)}",
        format_func=lambda i: (
            i if i.startswith("(") else (f"{i} (marked: a click moves it)" if i in marked else f"{i} — next point")
        ),
    )
    new = None if choice.startswith("(") else choice
    if new != cur:
        f["next"] = new
        f["advance"] = True
        st.rerun()
    st.toggle(
        "One click per point (a loupe click sets the pixel of the point above)",
        value=True,
        key="one_click",
        help="Off: a loupe click only places a pending pixel, and the point form below saves it.",
    )
    if cur:
        r = next(r for r in f["rows"] if r["id"] == cur)
        todo = sum(1 for r_ in f["rows"] if r_["id"] in with_xy and r_["id"] not in marked)
        st.caption(
            f"Next: **{cur}** X = {r['X']:.3f}, Y = {r['Y']:.3f} m ({r['role']}); {todo} to mark. "
            "A click in the loupe sets its pixel (nothing else)."
        )


# ---------------------------------------------------------------------------- the point form
def form_state(f: dict) -> dict:
    """The point form's generation and what it shows: drawn anew (new keys) whenever the
    app prefills it, so the browser never submits values it showed before."""
    form = ss.get("rectify_form")
    if form is None or form.get("fid") != f["id"]:
        form = prefill_form(f, ss.pop("rectify_form_next", None) or sup.next_point_id(f["rows"]))
    return form


def prefill_form(f: dict, pid: str) -> dict:
    """Draw the point form anew with point ``pid``'s values (a new id: control, empty X, Y)."""
    form = {"fid": f["id"], "gen": ss.get("rectify_form_gen", 0) + 1, "shown": edits.form_prefill(f["rows"], pid)}
    ss["rectify_form_gen"] = form["gen"]
    ss["rectify_form"] = form
    return form


def id_typed() -> None:
    """Callback of the form's id: the id of an existing point shows that point's role and X, Y
    in the same form (its fields take them; a new id keeps what the form holds)."""
    f = facade()
    form = ss.get("rectify_form") or {}
    g = form.get("gen")
    pid = str(ss.get(f"pt_id~{g}") or "").strip()
    if not pid or pid == (form.get("shown") or {}).get("id") or not any(r["id"] == pid for r in f["rows"]):
        return
    form["shown"] = shown = edits.form_prefill(f["rows"], pid)
    ss[f"pt_role~{g}"] = shown["role"] if shown["role"] in ROLES else ROLES[0]
    ss[f"pt_X~{g}"], ss[f"pt_Y~{g}"] = shown["X"], shown["Y"]


def save_point() -> None:
    """Form callback: the pending pixel and the typed fields become a point of the table."""
    f = facade()
    form = ss.get("rectify_form") or {}
    g = form.get("gen")
    typed = {k: ss.get(f"pt_{k}~{g}") for k in ("id", "role", "X", "Y")}
    try:
        rows = edits.save_form(f["rows"], form.get("shown") or {}, typed, uv=f.get("pending"))
    except RectifyError as e:
        message("error", f"Point: {e}")
        return
    set_rows(f, rows)
    pid = str(typed["id"]).strip()
    if f.get("pending"):
        f["last_marked"] = pid
    message("success", f"Point {pid} saved" + (" at the marked pixel." if f.get("pending") else " (no pixel yet)."))
    f["pending"] = None
    ss.pop("rectify_form", None)
    ss["rectify_form_next"] = sup.next_point_id(rows)


def point_form(f: dict) -> None:
    form = form_state(f)
    shown, g = form["shown"], form["gen"]
    pend = f.get("pending")
    # the fields start from what the form shows, through the session state only (so that the
    # id's callback can show another point's values in them)
    role = shown["role"] if shown["role"] in ROLES else ROLES[0]
    for k, v in (("id", shown["id"]), ("role", role), ("X", shown["X"]), ("Y", shown["Y"])):
        ss.setdefault(f"pt_{k}~{g}", v)
    st.markdown(
        "**Point** "
        + ("(X, Y not needed without coordinates) " if f.get("mode", "points") != "points" else "")
        + (f"at x_px = {pend[0]:.2f}, y_px = {pend[1]:.2f}" if pend else "— click in the loupe to place it")
    )
    # outside the form: typing an existing id shows that point's values before anything is saved
    st.text_input(
        "Point id", key=f"pt_id~{g}", on_change=id_typed, placeholder="Point id", label_visibility="collapsed"
    )
    with st.form(f"point_form_{g}", clear_on_submit=False, enter_to_submit=True, border=False):
        c1, c2, c3 = st.columns(3)
        c1.number_input("X (m)", value=None, format="%.4f", step=0.001, key=f"pt_X~{g}")
        c2.number_input("Y (m)", value=None, format="%.4f", step=0.001, key=f"pt_Y~{g}")
        c3.selectbox("Role", ROLES, key=f"pt_role~{g}")
        st.form_submit_button("Save point", on_click=save_point, type="primary")
