"""Tests for rectify.formats.shapefile: facade elements as ESRI Shapefiles (pyshp)."""

from __future__ import annotations

import numpy as np
import pytest
import shapefile

from rectify.elements import Element, Elements, signed_area
from rectify.errors import ElementsError, InputFileError
from rectify.formats.shapefile import dbf_field_names, read_shapefile, shapefile_paths, write_shapefile


def sample() -> Elements:
    return Elements(
        (
            Element("W1", "window", "polygon", [(1, 1), (2, 1), (2, 2.5), (1, 2.5)], {"note": "sash\nrotten", "n": 3}),
            Element("S-ü/1", "stone <lime>", "polygon", [(3, 1), (5, 1), (5, 3), (4, 3), (4, 2), (3, 2)]),
            Element("P1", "downpipe", "line", [(6, 0), (6, 7.5), (6.2, 7.8)], {"material": "zinc"}),
        )
    )


# ---------------------------------------------------------------- Shapefile
def test_shapefile_round_trip_files_orientation_and_crs(tmp_path):
    els = sample()
    files = write_shapefile(els, tmp_path / "south", crs_name="facade south")
    names = sorted(p.rsplit("/", 1)[1] for p in files)
    assert names == sorted(f"south_{k}.{e}" for k in ("polygons", "lines") for e in ("shp", "shx", "dbf", "cpg", "prj"))
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert (tmp_path / "south_polygons.prj").read_text().startswith('LOCAL_CS["facade south"')
    with shapefile.Reader(str(tmp_path / "south_polygons.shp")) as r:
        assert r.shapeType == shapefile.POLYGON and len(r) == 2
        ring = np.array(r.shape(0).points)
        assert np.array_equal(ring[0], ring[-1]) and signed_area(ring[:-1]) < 0  # clockwise, as ESRI wants
        assert [f[0] for f in r.fields[1:]] == ["id", "layer", "note", "n"]
    back = read_shapefile(tmp_path / "south")  # the stem reads both sets
    assert sorted(back.ids) == sorted(els.ids)
    for e in els:
        b = back[e.id]
        assert (b.layer, b.kind) == (e.layer, e.kind) and np.array_equal(b.coords, e.coords)
    assert back["W1"].properties == {"note": "sash\nrotten", "n": "3"}  # text, as documented
    assert read_shapefile(tmp_path / "south_lines.shp").ids == ("P1",)


def test_shapefile_limits_and_field_names(tmp_path):
    assert dbf_field_names(["restoration_note", "restoration_date", "Höhe", "1st", "ID"]) == {
        "restoration_note": "restoratio",
        "restoration_date": "restorat_2",
        "Höhe": "Hohe",
        "1st": "f1st",
        "ID": "ID_2",
    }
    long = Elements((Element("a", "L", "line", [(0, 0), (1, 1)], {"note": "x" * 300}),))
    with pytest.raises(ElementsError, match="element a: note is 300 bytes.*254"):
        write_shapefile(long, tmp_path / "long")
    assert not list(tmp_path.iterdir())
    assert shapefile_paths(tmp_path / "x.shp")["line"].endswith("x_lines.shp")


def test_shapefile_without_id_field_refused(tmp_path):
    w = shapefile.Writer(str(tmp_path / "foreign"), shapeType=shapefile.POLYGON)
    w.field("name", "C", size=10)
    w.poly([[(0, 0), (0, 1), (1, 1), (0, 0)]])
    w.record("x")
    w.close()
    with pytest.raises(ElementsError, match="foreign.shp: has no 'id' attribute"):
        read_shapefile(tmp_path / "foreign.shp")
    with pytest.raises(InputFileError, match="no such file"):
        read_shapefile(tmp_path / "nothing")
