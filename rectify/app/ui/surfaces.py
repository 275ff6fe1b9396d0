"""The facade's surface in the app: one plane, a stepped wall (parts drawn on the rectified
preview with their depth) or a cylinder or cone developed from points in E, N, H.

The choice and its options are ``f["surface"]`` (:mod:`rectify.app.surfaces`, plain and
tested); *Rectify* (section 5) then runs the library's stepped or developed path
(:func:`rectify.app.surfaces.rectify_surface`) and :func:`surface_results` shows the fit the
report holds. Streamlit only: the maths and the file formats are the library's.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import streamlit as st

from rectify.app import surfaces as app_surfaces
from rectify.app.downloads import download_label
from rectify.app.survey3d import is_3d
from rectify.app.ui.session import camera_of, message, project, settings_kwargs, shown_errors, ss, wkey
from rectify.errors import RectifyError
from rectify.formats.geojson import planes_geojson_text
from rectify.settings import SolveSettings

__all__ = ["section_surface", "part_controls", "add_part_click", "set_surface", "surface_results"]

_LABELS = {
    "plane": "one plane",
    "stepped": "stepped: parts in front of the wall or set back",
    "cylinder": "cylinder (a round tower, an apse)",
    "cone": "cone (a spire, a chimney)",
}


def set_surface(f: dict, s: dict) -> None:
    """The facade's surface replaced from outside the parts table (it restarts from it)."""
    f["surface"] = s
    ed = ss["rectify_editor"].setdefault(("parts", f["id"]), {"ver": 0})
    ed["ver"] += 1


def section_surface(f: dict) -> None:
    """The choice of the facade's surface and its options (drawn before *Rectify*)."""
    s = app_surfaces.surface_of(f)
    s["kind"] = st.radio(
        "Facade surface",
        app_surfaces.SURFACE_KINDS,
        index=app_surfaces.SURFACE_KINDS.index(s["kind"]),
        format_func=_LABELS.get,
        horizontal=True,
        key=wkey(f"surface_kind_{f['id']}"),
    )
    if s["kind"] == "stepped":
        _stepped_options(f, s)
    elif s["kind"] in ("cylinder", "cone"):
        _developable_options(f, s)


def _stepped_options(f: dict, s: dict) -> None:
    st.caption(
        "Rectify the wall once, then choose *stepped parts* above the rectified preview and click each part's "
        "corners on it (wall facade metres); give its depth in metres in front of the wall (positive towards the "
        "camera, negative for a recess) and close it. Each part is then shown at its true position; the wall "
        "behind a part is nodata. Needs a calibrated camera, best with control in E, N, H."
    )
    ed = ss["rectify_editor"].setdefault(("parts", f["id"]), {"ver": 0})
    rows = [
        {"id": p["id"], "depth_m": p["depth_m"], "corners": len(p["polygon"]), "open": p["id"] == s["open"]}
        for p in s["parts"]
    ]
    if not rows:
        st.info("No parts yet: Rectify shows the wall as one plane; draw the parts on its preview.")
        return
    df = pd.DataFrame(rows).astype({"id": "string", "depth_m": "float64", "corners": "int64", "open": "bool"})
    edited = st.data_editor(
        df,
        key=wkey(f"parts_{f['id']}_{ed['ver']}"),
        num_rows="delete",
        hide_index=True,
        width="stretch",
        disabled=["corners", "open"],
        column_config={
            "id": st.column_config.TextColumn("part id"),
            "depth_m": st.column_config.NumberColumn("depth (m, + towards the camera)", format="%.3f"),
            "open": st.column_config.CheckboxColumn("being drawn"),
        },
    )
    try:
        new = app_surfaces.edit_parts(s, edited.to_dict("records"), list(edited.index))
    except RectifyError as e:
        st.error(f"Stepped parts: {e}")
        return
    if new["parts"] != s["parts"]:  # the table restarts from the edited parts (a deletion is applied once)
        s.update(parts=new["parts"], open=new["open"])
        ed["ver"] += 1
    with shown_errors("Stepped parts"):
        if any(p["id"] != s["open"] for p in s["parts"]):
            parts = app_surfaces.parts_of(f)
            st.caption(f"{len(parts)} part(s) ready: " + ", ".join(f"{p.id} {p.depth_m:+.3f} m" for p in parts))
            name = f"{f['id']}.planes.geojson"  # what `rectify image --planes` reads
            st.download_button(
                f"{download_label(name)} ({name})",
                planes_geojson_text(parts, name=f["id"]).encode("utf-8"),
                name,
                "application/geo+json",
                key=f"dl_planes_{f['id']}",
                on_click="ignore",
            )


