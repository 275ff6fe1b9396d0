"""rectify.app.state: click mapping, loupe, points table, rectangle, project zip."""

from __future__ import annotations

import io
import json
import math
import stat
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rectify.app import elements as app_elements
from rectify.app import project_zip as pz
from rectify.app import state as sup
from rectify.batch.project import load_project
from rectify.errors import InputFileError, PointsError, RectifyError, SettingsError

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


# ---------------------------------------------------------------------------- overview mapping
def test_display_to_photo_known_values():
    # 2400 px photo shown 600 CSS px wide: s = 4; CSS pixel 0 covers photo [0, 4) -> centre 1.5
    uv = sup.display_to_photo([[0, 0], [599, 399], [10, 20]], (600, 400), (2400, 1600))
    np.testing.assert_array_equal(uv, [[1.5, 1.5], [2397.5, 1597.5], [41.5, 81.5]])
    # shown at its own size: identity
    np.testing.assert_array_equal(sup.display_to_photo([[7, 9]], (100, 50), (100, 50)), [[7, 9]])
    # enlarged 3x: CSS pixel 4 lies in photo pixel 1 (CSS 3..5), at 1 + 1/3 - ... exactly:
    np.testing.assert_allclose(sup.display_to_photo([[4, 3]], (30, 30), (10, 10)), [[1.0, 2 / 3]], atol=1e-15)


def test_display_mapping_per_axis():
    # a shown height rounded by the browser (1067 -> 373.45 -> 373) maps each axis on its own
    uv = sup.display_to_photo([[559, 372]], (560, 373), (2400, 1600))
    np.testing.assert_allclose(uv, [[(559.5) * 2400 / 560 - 0.5, (372.5) * 1600 / 373 - 0.5]])


def test_photo_edges_are_the_shown_edges():
    # the left edge of CSS pixel 0 (d = -0.5) is the left edge of photo pixel 0 (u = -0.5)
    np.testing.assert_array_equal(sup.display_to_photo([[-0.5, -0.5]], (600, 400), (2400, 1600)), [[-0.5, -0.5]])
    np.testing.assert_array_equal(sup.display_to_photo([[599.5, 399.5]], (600, 400), (2400, 1600)), [[2399.5, 1599.5]])


@settings(max_examples=200, deadline=None)
@given(
    W=st.integers(1, 12000),
    H=st.integers(1, 12000),
    w=st.integers(1, 3000),
    h=st.integers(1, 3000),
    fu=st.floats(0, 1),
    fv=st.floats(0, 1),
)
def test_display_round_trip(W, H, w, h, fu, fv):
    uv = np.array([[fu * W - 0.5, fv * H - 0.5]])
    back = sup.display_to_photo(sup.photo_to_display(uv, (w, h), (W, H)), (w, h), (W, H))
    np.testing.assert_allclose(back, uv, rtol=0, atol=1e-9 * max(W, H))


@settings(max_examples=200, deadline=None)
@given(W=st.integers(10, 12000), w=st.integers(10, 3000), d=st.integers(0, 2999))
def test_a_click_lands_in_the_photo_pixels_under_it(W, w, d):
    """The photo position of CSS pixel d lies inside that CSS pixel's footprint on the photo."""
    d = d % w
    u = sup.display_to_photo([[d, 0]], (w, 1), (W, 1))[0, 0]
    s = W / w
    assert d * s - 0.5 - 1e-9 <= u <= (d + 1) * s - 0.5 + 1e-9


