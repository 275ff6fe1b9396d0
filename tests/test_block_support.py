"""Whether a pair model may place a photo without control (rectify/block/support.py): the support
share and the second hypothesis of true, chance and periodic pairs on the rendered facade of
tests/block_scene.py; a control-free photo that overlaps no other photo refused by name (the
windows of two far-apart photos matched), one on a true overlap placed at the truth."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from block_scene import STATIONS, block_photos, rendered, shots
from test_block_ties import apply, true_pair, wrong_ties

from rectify.block import ties as tp
from rectify.block.solve import solve_block
from rectify.block.support import (
    AMBIGUOUS_RATIO,
    MIN_SUPPORT_SHARE,
    PairSupport,
    pair_support,
    unverified_placement,
)
from rectify.errors import PointsError
from rectify.points import PointSet

#: four control points in each of the first two photos (X 0.6-18.5 m), none beyond
CONTROL = {
    "C1": (0.6, 0.6),
    "C2": (0.6, 7.4),
    "C3": (18.5, 0.8),
    "C4": (18.5, 7.2),
    "A1": (11.0, 0.8),
    "A2": (11.0, 7.2),
}
#: the third photo at X = 30 m overlaps neither of the others; at X = 20 m it overlaps the second
APART = ((6.0, -4.0), (13.0, 3.0), (30.0, 2.0))
OVERLAPPING = ((6.0, -4.0), (13.0, 3.0), (20.0, 2.0))
FRAME = np.array([[100.0, 100.0], [1100.0, 100.0], [600.0, 400.0], [100.0, 700.0], [1100.0, 700.0]])


def without_control(photo):
    return dataclasses.replace(
        photo, points=PointSet(tuple(c for c in photo.points if c.role != "control"), photo.points.source)
    )


def three_photos(stations):
    _, ss, imgs = rendered(False, stations)
    photos = block_photos(ss, control=CONTROL)
    photos[2] = without_control(photos[2])
    return ss, imgs, photos


def features(periodic, stations):
    _, ss, imgs = rendered(periodic, stations)
    return ss, [tp.detect(img, s.camera) for img, s in zip(imgs, ss)]


def test_true_pairs_are_trusted_and_chance_pairs_are_weak():
    ss, F = features(False, STATIONS)
    photos = block_photos(ss)
    for a, b in ((0, 1), (1, 2), (2, 3)):
        m = tp.pair_model(a, b, F[a], F[b])
        s = pair_support(photos, F, m)
        assert s.trusted and s.share > 0.3 and s.second < 0.1 * s.inliers, (a, b, s)
    chance = tp.pair_model(0, 2, F[0], F[2])  # 15 m apart: no overlap, some windows matched anyway
    err = np.median(np.hypot(*(apply(chance.H, chance.ua) - apply(true_pair(ss, 0, 2), chance.ua)).T))
    s = pair_support(photos, F, chance)
    assert err > 500 and s.weak and s.share < 0.2 * MIN_SUPPORT_SHARE and s.in_overlap > 2000, s


def test_identical_bays_give_ambiguous_pairs():
    ss, F = features(True, OVERLAPPING)
    photos = block_photos(ss)
    for a, b in ((0, 1), (1, 2)):
        s = pair_support(photos, F, tp.pair_model(a, b, F[a], F[b]))
        assert s.ambiguous and s.second >= 1.2 * AMBIGUOUS_RATIO * s.inliers, (a, b, s)


def test_a_photo_without_control_that_overlaps_none_is_refused_by_name():
    ss, imgs, photos = three_photos(APART)
    with pytest.raises(PointsError, match=r"^photo p3 holds no control.*ties with p1.*mark 1 control point in it"):
        solve_block(photos, imgs)


def test_a_photo_without_control_on_a_true_overlap_is_placed():
    ss, imgs, photos = three_photos(OVERLAPPING)
    sol = solve_block(photos, imgs)
    assert wrong_ties(sol, ss) == 0 and {(m.a, m.b) for m in sol.pairs} >= {(1, 2)}
    for t, s in zip(sol.fit.transforms, ss):
        truth = s.photo_to_facade(s.camera.distort(FRAME))[0]
        err = np.hypot(*(t(FRAME) - truth).T)
        # p3 reaches 7.5 m beyond the last control point: a few mm there, under one GSD (11 mm)
        assert err[2] < 0.005 and err.max() < 0.011, (err, s)


def _edge(a, b):
    z = np.zeros((0, 2))
    return tp.PairModel(a, b, np.eye(3), np.zeros(0, int), np.zeros(0, int), z, z, np.zeros(0), 0)


def test_a_chain_of_photos_without_control_is_named_on_its_untrusted_edge():
    photos = block_photos(shots(), control={f"D{i}": (x, 4.0) for i, x in enumerate((1.0, 3.0, 17.0, 19.0))})
    photos = [photos[0], photos[1], without_control(photos[2]), without_control(photos[3])]
    assert [len(p.control) for p in photos[:2]] == [2, 2]
    tree = [_edge(0, 1), _edge(1, 2), _edge(2, 3)]
    good, weak, twin = PairSupport(500, 1000, 0), PairSupport(16, 3000, 15), PairSupport(140, 1000, 120)
    for bad, words in ((weak, "are 16 matches among the 3000 features"), (twin, r"second mapping.*120 against 140")):
        support = {(0, 1): good, (1, 2): bad, (2, 3): good}
        r = unverified_placement(photos, tree, [[0, 1, 2, 3]], tree, support)
        assert r is not None and str(r).startswith("photos p3, p4 hold no control"), r
        assert "ties of p3 with p2" in str(r) and "in one of them" in str(r), r
        assert re.search(words, str(r)), r
    # the far edge alone untrusted: only p4 is named; all trusted: no refusal
    r = unverified_placement(photos, tree, [[0, 1, 2, 3]], tree, {(0, 1): good, (1, 2): good, (2, 3): weak})
    assert str(r).startswith("photo p4 holds no control and its place rests on its ties with p3"), r
    assert (
        unverified_placement(photos, tree, [[0, 1, 2, 3]], tree, dict.fromkeys(((0, 1), (1, 2), (2, 3)), good)) is None
    )
    # a control point beyond the untrusted edge checks it
    photos[3] = block_photos(shots(), control={"E": (34.0, 4.0)})[3]
    assert unverified_placement(photos, tree, [[0, 1, 2, 3]], tree, {(0, 1): good, (1, 2): weak, (2, 3): good}) is None
