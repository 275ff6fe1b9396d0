"""rectify/model/building.py: strict validation of [building] and the polygon helpers."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_model_support import IDS, box_table

from rectify.errors import SettingsError
from rectify.geometry import signed_area
from rectify.model.building import Building, self_intersection, triangulate

FACADES = set(IDS) | {"roof", "gable"}


def load(table, roof_ids=None):
    return Building.from_table(table, FACADES, "site/project.toml", roof_ids=roof_ids)


def test_valid_box():
    b = load(box_table(roof_facade="roof"), roof_ids={"roof"})
    assert b.footprint == ((0, 0), (12, 0), (12, 8), (0, 8))
    assert b.height == 6.0 and b.base == 0.0 and b.roof == "flat" and b.n_corners == 4
    assert [w.facade for w in b.walls] == list(IDS)
    assert b.wall_on_edge(2).facade == "north" and b.wall_on_edge(2).edge == (2, 3)
    assert b.facade_ids == (*IDS, "roof")
    assert not b.surveyed


def test_walls_sorted_by_edge_and_optional():
    t = box_table(wall=[{"facade": "west", "edge": [3, 0], "x_offset": 0.5}, {"facade": "south", "edge": [0, 1]}])
    b = load(t)
    assert [w.edge for w in b.walls] == [(0, 1), (3, 0)]
    assert b.wall_on_edge(1) is None
    assert b.walls[1].x_offset == 0.5
    grey = load(box_table(wall=[{"edge": [1, 2], "height": 4.0}]))
    assert grey.walls[0].facade is None and grey.walls[0].name == "edge 1-2"


def test_outline_normalised_counter_clockwise():
    cw = [[0, 0], [0, 6], [4, 9], [8, 6], [8, 0]]
    b = load(box_table(wall=[{"facade": "gable", "edge": [1, 2], "outline": cw}]))
    assert signed_area(b.walls[0].outline) > 0
    assert set(b.walls[0].outline) == {tuple(map(float, p)) for p in cw}


def _wall(k=0, **kw):
    def f(t):
        t["wall"][k].update(kw)

    return f


def _set(**kw):
    def f(t):
        t.update(kw)

    return f


def _drop(key):
    def f(t):
        del t[key]

    return f


BAD = [
    (_set(heigth=6), "key 'heigth'", "unknown key"),
    (_drop("height"), "key 'height'", "missing"),
    (_set(height=0), "key 'height'", "positive"),
    (_set(height=-2.0), "key 'height'", "positive"),
    (_set(height="6"), "key 'height'", "number"),
    (_set(height=True), "key 'height'", "number"),
    (_set(height=float("nan")), "key 'height'", "number"),
    (_set(base="0"), "key 'base'", "number"),
    (_set(footprint=[[0, 0], [0, 8], [12, 8], [12, 0]]), "key 'footprint'", "clockwise"),
    (_set(footprint=[[0, 0], [12, 8], [12, 0], [0, 8]]), "key 'footprint'", "self-intersecting"),
    (_set(footprint=[[0, 0], [12, 0]]), "key 'footprint'", "at least 3"),
    (_set(footprint=[[0, 0], [12, 0, 1], [12, 8], [0, 8]]), "key 'footprint'", "point #1"),
    (_set(footprint=[[0, 0], [12, 0], [12, 0], [0, 8]]), "key 'footprint'", "coincide"),
    (_set(footprint=[[0, 0], ["12", 0], [12, 8], [0, 8]]), "key 'footprint'", "point #1"),
    (_set(footprint="0,0 12,0 12,8"), "key 'footprint'", "list"),
    (_set(roof="gable"), "key 'roof'", "flat"),
    (_set(roof_facade="attic"), "key 'roof_facade'", "not a [[facade]] id"),
    (_set(roof_facade=3), "key 'roof_facade'", "string"),
    (_set(roof="none", roof_facade="roof"), "key 'roof_facade'", "flat"),
    (_set(wall={"facade": "south"}), "#1", "edge"),
    (_set(wall="south"), "key 'wall'", "[[building.wall]]"),
    (_wall(0, ofset=1.0), "[[building.wall]] #1 (facade 'south') key 'ofset'", "unknown key"),
    (_wall(1, facade="esat"), "[[building.wall]] #2 (facade 'esat') key 'facade'", "known ids"),
    (_wall(1, facade=7), "[[building.wall]] #2 key 'facade'", "string"),
    (_wall(2, edge=[4, 5]), "#3 (facade 'north') key 'edge'", "out of range"),
    (_wall(2, edge=[-1, 0]), "key 'edge'", "out of range"),
    (_wall(0, edge=[1, 0]), "key 'edge'", "edge = [0, 1]"),
    (_wall(0, edge=[0, 2]), "key 'edge'", "not a footprint edge"),
    (_wall(0, edge=[0.0, 1.0]), "key 'edge'", "integers"),
    (_wall(0, edge=[0, 1, 2]), "key 'edge'", "integers"),
    (_wall(1, edge=[0, 1]), "#2 (facade 'east') key 'edge'", "already has wall #1"),
    (_wall(1, facade="south"), "key 'facade'", "already on wall #1"),
    (_wall(0, x_offset="0"), "key 'x_offset'", "number"),
    (_wall(0, height=0.0), "key 'height'", "positive"),
    (_wall(0, placement="measured"), "key 'placement'", "surveyed"),
    (_wall(0, placement="surveyed", x_offset=0.0), "key 'x_offset'", "surveyed"),
    (_wall(0, height=5.0, outline=[[0, 0], [12, 0], [6, 5]]), "key 'outline'", "not both"),
    (_wall(0, outline=[[0, 0], [13, 0], [6, 5]]), "key 'outline'", "x_offset + edge length"),
    (_wall(0, outline=[[0, -1], [12, 0], [6, 5]]), "key 'outline'", "starts at Y = 0"),
    (_wall(0, outline=[[0, 0], [12, 6], [12, 0], [0, 6]]), "key 'outline'", "self-intersecting"),
    (_wall(0, outline=[[0, 0], [12, 0]]), "key 'outline'", "at least 3"),
    (_wall(0, outline=[[0, 0], [12, 0], [6, 0]]), "key 'outline'", "zero area"),
    (_drop("footprint"), "key 'footprint'", "surveyed"),
]


@pytest.mark.parametrize("mutate, where, what", BAD, ids=[f"{b[1]}:{b[2]}" for b in BAD])
def test_strict_errors_name_file_table_key(mutate, where, what):
    table = copy.deepcopy(box_table())
    mutate(table)
    with pytest.raises(SettingsError) as err:
        load(table)
    msg = str(err.value)
    assert msg.startswith("site/project.toml: "), msg
    assert "[building]" in msg or "[[building.wall]]" in msg, msg
    assert where in msg and what in msg, msg


def test_roof_facade_must_be_a_roof_and_not_a_wall():
    with pytest.raises(SettingsError, match="not marked roof = true"):
        load(box_table(roof_facade="gable"), roof_ids={"roof"})
    t = box_table(roof_facade="roof")
    t["wall"][0]["facade"] = "roof"
    with pytest.raises(SettingsError, match="roof facade"):
        load(t, roof_ids={"roof"})


def test_surveyed_walls_may_omit_the_footprint():
    t = box_table(wall=[{"facade": f, "edge": [k, (k + 1) % 4], "placement": "surveyed"} for k, f in enumerate(IDS)])
    del t["footprint"]
    b = load(t)
    assert b.footprint is None and b.n_corners == 4 and b.surveyed
    t["wall"][2]["placement"] = "footprint"
    with pytest.raises(SettingsError, match=r"edges without one: \[2, 3\]"):
        load(t)


def test_not_a_table():
    with pytest.raises(SettingsError, match="must be a table"):
        load([1, 2])


# ---- polygon helpers ------------------------------------------------------------------
L_SHAPE = [(0, 0), (10, 0), (10, 4), (4, 4), (4, 9), (0, 9)]
COMB = [
    (0, 0),
    (9, 0),
    (9, 5),
    (8, 5),
    (8, 1),
    (6, 1),
    (6, 5),
    (5, 5),
    (5, 1),
    (3, 1),
    (3, 5),
    (2, 5),
    (2, 1),
    (1, 1),
    (1, 5),
    (0, 5),
]


@pytest.mark.parametrize("poly", [L_SHAPE, COMB, L_SHAPE[::-1], [(0, 0), (5, 0), (10, 0), (10, 3), (0, 3)]])
def test_triangulate_concave_polygons(poly):
    p = np.array(poly, float)
    tris = triangulate(p)
    areas = [signed_area(p[t]) for t in tris]
    assert all(a > 0 for a in areas)  # every triangle counter-clockwise
    assert sum(areas) == pytest.approx(abs(signed_area(p)), rel=1e-12)
    assert len(tris) <= len(p) - 2
    # independent check: each triangle's centroid is inside the polygon (cv2 point test)
    import cv2

    for t in tris:
        c = p[t].mean(axis=0)
        assert cv2.pointPolygonTest(p.astype(np.float32), (float(c[0]), float(c[1])), False) > 0


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0.2, 10.0), st.floats(0, 2 * math.pi)),
        min_size=3,
        max_size=14,
        unique_by=lambda t: round(t[1], 2),
    )
)
def test_triangulate_star_polygons(polar):
    """Random polygons sorted by angle (simple ones kept): the triangles tile the polygon."""
    polar = sorted(polar, key=lambda t: t[1])
    p = np.array([(r * math.cos(a), r * math.sin(a)) for r, a in polar])
    if abs(signed_area(p)) < 1e-6 or self_intersection(p) is not None:
        return
    tris = triangulate(p)
    assert sum(signed_area(p[t]) for t in tris) == pytest.approx(abs(signed_area(p)), rel=1e-9, abs=1e-9)
    assert all(signed_area(p[t]) > 0 for t in tris)


def test_self_intersection():
    assert self_intersection(L_SHAPE) is None
    assert self_intersection([(0, 0), (2, 2), (2, 0), (0, 2)]) == (0, 2)
    assert self_intersection([(0, 0), (4, 0), (4, 4), (2, 0), (0, 4)]) is not None  # touches an edge


@pytest.mark.parametrize(
    "change, needle",
    [
        (
            {"footprint": [[0, 0], [1e200, 0], [12, 8], [0, 8]]},
            "key 'footprint': point #1 is 1e+200, beyond the bound of ±1e+08 m",
        ),
        ({"footprint": [[0, 0], [12, -(10**400)], [12, 8], [0, 8]]}, "key 'footprint': point #1 is"),
        ({"footprint": [[0, 0], [12, 0], [12, math.inf], [0, 8]]}, "not a finite number"),
        ({"base": -1e300}, "key 'base' is -1e+300, beyond the bound of ±1e+08 m"),
        ({"height": 1e30}, "key 'height' is 1e+30, beyond the bound of ±1e+07 m"),
        ({"wall": [{"facade": "south", "edge": [0, 1], "x_offset": 10**400}]}, "key 'x_offset' is"),
    ],
)
def test_site_coordinates_are_bounded(change, needle):
    """F7 for the [building] table: a footprint corner or base is a site coordinate
    (rectify.bounds.MAX_SITE_M), heights and offsets facade lengths (MAX_FACADE_M); beyond,
    or not finite, one SettingsError naming the file, the key and the bound."""
    t = dict(box_table(), **change)
    with pytest.raises(SettingsError, match="site/project.toml") as err:
        load(t)
    assert needle in str(err.value) and "\n" not in str(err.value)
    assert len(str(err.value)) < 300


def test_utm_footprint_within_the_bound():
    t = box_table()
    t["footprint"] = [[32512345.0 + x, 5801234.0 + y] for x, y in t["footprint"]]
    assert load(t).footprint[0] == (32512345.0, 5801234.0)
