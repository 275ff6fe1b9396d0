"""Propose facade lines from detected line segments, for :func:`rectify.geometric.solve_from_lines`.

Pipeline (:func:`line_proposal`; :func:`propose_lines` returns only the lines):

1. Segments: OpenCV's Line Segment Detector (von Gioi et al. 2012, ``cv2.createLineSegmentDetector``)
   on the grey photo; where the build lacks it, probabilistic Hough (``cv2.HoughLinesP``) on
   Canny edges. Fragments shorter than a quarter of ``min_length_px`` are dropped.
2. Undistortion: the end points are undistorted with the camera (when given), so that a
   straight facade edge is straight; all grouping works in undistorted pixels.
3. Merging: fragments of one edge (broken at a mullion, a target, a stain) are joined when
   their directions agree within ``MERGE_ANGLE_DEG``, every end point lies within
   ``MERGE_OFFSET_PX`` of the joint line, and the gap between them is below 10 % of the
   image diagonal. The joint segment is the total-least-squares line of the fragments'
   end points, cut at the extreme projections.
4. Vanishing points: RANSAC (seeded, deterministic) on pairs of segments, v = l_i x l_j;
   a segment is an inlier when the line from its midpoint to v is within ``RANSAC_ANGLE_DEG``
   of its own direction; the score is the inliers' total length. The first VP takes its
   inliers away, the second is searched among the rest (with a calibrated camera it must
   also be nearly orthogonal to the first: (K^-1 v1) . (K^-1 v2) ~ 0, within 10 deg). Each VP is
   then refined by the length-weighted least squares of :mod:`rectify.geometric.lines` and
   segments whose end points miss the line through their midpoint and the VP by more than
   ``max_residual_px`` are rejected (twice: refine, reject, refine).
5. Labels: the family whose VP lies nearer the image horizontal -- the direction from the
   principal point to the VP (or of the VP itself when it is at infinity), in the photo as
   *displayed* (EXIF ``orientation``) -- is "h", the other "v". A facade seen from below
   still labels correctly: its verticals converge to a VP far above, straight up from the
   centre, its horizontals to one far to the side. The rule fails only for a photo rolled
   by about 45 degrees.
6. Selection: the longest lines of each family, half of ``max_lines`` each (what one family
   cannot fill goes to the other); fewer than 2 in either family raises :class:`ImageError`.

The lines returned carry their end points in raw photo pixels (the undistorted end
points of a merged segment distorted back with the camera), the frame
:func:`rectify.formats.lines_csv.read_lines` and :func:`solve_from_lines` take.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import NamedTuple

import cv2
import numpy as np

from rectify.atomic import write_bytes_atomic
from rectify.camera import BrownCamera
from rectify.errors import ImageError, OutputError, SettingsError
from rectify.formats.photo import display_matrix
from rectify.geometric.inputs import FacadeLine
from rectify.geometric.lines import vanishing_point
from rectify.homography import hartley_normalisation

MIN_LENGTH_FRACTION = 0.03  # default min_length_px: 3 % of the image diagonal
MERGE_ANGLE_DEG = 1.5
MERGE_OFFSET_PX = 1.5
MERGE_GAP_FRACTION = 0.10
RANSAC_ANGLE_DEG = 1.0
RANSAC_ITERATIONS = 800
MAX_RESIDUAL_PX = 1.5
ORTHOGONAL_TOL_DEG = 10.0
HAND_HINT = "mark lines by hand (a lines CSV id,x1_px,y1_px,x2_px,y2_px,direction)"


class LineProposal(NamedTuple):
    """Result of :func:`line_proposal`.

    lines : proposed FacadeLine list ("h" first, each family longest first), raw photo px
    detector : "lsd" or "hough"; n_segments : detected fragments kept (length >= min_length/4)
    n_merged : segments after merging that are at least ``min_length_px`` long
    vanishing_points : {"h": (3,), "v": (3,)} homogeneous undistorted px, unit norm
    residual_px : {"h": (Nh,), "v": (Nv,)} end point residuals of the kept lines, px
    n_candidates : {"h": int, "v": int} inliers before the ``max_lines`` cut
    """

    lines: list
    detector: str
    n_segments: int
    n_merged: int
    vanishing_points: dict
    residual_px: dict
    n_candidates: dict


# ============================================================================ detection
def _grey_u8(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        if img.shape[2] == 4:
            img = img[:, :, :3]
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.shape[2] == 3 else img[:, :, 0]
    if img.ndim != 2 or img.size == 0:
        raise ImageError(f"line detection needs a grey (h, w) or BGR (h, w, 3) image, got shape {np.shape(image)}")
    if img.dtype != np.uint8:
        f = img.astype(np.float64)
        lo, hi = np.nanpercentile(f, [0.5, 99.5]) if np.isfinite(f).any() else (0.0, 0.0)
        f = np.zeros_like(f) if hi <= lo else np.clip((f - lo) / (hi - lo) * 255.0, 0, 255)
        img = np.nan_to_num(f).astype(np.uint8)
    return img


def detect_segments(grey: np.ndarray) -> tuple[np.ndarray, str]:
    """(N, 4) float64 segments (u1, v1, u2, v2) in photo px, and the detector's name."""
    try:
        lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    except (cv2.error, AttributeError):  # builds where LSD is missing (patent era) or stubbed
        lsd = None
    if lsd is not None:
        found = lsd.detect(grey)[0]
        return (np.zeros((0, 4)) if found is None else found.reshape(-1, 4).astype(np.float64)), "lsd"
    edges = cv2.Canny(cv2.GaussianBlur(grey, (5, 5), 1.0), 50, 150)
    diag = math.hypot(*grey.shape)
    hough = cv2.HoughLinesP(edges, 1, np.pi / 720, 50, minLineLength=0.01 * diag, maxLineGap=3)
    return (np.zeros((0, 4)) if hough is None else hough.reshape(-1, 4).astype(np.float64)), "hough"


