"""One facade plane: the surface of a fitted 8-parameter projective transform.

The transform H (:class:`rectify.homography.ProjectiveTransform`) maps undistorted photo
pixels to facade metres; the surface maps the other way with its exact matrix inverse
G = H^-1 (not rescaled, so that G [X, Y, 1] = [u, v, 1] / d with d the denominator
a7 u + a8 v + 1 of H). The 3 x 3 matrices are for OpenCV's fused maps and the plane's
pose (:meth:`PlaneSurface.photo_homography`, :meth:`PlaneSurface.plane_in_camera`);
everything else asks the mapping methods of :class:`rectify.surface.base.Surface`.
"""

from __future__ import annotations

import numpy as np

from rectify.homography import ProjectiveTransform

__all__ = ["PlaneSurface"]


class PlaneSurface:
    """The facade plane seen through ``transform`` (undistorted photo pixels -> facade metres).

    Implements :class:`rectify.surface.base.Surface`; the front of the plane is the side of
    the photo's horizon line a7 u + a8 v + 1 = 0 where the control points are
    (``transform.front_sign``).
    """

    kind = "plane"

    def __init__(self, transform: ProjectiveTransform):
        self.transform = transform
        self._G = np.linalg.inv(np.asarray(transform.params, dtype=np.float64))  # metres -> undistorted px
        self._G.flags.writeable = False

    def __repr__(self) -> str:
        return f"PlaneSurface({self.transform!r})"

    @property
    def front_sign(self) -> float:
        """-1.0 or +1.0: the sign of the denominator a7 u + a8 v + 1 on the side the camera sees."""
        return -1.0 if self.transform.front_sign < 0 else 1.0

    # ------------------------------------------------------------------ mapping
    def to_photo(self, XY) -> np.ndarray:
        """(N, 2) undistorted pixels G (X, Y) of (N, 2) facade metres (unmasked; inf/NaN on
        the line that maps to infinity)."""
        return self.to_photo_and_jacobian(XY)[0]

    def to_facade(self, uv) -> np.ndarray:
        """(N, 2) facade metres H (u, v) of (N, 2) undistorted pixels (unmasked)."""
        return self.transform(np.atleast_2d(np.asarray(uv, dtype=np.float64)))

    def sees(self, uv) -> np.ndarray:
        """(N,) bool: the pixel lies on the control points' side of the horizon line."""
        return np.asarray(self.transform.in_front(uv), dtype=bool)

    def visible(self, XY) -> np.ndarray:
        """(N,) bool: (N, 2) facade metres map to a pixel on the front side of the horizon."""
        uv = self.to_photo(XY)
        ok = np.isfinite(uv).all(axis=1)
        ok[ok] = self.sees(uv[ok])
        return ok

    def jacobian(self, XY) -> np.ndarray:
        """(N, 2, 2) d(u, v)/d(X, Y), undistorted pixels per metre, at (N, 2) facade metres."""
        return self.to_photo_and_jacobian(XY)[1]

    def to_photo_and_jacobian(self, XY) -> tuple[np.ndarray, np.ndarray]:
        """((N, 2) undistorted pixels, (N, 2, 2) d(u, v)/d(X, Y)) of (N, 2) facade metres."""
        XY = np.asarray(XY, dtype=np.float64).reshape(-1, 2)
        P = self._G
        hom = XY @ P[:, :2].T + P[:, 2]
        w = hom[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv_u = hom[:, :2] / w[:, None]
            # d(u)/dX = (P00 - u P20) / w, ... (quotient rule on u = (P0 . x) / (P2 . x))
            Jh = (P[None, :2, :2] - uv_u[:, :, None] * P[None, 2:3, :2]) / w[:, None, None]
        return uv_u, Jh

    # ------------------------------------------------------------------ extent
    def footprint(self, border_uv) -> np.ndarray:
        """(M, 2) facade metres outlining what the photo sees (see
        :meth:`rectify.surface.base.Surface.footprint`); border_uv (N, 2) undistorted pixels."""
        uv_u = np.asarray(border_uv, dtype=np.float64).reshape(-1, 2)
        H = np.asarray(self.transform.params, dtype=np.float64)
        sign = self.front_sign
        hom = np.column_stack([uv_u, np.ones(len(uv_u))]) @ H.T
        den = hom[:, 2] * sign
        scale = np.nanmax(np.abs(den)) if np.any(np.isfinite(den)) else 1.0
        front = np.isfinite(den) & (den > 1e-12 * scale)
        if not front.any():
            return np.zeros((0, 2))
        seen = hom[front, :2] / hom[front, 2:3]
        if front.all():
            return seen
        # Unbounded: the seen region runs off to the horizon between a front border
        # point and the next one behind it. Add a point just in front of the horizon
        # on each such step (den is linear in undistorted pixels) so the outline extends
        # far in that direction, and only there.
        far = []
        n = len(uv_u)
        for i in range(n):
            for j in ((i + 1) % n, (i - 1) % n):
                if front[i] and not front[j] and np.all(np.isfinite(uv_u[j])):
                    eps = 1e-6 * scale
                    t = (den[i] - eps) / (den[i] - den[j])
                    p = uv_u[i] + t * (uv_u[j] - uv_u[i])
                    q = H @ np.array([p[0], p[1], 1.0])
                    if q[2] * sign > 0:
                        far.append(q[:2] / q[2])
        return np.vstack([seen, np.asarray(far)]) if far else seen

    # ------------------------------------------------------------------ camera
    def view_cosine(self, K, XY) -> np.ndarray:
        """(N,) |cos| of the angle between the view ray and the plane normal at (N, 2) metres.

        With K the (3, 3) camera matrix, M = K^-1 G = s [r1 r2 t] maps (X, Y, 1) to the ray
        in the camera frame (Zhang's plane-based calibration), so the normal is n = r1 x r2
        and cos = |n . ray| / |ray|.
        """
        XY = np.asarray(XY, dtype=np.float64).reshape(-1, 2)
        M = np.linalg.inv(np.asarray(K, dtype=np.float64)) @ self._G
        n = np.cross(M[:, 0], M[:, 1])
        n /= np.linalg.norm(n)
        ray = np.column_stack([XY, np.ones(len(XY))]) @ M.T
        return np.abs(ray @ n) / np.linalg.norm(ray, axis=1)

    def plane_in_camera(self, K) -> np.ndarray:
        """(3, 3) M = K^-1 G = s [r1 r2 t]: the plane's X and Y axes and origin in the camera
        frame of the (3, 3) camera matrix K, up to one scale s (of either sign)."""
        return np.linalg.solve(K, self._G)

    def photo_homography(self, oriented: bool = False) -> np.ndarray:
        """(3, 3) G = H^-1, facade (X, Y, 1) -> homogeneous undistorted pixel (s u, s v, s).

        oriented : multiply by the front sign, so that s > 0 in front of the camera.
        For the fused OpenCV maps of the resampler; other callers use the mapping methods.
        """
        return self.front_sign * self._G if oriented else self._G.copy()
