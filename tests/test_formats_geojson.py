"""Tests for rectify.formats.geojson: facade elements as GeoJSON, round trip and refusals."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rectify.elements import Element, Elements
from rectify.errors import ElementsError, InputFileError, RectifyError
from rectify.formats.geojson import read_geojson, read_planes_geojson, write_geojson, write_planes_geojson
from rectify.geometry import signed_area
from rectify.surface.stepped import SteppedPart


def sample() -> Elements:
    return Elements(
        (
            Element("W1", "window", "polygon", [(1, 1), (2, 1), (2, 2.5), (1, 2.5)], {"note": "sash\nrotten", "n": 3}),
            Element("S-ü/1", "stone <lime>", "polygon", [(3, 1), (5, 1), (5, 3), (4, 3), (4, 2), (3, 2)]),
            Element("P1", "downpipe", "line", [(6, 0), (6, 7.5), (6.2, 7.8)], {"material": "zinc"}),
        )
    )


def write_json(path, obj):
    path.write_text(json.dumps(obj))
    return path


def fc(*features):
    return {"type": "FeatureCollection", "features": list(features)}


def feat(geometry, **props):
    return {"type": "Feature", "geometry": geometry, "properties": props}


def poly(ring):
    return {"type": "Polygon", "coordinates": [ring]}


# ---------------------------------------------------------------- GeoJSON
def test_geojson_round_trip_exact(tmp_path):
    els = sample()
    write_geojson(els, tmp_path / "e.geojson", name="south")
    doc = json.loads((tmp_path / "e.geojson").read_text(encoding="utf-8"))
    assert doc["name"] == "south" and "crs" not in doc
    assert doc["features"][0]["geometry"]["coordinates"][0][0] == doc["features"][0]["geometry"]["coordinates"][0][-1]
    assert doc["features"][1]["properties"]["id"] == "S-ü/1"
    back = read_geojson(tmp_path / "e.geojson")
    assert list(back) == list(els)
    assert back["W1"].properties["note"] == "sash\nrotten" and back["W1"].properties["n"] == 3


def test_geojson_accepts_single_part_multi_feature_id_and_z(tmp_path):
    p = write_json(
        tmp_path / "q.geojson",
        fc(
            {
                "type": "Feature",
                "id": 7,
                "properties": {"layer": "door"},
                "geometry": {"type": "MultiPolygon", "coordinates": [[[[0, 0, 5], [1, 0, 5], [1, 2, 5], [0, 0, 5]]]]},
            },
            feat({"type": "MultiLineString", "coordinates": [[[0, 0], [0, 1]]]}, id="r", layer="rail", height=1.1),
        ),
    )
    els = read_geojson(p)
    assert els.ids == ("7", "r")
    assert els["7"].coords.tolist() == [[0, 0], [1, 0], [1, 2]]
    assert els["r"].kind == "line" and els["r"].properties == {"height": 1.1}


@pytest.mark.parametrize(
    "content, needles",
    [
        ('{"type": "FeatureCollection", "features": [', ["not valid JSON", "line 1"]),
        (
            fc(
                feat(poly([[0, 0], [1, 0], [1, 1]]), id="a", layer="L"), feat(poly([[0, 0], [1, 0], [1, 1]]), layer="L")
            ),
            ["features[1]", "no 'id'"],
        ),
        (fc(feat(poly([[0, 0], [1, 0], [1, 1]]), id="a")), ["features[0]", "'a'", "no 'layer'"]),
        (
            fc(
                feat(poly([[0, 0], [1, 0], [1, 1]]), id="a", layer="L"),
                feat(poly([[0, 0], [2, 0], [2, 1]]), id="b", layer="L"),
                feat(poly([[0, 0], [3, 0], [3, 1]]), id="a", layer="M"),
            ),
            ["features[0] and features[2]", "'a'"],
        ),
        (
            fc(feat({"type": "Point", "coordinates": [1, 2]}, id="p", layer="L")),
            ["features[0]", "'Point'", "not supported"],
        ),
        (
            fc(
                feat(
                    {"type": "MultiPolygon", "coordinates": [[[[0, 0], [1, 0], [1, 1]]], [[[5, 5], [6, 5], [6, 6]]]]},
                    id="m",
                    layer="L",
                )
            ),
            ["features[0]", "2 parts"],
        ),
        (
            fc(
                feat(
                    {"type": "Polygon", "coordinates": [[[0, 0], [4, 0], [4, 4]], [[1, 1], [2, 1], [2, 2]]]},
                    id="h",
                    layer="L",
                )
            ),
            ["hole"],
        ),
        (fc(feat(poly([[0, 0], [1, 0]]), id="t", layer="L")), ["features[0]", "at least 3"]),
        (fc(feat(poly([[0, 0], [1, "x"], [1, 1]]), id="t", layer="L")), ["features[0]", "position 1"]),
        (fc(feat(None, id="g", layer="L")), ["features[0]", "no geometry"]),
        ({"type": "Polygon", "coordinates": []}, ["FeatureCollection"]),
    ],
)
def test_bad_geojson_names_file_and_feature(tmp_path, content, needles):
    p = tmp_path / "bad.geojson"
    p.write_text(content if isinstance(content, str) else json.dumps(content))
    with pytest.raises(RectifyError) as exc:
        read_geojson(p)
    msg = str(exc.value)
    assert "bad.geojson" in msg and "\n" not in msg
    for n in needles:
        assert n in msg, msg


def test_nan_coordinates_and_missing_file(tmp_path):
    p = tmp_path / "nan.geojson"
    p.write_text(
        '{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"id":"a","layer":"L"},'
        '"geometry":{"type":"LineString","coordinates":[[0,0],[NaN,1]]}}]}'
    )
    with pytest.raises(ElementsError, match=r"nan.geojson: features\[0\].*not finite"):
        read_geojson(p)
    with pytest.raises(InputFileError, match="no such file"):
        read_geojson(tmp_path / "nothere.geojson")


@settings(max_examples=40, deadline=None)
@given(
    corners=st.lists(
        st.tuples(st.floats(-1e3, 1e3, allow_nan=False), st.floats(-1e3, 1e3, allow_nan=False)), min_size=3, max_size=8
    ),
    depth=st.floats(-50.0, 50.0, allow_nan=False),
)
def test_planes_geojson_round_trip_exact(tmp_path_factory, corners, depth):
    """Stepped parts written by write_planes_geojson read back bit for bit by read_planes_geojson
    (the polygon a convex hull of the drawn corners: a part the reader accepts)."""
    hull = cv2.convexHull(np.array(corners, np.float64).astype(np.float32)).reshape(-1, 2).astype(np.float64)
    if len(hull) < 3 or abs(signed_area(hull)) <= 1e-6:
        return
    parts = (SteppedPart("B1", hull, depth), SteppedPart("R 2", hull + 0.5, -0.25))
    path = tmp_path_factory.mktemp("planes") / "p.geojson"
    write_planes_geojson(parts, path, name="south")
    back = read_planes_geojson(path)
    assert [p.id for p in back] == ["B1", "R 2"]
    for a, b in zip(parts, back):
        assert a.depth_m == b.depth_m and np.array_equal(a.polygon, b.polygon)