# ============================================================================ merging
def _tls_line(pts: np.ndarray, w: np.ndarray):
    """Weighted total least squares line through pts (N, 2): (centroid (2,), unit direction (2,))."""
    c = (pts * w[:, None]).sum(0) / w.sum()
    d = pts - c
    _, _, Vt = np.linalg.svd(d * np.sqrt(w)[:, None], full_matrices=False)
    return c, Vt[0]


def merge_collinear(
    seg: np.ndarray, max_gap_px: float, angle_deg: float = MERGE_ANGLE_DEG, offset_px: float = MERGE_OFFSET_PX
) -> np.ndarray:
    """Join collinear fragments. seg (N, 4) px -> (M, 4) px, M <= N, longest first."""
    seg = np.asarray(seg, np.float64).reshape(-1, 4)
    cos_tol = math.cos(math.radians(angle_deg))
    for _ in range(3):  # a joint segment may now reach further fragments
        length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
        order = np.argsort(-length)
        groups: list[list[int]] = []
        lines: list[tuple[np.ndarray, np.ndarray, float, float]] = []  # centroid, dir, t_min, t_max
        for i in order:
            p, q = seg[i, :2], seg[i, 2:]
            d = (q - p) / length[i]
            joined = False
            for g, (c, u, t0, t1) in enumerate(lines):
                if abs(float(d @ u)) < cos_tol:
                    continue
                n = np.array([-u[1], u[0]])
                if max(abs(float((p - c) @ n)), abs(float((q - c) @ n))) > offset_px:
                    continue
                tp, tq = sorted((float((p - c) @ u), float((q - c) @ u)))
                if tp > t1 + max_gap_px or tq < t0 - max_gap_px:
                    continue
                groups[g].append(i)
                pts = np.vstack([seg[groups[g], :2], seg[groups[g], 2:]])
                w = np.r_[length[groups[g]], length[groups[g]]]
                c2, u2 = _tls_line(pts, w)
                t = (pts - c2) @ u2
                lines[g] = (c2, u2, float(t.min()), float(t.max()))
                joined = True
                break
            if not joined:
                groups.append([i])
                lines.append(((p + q) / 2, d, -length[i] / 2, length[i] / 2))
        new = np.array([np.r_[c + t0 * u, c + t1 * u] for c, u, t0, t1 in lines]).reshape(-1, 4)
        if len(new) == len(seg):
            seg = new
            break
        seg = new
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    return seg[np.argsort(-length)]


