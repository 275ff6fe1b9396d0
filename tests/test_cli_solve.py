"""`rectify solve` and `rectify plan`: output, report keys, exit codes, one-line errors."""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import assert_one_line_error, invoke
from refusal import assert_refused

from rectify.cli import cli
from rectify.formats.camera_files import write_camera
from rectify.synthetic import SyntheticShot, make_camera, make_points, write_points_csv
from rectify.synthetic.relief import facade_to_world, relief_scene, relief_shot, world_plane


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    root = tmp_path_factory.mktemp("solve")
    cam = make_camera(1600, 1200, 1300.0, cx=812.0, cy=590.0, distortion={"k1": -0.25, "k2": 0.08})
    shot = SyntheticShot.look_at(cam, C=(2.0, 3.5, 14.0), target=(6.0, 4.0))
    XY = np.array([[x, y] for y in np.linspace(1, 7, 4) for x in np.linspace(1, 11, 5)])
    roles = ["control" if i % 2 == 0 else "check" for i in range(len(XY))]
    rows = make_points(shot, XY, roles, noise_px=0.2, seed=1)
    write_points_csv(root / "points.csv", rows)
    write_camera(cam, root / "camera.yml", "opencv-yaml")
    with open(root / "locate.csv", "w") as fh:
        fh.write("id,x_px,y_px\n" + "".join(f"q{i},{r['x_px']},{r['y_px']}\n" for i, r in enumerate(rows)))
    return root, rows


def run(*args):
    return invoke(cli, *args)


def test_solve_prints_table_and_writes_report(project, tmp_path):
    root, rows = project
    rep_path = tmp_path / "r.json"
    r = run(
        "solve",
        "--points",
        root / "points.csv",
        "--camera",
        root / "camera.yml",
        "--size",
        "1600x1200",
        "--scale",
        "1:50",
        "--locate",
        root / "locate.csv",
        "--json",
        rep_path,
    )
    assert r.exit_code == 0, r.output + r.stderr
    assert "verdict: PASS" in r.output
    for e in rows[:3]:
        assert e["id"] in r.output
    rep = json.loads(rep_path.read_text())
    assert len(rep["control"]) == 10 and len(rep["check"]) == 10 and len(rep["located"]) == 20
    assert np.asarray(rep["homography"]).shape == (3, 3)
    assert rep["tolerance_m"] == pytest.approx(0.01)
    for loc, row in zip(rep["located"], rows):
        assert abs(loc["X"] - row["X_true"]) < 0.01 and loc["sigma_X"] > 0


def test_strict_fail_exits_1(project):
    root, _ = project
    args = [
        "solve",
        "--points",
        root / "points.csv",
        "--camera",
        root / "camera.yml",
        "--size",
        "1600x1200",
        "--tolerance",
        "0.01mm",
    ]
    assert run(*args).exit_code == 0
    r = run(*args, "--strict")
    assert r.exit_code == 1 and "verdict: FAIL" in r.output


@pytest.mark.parametrize(
    "content, needles",
    [
        ("id,x_px,y_px,X\na,1,2,3\n", ["points.csv", "Y"]),
        ("id,x_px,y_px,X,Y\na,1,2,0,0\nb,3,4,1,0\nc,9,9,1,1\n", ["points.csv", "4"]),
        ("id,x_px,y_px,X,Y\na,1,2,0,0\na,3,4,1,0\nc,9,9,1,1\nd,100,3,0,1\n", ["points.csv", "a"]),
        ("id,x_px,y_px,X,Y\na,1,2,0,0\nb,x,4,1,0\nc,9,9,1,1\nd,100,3,0,1\n", ["points.csv", "line 3"]),
        ("id,x_px,y_px,X,Y\na,1,2,0,0\nb,nan,4,1,0\nc,9,9,1,1\nd,100,3,0,1\n", ["points.csv", "line 3"]),
        ("id,x_px,y_px,X,Y\na,10,10,0,0\nb,5000,10,1,0\nc,90,90,1,1\nd,10,90,0,1\n", ["b", "outside"]),
        ("id,x_px,y_px,X,Y\na,10,10,0,0\nb,20,20,1,1\nc,30,30,2,2\nd,10,90,0,1\n", ["a, b, c", "straight line"]),
    ],
)
def test_bad_points_one_line_exit_2(tmp_path, content, needles):
    p = tmp_path / "points.csv"
    p.write_text(content)
    r = run("solve", "--points", p, "--size", "640x480")
    assert_one_line_error(r, *needles)


