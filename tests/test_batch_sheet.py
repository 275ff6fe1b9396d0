"""`rectify batch`: one PDF drawing sheet per facade plus a cover, the project keys sheet, paper,
compress and cog, and --no-sheet."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import rasterio
from helpers import invoke
from pypdf import PdfReader

from rectify.cli import cli

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def make_project(root: Path, extra: str = "") -> Path:
    for name in ("facade.jpg", "facade_points.csv", "camera.json"):
        shutil.copy(SAMPLES / name, root / name)
    (root / "project.toml").write_text(
        '[project]\nname = "Sheet survey"\nscale = "1:50"\ngsd = 0.01\n'
        + extra
        + '\n[[camera]]\nid = "cam"\nfile = "camera.json"\n'
        '\n[[facade]]\nid = "south"\n\n[[facade.photo]]\nimage = "facade.jpg"\npoints = "facade_points.csv"\n'
        'camera = "cam"\n'
    )
    return root / "project.toml"


def batch(project: Path, out: Path, *args):
    r = invoke(cli, "batch", project, "-o", out, "--jobs", "1", "--no-progress", *args)
    return r


def test_sheet_per_facade_and_cover(tmp_path):
    out = tmp_path / "out"
    r = batch(make_project(tmp_path), out)
    assert r.exit_code == 0, r.output
    assert "project.sheets.pdf" in r.output
    sheet = PdfReader(out / "south" / "south.pdf")
    text = sheet.pages[0].extract_text()
    assert "Sheet survey" in text and "south" in text and "1:50" in text
    rep = json.loads((out / "project.report.json").read_text())
    assert "south/south.pdf" in rep["facades"][0]["files"]
    cover = PdfReader(out / "project.sheets.pdf").pages[0].extract_text()
    assert "Sheet survey" in cover and "south/south.pdf" in cover
    with rasterio.open(out / "south" / "south.tif") as ds:
        assert ds.tags(ns="IMAGE_STRUCTURE")["COMPRESSION"] == "DEFLATE"
    # switched off from the command line: the facade is redone without its sheet
    r = batch(make_project(tmp_path), out, "--no-sheet")
    assert r.exit_code == 0, r.output
    assert not (out / "south" / "south.pdf").exists()


def test_project_keys(tmp_path):
    out = tmp_path / "out"
    r = batch(make_project(tmp_path, 'sheet = false\ncompress = "lzw"\ncog = true\n'), out)
    assert r.exit_code == 0, r.output
    assert not (out / "south" / "south.pdf").exists() and not (out / "project.sheets.pdf").exists()
    cogeo = pytest.importorskip("rio_cogeo.cogeo")
    assert cogeo.cog_validate(str(out / "south" / "south.tif"))[0]
    with rasterio.open(out / "south" / "south.tif") as ds:
        assert ds.tags(ns="IMAGE_STRUCTURE")["COMPRESSION"] == "LZW"


def test_formats_with_pdf_and_paper(tmp_path):
    out = tmp_path / "out"
    r = batch(make_project(tmp_path, 'formats = ["tif", "pdf"]\npaper = "A2"\n'), out)
    assert r.exit_code == 0, r.output
    names = {p.name for p in (out / "south").iterdir()}
    assert "south.pdf" in names and "south.jpg" not in names and "south.dxf" not in names
    w, h = (float(v) for v in PdfReader(out / "south" / "south.pdf").pages[0].mediabox[2:])
    assert abs(max(w, h) * 25.4 / 72 - 594) < 0.5  # A2


@pytest.mark.parametrize(
    "extra, key", [('paper = "A9"\n', "paper"), ('compress = "brotli"\n', "compress"), ("sheet = 1\n", "sheet")]
)
def test_bad_keys(tmp_path, extra, key):
    r = batch(make_project(tmp_path, extra), tmp_path / "out")
    assert r.exit_code == 2
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and f"'{key}'" in lines[0] and "[project]" in lines[0], r.output
