"""The drawn outputs above the point cap: the HTML report, the DXF and the PDF sheet draw and
tabulate the largest residuals and every flagged point, and say so; the JSON keeps every point."""

from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest
from pypdf import PdfReader
from test_report import frontal, make_report

from rectify.formats.report_json import report_from_dict, report_json_text
from rectify.grid import OutputGrid
from rectify.writers import shown_points as sp
from rectify.writers.dxf import build_facade_dxf
from rectify.writers.report_html import render_report_html
from rectify.writers.sheet.pdf import write_sheet_pdf

CAP = 40
N_CONTROL, N_CHECK = 250, 50


@pytest.fixture
def big(monkeypatch):
    """A 300-point report (plus one dropped) with three flagged outliers of small residual,
    and the cap patched down to CAP."""
    monkeypatch.setattr(sp, "POINT_CAP", CAP)
    report = make_report(n_control=N_CONTROL, n_check=N_CHECK, seed=3, verdict="pass")
    for i in (5, 6, 7):  # outliers whose residual is not among the largest: shown all the same
        report["control"][i].update(residual_x_m=1e-5, residual_y_m=0.0, residual_m=1e-5, outlier=True)
    return report


def expected(entries) -> tuple[set, set]:
    """(ids shown, ids left out) of the report entries: the CAP largest |v|, every outlier and
    dropped point."""
    ranked = sorted(entries, key=lambda e: e["residual_m"], reverse=True)
    shown = {e["id"] for e in ranked[:CAP]} | {e["id"] for e in entries if e.get("outlier") or "reason" in e}
    assert {"P5", "P6", "P7"} <= shown and len(shown) > CAP
    return shown, {e["id"] for e in entries} - shown


def test_small_reports_are_all_shown():
    points = report_from_dict(make_report()).points
    shown = sp.shown_points(points)
    assert shown.points == list(points) and not shown.capped and sp.cap_note(shown) == ""


def test_selection_keeps_the_largest_and_every_flagged(big):
    points = report_from_dict(big).points  # control, check and the dropped one
    shown = sp.shown_points(points)
    ids = [p.id for p in shown.points]
    want, _ = expected(big["control"] + big["check"] + big["dropped"])
    assert shown.total == len(points) == N_CONTROL + N_CHECK + 1 and shown.capped
    assert set(ids) == want and len(ids) == len(want) and "Q9" in ids
    assert ids == [p.id for p in points if p.id in set(ids)]  # input order kept
    assert sp.cap_note(shown).startswith(f"Showing {len(ids)} of {len(points)} points: the {CAP} largest residuals")


def test_html_draws_and_tabulates_the_shown_points(big):
    cam, _ = frontal()
    page = render_report_html(big, camera=cam)
    want, smallest = expected(big["control"] + big["check"])  # the HTML draws no dropped point, as below the cap
    n = len(want)
    assert f"Showing {n} of {N_CONTROL + N_CHECK} points: the {CAP} largest residuals" in page
    photo = page[page.index('<section id="photo"') : page.index('<section id="residuals"')]
    assert photo.count('<line class="resvec') == n and 'id="density"' in photo
    table = page[page.index('<section id="points"') : page.index("<h3>Dropped points</h3>")]
    assert table.count("<tr") == n + 1 and "Showing" in table
    for pid in want:
        assert f'data-id="{pid}"' in photo or pid.startswith(("<", "A&"))
    assert not any(f'data-id="{pid}"' in photo for pid in smallest)
    bars = page[page.index('<section id="residuals"') : page.index('<section id="distortion"')]
    assert bars.count('<rect class="bar') == n and "Showing" in bars


def test_dxf_draws_the_shown_points_and_states_the_cap(big):
    grid = OutputGrid.from_extent(0.0, 0.0, 8.0, 6.0, 0.01)
    doc = build_facade_dxf(report_from_dict(big), grid, None, "big.dxf")
    msp = doc.modelspace()
    n = len(expected(big["control"] + big["check"] + big["dropped"])[0])
    assert len(msp.query("POINT")) == n
    assert len(msp.query("LINE[layer=='RESIDUALS']")) == n
    texts = [e.dxf.text for e in msp.query("TEXT")]
    assert any(t.startswith(f"Showing {n} of {N_CONTROL + N_CHECK + 1} points") for t in texts)


def test_sheet_tabulates_the_shown_points_and_states_the_cap(big, tmp_path):
    grid = OutputGrid.from_extent(0.0, 0.0, 8.0, 6.0, 0.01)
    image = np.full(grid.shape + (3,), 200, np.uint8)
    path = tmp_path / "big.pdf"
    write_sheet_pdf(path, report_from_dict(big), image, grid, scale=50.0, paper=(420.0, 297.0))
    text = " ".join(page.extract_text() for page in PdfReader(io.BytesIO(path.read_bytes())).pages)
    want, _ = expected(big["control"] + big["check"] + big["dropped"])
    n = len(want)
    assert re.search(rf"Showing {n} of {N_CONTROL + N_CHECK + 1} points: the {CAP} largest residuals", text)
    assert "Point density and residuals" in text and "Median |v| per cell" in text
    for pid in want:
        if pid.isalnum():
            assert re.search(rf"\b{pid}\b", text)


def test_json_keeps_every_point(big):
    back = json.loads(report_json_text(big))
    assert len(back["control"]) == N_CONTROL and len(back["check"]) == N_CHECK
