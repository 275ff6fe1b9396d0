"""Curved walls developed from one photo (rectify.spatial.development, rectify.actions.surfaces,
``rectify image --surface``), checked against ray-cast towers and spires with known truth
(rectify.synthetic.tower): the fitted radius, the targets' positions on the developed raster
and the developed length of a known arc."""

from __future__ import annotations

import json
import math
import os

import cv2
import numpy as np
import pytest
from helpers import assert_one_line_error, invoke

from rectify.actions.inputs import load_inputs
from rectify.actions.surfaces import develop_image
from rectify.cli import cli
from rectify.formats.report_json import read_report
from rectify.settings import RasterSettings, SolveSettings, SurfaceSettings
from rectify.synthetic.texture import find_targets
from rectify.synthetic.tower import tower_camera, tower_points_csv, tower_scene

GSD = 0.006


def _shoot(tmp, slope=0.0, radius=3.0, size=(1200, 900), f_px=1050.0):
    scene = tower_scene(radius=radius, slope=slope, height=6.0)
    cam, R, C = tower_camera(scene, size=size, f_px=f_px)
    cv2.imwrite(os.path.join(tmp, "tower.png"), scene.render(cam, R, C))
    with open(os.path.join(tmp, "cam.json"), "w") as f:
        json.dump(cam.to_dict(), f)
    with open(os.path.join(tmp, "tower.csv"), "w") as f:
        f.write(tower_points_csv(scene, cam, R, C))
    return scene


@pytest.fixture(scope="module")
def tower(tmp_path_factory):
    tmp = str(tmp_path_factory.mktemp("tower"))
    return tmp, _shoot(tmp)


@pytest.fixture(scope="module")
def spire(tmp_path_factory):
    tmp = str(tmp_path_factory.mktemp("spire"))
    return tmp, _shoot(tmp, slope=-0.15, radius=3.2)


def _develop(tmp, kind, out="out", **surface):
    inputs = load_inputs(
        os.path.join(tmp, "tower.csv"),
        os.path.join(tmp, "cam.json"),
        image_path=os.path.join(tmp, "tower.png"),
        points_frame="raw",
        fit_plane=False,
    )
    settings = SolveSettings.from_values(scale=50)
    zero = SurfaceSettings(kind=kind, zero="180", **surface)
    out_dir = os.path.join(tmp, out)
    return develop_image(inputs, out_dir, RasterSettings(gsd_m=GSD, formats=("tif", "png")), settings, zero), out_dir


def _found(out_dir, report, scene):
    """(ids, found developed XY (N, 2), true developed XY (N, 2)) of the targets on the raster."""
    img = cv2.imread(os.path.join(out_dir, "tower.png"))
    x0, _, _, y1 = report["raster"]["extent"]
    truth = {i: np.array(xy) + [0.0, scene.base_h] for i, xy in scene.target_developed().items()}
    ids = [i for i, xy in truth.items() if x0 + 0.1 < xy[0] < report["raster"]["extent"][2] - 0.1]
    T = np.array([truth[i] for i in ids])
    approx = np.column_stack([(T[:, 0] - x0) / GSD - 0.5, (y1 - T[:, 1]) / GSD - 0.5])
    px = find_targets(img, approx, 0.08 / GSD, strict=False)  # beyond the developed arc: not found
    ok = np.isfinite(px).all(axis=1)
    XY = np.column_stack([x0 + (px[:, 0] + 0.5) * GSD, y1 - (px[:, 1] + 0.5) * GSD])
    return [i for i, good in zip(ids, ok) if good], XY[ok], T[ok]


def _rigid(A, B):
    """B aligned to A by a least-squares rotation and translation (Kabsch in 2D)."""
    a, b = A.mean(axis=0), B.mean(axis=0)
    U, _, Vt = np.linalg.svd((B - b).T @ (A - a))
    Rm = U @ Vt
    if np.linalg.det(Rm) < 0:
        U[:, -1] *= -1
        Rm = U @ Vt
    return (B - b) @ Rm + a