# ---------------------------------------------------------------------------- loupe
def test_loupe_window_centre_and_borders():
    lp = sup.loupe_window((100.2, 50.7), (2400, 1600), n=40, k=10)
    assert (lp.x0, lp.y0, lp.n, lp.k, lp.size) == (80, 31, 40, 10, 400)
    # the pixel holding the centre is the middle of the window
    assert lp.x0 + lp.n // 2 == 100 and lp.y0 + lp.n // 2 == 51
    # at the borders the window shifts inside the photo
    assert (sup.loupe_window((1, 2), (2400, 1600), 40, 10).x0, sup.loupe_window((1, 2), (2400, 1600), 40, 10).y0) == (
        0,
        0,
    )
    far = sup.loupe_window((2399.4, 1599.4), (2400, 1600), 40, 10)
    assert (far.x0, far.y0) == (2360, 1560)
    # a photo smaller than the window is centred in it
    small = sup.loupe_window((5, 5), (10, 30), 40, 10)
    assert small.x0 == -15 and small.y0 == -5
    with pytest.raises(SettingsError):
        sup.loupe_window((5, 5), (100, 100), 2, 10)


def test_loupe_crop_inside_and_at_borders():
    img = np.arange(20 * 30, dtype=np.uint16).reshape(20, 30)
    lp = sup.Loupe(5, 4, 6, 3)
    np.testing.assert_array_equal(sup.loupe_crop(img, lp), img[4:10, 5:11])
    # partly outside: the photo part is copied, the rest is the fill value
    lp = sup.Loupe(-2, 17, 6, 3)
    crop = sup.loupe_crop(img, lp, fill=7)
    np.testing.assert_array_equal(crop[:3, 2:], img[17:20, 0:4])
    assert np.all(crop[3:] == 7) and np.all(crop[:, :2] == 7)
    # completely outside
    assert np.all(sup.loupe_crop(img, sup.Loupe(100, 100, 4, 2), fill=9) == 9)
    rgb = np.zeros((5, 5, 3), np.uint8)
    assert sup.loupe_crop(rgb, sup.Loupe(3, 3, 4, 2)).shape == (4, 4, 3)


def test_enlarge_nearest_with_grid():
    crop = np.array([[0, 200], [100, 255]], np.uint8)
    big = sup.enlarge(crop, 5, grid=False)
    assert big.shape == (10, 10)
    np.testing.assert_array_equal(big[0:5, 5:10], 200)
    grid = sup.enlarge(crop, 5, grid=True)
    # the first row and column of every enlarged pixel are the grid, the rest is untouched
    assert grid[0, 7] == 200 // 2 + 40 and grid[5, 2] == 100 // 2 + 40 and grid[3, 5] == 200 // 2 + 40
    np.testing.assert_array_equal(grid[1:5, 6:10], 200)
    np.testing.assert_array_equal(grid[6:10, 6:10], 255)
    assert grid[0, 0] == 40 and grid[1, 1] == 0  # the grid is visible on black too
    assert np.array_equal(sup.enlarge(crop, 2, grid=True), sup.enlarge(crop, 2, grid=False))  # too small for a grid


def test_loupe_to_photo_known_values():
    lp = sup.Loupe(80, 31, 40, 10)
    # CSS pixel 0 of the 400 px loupe: photo pixel 80 at 1/20 from its left edge
    np.testing.assert_allclose(sup.loupe_to_photo([[0, 0]], (400, 400), lp), [[80 - 0.5 + 0.05, 31 - 0.45]])
    # the centre of enlarged pixel (k/2 within photo pixel j) is the photo pixel centre j
    np.testing.assert_allclose(sup.loupe_to_photo([[5 * 10 + 4.5, 0]], (400, 400), lp)[0, 0], 85.0)
    # a loupe shown at half size still maps to the same photo pixels
    np.testing.assert_allclose(
        sup.loupe_to_photo([[99, 49]], (200, 200), lp), [[80 + 99.5 * 0.2 - 0.5, 31 + 49.5 * 0.2 - 0.5]]
    )


