"""Coded markers (ArUco and AprilTag families): found and identified with no seed.

Detection and decoding are OpenCV's (``cv2.aruco.ArucoDetector``); the geometry is ours.
The surveyed point of a marker is its centre, taken as the intersection of the diagonals
of its refined corners: a projective map keeps lines and intersections, so that is the
image of the square's centre, where the mean of the four corners is not.

Corner refinement: each of the four outer edges (black border against the white quiet
zone) is measured at about one point per pixel along it, as the area of white along a grey
profile across the edge (normalised between the border's black and the quiet zone's
white; exact for a blurred step edge), the profiles laid out through the marker's own
homography so they cross the edge under perspective as they do on the facade. The points are undistorted with
the camera, a straight line is fitted to each edge by total least squares, adjacent lines
intersect at the corners, and the diagonals at the centre, which is distorted back into
the photo.

Precision: each line's offset has variance s^2 / K and its angle s^2 / sum(t^2) (s the
RMS residual of its K points, t their positions along the line from the centroid); these
propagate to the centre through the intersections (numerical Jacobian), plus a floor
:data:`FLOOR_PX`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import CameraError, SettingsError
from rectify.targets.sampling import sample

#: Precision floor of a marker centre, pixels.
FLOOR_PX = 0.005
#: Smallest marker side detected, photo pixels.
MIN_SIDE_PX = 12.0
#: Photos with a longer side than this are decoded at half size first.
HALF_RES_FROM = 3000


def dictionary_names() -> list[str]:
    """The predefined dictionary names OpenCV offers (``DICT_4X4_50`` ... ``DICT_APRILTAG_36H11``)."""
    names = (n for n in dir(cv2.aruco) if n.startswith("DICT_") and isinstance(getattr(cv2.aruco, n), int))
    return sorted({n.upper() for n in names})


def marker_dictionary(name: str):
    """The ``cv2.aruco.Dictionary`` called ``name`` (case-insensitive, ``DICT_`` optional).

    Raises SettingsError listing the valid names.
    """
    key = str(name).strip().upper()
    key = key if key.startswith("DICT_") else "DICT_" + key
    names = dictionary_names()
    if key not in names:
        raise SettingsError(f"marker dictionary {name!r} is unknown; use one of {', '.join(names)}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, key))


def parse_targets_spec(spec: str) -> str:
    """``"aruco:DICT_4X4_50"`` (or ``"apriltag:DICT_APRILTAG_36H11"``, or a bare name) -> the
    dictionary name. SettingsError for another family."""
    text = str(spec).strip()
    family, sep, name = text.partition(":")
    if not sep:
        return text
    if family.strip().lower() not in ("aruco", "apriltag"):
        raise SettingsError(
            f"targets {spec!r}: write aruco:DICTIONARY (e.g. aruco:DICT_4X4_50) or apriltag:DICT_APRILTAG_36H11"
        )
    return name.strip()


@dataclass(frozen=True)
class MarkerDetection:
    """One decoded marker.

    marker_id : int; corners : (4, 2) refined photo pixels in OpenCV's order (the marker's
    top-left, top-right, bottom-right, bottom-left); centre : (2,) photo pixels;
    cov : (2, 2) px^2; quality : 0..1; side_px : mean side length, pixels;
    reason : "" or why the centre could not be computed ("beyond the lens fold")
    """

    marker_id: int
    corners: np.ndarray
    centre: np.ndarray | None
    cov: np.ndarray | None
    quality: float
    side_px: float
    reason: str = ""

    @property
    def sigma_px(self) -> float | None:
        return None if self.cov is None else float(np.sqrt(np.trace(self.cov) / 2.0))


def detect_markers(
    gray: np.ndarray, dictionary: str, camera: BrownCamera | None = None, expected=None
) -> list[MarkerDetection]:
    """Find, decode and refine every marker of ``dictionary`` in a grey photo (raw frame).

    gray : (H, W) float32 or uint8; camera : undistorts the edges before the line fits.
    expected : marker ids the caller looks for; on a photo over :data:`HALF_RES_FROM` px the
        markers are decoded on the half-size photo first (a third of the time) and the full
        size is searched only when one of these is missing there. Refinement is always on
        the full photo. A marker id seen twice is returned twice (the caller refuses it).
    """
    d = marker_dictionary(dictionary)
    gray = np.asarray(gray)
    img = gray if gray.dtype == np.uint8 else cv2.convertScaleAbs(gray)  # saturating, rounded
    found = None
    if expected is not None and max(img.shape) > HALF_RES_FROM:
        h, w = img.shape
        half = cv2.resize(img, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        corners, ids = _decode(half, d)
        sx, sy = w / (w // 2), h / (h // 2)
        # pixel centres: full = (half + 0.5) * scale - 0.5
        corners = [(np.asarray(c, np.float64).reshape(4, 2) + 0.5) * (sx, sy) - 0.5 for c in corners]
        if set(expected) <= set(ids):
            found = corners, ids
    if found is None:
        found = _decode(img, d)
    n = d.markerSize + 2
    g = np.asarray(gray, np.float32)
    return [refine_marker(g, np.asarray(c, np.float64).reshape(4, 2), n, int(mid), camera) for c, mid in zip(*found)]


def _decode(img: np.ndarray, d) -> tuple[list, list[int]]:
    """OpenCV's detection and decoding: ([(4, 2) corners], [ids])."""
    params = cv2.aruco.DetectorParameters()
    params.minMarkerPerimeterRate = 4 * MIN_SIDE_PX / max(img.shape)
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    corners, ids, _ = cv2.aruco.ArucoDetector(d, params).detectMarkers(img)
    if ids is None:
        return [], []
    return list(corners), [int(i) for i in ids.ravel()]


