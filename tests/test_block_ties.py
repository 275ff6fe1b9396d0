"""Tie points between photos of a rendered block (tests/block_scene.py): pair models, guided
matching, the repetitive-structure check, bucketing, tracks and the full-resolution refinement."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from block_scene import DENSE, block_photos, rendered

from rectify.block import ties as tp
from rectify.block.overlap import SHIFT_TOL_PX, shift_rejection
from rectify.block.solve import solve_block
from rectify.errors import PointsError
from rectify.homography import ProjectiveTransform


def true_pair(shots, a, b):
    """(3, 3) exact undistorted a -> undistorted b."""
    H = shots[b].homography_m_to_px() @ shots[a].homography_px_to_m()
    return H / H[2, 2]


def apply(H, pts):
    return cv2.perspectiveTransform(np.asarray(pts, float).reshape(-1, 1, 2), H).reshape(-1, 2)


def wrong_ties(sol, shots, tol_m=0.05):
    """Ties whose observations meet the facade more than tol_m apart (by the true cameras)."""
    n = 0
    for track in sol.tracks:
        XY = [shots[j].photo_to_facade(np.asarray(x, float)[None])[0][0] for j, x in track.items()]
        n += max(float(np.hypot(*(p - XY[0]))) for p in XY) > tol_m
    return n


@pytest.fixture(scope="module")
def scene():
    return rendered()


@pytest.fixture(scope="module")
def features(scene):
    _, shots, imgs = scene
    return [tp.detect(img, s.camera) for img, s in zip(imgs, shots)]


def test_pair_model_matches_the_true_homography(scene, features):
    _, shots, _ = scene
    m = tp.pair_model(0, 1, features[0], features[1])
    assert m is not None and m.n >= 50
    H = true_pair(shots, 0, 1)
    err = np.hypot(*(apply(m.H, m.ua) - apply(H, m.ua)).T)
    assert np.median(err) < 0.5


def test_refined_ties_are_subpixel_against_the_truth(scene, features):
    _, shots, _ = scene
    fa, fb = features[0], features[1]
    m = tp.bucket(tp.pair_model(0, 1, fa, fb), fa, (1200, 800))
    xa = fa.xy[m.ia]
    ga, gb = (tp.to_gray(img) for img in scene[2][:2])
    xb, ok, _ = tp.refine(ga, gb, shots[0].camera, shots[1].camera, m.H, xa, 4.0)
    assert ok.mean() > 0.8
    XY = shots[0].photo_to_facade(xa[ok])[0]
    truth = shots[1].project(XY)[0]
    rms = float(np.sqrt(np.mean(np.sum((xb[ok] - truth) ** 2, axis=1)) / 2))
    sift = float(np.sqrt(np.mean(np.sum((fb.xy[m.ib][ok] - truth) ** 2, axis=1)) / 2))
    assert rms < 0.15 and rms < sift


def test_bucketing_caps_each_cell(scene, features):
    m = tp.pair_model(1, 2, features[1], features[2])
    b = tp.bucket(m, features[1], (1200, 800))
    cx = (features[1].xy[b.ia, 0] / 1200 * tp.BUCKETS[0]).astype(int)
    cy = (features[1].xy[b.ia, 1] / 800 * tp.BUCKETS[1]).astype(int)
    assert np.bincount(cy * tp.BUCKETS[0] + cx).max() <= tp.PER_CELL
    assert b.n < m.n


def test_tracks_join_pairs_and_drop_conflicts():
    def model(a, b, ia, ib):
        z = np.zeros((len(ia), 2))
        return tp.PairModel(a, b, np.eye(3), np.array(ia), np.array(ib), z, z, np.zeros(len(ia)), len(ia))

    # feature 0 of photo 0 -> 5 of photo 1 -> 7 of photo 2; and a conflict: 1@0 -> 6@1 -> 8@2 -> 2@0
    tracks = tp.tracks([model(0, 1, [0, 1], [5, 6]), model(1, 2, [5, 6], [7, 8]), model(0, 2, [2], [8])])
    assert tracks == [{0: 0, 1: 5, 2: 7}]


def test_guided_matching_never_joins_two_bays():
    _, shots, imgs = rendered(periodic=True)
    fa, fb = (tp.detect(img, s.camera) for img, s in zip(imgs[:2], shots[:2]))
    H = true_pair(shots, 0, 1)
    unguided = tp.pair_model(0, 1, fa, fb)
    off = np.median(np.hypot(*(apply(unguided.H, unguided.ua) - apply(H, unguided.ua)).T))
    assert off > 100  # identical bays: the unguided model is shifted by whole bays
    guided = tp.pair_model(0, 1, fa, fb, predicted=H, radius_px=30.0)
    err = np.hypot(*(apply(H, guided.ua) - guided.ub).T)
    assert guided.n >= 30 and err.max() < 3.0


def test_a_pair_shifted_by_one_bay_is_rejected(scene):
    _, shots, _ = scene
    photos = block_photos(shots)
    truth = [ProjectiveTransform(s.homography_px_to_m()) for s in shots]
    shift = np.array([[1.0, 0.0, 2.5], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # one bay along the facade
    H = shots[1].homography_m_to_px() @ shift @ shots[0].homography_px_to_m()
    ua = np.array([[900.0, 300.0], [1100.0, 500.0], [1000.0, 700.0]])
    m = tp.PairModel(0, 1, H / H[2, 2], np.arange(3), np.arange(3), ua, apply(H, ua), np.zeros(3), 3)
    r = shift_rejection(photos, m, truth)
    assert r and r["photos"] == ["p1", "p2"] and r["offset_px"] > SHIFT_TOL_PX
    assert r["shift_m"][0] == pytest.approx(2.5, abs=0.01) and "repeated" in r["reason"]
    good = tp.PairModel(0, 1, true_pair(shots, 0, 1), np.arange(3), np.arange(3), ua, ua, np.zeros(3), 3)
    assert shift_rejection(photos, good, truth) == {}


def test_identical_bays_with_control_in_every_photo_accept_no_wrong_tie():
    _, shots, imgs = rendered(periodic=True)
    sol = solve_block(block_photos(shots, control=DENSE), imgs)
    assert len(sol.tracks) > 100 and wrong_ties(sol, shots) == 0
    shifts = [abs(r["shift_m"][0]) / 2.5 for r in sol.rejected]
    assert shifts and all(abs(s - round(s)) < 0.02 and round(s) >= 1 for s in shifts)  # whole bays


def test_identical_bays_with_sparse_control_are_refused():
    _, shots, imgs = rendered(periodic=True)
    with pytest.raises(PointsError, match="repeats itself"):
        solve_block(block_photos(shots), imgs)


def test_no_feature_outside_the_mask_or_the_frame(scene):
    _, shots, imgs = scene
    mask = np.zeros(imgs[0].shape[:2], np.uint8)
    mask[:, :600] = 255  # the left half only
    f = tp.detect(imgs[0], shots[0].camera, mask)
    assert len(f) > 100 and f.xy[:, 0].max() < 600
    assert f.xy.min() >= tp.BORDER_PX and f.xy[:, 0].max() <= 1199 - tp.BORDER_PX
