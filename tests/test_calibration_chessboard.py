"""Chessboard calibration: the shipped left01..07 views against OpenCV's 13-view reference,
held-out views rectified with rectify.solution, a synthetic camera with known truth, and bad input."""

from __future__ import annotations

import glob
import os

import cv2
import numpy as np
import pytest

from rectify.calibration.chessboard import calibrate_chessboard, parse_board
from rectify.calibration.core import (
    CalibrationResult,
    board_points,
    calibrate_from_corners,
    coverage_grid,
    coverage_image,
    write_coverage_png,
)
from rectify.camera import BrownCamera
from rectify.errors import CameraError, ImageError, InputFileError, RectifyError, SettingsError
from rectify.formats.camera_files import read_camera, write_camera
from rectify.points import PointSet
from rectify.solution import solve

DATA = os.path.join(os.path.dirname(__file__), "data")
VIEWS = sorted(glob.glob(os.path.join(DATA, "left0*.jpg")))
BOARD, SQUARE = (9, 6), 0.025
OUTER = (0, 8, 45, 53)  # the board's four outer corners in OpenCV's row-by-row order


@pytest.fixture(scope="module")
def result() -> CalibrationResult:
    return calibrate_chessboard(VIEWS, BOARD, SQUARE)


@pytest.fixture(scope="module")
def reference() -> BrownCamera:
    return read_camera(os.path.join(DATA, "left_intrinsics.yml"))


def radial_px(cam: BrownCamera, r: np.ndarray) -> np.ndarray:
    """Radial displacement in pixels at normalised undistorted radius r."""
    s = r * r
    return cam.fx * r * s * (cam.k1 + s * (cam.k2 + s * cam.k3))


def check_rmse(camera: BrownCamera | None, corners: np.ndarray) -> float:
    """Rectify one view from its 4 outer corners; RMSE (m) of the other 50 corners."""
    roles = ["control" if k in OUTER else "check" for k in range(len(corners))]
    ps = PointSet.from_arrays(corners, board_points(BOARD, SQUARE)[:, :2].astype(float), roles=roles)
    sol = solve(ps, camera, (640, 480))
    return float(np.sqrt((sol.check_residuals**2).sum(axis=1).mean()))


