"""The cover sheet of a project's drawing sheets (rectify.writers.sheet.cover)."""

from __future__ import annotations

from pypdf import PdfReader

from rectify.writers.sheet.cover import write_cover_pdf


def project_report(n: int) -> dict:
    return {
        "created": "2026-12-18T04:00:00+00:00",
        "project": {"name": "Case study", "scale": "1:50", "file": "p.toml"},
        "summary": {"facades": n, "pass": n - 1, "fail": 1},
        "facades": [
            {
                "id": f"f{i:02d}",
                "status": "done",
                "verdict": "fail" if i == 0 else "pass",
                "n_control": 8,
                "rmse_control_m": 0.0015,
                "n_check": 6,
                "rmse_check_m": 0.0037,
                "tolerance_m": 0.01,
                "gsd_m": 0.005,
                "share_meeting_design": 0.4,
                "files": [f"f{i:02d}/f{i:02d}.tif", f"f{i:02d}/f{i:02d}.pdf"],
            }
            for i in range(n)
        ],
    }


def test_cover_lists_every_facade_and_its_sheet(tmp_path):
    write_cover_pdf(tmp_path / "c.pdf", project_report(3))
    reader = PdfReader(tmp_path / "c.pdf")
    assert len(reader.pages) == 1
    w, h = (float(v) for v in reader.pages[0].mediabox[2:])
    assert w > h  # A3 landscape
    text = reader.pages[0].extract_text()
    for s in ("Case study", "1:50", "f00/f00.pdf", "f02/f02.pdf", "FAIL", "PASS", "3.7"):
        assert s in text, s


def test_long_project_continues_on_more_pages(tmp_path):
    write_cover_pdf(tmp_path / "c.pdf", project_report(80), paper="A4")
    reader = PdfReader(tmp_path / "c.pdf")
    assert len(reader.pages) > 1
    text = "".join(p.extract_text() for p in reader.pages)
    assert all(f"f{i:02d}/f{i:02d}.pdf" in text for i in range(80))


def test_unchanged_cover_is_not_rewritten(tmp_path, monkeypatch):
    import os

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1767225600")
    path = write_cover_pdf(tmp_path / "c.pdf", project_report(3))
    first = (tmp_path / "c.pdf").read_bytes()
    os.utime(path, ns=(1_000_000_000, 1_000_000_000))
    report = project_report(3)
    report["facades"][1]["status"] = "skipped"  # up to date on a second run: same cover
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1767229200")  # an hour later: only the dates differ
    write_cover_pdf(path, report)
    assert os.stat(path).st_mtime_ns == 1_000_000_000 and (tmp_path / "c.pdf").read_bytes() == first
    report["facades"][1]["verdict"] = "fail"
    write_cover_pdf(path, report)
    assert os.stat(path).st_mtime_ns != 1_000_000_000


def test_cover_dated_at_source_date_epoch(tmp_path, monkeypatch):
    from datetime import UTC, datetime

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1767225600")
    write_cover_pdf(tmp_path / "c.pdf", project_report(3))
    assert PdfReader(tmp_path / "c.pdf").metadata.creation_date == datetime(2026, 1, 1, tzinfo=UTC)
