"""Tie points between overlapping photos of one facade: features, pairwise matches, tracks.

Per photo (:func:`detect`, or :func:`detect_reduced` on a grey image already decoded at a
reduced size): SIFT (OpenCV) on a reduced image whose longest side is at most
:data:`REDUCED_SIDE` pixels (:func:`reduced`), keypoints at least :data:`BORDER_PX` inside the
photo and inside its mask (sky, a user's mask), inside the calibration's valid region, and
undistorted. A feature keeps no image: the photo's full resolution is needed again only for
the refinement.

Per pair (:func:`match_pair`): nearest neighbours of the descriptors with Lowe's ratio test
(:data:`RATIO`) and a cross-check (each match is the best of both photos' features), either
over all features or, given a predicted pair homography, only among the features of photo b
within ``radius_px`` of where each feature of photo a is predicted (guided matching: a
repeated window one bay away is then never a candidate). The pair model is a homography
between the undistorted photos (exact for a plane) estimated by MAGSAC++
(``cv2.USAC_MAGSAC``); :func:`pair_model` also returns a second hypothesis from the matches
the first left out, so that a model shifted by a repeated element can be exchanged for the
true one (:mod:`rectify.block.overlap`). The inliers are bucketed (:func:`bucket`): at most
:data:`PER_CELL` per cell of a :data:`BUCKETS` grid over photo a, the best matches first, so
the ties spread over the overlap.

Tracks (:func:`tracks`): the matched features of all accepted pairs joined by union-find; a
track that holds two different features of one photo is dropped. Each observation of a track
other than its anchor (its feature in the first photo) is then refined at full resolution
(:func:`refine`): the anchor's neighbourhood, warped into the other photo by the local affine
of the pair model (through both lenses), is matched by normalised cross-correlation within a
few pixels of its predicted position, the peak located to sub-pixel by a parabola; a match
with a correlation under :data:`MIN_NCC` is dropped. The refinement is split so that each
photo's full-resolution grey image is needed once and alone (:func:`refine_plan`: where to
look, from the geometry only; :func:`cut_templates` from photo a and :func:`cut_windows` from
photo b, small arrays; :func:`correlate`); :func:`refine` runs them on two images in memory.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

#: Longest side of the decode SIFT runs on, pixels (keypoints are mapped back to full resolution).
REDUCED_SIDE = 2000
#: Most SIFT features per photo.
MAX_FEATURES = 8000
#: Lowe's ratio: best / second-best descriptor distance must be below this.
RATIO = 0.8
#: Features closer than this to the photo's edge are not used, full-resolution pixels.
BORDER_PX = 8
#: Bucketing grid over photo a (columns, rows) and most ties kept per cell.
BUCKETS = (12, 8)
PER_CELL = 4
#: Half-size of the correlation template, full-resolution pixels.
TEMPLATE_HALF = 8
#: Smallest accepted correlation of a refined tie.
MIN_NCC = 0.7
#: Fewest MAGSAC inliers for a pair to count as overlapping.
MIN_INLIERS = 12
#: A second hypothesis counts only when it maps its ties this many pixels (median) away from the first.
DISTINCT_PX = 20.0


@dataclass(frozen=True, eq=False)
class Features:
    """The SIFT features of one photo.

    xy : (N, 2) raw photo pixels (full resolution); undistorted : (N, 2) undistorted pixels;
    descriptors : (N, 128) float32; reduced_by : the factor of the decode SIFT ran on (>= 1).
    """

    xy: np.ndarray
    undistorted: np.ndarray
    descriptors: np.ndarray
    reduced_by: float

    def __len__(self) -> int:
        return len(self.xy)


@dataclass(frozen=True, eq=False)
class PairModel:
    """The matches of a pair (a, b) and its MAGSAC homography.

    H : (3, 3) undistorted a -> undistorted b; ia, ib : (K,) feature indices of the inliers;
    ua, ub : (K, 2) their undistorted pixels in a and b;
    score : (K,) descriptor distance (smaller is better); alternative : a second hypothesis
    from the matches the first left out, or None; guided : matched around a prediction.
    """

    a: int
    b: int
    H: np.ndarray
    ia: np.ndarray
    ib: np.ndarray
    ua: np.ndarray
    ub: np.ndarray
    score: np.ndarray
    n_matches: int
    alternative: PairModel | None = None
    guided: bool = False

    @property
    def n(self) -> int:
        return len(self.ia)


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 grey of a BGR or grey photo of any depth."""
    img = image
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    if img.dtype == np.uint16:
        return (img // 257).astype(np.uint8)
    return np.clip(np.rint(img.astype(np.float64) * 255.0), 0, 255).astype(np.uint8)


def reduction(size: tuple[int, int]) -> float:
    """The factor (>= 1) SIFT's image is reduced by for a photo of ``size`` (width, height) pixels."""
    return max(1.0, max(size) / REDUCED_SIDE)


def reduced(gray: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The (h, w) uint8 image SIFT runs on for a photo of full ``size`` (width, height): ``gray``,
    the photo's grey image at full size or already reduced (a JPEG decoded at 1/2, 1/4 or 1/8),
    resized to the photo's size over :func:`reduction` (box-averaged)."""
    w, h = size
    f = reduction(size)
    target = (round(w / f), round(h / f))
    if (gray.shape[1], gray.shape[0]) == target:
        return gray
    return cv2.resize(gray, target, interpolation=cv2.INTER_AREA)


def detect(image: np.ndarray, camera, mask: np.ndarray | None = None, max_features: int = MAX_FEATURES) -> Features:
    """SIFT features of one photo (module docstring).

    image : (H, W[, 3]) the decoded photo (raw frame, full resolution); camera : its fitted
    :class:`rectify.camera.BrownCamera`; mask : optional (H, W) bool or uint8, nonzero where ties may be.
    """
    gray = to_gray(image)
    size = (gray.shape[1], gray.shape[0])
    return detect_reduced(reduced(gray, size), size, camera, mask, max_features)


def detect_reduced(
    small: np.ndarray, size: tuple[int, int], camera, mask: np.ndarray | None = None, max_features: int = MAX_FEATURES
) -> Features:
    """SIFT features of one photo from ``small`` (h, w) uint8, its grey image as :func:`reduced`
    makes it; size : the photo's full (width, height); camera, mask as :func:`detect`."""
    w, h = size
    f = reduction(size)
    sift = cv2.SIFT_create(nfeatures=int(max_features))  # type: ignore[attr-defined]
    kps, desc = sift.detectAndCompute(small, None)
    if not kps:
        return Features(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 128), np.float32), f)
    xy = (np.array([k.pt for k in kps], np.float64) + 0.5) * f - 0.5
    keep = (xy[:, 0] >= BORDER_PX) & (xy[:, 1] >= BORDER_PX) & (xy[:, 0] <= w - 1 - BORDER_PX)
    keep &= xy[:, 1] <= h - 1 - BORDER_PX
    if mask is not None:
        m = np.asarray(mask)
        keep &= (
            m[np.clip(np.rint(xy[:, 1]).astype(int), 0, h - 1), np.clip(np.rint(xy[:, 0]).astype(int), 0, w - 1)] > 0
        )
    keep &= np.asarray(camera.valid_distorted(xy), bool)
    xy, desc = xy[keep], np.asarray(desc, np.float32)[keep]
    uu = camera.undistort(xy) if len(xy) else xy
    return Features(xy, uu, desc, f)