@settings(max_examples=200, deadline=None)
@given(
    x0=st.integers(-50, 5000),
    y0=st.integers(-50, 5000),
    n=st.integers(3, 120),
    k=st.integers(1, 32),
    fu=st.floats(0, 1),
    fv=st.floats(0, 1),
)
def test_loupe_round_trip_and_resolution(x0, y0, n, k, fu, fv):
    lp = sup.Loupe(x0, y0, n, k)
    uv = np.array([[x0 - 0.5 + fu * n, y0 - 0.5 + fv * n]])
    d = sup.photo_to_loupe(uv, (lp.size, lp.size), lp)
    np.testing.assert_allclose(sup.loupe_to_photo(d, (lp.size, lp.size), lp), uv, atol=1e-9)
    # clicking the CSS pixel under the point (a whole number) places it to 1/(2k) px
    clicked = sup.loupe_to_photo(np.clip(np.round(d), 0, lp.size - 1), (lp.size, lp.size), lp)
    assert np.all(np.abs(clicked - uv) <= 0.5 / k + 1e-9)


def test_overview_image_is_small_rgb():
    bgr = np.zeros((3000, 4000, 3), np.uint8)
    bgr[..., 0] = 255  # blue in BGR
    ov = sup.overview_image(bgr, max_side=1600)
    assert ov.shape == (1200, 1600, 3) and ov.dtype == np.uint8
    assert ov[0, 0].tolist() == [0, 0, 255]  # RGB
    grey16 = np.full((100, 50), 65535, np.uint16)
    ov = sup.overview_image(grey16)
    assert ov.shape == (100, 50, 3) and ov.dtype == np.uint8 and ov.max() == 255


def test_refine_corner_finds_a_saddle():
    img = np.zeros((60, 60), np.float32)
    cu, cv = 30.3, 27.6  # saddle of a checker corner, sub-pixel
    yy, xx = np.mgrid[0:60, 0:60].astype(np.float64)
    # a smooth (band-limited) quadrant pattern whose saddle is exactly (cu, cv)
    img[:] = 125 + 95 * np.tanh((xx - cu) / 1.2) * np.tanh((yy - cv) / 1.2)
    found = sup.refine_corner(img, (32.0, 26.0))
    assert np.hypot(*(found - (cu, cv))) < 0.1
    colour = np.dstack([img] * 3).astype(np.uint8)
    assert np.hypot(*(sup.refine_corner(colour, (31, 28)) - (cu, cv))) < 0.15
    with pytest.raises(PointsError, match="too close to the photo edge"):
        sup.refine_corner(img, (1, 1))
    with pytest.raises(PointsError, match="no corner found"):  # a flat patch
        sup.refine_corner(np.full((60, 60), 100, np.float32), (30, 30))
    edge = (125 + 95 * np.tanh((xx - cu) / 1.2)).astype(np.float32)
    with pytest.raises(PointsError, match="no corner found"):  # a straight edge
        sup.refine_corner(edge, (30, 30))


# ---------------------------------------------------------------------------- clicks and rows
def test_take_click_once_per_event():
    seen = {}
    assert sup.take_click(seen, "a", None) is None
    v = {"x": 3, "y": 4, "width": 100, "height": 50, "unix_time": 17}
    assert sup.take_click(seen, "a", v) == (3.0, 4.0, 100.0, 50.0)
    assert sup.take_click(seen, "a", v) is None  # the same click on the next rerun
    assert sup.take_click(seen, "b", v) is not None  # another component
    assert sup.take_click(seen, "a", {**v, "unix_time": 18}) is not None


