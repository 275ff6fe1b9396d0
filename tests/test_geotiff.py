"""rectify.writers.geotiff: transform, bands, alpha, tags, compression, CRS, atomicity."""

from __future__ import annotations

import os

import numpy as np
import pytest
import rasterio
from affine import Affine
from rasterio.enums import ColorInterp

from rectify import __version__
from rectify.formats.world_file import read_world_file
from rectify.grid import OutputGrid, local_crs_wkt
from rectify.writers.geotiff import FACADE_CRS_NOTE, GeoTiffWriter, tags_from_report, write_geotiff
from rectify.writers.raster_view import write_view


@pytest.fixture
def grid():
    # 1100 x 700 px: not a multiple of the 512 px blocks, odd origin
    return OutputGrid.from_extent(-1.25, 2.0, -1.25 + 1100 * 0.002, 2.0 + 700 * 0.002, 0.002)


@pytest.fixture
def image(grid):
    rng = np.random.default_rng(1)
    data = rng.integers(1, 255, (grid.height, grid.width, 3), dtype=np.uint8)
    valid = np.ones(grid.shape, bool)
    valid[:, :137] = False  # a band of nodata on the left
    valid[650:, 900:] = False  # and a corner
    return data, valid


def test_tiles_of_any_size_round_trip(tmp_path, grid, image):
    data, valid = image
    path = tmp_path / "f.tif"
    tags = {
        "scale": "1:50",
        "gsd_m": 0.002,
        "tolerance_m": 0.01,
        "verdict": "pass",
        "rmse_control_m": 0.0031,
        "rmse_check_m": None,
    }
    with GeoTiffWriter(path, grid, 3, "uint8", tags=tags, crs_name="North facade") as w:
        for r0 in range(0, grid.height, 300):  # tiles that straddle the blocks
            for c0 in range(0, grid.width, 333):
                r1, c1 = min(grid.height, r0 + 300), min(grid.width, c0 + 333)
                w.write_tile(r0, c0, data[r0:r1, c0:c1], valid[r0:r1, c0:c1])
    assert os.listdir(tmp_path) == ["f.tif"]
    with rasterio.open(path) as ds:
        assert ds.transform == grid.transform
        assert (ds.width, ds.height, ds.count) == (grid.width, grid.height, 4)
        assert ds.colorinterp == (ColorInterp.red, ColorInterp.green, ColorInterp.blue, ColorInterp.alpha)
        rgba = ds.read()
        t = ds.tags()
        st = ds.tags(ns="IMAGE_STRUCTURE")
        assert ds.profile["tiled"] and ds.block_shapes[0] == (512, 512)
        crs = ds.crs
    # BGR in, RGB out; alpha 255 inside, 0 outside; colour 0 under alpha 0
    np.testing.assert_array_equal(rgba[0][valid], data[..., 2][valid])
    np.testing.assert_array_equal(rgba[2][valid], data[..., 0][valid])
    np.testing.assert_array_equal(rgba[3], np.where(valid, 255, 0))
    assert not rgba[:3, ~valid].any()
    assert st["COMPRESSION"] == "DEFLATE" and st["PREDICTOR"] == "2"  # the default
    assert t["scale"] == "1:50" and float(t["gsd_m"]) == 0.002 and t["verdict"] == "pass"
    assert float(t["rmse_control_m"]) == 0.0031 and "rmse_check_m" not in t  # None is left out
    assert t["rectify_version"] == __version__ and t["facade_crs"] == FACADE_CRS_NOTE
    assert t["TIFFTAG_SOFTWARE"] == f"rectify {__version__}"
    # local engineering CRS: the name and the metre unit survive the round trip
    assert crs is not None and not crs.is_geographic and not crs.is_projected
    wkt = crs.to_wkt()
    assert wkt.startswith('LOCAL_CS["North facade"') and 'UNIT["metre",1' in wkt


def test_whole_array_matches_tiles_and_unwritten_pixels_are_transparent(tmp_path, grid, image):
    data, valid = image
    a, b = tmp_path / "a.tif", tmp_path / "b.tif"
    write_geotiff(a, grid, data, valid, strip_rows=256)
    with GeoTiffWriter(b, grid, 3, "uint8") as w:
        w.write_tile(0, 0, data[:512], valid[:512])  # the rest is never written
    with rasterio.open(a) as da, rasterio.open(b) as db:
        A, B = da.read(), db.read()
    np.testing.assert_array_equal(A[:, :512], B[:, :512])
    assert not B[:, 512:].any()  # alpha 0: transparent, not stretched


