"""Sections 5-7 of the app's page: rectify and download, architectural elements, and
the project (all facades, batch, 3D model).

Each action is one library call (:func:`rectify.actions.image.rectify_photo`,
:func:`rectify.batch.runner.run_project`); the files it writes are offered as downloads.
"""

from __future__ import annotations

import base64
import html
import importlib.util
import io
import os
import shutil
import tempfile
import time
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import streamlit as st

from rectify.actions.image import rectify_photo, rectify_solution
from rectify.actions.inputs import PhotoInputs
from rectify.actions.solve import geometric_solution, raster_solve_settings
from rectify.app import state as sup
from rectify.app import surfaces as app_surfaces
from rectify.app.downloads import MIME, download_label
from rectify.app.geometric import geometric_inputs, honest_verdict
from rectify.app.history import rectify_inputs
from rectify.app.project_zip import project_zip_bytes, safe_extract
from rectify.app.ui.preview import preview_drawing
from rectify.app.ui.session import (
    camera_of,
    folder,
    project,
    settings_kwargs,
    shown_errors,
    ss,
    wkey,
)
from rectify.app.ui.surfaces import section_surface, surface_results
from rectify.app.ui.tables import static_table
from rectify.batch.project import load_project
from rectify.batch.runner import run_project
from rectify.elements import Element, Elements
from rectify.errors import RectifyError
from rectify.formats.geojson import geojson_text
from rectify.formats.photo import read_photo
from rectify.formats.points_csv import write_points_csv
from rectify.formats.qgis_points import write_qgis_points
from rectify.formats.report_json import grid_from_report, report_from_dict, underlay_from_report
from rectify.points import PointSet
from rectify.report import resolution_verdict
from rectify.settings import RasterSettings, SheetSettings, SolveSettings
from rectify.writers.dxf import write_facade_dxf
from rectify.writers.raster_view import downsample


# ---------------------------------------------------------------------------- rectify
def elements_of(f: dict):
    """rectify.elements.Elements of the facade's vertex table."""
    groups: dict[str, dict] = {}
    for r in f.get("elements") or []:
        eid = str(r.get("element") or "").strip()
        if not eid or r.get("X") is None or r.get("Y") is None:
            continue
        g = groups.setdefault(
            eid,
            {
                "layer": str(r.get("layer") or "elements").strip() or "elements",
                "kind": r.get("kind") or "polygon",
                "xy": [],
            },
        )
        g["xy"].append((float(r["X"]), float(r["Y"])))
    # an element still being drawn (a polygon of 1-2 vertices, a line of 1) is left out until complete
    done = {eid: g for eid, g in groups.items() if len(g["xy"]) >= (3 if g["kind"] == "polygon" else 2)}
    return Elements(
        tuple(Element(eid, g["layer"], g["kind"], np.array(g["xy"])) for eid, g in done.items()),
        source="elements table",
    )


def sheet_settings() -> SheetSettings | None:
    """The PDF drawing sheet of the project's settings (None: switched off, or no drawing scale to draw at)."""
    s = project()["settings"]
    if not s.get("sheet", True) or not s.get("scale"):
        return None
    return SheetSettings(paper=str(s.get("paper") or "A3"), project=str(project()["name"]))


