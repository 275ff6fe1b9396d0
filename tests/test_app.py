"""app.py under streamlit's AppTest: the main flows with seeded session state.

AppTest cannot click the image components (overview, loupe): their handlers are plain
functions (rectify.app.state.place_loupe / place_pending, tested there), and these
tests seed what they would have set.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("streamlit")
from helpers import gray_jpeg, relief_table_rows  # noqa: E402
from streamlit.testing.v1 import AppTest  # noqa: E402

from rectify.app import elements as app_elements  # noqa: E402
from rectify.app import state as sup  # noqa: E402

# the autosaves of these sessions go to a folder of their own, never the user's ~/.cache/rectify-app
os.environ.setdefault("RECTIFY_APP_DATA", tempfile.mkdtemp(prefix="rectify-app-data-"))

ROOT = Path(__file__).resolve().parents[1]
APP = str(ROOT / "app.py")
SAMPLES = ROOT / "samples"


def _app(project=None) -> AppTest:
    at = AppTest.from_file(APP, default_timeout=120)
    if project is not None:
        at.session_state["rectify_project"] = project
    return at


def _sample_project(points: bool = True, camera: bool = True) -> dict:
    p = sup.new_project("test")
    p["facades"]["sample"] = sup.facade_from_files(
        "sample",
        SAMPLES / "facade.jpg",
        SAMPLES / "facade_points.csv" if points else None,
        SAMPLES / "camera.json" if camera else None,
    )
    p["current"] = "sample"
    return p


def _texts(at) -> str:
    parts = []
    for kind in ("markdown", "success", "error", "warning", "info", "caption"):
        parts += [str(e.value) for e in getattr(at, kind)]
    return "\n".join(parts)


def _w(at, name: str) -> str:
    """The key of a widget drawn from the project (rectify.app.ui.session.wkey) in the last run."""
    return f"{name}~{at.session_state['rectify_gen']}"


def _form(at, name: str) -> str:
    """The key of the point form's field ``name`` (id, role, X, Y) as drawn in the last run."""
    return f"pt_{name}~{at.session_state['rectify_form']['gen']}"


def _no_failure(at) -> None:
    assert not at.exception, [e.message for e in at.exception]


def test_empty_app_starts():
    at = _app()
    at.run()
    _no_failure(at)
    assert "Upload the photo of the facade" in _texts(at)
    assert at.session_state["rectify_project"]["current"] == "facade1"


def test_seeded_sample_shows_verdict_and_rectifies():
    from rasterio.io import MemoryFile

    at = _app(_sample_project())
    at.run()
    _no_failure(at)
    assert not at.error, [e.value for e in at.error]
    assert "Verdict: **PASS**" in _texts(at)
    # 8 control + 6 check points in the residual table
    assert any(len(t.value) == 14 and "vX (mm)" in t.value.columns for t in at.table)
    (facades,) = [t.value for t in at.table if "rectified" in t.value.columns]  # section 7
    assert list(facades["rectified"]) == ["no"]
    at.button(key="rectify_btn").click().run()
    _no_failure(at)
    (facades,) = [t.value for t in at.table if "rectified" in t.value.columns]
    assert list(facades["rectified"]) == ["yes"]  # drawn before section 5 rectified: run again
    assert not at.error, [e.value for e in at.error]
    labels = [b.proto.label for b in at.get("download_button")]
    for expected in (
        "GeoTIFF (sample.tif)",
        "JPEG (sample.jpg)",
        "JPEG world file (sample.jgw)",
        "HTML report (sample.report.html)",
        "DXF drawing (sample.dxf)",
        "points CSV (sample_points.csv)",
        "relief allowance map GeoTIFF (sample.relief.tif)",
        "PDF drawing sheet (sample.pdf)",
    ):
        assert expected in labels, (expected, labels)
    tif_kinds = [b.split(" (")[0] for b in labels if b.endswith(".tif)")]
    assert len(tif_kinds) == len(set(tif_kinds)) >= 2, labels  # no two GeoTIFF buttons of one name
    res = at.session_state["rectify_results"]["sample"]
    assert res["report"]["verdict"] == "pass"
    with MemoryFile(res["files"]["sample.tif"]) as mem, mem.open() as ds:
        assert ds.res == pytest.approx((0.005, 0.005))  # design GSD of 1:50
        x0, y0, x1, y1 = res["report"]["raster"]["extent"]
        assert ds.bounds.left == pytest.approx(x0) and ds.bounds.top == pytest.approx(y1)
    # the rerun after rectifying keeps everything (session state)
    at.run()
    _no_failure(at)
    assert "Rectified in" in _texts(at)


