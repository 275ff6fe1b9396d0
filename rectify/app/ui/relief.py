"""The app's relief section: the relief allowance map of the live solve.

:func:`relief_view` (plain, testable) turns the live report's ``relief`` section
(:func:`rectify.spatial.relief.relief_section`) into what is shown: the summary sentence, the
allowance picture of :func:`rectify.writers.report_relief.allowance_image` (BGR, facade up)
when the pose and a tolerance are known, and the element depth checks;
:func:`section_relief` draws it. Without a calibrated camera the pose is unknown and the
section says so instead of drawing a map.
"""

from __future__ import annotations

import streamlit as st

from rectify.spatial.relief import NO_POSE_NOTE
from rectify.writers.report_relief import allowance_image

__all__ = ["relief_view", "section_relief"]


def relief_view(report: dict | None) -> dict:
    """{"known": bool, "text": str, "image": BGR uint8 array or None, "caption": str,
    "failed": [element ids]} of the report's ``relief`` section (None: nothing to show)."""
    section = (report or {}).get("relief")
    if not section or not section.get("pose_known"):
        note = (section or {}).get("note", NO_POSE_NOTE)
        return {"known": False, "text": "Pose unknown: " + note, "image": None, "caption": "", "failed": []}
    image, caption = None, ""
    if section.get("tolerance_m"):
        image, s = allowance_image(section)
        x0, y0, x1, y1 = section["extent_m"]
        caption = (
            f"Largest relief within the tolerance of {1000 * section['tolerance_m']:.0f} mm over "
            f"X {x0:.1f}..{x1:.1f} m, Y {y0:.1f}..{y1:.1f} m ({1000 * s:.0f} mm per pixel): red 1 cm or "
            f"less, green 1 m or more; camera foot point X = {section['foot_point_m'][0]:.2f} m, "
            f"Y = {section['foot_point_m'][1]:.2f} m, {section['distance_m']:.2f} m from the plane"
        )
    return {
        "known": True,
        "text": section["sentence"][:1].upper() + section["sentence"][1:] + ".",
        "image": image,
        "caption": caption,
        "failed": list(section.get("elements_failed") or []),
    }


def section_relief(report: dict | None) -> None:
    """The relief allowance of the live solve (nothing before there is a solve), made only
    while its expander is open: every click changes the solve, and the map is rarely looked at."""
    if report is None:
        return
    box = st.expander(
        "Relief allowance (how far off the plane stays within tolerance)", key="relief_open", on_change="rerun"
    )
    if not box.open:
        return
    view = relief_view(report)
    with box:
        if not view["known"]:
            st.info(view["text"])
            return
        st.write(view["text"])
        if view["image"] is not None:
            st.image(view["image"], channels="BGR", caption=view["caption"])
        if view["failed"]:
            st.warning("Elements out of tolerance by their depth: " + ", ".join(view["failed"]))
