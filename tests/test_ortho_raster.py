"""The numpy z-buffer rasteriser and point splat (rectify.ortho.raster)."""

from __future__ import annotations

import numpy as np

from rectify.ortho.raster import SMALL_BOX, rasterise_max, splat_max


def test_square_known_answer_and_interpolation():
    xy = np.array([[0, 0], [9, 0], [9, 9], [0, 9]], float)
    z, fid = rasterise_max(xy, xy[:, 0] + 2 * xy[:, 1], [[0, 1, 2], [0, 2, 3]], (12, 12), face_ids=True)
    assert np.isfinite(z).sum() == 100  # centres 0..9 inclusive, edges included
    rr, cc = np.nonzero(np.isfinite(z))
    assert np.allclose(z[rr, cc], cc + 2 * rr)  # linear attribute reproduced exactly
    assert set(np.unique(fid[np.isfinite(z)])) == {0, 1}
    assert (fid[~np.isfinite(z)] == -1).all()


def test_nearest_surface_wins_and_edge_on_faces_cover_nothing():
    xy = np.array([[0, 0], [20, 0], [0, 20], [5, 5], [15, 5], [5, 15], [2, 2], [2, 2], [18, 2]], float)
    val = np.array([0, 0, 0, 1, 1, 1, 5, 9, 5], float)
    z, fid = rasterise_max(xy, val, [[0, 1, 2], [3, 4, 5], [6, 7, 8]], (21, 21), face_ids=True)
    assert z[6, 6] == 1 and fid[6, 6] == 1  # the raised triangle is in front
    assert z[1, 1] == 0 and fid[1, 1] == 0
    assert not (fid == 2).any()  # zero area in the raster: skipped


def test_large_triangle_path_equals_bulk_path():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-5, 105, (30, 2))
    val = rng.uniform(0, 1, 30)
    faces = rng.integers(0, 30, (40, 3))
    big, _ = rasterise_max(xy, val, faces, (100, 100))
    # the same triangles cut so small that all go through the bulk path
    z_small, _ = rasterise_max(xy, val, faces, (100, 100), max_samples=SMALL_BOX)
    assert np.array_equal(np.isfinite(big), np.isfinite(z_small))
    assert np.allclose(big[np.isfinite(big)], z_small[np.isfinite(z_small)])


def test_splat_keeps_the_outermost_point_and_its_payload():
    zbuf = np.full(4, -np.inf)
    out = np.zeros((4, 1))
    splat_max(zbuf, np.array([1, 1, 1, 3]), np.array([0.2, 0.9, 0.5, -1.0]), np.array([[1], [2], [3], [4]]), out)
    splat_max(zbuf, np.array([1, 3]), np.array([0.1, 0.0]), np.array([[5], [6]]), out)
    assert zbuf.tolist() == [-np.inf, 0.9, -np.inf, 0.0]
    assert out[:, 0].tolist() == [0, 2, 0, 6]
