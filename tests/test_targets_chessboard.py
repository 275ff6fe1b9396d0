"""Real photos: the chessboard corners of the OpenCV sample views (tests/data/left0*.jpg,
9x6 inner corners, 25 mm squares; provenance in tests/data/PROVENANCE.md) measured as
uncoded quadrant targets from four hand-like seeds, against OpenCV's
findChessboardCorners + cornerSubPix.

cornerSubPix runs with an 11 x 11 window (winSize 5): its 5 x 5 window is noisier on these
JPEG views. Independent evidence: a plane fitted through the 54 undistorted corners leaves
0.39 px RMS with the 5 x 5 window, 0.20 px with 11 x 11 and about 0.18 px with ours.
"""

from __future__ import annotations

import glob
import os

import cv2
import numpy as np
import pytest

from rectify.formats.camera_files import read_camera
from rectify.targets.measure import TargetSettings, measure_targets
from rectify.targets.records import FOUND, TargetCoord

DATA = os.path.join(os.path.dirname(__file__), "data")
VIEWS = sorted(glob.glob(os.path.join(DATA, "left0*.jpg")))
CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
COORDS = [TargetCoord(f"C{j}{i}", i * 0.025, (5 - j) * 0.025) for j in range(6) for i in range(9)]


def _opencv_corners(img: np.ndarray, win: int) -> np.ndarray:
    ok, c = cv2.findChessboardCorners(img, (9, 6))
    assert ok
    return cv2.cornerSubPix(img, c.reshape(-1, 1, 2).copy(), (win, win), (-1, -1), CRITERIA).reshape(-1, 2)


def _plane_rms(camera, uv: np.ndarray) -> float:
    obj = np.array([(c.X, c.Y) for c in COORDS])
    uu = camera.undistort(uv)
    H, _ = cv2.findHomography(obj, uu, 0)
    return float(
        np.sqrt(np.mean(np.sum((cv2.perspectiveTransform(obj.reshape(-1, 1, 2), H).reshape(-1, 2) - uu) ** 2, axis=1)))
    )


@pytest.fixture(scope="module")
def camera():
    return read_camera(os.path.join(DATA, "left_intrinsics.yml"), image_size=(640, 480))


@pytest.mark.parametrize("path", VIEWS, ids=os.path.basename)
def test_all_54_corners_found_from_four_seeds(path, camera):
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    ref = _opencv_corners(img, 5)
    rng = np.random.default_rng(len(path))
    seeds = [(COORDS[k].id, *(ref[k] + rng.normal(0.0, 0.4, 2)), None) for k in (0, 8, 45, 53)]
    res = measure_targets(img, COORDS, camera, seeds=seeds, settings=TargetSettings(kind="quadrant"))
    assert res.counts["found"] == 54, [r.row() for r in res.missing()]
    uv = np.array([(r.u, r.v) for r in res.records])
    assert all(r.status == FOUND for r in res.records)
    rms = float(np.sqrt(np.mean(np.sum((uv - ref) ** 2, axis=1))))
    assert rms <= 0.1, rms
    assert _plane_rms(camera, uv) <= _plane_rms(camera, ref) + 0.01


def test_auto_kind_takes_the_chessboard_for_quadrants(camera):
    img = cv2.imread(VIEWS[0], cv2.IMREAD_GRAYSCALE)
    ref = _opencv_corners(img, 5)
    seeds = [(COORDS[k].id, *ref[k], None) for k in (0, 8, 45, 53)]
    res = measure_targets(img, COORDS, camera, seeds=seeds)
    assert res.counts["found"] == 54
    assert {r.kind for r in res.records} == {"quadrant"}