# ============================================================================ vanishing points
def _homogeneous_lines(seg: np.ndarray) -> np.ndarray:
    n = len(seg)
    L = np.cross(np.c_[seg[:, :2], np.ones(n)], np.c_[seg[:, 2:], np.ones(n)])
    return L / np.linalg.norm(L, axis=1, keepdims=True)


def _angle_to_vp(seg: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N,) degrees between each segment and the line from its midpoint to the VP v (3,)."""
    d = seg[:, 2:] - seg[:, :2]
    mid = (seg[:, :2] + seg[:, 2:]) / 2
    to_v = v[:2][None] - mid * v[2]
    cross = np.abs(d[:, 0] * to_v[:, 1] - d[:, 1] * to_v[:, 0])
    dot = np.abs(np.einsum("ij,ij->i", d, to_v))
    return np.degrees(np.arctan2(cross, dot))


def _ransac_vp(seg, length, rng, K_inv=None, other=None, angle_deg=RANSAC_ANGLE_DEG, iterations=RANSAC_ITERATIONS):
    """Best VP (3,) of seg (N, 4) by inlier length; None when there are fewer than 2 segments.
    With K_inv and other (a VP), hypotheses not orthogonal to other are skipped."""
    n = len(seg)
    if n < 2:
        return None
    L = _homogeneous_lines(seg)
    p = length / length.sum()
    best, best_score = None, 0.0
    d_other = None
    if K_inv is not None and other is not None:
        d_other = K_inv @ other
        d_other /= np.linalg.norm(d_other)
    for _ in range(iterations):
        i, j = rng.choice(n, 2, replace=False, p=p)
        v = np.cross(L[i], L[j])
        nv = np.linalg.norm(v)
        if nv < 1e-12:
            continue
        v /= nv
        if d_other is not None:
            dv = K_inv @ v
            if abs(float(dv @ d_other)) / np.linalg.norm(dv) > math.sin(math.radians(ORTHOGONAL_TOL_DEG)):
                continue
        score = float(length[_angle_to_vp(seg, v) < angle_deg].sum())
        if score > best_score:
            best, best_score = v, score
    return best


def _refine(seg, v, max_residual_px, T):
    """Refine VP v on its inliers, reject by residual, refine again: (v, inlier mask, residuals)."""
    inl = _angle_to_vp(seg, v) < 2 * RANSAC_ANGLE_DEG
    res = np.full(len(seg), np.inf)
    for _ in range(3):
        if inl.sum() < 2:
            break
        v_new, r, _ = vanishing_point(seg[inl], T)
        res[:] = np.inf
        res[inl] = r
        v = v_new
        keep = res <= max_residual_px
        if (keep == inl).all():
            break
        inl = keep
    return v, inl, res


# ============================================================================ clipping to the photo
CLIP_SAMPLES = 65  # samples along a segment to find the part whose photo image lies in the frame
CLIP_BISECTIONS = 40  # bisection steps per cut end: to 2**-40 of the segment's length


def clip_to_photo(seg: np.ndarray, width: int, height: int, camera: BrownCamera | None = None) -> np.ndarray:
    """Clip undistorted segments to the part whose photo image lies inside the photo.

    seg : (N, 4) float -- undistorted px (u1, v1, u2, v2) (photo px when camera is None)
    width, height : photo size, px; inside is [0, width - 1] x [0, height - 1], pixel
        centres at integers (OpenCV), so every end point lies on a pixel of the photo
    camera : distorts the segment to photo px (its straight line is a curve there)
    Returns (N, 4) undistorted px: a segment wholly inside unchanged (bit for bit); one
    that crosses the frame cut along itself where its photo image crosses the frame (the
    longest inside run of CLIP_SAMPLES samples, each cut end refined by bisection, keeping
    the inside bracket); NaN where no sample lies inside.
    """
    seg = np.asarray(seg, np.float64).reshape(-1, 4)
    distort = camera.distort if camera is not None and camera.has_distortion else (lambda x: x)

    def point_at(rows, t):  # (1 - t) p + t q: exactly p at t = 0 and q at t = 1
        return (1.0 - t)[..., None] * seg[rows, :2] + t[..., None] * seg[rows, 2:]

    def inside(rows: np.ndarray, t: np.ndarray) -> np.ndarray:  # rows (k,), t (k, m) -> (k, m) bool
        q = np.asarray(distort(point_at(rows[:, None], t).reshape(-1, 2))).reshape(t.shape + (2,))
        return (q[..., 0] >= 0) & (q[..., 0] <= width - 1) & (q[..., 1] >= 0) & (q[..., 1] <= height - 1)

    t = np.linspace(0.0, 1.0, CLIP_SAMPLES)
    ok = inside(np.arange(len(seg)), np.broadcast_to(t, (len(seg), CLIP_SAMPLES)))
    rows, t_in, t_out = [], [], []  # one entry per end to cut
    out = seg.copy()
    for i in np.flatnonzero(~ok.all(axis=1)):
        edges = np.flatnonzero(np.diff(np.r_[0, ok[i].astype(np.int8), 0]))  # run starts, run ends
        if not len(edges):
            out[i] = np.nan
            continue
        k = int(np.argmax(edges[1::2] - edges[::2]))
        first, last = int(edges[2 * k]), int(edges[2 * k + 1]) - 1  # inside samples
        for j, (a, b) in enumerate(((first, first - 1), (last, last + 1))):
            if 0 <= b < CLIP_SAMPLES:
                rows.append((i, j))
                t_in.append(t[a])
                t_out.append(t[b])
            else:
                out[i, 2 * j : 2 * j + 2] = point_at(i, t[a])
    if rows:
        idx = np.array([r for r, _ in rows])
        lo, hi = np.array(t_in), np.array(t_out)  # bisection: lo inside the photo, hi outside
        for _ in range(CLIP_BISECTIONS):
            mid = 0.5 * (lo + hi)
            good = inside(idx, mid[:, None])[:, 0]
            lo, hi = np.where(good, mid, lo), np.where(good, hi, mid)
        for (i, j), tt in zip(rows, lo):
            out[i, 2 * j : 2 * j + 2] = point_at(i, tt)
    return out


def _horizontal_angle(v: np.ndarray, centre: np.ndarray, disp: np.ndarray) -> float:
    """Degrees (0..90) between the image horizontal (as displayed) and the direction to VP v."""
    d = disp @ (v[:2] - v[2] * centre)
    return math.degrees(math.atan2(abs(d[1]), abs(d[0])))


# ============================================================================ the proposal
def line_proposal(
    image: np.ndarray,
    camera: BrownCamera | None = None,
    *,
    min_length_px: float | None = None,
    max_lines: int = 40,
    max_residual_px: float = MAX_RESIDUAL_PX,
    orientation: int = 1,
    seed: int = 0,
) -> LineProposal:
    """Detect line segments in a raw photo and propose facade lines (see the module docstring).

    image : (h, w) grey or (h, w, 3) BGR, raw sensor frame (any of uint8, uint16, float)
    camera : calibration for the photo (fitted to its size), or None (no undistortion)
    min_length_px : shortest line kept, photo px (default 3 % of the image diagonal)
    max_lines : most lines returned in all (>= 4); max_residual_px : VP residual limit, px
    orientation : EXIF orientation, for "horizontal" as the photo is displayed
    Raises ImageError when fewer than 2 lines of either family are found, SettingsError
    for bad options, CameraError when the calibration does not fit the photo.
    """
    grey = _grey_u8(image)
    h_img, w_img = grey.shape
    diag = math.hypot(w_img, h_img)
    min_len = MIN_LENGTH_FRACTION * diag if min_length_px is None else float(min_length_px)
    if not (min_len > 0):
        raise SettingsError(f"min_length_px must be positive, got {min_length_px}")
    if int(max_lines) < 4:
        raise SettingsError(f"max_lines must be at least 4 (2 horizontal and 2 vertical), got {max_lines}")
    if not (max_residual_px > 0):
        raise SettingsError(f"max_residual_px must be positive, got {max_residual_px}")
    cam = camera.fit_to_image(w_img, h_img) if camera is not None else None
    seg, length, n_segments, detector = _merged_segments(grey, cam, min_len, diag)
    n_merged = len(seg)
    fail = (
        f"found {{}} line(s) horizontal and {{}} vertical on the facade among {n_segments} detected "
        f"segments (at least 2 of each, {min_len:.0f} px or longer, are needed); {HAND_HINT}, or lower "
        f"--min-length"
    )
    if n_merged < 4:
        raise ImageError(
            fail.format(0, 0)
            if n_merged == 0
            else f"only {n_merged} straight line(s) of {min_len:.0f} px or longer in the photo; {HAND_HINT}"
        )
    (vh, inh, resh), (vv, inv_, resv) = _two_families(
        seg, length, cam, max_residual_px, orientation, np.random.default_rng(seed), fail, (w_img, h_img)
    )
    # LSD and the joint lines may reach past the frame; rectify image refuses such ends
    seg = clip_to_photo(seg, w_img, h_img, cam)
    length = np.nan_to_num(np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]), nan=0.0)
    inh, inv_ = inh & (length >= min_len), inv_ & (length >= min_len)
    n_h, n_v = int(inh.sum()), int(inv_.sum())
    if n_h < 2 or n_v < 2:
        raise ImageError(fail.format(n_h, n_v))
    lines, residual = _longest_lines(seg, length, (inh, resh), (inv_, resv), int(max_lines), cam)
    return LineProposal(lines, detector, n_segments, n_merged, {"h": vh, "v": vv}, residual, {"h": n_h, "v": n_v})


def _merged_segments(grey: np.ndarray, cam, min_len: float, diag: float):
    """(segments (N, 4) undistorted px, their lengths, number detected, detector name): the
    detected segments (ends beyond the fold dropped), undistorted, merged, min_len or longer."""
    raw, detector = detect_segments(grey)
    raw = raw[np.hypot(raw[:, 2] - raw[:, 0], raw[:, 3] - raw[:, 1]) >= max(4.0, min_len / 4)]
    seg = raw
    if cam is not None and cam.has_distortion and len(raw):
        ends = raw.reshape(-1, 2)
        ok = cam.valid_distorted(ends).reshape(-1, 2).all(axis=1)  # beyond the fold: no undistortion
        seg = cam.undistort(raw[ok].reshape(-1, 2)).reshape(-1, 4)
    seg = merge_collinear(seg, MERGE_GAP_FRACTION * diag) if len(seg) else seg.reshape(0, 4)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    return seg[length >= min_len], length[length >= min_len], len(raw), detector


def _two_families(seg, length, cam, max_residual_px: float, orientation: int, rng, fail: str, size):
    """((vp, inliers, residuals) of the horizontal family, the same of the vertical one):
    two vanishing points by RANSAC and refinement, the second among the segments the first
    does not explain; "horizontal" is the one nearer the displayed photo's horizontal."""
    w_img, h_img = size
    K_inv = np.linalg.inv(cam.K) if cam is not None and cam.calibrated else None
    T = hartley_normalisation(np.vstack([seg[:, :2], seg[:, 2:]]))
    v1 = _ransac_vp(seg, length, rng)
    v1, in1, res1 = _refine(seg, v1, max_residual_px, T)
    rest = ~in1 & (_angle_to_vp(seg, v1) >= 2 * RANSAC_ANGLE_DEG)  # not near-inliers of the first VP either
    idx_rest = np.flatnonzero(rest)
    v2 = _ransac_vp(seg[idx_rest], length[idx_rest], rng, K_inv, v1)
    if v2 is None or in1.sum() < 2:
        raise ImageError(fail.format(int(in1.sum()), 0))
    v2, in2r, res2r = _refine(seg[idx_rest], v2, max_residual_px, T)
    in2 = np.zeros(len(seg), bool)
    in2[idx_rest] = in2r
    res2 = np.full(len(seg), np.inf)
    res2[idx_rest] = res2r
    centre = np.array([cam.cx, cam.cy]) if cam is not None else np.array([(w_img - 1) / 2, (h_img - 1) / 2])
    disp = display_matrix(orientation)
    fam = [(v1, in1, res1), (v2, in2, res2)]
    if _horizontal_angle(v2, centre, disp) < _horizontal_angle(v1, centre, disp):
        fam.reverse()
    return fam


