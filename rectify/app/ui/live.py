"""Sections 2-4 of the app's page as one fragment: what a click changes is redrawn, and only that.

A click on the overview or in the loupe, a point saved with the form, an edit of the points
table or a nudge changes the points; the points change the overview's marks, the loupe, the
quality strip, the points table, the verdict and the residuals table, the relief map. All of
these are drawn by :func:`live_sections`, an ``st.fragment``: such an interaction reruns the
fragment alone (the photo section, the outputs and the sidebar are not rebuilt), and the
fragment handles the click *before* it draws anything, so one run per click shows its
result everywhere. What the rest of the page shows of the points -- whether the facade is
solved (section 5), whether undo and redo are possible (sidebar) -- is compared with what the
last whole run showed (:func:`outside_state`): when it changed, the whole page is run again.
"""

from __future__ import annotations

import streamlit as st

from rectify.app.ui.marking import advance_loupe, live_of, section_marking, take_clicks
from rectify.app.ui.modes import section_geometric, section_geometric_quality
from rectify.app.ui.outputs import facades_table
from rectify.app.ui.pages import section_points, section_quality
from rectify.app.ui.relief import section_relief
from rectify.app.ui.session import photo_data, project, record_edits, shown_errors, ss
from rectify.app.ui.targets import section_targets


def outside_state(f: dict, sol) -> tuple:
    """What the page outside :func:`live_sections` shows that the points can change."""
    h = ss["rectify_history"]
    return (f["id"], f.get("mode", "points"), sol is None, h.can_undo, h.can_redo, f["id"] in ss["rectify_results"])


def whole_run_done(f: dict) -> None:
    """End of a whole run: what the page outside the fragment shows now (after record_edits)."""
    ss["rectify_outside"] = outside_state(f, live_of(f)[0])


@st.fragment
def live_sections(fid: str, quality_box, facades_box) -> None:
    """Sections 2 (marking), 3 (points) and 4 (quality) of facade ``fid``; section 4 into
    ``quality_box``, a container of the page (the points' tools come between, drawn by the
    whole run only: a click does not change them), and section 7's table of facades into
    ``facades_box``."""
    alone = not ss.get("rectify_whole_run")  # a rerun of this fragment only

    f = project()["facades"].get(fid)
    if f is None:
        return
    pdata = None
    with shown_errors("Photo"):
        pdata = photo_data(f)
    if pdata is not None:
        take_clicks(f, pdata)
    if alone:  # the messages of this run's callbacks and clicks (a whole run shows them at the top)
        for kind, text in ss["rectify_msgs"]:
            getattr(st, kind)(text)
    mode = f.get("mode", "points")
    # drawn in page order, filled in data order: the table's edits count before the solve
    mark_box, points_box = st.container(), st.container()
    with points_box:
        section_points(f)
        if mode != "points":
            section_geometric(f)
    sol, report, notes, vectors, quality_error = live_of(f)
    with mark_box:
        if pdata is None:
            st.info("Upload the photo of the facade (section 1) to mark points on it.")
        else:
            advance_loupe(f, sol, pdata["size"])
            section_marking(f, pdata, report, vectors)
            section_targets(f, pdata)  # "Measure all targets" and its review (rectify.app.ui.targets)
    with quality_box:
        section_4(f, mode, sol, report, notes, quality_error)
    with facades_box:
        facades_table()  # its points counts
    if not alone:
        return
    record_edits()  # the undo history and the autosave, as the whole run does at its end
    if outside_state(f, sol) != ss.get("rectify_outside"):
        st.rerun(scope="app")  # the messages stay for the whole run to show
    ss["rectify_msgs"] = []


def section_4(f: dict, mode: str, sol, report, notes, quality_error) -> None:
    """Quality: the verdict and residuals (or the geometric solve's), the relief map."""
    if quality_error:
        st.subheader("4 · Quality")
        st.error(f"Quality: {quality_error}")
    elif mode != "points" and report is None:
        section_geometric_quality(f, report, notes)
    else:
        section_quality(f, sol, report, notes)
        section_relief(report)  # the relief allowance map (rectify.app.ui.relief)
        if mode != "points":
            section_geometric_quality(f, report, notes)
