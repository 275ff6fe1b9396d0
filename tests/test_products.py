"""write_products writes the GeoTIFF in a thread while the view, DXF and reports are written:
whatever fails, the call returns only once the GeoTIFF's writer has
finished, and raises what failed."""

from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest
import rasterio
from test_solve import grid_xy, pointset, rows_for, scene

from rectify.actions.image import output_grid
from rectify.errors import RectifyError
from rectify.gsd_map import gsd_map
from rectify.report import raster_report
from rectify.settings import RasterSettings, SolveSettings
from rectify.solution import solve
from rectify.writers.products import write_products


def _products(raster):
    cam, shot = scene()
    sol = solve(
        pointset(rows_for(shot, grid_xy(), {0, 6, 28, 34, 17, 3, 31})), cam, (1600, 1200), SolveSettings(scale="1:50")
    )
    grid = output_grid(sol, raster, 0.05)
    data, valid = np.full(grid.shape + (3,), 90, np.uint8), np.ones(grid.shape, bool)
    return data, valid, grid, raster_report(sol, grid, raster, "f", gsd_map(sol.camera, sol.surface, grid))


def _writer_threads():
    return [t for t in threading.enumerate() if t.name.startswith("rectify ")]


def test_geotiff_failure_raised_after_the_side_outputs(tmp_path):
    raster = RasterSettings(gsd_m=0.05, formats=("tif", "png"))
    data, valid, grid, report = _products(raster)
    (tmp_path / "f.tif").mkdir()  # the GeoTIFF cannot be renamed into place
    (tmp_path / "f.tif" / "x").write_text("x")
    with pytest.raises((RectifyError, OSError)):
        write_products(tmp_path, "f", data, valid, grid, report, raster)
    assert not _writer_threads()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".") or p.name.endswith(".tmp")]


def test_side_output_failure_waits_for_the_geotiff(tmp_path):
    raster = RasterSettings(gsd_m=0.05, formats=("tif", "png"))
    data, valid, grid, report = _products(raster)
    (tmp_path / "f.report.json").mkdir()  # the JSON report cannot be renamed into place
    (tmp_path / "f.report.json" / "x").write_text("x")
    with pytest.raises((RectifyError, OSError)):
        write_products(tmp_path, "f", data, valid, grid, report, raster)
    assert not _writer_threads()
    with rasterio.open(tmp_path / "f.tif") as ds:  # complete: the writer finished before the raise
        assert ds.read(1).shape == grid.shape


# ---- write_resampled: the GeoTIFF is written band by band while the resampling goes on ----