def _longest_lines(seg, length, horizontal, vertical, max_lines: int, cam):
    """(FacadeLine list in raw photo px, residuals per family): the longest of each family,
    half of max_lines each, what one family cannot use going to the other.
    horizontal, vertical : (inliers (N,) bool, residuals (N,)) of each family."""
    (inh, resh), (inv_, resv) = horizontal, vertical
    ih = np.flatnonzero(inh)[np.argsort(-length[inh])]
    iv = np.flatnonzero(inv_)[np.argsort(-length[inv_])]
    half = max_lines // 2
    take_h = min(len(ih), max(half, max_lines - len(iv)))
    take_v = min(len(iv), max_lines - take_h)
    chosen = {"h": list(ih[:take_h]), "v": list(iv[:take_v])}
    lines, residual = [], {}
    for d, res in (("h", resh), ("v", resv)):
        idx = sorted(chosen[d], key=lambda i: -length[i])
        ends = seg[idx].reshape(-1, 2)
        photo = cam.distort(ends) if cam is not None and cam.has_distortion else ends
        photo = np.asarray(photo, np.float64).reshape(-1, 4)
        for k, e in enumerate(photo, 1):
            lines.append(FacadeLine(f"{d}{k:02d}", float(e[0]), float(e[1]), float(e[2]), float(e[3]), d))
        residual[d] = res[idx]
    return lines, residual


