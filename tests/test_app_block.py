"""rectify.app.block: the block's photos and marks in a facade, its inputs to the library, and
what the page draws of the adjusted block (ties, control residuals), on photos rendered with
the truth (tests/app_block_scene.py)."""

from __future__ import annotations

import numpy as np
import pytest
from app_block_scene import CHECK, CONTROL, block_project, photo_bytes, scene_files, seen_in, true_pixel

from rectify.actions.block import rectify_block
from rectify.app import block as ab
from rectify.app import state as sup
from rectify.errors import PointsError, RectifyError, SettingsError
from rectify.formats.photo import display_to_raw, read_photo
from rectify.settings import RasterSettings, SolveSettings


def _with_p2(marks=("C3", "C4", "K1")) -> dict:
    p = block_project()
    f = p["facades"]["wall"]
    name, data = photo_bytes(1)
    ab.add_photo(f, name, data, (1200, 800, 1))
    seen = {**seen_in(1, CONTROL, "control"), **seen_in(1, CHECK, "check")}
    for pid in marks:
        ab.set_mark(f, name, pid, seen[pid])
    return f


def test_photos_join_once_by_name_after_the_main_photo():
    f = sup.new_facade("f")
    with pytest.raises(SettingsError, match="upload the facade's main photo first"):
        ab.add_photo(f, "p2.jpg", b"x", (10, 10, 1))
    f = block_project()["facades"]["wall"]
    assert ab.photo_names(f) == ["p1.jpg"]
    with pytest.raises(SettingsError, match="photo P1.JPG: a photo of that name is already in the block"):
        ab.add_photo(f, "P1.JPG", b"x", (10, 10, 1))  # the main photo, another case
    with pytest.raises(SettingsError, match="empty"):
        ab.add_photo(f, "p2.jpg", b"", (10, 10, 1))
    e = ab.add_photo(f, "dir/p2.jpg", b"x", (1200, 800, 6))
    assert e == {"name": "p2.jpg", "bytes": b"x", "orientation": 6, "raw_size": [1200, 800], "marks": []}
    with pytest.raises(SettingsError, match="p2.jpg: a photo of that name is already in the block of facade wall"):
        ab.add_photo(f, "p2.jpg", b"y", (1200, 800, 1))
    assert ab.photo_names(f) == ["p1.jpg", "p2.jpg"]
    ab.remove_photo(f, "p2.jpg")
    assert ab.photo_names(f) == ["p1.jpg"] and f["block"] == []
    with pytest.raises(SettingsError, match="photo p2.jpg is not in the block of facade wall"):
        ab.remove_photo(f, "p2.jpg")


def test_marks_are_of_table_ids_inside_the_photo_and_replace_earlier_ones():
    f = block_project()["facades"]["wall"]
    ab.add_photo(f, "p2.jpg", b"x", (1200, 800, 6))  # turned: 800 x 1200 as displayed
    with pytest.raises(PointsError, match="point Z9 is not in the points table with its X, Y: add it there first"):
        ab.set_mark(f, "p2.jpg", "Z9", (10, 10))
    f["rows"].append({"id": "N1", "X": None, "Y": None, "role": "control", "x_px": None, "y_px": None})
    with pytest.raises(PointsError, match="point N1 is not in the points table with its X, Y"):
        ab.set_mark(f, "p2.jpg", "N1", (10, 10))
    with pytest.raises(PointsError, match=r"outside photo p2.jpg \(800 x 1200 px\)"):
        ab.set_mark(f, "p2.jpg", "C3", (900, 10))
    ab.set_mark(f, "p2.jpg", "C3", (700, 1100))
    ab.set_mark(f, "p2.jpg", "C3", (10.25, 20.5))
    ab.set_mark(f, "p2.jpg", "K1", (30, 40))
    assert f["block"][0]["marks"] == [{"id": "C3", "u": 10.25, "v": 20.5}, {"id": "K1", "u": 30.0, "v": 40.0}]
    ab.remove_mark(f, "p2.jpg", "C3")
    assert [m["id"] for m in f["block"][0]["marks"]] == ["K1"]


def test_photo_points_take_the_table_and_turn_into_the_raw_frame():
    f = block_project()["facades"]["wall"]
    ab.add_photo(f, "p2.jpg", b"x", (1200, 800, 6))
    ab.set_mark(f, "p2.jpg", "C3", (700.5, 1100.25))
    ab.set_mark(f, "p2.jpg", "K1", (30, 40))
    f["rows"] = [dict(r, role="off") if r["id"] == "K1" else r for r in f["rows"]]
    rows = ab.photo_rows(f, 1)
    assert [(r["id"], r["X"], r["Y"], r["role"]) for r in rows] == [
        ("C3", 18.5, 0.8, "control"),
        ("K1", 9.5, 4.0, "off"),
    ]
    ps = ab.photo_pointset(f, 1)
    want = display_to_raw([[700.5, 1100.25]], 6, 1200, 800)[0]
    assert (ps.points[0].u, ps.points[0].v) == pytest.approx(tuple(want))
    assert ps.source == "photo p2.jpg"
    main = ab.photo_pointset(f, 0)  # photo 1: its table's marked rows (C3, C4 are not marked in it)
    assert main.ids == ("C1", "C2", "K1", "K2")


def test_block_problem_says_what_is_missing():
    f = sup.new_facade("f")
    assert "main photo first" in ab.block_problem(f)
    f = block_project()["facades"]["wall"]
    assert "at least one more photo" in ab.block_problem(f)
    ab.add_photo(f, "p2.jpg", b"x", (1200, 800, 1))
    assert ab.block_problem(f) is None
    f["mode"] = "lines"
    assert "control points" in ab.block_problem(f)


