"""The app's non-planar facades (rectify.app.surfaces, rectify.app.ui.surfaces): the surface kept
in the facade dict, stepped parts drawn and checked as ``--planes`` checks them, the project zip
that ``rectify batch`` runs, and the stepped and developed paths in a Streamlit AppTest, on the
ray-cast relief facade and round tower (tests/surface_scenes.py)."""

from __future__ import annotations

import copy
import io
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from surface_scenes import TOWER_RADIUS_M, write_relief, write_tower

os.environ.setdefault("RECTIFY_APP_DATA", tempfile.mkdtemp(prefix="rectify-app-data-"))

from streamlit.testing.v1 import AppTest  # noqa: E402

from rectify.app import state as sup  # noqa: E402
from rectify.app import surfaces as app_surfaces  # noqa: E402
from rectify.app.history import History  # noqa: E402
from rectify.app.project_zip import load_project_zip, project_zip_bytes, safe_extract  # noqa: E402
from rectify.batch.project import load_project  # noqa: E402
from rectify.batch.runner import run_project  # noqa: E402
from rectify.errors import ElementsError, PointsError, RectifyError, SettingsError  # noqa: E402
from rectify.formats.geojson import read_planes_geojson  # noqa: E402
from rectify.settings import SolveSettings  # noqa: E402

APP = str(Path(__file__).resolve().parents[1] / "app.py")
SQUARE = ([1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0])


@pytest.fixture(scope="module")
def relief(tmp_path_factory):
    return write_relief(tmp_path_factory.mktemp("app_relief"))


@pytest.fixture(scope="module")
def tower(tmp_path_factory):
    return write_tower(tmp_path_factory.mktemp("app_tower"))


def _true_parts(d) -> list[dict]:
    """The scene's true parts (its planes.geojson) as the app's part dicts."""
    return [
        {"id": p.id, "depth_m": p.depth_m, "polygon": p.polygon.tolist()}
        for p in read_planes_geojson(Path(d["photo"]).parent / "planes.geojson")
    ]


def _project(scene: dict, fid: str, surface: dict) -> dict:
    p = sup.new_project("surfaces")
    f = sup.facade_from_files(fid, scene["photo"], scene["points"], scene["camera"])
    f["surface"] = app_surfaces.clean_surface(surface)
    p["facades"][fid], p["current"] = f, fid
    return p


def _drawn(*corners, depth=0.5, s=None) -> dict:
    s = app_surfaces.new_surface() if s is None else s
    s = dict(s, kind="stepped", depth=depth)
    for c in corners:
        s = app_surfaces.add_part_vertex(s, c)
    return s


# ---------------------------------------------------------------------------- plain helpers
def test_a_new_facade_is_one_plane_and_hostile_state_falls_back_to_defaults():
    f = sup.new_facade("a")
    assert f["surface"] == app_surfaces.new_surface() and f["surface"]["kind"] == "plane"
    s = app_surfaces.clean_surface(
        {
            "kind": "sphere",
            "axis": "sideways",
            "zero": True,
            "max_incidence": float("nan"),
            "parts": [
                {"id": "B1", "depth_m": 0.5, "polygon": [[0, 0], [1, "x"], [1, 1], [0, 1]]},
                {"id": 3, "depth_m": 0.5, "polygon": []},
                {"id": "B2", "depth_m": True, "polygon": []},
                "junk",
            ],
            "open": "B9",
        }
    )
    assert (s["kind"], s["axis"], s["zero"], s["max_incidence"], s["open"]) == ("plane", "auto", "", 75.0, None)
    assert s["parts"] == [{"id": "B1", "depth_m": 0.5, "polygon": [[0.0, 0.0], [1.0, 1.0], [0.0, 1.0]]}]
    old = {"id": "x"}  # a facade of an older session, without the key
    assert app_surfaces.surface_of(old)["kind"] == "plane" and "surface" in old