def test_bad_input_is_a_message_not_a_traceback():
    p = _sample_project()
    rows = p["facades"]["sample"]["rows"]
    for k, r in enumerate(rows[:4]):  # four control points on one line
        r.update(x_px=100.0 + 50 * k, y_px=200.0 + 25 * k, X=float(k), Y=0.0, role="control")
    for r in rows[4:]:
        r["role"] = "off"
    at = _app(p)
    at.run()
    _no_failure(at)
    assert any("Quality: points T01, T03, T06 lie nearly on one straight line" in str(e.value) for e in at.error)
    # a bad scale too
    at.text_input(key=_w(at, "scale")).input("1:abc").run()
    _no_failure(at)
    assert any("cannot read the drawing scale '1:abc'" in str(e.value) for e in at.error)


def test_form_saves_the_pending_point():
    p = _sample_project(points=False)
    f = p["facades"]["sample"]
    sup.place_loupe(f, (384.1, 148.6), (2400, 1600), zoom=10)
    assert sup.place_pending(f, (384.11, 148.57)) is None
    at = _app(p)
    at.run()
    _no_failure(at)
    assert "x_px = 384.11, y_px = 148.57" in _texts(at)
    at.text_input(key=_form(at, "id")).input("T01")
    at.number_input(key=_form(at, "X")).set_value(0.2985)
    at.number_input(key=_form(at, "Y")).set_value(7.6996)
    at.button[[b.label for b in at.button].index("Save point")].click().run()
    _no_failure(at)
    rows = at.session_state["rectify_project"]["facades"]["sample"]["rows"]
    assert rows == [{"id": "T01", "X": 0.2985, "Y": 7.6996, "role": "control", "x_px": 384.11, "y_px": 148.57}]
    assert at.text_input(key=_form(at, "id")).value == "T02"  # ready for the next point
    assert at.session_state["rectify_project"]["facades"]["sample"]["pending"] is None
    assert "Mark at least 4 control points" in _texts(at)


def test_rectangle_adds_four_points_and_the_form_prefills():
    p = _sample_project(points=False)
    at = _app(p)
    at.run()
    at.number_input(key="rect_w").set_value(1.2)
    at.number_input(key="rect_h").set_value(2.0)
    at.text_input(key="rect_prefix").input("W3")
    at.button[[b.label for b in at.button].index("Add its 4 corners")].click().run()
    _no_failure(at)
    rows = at.session_state["rectify_project"]["facades"]["sample"]["rows"]
    assert [(r["id"], r["X"], r["Y"]) for r in rows] == [
        ("W3-BL", 0, 0),
        ("W3-BR", 1.2, 0),
        ("W3-TR", 1.2, 2.0),
        ("W3-TL", 0, 2.0),
    ]
    # a click in the loupe now prefills the first corner still to be marked
    todo = sup.place_pending(at.session_state["rectify_project"]["facades"]["sample"], (10, 20))
    assert todo == {"id": "W3-BL", "X": 0.0, "Y": 0.0, "role": "control"}


