"""True orthophoto of a coloured point cloud (rectify.ortho.cloud) against the synthetic
facade with relief: targets, depth, bounded hole filling, density."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rectify.grid import OutputGrid
from rectify.ortho.cloud import cloud_ortho
from rectify.synthetic import find_targets
from rectify.synthetic.relief import facade_to_world, relief_scene, world_plane

GSD = 0.01


@pytest.fixture(scope="module")
def case():
    scene, wp = relief_scene(), world_plane(30.0)
    P, rgb = scene.sample_cloud(3_000_000, seed=3)
    W = facade_to_world(P, wp)
    grid = OutputGrid.from_extent(0.0, 0.0, 8.0, 6.0, GSD)
    chunks = [(W[a : a + 250_000], rgb[a : a + 250_000]) for a in range(0, len(W), 250_000)]
    ortho, splat = cloud_ortho(chunks, wp, grid, fill_gap_px=2)
    return scene, wp, P, rgb, W, grid, ortho, splat


def test_targets_within_one_gsd(case):
    scene, _, _, _, _, grid, ortho, _ = case
    XY = scene.target_xyz()[:, :2]
    found = find_targets(ortho.image, grid.xy_to_colrow(XY), scene.texture.target_radius_m / GSD)
    t = grid.transform
    got = np.column_stack([t.c + t.a * (found[:, 0] + 0.5), t.f + t.e * (found[:, 1] + 0.5)])
    err = np.hypot(*(got - XY).T)
    print("cloud orthophoto target errors (mm):", np.round(1000 * err, 2))
    assert err.max() < GSD


def test_depth_and_density(case):
    scene, _, _, _, _, grid, ortho, splat = case
    X, Y = grid.pixel_centres()
    truth = scene.surface_z(np.column_stack([X.ravel(), Y.ravel()])).reshape(X.shape)
    # a pixel holds the outermost point inside it: at an edge of a balcony that is on its side
    # face, anywhere between the wall and the front; elsewhere the surface itself
    ok = np.abs(ortho.depth - truth) < 1e-6
    assert ok.mean() > 0.97
    assert ortho.stats["points"] == 3_000_000 and ortho.stats["points_in_extent"] == 3_000_000
    d = ortho.stats["density_per_m2"]
    assert 30_000 < d["median"] < 70_000  # 3 M points on 63.6 m² of faces: ~47 000 per m²
    assert ortho.density.dtype == np.float32
    assert np.isclose(ortho.density.sum() * GSD * GSD, 3_000_000)


def test_holes_are_filled_only_up_to_the_gap(case):
    _, wp, P, rgb, W, grid, _, _ = case
    gap = (np.abs(P[:, 0] - 0.3) < 0.015) & (P[:, 2] == 0)  # a 3 cm slot through the wall
    big = (np.abs(P[:, 0] - 7.3) < 0.15) & (P[:, 2] == 0)  # a 30 cm hole
    keep = ~(gap | big)
    ortho, _ = cloud_ortho([(W[keep], rgb[keep])], wp, grid, fill_gap_px=2)
    col = lambda x: int((x - grid.transform.c) / GSD)  # noqa: E731
    assert ortho.valid[:, col(0.3)].mean() > 0.99  # 3 px wide: filled
    assert ortho.valid[:, col(7.3)].mean() < 0.01  # 30 px wide: left empty
    none, _ = cloud_ortho([(W[keep], rgb[keep])], wp, grid, fill_gap_px=0)
    assert none.valid[:, col(0.3)].mean() < 0.2 and none.stats["filled_pixels"] == 0
    assert ortho.stats["filled_pixels"] > none.stats["filled_pixels"]


def test_a_fill_gap_wider_than_the_grid_fills_nothing_and_allocates_nothing():
    """The closing keeps only pixels whose whole (2 g + 1)² square lies in the grid, so a
    square wider than the grid fills nothing: it is not made (a 1e8 gap once asked for 35.5 PiB)."""
    from rectify.ortho.cloud import fill_holes

    rng = np.random.default_rng(1)
    covered = rng.random((40, 60)) > 0.3
    for gap in (20, 25, 100_000_000):  # 2 g + 1 = 41 > 40 rows
        z = np.where(covered, 1.0, -np.inf).astype(np.float32)
        img = np.zeros((40, 60, 3), np.uint8)
        assert fill_holes(z, img, covered, gap) == 0
        assert np.array_equal(np.isfinite(z), covered)
        if gap < 100:  # what the closing it skips would have found: nothing
            square = np.ones((2 * gap + 1, 2 * gap + 1), np.uint8)
            closed = cv2.morphologyEx(covered.astype(np.uint8), cv2.MORPH_CLOSE, square, borderValue=0)
            assert not closed.any()
    z = np.where(covered, 1.0, -np.inf).astype(np.float32)
    assert fill_holes(z, np.zeros((40, 60, 3), np.uint8), covered, 19) > 0  # 39 rows: the square fits
