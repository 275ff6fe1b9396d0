"""write_products writes the GeoTIFF in a thread while the view, DXF and reports are written
(issue 15 section 4): whatever fails, the call returns only once the GeoTIFF's writer has
finished, and raises what failed."""
from __future__ import annotations

import threading

import numpy as np
import pytest
import rasterio

from rectify.actions import output_grid, raster_report, write_products
from rectify.errors import RectifyError
from rectify.gsd_map import gsd_map
from rectify.settings import RasterSettings, SolveSettings
from rectify.solve import solve
from test_solve import grid_xy, pointset, rows_for, scene


def _products(raster):
    cam, shot = scene()
    sol = solve(pointset(rows_for(shot, grid_xy(), {0, 6, 28, 34, 17, 3, 31})), cam, (1600, 1200),
                SolveSettings(scale="1:50"))
    grid = output_grid(sol, raster, 0.05)
    data, valid = np.full(grid.shape + (3,), 90, np.uint8), np.ones(grid.shape, bool)
    return data, valid, grid, raster_report(sol, grid, raster, "f", gsd_map(sol.camera, sol.transform, grid))


def _writer_threads():
    return [t for t in threading.enumerate() if t.name.startswith("rectify ")]


def test_geotiff_failure_raised_after_the_side_outputs(tmp_path):
    raster = RasterSettings(gsd_m=0.05, formats=("tif", "png"))
    data, valid, grid, report = _products(raster)
    (tmp_path / "f.tif").mkdir()           # the GeoTIFF cannot be renamed into place
    (tmp_path / "f.tif" / "x").write_text("x")
    with pytest.raises((RectifyError, OSError)):
        write_products(tmp_path, "f", data, valid, grid, report, raster)
    assert not _writer_threads()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".") or p.name.endswith(".tmp")]


def test_side_output_failure_waits_for_the_geotiff(tmp_path):
    raster = RasterSettings(gsd_m=0.05, formats=("tif", "png"))
    data, valid, grid, report = _products(raster)
    (tmp_path / "f.report.json").mkdir()   # the JSON report cannot be renamed into place
    (tmp_path / "f.report.json" / "x").write_text("x")
    with pytest.raises((RectifyError, OSError)):
        write_products(tmp_path, "f", data, valid, grid, report, raster)
    assert not _writer_threads()
    with rasterio.open(tmp_path / "f.tif") as ds:     # complete: the writer finished before the raise
        assert ds.read(1).shape == grid.shape
