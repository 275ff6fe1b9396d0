"""Sections 1-4 of the app's page: photo and camera, marking, points table, quality.

Renderers of one facade ``f`` (a dict of the session, :mod:`rectify.app.session`) that
call the library once per action; the click mapping, loupe and points table are the
plain functions of :mod:`rectify.app.state`.
"""
from __future__ import annotations

import os
import secrets
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import streamlit as st

from rectify.app import state as sup
from rectify.app.modes import handle_line_click, line_click_controls
from rectify.app.session import (LOUPE_PX, OVERVIEW_PX, ROLES, ZOOMS, camera_of, facade, folder, message,
                                 new_upload, photo_data, set_rows, settings_kwargs, shown_errors, ss)
from rectify.errors import RectifyError
from rectify.formats import read_points
from rectify.formats.camera_files import PRESETS
from rectify.formats.points_csv import write_points_csv
from rectify.formats.qgis_points import write_qgis_points
from rectify.photo import display_to_raw, raw_to_display
from rectify.report import solve_report
from rectify.solve import SolveSettings, solve
from rectify.tolerance import plan
from rectify.writers.raster_view import to_uint8

try:  # the click component; without it the app still works from the table
    from streamlit_image_coordinates import streamlit_image_coordinates as image_clicks
except ImportError:  # pragma: no cover
    image_clicks = None


# ---------------------------------------------------------------------------- photo and camera
def section_photo(f: dict) -> None:
    with st.expander("1 · Photo and camera", expanded=True):
        c1, c2 = st.columns(2)
        with c1:
            up = st.file_uploader("Photo of the facade (JPEG, PNG, TIFF)", type=["jpg", "jpeg", "png", "tif", "tiff"],
                                  key=f"photo_up_{f['id']}")
            if new_upload(f"photo_{f['id']}", up):
                old = {k: f.get(k) for k in ("photo_bytes", "photo_name", "photo_token")}
                f.update(photo_bytes=up.getvalue(), photo_name=up.name, photo_token=secrets.token_hex(8),
                         loupe=None, pending=None)
                ss["rectify_results"].pop(f["id"], None)
                try:
                    photo_data(f)
                except RectifyError as e:
                    f.update(old)
                    st.error(f"Photo: {e}")
            pd_ = None
            with shown_errors("Photo"):
                pd_ = photo_data(f)
            if pd_:
                w, h = pd_["size"]
                rot = f["orientation"]
                st.caption(f"**{f['photo_name']}**: {w} × {h} px as displayed"
                           + (f" (EXIF orientation {rot}: points are stored as seen and converted to the "
                              "raw sensor frame for the calibration)" if rot != 1 else ""))
                st.image(pd_["overview"], width=320)
        with c2:
            cam = f["camera"]
            kinds = {"none": "No camera (no lens correction)", "preset": "Preset (method paper, Table 1)",
                     "file": "Calibration file"}
            kind = st.radio("Camera", list(kinds), format_func=kinds.get, index=list(kinds).index(cam["kind"]),
                            key=f"cam_kind_{f['id']}")
            if kind == "preset":
                names = list(PRESETS)
                cur = cam.get("preset") if cam.get("preset") in names else names[0]
                name = st.selectbox("Preset", names, index=names.index(cur), key=f"cam_preset_{f['id']}")
                f["camera"] = {"kind": "preset", "preset": name}
            elif kind == "file":
                if f["camera"]["kind"] != "file":
                    f["camera"] = {"kind": "file", "file_name": None, "file_bytes": None}
                cup = st.file_uploader("Calibration (OpenCV YAML/XML, Metashape XML, rectify JSON)",
                                       key=f"cam_up_{f['id']}")
                if new_upload(f"cam_{f['id']}", cup):
                    f["camera"] = {"kind": "file", "file_name": cup.name, "file_bytes": cup.getvalue()}
                if not f["camera"].get("file_bytes"):
                    st.info("Upload the calibration file (until then: no lens correction).")
            else:
                f["camera"] = {"kind": "none"}
            camera = None
            with shown_errors("Camera"):
                camera = camera_of(f)
                if camera is not None:
                    st.caption(f"{camera.name}: {camera.width} × {camera.height} px, f = {camera.fx:.1f} px"
                               + (", with distortion" if camera.has_distortion else ""))
            plan_panel(camera)


