"""The "Orthophoto" section of a true orthophoto's HTML report: the facade frame, the share
with data, the depth off the plane, the photo's pose and the notes.

:func:`ortho_html` returns an ``(anchor, title, html)`` tuple for
:func:`rectify.writers.report_html.write_report_html`'s ``extra_sections``, from the report
:func:`rectify.report.ortho_report` makes.
"""

from __future__ import annotations

import html

__all__ = ["ortho_html"]


def ortho_html(report: dict) -> tuple[str, str, str]:
    """(anchor, nav title, ``<section id="ortho">`` html) of ``report`` (an ortho report)."""
    pl, cov = report["plane"], report["coverage"]
    fmt = lambda v: ", ".join(f"{x:.4f}" for x in v)  # noqa: E731
    rows = [
        ("source", report["source"]["mesh"] or report["source"]["cloud"]),
        ("plane origin (E, N, H)", fmt(pl["origin"])),
        ("X axis", fmt(pl["x_axis"])),
        ("Y axis", fmt(pl["y_axis"])),
        ("normal", fmt(pl["normal"])),
        ("with data", f"{100 * cov['valid_fraction']:.1f} %"),
    ]
    if report["depth_range_m"]:
        rows.append(("depth off the plane", "{:+.3f} .. {:+.3f} m".format(*report["depth_range_m"])))
    res = report.get("resection")
    if res:
        rows.append(
            (
                "photo pose",
                f"resection on {res['n_control']} points, camera "
                f"{res['pose']['distance_to_plane_m']:.2f} m from the plane",
            )
        )
    rows += [("note", n) for n in report["notes"]]
    body = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows)
    return "ortho", "Orthophoto", f'<section id="ortho"><h2>True orthophoto</h2><table>{body}</table></section>'
