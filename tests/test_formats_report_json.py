"""rectify.formats.report_json: the report read back (read_report -> Report) and what it refuses."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
from helpers import invoke
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rectify.cli import cli
from rectify.errors import InputFileError, RectifyError, SettingsError
from rectify.formats.report_json import (
    Report,
    grid_from_report,
    parse_json_text,
    point_from_entry,
    read_json_file,
    read_report,
    report_from_dict,
    report_points,
    underlay_from_report,
    write_report_json,
)
from rectify.grid import OutputGrid

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    """The ``rectify solve --json`` report of the sample facade."""
    out = tmp_path_factory.mktemp("report_json") / "solve.report.json"
    r = invoke(
        cli,
        "solve",
        "--points",
        SAMPLES / "facade_points.csv",
        "--camera",
        SAMPLES / "camera.json",
        "--size",
        "2400x1600",
        "--scale",
        "1:50",
        "--json",
        out,
    )
    assert r.exit_code == 0, r.output
    return out


def image_report() -> dict:
    """A small report with a raster section (the keys grid_from_report reads)."""
    return {
        "scale": {"denominator": 50.0},
        "verdict": "pass",
        "tolerance_m": 0.01,
        "control": [],
        "raster": {
            "extent": [0.0, 0.0, 4.0, 2.0],
            "gsd_m": 0.01,
            "width": 400,
            "height": 200,
            "files": ["f.tif", "f.jpg", "f.png", "f.report.json"],
        },
    }


def one_line_error(path, match: str) -> str:
    with pytest.raises(RectifyError) as info:
        read_report(path)
    text = str(info.value)
    assert "\n" not in text and str(path) in text and match in text, text
    return text


def test_round_trip_of_a_real_report(solved, tmp_path):
    data = json.loads(solved.read_text(encoding="utf-8"))
    rep = read_report(solved)
    assert isinstance(rep, Report) and rep.data == data and rep.source == str(solved)
    assert rep.points == report_points(data)
    assert [p.role for p in rep.points] == ["control"] * data["n_control"] + ["check"] * data["n_check"]
    first = rep.points[0]
    entry = data["control"][0]
    assert (first.id, first.pixel, first.X, first.Y) == (
        entry["id"],
        (entry["x_px"], entry["y_px"]),
        entry["X"],
        entry["Y"],
    )
    assert first.residual == (entry["residual_x_m"], entry["residual_y_m"])
    assert first.residual_m == pytest.approx(entry["residual_m"], abs=1e-15)
    assert first.loo_residual_m == entry["loo_residual_m"] and first.outlier == entry["outlier"]
    assert rep.scale_denominator == 50.0 and rep.verdict == data["verdict"]
    assert rep.tolerance_m == data["tolerance_m"]
    assert rep.points_of("check") == rep.points[data["n_control"] :]
    # written again, read again: the same report
    again = read_report(write_report_json(tmp_path / "again.report.json", rep.data))
    assert again.data == rep.data and again.points == rep.points
    with pytest.raises(InputFileError, match="no 'raster' section"):
        grid_from_report(rep)


def test_grid_and_underlay_of_an_image_report(tmp_path):
    rep = read_report(write_report_json(tmp_path / "f.report.json", image_report()))
    grid = grid_from_report(rep)
    assert isinstance(grid, OutputGrid) and grid.extent == (0.0, 0.0, 4.0, 2.0) and grid.gsd == 0.01
    assert (grid.width, grid.height) == (400, 200)
    assert underlay_from_report(rep, "out") == str(Path("out") / "f.png")
    assert rep.files == ("f.tif", "f.jpg", "f.png", "f.report.json")
    bad = image_report()
    bad["raster"]["width"] = 401
    with pytest.raises(InputFileError, match="does not match 401x200 px"):
        grid_from_report(report_from_dict(bad, "x.report.json"))
    del bad["raster"]["gsd_m"]
    with pytest.raises(InputFileError, match="x.report.json: raster section is incomplete"):
        grid_from_report(report_from_dict(bad, "x.report.json"))


@pytest.mark.parametrize(
    "change, match",
    [
        (
            dict(width=400.5),
            r"x\.report\.json: raster section is incomplete or malformed \(width and height must be whole",
        ),
        (dict(width=0, extent=[0.0, 0.0, 0.0, 2.0]), r"x\.report\.json: key 'raster': output grid size 0x200"),
        (dict(gsd_m=-0.01, extent=[4.0, 0.0, 0.0, 2.0]), r"x\.report\.json: key 'raster': .*north-up"),
    ],
)
def test_grid_of_a_hostile_raster_section_names_the_report(change, match):
    bad = image_report()
    bad["raster"].update(change)
    with pytest.raises(InputFileError, match=match):
        grid_from_report(report_from_dict(bad, "x.report.json"))


@pytest.mark.parametrize(
    "text, match",
    [
        ('{"scale": "1:50"}', "key 'scale' must be an object"),
        ('{"scale": {"denominator": "50"}}', "key 'scale.denominator' must be a number"),
        ('{"tolerance_m": true}', "key 'tolerance_m' must be a number"),
        ('{"raster": {"files": ["a.png", 3]}}', "key 'raster.files' must be a list of strings"),
        ('{"control": {"id": "P1"}}', "key 'control' must be a list of objects"),
        ('{"relief": {"elements": [{"depth_m": "1 m"}]}}', "key 'relief.elements[0].depth_m' must be a number"),
        ('{"control": [{"id": "P1"}]}', "control point 'P1' has no 'x_px'"),
        (
            '{"check": [{"id": "P2", "x_px": 1, "y_px": 2, "X": "3", "Y": 4, "residual_x_m": 0,'
            ' "residual_y_m": 0, "verdict": "pass"}]}',
            "check point 'P2': key 'X' must be a number",
        ),
        ('{"n_control": ' + "9" * 5000 + "}", "integer of 5000 digits"),
        ('{"tolerance_m": 1e400}', "beyond the range of a float"),
        ('{"tolerance_m": NaN}', "NaN"),
        ('{"tolerance_m": -Infinity}', "-Infinity"),
        ("[" * 100_000, "nested too deeply"),
        ('{"a": ' * 100_000, "nested too deeply"),
        # values of the right type that rectify never writes: --scale's bounds, a usable homography
        ('{"scale": {"denominator": 1e300}}', "key 'scale.denominator': the drawing scale 1:1e+300 is beyond"),
        (
            '{"scale": {"denominator": 0.5}}',
            "key 'scale.denominator': the drawing scale denominator must be at least 1",
        ),
        ('{"homography": [[1, 0, 0], [0, 1, 0], [0, 0, null]]}', "key 'homography' must be a finite, non-singular"),
        ('{"homography": [[1, 2, 3], [2, 4, 6], [0, 0, 1]]}', "singular: it maps the photo onto a line"),
        ('{"homography": [[1, 0], [0, 1]]}', "key 'homography' must be a finite, non-singular 3 x 3 matrix"),
        ('{"homography": {"a": 1}}', "key 'homography' must be a finite, non-singular 3 x 3 matrix"),
        ("[1, 2]", "not a rectify report (a JSON object is expected)"),
        ("{not json", "cannot be read as JSON"),
    ],
)
def test_hostile_reports_are_one_line_errors(tmp_path, text, match):
    path = tmp_path / "hostile.report.json"
    path.write_text(text, encoding="utf-8")
    one_line_error(path, match)


def test_hostile_files(tmp_path):
    one_line_error(tmp_path / "none.report.json", "no such file")
    path = tmp_path / "latin1.report.json"
    path.write_bytes('{"facade": "Fa\u00e7ade"}'.encode("latin-1"))
    one_line_error(path, "not UTF-8")
    path = tmp_path / "binary.report.json"
    path.write_bytes(b"{\x00}")
    one_line_error(path, "binary")
    path = tmp_path / "big.report.json"
    path.write_text(json.dumps({"notes": ["x" * 1000] * 100}), encoding="utf-8")
    with pytest.raises(RectifyError, match="too large for a report file") as info:
        read_report(path, max_bytes=10_000)
    assert str(path) in str(info.value)
    folder = tmp_path / "folder.report.json"
    folder.mkdir()
    one_line_error(folder, "folder")


def test_state_files_through_the_same_reader(tmp_path):
    path = tmp_path / ".rectify-state.json"
    path.write_text('{"key": "k", "files": {"a.tif": 3}}', encoding="utf-8")
    assert read_json_file(path, "state") == {"key": "k", "files": {"a.tif": 3}}
    path.write_text('{"files": NaN}', encoding="utf-8")
    with pytest.raises(InputFileError, match="state .*NaN"):
        read_json_file(path, "state")


_HOSTILE_JSON = [
    ('{"n": ' + "9" * 5000 + "}", "integer of 5000 digits"),
    ('{"x": 1e400}', "beyond the range of a float"),
    ('{"x": NaN}', "NaN"),
    ('{"x": -Infinity}', "-Infinity"),
    ("[" * 100_000, "nested too deeply to be a state rectify wrote"),
    ('{"a": ' * 100_000, "nested too deeply"),
    ("{not json", "cannot be read as JSON"),
]


@pytest.mark.parametrize("text, match", _HOSTILE_JSON)
@pytest.mark.parametrize("as_bytes", [False, True])
def test_parse_json_text_refuses_what_read_json_file_refuses(tmp_path, text, match, as_bytes):
    """Text (or bytes) in memory is refused like a file, one line starting with the source."""
    data = text.encode("utf-8") if as_bytes else text
    with pytest.raises(SettingsError) as info:
        parse_json_text(data, "project archive: app/state.json", "state", error=SettingsError)
    message = str(info.value)
    assert "\n" not in message and message.startswith("project archive: app/state.json: ") and match in message
    path = tmp_path / "state.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SettingsError, match=match):
        read_json_file(path, "state", error=SettingsError)


def test_parse_json_text_of_valid_text_and_bytes():
    value = {"name": "Fa\u00e7ade", "n": [1, 2.5, None, True], "deep": [[[{"k": -3}]]]}
    text = json.dumps(value, indent=1)
    assert parse_json_text(text, "x") == value
    assert parse_json_text(text.encode("utf-8"), "x") == value
    assert parse_json_text(b"\xef\xbb\xbf" + text.encode("utf-8"), "x") == value  # a byte-order mark
    assert type(parse_json_text("3", "x")) is int and parse_json_text("-0.5", "x") == -0.5


def test_parse_json_text_bytes_size_and_encoding():
    with pytest.raises(InputFileError, match="^autosave a.zip: .*not UTF-8"):
        parse_json_text('{"name": "Fa\u00e7ade"}'.encode("latin-1"), "autosave a.zip", "state")
    with pytest.raises(InputFileError, match="^s: is a binary file"):
        parse_json_text(b'{"a": "\x00"}', "s", "state")
    text = json.dumps({"notes": ["x" * 100] * 100})
    assert parse_json_text(text, "s", max_bytes=len(text)) == json.loads(text)
    for data in (text, text.encode("utf-8")):
        with pytest.raises(InputFileError, match="^s: too large for a state file"):
            parse_json_text(data, "s", "state", max_bytes=len(text) - 1)
    wide = json.dumps(["\u00e9" * 100], ensure_ascii=False)  # 104 characters, 204 bytes (é is 2)
    assert len(wide) == 104 and parse_json_text(wide, "s", max_bytes=204) == ["\u00e9" * 100]
    with pytest.raises(InputFileError, match="too large"):
        parse_json_text(wide, "s", max_bytes=203)  # the bytes count, not the characters


def test_points_of_a_report_just_built_keep_nan():
    """A report dict not yet written holds NaN where its file will hold null."""
    entry = {"id": "K", "x_px": 1.0, "y_px": 2.0, "X": math.nan, "Y": math.nan, "verdict": "none"}
    p = point_from_entry({**entry, "residual_x_m": math.nan, "residual_y_m": 0.0}, "check")
    assert math.isnan(p.X) and math.isnan(p.residual_m)
    q = point_from_entry({**entry, "residual_x_m": None, "residual_y_m": None}, "check")
    assert q.residual == (None, None) and q.residual_m is None


_LEAF = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=8),
)
_VALUE = st.recursive(
    _LEAF,
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=4), kids, max_size=3),
    max_leaves=6,
)


def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_mutation_is_read_or_refused_in_one_line(solved, tmp_path, data):
    """Any value of a real report replaced by any JSON value: read, or refused with a
    RectifyError; and what is read can be drawn from (points, grid)."""
    base = json.loads(solved.read_text(encoding="utf-8"))
    base["raster"] = image_report()["raster"]
    paths = [p for p in _paths(base) if p]
    where = data.draw(st.sampled_from(paths))
    value = data.draw(_VALUE)
    mutated = copy.deepcopy(base)
    node = mutated
    for k in where[:-1]:
        node = node[k]
    node[where[-1]] = value
    path = tmp_path / "m.report.json"
    path.write_text(json.dumps(mutated), encoding="utf-8")
    try:
        rep = read_report(path)
    except RectifyError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc)
        return
    for p in rep.points:
        assert isinstance(p.id, str) and all(v is None or isinstance(v, float) for v in (p.X, p.Y, *p.residual))
    try:
        grid_from_report(rep)
    except RectifyError as exc:
        assert "\n" not in str(exc)
