"""The calibration core shared by the chessboard and the ChArUco paths
(:mod:`rectify.calibration.chessboard`, :mod:`rectify.calibration.charuco`): the photo
loop, OpenCV's calibration with outlier views dropped and the k3 policy, the frame
coverage and the result records. The method is described in
:mod:`rectify.calibration.chessboard`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from rectify.atomic import write_bytes_atomic
from rectify.camera import BrownCamera
from rectify.errors import CameraError, ImageError, InputFileError, SettingsError
from rectify.formats.photo import read_photo

#: A view is never an outlier while its RMS is below this (noise-free synthetic views
#: have tiny RMS, and 3 x a tiny median means nothing).
OUTLIER_FLOOR_PX = 0.5
#: Coverage grid: this many columns, rows in proportion to the frame.
COVERAGE_COLUMNS = 8
#: Automatic cornerSubPix half-window: this fraction of the smallest corner spacing ...
WINDOW_FRACTION = 0.25
#: ... between these half-widths (5x5 .. 17x17 windows).
WINDOW_HALF_MIN, WINDOW_HALF_MAX = 2, 8
#: cornerSubPix stopping rule of both board kinds.
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
_K3_SIGNIFICANCE = 2.0
_PARAMS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


@dataclass(frozen=True, eq=False)
class ViewResult:
    """One calibration photo.

    path : str; found : board detected; used : took part in the final calibration
    corners : (N, 2) raw photo pixels of the inner corners (row by row, N = cols x rows) or None
    window : cornerSubPix window side (pixels) or None
    rms_px, max_px : RMS and largest reprojection error, pixels, in the final calibration
        (for a dropped outlier: in the calibration that dropped it); None if not found
    reason : why the view is not used ("" when used)
    """

    path: str
    found: bool
    corners: np.ndarray | None = None
    window: int | None = None
    rms_px: float | None = None
    max_px: float | None = None
    used: bool = False
    reason: str = ""

    @property
    def name(self) -> str:
        return os.path.basename(self.path)

    def to_dict(self) -> dict:
        return {
            "path": self.path,
            "found": self.found,
            "used": self.used,
            "reason": self.reason,
            "corners": None if self.corners is None else len(self.corners),
            "window": self.window,
            "rms_px": self.rms_px,
            "max_px": self.max_px,
        }


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """What :func:`calibrate_chessboard` found.

    camera : the calibration (raw sensor frame of ``image_size``)
    rms_px : overall RMS reprojection error of the used views, pixels
    per_view : every view in input order; dropped : the views not used (failed or outliers)
    coverage : share (0..1) of the coverage grid cells holding a corner of a used view
    coverage_cells : (rows, cols) bool, True where covered (row 0 at the top of the frame)
    std : standard deviation of each estimated parameter (fx, fy, cx, cy in pixels; 0 if fixed)
    fixed_k3 : whether k3 was fixed to 0; warnings, notes : sentences for the user
    kind : "chessboard" (board = inner corners) or "charuco" (board = squares, see
        :mod:`rectify.calibration.charuco`)
    """

    camera: BrownCamera
    rms_px: float
    per_view: tuple[ViewResult, ...]
    dropped: tuple[ViewResult, ...]
    coverage: float
    coverage_cells: np.ndarray
    std: dict
    fixed_k3: bool
    board: tuple[int, int]
    square_m: float
    image_size: tuple[int, int]
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    kind: str = "chessboard"

    @property
    def used(self) -> tuple[ViewResult, ...]:
        return tuple(v for v in self.per_view if v.used)

    def summary(self) -> str:
        """A plain-text table of the views and the estimated parameters."""
        width = max([12] + [len(v.name) for v in self.per_view])
        lines = [f"{'view':<{width}}  corners  window  RMS px  max px  status"]
        for v in self.per_view:
            n = "-" if v.corners is None else str(len(v.corners))
            win = "-" if v.window is None else f"{v.window}x{v.window}"
            rms = "-" if v.rms_px is None else f"{v.rms_px:.3f}"
            mx = "-" if v.max_px is None else f"{v.max_px:.3f}"
            lines.append(
                f"{v.name:<{width}}  {n:>7}  {win:>6}  {rms:>6}  {mx:>6}  "
                + ("used" if v.used else f"dropped: {v.reason}")
            )
        c, s = self.camera, self.std
        n_used = len(self.used)
        lines += [
            "",
            f"overall RMS {self.rms_px:.3f} px over {n_used} view(s), "
            f"{sum(len(v.corners) for v in self.used if v.corners is not None)} corners; "
            f"{'ChArUco board' if self.kind == 'charuco' else 'board'} {self.board[0]}x{self.board[1]}"
            f"{' squares' if self.kind == 'charuco' else ''}, "
            f"squares {self.square_m * 1000:g} mm; image {c.width}x{c.height} px",
        ]
        for key in _PARAMS:
            fixed = " (fixed)" if key == "k3" and self.fixed_k3 else ""
            lines.append(f"  {key:<3} {getattr(c, key):>14.6f}  +- {s.get(key, 0.0):.6f}{fixed}")
        lines.append(
            f"frame coverage {100 * self.coverage:.0f} % of {self.coverage_cells.shape[1]}x"
            f"{self.coverage_cells.shape[0]} cells"
        )
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready calibration report (the camera in rectify's camera JSON form)."""
        return {
            "camera": self.camera.to_dict(),
            "kind": self.kind,
            "rms_px": self.rms_px,
            "std": dict(self.std),
            "fixed_k3": self.fixed_k3,
            "board": list(self.board),
            "square_m": self.square_m,
            "image_size": list(self.image_size),
            "coverage": self.coverage,
            "coverage_cells": self.coverage_cells.astype(int).tolist(),
            "views": [v.to_dict() for v in self.per_view],
            "warnings": list(self.warnings),
            "notes": list(self.notes),
        }


