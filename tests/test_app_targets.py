"""The app's "Measure all targets" (rectify.app.ui.targets): the plain functions on a
synthetic photo of quadrant targets with exact truth, and one AppTest run on the sample."""

from __future__ import annotations

import numpy as np
import pytest
from test_app import _app, _no_failure, _sample_project  # the app under AppTest, its autosave folder

from rectify.app import state as sup
from rectify.app.history import History
from rectify.app.ui.targets import accept, can_measure, measure_rows, proposals_from_result, reject, review_table
from rectify.formats.photo import raw_to_display
from rectify.synthetic import default_target_layout, facade_texture, oblique_scene
from rectify.synthetic.glazing import glazed_scene
from rectify.synthetic.targets import with_markers

RADIUS_M = 0.14
SEEDS = ("T01", "T06", "T19", "T24")


@pytest.fixture(scope="module")
def scene():
    """Quadrant targets over a 12 x 8 m facade, photographed obliquely through a distorted
    camera, 2 grey levels of noise; rows: all targets with X, Y, four marked by hand (0.4 px)."""
    layout = default_target_layout(12.0, 8.0, inset_m=0.45)
    _, shot = oblique_scene(
        yaw_deg=25.0,
        image_size=(1200, 900),
        distortion="moderate",
        texture=facade_texture(12.0, 8.0, 150.0, targets={}),
    )
    tex = facade_texture(12.0, 8.0, 150.0, seed=1, targets=layout, target_radius_m=RADIUS_M, labels=False)
    rng = np.random.default_rng(3)
    clean = shot.render(tex)
    img = np.clip(clean + rng.normal(0.0, 2.0, clean.shape), 0, 255).astype(np.uint8)
    ids = list(layout)
    uv, _ = shot.project(tex.target_xy(ids))
    truth = {pid: uv[k] for k, pid in enumerate(ids)}
    return dict(img=img, shot=shot, ids=ids, truth=truth, layout=layout)


def _rows(scene, orientation=1):
    w, h = scene["img"].shape[1], scene["img"].shape[0]
    rng = np.random.default_rng(11)
    rows = []
    for pid in scene["ids"]:
        X, Y = scene["layout"][pid]
        row = {"id": pid, "X": float(X), "Y": float(Y), "role": "control", "x_px": None, "y_px": None}
        if pid in SEEDS:
            u, v = raw_to_display(scene["truth"][pid][None, :] + rng.normal(0, 0.4, (1, 2)), orientation, w, h)[0]
            row["x_px"], row["y_px"] = float(u), float(v)
        rows.append(row)
    return rows


@pytest.mark.parametrize("orientation", [1, 6])
def test_measured_targets_within_a_tenth_of_a_pixel(scene, orientation):
    rows = _rows(scene, orientation)
    w, h = scene["img"].shape[1], scene["img"].shape[0]
    assert can_measure(rows, None) == (True, "")
    result = measure_rows(scene["img"], rows, scene["shot"].camera, orientation=orientation, raw_size=(w, h))
    props = proposals_from_result(result, rows, orientation, (w, h))
    assert [p["id"] for p in props] == scene["ids"]
    found = [p for p in props if p["status"] == "found"]
    assert len(found) == len(scene["ids"])
    err = []
    for p in found:
        t = raw_to_display(scene["truth"][p["id"]][None, :], orientation, w, h)[0]
        err.append(np.hypot(p["x_px"] - t[0], p["y_px"] - t[1]))
        assert p["sigma_px"] is not None and p["sigma_px"] > 0
    assert max(err) < 0.1, max(err)
    # offsets from the prediction are reported for the targets found from the fit
    assert all(p["dx"] is not None for p in found if p["source"] == "predicted")
    table = review_table(props)
    assert set(table[0]) == {"id", "status", "dx_px", "dy_px", "sigma_px", "reason", "decision"}


def test_accept_moves_pixels_only_reject_leaves_rows_and_undo_works(scene):
    rows = _rows(scene)
    result = measure_rows(scene["img"], rows, scene["shot"].camera)
    props = proposals_from_result(result, rows)
    # reject: the rows do not change
    rejected = reject(props, ["T02"])
    assert next(p for p in rejected if p["id"] == "T02")["decision"] == "rejected"
    project = sup.new_project("t")
    f = sup.new_facade("f")
    f["rows"] = [dict(r) for r in rows]
    project["facades"]["f"], project["current"] = f, "f"
    history = History()
    history.reset(project)
    before = [dict(r) for r in f["rows"]]
    _, after_reject = accept(f["rows"], rejected, ids=[])
    assert f["rows"] == before
    # accept all: the found ones not rejected get their measured pixel, X, Y, role unchanged
    new_rows, decided = accept(f["rows"], rejected)
    assert next(p for p in decided if p["id"] == "T02")["decision"] == "rejected"
    by_id = {r["id"]: r for r in new_rows}
    assert by_id["T02"] == next(r for r in before if r["id"] == "T02")
    for p in decided:
        if p["decision"] == "accepted":
            r = by_id[p["id"]]
            assert (r["x_px"], r["y_px"]) == (p["x_px"], p["y_px"])
            old = next(o for o in before if o["id"] == p["id"])
            assert {k: r[k] for k in ("X", "Y", "role")} == {k: old[k] for k in ("X", "Y", "role")}
    assert sum(p["decision"] == "accepted" for p in decided) == len(scene["ids"]) - 1
    f["rows"] = new_rows
    assert history.record(project)
    assert history.undo(project)
    assert project["facades"]["f"]["rows"] == before
    assert history.redo(project)
    assert project["facades"]["f"]["rows"] == new_rows


