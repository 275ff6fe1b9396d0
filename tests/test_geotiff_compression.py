"""GeoTIFF compression choices and COG: the default opens in OpenCV, Pillow and rasterio."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import rasterio
from affine import Affine
from helpers import invoke
from PIL import Image

from rectify.cli import cli
from rectify.errors import SettingsError
from rectify.grid import OutputGrid
from rectify.writers.geotiff import COMPRESSIONS, write_geotiff

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"


@pytest.fixture(scope="module")
def raster():
    """A 1300 x 900 BGR facade-like raster (smooth + texture) with an invalid corner."""
    rng = np.random.default_rng(3)
    h, w = 900, 1300
    y, x = np.mgrid[0:h, 0:w]
    base = np.stack([(x * 0.15) % 255, (y * 0.2) % 255, ((x + y) * 0.1) % 255], -1)
    data = np.clip(base + rng.normal(0, 12, (h, w, 3)), 0, 255).astype(np.uint8)
    valid = ~((x < 200) & (y < 150))
    grid = OutputGrid(Affine.translation(-0.25, 4.5) @ Affine.scale(0.005, -0.005), w, h)
    return grid, data, valid


def test_default_is_deflate_and_every_reader_opens_it(raster, tmp_path):
    grid, data, valid = raster
    path = write_geotiff(tmp_path / "f.tif", grid, data, valid)
    with rasterio.open(path) as ds:
        st = ds.tags(ns="IMAGE_STRUCTURE")
        assert st["COMPRESSION"] == "DEFLATE" and st["PREDICTOR"] == "2"
        rgba = ds.read()
    np.testing.assert_array_equal(rgba[:3].transpose(1, 2, 0)[valid], data[..., ::-1][valid])
    bgr = cv2.imread(path, cv2.IMREAD_COLOR)  # OpenCV's wheels: no ZSTD, but DEFLATE
    assert bgr is not None and bgr.shape == data.shape
    np.testing.assert_array_equal(bgr[valid], data[valid])
    with Image.open(path) as im:  # Pillow (libtiff)
        im.load()
        arr = np.asarray(im)
    assert arr.shape == (grid.height, grid.width, 4)
    np.testing.assert_array_equal(arr[..., :3][valid], data[..., ::-1][valid])
    np.testing.assert_array_equal(arr[..., 3], np.where(valid, 255, 0))


@pytest.mark.parametrize("compress", sorted(COMPRESSIONS))
def test_each_compression_round_trips(raster, tmp_path, compress):
    grid, data, valid = raster
    path = write_geotiff(tmp_path / "f.tif", grid, data, valid, compress=compress)
    with rasterio.open(path) as ds:
        st = ds.tags(ns="IMAGE_STRUCTURE")
        assert st.get("COMPRESSION", "NONE") == COMPRESSIONS[compress]["compress"].replace("JPEG", "YCbCr JPEG")
        rgb = ds.read([1, 2, 3]).transpose(1, 2, 0)
        mask = ds.dataset_mask() > 0
        assert ds.transform == grid.transform
    np.testing.assert_array_equal(mask, valid)
    diff = np.abs(rgb[valid].astype(int) - data[..., ::-1][valid].astype(int))
    if compress == "jpeg":  # lossy, quality 90, YCbCr 4:2:0: about what OpenCV's JPEG at 90 loses
        ok, buf = cv2.imencode(".jpg", data, [cv2.IMWRITE_JPEG_QUALITY, 90])
        ref = np.abs(cv2.imdecode(buf, cv2.IMREAD_COLOR)[valid].astype(int) - data[valid].astype(int))
        assert diff.mean() < 1.2 * ref.mean(), (diff.mean(), ref.mean())
    else:
        assert diff.max() == 0
    if compress in ("deflate", "lzw", "none", "jpeg"):
        assert cv2.imread(path, cv2.IMREAD_COLOR) is not None


def test_bad_compression(raster, tmp_path):
    grid, data, valid = raster
    with pytest.raises(SettingsError, match="choose from"):
        write_geotiff(tmp_path / "f.tif", grid, data, valid, compress="lzma")
    with pytest.raises(SettingsError, match="8-bit"):
        write_geotiff(tmp_path / "f.tif", grid, data.astype(np.uint16), valid, compress="jpeg")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("compress", ["deflate", "jpeg"])
def test_cog_is_valid_with_overviews(raster, tmp_path, compress):
    cogeo = pytest.importorskip("rio_cogeo.cogeo")
    grid, data, valid = raster
    path = write_geotiff(tmp_path / "f.tif", grid, data, valid, compress=compress, cog=True, tags={"verdict": "pass"})
    is_valid, errors, _ = cogeo.cog_validate(path)
    assert is_valid, errors
    with rasterio.open(path) as ds:
        assert ds.overviews(1) and ds.tags()["verdict"] == "pass" and ds.transform == grid.transform
        assert ds.tags(ns="IMAGE_STRUCTURE")["LAYOUT"] == "COG"
        np.testing.assert_array_equal(ds.dataset_mask() > 0, valid)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.tif"]  # the plain GeoTIFF is gone


def test_cli_compress_and_cog(tmp_path):
    cogeo = pytest.importorskip("rio_cogeo.cogeo")
    r = invoke(
        cli,
        "image",
        SAMPLES / "facade.jpg",
        "--points",
        SAMPLES / "facade_points.csv",
        "--camera",
        SAMPLES / "camera.json",
        "--gsd",
        "0.01",
        "--compress",
        "lzw",
        "--cog",
        "--format",
        "tif",
        "--no-dxf",
        "-o",
        tmp_path,
    )
    assert r.exit_code == 0, r.output
    assert cogeo.cog_validate(str(tmp_path / "facade.tif"))[0]
    with rasterio.open(tmp_path / "facade.tif") as ds:
        assert ds.tags(ns="IMAGE_STRUCTURE")["COMPRESSION"] == "LZW"
    r = invoke(
        cli,
        "image",
        SAMPLES / "facade.jpg",
        "--points",
        SAMPLES / "facade_points.csv",
        "--gsd",
        "0.01",
        "--compress",
        "brotli",
        "-o",
        tmp_path / "x",
    )
    assert r.exit_code == 2 and "brotli" in r.output
