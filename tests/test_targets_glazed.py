"""Circular targets on glazed facades against exact ground truth (rectify.targets.circle).

Ring targets of both polarities on masonry, dark glass, reflective glass (a gradient and a
sky reflection across the target), half on a white frame and half on glass, photographed
obliquely through a distorted camera with blur, noise and JPEG quantisation
(:mod:`rectify.synthetic.glazing`); lamps and dark discs of the target's size lie beside them.
The truth is the projected centre of each circle. Wanted: on every background at least
95 % of the visible targets found, no false match, every one within 0.15 px; on masonry
0.03 px RMS; and the reason of each listed target that cannot be measured.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rectify.synthetic.glazing import BACKGROUNDS, glazed_scene
from rectify.targets.circle import refine_circle
from rectify.targets.measure import TargetSettings, measure_targets
from rectify.targets.records import FOUND, LOW_CONTRAST, OCCLUDED, OUT_OF_FRAME, TargetCoord
from rectify.targets.sampling import to_gray

SEEDS = ("R01", "R06", "R19", "R24")  # the four corners, on masonry
SCENES = {
    # a ring as wide as the disc's radius
    "wide ring": dict(radius_m=0.12, yaw_deg=30.0, blur_px=0.7, noise=2.0, jpeg=90),
    # a thin ring (0.4 r, about 2.5 px) blurred into the background on a steeper view
    "thin ring": dict(radius_m=0.08, ring_ratio=1.4, yaw_deg=40.0, blur_px=0.9, noise=2.5, jpeg=85),
}


def _measure(sc, sigma_m=None, kind="auto", seed=7):
    rng = np.random.default_rng(seed)
    seeds = [(k, *(sc.uv[sc.ids.index(k)] + rng.normal(0, 0.4, 2)), None) for k in SEEDS]
    coords = [TargetCoord(i, *xy, sigma_m=sigma_m) for i, xy in zip(sc.ids, sc.XY)]
    return measure_targets(sc.image, coords, sc.shot.camera, seeds=seeds, settings=TargetSettings(kind=kind))


@pytest.fixture(scope="module", params=list(SCENES))
def measured(request):
    sc = glazed_scene(seed=1, **SCENES[request.param])
    return sc, _measure(sc)


def _errors(sc, res) -> dict:
    """background -> (number visible, [errors px of the found], number of false matches);
    the seeds left out."""
    out: dict = {bg: [0, [], 0] for bg in BACKGROUNDS}
    for k, r in enumerate(res.records):
        bg = sc.background[r.id]
        if r.id in SEEDS or bg not in BACKGROUNDS:
            continue
        out[bg][0] += 1
        if r.status == FOUND:
            e = float(np.hypot(r.u - sc.uv[k, 0], r.v - sc.uv[k, 1]))
            if e > 1.0:
                out[bg][2] += 1
            else:
                out[bg][1].append(e)
    return out


def test_every_background_found_and_within_a_seventh_of_a_pixel(measured):
    sc, res = measured
    for bg, (n, errs, false) in _errors(sc, res).items():
        assert n >= 3, bg
        assert len(errs) >= 0.95 * n, (bg, [r.row() for r in res.missing()])
        assert false == 0, bg
        assert max(errs) <= 0.15, (bg, errs)


def test_masonry_keeps_its_accuracy(measured):
    sc, res = measured
    e = np.array(_errors(sc, res)["masonry"][1])
    assert np.sqrt(np.mean(e**2) / 2) <= 0.03  # RMS per coordinate


def test_no_target_found_at_a_distractor(measured):
    """Nothing found or suspect lies on a lamp or a dark disc, or off its truth."""
    sc, res = measured
    dist_uv, _ = sc.shot.project(sc.distractors)
    for k, r in enumerate(res.records):
        if r.u is not None:
            assert np.hypot(r.u - sc.uv[k, 0], r.v - sc.uv[k, 1]) < 0.5, r.id
            assert np.hypot(*(dist_uv - [r.u, r.v]).T).min() > 5.0, r.id


def test_sigma_tells_the_error(measured):
    """The reported sigma_px (from the fit's residuals) is the size of the observed error."""
    sc, res = measured
    e, s = [], []
    for k, r in enumerate(res.records):
        if r.status == FOUND and r.source != "seed":
            e.append([r.u - sc.uv[k, 0], r.v - sc.uv[k, 1]])
            s.append(r.sigma_px)
    rmse, sigma = float(np.sqrt(np.mean(np.square(e)))), float(np.sqrt(np.mean(np.square(s))))
    assert 1 / 2.5 <= rmse / sigma <= 2.5, (rmse, sigma)


def test_why_each_hidden_target_was_not_found(measured):
    sc, res = measured
    why = {r.id: r.reason for r in res.records if r.status != FOUND}
    assert why["H1"] == OCCLUDED  # a shutter over it: contrast, but no disc
    assert why["H2"] == LOW_CONTRAST  # faded to 15 grey levels
    assert why["H3"] == OUT_OF_FRAME
    assert set(why) == {"H1", "H2", "H3"}


def test_searched_targets_pass_the_distractors():
    """Coordinates known to 0.1 m only: every target is searched for in a window that holds
    a lamp or a dark disc of its size; each is still found on its own ring, none on a distractor."""
    sc = glazed_scene(seed=2, hidden=False, **SCENES["thin ring"])
    res = _measure(sc, sigma_m=0.1)
    assert any(r.window_px and r.window_px > 20 for r in res.records)
    for bg, (n, errs, false) in _errors(sc, res).items():
        assert len(errs) >= 0.95 * n and false == 0 and max(errs) <= 0.15, bg


@pytest.mark.parametrize("light", [False, True])
@pytest.mark.parametrize("edge", [-0.6, -0.2, 0.0, 0.3, 0.7])
def test_frame_edge_through_the_ring_does_not_move_the_centre(light, edge):
    """A disc on a thin ring, the background white on the left of a vertical line at
    ``edge`` radii from the centre and dark glass on its right, rendered analytically with
    a Gaussian blur: the refined centre stays within 0.05 px of the truth."""
    r, rho, s = 7.0, 1.4, 4  # disc radius px, ring ratio, supersampling
    size, c = 64, np.array([31.3, 32.6])
    yy, xx = (np.mgrid[0 : size * s, 0 : size * s] + 0.5) / s - 0.5
    d = np.hypot(xx - c[0], yy - c[1])
    disc, ring = (240.0, 25.0) if light else (25.0, 240.0)
    img = np.where(xx < c[0] + edge * r, 236.0, 40.0)
    img = np.where(d <= rho * r, ring, img)
    img = np.where(d <= r, disc, img)
    img = img.reshape(size, s, size, s).mean(axis=(1, 3))
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.9)
    ref = refine_circle(to_gray(img), c + [0.8, -0.5], r)
    assert ref.ok, ref.reason
    assert np.hypot(*(ref.uv - c)) <= 0.05


def test_coded_markers_on_every_background():
    """ArUco markers (with their white quiet zone) on the same backgrounds, no seed: at least
    95 % found, every one found within 0.15 px (a marker measured off its truth is caught by
    the leave-one-out test, a suspect, never used); the one listed off the photo is "out of
    frame"."""
    sc = glazed_scene(seed=1, markers="DICT_4X4_50", **{**SCENES["thin ring"], "radius_m": 0.1})
    coords = [TargetCoord(i, *xy, marker=k) for k, (i, xy) in enumerate(zip(sc.ids, sc.XY))]
    res = measure_targets(sc.image, coords, sc.shot.camera, settings=TargetSettings(dictionary="DICT_4X4_50"))
    found = 0
    for k, r in enumerate(res.records):
        if sc.background[r.id] in BACKGROUNDS and r.status == FOUND:
            found += 1
            assert r.kind == "coded" and np.hypot(r.u - sc.uv[k, 0], r.v - sc.uv[k, 1]) <= 0.15, r.id
    assert found >= 0.95 * len(sc.visible())
    assert res.records[sc.ids.index("H3")].reason == OUT_OF_FRAME
