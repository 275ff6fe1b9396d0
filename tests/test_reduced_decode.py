"""`rectify image` decodes a JPEG at the resolution the output needs (photo.read_photo(scale=),
actions.image.decode_for_output, resample.decode_scale) and gives the same photo-plane."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import rasterio
from helpers import invoke

from rectify.actions.image import rectify_photo
from rectify.actions.inputs import load_inputs
from rectify.cli import cli
from rectify.formats.photo import is_colour_jpeg, read_photo
from rectify.settings import RasterSettings

SAMPLES = Path(__file__).resolve().parent.parent / "samples"
PHOTO, POINTS, CAMERA = SAMPLES / "facade.jpg", SAMPLES / "facade_points.csv", SAMPLES / "camera.json"


def _tif(path):
    with rasterio.open(path) as ds:
        return ds.read([3, 2, 1]).transpose(1, 2, 0).astype(float), ds.read(4) > 0


@pytest.mark.parametrize("gsd, scale", [(0.05, 4), (0.025, 2)])
def test_cli_decodes_reduced_and_matches_the_full_decode(tmp_path, gsd, scale):
    result = invoke(
        cli, "image", PHOTO, "--points", POINTS, "--camera", CAMERA, "--gsd", gsd, "--no-dxf", "-o", tmp_path / "cli"
    )
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "cli" / "facade.report.json").read_text())
    assert report["raster"]["reduced_by"] >= scale
    assert report["image"]["width"] == 2400 and report["image"]["height"] == 1600
    # the same through the library with the photo decoded in full
    full = load_inputs(POINTS, str(CAMERA), image_path=PHOTO)
    assert full.photo.scale == 1
    rectify_photo(full, tmp_path / "lib", RasterSettings(gsd_m=gsd, formats=("tif",), dxf=False))
    a, va = _tif(tmp_path / "cli" / "facade.tif")
    b, vb = _tif(tmp_path / "lib" / "facade.tif")
    assert a.shape == b.shape and np.array_equal(va, vb)
    inner = cv2.erode(va.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    # libjpeg's scaled IDCT is a sharper low-pass than a box (it keeps the block's low DCT
    # terms): a few grey levels on edges, no geometric shift
    rmse = np.sqrt(np.mean((a[inner] - b[inner]) ** 2))
    ncc = np.corrcoef(a[inner].ravel(), b[inner].ravel())[0, 1]
    assert rmse < 6.0 and ncc > 0.995, (rmse, ncc)  # measured: 3.1 / 0.998 (s 2), 4.7 / 0.997 (s 4)
    ga, gb = a.mean(axis=2), b.mean(axis=2)
    A = np.column_stack([np.gradient(gb, axis=1)[inner], np.gradient(gb, axis=0)[inner]])
    shift, *_ = np.linalg.lstsq(A, -(ga - gb)[inner], rcond=None)
    # measured < 0.007 output px; a wrong centre convention, u / s, would shift by
    # 0.5 (1 - 1/s) photo px = 0.05-0.08 output px here
    assert np.abs(shift).max() < 0.03, shift
    # the HTML picture is drawn in the raw photo's pixels, whatever the decode
    assert 'viewBox="-0.5 -0.5 2400 1600"' in (tmp_path / "cli" / "facade.report.html").read_text()


def test_read_photo_scale(tmp_path):
    ph = read_photo(PHOTO, scale=4)
    assert (ph.width, ph.height, ph.scale, ph.image.shape) == (2400, 1600, 4, (400, 600, 3))
    png = tmp_path / "facade.png"
    cv2.imwrite(str(png), cv2.imread(str(PHOTO)))
    ph = read_photo(png, scale=4)  # not a JPEG: decoded in full
    assert (ph.scale, ph.image.shape) == (1, (1600, 2400, 3))
    grey = tmp_path / "grey.jpg"
    cv2.imwrite(str(grey), cv2.imread(str(PHOTO), cv2.IMREAD_GRAYSCALE))
    assert not is_colour_jpeg(grey) and not is_colour_jpeg(png) and is_colour_jpeg(PHOTO)
    assert read_photo(grey, scale=2).image.shape == (1600, 2400)


@pytest.mark.parametrize("gsd", [0.05, 0.01])  # decoded at 1/4 after the solve; in full
def test_what_the_decoder_said_reaches_the_report(tmp_path, gsd):
    """libjpeg's warnings during the decode after the solve are notes of the report, once."""
    data = bytearray(PHOTO.read_bytes())
    i = data.find(b"JFIF\x00")
    assert i > 0, "test set-up: the sample has a JFIF header"
    data[i + 5] = 3  # JFIF 3.01: libjpeg warns, and decodes
    bad = tmp_path / "facade.jpg"
    bad.write_bytes(bytes(data))
    result = invoke(
        cli, "image", bad, "--points", POINTS, "--camera", CAMERA, "--gsd", gsd, "--no-dxf", "-o", tmp_path / "out"
    )
    assert result.exit_code == 0, result.output
    notes = json.loads((tmp_path / "out" / "facade.report.json").read_text())["notes"]
    said = [n for n in notes if "JFIF revision" in n]
    assert len(said) == 1 and said[0].startswith(f"photo {bad}: decoding: "), notes