def test_several_facades_survive_reruns():
    p = _sample_project()
    p["facades"]["north"] = sup.new_facade("north")
    at = _app(p)
    at.run()
    at.selectbox(key=_w(at, "facade_select")).select("north").run()
    _no_failure(at)
    at.run()
    assert at.session_state["rectify_project"]["current"] == "north"
    assert "Upload the photo of the facade" in _texts(at)
    assert len(at.session_state["rectify_project"]["facades"]["sample"]["rows"]) == 14  # not lost
    at.selectbox(key=_w(at, "facade_select")).select("sample").run()
    at.run()
    _no_failure(at)
    assert "Verdict: **PASS**" in _texts(at)


def test_elements_geojson_and_batch(tmp_path, monkeypatch):
    pytest.importorskip("rectify.elements")
    pytest.importorskip("rectify.batch.runner")
    p = _sample_project()
    p["facades"]["sample"]["elements"] = [
        {"element": "w1", "layer": "window", "kind": "polygon", "X": x, "Y": y}
        for x, y in ((1.0, 1.0), (2.2, 1.0), (2.2, 3.0), (1.0, 3.0))
    ]
    p["building_toml"] = (
        "footprint = [[0, 0], [12, 0], [12, 6], [0, 6]]\nheight = 8.0\n\n"
        '[[building.wall]]\nfacade = "sample"\nedge = [0, 1]\n'
    )
    at = _app(p)
    at.run()
    _no_failure(at)
    assert "Elements GeoJSON" in [b.proto.label for b in at.get("download_button")]
    assert "1 element(s) on layer(s) window" in _texts(at)
    at.button(key="batch_btn").click().run()
    _no_failure(at)
    assert not at.error, [e.value for e in at.error]
    res = at.session_state["rectify_batch"]
    assert [(r["facade"], r["status"], r["verdict"]) for r in res["rows"]] == [("sample", "ok", "pass")]
    assert "project.report.html" in res["files"]
    assert "project.sheets.pdf" in res["files"] and res["files"]["project.sheets.pdf"].startswith(b"%PDF")
    assert res["model"]["status"] in ("ok", "skipped"), res["model"]  # the [building] table was used
    assert res["model"]["status"] != "failed"
    if res["model"]["status"] == "ok":
        assert "model.zip" in res["files"] and any(n.endswith(".glb") for n in res["files"])
        # <model-viewer> ships in rectify/data, so the GLB is embedded, not only its preview
        assert os.path.isfile(os.path.join(ROOT, "rectify", "data", "model-viewer.min.js"))
        assert "viewer (<model-viewer>) is not installed here" not in _texts(at)
        # without the script the preview image and a note stand in
        monkeypatch.setattr(
            os.path,
            "isfile",
            lambda p, _isfile=os.path.isfile: False if str(p).endswith("model-viewer.min.js") else _isfile(p),
        )
        at.run()
        _no_failure(at)
        assert "viewer (<model-viewer>) is not installed here" in _texts(at)


def test_sample_button_and_exif_orientation(tmp_path):
    from PIL import Image

    at = _app()
    at.run()
    at.button(key="load_sample").click().run()
    _no_failure(at)
    assert at.session_state["rectify_project"]["current"] == "sample"
    assert "Verdict: **PASS**" in _texts(at)

    # the same photo stored rotated, with EXIF orientation 6 (a viewer turns it back):
    # points marked on the displayed photo give the same fit, in the raw frame
    raw = Image.open(SAMPLES / "facade.jpg").transpose(Image.Transpose.ROTATE_90)  # 1600 x 2400
    exif = Image.Exif()
    exif[0x0112] = 6
    raw.save(tmp_path / "rotated.jpg", quality=95, exif=exif)
    results = {}
    for name, photo in (("plain", SAMPLES / "facade.jpg"), ("rotated", tmp_path / "rotated.jpg")):
        p = sup.new_project(name)
        p["facades"]["f"] = sup.facade_from_files("f", photo, SAMPLES / "facade_points.csv")
        p["current"] = "f"
        at = _app(p)
        at.run()
        _no_failure(at)
        # no lens correction here: the verdict fails (shown as an error), nothing else may
        assert [str(e.value)[:13] for e in at.error] == ["Verdict: **FA"]
        f = at.session_state["rectify_project"]["facades"]["f"]
        assert at.session_state["rectify_cache"]["f"]["size"] == (2400, 1600)  # shown as displayed
        at.button(key="rectify_btn").click().run()
        _no_failure(at)
        results[name] = (f["orientation"], f["raw_size"], at.session_state["rectify_results"]["f"]["report"])
    assert results["rotated"][:2] == (6, [1600, 2400]) and results["plain"][:2] == (1, [2400, 1600])
    a, b = results["plain"][2], results["rotated"][2]
    assert b["image"]["exif_orientation"] == 6
    assert b["rmse_control_m"] == pytest.approx(a["rmse_control_m"], abs=1e-9)
    assert b["raster"]["extent"] == pytest.approx(a["raster"]["extent"], abs=1e-6)