def _resampled_case(raster, size=(1600, 1200)):
    """A textured photo of the solved scene, its inputs, solution, grid and report."""
    from rectify.actions.inputs import PhotoInputs
    from rectify.formats.photo import Photo

    cam, shot = scene()
    sol = solve(pointset(rows_for(shot, grid_xy(), {0, 6, 28, 34, 17, 3, 31})), cam, size, SolveSettings(scale="1:50"))
    rng = np.random.default_rng(3)
    image = cv2.resize(
        rng.integers(0, 256, (size[1] // 8, size[0] // 8, 3), dtype=np.uint8), size, interpolation=cv2.INTER_CUBIC
    )
    inputs = PhotoInputs(
        points=sol.points,
        camera=cam,
        image_size=size,
        photo=Photo(image=image, path="f.png", width=size[0], height=size[1]),
    )
    grid = output_grid(sol, raster, raster.gsd_m)
    report = raster_report(sol, grid, raster, "f", gsd_map(sol.camera, sol.surface, grid))
    return inputs, sol, grid, report


def test_streamed_geotiff_equals_the_resampled_raster(tmp_path):
    from rectify.actions.image import photo_resampler
    from rectify.writers.products import write_resampled

    raster = RasterSettings(gsd_m=0.02, formats=("tif", "jpg"), extent=(-6.0, -4.0, 18.0, 12.0))  # beyond the photo
    inputs, sol, grid, report = _resampled_case(raster)
    assert grid.height > 2 * 256 and grid.width > 256  # several bands of tiles
    done = []
    files, data, valid = write_resampled(
        tmp_path,
        "f",
        photo_resampler(inputs, sol, grid, raster),
        grid,
        report,
        raster,
        tile=256,
        progress=lambda r, n: done.append((r, n)),
    )
    assert files[:3] == ["f.tif", "f.jpg", "f.jgw"] and (tmp_path / "f.jgw").exists()
    assert [r for r, _ in done] == sorted({min(r + 256, grid.height) for r in range(0, grid.height, 256)})
    ref, ref_valid = np.empty_like(data), np.empty_like(valid)  # the same tiles, nothing written
    photo_resampler(inputs, sol, grid, raster).fill(ref, ref_valid, 256)
    assert np.array_equal(data, ref) and np.array_equal(valid, ref_valid) and 0 < valid.mean() < 1
    with rasterio.open(tmp_path / "f.tif") as ds:
        rgba = ds.read()
    assert np.array_equal(rgba[:3], ref[:, :, ::-1].transpose(2, 0, 1))  # BGR written as RGB, every band
    assert np.array_equal(rgba[3] > 0, ref_valid)
    assert not _writer_threads()


def test_a_failure_while_resampling_leaves_no_geotiff_and_no_thread(tmp_path):
    from rectify.actions.image import photo_resampler
    from rectify.writers.products import write_resampled

    raster = RasterSettings(gsd_m=0.01, formats=("tif", "png"))
    inputs, sol, grid, report = _resampled_case(raster)

    def interrupted(rows, total):  # as Ctrl-C half way through would
        if rows > total // 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_resampled(
            tmp_path,
            "f",
            photo_resampler(inputs, sol, grid, raster),
            grid,
            report,
            raster,
            tile=256,
            progress=interrupted,
        )
    assert not _writer_threads()
    assert list(tmp_path.iterdir()) == []  # no GeoTIFF, no temporary file


def test_views_and_dxf_in_threads_are_complete_when_the_call_returns(tmp_path):
    raster = RasterSettings(gsd_m=0.05, formats=("tif", "png", "jpg"))
    data, valid, grid, report = _products(raster)
    files = write_products(tmp_path, "f", data, valid, grid, report, raster)
    assert files[:5] == ["f.tif", "f.png", "f.pgw", "f.jpg", "f.jgw"] and "f.dxf" in files
    assert not _writer_threads()
    for name in files:
        assert (tmp_path / name).stat().st_size > 0, name
    png = cv2.imread(str(tmp_path / "f.png"), cv2.IMREAD_UNCHANGED)
    assert png.shape[:2] == grid.shape


def test_labels_and_float_rasters_beside_the_geotiff(tmp_path):
    """A set that is not a photo-plane (a true orthophoto): the GeoTIFF's own tags and CRS
    name, its world file, and float rasters named after it, listed right after it."""
    from rectify.formats.world_file import read_world_file
    from rectify.writers.products import FloatRaster, GeoTiffLabels

    raster = RasterSettings(gsd_m=0.05, formats=("tif", "png"))
    data, valid, grid, report = _products(raster)
    depth = np.arange(grid.width * grid.height, dtype=np.float32).reshape(grid.shape)
    labels = GeoTiffLabels(tags={"kind": "test"}, crs_name="plane f", world_file=True)
    floats = [FloatRaster(".depth.tif", ("depth (m)",), lambda rows: [depth[rows]], {"quantity": "depth"})]
    files = write_products(tmp_path, "f", data, valid, grid, report, raster, labels=labels, floats=floats)
    assert files[:5] == ["f.tif", "f.tfw", "f.depth.tif", "f.png", "f.pgw"]
    assert not _writer_threads()
    with rasterio.open(tmp_path / "f.tif") as ds:
        assert ds.tags()["kind"] == "test" and "verdict" not in ds.tags() and 'LOCAL_CS["plane f"' in ds.crs.to_wkt()
        assert read_world_file(tmp_path / "f.tfw") == ds.transform
    with rasterio.open(tmp_path / "f.depth.tif") as ds:
        assert ds.tags()["quantity"] == "depth" and ds.descriptions == ("depth (m)",)
        assert np.array_equal(ds.read(1), depth) and 'LOCAL_CS["plane f"' in ds.crs.to_wkt()
