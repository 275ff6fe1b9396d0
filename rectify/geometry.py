"""Plane polygon helpers shared by the drawing elements (:mod:`rectify.elements`) and the
building model (:mod:`rectify.model`); they know nothing of either."""

from __future__ import annotations

import numpy as np


def signed_area(poly) -> float:
    """Shoelace area of a polygon (N, 2) without the closing vertex: positive when
    counter-clockwise (Y up)."""
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def points_in_polygon(XY, poly) -> np.ndarray:
    """(N,) bool: (N, 2) points strictly inside the polygon (M, 2) without its closing vertex
    (even-odd rule: a ray to +X crosses the boundary an odd number of times)."""
    XY = np.asarray(XY, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    x, y = XY[:, 0:1], XY[:, 1:2]
    x0, y0 = p[None, :, 0], p[None, :, 1]
    x1, y1 = np.roll(p[:, 0], -1)[None, :], np.roll(p[:, 1], -1)[None, :]
    straddle = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return (straddle & (x < xc)).sum(axis=1) % 2 == 1


def segments_cross_polygon(A, B, poly) -> np.ndarray:
    """(N,) bool: the segment from A[i] to B[i] ((N, 2) each) crosses an edge of the polygon
    (M, 2) (proper crossings; a segment ending on an edge counts)."""
    A = np.asarray(A, dtype=np.float64).reshape(-1, 2)
    B = np.asarray(B, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    P0, P1 = p[None, :, :], np.roll(p, -1, axis=0)[None, :, :]
    a, b = A[:, None, :], B[:, None, :]

    def cross(o, u, v):
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0])

    d1, d2 = cross(P0, P1, a), cross(P0, P1, b)
    d3, d4 = cross(a, b, P0), cross(a, b, P1)
    return ((d1 * d2 <= 0) & (d3 * d4 < 0)).any(axis=1)


def self_intersection(poly) -> tuple[int, int] | None:
    """The first pair (i, j) of non-adjacent edges of the polygon (M, 2) (edge i from vertex i
    to i + 1) that touch or cross, or None for a simple polygon."""
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    m = len(p)
    for i in range(m):
        a, b = p[i], p[(i + 1) % m]
        others = [j for j in range(i + 2, m) if not (i == 0 and j == m - 1)]
        if not others:
            continue
        c, d = p[others], p[[(j + 1) % m for j in others]]

        def cross(o, u, v):
            return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0])

        d1, d2 = cross(c, d, a[None]), cross(c, d, b[None])
        d3, d4 = cross(a[None], b[None], c), cross(a[None], b[None], d)
        hit = np.flatnonzero((d1 * d2 <= 0) & (d3 * d4 <= 0))
        if hit.size:
            return i, others[int(hit[0])]
    return None