def test_clean_rows_and_pointset():
    import pandas as pd

    df = pd.DataFrame(
        [
            {"id": " A ", "X": 1.0, "Y": 2.0, "role": "Control", "x_px": 10.0, "y_px": 20.0},
            {"id": "B", "X": "3,5", "Y": "4", "role": None, "x_px": 11, "y_px": 21},
            {"id": "C", "X": 5.0, "Y": 6.0, "role": "check", "x_px": None, "y_px": None},
            {"id": None, "X": None, "Y": None, "role": None, "x_px": None, "y_px": None},
        ]
    )
    rows = sup.clean_rows(df.to_dict("records"))
    assert [r["id"] for r in rows] == ["A", "B", "C"]
    assert rows[0]["role"] == "control" and rows[1]["role"] == "control" and rows[1]["X"] == 3.5
    assert rows[2]["x_px"] is None
    ps, notes = sup.pointset_from_rows(rows)
    assert ps.ids == ("A", "B") and notes == ["C: not marked on the photo yet, left out"]
    _, notes = sup.pointset_from_rows([{**rows[0], "Y": None}])
    assert notes == ["A: no X, Y yet, left out"]
    with pytest.raises(PointsError, match="row 1: X = 'abc' is not a number"):
        sup.clean_rows([{"id": "A", "X": "abc"}])
    with pytest.raises(PointsError, match="used twice"):
        sup.pointset_from_rows(rows[:2] + [dict(rows[0])])
    with pytest.raises(PointsError, match="role 'wrong'"):
        sup.pointset_from_rows([{**rows[0], "role": "wrong"}])
    with pytest.raises(PointsError, match="row 1: the id is empty"):
        sup.pointset_from_rows([{**rows[0], "id": ""}])


def test_rows_in_display_frame_become_raw_points():
    from rectify.formats.photo import raw_to_display

    rows = [{"id": "A", "X": 0.0, "Y": 0.0, "role": "control", "x_px": 10.0, "y_px": 5.0}]
    ps, _ = sup.pointset_from_rows(rows, orientation=6, raw_size=(40, 30))
    raw = ps.uv()[0]
    np.testing.assert_allclose(raw_to_display([raw], 6, 40, 30)[0], [10.0, 5.0])
    back = sup.rows_from_pointset(ps, 6, (40, 30), frame="raw")
    assert back[0]["x_px"] == pytest.approx(10.0) and back[0]["y_px"] == pytest.approx(5.0)
    same = sup.rows_from_pointset(ps, 6, (40, 30), frame="display")
    assert (same[0]["x_px"], same[0]["y_px"]) == tuple(raw)


def test_set_point_and_next_id():
    rows = sup.set_point([], "T09", X=1, Y=2, uv=(3.5, 4.5))
    assert rows == [{"id": "T09", "X": 1.0, "Y": 2.0, "role": "control", "x_px": 3.5, "y_px": 4.5}]
    rows2 = sup.set_point(rows, "T09", uv=(5, 6))
    assert rows2[0]["X"] == 1.0 and rows2[0]["x_px"] == 5.0 and rows[0]["x_px"] == 3.5  # a copy
    assert sup.next_point_id(rows) == "T10"
    assert sup.next_point_id([]) == "P1"
    assert sup.next_point_id([{"id": "W1-TL"}, {"id": "P1"}, {"id": "x"}]) == "P2"
    assert sup.next_point_id([{"id": "A8"}, {"id": "A9"}]) == "A10"
    with pytest.raises(PointsError):
        sup.set_point(rows, "  ")


def test_rectangle_points():
    rows = sup.rectangle_points(1.2, 2.1, origin=(3.0, 0.9), prefix="W1")
    assert [r["id"] for r in rows] == ["W1-BL", "W1-BR", "W1-TR", "W1-TL"]
    assert [(r["X"], r["Y"]) for r in rows] == [(3.0, 0.9), (4.2, 0.9), (4.2, 0.9 + 2.1), (3.0, 0.9 + 2.1)]
    assert all(r["x_px"] is None and r["role"] == "control" for r in rows)
    xy = np.array([(r["X"], r["Y"]) for r in rows])
    area = 0.5 * np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])
    assert area == pytest.approx(1.2 * 2.1)  # counter-clockwise, the measured size
    for bad in ((0, 1), (-1, 1), (1, math.nan), (math.inf, 1)):
        with pytest.raises(SettingsError):
            sup.rectangle_points(*bad)
    with pytest.raises(PointsError, match="W1-BL"):
        sup.add_rows(rows, sup.rectangle_points(1, 1, prefix="W1"))
    assert len(sup.add_rows(rows, sup.rectangle_points(1, 1, prefix="W2"))) == 8


