"""Sections 1-4 of the app's page: photo and camera, marking, points table, quality.

Renderers of one facade ``f`` (a dict of the session, :mod:`rectify.app.ui.session`) that
call the library once per action; the click mapping, loupe and points table are the
plain functions of :mod:`rectify.app.state`.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

import pandas as pd
import streamlit as st

from rectify.app import edits, survey3d
from rectify.app import geometric as geo
from rectify.app import state as sup
from rectify.app import surfaces as app_surfaces
from rectify.app.ui.session import (
    ROLES,
    camera_of,
    clean_text,
    facade,
    folder,
    message,
    new_upload,
    photo_data,
    save_box,
    set_rows,
    settings_kwargs,
    shown_errors,
    ss,
    wkey,
)
from rectify.app.ui.tables import static_table
from rectify.errors import RectifyError, SettingsError
from rectify.formats.camera_files import PRESETS
from rectify.formats.points_csv import write_points_csv
from rectify.formats.qgis_points import write_qgis_points
from rectify.points import PointSet
from rectify.report import resolution_verdict, solve_report
from rectify.solution import SolveSettings, solve
from rectify.tolerance import plan


# ---------------------------------------------------------------------------- photo and camera
def section_photo(f: dict) -> None:
    with st.expander("1 · Photo and camera", expanded=True):
        c1, c2 = st.columns(2)
        with c1:
            up = st.file_uploader(
                "Photo of the facade (JPEG, PNG, TIFF)",
                type=["jpg", "jpeg", "png", "tif", "tiff"],
                key=wkey(f"photo_up_{f['id']}"),
            )
            if up is not None and new_upload(f"photo_{f['id']}", up):
                take_photo(f, up.name, up.getvalue())
            pd_ = None
            with shown_errors("Photo"):
                pd_ = photo_data(f)
            if pd_:
                w, h = pd_["size"]
                rot = f["orientation"]
                st.caption(
                    f"**{f['photo_name']}**: {w} × {h} px as displayed"
                    + (
                        f" (EXIF orientation {rot}: points are stored as seen and converted to the "
                        "raw sensor frame for the calibration)"
                        if rot != 1
                        else ""
                    )
                )
                st.image(pd_["overview"], width=320)
        with c2:
            camera_box(f)


def take_photo(f: dict, name: str, data: bytes) -> bool:
    """A new photo for ``f`` when it can be read; otherwise the photo in use stays and the page says why."""
    if not data:
        st.error(
            f"Photo {name}: the file is empty (0 bytes); the photo in use is unchanged. Upload the photo "
            "again (an interrupted copy?)."
        )
        return False
    cand = dict(f, photo_bytes=data, photo_name=name, photo_token=secrets.token_hex(8))
    try:
        photo_data(cand)
    except Exception as e:  # a RectifyError, or anything a decoder raises on a bad file
        text = clean_text(e) if isinstance(e, RectifyError) else f"cannot read it ({type(e).__name__})"
        st.error(f"Photo {name}: {text}; the photo in use is unchanged.")
        return False
    f.update(
        {k: cand[k] for k in ("photo_bytes", "photo_name", "photo_token", "orientation", "raw_size")},
        loupe=None,
        pending=None,
    )
    ss["rectify_results"].pop(f["id"], None)
    return True


def camera_box(f: dict) -> None:
    """The camera choice of ``f``, drawn from the project; a calibration file is taken only when it reads."""
    cam = f["camera"]
    kinds = {
        "none": "No camera (no lens correction)",
        "preset": "Preset (method paper, Table 1)",
        "file": "Calibration file",
    }
    kind = st.radio(
        "Camera",
        list(kinds),
        format_func=kinds.get,
        index=list(kinds).index(cam["kind"]),
        key=wkey(f"cam_kind_{f['id']}"),
    )
    if kind == "preset":
        names = list(PRESETS)
        cur = cam.get("preset") if cam.get("preset") in names else names[0]
        name = st.selectbox("Preset", names, index=names.index(cur), key=wkey(f"cam_preset_{f['id']}"))
        f["camera"] = {"kind": "preset", "preset": name}
    elif kind == "file":
        if f["camera"]["kind"] != "file":
            f["camera"] = {"kind": "file", "file_name": None, "file_bytes": None}
        cup = st.file_uploader(
            "Calibration (OpenCV YAML/XML, Metashape XML, rectify JSON)", key=wkey(f"cam_up_{f['id']}")
        )
        if cup is not None and new_upload(f"cam_{f['id']}", cup):
            cand = {"kind": "file", "file_name": cup.name, "file_bytes": cup.getvalue()}
            try:
                if not cand["file_bytes"]:
                    raise SettingsError(f"{cup.name}: the file is empty (0 bytes)")
                checked = sup.camera_from_choice(cand, f.get("raw_size"), folder(f["id"], "camera-check"))
                if checked is not None and f.get("raw_size"):  # another size: another camera, or a crop
                    checked.fit_to_image(*f["raw_size"], photo=f.get("photo_name") or "")
            except RectifyError as e:
                kept = f["camera"].get("file_name")
                st.error(
                    f"Calibration {cup.name}: {clean_text(e)}; "
                    + (f"the calibration in use ({kept}) is unchanged." if kept else "nothing was changed.")
                )
            else:
                f["camera"] = cand
        if f["camera"].get("file_name"):
            st.caption(f"Calibration in use: **{f['camera']['file_name']}**")
        else:
            st.info("Upload the calibration file (until then: no lens correction).")
    else:
        f["camera"] = {"kind": "none"}
    camera = None
    with shown_errors("Camera"):
        camera = camera_of(f)
        if camera is not None:
            st.caption(
                f"{camera.name}: {camera.width} × {camera.height} px, f = {camera.fx:.1f} px"
                + (", with distortion" if camera.has_distortion else "")
            )
    plan_panel(camera)


def plan_panel(camera) -> None:
    """The planned GSD and tolerance of the drawing scale (rectify.tolerance.plan)."""
    s = settings_kwargs(facade())
    if not s["scale"]:
        st.info("Set the drawing scale in the sidebar to see the planned GSD and tolerance.")
        return
    with shown_errors("Scale"):
        settings = SolveSettings.from_values(**s)
        tol = settings.tolerance_m()
        cols = st.columns(2) + st.columns(2)
        egr, design = settings.egr_m(), settings.design_gsd_m()  # known: the scale is given
        cols[0].metric("Graphical error E_GR", "—" if egr is None else f"{egr * 1e3:.1f} mm")
        cols[1].metric("Design GSD", "—" if design is None else f"{design * 1e3:.1f} mm")
        cols[2].metric(
            "Tolerance",
            "—" if tol is None else f"{tol * 1e3:.1f} mm",
            help=settings.tolerance_text(),  # the rule, or the specification's statistic and threshold
        )
        if camera is not None:
            p = plan(camera.fx, s["scale"], s["graphical_error_mm"])
            cols[3].metric(
                "Max. distance (normal view)",
                f"{p['max_distance_m']:.1f} m",
                help="f_px × design GSD (method paper eq. 14)",
            )


# ---------------------------------------------------------------------------- points table
def section_points(f: dict) -> None:
    st.subheader("3 · Points")
    editing = st.toggle(
        "Edit the table",
        key=f"points_edit_{f['id']}",
        help="Type ids, X, Y, roles or pixels, add or delete rows. Off, the table is a view, "
        "redrawn with the marks at each click in the loupe.",
    )
    if editing:
        points_editor(f)
    else:
        points_view(f)
    if survey3d.is_3d(f["rows"]):
        plane_picker(f)
    n_marked = sum(sup.is_complete(r) for r in f["rows"])
    st.caption(
        f"{len(f['rows'])} points, {n_marked} with photo position and X, Y. Pixels are in the photo as "
        "displayed (centre of the top-left pixel = 0, 0); X right, Y up in metres."
    )


def points_view(f: dict) -> None:
    """The points as a static table. The editable grid is mounted anew whenever its data
    change (every click in the loupe), which took a sixth of the click's time."""
    ed = ss["rectify_editor"].setdefault(f["id"], {"ver": 0})
    if ed.get("base") != f["rows"]:  # the editor, when switched on, starts from what is shown
        set_rows(f, f["rows"])
    columns = list(sup.POINT_COLUMNS) + (list(survey3d.ENH_COLUMNS) if survey3d.is_3d(f["rows"]) else [])
    heads = {c: c if c in ("id", "role", "x_px", "y_px") else f"{c} (m)" for c in columns}
    rows = [{heads[c]: r.get(c) for c in columns} for r in f["rows"]]
    digits = {h: 2 if c in ("x_px", "y_px") else 4 for c, h in heads.items() if c not in ("id", "role")}
    static_table(rows, digits, max_rows=10)


