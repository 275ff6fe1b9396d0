"""rectify.app.edits and rectify.app.history: the plain logic behind "nothing changes that the
user did not change": imports merged by id, the point form, clicks, undo / redo,
the autosave, and the coordinates-first reading of points files."""

from __future__ import annotations

import numpy as np
import pytest

from rectify.app import edits
from rectify.app import history as hist
from rectify.app import state as sup
from rectify.errors import PointsError, RectifyError


def _row(pid, X=None, Y=None, role="control", u=None, v=None):
    return {"id": pid, "X": X, "Y": Y, "role": role, "x_px": u, "y_px": v}


def test_coordinates_only_csv_without_pixels(tmp_path):
    path = tmp_path / "list.csv"
    path.write_text("id,X,Y,role\nT01,0.2985,7.6996,control\nT08,2.4006,5.3313,check\nT09,4.8,5.3,\n")
    rows, notes = edits.read_point_rows(path)
    assert rows == [_row("T01", 0.2985, 7.6996), _row("T08", 2.4006, 5.3313, "check"), _row("T09", 4.8, 5.3)]
    assert notes == []


def test_coordinates_only_qgis_and_enh(tmp_path):
    q = tmp_path / "list.points"
    q.write_text("mapX,mapY,sourceX,sourceY,enable\n1.5,2.5,0,0,1\n3.0,4.0,0,0,0\n")
    rows, _ = edits.read_point_rows(q)
    assert rows == [_row("p1", 1.5, 2.5), _row("p2", 3.0, 4.0, "off")]
    e = tmp_path / "ts.csv"  # a wall along East, 3 m high: X = E - mean, Y = H - mean
    e.write_text("id,E,N,H\nA,100,200,10\nB,110,200,10\nC,110,200,13\nD,100,200,13\n")
    rows, notes = edits.read_point_rows(e)
    XY = np.array([[r["X"], r["Y"]] for r in rows])
    assert (
        np.allclose(np.diff(XY[:, 0])[[0]], 10.0)
        and np.allclose(XY[2] - XY[1], [0, 3])
        or np.allclose(np.hypot(*(XY[1] - XY[0])), 10.0)
    )
    assert np.isclose(np.hypot(*(XY[2] - XY[0])), np.hypot(10, 3))
    assert all(r["x_px"] is None for r in rows) and "wall plane of the control points" in notes[0]
    assert [(r["E"], r["N"], r["H"]) for r in rows][0] == (100.0, 200.0, 10.0)  # kept for the 3D solve