def test_residual_vectors_point_from_the_marks():
    from rectify.formats import read_points
    from rectify.formats.camera_files import read_camera
    from rectify.report import solve_report
    from rectify.solution import SolveSettings, solve

    ps = read_points(SAMPLES / "facade_points.csv")
    sol = solve(ps, read_camera(SAMPLES / "camera.json"), (2400, 1600), SolveSettings(scale="1:50"))
    vec = sup.residual_vectors(sol, solve_report(sol))
    assert [v["id"] for v in vec] == [p.id for p in ps.control] + [p.id for p in ps.check]
    lengths = [np.hypot(*(v["end"] - v["start"])) for v in vec]
    assert max(lengths) == pytest.approx(0.06 * 2400)
    np.testing.assert_allclose(vec[0]["start"], ps.uv()[0])


# ---------------------------------------------------------------------------- project zip
def _project_with_sample():
    p = sup.new_project("Test project")
    f = sup.facade_from_files("south", SAMPLES / "facade.jpg", SAMPLES / "facade_points.csv", SAMPLES / "camera.json")
    f["rows"].append({"id": "todo", "X": 1.0, "Y": None, "role": "check", "x_px": None, "y_px": None})
    f["elements"] = [{"element": "w1", "layer": "window", "kind": "polygon", "X": 1.0, "Y": 1.0}]
    f["loupe"] = {"x0": 10, "y0": 20, "n": 40, "k": 10}
    f["view"] = {"zoom": 4, "cx": 600.0, "cy": 410.5}  # the overview zoomed in and panned
    p["facades"]["south"] = f
    g = sup.new_facade("north")
    g["camera"] = {"kind": "preset", "preset": "pentax-kx"}
    p["facades"]["north"] = g
    p["current"] = "south"
    return p


def test_project_zip_round_trip(tmp_path):
    p = _project_with_sample()
    path = tmp_path / "proj.zip"
    pz.save_project_zip(p, path)
    assert not [x for x in tmp_path.iterdir() if x.name != "proj.zip"]  # no temporary left behind
    loaded, notes = pz.load_project_zip(path.read_bytes(), tmp_path / "unpacked")
    assert notes == []
    assert loaded["name"] == "Test project" and loaded["current"] == "south"
    assert list(loaded["facades"]) == ["south", "north"]
    a, b = p["facades"]["south"], loaded["facades"]["south"]
    for key in ("rows", "elements", "loupe", "view", "photo_bytes", "photo_name", "camera", "orientation", "raw_size"):
        assert a[key] == b[key], key
    assert loaded["facades"]["north"]["camera"] == {"kind": "preset", "preset": "pentax-kx"}
    assert loaded["settings"] == p["settings"]


def test_project_toml_is_a_batch_project(tmp_path):
    from rectify.batch.project import load_project
    from rectify.formats import read_points

    p = _project_with_sample()
    p["settings"]["tolerance"] = 'a "quoted" rule\\ \x7f'
    data = pz.project_zip_bytes(p)
    pz.safe_extract(data, tmp_path)
    text = (tmp_path / "project.toml").read_text()
    assert tomllib.loads(text)["project"]["tolerance"] == 'a "quoted" rule\\ \x7f'
    p["settings"]["tolerance"] = "egr"
    pz.safe_extract(pz.project_zip_bytes(p), tmp_path)
    proj = load_project(tmp_path / "project.toml")
    assert proj.facade_ids == ("south",)  # north has no photo yet
    ph = proj.facades[0].photos[0]
    assert Path(ph.image).read_bytes() == (SAMPLES / "facade.jpg").read_bytes()
    assert proj.camera_spec(ph).endswith("camera.json")
    assert read_points(ph.points).ids == read_points(SAMPLES / "facade_points.csv").ids  # "todo" left out
    # a zip with only project.toml (made by hand for `rectify batch`) loads too
    with zipfile.ZipFile(tmp_path / "plain.zip", "w") as z:
        for rel in ("project.toml", "points/south.csv", "photos/south/facade.jpg", "cameras/south/camera.json"):
            z.write(tmp_path / rel, rel)
    loaded, _ = pz.load_project_zip(tmp_path / "plain.zip", tmp_path / "plain")
    rows = loaded["facades"]["south"]["rows"]
    assert [r["id"] for r in rows] == list(read_points(SAMPLES / "facade_points.csv").ids)
    assert loaded["facades"]["south"]["camera"]["kind"] == "file"