def points_editor(f: dict) -> None:
    """The points as an editable grid (rows added and deleted in it); its edits change the points."""
    ed = ss["rectify_editor"].setdefault(f["id"], {"ver": 0})
    if "base" not in ed:
        ed["base"] = [dict(r) for r in f["rows"]]
    three_d = survey3d.is_3d(ed["base"])
    columns = list(sup.POINT_COLUMNS) + (list(survey3d.ENH_COLUMNS) if three_d else [])
    df = pd.DataFrame(ed["base"], columns=columns).astype(
        {"id": "string", "role": "string", **{c: "float64" for c in columns if c not in ("id", "role")}}
    )
    xy_help = "projected from E, N, H into the wall plane" if three_d else None
    # fixed widths: sizing the columns to their text each time the grid is mounted is slow
    cfg = {
        "id": st.column_config.TextColumn("id", required=True, width=90),
        "X": st.column_config.NumberColumn("X (m)", format="%.4f", disabled=three_d, help=xy_help, width=110),
        "Y": st.column_config.NumberColumn("Y (m)", format="%.4f", disabled=three_d, help=xy_help, width=110),
        **{
            c: st.column_config.NumberColumn(f"{c} (m)", format="%.4f", width=110)
            for c in survey3d.ENH_COLUMNS
            if three_d
        },
        "role": st.column_config.SelectboxColumn("role", options=list(ROLES), default="control", width=100),
        "x_px": st.column_config.NumberColumn("x_px", format="%.2f", help="photo pixels as displayed", width=100),
        "y_px": st.column_config.NumberColumn("y_px", format="%.2f", width=100),
    }
    edited = st.data_editor(
        df,
        key=f"points_{f['id']}_{ed['ver']}~{ss.get('rectify_gen', 0)}",
        num_rows="dynamic",
        column_config=cfg,
        hide_index=True,
        width="stretch",
    )
    with shown_errors("Points table"):
        rows = sup.clean_rows(edited.to_dict("records"))
        if rows != f["rows"]:
            if survey3d.is_3d(rows) and survey3d.enh_changed(f["rows"], rows):
                set_rows(f, survey3d.project_rows(rows, f.get("plane")))  # E, N, H edited: X, Y follow
                st.rerun()
            f["rows"] = rows


