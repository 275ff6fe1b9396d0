"""The PDF drawing sheet (rectify.writers.sheet.pdf, sheet_layout, sheet_data): read back with pypdf.

The sample facade is rectified once (`rectify image` on samples/, 1:50, 5 mm), then its
report is drawn. The image's placement matrix on paper is checked against its pixel size
and GSD: 1 facade metre must be exactly 1000/N mm on paper (the issue asks 0.2 %).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest
from helpers import invoke, spec_scene
from hypothesis import given, settings
from hypothesis import strategies as st
from pypdf import PdfReader

from rectify.cli import cli
from rectify.errors import ImageError, InputFileError, SettingsError
from rectify.formats.report_json import grid_from_report, report_from_dict
from rectify.paper import PAPER_SIZES_MM, oriented, parse_paper
from rectify.report import solve_report
from rectify.settings import SolveSettings
from rectify.solution import solve
from rectify.writers.sheet.data import (
    point_flag,
    read_raster_image,
    report_gsd_map,
    resolution_text,
    sheet_points,
    title_fields,
)
from rectify.writers.sheet.layout import MM_PER_PT, OVERLAP_MM, residual_exaggeration, tile_facade
from rectify.writers.sheet.pdf import check_exaggeration, sheet_from_report

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"


@pytest.fixture(scope="module")
def sample_report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sheet")
    r = invoke(
        cli,
        "image",
        SAMPLES / "facade.jpg",
        "--points",
        SAMPLES / "facade_points.csv",
        "--camera",
        SAMPLES / "camera.json",
        "--scale",
        "1:50",
        "--no-dxf",
        "-o",
        out,
    )
    assert r.exit_code == 0, r.output
    return out / "facade.report.json"


def _mat_mul(a, b):
    """PDF matrices [a b c d e f]: a then b (row vector convention)."""
    return [
        a[0] * b[0] + a[1] * b[2],
        a[0] * b[1] + a[1] * b[3],
        a[2] * b[0] + a[3] * b[2],
        a[2] * b[1] + a[3] * b[3],
        a[4] * b[0] + a[5] * b[2] + b[4],
        a[4] * b[1] + a[5] * b[3] + b[5],
    ]


def image_placements(page) -> list[tuple[list[float], int, int]]:
    """(CTM at the Do, /Width, /Height) of every image XObject painted on a page."""
    from pypdf.generic import ContentStream

    xobjects = page["/Resources"].get("/XObject", {})
    ctm, stack, out = [1, 0, 0, 1, 0, 0], [], []
    for operands, op in ContentStream(page.get_contents(), page.pdf).operations:
        if op == b"q":
            stack.append(list(ctm))
        elif op == b"Q":
            ctm = stack.pop()
        elif op == b"cm":
            ctm = _mat_mul([float(v) for v in operands], ctm)
        elif op == b"Do":
            xo = xobjects[operands[0]].get_object()
            if xo.get("/Subtype") == "/Image":
                out.append((ctm, int(xo["/Width"]), int(xo["/Height"])))
    return out


def test_paper_and_orientation():
    assert parse_paper("a3") == PAPER_SIZES_MM["A3"]
    assert parse_paper("500x350mm") == (500.0, 350.0)
    assert oriented((297.0, 420.0), "landscape") == (420.0, 297.0)
    assert oriented((420.0, 297.0), "portrait") == (297.0, 420.0)
    for bad in ("A7", "50x50", "huge", "9000x300mm"):
        with pytest.raises(SettingsError):
            parse_paper(bad)
    with pytest.raises(SettingsError):
        oriented((297.0, 420.0), "sideways")


def test_tiling_never_shrinks_and_covers_the_facade():
    extent = (-0.3, -0.2, 24.7, 15.8)  # 25 m x 16 m at 1:20 on A3: many sheets
    t = tile_facade(extent, 20, PAPER_SIZES_MM["A3"], "auto")
    assert t.mm_per_m == 50.0 and len(t.tiles) == t.rows * t.cols > 1
    d = t.frame.drawing
    for tile in t.tiles:
        X0, Y0, X1, Y1 = tile.extent
        assert (X1 - X0) * t.mm_per_m <= d.w + 1e-9 and (Y1 - Y0) * t.mm_per_m <= d.h + 1e-9
        x0, y0 = t.to_paper(tile, X0, Y0)
        x1, y1 = t.to_paper(tile, X1, Y1)
        assert d.x0 - 1e-9 <= x0 < x1 <= d.x1 + 1e-9 and d.y0 - 1e-9 <= y0 < y1 <= d.y1 + 1e-9
        assert math.isclose(x1 - x0, (X1 - X0) * 50.0) and math.isclose(y1 - y0, (Y1 - Y0) * 50.0)
    xs = sorted({tile.extent[0] for tile in t.tiles}), sorted({tile.extent[2] for tile in t.tiles})
    assert math.isclose(xs[0][0], extent[0]) and math.isclose(xs[1][-1], extent[2])
    for a, b in zip(xs[1][:-1], xs[0][1:]):  # neighbours overlap by OVERLAP_MM on paper
        assert math.isclose((a - b) * t.mm_per_m, OVERLAP_MM)
    one = tile_facade((0, 0, 5, 3), 50, PAPER_SIZES_MM["A3"])
    assert len(one.tiles) == 1 and one.overlap_m == 0
    with pytest.raises(SettingsError, match="sheets"):
        tile_facade((0, 0, 200, 100), 1, PAPER_SIZES_MM["A4"])


@settings(max_examples=80, deadline=None)
@given(
    st.floats(0.5, 60),
    st.floats(0.5, 40),
    st.sampled_from([1, 2, 5, 10, 20, 25, 50, 100, 200]),
    st.sampled_from(sorted(PAPER_SIZES_MM)),
    st.sampled_from(["auto", "landscape", "portrait"]),
)
def test_tiles_cover_the_facade_at_scale(width_m, height_m, scale, paper, orientation):
    """Property: at any size, scale and paper the sheets cover the facade exactly, each
    within its drawing area at 1000/N mm per metre, neighbours overlapping OVERLAP_MM."""
    extent = (-1.0, 2.0, -1.0 + width_m, 2.0 + height_m)
    try:
        t = tile_facade(extent, scale, PAPER_SIZES_MM[paper], orientation)
    except SettingsError as err:
        assert "sheets" in str(err)
        return
    d = t.frame.drawing
    cols = sorted({(tile.extent[0], tile.extent[2]) for tile in t.tiles})
    rows = sorted({(tile.extent[1], tile.extent[3]) for tile in t.tiles})
    assert len(cols) == t.cols and len(rows) == t.rows
    for spans, full, room in ((cols, (extent[0], extent[2]), d.w), (rows, (extent[1], extent[3]), d.h)):
        assert math.isclose(spans[0][0], full[0], abs_tol=1e-9) and math.isclose(spans[-1][1], full[1], abs_tol=1e-9)
        for a, b in zip(spans, spans[1:]):
            assert math.isclose((a[1] - b[0]) * t.mm_per_m, OVERLAP_MM, rel_tol=1e-9)
        assert all((b - a) * t.mm_per_m <= room + 1e-9 for a, b in spans)
    for tile in t.tiles:
        x0, y0 = t.to_paper(tile, tile.extent[0], tile.extent[1])
        x1, y1 = t.to_paper(tile, tile.extent[2], tile.extent[3])
        assert d.x0 - 1e-9 <= x0 and x1 <= d.x1 + 1e-9 and d.y0 - 1e-9 <= y0 and y1 <= d.y1 + 1e-9


def test_residual_exaggeration_keeps_vectors_readable():
    k = residual_exaggeration(0.0055, 50)
    assert k == 50 and 0.0055 * k * 1000 / 50 <= 8.0
    assert residual_exaggeration(0.0, 50) == 1.0


def test_image_placed_at_true_scale(sample_report, tmp_path):
    res = sheet_from_report(sample_report, tmp_path / "s.pdf", paper="A3", scale="1:50")
    report = json.loads(sample_report.read_text())
    gsd, N = report["raster"]["gsd_m"], 50.0
    reader = PdfReader(tmp_path / "s.pdf")
    # the drawing, the point table, and the relief-allowance page (the sample's camera is calibrated)
    relief_page = bool((report.get("relief") or {}).get("pose_known"))
    assert len(reader.pages) == res.pages == 2 + relief_page
    ((ctm, w_px, h_px),) = image_placements(reader.pages[0])
    assert (w_px, h_px) == (report["raster"]["width"], report["raster"]["height"])
    width_mm, height_mm = ctm[0] * MM_PER_PT, ctm[3] * MM_PER_PT
    expect_w, expect_h = w_px * gsd * 1000 / N, h_px * gsd * 1000 / N
    err = max(abs(width_mm / expect_w - 1), abs(height_mm / expect_h - 1))
    print(f"placement scale error {err:.2e}")
    assert err < 0.002, err  # measured: < 1e-12
    assert ctm[1] == 0 and ctm[2] == 0
    # the image's top-left corner is where the tiling puts facade point (X0, Y1)
    tile = res.tiling.tiles[0]
    x_mm, y_mm = res.tiling.to_paper(tile, report["raster"]["extent"][0], report["raster"]["extent"][3])
    # PDF numbers carry 6 significant digits: 1e-3 mm
    assert abs(ctm[4] * MM_PER_PT - x_mm) < 1e-3 and abs((ctm[5] * MM_PER_PT + height_mm) - y_mm) < 1e-3
    assert "1:50" in reader.pages[0].extract_text()


def test_split_over_sheets_when_too_big(sample_report, tmp_path):
    res = sheet_from_report(sample_report, tmp_path / "s.pdf", paper="A4", scale="1:20")
    report = json.loads(sample_report.read_text())
    gsd = report["raster"]["gsd_m"]
    n = len(res.tiling.tiles)
    assert n > 1 and res.pages > n
    reader = PdfReader(tmp_path / "s.pdf")
    covered = np.zeros((report["raster"]["height"], report["raster"]["width"]), bool)
    for page, placement in zip(reader.pages[:n], res.placements):
        ((ctm, w_px, h_px),) = image_placements(page)
        assert (w_px, h_px) == (placement.cols[1] - placement.cols[0], placement.rows[1] - placement.rows[0])
        assert abs(ctm[0] * MM_PER_PT / (w_px * gsd * 1000 / 20) - 1) < 0.002
        assert abs(ctm[3] * MM_PER_PT / (h_px * gsd * 1000 / 20) - 1) < 0.002
        covered[placement.rows[0] : placement.rows[1], placement.cols[0] : placement.cols[1]] = True
        text = page.extract_text()
        assert f"{placement.sheet} of {n}" in text and "key plan" in text
    assert covered.all()


def test_fonts_embedded(sample_report, tmp_path):
    sheet_from_report(sample_report, tmp_path / "s.pdf", paper="A3")
    reader = PdfReader(tmp_path / "s.pdf")
    fonts = {}
    for page in reader.pages:
        for name, ref in page["/Resources"]["/Font"].items():
            fonts[name] = ref.get_object()
    assert fonts
    for font in fonts.values():
        descendants = font.get("/DescendantFonts")
        f = descendants[0].get_object() if descendants else font
        assert "/FontFile2" in f["/FontDescriptor"].get_object(), font


def test_dated_now_or_at_source_date_epoch(sample_report, tmp_path, monkeypatch):
    from datetime import UTC, datetime

    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    sheet_from_report(sample_report, tmp_path / "now.pdf", paper="A3")
    info = PdfReader(tmp_path / "now.pdf").metadata
    assert abs((info.creation_date - datetime.now(UTC)).total_seconds()) < 60
    assert info.modification_date == info.creation_date
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1767225600")  # 2026-01-01T00:00:00Z
    sheet_from_report(sample_report, tmp_path / "epoch.pdf", paper="A3")
    info = PdfReader(tmp_path / "epoch.pdf").metadata
    assert info.creation_date == datetime(2026, 1, 1, tzinfo=UTC) == info.modification_date
    assert info.creation_date.timestamp() == 1767225600


@pytest.mark.parametrize("value", ["yesterday", "-5", "1.5e9", "17672256000000"])
def test_malformed_source_date_epoch_stops_before_writing(sample_report, tmp_path, monkeypatch, value):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", value)
    with pytest.raises(SettingsError, match="SOURCE_DATE_EPOCH must be whole seconds"):
        sheet_from_report(sample_report, tmp_path / "s.pdf", paper="A3")
    assert not (tmp_path / "s.pdf").exists()


def test_gsd_map_recomputed_from_the_report(sample_report):
    report = json.loads(sample_report.read_text())
    gmap = report_gsd_map(report_from_dict(report), grid_from_report(report_from_dict(report)))
    assert gmap is not None
    summary = gmap.summary(report["gsd_map"]["design_gsd_m"])
    assert abs(summary["median_m"] / report["gsd_map"]["median_m"] - 1) < 0.02
    assert abs(summary["min_m"] / report["gsd_map"]["min_m"] - 1) < 0.02
    verdict, text = resolution_text(report_from_dict(report))  # the report's own verdict: 5.7-12 mm against 5 mm
    assert verdict == "fail" and "insufficient for 1:50" in text and "design 5.0 mm" in text
    report.pop("resolution")  # an older report: the figures, stated without a verdict
    verdict, text = resolution_text(report_from_dict(report))
    assert verdict is None and "design GSD 5.0 mm" in text


def test_points_and_flags(sample_report):
    report = json.loads(sample_report.read_text())
    pts = sheet_points(report_from_dict(report))
    assert [p.role for p in pts].count("control") == report["n_control"]
    assert [p.role for p in pts].count("check") == report["n_check"]
    report["control"][0]["outlier"] = True
    assert point_flag(sheet_points(report_from_dict(report))[0]) == "OUTLIER"


@pytest.mark.skipif(shutil.which("pdftoppm") is None, reason="pdftoppm (poppler-utils) is not installed")
def test_renders_with_poppler(sample_report, tmp_path):
    res = sheet_from_report(sample_report, tmp_path / "s.pdf", paper="A3", project="Sample survey")
    subprocess.run(
        ["pdftoppm", "-r", "50", "-png", str(tmp_path / "s.pdf"), str(tmp_path / "page")],
        check=True,
        capture_output=True,
    )
    import cv2

    pages = sorted(tmp_path.glob("page-*.png"))
    assert len(pages) == res.pages
    img = cv2.imread(str(pages[0]))
    h, w = img.shape[:2]
    assert abs(w / h - 420 / 297) < 0.01  # A3 landscape
    b = res.placements[0].box_mm
    px = 50 / 25.4
    inside = img[int(h - b.y1 * px) + 3 : int(h - b.y0 * px) - 3, int(b.x0 * px) + 3 : int(b.x1 * px) - 3]
    assert inside.std() > 20 and abs(float(inside.mean()) - 255) > 30  # the photo is there, not blank
    assert os.path.getsize(tmp_path / "s.pdf") < 20e6


def test_relief_allowance_page_when_the_report_has_one(sample_report, tmp_path):
    report = json.loads(sample_report.read_text())
    report.pop("relief", None)  # every calibrated report states it now: the plain sheet is made without
    plain_path = tmp_path / "plain.report.json"
    plain_path.write_text(json.dumps(report))
    plain = sheet_from_report(
        plain_path, tmp_path / "plain.pdf", paper="A3", image_path=sample_report.parent / "facade.jpg"
    ).pages
    report["relief"] = {
        "pose_known": True,
        "distance_m": 14.0,
        "foot_point_m": [4.0, 1.5],
        "look_angle_deg": 18.0,
        "extent_m": report["raster"]["extent"],
        "tolerance_m": 0.01,
        "sentence": "relief up to 10 mm is within the tolerance of 10 mm everywhere",
    }
    path = tmp_path / "relief.report.json"
    path.write_text(json.dumps(report))
    res = sheet_from_report(path, tmp_path / "r.pdf", paper="A3", image_path=sample_report.parent / "facade.jpg")
    assert res.pages == plain + 1
    text = PdfReader(tmp_path / "r.pdf").pages[-1].extract_text()
    assert "Relief allowance" in text and "camera foot point" in text and "10 cm" in text


def test_sheet_written_with_the_products(tmp_path):
    from rectify.actions.image import rectify_photo
    from rectify.actions.inputs import load_inputs
    from rectify.settings import RasterSettings, SheetSettings, SolveSettings

    inputs = load_inputs(SAMPLES / "facade_points.csv", SAMPLES / "camera.json", image_path=SAMPLES / "facade.jpg")
    raster = RasterSettings(gsd_m=0.01, dxf=False, sheet=SheetSettings("A3", "landscape", "Survey"))
    report = rectify_photo(inputs, tmp_path, raster, SolveSettings(scale="1:100"))
    assert "facade.pdf" in report["raster"]["files"]
    page = PdfReader(tmp_path / "facade.pdf").pages[0]
    ((ctm, w_px, h_px),) = image_placements(page)
    assert (w_px, h_px) == (report["raster"]["width"], report["raster"]["height"])
    assert abs(ctm[0] * MM_PER_PT / (w_px * 0.01 * 1000 / 100) - 1) < 0.002
    assert "Survey" in page.extract_text()
    no_scale = rectify_photo(inputs, tmp_path / "n", raster, SolveSettings())
    assert "facade.pdf" not in no_scale["raster"]["files"]  # no drawing scale: no sheet
    with pytest.raises(SettingsError, match="paper"):
        SheetSettings("A9")


def test_gsd_map_of_a_report_without_a_usable_camera(sample_report):
    """No homography (a mosaic's report) or a camera model of another version: no picture; a
    camera model rectify would not write: refused, naming the report and the key."""
    report = json.loads(sample_report.read_text())
    grid = grid_from_report(report_from_dict(report))
    assert report_gsd_map(report_from_dict({**report, "homography": None}), grid) is None
    other = {**report, "camera": {**report["camera"], "model": {**report["camera"]["model"], "version": 99}}}
    assert report_gsd_map(report_from_dict(other), grid) is None
    bad = {**report, "camera": {**report["camera"], "model": {**report["camera"]["model"], "fx": "wide"}}}
    with pytest.raises(InputFileError, match=r"^r\.json: key 'camera\.model': .*fx"):
        report_gsd_map(report_from_dict(bad, "r.json"), grid)
    nominal = {**report, "camera": {}, "image": {"width": 10**9, "height": 1600}}
    with pytest.raises(InputFileError, match=r"'image\.width', 'image\.height' must be whole numbers"):
        report_gsd_map(report_from_dict(nominal, "r.json"), grid)


@pytest.mark.parametrize("k", [math.nan, math.inf, -1.0, 0.0, -0.0, True, "2"])
def test_exaggeration_must_be_positive_and_finite(k):
    with pytest.raises(SettingsError, match="--exaggeration must be a positive finite number"):
        check_exaggeration(k)
    check_exaggeration(None)
    check_exaggeration(2.5)


def test_underlay_read_through_the_capped_reader(sample_report, tmp_path, monkeypatch):
    """The header is read and checked before any pixel is decoded: a bomb or an image of
    another size never reaches the decoder."""
    import cv2

    grid = grid_from_report(report_from_dict(json.loads(sample_report.read_text())))
    bomb = tmp_path / "bomb.png"
    cv2.imwrite(str(bomb), np.zeros((8, 8, 3), np.uint8))
    data = bytearray(bomb.read_bytes())
    data[16:24] = (30_000).to_bytes(4, "big") * 2
    data[29:33] = zlib.crc32(bytes(data[12:29])).to_bytes(4, "big")
    bomb.write_bytes(bytes(data))
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((10, 20, 4), np.uint8))

    def no_decode(*a, **k):
        raise AssertionError("decoded")

    monkeypatch.setattr(cv2, "imread", no_decode)
    monkeypatch.setattr(cv2, "imdecode", no_decode)
    with pytest.raises(ImageError, match="900 megapixels"):
        read_raster_image(str(bomb), grid)
    with pytest.raises(InputFileError, match="20 x 10 px but the report's raster is 2510 x 1709 px"):
        read_raster_image(str(small), grid)


def test_title_block_names_the_specification_and_its_statistic():
    pts, cam = spec_scene(2)
    rep = solve_report(solve(pts, cam, (2000, 1500), SolveSettings.from_values(scale="1:50", spec="eckstein-III")))
    f = title_fields(report_from_dict(rep))
    assert f["verdict"] == "not verifiable"
    assert f["tolerance"].startswith("Eckstein stage III (deformation-true survey)")
    assert "largest |v| of the check points" in f["tolerance"] and "at least 3 needed" in f["tolerance"]
    default = solve_report(solve(pts, cam, (2000, 1500), SolveSettings.from_values(scale="1:50")))
    assert "largest |v| of all points" in title_fields(report_from_dict(default))["tolerance"]