def _zip(members: dict, symlink: str | None = None) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
        if symlink:
            info = zipfile.ZipInfo(symlink)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            z.writestr(info, "/etc/passwd")
    return buf.getvalue()


@pytest.mark.parametrize(
    "name", ["../evil.txt", "a/../../evil.txt", "/etc/evil", "C:/evil.txt", "\\\\evil.txt", "a\\..\\..\\evil.txt"]
)
def test_zip_slip_refused(tmp_path, name):
    dest = tmp_path / "dest"
    with pytest.raises(InputFileError, match="outside the project folder"):
        pz.safe_extract(_zip({"project.toml": "x", name: "pwned"}), dest)
    assert not (tmp_path / "evil.txt").exists()
    assert not any(dest.rglob("*"))  # nothing written, not even the harmless member


def test_zip_symlink_bomb_and_garbage_refused(tmp_path):
    with pytest.raises(InputFileError, match="symbolic link"):
        pz.safe_extract(_zip({"a.txt": "x"}, symlink="link"), tmp_path / "d1")
    bomb = io.BytesIO()
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("big.bin", b"\0" * (50 << 20))
    with pytest.raises(InputFileError, match="zip bomb"):
        pz.safe_extract(bomb.getvalue(), tmp_path / "d2")
    with pytest.raises(InputFileError, match="not a readable zip"):
        pz.safe_extract(b"not a zip", tmp_path / "d3")
    with pytest.raises(InputFileError, match="no project.toml"):
        pz.load_project_zip(_zip({"readme.txt": "x"}), tmp_path / "d4")
    state = json.dumps({"version": 1, "facades": [{"id": "../x"}]})
    with pytest.raises(SettingsError, match="facade id"):
        pz.load_project_zip(_zip({"app/state.json": state}), tmp_path / "d5")
    state = json.dumps({"version": 1, "facades": [{"id": "a", "photo": "../../etc/passwd"}]})
    with pytest.raises(InputFileError, match="outside the project folder"):
        pz.load_project_zip(_zip({"app/state.json": state}), tmp_path / "d6")


@pytest.mark.parametrize(
    "state, match",
    [
        (b'{"version": 1, "name": NaN, "facades": []}', "NaN"),
        (b'{"version": 1, "facades": [], "n": ' + b"9" * 5000 + b"}", "integer of 5000 digits"),
        (b"[" * 100_000, "nested too deeply"),
        ('{"version": 1, "name": "Fa\u00e7ade"}'.encode("latin-1"), "not UTF-8"),
        (b"{not json", "cannot be read as JSON"),
    ],
)
def test_hostile_state_file_is_one_line_error(tmp_path, state, match):
    """app/state.json goes through the checked JSON reader: one line naming it, a SettingsError."""
    with pytest.raises(SettingsError) as info:
        pz.load_project_zip(_zip({"app/state.json": state}), tmp_path / "d")
    message = str(info.value)
    assert "\n" not in message and message.startswith("project archive: app/state.json: ") and match in message


def test_errors_are_rectify_errors():
    for exc in (InputFileError, PointsError, SettingsError):
        assert issubclass(exc, RectifyError)


def test_safe_name_and_check_id():
    assert sup.safe_file_name("../../a b/évil name.JPG") == "vil_name.JPG"
    assert "/" not in sup.safe_file_name("a/b/../c") and sup.safe_file_name("...") == "file"
    assert sup.check_id(" south ") == "south"
    with pytest.raises(SettingsError, match="facade id"):
        sup.check_id("a/b")


