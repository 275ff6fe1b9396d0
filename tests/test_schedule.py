"""rectify batch schedules the longest facade first (rectify.batch.schedule): the cost of a facade
from its photos' headers (pixels, never decoded), the photo count and its output pixels."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rectify.batch import schedule
from rectify.batch.entries import FacadeEntry, PhotoEntry
from rectify.batch.facade import FacadeTask
from rectify.settings import RasterSettings, SolveSettings
from rectify.synthetic import points_csv_text


def _photo(tmp_path, name, width, height):
    path = tmp_path / f"{name}.png"
    cv2.imwrite(str(path), np.zeros((height, width), np.uint8))
    return str(path)


def _points(tmp_path, name, x1, y1):
    """Four control points spanning (0, 0) - (x1, y1) m and one ignored point far away."""
    rows = [
        {"id": f"p{i}", "x_px": 10.0 * i, "y_px": 5.0 * i, "X": X, "Y": Y, "role": "control"}
        for i, (X, Y) in enumerate([(0, 0), (x1, 0), (x1, y1), (0, y1)])
    ]
    rows.append({"id": "far", "x_px": 1.0, "y_px": 2.0, "X": 500.0, "Y": 500.0, "role": "off"})
    path = tmp_path / f"{name}.csv"
    path.write_text(points_csv_text(rows))
    return str(path)


def _task(tmp_path, fid, photos, points=None, gsd=None, extent=None, scale=None):
    entries = tuple(PhotoEntry(image=img, points=points or str(tmp_path / "none.csv")) for img in photos)
    return FacadeTask(
        facade=FacadeEntry(id=fid, photos=entries),
        cameras={},
        raster=RasterSettings(gsd_m=gsd, extent=extent),
        solve=SolveSettings(scale=scale),
        points_frame="raw",
        out_dir=str(tmp_path / fid),
        key=fid,
    )


def test_photo_pixels_from_the_header_and_unreadable_photos_count_nothing(tmp_path):
    assert schedule.photo_pixels(_photo(tmp_path, "a", 300, 200)) == 60_000
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"\0" * 5000)
    assert schedule.photo_pixels(str(bad)) == 0
    assert schedule.photo_pixels(str(tmp_path / "gone.jpg")) == 0


def test_output_pixels_from_extent_or_points_and_gsd(tmp_path):
    img = _photo(tmp_path, "a", 300, 200)
    given = _task(tmp_path, "g", [img], gsd=0.01, extent=(0.0, 0.0, 4.0, 2.0))
    assert schedule.output_pixels(given, [60_000]) == pytest.approx(400 * 200)
    # The points' extent (the "off" point left out) plus the margin, at the design GSD of 1:50 (5 mm).
    pts = _points(tmp_path, "p", 4.0, 2.0)
    auto = _task(tmp_path, "a", [img], points=pts, scale="1:50")
    pad = 0.05 * 4.0
    assert schedule.output_pixels(auto, [60_000]) == pytest.approx((4.0 + 2 * pad) * (2.0 + 2 * pad) / 0.005**2)
    # Neither GSD nor scale: about one photo.
    assert schedule.output_pixels(_task(tmp_path, "n", [img], points=pts), [60_000]) == 60_000
    # Points that cannot be read here and no extent: about one photo too.
    assert schedule.output_pixels(_task(tmp_path, "u", [img], gsd=0.01), [60_000]) == 60_000


def test_longest_first_mosaics_and_large_outputs_first_ties_in_order(tmp_path):
    small, big = _photo(tmp_path, "s", 200, 100), _photo(tmp_path, "b", 400, 300)
    box = (0.0, 0.0, 2.0, 1.0)
    tasks = [
        _task(tmp_path, "a", [small], gsd=0.01, extent=box),  # 20,000 + 1.7 x 20,000
        _task(tmp_path, "b", [big], gsd=0.01, extent=box),  # 120,000 + 1.7 x 20,000
        _task(tmp_path, "fine", [small], gsd=0.002, extent=box),  # output 500,000 px
        _task(tmp_path, "m", [small, small], gsd=0.01, extent=box),  # a mosaic of two small ones
        _task(tmp_path, "d", [small], gsd=0.01, extent=box),  # the same as "a"
        _task(tmp_path, "e", [], gsd=0.01, extent=box),
        _task(tmp_path, "gone", [str(tmp_path / "gone.jpg")], gsd=0.01, extent=box),
    ]
    work = {t.facade.id: schedule.facade_work(t) for t in tasks}
    assert work["m"] == pytest.approx(2 * 20_000 + (2 * schedule.OUTPUT_WEIGHT + schedule.MOSAIC_WEIGHT) * 20_000)
    assert work["m"] > 2 * work["a"]
    order = [t.facade.id for t in schedule.longest_first(tasks)]
    assert order == ["fine", "m", "b", "a", "d", "gone", "e"]
