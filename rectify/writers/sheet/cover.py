"""The cover sheet of a survey project's drawing sheets (PDF), from the project report.

``rectify batch`` writes one sheet per facade (:mod:`rectify.writers.sheet.pdf`,
``<id>/<id>.pdf``) and this cover ``project.sheets.pdf``: the project, the drawing scale,
and one row per facade with its verdict, accuracy, GSD and the file of its sheet.
Same paper conventions and fonts as the facade sheets (paper mm, Vera embedded).
"""

from __future__ import annotations

import contextlib
import io
import os
import re

from reportlab.pdfgen.canvas import Canvas

from rectify import __version__
from rectify.atomic import write_bytes_atomic
from rectify.paper import oriented, parse_paper
from rectify.writers.sheet import draw as d
from rectify.writers.sheet.layout import Box, sheet_frame

COLUMNS = (
    ("facade", 34.0, "left"),
    ("status", 20.0, "left"),
    ("verdict", 18.0, "left"),
    ("control", 16.0, "right"),
    ("RMSE c. mm", 20.0, "right"),
    ("check", 14.0, "right"),
    ("RMSE ch. mm", 21.0, "right"),
    ("tolerance mm", 22.0, "right"),
    ("GSD mm", 16.0, "right"),
    ("meets design GSD", 28.0, "right"),
    ("sheet", 60.0, "left"),
)
ROW_MM = 5.0


def _mm(v) -> str:
    return "" if v is None else f"{v * 1000:.1f}"


def _row(f: dict) -> list[str]:
    share = f.get("share_meeting_design")
    sheet = next((p for p in f.get("files") or () if p.endswith(".pdf")), "")
    status = "FAILED" if f.get("status") == "failed" else "done"  # "ok" and "skipped" alike
    return [
        str(f.get("id", "")),
        status,
        str(f.get("verdict") or "-").upper(),
        "" if f.get("n_control") is None else str(f["n_control"]),
        _mm(f.get("rmse_control_m")),
        "" if f.get("n_check") is None else str(f["n_check"]),
        _mm(f.get("rmse_check_m")),
        _mm(f.get("tolerance_m")),
        _mm(f.get("gsd_m")),
        "" if share is None else f"{100 * share:.0f} %",
        sheet,
    ]


def write_cover_pdf(path, project_report: dict, paper="A3", orientation: str = "landscape") -> str:
    """Write the cover sheet for ``project_report`` (rectify.batch.report.project_report's dict).

    The PDF is dated now (or ``SOURCE_DATE_EPOCH``) and otherwise deterministic (reportlab's
    invariant mode); an existing file that differs only in its dates is left alone, so a second
    run of an unchanged project touches nothing.
    """
    created = d.creation_time()
    size = oriented(parse_paper(paper), orientation)
    frame = sheet_frame(*size)
    d.register_fonts()
    p = project_report.get("project") or {}
    rows = [_row(f) for f in project_report.get("facades") or []]
    buf = io.BytesIO()
    c = Canvas(
        buf,
        pagesize=(size[0] / d.MM_PER_PT, size[1] / d.MM_PER_PT),
        pageCompression=1,
        invariant=1,
        initialFontName=d.FONT,
        initialFontSize=2.5,
    )
    c.setTitle(f"{p.get('name') or 'project'}: drawing sheets")
    c.setCreator(f"rectify {__version__}")
    d.stamp_date(c, created)
    i, page = 0, 0
    while True:
        d.start_page(c)
        b = frame.border
        d.rect(c, b, 0.5)
        d.text(c, str(p.get("name") or "Survey project"), b.x0 + 6, b.y1 - 14, 7.0, bold=True)
        d.text(
            c,
            "Rectified photo-planes: drawing sheets" + (f" (continued, {page + 1})" if page else ""),
            b.x0 + 6,
            b.y1 - 22,
            4.0,
        )
        summary = project_report.get("summary") or {}
        d.text(
            c,
            f"scale {p.get('scale') or '-'}; {summary.get('facades', len(rows))} facades: "
            f"{summary.get('pass', 0)} pass, {summary.get('fail', 0)} fail; report "
            f"{str(project_report.get('created') or '')[:10]}; rectify {__version__}",
            b.x0 + 6,
            b.y1 - 29,
            2.8,
        )
        i = _table(c, Box(b.x0 + 6, frame.band.y1 + 6, b.x1 - 6, b.y1 - 36), rows, i)
        _footer(c, frame, p, page)
        c.showPage()
        page += 1
        if i >= len(rows):
            break
    c.save()
    data = buf.getvalue()
    with contextlib.suppress(OSError):
        with open(path, "rb") as fh:
            if _undated(fh.read()) == _undated(data):
                return os.fspath(path)
    return write_bytes_atomic(path, data)


_DATES = re.compile(rb"/(CreationDate|ModDate) \(D:[0-9]{14}[^)]*\)|/ID\s*\[<[0-9a-f]*><[0-9a-f]*>\]")


def _undated(pdf: bytes) -> bytes:
    """``pdf`` without its /CreationDate, /ModDate and /ID (reportlab seeds the id with
    ``SOURCE_DATE_EPOCH`` when it is set); the information dictionary and trailer are not compressed."""
    return _DATES.sub(b"", pdf)


def _table(c, box: Box, rows: list[list[str]], first: int) -> int:
    scale = min(1.0, box.w / sum(w for _, w, _ in COLUMNS))
    y = box.y1
    width = sum(w for _, w, _ in COLUMNS) * scale
    d.rect(c, Box(box.x0, y - ROW_MM, box.x0 + width, y), 0.2, fill=(0.88, 0.88, 0.88))
    x = box.x0
    for name, w, align in COLUMNS:
        d.text(c, name, x + 1 if align == "left" else x + w * scale - 1, y - ROW_MM + 1.6, 2.3, bold=True, align=align)
        x += w * scale
    y -= ROW_MM
    i = first
    while i < len(rows) and y - ROW_MM >= box.y0:
        x = box.x0
        for (name, w, align), val in zip(COLUMNS, rows[i]):
            rgb = {"PASS": d.PASS_RGB, "FAIL": d.FAIL_RGB}.get(val, d.INK) if name == "verdict" else d.INK
            d.text(
                c,
                val,
                x + 1 if align == "left" else x + w * scale - 1,
                y - ROW_MM + 1.6,
                2.3,
                align=align,
                rgb=rgb,
                bold=name == "verdict",
            )
            x += w * scale
        d.line(c, box.x0, y - ROW_MM, box.x0 + width, y - ROW_MM, 0.1, (0.6, 0.6, 0.6))
        y -= ROW_MM
        i += 1
    return i


def _footer(c, frame, p: dict, page: int) -> None:
    t = frame.title
    d.rect(c, t, 0.5)
    h = t.h / 3
    d.field(c, Box(t.x0, t.y1 - h, t.x1, t.y1), "project", str(p.get("name") or "-"), 3.6, bold=True)
    d.field(c, Box(t.x0, t.y1 - 2 * h, t.x0 + 90, t.y1 - h), "scale", str(p.get("scale") or "-"), 3.4, bold=True)
    d.field(c, Box(t.x0 + 90, t.y1 - 2 * h, t.x1, t.y1 - h), "sheet", f"cover, page {page + 1}")
    d.field(
        c,
        Box(t.x0, t.y0, t.x1, t.y1 - 2 * h),
        "software",
        f"rectify {__version__}; project file {os.path.basename(str(p.get('file') or '-'))}",
    )