def test_bad_options_and_files(project, tmp_path):
    root, _ = project
    pts = root / "points.csv"
    assert_one_line_error(run("solve", "--points", tmp_path / "missing.csv", "--size", "640x480"), "missing.csv")
    assert_one_line_error(run("solve", "--points", pts), "--size")
    assert_one_line_error(run("solve", "--points", pts, "--size", "big"), "--size")
    assert_one_line_error(run("solve", "--points", pts, "--size", "1600x1200", "--scale", "1:fifty"), "fifty")
    bad_cam = tmp_path / "cam.yml"
    bad_cam.write_text("%YAML:1.0\n---\nfoo: 1\n")
    assert_one_line_error(run("solve", "--points", pts, "--size", "1600x1200", "--camera", bad_cam), "cam.yml")
    assert_one_line_error(
        run("solve", "--points", pts, "--size", "1600x1200", "--camera", "preset:nope"), "canon-eos-100d"
    )
    # A calibration for another aspect ratio.
    assert_one_line_error(
        run("solve", "--points", pts, "--size", "1600x1600", "--camera", root / "camera.yml"), "1600x1200"
    )


def test_drop_outliers_names_the_blunder(project, tmp_path):
    root, rows = project
    text = (root / "points.csv").read_text().splitlines()
    fields = text[3].split(",")
    fields[3] = str(float(fields[3]) + 0.3)
    text[3] = ",".join(fields)
    p = tmp_path / "blunder.csv"
    p.write_text("\n".join(text) + "\n")
    blunder_id = fields[0]
    r = run("solve", "--points", p, "--camera", root / "camera.yml", "--size", "1600x1200", "--scale", "1:50")
    assert r.exit_code == 0
    assert "OUTLIER" in next(line for line in r.output.splitlines() if line.startswith(blunder_id + " "))
    r = run(
        "solve",
        "--points",
        p,
        "--camera",
        root / "camera.yml",
        "--size",
        "1600x1200",
        "--scale",
        "1:50",
        "--drop-outliers",
        "--json",
        tmp_path / "d.json",
    )
    rep = json.loads((tmp_path / "d.json").read_text())
    assert [d["id"] for d in rep["dropped"]] == [blunder_id]


def test_plan_prints_paper_numbers():
    r = run("plan", "--camera", "preset:pentax-kx", "--scale", "1:50")
    assert r.exit_code == 0, r.stderr
    assert "10.0 mm" in r.output and "5.00 mm" in r.output
    # d = f_px x GSD = 2860 px x 5 mm
    assert "14.3 m" in r.output
    r = run("plan", "--camera", "preset:pentax-kx", "--scale", "1:50", "--look-angle", "40")
    assert r.exit_code == 0 and "look angle" in r.output
    assert_one_line_error(run("plan", "--scale", "1:50"), "--camera")


