"""Automatic targets inside the pipeline: `rectify image` / `rectify solve` with --coords
(coded markers: no click; uncoded targets: four seeds) and `rectify batch` with a project
whose photos give `coords` + `targets` or `seed` instead of `points`."""

from __future__ import annotations

import json
import os
import shutil

import cv2
import pytest
from helpers import invoke

from rectify.batch.project import load_project
from rectify.cli import cli
from rectify.errors import SettingsError
from rectify.formats.camera_files import write_camera
from rectify.synthetic import facade_texture, oblique_scene
from rectify.synthetic.glazing import glazed_scene
from rectify.synthetic.targets import with_markers

DATA = os.path.join(os.path.dirname(__file__), "data")
MARKERS = {f"M{k}": (k, 1.0 + 2.0 * (k % 6), 2.0 + 4.0 * (k // 6)) for k in range(12)}


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """A project folder: a synthetic facade with 12 ArUco markers, the chessboard view left01
    with its 54 corners as uncoded targets and four seeds, the two cameras."""
    root = tmp_path_factory.mktemp("site")
    _, shot = oblique_scene(
        yaw_deg=20.0, image_size=(900, 675), distortion="mild", texture=facade_texture(12.0, 8.0, 100.0, targets={})
    )
    tex = with_markers(facade_texture(12.0, 8.0, 100.0, targets={}, labels=False), MARKERS, 0.5)
    cv2.imwrite(str(root / "coded.png"), shot.render(tex))
    write_camera(shot.camera, root / "coded.yml", "opencv-yaml")
    (root / "coded.csv").write_text(
        "id,X,Y,role,marker\n"
        + "".join(
            f"{pid},{x},{y},{'check' if k % 4 == 1 else 'control'},{m}\n"
            for k, (pid, (m, x, y)) in enumerate(MARKERS.items())
        )
    )
    shutil.copy(os.path.join(DATA, "left01.jpg"), root / "board.jpg")
    shutil.copy(os.path.join(DATA, "left_intrinsics.yml"), root / "board.yml")
    g = cv2.imread(str(root / "board.jpg"), cv2.IMREAD_GRAYSCALE)
    ok, c = cv2.findChessboardCorners(g, (9, 6))
    c = c.reshape(-1, 2)
    (root / "board.csv").write_text(
        "id,X,Y\n" + "".join(f"C{j}{i},{i * 0.025},{(5 - j) * 0.025}\n" for j in range(6) for i in range(9))
    )
    (root / "seed.csv").write_text(
        "id,x_px,y_px\n" + "".join(f"C{k // 9}{k % 9},{c[k, 0] + 0.3},{c[k, 1] - 0.3}\n" for k in (0, 8, 45, 53))
    )
    return root


def test_image_from_coded_markers_with_no_click(site, tmp_path):
    r = invoke(
        cli,
        "image",
        site / "coded.png",
        "--coords",
        site / "coded.csv",
        "--auto-targets",
        "DICT_4X4_50",
        "--camera",
        site / "coded.yml",
        "--gsd",
        "0.02",
        "--no-dxf",
        "-o",
        tmp_path,
    )
    assert r.exit_code == 0, r.output + r.stderr
    assert (tmp_path / "coded.tif").is_file()
    rep = json.loads((tmp_path / "coded.report.json").read_text())
    assert rep["image"]["targets"]["automatic"] == 12
    assert rep["n_control"] == 9 and rep["n_check"] == 3
    assert rep["rmse_check_m"] < 0.005


def test_solve_from_four_seeds(site, tmp_path):
    r = invoke(
        cli,
        "solve",
        "--image",
        site / "board.jpg",
        "--coords",
        site / "board.csv",
        "--seed",
        site / "seed.csv",
        "--camera",
        site / "board.yml",
        "--json",
        tmp_path / "r.json",
    )
    assert r.exit_code == 0, r.output + r.stderr
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["n_control"] == 54
    assert rep["image"]["targets"]["automatic"] == 50
    assert rep["rmse_control_m"] < 0.0005


@pytest.mark.parametrize(
    "args,needle",
    [
        (("--points", "{root}/coded.csv", "--coords", "{root}/coded.csv", "--auto-targets", "DICT_4X4_50"), "--points"),
        (("--coords", "{root}/coded.csv"), "--seed"),
        (("--seed", "{root}/seed.csv"), "--coords"),
        (("--coords", "{root}/coded.csv", "--auto-targets", "DICT_5X5_7"), "DICT_4X4_50"),
        (("--target-size", "0.1", "--points", "{root}/coded.csv"), "--coords"),
        (("--coords", "{root}/coded.csv", "--seed", "{root}/seed.csv", "--target-size", "-0.1"), "positive length"),
        (("--coords", "{root}/coded.csv", "--seed", "{root}/seed.csv", "--target-size", "nan"), "positive length"),
    ],
)
def test_solve_target_options_one_line_errors(site, tmp_path, args, needle):
    args = [a.format(root=site) for a in args]
    r = invoke(cli, "solve", "--image", site / "coded.png", *args)
    assert r.exit_code == 2, r.output + r.stderr
    err = r.stderr.strip()
    assert err.startswith("rectify: error:") and "\n" not in err and needle in err, err


def _project(site, photos: str) -> str:
    text = (
        '[project]\nname = "Targets"\ngsd = 0.01\n\n[[camera]]\nid = "coded"\nfile = "coded.yml"\n\n'
        '[[camera]]\nid = "board"\nfile = "board.yml"\n\n' + photos
    )
    path = os.path.join(site, "project.toml")
    with open(path, "w") as fh:
        fh.write(text)
    return path


CODED = (
    '[[facade]]\nid = "coded"\n\n[[facade.photo]]\nimage = "coded.png"\ncamera = "coded"\n'
    'coords = "coded.csv"\ntargets = "aruco:DICT_4X4_50"\n\n'
)
BOARD = (
    '[[facade]]\nid = "board"\ngsd = 0.0005\n\n[[facade.photo]]\nimage = "board.jpg"\ncamera = "board"\n'
    'coords = "board.csv"\nseed = "seed.csv"\n\n'
)


def test_batch_measures_targets_and_reports_them(site, tmp_path):
    path = _project(site, CODED + BOARD)
    r = invoke(cli, "batch", path, "-o", tmp_path / "out")
    assert r.exit_code == 0, r.output + r.stderr
    rep = json.loads((tmp_path / "out" / "project.report.json").read_text())
    rows = {row["id"]: row for row in rep["facades"]}
    assert rows["coded"]["status"] == "ok" and rows["board"]["status"] == "ok"
    assert rows["coded"]["targets_auto"] == 12 and rows["board"]["targets_auto"] == 50
    assert "Auto targets" in (tmp_path / "out" / "project.report.html").read_text()


@pytest.mark.parametrize(
    "photo,needle",
    [
        ('image = "coded.png"\npoints = "coded.csv"\ncoords = "coded.csv"\ntargets = "DICT_4X4_50"\n', "points"),
        ('image = "coded.png"\ncoords = "coded.csv"\n', "seed"),
        ('image = "coded.png"\ncoords = "coded.csv"\ntargets = "aruco:DICT_1X1_1"\n', "DICT_4X4_50"),
        ('image = "coded.png"\ntargets = "aruco:DICT_4X4_50"\n', "coords"),
        ('image = "coded.png"\npoints = "coded.csv"\ntarget_size = 0.1\n', "coords"),
        ('image = "coded.png"\ncoords = "coded.csv"\nseed = "seed.csv"\ntarget_size = -0.1\n', "positive"),
    ],
)
def test_project_photo_target_keys_validated(site, photo, needle):
    path = _project(site, '[[facade]]\nid = "f"\n\n[[facade.photo]]\n' + photo)
    with pytest.raises(SettingsError, match=needle):
        load_project(path)


@pytest.fixture(scope="module")
def glazed(tmp_path_factory):
    """Ring targets on glass and frames (rectify.synthetic.glazing): photo, camera,
    coordinates and the four corner seeds."""
    root = tmp_path_factory.mktemp("glazed")
    sc = glazed_scene(seed=4, radius_m=0.12)
    cv2.imwrite(str(root / "photo.png"), sc.image)
    write_camera(sc.shot.camera, root / "camera.yml", "opencv-yaml")
    (root / "coords.csv").write_text(
        "id,X,Y,role\n"
        + "".join(
            f"{i},{x!r},{y!r},{'check' if k % 3 == 1 else 'control'}\n"
            for k, (i, (x, y)) in enumerate(zip(sc.ids, sc.XY.tolist()))
        )
    )
    (root / "seeds.csv").write_text(
        "id,x_px,y_px\n"
        + "".join(
            f"{i},{u!r},{v!r}\n" for i, (u, v) in zip(sc.ids, sc.uv.tolist()) if i in ("R01", "R06", "R19", "R24")
        )
    )
    return root, sc


def test_solve_measures_ring_targets_of_the_given_size(glazed, tmp_path):
    """--target-size reaches the measurement in `rectify solve`; the report lists every target
    with its sigma and why the hidden ones were not found."""
    root, sc = glazed
    args = ["solve", "--image", root / "photo.png", "--coords", root / "coords.csv", "--seed", root / "seeds.csv"]
    r = invoke(cli, *args, "--camera", root / "camera.yml", "--target-size", "0.12", "--json", tmp_path / "r.json")
    assert r.exit_code == 0, r.output + r.stderr
    targets = json.loads((tmp_path / "r.json").read_text())["image"]["targets"]
    rows = {t["id"]: t for t in targets["records"]}
    assert targets["targets"] is None  # the coded dictionary: none here
    assert targets["automatic"] == len(sc.visible()) - 4
    assert all(rows[i]["status"] == "found" and 0 < rows[i]["sigma_px"] < 0.1 for i in sc.visible())
    assert [rows[i]["reason"] for i in ("H1", "H2", "H3")] == ["occluded or missing", "low contrast", "out of frame"]


def test_project_photo_target_size_is_read(site):
    path = _project(
        site,
        '[[facade]]\nid = "b"\n\n[[facade.photo]]\nimage = "board.jpg"\ncoords = "board.csv"\nseed = "seed.csv"\n'
        "target_size = 0.0125\n",
    )
    (photo,) = load_project(path).facades[0].photos
    assert photo.target_size == 0.0125
