"""Automatic target measurement against exact ground truth (rectify.targets).

Synthetic facades photographed through a distorted camera (rectify.synthetic), with
2 grey levels of sensor noise, carry quadrant targets, circular targets (dark on light and
light on dark) and ArUco markers at known metres; the truth of each is the projection of
its centre. Acceptance: RMSE <= 0.1 px for targets >= 15 px across, no false
identification, sigma_px within a factor 1.5 of the observed error, and check-point RMSE
after automatic measurement no worse than with hand marking (0.4 px noise).
"""

from __future__ import annotations

import numpy as np
import pytest

from rectify.points import ControlPoint, PointSet
from rectify.solution import solve
from rectify.synthetic import default_target_layout, facade_texture, oblique_scene
from rectify.synthetic.targets import with_circles, with_markers
from rectify.targets.circle import centre_image, fit_conic
from rectify.targets.measure import TargetSettings, measure_targets
from rectify.targets.records import FOUND, TargetCoord

RADIUS_M = 0.14
NOISE = 2.0
IMAGE = (1200, 900)


def _noisy(img, seed):
    rng = np.random.default_rng(seed)
    return np.clip(img + rng.normal(0.0, NOISE, img.shape), 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def uncoded():
    """Quadrant and circular targets alternating over the facade; 8 of them check points."""
    layout = default_target_layout(12.0, 8.0, inset_m=0.45)
    ids = list(layout)
    quad = {k: layout[k] for k in ids[0::2]}
    dark = {k: layout[k] for k in ids[1::4]}
    light = {k: layout[k] for k in ids[3::4]}
    _, shot = oblique_scene(
        yaw_deg=30.0, image_size=IMAGE, distortion="moderate", texture=facade_texture(12.0, 8.0, 150.0, targets={})
    )
    tex = facade_texture(12.0, 8.0, 150.0, seed=1, targets=quad, target_radius_m=RADIUS_M, labels=False)
    tex = with_circles(with_circles(tex, dark, RADIUS_M), light, RADIUS_M, light_disc=True)
    img = _noisy(shot.render(tex), 5)
    XY = tex.target_xy(ids)
    uv, _ = shot.project(XY)
    across = 2 * RADIUS_M / shot.gsd(XY)
    roles = ["check" if k % 3 == 1 else "control" for k in range(len(ids))]
    coords = [TargetCoord(i, *xy, role=r) for i, xy, r in zip(ids, XY, roles)]
    kinds = {k: "quadrant" if k in quad else "circle" for k in ids}
    return dict(img=img, shot=shot, ids=ids, uv=uv, across=across, coords=coords, kinds=kinds, XY=XY)


@pytest.fixture(scope="module")
def uncoded_result(uncoded):
    rng = np.random.default_rng(7)
    seed_ids = [0, 5, 18, 23]
    seeds = [(uncoded["ids"][k], *(uncoded["uv"][k] + rng.normal(0, 0.4, 2)), None) for k in seed_ids]
    return measure_targets(uncoded["img"], uncoded["coords"], uncoded["shot"].camera, seeds=seeds)


@pytest.fixture(scope="module")
def coded():
    layout = default_target_layout(12.0, 8.0, inset_m=0.45)
    ids = [f"T{k:02d}" for k in range(len(layout))]
    markers = {pid: (k, *xy) for k, (pid, xy) in enumerate(zip(ids, layout.values()))}
    markers["stray"] = (40, 6.0, 1.2)  # a marker on the wall that is not in the list
    tex0, shot = oblique_scene(yaw_deg=35.0, image_size=IMAGE, distortion="moderate", targets={})
    tex = with_markers(tex0, markers, 2.2 * RADIUS_M)
    img = _noisy(shot.render(tex), 6)
    XY = np.array(list(layout.values()))
    uv, _ = shot.project(XY)
    across = 2.2 * RADIUS_M / shot.gsd(XY)
    coords = [TargetCoord(i, *xy) for i, xy in zip(ids, XY)]
    return dict(img=img, shot=shot, ids=ids, uv=uv, across=across, coords=coords)


def _errors(result, data, kind=None):
    """(errors (N, 2) px, sigmas (N,)) of the found targets >= 15 px across (of ``kind``)."""
    e, s = [], []
    for k, r in enumerate(result.records):
        if r.status != FOUND or data["across"][k] < 15 or (kind and data["kinds"][r.id] != kind):
            continue
        e.append([r.u - data["uv"][k, 0], r.v - data["uv"][k, 1]])
        s.append(r.sigma_px)
    return np.array(e), np.array(s)


def test_uncoded_all_found_and_kinds_told_apart(uncoded, uncoded_result):
    res = uncoded_result
    assert res.counts["found"] == len(uncoded["ids"]), [r.row() for r in res.missing()]
    for r in res.records:
        if r.source != "seed" or r.kind != "hand":
            assert r.kind == uncoded["kinds"][r.id], r.id


def test_no_false_identification(uncoded, uncoded_result, coded):
    for data, res in (
        (uncoded, uncoded_result),
        (
            coded,
            measure_targets(
                coded["img"],
                coded["coords"],
                coded["shot"].camera,
                settings=TargetSettings(dictionary="DICT_4X4_50", marker_rule="T{id:02d}"),
            ),
        ),
    ):
        for k, r in enumerate(res.records):
            if r.u is not None:
                assert np.hypot(r.u - data["uv"][k, 0], r.v - data["uv"][k, 1]) < 1.0, r.id


@pytest.mark.parametrize("kind", ["quadrant", "circle"])
def test_uncoded_rmse_and_sigma(uncoded, uncoded_result, kind):
    e, s = _errors(uncoded_result, uncoded, kind)
    assert len(e) >= 6
    rmse = float(np.sqrt(np.mean(e**2)))  # per coordinate
    sigma = float(np.sqrt(np.mean(s**2)))
    assert rmse <= 0.1
    assert 1 / 1.5 <= rmse / sigma <= 1.5, (rmse, sigma)


def test_coded_markers_rmse_sigma_and_stray_marker(coded):
    res = measure_targets(
        coded["img"],
        coded["coords"],
        coded["shot"].camera,
        settings=TargetSettings(dictionary="DICT_4X4_50", marker_rule="T{id:02d}"),
    )
    assert res.counts["found"] == len(coded["ids"])
    assert res.unmatched_markers == (40,)
    e, s = [], []
    for k, r in enumerate(res.records):
        assert r.kind == "coded" and r.source == "marker"
        if coded["across"][k] >= 15:
            e.append([r.u - coded["uv"][k, 0], r.v - coded["uv"][k, 1]])
            s.append(r.sigma_px)
    rmse, sigma = float(np.sqrt(np.mean(np.square(e)))), float(np.sqrt(np.mean(np.square(s))))
    assert len(e) >= 10 and rmse <= 0.1
    assert 1 / 1.5 <= rmse / sigma <= 1.5, (rmse, sigma)


def test_check_rmse_not_worse_than_hand_marking(uncoded, uncoded_result):
    auto = uncoded_result.pointset()
    rng = np.random.default_rng(11)
    hand = PointSet(
        tuple(
            ControlPoint(
                p.id, *(uncoded["uv"][uncoded["ids"].index(p.id)] + rng.normal(0, 0.4, 2)), p.X, p.Y, role=p.role
            )
            for p in auto
        )
    )
    size = uncoded["shot"].camera.width, uncoded["shot"].camera.height

    def check_rmse(points):
        sol = solve(points, uncoded["shot"].camera, size)
        return float(np.sqrt(np.mean(np.sum(sol.check_residuals**2, axis=1))))

    assert len(auto.check) >= 6
    assert check_rmse(auto) <= check_rmse(hand)


def test_target_off_its_coordinates_is_not_used(uncoded):
    """A target stuck 0.4 m off its surveyed position is found on the photo but far from
    where the others put it: suspect or not found, never used."""
    coords = list(uncoded["coords"])
    moved = coords[8]
    coords[8] = TargetCoord(moved.id, moved.X + 0.12, moved.Y, moved.role)
    seeds = [(uncoded["ids"][k], *uncoded["uv"][k], None) for k in (0, 5, 18, 23)]
    res = measure_targets(uncoded["img"], coords, uncoded["shot"].camera, seeds=seeds)
    rec = res.records[8]
    assert rec.status != FOUND
    assert moved.id not in res.pointset().ids


def test_circle_centre_is_the_pole_of_the_horizon():
    """Known answer: a circle seen through a homography; the pole of the vanishing line is the
    image of its centre, the ellipse centre is not."""
    H = np.array([[80.0, 10.0, 300.0], [5.0, -70.0, 400.0], [0.02, 0.004, 1.0]])  # metres -> px
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    circle = np.stack([2.0 + 0.8 * np.cos(t), 1.0 + 0.8 * np.sin(t), np.ones_like(t)], 1) @ H.T
    pts = circle[:, :2] / circle[:, 2:]
    C = fit_conic(pts)
    centre = H @ [2.0, 1.0, 1.0]
    horizon = np.linalg.inv(H).T @ [0.0, 0.0, 1.0]
    assert np.allclose(centre_image(C, horizon), centre[:2] / centre[2], atol=1e-6)
    assert np.hypot(*(centre_image(C, None) - centre[:2] / centre[2])) > 0.05


@pytest.mark.parametrize(
    "settings,reason",
    [
        (TargetSettings(min_radius_px=100.0), "too small"),
        (TargetSettings(min_axis_ratio=0.999), "too oblique"),
    ],
)
def test_reasons_for_targets_not_measured(uncoded, settings, reason):
    seeds = [(uncoded["ids"][k], *uncoded["uv"][k], None) for k in (0, 5, 18, 23)]
    res = measure_targets(uncoded["img"], uncoded["coords"], uncoded["shot"].camera, seeds=seeds, settings=settings)
    rejected = [r for r in res.records if r.source != "seed"]
    assert rejected and all(r.status == "rejected" and r.reason == reason for r in rejected)
    assert res.counts["found"] == 4


def test_target_outside_the_photo_is_listed(uncoded):
    (edge_xy,), _ = uncoded["shot"].photo_to_facade(np.array([[4.0, IMAGE[1] / 2]]))  # 4 px from the left edge
    coords = list(uncoded["coords"]) + [TargetCoord("FAR", 30.0, 4.0), TargetCoord("EDGE", *edge_xy)]
    seeds = [(uncoded["ids"][k], *uncoded["uv"][k], None) for k in (0, 5, 18, 23)]
    res = measure_targets(uncoded["img"], coords, uncoded["shot"].camera, seeds=seeds)
    far, edge = res.records[-2:]
    assert far.status == edge.status == "rejected"
    assert far.reason in ("out of frame", "beyond the lens fold") and edge.reason == "partly outside the photo"
