"""Points surveyed in E, N, H in the app (rectify.app.survey3d and the app's points table)."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
from helpers import RELIEF_CHECK as CHECK
from helpers import gray_jpeg, relief_table_rows

from rectify.app import edits, survey3d
from rectify.app import state as sup
from rectify.app.project_zip import load_project_zip, project_zip_bytes
from rectify.batch.project import load_project
from rectify.errors import PointsError
from rectify.report import solve_report
from rectify.settings import SolveSettings
from rectify.solution import solve


def _plane_of(rows, plane=None):
    ps, _ = sup.pointset_from_rows(rows, plane=plane)
    return ps


def test_the_wall_plane_ignores_balconies_and_check_points():
    rows, _ = relief_table_rows()
    ps = _plane_of(rows)
    assert ps.plane is not None and ps.plane_method == "robust fit"
    assert all(pid.startswith("W") for pid in ps.plane_ids)  # no balcony front defines the wall
    assert not set(CHECK) & set(ps.plane_ids)
    wall = [p for p in ps if p.id.startswith("W")]
    assert max(abs(p.out_of_plane_m) for p in wall) < 0.002  # survey noise free: on the plane
    assert max(abs(p.out_of_plane_m) for p in ps if not p.id.startswith("W")) > 0.3


def test_check_points_off_the_plane_change_neither_plane_nor_control_residuals():
    rows, camera = relief_table_rows()
    moved, _ = relief_table_rows(check_off_plane=0.8)
    a, b = _plane_of(rows), _plane_of(moved)
    assert np.allclose(a.plane.normal, b.plane.normal, atol=1e-12) and a.plane_ids == b.plane_ids
    sa = solve(a, camera, (1600, 1200), SolveSettings(tolerance="5mm"))
    sb = solve(b, camera, (1600, 1200), SolveSettings(tolerance="5mm"))
    ra = {r.id: r.residual for r in sa.results_of("control")}
    rb = {r.id: r.residual for r in sb.results_of("control")}
    assert ra.keys() == rb.keys() and all(np.allclose(ra[k], rb[k], atol=1e-9) for k in ra)


def test_picked_wall_points_define_the_plane_and_are_reported():
    rows, camera = relief_table_rows()
    picked = ["W1", "W3", "W6", "W7"]
    rows = survey3d.project_rows(rows, picked)
    ps = _plane_of(rows, picked)
    assert ps.plane_method == "given" and ps.plane_ids == tuple(picked)
    report = solve_report(solve(ps, camera, (1600, 1200), SolveSettings(tolerance="5mm")))
    cols = survey3d.plane_columns(report)
    assert {k for k, c in cols.items() if c["wall plane"] == "defines"} == set(picked)
    balcony = [k for k in cols if not k.startswith("W")]
    assert balcony and all(abs(cols[k]["off plane (mm)"]) > 300 for k in balcony)
    assert all(cols[k]["relief"] in ("within allowance", "BEYOND allowance") for k in cols)  # calibrated: known
    assert "picked" in survey3d.plane_caption(report) and "W1, W3, W6, W7" in survey3d.plane_caption(report)


@pytest.mark.parametrize(
    ("picked", "words"),
    [
        (["W1", "W3", "NOPE"], "names point NOPE"),
        (["W1", "W3", "W9"], "W9, which is a check point"),
        (["W1", "W3", "W3"], "names point W3 twice"),
        (["W1", "W3"], "at least 3 control points"),
    ],
)
def test_a_bad_pick_names_the_point_and_the_picker(picked, words):
    rows, _ = relief_table_rows()
    with pytest.raises(PointsError, match=words) as e:
        survey3d.project_rows(rows, picked)
    assert survey3d.PICKER in str(e.value)


def test_collinear_pick_is_refused():
    rows = [
        {"id": k, "X": None, "Y": None, "role": "control", "x_px": None, "y_px": None, "E": e, "N": 0.0, "H": h}
        for k, e, h in (("a", 0, 0), ("b", 1, 0), ("c", 2, 0), ("d", 0, 3))
    ]
    with pytest.raises(PointsError, match="on one line"):
        survey3d.project_rows(rows, ["a", "b", "c"])
    out = survey3d.project_rows(rows, ["a", "b", "d"])
    assert np.isclose(np.hypot(out[1]["X"] - out[0]["X"], out[1]["Y"] - out[0]["Y"]), 1.0)


def test_a_row_without_enh_among_3d_rows_is_named():
    rows, _ = relief_table_rows()
    rows[2] = {**rows[2], "E": None, "N": None, "H": None}
    with pytest.raises(PointsError, match=f"point {rows[2]['id']} has no E, N, H"):
        sup.pointset_from_rows(rows)


def test_a_pick_of_unmarked_points_falls_back_to_the_robust_fit_with_a_note():
    rows, _ = relief_table_rows()
    picked = ["W1", "W3", "W6"]
    rows = survey3d.project_rows(rows, picked)
    rows = [{**r, "x_px": None, "y_px": None} if r["id"] == "W6" else r for r in rows]
    ps, notes = sup.pointset_from_rows(rows, plane=picked)
    assert ps.plane_method == "robust fit" and any("not all marked" in n for n in notes)


def test_editing_enh_is_noticed_and_merges_reproject():
    rows, _ = relief_table_rows()
    assert not survey3d.enh_changed(rows, [dict(r) for r in rows])
    bumped = [dict(r) for r in rows]
    bumped[0]["E"] += 0.01
    assert survey3d.enh_changed(rows, bumped)
    incoming = [{**rows[0], "E": rows[0]["E"] + 0.01, "X": None, "Y": None}]
    merged = edits.merge_rows(rows, incoming)
    assert merged[0]["E"] == incoming[0]["E"] and merged[0]["X"] is not None
    assert _plane_of(merged).plane is not None  # X, Y agree with E, N, H again


def test_a_3d_project_round_trips_with_its_plane(tmp_path):
    rows, _ = relief_table_rows()
    picked = ["W1", "W3", "W6", "W7"]
    project = sup.new_project("relief")
    f = sup.new_facade("front")
    f.update(
        rows=survey3d.project_rows(rows, picked),
        plane=picked,
        photo_name="front.jpg",
        photo_bytes=gray_jpeg(),
        raw_size=[1600, 1200],
    )
    project["facades"]["front"] = f
    project["current"] = "front"
    data = project_zip_bytes(project)
    toml = zipfile.ZipFile(io.BytesIO(data)).read("project.toml").decode()
    assert 'plane = ["W1", "W3", "W6", "W7"]' in toml
    path = tmp_path / "p.zip"
    path.write_bytes(data)
    back, _ = load_project_zip(path, tmp_path / "unpacked")
    g = back["facades"]["front"]
    assert g["plane"] == picked
    assert [(r["id"], r["E"], r["N"], r["H"]) for r in g["rows"]] == [(r["id"], r["E"], r["N"], r["H"]) for r in rows]
    ex = tmp_path / "x"
    with zipfile.ZipFile(path) as z:
        z.extractall(ex)
    proj = load_project(ex / "project.toml")
    assert proj.facades[0].photos[0].plane == tuple(picked)
    points = (ex / "points" / "front.csv").read_text()
    assert points.splitlines()[
        next(i for i, ln in enumerate(points.splitlines()) if not ln.startswith("#"))
    ].startswith("id,x_px,y_px,E,N,H")