def _edge_samples(gray: np.ndarray, corners: np.ndarray, n: int):
    """[(K, 2) photo edge points] for the four outer edges, and the grey contrast."""
    square = np.array([[0, 0], [n, 0], [n, n], [0, n]], np.float64)
    H = cv2.getPerspectiveTransform(square.astype(np.float32), corners.astype(np.float32)).astype(np.float64)

    def to_px(m):  # marker units (cells) -> photo pixels
        m = np.asarray(m, np.float64)
        p = np.concatenate([m, np.ones(m.shape[:-1] + (1,))], -1) @ H.T
        return p[..., :2] / p[..., 2:]

    side = float(np.mean(np.hypot(*(np.roll(corners, -1, 0) - corners).T)))
    k = max(6, int(side * (n - 1.2) / n))
    t = np.linspace(0.6, n - 0.6, k)
    s = np.linspace(-0.6, 0.6, 61)  # across the edge, cells: out -> in
    # edge k runs from corner k to corner k+1; inward normal in marker units
    starts = square
    dirs = (np.roll(square, -1, 0) - square) / n
    inward = np.stack([-dirs[:, 1], dirs[:, 0]], 1)
    black = sample(gray, to_px(starts[:, None] + (t[None, ::4, None] * dirs[:, None]) + 0.5 * inward[:, None]))
    white = sample(gray, to_px(starts[:, None] + (t[None, ::4, None] * dirs[:, None]) - 0.5 * inward[:, None]))
    b, w = float(np.median(black)), float(np.median(white))
    edges = []
    for e in range(4):
        m = starts[e] + t[:, None, None] * dirs[e] + s[None, :, None] * inward[e]
        px = to_px(m)  # (k, 61, 2) out -> in
        white_share = (sample(gray, px) - b) / (w - b)  # 1 outside, 0 inside
        step = np.hypot(*np.diff(px, axis=1).transpose(2, 0, 1))  # (k, 60) pixels
        length = step.sum(1)
        # area of white along the profile = distance of the edge from the profile's start;
        # exact for a blurred step (any symmetric blur), unlike a mid-level crossing of
        # interpolated samples, which is off by up to a quarter pixel with the edge's phase
        at = (0.5 * (white_share[:, 1:] + white_share[:, :-1]) * step).sum(1)
        good = (at > 0.2 * length) & (at < 0.8 * length)
        unit = (px[:, -1] - px[:, 0]) / length[:, None]
        edges.append((px[:, 0] + at[:, None] * unit)[good])
    return edges, abs(w - b), side