@pytest.mark.parametrize("view", ["left01.jpg", "left04.jpg", "left06.jpg"])
def test_real_chessboard_four_corners_fifty_checks(tmp_path, view):
    """Real photos: the 4 outer corners as control, the other 50 corners as check points.
    With the reference calibration the check RMSE is about 0.2 mm; without it, over 1 mm."""
    import os

    import cv2

    data = os.path.join(os.path.dirname(__file__), "data")
    g = cv2.imread(os.path.join(data, view), cv2.IMREAD_GRAYSCALE)
    ok, c = cv2.findChessboardCorners(g, (9, 6))
    assert ok
    c = cv2.cornerSubPix(
        g, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    ).reshape(-1, 2)
    obj = [(j * 0.025, (5 - i) * 0.025) for i in range(6) for j in range(9)]
    pts = tmp_path / "board.csv"
    pts.write_text(
        "id,x_px,y_px,X,Y,role\n"
        + "".join(
            f"c{k},{c[k, 0]},{c[k, 1]},{obj[k][0]},{obj[k][1]},{'control' if k in (0, 8, 45, 53) else 'check'}\n"
            for k in range(54)
        )
    )
    photo = os.path.join(data, view)
    with_cam, without = tmp_path / "cam.json", tmp_path / "none.json"
    assert (
        run(
            "solve",
            "--points",
            pts,
            "--image",
            photo,
            "--camera",
            os.path.join(data, "left_intrinsics.yml"),
            "--scale",
            "1:5",
            "--json",
            with_cam,
        ).exit_code
        == 0
    )
    assert run("solve", "--points", pts, "--image", photo, "--json", without).exit_code == 0
    a, b = json.loads(with_cam.read_text()), json.loads(without.read_text())
    assert len(a["check"]) == 50
    assert a["rmse_check_m"] < 0.0004 and b["rmse_check_m"] > 0.001, (a["rmse_check_m"], b["rmse_check_m"])
    assert a["verdict"] == "pass"  # 1:5 -> E_GR = 1 mm


@pytest.mark.parametrize(
    "args, needles",
    [
        (
            ["solve", "--points", "p.csv", "--size", "10x10", "--reference-gsd", "abc"],
            ["'abc' is not a valid float", "(see rectify solve --help)"],
        ),
        (["solve", "--bogus", "1"], ["No such option '--bogus'", "(see rectify solve --help)"]),
        (["plan", "--scale"], ["'--scale' requires an argument", "(see rectify plan --help)"]),
        (["--bogus"], ["No such option '--bogus'", "(see rectify --help)"]),
        (["sovle"], ["No such command 'sovle'", "(see rectify --help)"]),
    ],
)
def test_click_usage_errors_are_one_line(args, needles):
    """Click's own usage errors (wrong type, missing value, unknown option or command)
    end like every user error -- one line on stderr, exit 2 -- not click's Usage / Try / Error."""
    r = invoke(cli, *args, prog_name="rectify")
    assert_one_line_error(r, *needles)
    assert "Usage:" not in r.output + r.stderr


def test_many_points_print_a_summary_and_the_worst(tmp_path):
    """Above 100 points the table is a summary line, the 20 largest residuals (largest first)
    and how many more the JSON report lists; the JSON report has every point."""
    cam = make_camera(1600, 1200, 1300.0, cx=812.0, cy=590.0)
    shot = SyntheticShot.look_at(cam, C=(2.0, 3.5, 14.0), target=(6.0, 4.0))
    rng = np.random.default_rng(3)
    XY = np.column_stack([rng.uniform(1, 11, 150), rng.uniform(1, 7, 150)])
    roles = ["check" if i % 5 == 0 else "control" for i in range(150)]
    write_points_csv(tmp_path / "p.csv", make_points(shot, XY, roles, noise_px=0.3, seed=2))
    r = run(
        "solve", "--points", tmp_path / "p.csv", "--size", "1600x1200", "--scale", "1:50", "--json", tmp_path / "r.json"
    )
    assert r.exit_code == 0, r.output + r.stderr
    rep = json.loads((tmp_path / "r.json").read_text())
    assert len(rep["control"]) + len(rep["check"]) == 150
    lines = r.output.splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.startswith("150 points: "))
    assert lines[at].endswith("the 20 largest residuals:") and lines[at + 1].startswith("id ")
    table = lines[at + 2 : at + 22]
    worst = sorted(rep["control"] + rep["check"], key=lambda e: -e["residual_m"])[:20]
    assert [ln.split()[0] for ln in table] == [e["id"] for e in worst]
    assert lines[at + 22] == "... 130 more points in the JSON report (--json REPORT.json)"
    assert sum(1 for ln in lines if ln.split()[:1] in ([e["id"]] for e in rep["control"] + rep["check"])) == 20


