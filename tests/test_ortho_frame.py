"""Facade frame of an orthophoto (rectify.ortho.frame)."""

from __future__ import annotations

import numpy as np
import pytest

from rectify.errors import PointsError
from rectify.ortho.frame import fit_plane_robust, orient_plane, plane_from_three
from rectify.synthetic.relief import facade_to_world, relief_scene, world_plane


def test_three_points_define_origin_axes_and_normal():
    wp = world_plane(30.0)
    A, B, C = facade_to_world(np.array([[0, 0, 0], [8, 0, 0], [0, 6, 0]], float), wp)
    p = plane_from_three(A, B, C)
    assert np.allclose(p.origin, A)
    assert np.allclose(p.x_axis, wp.x_axis) and np.allclose(p.y_axis, wp.y_axis)
    assert np.allclose(p.normal, wp.normal)
    assert np.allclose(p.to_plane(np.array([C]))[0], [[0, 6]])


def test_collinear_or_coincident_points_are_refused():
    with pytest.raises(PointsError, match="collinear"):
        plane_from_three([0, 0, 0], [1, 0, 0], [2, 0.0001, 0])
    with pytest.raises(PointsError, match="collinear"):
        plane_from_three([0, 0, 0], [0, 0, 0], [0, 0, 1], names=("A", "B", "C"))


def test_robust_fit_finds_the_wall_not_the_balconies():
    scene, wp = relief_scene(), world_plane(30.0)
    P, _ = scene.sample_cloud(200_000, seed=1)
    W = facade_to_world(P, wp)
    p = fit_plane_robust(W, towards=("direction", wp.normal))
    assert np.degrees(np.arccos(min(1.0, abs(p.normal @ wp.normal)))) < 0.05
    assert abs((p.origin - wp.origin) @ wp.normal) < 0.005  # the wall, not pulled towards the balconies
    assert p.normal @ wp.normal > 0 and np.allclose(p.y_axis, [0, 0, 1], atol=1e-3)
    # a plain least-squares plane passes through the centroid, which relief moves off the wall
    assert abs(float(np.mean((W - wp.origin) @ wp.normal))) > 0.02


def test_orient_plane_flips_x_and_normal_only():
    wp = world_plane(30.0)
    flipped = orient_plane(wp, wp.origin - 5 * wp.normal)
    assert np.allclose(flipped.normal, -wp.normal) and np.allclose(flipped.x_axis, -wp.x_axis)
    assert np.allclose(flipped.y_axis, wp.y_axis)
    assert orient_plane(wp, wp.origin + wp.normal) is wp