def _fit_line(pts: np.ndarray):
    """TLS line: (centroid (2,), direction (2,), residual RMS, angle variance factor)."""
    m = pts.mean(0)
    _, sv, vt = np.linalg.svd(pts - m, full_matrices=False)
    d = vt[0]
    resid = (pts - m) @ vt[1]
    t = (pts - m) @ d
    return m, d, float(np.sqrt((resid**2).sum() / max(len(pts) - 2, 1))), float((t**2).sum())


def _centre_of(lines) -> tuple[np.ndarray, np.ndarray]:
    """(corners (4, 2), centre (2,)) from four lines given as (point, direction)."""

    def meet(a, b):
        (pa, da), (pb, db) = a, b
        A = np.array([da, -db]).T
        s = np.linalg.solve(A, pb - pa)
        return pa + s[0] * da

    corners = np.array([meet(lines[(k - 1) % 4], lines[k]) for k in range(4)])
    centre = meet((corners[0], corners[2] - corners[0]), (corners[1], corners[3] - corners[1]))
    return corners, centre


def refine_marker(
    gray: np.ndarray, corners: np.ndarray, n: int, marker_id: int, camera: BrownCamera | None
) -> MarkerDetection:
    """Refine a detected marker's corners by edge-line fits and take its centre."""
    lens = camera if camera is not None and camera.has_distortion else None  # None: no distortion to remove
    lines, side, quality = None, 0.0, 0.0
    for _ in range(2):  # second pass from the refined corners
        edges, contrast, side = _edge_samples(gray, corners, n)
        if min(len(e) for e in edges) < 4:
            return MarkerDetection(marker_id, corners, None, None, 0.0, side, "edges not found")
        try:
            edges_u = [lens.undistort(e) for e in edges] if lens is not None else edges
        except CameraError:
            return MarkerDetection(marker_id, corners, None, None, 0.0, side, "beyond the lens fold")
        fits = [_fit_line(e) for e in edges_u]
        lines = [(f[0], f[1]) for f in fits]
        corners_u, centre_u = _centre_of(lines)
        corners = lens.distort(corners_u) if lens is not None else corners_u
    cov = _centre_cov(fits, [len(e) for e in edges_u])
    centre = lens.distort(centre_u[None])[0] if lens is not None else centre_u
    rms = float(np.sqrt(np.mean([f[2] ** 2 for f in fits])))
    quality = float(np.clip(contrast / 150.0, 0.0, 1.0) * np.clip(1.0 - rms / 0.5, 0.0, 1.0))
    return MarkerDetection(marker_id, corners, centre, cov, quality, side)


def _centre_cov(fits, counts) -> np.ndarray:
    """(2, 2) px^2 covariance of the centre from the four line fits (see module docstring)."""
    base = [(f[0], f[1]) for f in fits]
    c0 = _centre_of(base)[1]
    cov = FLOOR_PX**2 * np.eye(2)
    for k, ((m, d, s, tt), K) in enumerate(zip(fits, counts)):
        normal = np.array([-d[1], d[0]])
        for delta, var in ((("offset"), s * s / K), (("angle"), s * s / max(tt, 1e-12))):
            h = 1e-4
            lines = list(base)
            if delta == "offset":
                lines[k] = (m + h * normal, d)
            else:
                a = np.arctan2(d[1], d[0]) + h
                lines[k] = (m, np.array([np.cos(a), np.sin(a)]))
            j = (_centre_of(lines)[1] - c0) / h
            cov = cov + var * np.outer(j, j)
    return cov