# ---------------------------------------------------------------------------- board
def board_points(board: tuple[int, int], square_m: float) -> np.ndarray:
    """(cols x rows, 3) float32 board coordinates in metres, row by row (OpenCV's order):
    corner k at (k % cols, k // cols) x square_m, Z = 0."""
    cols, rows = board
    obj = np.zeros((cols * rows, 3), np.float32)
    obj[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_m
    return obj


def grid_size(board, what: str, give: str, too_small: str) -> tuple[int, int]:
    """(columns, rows) of ``board``, two whole numbers of at least 3; SettingsError otherwise:
    "<what> <board>: give <give>" when they are not numbers, "<what> CxR: <too_small>"."""
    try:
        cols, rows = (int(x) for x in board)
    except (TypeError, ValueError):
        raise SettingsError(f"{what} {board!r}: give {give}") from None
    if cols < 3 or rows < 3:
        raise SettingsError(f"{what} {cols}x{rows}: {too_small}")
    return cols, rows


def parse_grid_size(text: str, option: str, give: str) -> tuple[int, int]:
    """``"9x6"`` (or ``9*6``) -> (9, 6); SettingsError "<option> <text>: give <give>" otherwise."""
    try:
        cols, rows = (int(p) for p in str(text).lower().replace("*", "x").split("x"))
    except ValueError:
        raise SettingsError(f"{option} {text!r}: give {give}") from None
    return cols, rows


def check_board(board, square_m) -> tuple[tuple[int, int], float]:
    """(columns, rows) of inner corners and the square side in metres, checked."""
    cols, rows = grid_size(
        board,
        "board",
        "the inner corners as (columns, rows), e.g. 9x6",
        "a chessboard needs at least 3x3 inner corners (count the corners where four squares meet, not the squares)",
    )
    if not (isinstance(square_m, (int, float)) and math.isfinite(square_m) and square_m > 0):
        raise SettingsError(f"square size {square_m!r}: give the side of one square in metres, e.g. 0.025")
    return (cols, rows), float(square_m)


def gray_image(photo) -> np.ndarray:
    """The photo as an 8-bit grey image (what the corner detectors take)."""
    img = photo.image
    if img.dtype == np.uint16:
        img = (img / 257.0).round().astype(np.uint8)
    elif img.dtype != np.uint8:
        img = np.clip(img * (255.0 if img.max() <= 1.0 else 1.0), 0, 255).astype(np.uint8)
    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


# ---------------------------------------------------------------------------- coverage
def coverage_grid(points: np.ndarray, image_size: tuple[int, int], columns: int = COVERAGE_COLUMNS) -> np.ndarray:
    """(rows, columns) bool: cells of the frame holding at least one of ``points`` (M, 2) px.
    rows = round(columns x height / width), at least 1; row 0 is the top of the frame."""
    w, h = image_size
    rows = max(1, int(round(columns * h / w)))
    cells = np.zeros((rows, columns), bool)
    if len(points):
        pts = np.asarray(points, float).reshape(-1, 2)
        ci = np.clip(((pts[:, 0] + 0.5) / w * columns).astype(int), 0, columns - 1)
        ri = np.clip(((pts[:, 1] + 0.5) / h * rows).astype(int), 0, rows - 1)
        cells[ri, ci] = True
    return cells


def coverage_image(result: CalibrationResult, background: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) uint8 BGR picture of the frame: uncovered grid cells tinted red, the
    corners of every used view drawn in its own colour, dropped views' corners grey.
    ``background`` (a photo of the frame's size, grey or BGR) is shown dimmed underneath."""
    w, h = result.image_size
    if background is not None and background.shape[:2] == (h, w):
        bg = background if background.ndim == 3 else cv2.cvtColor(background, cv2.COLOR_GRAY2BGR)
        img: np.ndarray = (0.45 * bg.astype(np.float32)).astype(np.uint8)
    else:
        img = np.full((h, w, 3), 40, np.uint8)
    cells = result.coverage_cells
    rows, cols = cells.shape
    overlay = img.copy()
    for r in range(rows):
        for c in range(cols):
            x0, x1 = round(c * w / cols), round((c + 1) * w / cols) - 1
            y0, y1 = round(r * h / rows), round((r + 1) * h / rows) - 1
            if not cells[r, c]:
                cv2.rectangle(overlay, (x0, y0), (x1, y1), (40, 40, 200), -1)
            cv2.rectangle(img, (x0, y0), (x1, y1), (120, 120, 120), 1)
    img = cv2.addWeighted(overlay, 0.35, img, 0.65, 0)
    scale = max(1, round(max(w, h) / 800))
    for k, v in enumerate(result.per_view):
        if v.corners is None:
            continue
        hue = int(180 * k / max(1, len(result.per_view)))
        col = cv2.cvtColor(np.array([[[hue, 220, 255]]], np.uint8), cv2.COLOR_HSV2BGR)[0, 0].tolist()
        col = col if v.used else [150, 150, 150]
        for u, vv in v.corners:
            cv2.circle(img, (int(round(u)), int(round(vv))), 2 * scale, col, -1, cv2.LINE_AA)
    text = f"coverage {100 * result.coverage:.0f} % ({len(result.used)} views)"
    cv2.putText(
        img, text, (8 * scale, 22 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (255, 255, 255), scale, cv2.LINE_AA
    )
    return img


def write_coverage_png(result: CalibrationResult, path, background: np.ndarray | None = None) -> str:
    """Write :func:`coverage_image` as PNG atomically; return the path."""
    ok, buf = cv2.imencode(".png", coverage_image(result, background))
    if not ok:
        raise ImageError(f"{path}: cannot encode the coverage picture")
    return write_bytes_atomic(path, buf.tobytes())


# ---------------------------------------------------------------------------- calibration
def _calibrate(objs, corners, image_size, fix_k3: bool):
    """calibrateCameraExtended on the given views (objs: per view (N_k, 3) float32 board points)
    -> (K, D (5,), std (9,), per-view errors (N_k,) px)."""
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    imgs = [c.astype(np.float32).reshape(-1, 1, 2) for c in corners]
    try:
        # the stub wants arrays for cameraMatrix and distCoeffs; None (OpenCV allocates them) is valid
        _, K, D, rvecs, tvecs, std_in, _, _ = cv2.calibrateCameraExtended(  # type: ignore[call-overload]
            [np.asarray(o, np.float32).reshape(-1, 1, 3) for o in objs],
            imgs,
            tuple(image_size),
            None,
            None,
            flags=flags,
        )
    except cv2.error as err:
        raise CameraError(
            f"OpenCV could not calibrate from these views ({str(err).strip().splitlines()[-1]}); "
            "use more views with the board at different angles"
        ) from None
    D = np.asarray(D, float).ravel()[:5]
    std9 = np.asarray(std_in, float).ravel()[:9]  # fx fy cx cy k1 k2 p1 p2 k3 (then terms we do not fit)
    errors = []
    for obj, c, rv, tv in zip(objs, corners, rvecs, tvecs):
        proj = cv2.projectPoints(np.asarray(obj, np.float32), rv, tv, K, D)[0].reshape(-1, 2)
        errors.append(np.hypot(*(proj - c).T))
    if not (np.isfinite(K).all() and np.isfinite(D).all()):
        raise CameraError(
            "the calibration did not converge (non-finite result); use more views with the board at different angles"
        )
    return K, D, std9, errors


def calibrate_from_corners(
    corners: Sequence[np.ndarray | None],
    image_size: tuple[int, int],
    board: tuple[int, int] = (9, 6),
    square_m: float = 0.025,
    *,
    paths: Sequence[str] | None = None,
    windows: Sequence[int | None] | None = None,
    fix_k3: bool | str = "auto",
    outlier_factor: float = 3.0,
    min_views: int = 3,
    min_coverage: float = 0.6,
    name: str | None = None,
    object_points: Sequence[np.ndarray | None] | None = None,
    missing: Sequence[str | None] | None = None,
    kind: str = "chessboard",
) -> CalibrationResult:
    """Calibrate from detected corners (the core of
    :func:`rectify.calibration.chessboard.calibrate_chessboard` and
    :func:`rectify.calibration.charuco.calibrate_charuco`).

    corners : per view, (cols x rows, 2) raw photo pixels in OpenCV's order, or None (not found)
    object_points : per view, (N_k, 3) board metres matching ``corners[k]`` row by row (views
        of varying length, e.g. the ChArUco corners seen), or None: the full ``board`` grid
    missing : per view, why a view without corners has none (the report), or None
    kind : "chessboard" or "charuco" (labels only; ``board`` is then the squares)
    image_size : (width, height) pixels; paths, windows : per view, for the report
    fix_k3 : True, False or "auto" (fixed unless significant at 2 sigma)
    outlier_factor : drop the worst view while its RMS > this x the median RMS (and > 0.5 px)
    min_views : fewest views the calibration may use (views are not dropped below it)
    min_coverage : warn when less of the frame is covered
    Raises CameraError when fewer than ``min_views`` views have a board.
    """
    board, square_m = check_board(board, square_m)
    n = len(corners)
    paths = [f"view {k + 1}" for k in range(n)] if paths is None else [str(p) for p in paths]
    windows = [None] * n if windows is None else list(windows)
    objs = _check_views(corners, board, square_m, paths, fix_k3, outlier_factor, min_views, object_points)
    missing = [None] * n if missing is None else list(missing)
    reasons = {k: missing[k] or f"no {board[0]}x{board[1]} board found" for k in range(n) if corners[k] is None}
    fit = _fit_without_outliers(
        objs, corners, image_size, fix_k3 if isinstance(fix_k3, bool) else False, outlier_factor, min_views, reasons
    )
    notes = _apply_k3_policy(fit, objs, corners, image_size) if fix_k3 == "auto" else []
    used, mode, (K, D, std, errors) = fit.used, fit.fix_k3, fit.calibration
    rms_all = float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))
    w, h = (int(x) for x in image_size)
    label = name or (
        f"{'ChArUco' if kind == 'charuco' else 'chessboard'} calibration ({len(used)} views, RMS {rms_all:.2f} px)"
    )
    camera = BrownCamera(
        width=w,
        height=h,
        fx=K[0, 0],
        fy=K[1, 1],
        cx=K[0, 2],
        cy=K[1, 2],
        k1=D[0],
        k2=D[1],
        p1=D[2],
        p2=D[3],
        k3=0.0 if mode else D[4],
        name=label,
    )
    std_d = {key: float(val) for key, val in zip(_PARAMS, std)}
    if mode:
        std_d["k3"] = 0.0
    views = []
    for k in range(n):
        rm, mx = fit.stats.get(k, (None, None))
        views.append(
            ViewResult(
                path=paths[k],
                found=corners[k] is not None,
                corners=None if corners[k] is None else np.asarray(corners[k], float),
                window=windows[k],
                rms_px=rm,
                max_px=mx,
                used=k in used,
                reason=reasons.get(k, ""),
            )
        )
    cells = coverage_grid(np.vstack([corners[k] for k in used]), (w, h))
    dropped = tuple(v for v in views if not v.used)
    warnings = _calibration_warnings(dropped, cells, min_coverage, len(used), camera, std_d, rms_all)
    return CalibrationResult(
        camera=camera,
        rms_px=rms_all,
        per_view=tuple(views),
        dropped=dropped,
        coverage=float(cells.mean()),
        coverage_cells=cells,
        std=std_d,
        fixed_k3=bool(mode),
        board=board,
        square_m=square_m,
        image_size=(w, h),
        warnings=tuple(warnings),
        notes=tuple(notes),
        kind=kind,
    )


def _check_views(corners, board, square_m, paths, fix_k3, outlier_factor, min_views, object_points) -> list:
    """The options and views of :func:`calibrate_from_corners` checked; returns the object
    points per view ((N_k, 3) float32 board metres, or None for a view without corners)."""
    n = len(corners)
    if fix_k3 not in (True, False, "auto"):
        raise SettingsError(f"fix_k3 {fix_k3!r}: use True, False or 'auto'")
    if not (outlier_factor > 1):
        raise SettingsError(f"outlier factor {outlier_factor!r} must be larger than 1 (e.g. 3)")
    found = [k for k in range(n) if corners[k] is not None]
    if len(found) < max(1, min_views):
        missing = ", ".join(os.path.basename(paths[k]) for k in range(n) if corners[k] is None) or "none"
        raise CameraError(
            f"the {board[0]}x{board[1]} board was found in {len(found)} of {n} photos (not found "
            f"in: {missing}); at least {min_views} views are needed; check --board (inner "
            "corners, columns x rows) and photograph the whole board"
        )
    if object_points is None:
        return [board_points(board, square_m)] * n
    objs = [None if o is None else np.asarray(o, np.float32).reshape(-1, 3) for o in object_points]
    if len(objs) != n or any(c is not None and (o is None or len(o) != len(c)) for c, o in zip(corners, objs)):
        raise SettingsError("object_points must give one (N, 3) array per view, as long as its corners")
    return objs


@dataclass
class _Fit:
    """The calibration being refined: the used views, whether k3 is fixed, the last
    :func:`_calibrate` result (K, D, std, errors) and (RMS, max) px per view."""

    used: list
    fix_k3: bool
    calibration: tuple
    stats: dict


def _fit_without_outliers(
    objs, corners, image_size, fix_k3: bool, outlier_factor: float, min_views: int, reasons: dict
) -> _Fit:
    """Calibrate on the views with corners, dropping the worst view while its RMS exceeds
    ``outlier_factor`` x the median (and OUTLIER_FLOOR_PX); ``reasons`` gets why."""
    used = [k for k in range(len(corners)) if corners[k] is not None]
    stats: dict[int, tuple[float, float]] = {}
    while True:
        K, D, std, errors = _calibrate([objs[k] for k in used], [corners[k] for k in used], image_size, fix_k3)
        rms = {k: float(np.sqrt(np.mean(e**2))) for k, e in zip(used, errors)}
        stats.update({k: (rms[k], float(e.max())) for k, e in zip(used, errors)})
        med = float(np.median(list(rms.values())))
        worst = max(used, key=lambda k: rms[k])
        limit = max(outlier_factor * med, OUTLIER_FLOOR_PX)
        if rms[worst] > limit and len(used) > min_views:
            reasons[worst] = f"outlier: RMS {rms[worst]:.2f} px > {outlier_factor:g} x median {med:.2f} px"
            used.remove(worst)
            continue
        return _Fit(used, fix_k3, (K, D, std, errors), stats)


def _apply_k3_policy(fit: _Fit, objs, corners, image_size) -> list[str]:
    """fix_k3 = "auto": keep k3 when |k3| > 2 sigma, else fix it to 0 and recalibrate
    (``fit`` is updated); returns the note that says which."""
    _, D, std, _ = fit.calibration
    k3, s3 = D[4], std[8]
    if abs(k3) > _K3_SIGNIFICANCE * s3:
        return [f"k3 = {k3:.3f} +- {s3:.3f} is significant: kept"]
    used = fit.used
    fit.fix_k3 = True
    fit.calibration = _calibrate([objs[k] for k in used], [corners[k] for k in used], image_size, True)
    fit.stats.update({k: (float(np.sqrt(np.mean(e**2))), float(e.max())) for k, e in zip(used, fit.calibration[3])})
    return [
        f"k3 = {k3:.3f} +- {s3:.3f} is not significant with {len(used)} views: fixed to 0 "
        "(CALIB_FIX_K3), because a free k3 fits noise and extrapolates badly toward "
        "the frame corners"
    ]


def _calibration_warnings(
    dropped, cells, min_coverage: float, n_used: int, camera: BrownCamera, std_d: dict, rms_all: float
) -> list[str]:
    """Sentences for the user: dropped views, frame coverage, too few views, a poorly
    determined focal length, a high reprojection RMS."""
    coverage = float(cells.mean())
    warnings = []
    if dropped:
        warnings.append("views not used: " + "; ".join(f"{v.name} ({v.reason})" for v in dropped))
    if coverage < min_coverage:
        warnings.append(
            f"the corners cover only {100 * coverage:.0f} % of the frame ({cells.shape[1]}x"
            f"{cells.shape[0]} cells; aim for {100 * min_coverage:.0f} % or more): distortion is "
            "extrapolated where no corner was seen; add views with the board near the edges and "
            "corners of the frame"
        )
    if n_used < 5:
        warnings.append(f"only {n_used} views: use 10 or more, with the board tilted in different directions")
    if std_d["fx"] > 0.01 * camera.fx:
        warnings.append(
            f"the focal length is poorly determined (fx = {camera.fx:.1f} +- {std_d['fx']:.1f} px): "
            "tilt the board by 20-45 degrees in some views"
        )
    if rms_all > 1.0:
        warnings.append(
            f"overall reprojection RMS {rms_all:.2f} px is high: check for motion blur, a board "
            "that is not flat, or a wrong --board"
        )
    return warnings


# ---------------------------------------------------------------------------- photos
def check_photos_and_window(paths, window, board_kind: str) -> list[str]:
    """The photo paths as str (at least one) after checking the corner window option.

    board_kind : "chessboard" or "ChArUco board", for the message.
    """
    paths = [os.fspath(p) for p in paths]
    if not paths:
        raise InputFileError(f"no calibration photos given; pass the {board_kind} photos (e.g. board*.jpg)")
    if window is not None and (int(window) != window or window < 3 or window % 2 == 0):
        raise SettingsError(
            f"corner window {window!r}: give an odd number of pixels >= 3 (e.g. 11), or "
            "leave it out for the automatic size"
        )
    return paths


def calibration_photos(paths: list[str], progress=None):
    """Yield (grey image, (width, height)) of each photo in the raw sensor frame, one at a
    time; ImageError when a photo's size differs from the first one's."""
    size = None
    for k, path in enumerate(paths):
        photo = read_photo(path)
        if size is None:
            size = (photo.width, photo.height)
        elif (photo.width, photo.height) != size:
            raise ImageError(
                f"photo {path} is {photo.width}x{photo.height} px but {paths[0]} is "
                f"{size[0]}x{size[1]}: all calibration photos must come from one camera at one "
                "image size (raw sensor frame)"
            )
        yield gray_image(photo), size
        if progress:
            progress(k + 1, len(paths))