def _geometric_project(mode: str) -> dict:
    from test_app_geometric import sample_facade

    p = sup.new_project("test")
    p["facades"]["s"] = sample_facade(mode)
    p["current"] = "s"
    return p


@pytest.mark.parametrize("mode", ["lines", "distances"])
def test_geometric_modes_solve_rectify_and_download(mode):
    from rasterio.io import MemoryFile

    at = _app(_geometric_project(mode))
    at.run()
    _no_failure(at)
    assert not at.error, [e.value for e in at.error]
    assert at.radio(key=_w(at, "mode_s")).value == mode
    text = _texts(at)
    if mode == "lines":  # one known length: nothing checks the scale (no PASS without redundancy)
        assert "Verdict: **not verified — no redundancy, no check points**" in text
        assert "Verdict: **PASS**" not in text and re.search(r"propagated σ up to [\d.]+ mm", text)
    else:  # 10 distances between 5 points: redundancy 2
        assert "Verdict: **PASS**" in text
    if mode == "lines":
        assert "**Lines**: 6 lines" in text
        assert any(list(t.value.columns) == ["line", "direction", "length (px)", "residual (px)"] for t in at.table)
    else:
        table = next(t.value for t in at.table if "residual (mm)" in t.value.columns)
        assert len(table) == 10 and (table["residual (mm)"].astype(float).abs() < 2).all()
    at.button(key="rectify_btn").click().run()
    _no_failure(at)
    assert not at.error, [e.value for e in at.error]
    labels = [b.proto.label for b in at.get("download_button")]
    for expected in (
        "GeoTIFF (s.tif)",
        "HTML report (s.report.html)",
        "DXF drawing (s.dxf)",
        "points CSV (s_points.csv)",
    ):
        assert expected in labels, (expected, labels)
    res = at.session_state["rectify_results"]["s"]
    assert res["report"]["geometric"]["method"]
    with MemoryFile(res["files"]["s.tif"]) as mem, mem.open() as ds:
        x0, y0, x1, y1 = res["report"]["raster"]["extent"]
        assert ds.bounds.left == pytest.approx(x0) and ds.bounds.top == pytest.approx(y1)
        assert ds.res == pytest.approx((0.005, 0.005))
    # the datum is the first point of the scale / of the first distance: T19 at (0, 0)
    assert -1 < x0 < 0 and -1 < y0 < 0 and 11.4 < x1 < 13 and 7.4 < y1 < 9


def test_geometric_mode_missing_inputs_and_bad_rows():
    p = _geometric_project("lines")
    f = p["facades"]["s"]
    f["lines"] = f["lines"][:4]
    at = _app(p)
    at.run()
    _no_failure(at)
    assert "Mark at least 2 horizontal and 2 vertical lines (3 h, 1 v so far)." in _texts(at)
    p = _geometric_project("lines")
    p["facades"]["s"]["geo_scale"]["b"] = "T99"
    at = _app(p)
    at.run()
    _no_failure(at)
    assert any("point(s) 'T99' are not marked" in str(e.value) for e in at.error)
    # switching the mode keeps the tables (session state)
    at.radio(key=_w(at, "mode_s")).set_value("points").run()
    _no_failure(at)
    f = at.session_state["rectify_project"]["facades"]["s"]
    assert f["mode"] == "points" and len(f["lines"]) == 6
    assert "Verdict: **PASS**" in _texts(at)


