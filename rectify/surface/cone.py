"""A developed cone: a spire, a chimney, a conical roof, seen by a posed camera.

The cone of :class:`rectify.surface.cylinder.RevolutionSurface` with k != 0 (radius
r0 + k h, half-angle phi = atan|k|, apex at h_a = -r0 / k) develops into a circular sector:
a point at slant distance l from the apex along its generator (l = (h - h_a) / cos phi,
negative below an apex on top) and angle theta about the axis goes to the polar position
(|l|, psi = theta sin phi) about the developed apex A = (0, Y_A), Y_A = H of the axis point
+ h_a:

    X = |l| sin psi,   Y = Y_A + l cos psi.

On the zero line (theta = 0) Y = Y_A + l: metres along the generator; X runs to the right
as seen from outside, as on a cylinder. The development is an isometry.
"""

from __future__ import annotations

import math

import numpy as np

from rectify.errors import DegenerateError
from rectify.surface.cylinder import RevolutionSurface

__all__ = ["ConeSurface"]


class ConeSurface(RevolutionSurface):
    """A developed cone (see the module docstring); the arguments as for the base class, k != 0."""

    kind = "cone"

    def __init__(self, axis_point, axis, r0, k, zero, K, R, C, **kw):
        if not (math.isfinite(k) and k != 0.0):
            raise DegenerateError(f"a cone needs a non-zero slope of its radius, got {k!r}: develop it as a cylinder")
        super().__init__(axis_point, axis, r0, k, zero, K, R, C, **kw)
        self.sin_phi = abs(self.k) / math.sqrt(1.0 + self.k * self.k)
        self.cos_phi = 1.0 / math.sqrt(1.0 + self.k * self.k)
        self.h_apex = -self.r0 / self.k
        self.sign = 1.0 if self.k > 0 else -1.0  # the side of the apex the surface lies on
        self.Y_apex = float(self.p[2] + self.h_apex)

    def __repr__(self) -> str:
        return f"ConeSurface(half-angle={math.degrees(math.atan(abs(self.k))):.3f} deg, apex h={self.h_apex:.3f} m)"

    def develop(self, theta, h) -> np.ndarray:
        theta, h = np.asarray(theta, float).ravel(), np.asarray(h, float).ravel()
        slant = (h - self.h_apex) / self.cos_phi
        psi = theta * self.sin_phi
        return np.column_stack([np.abs(slant) * np.sin(psi), self.Y_apex + slant * np.cos(psi)])

    def undevelop(self, XY) -> tuple[np.ndarray, np.ndarray]:
        XY = np.asarray(XY, float).reshape(-1, 2)
        dx, dy = XY[:, 0], XY[:, 1] - self.Y_apex
        dist = np.hypot(dx, dy)
        psi = np.arctan2(dx, self.sign * dy)
        return psi / self.sin_phi, self.h_apex + self.sign * dist * self.cos_phi
