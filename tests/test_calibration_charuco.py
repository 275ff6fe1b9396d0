"""ChArUco calibration: a board texture photographed through a known distorted camera
(rectify.synthetic's renderer), recovered by calibrate_charuco and `rectify calibrate
--charuco`; views without a board dropped and reported; bad options as clear errors."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from affine import Affine
from helpers import invoke

from rectify.calibration.charuco import (
    calibrate_charuco,
    dictionary_names,
    find_charuco_corners,
    get_dictionary,
    make_board,
    parse_charuco,
)
from rectify.cli import cli
from rectify.errors import CameraError, InputFileError, RectifyError, SettingsError
from rectify.formats.camera_files import read_camera
from rectify.synthetic import FacadeTexture, SyntheticShot, make_camera

BOARD, SQUARE, MARKER = (9, 7), 0.04, 0.03  # squares; 8x6 = 48 inner corners, 31 markers
PPM, MARGIN = 1500.0, 0.02  # texture pixels per metre, white margin (m)
TRUTH = make_camera(
    640, 480, 560.0, cx=322.0, cy=236.5, distortion={"k1": -0.25, "k2": 0.08, "p1": 5e-4, "p2": -3e-4, "k3": 0.0}
)
# (camera centre, target on the board) in facade metres: the board (0.36 x 0.28 m) tilted
# 20-45 degrees in different directions, at different places in the frame, two views cut
# by the frame edge (partial boards are what ChArUco is for)
POSES = [
    ((0.18, 0.14, 0.55), (0.18, 0.14)),
    ((-0.05, 0.14, 0.45), (0.10, 0.14)),
    ((0.42, 0.10, 0.45), (0.26, 0.14)),
    ((0.18, -0.10, 0.45), (0.18, 0.22)),
    ((0.18, 0.40, 0.45), (0.18, 0.06)),
    ((0.0, 0.0, 0.40), (0.12, 0.08)),
    ((0.40, 0.30, 0.40), (0.26, 0.22)),
    ((0.35, -0.05, 0.42), (0.22, 0.20)),
]


def board_texture(board=BOARD, square=SQUARE, marker=MARKER) -> FacadeTexture:
    """The printed board as a facade texture. Board metres (x right, y down from the outer
    top-left corner, OpenCV's ChArUco frame) map to facade metres (x, height - y)."""
    cb = make_board(board, square, marker)
    w_m, h_m = board[0] * square, board[1] * square
    img = cb.generateImage((round(w_m * PPM), round(h_m * PPM)), marginSize=0, borderBits=1)
    m = round(MARGIN * PPM)
    img = cv2.copyMakeBorder(img, m, m, m, m, cv2.BORDER_CONSTANT, value=255)
    return FacadeTexture(
        image=cv2.cvtColor(img, cv2.COLOR_GRAY2BGR),
        targets={},
        width_m=w_m,
        height_m=h_m,
        transform=Affine.translation(-MARGIN, h_m + MARGIN) @ Affine.scale(1 / PPM, -1 / PPM),
        px_per_m=PPM,
    )


@pytest.fixture(scope="module")
def views(tmp_path_factory) -> list[str]:
    folder = tmp_path_factory.mktemp("charuco")
    tex = board_texture()
    paths = []
    for k, (C, T) in enumerate(POSES):
        shot = SyntheticShot.look_at(
            TRUTH, C, T, roll_deg=10 * k - 30, sky_bgr=(90, 90, 90), ground_bgr=(110, 110, 110)
        )
        path = folder / f"board{k}.png"
        cv2.imwrite(str(path), shot.render(tex, supersample=2))
        paths.append(str(path))
    return paths


@pytest.fixture(scope="module")
def wall(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("wall") / "wall.png"
    rng = np.random.default_rng(8)
    cv2.imwrite(str(path), cv2.GaussianBlur(rng.integers(60, 200, (480, 640), dtype=np.uint8), (0, 0), 3))
    return str(path)


@pytest.fixture(scope="module")
def result(views, wall):
    return calibrate_charuco(views[:4] + [wall] + views[4:], BOARD, SQUARE, MARKER, "DICT_5X5_100")


def test_recovers_the_camera(result):
    cam = result.camera
    assert (cam.width, cam.height) == (640, 480)
    assert cam.fx == pytest.approx(TRUTH.fx, rel=0.01) and cam.fy == pytest.approx(TRUTH.fy, rel=0.01)
    assert abs(cam.cx - TRUTH.cx) < 2 and abs(cam.cy - TRUTH.cy) < 2
    assert cam.k1 == pytest.approx(TRUTH.k1, abs=0.01)
    assert cam.k2 == pytest.approx(TRUTH.k2, abs=0.03)
    assert result.rms_px < 0.2  # measured 0.05 px
    assert all(v.rms_px < 0.3 for v in result.used)
    # the lens displacement agrees within 0.3 px over the field the corners covered
    pts = np.vstack([v.corners for v in result.used])
    assert np.abs(cam.undistort(pts) - TRUTH.undistort(pts)).max() < 0.3


def test_views_partial_and_dropped(result, wall):
    assert result.kind == "charuco" and result.board == BOARD and result.square_m == SQUARE
    assert len(result.per_view) == 9 and len(result.used) == 8
    n = [len(v.corners) for v in result.used]
    assert max(n) == 48 and min(n) < 48  # views cut by the frame edge still used
    assert all(v.window is not None and v.window <= 11 for v in result.used)  # inside the white gap
    (dropped,) = result.dropped
    assert dropped.path == wall and not dropped.found and dropped.reason == "no ChArUco board found"
    assert any("wall.png" in w for w in result.warnings)
    text = result.summary()
    assert "wall.png" in text and "dropped: no ChArUco board found" in text and "ChArUco board 9x7" in text
    rep = result.to_dict()
    assert rep["kind"] == "charuco" and len(rep["views"]) == 9
    json.dumps(rep)


def test_corner_ids_give_object_points(views):
    cb = make_board(BOARD, SQUARE, MARKER)
    gray = cv2.imread(views[0], cv2.IMREAD_GRAYSCALE)
    c, obj, win, why = find_charuco_corners(gray, cb)
    assert why == "" and c.shape == (48, 2) and obj.shape == (48, 3) and win % 2 == 1
    assert np.allclose(obj[:, 2], 0) and obj[:, :2].min() == pytest.approx(SQUARE)
    # the truth camera maps the object points to the detected corners (board y down -> facade up)
    C, T = POSES[0]
    shot = SyntheticShot.look_at(TRUTH, C, T, roll_deg=-30)
    XY = np.column_stack([obj[:, 0], BOARD[1] * SQUARE - obj[:, 1]])
    assert np.abs(shot.project(XY)[0] - c).max() < 0.25
    c2, obj2, _, why2 = find_charuco_corners(gray, cb, min_corners=49)
    assert c2 is None and obj2 is None and "only 48" in why2


def test_cli_writes_yaml(views, wall, tmp_path):
    yml, rep = tmp_path / "camera.yml", tmp_path / "calibration.json"
    r = invoke(
        cli,
        "calibrate",
        *views,
        wall,
        "--charuco",
        "9x7",
        "--square",
        "0.04",
        "--marker",
        "0.03",
        "--dictionary",
        "DICT_5X5_100",
        "-o",
        yml,
        "--report",
        rep,
        "--coverage",
        tmp_path / "cov.png",
    )
    assert r.exit_code == 0, r.output + r.stderr
    assert "ChArUco board 9x7" in r.stdout and "dropped: no ChArUco board found" in r.stdout
    assert "wall.png" in r.stderr
    cam = read_camera(yml)
    assert cam.fx == pytest.approx(TRUTH.fx, rel=0.01) and cam.k1 == pytest.approx(TRUTH.k1, abs=0.01)
    assert json.loads(rep.read_text())["kind"] == "charuco"
    assert cv2.imread(str(tmp_path / "cov.png")).shape == (480, 640, 3)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--charuco", "9x7", "--marker", "0.03", "--dictionary", "DICT_9X9_7"], "DICT_5X5_100"),
        (["--charuco", "9x7", "--marker", "0.04"], "smaller than the square"),
        (["--charuco", "9x7", "--marker", "0.05"], "smaller than the square"),
        (["--charuco", "9x7"], "--marker"),
        (["--charuco", "9x7", "--marker", "0.03", "--board", "9x6"], "exclude each other"),
        (["--marker", "0.03"], "--charuco"),
        (["--dictionary", "DICT_4X4_50"], "--charuco"),
        (["--charuco", "9by7", "--marker", "0.03"], "--charuco"),
        (["--charuco", "2x7", "--marker", "0.03"], "3x3"),
        (["--charuco", "11x11", "--marker", "0.03", "--dictionary", "DICT_4X4_50"], "only 50"),
    ],
)
def test_cli_errors_are_one_line(views, tmp_path, args, needle):
    r = invoke(cli, "calibrate", views[0], "--square", "0.04", *args, "-o", tmp_path / "c.yml")
    assert r.exit_code == 2, r.output
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err and needle in err, err
    assert not (tmp_path / "c.yml").exists()