def _developable_options(f: dict, s: dict) -> None:
    st.caption(
        "The surface is fitted to the control points in E, N, H, the camera resected on them, and the wall "
        "developed: X = metres along the arc from the zero line, Y = height along the axis."
    )
    c1, c2, c3 = st.columns(3)
    s["axis"] = c1.selectbox(
        "Axis", app_surfaces.AXIS_MODES, index=app_surfaces.AXIS_MODES.index(s["axis"]), key=wkey(f"axis_{f['id']}")
    )
    s["zero"] = c2.text_input(
        "Zero line (control point id or azimuth °)", value=s["zero"], key=wkey(f"zero_{f['id']}"), placeholder="0"
    )
    s["max_incidence"] = float(
        c3.number_input(
            "Max incidence (°)",
            min_value=1.0,
            max_value=89.0,
            value=float(s["max_incidence"]),
            key=wkey(f"incidence_{f['id']}"),
        )
    )
    if not is_3d(f["rows"]):
        st.warning(f"A {s['kind']} is fitted to points surveyed in E, N, H: import the points with E, N, H.")
        return
    fit, error = _fit_check(f)
    if error:
        st.error(f"{s['kind'].capitalize()}: {error}")
    elif fit is not None:
        for line in app_surfaces.fit_lines(fit):
            st.caption(line)


def _fit_check(f: dict):
    """(the fit's report figures, None) or (None, the library's refusal) of the facade's points
    for its cylinder or cone (the fit and the resection, no resampling), once per change."""
    cam = f["camera"]
    key = repr(
        (
            f["id"],
            f["rows"],
            {k: v for k, v in f["surface"].items() if k not in ("parts", "open", "depth")},
            (cam.get("kind"), cam.get("preset"), cam.get("file_name"), len(cam.get("file_bytes") or b"")),
            f.get("raw_size"),
            project()["settings"],
        )
    )
    cached = ss.get("rectify_surface_fit")
    if cached and cached[0] == key:
        return cached[1]
    result: tuple = (None, None)
    try:
        result = (app_surfaces.check_development(f, camera_of(f), _solve_settings(f)), None)
    except RectifyError as e:
        result = (None, str(e))
    ss["rectify_surface_fit"] = (key, result)
    return result


def _solve_settings(f: dict) -> SolveSettings:
    kw = settings_kwargs(f)
    kw.pop("gsd_m")
    return SolveSettings.from_values(**kw)


# ---------------------------------------------------------------------------- drawing the parts
def part_controls(f: dict) -> None:
    """Above the preview: the depth of the part being drawn (or of the next one) and *Close part*."""
    s = app_surfaces.surface_of(f)
    fid = f["id"]
    open_part = next((p for p in s["parts"] if p["id"] == s["open"]), None)
    ver = ss["rectify_editor"].get(("parts", fid), {}).get("ver", 0)
    st.markdown(
        "**Draw stepped parts**: each click on the preview adds a corner to "
        + (f"part **{open_part['id']}**" if open_part else f"a new part **{app_surfaces.next_part_id(s['parts'])}**")
        + "; *Close part* finishes it (the facade's surface section lists the parts)."
    )
    c1, c2 = st.columns(2)
    depth = c1.number_input(
        "Depth of the part (m in front of the wall, + towards the camera)",
        min_value=-50.0,
        max_value=50.0,
        value=float(open_part["depth_m"] if open_part else s["depth"]),
        step=0.05,
        format="%.3f",
        key=wkey(f"part_depth_{fid}_{s['open']}_{ver}"),
    )
    if open_part is not None:
        open_part["depth_m"] = float(depth)
    else:
        s["depth"] = float(depth)
    c2.button("Close part", key=f"part_close_{fid}", on_click=_close, args=(fid,), disabled=open_part is None)


def add_part_click(f: dict, XY) -> None:
    """A click on the preview: a corner of the part being drawn (a new part at the depth given)."""
    s = app_surfaces.surface_of(f)
    try:
        set_surface(f, app_surfaces.add_part_vertex(s, XY))
    except RectifyError as e:
        message("error", f"Stepped part: {e}")


def _close(fid: str) -> None:
    f = project()["facades"][fid]
    s = app_surfaces.surface_of(f)
    try:
        new, what = app_surfaces.close_part(s, f"facade {fid}: stepped parts")
    except RectifyError as e:
        message("error", f"Stepped part: {e}")
        return
    set_surface(f, new)
    message("info", f"Closed {what}; Rectify shows it at its depth.")


# ---------------------------------------------------------------------------- the result
def surface_results(res: dict) -> None:
    """The surface's fit of a stepped or developed result: per-part residuals, or the radius,
    axis and RMS of the cylinder or cone (what the report's ``surface`` section holds)."""
    report = res["report"]
    section = report.get("surface") or {}
    kind = section.get("type")
    if kind == "stepped":
        st.markdown(f"**Stepped facade: {len(section['parts'])} part(s)** — residuals of the points on each part")
        rows = app_surfaces.part_residuals(report)
        st.dataframe(pd.DataFrame(rows), hide_index=True, width="stretch")
        for note in section.get("overlaps") or ():
            st.warning(note)
    elif kind in ("cylinder", "cone"):
        st.markdown(f"**Developed {kind}**")
        for line in app_surfaces.fit_lines(section):
            st.caption(line)
        dist = [p["distance_m"] for p in section.get("points") or ()]
        if dist:
            st.caption(
                f"Control from the surface: {len(dist)} point(s), largest |distance| "
                f"{np.max(np.abs(dist)) * 1e3:.1f} mm"
            )
