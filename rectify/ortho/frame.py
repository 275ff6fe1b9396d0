"""The facade frame of an orthophoto: from three points, from control points, or fitted.

Conventions as :mod:`rectify.spatial.facade_plane`: (E, N, H) survey metres in, a
:class:`~rectify.spatial.facade_plane.FacadePlane` out (origin, x_axis, y_axis, normal; X right as
seen from outside, Y up, the normal towards the viewer).

- :func:`plane_from_three`: P1 is the origin, X runs from P1 towards P2, Y lies in the
  plane at right angles to X on the side of P3, normal = X x Y. Give P1 bottom-left,
  P2 bottom-right and P3 top-left as seen from outside, and the frame is the usual one.
- :func:`fit_plane_robust`: the wall plane of a mesh or cloud with relief. A plain
  total-least-squares fit is pulled towards balconies; the fit is repeated on the points
  within a band around the plane (median absolute distance based, at least ``band_m``)
  until the set stops changing, so the dominant plane (the wall) wins. Axes by
  :func:`rectify.spatial.facade_plane.fit_facade_plane` (Y = steepest ascent for a wall), the
  normal's sign from ``towards`` (e.g. the camera or the outward mesh normals).
"""

from __future__ import annotations

import numpy as np

from rectify.errors import PointsError
from rectify.spatial.facade_plane import FacadePlane, fit_facade_plane

__all__ = ["plane_from_three", "fit_plane_robust", "orient_plane", "COLLINEAR_SINE"]

#: sin of the smallest angle at P1 between P1->P2 and P1->P3 accepted (0.5 degrees).
COLLINEAR_SINE = np.sin(np.radians(0.5))


def plane_from_three(P1, P2, P3, *, names=("P1", "P2", "P3"), source: str = "") -> FacadePlane:
    """Facade frame from three points (E, N, H) metres; see the module docstring.

    Raises PointsError when the points coincide or are collinear (within 0.5 degrees)."""
    A, B, C = (np.asarray(p, np.float64).reshape(3) for p in (P1, P2, P3))
    where = f"{source}: " if source else ""
    if not (np.isfinite(A).all() and np.isfinite(B).all() and np.isfinite(C).all()):
        raise PointsError(f"{where}the plane points {', '.join(names)} must be finite E, N, H")
    ab, ac = B - A, C - A
    lab, lac = np.linalg.norm(ab), np.linalg.norm(ac)
    cross = np.cross(ab, ac)
    if lab == 0 or lac == 0 or np.linalg.norm(cross) <= COLLINEAR_SINE * lab * lac:
        raise PointsError(
            f"{where}the plane points {', '.join(names)} are collinear (or coincide), so they do "
            "not define a facade plane; give three points that span the facade, e.g. its "
            "bottom-left, bottom-right and top-left corners"
        )
    x = ab / lab
    normal = cross / np.linalg.norm(cross)
    y = np.cross(normal, x)
    return FacadePlane(A, x, y, normal, n_points=3)


def orient_plane(plane: FacadePlane, towards) -> FacadePlane:
    """The same plane with X and the normal flipped (Y kept) when ``towards`` — a point
    (3,) the viewer stands at, or a direction given as ("direction", (3,)) — lies behind it."""
    if isinstance(towards, tuple) and len(towards) == 2 and towards[0] == "direction":
        side = float(np.asarray(towards[1], float) @ plane.normal)
    else:
        side = float((np.asarray(towards, float) - plane.origin) @ plane.normal)
    if side >= 0:
        return plane
    return FacadePlane(
        plane.origin,
        -plane.x_axis,
        plane.y_axis,
        -plane.normal,
        rms_m=plane.rms_m,
        max_abs_m=plane.max_abs_m,
        n_points=plane.n_points,
    )


def fit_plane_robust(
    P, *, band_m: float = 0.05, max_points: int = 200_000, seed: int = 0, source: str = "", towards=None
) -> FacadePlane:
    """Fit the dominant plane (the wall) of surface points P (N, 3) E, N, H metres.

    band_m : smallest half-width of the band of inliers (metres); the band is
        max(band_m, 3 x 1.4826 x median |distance|) of the previous fit
    towards : see :func:`orient_plane` (default: East-facing rule of fit_facade_plane)
    The origin is at the lowest, leftmost inlier (X = 0, Y = 0 there). Raises PointsError
    for fewer than 3 points or points on a line."""
    P = np.asarray(P, np.float64).reshape(-1, 3)
    P = P[np.isfinite(P).all(axis=1)]
    if len(P) < 3:
        raise PointsError(f"{source}: fewer than 3 finite points: no plane can be fitted")
    if len(P) > max_points:
        P = P[np.random.default_rng(seed).choice(len(P), max_points, replace=False)]
    keep = np.ones(len(P), bool)
    plane = fit_facade_plane(P, source=source)
    for _ in range(20):
        d = np.abs(plane.to_plane(P)[1])
        band = max(band_m, 3.0 * 1.4826 * float(np.median(d[keep])))
        new = d <= band
        if new.sum() < 3 or np.array_equal(new, keep):
            break
        keep = new
        plane = fit_facade_plane(P[keep], source=source)
    if towards is not None:
        plane = orient_plane(plane, towards)
        # origin again at the lowest, leftmost inlier in the (possibly flipped) frame
        XY = plane.to_plane(P[keep])[0]
        origin = plane.origin + XY[:, 0].min() * plane.x_axis + XY[:, 1].min() * plane.y_axis
        plane = FacadePlane(
            origin,
            plane.x_axis,
            plane.y_axis,
            plane.normal,
            rms_m=plane.rms_m,
            max_abs_m=plane.max_abs_m,
            n_points=plane.n_points,
        )
    return plane