def plan_panel(camera) -> None:
    """The planned GSD and tolerance of the drawing scale (rectify.tolerance.plan)."""
    s = settings_kwargs(facade())
    if not s["scale"]:
        st.info("Set the drawing scale in the sidebar to see the planned GSD and tolerance.")
        return
    with shown_errors("Scale"):
        settings = SolveSettings(**s)
        tol = settings.tolerance_m()
        cols = st.columns(2) + st.columns(2)
        cols[0].metric("Graphical error E_GR", f"{settings.egr_m() * 1e3:.1f} mm")
        cols[1].metric("Design GSD", f"{settings.design_gsd_m() * 1e3:.1f} mm")
        cols[2].metric("Tolerance", "—" if tol is None else f"{tol * 1e3:.1f} mm",
                       help=settings.tolerance_rule().describe(settings.egr_m(), settings.reference_gsd_m()))
        if camera is not None:
            p = plan(camera.fx, s["scale"], s["graphical_error_mm"])
            cols[3].metric("Max. distance (normal view)", f"{p['max_distance_m']:.1f} m",
                           help="f_px × design GSD (method paper eq. 14)")

# ---------------------------------------------------------------------------- marking
def draw_marks(img: np.ndarray, to_img, f: dict, vectors=None, loupe=None, scale: float = 1.0) -> np.ndarray:
    """Markers of the points (and residual vectors, loupe frame) on an RGB copy.

    to_img : callable (N, 2) display photo px -> (N, 2) pixels of ``img`` (centre convention).
    """
    out = np.ascontiguousarray(img.copy())
    colours = {"control": (29, 78, 216), "check": (194, 65, 12), "off": (120, 120, 120)}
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
        c = colours.get(r["role"], colours["off"])
        q = fix(p)
        cv2.circle(out, q, size * 16, c, max(1, round(scale * 0.8)), cv2.LINE_AA, 4)
        cv2.line(out, (q[0] - 2 * size * 16, q[1]), (q[0] + 2 * size * 16, q[1]), c, 1, cv2.LINE_AA, 4)
        cv2.line(out, (q[0], q[1] - 2 * size * 16), (q[0], q[1] + 2 * size * 16), c, 1, cv2.LINE_AA, 4)
        cv2.putText(out, r["id"], (int(p[0]) + size + 3, int(p[1]) - size - 3), cv2.FONT_HERSHEY_SIMPLEX,
                    0.4 * max(scale, 1.0), c, max(1, round(scale * 0.8)), cv2.LINE_AA)
    for v in vectors or ():
        a, b = to_img(np.array([v["start"], v["end"]]))
        colour = (21, 128, 61) if v["verdict"] != "fail" else (220, 38, 38)
        cv2.arrowedLine(out, fix(a), fix(b), colour, max(2, round(scale)), cv2.LINE_AA, 4, 0.25)
    for ln in f.get("lines") or () if f.get("mode") == "lines" else ():
        if None in (ln.get("x1_px"), ln.get("y1_px"), ln.get("x2_px"), ln.get("y2_px")):
            continue
        a, b = to_img(np.array([[ln["x1_px"], ln["y1_px"]], [ln["x2_px"], ln["y2_px"]]], float))
        c = (8, 145, 178) if ln.get("direction") == "h" else (147, 51, 234)
        cv2.line(out, fix(a), fix(b), c, max(1, round(scale)), cv2.LINE_AA, 4)
    if f.get("mode") == "lines" and f.get("line_start"):
        p = fix(to_img(np.array([f["line_start"]]))[0])
        cv2.drawMarker(out, (p[0] // 16, p[1] // 16), (8, 145, 178), cv2.MARKER_TILTED_CROSS, 3 * size, 2)
    if f.get("pending"):
        p = fix(to_img(np.array([f["pending"]]))[0])
        cv2.drawMarker(out, (p[0] // 16, p[1] // 16), (239, 68, 68), cv2.MARKER_CROSS, 3 * size, 2)
    return out


def section_marking(f: dict, pdata: dict, vectors) -> None:
    st.subheader("2 · Mark points" + (" and lines" if f.get("mode") == "lines" else ""))
    W, H = pdata["size"]
    shown_w = int(ss.get("overview_width", OVERVIEW_PX))
    left, right = st.columns([shown_w + 10, LOUPE_PX + 40])
    with left:
        ov = pdata["overview"]
        loupe = None
        if f.get("loupe"):
            loupe = sup.Loupe(**f["loupe"])
        # the overview covers the photo edge to edge: overview px <-> photo px by the same rule
        to_ov = lambda uv: sup.photo_to_display(uv, (ov.shape[1], ov.shape[0]), (W, H))  # noqa: E731
        shown = draw_marks(ov, to_ov, f, vectors, loupe, scale=ov.shape[1] / shown_w)
        st.caption("Click the photo to place the loupe (never the full photo: a "
                   f"{ov.shape[1]} × {ov.shape[0]} px overview of the {W} × {H} px photo).")
        if image_clicks is None:
            st.image(shown, width=shown_w)
            st.warning("streamlit-image-coordinates is not installed: enter pixels in the points table.")
        else:
            value = image_clicks(shown, width=shown_w, key=f"overview_{f['id']}", image_format="JPEG",
                                 jpeg_quality=88, cursor="crosshair")
            click = sup.take_click(ss["rectify_clicks"], f"overview_{f['id']}", value)
            if click:
                centre = sup.display_to_photo(click[:2], click[2:], (W, H))[0]
                sup.place_loupe(f, centre, (W, H), ss.get("loupe_zoom", 10), LOUPE_PX)
                st.rerun()
    with right:
        ss.setdefault("loupe_zoom", 10)
        zoom = st.select_slider("Loupe zoom", ZOOMS, key="loupe_zoom")
        if loupe is None:
            st.info("Click the overview to open the loupe there.")
        else:
            if loupe.k != zoom:
                loupe = sup.place_loupe(f, (loupe.x0 + loupe.n // 2, loupe.y0 + loupe.n // 2), (W, H), zoom, LOUPE_PX)
            crop = sup.loupe_crop(pdata["display"], loupe)
            big = sup.enlarge(rgb8(crop), loupe.k, grid=True)
            to_lp = lambda uv: sup.photo_to_loupe(uv, (loupe.size, loupe.size), loupe)  # noqa: E731
            big = draw_marks(big, to_lp, f, None, None, scale=1.5)
            st.caption(f"Loupe: {loupe.n} × {loupe.n} photo px from ({loupe.x0}, {loupe.y0}), enlarged {loupe.k}× "
                       f"— a click places the point to 1/{loupe.k} px.")
            if image_clicks is None:
                st.image(big, width=loupe.size)
                value = None
            else:
                value = image_clicks(big, width=loupe.size, key=f"loupe_{f['id']}", image_format="PNG",
                                     png_compression_level=3, cursor="crosshair")
            click = sup.take_click(ss["rectify_clicks"], f"loupe_{f['id']}", value)
            if click:
                uv = sup.loupe_to_photo(click[:2], click[2:], loupe)[0]
                handle_loupe_click(f, uv, refine=st.session_state.get("refine", False))
                st.rerun()
        st.checkbox("Refine to the corner / target centre (sub-pixel, cv2.cornerSubPix)", key="refine")
        if f.get("mode") == "lines":
            line_click_controls(f)
        point_form(f)


def rgb8(img: np.ndarray) -> np.ndarray:
    img = to_uint8(img)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB) if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def handle_loupe_click(f: dict, uv, refine: bool = False) -> None:
    """A click in the loupe at ``uv`` (display photo px): refined to the corner on the raw
    photo on request, then the pending point (rectify.app.state.place_pending)."""
    uv = np.asarray(uv, float)
    if refine:
        w, h = f["raw_size"]
        try:
            raw = display_to_raw([uv], f["orientation"], w, h)[0]
            raw = sup.refine_corner(photo_data(f)["photo"].image, raw)
            uv = raw_to_display([raw], f["orientation"], w, h)[0]
        except RectifyError as e:
            message("warning", f"Refinement: {e}")
    try:
        if handle_line_click(f, uv):
            return
    except RectifyError as e:
        message("error", f"Line: {e}")
        return
    todo = sup.place_pending(f, uv)
    if todo is not None:
        ss["pt_id"], ss["pt_X"], ss["pt_Y"] = todo["id"], todo["X"], todo["Y"]
        ss["pt_role"] = todo["role"] if todo["role"] in ROLES else "control"


def save_point() -> None:
    """Form callback: the pending pixel and the typed X, Y become a point of the table."""
    f = facade()
    pid = (ss.get("pt_id") or "").strip()
    try:
        rows = sup.set_point(f["rows"], pid, X=ss.get("pt_X"), Y=ss.get("pt_Y"), role=ss.get("pt_role"),
                             uv=f.get("pending"))
    except RectifyError as e:
        message("error", f"Point: {e}")
        return
    set_rows(f, rows)
    message("success", f"Point {pid} saved" + (" at the marked pixel." if f.get("pending") else " (no pixel yet)."))
    f["pending"] = None
    ss["pt_id"], ss["pt_X"], ss["pt_Y"] = sup.next_point_id(rows), None, None


def point_form(f: dict) -> None:
    ss.setdefault("pt_id", sup.next_point_id(f["rows"]))
    ss.setdefault("pt_role", "control")
    pend = f.get("pending")
    with st.form("point_form", clear_on_submit=False):
        st.markdown("**Point** " + ("(X, Y not needed without coordinates) " if f.get("mode", "points") != "points"
                                    else "") + (f"at x_px = {pend[0]:.2f}, y_px = {pend[1]:.2f}" if pend
                                    else "— click in the loupe to place it"))
        c1, c2 = st.columns(2)
        c1.text_input("Point id", key="pt_id")
        c2.selectbox("Role", ROLES, key="pt_role")
        c1.number_input("X (m)", value=None, format="%.4f", step=0.001, key="pt_X")
        c2.number_input("Y (m)", value=None, format="%.4f", step=0.001, key="pt_Y")
        st.form_submit_button("Save point", on_click=save_point, type="primary")


# ---------------------------------------------------------------------------- points table
def section_points(f: dict) -> None:
    st.subheader("3 · Points")
    ed = ss["rectify_editor"].setdefault(f["id"], {"ver": 0})
    if "base" not in ed:
        ed["base"] = [dict(r) for r in f["rows"]]
    df = pd.DataFrame(ed["base"], columns=list(sup.POINT_COLUMNS)).astype(
        {"id": "string", "role": "string", "X": "float64", "Y": "float64", "x_px": "float64", "y_px": "float64"})
    cfg = {"id": st.column_config.TextColumn("id", required=True),
           "X": st.column_config.NumberColumn("X (m)", format="%.4f"),
           "Y": st.column_config.NumberColumn("Y (m)", format="%.4f"),
           "role": st.column_config.SelectboxColumn("role", options=list(ROLES), default="control"),
           "x_px": st.column_config.NumberColumn("x_px", format="%.2f", help="photo pixels as displayed"),
           "y_px": st.column_config.NumberColumn("y_px", format="%.2f")}
    edited = st.data_editor(df, key=f"points_{f['id']}_{ed['ver']}", num_rows="dynamic", column_config=cfg,
                            hide_index=True, width="stretch")
    with shown_errors("Points table"):
        rows = sup.clean_rows(edited.to_dict("records"))
        if rows != f["rows"]:
            f["rows"] = rows
    n_marked = sum(sup.is_complete(r) for r in f["rows"])
    st.caption(f"{len(f['rows'])} points, {n_marked} with photo position and X, Y. Pixels are in the photo as "
               "displayed (centre of the top-left pixel = 0, 0); X right, Y up in metres.")
    c1, c2, c3 = st.columns(3)
    with c1:
        up = st.file_uploader("Import points (CSV or QGIS .points)", type=["csv", "points", "txt"],
                              key=f"pts_up_{f['id']}")
        frame = st.radio("Pixel frame of the file", ["display", "raw"], horizontal=True, key=f"pts_frame_{f['id']}",
                         help="display: as a viewer shows the photo (the default of rectify); raw: the stored grid")
        if new_upload(f"pts_{f['id']}", up):
            with shown_errors(f"Import {up.name}"):
                path = os.path.join(folder(f["id"], "import"), sup.safe_file_name(up.name, "points.csv"))
                Path(path).write_bytes(up.getvalue())
                ps = read_points(path)
                set_rows(f, sup.rows_from_pointset(ps, f.get("orientation", 1), f.get("raw_size"), frame))
                st.rerun()
    with c2:
        with shown_errors("Export"):
            ps, _ = sup.pointset_from_rows([r for r in f["rows"] if sup.is_complete(r)], source="points table")
            if len(ps):
                d = folder(f["id"], "export")
                write_points_csv(ps, os.path.join(d, "points.csv"))
                write_qgis_points(ps, os.path.join(d, "points.points"))
                st.download_button("Export CSV", Path(d, "points.csv").read_bytes(), f"{f['id']}_points.csv",
                                   "text/csv", key=f"exp_csv_{f['id']}", on_click="ignore")
                st.download_button("Export QGIS .points", Path(d, "points.points").read_bytes(),
                                   f"{f['id']}.points", "text/plain", key=f"exp_qgis_{f['id']}", on_click="ignore")
    with c3:
        with st.form(f"rect_{f['id']}"):
            st.markdown("**Rectangle of known size** (e.g. a window measured with a laser meter)")
            a, b = st.columns(2)
            rw = a.number_input("width (m)", min_value=0.0, value=1.0, format="%.3f", key="rect_w")
            rh = b.number_input("height (m)", min_value=0.0, value=1.0, format="%.3f", key="rect_h")
            x0 = a.number_input("X of bottom-left (m)", value=0.0, format="%.3f", key="rect_x0")
            y0 = b.number_input("Y of bottom-left (m)", value=0.0, format="%.3f", key="rect_y0")
            prefix = st.text_input("id prefix", value="W1", key="rect_prefix")
            if st.form_submit_button("Add its 4 corners"):
                with shown_errors("Rectangle"):
                    set_rows(f, sup.add_rows(f["rows"], sup.rectangle_points(rw, rh, (x0, y0), prefix)))
                    message("info", f"Added {prefix}-BL, -BR, -TR, -TL: click each corner in the loupe and save.")
                    st.rerun()


# ---------------------------------------------------------------------------- quality
def live_solution(f: dict):
    """(solution, report, notes) of the current points, or None with fewer than 4."""
    ps, notes = sup.pointset_from_rows(f["rows"], f.get("orientation", 1), f.get("raw_size"))
    if len(ps.control) < 4 or not f.get("raw_size"):
        return None, None, notes
    camera = camera_of(f)
    pdata = photo_data(f)
    info = {"path": pdata["path"] if pdata else None, "exif_orientation": f.get("orientation", 1),
            "points_frame": "display"}
    sol = solve(ps, camera, tuple(f["raw_size"]), SolveSettings(**settings_kwargs(f)), image_info=info)
    return sol, solve_report(sol), notes


def live_quality(f: dict):
    """(solution, report, notes, residual vectors, error) of the current points: a library
    error (or a bug) becomes the ``error`` text of section 4, never a lost page."""
    sol = report = None
    notes: list[str] = []
    quality_error = None
    try:
        sol, report, notes = live_solution(f)
    except RectifyError as e:
        quality_error = str(e)
    except Exception as e:  # a bug must not lose the page (and the half-done facade)
        quality_error = f"unexpected {type(e).__name__}: {e}"
    vectors = None
    if sol is not None:
        with shown_errors("Residual vectors"):
            vectors = sup.residual_vectors(sol, report, f.get("orientation", 1))
    return sol, report, notes, vectors, quality_error


def section_quality(f: dict, sol, report, notes) -> None:
    st.subheader("4 · Quality")
    n = sum(sup.is_complete(r) and r["role"] == "control" for r in f["rows"])
    if report is None:
        st.info(f"Mark at least 4 control points with X, Y ({n} so far) to see residuals and the verdict.")
        return
    tol = report["tolerance_m"]
    verdict = report["verdict"]
    text = (f"Verdict: **{verdict.upper()}** — tolerance {report['tolerance_rule']}; RMSE control "
            f"{report['rmse_control_m'] * 1e3:.1f} mm"
            + (f", check {report['rmse_check_m'] * 1e3:.1f} mm" if report["rmse_check_m"] is not None else "")
            + f"; redundancy {report['redundancy']}")
    {"pass": st.success, "fail": st.error}.get(verdict, st.warning)(text if verdict != "none" else
                                                                    "Verdict: none (no drawing scale). " + text)
    rows = []
    for kind in ("control", "check"):
        for e in report[kind]:
            rows.append({"id": e["id"], "role": kind, "vX (mm)": e["residual_x_m"] * 1e3,
                         "vY (mm)": e["residual_y_m"] * 1e3, "|v| (mm)": e["residual_m"] * 1e3,
                         "leave-one-out (mm)": None if e.get("loo_residual_m") is None else e["loo_residual_m"] * 1e3,
                         "outlier": bool(e.get("outlier", False)),
                         "vs tolerance": "—" if tol is None else ("pass" if e["verdict"] == "pass" else "FAIL")})
    st.dataframe(pd.DataFrame(rows), hide_index=True, width="stretch",
                 column_config={c: st.column_config.NumberColumn(format="%.1f") for c in
                                ("vX (mm)", "vY (mm)", "|v| (mm)", "leave-one-out (mm)")})
    flagged = [e["id"] for e in report["control"] if e.get("outlier")]
    if flagged:
        st.warning(f"Probable blunders (data snooping): {', '.join(flagged)}. Check them in the loupe.")
    for w in report["warnings"] + list(notes):
        st.caption(f"⚠ {w}")