def test_library_errors(views, wall):
    with pytest.raises(SettingsError, match="unknown.*DICT_4X4_50"):
        calibrate_charuco(views, BOARD, SQUARE, MARKER, dictionary="DICT_NOPE")
    with pytest.raises(SettingsError, match="smaller"):
        calibrate_charuco(views, BOARD, SQUARE, SQUARE)
    with pytest.raises(SettingsError, match="odd"):
        calibrate_charuco(views, BOARD, SQUARE, MARKER, window=6)
    with pytest.raises(SettingsError, match="min_corners"):
        calibrate_charuco(views, BOARD, SQUARE, MARKER, min_corners=3)
    with pytest.raises(InputFileError):
        calibrate_charuco([], BOARD, SQUARE, MARKER)
    # the wrong dictionary finds no markers: too few views, named
    with pytest.raises(CameraError, match=r"0 of 2 photos.*board0.png: no ChArUco board found"):
        calibrate_charuco(views[:2], BOARD, SQUARE, MARKER, dictionary="DICT_6X6_250")
    with pytest.raises(RectifyError, match="wall.png"):
        calibrate_charuco(views[:2] + [wall], BOARD, SQUARE, MARKER)


def test_names():
    assert "DICT_5X5_100" in dictionary_names() and "DICT_APRILTAG_36h11" in dictionary_names()
    assert get_dictionary("5x5_100").bytesList.shape[0] == 100
    assert parse_charuco("7X5") == (7, 5)
    with pytest.raises(SettingsError, match="3x3"):
        make_board((3, 2), SQUARE, MARKER)


def test_registered_in_rectify():
    if "calibrate" not in cli.commands:
        pytest.skip("rectify.cli does not register `calibrate` yet")
    r = invoke(cli, "calibrate", "--help")
    assert r.exit_code == 0 and "--charuco" in r.output and "--dictionary" in r.output