def test_all_views_used_and_rms_low(result):
    assert len(result.used) == 7 and result.dropped == ()
    assert all(v.found and len(v.corners) == 54 for v in result.per_view)
    assert result.rms_px < 0.6  # the 13-view reference: 0.39 px
    assert all(v.rms_px < 0.4 for v in result.per_view)
    assert result.camera.width == 640 and result.camera.height == 480
    assert set(result.std) == {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"}
    text = result.summary()
    for v in VIEWS:
        assert os.path.basename(v) in text
    assert "overall RMS" in text and "fx" in text


def test_matches_reference(result, reference):
    cam, ref = result.camera, reference
    assert cam.fx == pytest.approx(ref.fx, rel=0.02)
    assert cam.fy == pytest.approx(ref.fy, rel=0.02)
    assert abs(cam.cx - ref.cx) < 5 and abs(cam.cy - ref.cy) < 5
    assert cam.k1 == pytest.approx(ref.k1, abs=0.05)
    # k2 and k3 trade off against each other; the radial curve they make is what matters:
    # it agrees within a pixel out to the largest radius any corner was seen at.
    corners = np.vstack([v.corners for v in result.used])
    r_max = np.hypot((corners[:, 0] - cam.cx) / cam.fx, (corners[:, 1] - cam.cy) / cam.fy).max()
    r = np.linspace(0.0, r_max, 60)
    assert np.abs(radial_px(cam, r) - radial_px(ref, r)).max() < 1.0
    assert abs(radial_px(ref, r[-1:])[0]) > 15  # ... where the lens displaces by 20 px


def test_k3_decided_by_significance(result):
    assert result.fixed_k3 and result.camera.k3 == 0.0
    assert any("k3" in n and "not significant" in n for n in result.notes)
    free = calibrate_from_corners([v.corners for v in result.per_view], (640, 480), BOARD, SQUARE, fix_k3=False)
    assert free.camera.k3 != 0.0 and not free.fixed_k3
    assert abs(free.camera.k3) < 2 * free.std["k3"]  # indeed not significant


def test_held_out_views_as_good_as_reference(result, reference):
    """Leave one view out: calibrate on 6, rectify the 7th from its 4 outer corners and
    measure the other 50 corners; compare with the reference calibration on the same corners."""
    corners = [v.corners for v in result.per_view]
    ours, ref, none = [], [], []
    for k in range(len(corners)):
        rest = [c for i, c in enumerate(corners) if i != k]
        cam = calibrate_from_corners(rest, (640, 480), BOARD, SQUARE).camera
        ours.append(check_rmse(cam, corners[k]))
        ref.append(check_rmse(reference, corners[k]))
        none.append(check_rmse(None, corners[k]))
    ours, ref, none = map(np.array, (ours, ref, none))
    assert ours.mean() <= 1.5 * ref.mean(), (ours, ref)
    assert (ours <= 1.5 * ref + 5e-5).all(), (ours, ref)
    assert 1e-4 < ours.mean() < 3.5e-4  # about 0.2 mm on a 200 x 125 mm board
    assert none.mean() > 4 * ours.mean()  # without the calibration: ~1.8 mm


def test_auto_window_beats_5x5(result):
    small = calibrate_chessboard(VIEWS, BOARD, SQUARE, window=5)
    assert all(v.window == 5 for v in small.per_view)
    assert all(v.window >= 11 for v in result.per_view)
    assert result.rms_px < 0.75 * small.rms_px


def test_written_files_read_back_and_work(result, tmp_path):
    cam = result.camera
    for name, fmt in (("c.yml", "opencv-yaml"), ("c.json", "json"), ("c.xml", "metashape-xml")):
        write_camera(cam, tmp_path / name, fmt)
        back = read_camera(tmp_path / name)
        for key in ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"):
            assert getattr(back, key) == pytest.approx(getattr(cam, key), rel=1e-9, abs=1e-12), (name, key)
        assert (back.width, back.height) == (640, 480)
    yml = read_camera(tmp_path / "c.yml")
    assert check_rmse(yml, result.per_view[0].corners) < 4e-4


def test_view_without_board_is_dropped_and_reported(tmp_path, result):
    blank = tmp_path / "wall.png"
    cv2.imwrite(str(blank), np.tile(np.linspace(60, 200, 640, dtype=np.uint8), (480, 1)))  # a plain wall
    res = calibrate_chessboard(VIEWS[:4] + [str(blank)] + VIEWS[4:], BOARD, SQUARE)
    assert len(res.used) == 7 and len(res.dropped) == 1
    d = res.dropped[0]
    assert d.path == str(blank) and not d.found and "no 9x6 board" in d.reason
    assert any("wall.png" in w for w in res.warnings)
    assert "wall.png" in res.summary() and "dropped" in res.summary()
    assert res.camera.fx == pytest.approx(result.camera.fx, rel=1e-9)


def test_outlier_view_is_dropped(result):
    corners = [v.corners.copy() for v in result.per_view]
    rng = np.random.default_rng(3)
    corners[2] += rng.normal(0.0, 2.0, corners[2].shape)  # a blurred / moved view
    res = calibrate_from_corners(corners, (640, 480), BOARD, SQUARE, paths=VIEWS)
    assert [v.name for v in res.dropped] == ["left03.jpg"]
    assert "outlier" in res.dropped[0].reason and res.dropped[0].rms_px > 1.0
    assert res.rms_px < 0.3
    assert res.camera.fx == pytest.approx(result.camera.fx, rel=0.01)


def synthetic_views(
    cam: BrownCamera, n: int = 12, noise: float = 0.1, seed: int = 0, spread: float = 1.0, depth=(0.35, 0.55)
):
    """Board corners projected through ``cam`` at n random tilted poses (truth known)."""
    rng = np.random.default_rng(seed)
    obj = board_points(BOARD, SQUARE).astype(np.float64)
    obj -= obj.mean(axis=0)
    views = []
    while len(views) < n:
        rvec = rng.uniform(-0.6, 0.6, 3) * np.array([1, 1, 0.5])
        tvec = np.array([rng.uniform(-0.12, 0.12) * spread, rng.uniform(-0.08, 0.08) * spread, rng.uniform(*depth)])
        uv = cv2.projectPoints(obj, rvec, tvec, cam.K, cam.dist_opencv)[0].reshape(-1, 2)
        if (uv.min(axis=0) > 5).all() and (uv.max(axis=0) < [cam.width - 5, cam.height - 5]).all():
            views.append(uv + rng.normal(0.0, noise, uv.shape))
    return views


def test_recovers_a_synthetic_camera():
    truth = BrownCamera(640, 480, 600.0, 602.0, 330.0, 245.0, k1=-0.25, k2=0.08, p1=1e-3, p2=-5e-4)
    res = calibrate_from_corners(synthetic_views(truth), (640, 480), BOARD, SQUARE)
    cam = res.camera
    assert res.rms_px == pytest.approx(0.1 * np.sqrt(2) * np.sqrt(1 - 16 / (2 * 54 * 12)), rel=0.2)
    assert cam.fx == pytest.approx(truth.fx, rel=0.005) and cam.fy == pytest.approx(truth.fy, rel=0.005)
    assert abs(cam.cx - truth.cx) < 1.5 and abs(cam.cy - truth.cy) < 1.5
    assert cam.k1 == pytest.approx(truth.k1, abs=0.01) and cam.k2 == pytest.approx(truth.k2, abs=0.03)
    # the stated standard deviations are honest: the errors are within 4 sigma
    for key in ("fx", "fy", "cx", "cy", "k1"):
        assert abs(getattr(cam, key) - getattr(truth, key)) < 4 * res.std[key] + 1e-12, key


def test_poor_coverage_warns_and_is_drawn(tmp_path):
    truth = BrownCamera(640, 480, 900.0, 900.0, 320.0, 240.0, k1=-0.1)
    res = calibrate_from_corners(synthetic_views(truth, n=8, spread=0.0, depth=(0.8, 0.9)), (640, 480), BOARD, SQUARE)
    assert res.coverage < 0.6
    assert any("cover only" in w for w in res.warnings)
    img = coverage_image(res)
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    corner_cell = img[5:50, 5:60].reshape(-1, 3).mean(axis=0)  # uncovered top-left cell: tinted red
    assert corner_cell[2] > corner_cell[1] + 20
    out = write_coverage_png(res, tmp_path / "cov.png")
    assert cv2.imread(out).shape == (480, 640, 3)


def test_coverage_grid():
    cells = coverage_grid(np.array([[0.0, 0.0], [639.0, 479.0], [320.0, 240.0]]), (640, 480))
    assert cells.shape == (6, 8) and cells.sum() == 3
    assert cells[0, 0] and cells[-1, -1] and cells[3, 4]


def test_shipped_views_coverage(result):
    assert 0.5 < result.coverage < 0.9  # the boards never reach the left edge of the frame
    assert result.coverage_cells[:, 0].sum() == 0


def test_bad_input(tmp_path):
    with pytest.raises(InputFileError, match="no calibration photos"):
        calibrate_chessboard([])
    broken = tmp_path / "broken.jpg"
    broken.write_bytes(b"not an image")
    with pytest.raises(RectifyError, match="broken.jpg"):
        calibrate_chessboard([VIEWS[0], str(broken)])
    with pytest.raises(InputFileError, match="nothere.jpg"):
        calibrate_chessboard([str(tmp_path / "nothere.jpg")])
    with pytest.raises(SettingsError, match="at least 3x3"):
        calibrate_chessboard(VIEWS, (2, 6))
    with pytest.raises(SettingsError, match="square"):
        calibrate_chessboard(VIEWS, BOARD, 0.0)
    with pytest.raises(SettingsError, match="odd"):
        calibrate_chessboard(VIEWS, BOARD, SQUARE, window=4)
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((240, 320), np.uint8))
    with pytest.raises(ImageError, match="320x240"):
        calibrate_chessboard([VIEWS[0], str(small)])
    # the wrong board: found nowhere
    with pytest.raises(CameraError, match="found in 0 of 1"):
        calibrate_chessboard(VIEWS[:1], (7, 5))


def test_parse_board():
    assert parse_board("9x6") == (9, 6) and parse_board("9X6") == (9, 6)
    for bad in ("9by6", "9", "2x6", "x"):
        with pytest.raises(SettingsError):
            parse_board(bad)


def test_large_photo_is_searched_reduced_and_refined_in_full():
    from rectify.calibration.chessboard import find_corners

    g = cv2.imread(VIEWS[0], cv2.IMREAD_GRAYSCALE)
    c, win = find_corners(g, BOARD)
    big = cv2.resize(g, (1920, 1440), interpolation=cv2.INTER_CUBIC)  # above DETECT_MAX_SIDE
    cb, win_b = find_corners(big, BOARD)
    assert cb.shape == (54, 2) and win_b > win
    back = (cb + 0.5) / 3.0 - 0.5
    assert np.abs(back - c).max() < 0.5
