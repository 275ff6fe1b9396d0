"""A block from its photos to its adjustment: features, pairs, the first estimate, guided ties,
tracks refined at full resolution, and the one least-squares adjustment.

:func:`solve_block` runs the steps of :mod:`rectify.block.ties`, :mod:`rectify.block.overlap`
and :mod:`rectify.block.adjust` in order and returns a :class:`BlockSolution`; its refusals
(the datum, a photo without a path of ties to the control, a photo without control placed on
a weak or ambiguous pair model (:mod:`rectify.block.support`), duplicate photos) are
:class:`rectify.errors.PointsError` naming the photos and what to do. The photos' pixels come
from :class:`rectify.block.sources.PhotoSource`, one photo at a time: a reduced decode for the
features, then one full-resolution decode per photo for the refinement of the ties.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rectify.block import ties as tp
from rectify.block.adjust import BlockFit, adjust_block, observations
from rectify.block.locate import locate_points
from rectify.block.overlap import (
    MIN_CONTROL,
    MIN_OVERLAP,
    Estimate,
    datum_error,
    first_estimate,
    group_control,
    overlap_share,
    predicted_pair,
    shift_rejection,
)
from rectify.block.photos import BlockPhoto
from rectify.block.sources import PhotoSource
from rectify.block.support import pair_supports, unverified_placement
from rectify.errors import PointsError

#: Photos at most this many places apart in the given order are matched before the first
#: estimate when the block has more than :data:`ALL_PAIRS_UP_TO` photos (all pairs otherwise).
NEIGHBOURS = 3
ALL_PAIRS_UP_TO = 10
#: Radius of the guided matching around the predicted position, pixels at full resolution
#: (a fraction of a window bay at any usable GSD; scaled by the reduced decode).
GUIDE_RADIUS_PX = 30.0
#: Ties are taken on the facade only: within the control and check points' extent widened by this share.
FACADE_MARGIN = 0.1


@dataclass(frozen=True, eq=False)
class BlockSolution:
    """photos; fit : the adjustment; estimate : the first estimate; pairs : the guided,
    bucketed pair models the ties came from; tracks : per tie (obs.point_ids "t<k>") the
    photo -> raw pixel (2,) of each observation; rejected : pairs rejected with why;
    checks : id -> {"XY", "cov", "photos"} of the check points located by the block."""

    photos: list[BlockPhoto]
    fit: BlockFit
    estimate: Estimate
    pairs: list[tp.PairModel]
    tracks: list[dict]
    rejected: list[dict] = field(default_factory=list)
    checks: dict = field(default_factory=dict)
    reduced_by: list[float] = field(default_factory=list)


def check_block(photos: list[BlockPhoto]) -> None:
    """The block-wide refusals before any matching: the datum, duplicate photos."""
    seen: dict = {}
    for p in photos:
        if p.name in seen:
            raise PointsError(f"photo {p.name} is given twice; give each photo of the block once")
        seen[p.name] = True
    control = group_control(photos, list(range(len(photos))))
    if len(control) < MIN_CONTROL:
        raise datum_error(photos, list(range(len(photos))), len(control))


def _candidate_pairs(n: int) -> list[tuple[int, int]]:
    return [(a, b) for a in range(n) for b in range(a + 1, n) if n <= ALL_PAIRS_UP_TO or b - a <= NEIGHBOURS]


def on_facade(photos, feats, est: Estimate) -> list[np.ndarray]:
    """Per photo (N,) bool: the features the first estimate puts on the facade (the measured
    points' extent plus :data:`FACADE_MARGIN`; not the sky, the ground or a neighbouring wall)."""
    XY = np.vstack([np.vstack([p.points.XY("control"), p.points.XY("check")]) for p in photos])
    lo, hi = XY.min(axis=0), XY.max(axis=0)
    pad = FACADE_MARGIN * max(float((hi - lo).max()), 1e-9)
    out = []
    for f, t in zip(feats, est.transforms):
        if t is None or not len(f):
            out.append(np.zeros(len(f), bool))
            continue
        xy = t(f.undistorted)
        out.append(np.all((xy >= lo - pad) & (xy <= hi + pad), axis=1) & t.in_front(f.undistorted))
    return out


def _guided_pairs(photos, feats, est: Estimate) -> list[tp.PairModel]:
    allowed = on_facade(photos, feats, est)
    out = []
    for a in range(len(photos)):
        for b in range(a + 1, len(photos)):
            t = est.transforms
            if max(overlap_share(photos, t, a, b), overlap_share(photos, t, b, a)) < MIN_OVERLAP:
                continue
            radius = GUIDE_RADIUS_PX * max(feats[a].reduced_by, feats[b].reduced_by)
            m = tp.pair_model(a, b, feats[a], feats[b], predicted_pair(t, a, b), radius, allowed[a])
            if m is not None:
                out.append(tp.bucket(m, feats[a], photos[a].size))
    return out


def refined_tracks(photos, sources: list[PhotoSource], feats, pairs: list[tp.PairModel]) -> list[dict]:
    """Per track photo -> raw pixel, the non-anchor observations refined against the anchor.

    Each photo's full-resolution grey image is decoded once, alone: the templates (where it is
    the anchor) and the search windows (where it is the other photo) are cut from it, then it
    is dropped before the next photo is decoded; the correlation runs on those small arrays."""
    H = {(m.a, m.b): m.H for m in pairs}
    H.update({(m.b, m.a): np.linalg.inv(m.H) for m in pairs})
    out = []
    tracks = tp.tracks(pairs)
    by_pair: dict = {}
    for t, track in enumerate(tracks):
        anchor = min(track)
        for q in track:
            if q != anchor and (anchor, q) in H:
                by_pair.setdefault((anchor, q), []).append(t)
    plans = {}
    for (a, q), ts in by_pair.items():
        xa = feats[a].xy[[tracks[t][a] for t in ts]]
        search = 2.0 * max(feats[a].reduced_by, feats[q].reduced_by) + 2.0
        plans[(a, q)] = tp.refine_plan(photos[a].camera, photos[q].camera, H[(a, q)], xa, search)
    templates: dict = {}
    windows: dict = {}
    for j, source in enumerate(sources):
        mine = [key for key in plans if j in key]
        if not mine:
            continue
        gray = source.full_gray()
        for key in mine:
            if key[0] == j:
                templates[key] = tp.cut_templates(gray, plans[key])
            if key[1] == j:
                windows[key] = tp.cut_windows(gray, plans[key])
        del gray  # before the next photo is decoded
    refined: dict = {}
    for key, ts in by_pair.items():
        xq, ok, _ = tp.correlate(plans[key], templates[key], *windows[key])
        for t, x, good in zip(ts, xq, ok):
            if good:
                refined[(t, key[1])] = x
    for t, track in enumerate(tracks):
        anchor = min(track)
        obs = {anchor: feats[anchor].xy[track[anchor]]}
        obs.update({q: refined[(t, q)] for q in track if (t, q) in refined})
        if len(obs) >= 2:
            out.append(obs)
    return out


def solve_block(photos: list[BlockPhoto], images: list, masks=None, alpha: float = 0.001) -> BlockSolution:
    """Ties, first estimate and adjustment of a block (module docstring).

    images : one per photo, a :class:`rectify.block.sources.PhotoSource` (decoded when a step
    needs it, one photo at a time) or the decoded photo (raw frame, full resolution); masks :
    None or per photo None / an (H, W) array nonzero where ties may be (for decoded photos; a
    source carries its own).
    """
    check_block(photos)
    masks = masks or [None] * len(photos)
    sources = [PhotoSource.of(img, m, f"photo {p.name}") for img, p, m in zip(images, photos, masks)]
    feats = [s.features(p.camera) for s, p in zip(sources, photos)]
    models = [m for a, b in _candidate_pairs(len(photos)) if (m := tp.pair_model(a, b, feats[a], feats[b])) is not None]
    support = pair_supports(photos, feats, models)
    est = first_estimate(photos, models, frozenset(k for k, s in support.items() if s.trusted))
    for g in est.groups:
        if est.transforms[g[0]] is None:
            raise datum_error(photos, g, len(group_control(photos, g)))
    refusal = unverified_placement(photos, est.tree, est.groups, models, support)
    if refusal is not None:
        raise refusal
    known = {(r["photos"][0], r["photos"][1]) for r in est.rejected}
    rejected = list(est.rejected)
    for m in models:
        if (photos[m.a].name, photos[m.b].name) not in known:
            r = shift_rejection(photos, m, est.transforms)
            if r:
                rejected.append(r)
    pairs = _guided_pairs(photos, feats, est)
    tracks = refined_tracks(photos, sources, feats, pairs)
    obs_tracks = [
        [(j, photos[j].camera.undistort(np.asarray(x, float)[None])[0]) for j, x in t.items()] for t in tracks
    ]
    obs = observations(photos, obs_tracks)
    _check_connected(photos, obs)
    transforms = [t for t in est.transforms if t is not None]  # every group has its datum (checked above)
    fit = adjust_block(photos, obs, transforms, alpha)
    checks = _located_checks(fit, photos)
    return BlockSolution(photos, fit, est, pairs, tracks, rejected, checks, [f.reduced_by for f in feats])


def _check_connected(photos, obs) -> None:
    """Refuse a photo that has neither ties nor 4 control points of its own after matching."""
    for j, p in enumerate(photos):
        ties = int(np.count_nonzero((obs.photo == j) & (obs.kind == "tie")))
        if ties < 4 and len(p.control) < MIN_CONTROL:
            raise PointsError(
                f"photo {p.name}: {ties} tie points with the other photos survived matching and it holds "
                f"{len(p.control)} control point(s); it has no path of ties to the control: take photos "
                f"with more overlap (60 % is safe) or measure {MIN_CONTROL - len(p.control)} more control "
                "point(s) in it"
            )


def _located_checks(fit: BlockFit, photos: list[BlockPhoto]) -> dict:
    sightings: dict = {}
    for j, p in enumerate(photos):
        for c, u in zip(p.check, p.check_uu):
            sightings.setdefault(c.id, []).append((j, u, 0.5 if c.sigma_px is None else c.sigma_px))
    located = locate_points(fit.transforms, sightings)
    truth = {c.id: (c.X, c.Y) for p in photos for c in p.check}
    return {
        pid: {"XY": xy, "cov": cov, "photos": [photos[j].name for j, _, _ in sightings[pid]], "surveyed": truth[pid]}
        for pid, (xy, cov) in located.items()
    }