def run_rectify(f: dict, pdata: dict, extent, formats) -> dict:
    """Rectify the facade with the library; return {"report", "files": {name: bytes}, "notes"}.

    Control points: :func:`rectify.actions.image.rectify_photo`; lines or distances: the
    geometric solve of the facade's tables (:func:`rectify.actions.solve.geometric_solution`
    of :func:`rectify.app.geometric.geometric_inputs`) and
    :func:`rectify.actions.image.rectify_solution`."""
    geometric = f.get("mode", "points") != "points"
    kind = app_surfaces.rectified_kind(f)
    ps: PointSet | None = None
    notes: list[str] = []
    if geometric:
        pass
    elif kind in ("cylinder", "cone"):  # E, N, H without a wall plane (rectify.app.surfaces)
        ps = app_surfaces.developable_points(f["rows"], f.get("orientation", 1), f.get("raw_size"))
    else:
        ps, notes = sup.pointset_from_rows(f["rows"], f.get("orientation", 1), f.get("raw_size"), plane=f.get("plane"))
    out = folder(f["id"], "out")
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    kw = settings_kwargs(f)
    gsd = kw.pop("gsd_m")
    inputs = PhotoInputs(
        points=ps,
        camera=camera_of(f),
        image_size=tuple(f["raw_size"]),
        photo=pdata["photo"],
        image_info={"path": pdata["path"], "exif_orientation": f.get("orientation", 1), "points_frame": "display"},
    )
    raster = RasterSettings(gsd_m=gsd, extent=extent, formats=tuple(formats), sheet=sheet_settings())
    disp_rows: list[dict] | None
    if kind != "plane":  # the stepped or developed path (rectify.actions.surfaces; refuses lines and distances)
        report = app_surfaces.rectify_surface(f, inputs, out, raster, SolveSettings.from_values(**kw), _elements(f))
        disp_rows = [r for r in f["rows"] if sup.is_complete(r)] if kind == "stepped" else None
    elif geometric:
        settings, gsd_r = raster_solve_settings(raster, SolveSettings.from_values(**kw))
        sol, extra = geometric_solution(inputs, geometric_inputs(f), settings)
        report = rectify_solution(inputs, sol, out, raster, gsd_r, stem=f["id"], extra_report=extra)
        # the solved points (virtual control points of the lines, trilaterated marks), as displayed
        disp_rows = sup.rows_from_pointset(sol.points, f.get("orientation", 1), f.get("raw_size"), "raw")
    else:
        report = rectify_photo(inputs, out, raster, SolveSettings.from_values(**kw), stem=f["id"])
        disp_rows = [r for r in f["rows"] if sup.is_complete(r)]
    names = list(report["raster"]["files"])
    notes += write_dxf(f, report, out)
    names.append(f"{f['id']}.dxf")
    if disp_rows is not None:  # a development's points have no facade X, Y to list
        disp, _ = sup.pointset_from_rows(disp_rows, plane=None if geometric else f.get("plane"))
        write_points_csv(os.path.join(out, f"{f['id']}_points.csv"), disp)
        write_qgis_points(disp, os.path.join(out, f"{f['id']}.points"))
        names += [f"{f['id']}_points.csv", f"{f['id']}.points"]
    files = {n: Path(out, n).read_bytes() for n in dict.fromkeys(names) if Path(out, n).is_file()}
    preview = next((raster_preview(os.path.join(out, n)) for n in names if n.endswith((".jpg", ".png"))), None)
    return {"report": report, "files": files, "notes": notes, "preview": preview, "elements_sig": elements_sig(f)}


def _elements(f: dict):
    """The facade's complete elements for the library's products, None when there are none
    or the table does not make valid elements yet (the DXF then says why)."""
    try:
        els = elements_of(f)
    except RectifyError:
        return None
    return els if len(els) else None


def raster_preview(path: str) -> np.ndarray | None:
    """(h, w, 3) RGB or (h, w, 4) RGBA preview, at most 1400 px a side, of a raster just
    written; None when it cannot be read. Read as every image is, through the capped
    reader :func:`rectify.formats.photo.read_photo` (a raster above its cap gets no preview)."""
    try:
        photo = read_photo(path)
    except RectifyError:
        return None
    img = photo.image
    if photo.alpha is not None:
        img = np.dstack([cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img, photo.alpha])
    img = downsample(img, 1400)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(img, cv2.COLOR_BGRA2RGBA if img.shape[-1] == 4 else cv2.COLOR_BGR2RGB)


def write_dxf(f: dict, report: dict, out: str) -> list[str]:
    """Write ``<id>.dxf`` (underlay, points, frame and the facade's elements) into ``out``;
    return notes (elements left out when the table does not make valid elements yet)."""
    notes = []
    try:
        els = elements_of(f)
    except RectifyError as e:
        els = None
        notes.append(f"Elements left out of the DXF: {e}")
    shown = report_from_dict(report)
    write_facade_dxf(
        os.path.join(out, f"{f['id']}.dxf"),
        shown,
        grid_from_report(shown),
        underlay_from_report(shown, out),
        elements=els if els else None,
        facade=f["id"],
    )
    return notes


def elements_sig(f: dict) -> tuple:
    """What the DXF's elements depend on, comparable across reruns."""
    num = lambda v: None if v is None else float(v)  # noqa: E731
    return tuple(
        (str(r.get("element")), str(r.get("layer")), str(r.get("kind")), num(r.get("X")), num(r.get("Y")))
        for r in f.get("elements") or ()
    )


