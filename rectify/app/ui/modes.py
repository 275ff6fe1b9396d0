"""The app's geometric modes: lines + a known length, or tape distances (no coordinates).

Renderers of one facade ``f`` (a dict of the session, :mod:`rectify.app.ui.session`): the
mode switch, the lines / scale / distances inputs, the live solve and its quality
tables. The conversions of the tables to the library's inputs and the solve are the
plain functions of :mod:`rectify.app.geometric`; the maths is :mod:`rectify.geometric`'s.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import streamlit as st

from rectify.app import geometric as geo
from rectify.app.ui.session import camera_of, message, photo_data, settings_kwargs, shown_errors, ss, wkey
from rectify.app.ui.tables import static_table
from rectify.errors import ImageError, RectifyError
from rectify.geometric.detect import line_proposal
from rectify.solution import SolveSettings


def set_table(f: dict, key: str, rows: list[dict]) -> None:
    """Replace the table ``key`` ("lines", "distances") of ``f`` from outside its editor."""
    f[key] = [dict(r) for r in rows]
    ed = ss["rectify_editor"].setdefault((key, f["id"]), {"ver": 0})
    ed["ver"] += 1
    ed["base"] = [dict(r) for r in rows]


def _editor(f: dict, key: str, columns, dtypes: dict, config: dict) -> list[dict]:
    ed = ss["rectify_editor"].setdefault((key, f["id"]), {"ver": 0})
    if "base" not in ed:
        ed["base"] = [dict(r) for r in f.get(key) or []]
    df = pd.DataFrame(ed["base"], columns=list(columns)).astype(dtypes)
    edited = st.data_editor(
        df,
        key=wkey(f"{key}_{f['id']}_{ed['ver']}"),
        num_rows="dynamic",
        hide_index=True,
        width="stretch",
        column_config=config,
    )
    return [
        {k: (None if v is pd.NA or (isinstance(v, float) and np.isnan(v)) else v) for k, v in rec.items()}
        for rec in edited.to_dict("records")
    ]


def section_mode(f: dict) -> str:
    """The mode switch of the facade: control points, lines + known length, tape distances."""
    f.setdefault("mode", "points")
    mode = st.radio(
        "Solve the facade from",
        list(geo.MODES),
        format_func=geo.MODES.get,
        horizontal=True,
        index=list(geo.MODES).index(f["mode"]),
        key=wkey(f"mode_{f['id']}"),
        help="Control points need surveyed X, Y. Without coordinates: mark 2+ horizontal and 2+ "
        "vertical lines and give one known length (or a rectangle of known size), or tape the "
        "distances between 4+ marked points.",
    )
    if mode != f["mode"]:
        f["mode"] = mode
        ss["rectify_results"].pop(f["id"], None)
    return mode


def line_click_controls(f: dict) -> None:
    """In lines mode: what a loupe click marks (a line end or a point) and the direction."""
    c1, c2 = st.columns(2)
    c1.radio(
        "A loupe click marks",
        ["line end", "point"],
        horizontal=True,
        key="click_target",
        help="Two clicks make one line; points (with ids) carry the known length.",
    )
    c2.radio(
        "Direction of the next line",
        ["h", "v"],
        horizontal=True,
        key="line_dir",
        format_func={"h": "h (horizontal)", "v": "v (vertical)"}.get,
    )
    if f.get("line_start"):
        u, v = f["line_start"]
        st.caption(f"Line started at ({u:.2f}, {v:.2f}): click its other end.")


def handle_line_click(f: dict, uv) -> bool:
    """A loupe click in lines mode: True when it went to a line (first or second end)."""
    if f.get("mode") != "lines" or ss.get("click_target", "line end") != "line end":
        return False
    row = geo.add_line_click(f, uv, ss.get("line_dir", "h"))
    if row is not None:
        set_table(f, "lines", f["lines"])
    return True


def section_geometric(f: dict) -> None:
    """The inputs of a geometric mode under the points table (whose marked points, X and Y
    not needed, are the ids the known length or the distances refer to)."""
    if f.get("mode") == "lines":
        st.markdown("**Lines** (display px; h = horizontal on the facade, v = vertical; two loupe clicks add one)")
        num = st.column_config.NumberColumn
        recs = _editor(
            f,
            "lines",
            geo.LINE_COLUMNS,
            {"id": "string", "direction": "string", **{c: "float64" for c in geo.LINE_COLUMNS[1:5]}},
            {
                "direction": st.column_config.SelectboxColumn("direction", options=["h", "v"], default="h"),
                **{c: num(c, format="%.2f") for c in geo.LINE_COLUMNS[1:5]},
            },
        )
        try:
            f["lines"] = geo.clean_line_rows(recs)
        except RectifyError as e:
            st.error(f"Lines: {e}")
        n_h = sum(r["direction"] == "h" for r in f["lines"])
        st.caption(f"{n_h} horizontal and {len(f['lines']) - n_h} vertical line(s); at least 2 of each.")
        proposals(f)
        scale_form(f)
    elif f.get("mode") == "distances":
        st.markdown(
            "**Distances** between marked points (metres; sigma empty = 2 mm, a laser meter). "
            "List the bottom edge first: its first point is the origin, the second lies on +X."
        )
        num = st.column_config.NumberColumn
        recs = _editor(
            f,
            "distances",
            geo.DISTANCE_COLUMNS,
            {"from": "string", "to": "string", "distance_m": "float64", "sigma_m": "float64"},
            {"distance_m": num("distance (m)", format="%.4f"), "sigma_m": num("sigma (m)", format="%.4f")},
        )
        f["distances"] = [
            {k: r.get(k) for k in geo.DISTANCE_COLUMNS}
            for r in recs
            if any(r.get(k) not in (None, "") for k in geo.DISTANCE_COLUMNS)
        ]


def proposals(f: dict) -> None:
    """Lines proposed from the photo (rectify.geometric.detect.line_proposal) into the table,
    and a way to delete lines (ground, canopy, reflections) before the solve."""
    c1, c2 = st.columns([1, 2])
    if c1.button(
        "Propose lines from the photo",
        key=f"propose_{f['id']}",
        help="Detects straight edges and keeps the two families of the facade's vanishing points; "
        "check them and delete the lines that are not on the facade plane",
    ):
        with shown_errors("Line proposal"):
            pdata = photo_data(f)
            if pdata is None:
                raise ImageError("upload the photo of the facade (section 1) first")
            prop = line_proposal(pdata["photo"].image, camera_of(f), orientation=int(f.get("orientation", 1)))
            rows = geo.proposal_rows(prop.lines, int(f.get("orientation", 1)), f["raw_size"], f.get("lines") or [])
            set_table(f, "lines", (f.get("lines") or []) + rows)
            message(
                "info",
                f"{len(rows)} lines proposed (A1 …, {prop.detector}): delete the ones not on the "
                "facade (ground, canopy, reflections) below or in the table, then solve.",
            )
            st.rerun()
    ids = [r["id"] for r in f.get("lines") or []]
    if ids:
        drop = c2.multiselect(
            "Delete lines", ids, key=wkey(f"drop_lines_{f['id']}"), placeholder="choose the lines to delete"
        )
        if drop and c2.button(f"Delete {len(drop)} line(s)", key=f"drop_btn_{f['id']}"):
            set_table(f, "lines", [r for r in f["lines"] if r["id"] not in drop])
            st.rerun()


def scale_form(f: dict) -> None:
    s = f.setdefault("geo_scale", geo.default_scale())
    fid = f["id"]
    kinds = {"distance": "Known distance between two points", "rectangle": "Rectangle of known size"}
    s["kind"] = st.radio(
        "Scale",
        list(kinds),
        format_func=kinds.get,
        horizontal=True,
        index=list(kinds).index(s.get("kind", "distance")),
        key=wkey(f"scale_kind_{fid}"),
    )
    c1, c2, c3 = st.columns(3)
    if s["kind"] == "distance":
        s["a"] = c1.text_input("from (point id)", value=s.get("a") or "", key=wkey(f"scale_a_{fid}"))
        s["b"] = c2.text_input("to (point id)", value=s.get("b") or "", key=wkey(f"scale_b_{fid}"))
        s["metres"] = c3.number_input(
            "distance (m)", min_value=0.0, value=s.get("metres"), format="%.4f", key=wkey(f"scale_m_{fid}")
        )
        st.caption("The first point becomes the origin; X runs along the horizontal lines.")
    else:
        st.caption(
            "Corners in any order: the lower-left corner (as the rectified lines show it) becomes the "
            "origin X = 0, Y = 0; the width runs along the horizontal lines, the height along the "
            "vertical ones. The corners are checked by nothing else: add check points to verify."
        )
        s["ids"] = c1.text_input(
            "corner ids P1,P2,P3,P4",
            value=s.get("ids") or "",
            key=wkey(f"scale_ids_{fid}"),
            help="The four marked corners in any order: once the lines are rectified each "
            "corner is recognised by where it lies (lower left, lower right, upper "
            "right, upper left).",
        )
        s["width"] = c2.number_input(
            "width (m)", min_value=0.0, value=s.get("width"), format="%.4f", key=wkey(f"scale_w_{fid}")
        )
        s["height"] = c3.number_input(
            "height (m)", min_value=0.0, value=s.get("height"), format="%.4f", key=wkey(f"scale_h_{fid}")
        )


def _ready(f: dict) -> str | None:
    """Why the geometric solve cannot run yet (a hint, not an error), or None."""
    if not f.get("raw_size"):
        return "Upload the photo first."
    if f["mode"] == "lines":
        n_h = sum(r.get("direction") == "h" for r in f.get("lines") or [])
        n_v = len(f.get("lines") or []) - n_h
        if n_h < 2 or n_v < 2:
            return f"Mark at least 2 horizontal and 2 vertical lines ({n_h} h, {n_v} v so far)."
        s = f.get("geo_scale") or {}
        if s.get("kind", "distance") == "distance" and not (s.get("a") and s.get("b") and s.get("metres")):
            return "Give the known length: two marked point ids and their distance in metres."
        if s.get("kind") == "rectangle" and not (s.get("ids") and s.get("width") and s.get("height")):
            return "Give the rectangle: four marked point ids, its width and height in metres."
        return None
    if len(f.get("distances") or []) < 5:
        return (
            f"Enter at least 5 distances between 4 marked points ({len(f.get('distances') or [])} so far): "
            "the four sides and the diagonals."
        )
    return None


def live_geometric(f: dict):
    """(solution, report, notes, residual vectors, error) like app_pages.live_quality."""
    why = _ready(f)
    if why:
        return None, None, [why], None, None
    try:
        pdata = photo_data(f)
        info = {
            "path": pdata["path"] if pdata else None,
            "exif_orientation": f.get("orientation", 1),
            "points_frame": "display",
        }
        sol, report, _ = geo.solve_geometric(f, camera_of(f), SolveSettings.from_values(**settings_kwargs(f)), info)
    except RectifyError as e:
        return None, None, [], None, geo.app_words(str(e))
    except Exception as e:  # a bug must not lose the page (and the half-done facade)
        return None, None, [], None, f"unexpected {type(e).__name__}: {e}"
    return sol, report, [], None, None


def section_geometric_quality(f: dict, report, notes) -> None:
    """The hint while inputs are missing, else the lines' or the distances' own table."""
    if report is None:
        st.subheader("4 · Quality")
        st.info(notes[0] if notes else "Complete the inputs above to solve the facade.")
        return
    g = report.get("geometric") or {}
    if f["mode"] == "distances":
        st.markdown(f"**Distances**: sigma0 {g.get('sigma0') or 0:.2f}, redundancy {g.get('redundancy')}")
        static_table(
            geo.distance_residual_rows(report), dict.fromkeys(("residual (mm)", "sigma (mm)", "normalised"), 2)
        )
    else:
        rms = g.get("line_rms_px") or {}
        st.markdown(
            f"**Lines**: {len(g.get('lines') or [])} lines; RMS off their vanishing point "
            + ", ".join(f"{k} {v:.2f} px" for k, v in rms.items())
            + (f"; orthogonality {g['orthogonality_deg']:.3f}°" if g.get("orthogonality_deg") is not None else "")
        )
        static_table(
            [
                {
                    "line": ln["id"],
                    "direction": ln["direction"],
                    "length (px)": ln["length_px"],
                    "residual (px)": ln["residual_px"],
                }
                for ln in g.get("lines") or []
            ],
            dict.fromkeys(("length (px)", "residual (px)"), 2),
        )
        for w in g.get("warnings") or []:
            st.caption(f"⚠ {geo.app_words(w)}")