def test_loupe_clicks_in_lines_mode_add_a_line():
    from rectify.app.ui.modes import handle_line_click

    p = _geometric_project("lines")
    at = _app(p)
    at.run()
    f = at.session_state["rectify_project"]["facades"]["s"]
    # what a loupe click does in lines mode (AppTest cannot click the component)
    ss = at.session_state
    ss["click_target"], ss["line_dir"] = "line end", "v"
    import rectify.app.ui.modes as modes

    saved = modes.ss
    modes.ss = ss
    try:
        assert handle_line_click(f, (1000.0, 300.0)) and f["line_start"] == [1000.0, 300.0]
        assert handle_line_click(f, (1001.0, 1200.0))
    finally:
        modes.ss = saved
    assert f["lines"][-1] == {
        "id": "L7",
        "x1_px": 1000.0,
        "y1_px": 300.0,
        "x2_px": 1001.0,
        "y2_px": 1200.0,
        "direction": "v",
    }
    at.run()
    _no_failure(at)
    assert "3 horizontal and 4 vertical line(s)" in _texts(at)
    assert len(at.session_state["rectify_project"]["facades"]["s"]["lines"]) == 7


def test_elements_drawn_on_the_preview_go_into_the_dxf():
    pytest.importorskip("rectify.elements")
    import ezdxf

    at = _app(_sample_project())
    at.run()
    at.button(key="rectify_btn").click().run()
    _no_failure(at)
    res = at.session_state["rectify_results"]["sample"]
    ras = res["report"]["raster"]
    h, w = res["preview"].shape[:2]
    # three clicks on the preview (shown at 1100 CSS px at most), as preview_drawing maps them
    shown = (min(w, 1100), round(h * min(w, 1100) / w))
    f = at.session_state["rectify_project"]["facades"]["sample"]
    rows = []
    for d in ((100, 100), (300, 100), (300, 250)):
        rows = app_elements.add_vertex(
            rows, "W1", "windows", "polygon", app_elements.preview_to_facade([d], shown, ras)[0]
        )
    f["elements"] = rows
    at.session_state["rectify_editor"][("el", "sample")] = {"ver": 5, "base": rows}
    at.run()
    _no_failure(at)
    assert not at.error, [e.value for e in at.error]
    assert "1 element(s) on layer(s) windows" in _texts(at)
    assert "Elements GeoJSON" in [b.proto.label for b in at.get("download_button")]
    dxf = at.session_state["rectify_results"]["sample"]["files"]["sample.dxf"]
    import io

    doc = ezdxf.read(io.StringIO(dxf.decode("utf-8", errors="replace")))
    polys = [e for e in doc.modelspace() if e.dxftype() == "LWPOLYLINE" and "window" in e.dxf.layer.lower()]
    assert polys, sorted({e.dxf.layer for e in doc.modelspace()})
    got = np.array([p[:2] for p in polys[0].get_points()])
    np.testing.assert_allclose(sorted(map(tuple, got)), sorted((r["X"], r["Y"]) for r in rows), atol=1e-6)


def test_line_proposals_offered_and_deleted_before_the_solve():
    p = _geometric_project("lines")
    f = p["facades"]["s"]
    f["lines"] = []
    at = _app(p)
    at.run()
    _no_failure(at)
    assert "Mark at least 2 horizontal and 2 vertical lines (0 h, 0 v so far)" in _texts(at)
    at.button(key="propose_s").click().run()
    _no_failure(at)
    lines = at.session_state["rectify_project"]["facades"]["s"]["lines"]
    assert len(lines) >= 4 and {r["direction"] for r in lines} == {"h", "v"}
    assert [r["id"] for r in lines][:2] == ["A1", "A2"]
    assert "lines proposed" in _texts(at)
    drop = [r["id"] for r in lines if r["direction"] == "h"][:1]
    at.multiselect(key=_w(at, "drop_lines_s")).set_value(drop).run()
    at.button(key="drop_btn_s").click().run()
    _no_failure(at)
    left = at.session_state["rectify_project"]["facades"]["s"]["lines"]
    assert len(left) == len(lines) - 1 and drop[0] not in {r["id"] for r in left}
    assert "PASS" not in " ".join(str(e.value) for e in at.success)  # one known length: not verified