def refresh_dxf(f: dict, res: dict) -> None:
    """After the elements changed: the DXF download holds the current ones (no new resampling)."""
    sig = elements_sig(f)
    name = f"{f['id']}.dxf"
    if res.get("elements_sig") == sig or name not in res["files"]:
        return
    out = folder(f["id"], "out")
    res["dxf_notes"] = write_dxf(f, res["report"], out)
    res["files"][name] = Path(out, name).read_bytes()
    res["elements_sig"] = sig


def download_buttons(files: dict, fid: str, key: str) -> None:
    cols = st.columns(4)
    for i, (name, data) in enumerate(files.items()):
        ext = os.path.splitext(name)[1].lower()
        label = f"{download_label(name)} ({name})"
        cols[i % 4].download_button(
            label,
            data,
            file_name=name,
            mime=MIME.get(ext, "application/octet-stream"),
            key=f"dl_{key}_{fid}_{name}",
            on_click="ignore",
        )


def section_rectify(f: dict, pdata: dict, sol) -> None:
    st.subheader("5 · Rectify and download")
    section_surface(f)  # one plane, stepped, a cylinder or a cone (rectify.app.ui.surfaces)
    if sol is None and not app_surfaces.is_developable(f):  # a development solves its own points
        st.info(
            "Rectifying needs at least 4 control points with photo position and X, Y."
            if f.get("mode", "points") == "points"
            else "Rectifying needs a solved facade (section 4)."
        )
        return
    s = project()["settings"]
    c1, c2 = st.columns(2)
    ext_text = c1.text_input(
        "Extent x0, y0, x1, y1 (m, empty: automatic)",
        value=", ".join(f"{v:g}" for v in f["extent"]) if f.get("extent") else "",
        key=wkey(f"extent_{f['id']}"),
    )
    formats = c2.multiselect(
        "Raster formats", ["tif", "png", "jpg"], default=s.get("formats") or ["tif", "jpg"], key=wkey("formats")
    )
    s["formats"] = list(formats)
    extent = None
    if ext_text.strip():
        try:
            extent = tuple(float(v) for v in ext_text.replace(";", ",").split(","))
            if len(extent) != 4 or not (extent[2] > extent[0] and extent[3] > extent[1]):
                raise ValueError
            f["extent"] = list(extent)
        except ValueError:
            st.error("Extent: give four numbers x0, y0, x1, y1 with x1 > x0 and y1 > y0 (metres).")
            return
    else:
        f["extent"] = None
    if st.button("Rectify", type="primary", key="rectify_btn"):
        with st.spinner("Rectifying (one resampling of the photo) …"):
            t0 = time.perf_counter()
            with shown_errors("Rectify"):
                res = run_rectify(f, pdata, extent, formats or ["tif"])
                res.update(seconds=time.perf_counter() - t0, inputs=rectify_inputs(project(), f["id"]))
                ss["rectify_results"][f["id"]] = res
    res = ss["rectify_results"].get(f["id"])
    if not res:
        return
    r = res["report"]
    ras = r["raster"]
    st.success(
        f"Rectified in {res.get('seconds', 0):.1f} s: {ras['width']} × {ras['height']} px at "
        f"GSD {ras['gsd_m'] * 1e3:.2f} mm, extent X {ras['extent'][0]:.3f} … {ras['extent'][2]:.3f} m, "
        f"Y {ras['extent'][1]:.3f} … {ras['extent'][3]:.3f} m; verdict {verdict_words(f, r)}."
    )
    res_v = resolution_verdict(r)
    if res_v and not res_v["sufficient"]:
        st.warning(
            f"Resolution: {res_v['text']}: take the photo closer or with a longer lens, or draw at a smaller scale."
        )
    for n in res["notes"]:
        st.caption(n)
    surface_results(res)  # a stepped or developed facade's fit (rectify.app.ui.surfaces)
    with shown_errors("DXF"):
        refresh_dxf(f, res)
    for n in res.get("dxf_notes") or ():
        st.caption(n)
    st.markdown("**Downloads**")
    download_buttons(res["files"], f["id"], "out")
    if res.get("preview") is not None:
        preview_drawing(f, res)
    html_name = f"{f['id']}.report.html"
    if html_name in res["files"]:
        with st.expander("Report: residuals, distortion, GSD map", expanded=False):
            embed_html(res["files"][html_name].decode("utf-8"), 900)


def verdict_words(f: dict, report: dict) -> str:
    """ "PASS for geometry, resolution insufficient for 1:50 on 100 % of the facade ...", and no
    PASS for a geometric solve that nothing checks (rectify.app.geometric.honest_verdict)."""
    if f.get("mode", "points") != "points":
        honest = honest_verdict(report)
        if not honest["verified"]:
            return honest["text"]
    head = str(report.get("verdict") or "none").upper()
    res = resolution_verdict(report)
    return head if res is None else f"{head} for geometry, {res['text']}"


