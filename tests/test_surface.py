"""rectify.surface: the Surface protocol and the plane surface of a fitted homography.

The plane views are built from a pinhole camera, G = K [r1 r2 t] (facade metres -> pixels),
independently of rectify; OpenCV's perspectiveTransform is the reference mapping.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rectify.homography import ProjectiveTransform
from rectify.surface import PlaneSurface, Surface

W, H = 1200, 900
K = np.array([[1000.0, 0.0, 600.0], [0.0, 1010.0, 450.0], [0.0, 0.0, 1.0]])


def view(yaw_deg: float, pitch_deg: float = 0.0, distance: float = 10.0, target=(5.0, 3.0)):
    """(G (3, 3) facade metres -> undistorted px, R, C) of a camera looking at ``target`` on the
    facade Z = 0 from ``distance`` metres, yawed and pitched (image up = facade up)."""
    a, b = math.radians(yaw_deg), math.radians(pitch_deg)
    z = np.array([math.sin(a) * math.cos(b), math.sin(b), -math.cos(a) * math.cos(b)])  # view direction
    C = np.array([target[0], target[1], 0.0]) - distance * z
    x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.vstack([x, y, z])  # world -> camera
    t = -R @ C
    G = K @ np.column_stack([R[:, 0], R[:, 1], t])
    return G / G[2, 2], R, C


def plane(yaw_deg: float, pitch_deg: float = 0.0, distance: float = 10.0):
    G, R, C = view(yaw_deg, pitch_deg, distance)
    Hm = np.linalg.inv(G)
    return PlaneSurface(ProjectiveTransform(Hm / Hm[2, 2])), G, R, C


def facade_points(rng, n: int = 200) -> np.ndarray:
    return rng.uniform([0.0, 0.0], [10.0, 6.0], (n, 2))


def test_plane_surface_is_a_surface():
    surface, *_ = plane(20.0)
    assert isinstance(surface, Surface)
    assert surface.kind == "plane"


@settings(max_examples=60, deadline=None)
@given(
    yaw=st.floats(-50.0, 50.0),
    pitch=st.floats(-20.0, 20.0),
    distance=st.floats(4.0, 40.0),
    X=st.floats(0.0, 10.0),
    Y=st.floats(0.0, 6.0),
)
def test_round_trip_photo_facade(yaw, pitch, distance, X, Y):
    surface, *_ = plane(yaw, pitch, distance)
    XY = np.array([[X, Y]])
    uv = surface.to_photo(XY)
    assert uv.shape == (1, 2) and uv.dtype == np.float64
    assert surface.sees(uv).all()
    np.testing.assert_allclose(surface.to_facade(uv), XY, atol=1e-9 * max(1.0, distance))
    back = surface.to_photo(surface.to_facade(uv))
    np.testing.assert_allclose(back, uv, atol=1e-6)


@pytest.mark.parametrize("yaw,pitch", [(0.0, 0.0), (35.0, 5.0), (-55.0, -12.0)])
def test_jacobian_against_finite_differences(yaw, pitch):
    surface, *_ = plane(yaw, pitch)
    XY = facade_points(np.random.default_rng(1))
    J = surface.jacobian(XY)
    assert J.shape == (len(XY), 2, 2)
    h = 1e-5
    Jfd = np.stack(
        [
            (surface.to_photo(XY + [h, 0]) - surface.to_photo(XY - [h, 0])) / (2 * h),
            (surface.to_photo(XY + [0, h]) - surface.to_photo(XY - [0, h])) / (2 * h),
        ],
        axis=2,
    )
    np.testing.assert_allclose(J, Jfd, rtol=1e-6, atol=1e-6)
    uv, J2 = surface.to_photo_and_jacobian(XY)
    np.testing.assert_array_equal(uv, surface.to_photo(XY))
    np.testing.assert_array_equal(J2, J)
    # the inverse of the transform's own Jacobian d(X, Y)/d(u, v)
    np.testing.assert_allclose(np.linalg.inv(surface.transform.jacobian_points(uv)), J, rtol=1e-9)


@pytest.mark.parametrize("yaw", [0.0, 30.0, -45.0])
def test_agrees_with_opencv_perspective_transform(yaw):
    surface, G, _, _ = plane(yaw, 4.0)
    XY = facade_points(np.random.default_rng(2))
    ref = cv2.perspectiveTransform(XY.reshape(-1, 1, 2), G).reshape(-1, 2)
    np.testing.assert_allclose(surface.to_photo(XY), ref, rtol=1e-12, atol=1e-9)
    uv = ref
    back = cv2.perspectiveTransform(uv.reshape(-1, 1, 2), np.linalg.inv(G)).reshape(-1, 2)
    np.testing.assert_allclose(surface.to_facade(uv), back, rtol=1e-12, atol=1e-9)
    # the 3 x 3 of the fused maps is G up to scale, oriented so that s > 0 in front
    M = surface.photo_homography(oriented=True)
    np.testing.assert_allclose(M / M[2, 2], G, rtol=1e-9, atol=1e-12)
    assert (np.column_stack([XY, np.ones(len(XY))]) @ M.T)[:, 2].min() > 0


def border(n: int = 64) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    left, right, top, bottom = -0.5, W - 0.5, -0.5, H - 0.5
    return np.vstack(
        [
            np.column_stack([left + t * (right - left), np.full_like(t, top)]),
            np.column_stack([np.full_like(t, right), top + t * (bottom - top)]),
            np.column_stack([right - t * (right - left), np.full_like(t, bottom)]),
            np.column_stack([np.full_like(t, left), bottom - t * (bottom - top)]),
        ]
    )


def test_footprint_of_a_photo_that_sees_only_facade_is_the_mapped_border():
    surface, *_ = plane(25.0, 3.0)
    uv = border()
    assert surface.sees(uv).all()
    np.testing.assert_allclose(surface.footprint(uv), surface.transform(uv), rtol=1e-12, atol=1e-12)


def test_footprint_across_the_horizon_reaches_toward_it():
    # yawed 65 degrees with a 62 degree horizontal field of view: the facade's vanishing line
    # crosses the photo, and the pixels beyond it look past the facade
    surface, *_ = plane(65.0, 0.0, 6.0)
    uv = border()
    front = surface.sees(uv)
    assert front.any() and not front.all()
    fp = surface.footprint(uv)
    n_front = int(front.sum())
    np.testing.assert_allclose(fp[:n_front], surface.transform(uv[front]), rtol=1e-12, atol=1e-12)
    far = fp[n_front:]
    assert len(far) >= 2  # one step onto the horizon where the border leaves and re-enters the facade
    # the added points see the facade from the front, far beyond the mapped border
    assert surface.sees(surface.to_photo(far)).all()
    centre = fp[:n_front].mean(axis=0)
    assert np.linalg.norm(far - centre, axis=1).min() > 10 * np.linalg.norm(fp[:n_front] - centre, axis=1).max()
    # no border pixel in front: nothing seen
    sky = uv[~front]
    assert surface.footprint(sky).shape == (0, 2)


def test_sees_is_the_transforms_front_side():
    surface, *_ = plane(65.0, 0.0, 6.0)
    uv = border()
    np.testing.assert_array_equal(surface.sees(uv), surface.transform.in_front(uv))


def test_view_cosine_and_plane_in_camera():
    frontal, *_ = plane(0.0)
    XY = np.array([[5.0, 3.0]])
    assert frontal.view_cosine(K, XY) == pytest.approx([1.0], abs=1e-12)
    surface, G, R, C = plane(35.0)
    target = np.array([[5.0, 3.0]])  # on the optical axis: the angle is the yaw
    assert surface.view_cosine(K, target) == pytest.approx([math.cos(math.radians(35.0))], rel=1e-9)
    M = surface.plane_in_camera(K)
    expected = np.column_stack([R[:, 0], R[:, 1], -R @ C])
    s = M[2, 2] / expected[2, 2]
    np.testing.assert_allclose(M / s, expected, rtol=1e-9, atol=1e-9)
