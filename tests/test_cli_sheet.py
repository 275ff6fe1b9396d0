"""`rectify sheet REPORT.json`: the PDF drawing sheet from the command line, and its errors."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from helpers import invoke
from pypdf import PdfReader

from rectify.cli import cli

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"


def run(*args):
    return invoke(cli, *args)


@pytest.fixture(scope="module")
def rectified(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli_sheet")
    r = run(
        "image",
        SAMPLES / "facade.jpg",
        "--points",
        SAMPLES / "facade_points.csv",
        "--camera",
        SAMPLES / "camera.json",
        "--scale",
        "1:50",
        "--format",
        "png",
        "--no-dxf",
        "-o",
        out,
    )
    assert r.exit_code == 0, r.output
    return out


def one_line_error(r) -> str:
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("rectify: error:"), r.output
    return lines[0]


def test_sheet_with_elements(rectified, tmp_path):
    elements = tmp_path / "e.geojson"
    elements.write_text(
        json.dumps(
            {
                "type": "FeatureCollection",
                "features": [
                    {
                        "type": "Feature",
                        "properties": {"id": "W1", "layer": "windows"},
                        "geometry": {
                            "type": "Polygon",
                            "coordinates": [[[0.7, 0.5], [1.7, 0.5], [1.7, 2.0], [0.7, 2.0], [0.7, 0.5]]],
                        },
                    },
                    {
                        "type": "Feature",
                        "properties": {"id": "C1", "layer": "cornice"},
                        "geometry": {"type": "LineString", "coordinates": [[0.0, 5.3], [12.0, 5.3]]},
                    },
                ],
            }
        )
    )
    out = tmp_path / "facade.pdf"
    r = run(
        "sheet",
        rectified / "facade.report.json",
        "--paper",
        "A3",
        "--scale",
        "1:50",
        "--elements",
        elements,
        "--project",
        "Test survey",
        "-o",
        out,
    )
    assert r.exit_code == 0, r.output
    assert "1 sheet of 420 x 297 mm at 1:50" in r.output
    reader = PdfReader(out)
    text = reader.pages[0].extract_text()
    for s in ("Test survey", "1:50", "PASS", "W1", "C1", "T01", "RMSE", "E_GR", "rectify"):
        assert s in text, s
    assert "T20" in reader.pages[1].extract_text()


def test_sheet_default_output_beside_the_report(rectified):
    r = run("sheet", rectified / "facade.report.json", "--paper", "A2", "--orientation", "portrait")
    assert r.exit_code == 0, r.output
    assert (rectified / "facade.pdf").exists()
    w, h = (float(v) for v in PdfReader(rectified / "facade.pdf").pages[0].mediabox[2:])
    assert h > w


def test_sheet_split_message(rectified, tmp_path):
    r = run("sheet", rectified / "facade.report.json", "--paper", "A4", "--scale", "1:20", "-o", tmp_path / "s.pdf")
    assert r.exit_code == 0, r.output
    assert "sheets (" in r.output and "key plan" in r.output


def test_report_without_raster(tmp_path):
    out = tmp_path / "solve.json"
    r = run(
        "solve",
        "--points",
        SAMPLES / "facade_points.csv",
        "--camera",
        SAMPLES / "camera.json",
        "--size",
        "2400x1600",
        "--scale",
        "1:50",
        "--json",
        out,
    )
    assert r.exit_code == 0, r.output
    line = one_line_error(run("sheet", out, "-o", tmp_path / "x.pdf"))
    assert "raster" in line and "rectify image" in line
    assert not (tmp_path / "x.pdf").exists()


def test_missing_image(rectified, tmp_path):
    folder = tmp_path / "copy"
    folder.mkdir()
    shutil.copy(rectified / "facade.report.json", folder)
    line = one_line_error(run("sheet", folder / "facade.report.json"))
    assert "facade.png" in line and "does not exist" in line


def test_bad_paper_scale_and_files(rectified, tmp_path):
    rep = rectified / "facade.report.json"
    assert "paper" in one_line_error(run("sheet", rep, "--paper", "A7", "-o", tmp_path / "x.pdf"))
    assert "scale" in one_line_error(run("sheet", rep, "--scale", "1:0", "-o", tmp_path / "x.pdf"))
    assert "scale" in one_line_error(run("sheet", rep, "--scale", "big", "-o", tmp_path / "x.pdf"))
    assert "no such file" in one_line_error(run("sheet", tmp_path / "none.report.json"))
    (tmp_path / "bad.json").write_text("{not json")
    assert "JSON" in one_line_error(run("sheet", tmp_path / "bad.json"))
    assert "sheets" in one_line_error(run("sheet", rep, "--paper", "A4", "--scale", "1:1", "-o", tmp_path / "x.pdf"))
    assert not (tmp_path / "x.pdf").exists()


def test_geotiff_underlay(tmp_path):
    """A GeoTIFF underlay (read by rasterio, its alpha kept) when asked for with --image."""
    r = run(
        "image",
        SAMPLES / "facade.jpg",
        "--points",
        SAMPLES / "facade_points.csv",
        "--camera",
        SAMPLES / "camera.json",
        "--scale",
        "1:100",
        "--extent",
        "-3,-3,16,11",
        "--compress",
        "zstd",
        "--format",
        "tif",
        "--no-dxf",
        "-o",
        tmp_path,
    )
    assert r.exit_code == 0, r.output
    r = run("sheet", tmp_path / "facade.report.json", "--paper", "A4", "-o", tmp_path / "s.pdf")
    assert r.exit_code == 0, r.output  # the report lists only the .tif: it is used
    page = PdfReader(tmp_path / "s.pdf").pages[0]
    images = [x.get_object() for x in page["/Resources"]["/XObject"].values()]
    assert any("/SMask" in x for x in images)  # transparent outside the photo