def point_tools(f: dict) -> None:
    """Import, export and a rectangle of known size: drawn by the whole run, under the points
    table (section 4 follows).

    A click in the loupe does not change these widgets, so the marking fragment
    (:mod:`rectify.app.ui.live`) does not redraw them; the exports are made at their click
    from the points as the last run left them.
    """
    c1, c2, c3 = st.columns(3)
    with c1:
        import_points(f)
    with c2:
        export_buttons(f["id"])
    with c3:
        rectangle_form(f)


def export_buttons(fid: str) -> None:
    """The points with photo position and X, Y as CSV and as a QGIS .points file."""
    box = save_box()

    def complete() -> PointSet:
        rows = box["project"]["facades"][fid]["rows"]
        return sup.pointset_from_rows([r for r in rows if sup.is_complete(r)], source="points table")[0]

    path = os.path.join(folder(fid, "export"), "points.out")  # a download is made outside the run

    def as_file(write) -> bytes:
        try:
            write(path)
        except RectifyError as e:  # made at the click, outside any run: the file says what failed
            return f"# rectify could not export the points: {e}\n".encode()
        return Path(path).read_bytes()

    st.download_button(
        "Export CSV",
        lambda: as_file(lambda p: write_points_csv(p, complete())),
        f"{fid}_points.csv",
        "text/csv",
        key=f"exp_csv_{fid}",
        on_click="ignore",
    )
    st.download_button(
        "Export QGIS .points",
        lambda: as_file(lambda p: write_qgis_points(complete(), p)),
        f"{fid}.points",
        "text/plain",
        key=f"exp_qgis_{fid}",
        on_click="ignore",
    )