def test_photo_notes_reach_the_report(tmp_path):
    """What reading the photo noticed (here Pillow's note on a broken EXIF block,
    captured as Photo.notes, never a warning line) reaches the report's notes."""
    samples = Path(__file__).resolve().parent.parent / "samples"
    data = (samples / "facade.jpg").read_bytes()
    exif = b"Exif\x00\x00MM\x00\x2a\x00\x00\x00\x08\x00\x05\x01\x12\x00\x03\xff\xff\xff\xff" + b"\xff" * 40
    photo = tmp_path / "bad_exif.jpg"
    photo.write_bytes(data[:2] + b"\xff\xe1" + (len(exif) + 2).to_bytes(2, "big") + exif + data[2:])
    r = run(
        "solve",
        "--points",
        samples / "facade_points.csv",
        "--image",
        photo,
        "--camera",
        samples / "camera.json",
        "--json",
        tmp_path / "r.json",
    )
    assert r.exit_code == 0, r.output + r.stderr
    rep = json.loads((tmp_path / "r.json").read_text())
    (note,) = [n for n in rep["notes"] if "Skipping tag 274" in n]
    assert note.startswith(f"photo {photo}: reading the header: ")
    assert "notes" not in rep["image"] and rep["image"]["path"] == str(photo)
    assert "UserWarning" not in r.stderr and f"warning: {note}" in r.stderr
    clean = run(
        "solve",
        "--points",
        samples / "facade_points.csv",
        "--image",
        samples / "facade.jpg",
        "--camera",
        samples / "camera.json",
        "--json",
        tmp_path / "c.json",
    )
    assert clean.exit_code == 0 and not json.loads((tmp_path / "c.json").read_text())["notes"]


def test_solve_reference_gsd_and_its_old_spelling(project, tmp_path):
    """`solve --reference-gsd` is the GSD of a 'K gsd' tolerance; `--gsd` still works, with one
    deprecation line on stderr, and gives the same report."""
    root, _ = project
    common = ("solve", "--points", root / "points.csv", "--camera", root / "camera.yml", "--size", "1600x1200")
    new, old = tmp_path / "new.json", tmp_path / "old.json"
    r = run(*common, "--tolerance", "2.5gsd", "--reference-gsd", "0.004", "--json", new)
    assert r.exit_code == 0 and "--gsd" not in r.stderr, r.output + r.stderr
    r = run(*common, "--tolerance", "2.5gsd", "--gsd", "0.004", "--json", old)
    assert r.exit_code == 0, r.output + r.stderr
    assert r.stderr.count("rectify solve: --gsd is now --reference-gsd; the old spelling will go") == 1
    a, b = json.loads(new.read_text()), json.loads(old.read_text())
    assert a["tolerance_m"] == b["tolerance_m"] == pytest.approx(0.01)
    r = run(*common, "--gsd", "0.004", "--reference-gsd", "0.004")
    assert_one_line_error(r, "--reference-gsd only")


# ---------------------------------------------------------------------------- hostile values, named
def _lens_xml(fx: str) -> str:
    return (
        '<?xml version="1.0"?>\n<calibration><projection>frame</projection><width>1600</width>'
        f"<height>1200</height><fx>{fx}</fx><fy>1300</fy><cx>812</cx><cy>590</cy><k1>-0.25</k1></calibration>\n"
    )


def _bad_camera(root, tmp_path, kind: str):
    """A calibration of the project's camera with one absurd focal length; (path, key)."""
    good = make_camera(1600, 1200, 1300.0, cx=812.0, cy=590.0)
    if kind == "json":
        d = good.to_dict()
        d["fx"] = 1e-300
        path, key = tmp_path / "tiny.json", "fx"
        path.write_text(json.dumps(d))
    elif kind == "metashape":
        write_camera(good, tmp_path / "good.xml", "metashape-xml")
        text = (tmp_path / "good.xml").read_text()
        path, key = tmp_path / "tiny_ms.xml", "<f>"
        path.write_text(re.sub(r"<f>[^<]*</f>", "<f>1e-320</f>", text))
    elif kind == "lens":
        path, key = tmp_path / "tiny_lens.xml", "<fx>"
        path.write_text(_lens_xml("5e-324"))
    else:
        text = (root / "camera.yml").read_text()
        path, key = tmp_path / "tiny.yml", "camera_matrix fx"
        path.write_text(re.sub(r"data: \[ [^,]+,", "data: [ 1e-300,", text, count=1))
    return path, key


