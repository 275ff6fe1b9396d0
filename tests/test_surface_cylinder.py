"""Developed cylinders and cones (rectify.surface.cylinder, rectify.surface.cone): the developed
frame is an isometry, the photo mapping is the camera's projection, rays come back."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rectify.surface import Surface
from rectify.surface.cone import ConeSurface
from rectify.surface.cylinder import CylinderSurface
from rectify.synthetic.shot import _axes_from_direction

K = np.array([[1400.0, 0.0, 799.5], [0.0, 1400.0, 599.5], [0.0, 0.0, 1.0]])
AXIS_POINT = np.array([500.0, 800.0, 20.0])


def camera(distance=12.0):
    C = AXIS_POINT + [0.0, -distance, 3.0]  # south of the axis
    return _axes_from_direction(AXIS_POINT + [0, 0, 3.0] - C, up=(0.0, 0.0, 1.0)), C


def cylinder(**kw):
    R, C = camera()
    return CylinderSurface(AXIS_POINT, (0, 0, 1), 3.0, (0, -1, 0), K, R, C, theta_centre=0.0, **kw)


def cone():
    R, C = camera()
    return ConeSurface(AXIS_POINT, (0, 0, 1), 3.0, -0.2, (0, -1, 0), K, R, C)


def test_surfaces_implement_the_protocol():
    assert isinstance(cylinder(), Surface) and isinstance(cone(), Surface)


@pytest.mark.parametrize("make", [cylinder, cone])
def test_development_round_trips(make):
    s = make()
    rng = np.random.default_rng(0)
    XY = np.column_stack([rng.uniform(-2.0, 2.0, 50), rng.uniform(21.0, 26.0, 50)])
    P = s.to_world(XY)
    assert np.allclose(s.to_developed(P), XY, atol=1e-9)
    w = P - AXIS_POINT
    h = w[:, 2]
    assert np.allclose(np.hypot(w[:, 0], w[:, 1]), s.r0 + s.k * h, atol=1e-9)  # on the surface


@pytest.mark.parametrize("make", [cylinder, cone])
def test_development_is_an_isometry(make):
    """Short steps in X and Y on the development have the same length on the surface."""
    s = make()
    XY = np.array([[0.3, 22.0], [-1.5, 24.0], [1.2, 21.0]])
    for d in ([1e-4, 0.0], [0.0, 1e-4], [7e-5, 7e-5]):
        length = np.linalg.norm(s.to_world(XY + d) - s.to_world(XY), axis=1)
        assert np.allclose(length, np.hypot(*d), rtol=1e-6)


def test_cylinder_arc_length_is_radius_times_angle():
    s = cylinder()
    XY = np.array([[0.0, 22.0], [3.0 * math.pi / 4, 22.0]])
    theta, h = s.cylindrical(s.to_world(XY))[:2]
    assert np.allclose(theta, [0.0, math.pi / 4]) and np.allclose(h, 2.0)


@pytest.mark.parametrize("make", [cylinder, cone])
def test_to_photo_is_the_projection_and_rays_come_back(make):
    s = make()
    XY = np.column_stack([np.linspace(-2.0, 2.0, 9), np.linspace(21.0, 25.0, 9)])
    P = s.to_world(XY)
    Pc = (P - s.C) @ s.R.T
    uv = np.column_stack([K[0, 0] * Pc[:, 0] / Pc[:, 2] + K[0, 2], K[1, 1] * Pc[:, 1] / Pc[:, 2] + K[1, 2]])
    assert np.allclose(s.to_photo(XY), uv, atol=1e-9)
    assert s.visible(XY).all()
    assert np.allclose(s.to_facade(uv), XY, atol=1e-7)
    assert s.sees(uv).all()


def test_the_back_and_the_grazing_sides_are_not_visible():
    """65 deg round from the camera the view meets the wall at about 79 deg from its normal."""
    s = cylinder()
    XY = np.array([[3.0 * math.pi, 22.0], [3.0 * math.radians(65), 22.0], [3.0 * math.radians(40), 22.0]])
    assert s.visible(XY).tolist() == [False, False, True]
    # the ray of the back point's pixel meets the front first: not that point
    back = s.to_facade(s.to_photo(XY[:1]))
    assert not np.allclose(back, XY[:1], atol=1e-3)
    wide = cylinder(max_incidence_deg=89.0)
    assert wide.visible(XY[1:2]).all()


def test_jacobian_matches_finite_differences():
    s = cone()
    XY = np.array([[0.4, 22.5]])
    _, J = s.to_photo_and_jacobian(XY)
    h = 1e-3
    num = np.column_stack(
        [
            (s.to_photo(XY + [h, 0]) - s.to_photo(XY - [h, 0]))[0] / (2 * h),
            (s.to_photo(XY + [0, h]) - s.to_photo(XY - [0, h]))[0] / (2 * h),
        ]
    )
    assert np.allclose(J[0], num, rtol=1e-5)


def test_view_cosine_is_the_incidence():
    s = cylinder()
    XY = np.array([[0.0, 23.0]])  # facing the camera, at its height: square-on
    assert s.view_cosine(K, XY)[0] > 0.999