def test_clicks_draw_a_part_at_its_depth_and_close_checks_it_as_planes_does():
    s = _drawn(*SQUARE, depth=0.75)
    assert s["open"] == "P1" and s["parts"][0]["depth_m"] == 0.75 and len(s["parts"][0]["polygon"]) == 4
    f = {"id": "south", "surface": s}
    with pytest.raises(ElementsError, match="holds no parts"):  # the open part is not used yet
        app_surfaces.parts_of(f)
    closed, what = app_surfaces.close_part(s)
    assert closed["open"] is None and what == "part P1 (4 corners, depth +0.750 m)"
    (part,) = app_surfaces.parts_of({"id": "south", "surface": closed})
    assert part.id == "P1" and part.depth_m == 0.75 and part.area_m2 == pytest.approx(1.0)
    s2 = app_surfaces.add_part_vertex(dict(closed, depth=-0.2), (5.0, 5.0))  # the next click: a new part
    assert s2["open"] == "P2" and s2["parts"][1]["depth_m"] == -0.2
    with pytest.raises(SettingsError, match="no part is being drawn"):
        app_surfaces.close_part(closed)


@pytest.mark.parametrize(
    ("corners", "needle"),
    [
        (SQUARE[:2], "no area"),
        (([0, 0], [1, 1], [1, 0], [0, 1]), "intersects itself"),
    ],
)
def test_a_bad_part_is_refused_by_name_and_stays_open(corners, needle):
    s = _drawn(*corners)
    with pytest.raises(ElementsError, match=needle) as exc:
        app_surfaces.close_part(s, "facade south: stepped parts")
    assert "facade south: stepped parts: features[0] (id 'P1')" in str(exc.value)
    assert s["open"] == "P1"


def test_the_parts_table_renames_sets_depths_and_deletes():
    s, _ = app_surfaces.close_part(_drawn(*SQUARE))
    s = _drawn(*(np.array(SQUARE) + 3).tolist(), s=s)
    s, _ = app_surfaces.close_part(s)
    edited = app_surfaces.edit_parts(s, [{"id": "B2", "depth_m": 1.25}], [1])  # row 0 deleted
    assert [(p["id"], p["depth_m"]) for p in edited["parts"]] == [("B2", 1.25)]
    assert edited["parts"][0]["polygon"] == s["parts"][1]["polygon"]
    with pytest.raises(SettingsError, match="same id"):
        app_surfaces.edit_parts(s, [{"id": "X", "depth_m": 1}, {"id": "X", "depth_m": 1}], [0, 1])


def test_developable_points_keep_E_N_H_in_the_raw_frame_and_name_a_point_without():
    rows = [
        {"id": "T1", "x_px": 10.0, "y_px": 20.0, "X": 0.1, "Y": 0.2, "role": "control", "E": 1.0, "N": 2.0, "H": 3.0},
        {"id": "T2", "x_px": None, "y_px": None, "X": 1.0, "Y": 1.0, "role": "control"},  # not marked: left out
    ]
    ps = app_surfaces.developable_points(rows, orientation=6, raw_size=(100, 80))
    (p,) = ps.points
    assert p.enh == (1.0, 2.0, 3.0) and ps.plane is None and (p.X, p.Y) == (0.0, 0.0)
    # orientation 6: the display is the raw photo turned 90 degrees clockwise
    assert (p.u, p.v) == pytest.approx((20.0, 80 - 1 - 10.0))
    rows.append({"id": "T3", "x_px": 5.0, "y_px": 5.0, "X": 1.0, "Y": 1.0, "role": "check"})
    with pytest.raises(PointsError, match=r"row 3: point T3 has no E, N, H"):
        app_surfaces.developable_points(rows)