def test_messages_speak_of_the_apps_controls():
    from rectify.app.geometric import app_words

    assert (
        app_words("or the camera calibration (--camera)")
        == "or the camera calibration (the camera choice in section 1)"
    )
    assert "--" not in app_words("--distance A,B: expected --rectangle")


def test_undo_redo_buttons_and_the_autosave_offered_after_a_reload(tmp_path, monkeypatch):
    monkeypatch.setenv("RECTIFY_APP_DATA", str(tmp_path))
    at = _app(_sample_project())
    at.run()
    _no_failure(at)
    at.text_input(key=_w(at, "scale")).input("1:20").run()
    assert at.session_state["rectify_project"]["settings"]["scale"] == "1:20"
    assert list((tmp_path / "autosave").glob("*/*.zip")), "an edit is autosaved"
    at.button(key="undo_btn").click().run()
    _no_failure(at)
    assert at.session_state["rectify_project"]["settings"]["scale"] == "1:50"
    assert at.text_input(key=_w(at, "scale")).value == "1:50"  # the widget shows the project's value
    at.button(key="redo_btn").click().run()
    assert at.text_input(key=_w(at, "scale")).value == "1:20"
    # a reload is a new session of the same browser: the autosave is offered and restores the project
    fresh = _app()
    fresh.session_state["rectify_owner"] = at.session_state["rectify_owner"]  # its cookie
    fresh.run()
    _no_failure(fresh)
    restore = [b for b in fresh.button if str(b.label).startswith("Restore test — 1 facade")]
    assert restore, [b.label for b in fresh.button]
    restore[0].click().run()
    _no_failure(fresh)
    p = fresh.session_state["rectify_project"]
    assert p["settings"]["scale"] == "1:20" and len(p["facades"]["sample"]["rows"]) == 14
    assert fresh.text_input(key=_w(fresh, "scale")).value == "1:20"


def test_raster_preview_goes_through_the_capped_reader(tmp_path):
    """The preview of a raster: RGB(A), at most 1400 px a side; a bomb or a broken file: none."""
    import struct
    import zlib

    import cv2

    from rectify.app.ui.outputs import raster_preview

    bgra = np.zeros((300, 2800, 4), np.uint8)
    bgra[..., 0], bgra[..., 3] = 255, 200  # blue, mostly opaque
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    shown = raster_preview(str(tmp_path / "a.png"))
    assert shown.shape == (150, 1400, 4) and tuple(shown[0, 0]) == (0, 0, 255, 200)
    cv2.imwrite(str(tmp_path / "g.jpg"), np.full((20, 30), 90, np.uint8))
    assert raster_preview(str(tmp_path / "g.jpg")).shape == (20, 30, 3)
    data = bytearray((tmp_path / "a.png").read_bytes())
    data[16:24] = struct.pack(">II", 30_000, 30_000)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    (tmp_path / "bomb.png").write_bytes(bytes(data))
    assert raster_preview(str(tmp_path / "bomb.png")) is None
    (tmp_path / "bad.png").write_bytes(b"not a png")
    assert raster_preview(str(tmp_path / "bad.png")) is None


