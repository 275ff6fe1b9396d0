"""rectify.app.project_zip with a facade of several photos: the block's other photos and their
marks round-trip exactly, and the archive's project.toml is a block that `rectify batch` runs
(the archive's own tests of one photo are in tests/test_app_state.py)."""

from __future__ import annotations

import io
import json
import tomllib
import zipfile
from pathlib import Path

import pytest
from app_block_scene import CHECK, CONTROL, photo_bytes, seeded_block_project, seen_in
from helpers import invoke

from rectify.app import block as ab
from rectify.app import project_zip as pz
from rectify.app.history import History
from rectify.batch.project import load_project
from rectify.cli import cli
from rectify.errors import SettingsError
from rectify.formats import read_points


def test_block_photos_and_marks_round_trip(tmp_path):
    p = seeded_block_project()
    loaded, notes = pz.load_project_zip(pz.project_zip_bytes(p), tmp_path / "a")
    assert notes == []
    a, b = p["facades"]["wall"], loaded["facades"]["wall"]
    assert b["block"] == a["block"] and b["rows"] == a["rows"]
    # saved again, the archive is the same (byte for byte but for zip timestamps: compare members)
    z1, z2 = (zipfile.ZipFile(io.BytesIO(pz.project_zip_bytes(x))) for x in (p, loaded))
    assert {n: z1.read(n) for n in z1.namelist()} == {n: z2.read(n) for n in z2.namelist()}


def test_the_archive_is_a_block_for_rectify_batch(tmp_path):
    p = seeded_block_project()
    pz.safe_extract(pz.project_zip_bytes(p), tmp_path / "proj")
    toml = tomllib.loads((tmp_path / "proj" / "project.toml").read_text())
    photos = toml["facade"][0]["photo"]
    assert [ph["image"] for ph in photos] == ["photos/wall/p1.jpg", "photos/wall/p2.jpg"]
    assert all(ph["camera"] == "wall-camera" for ph in photos)
    proj = load_project(tmp_path / "proj" / "project.toml")
    fe = proj.facades[0]
    assert fe.is_mosaic and fe.block
    assert read_points(fe.photos[1].points, min_control=0).ids == ("C3", "C4", "K1")
    out = tmp_path / "out"
    r = invoke(cli, "batch", tmp_path / "proj" / "project.toml", "-o", out, "--jobs", "1", "--no-progress")
    assert r.exit_code == 0, r.output
    report = json.loads(next(Path(out).rglob("wall.report.json")).read_text())
    assert report["block"]["n_photos"] == 2 and report["tie_points"]["count"] > 30
    assert report["verdict"] == "pass"


def test_a_batch_archive_of_a_block_loads_its_photos_as_the_block(tmp_path):
    """An archive without the app's state (as `rectify batch` projects are): photo 2's points
    become its marks, and its points photo 1 does not hold join the table without pixels."""
    data = pz.project_zip_bytes(seeded_block_project())
    src = zipfile.ZipFile(io.BytesIO(data))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for n in src.namelist():
            if n != pz.STATE_FILE:
                z.writestr(n, src.read(n))
    loaded, notes = pz.load_project_zip(buf.getvalue(), tmp_path / "b")
    f = loaded["facades"]["wall"]
    assert notes == [] and [e["name"] for e in f["block"]] == ["p2.jpg"]
    seen = {**seen_in(1, CONTROL, "control"), **seen_in(1, CHECK, "check")}
    got = {m["id"]: (m["u"], m["v"]) for m in f["block"][0]["marks"]}
    assert set(got) == {"C3", "C4", "K1"}
    for pid, uv in got.items():
        assert uv == pytest.approx(seen[pid], abs=1e-9)
    rows = {r["id"]: r for r in f["rows"]}
    assert rows["C3"]["x_px"] is None and rows["C3"]["X"] == 18.5  # seen in photo 2 only


def test_a_block_photo_missing_from_the_archive_is_one_line(tmp_path):
    data = pz.project_zip_bytes(seeded_block_project())
    src = zipfile.ZipFile(io.BytesIO(data))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for n in src.namelist():
            if n != "photos/wall/p2.jpg":
                z.writestr(n, src.read(n))
    with pytest.raises(Exception, match="block photo p2.jpg of facade wall 'photos/wall/p2.jpg' is missing"):
        pz.load_project_zip(buf.getvalue(), tmp_path / "c")


def test_adding_a_photo_and_a_mark_are_undone():
    p = seeded_block_project()
    f = p["facades"]["wall"]
    h = History()
    h.reset(p)
    ab.set_mark(f, "p2.jpg", "C3", (500.0, 600.0))
    h.record(p)
    name, data = photo_bytes(2)
    ab.add_photo(f, name, data, (1200, 800, 1))
    h.record(p)
    assert h.undo(p) and [e["name"] for e in p["facades"]["wall"]["block"]] == ["p2.jpg"]
    assert {"id": "C3", "u": 500.0, "v": 600.0} in p["facades"]["wall"]["block"][0]["marks"]
    assert h.undo(p)
    marks = {m["id"]: m for m in p["facades"]["wall"]["block"][0]["marks"]}
    assert marks["C3"]["u"] == pytest.approx(seen_in(1, CONTROL, "control")["C3"][0])
    with pytest.raises(SettingsError):
        ab.entry_of(p["facades"]["wall"], "p3.jpg")