# ---------------------------------------------------------------------------- elements
def section_elements(f: dict) -> None:
    st.subheader("6 · Architectural elements")
    st.caption(
        "Polygons (or lines) in facade metres, one vertex per row; rows with the same element id form one "
        "element; click the rectified preview (section 5) to add vertices. They go into the GeoJSON and into the DXF "
        "drawing of section 5."
    )
    cols = ["element", "layer", "kind", "X", "Y"]
    ed = ss["rectify_editor"].setdefault(("el", f["id"]), {"ver": 0})
    ed.setdefault("base", [dict(r) for r in f["elements"]])
    df = pd.DataFrame(ed["base"], columns=cols).astype(
        {"element": "string", "layer": "string", "kind": "string", "X": "float64", "Y": "float64"}
    )
    edited = st.data_editor(
        df,
        key=wkey(f"elements_{f['id']}_{ed['ver']}"),
        num_rows="dynamic",
        hide_index=True,
        width="stretch",
        column_config={
            "kind": st.column_config.SelectboxColumn("kind", options=["polygon", "line"], default="polygon"),
            "X": st.column_config.NumberColumn("X (m)", format="%.3f"),
            "Y": st.column_config.NumberColumn("Y (m)", format="%.3f"),
        },
    )
    recs = []
    for rec in edited.to_dict("records"):
        clean = {
            k: (None if (v is None or (isinstance(v, float) and np.isnan(v)) or v is pd.NA) else v)
            for k, v in rec.items()
        }
        if any(clean[k] is not None for k in cols):
            recs.append(clean)
    f["elements"] = recs
    if not recs:
        return
    with shown_errors("Elements"):
        els = elements_of(f)
        st.caption(f"{len(els)} element(s) on layer(s) {', '.join(els.layers) or '—'}.")
        st.download_button(
            "Elements GeoJSON",
            geojson_text(els, name=f["id"]).encode("utf-8"),
            f"{f['id']}_elements.geojson",
            "application/geo+json",
            key=f"dl_geojson_{f['id']}",
            on_click="ignore",
        )


# ---------------------------------------------------------------------------- project, batch, model
def project_heading():
    """Section 7's title and the container of its table of facades, which the marking fragment
    fills (:func:`facades_table`): a click in the loupe changes a facade's points count."""
    st.subheader("7 · Project: all facades, batch and 3D model")
    return st.container()


def facades_table() -> None:
    """The project's facades: photo, points with photo position and X, Y, camera, rectified."""
    ss["rectify_facades_shown"] = rows = facades_rows()
    static_table(rows, {})


def facades_shown() -> bool:
    """Whether the table of facades that this run drew (if any) shows them as they are: a whole
    run draws it with sections 2-4, before section 5 may rectify a facade (the page is then run
    again). The run's start forgets what the last run drew (:func:`facades_forget`)."""
    shown = ss.get("rectify_facades_shown")
    return shown is None or shown == facades_rows()


def facades_forget() -> None:
    """At the start of a whole run: no table of facades drawn by this run yet."""
    ss.pop("rectify_facades_shown", None)


def facades_rows() -> list[dict]:
    """One row per facade of the project: id, photo, points marked with X, Y, camera, rectified."""
    return [
        {
            "facade": fid,
            "photo": f.get("photo_name") or "—",
            "points": sum(sup.is_complete(r) for r in f["rows"]),
            "camera": f["camera"].get("preset") or f["camera"].get("file_name") or "none",
            "rectified": "yes" if fid in ss["rectify_results"] else "no",
        }
        for fid, f in project()["facades"].items()
    ]


