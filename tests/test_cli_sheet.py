"""`rectify sheet REPORT.json`: the PDF drawing sheet from the command line, and its errors."""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import invoke
from PIL import Image
from pypdf import PdfReader
from refusal import assert_refused, tree_digest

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


# ---------------------------------------------------------------- hostile reports, options and images
def _hostile_report(rectified, tmp_path, name: str, edit=None, text: str | None = None) -> Path:
    """A copy of the rectified report beside its PNG, edited (a dict edit) or replaced by ``text``."""
    shutil.copy(rectified / "facade.png", tmp_path / "facade.png")
    path = tmp_path / f"{name}.report.json"
    if text is None:
        data = json.loads((rectified / "facade.report.json").read_text())
        edit(data)
        text = json.dumps(data)
    path.write_text(text)
    return path


def _set(section, key, value):
    return lambda d: d[section].__setitem__(key, value) if key else d.__setitem__(section, value)


@pytest.mark.parametrize(
    ("name", "edit", "fragments"),
    [
        ("scale_text", _set("scale", None, "1:50"), ("'scale'", "must be an object")),
        ("den_text", _set("scale", "denominator", "1:50"), ("'scale.denominator'", "must be a number")),
        ("den_huge", _set("scale", "denominator", 1e300), ("'scale.denominator'", "1:1e+300", "1:1,000,000")),
        ("den_1e9", _set("scale", "denominator", 1e9), ("'scale.denominator'", "beyond")),
        ("den_zero", _set("scale", "denominator", 0), ("'scale.denominator'", "at least 1")),
        ("h_null", _set("homography", None, [[None, 0, 0], [0, 1, 0], [0, 0, 1]]), ("'homography'", "finite")),
        ("h_zero", _set("homography", None, [[0, 0, 0], [0, 0, 0], [0, 0, 0]]), ("'homography'", "singular")),
        ("h_rank2", _set("homography", None, [[1, 2, 3], [2, 4, 6], [0, 0, 1]]), ("'homography'", "singular")),
        ("h_shape", _set("homography", None, [1, 2, 3]), ("'homography'", "3 x 3")),
        ("h_text", _set("homography", None, "H"), ("'homography'", "3 x 3")),
    ],
)
def test_hostile_report_values_are_refused(rectified, tmp_path, name, edit, fragments):
    """Values of the right JSON type that rectify never writes: the sheet checks them as the
    command line checks its own (--scale's bounds, a usable homography), naming file and key."""
    report = _hostile_report(rectified, tmp_path, name, edit)
    before = tree_digest(tmp_path)
    assert_refused(("sheet", report, "-o", tmp_path / "out" / "s.pdf"), report, *fragments)
    assert tree_digest(tmp_path) == before and not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("name", "text", "fragment"),
    [
        ("digits", '{"scale": {"denominator": ' + "9" * 5000 + "}}", "5000 digits"),
        ("float_digits", '{"scale": {"denominator": ' + "9" * 5000 + ".5}}", "beyond the range of a float"),
        ("nested", "[" * 100_000, "nested too deeply"),
    ],
)
def test_hostile_report_text_is_refused(rectified, tmp_path, name, text, fragment):
    report = _hostile_report(rectified, tmp_path, name, text=text)
    assert_refused(("sheet", report, "-o", tmp_path / "s.pdf"), report, fragment)
    assert not (tmp_path / "s.pdf").exists()


def test_scale_option_has_the_same_bound(rectified, tmp_path):
    line = assert_refused(
        ("sheet", rectified / "facade.report.json", "--scale", "1:1000000000", "-o", tmp_path / "s.pdf"),
        "drawing scale",
    )
    assert "1:1,000,000" in line and not (tmp_path / "s.pdf").exists()


@pytest.mark.parametrize("k", ["nan", "inf", "-inf", "-1", "0"])
def test_exaggeration_must_be_positive_and_finite(rectified, tmp_path, k):
    """Refused before any work: even a report that does not exist is not opened."""
    assert_refused(("sheet", tmp_path / "none.report.json", f"--exaggeration={k}"), "--exaggeration", "positive")
    line = assert_refused(
        ("sheet", rectified / "facade.report.json", f"--exaggeration={k}", "-o", tmp_path / "s.pdf"), "--exaggeration"
    )
    assert "finite" in line and not (tmp_path / "s.pdf").exists()