@pytest.mark.parametrize("kind", ["json", "metashape", "lens", "opencv"])
def test_tiny_focal_length_refused_by_file_and_key(project, tmp_path, kind):
    root, _ = project
    cam, key = _bad_camera(root, tmp_path, kind)
    line = assert_refused(
        ["solve", "--points", root / "points.csv", "--camera", cam, "--size", "1600x1200"], cam, key, "at least 16 px"
    )
    assert "beyond where the calibration is valid" not in line


@pytest.mark.parametrize("column", ["sigma_px", "sigma_m"])
def test_absurd_precision_refused_by_file_line_and_point(project, tmp_path, column):
    root, rows = project
    text = "id,x_px,y_px,X,Y,role,sigma_px,sigma_m\n" + "".join(
        f"{r['id']},{r['x_px']},{r['y_px']},{r['X']},{r['Y']},{r['role']},"
        + ("1e-300" if (k == 3 and column == "sigma_px") else "")
        + ","
        + ("1e-300" if (k == 3 and column == "sigma_m") else "")
        + "\n"
        for k, r in enumerate(rows)
    )
    pts = tmp_path / "sigmas.csv"
    pts.write_text(text)
    line = assert_refused(
        ["solve", "--points", pts, "--camera", root / "camera.yml", "--size", "1600x1200"],
        pts,
        "line 5",
        f"point {rows[3]['id']}",
        column,
        "sane range",
    )
    assert "weight" not in line


def test_size_mismatch_names_photo_and_calibration(project, tmp_path):
    root, _ = project
    cam = tmp_path / "named.json"
    write_camera(make_camera(1600, 1200, 1300.0, cx=812.0, cy=590.0, name="my lens"), cam, "json")
    photo = tmp_path / "square.png"
    cv2.imwrite(str(photo), np.zeros((1600, 1600, 3), np.uint8))
    line = assert_refused(
        ["solve", "--points", root / "points.csv", "--camera", cam, "--image", photo], cam, "1600x1200"
    )
    assert "square.png" in line and "'my lens'" in line


def test_degenerate_points_name_the_file(tmp_path):
    p = tmp_path / "collinear.csv"
    p.write_text("id,x_px,y_px,X,Y\na,10,10,0,0\nb,20,20,1,1\nc,30,30,2,2\nd,10,90,0,1\n")
    line = assert_refused(["solve", "--points", p, "--size", "640x480"], p, "a, b, c", "straight line")
    assert line.endswith(f"(in {p})")


# ---------------------------------------------------------------- the facade plane of 3D control
def _relief_points(path: Path, planted=()) -> None:
    """The relief scene's targets in E, N, H (1 mm survey noise, 0.3 px pixel noise), wall W9
    and W10 as check points, plus check points ``planted`` (id, X, Y, Z in front of the wall)."""
    scene, shot, wp = relief_scene(), relief_shot("moderate"), world_plane(30.0)
    n = len(scene.targets)
    ids = list(scene.targets) + [p[0] for p in planted]
    XYZ = np.vstack([scene.target_xyz(), np.array([p[1:] for p in planted], float).reshape(-1, 3)])
    rng = np.random.default_rng(0)
    ENH = facade_to_world(XYZ, wp)
    ENH[:n] += rng.normal(0, 0.001, (n, 3))
    uv = shot.project(XYZ)[0]
    uv[:n] += rng.normal(0, 0.3, (n, 2))
    checks = {"W9", "W10"} | {p[0] for p in planted}
    path.write_text(
        "id,x_px,y_px,E,N,H,role\n"
        + "".join(
            f"{i},{float(u[0])!r},{float(u[1])!r},{float(e[0])!r},{float(e[1])!r},{float(e[2])!r},"
            f"{'check' if i in checks else 'control'}\n"
            for i, u, e in zip(ids, uv, ENH)
        )
    )
    (path.parent / "cam.json").write_text(json.dumps(shot.camera.to_dict()))


