"""Which photos of a block overlap, the block's first estimate, and the repetitive-structure check.

First estimate (:func:`first_estimate`). The pairwise homographies (undistorted a -> b, from
:func:`rectify.block.ties.pair_model`) of a maximum spanning tree (the pairs
:mod:`rectify.block.support` trusts first, then by inliers) chain
every photo of a connected group into the frame of its root, the photo with the most
control points; one projective transform from that frame to the facade is fitted to all the
group's control points (a point seen in several photos at the mean of its mapped pixels).
Each photo's first estimate is that transform times its chain. The datum rule: a group needs
at least :data:`MIN_CONTROL` distinct control points, no three on a line, wherever they lie in
its photos (the block's 8 projective parameters are fixed by 4 points); a group without them
is refused naming its photos and the number missing.

Repetitive structure. A facade repeats: a window matched to the next bay gives a pair
homography shifted by one bay, every tie consistent with it. Such a pair is caught twice:

1. while the estimate is made: when a control point lies more than :data:`SHIFT_TOL_PX`
   pixels from where the chained estimate puts it, each tree edge in turn is exchanged for
   the pair's second MAGSAC hypothesis or for the next best tree without it, and the
   configuration whose control points agree best is kept (a shift along the chain moves the
   control points beyond it by the shift);
2. after it: every pair's own model is compared with the control-predicted mapping between
   the two photos over their overlap; a pair off by more than :data:`SHIFT_TOL_PX` is rejected
   with the shift in metres, and the ties are matched again around the prediction (guided,
   within a radius much smaller than a bay), so no tie can join two different windows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from rectify.block.photos import BlockPhoto
from rectify.block.ties import PairModel
from rectify.errors import DegenerateError, PointsError
from rectify.homography import ProjectiveTransform

#: Control points a connected group of photos needs (the 8 parameters of a plane projectivity).
MIN_CONTROL = 4
#: A control point or a pair model off the estimate by more than this, photo pixels, reveals a shifted pair.
SHIFT_TOL_PX = 20.0
#: Share of a photo's area that must fall in another for the pair to be matched again, guided.
MIN_OVERLAP = 0.03


@dataclass
class Estimate:
    """The first estimate of a block: per photo its transform undistorted px -> facade metres
    (None when its group has no datum), the tree's models, and the pairs rejected with why."""

    transforms: list[ProjectiveTransform | None]
    tree: list[PairModel]
    groups: list[list[int]]
    rejected: list[dict] = field(default_factory=list)
    control_rms_px: float | None = None