def _best_two(dist: np.ndarray, rows: np.ndarray, cols: np.ndarray, n_rows: int):
    """Per row index the best column, its distance and the second-best distance, over the
    sparse candidate list (rows, cols, dist); rows without a candidate get col -1."""
    order = np.lexsort((dist, rows))
    rows, cols, dist = rows[order], cols[order], dist[order]
    first = np.ones(len(rows), bool)
    first[1:] = rows[1:] != rows[:-1]
    best_col = np.full(n_rows, -1)
    best_d = np.full(n_rows, np.inf)
    second = np.full(n_rows, np.inf)
    best_col[rows[first]] = cols[first]
    best_d[rows[first]] = dist[first]
    nxt = np.flatnonzero(first) + 1
    ok = nxt < len(rows)
    ok[ok] &= ~first[nxt[ok]]
    second[rows[np.flatnonzero(first)[ok]]] = dist[nxt[ok]]
    return best_col, best_d, second


def _candidates(fa: Features, fb: Features, predicted: np.ndarray | None, radius_px: float, allowed=None):
    """Candidate (ia, ib, descriptor distance) lists: all pairs' two nearest neighbours, or
    the features of b within ``radius_px`` of the predicted positions of the ``allowed``
    (bool over fa, None: all) features of a."""
    if predicted is None:
        bf = cv2.BFMatcher(cv2.NORM_L2)
        out = []
        for qa, qb, flip in ((fa, fb, False), (fb, fa, True)):
            knn = bf.knnMatch(qa.descriptors, qb.descriptors, k=2)
            for m in knn:
                for x in m:
                    out.append((x.trainIdx, x.queryIdx, x.distance) if flip else (x.queryIdx, x.trainIdx, x.distance))
        arr = np.array(out, float).reshape(-1, 3)
        ia, ib, d = arr[:, 0].astype(int), arr[:, 1].astype(int), arr[:, 2]
        pairs = np.unique(np.column_stack([ia, ib, np.round(d, 3)]), axis=0)
        return pairs[:, 0].astype(int), pairs[:, 1].astype(int), pairs[:, 2]
    pred = cv2.perspectiveTransform(fa.undistorted.reshape(-1, 1, 2), predicted).reshape(-1, 2)
    tree = cKDTree(fb.undistorted)
    ok = np.asarray(np.isfinite(pred).all(axis=1), bool)
    if allowed is not None:
        ok &= np.asarray(allowed, bool)
    lists = tree.query_ball_point(np.where(ok[:, None], pred, 1e12), r=radius_px)
    ia = np.repeat(np.arange(len(fa)), [len(x) for x in lists])
    ib = np.array([j for x in lists for j in x], int)
    if not len(ia):
        return ia, ib, np.zeros(0)
    d = np.linalg.norm(fa.descriptors[ia] - fb.descriptors[ib], axis=1)
    return ia, ib, d