def test_camera_from_choice(tmp_path):
    assert sup.camera_from_choice({"kind": "none"}, (2400, 1600), tmp_path) is None
    cam = sup.camera_from_choice({"kind": "preset", "preset": "canon-eos-100d"}, None, tmp_path)
    assert cam.calibrated and cam.width == 3872
    data = (SAMPLES / "camera.json").read_bytes()
    cam = sup.camera_from_choice(
        {"kind": "file", "file_name": "../cam.json", "file_bytes": data}, (2400, 1600), tmp_path / "c"
    )
    assert cam.fx == 2200.0 and (tmp_path / "c" / "cam.json").is_file()
    with pytest.raises(RectifyError):
        sup.camera_from_choice({"kind": "file", "file_name": "x.json", "file_bytes": b"{nonsense"}, None, tmp_path)
    with pytest.raises(SettingsError):
        sup.camera_from_choice({"kind": "magic"}, None, tmp_path)


def test_refine_corner_on_the_sample_targets():
    import cv2

    photo = cv2.imread(str(SAMPLES / "facade.jpg"), cv2.IMREAD_UNCHANGED)
    from rectify.formats import read_points

    for p in read_points(SAMPLES / "facade_points.csv"):
        clicked = (round(p.u) + 1, round(p.v) - 1)  # a click a pixel or two off the centre
        found = sup.refine_corner(photo, clicked)
        assert np.hypot(*(found - (p.u, p.v))) < 0.25, (p.id, found, (p.u, p.v))


# ---------------------------------------------------------------------------- rectified preview, elements
RASTER = {"extent": [-0.5, 0.2, 11.5, 8.2], "gsd_m": 0.005, "width": 2400, "height": 1600}


def test_preview_to_facade_known_values():
    # the raster shown at its own size: CSS pixel (0, 0) is the centre of the top-left pixel
    np.testing.assert_allclose(
        app_elements.preview_to_facade([[0, 0], [2399, 1599]], (2400, 1600), RASTER),
        [[-0.5 + 0.0025, 8.2 - 0.0025], [11.5 - 0.0025, 0.2 + 0.0025]],
        atol=1e-12,
    )
    # shown 600 px wide (4 raster px per CSS px): CSS pixel 0 covers raster [0, 4) -> centre col 1.5
    np.testing.assert_allclose(
        app_elements.preview_to_facade([[0, 0], [300, 200]], (600, 400), RASTER),
        [[-0.5 + 2 * 0.005, 8.2 - 2 * 0.005], [-0.5 + 1202 * 0.005, 8.2 - 802 * 0.005]],
        atol=1e-12,
    )
    # the outer edges of the shown image are the raster's extent
    np.testing.assert_allclose(
        app_elements.preview_to_facade([[-0.5, -0.5], [599.5, 399.5]], (600, 400), RASTER),
        [[-0.5, 8.2], [11.5, 0.2]],
        atol=1e-12,
    )


@settings(max_examples=200, deadline=None)
@given(
    W=st.integers(1, 20000),
    H=st.integers(1, 20000),
    w=st.integers(1, 2000),
    h=st.integers(1, 2000),
    gsd=st.floats(1e-4, 0.5),
    x0=st.floats(-1e3, 1e3),
    y1=st.floats(-1e3, 1e3),
    fu=st.floats(0, 1),
    fv=st.floats(0, 1),
)
def test_preview_round_trip(W, H, w, h, gsd, x0, y1, fu, fv):
    raster = {"extent": [x0, y1 - H * gsd, x0 + W * gsd, y1], "gsd_m": gsd, "width": W, "height": H}
    XY = np.array([[x0 + fu * W * gsd, y1 - fv * H * gsd]])
    d = app_elements.facade_to_preview(XY, (w, h), raster)
    np.testing.assert_allclose(
        app_elements.preview_to_facade(d, (w, h), raster),
        XY,
        rtol=0,
        atol=1e-9 * (1 + abs(x0) + abs(y1) + max(W, H) * gsd),
    )
    # and a click maps into the footprint of its CSS pixel on the facade
    di = np.clip(np.round(d), 0, [w - 1, h - 1])
    c = app_elements.preview_to_facade(di, (w, h), raster)[0]
    assert x0 - 1e-9 <= c[0] <= x0 + W * gsd + 1e-9 and y1 - H * gsd - 1e-9 <= c[1] <= y1 + 1e-9