def test_round_tower_radius_targets_and_arc(tower):
    tmp, scene = tower
    report, out_dir = _develop(tmp, "cylinder")
    s = report["surface"]
    assert s["type"] == "cylinder" and s["axis_mode"] == "vertical"
    assert abs(s["radius_m"] - scene.radius) < 0.01
    assert s["sigma0_m"] < 0.01 and s["rms_from_surface_m"] < 0.005
    assert s["developed"]["arc_deg"][0] < -40 and s["developed"]["arc_deg"][1] > 40
    assert report["verdict"] == "pass"
    ids, found, truth = _found(out_dir, report, scene)
    assert len(ids) >= 15
    err = np.hypot(*(_rigid(found, truth) - found).T)
    assert err.max() <= GSD + 0.004, dict(zip(ids, err.round(4)))
    # the developed length of a known arc: the outer columns of targets, at each height
    for j in range(4):
        a, b = ids.index(f"T1{j}"), ids.index(f"T3{j}")
        true_len = truth[b, 0] - truth[a, 0]
        assert abs(np.hypot(*(found[b] - found[a])) / true_len - 1) < 0.002
    html = open(os.path.join(out_dir, "tower.report.html"), encoding="utf-8").read()
    assert '<section id="surface">' in html and "distance from the surface" in html
    # the GeoTIFF is in the developed frame, read back through the one reader
    back = read_report(os.path.join(out_dir, "tower.report.json"))
    assert back.section("surface")["radius_m"] == pytest.approx(s["radius_m"])


def test_spire_cone_targets(spire):
    tmp, scene = spire
    report, out_dir = _develop(tmp, "cone")
    s = report["surface"]
    assert s["type"] == "cone"
    assert abs(s["half_angle_deg"] - math.degrees(math.atan(0.15))) < 0.3
    ids, found, truth = _found(out_dir, report, scene)
    assert len(ids) >= 12
    err = np.hypot(*(_rigid(found, truth) - found).T)
    assert err.max() <= GSD + 0.004, dict(zip(ids, err.round(4)))


def test_cli_develops_and_refuses_bad_control(tower, tmp_path):
    tmp, _ = tower
    args = ["image", os.path.join(tmp, "tower.png"), "--points", os.path.join(tmp, "tower.csv"), "--camera"]
    args += [os.path.join(tmp, "cam.json"), "--points-frame", "raw", "--scale", "1:50", "--gsd", "0.01"]
    ok = invoke(cli, *args, "--surface", "cylinder", "-o", tmp_path / "ok")
    assert ok.exit_code == 0, ok.output
    assert (tmp_path / "ok" / "tower.tif").exists()
    few = tmp_path / "few.csv"
    few.write_text("".join(open(os.path.join(tmp, "tower.csv")).readlines()[:7]))
    args[3] = str(few)
    bad = invoke(cli, *args, "--surface", "cylinder", "-o", tmp_path / "few")
    assert_one_line_error(bad, "a cylinder needs at least 5", "few.csv")
    assert not (tmp_path / "few").exists()
    args[3] = os.path.join(tmp, "tower.csv")
    bad = invoke(cli, *args, "--surface", "cylinder", "--zero", "nope", "-o", tmp_path / "zero")
    assert_one_line_error(bad, "--zero 'nope'")
    assert not (tmp_path / "zero").exists()
    no_cam = [a for a in args if a not in ("--camera", os.path.join(tmp, "cam.json"))]
    bad = invoke(cli, *no_cam, "--surface", "cone", "-o", tmp_path / "nocam")
    assert_one_line_error(bad, "--surface cone", "--camera")
    assert not (tmp_path / "nocam").exists()
    line = tmp_path / "line.csv"
    line.write_text(
        "id,x_px,y_px,E,N,H\n" + "".join(f"L{i},{100 + 10 * i},{300 + i},500,797,{20 + i}\n" for i in range(6))
    )
    args[3] = str(line)
    bad = invoke(cli, *args, "--surface", "cylinder", "-o", tmp_path / "line")
    assert_one_line_error(bad, "lie on one line", "line.csv")
    assert not (tmp_path / "line").exists()


def test_two_photos_round_the_tower_develop_onto_one_frame(tmp_path):
    """Photos from two sides, developed with the same zero line, put the targets they share at
    the same developed metres: they montage without a scale step or a shift."""
    scene = tower_scene(arc_deg=240.0)
    found = {}
    for name, offset in (("east", 35.0), ("west", -35.0)):
        d = tmp_path / name
        d.mkdir()
        cam, R, C = tower_camera(scene, size=(1000, 750), f_px=900.0, azimuth_offset_deg=offset)
        cv2.imwrite(str(d / "tower.png"), scene.render(cam, R, C, supersample=1))
        (d / "cam.json").write_text(json.dumps(cam.to_dict()))
        (d / "tower.csv").write_text(tower_points_csv(scene, cam, R, C, check_every=0, seed=len(name)))
        report, out_dir = _develop(str(d), "cylinder")
        ids, XY, truth = _found(out_dir, report, scene)
        found[name] = dict(zip(ids, XY))
        assert np.hypot(*(XY - truth).T).max() <= GSD + 0.004  # no alignment: the frame is the survey's
    common = sorted(set(found["east"]) & set(found["west"]))
    assert len(common) >= 4
    gap = [np.hypot(*(found["east"][i] - found["west"][i])) for i in common]
    assert max(gap) <= GSD + 0.004, dict(zip(common, np.round(gap, 4)))