def match(fa: Features, fb: Features, predicted: np.ndarray | None = None, radius_px: float = 40.0, allowed=None):
    """Ratio-tested, cross-checked matches (ia (K,), ib (K,), distance (K,)) of a pair;
    ``predicted`` (3, 3) undistorted a -> undistorted b restricts them (module docstring),
    and ``allowed`` (bool over fa) to those features of a."""
    if len(fa) < 2 or len(fb) < 2:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    ia, ib, d = _candidates(fa, fb, predicted, radius_px, allowed)
    if not len(ia):
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    a_best, a_d, a_2nd = _best_two(d, ia, ib, len(fa))
    b_best, _, b_2nd = _best_two(d, ib, ia, len(fb))
    rows = np.flatnonzero(a_best >= 0)
    cols = a_best[rows]
    keep = (b_best[cols] == rows) & (a_d[rows] < RATIO * a_2nd[rows])
    keep &= a_d[rows] < RATIO * b_2nd[cols]
    return rows[keep], cols[keep], a_d[rows[keep]]


def _apply(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return cv2.perspectiveTransform(np.asarray(pts, np.float64).reshape(-1, 1, 2), H).reshape(-1, 2)


def _magsac(pa: np.ndarray, pb: np.ndarray, thr: float):
    if len(pa) < 8:
        return None, np.zeros(len(pa), bool)
    H, inl = cv2.findHomography(pa, pb, cv2.USAC_MAGSAC, thr, maxIters=10000, confidence=0.9999)
    if H is None or inl is None:
        return None, np.zeros(len(pa), bool)
    return H / H[2, 2], inl.ravel().astype(bool)


def pair_model(
    a: int,
    b: int,
    fa: Features,
    fb: Features,
    predicted: np.ndarray | None = None,
    radius_px: float = 40.0,
    allowed=None,
) -> PairModel | None:
    """The pair's MAGSAC homography and inliers (with a second hypothesis when unguided), or
    None when fewer than :data:`MIN_INLIERS` matches agree; ``allowed`` as :func:`match`."""
    ia, ib, d = match(fa, fb, predicted, radius_px, allowed)
    pa, pb = fa.undistorted[ia], fb.undistorted[ib]
    thr = 1.5 * max(fa.reduced_by, fb.reduced_by)
    H, inl = _magsac(pa, pb, thr)
    if H is None or inl.sum() < MIN_INLIERS:
        return None
    alt = None
    if predicted is None:
        rest = ~inl
        H2, inl2 = _magsac(pa[rest], pb[rest], thr)
        if H2 is not None and inl2.sum() >= MIN_INLIERS:
            k = np.flatnonzero(rest)[inl2]
            apart = np.median(np.hypot(*(_apply(H2, pa[k]) - _apply(H, pa[k])).T))
            if apart > DISTINCT_PX:
                alt = PairModel(a, b, H2, ia[k], ib[k], pa[k], pb[k], d[k], len(ia))
    return PairModel(a, b, H, ia[inl], ib[inl], pa[inl], pb[inl], d[inl], len(ia), alt, guided=predicted is not None)


def bucket(model: PairModel, fa: Features, size: tuple[int, int], per_cell: int = PER_CELL) -> PairModel:
    """The model with at most ``per_cell`` inliers per :data:`BUCKETS` cell of photo a
    (``size`` its (width, height)), the smallest descriptor distance first."""
    w, h = size
    cx = np.clip((fa.xy[model.ia, 0] / w * BUCKETS[0]).astype(int), 0, BUCKETS[0] - 1)
    cy = np.clip((fa.xy[model.ia, 1] / h * BUCKETS[1]).astype(int), 0, BUCKETS[1] - 1)
    cell = cy * BUCKETS[0] + cx
    order = np.lexsort((model.score, cell))
    rank = np.zeros(len(order), int)
    sc = cell[order]
    start = np.r_[0, np.flatnonzero(sc[1:] != sc[:-1]) + 1]
    run = np.repeat(start, np.diff(np.r_[start, len(sc)]))
    rank[order] = np.arange(len(order)) - run
    k = np.flatnonzero(rank < per_cell)
    m = model
    return PairModel(m.a, m.b, m.H, m.ia[k], m.ib[k], m.ua[k], m.ub[k], m.score[k], m.n_matches, None, m.guided)


class _UnionFind:
    def __init__(self):
        self.parent: dict = {}

    def find(self, x):
        p = self.parent.setdefault(x, x)
        while p != self.parent[p]:
            self.parent[p] = self.parent[self.parent[p]]
            p = self.parent[p]
        self.parent[x] = p
        return p

    def union(self, x, y):
        rx, ry = self.find(x), self.find(y)
        if rx != ry:
            self.parent[max(rx, ry)] = min(rx, ry)


def tracks(models: list[PairModel]) -> list[dict[int, int]]:
    """Tracks over the accepted pairs: each a dict photo -> feature index (two photos or
    more), sorted by their first photo; tracks holding two features of one photo are dropped."""
    uf = _UnionFind()
    for m in models:
        for i, j in zip(m.ia.tolist(), m.ib.tolist()):
            uf.union((m.a, i), (m.b, j))
    groups: dict = {}
    for node in list(uf.parent):
        groups.setdefault(uf.find(node), []).append(node)
    out = []
    for nodes in groups.values():
        photos = [p for p, _ in nodes]
        if len(set(photos)) != len(photos) or len(nodes) < 2:
            continue
        out.append(dict(sorted(nodes)))
    out.sort(key=lambda t: (min(t), t[min(t)]))
    return out


def _local_affine(camera_a, camera_b, H: np.ndarray, xa: np.ndarray, step: float) -> np.ndarray:
    """(N, 2, 3) affine maps raw a -> raw b near each raw a pixel xa (N, 2) through the
    undistortion of a, H (undistorted a -> b) and the distortion of b (finite differences)."""
    n = len(xa)
    probe = np.concatenate([xa, xa + [step, 0.0], xa + [0.0, step]])
    ua = camera_a.undistort(probe)
    ub = cv2.perspectiveTransform(ua.reshape(-1, 1, 2), H).reshape(-1, 2)
    xb = camera_b.distort(ub)
    c, dx, dy = xb[:n], (xb[n : 2 * n] - xb[:n]) / step, (xb[2 * n :] - xb[:n]) / step
    A = np.stack([dx, dy], axis=2)  # (N, 2, 2) columns d(xb)/d(xa_x), d(xb)/d(xa_y)
    t = c - np.einsum("nij,nj->ni", A, xa)
    return np.concatenate([A, t[:, :, None]], axis=2)


def _subpixel(r: np.ndarray, i: int, j: int) -> tuple[float, float]:
    """Parabola-fitted peak offset (dx, dy) of the correlation surface r at its maximum (i row, j col)."""

    def fit(m1, c0, p1):
        den = m1 - 2 * c0 + p1
        return 0.0 if abs(den) < 1e-12 else float(np.clip(0.5 * (m1 - p1) / den, -0.5, 0.5))

    dx = fit(r[i, j - 1], r[i, j], r[i, j + 1]) if 0 < j < r.shape[1] - 1 else 0.0
    dy = fit(r[i - 1, j], r[i, j], r[i + 1, j]) if 0 < i < r.shape[0] - 1 else 0.0
    return dx, dy


@dataclass(frozen=True, eq=False)
class RefinePlan:
    """Where the refinement of N ties of a pair (a, b) looks, from the geometry alone.

    xa : (N, 2) raw pixels of a; A : (N, 2, 3) the local affine maps raw a -> raw b at them;
    box : (N, 4) int search window (x0, y0, x1, y1) in raw b (x1, y1 exclusive); usable : (N,)
    bool, a finite prediction; half : the template's half-size, pixels.
    """

    xa: np.ndarray
    A: np.ndarray
    box: np.ndarray
    usable: np.ndarray
    half: int

    def __len__(self) -> int:
        return len(self.xa)

    @property
    def window(self) -> int:
        """The side of each search window, pixels."""
        return int(self.box[0, 2] - self.box[0, 0]) if len(self.box) else 0


def refine_plan(camera_a, camera_b, H: np.ndarray, xa: np.ndarray, search: float) -> RefinePlan:
    """The :class:`RefinePlan` of the raw pixels xa (N, 2) of photo a in photo b: H (3, 3)
    undistorted a -> undistorted b; search : pixels around the prediction."""
    xa = np.asarray(xa, np.float64).reshape(-1, 2)
    h = TEMPLATE_HALF
    n = len(xa)
    A = _local_affine(camera_a, camera_b, H, xa, float(h)) if n else np.zeros((0, 2, 3))
    pred = np.einsum("nij,nj->ni", A[:, :, :2], xa) + A[:, :, 2] if n else np.zeros((0, 2))
    usable: np.ndarray = np.asarray(np.isfinite(pred).all(axis=1) & np.isfinite(A).all(axis=(1, 2)), bool)
    s = int(np.ceil(search))
    corner = np.floor(np.where(usable[:, None], pred, 0.0)).astype(int).reshape(-1, 2) - h - s
    box = np.hstack([corner, corner + 2 * (h + s) + 2])
    return RefinePlan(xa, A, box, usable, h)


def cut_templates(gray_a: np.ndarray, plan: RefinePlan) -> np.ndarray:
    """(N, 2h + 1, 2h + 1) the templates of photo a's grey image (H, W) uint8: each anchor's
    neighbourhood resampled onto b's pixel grid by the inverse local affine (zeros where unusable)."""
    h = plan.half
    out = np.zeros((len(plan), 2 * h + 1, 2 * h + 1), gray_a.dtype)
    grid = np.arange(-h, h + 1, dtype=np.float64)
    g = np.stack(np.meshgrid(grid, grid))
    for k in np.flatnonzero(plan.usable):
        # template pixel (i, j) <-> b position pred + (j - h, i - h) <-> a position by Ainv
        qa = plan.xa[k][:, None, None] + np.einsum("ij,jkl->ikl", np.linalg.inv(plan.A[k][:, :2]), g)
        out[k] = cv2.remap(gray_a, qa[0].astype(np.float32), qa[1].astype(np.float32), cv2.INTER_LINEAR)
    return out


def cut_windows(gray_b: np.ndarray, plan: RefinePlan) -> tuple[np.ndarray, np.ndarray]:
    """((N, S, S) the search windows of photo b's grey image (H, W), (N,) bool inside the photo)."""
    hb, wb = gray_b.shape[:2]
    S = plan.window
    out = np.zeros((len(plan), S, S), gray_b.dtype)
    x0, y0, x1, y1 = plan.box.T if len(plan) else (np.zeros(0, int),) * 4
    inside = plan.usable & (x0 >= 0) & (y0 >= 0) & (x1 <= wb) & (y1 <= hb)
    for k in np.flatnonzero(inside):
        out[k] = gray_b[y0[k] : y1[k], x0[k] : x1[k]]
    return out, inside


def correlate(plan: RefinePlan, templates: np.ndarray, windows: np.ndarray, inside: np.ndarray):
    """Each template matched by NCC in its window, the peak located to sub-pixel: (xb (N, 2)
    raw pixels of b, ok (N,) bool, ncc (N,)); a peak on the window's edge or under
    :data:`MIN_NCC` is not ok."""
    n, h = len(plan), plan.half
    out, ok, ncc = np.full((n, 2), np.nan), np.zeros(n, bool), np.zeros(n)
    for k in np.flatnonzero(inside):
        tmpl = templates[k]
        if tmpl.std() < 1.0:
            continue
        r = cv2.matchTemplate(windows[k], tmpl, cv2.TM_CCOEFF_NORMED)
        i, j = np.unravel_index(int(np.argmax(r)), r.shape)
        if not (0 < i < r.shape[0] - 1 and 0 < j < r.shape[1] - 1) or r[i, j] < MIN_NCC:
            continue
        dx, dy = _subpixel(r, int(i), int(j))
        x0, y0 = plan.box[k, 0], plan.box[k, 1]
        out[k] = (x0 + j + dx + h, y0 + i + dy + h)
        ok[k], ncc[k] = True, float(r[i, j])
    return out, ok, ncc


def refine(gray_a: np.ndarray, gray_b: np.ndarray, camera_a, camera_b, H: np.ndarray, xa: np.ndarray, search: float):
    """Full-resolution positions in photo b of the raw pixels xa (N, 2) of photo a: the
    anchor's template warped by the pair's local affine, matched by NCC within ``search``
    pixels of the prediction. gray_a, gray_b : (H, W) uint8 full-resolution grey images
    (:func:`to_gray`). Returns (xb (N, 2) raw pixels of b, ok (N,) bool, ncc (N,))."""
    plan = refine_plan(camera_a, camera_b, H, xa, search)
    windows, inside = cut_windows(gray_b, plan)
    return correlate(plan, cut_templates(gray_a, plan), windows, inside)
