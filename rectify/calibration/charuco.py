"""Camera calibration from photos of a ChArUco board (a chessboard with ArUco markers in
its white squares), sharing the chessboard path's calibration core.

Pipeline (:func:`calibrate_charuco`):

1. Read every photo in its raw sensor frame (as :func:`rectify.calibration.chessboard.calibrate_chessboard`).
2. ``cv2.aruco.CharucoDetector.detectBoard``: the markers, then the chessboard corners
   between them, each with its id -- a view may show only part of the board, so views
   near the frame edges and corners (where distortion is largest) are usable.
3. ``cv2.cornerSubPix`` on the corners found. The window of the chessboard path (a quarter
   of the corner spacing s) would reach the markers, whose edges pull the estimate; the
   automatic half-window is at most 0.8 x the white gap s (1 - marker/square) / 2 between a
   corner and the nearest marker (and 2..8). Measured on the synthetic views of
   tests/test_calibrate_charuco.py (s ~ 45 px, gap ~ 5.6 px, noise free): the detector's
   own refinement gives 0.084 px reprojection RMS, half-windows 2 / 3 / 4 0.06 / 0.05 /
   0.05 px, 5 0.13 px, 8 (the chessboard rule) 0.35 px with fx off by 0.2 % and k2 by 0.06.
4. A view is used when it has at least ``min_corners`` corners not all on one line; its
   object points are ``board.getChessboardCorners()[ids]`` (board metres, origin at the
   board's outer top-left corner, Y down, Z = 0).
5. :func:`rectify.calibration.core.calibrate_from_corners` with these per-view object points:
   the same outlier-view dropping, k3 policy, coverage and warnings as the chessboard.

``board`` is the number of *squares* (columns x rows), as ``cv2.aruco.CharucoBoard`` and
the board generators take it (a 7x5 board has 6x4 inner corners and 17 markers).
Boards printed by OpenCV before 4.6 with an even number of rows use another marker
layout: pass ``legacy=True``.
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
    check_photos_and_window,
    grid_size,
    parse_grid_size,
)
from rectify.errors import CameraError, SettingsError

#: Fewest ChArUco corners a view needs (fewer do not constrain a pose and the intrinsics well).
MIN_CORNERS = 6
DEFAULT_DICTIONARY = "DICT_5X5_100"
#: The automatic corner window stays within this share of the white gap between a corner
#: and the nearest marker edge (module docstring).
GAP_FRACTION = 0.8


def dictionary_names() -> list[str]:
    """The predefined ArUco dictionaries of this OpenCV build (``DICT_...`` names)."""
    return sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_") and isinstance(getattr(cv2.aruco, n), int))


def get_dictionary(name: str):
    """``"DICT_5X5_100"`` (case-insensitive, the ``DICT_`` prefix optional) -> cv2.aruco.Dictionary;
    SettingsError naming a few valid dictionaries otherwise."""
    key = str(name).strip().upper()
    key = key if key.startswith("DICT_") else "DICT_" + key
    names = dictionary_names()
    if key not in names:
        some = ", ".join(n for n in names if n.endswith(("_50", "_100", "36H11", "ORIGINAL")))
        raise SettingsError(
            f"ArUco dictionary {name!r} is unknown; use one of the predefined ones, e.g. {some} ({len(names)} in all)"
        )
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, key))


def make_board(
    board: tuple[int, int], square_m: float, marker_m: float, dictionary: str = DEFAULT_DICTIONARY, legacy: bool = False
):
    """A checked ``cv2.aruco.CharucoBoard``: board = (columns, rows) of squares (>= 3 each),
    0 < marker_m < square_m metres, a dictionary with enough markers."""
    cols, rows = grid_size(
        board,
        "ChArUco board",
        "the squares as (columns, rows), e.g. 7x5",
        "give the number of squares (at least 3x3), not the inner corners",
    )
    for label, val in (("square", square_m), ("marker", marker_m)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise SettingsError(
                f"{label} size {val!r}: give the side in metres, e.g. {'0.04' if label == 'square' else '0.03'}"
            )
    if not marker_m < square_m:
        raise SettingsError(
            f"marker size {marker_m:g} m must be smaller than the square size {square_m:g} m (the "
            "marker sits inside a white square)"
        )
    dic = get_dictionary(dictionary)
    need, have = (cols * rows) // 2, int(dic.bytesList.shape[0])
    if need > have:
        raise SettingsError(
            f"a {cols}x{rows} ChArUco board has {need} markers but {dictionary} only {have}: use "
            "the dictionary the board was printed with (e.g. DICT_5X5_100 or DICT_6X6_250)"
        )
    b = cv2.aruco.CharucoBoard((cols, rows), float(square_m), float(marker_m), dic)
    b.setLegacyPattern(bool(legacy))
    return b


def _auto_half(corners: np.ndarray, ids: np.ndarray, inner_cols: int, marker_ratio: float) -> int:
    """cornerSubPix half-window (module docstring): the chessboard rule, 0.25 x the smallest
    spacing s between grid neighbours, but inside the white gap between the corner and the
    markers, <= GAP_FRACTION x s (1 - marker/square) / 2; in 2..8."""
    pos = {int(i): c for i, c in zip(ids, corners)}
    gaps = [
        np.hypot(*(pos[i] - pos[j]))
        for i in pos
        for j in (i + 1, i + inner_cols)
        if j in pos and (j != i + 1 or (i + 1) % inner_cols)
    ]
    spacing = min(gaps) if gaps else 4 * WINDOW_HALF_MAX / WINDOW_FRACTION
    half = min(WINDOW_FRACTION * spacing, GAP_FRACTION * spacing * (1.0 - marker_ratio) / 2.0)
    return int(np.clip(math.floor(half), WINDOW_HALF_MIN, WINDOW_HALF_MAX))


def find_charuco_corners(
    gray: np.ndarray, board, window: int | None = None, min_corners: int = MIN_CORNERS, detector=None
):
    """ChArUco corners of one grey 8-bit image.

    board : cv2.aruco.CharucoBoard (:func:`make_board`); window : cornerSubPix side (odd) or None (auto)
    returns : (corners (N, 2) float64 px, object points (N, 3) float32 m, window side, reason);
        corners/object points/window are None and reason says why when the view is not usable.
    """
    det = detector or cv2.aruco.CharucoDetector(board)
    ch_corners, ch_ids, marker_corners, _ = det.detectBoard(gray)
    n_markers = 0 if marker_corners is None else len(marker_corners)
    n = 0 if ch_ids is None else len(ch_ids)
    cols, rows = board.getChessboardSize()
    if n < min_corners:
        what = (
            "no ChArUco board found"
            if n_markers == 0
            else f"only {n} ChArUco corners found ({n_markers} markers; need {min_corners})"
        )
        return None, None, None, what
    ids = np.asarray(ch_ids, int).ravel()
    c = np.asarray(ch_corners, np.float64).reshape(-1, 2)
    obj = np.asarray(board.getChessboardCorners(), np.float32)[ids]
    centred = obj[:, :2] - obj[:, :2].mean(axis=0)
    if np.linalg.svd(centred, compute_uv=False)[1] < 1e-3 * board.getSquareLength():
        return None, None, None, f"the {n} ChArUco corners found lie on one line"
    ratio = board.getMarkerLength() / board.getSquareLength()
    half = _auto_half(c, ids, cols - 1, ratio) if window is None else (int(window) - 1) // 2
    c = np.asarray(
        cv2.cornerSubPix(gray, c.astype(np.float32).reshape(-1, 1, 2), (half, half), (-1, -1), SUBPIX_CRITERIA),
        np.float64,
    ).reshape(-1, 2)
    return c, obj, 2 * half + 1, ""


def calibrate_charuco(
    paths: Sequence[str | os.PathLike],
    board: tuple[int, int] = (7, 5),
    square_m: float = 0.04,
    marker_m: float = 0.03,
    dictionary: str = DEFAULT_DICTIONARY,
    *,
    legacy: bool = False,
    min_corners: int = MIN_CORNERS,
    window: int | None = None,
    fix_k3: bool | str = "auto",
    outlier_factor: float = 3.0,
    min_views: int = 3,
    min_coverage: float = 0.6,
    name: str | None = None,
    progress=None,
) -> CalibrationResult:
    """Calibrate a camera from photos of a flat ChArUco board.

    paths : photos (one camera and size; the raw sensor frame is used)
    board : (columns, rows) of *squares*; square_m, marker_m : sides in metres (marker < square)
    dictionary : a predefined ArUco dictionary name (:func:`dictionary_names`), as printed
    legacy : the pre-OpenCV-4.6 marker layout; min_corners : fewest corners a view needs (>= 4)
    window, fix_k3, outlier_factor, min_views, min_coverage, name, progress : as
        :func:`rectify.calibration.chessboard.calibrate_chessboard`
    returns : CalibrationResult with kind "charuco" and board = the squares.
    Raises InputFileError / ImageError (photos), SettingsError (board, sizes, dictionary,
    window) and CameraError (too few views with enough corners).
    """
    cb = make_board(board, square_m, marker_m, dictionary, legacy)
    board = (int(board[0]), int(board[1]))  # two entries: make_board has checked them
    if not (int(min_corners) == min_corners and min_corners >= 4):
        raise SettingsError(f"min_corners {min_corners!r}: give a whole number >= 4 (default {MIN_CORNERS})")
    paths = check_photos_and_window(paths, window, "ChArUco board")
    detector = cv2.aruco.CharucoDetector(cb)
    corners, objs, windows, missing = [], [], [], []
    for gray, size in calibration_photos(paths, progress):  # noqa: B007 (the last size is used below)
        c, obj, win, why = find_charuco_corners(gray, cb, window, int(min_corners), detector)
        corners.append(c)
        objs.append(obj)
        windows.append(win)
        missing.append(why or None)
    found = sum(c is not None for c in corners)
    if found < max(1, min_views):
        bad = "; ".join(f"{os.path.basename(p)}: {m}" for p, m in zip(paths, missing) if m)
        raise CameraError(
            f"the {board[0]}x{board[1]} ChArUco board ({dictionary}) was found with {min_corners}+ "
            f"corners in {found} of {len(paths)} photos ({bad}); at least {min_views} views are "
            "needed; check --charuco (squares, columns x rows), --dictionary and the marker size"
        )
    return calibrate_from_corners(
        corners,
        size,
        board,
        float(square_m),
        paths=paths,
        windows=windows,
        fix_k3=fix_k3,
        outlier_factor=outlier_factor,
        min_views=min_views,
        min_coverage=min_coverage,
        name=name,
        object_points=objs,
        missing=missing,
        kind="charuco",
    )


def parse_charuco(text: str) -> tuple[int, int]:
    """``"7x5"`` -> (7, 5) squares (columns x rows); SettingsError otherwise."""
    cols, rows = parse_grid_size(text, "--charuco", "the squares as COLUMNSxROWS, e.g. 7x5")
    return grid_size((cols, rows), "--charuco", "", "give the number of squares (at least 3x3)")
