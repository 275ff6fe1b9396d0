"""Stepped planes: a wall with parts in front of it or set back (balconies, pilasters, a bay,
a loggia), each part a polygon of the wall's facade frame at its own depth.

Facade (X, Y) is the wall's frame; the output is orthographic: at (X, Y) it shows the part
nearest the viewer whose polygon holds the point (the wall, depth 0, elsewhere). With the
camera pose (K, R, C in the facade frame: x_cam = R (P - C)) a part at depth d maps by its
own plane homography K [r1 r2 t + d r3]:

    (u, v) ~ K R ((X, Y, d) - C).

A part is a prism: its polygon swept from the wall to its depth. A point is hidden when the
ray from it to the camera passes through a nearer part: for every part k deeper than the
point's own depth Z (nearer the camera), the ray's track on the facade between Z and d_k
(the segment from (X, Y) to where the ray reaches depth d_k) must not cross k's polygon. A
point of a recess (d < 0) is hidden when the ray leaves the recess's polygon before it
reaches the wall (the reveals). Hidden points are not valid (nodata, alpha 0): never smeared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rectify.geometry import points_in_polygon, segments_cross_polygon, signed_area
from rectify.homography import ProjectiveTransform
from rectify.surface.plane import PlaneSurface

__all__ = ["SteppedPart", "SteppedSurface"]


@dataclass(frozen=True, eq=False)
class SteppedPart:
    """One part: ``id``, ``polygon`` (M, 2) facade metres (no closing vertex), ``depth_m``
    (metres in front of the wall, positive towards the camera; negative: set back)."""

    id: str
    polygon: np.ndarray
    depth_m: float

    def __post_init__(self):
        p = np.array(self.polygon, dtype=np.float64).reshape(-1, 2)
        p.flags.writeable = False
        object.__setattr__(self, "polygon", p)
        object.__setattr__(self, "depth_m", float(self.depth_m))

    @property
    def area_m2(self) -> float:
        return abs(signed_area(self.polygon))

    def contains(self, XY) -> np.ndarray:
        """(N,) bool: (N, 2) facade points inside the polygon."""
        return points_in_polygon(XY, self.polygon)

    def to_dict(self) -> dict:
        return {
            "id": self.id,
            "depth_m": self.depth_m,
            "area_m2": self.area_m2,
            "polygon": self.polygon.tolist(),
        }


def _in_box(A: np.ndarray, B: np.ndarray, part: SteppedPart) -> np.ndarray:
    """(N,) bool: the box of each segment A[i]-B[i] ((N, 2) metres) meets the part's box."""
    lo, hi = part.polygon.min(axis=0), part.polygon.max(axis=0)
    return ((np.maximum(A, B) >= lo) & (np.minimum(A, B) <= hi)).all(axis=1)