def _solve_3d(tmp_path, name, *extra, planted=()):
    pts = tmp_path / f"{name}.csv"
    _relief_points(pts, planted)
    out = tmp_path / f"{name}.json"
    args = ["--camera", tmp_path / "cam.json", "--size", "1600x1200", "--tolerance", "5mm", "--json", out]
    r = run("solve", "--points", pts, *args, *extra)
    assert r.exit_code == 0, r.output + r.stderr
    return json.loads(out.read_text())


def test_check_points_off_the_plane_change_no_control_figure(tmp_path):
    plain = _solve_3d(tmp_path, "plain")
    planted = _solve_3d(tmp_path, "planted", planted=[("C1", 1.0, 1.0, 0.5), ("C2", 6.5, 4.5, 0.5)])
    assert planted["plane"] == plain["plane"]
    assert planted["control"] == plain["control"]  # every control residual, bit for bit
    assert planted["sigma0_m"] == plain["sigma0_m"]
    by_id = {e["id"]: e for e in planted["check"]}
    assert by_id["C1"]["out_of_plane_m"] == pytest.approx(0.5, abs=0.005)  # check points get their distance
    assert by_id["C1"]["within_relief_allowance"] in (True, False)


def test_report_says_which_points_defined_the_plane(tmp_path):
    robust = _solve_3d(tmp_path, "robust")
    assert robust["plane"]["method"] == "robust fit"
    assert robust["plane"]["defined_by"] == [f"W{i}" for i in range(1, 9)]  # no balcony front, no check
    entries = {e["id"]: e for e in robust["control"] + robust["check"]}
    assert abs(entries["W1"]["out_of_plane_m"]) < 0.004 and entries["W1"]["within_relief_allowance"] is True
    assert entries["B4"]["out_of_plane_m"] == pytest.approx(1.0, abs=0.005)
    assert entries["B4"]["within_relief_allowance"] is False  # 1 m proud, 5 mm tolerance
    r = run("solve", "--points", tmp_path / "robust.csv", "--camera", tmp_path / "cam.json", "--size", "1600x1200")
    assert (
        "plane: robust fit, from W1, W2, W3, W4, W5, W6, W7, W8; control points off it, not in the plane fit: B1, B2, B3, B4"
        in r.output
    )
    given = _solve_3d(tmp_path, "given", "--plane", "W1,W3,W6,W8")
    assert given["plane"]["method"] == "given" and given["plane"]["defined_by"] == ["W1", "W3", "W6", "W8"]
    assert given["plane"]["n_points"] == 4


@pytest.mark.parametrize(
    "plane, fragment",
    [
        ("W1,W3,X9", "X9"),
        ("W1,W3,W1", "twice"),
        ("W1,W3", "at least 3"),
        ("W1,W4,W6", "collinear"),
        ("W1,W3,W9", "check point"),
        ("W1,,W3", "empty point id"),
    ],
)
def test_bad_plane_is_refused_and_nothing_written(tmp_path, plane, fragment):
    pts = tmp_path / "pts.csv"
    _relief_points(pts)
    out = tmp_path / "out.json"
    args = ["solve", "--points", pts, "--camera", tmp_path / "cam.json", "--size", "1600x1200", "--json", out]
    assert_refused([*args, "--plane", plane], "--plane" if fragment != "collinear" else pts, fragment)
    assert not out.exists()
    outdir = tmp_path / "img"
    photo = tmp_path / "photo.png"
    cv2.imwrite(str(photo), np.full((1200, 1600), 128, np.uint8))
    image = ["image", photo, "--points", pts, "--camera", tmp_path / "cam.json", "-o", outdir, "--gsd", "0.01"]
    assert_refused([*image, "--plane", plane], "--plane" if fragment != "collinear" else pts, fragment)
    assert not outdir.exists() or not any(outdir.iterdir())


