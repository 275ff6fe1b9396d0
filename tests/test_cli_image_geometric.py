"""`rectify image` without control points: from lines and a known length, and from tape
distances, on a synthetic facade with exact truth."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest
from helpers import invoke
from test_geometric import H, W, window_block

from rectify.cli import cli
from rectify.formats.camera_files import write_camera
from rectify.formats.report_json import read_report
from rectify.synthetic import oblique_scene
from rectify.writers.sheet.data import sheet_points, title_fields


@pytest.fixture(scope="module")
def shot_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("geo")
    texture, shot = oblique_scene(
        yaw_deg=30, pitch_deg=5, width_m=W, height_m=H, image_size=(1000, 750), distortion="moderate", px_per_m=20
    )
    cv2.imwrite(str(root / "wall.png"), shot.render(texture, supersample=1))
    write_camera(shot.camera, root / "cam.json", "json")
    rng = np.random.default_rng(7)
    segs, _ = window_block()
    with open(root / "lines.csv", "w") as fh:
        fh.write("id,x1_px,y1_px,x2_px,y2_px,direction\n")
        for i, (p, q, d) in enumerate(segs):
            uv = shot.project(np.array([p, q]))[0] + rng.normal(0, 0.3, (2, 2))
            fh.write(f"L{i},{uv[0, 0]},{uv[0, 1]},{uv[1, 0]},{uv[1, 1]},{d}\n")
    ids = list(texture.targets)
    XY = texture.target_xy(ids)
    uv = shot.project(XY)[0]
    with open(root / "marks.csv", "w") as fh:
        fh.write("id,x_px,y_px\n" + "".join(f"{i},{u},{v}\n" for i, (u, v) in zip(ids, uv)))
    origin = XY[ids.index("T19")]  # the datum of --distance T19,T24: T19 at (0, 0), X along the row
    with open(root / "check.csv", "w") as fh:
        fh.write(
            "id,x_px,y_px,X,Y,role\n"
            + "".join(f"{i},{u},{v},{x - origin[0]},{y - origin[1]},check\n" for i, (u, v), (x, y) in zip(ids, uv, XY))
        )
    d = float(np.hypot(*(XY[ids.index("T24")] - origin)))
    return root, ids, XY, d


def run(*args):
    return invoke(cli, *args)


def test_lines_and_one_known_length(shot_files, tmp_path):
    root, ids, XY, d = shot_files
    r = run(
        "image",
        root / "wall.png",
        "--camera",
        root / "cam.json",
        "--lines",
        root / "lines.csv",
        "--pixels",
        root / "marks.csv",
        "--distance",
        f"T19,T24,{d}",
        "--check",
        root / "check.csv",
        "--gsd",
        0.02,
        "--scale",
        "1:100",
        "--format",
        "tif",
        "-o",
        tmp_path,
    )
    assert r.exit_code == 0, r.output + r.stderr
    rep = json.loads((tmp_path / "wall.report.json").read_text())
    assert "geometric" in rep and rep["n_check"] == len(ids) - 2  # T19, T24 set the scale
    # Check targets within 1 % of the facade size (the bar); measured far better.
    assert max(e["residual_m"] for e in rep["check"]) < 0.01 * W
    assert rep["rmse_check_m"] < 0.03
    assert (tmp_path / "wall.tif").exists()


def test_lines_need_a_scale_and_exclude_points(shot_files, tmp_path):
    root, *_ = shot_files
    r = run(
        "image",
        root / "wall.png",
        "--camera",
        root / "cam.json",
        "--lines",
        root / "lines.csv",
        "--gsd",
        0.02,
        "-o",
        tmp_path,
    )
    assert r.exit_code == 2 and "--distance" in r.stderr and "\n" not in r.stderr.strip()
    r = run(
        "image",
        root / "wall.png",
        "--points",
        root / "check.csv",
        "--lines",
        root / "lines.csv",
        "--gsd",
        0.02,
        "-o",
        tmp_path,
    )
    assert r.exit_code == 2 and "exactly one" in r.stderr


def test_tape_distances(shot_files, tmp_path):
    root, ids, XY, _ = shot_files
    names = ["T19", "T24", "T05", "T01"]  # a quadrilateral over the facade: sides and diagonals
    P = {n: XY[ids.index(n)] for n in names}
    rng = np.random.default_rng(3)
    with open(root / "tape.csv", "w") as fh:
        fh.write("from,to,distance_m,sigma_m\n")
        for a in range(4):
            for b in range(a + 1, 4):
                dist = np.hypot(*(P[names[a]] - P[names[b]])) + rng.normal(0, 0.002)
                fh.write(f"{names[a]},{names[b]},{dist},0.002\n")
    r = run(
        "image",
        root / "wall.png",
        "--camera",
        root / "cam.json",
        "--distances",
        root / "tape.csv",
        "--pixels",
        root / "marks.csv",
        "--gsd",
        0.02,
        "--scale",
        "1:100",
        "--format",
        "jpg",
        "-o",
        tmp_path,
    )
    assert r.exit_code == 0, r.output + r.stderr
    rep = json.loads((tmp_path / "wall.report.json").read_text())
    assert len(rep["geometric"]["distances"]) == 6
    # The trilaterated corners reproduce the true shape: compare the two diagonals' lengths.
    ctl = {e["id"]: np.array([e["X"], e["Y"]]) for e in rep["control"]}
    for a, b in (("T19", "T05"), ("T24", "T01")):
        assert abs(np.hypot(*(ctl[a] - ctl[b])) - np.hypot(*(P[a] - P[b]))) < 0.01
    assert os.path.exists(tmp_path / "wall.jpg")


def test_lines_table_shows_the_observations_not_the_virtual_points(shot_files, tmp_path):
    root, ids, XY, _ = shot_files
    a = ids.index("T19")
    others = [ids.index(t) for t in ("T24", "T01", "T06")]
    dist = [f"T19,{ids[k]},{float(np.hypot(*(XY[k] - XY[a])))}" for k in others]
    r = run(
        "image",
        root / "wall.png",
        "--camera",
        root / "cam.json",
        "--lines",
        root / "lines.csv",
        "--pixels",
        root / "marks.csv",
        *[x for d in dist for x in ("--distance", d)],
        "--gsd",
        0.02,
        "--format",
        "tif",
        "--no-dxf",
        "-o",
        tmp_path,
    )
    assert r.exit_code == 0, r.output + r.stderr
    rep = json.loads((tmp_path / "wall.report.json").read_text())
    geo = rep["geometric"]
    n_lines = len(geo["lines"])
    lines = [o for o in geo["observations"] if o["kind"] == "line"]
    dists = [o for o in geo["observations"] if o["kind"] == "distance"]
    assert [o["id"] for o in lines] == [ln["id"] for ln in geo["lines"]]
    assert [o["id"] for o in dists] == ["T19-T24", "T19-T01", "T19-T06"]
    # 0.3 px of marking noise: every line and distance misses by a little, none exactly
    assert all(1e-6 < abs(o["residual"]) < 0.05 for o in lines + dists), geo["observations"]
    assert all(o["unit"] == "m" for o in lines + dists)
    assert geo["redundancy"] == n_lines - 4 + 2 and geo["redundancy_by"] == {"lines": n_lines - 4, "scale": 2}
    assert rep["n_control"] > 2 * n_lines  # the virtual points stay in the report's points
    table = r.output
    for o in lines + dists:
        row = next(line for line in table.splitlines() if line.startswith(o["id"] + " "))
        assert f"{o['residual'] * 1e3:.1f}" in row
    assert "L0.1" not in table and "T19 " not in table  # no rows of virtual points
    assert f"redundancy {geo['redundancy']} (lines {n_lines - 4}, scale 2)" in table
    assert f"({n_lines} lines, 3 scale, 0 check)" in table and " control," not in table
    html = (tmp_path / "wall.report.html").read_text()
    assert "Observations of the geometric fit" in html and "T19-T06" in html and "L0.1" not in html
    # the top-level redundancy is the geometric fit's, and the PDF sheet draws no virtual point
    assert rep["redundancy"] == geo["redundancy"] and rep["redundancy_from"] == "geometric"
    written = read_report(tmp_path / "wall.report.json")
    assert [p.role for p in sheet_points(written)] == ["check"] * len(written.points_of("check"))
    assert (
        title_fields(written)["control"]
        == f"fit to {n_lines} lines and 3 scale observations, redundancy {geo['redundancy']}"
    )