def test_wall_plane_picker_reprojects_and_undoes(tmp_path, monkeypatch):
    """Points in E, N, H: the table shows E, N, H, the picker names the wall points, the
    quality table says which define the plane and how far each is from it; undo restores."""
    monkeypatch.setenv("RECTIFY_APP_DATA", str(tmp_path))
    rows, _ = relief_table_rows()
    p = sup.new_project("relief")
    f = sup.new_facade("front")
    f.update(rows=rows, photo_name="front.jpg", photo_bytes=gray_jpeg(), raw_size=[1600, 1200])
    p["facades"]["front"], p["current"] = f, "front"
    at = _app(p)
    at.run()
    _no_failure(at)
    picker = at.multiselect(key=_w(at, "plane_front"))
    assert "W1" in picker.options and "W9" not in picker.options  # check points never define it
    before = {r["id"]: (r["X"], r["Y"]) for r in at.session_state["rectify_project"]["facades"]["front"]["rows"]}
    picker.set_value(["W1", "W3", "W6", "W7"]).run()
    _no_failure(at)
    g = at.session_state["rectify_project"]["facades"]["front"]
    assert g["plane"] == ["W1", "W3", "W6", "W7"]
    assert any(before[r["id"]] != (r["X"], r["Y"]) for r in g["rows"])  # projected into the picked plane
    table = next(t.value for t in at.table if "vX (mm)" in t.value.columns)
    assert {"wall plane", "off plane (mm)", "relief"} <= set(table.columns)
    assert set(table.loc[table["wall plane"] == "defines", "id"]) == {"W1", "W3", "W6", "W7"}
    assert "Wall plane (picked) from W1, W3, W6, W7" in _texts(at)
    at.button(key="undo_btn").click().run()
    _no_failure(at)
    g = at.session_state["rectify_project"]["facades"]["front"]
    assert g["plane"] is None and {r["id"]: (r["X"], r["Y"]) for r in g["rows"]} == before


def test_an_undo_is_autosaved_and_other_browsers_see_nothing(tmp_path, monkeypatch):
    """Edit, undo, reload, restore: the state before the reload (the undone edit stays undone);
    a browser with another identity is offered none of it."""
    monkeypatch.setenv("RECTIFY_APP_DATA", str(tmp_path))
    at = _app(_sample_project())
    at.run()
    at.text_input(key=_w(at, "scale")).input("1:20").run()
    at.button(key="undo_btn").click().run()
    _no_failure(at)
    assert at.session_state["rectify_project"]["settings"]["scale"] == "1:50"
    fresh = _app()
    fresh.session_state["rectify_owner"] = at.session_state["rectify_owner"]
    fresh.run()
    restore = [b for b in fresh.button if str(b.label).startswith("Restore test")]
    assert len(restore) == 1
    restore[0].click().run()
    _no_failure(fresh)
    assert fresh.session_state["rectify_project"]["settings"]["scale"] == "1:50"
    other = _app()
    other.run()
    _no_failure(other)
    assert other.session_state["rectify_owner"] != at.session_state["rectify_owner"]
    assert not [b for b in other.button if str(b.label).startswith("Restore")]


def test_typing_an_existing_id_shows_its_values_and_an_explicit_role_change_applies():
    at = _app(_sample_project())
    at.run()
    _no_failure(at)
    rows = at.session_state["rectify_project"]["facades"]["sample"]["rows"]
    check = next(r for r in rows if r["role"] == "check")
    at.text_input(key=_form(at, "id")).input(check["id"]).run()
    _no_failure(at)
    assert at.selectbox(key=_form(at, "role")).value == "check"
    assert at.number_input(key=_form(at, "X")).value == pytest.approx(check["X"])
    assert at.number_input(key=_form(at, "Y")).value == pytest.approx(check["Y"])
    at.selectbox(key=_form(at, "role")).set_value("control")
    at.button[[b.label for b in at.button].index("Save point")].click().run()
    _no_failure(at)
    rows = at.session_state["rectify_project"]["facades"]["sample"]["rows"]
    saved = next(r for r in rows if r["id"] == check["id"])
    assert saved["role"] == "control" and (saved["X"], saved["Y"]) == (check["X"], check["Y"])
    at.button(key="undo_btn").click().run()  # and the change can be undone
    rows = at.session_state["rectify_project"]["facades"]["sample"]["rows"]
    assert next(r for r in rows if r["id"] == check["id"])["role"] == "check"