@pytest.fixture(scope="module")
def adjusted(tmp_path_factory):
    """The block p1 + p2 adjusted by the library from the app's inputs, with its solution."""
    from rectify.formats.camera_files import read_camera

    f = _with_p2()
    paths = scene_files()["photos"][:2]
    inputs = ab.block_inputs(f, [(p, read_photo(p)) for p in paths], read_camera(scene_files()["camera"]))
    held: dict = {}
    out = tmp_path_factory.mktemp("block")
    report = rectify_block(
        inputs,
        out,
        RasterSettings(gsd_m=0.01, formats=("tif",)),
        SolveSettings.from_values(scale="1:100"),
        stem="wall_block",
        solved=lambda sol: held.update(sol=sol),
    )
    return f, report, held["sol"]


def test_views_put_each_tie_where_the_other_photo_sees_the_same_facade_point(adjusted):
    f, report, sol = adjusted
    views = ab.solution_views(sol, [1, 1], [(1200, 800), (1200, 800)])
    assert len(views) == 2 and len(views[0]["ties"]) == report["block"]["photos"][0]["tie_observations"]
    assert len(views[0]["ties"]) > 30 and len(views[0]["tie_res_px"]) == len(views[0]["ties"])
    assert max(views[0]["tie_res_px"]) < 1.5
    # ties are in the overlap: where photo 2 sees them too (the true shots, independent of the fit)
    shots = scene_files()["shots"]
    H1 = shots[0].homography_m_to_px()
    XY = []
    for uv in views[0]["ties"]:
        uu = shots[0].camera.undistort(np.array([uv], float))
        q = np.linalg.solve(H1, np.r_[uu[0], 1.0])
        XY.append(q[:2] / q[2])
    XY = np.array(XY)
    assert XY[:, 0].min() > 6.5 and XY[:, 0].max() < 12.5  # p2 starts near X = 7.3 m, p1 ends near 11.4 m
    back = np.array([true_pixel(1, xy) for xy in XY])
    assert np.all((back >= 0) & (back <= (1199, 799)))
    # the control marks are drawn at their pixels with residual vectors below a pixel
    c2 = {c["id"]: c for c in views[1]["control"]}
    assert set(c2) == {"C3", "C4"}
    assert c2["C3"]["uv"] == pytest.approx(list(seen_in(1, CONTROL, "control")["C3"]))
    assert all(np.hypot(*c["res"]) < 1.0 for c in c2.values())
    assert [c["id"] for c in views[1]["check"]] == ["K1"]


def test_views_are_in_the_display_frame_of_a_turned_photo(adjusted):
    _, _, sol = adjusted
    plain = ab.solution_views(sol, [1, 1], [(1200, 800), (1200, 800)])
    turned = ab.solution_views(sol, [1, 6], [(1200, 800), (1200, 800)])
    raw = np.array(plain[1]["ties"])
    disp = np.array(turned[1]["ties"])
    assert disp == pytest.approx(np.column_stack([799 - raw[:, 1], raw[:, 0]]))  # orientation 6: turned clockwise
    assert turned[0]["ties"] == plain[0]["ties"]


def test_tables_of_the_report(adjusted):
    _, report, _ = adjusted
    photos = ab.photo_table(report)
    assert [p["photo"] for p in photos] == ["p1", "p2"]
    assert [p["control"] for p in photos] == [2, 2] and [p["check"] for p in photos] == [2, 1]
    assert all(p["tie observations"] > 30 and p["RMS (px)"] < 0.5 for p in photos)
    pairs = ab.pair_table(report)
    assert pairs[0]["photos"] == "p1 – p2" and pairs[0]["ties"] == report["tie_points"]["count"]
    res = ab.residual_table(report)
    assert [(r["id"], r["role"]) for r in res] == [
        ("C1", "control"),
        ("C2", "control"),
        ("C3", "control"),
        ("C4", "control"),
        ("K1", "check"),
        ("K2", "check"),
    ]
    k1 = res[4]
    assert k1["photo"] == "p1, p2" and k1["residual (mm)"] < 5.0 and k1["verdict"] == "pass"


def test_a_photo_without_ties_or_control_is_refused_by_the_library_by_name(tmp_path):
    p = block_project(extra=True)
    f = p["facades"]["wall"]
    name, data = photo_bytes(2)
    ab.add_photo(f, name, data, (1200, 800, 1))
    paths = [scene_files()["photos"][0], scene_files()["photos"][2]]
    inputs = ab.block_inputs(f, [(q, read_photo(q)) for q in paths], None)
    with pytest.raises(RectifyError, match=r"photo p3: .*no path of ties to the control"):
        rectify_block(inputs, tmp_path / "o", RasterSettings(gsd_m=0.01), SolveSettings(), stem="w")


def test_entries_from_state_refuse_what_is_not_an_entry():
    read = lambda rel, what: b"data"  # noqa: E731
    good = {"name": "p2.jpg", "photo": "photos/w/p2.jpg", "orientation": 6, "raw_size": [12, 8], "marks": []}
    assert ab.entries_from_state([good], read, "w")[0]["bytes"] == b"data"
    bad_mark = dict(good, marks=[{"id": "C1", "u": "left"}])
    for items, match in (
        ([{"photo": "x"}], "has no name"),
        ([dict(good, raw_size=[0, 8])], "no valid raw_size"),
        ([bad_mark], "a mark in block photo p2.jpg of facade w is not one"),
        ([good, good], "appears twice"),
    ):
        with pytest.raises(SettingsError, match=match):
            ab.entries_from_state(items, read, "w")
    assert ab.entries_from_state([dict(good, orientation=99)], read, "w")[0]["orientation"] == 1