def bomb_png(path: Path, width: int = 30_000, height: int = 30_000) -> Path:
    """A valid 8 x 8 PNG whose IHDR declares ``width`` x ``height`` (its CRC fixed)."""
    ok, data = cv2.imencode(".png", np.zeros((8, 8, 3), np.uint8))
    b = bytearray(data.tobytes())
    assert ok and b[12:16] == b"IHDR"
    b[16:24] = struct.pack(">II", width, height)
    b[29:33] = struct.pack(">I", zlib.crc32(bytes(b[12:29])))
    path.write_bytes(bytes(b))
    return path


def test_image_bomb_is_refused_before_decoding(rectified, tmp_path):
    bomb = bomb_png(tmp_path / "bomb.png")
    line = assert_refused(
        ("sheet", rectified / "facade.report.json", "--image", bomb, "-o", tmp_path / "s.pdf"),
        bomb,
        "30000x30000",
        "decompression bombs",
    )
    assert "megapixels" in line and not (tmp_path / "s.pdf").exists()


def test_image_bomb_peak_memory(rectified, tmp_path):
    """In a process of its own, so that its peak memory is the refusal's alone: VmHWM, not
    ru_maxrss, which Linux carries across exec from the forking xdist worker (1.1 GB seen)."""
    bomb = bomb_png(tmp_path / "bomb.png")
    script = (
        "import resource, sys\n"
        "from rectify.cli import main\n"
        "try:\n"
        "    main(sys.argv[1:])\n"
        "except SystemExit as exc:\n"
        "    code = exc.code\n"
        "try:\n"
        "    peak = next(int(ln.split()[1]) for ln in open('/proc/self/status') if ln.startswith('VmHWM:'))\n"
        "except OSError:\n"
        "    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "print(peak, code)\n"
    )
    args = ["sheet", str(rectified / "facade.report.json"), "--image", str(bomb), "-o", str(tmp_path / "s.pdf")]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, env=env, timeout=120)
    peak_kb, code = r.stdout.split()
    assert code == "2", r.stderr
    assert int(peak_kb) < 1_000_000, f"peak {int(peak_kb) / 1e3:.0f} MB"
    assert len(r.stderr.strip().splitlines()) == 1 and "bomb.png" in r.stderr
    assert not (tmp_path / "s.pdf").exists()


def test_geotiff_bomb_is_refused_before_reading(rectified, tmp_path):
    """A sparse GeoTIFF declaring 30000 x 30000 px (a few kB on disk): the same cap, the same message."""
    import rasterio
    from affine import Affine

    bomb = tmp_path / "bomb.tif"
    profile = dict(driver="GTiff", width=30_000, height=30_000, count=3, dtype="uint8", tiled=True, compress="deflate")
    with rasterio.open(
        bomb, "w", sparse_ok=True, transform=Affine.translation(0, 8) @ Affine.scale(0.005, -0.005), **profile
    ):
        pass
    assert bomb.stat().st_size < 1_000_000
    assert_refused(
        ("sheet", rectified / "facade.report.json", "--image", bomb, "-o", tmp_path / "s.pdf"), bomb, "megapixels"
    )
    assert not (tmp_path / "s.pdf").exists()


def test_image_of_another_size_is_refused_before_decoding(rectified, tmp_path):
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((10, 20, 3), np.uint8))
    assert_refused(
        ("sheet", rectified / "facade.report.json", "--image", small, "-o", tmp_path / "s.pdf"),
        small,
        "20 x 10 px",
        "another run",
    )


def test_grey_alpha_underlay(rectified, tmp_path):
    """A grey + alpha PNG of the raster's size (2 bands) is drawn with its transparency."""
    grid = json.loads((rectified / "facade.report.json").read_text())["raster"]
    grey = np.full((grid["height"], grid["width"], 2), 200, np.uint8)
    grey[: grid["height"] // 2, :, 1] = 0
    Image.fromarray(grey, "LA").save(tmp_path / "ga.png")  # OpenCV writes no 2-band PNG
    r = run("sheet", rectified / "facade.report.json", "--image", tmp_path / "ga.png", "-o", tmp_path / "s.pdf")
    assert r.exit_code == 0, r.output
    page = PdfReader(tmp_path / "s.pdf").pages[0]
    assert any("/SMask" in x.get_object() for x in page["/Resources"]["/XObject"].values())