def section_project(app_dir: Path) -> None:
    """Section 7 under its table of facades; ``app_dir`` is the folder of app.py (see
    :func:`model_viewer_js`)."""
    p = project()
    p["building_toml"] = st.text_area(
        "[building] table for the 3D model (TOML, optional)",
        value=p.get("building_toml", ""),
        height=140,
        key=wkey("building_toml"),
        placeholder="footprint = [[0, 0], [12, 0], [12, 6], [0, 6]]   # (E, N) m, "
        'counter-clockwise\nheight = 8.0\n\n[[building.wall]]\nfacade = "south"\nedge = [0, 1]',
    )
    if importlib.util.find_spec("rectify.batch.runner") is None:
        st.info("This version of rectify has no batch module: rectify the facades one by one above.")
        return
    if st.button("Run batch (and 3D model)", key="batch_btn"):
        with st.spinner("Running every facade …"), shown_errors("Batch"):
            ss["rectify_batch"] = run_batch(p)
    res = ss.get("rectify_batch")
    if res:
        st.dataframe(pd.DataFrame(res["rows"]), hide_index=True, width="stretch")
        model = res["model"]
        if model.get("status") == "failed":
            st.error(f"3D model: {model.get('error')}")
        elif model.get("note"):
            st.caption(f"3D model: {model['note']}")
        download_buttons(res["files"], "project", "batch")
        show_model(res["files"], app_dir)


def run_batch(p: dict) -> dict:
    """Write the project (zip layout) to a folder and run rectify.batch.runner on it; the
    folder is removed once the files to offer are read (they are kept in memory)."""
    root = tempfile.mkdtemp(prefix="batch-", dir=ss["rectify_workdir"])
    try:
        return _batch_in(p, root)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def _batch_in(p: dict, root: str) -> dict:
    data = project_zip_bytes(p)
    safe_extract(data, root, max_bytes=ss["rectify_workspace"].budget_left())
    run = run_project(load_project(Path(root, "project.toml")), os.path.join(root, "out"), jobs=1)
    rows = [
        {"facade": r.id, "status": r.status, "verdict": (r.report or {}).get("verdict", "—"), "error": r.error or ""}
        for r in run.results
    ]
    files = {}
    out = Path(run.out_dir)
    sheets = ["project.sheets.pdf"] + [f"{r.id}/{r.id}.pdf" for r in run.results]  # the cover, each facade's
    for rel in ["project.report.html", "project.report.json"] + sheets + list(run.model.get("files", [])):
        if (out / rel).is_file():  # the file's own name (model.glb), its path only when two share it
            name = os.path.basename(rel) if os.path.basename(rel) not in files else rel.replace("/", "_")
            files[name] = (out / rel).read_bytes()
    model_files = [rel for rel in run.model.get("files", []) if (out / rel).is_file()]
    if model_files:  # OBJ and DAE need their textures beside them: one archive
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for rel in model_files:
                z.write(out / rel, rel)
        files["model.zip"] = buf.getvalue()
    return {"rows": rows, "model": run.model, "files": files}


def embed_html(page: str, height: int) -> None:
    """A whole HTML page (our own report / viewer, never user HTML) in an iframe."""
    if hasattr(st, "iframe"):
        st.iframe(page, height=height)
    else:  # Streamlit < 1.52
        st.components.v1.html(page, height=height, scrolling=True)


def model_viewer_js(app_dir: Path) -> str | None:
    """A local copy of <model-viewer> (npm @google/model-viewer, dist/model-viewer.min.js,
    self-contained with three.js): $RECTIFY_MODEL_VIEWER_JS, rectify/data/, or an npm
    install beside app.py (in ``app_dir``). None when there is none (no CDN is reachable
    offline)."""
    here = Path(app_dir)
    for cand in (
        os.environ.get("RECTIFY_MODEL_VIEWER_JS"),
        here / "rectify" / "data" / "model-viewer.min.js",
        here / "node_modules" / "@google" / "model-viewer" / "dist" / "model-viewer.min.js",
    ):
        if cand and os.path.isfile(cand):
            return str(cand)
    return None


def show_model(files: dict, app_dir: Path) -> None:
    """The GLB in <model-viewer> when its script is available locally, else its preview."""
    glb = next((n for n in files if n.endswith(".glb")), None)
    if glb is None:
        return
    js = model_viewer_js(app_dir)
    if js and len(files[glb]) < 30e6:
        src = "data:model/gltf-binary;base64," + base64.b64encode(files[glb]).decode()
        script = Path(js).read_text(encoding="utf-8")
        embed_html(
            f'<html><body style="margin:0"><script type="module">{script}</script><model-viewer '
            f'src="{html.escape(src)}" camera-controls auto-rotate style="width:100%;height:480px">'
            "</model-viewer></body></html>",
            500,
        )
        return
    preview = next((n for n in files if n.endswith(".png") and "preview" in n), None)
    if preview:
        st.image(io.BytesIO(files[preview]), caption="3D model (preview image)")
    st.caption(
        "The interactive 3D viewer (<model-viewer>) is not installed here: download the GLB and open it in a "
        "glTF viewer or Blender."
    )