def test_specification_select_is_a_setting_with_undo():
    at = _app(_sample_project())
    at.run()
    _no_failure(at)
    box = at.selectbox(key=_w(at, "spec"))
    assert box.value == "egr" and any("Eckstein stage III" in o for o in box.options)
    box.select("eckstein-III").run()
    _no_failure(at)
    assert at.session_state["rectify_project"]["settings"]["spec"] == "eckstein-III"
    at.selectbox(key=_w(at, "spec")).select("custom").run()
    at.text_input(key=_w(at, "spec_custom")).input("custom:12mm:sigma").run()
    _no_failure(at)
    assert at.session_state["rectify_project"]["settings"]["spec"] == "custom:12mm:sigma"
    at.button(key="undo_btn").click().run()
    _no_failure(at)
    assert at.session_state["rectify_project"]["settings"]["spec"] != "custom:12mm:sigma"


def test_nudge_and_next_point_buttons_with_their_shortcuts():
    p = _sample_project()
    f = p["facades"]["sample"]
    sup.place_loupe(f, (384.1, 148.6), (2400, 1600), zoom=10)
    f["last_marked"] = "T01"
    x0 = next(r for r in f["rows"] if r["id"] == "T01")["x_px"]
    at = _app(p)
    at.run()
    _no_failure(at)
    right = at.button(key="nudge_right_sample")
    assert right.proto.shortcut.lower() == "alt+right" and at.button(key="undo_btn").proto.shortcut.lower() == "alt+z"
    right.click().run()
    _no_failure(at)
    rows = at.session_state["rectify_project"]["facades"]["sample"]["rows"]
    assert next(r for r in rows if r["id"] == "T01")["x_px"] == pytest.approx(x0 + 0.1, abs=1e-9)
    at.button(key="undo_btn").click().run()
    rows = at.session_state["rectify_project"]["facades"]["sample"]["rows"]
    assert next(r for r in rows if r["id"] == "T01")["x_px"] == pytest.approx(x0, abs=1e-12)


def test_edits_nudge_point():
    from rectify.app import edits

    rows = [{"id": "A", "X": 1.0, "Y": 1.0, "role": "control", "x_px": 10.0, "y_px": 20.0}]
    assert edits.nudge_point(rows, "A", 0.1, -0.1)[0]["x_px"] == pytest.approx(10.1)
    with pytest.raises(Exception, match="no pixel to nudge"):
        edits.nudge_point([{**rows[0], "x_px": None, "y_px": None}], "A", 0.1, 0)


def test_an_undo_keeps_a_result_whose_inputs_it_gives_back(tmp_path, monkeypatch):
    """Rectify at 1:50, edit the scale, undo: the facade has the inputs of its result again and
    stays rectified. Rectify at 1:20, undo to 1:50: the result no longer matches and is dropped."""
    monkeypatch.setenv("RECTIFY_APP_DATA", str(tmp_path))
    at = _app(_sample_project())
    at.run()

    def rectified() -> bool:
        (facades,) = [t.value for t in at.table if "rectified" in t.value.columns]
        return list(facades["rectified"]) == ["yes"]

    at.button(key="rectify_btn").click().run()
    _no_failure(at)
    assert rectified()
    at.text_input(key=_w(at, "scale")).input("1:20").run()
    at.button(key="undo_btn").click().run()
    _no_failure(at)
    assert at.session_state["rectify_project"]["settings"]["scale"] == "1:50" and rectified()
    at.text_input(key=_w(at, "scale")).input("1:20").run()
    at.button(key="rectify_btn").click().run()
    _no_failure(at)
    assert rectified()
    at.button(key="undo_btn").click().run()
    _no_failure(at)
    assert at.session_state["rectify_project"]["settings"]["scale"] == "1:50" and not rectified()
