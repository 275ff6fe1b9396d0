"""``rectify register`` and ``rectify change`` through click's CliRunner: the set on the plan's
grid, and bad input refused with one line, exit 2, nothing written."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest
import rasterio
import register_scene as rs
from refusal import assert_refused, run_cli

from rectify.synthetic import facade_texture, oblique_scene


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_register")
    plan = rs.make_plan(str(d))
    photo, cam, _ = rs.make_later(str(d))
    return {"dir": d, "plan": plan, "photo": photo, "camera": cam}


def test_register_and_change(scene, tmp_path):
    out = tmp_path / "reg"
    result, caught = run_cli("register", scene["photo"], "--to", scene["plan"], "--camera", scene["camera"], "-o", out)
    assert result.exit_code == 0, result.output + result.stderr
    assert not caught
    assert "registered to" in result.output and "change:" in result.output
    with rasterio.open(scene["dir"] / "plan_photo.tif") as a, rasterio.open(out / "later.tif") as b:
        assert (a.width, a.height, a.transform) == (b.width, b.height, b.transform)
    report = json.loads((out / "later.report.json").read_text())
    assert report["registration"]["ties"]["stable"] > 0 and report["change"]["n"] >= 3
    out2 = tmp_path / "chg"
    result, _ = run_cli("change", scene["plan"], out / "later.report.json", "-o", out2)
    assert result.exit_code == 0, result.output + result.stderr
    files = set(os.listdir(out2))
    assert {"later.change.dxf", "later.change.elements.geojson", "later.change.report.json"} <= files
    assert json.loads((out2 / "later.change.report.json").read_text())["change"]["n"] == report["change"]["n"]


def test_not_a_rectify_report(scene, tmp_path):
    bad = tmp_path / "notes.report.json"
    bad.write_text('{"hello": 1}')
    out = tmp_path / "out"
    assert_refused(["register", scene["photo"], "--to", bad, "-o", out], bad, "not the report of a rectify")
    assert not out.exists()
    (tmp_path / "text.report.json").write_text("not json")
    assert_refused(["register", scene["photo"], "--to", tmp_path / "text.report.json", "-o", out], "text.report.json")
    assert not out.exists()


def test_a_plan_whose_raster_is_missing(scene, tmp_path):
    alone = tmp_path / "alone.report.json"
    alone.write_text((scene["dir"] / "plan_photo.report.json").read_text())
    out = tmp_path / "out"
    assert_refused(["register", scene["photo"], "--to", alone, "-o", out], "plan_photo.tif", "missing")
    assert not out.exists()


def test_a_photo_of_another_facade(scene, tmp_path):
    tex = facade_texture(9.0, 6.5, 150.0, seed=11)
    _, s = oblique_scene(-10.0, 4.0, width_m=9.0, height_m=6.5, image_size=rs.IMAGE, texture=tex, distortion="mild")
    photo = tmp_path / "elsewhere.png"
    cv2.imwrite(str(photo), s.render(tex))
    out = tmp_path / "out"
    assert_refused(["register", photo, "--to", scene["plan"], "-o", out], photo, "plan's facade")
    assert not out.exists()


def test_change_of_two_frames_refused(scene, tmp_path):
    data = json.loads((scene["dir"] / "plan_photo.report.json").read_text())
    data["raster"]["gsd_m"] *= 2
    data["raster"]["width"] //= 2
    data["raster"]["height"] //= 2
    data["raster"]["extent"][2] = data["raster"]["extent"][0] + data["raster"]["width"] * data["raster"]["gsd_m"]
    data["raster"]["extent"][1] = data["raster"]["extent"][3] - data["raster"]["height"] * data["raster"]["gsd_m"]
    data["raster"]["path"] = "half.jpg"
    data["raster"]["files"] = ["half.jpg"]
    img = cv2.imread(str(scene["dir"] / "plan_photo.jpg"))
    cv2.imwrite(str(tmp_path / "half.jpg"), img[: 2 * data["raster"]["height"] : 2, : 2 * data["raster"]["width"] : 2])
    (tmp_path / "half.report.json").write_text(json.dumps(data))
    out = tmp_path / "out"
    assert_refused(["change", scene["plan"], tmp_path / "half.report.json", "-o", out], "half.report.json", "grid")
    assert not out.exists()


def test_mask(scene, tmp_path):
    w, h = rs.IMAGE
    cv2.imwrite(str(tmp_path / "none.png"), np.zeros((h, w), np.uint8))  # nowhere may ties be
    out = tmp_path / "out"
    args = ["register", scene["photo"], "--to", scene["plan"], "--camera", scene["camera"]]
    assert_refused([*args, "--mask", tmp_path / "none.png", "-o", out], scene["photo"], "tie points")
    cv2.imwrite(str(tmp_path / "small.png"), np.full((h // 2, w // 2), 255, np.uint8))
    assert_refused([*args, "--mask", tmp_path / "small.png", "-o", out], "small.png", "photo's size")
    assert not out.exists()
