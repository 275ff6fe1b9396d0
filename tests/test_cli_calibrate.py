"""`rectify calibrate` on the shipped chessboard views: files, table, errors as one line."""

from __future__ import annotations

import glob
import json
import os

import cv2
import numpy as np
import pytest
from helpers import invoke

from rectify.calibration.core import board_points
from rectify.cli import cli
from rectify.formats.camera_files import read_camera

DATA = os.path.join(os.path.dirname(__file__), "data")
VIEWS = sorted(glob.glob(os.path.join(DATA, "left0*.jpg")))


def run(*args):
    return invoke(cli, *args)


def test_writes_all_outputs(tmp_path):
    out = {
        k: tmp_path / n
        for k, n in (
            ("yml", "cam.yml"),
            ("json", "cam.json"),
            ("xml", "cam.xml"),
            ("png", "coverage.png"),
            ("rep", "calibration.json"),
        )
    }
    r = run(
        "calibrate",
        *VIEWS,
        "--board",
        "9x6",
        "--square",
        "0.025",
        "-o",
        out["yml"],
        "--json",
        out["json"],
        "--metashape",
        out["xml"],
        "--coverage",
        out["png"],
        "--report",
        out["rep"],
    )
    assert r.exit_code == 0, r.output + r.stderr
    for v in VIEWS:
        assert os.path.basename(v) in r.stdout
    assert "overall RMS" in r.stdout and "k3" in r.stdout
    assert all(p.exists() for p in out.values())
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".")]
    cams = [read_camera(out[k]) for k in ("yml", "json", "xml")]
    for cam in cams[1:]:
        assert cam.fx == pytest.approx(cams[0].fx, rel=1e-9) and cam.k1 == pytest.approx(cams[0].k1, rel=1e-9)
    assert cams[0].fx == pytest.approx(535.9, rel=0.02)
    rep = json.loads(out["rep"].read_text())
    assert len(rep["views"]) == 7 and rep["rms_px"] < 0.6 and 0 < rep["coverage"] <= 1
    png = cv2.imread(str(out["png"]))
    assert png.shape == (480, 640, 3)


def test_output_usable_with_camera_option(tmp_path):
    cam_path = tmp_path / "cam.yml"
    assert run("calibrate", *VIEWS[1:], "--square", "0.025", "-o", cam_path).exit_code == 0
    # the held-out view left01: 4 outer corners control, 50 check
    g = cv2.imread(VIEWS[0], cv2.IMREAD_GRAYSCALE)
    ok, c = cv2.findChessboardCorners(g, (9, 6))
    c = cv2.cornerSubPix(
        g, c.astype(np.float32), (7, 7), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    ).reshape(-1, 2)
    XY = board_points((9, 6), 0.025)[:, :2]
    lines = ["id,x_px,y_px,X,Y,role"] + [
        f"c{k},{c[k, 0]},{c[k, 1]},{XY[k, 0]},{XY[k, 1]},{'control' if k in (0, 8, 45, 53) else 'check'}"
        for k in range(54)
    ]
    pts = tmp_path / "left01.csv"
    pts.write_text("\n".join(lines) + "\n")
    r = run("solve", "--points", pts, "--size", "640x480", "--camera", cam_path, "--json", tmp_path / "rep.json")
    assert r.exit_code == 0, r.output + r.stderr
    rep = json.loads((tmp_path / "rep.json").read_text())
    assert rep["camera"]["calibrated"] and rep["rmse_check_m"] < 4e-4


def test_dropped_view_reported(tmp_path):
    wall = tmp_path / "wall.png"
    cv2.imwrite(str(wall), np.full((480, 640), 128, np.uint8))
    r = run("calibrate", *VIEWS, wall, "--square", "0.025")
    assert r.exit_code == 0, r.output + r.stderr
    assert "wall.png" in r.stdout and "dropped: no 9x6 board found" in r.stdout
    assert "wall.png" in r.stderr  # the warning
    assert "no files written" in r.stdout


@pytest.mark.parametrize(
    "args, needle",
    [
        ([], "no calibration photos"),
        (["nothere.jpg"], "nothere.jpg"),
        ([VIEWS[0], "--board", "9by6"], "--board"),
        ([VIEWS[0], "--board", "2x6"], "3x3"),
        ([VIEWS[0], "--window", "4"], "odd"),
    ],
)
def test_errors_are_one_line(tmp_path, args, needle):
    r = run("calibrate", *args, "--square", "0.025", "-o", tmp_path / "c.yml")
    assert r.exit_code == 2, r.output
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err and needle in err
    assert not (tmp_path / "c.yml").exists()


def test_registered_in_rectify():
    if "calibrate" not in cli.commands:
        pytest.skip("rectify.cli does not register `calibrate` yet (the lead does)")
    r = run("calibrate", "--help")
    assert r.exit_code == 0 and "--board" in r.output