def test_measure_needs_four_marked_points_unless_coded(scene):
    rows = [dict(r, x_px=None, y_px=None) if r["id"] == "T01" else r for r in _rows(scene)]
    ok, why = can_measure(rows, None)
    assert not ok and "1 more" in why
    assert not can_measure(rows, "DICT_4X4_50")[0]  # which point is marker 7?
    assert can_measure(rows, "DICT_4X4_50", "T{id:02d}") == (True, "")


def _open_panel(at):
    """The "Measure all targets" panel opened (its widgets are built only while it is open)."""
    at.session_state["targets_panel_sample"] = True
    return at


def test_app_measures_all_targets_on_the_sample():
    at = _open_panel(_app(_sample_project())).run()
    _no_failure(at)
    at.button(key="targets_measure_sample").click().run()
    _no_failure(at)
    props = at.session_state["rectify_targets"]["sample"]["proposals"]
    assert len(props) == 14 and all(p["status"] == "found" for p in props)
    at.button(key="targets_accept_all_sample").click().run()
    _no_failure(at)
    rows = at.session_state["rectify_project"]["facades"]["sample"]["rows"]
    by_id = {p["id"]: p for p in at.session_state["rectify_targets"]["sample"]["proposals"]}
    for r in rows:
        assert (r["x_px"], r["y_px"]) == (by_id[r["id"]]["x_px"], by_id[r["id"]]["y_px"])
    at.button(key="targets_show_sample").click().run()
    _no_failure(at)
    f = at.session_state["rectify_project"]["facades"]["sample"]
    assert f["loupe"] is not None and f["next"] == props[0]["id"]


def test_coded_markers_need_no_click():
    markers = {f"M{k}": (k, 1.0 + 2.0 * (k % 6), 2.0 + 4.0 * (k // 6)) for k in range(12)}
    _, shot = oblique_scene(
        yaw_deg=20.0, image_size=(900, 675), distortion="mild", texture=facade_texture(12.0, 8.0, 100.0, targets={})
    )
    img = shot.render(with_markers(facade_texture(12.0, 8.0, 100.0, targets={}, labels=False), markers, 0.5))
    rows = [
        {"id": pid, "X": x, "Y": y, "role": "control", "x_px": None, "y_px": None} for pid, (_, x, y) in markers.items()
    ]
    assert can_measure(rows, "aruco:DICT_4X4_50", "M{id}") == (True, "")
    result = measure_rows(img, rows, shot.camera, dictionary="aruco:DICT_4X4_50", marker_rule="M{id}")
    props = proposals_from_result(result, rows)
    assert [p["status"] for p in props] == ["found"] * 12
    uv, _ = shot.project(np.array([[x, y] for _, x, y in markers.values()]))
    err = np.hypot(*(np.array([[p["x_px"], p["y_px"]] for p in props]) - uv).T)
    assert np.sqrt(np.mean(err**2)) < 0.1, err
    new_rows, decided = accept(rows, props)
    assert all(sup.is_complete(r) for r in new_rows)


def test_review_table_gives_sigma_and_why_not_found_on_a_glazed_facade():
    """Ring targets on glass and frames (rectify.synthetic.glazing), the radius given as in
    --target-size: each found target has its sigma, each hidden one its reason and where it
    was predicted."""
    sc = glazed_scene(seed=3, radius_m=0.12)
    rows = []
    for pid, (X, Y) in zip(sc.ids, sc.XY):
        row = {"id": pid, "X": float(X), "Y": float(Y), "role": "control", "x_px": None, "y_px": None}
        if pid in ("R01", "R06", "R19", "R24"):
            row["x_px"], row["y_px"] = (float(a) for a in sc.uv[sc.ids.index(pid)])
        rows.append(row)
    result = measure_rows(sc.image, rows, sc.shot.camera, kind="circle", target_size_m=sc.radius_m)
    assert result.target_radius_m == sc.radius_m
    table = {r["id"]: r for r in review_table(proposals_from_result(result, rows))}
    for pid in sc.visible():
        assert table[pid]["status"] == "found" and 0 < table[pid]["sigma_px"] < 0.1, table[pid]
    assert table["H1"]["reason"].startswith("occluded or missing (predicted at ")
    assert table["H2"]["reason"].startswith("low contrast (predicted at ")
    assert table["H3"]["reason"].startswith("out of frame (predicted at ")


def test_measure_is_judged_on_the_rows_at_the_click():
    """The button is never disabled by a state drawn before the last loupe click: with too few
    marked points the click says what is missing and changes nothing."""
    p = _sample_project()
    rows = p["facades"]["sample"]["rows"]
    for r in rows[3:]:
        r["x_px"] = r["y_px"] = None  # 3 marked: one more is needed
    at = _open_panel(_app(p)).run()
    _no_failure(at)
    button = at.button(key="targets_measure_sample")
    assert not button.disabled
    button.click().run()
    _no_failure(at)
    assert not at.session_state["rectify_targets"]["sample"]["proposals"]
    assert any("mark 1 more target" in str(w.value) for w in at.warning), [w.value for w in at.warning]
