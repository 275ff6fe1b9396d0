"""`rectify batch` end to end on the real chessboard photos, with the project file of the
shared contract check (two facades and a [building] table)."""

from __future__ import annotations

import csv
import json
import os
import shutil

import cv2
import numpy as np
import pytest
import rasterio
from helpers import invoke

from rectify.cli import cli

DATA = os.path.join(os.path.dirname(__file__), "data")


def run(*args):
    return invoke(cli, "batch", *args)


# ---- the contract check's project() (../shared/tools/contract_check.py), on tests/data
def chessboard(view):
    g = cv2.imread(os.path.join(DATA, view), cv2.IMREAD_GRAYSCALE)
    ok, c = cv2.findChessboardCorners(g, (9, 6))
    assert ok, f"no chessboard in {view}"
    c = cv2.cornerSubPix(
        g, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    ).reshape(-1, 2)
    obj = np.array([[j * 0.025, (5 - i) * 0.025] for i in range(6) for j in range(9)])
    return c, obj, g.shape[::-1]


def write_points(path, px, obj, control):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["id", "x_px", "y_px", "X", "Y", "role"])
        for i in range(len(px)):
            w.writerow([f"c{i}", px[i, 0], px[i, 1], obj[i, 0], obj[i, 1], "control" if i in control else "check"])


def project(root):
    os.makedirs(os.path.join(root, "photos"), exist_ok=True)
    shutil.copy(os.path.join(DATA, "left_intrinsics.yml"), os.path.join(root, "cam.yml"))
    lines = ["[project]", 'name = "Chessboards"', 'scale = "1:5"', "", "[[camera]]", 'id = "c"', 'file = "cam.yml"', ""]
    for v in ("left01", "left03"):
        px, obj, _ = chessboard(v + ".jpg")
        shutil.copy(os.path.join(DATA, v + ".jpg"), os.path.join(root, "photos", v + ".jpg"))
        write_points(os.path.join(root, v + ".csv"), px, obj, {0, 8, 45, 53})
        lines += [
            "[[facade]]",
            f'id = "f_{v}"',
            "",
            "[[facade.photo]]",
            f'image = "photos/{v}.jpg"',
            'camera = "c"',
            f'points = "{v}.csv"',
            "",
        ]
    lines += [
        "[building]",
        "footprint = [[0, 0], [0.2, 0], [0.2, 0.2], [0, 0.2]]",
        "height = 0.125",
        "",
        "[[building.wall]]",
        'facade = "f_left01"',
        "edge = [0, 1]",
        "",
        "[[building.wall]]",
        'facade = "f_left03"',
        "edge = [1, 2]",
        "",
    ]
    open(os.path.join(root, "project.toml"), "w").write("\n".join(lines))
    return os.path.join(root, "project.toml")


@pytest.fixture(scope="module")
def proj(tmp_path_factory):
    root = tmp_path_factory.mktemp("proj")
    return project(str(root))


def _tifs(out):
    return [os.path.join(dp, f) for dp, _, fs in os.walk(out) for f in fs if f.endswith(".tif")]


def test_contract_project(proj, tmp_path):
    out = tmp_path / "batch"
    r = run(proj, "-o", out, "--jobs", "2")
    assert r.exit_code == 0, r.output + r.stderr
    tifs = _tifs(out)
    for fid in ("f_left01", "f_left03"):
        assert any(fid in os.path.relpath(t, out) for t in tifs), tifs
        tif = out / fid / f"{fid}.tif"
        with rasterio.open(tif) as ds:  # 1:5 -> E_GR 1 mm, design GSD 0.5 mm
            assert ds.transform.a == pytest.approx(0.0005) and ds.transform.e == pytest.approx(-0.0005)
        assert fid in r.output
    rep = json.loads((out / "project.report.json").read_text())
    assert [row["status"] for row in rep["facades"]] == ["ok", "ok"]
    for row in rep["facades"]:
        # 50 chessboard corners as check points: about 0.25 mm with distortion correction.
        assert row["n_control"] == 4 and row["n_check"] == 50 and row["rmse_check_m"] < 0.0005
        assert row["tolerance_m"] == pytest.approx(0.001) and row["verdict"] == "pass"
    assert rep["model"]["status"] in ("ok", "skipped"), rep["model"]
    if rep["model"]["status"] == "ok":  # rectify.model is there: the [building] was built
        assert {"model/model.glb", "model/model.report.json"} <= set(rep["model"]["files"])
        assert (out / "model" / "model.glb").is_file() and "3D model: ok" in r.output
        page = (out / "project.report.html").read_text()
        assert 'alt="3D model preview"' in page and "data:image/png;base64," in page
    assert "2 facades: 2 rectified" in r.output
    # Again: nothing to do.
    r = run(proj, "-o", out, "--no-progress")
    assert r.exit_code == 0 and "2 up to date" in r.output, r.output
    assert (out / "project.report.html").is_file()
    if rep["model"]["status"] == "ok":
        assert "3D model: skipped (up to date" in r.output