def propose_lines(
    image: np.ndarray,
    camera: BrownCamera | None = None,
    *,
    min_length_px: float | None = None,
    max_lines: int = 40,
    **kw,
) -> list[FacadeLine]:
    """Facade lines "h"/"v" proposed from the photo's line segments, raw photo px
    (:func:`line_proposal`'s ``lines``; same arguments)."""
    return line_proposal(image, camera, min_length_px=min_length_px, max_lines=max_lines, **kw).lines


# ============================================================================ output
H_BGR, V_BGR = (0, 140, 255), (255, 80, 0)  # orange horizontals, blue verticals


def draw_lines(image: np.ndarray, lines: Sequence[FacadeLine], thickness: int | None = None) -> np.ndarray:
    """A BGR uint8 copy of the photo with the lines drawn (h orange, v blue) and their ids."""
    grey = _grey_u8(image) if (np.asarray(image).dtype != np.uint8 or np.asarray(image).ndim == 2) else None
    out = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR) if grey is not None else np.ascontiguousarray(image[:, :, :3]).copy()
    t = thickness or max(1, round(math.hypot(*out.shape[:2]) / 700))
    for ln in lines:
        c = H_BGR if ln.direction == "h" else V_BGR
        p, q = (int(round(ln.u1)), int(round(ln.v1))), (int(round(ln.u2)), int(round(ln.v2)))
        cv2.line(out, p, q, c, t, cv2.LINE_AA)
        cv2.putText(
            out,
            ln.id,
            ((p[0] + q[0]) // 2 + 3, (p[1] + q[1]) // 2 - 3),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4 * t,
            c,
            max(1, t // 2),
            cv2.LINE_AA,
        )
    return out


def write_preview(path, image: np.ndarray, lines: Sequence[FacadeLine]) -> str:
    """Write :func:`draw_lines` as PNG/JPEG (by extension) atomically; return the path."""
    ext = os.path.splitext(os.fspath(path))[1].lower() or ".png"
    ok, buf = cv2.imencode(ext, draw_lines(image, lines))
    if not ok:
        raise OutputError(f"cannot write {path}: OpenCV cannot encode {ext}; use .png or .jpg")
    return write_bytes_atomic(path, buf.tobytes())