def test_add_vertex_and_next_element_id():
    rows = app_elements.add_vertex([], "W1", "windows", "polygon", (1.0, 2.0))
    rows = app_elements.add_vertex(rows, "W1", " ", "polygon", np.array([3.0, 4.0]))
    assert rows == [
        {"element": "W1", "layer": "windows", "kind": "polygon", "X": 1.0, "Y": 2.0},
        {"element": "W1", "layer": "elements", "kind": "polygon", "X": 3.0, "Y": 4.0},
    ]
    assert app_elements.next_element_id(rows, "W1") == "W2"
    assert app_elements.next_element_id(rows + [{"element": "W2"}], "W1") == "W3"
    assert app_elements.next_element_id([]) == "E1"
    with pytest.raises(SettingsError, match="give the element an id"):
        app_elements.add_vertex(rows, " ", "l", "polygon", (0, 0))
    with pytest.raises(SettingsError, match="kind 'circle'"):
        app_elements.add_vertex(rows, "a", "l", "circle", (0, 0))


def test_spec_setting_options_and_labels():
    assert sup.new_project()["settings"]["spec"] == "egr"
    assert sup.spec_option("eckstein-III") == ("eckstein-III", "custom:15mm:rmse")
    assert sup.spec_option("custom:12mm:sigma") == ("custom", "custom:12mm:sigma")
    assert sup.spec_option(None)[0] == "egr" and sup.SPEC_OPTIONS[-1] == "custom"
    assert sup.spec_option_label("din18710-OGL3").startswith("din18710-OGL3: DIN 18710-1 class OGL3")
    assert all(sup.spec_option_label(o) for o in sup.SPEC_OPTIONS)


def test_spec_goes_into_the_project_toml_and_back(tmp_path):
    p = _project_with_sample()
    p["settings"]["spec"] = "eckstein-III"
    pz.safe_extract(pz.project_zip_bytes(p), tmp_path)
    assert load_project(tmp_path / "project.toml").settings.solve.spec.name == "eckstein-III"
    p["settings"]["spec"] = "egr"  # the default is not written
    pz.safe_extract(pz.project_zip_bytes(p), tmp_path / "d")
    assert "spec" not in tomllib.loads((tmp_path / "d" / "project.toml").read_text())["project"]


def test_a_press_and_release_is_taken_once_and_a_drag_grabs_the_nearest_vertex():
    seen: dict = {}
    value = {"x1": 10, "y1": 20, "x2": 40, "y2": 60, "width": 800, "height": 600, "unix_time": 5}
    assert sup.take_drag(seen, "p", value) == (10.0, 20.0, 40.0, 60.0, 800.0, 600.0)
    assert sup.take_drag(seen, "p", value) is None  # the component keeps returning it
    assert sup.take_drag(seen, "p", {"x": 1, "y": 2, "width": 3, "height": 4, "unix_time": 6}) is None
    groups = {"A": [[0, 0], [100, 0]], "B": [[12, 18]], "C": []}
    assert app_elements.nearest_vertex(groups, (10, 20), 10) == ("B", 0)
    assert app_elements.nearest_vertex(groups, (95, 3), 10) == ("A", 1)
    assert app_elements.nearest_vertex(groups, (50, 50), 10) is None
    rows = [{"element": "W1", "layer": "w", "kind": "polygon", "X": 1.0, "Y": 2.0}]
    assert app_elements.move_vertex(rows, 0, (3, 4))[0] == {**rows[0], "X": 3.0, "Y": 4.0} and rows[0]["X"] == 1.0
