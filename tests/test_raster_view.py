"""rectify.writers.raster_view: PNG/JPEG views and the world files beside them (pixel-centre convention)."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest
import rasterio

from rectify.formats.world_file import read_world_file
from rectify.grid import OutputGrid
from rectify.writers.raster_view import encode_view, write_view


@pytest.fixture
def grid():
    return OutputGrid.from_extent(0.0, 0.0, 0.8, 0.64, 0.001)  # the graffiti contract: 800 x 640


@pytest.fixture
def image(grid):
    rng = np.random.default_rng(5)
    data = rng.integers(0, 255, (grid.height, grid.width, 3), dtype=np.uint8)
    valid = np.ones(grid.shape, bool)
    valid[:, :50] = False
    valid[600:] = False
    return data, valid


def test_world_file_holds_the_centre_of_the_top_left_pixel(tmp_path, grid, image):
    files = write_view(tmp_path / "graf3.png", *image, grid)
    assert files == [str(tmp_path / "graf3.png"), str(tmp_path / "graf3.pgw")]
    lines = (tmp_path / "graf3.pgw").read_text().split()
    a, d, b, e, c, f = (float(x) for x in lines)
    assert (a, d, b, e) == (0.001, 0.0, 0.0, -0.001)
    assert abs(c - 0.0005) < 1e-12 and abs(f - 0.6395) < 1e-12
    assert not any("e" in x.lower() for x in lines)  # no exponent notation for CAD readers
    assert read_world_file(tmp_path / "graf3.png") == grid.transform


def test_gdal_reads_the_world_file_to_the_same_transform(tmp_path, grid, image):
    """GDAL is an independent reader of world files: it must agree on the half pixel."""
    for name in ("v.png", "v.jpg"):
        write_view(tmp_path / name, *image, grid)
        with rasterio.open(tmp_path / name) as ds:
            assert ds.transform.almost_equals(grid.transform, precision=1e-12), name


def test_png_alpha_from_valid(tmp_path, grid, image):
    data, valid = image
    write_view(tmp_path / "v.png", data, valid, grid)
    back = cv2.imread(str(tmp_path / "v.png"), cv2.IMREAD_UNCHANGED)
    assert back.shape == data.shape[:2] + (4,)
    np.testing.assert_array_equal(back[..., 3], np.where(valid, 255, 0))
    np.testing.assert_array_equal(back[..., :3][valid], data[valid])  # lossless, BGR kept
    assert not back[..., :3][~valid].any()


def test_fully_valid_png_has_no_alpha(tmp_path, grid, image):
    data, _ = image
    write_view(tmp_path / "v.png", data, np.ones(grid.shape, bool), grid)
    assert cv2.imread(str(tmp_path / "v.png"), cv2.IMREAD_UNCHANGED).shape == data.shape


def test_16_bit_png_and_jpeg(tmp_path, grid, image):
    data8, valid = image
    data16 = data8.astype(np.uint16) * 257 + 3
    write_view(tmp_path / "v.png", data16, valid, grid)
    back = cv2.imread(str(tmp_path / "v.png"), cv2.IMREAD_UNCHANGED)
    assert back.dtype == np.uint16 and back.shape[2] == 4
    np.testing.assert_array_equal(back[..., :3][valid], data16[valid])
    assert back[..., 3][valid].min() == 65535
    # JPEG: 16 bit converted to 8 bit (v / 257 rounded); a smooth image so that only
    # the conversion, not JPEG's chroma subsampling, is measured
    ramp = np.linspace(0, 255, grid.width)[None, :, None] * np.ones((grid.height, 1, 3))
    smooth8 = np.rint(ramp).astype(np.uint8)
    files = write_view(tmp_path / "v.jpg", smooth8.astype(np.uint16) * 257, None, grid)
    assert files[1].endswith("v.jgw")
    jpg = cv2.imread(str(tmp_path / "v.jpg"))
    assert jpg.dtype == np.uint8
    assert np.abs(jpg.astype(int) - smooth8.astype(int)).max() <= 2


def test_jpeg_fills_nodata_with_white(tmp_path, grid, image):
    data, valid = image
    data = np.full_like(data, 40)  # flat: JPEG is nearly exact
    write_view(tmp_path / "v.jpg", data, valid, grid)
    jpg = cv2.imread(str(tmp_path / "v.jpg"))
    inner_nodata = np.zeros_like(valid)
    inner_nodata[:, :40] = True  # away from the block edge at col 50
    inner_nodata[600:] = False
    assert jpg[inner_nodata].min() >= 250
    assert np.abs(jpg[100:500, 100:700].astype(int) - 40).max() <= 2


def test_grey_input(tmp_path, grid, image):
    data, valid = image
    g = data[..., 1].copy()
    write_view(tmp_path / "g.png", g, valid, grid)
    back = cv2.imread(str(tmp_path / "g.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(back[..., 0][valid], g[valid])
    np.testing.assert_array_equal(back[..., 3], np.where(valid, 255, 0))


def test_format_from_extension_and_file_names(tmp_path, grid, image):
    files = write_view(tmp_path / "a.jpeg", *image, grid)
    assert files == [str(tmp_path / "a.jpeg"), str(tmp_path / "a.jgw")]
    assert cv2.imread(files[0]) is not None


def test_bad_input_leaves_no_file(tmp_path, grid, image):
    data, valid = image
    with pytest.raises(ValueError, match="uint8 or uint16"):
        write_view(tmp_path / "v.png", data.astype(np.float32), valid, grid)
    with pytest.raises(ValueError, match="grid"):
        write_view(tmp_path / "v.png", data[:10], valid[:10], grid)
    with pytest.raises(ValueError, match="format"):
        encode_view(data, valid, "gif")
    assert os.listdir(tmp_path) == []