# ---------------------------------------------------------------------------- --spec
def _solve_report(project, tmp_path, *extra, points=None):
    root, _ = project
    rep = tmp_path / "spec.json"
    args = ["solve", "--points", points or root / "points.csv", "--camera", root / "camera.yml"]
    r = run(*args, "--size", "1600x1200", *extra, "--json", rep)
    return r, (json.loads(rep.read_text()) if rep.exists() else None)


def test_spec_names_its_statistic_in_the_report_and_the_verdict_line(project, tmp_path):
    r, rep = _solve_report(project, tmp_path, "--scale", "1:50", "--spec", "din18710-OGL3")
    assert r.exit_code == 0, r.output + r.stderr
    spec = rep["specification"]
    check = np.array([[e["residual_x_m"], e["residual_y_m"]] for e in rep["check"]])
    sigma = max(np.sqrt(np.mean(check[:, 0] ** 2)), np.sqrt(np.mean(check[:, 1] ** 2)))
    assert spec["name"] == "din18710-OGL3" and spec["statistic"] == "sigma" and spec["points_used"] == "check"
    assert spec["threshold_m"] == rep["tolerance_m"] == 0.015 and spec["value_m"] == pytest.approx(sigma)
    assert spec["n_check"] == len(rep["check"]) and spec["verdict"] == rep["verdict"] == "pass"
    line = next(x for x in r.output.splitlines() if x.startswith("verdict:"))
    assert "DIN 18710-1 OGL3: 1 sigma per coordinate of the check points" in line and "within 15 mm" in line


def test_default_spec_keeps_the_verdict_and_says_its_statistic(project, tmp_path):
    r, rep = _solve_report(project, tmp_path, "--scale", "1:50")
    spec = rep["specification"]
    norms = [e["residual_m"] for role in ("control", "check") for e in rep[role]]
    assert spec["name"] == "egr" and spec["points_used"] == "all" and spec["value_m"] == pytest.approx(max(norms))
    assert rep["verdict"] == ("pass" if max(norms) <= rep["tolerance_m"] else "fail")
    assert "verdict: PASS (tolerance E_GR = 10.0 mm: largest |v| of all points" in r.output


def test_too_few_check_points_are_not_verifiable_and_strict_exits_1(project, tmp_path):
    root, rows = project
    few = [dict(row, role="control") if row["role"] == "check" else row for row in rows]
    for row in [x for x in rows if x["role"] == "check"][:2]:
        few[rows.index(row)] = row
    write_points_csv(tmp_path / "few.csv", few)
    args = ("--scale", "1:50", "--spec", "eckstein-III")
    r, rep = _solve_report(project, tmp_path, *args, points=tmp_path / "few.csv")
    assert r.exit_code == 0 and rep["verdict"] == "not verifiable" and rep["specification"]["n_check"] == 2
    assert "verdict: NOT VERIFIABLE" in r.output and "not verifiable" in r.stderr
    r, _ = _solve_report(project, tmp_path, *args, "--strict", points=tmp_path / "few.csv")
    assert r.exit_code == 1


@pytest.mark.parametrize(
    "extra, fragments",
    [
        (("--spec", "eckstein-V"), ("'eckstein-V'", "unknown specification")),
        (("--scale", "1:100", "--spec", "eckstein-IV"), ("eckstein-IV", "not at 1:100", "1:25")),
        (("--spec", "eckstein-III"), ("eckstein-III", "give the drawing scale")),
        (("--spec", "custom:15mm:median"), ("custom:15mm:median", "unknown statistic")),
        (("--scale", "1:50", "--tolerance", "12mm", "--spec", "din18710-OGL3"), ("--tolerance 12mm",)),
    ],
)
def test_bad_spec_is_one_line_and_nothing_written(project, tmp_path, extra, fragments):
    root, _ = project
    args = ["solve", "--points", root / "points.csv", "--size", "1600x1200", *extra]
    assert_refused([*args, "--json", tmp_path / "r.json"], "--spec", *fragments)
    assert not (tmp_path / "r.json").exists()
    image = ["image", root / "photo.png", "--points", root / "points.csv", *extra, "-o", tmp_path / "out"]
    assert_refused(image, "--spec", *fragments)
    assert not (tmp_path / "out").exists()