class SteppedSurface:
    """The wall and its parts seen by a posed camera (module docstring).

    K : (3, 3) camera matrix of undistorted pixels; R : (3, 3) facade -> camera rotation;
    C : (3,) projection centre, facade metres (Z > 0 in front of the wall)
    parts : SteppedPart sequence (where polygons overlap, the nearer part wins)
    """

    kind = "stepped"

    def __init__(self, K, R, C, parts):
        self.K = np.asarray(K, float).reshape(3, 3)
        self.R = np.asarray(R, float).reshape(3, 3)
        self.C = np.asarray(C, float).reshape(3)
        self.parts = tuple(sorted(parts, key=lambda p: p.depth_m))  # nearer parts painted last
        t = -self.R @ self.C
        G0 = self.K @ np.column_stack([self.R[:, 0], self.R[:, 1], t])
        H = np.linalg.inv(G0)
        self.wall = PlaneSurface(ProjectiveTransform(H / H[2, 2], front_sign=int(np.sign(H[2, 2]))))

    def __repr__(self) -> str:
        return f"SteppedSurface({len(self.parts)} parts, depths {[p.depth_m for p in self.parts]})"

    # ------------------------------------------------------------------ depth
    def part_index(self, XY) -> np.ndarray:
        """(N,) index into :attr:`parts` of the part shown at (N, 2) facade metres, -1 for the wall."""
        XY = np.asarray(XY, float).reshape(-1, 2)
        idx = np.full(len(XY), -1)
        for k, part in enumerate(self.parts):
            sel = np.flatnonzero(_in_box(XY, XY, part))  # the polygon test only inside its box
            idx[sel[part.contains(XY[sel])]] = k
        return idx

    def depth(self, XY) -> np.ndarray:
        """(N,) metres in front of the wall of the surface shown at (N, 2) facade metres."""
        idx = self.part_index(XY)
        depths = np.array([p.depth_m for p in self.parts] + [0.0])
        return depths[idx]

    # ------------------------------------------------------------------ mapping
    def _xyz(self, XY) -> np.ndarray:
        XY = np.asarray(XY, float).reshape(-1, 2)
        return np.column_stack([XY, self.depth(XY)])

    def to_photo(self, XY) -> np.ndarray:
        """(N, 2) undistorted pixels of (N, 2) facade metres at their part's depth (NaN behind)."""
        return self.to_photo_and_jacobian(XY)[0]

    def jacobian(self, XY) -> np.ndarray:
        """(N, 2, 2) d(u, v)/d(X, Y) within each point's part (its own plane homography)."""
        return self.to_photo_and_jacobian(XY)[1]

    def to_photo_and_jacobian(self, XY) -> tuple[np.ndarray, np.ndarray]:
        P = self._xyz(XY)
        hom = (P - self.C) @ (self.K @ self.R).T
        w = hom[:, 2]
        M = self.K @ self.R[:, :2]  # d(hom)/d(X, Y), the same for every part
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = hom[:, :2] / w[:, None]
            J = (M[None, :2, :] - uv[:, :, None] * M[None, 2:3, :]) / w[:, None, None]
        uv[~(w > 0)] = np.nan
        return uv, J

    def _track(self, XY, Z, level) -> np.ndarray:
        """(N, 2) where the rays from (XY, Z) to the camera reach depth ``level`` (N,)."""
        s = (level - Z) / (self.C[2] - Z)
        return XY + s[:, None] * (self.C[:2] - XY)

    def visible(self, XY) -> np.ndarray:
        """(N,) bool: in front of the camera and not hidden by a nearer part (module docstring)."""
        XY = np.asarray(XY, float).reshape(-1, 2)
        idx = self.part_index(XY)
        Z = np.array([p.depth_m for p in self.parts] + [0.0])[idx]
        ok = np.isfinite(XY).all(axis=1) & (Z < self.C[2])
        ok &= ((np.column_stack([XY, Z]) - self.C) @ self.R[2]) > 0
        for part in self.parts:
            sel = np.flatnonzero(ok & (Z < part.depth_m))
            if sel.size:
                end = self._track(XY[sel], Z[sel], np.full(sel.size, part.depth_m))
                near = _in_box(XY[sel], end, part)
                sel, end = sel[near], end[near]
                ok[sel[segments_cross_polygon(XY[sel], end, part.polygon)]] = False
        for k, part in enumerate(self.parts):
            sel = np.flatnonzero(ok & (idx == k) & (part.depth_m < 0))
            if sel.size:  # a recess: the ray must leave through its opening, not its reveals
                end = self._track(XY[sel], Z[sel], np.zeros(sel.size))
                ok[sel[segments_cross_polygon(XY[sel], end, part.polygon)]] = False
        return ok

    def to_facade(self, uv) -> np.ndarray:
        """(N, 2) facade metres shown at (N, 2) undistorted pixels: the nearest level whose hit
        lies where that level is shown, NaN where that point is hidden (a side face)."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        d = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(self.K).T @ self.R
        out = np.full((len(uv), 2), np.nan)
        best = np.full(len(uv), -np.inf)
        for level in sorted({0.0, *(p.depth_m for p in self.parts)}):
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (level - self.C[2]) / d[:, 2]
            XY = self.C[:2] + s[:, None] * d[:, :2]
            ok = (s > 0) & np.isfinite(XY).all(axis=1)
            ok[ok] = np.isclose(self.depth(XY[ok]), level)
            take = ok & (level > best)
            out[take], best[take] = XY[take], level
        found = np.isfinite(out).all(axis=1)
        found[found] = self.visible(out[found])
        out[~found] = np.nan
        return out

    def sees(self, uv) -> np.ndarray:
        """(N,) bool: the pixel shows a visible point of the wall or a part."""
        return np.isfinite(self.to_facade(uv)).all(axis=1)

    def footprint(self, border_uv) -> np.ndarray:
        """The wall plane's footprint (:meth:`rectify.surface.plane.PlaneSurface.footprint`)."""
        return self.wall.footprint(border_uv)

    def view_cosine(self, K, XY) -> np.ndarray:
        """(N,) |cos| of the angle between the view ray and the wall's normal (every part is parallel to it)."""
        P = self._xyz(XY)
        v = P - self.C
        return np.abs(v[:, 2]) / np.linalg.norm(v, axis=1)