def rectangle_form(f: dict) -> None:
    """The four corners of a rectangle of known size as new points (their pixels still to mark)."""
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


def plane_picker(f: dict) -> None:
    """Which control points define the wall plane of points surveyed in E, N, H (none picked:
    a robust fit to the control points). A change projects X, Y again; it can be undone."""
    choices = survey3d.plane_choices(f["rows"])
    picked = [p for p in f.get("plane") or () if p in choices]
    chosen = st.multiselect(
        "Wall plane defined by (empty: a robust fit to the control points)",
        choices,
        default=picked,
        key=wkey(f"plane_{f['id']}"),
        help="Pick 3 or more control points on the wall itself, not on balconies or pilasters; "
        "check points never take part in the plane.",
    )
    if 0 < len(chosen) < 3:  # a pick under way: nothing changes until it can define a plane
        st.caption(f"Pick at least 3 wall points ({len(chosen)} so far); until then the plane is the one shown.")
        return
    if chosen == picked:
        return
    with shown_errors("Wall plane"):
        new = chosen or None
        set_rows(f, survey3d.project_rows(f["rows"], new))
        f["plane"] = new
        st.rerun()


def import_points(f: dict) -> None:
    """A points file (with or without pixels) merged by id after a preview and a confirm."""
    up = st.file_uploader(
        "Import points (CSV id,X,Y[,role] or with x_px,y_px; E,N,H; QGIS .points)",
        type=["csv", "points", "txt"],
        key=wkey(f"pts_up_{f['id']}"),
    )
    frame = st.radio(
        "Pixel frame of the file",
        ["display", "raw"],
        horizontal=True,
        key=f"pts_frame_{f['id']}",
        help="display: as a viewer shows the photo (the default of rectify); raw: the stored grid",
    )
    if up is not None and new_upload(f"pts_{f['id']}", up):
        ss.pop(f"rectify_import_{f['id']}", None)
        try:
            path = os.path.join(folder(f["id"], "import"), sup.safe_file_name(up.name, "points.csv"))
            Path(path).write_bytes(up.getvalue())
            rows, notes = edits.read_point_rows(path, f.get("orientation", 1), f.get("raw_size"), frame)
        except RectifyError as e:
            st.error(f"Import {up.name}: {clean_text(e)}; the points are unchanged.")
        else:
            ss[f"rectify_import_{f['id']}"] = {
                "name": up.name,
                "rows": rows,
                "notes": notes,
                "preview": edits.merge_preview(f["rows"], rows),
            }
    pending = ss.get(f"rectify_import_{f['id']}")
    if not pending:
        return
    with st.container(border=True):
        st.markdown(f"**Import {pending['name']}**: {edits.describe_merge(pending['preview'])}.")
        for n in pending["notes"]:
            st.caption(n)
        for pid, diff in pending["preview"]["updated"][:12]:
            st.caption(f"{pid}: " + ", ".join(f"{k} {_short(a)} → {_short(b)}" for k, (a, b) in diff.items()))
        remove = False
        if pending["preview"]["removed"]:
            remove = st.checkbox(
                f"Also remove the {len(pending['preview']['removed'])} point(s) the file does not list",
                value=False,
                key=f"import_remove_{f['id']}",
            )
        a, b = st.columns(2)
        if a.button("Apply the import", type="primary", key=f"import_ok_{f['id']}"):
            set_rows(f, edits.merge_rows(f["rows"], pending["rows"], remove_missing=remove, plane=f.get("plane")))
            ss.pop(f"rectify_import_{f['id']}", None)
            f["next"] = edits.next_point(f["rows"])
            message("success", f"Imported {pending['name']}: {edits.describe_merge(pending['preview'])}.")
            st.rerun()
        if b.button("Cancel", key=f"import_cancel_{f['id']}"):
            ss.pop(f"rectify_import_{f['id']}", None)
            st.rerun()