def test_part_residuals_sort_the_points_onto_the_nearest_part():
    report = {
        "surface": {
            "type": "stepped",
            "parts": [
                {"id": "R1", "depth_m": -0.2, "area_m2": 4.0, "polygon": [[0, 0], [2, 0], [2, 2], [0, 2]]},
                {"id": "B1", "depth_m": 0.5, "area_m2": 1.0, "polygon": [[1, 1], [2, 1], [2, 2], [1, 2]]},
            ],
        },
        "control": [
            {"id": "a", "X": 1.5, "Y": 1.5, "residual_m": 0.003},  # in both: the nearer, B1
            {"id": "b", "X": 0.5, "Y": 0.5, "residual_m": 0.004},
            {"id": "c", "X": 5.0, "Y": 5.0, "residual_m": 0.001},
        ],
        "check": [{"id": "d", "X": 1.2, "Y": 1.8, "residual_m": 0.005}],
    }
    rows = {r["part"]: r for r in app_surfaces.part_residuals(report)}
    assert rows["B1"]["points"] == "a, d" and rows["B1"]["max (mm)"] == pytest.approx(5.0)
    assert rows["B1"]["RMS (mm)"] == pytest.approx(np.sqrt((9 + 25) / 2))
    assert rows["R1"]["points"] == "b" and rows["wall"]["points"] == "c"


def test_project_keys_are_the_batch_keys():
    f = {"id": "t", "surface": app_surfaces.clean_surface({"kind": "cone", "axis": "free", "zero": "T1"})}
    assert app_surfaces.project_keys(f, None) == {"surface": "cone", "axis": "free", "zero": "T1"}
    f["surface"]["max_incidence"] = 60.0
    assert app_surfaces.project_keys(f, None)["max_incidence"] == 60.0
    f["surface"]["kind"] = "stepped"
    assert app_surfaces.project_keys(f, "planes/t.planes.geojson") == {"planes": "planes/t.planes.geojson"}
    assert app_surfaces.project_keys(f, None) == {}  # no valid parts: the wall as one plane
    f["surface"]["kind"] = "plane"
    assert app_surfaces.project_keys(f, "x") == {}


def test_the_fit_check_is_the_librarys_and_refuses_too_few_points(tower):
    p = _project(tower, "tower", {"kind": "cylinder", "zero": "180"})
    f = p["facades"]["tower"]
    camera = sup.camera_from_choice(f["camera"], f["raw_size"], tempfile.mkdtemp())
    fit = app_surfaces.check_development(f, camera, SolveSettings.from_values(scale=50))
    assert abs(fit["radius_m"] - TOWER_RADIUS_M) < 0.01 and fit["type"] == "cylinder"
    assert any("On the development: verdict" in line for line in app_surfaces.fit_lines(fit))
    f["rows"] = f["rows"][:4]
    with pytest.raises(RectifyError, match="a cylinder needs at least 5 control points"):
        app_surfaces.check_development(f, camera, SolveSettings.from_values(scale=50))
    f["rows"] = _project(tower, "tower", {})["facades"]["tower"]["rows"]
    with pytest.raises(RectifyError, match="calibration"):
        app_surfaces.check_development(f, None, SolveSettings())


# ---------------------------------------------------------------------------- the project zip
def _members(data: bytes) -> dict:
    """Each member's bytes (app/state.json parsed: the rows' key order is not the app's data)."""
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        return {n: json.loads(z.read(n)) if n == "app/state.json" else z.read(n) for n in z.namelist()}


