"""The app's sidebar: the project's facades, the drawing scale and specification, save and load.

Saving and loading are :func:`rectify.app.project_zip.project_zip_bytes` and
:func:`rectify.app.project_zip.load_project_zip`; loading replaces the project, and every
widget is drawn anew from it (:func:`rectify.app.ui.session.wkey`). Undo / redo and the
autosaves offered after a reload are :mod:`rectify.app.history`'s.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import streamlit as st

from rectify.app import state as sup
from rectify.app.autosave import describe, has_content
from rectify.app.project_zip import load_project_zip, project_zip_bytes
from rectify.app.ui.session import (
    OVERVIEW_PX,
    PREVIEW_PX,
    autosaves,
    clean_text,
    message,
    new_upload,
    project,
    redo,
    replaced,
    save_box,
    saved_as,
    shown_errors,
    ss,
    undo,
    wkey,
)
from rectify.errors import RectifyError
from rectify.paper import PAPER_SIZES_MM


def switch_to(fid: str) -> None:
    """Make ``fid`` the current facade (the facade selectbox is drawn anew with it)."""
    project()["current"] = fid
    ss.pop("rectify_form", None)
    ss["rectify_gen"] = ss.get("rectify_gen", 0) + 1
    st.rerun()


def sidebar(samples: Path):
    """The sidebar; ``samples`` is the folder of the synthetic sample (samples/ beside app.py).
    Returns the container at its top that :func:`undo_buttons` fills at the end of the run."""
    p = project()
    with st.sidebar:
        top = st.container()
        offer_autosaves()
        st.header("Project")
        p["name"] = st.text_input("Project name", value=p["name"], key=wkey("project_name"))
        facades_box(p)
        sample = Path(samples)
        if (sample / "facade.jpg").is_file() and st.button(
            "Try the synthetic sample facade", key="load_sample", help="samples/: photo, camera and 14 surveyed points"
        ):
            fid = next(i for i in ("sample", *(f"sample{k}" for k in range(2, 99))) if i not in p["facades"])
            with shown_errors("Sample"):
                p["facades"][fid] = sup.facade_from_files(
                    fid, sample / "facade.jpg", sample / "facade_points.csv", sample / "camera.json"
                )
                switch_to(fid)
        scale_box(p["settings"])
        save_load(p)
    return top


def undo_buttons(box) -> None:
    """Undo / redo, drawn after the run recorded its edits (so an edit made in this run can be undone now)."""
    h = ss["rectify_history"]
    # one above the other: side by side, the shortcut shown in each cuts its label
    box.button(
        "↶ Undo",
        key="undo_btn",
        on_click=undo,
        disabled=not h.can_undo,
        width="stretch",
        shortcut="Alt+Z",
        help="Undo the last edit of points, lines, elements or settings (100 steps)",
    )
    box.button("↷ Redo", key="redo_btn", on_click=redo, disabled=not h.can_redo, width="stretch", shortcut="Alt+Y")


def facades_box(p: dict) -> None:
    ids = list(p["facades"])
    cur = st.selectbox(
        "Facade", ids, index=ids.index(p["current"]) if p["current"] in ids else 0, key=wkey("facade_select")
    )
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


def scale_box(s: dict) -> None:
    """The drawing scale and tolerance: widgets drawn from the project's settings, their
    values written back into it (keys with the load generation: rectify.app.ui.session.wkey)."""
    st.header("Drawing scale")
    s["scale"] = st.text_input("Scale 1:N", value=s.get("scale") or "", key=wkey("scale")) or None
    s["graphical_error_mm"] = st.number_input(
        "Graphical error (mm on paper)", 0.05, 0.5, float(s.get("graphical_error_mm") or 0.2), 0.05, key=wkey("egr_mm")
    )
    s["tolerance"] = st.text_input(
        "Tolerance rule", value=s.get("tolerance") or "egr", key=wkey("tolerance"), help="egr, 2.5gsd, 12mm or metres"
    )
    spec_box(s)
    gsd_mm = st.number_input(
        "Output GSD (mm, 0 = design GSD)", 0.0, 1000.0, float((s.get("gsd_m") or 0) * 1e3), 0.5, key=wkey("gsd_mm")
    )
    s["gsd_m"] = gsd_mm / 1e3 if gsd_mm > 0 else None
    a, b = st.columns([3, 2])  # the checkbox's label needs the wider half of a 1366 px sidebar
    s["sheet"] = a.checkbox("PDF drawing sheet", value=bool(s.get("sheet", True)), key=wkey("sheet"))
    papers: list[str] = [str(k) for k in PAPER_SIZES_MM]
    paper = str(s.get("paper")) if s.get("paper") in papers else "A3"
    s["paper"] = b.selectbox("Paper", papers, index=papers.index(paper), key=wkey("paper"), disabled=not s["sheet"])
    ss.setdefault("overview_width", OVERVIEW_PX)
    st.number_input("Overview width on screen (px)", 300, 1600, step=20, key="overview_width")
    ss.setdefault("preview_width", PREVIEW_PX)
    st.number_input("Rectified preview width on screen (px)", 300, 2400, step=20, key="preview_width")


def spec_box(s: dict) -> None:
    """The survey specification the verdict is judged by: a preset, or a custom length and statistic."""
    pick, custom = sup.spec_option(s.get("spec"))
    options = list(sup.SPEC_OPTIONS)
    pick = st.selectbox(
        "Specification",
        options,
        index=options.index(pick),
        format_func=sup.spec_option_label,
        key=wkey("spec"),
        help="What the verdict compares: egr, every point within the tolerance rule; an Eckstein stage "
        "(each check point's |v|, at the stage's scale); a DIN 18710-1 class (sigma per coordinate); "
        "named specifications need at least 3 check points.",
    )
    if pick == "custom":
        custom = st.text_input(
            "Custom specification",
            value=custom,
            key=wkey("spec_custom"),
            help="custom:LENGTH:STATISTIC, e.g. custom:15mm:rmse; statistics max, rmse, sigma (per "
            "coordinate), circ95 (95 % circular)",
        )
        s["spec"] = custom.strip() or "egr"
    else:
        s["spec"] = pick


def save_load(p: dict) -> None:
    st.header("Save / load")
    box = save_box()
    st.download_button(
        "Save project (.zip)",
        lambda: project_zip_bytes(box["project"]),  # made at the click: what the screen shows then
        f"{sup.safe_file_name(p['name'], 'project')}.zip",
        "application/zip",
        key="save_zip",
        on_click="ignore",
    )
    up = st.file_uploader("Load project (.zip)", type=["zip"], key=wkey("load_zip"))
    if up is not None and new_upload("project_zip", up):
        with shown_errors("Load project"):
            take_project(up.getvalue(), up.name)


def take_project(data: bytes, name: str, signature=None) -> None:
    """Replace the session's project by the archive ``data`` (nothing changes when it cannot be
    read). ``signature``: the autosave it came from, which later autosaves then continue; an
    archive from elsewhere is a copy, autosaved beside any newer work of the same project.
    What the archive unpacks is removed once it is read (the project holds its bytes)."""
    dest = tempfile.mkdtemp(prefix="load-", dir=ss["rectify_workdir"])
    try:
        loaded, notes = load_project_zip(data, dest, max_bytes=ss["rectify_workspace"].budget_left())
    except RectifyError as e:
        st.error(f"Load project {name}: {clean_text(e)}; the open project is unchanged.")
        return
    finally:
        shutil.rmtree(dest, ignore_errors=True)
    if not loaded["facades"]:
        st.error(f"Load project {name}: the archive holds no facade; the open project is unchanged.")
        return
    ss["rectify_project"] = loaded
    ss["rectify_cache"] = {}
    replaced()
    ss["rectify_history"].reset(loaded)
    if signature is not None:
        saved_as(signature, loaded)
    else:
        ss["rectify_autosave_sig"] = ss["rectify_saved_snap"] = None
    for n in notes:
        message("warning", n)
    k = len(loaded["facades"])
    message("success", f"Loaded project {loaded['name']} ({k} facade{'s' if k != 1 else ''}).")
    st.rerun()


def offer_autosaves() -> None:
    """After a reload (a new session with nothing in it yet): this browser's autosaved
    projects, all of them, to take back."""
    p = project()
    if has_content(p) or ss.get("rectify_autosave_seen"):
        return
    saves = autosaves().list(exclude_uid=p.get("uid"))
    if not saves:
        return
    with st.container(border=True):
        st.markdown("**Your autosaved projects** (kept on this server for this browser only)")
        for a in saves:
            if st.button(f"Restore {describe(a)}", key=f"restore_{a['uid']}", width="stretch"):
                ss["rectify_autosave_seen"] = True
                with shown_errors("Restore"):
                    take_project(a["path"].read_bytes(), a["name"], signature=a["signature"])
        if st.button("Start a new project", key="autosave_dismiss", width="stretch"):
            ss["rectify_autosave_seen"] = True
            st.rerun()