def test_unknown_key_refused_by_name(proj, tmp_path):
    bad = proj.replace("project.toml", "typo.toml")
    open(bad, "w").write(open(proj).read().replace('scale = "1:5"', 'scale = "1:5"\nscael = 3', 1))
    r = run(bad, "-o", tmp_path / "b2")
    assert r.exit_code == 2
    err = r.stderr.strip()
    assert "scael" in err and "[project]" in err and "typo.toml" in err and "\n" not in err
    assert "Traceback" not in err and not (tmp_path / "b2").exists()


def test_missing_project_file(tmp_path):
    r = run(tmp_path / "nothere.toml", "-o", tmp_path / "o")
    assert r.exit_code == 2 and "nothere.toml" in r.stderr and "Traceback" not in r.stderr


def test_strict_verdict(proj, tmp_path):
    strict = proj.replace("project.toml", "strict.toml")
    # 0.1 mm is below the chessboard's 0.25 mm check RMSE: both facades fail their tolerance.
    text = open(proj).read().replace('scale = "1:5"', 'scale = "1:5"\ntolerance = "0.1mm"', 1)
    open(strict, "w").write(text[: text.index("[building]")])
    out = tmp_path / "s"
    r = run(strict, "-o", out, "--jobs", "1")
    assert r.exit_code == 0, r.stderr
    assert "fail" in r.output
    r = run(strict, "-o", out, "--strict")
    assert r.exit_code == 1, r.output + r.stderr
    assert "2 up to date" in r.output


def test_broken_photo_exit_2_others_done(proj, tmp_path):
    root = tmp_path / "p"
    shutil.copytree(os.path.dirname(proj), root)
    (root / "photos" / "left03.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    out = tmp_path / "o"
    r = run(root / "project.toml", "-o", out, "--jobs", "1")
    assert r.exit_code == 2, r.output + r.stderr
    assert "facade f_left03" in r.stderr and "left03.jpg" in r.stderr and "Traceback" not in r.stderr
    assert (out / "f_left01" / "f_left01.tif").is_file() and not (out / "f_left03" / "f_left03.tif").exists()
    rep = json.loads((out / "project.report.json").read_text())
    assert [row["status"] for row in rep["facades"]] == ["ok", "failed"]


def test_default_output_folder_and_force(proj, tmp_path):
    root = tmp_path / "p"
    shutil.copytree(os.path.dirname(proj), root)
    text = (root / "project.toml").read_text()
    (root / "project.toml").write_text(text[: text.index("[building]")])
    r = run(root / "project.toml", "--jobs", "1")
    assert r.exit_code == 0, r.stderr
    assert (root / "rectified" / "f_left01" / "f_left01.tif").is_file()
    r = run(root / "project.toml", "--force", "--jobs", "1")
    assert r.exit_code == 0 and "2 rectified" in r.output


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--jobs", "2", "--scheduler", "tcp://127.0.0.1:1"], "not both"),
        (["--jobs", "0"], "--jobs"),
    ],
)
def test_bad_options(proj, tmp_path, args, needle):
    r = run(proj, "-o", tmp_path / "o", *args)
    assert r.exit_code == 2 and needle in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_no_dxf(proj, tmp_path):
    out = tmp_path / "nodxf"
    r = run(proj, "-o", out, "--jobs", "1", "--no-dxf")
    assert r.exit_code == 0, r.output + r.stderr
    names = [n for _, _, fs in os.walk(out) for n in fs]
    assert any(n.endswith(".tif") for n in names) and not any(n.endswith(".dxf") and "model" not in n for n in names)
