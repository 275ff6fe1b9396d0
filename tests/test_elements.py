"""Facade elements: the model's validation, and the round trip through every format
(GeoJSON -> DXF -> Shapefile -> GeoJSON); each format's own tests are tests/test_formats_*.py."""

from __future__ import annotations

import math

import ezdxf
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rectify.elements import Element, Elements, points_in_polygon, signed_area
from rectify.errors import ElementsError, RectifyError
from rectify.formats.dxf_elements import read_dxf_elements
from rectify.formats.geojson import read_geojson, write_geojson
from rectify.formats.report_json import report_from_dict
from rectify.formats.shapefile import read_shapefile, write_shapefile
from rectify.grid import OutputGrid
from rectify.writers.dxf import write_facade_dxf

SQUARE_CW = [(1, 1), (1, 2), (2, 2), (2, 1)]


# ---------------------------------------------------------------- the model
def test_polygons_normalised_counter_clockwise_first_vertex_kept():
    e = Element("a", "L", "polygon", SQUARE_CW + [SQUARE_CW[0]])
    assert e.coords.tolist() == [[1, 1], [2, 1], [2, 2], [1, 2]]
    assert signed_area(e.coords) == pytest.approx(1.0)
    assert not e.coords.flags.writeable
    assert e.closed_coords.shape == (5, 2)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(coords=[(0, 0), (1, 0)]), "at least 3"),
        (dict(coords=[(0, 0), (1, 1), (2, 2)]), "zero area"),
        (dict(coords=[(0, 0), (1, np.nan), (1, 1)]), "vertex 1 is not finite"),
        (dict(coords=[(0, 0, 0), (1, 0, 0), (1, 1, 0)]), "shape (N, 2)"),
        (dict(id=" a"), "surrounding spaces"),
        (dict(id="a\nb"), "control character"),
        (dict(id=""), "non-empty"),
        (dict(layer=None), "layer must be text"),
        (dict(kind="point"), "kind 'point'"),
        (dict(properties={"id": "x"}), "attribute of the element"),
        (dict(properties={"when": object()}), "cannot be stored"),
    ],
)
def test_element_validation(kwargs, needle):
    args = dict(id="a", layer="L", kind="polygon", coords=SQUARE_CW, properties={}) | kwargs
    with pytest.raises(ElementsError, match=None) as exc:
        Element(**args)
    assert needle in str(exc.value)
    assert isinstance(exc.value, RectifyError) and isinstance(exc.value, ValueError)


def test_line_needs_two_vertices_and_duplicate_ids_refused():
    with pytest.raises(ElementsError, match="at least 2"):
        Element("a", "L", "line", [(0, 0)])
    e = Element("a", "L", "line", [(0, 0), (1, 0)])
    with pytest.raises(ElementsError, match="'a' is used twice.*0 and 1"):
        Elements((e, e))


def test_label_point_inside_concave_polygons_and_half_way_along_lines():
    u = Element("u", "L", "polygon", [(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)])
    c = u.label_point()
    assert points_in_polygon(c, u.coords)[0], c  # the centroid (1.5, 1.3) lies in the notch
    line = Element("l", "L", "line", [(0, 0), (4, 0), (4, 2)])
    assert line.label_point() == pytest.approx([3, 0])
    assert Element("s", "L", "polygon", SQUARE_CW).label_point() == pytest.approx([1.5, 1.5])


# ---------------------------------------------------------------- the round trip of the issue
_name_chars = st.characters(blacklist_categories=("Cc", "Cs", "Zl", "Zp", "Co", "Cn"))
names = st.text(_name_chars, min_size=1, max_size=12).map(str.strip).filter(bool)


@st.composite
def element_sets(draw):
    n = draw(st.integers(1, 6))
    ids = draw(st.lists(names, min_size=n, max_size=n, unique=True))
    layers = draw(st.lists(names, min_size=1, max_size=3))
    out = []
    for eid in ids:
        centre = draw(st.tuples(st.floats(-50, 50), st.floats(-20, 60)))
        kind = draw(st.sampled_from(["polygon", "line"]))
        m = draw(st.integers(3 if kind == "polygon" else 2, 9))
        if kind == "polygon":  # a star-shaped ring: simple, never degenerate
            ang = np.sort(draw(st.lists(st.floats(0, 2 * math.pi - 0.01), min_size=m, max_size=m, unique=True)))
            if np.ptp(ang) < 0.5 or np.diff(ang).min() < 1e-3:
                ang = np.linspace(0, 2 * math.pi, m, endpoint=False)
            rad = np.array(draw(st.lists(st.floats(0.05, 3.0), min_size=m, max_size=m)))
            xy = np.c_[centre[0] + rad * np.cos(ang), centre[1] + rad * np.sin(ang)]
            if draw(st.booleans()):
                xy = xy[::-1]  # clockwise input
        else:
            xy = np.array(draw(st.lists(st.tuples(st.floats(-60, 60), st.floats(-30, 70)), min_size=m, max_size=m)))
        props = {"note": draw(st.text(max_size=20))} if draw(st.booleans()) else {}
        out.append(Element(eid, draw(st.sampled_from(layers)), kind, xy, props))
    return Elements(tuple(out))


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
)
@given(els=element_sets(), units=st.sampled_from(["m", "mm"]))
def test_round_trip_geojson_dxf_shapefile_geojson(tmp_path, els, units):
    write_geojson(els, tmp_path / "in.geojson")
    a = read_geojson(tmp_path / "in.geojson")
    write_facade_dxf(
        tmp_path / "f.dxf",
        report_from_dict({}),
        OutputGrid.from_extent(-60, -30, 60, 70, 0.1),
        None,
        elements=a,
        units=units,
    )
    assert not ezdxf.readfile(tmp_path / "f.dxf").audit().has_errors
    b = read_dxf_elements(tmp_path / "f.dxf")
    write_shapefile(b, tmp_path / "s")
    c = read_shapefile(tmp_path / "s")
    write_geojson(c, tmp_path / "out.geojson")
    d = read_geojson(tmp_path / "out.geojson")
    assert sorted(d.ids) == sorted(els.ids)
    for e in els:
        got = d[e.id]
        assert (got.layer, got.kind) == (e.layer, e.kind)
        assert got.coords.shape == e.coords.shape
        assert np.abs(got.coords - e.coords).max() <= 1e-6
        assert got.properties.get("note", "") == e.properties.get("note", "").rstrip(" \x00")
