"""rectify in the browser: ``streamlit run app.py``.

A thin layer over the library (docs/ARCHITECTURE.md): it keeps the facades of a project in the
session, shows them, and calls one library function per action. This script only lays
out the page; its sections are renderers in the rectify package:

- :mod:`rectify.app.ui.session` -- the session state and the helpers every section uses;
- :mod:`rectify.app.ui.sidebar` -- facades, drawing scale, save / load;
- :mod:`rectify.app.ui.pages` -- 1 photo and camera, 3 points, 4 quality;
- :mod:`rectify.app.ui.live` -- 2-4 as one fragment: a click reruns what it changes, and only that;
- :mod:`rectify.app.ui.marking` -- 2 overview, loupe, quality strip, next point, point form;
- :mod:`rectify.app.ui.modes` -- the mode switch: control points, lines + known length, tape distances;
- :mod:`rectify.app.ui.block` -- more photos of the facade, marked and adjusted as one block;
- :mod:`rectify.app.ui.outputs` -- 5 rectify and download, 6 elements, 7 project, batch, 3D model;
  in 5, :mod:`rectify.app.ui.surfaces` (one plane, stepped, cylinder or cone) and
  :mod:`rectify.app.ui.preview` (elements and stepped parts drawn on the rectified preview);
- :mod:`rectify.app.ui.epochs` -- epochs: a later photo on an earlier plan, compared and reviewed.

The mapping of clicks to photo pixels, the loupe and the points table are plain
functions in :mod:`rectify.app.state`, the project archive is :mod:`rectify.app.project_zip`
(both unit tested); the maths and the file formats are the library's.

Session state (never lost on a rerun): ``rectify_project`` holds the project (facades
with photo bytes, camera choice, points rows in the DISPLAY frame, elements, loupe);
everything else in the session is derived from it and rebuilt when missing.
"""

from __future__ import annotations

from pathlib import Path

try:  # the optional [app] extra: without it, one line naming it instead of a traceback
    import streamlit as st
    import streamlit_image_coordinates  # noqa: F401  (the click component of rectify.app.ui.pages)
except ImportError as err:
    raise SystemExit(f"rectify's app needs {err.name}, which is not installed: pip install 'rectify[app]'") from None

from rectify.app.ui.block import section_block
from rectify.app.ui.epochs import section_epochs
from rectify.app.ui.live import live_sections, whole_run_done
from rectify.app.ui.marking import live_of
from rectify.app.ui.modes import section_mode
from rectify.app.ui.outputs import (
    facades_forget,
    facades_shown,
    project_heading,
    section_elements,
    section_project,
    section_rectify,
)
from rectify.app.ui.pages import point_tools, section_photo
from rectify.app.ui.session import (
    access_granted,
    facade,
    init_state,
    keep_owner_cookie,
    photo_data,
    project,
    record_edits,
    ss,
)
from rectify.app.ui.sidebar import sidebar, undo_buttons

SAMPLES = Path(__file__).with_name("samples")  # the synthetic sample facade


# ---------------------------------------------------------------------------- page
def main() -> None:
    st.set_page_config(page_title="rectify – facade photo-planes", page_icon="📐", layout="wide")
    if not access_granted():
        return
    init_state()
    undo_box = sidebar(samples=SAMPLES)
    f = facade()
    st.title("rectify · metric facade photo-planes")
    st.caption(
        f"Facade **{f['id']}** of project **{project()['name']}** — photo → 4+ measured points → "
        "residuals and verdict → rectified GeoTIFF, DXF and report."
    )
    for kind, text in ss["rectify_msgs"]:
        getattr(st, kind)(text)
    ss["rectify_msgs"] = []
    section_photo(f)
    section_mode(f)
    # drawn in page order, filled in data order: the fragment of sections 2-4 also fills section
    # 4 (below the points' tools) and section 7's table of facades (its points counts)
    live_box, tools_box, quality_box, later_box, facades_head = (st.container() for _ in range(5))
    with facades_head:
        facades_box = project_heading()
    facades_forget()
    ss["rectify_whole_run"] = True
    with live_box:  # 2-4: a click there reruns them alone (rectify.app.ui.live)
        live_sections(f["id"], quality_box, facades_box)
    ss["rectify_whole_run"] = False
    with tools_box:
        point_tools(f)  # import, export, rectangle: a click does not change them
    with later_box:
        sections_5_to_epochs(f)
    section_project(app_dir=Path(__file__).resolve().parent)
    record_edits()  # the undo history and the autosave
    whole_run_done(f)
    keep_owner_cookie()
    undo_buttons(undo_box)
    if not facades_shown():  # section 5 rectified a facade after section 7's table was drawn
        st.rerun()


def sections_5_to_epochs(f: dict) -> None:
    """The block of photos, 5 rectify and download, 6 elements, the epochs."""
    try:
        pdata = photo_data(f)
    except Exception:  # a photo that cannot be read: said in section 2 already
        pdata = None
    sol = live_of(f)[0]
    section_block(f, pdata)  # more photos of the facade, adjusted as one block (rectify.app.ui.block)
    # drawn in page order, filled in data order: the elements table's edits count first
    rectify_box, elements_box = st.container(), st.container()
    with elements_box:
        section_elements(f)
    if pdata is not None:
        with rectify_box:
            section_rectify(f, pdata, sol)
    section_epochs(f)  # Epochs: compare with an earlier plan (rectify.app.ui.epochs)


main()