def _spanning_tree(n: int, models: list[PairModel], banned=frozenset(), trusted=frozenset()) -> list[PairModel]:
    """Kruskal's maximum spanning forest over the pair models: the ``trusted`` pairs ((a, b)
    keys) first, then by inlier count."""
    parent = list(range(n))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    tree = []
    for m in sorted(models, key=lambda m: ((m.a, m.b) not in trusted, -m.n)):
        if (m.a, m.b) in banned:
            continue
        ra, rb = find(m.a), find(m.b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
            tree.append(m)
    return tree


def _groups(n: int, tree: list[PairModel]) -> list[list[int]]:
    adj: dict[int, list[int]] = {i: [] for i in range(n)}
    for m in tree:
        adj[m.a].append(m.b)
        adj[m.b].append(m.a)
    seen, out = set(), []
    for s in range(n):
        if s in seen:
            continue
        stack, comp = [s], []
        seen.add(s)
        while stack:
            x = stack.pop()
            comp.append(x)
            for y in adj[x]:
                if y not in seen:
                    seen.add(y)
                    stack.append(y)
        out.append(sorted(comp))
    return out


def _chains(root: int, tree: list[PairModel]) -> dict[int, np.ndarray]:
    """photo -> (3, 3) undistorted photo -> undistorted root, along the tree."""
    M = {root: np.eye(3)}
    todo = [root]
    while todo:
        p = todo.pop()
        for m in tree:
            for src, dst, H in ((m.a, m.b, m.H), (m.b, m.a, np.linalg.inv(m.H))):
                if src == p and dst not in M:
                    # H maps undistorted src -> dst; dst -> root is M[src] @ H^-1
                    M[dst] = M[p] @ np.linalg.inv(H)
                    todo.append(dst)
    return M


def _map(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    if not len(pts):
        return np.zeros((0, 2))
    return cv2.perspectiveTransform(np.asarray(pts, np.float64).reshape(-1, 1, 2), H).reshape(-1, 2)


def group_control(photos: list[BlockPhoto], group: list[int]) -> dict[str, tuple[float, float]]:
    """Distinct control points of a group of photos: id -> surveyed (X, Y)."""
    out: dict[str, tuple[float, float]] = {}
    for j in group:
        for p in photos[j].control:
            out.setdefault(p.id, (p.X, p.Y))
    return out


def _fit_group(photos: list[BlockPhoto], group: list[int], chains: dict[int, np.ndarray]):
    """(transform root px -> m, rms px of the control points in their photos, worst) of a group."""
    sums: dict[str, list] = {}
    for j in group:
        for pid, uu, p in zip(photos[j].control_ids, photos[j].control_uu, photos[j].control):
            sums.setdefault(pid, [[], (p.X, p.Y)])[0].append(_map(chains[j], uu[None])[0])
    ids = list(sums)
    src = np.array([np.mean(sums[i][0], axis=0) for i in ids])
    dst = np.array([sums[i][1] for i in ids], float)
    H = ProjectiveTransform.from_estimate(src, dst, ids=ids)
    err = []
    for j in group:
        if not photos[j].control:
            continue
        G = np.linalg.inv(H.params @ chains[j])
        pred = _map(G, photos[j].points.XY("control"))
        err.append(np.hypot(*(pred - photos[j].control_uu).T))
    e = np.concatenate(err) if err else np.zeros(1)
    return H, float(np.sqrt(np.mean(e**2))), float(e.max())


def datum_error(photos: list[BlockPhoto], group: list[int], n_control: int) -> PointsError:
    """The refusal of a group of photos without enough control (names its photos and the number missing)."""
    names = ", ".join(photos[j].name for j in group)
    missing = MIN_CONTROL - n_control
    if missing <= 0:
        return PointsError(
            f"the {n_control} control points of photos {names} lie nearly on one straight line (or the "
            "ties between the photos disagree with them): spread the control points over the block, "
            "with 4 of them near its corners, not all at one height"
        )
    if len(group) == len(photos):
        return PointsError(
            f"the block of photos {names} has {n_control} control point(s); a block needs at least "
            f"{MIN_CONTROL} distinct control points, no three on a line, over all its photos: measure "
            f"{missing} more"
        )
    which = "photo" if len(group) == 1 else "photos"
    return PointsError(
        f"{which} {names}: no path of ties to the control of the other photos, and {n_control} control "
        f"point(s) of {'its' if len(group) == 1 else 'their'} own ({MIN_CONTROL} needed): take a photo that "
        f"overlaps {'it' if len(group) == 1 else 'them'} and a neighbour, or measure {missing} more control "
        f"point(s) in {'it' if len(group) == 1 else 'them'}"
    )


def _configuration(photos, models, banned, swapped, trusted=frozenset()):
    """(tree, groups, per-group (root, chains, H, rms, worst)) of one choice of models."""
    use = [m.alternative if (m.a, m.b) in swapped and m.alternative is not None else m for m in models]
    tree = _spanning_tree(len(photos), use, banned, trusted - swapped)
    groups = _groups(len(photos), tree)
    fits = []
    for g in groups:
        control = group_control(photos, g)
        if len(control) < MIN_CONTROL:
            fits.append(None)
            continue
        root = max(g, key=lambda j: len(photos[j].control))
        chains = _chains(root, tree)
        try:
            fits.append((root, chains, *_fit_group(photos, g, chains)))
        except DegenerateError:
            fits.append(None)
    return tree, groups, fits


def _score(fits) -> float:
    worst = [f[4] for f in fits if f is not None]
    return max(worst) if worst else np.inf


def _key(tree, groups, fits) -> tuple:
    """Order of configurations: control within SHIFT_TOL_PX first, then the fewest photos
    without a datum, then the most ties in the tree (a group with just 4 control points fits
    them exactly and proves nothing), then the smallest worst control residual."""
    score = _score(fits)
    lost = sum(len(g) for g, f in zip(groups, fits) if f is None)
    return (not score <= SHIFT_TOL_PX, lost, -sum(m.n for m in tree), score)


def _search(photos, models, trusted):
    """(score, banned, swapped): the exchange of tree edges (one at a time, repeated while it
    helps) whose control points agree best."""
    banned: frozenset = frozenset()
    swapped: frozenset = frozenset()
    tree, groups, fits = _configuration(photos, models, banned, swapped, trusted)
    best = (_key(tree, groups, fits), banned, swapped, tree)
    for _ in range(len(models)):
        if best[0][0] is False:
            break
        improved = best
        for m in best[3]:
            key = (m.a, m.b)
            for b2, s2 in ((best[1] | {key}, best[2]), (best[1], best[2] | {key})):
                if key in s2 and m.alternative is None:
                    continue
                t2, g2, f2 = _configuration(photos, models, b2, s2, trusted)
                if _key(t2, g2, f2) < improved[0]:
                    improved = (_key(t2, g2, f2), b2, s2, t2)
        if improved is best:
            break
        best = improved
    return best[0][3], set(best[1]), set(best[2])


def _attach(photos, models, transforms) -> None:
    """Photos without an estimate joined to one with an estimate through a pair model (or its
    second hypothesis) that puts the photo's own control points where they were measured."""
    changed = True
    while changed:
        changed = False
        for m in models:
            for hyp in (m, m.alternative):
                if hyp is None:
                    continue
                for known, new, H in ((m.a, m.b, hyp.H), (m.b, m.a, np.linalg.inv(hyp.H))):
                    if transforms[known] is None or transforms[new] is not None or not photos[new].control:
                        continue
                    t = ProjectiveTransform(transforms[known].params @ np.linalg.inv(H))
                    pred = _map(np.linalg.inv(t.params), photos[new].points.XY("control"))
                    if np.hypot(*(pred - photos[new].control_uu).T).max() <= SHIFT_TOL_PX:
                        transforms[new] = t
                        changed = True


def _solo(photos, models) -> Estimate:
    """The fallback when no choice of pair models agrees with the control: each photo with
    enough control on its own, the others attached where their own control confirms it."""
    transforms: list[ProjectiveTransform | None] = [None] * len(photos)
    for j, p in enumerate(photos):
        if len(p.control) >= MIN_CONTROL:
            try:
                transforms[j] = ProjectiveTransform.from_estimate(
                    p.control_uu, p.points.XY("control"), ids=p.control_ids
                )
            except DegenerateError:
                pass
    _attach(photos, models, transforms)
    lost = [j for j, t in enumerate(transforms) if t is None]
    if lost:
        names = ", ".join(photos[j].name for j in lost)
        raise PointsError(
            f"photos {names}: no choice of the ties with the neighbouring photos puts the control points "
            f"within {SHIFT_TOL_PX:.0f} px of where they were measured: the facade repeats itself (identical "
            "bays), so the overlaps cannot be told apart, or a control point is wrong; check the control "
            f"points, or measure {MIN_CONTROL} control points in each of these photos"
        )
    return Estimate(transforms, [], [[j] for j in range(len(photos))])


def first_estimate(photos: list[BlockPhoto], models: list[PairModel], trusted=frozenset()) -> Estimate:
    """The block's first estimate from the pair models (module docstring), with the
    exchange of tree edges that a shifted pair needs; when none puts the control points
    within :data:`SHIFT_TOL_PX`, each photo from its own control (:func:`_solo`). trusted :
    the (a, b) keys of the models the tree takes first (:mod:`rectify.block.support`)."""
    score, banned, swapped = _search(photos, models, trusted)
    if not score <= SHIFT_TOL_PX and np.isfinite(score):
        est = _solo(photos, models)
        est.rejected = [r for m in models if (r := shift_rejection(photos, m, est.transforms))]
        return est
    tree, groups, fits = _configuration(photos, models, banned, swapped, trusted)
    transforms: list[ProjectiveTransform | None] = [None] * len(photos)
    rms = []
    for g, fit in zip(groups, fits):
        if fit is None:
            continue
        _, chains, H, r, _ = fit
        rms.append(r)
        for j in g:
            transforms[j] = ProjectiveTransform(H.params @ chains[j])
    rejected = [
        shift_rejection(photos, m, transforms) or _unverified(photos, m)
        for m in models
        if (m.a, m.b) in banned or (m.a, m.b) in swapped
    ]
    return Estimate(transforms, tree, groups, rejected, max(rms) if rms else None)


def _unverified(photos, m: PairModel) -> dict:
    """The rejection entry of a pair model left out because it moved the control points."""
    return {
        "photos": [photos[m.a].name, photos[m.b].name],
        "ties": int(m.n),
        "shift_m": None,
        "offset_px": None,
        "reason": "its ties move the control points of the block away from where they were measured "
        "(a repeated facade element matched to its neighbour, or photos that do not overlap)",
    }


def predicted_pair(transforms, a: int, b: int) -> np.ndarray | None:
    """(3, 3) undistorted a -> undistorted b through the facade, or None when either is unknown."""
    ta, tb = transforms[a], transforms[b]
    if ta is None or tb is None:
        return None
    P = np.linalg.inv(tb.params) @ ta.params
    return P / P[2, 2]


def shift_rejection(photos, m: PairModel, transforms) -> dict:
    """The rejection entry of a pair model that disagrees with the control-predicted
    overlap ({} when it agrees within :data:`SHIFT_TOL_PX`): photos, the shift in metres, why."""
    P = predicted_pair(transforms, m.a, m.b)
    if P is None or not m.n:
        return {}
    ua = m.ua
    d = _map(m.H, ua) - _map(P, ua)
    off = float(np.median(np.hypot(*d.T)))
    if off <= SHIFT_TOL_PX:
        return {}
    ta, tb = transforms[m.a], transforms[m.b]
    shift = tb(_map(m.H, ua)) - ta(ua)  # where b's model puts a's points minus where a sees them
    dX, dY = (float(v) for v in np.median(shift, axis=0))
    return {
        "photos": [photos[m.a].name, photos[m.b].name],
        "ties": int(m.n),
        "shift_m": [dX, dY],
        "offset_px": off,
        "reason": (
            f"the pair's ties fit a mapping shifted by {dX:+.3f}, {dY:+.3f} m ({off:.0f} px) against the "
            "overlap the control predicts: a repeated facade element (a window bay) matched to its "
            "neighbour (or photos that do not overlap); where they overlap, the ties are matched again around "
            "the prediction"
        ),
    }


def overlap_share(photos: list[BlockPhoto], transforms, a: int, b: int, n: int = 12) -> float:
    """Share of photo a's frame (an n x n grid of pixels) that photo b sees, by the estimates."""
    P = predicted_pair(transforms, a, b)
    if P is None:
        return 0.0
    wa, ha = photos[a].size
    wb, hb = photos[b].size
    gx, gy = np.meshgrid((np.arange(n) + 0.5) * wa / n, (np.arange(n) + 0.5) * ha / n)
    raw = np.column_stack([gx.ravel(), gy.ravel()])
    ok = photos[a].camera.valid_distorted(raw)
    ua = photos[a].camera.undistort(raw[ok])
    front = transforms[a].in_front(ua)
    ub = _map(P, ua[front])
    okb = photos[b].camera.valid_undistorted(ub) if hasattr(photos[b].camera, "valid_undistorted") else True
    xb = photos[b].camera.distort(ub)
    inside = (xb[:, 0] >= 0) & (xb[:, 1] >= 0) & (xb[:, 0] <= wb - 1) & (xb[:, 1] <= hb - 1) & okb
    return float(inside.sum()) / (n * n)
