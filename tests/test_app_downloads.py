"""The names of the app's download buttons (rectify.app.downloads)."""

from __future__ import annotations

import pytest

from rectify.app.downloads import MIME, download_label


@pytest.mark.parametrize(
    ("name", "label"),
    [
        ("front.tif", "GeoTIFF"),
        ("front.relief.tif", "relief allowance map GeoTIFF"),
        ("front.sigma.tif", "sigma map GeoTIFF"),
        ("front.difference.tif", "difference GeoTIFF"),
        ("FRONT.RELIEF.TIF", "relief allowance map GeoTIFF"),
        ("front.pdf", "PDF drawing sheet"),
        ("front.elements.geojson", "elements GeoJSON"),
        ("front.xyz", ".xyz"),
    ],
)
def test_each_file_has_a_label_of_its_own(name, label):
    assert download_label(name) == label


def test_geotiffs_of_one_run_are_told_apart():
    names = ["f.tif", "f.relief.tif", "f.sigma.tif", "f.difference.tif"]
    assert len({download_label(n) for n in names}) == len(names)
    assert MIME[".tif"] == "image/tiff"