def test_the_zip_keeps_the_surface_and_rectify_batch_runs_it(relief, tower, tmp_path):
    p = _project(relief, "south", {"kind": "stepped", "parts": _true_parts(relief)})
    t = _project(tower, "tower", {"kind": "cylinder", "zero": "180", "axis": "vertical"})
    p["facades"]["tower"] = t["facades"]["tower"]
    p["settings"].update(scale=None, gsd_m=0.02, tolerance="10mm", formats=["tif"], sheet=False)
    p["facades"]["south"]["surface"]["parts"].append({"id": "P7", "depth_m": 0.1, "polygon": [[0.1, 0.1]]})
    p["facades"]["south"]["surface"]["open"] = "P7"  # being drawn: kept by the app, not given to the batch
    data = project_zip_bytes(p)
    back, notes = load_project_zip(data, tmp_path / "back")
    assert notes == [] and back["facades"]["south"]["surface"] == p["facades"]["south"]["surface"]
    assert back["facades"]["tower"]["surface"] == p["facades"]["tower"]["surface"]
    assert _members(project_zip_bytes(back)) == _members(data)  # the same archive again, member by member

    root = tmp_path / "unpacked"
    safe_extract(data, root)
    toml = (root / "project.toml").read_text()
    assert 'planes = "planes/south.planes.geojson"' in toml and 'surface = "cylinder"' in toml
    assert "plane = [" not in toml.split('id = "tower"')[1]  # a curved wall has no wall plane
    proj = load_project(root / "project.toml")
    south = next(fe for fe in proj.facades if fe.id == "south")
    parts = read_planes_geojson(south.planes)
    assert [(q.id, q.depth_m) for q in parts] == [(q["id"], q["depth_m"]) for q in _true_parts(relief)]
    run = run_project(proj, tmp_path / "out", jobs=1)
    by_id = {r.id: r for r in run.results}
    assert all(r.status == "ok" for r in run.results), [r.error for r in run.results]
    assert sorted(q["id"] for q in by_id["south"].report["surface"]["parts"]) == sorted(q.id for q in parts)
    assert by_id["tower"].report["surface"]["type"] == "cylinder"
    assert abs(by_id["tower"].report["surface"]["radius_m"] - TOWER_RADIUS_M) < 0.01

    # a batch project with these keys, loaded by the app: the same surfaces
    (root / "app").joinpath("state.json").unlink()
    from rectify.app.project_zip import _from_toml

    loaded, _ = _from_toml(root)
    assert loaded["facades"]["south"]["surface"]["parts"] == [
        {"id": q.id, "depth_m": q.depth_m, "polygon": q.polygon.tolist()} for q in parts
    ]
    assert loaded["facades"]["tower"]["surface"]["kind"] == "cylinder"
    assert loaded["facades"]["tower"]["surface"]["zero"] in ("180", "180.0")


def test_drawing_a_part_is_undone_step_by_step():
    p = sup.new_project()
    p["facades"]["a"] = f = sup.new_facade("a")
    h = History()
    h.reset(p)
    for c in SQUARE[:2]:
        f["surface"] = app_surfaces.add_part_vertex(dict(f["surface"], kind="stepped"), c)
        h.record(p)
    assert len(f["surface"]["parts"][0]["polygon"]) == 2
    h.undo(p)
    assert len(p["facades"]["a"]["surface"]["parts"][0]["polygon"]) == 1
    h.undo(p)
    assert p["facades"]["a"]["surface"]["parts"] == []


# ---------------------------------------------------------------------------- the app (AppTest)
def _run_app(project: dict) -> AppTest:
    at = AppTest.from_file(APP, default_timeout=300)
    at.session_state["rectify_project"] = project
    at.run()
    assert not at.exception, [e.message for e in at.exception]
    return at


def test_rectify_runs_the_stepped_path_and_shows_each_parts_residuals(relief):
    at = _run_app(_project(relief, "south", {"kind": "stepped", "parts": _true_parts(relief)}))
    at.button(key="rectify_btn").click().run()
    assert not at.exception, [e.message for e in at.exception]
    res = at.session_state["rectify_results"]["south"]
    r = res["report"]
    assert r["surface"]["type"] == "stepped" and r["verdict"] == "pass"
    table = next(d.value for d in at.dataframe if "part" in d.value.columns)
    assert list(table["part"]) == [q["id"] for q in r["surface"]["parts"]] + ["wall"]
    b1 = table[table["part"] == "B1"].iloc[0]
    assert set(b1["points"].split(", ")) == {"B1", "B2"}  # the balcony fronts' targets on their part
    assert b1["max (mm)"] < 4.0
    assert "STEPPED_PARTS" in res["files"]["south.dxf"].decode("utf-8", "replace")
    labels = [b.proto.label for b in at.get("download_button")]
    assert "stepped parts GeoJSON (south.planes.geojson)" in labels, labels
    assert json.loads(res["files"]["south.report.json"])["surface"]["parts"][0]["id"] == "R2"
    # the same photo as one plane, in the same session: the balcony fronts come out off their place
    at.radio(key=f"surface_kind_south~{at.session_state['rectify_gen']}").set_value("plane").run()
    at.button(key="rectify_btn").click().run()
    plain = at.session_state["rectify_results"]["south"]["report"]
    assert plain.get("surface") in (None, {}) or plain["surface"].get("type") != "stepped"


