"""The app's sidebar: the project's facades, the drawing scale, save and load.

Saving and loading are :func:`rectify.app.project_zip.project_zip_bytes` and
:func:`rectify.app.project_zip.load_project_zip`; loading replaces the whole session.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import streamlit as st

from rectify.app import state as sup
from rectify.app.project_zip import load_project_zip, project_zip_bytes
from rectify.app.session import OVERVIEW_PX, message, new_upload, project, shown_errors, ss
from rectify.errors import RectifyError


def switch_to(fid: str) -> None:
    """Make ``fid`` the current facade (the selectbox takes it on the rerun)."""
    project()["current"] = ss["rectify_switch_to"] = fid
    for k in ("pt_id", "pt_X", "pt_Y", "pt_role"):
        ss.pop(k, None)
    st.rerun()


def sidebar(samples: Path) -> None:
    """The sidebar; ``samples`` is the folder of the synthetic sample (samples/ beside app.py)."""
    p = project()
    if "rectify_switch_to" in ss:
        ss["facade_select"] = ss.pop("rectify_switch_to")
    with st.sidebar:
        st.header("Project")
        p["name"] = st.text_input("Project name", value=p["name"], key="project_name")
        ids = list(p["facades"])
        if ss.get("facade_select") not in ids:
            ss["facade_select"] = p["current"] if p["current"] in ids else ids[0]
        cur = st.selectbox("Facade", ids, key="facade_select")
        if cur != p["current"]:
            switch_to(cur)
        with st.form("new_facade", clear_on_submit=True):
            new = st.text_input("New facade id", placeholder="e.g. south")
            if st.form_submit_button("Add facade"):
                try:
                    fid = sup.check_id(new)
                    if fid.lower() in {i.lower() for i in p["facades"]}:
                        raise RectifyError(f"facade id {fid!r} is already used")
                    p["facades"][fid] = sup.new_facade(fid)
                    switch_to(fid)
                except RectifyError as e:
                    st.error(str(e))
        if len(p["facades"]) > 1 and st.button(f"Remove facade {p['current']}", key="remove_facade"):
            p["facades"].pop(p["current"])
            switch_to(next(iter(p["facades"])))

        sample = Path(samples)
        if (sample / "facade.jpg").is_file() and st.button("Try the synthetic sample facade", key="load_sample",
                                                           help="samples/: photo, camera and 14 surveyed points"):
            fid = next(i for i in ("sample", *(f"sample{k}" for k in range(2, 99))) if i not in p["facades"])
            with shown_errors("Sample"):
                p["facades"][fid] = sup.facade_from_files(fid, sample / "facade.jpg", sample / "facade_points.csv",
                                                          sample / "camera.json")
                switch_to(fid)

        st.header("Drawing scale")
        s = p["settings"]
        s["scale"] = st.text_input("Scale 1:N", value=s.get("scale") or "", key="scale") or None
        s["graphical_error_mm"] = st.number_input("Graphical error (mm on paper)", 0.05, 0.5,
                                                  float(s.get("graphical_error_mm") or 0.2), 0.05, key="egr_mm")
        s["tolerance"] = st.text_input("Tolerance rule", value=s.get("tolerance") or "egr", key="tolerance",
                                       help="egr, 2.5gsd, 12mm or metres")
        gsd_mm = st.number_input("Output GSD (mm, 0 = design GSD)", 0.0, 1000.0,
                                 float((s.get("gsd_m") or 0) * 1e3), 0.5, key="gsd_mm")
        s["gsd_m"] = gsd_mm / 1e3 if gsd_mm > 0 else None
        ss.setdefault("overview_width", OVERVIEW_PX)
        st.number_input("Overview width on screen (px)", 300, 1600, step=20, key="overview_width")

        st.header("Save / load")
        with shown_errors("Save"):
            st.download_button("Save project (.zip)", project_zip_bytes(p),
                               f"{sup.safe_file_name(p['name'], 'project')}.zip", "application/zip", key="save_zip",
                               on_click="ignore")
        up = st.file_uploader("Load project (.zip)", type=["zip"], key="load_zip")
        if new_upload("project_zip", up):
            dest = tempfile.mkdtemp(prefix="load-", dir=ss["rectify_workdir"])
            try:
                loaded, notes = load_project_zip(up.getvalue(), dest)
            except RectifyError as e:
                st.error(f"Load project: {e}")
            else:
                if not loaded["facades"]:
                    st.error("Load project: the archive holds no facade")
                else:
                    # widgets must show the loaded values, not their own state
                    for k in [k for k in ss if not str(k).startswith("rectify_") and k != "load_zip"]:
                        del ss[k]
                    ss["rectify_project"] = loaded
                    for k in ("rectify_cache", "rectify_results", "rectify_editor"):
                        ss[k] = {}
                    ss["rectify_switch_to"] = loaded["current"]
                    for n in notes:
                        message("warning", n)
                    message("success", f"Loaded project {loaded['name']} ({len(loaded['facades'])} facades).")
                    st.rerun()