def test_files_with_pixels_still_read(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("id,x_px,y_px,X,Y,role\nT01,10.5,20.25,1.0,2.0,check\n")
    rows, _ = edits.read_point_rows(path)
    assert rows == [_row("T01", 1.0, 2.0, "check", 10.5, 20.25)]


def test_bad_coordinate_files_name_the_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("id,X,Y\nT01,1.0,abc\n")
    with pytest.raises(PointsError, match=r"line 2"):
        edits.read_point_rows(path)
    path.write_text("id,foo\nT01,1\n")
    with pytest.raises(RectifyError, match=r"X"):
        edits.read_point_rows(path)


def test_merge_preview_and_merge_by_id():
    cur = [_row("A", 1, 1, u=5, v=5), _row("B", 2, 2, "check", 6, 6), _row("C", 3, 3)]
    new = [_row("B", 2, 2.5), _row("A", 1, 1), _row("D", 4, 4)]
    pv = edits.merge_preview(cur, new)
    assert pv["added"] == ["D"] and pv["removed"] == ["C"] and pv["unchanged"] == ["A"]
    # the file's role "control" of B is a change the preview lists; its missing pixels are not
    assert pv["updated"] == [("B", {"Y": (2, 2.5), "role": ("check", "control")})]
    rows = edits.merge_rows(cur, new)
    assert [r["id"] for r in rows] == ["A", "B", "C", "D"]
    assert rows[1] == _row("B", 2, 2.5, "control", 6, 6)  # pixels kept
    assert [r["id"] for r in edits.merge_rows(cur, new, remove_missing=True)] == ["A", "B", "D"]
    assert "1 added (D), 1 updated (B), 1 not in the file (C), 1 unchanged" == edits.describe_merge(pv)


def test_form_saves_what_it_shows_and_only_what_was_changed():
    rows = [_row("T13", 0.2971, 2.6647, u=1, v=2), _row("T19", 0.2961, 0.2998, "check")]
    shown = edits.form_prefill(rows, "T19")
    assert shown == {"id": "T19", "role": "check", "X": 0.2961, "Y": 0.2998}
    # saved untouched: the pixel only; the shown Y is the stored Y
    out = edits.save_form(rows, shown, dict(shown), uv=(10.0, 20.0))
    assert out[1] == _row("T19", 0.2961, 0.2998, "check", 10.0, 20.0)
    # a changed Y is saved, the role it showed stays
    out = edits.save_form(rows, shown, {**shown, "Y": 0.3}, uv=(10.0, 20.0))
    assert out[1]["Y"] == 0.3 and out[1]["role"] == "check"
    # an existing id typed over another point's form: refused, the form must show its values first
    with pytest.raises(PointsError, match="T13 exists already: the form now shows its values"):
        edits.save_form(rows, shown, {**shown, "id": "T13"}, uv=(3.0, 4.0))
    # ... and then an explicit change of role is applied (a check point saved as control, and back)
    t13 = edits.form_prefill(rows, "T13")
    out = edits.save_form(rows, t13, {**t13, "role": "check"}, uv=(3.0, 4.0))
    assert out[0] == _row("T13", 0.2971, 2.6647, "check", 3.0, 4.0)
    t19 = edits.form_prefill(out, "T19")
    assert edits.save_form(out, t19, {**t19, "role": "control"})[1]["role"] == "control"
    # a new id: what the form holds
    out = edits.save_form(rows, shown, {"id": "N1", "role": "check", "X": 1.0, "Y": 2.0}, uv=(5, 6))
    assert out[2] == _row("N1", 1.0, 2.0, "check", 5.0, 6.0)
    with pytest.raises(PointsError):
        edits.save_form(rows, shown, {"id": " "})


def test_move_point_changes_the_pixel_only_and_next_point():
    rows = [_row("A", 1, 1, "check", 5, 5), _row("B", 2, 2), _row("C", 3, 3), _row("D")]
    out = edits.move_point(rows, "A", (7.25, 8.5))
    assert out[0] == _row("A", 1, 1, "check", 7.25, 8.5) and out[1:] == rows[1:]
    with pytest.raises(PointsError):
        edits.move_point(rows, "Z", (1, 1))
    assert edits.next_point(rows) == "B"
    assert edits.next_point(rows, after="B") == "C"
    assert edits.next_point(rows, after="C") == "B"  # wraps around; D has no X, Y
    assert edits.next_point([_row("A", 1, 1, u=1, v=1)]) is None


def test_predicted_pixel_is_where_the_fit_puts_the_point():
    from pathlib import Path

    from rectify.formats import read_points
    from rectify.formats.camera_files import read_camera
    from rectify.solution import SolveSettings, solve

    samples = Path(__file__).resolve().parents[1] / "samples"
    ps = read_points(samples / "facade_points.csv")
    cam = read_camera(samples / "camera.json", image_size=(2400, 1600))
    sol = solve(ps, cam, (2400, 1600), SolveSettings(scale="1:50"))
    for p in ps:  # the check points too: 2 mm survey noise at 5 mm per pixel
        uv = edits.predicted_pixel(sol, (p.X, p.Y))
        assert np.hypot(uv[0] - p.u, uv[1] - p.v) < 1.5, p.id
    assert edits.predicted_pixel(sol, (1e3, 1e3)) is None  # far outside the photo


def _project():
    p = sup.new_project("h")
    f = sup.new_facade("f1")
    f["rows"] = [_row("A", 1, 1, u=1, v=1)]
    p["facades"]["f1"], p["current"] = f, "f1"
    return p


def test_history_undo_redo_fifty_steps_and_volatile_fields():
    p = _project()
    h = hist.History()
    h.reset(p)
    for k in range(60):
        p["settings"]["scale"] = f"1:{k + 10}"
        p["facades"]["f1"]["rows"][0]["X"] = float(k)
        assert h.record(p)
    p["facades"]["f1"]["loupe"] = {"x0": 1, "y0": 2, "n": 40, "k": 10}  # the eye, not an edit
    assert not h.record(p)
    for k in range(59, 4, -1):
        assert p["facades"]["f1"]["rows"][0]["X"] == k
        assert h.undo(p)
    assert p["settings"]["scale"] == "1:14" and p["facades"]["f1"]["loupe"]["x0"] == 1
    for _ in range(10):
        assert h.redo(p)
    assert p["facades"]["f1"]["rows"][0]["X"] == 14.0
    p["facades"]["f1"]["rows"][0]["X"] = -1.0  # a new edit clears the redo steps
    assert h.record(p) and not h.can_redo


def test_history_restores_facades_and_shares_photo_bytes():
    p = _project()
    p["facades"]["f1"]["photo_bytes"] = b"x" * 1000
    h = hist.History()
    h.reset(p)
    p["facades"]["f2"] = sup.new_facade("f2")
    p["current"] = "f2"
    h.record(p)
    assert h.past[0]["facades"]["f1"]["photo_bytes"] is p["facades"]["f1"]["photo_bytes"]
    h.undo(p)
    assert list(p["facades"]) == ["f1"] and p["current"] == "f1"


def test_resolution_verdict_words():
    from rectify.report import resolution_verdict

    r = {
        "scale": {"denominator": 50.0},
        "gsd_map": {
            "design_gsd_m": 0.005,
            "share_meeting_design": 0.0,
            "min_m": 0.0057,
            "median_m": 0.008,
            "max_m": 0.012,
        },
    }
    v = resolution_verdict(r)
    assert not v["sufficient"] and v["share_insufficient"] == 1.0
    assert v["text"] == "resolution insufficient for 1:50 on 100 % of the facade (GSD 5.7-12.0 mm, design 5.0 mm)"
    r["gsd_map"].update(share_meeting_design=1.0, max_m=0.005)
    assert resolution_verdict(r) == {
        "verdict": "pass",
        "sufficient": True,
        "share_insufficient": 0.0,
        "design_gsd_m": 0.005,
        "max_gsd_m": 0.005,
        "text": "resolution sufficient for 1:50",
    }
    assert resolution_verdict({"scale": None, "gsd_map": {"design_gsd_m": None}}) is None
    assert resolution_verdict({}) is None


def test_geometric_verdict_is_not_pass_without_redundancy():
    from rectify.app.geometric import honest_verdict

    lines = {"verdict": "pass", "n_check": 0, "geometric": {"method": "lines"}}
    v = honest_verdict(lines)
    assert not v["verified"] and v["text"] == "not verified — no redundancy, no check points"
    assert honest_verdict(dict(lines, n_check=2))["text"] == "PASS"
    net = {"verdict": "pass", "n_check": 0, "geometric": {"method": "distances", "redundancy": 0}}
    assert not honest_verdict(net)["verified"]
    net["geometric"]["redundancy"] = 2
    assert honest_verdict(net)["verified"]