def test_rectify_develops_a_cylinder_and_shows_its_radius(tower):
    at = _run_app(_project(tower, "tower", {"kind": "cylinder", "zero": "180"}))
    shown = "\n".join(c.value for c in at.caption)
    assert "Fitted cylinder: radius 2.99" in shown or "Fitted cylinder: radius 3.00" in shown
    # section 4's one-plane fit of a round wall is no verdict: said so, never shown as one
    assert not any(e.value.startswith("Verdict:") for e in at.error), [e.value for e in at.error]
    assert any("developed as a cylinder: its verdict is the development's" in i.value for i in at.info)
    at.button(key="rectify_btn").click().run()
    assert not at.exception, [e.message for e in at.exception]
    r = at.session_state["rectify_results"]["tower"]["report"]
    assert r["surface"]["type"] == "cylinder" and abs(r["surface"]["radius_m"] - TOWER_RADIUS_M) < 0.01
    assert r["surface"]["developed"]["arc_deg"] is not None
    assert "tower_points.csv" not in at.session_state["rectify_results"]["tower"]["files"]
    assert any("Developed " in c.value and "of arc" in c.value for c in at.caption)


def test_a_cylinder_the_points_cannot_support_is_one_line(tower):
    p = _project(tower, "tower", {"kind": "cylinder"})
    f = p["facades"]["tower"]
    f["rows"] = copy.deepcopy(f["rows"][:4])
    at = _run_app(p)
    errors = [e.value for e in at.error if e.value.startswith("Cylinder:")]
    assert errors and "needs at least 5 control points" in errors[0] and "\n" not in errors[0]


def test_the_surface_choice_is_undone_and_redone(tower):
    at = _run_app(_project(tower, "tower", {}))
    key = lambda: f"surface_kind_tower~{at.session_state['rectify_gen']}"  # noqa: E731
    at.radio(key=key()).set_value("cone").run()
    assert at.session_state["rectify_project"]["facades"]["tower"]["surface"]["kind"] == "cone"
    at.button(key="undo_btn").click().run()
    assert at.session_state["rectify_project"]["facades"]["tower"]["surface"]["kind"] == "plane"
    assert at.radio(key=key()).value == "plane"  # the widget shows the project's value again
    at.button(key="redo_btn").click().run()
    assert at.radio(key=key()).value == "cone"


def test_a_corner_moves_and_a_move_that_makes_the_part_cross_itself_is_refused():
    s = app_surfaces.new_surface()
    for xy in ((0, 0), (2, 0), (2, 1), (0, 1)):
        s = app_surfaces.add_part_vertex(s, xy)
    s, _ = app_surfaces.close_part(s)
    moved = app_surfaces.move_part_corner(s, "P1", 2, (2.5, 1.5))
    assert moved["parts"][0]["polygon"] == [[0, 0], [2, 0], [2.5, 1.5], [0, 1]]
    assert s["parts"][0]["polygon"][2] == [2, 1]  # a copy: the surface given is unchanged
    with pytest.raises(ElementsError, match="P1"):  # a bow tie: the edges cross
        app_surfaces.move_part_corner(s, "P1", 2, (0, -1))
    s = app_surfaces.add_part_vertex(s, (5, 5))  # a part still open is not checked yet
    assert app_surfaces.move_part_corner(s, "P2", 0, (6, 6))["parts"][1]["polygon"] == [[6, 6]]
