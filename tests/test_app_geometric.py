"""rectify.app.geometric: the app's tables -> the library's geometric inputs, and the solve."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rectify.app import geometric as geo
from rectify.app import state as sup
from rectify.errors import PointsError, SettingsError
from rectify.geometric.inputs import FacadeLine, KnownDistance, KnownRectangle, MeasuredDistance

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def sample_facade(mode: str) -> dict:
    """The sample facade with lines (rows / columns of its target grid) or distances."""
    f = sup.facade_from_files("s", SAMPLES / "facade.jpg", SAMPLES / "facade_points.csv", SAMPLES / "camera.json")
    xy = {r["id"]: r for r in f["rows"]}
    f["mode"] = mode
    if mode == "lines":
        pairs = [
            ("T01", "T06", "h"),
            ("T19", "T24", "h"),
            ("T13", "T18", "h"),
            ("T01", "T19", "v"),
            ("T06", "T24", "v"),
            ("T03", "T15", "v"),
        ]
        f["lines"] = [
            {
                "id": f"{a}-{b}",
                "x1_px": xy[a]["x_px"],
                "y1_px": xy[a]["y_px"],
                "x2_px": xy[b]["x_px"],
                "y2_px": xy[b]["y_px"],
                "direction": d,
            }
            for a, b, d in pairs
        ]
        f["geo_scale"] = {
            **geo.default_scale(),
            "a": "T19",
            "b": "T24",
            "metres": round(xy["T24"]["X"] - xy["T19"]["X"], 4),
        }
    else:
        ids = ["T19", "T24", "T06", "T01", "T22"]
        f["distances"] = [
            {
                "from": a,
                "to": b,
                "sigma_m": 0.002,
                "distance_m": round(math.hypot(xy[a]["X"] - xy[b]["X"], xy[a]["Y"] - xy[b]["Y"]), 4),
            }
            for i, a in enumerate(ids)
            for b in ids[i + 1 :]
        ]
    return f


# ---------------------------------------------------------------------------- lines
def test_two_clicks_make_a_line():
    f = sup.new_facade("f")
    assert geo.add_line_click(f, (10.5, 20.25), "h") is None
    assert f["line_start"] == [10.5, 20.25] and f["lines"] == []
    row = geo.add_line_click(f, np.array([300.0, 22.0]), "horizontal")
    assert row == {"id": "L1", "x1_px": 10.5, "y1_px": 20.25, "x2_px": 300.0, "y2_px": 22.0, "direction": "h"}
    assert f["lines"] == [row] and f["line_start"] is None
    geo.add_line_click(f, (5, 5), "v")
    assert geo.add_line_click(f, (6, 400), "v")["id"] == "L2"
    with pytest.raises(PointsError, match="direction 'x'"):
        geo.add_line_click(f, (1, 1), "x")


def test_clicked_line_in_the_raw_frame():
    from rectify.formats.photo import display_to_raw

    f = sup.new_facade("f")
    geo.add_line_click(f, (100.0, 50.0), "h")
    geo.add_line_click(f, (700.0, 60.0), "h")
    # upright photo: raw = display
    (ln,) = geo.lines_from_rows(f["lines"])
    assert ln == FacadeLine("L1", 100.0, 50.0, 700.0, 60.0, "h", line=1)
    # EXIF 6 (raw 1600 x 2400 shown 2400 x 1600): each end as display_to_raw puts it
    (ln,) = geo.lines_from_rows(f["lines"], 6, (1600, 2400))
    ends = display_to_raw(np.array([[100.0, 50.0], [700.0, 60.0]]), 6, 1600, 2400)
    np.testing.assert_array_equal([[ln.u1, ln.v1], [ln.u2, ln.v2]], ends)
    # shown turned 90 degrees clockwise: display (x, y) is raw (u, v) = (y, H_raw - 1 - x)
    assert (ln.u1, ln.v1, ln.u2, ln.v2) == (50.0, 2399 - 100.0, 60.0, 2399 - 700.0)


def test_line_table_errors_name_the_row():
    recs = [
        {"id": "a", "x1_px": 1, "y1_px": 2, "x2_px": 3, "y2_px": 4, "direction": "H"},
        {"id": None, "x1_px": None, "y1_px": None, "x2_px": None, "y2_px": None, "direction": None},
    ]
    assert geo.clean_line_rows(recs) == [
        {"id": "a", "x1_px": 1.0, "y1_px": 2.0, "x2_px": 3.0, "y2_px": 4.0, "direction": "h"}
    ]
    with pytest.raises(PointsError, match="lines table, row 2: direction 'q'"):
        geo.clean_line_rows([recs[0], {**recs[0], "direction": "q"}])
    with pytest.raises(PointsError, match="lines table, row 1: y2_px = 'abc' is not a number"):
        geo.clean_line_rows([{**recs[0], "y2_px": "abc"}])
    with pytest.raises(PointsError, match="lines table, row 2: id 'a' is already used in row 1"):
        geo.lines_from_rows(geo.clean_line_rows([recs[0], recs[0]]))
    with pytest.raises(PointsError, match="lines table, row 1: the id is empty"):
        geo.lines_from_rows(geo.clean_line_rows([{**recs[0], "id": ""}]))


def test_scale_from_form():
    pixels = [("A", 1.0, 2.0), ("B", 11.0, 2.0), ("C", 11.0, 9.0), ("D", 1.0, 9.0)]
    d = geo.scale_from_form({"kind": "distance", "a": "A", "b": "B", "metres": 2.5}, pixels)
    assert d == KnownDistance((1.0, 2.0), (11.0, 2.0), 2.5, ids=("A", "B"))
    r = geo.scale_from_form({"kind": "rectangle", "ids": "A, B;C,D", "width": 1.2, "height": "0,8"}, pixels)
    assert r == KnownRectangle(((1.0, 2.0), (11.0, 2.0), (11.0, 9.0), (1.0, 9.0)), 1.2, 0.8, ids=("A", "B", "C", "D"))
    with pytest.raises(SettingsError, match="point\\(s\\) 'Z' are not marked; the marked points are A, B, C, D"):
        geo.scale_from_form({"kind": "distance", "a": "A", "b": "Z", "metres": 2.5}, pixels)
    with pytest.raises(PointsError, match="metres must be positive"):
        geo.scale_from_form({"kind": "distance", "a": "A", "b": "B", "metres": 0}, pixels)
    with pytest.raises(SettingsError, match="four different point ids"):
        geo.scale_from_form({"kind": "rectangle", "ids": "A,B,C", "width": 1, "height": 1}, pixels)


def test_pixels_of_marked_points_in_the_raw_frame():
    rows = [
        {"id": "A", "X": None, "Y": None, "role": "control", "x_px": 10.0, "y_px": 20.0},
        {"id": "B", "X": 1.0, "Y": 2.0, "role": "control", "x_px": None, "y_px": None},
    ]
    assert geo.pixels_from_rows(rows) == [("A", 10.0, 20.0)]
    assert geo.pixels_from_rows(rows, 3, (100, 50)) == [("A", 89.0, 29.0)]  # rotated 180 degrees


# ---------------------------------------------------------------------------- distances
def test_distance_table_to_measured_distances():
    recs = [
        {"from": "A", "to": "B", "distance_m": 3.2, "sigma_m": None},
        {"from": " B ", "to": "C", "distance_m": "2,5", "sigma_m": 0.003},
        {"from": None, "to": None, "distance_m": float("nan"), "sigma_m": None},
    ]
    out = geo.distances_from_rows(recs)
    assert out == [MeasuredDistance("A", "B", 3.2, None, line=1), MeasuredDistance("B", "C", 2.5, 0.003, line=2)]
    assert geo.distances_from_rows(geo.distance_rows(out)) == out  # round trip
    bad = [
        ({"from": "A", "to": "A", "distance_m": 1}, "row 1: a distance from A to itself"),
        ({"from": "A", "to": "", "distance_m": 1}, "row 1: from and to must name two marked points"),
        ({"from": "A", "to": "B", "distance_m": -1}, "row 1: distance_m must be positive"),
        ({"from": "A", "to": "B", "distance_m": "x"}, "row 1: distance_m = 'x' is not a number"),
        ({"from": "A", "to": "B", "distance_m": None}, "row 1: distance_m is empty"),
    ]
    for rec, msg in bad:
        with pytest.raises(PointsError, match="distances table, " + msg):
            geo.distances_from_rows([rec])
    with pytest.raises(PointsError, match="row 2: distance B-A is already given in row 1"):
        geo.distances_from_rows([{"from": "A", "to": "B", "distance_m": 1}, {"from": "B", "to": "A", "distance_m": 1}])


# ---------------------------------------------------------------------------- solve (the sample facade)
def _camera(f, tmp_path):
    return sup.camera_from_choice(f["camera"], f["raw_size"], tmp_path)


def test_solve_from_lines_on_the_sample(tmp_path):
    from rectify.solution import SolveSettings

    f = sample_facade("lines")
    sol, report, extra = geo.solve_geometric(f, _camera(f, tmp_path), SolveSettings(scale="1:50"))
    assert report["verdict"] == "pass" and extra["geometric"]["scale"]["kind"] == "distance"
    # the check targets (not used) land within 1 % of the facade size; origin = T19
    xy = {r["id"]: r for r in f["rows"]}
    o = np.array([xy["T19"]["X"], xy["T19"]["Y"]])
    for pid in ("T08", "T09", "T11", "T15", "T16", "T20"):
        r = xy[pid]
        got = sol.transform(sol.camera.undistort(np.array([[r["x_px"], r["y_px"]]])))[0]
        assert np.hypot(*(got - (np.array([r["X"], r["Y"]]) - o))) < 0.01 * 11.4, pid


def test_solve_from_distances_on_the_sample(tmp_path):
    from rectify.solution import SolveSettings

    f = sample_facade("distances")
    sol, report, extra = geo.solve_geometric(f, _camera(f, tmp_path), SolveSettings(scale="1:50"))
    rows = geo.distance_residual_rows(report)
    assert len(rows) == 10 and all(abs(r["residual (mm)"]) < 2 for r in rows)
    assert report["verdict"] == "pass" and extra["geometric"]["n_distances"] == 10
    f["distances"] = f["distances"][:4]
    with pytest.raises(PointsError, match="4 distance\\(s\\)"):
        geo.solve_geometric(f, None, SolveSettings(scale="1:50"))
    f["mode"] = "points"
    with pytest.raises(SettingsError, match="not geometric"):
        geo.solve_geometric(f, None, SolveSettings(scale="1:50"))
