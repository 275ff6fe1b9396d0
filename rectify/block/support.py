"""Whether a pair model is evidence of an overlap: its support and its ambiguity.

A photo with control of its own is placed where its control points agree (a pair model shifted
by a repeated window bay moves them by that bay, which :mod:`rectify.block.overlap` catches).
A photo without control rests on its pair models alone, and on a facade whose windows and
bricks repeat, two kinds of model prove nothing:

- **weak**: its inliers are a tiny share of the features of the overlap it claims. Identical
  windows fail Lowe's ratio test (each has its twins in the same photo), so photos that do not
  overlap at all still yield a dozen chance matches that one homography explains, shifted by
  some whole number of bays; such a model claims most of the frame and holds well under 1 % of
  its features, where a true overlap holds 30-55 % of them on the rendered facades of the tests
  (:data:`MIN_SUPPORT_SHARE` lies between, ten times the chance level);
- **ambiguous**: the matches it leaves out fit a second, different mapping (the pair's
  ``alternative``) nearly as well, as on a facade of identical bays, where every shift by a
  bay is as good as the next (:data:`AMBIGUOUS_RATIO`).

:func:`pair_support` measures one model; :func:`unverified_placement` finds, in the first
estimate's tree, an edge that places control-free photos on such a model and returns the
refusal naming them. The spanning tree takes trusted models first (:func:`pair_supports`
measures them all), so when such an edge is used no trusted model joins those photos to the
rest of the block.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rectify.block.photos import BlockPhoto
from rectify.block.ties import Features, PairModel
from rectify.errors import PointsError

#: A pair model must hold at least this share of the features in the overlap it claims.
MIN_SUPPORT_SHARE = 0.05
#: A second hypothesis with at least this share of the first's inliers makes a pair ambiguous.
AMBIGUOUS_RATIO = 0.4


@dataclass(frozen=True)
class PairSupport:
    """inliers : the model's; in_overlap : features of the poorer photo that the model maps
    into the other's frame; share : inliers / in_overlap; second : inliers of the second
    hypothesis (0 when none); swapped : the tree uses the second hypothesis."""

    inliers: int
    in_overlap: int
    second: int
    swapped: bool = False

    @property
    def share(self) -> float:
        return self.inliers / max(self.in_overlap, 1)

    @property
    def weak(self) -> bool:
        return self.share < MIN_SUPPORT_SHARE

    @property
    def ambiguous(self) -> bool:
        return self.swapped or (self.second > 0 and self.second >= AMBIGUOUS_RATIO * self.inliers)

    @property
    def trusted(self) -> bool:
        return not (self.weak or self.ambiguous)


def _mapped_inside(H: np.ndarray, f: Features, photo: BlockPhoto) -> int:
    """How many features f (undistorted pixels of one photo) H maps inside ``photo``'s frame."""
    if not len(f):
        return 0
    ua = np.asarray(f.undistorted, np.float64)
    H = H / H[2, 2]  # the origin (inside the frame) in front
    ub = cv2.perspectiveTransform(ua.reshape(-1, 1, 2), H).reshape(-1, 2)
    # beyond the pair's vanishing line the homography wraps round: those points are not in front
    good: np.ndarray = np.asarray(np.isfinite(ub).all(axis=1) & (ua @ H[2, :2] + H[2, 2] > 0), bool)
    w, h = photo.size
    xb = photo.camera.distort(np.where(good[:, None], ub, 0.0))
    inside = good & (xb[:, 0] >= 0) & (xb[:, 1] >= 0) & (xb[:, 0] <= w - 1) & (xb[:, 1] <= h - 1)
    return int(np.count_nonzero(inside))


def pair_support(photos: list[BlockPhoto], feats: list[Features], m: PairModel) -> PairSupport:
    """The :class:`PairSupport` of an unguided pair model (undistorted a -> b)."""
    na = _mapped_inside(m.H, feats[m.a], photos[m.b])
    nb = _mapped_inside(np.linalg.inv(m.H), feats[m.b], photos[m.a])
    second = 0 if m.alternative is None else m.alternative.n
    return PairSupport(m.n, min(na, nb), second)


def pair_supports(photos: list[BlockPhoto], feats: list[Features], models: list[PairModel]) -> dict:
    """(a, b) -> :class:`PairSupport` of each model."""
    return {(m.a, m.b): pair_support(photos, feats, m) for m in models}


def _far_side(tree: list[PairModel], root: int) -> dict:
    """Per tree edge (a, b): the photos it joins to the root's side (the subtree beyond it)."""
    adj: dict = {}
    for m in tree:
        adj.setdefault(m.a, []).append(m.b)
        adj.setdefault(m.b, []).append(m.a)
    parent: dict = {root: None}
    order, todo = [], [root]
    while todo:
        x = todo.pop()
        order.append(x)
        for y in adj.get(x, []):
            if y not in parent:
                parent[y] = x
                todo.append(y)
    below: dict = {x: [x] for x in order}
    for x in reversed(order[1:]):
        below[parent[x]] += below[x]
    return {tuple(sorted((x, parent[x]))): (x, sorted(below[x])) for x in order[1:]}


def unverified_placement(photos: list[BlockPhoto], est_tree, groups, models, support: dict) -> PointsError | None:
    """The refusal of control-free photos whose place in the first estimate rests on a weak or
    ambiguous pair model (module docstring), or None. est_tree : the estimate's pair models (a
    second hypothesis where it was exchanged); groups : its connected groups of photo indices;
    models : the unguided pair models; support : (a, b) -> :class:`PairSupport` of them."""
    original = {(m.a, m.b): m for m in models}
    for g in groups:
        root = max(g, key=lambda j: len(photos[j].control))
        far = _far_side([m for m in est_tree if m.a in g], root)
        for m in est_tree:
            key = (m.a, m.b)
            if key not in far or key not in support:
                continue
            new, beyond = far[key]
            if any(photos[j].control for j in beyond):
                continue  # their control points check this edge
            s = support[key]
            if original.get(key) is not m:  # the second hypothesis: the first was as plausible
                s = PairSupport(s.inliers, s.in_overlap, s.second, swapped=True)
            if not s.trusted:
                return _refusal(photos, new, m.b if new == m.a else m.a, beyond, s)
    return None


def _refusal(photos, new: int, known: int, beyond: list[int], s: PairSupport) -> PointsError:
    one = len(beyond) == 1
    names = ", ".join(photos[j].name for j in beyond)
    who = f"photo {names} holds no control and its" if one else f"photos {names} hold no control and their"
    it = "it" if one else "one of them"
    other, name = photos[known].name, photos[new].name
    ties = f"its ties with {other}" if one else f"the ties of {name} with {other}"
    why = []
    if s.ambiguous:
        why.append(f"fit a second mapping almost as well ({s.second} against {s.inliers} matches)")
    if s.weak:
        why.append(
            f"are {s.inliers} matches among the {s.in_overlap} features of the overlap they claim "
            f"({100 * s.share:.1f} %, at least {100 * MIN_SUPPORT_SHARE:.0f} % needed)"
        )
    return PointsError(
        f"{who} place rests on {ties} alone, which {' and '.join(why)}: a repeated facade element (a window "
        f"bay, bricks) matched to its twin, so where {name} lies cannot be told (it may overlap no photo); mark 1 "
        f"control point in {it} to check its place, take a photo that overlaps {it} and a neighbour, or remove "
        f"{'it' if one else 'them'}"
    )