def _short(v) -> str:
    return "—" if v is None else (f"{v:.4f}" if isinstance(v, float) else str(v))


# ---------------------------------------------------------------------------- quality
def live_solution(f: dict):
    """(solution, report, notes) of the current points, or None with fewer than 4."""
    ps, notes = sup.pointset_from_rows(f["rows"], f.get("orientation", 1), f.get("raw_size"), plane=f.get("plane"))
    if len(ps.control) < 4 or not f.get("raw_size"):
        return None, None, notes
    camera = camera_of(f)
    pdata = photo_data(f)
    info = {
        "path": pdata["path"] if pdata else None,
        "exif_orientation": f.get("orientation", 1),
        "points_frame": "display",
    }
    sol = solve(ps, camera, tuple(f["raw_size"]), SolveSettings.from_values(**settings_kwargs(f)), image_info=info)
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
    if sol is not None and report is not None:  # made together by live_solution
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
    geometric = f.get("mode", "points") != "points"
    verdict = report["verdict"]
    if geometric:
        honest = geo.honest_verdict(report, sol)
        if not honest["verified"]:
            verdict = "not verified"
        head = honest["text"]
    else:
        head = verdict.upper()
    res = resolution_verdict(report)
    text = (
        f"Verdict: **{head}**"
        + (f" for geometry, {res['text']}" if res else "")
        + (f"; {honest['sigma_text']}" if geometric and honest["sigma_text"] else "")
        + f" — tolerance {report['tolerance_rule']}; RMSE "
        + ("of the solved points" if geometric else "control")
        + f" {report['rmse_control_m'] * 1e3:.1f} mm"
        + (f", check {report['rmse_check_m'] * 1e3:.1f} mm" if report["rmse_check_m"] is not None else "")
        + f"; redundancy {report['redundancy']}"
    )
    if app_surfaces.is_developable(f):  # the one-plane fit of a curved wall is no verdict on its development
        kind = app_surfaces.surface_of(f)["kind"]
        st.info(
            f"The wall is developed as a {kind}: its verdict is the development's (section 5, *Facade surface*). "
            "The one-plane fit of the marked points only checks the marking: " + text.replace("Verdict: ", "", 1)
        )
    else:
        {"pass": st.success, "fail": st.error}.get(verdict, st.warning)(
            text if verdict != "none" else "Verdict: none (no drawing scale). " + text
        )
    rows = []
    by_plane = survey3d.plane_columns(report)
    for kind in ("control", "check"):
        for e in report[kind]:
            role = (
                kind
                if not geometric or kind == "check"
                else ("line point (solved)" if f.get("mode") == "lines" else "marked point (solved)")
            )
            rows.append(
                {
                    "id": e["id"],
                    "role": role,
                    "vX (mm)": e["residual_x_m"] * 1e3,
                    "vY (mm)": e["residual_y_m"] * 1e3,
                    "|v| (mm)": e["residual_m"] * 1e3,
                    "leave-one-out (mm)": ("— (check point)" if kind == "check" else "—")
                    if e.get("loo_residual_m") is None
                    else f"{e['loo_residual_m'] * 1e3:.1f}",
                    "outlier": "yes" if e.get("outlier") else "",
                    "vs tolerance": "—" if tol is None else ("pass" if e["verdict"] == "pass" else "FAIL"),
                    **by_plane.get(e["id"], {}),
                }
            )
    mm = ("vX (mm)", "vY (mm)", "|v| (mm)", "off plane (mm)")
    static_table(rows, dict.fromkeys(mm, 1), flags=("FAIL", "yes"))
    caption = survey3d.plane_caption(report)
    if caption:
        st.caption(caption)
    flagged = [] if geometric else [e["id"] for e in report["control"] if e.get("outlier")]
    if flagged:
        st.warning(f"Probable blunders (data snooping): {', '.join(flagged)}. Check them in the loupe.")
    for w in dict.fromkeys(report["warnings"] + list(notes)):
        st.caption(f"⚠ {geo.app_words(w)}")