def test_uint16_float32_and_grey(tmp_path, grid):
    rng = np.random.default_rng(2)
    v = np.ones(grid.shape, bool)
    v[:10] = False
    d16 = rng.integers(0, 65535, grid.shape + (3,), dtype=np.uint16)
    write_geotiff(tmp_path / "u16.tif", grid, d16, v)
    with rasterio.open(tmp_path / "u16.tif") as ds:
        assert ds.dtypes[0] == "uint16" and ds.count == 4
        alpha = ds.read(4)
        assert alpha[10:].min() == 65535 and alpha[:10].max() == 0
        np.testing.assert_array_equal(ds.read(1)[10:], d16[10:, :, 2])
    g = rng.integers(0, 255, grid.shape, dtype=np.uint8)
    write_geotiff(tmp_path / "grey.tif", grid, g, None, crs_name=None)
    with rasterio.open(tmp_path / "grey.tif") as ds:
        assert ds.count == 2 and ds.colorinterp == (ColorInterp.gray, ColorInterp.alpha)
        np.testing.assert_array_equal(ds.read(1), g)
        assert ds.crs is None  # crs_name=None: no CRS at all
        assert ds.read(2).min() == 255
    f = rng.random(grid.shape + (3,), dtype=np.float32)
    write_geotiff(tmp_path / "f.tif", grid, f, v)
    with rasterio.open(tmp_path / "f.tif") as ds:
        assert ds.count == 3 and np.isnan(ds.nodata)
        out = ds.read(1)
        assert np.isnan(out[:10]).all() and np.array_equal(out[10:], f[10:, :, 2])


def test_exception_inside_leaves_no_file_and_no_temp(tmp_path, grid, image):
    data, valid = image
    with pytest.raises(RuntimeError, match="interrupted"):
        with GeoTiffWriter(tmp_path / "f.tif", grid, 3, "uint8") as w:
            w.write_tile(0, 0, data[:600], valid[:600])
            raise RuntimeError("interrupted")
    assert os.listdir(tmp_path) == []


def test_existing_file_survives_a_failed_rewrite(tmp_path, grid, image):
    data, valid = image
    write_geotiff(tmp_path / "f.tif", grid, data, valid)
    before = (tmp_path / "f.tif").read_bytes()
    with pytest.raises(ValueError):
        write_geotiff(tmp_path / "f.tif", grid, data[:, :, :1].repeat(2, axis=2), valid)  # 2 channels
    with pytest.raises(ValueError, match="outside"):
        with GeoTiffWriter(tmp_path / "f.tif", grid, 3, "uint8") as w:
            w.write_tile(600, 0, data[:200], valid[:200])
    assert (tmp_path / "f.tif").read_bytes() == before
    assert os.listdir(tmp_path) == ["f.tif"]


def test_bad_tiles_are_refused(tmp_path, grid, image):
    data, valid = image
    with GeoTiffWriter(tmp_path / "f.tif", grid, 3, "uint8") as w:
        with pytest.raises(ValueError, match="dtype"):
            w.write_tile(0, 0, data[:10, :10].astype(np.uint16), None)
        with pytest.raises(ValueError, match="valid mask"):
            w.write_tile(0, 0, data[:10, :10], valid[:5, :10])
        with pytest.raises(ValueError, match="channels"):
            w.write_tile(0, 0, data[:10, :10, :1], None)
    with pytest.raises(RuntimeError, match="outside its 'with'"):
        w.write_tile(0, 0, data[:10, :10], None)


def test_world_file_and_geotiff_agree(tmp_path, grid, image):
    data, valid = image
    write_geotiff(tmp_path / "f.tif", grid, data, valid)
    files = write_view(tmp_path / "f.png", data, valid, grid, tfw=True)
    assert [os.path.basename(f) for f in files] == ["f.png", "f.pgw", "f.tfw"]
    with rasterio.open(tmp_path / "f.tif") as ds:
        t = ds.transform
    assert read_world_file(tmp_path / "f.png") == t == read_world_file(tmp_path / "f.tfw")
    # GDAL reads the PNG through its world file: an independent check of the half pixel
    with rasterio.open(tmp_path / "f.png") as ds:
        assert ds.transform.almost_equals(t, precision=1e-12)


def test_crs_name_is_sanitised_for_wkt():
    wkt = local_crs_wkt('Façade "A" [north]\n')
    assert wkt.startswith('LOCAL_CS["Facade A north"')
    assert local_crs_wkt("").startswith('LOCAL_CS["facade plane"')


def test_tags_from_report():
    report = {
        "scale": {"denominator": 50.0, "graphical_error_m": 0.01, "design_gsd_m": 0.005},
        "gsd_m": 0.005,
        "tolerance_m": 0.0125,
        "tolerance_rule": "2.5 x GSD",
        "verdict": "fail",
        "rmse_control_m": np.float64(0.004),
        "rmse_check_m": float("nan"),
        "raster": {"gsd_m": 0.004, "extent": [0, 0, 1, 1]},
    }
    tags = tags_from_report(report)
    assert tags["scale"] == "1:50" and tags["design_gsd_m"] == "0.005"
    assert tags["gsd_m"] == "0.004"  # the raster's GSD, not the solve's design value
    assert tags["verdict"] == "fail" and tags["rmse_control_m"] == "0.004"
    assert "rmse_check_m" not in tags  # NaN is left out
    assert tags_from_report({"verdict": "pass"}) == {"verdict": "pass"}


def test_transform_is_exactly_the_grid(tmp_path):
    g = OutputGrid(Affine.translation(1234.5, 99.125) @ Affine.scale(0.0037, -0.0037), 40, 30)
    write_geotiff(tmp_path / "s.tif", g, np.zeros((30, 40, 3), np.uint8), None)
    with rasterio.open(tmp_path / "s.tif") as ds:
        assert tuple(ds.transform) == tuple(g.transform)
