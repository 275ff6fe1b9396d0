"""Camera calibration from photos of a chessboard: the Brown model rectify uses.

Pipeline (:func:`calibrate_chessboard`):

1. Read every photo in its raw sensor frame (:func:`rectify.formats.photo.read_photo`; the EXIF
   orientation is *not* applied, because the calibration belongs to the sensor).
2. Find the board's inner corners (:func:`find_corners`): ``cv2.findChessboardCorners``
   (``findChessboardCornersSB`` when it fails), on a reduced copy of a large photo, then
   ``cv2.cornerSubPix`` on the full photo.
3. ``cv2.calibrateCameraExtended`` with k1, k2, p1, p2, k3 (OpenCV's 5-term model,
   which is :class:`~rectify.camera.BrownCamera` without k4 and skew).
4. Per-view RMS reprojection error; the worst view is dropped while its RMS exceeds
   ``outlier_factor`` x the median (and :data:`OUTLIER_FLOOR_PX`), then recalibrated.
5. k3 (``fix_k3="auto"``): kept only when it is significant (|k3| > 2 sigma). With few
   views k3 is strongly correlated with k2 and not determined; a free k3 then fits the
   noise and extrapolates wildly beyond the corners' radius (measured on the shipped
   views: k3 = 0.14 +- 0.20, and fixing it changes the held-out check RMSE by < 1 %).
6. Coverage of the frame: a grid of :data:`COVERAGE_COLUMNS` x rows cells, the share of
   cells holding at least one corner of a used view; a warning below ``min_coverage``.

Corner refinement window (``window=None``: automatic). ``cornerSubPix`` solves for the
point where the image gradients in a (2h+1)^2 window are orthogonal to the rays from it;
the window must be large enough to average JPEG noise and blur, and must not reach the
neighbouring corners (which pull the estimate). Automatic: h = floor(0.25 x the smallest
corner spacing of the view), between 2 and 8. Measured on the shipped left01..07 views
(640x480, squares 22-37 px), calibrating on 6 and checking the 7th: a fixed 5x5 window
gives 0.38 mm check RMSE and 0.38 px reprojection RMS, 11x11 0.23 mm / 0.19 px, the
automatic window (11x11 .. 17x17 here) 0.22 mm / 0.18 px; 0.45 x spacing breaks (0.27 px).

Pixel convention: OpenCV, centre of the top-left pixel = (0, 0), the raw sensor frame.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import cv2
import numpy as np

from rectify.calibration.core import (
    SUBPIX_CRITERIA,
    WINDOW_FRACTION,
    WINDOW_HALF_MAX,
    WINDOW_HALF_MIN,
    CalibrationResult,
    calibrate_from_corners,
    calibration_photos,
    check_board,
    check_photos_and_window,
    parse_grid_size,
)

#: Views with a larger side are searched for the board on a copy reduced to this size
#: (findChessboardCorners slows down with the square of the size); corners are refined
#: on the full photo.
DETECT_MAX_SIDE = 1600


# ---------------------------------------------------------------------------- corners
def _min_spacing(corners: np.ndarray, board: tuple[int, int]) -> float:
    grid = corners.reshape(board[1], board[0], 2)
    along = np.hypot(*np.diff(grid, axis=1).reshape(-1, 2).T)
    across = np.hypot(*np.diff(grid, axis=0).reshape(-1, 2).T)
    return float(min(along.min(), across.min()))


def auto_window(corners: np.ndarray, board: tuple[int, int]) -> int:
    """cornerSubPix half-window for a view: 0.25 x its smallest corner spacing, in 2..8."""
    half = int(math.floor(WINDOW_FRACTION * _min_spacing(corners, board)))
    return int(np.clip(half, WINDOW_HALF_MIN, WINDOW_HALF_MAX))


def find_corners(
    gray: np.ndarray, board: tuple[int, int], window: int | None = None
) -> tuple[np.ndarray | None, int | None]:
    """Inner chessboard corners of one grey 8-bit image.

    gray : (H, W) uint8; board : (columns, rows) of inner corners
    window : cornerSubPix window side in pixels (odd, >= 3), or None for :func:`auto_window`
    returns : ((cols x rows, 2) float64 pixels, window side used) or (None, None) when no
        board is found.
    """
    h, w = gray.shape[:2]
    s = min(1.0, DETECT_MAX_SIDE / max(h, w))
    small = gray if s == 1.0 else cv2.resize(gray, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
    ok, c = cv2.findChessboardCorners(small, board, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:  # the sector-based detector copes better with blur and glare
        ok, c = cv2.findChessboardCornersSB(small, board, flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok or c is None:
        return None, None
    c = np.asarray(c, np.float64).reshape(-1, 2)
    if s != 1.0:  # pixel-centre aware scaling back to the full photo
        c = (c + 0.5) * np.array([w / small.shape[1], h / small.shape[0]]) - 0.5
    half = auto_window(c, board) if window is None else (int(window) - 1) // 2
    refined = cv2.cornerSubPix(gray, c.astype(np.float32).reshape(-1, 1, 2), (half, half), (-1, -1), SUBPIX_CRITERIA)
    return np.asarray(refined, np.float64).reshape(-1, 2), 2 * half + 1


# ---------------------------------------------------------------------------- calibration
def calibrate_chessboard(
    paths: Sequence[str | os.PathLike],
    board: tuple[int, int] = (9, 6),
    square_m: float = 0.025,
    *,
    window: int | None = None,
    fix_k3: bool | str = "auto",
    outlier_factor: float = 3.0,
    min_views: int = 3,
    min_coverage: float = 0.6,
    name: str | None = None,
    progress=None,
) -> CalibrationResult:
    """Calibrate a camera from photos of a flat chessboard.

    paths : photos (all of one camera and size; raw sensor frame is used)
    board : (columns, rows) of *inner* corners, e.g. (9, 6) for a board of 10 x 7 squares
    square_m : side of one square, metres (only scales the board; intrinsics do not depend on it)
    window : cornerSubPix window side in pixels (odd), None for automatic (module docstring)
    fix_k3, outlier_factor, min_views, min_coverage, name : see :func:`calibrate_from_corners`
    progress : optional callable(done, total) called after each photo
    Raises InputFileError / ImageError (a photo missing, unreadable, of another size),
    SettingsError (board, square, window) and CameraError (too few boards found).
    """
    board, square_m = check_board(board, square_m)
    paths = check_photos_and_window(paths, window, "chessboard")
    corners, windows = [], []
    for gray, size in calibration_photos(paths, progress):  # noqa: B007 (the last size is used below)
        c, win = find_corners(gray, board, window)
        corners.append(c)
        windows.append(win)
    return calibrate_from_corners(
        corners,
        size,
        board,
        square_m,
        paths=paths,
        windows=windows,
        fix_k3=fix_k3,
        outlier_factor=outlier_factor,
        min_views=min_views,
        min_coverage=min_coverage,
        name=name,
    )


def parse_board(text: str) -> tuple[int, int]:
    """``"9x6"`` -> (9, 6) inner corners (columns x rows); SettingsError otherwise."""
    return check_board(parse_grid_size(text, "--board", "the inner corners as COLUMNSxROWS, e.g. 9x6"), 1.0)[0]
