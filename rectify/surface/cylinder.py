"""A developed cylinder: the surface of a round tower, an apse or a silo, seen by a posed camera.

Facade (X, Y) is the *developed* frame: X = r theta, metres along the arc from the zero line
(theta counter-clockwise seen from above the axis, i.e. to the right as seen from outside),
Y = the height along the axis, metres (the H of the axis point plus the distance along the
axis from it: Y = H for a vertical axis). Development is an isometry, so the output keeps
lengths along and across the arc.

The surface knows the camera's pose in the survey frame (E, N, H): ``R`` rotates world
offsets into the camera frame (OpenCV: x right, y down, z forward) and ``C`` is the
projection centre, so that a developed point maps to undistorted pixels by
K R (P(X, Y) - C). It is seen where it faces the camera: the angle between the view ray and
the outward normal (the incidence) is under ``max_incidence_deg`` (75 by default: beyond it
the photo's pixels stretch along the arc by more than 1 / cos 75 = 3.9).

:class:`RevolutionSurface` holds what a cylinder and a cone share (a surface of revolution
with a straight generator, radius r0 + k h at height h along the axis); the cone is
:class:`rectify.surface.cone.ConeSurface`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["RevolutionSurface", "CylinderSurface", "DEFAULT_MAX_INCIDENCE_DEG"]

#: Developed where the view ray meets the surface at less than this angle from its normal.
DEFAULT_MAX_INCIDENCE_DEG = 75.0
_FD_STEP_M = 1e-4


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float).reshape(3)
    return v / np.linalg.norm(v)


class RevolutionSurface:
    """A surface of revolution with a straight generator, developed, seen by a posed camera.

    axis_point : (3,) E, N, H metres on the axis; axis : (3,) its direction (made unit, up)
    r0 : radius at the axis point, metres; k : d(radius)/d(height along the axis)
    zero : (3,) a direction at right angles to the axis (made so): theta = 0
    K : (3, 3) camera matrix of undistorted pixels; R : (3, 3) world -> camera rotation;
    C : (3,) projection centre, E, N, H metres
    theta_centre : radians, the middle of the branch of theta (-pi, pi] is measured on
    max_incidence_deg : the largest angle between view ray and normal that is developed
    """

    kind = "revolution"

    def __init__(
        self, axis_point, axis, r0, k, zero, K, R, C, *, theta_centre=0.0, max_incidence_deg=DEFAULT_MAX_INCIDENCE_DEG
    ):
        self.p = np.asarray(axis_point, float).reshape(3)
        a = _unit(axis)
        self.a = a if a[2] >= 0 else -a
        self.r0, self.k = float(r0), float(k)
        z = np.asarray(zero, float).reshape(3)
        self.z0 = _unit(z - (z @ self.a) * self.a)
        self.b0 = np.cross(self.a, self.z0)  # theta = +90 deg: counter-clockwise seen from above
        self.K = np.asarray(K, float).reshape(3, 3)
        self.R = np.asarray(R, float).reshape(3, 3)
        self.C = np.asarray(C, float).reshape(3)
        self.theta_centre = float(theta_centre)
        self.max_incidence_deg = float(max_incidence_deg)
        self._cos_max = math.cos(math.radians(self.max_incidence_deg))

    # ------------------------------------------------------------------ 3D geometry
    def cylindrical(self, P) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(theta (N,) radians on the branch about theta_centre, h (N,) metres along the axis,
        radial distance (N,) metres) of (N, 3) world points."""
        w = np.asarray(P, float).reshape(-1, 3) - self.p
        h = w @ self.a
        perp = w - h[:, None] * self.a
        theta = np.arctan2(perp @ self.b0, perp @ self.z0)
        theta = self.theta_centre + (theta - self.theta_centre + np.pi) % (2 * np.pi) - np.pi
        return theta, h, np.linalg.norm(perp, axis=1)

    def point(self, theta, h) -> np.ndarray:
        """(N, 3) world points on the surface at (N,) theta radians and heights h (metres)."""
        theta, h = np.asarray(theta, float).ravel(), np.asarray(h, float).ravel()
        rho = self.r0 + self.k * h
        radial = np.cos(theta)[:, None] * self.z0 + np.sin(theta)[:, None] * self.b0
        return self.p + h[:, None] * self.a + rho[:, None] * radial

    def normal(self, theta) -> np.ndarray:
        """(N, 3) outward unit normals at (N,) theta (the normal does not change along a generator)."""
        theta = np.asarray(theta, float).ravel()
        radial = np.cos(theta)[:, None] * self.z0 + np.sin(theta)[:, None] * self.b0
        return (radial - self.k * self.a) / math.sqrt(1.0 + self.k * self.k)

    # ------------------------------------------------------------------ development
    def develop(self, theta, h) -> np.ndarray:
        """(N, 2) developed X, Y metres of surface points (theta radians, h metres); per kind."""
        raise NotImplementedError

    def undevelop(self, XY) -> tuple[np.ndarray, np.ndarray]:
        """(theta, h) (N,) of (N, 2) developed metres; per kind."""
        raise NotImplementedError

    def to_world(self, XY) -> np.ndarray:
        """(N, 3) E, N, H of (N, 2) developed metres."""
        return self.point(*self.undevelop(XY))

    def to_developed(self, P) -> np.ndarray:
        """(N, 2) developed metres of (N, 3) world points (their projection along the
        normal onto the surface keeps theta and, for a cylinder, h)."""
        theta, h, radial = self.cylindrical(P)
        if self.k != 0.0:  # foot of the perpendicular on the generator line in (h, rho)
            g = np.array([1.0, self.k]) / math.sqrt(1.0 + self.k * self.k)
            h = (h * g[0] + (radial - self.r0) * g[1]) * g[0]
        return self.develop(theta, h)

    # ------------------------------------------------------------------ camera
    def _camera(self, P) -> np.ndarray:
        return (np.asarray(P, float).reshape(-1, 3) - self.C) @ self.R.T

    def incidence_cos(self, XY) -> np.ndarray:
        """(N,) cosine of the angle between the outward normal and the direction to the camera."""
        theta, h = self.undevelop(XY)
        P = self.point(theta, h)
        view = self.C - P
        return np.einsum("ij,ij->i", self.normal(theta), view) / np.linalg.norm(view, axis=1)

    def visible(self, XY) -> np.ndarray:
        """(N,) bool: the developed point faces the camera within ``max_incidence_deg`` and lies
        in front of it (a convex surface seen from outside hides nothing else)."""
        XY = np.asarray(XY, float).reshape(-1, 2)
        with np.errstate(invalid="ignore"):
            ok = self.incidence_cos(XY) > self._cos_max
            ok &= self._camera(self.to_world(XY))[:, 2] > 0
        return ok & np.isfinite(XY).all(axis=1)

    def view_cosine(self, K, XY) -> np.ndarray:
        """(N,) |cos| of the angle between the view ray and the normal at (N, 2) developed metres
        (``K`` is the surface's own camera; kept for the protocol)."""
        return np.abs(self.incidence_cos(XY))

    def to_photo(self, XY) -> np.ndarray:
        """(N, 2) undistorted pixels of (N, 2) developed metres (unmasked; NaN behind the camera)."""
        Pc = self._camera(self.to_world(XY))
        z = Pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = Pc[:, 0] / z, Pc[:, 1] / z
        K = self.K
        uv = np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=1)
        uv[~(z > 0)] = np.nan
        return uv

    def jacobian(self, XY) -> np.ndarray:
        """(N, 2, 2) d(u, v)/d(X, Y), undistorted pixels per metre (central differences)."""
        return self.to_photo_and_jacobian(XY)[1]

    def to_photo_and_jacobian(self, XY) -> tuple[np.ndarray, np.ndarray]:
        """((N, 2) undistorted pixels, (N, 2, 2) d(u, v)/d(X, Y)) of (N, 2) developed metres."""
        XY = np.asarray(XY, float).reshape(-1, 2)
        J = np.empty((len(XY), 2, 2))
        for j in range(2):
            e = np.zeros(2)
            e[j] = _FD_STEP_M
            J[:, :, j] = (self.to_photo(XY + e) - self.to_photo(XY - e)) / (2 * _FD_STEP_M)
        return self.to_photo(XY), J

    def rays(self, uv) -> np.ndarray:
        """(N, 3) world directions of the rays of (N, 2) undistorted pixels."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        xyz = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(self.K).T
        return xyz @ self.R

    def to_facade(self, uv, facing_only: bool = True) -> np.ndarray:
        """(N, 2) developed metres where the rays of (N, 2) undistorted pixels first meet the
        surface (NaN where they miss it, or, with ``facing_only``, meet it at a point that
        does not face the camera within ``max_incidence_deg``)."""
        D = self.rays(uv)
        W0 = self.C - self.p
        h0, Da = W0 @ self.a, D @ self.a
        W0p = W0 - h0 * self.a
        Dp = D - Da[:, None] * self.a
        rho0 = self.r0 + self.k * h0
        A = np.einsum("ij,ij->i", Dp, Dp) - self.k**2 * Da**2
        B = 2 * (Dp @ W0p - self.k * Da * rho0)
        Cc = W0p @ W0p - rho0**2
        with np.errstate(invalid="ignore", divide="ignore"):
            disc = np.sqrt(B * B - 4 * A * Cc)
            roots = np.stack([(-B - disc) / (2 * A), (-B + disc) / (2 * A)], axis=1)
            rho = rho0 + self.k * Da[:, None] * roots
            roots[~((roots > 0) & (rho >= 0))] = np.inf
        t = roots.min(axis=1)
        out = np.full((len(D), 2), np.nan)
        hit = np.isfinite(t)
        if hit.any():
            out[hit] = self.to_developed(self.C + t[hit, None] * D[hit])
            if facing_only:
                out[hit & ~self.visible(np.where(hit[:, None], out, 0.0))] = np.nan
        return out

    def sees(self, uv) -> np.ndarray:
        """(N,) bool: the undistorted pixel's ray meets the surface where it faces the camera."""
        return np.isfinite(self.to_facade(uv)).all(axis=1)

    def footprint(self, border_uv) -> np.ndarray:
        """(M, 2) developed metres of the photo border's rays that meet the surface (M = 0
        when the whole surface lies inside the photo: the caller then takes the control extent)."""
        XY = self.to_facade(np.asarray(border_uv, float).reshape(-1, 2))
        return XY[np.isfinite(XY).all(axis=1)]


class CylinderSurface(RevolutionSurface):
    """A developed cylinder (``k`` = 0): X = r0 theta, Y = H of the axis point + h."""

    kind = "cylinder"

    def __init__(self, axis_point, axis, radius, zero, K, R, C, **kw):
        super().__init__(axis_point, axis, radius, 0.0, zero, K, R, C, **kw)

    def __repr__(self) -> str:
        return f"CylinderSurface(radius={self.r0:.4f} m, axis={self.a.round(5).tolist()})"

    def develop(self, theta, h) -> np.ndarray:
        return np.column_stack([self.r0 * np.asarray(theta, float).ravel(), self.p[2] + np.asarray(h, float).ravel()])

    def undevelop(self, XY) -> tuple[np.ndarray, np.ndarray]:
        XY = np.asarray(XY, float).reshape(-1, 2)
        return XY[:, 0] / self.r0, XY[:, 1] - self.p[2]
