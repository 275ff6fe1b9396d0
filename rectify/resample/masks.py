"""Nodata masks of a tile's source maps: which output pixels have a source on the photo.

An output pixel is valid when its facade point is in front of the camera, its undistorted
point lies inside the fold of the lens model, and its source lies on the photo (see
:mod:`rectify.resample.resampler`). The first two together are the second-order cone
{p : ||(x, y)|| <= rho W} with (x, y, W) = N p in normalised camera coordinates, tested by
:func:`cone_test` / :func:`cone_mask`; the photo edge by :func:`validity`. Pixels close to a
boundary are decided by the float64 chain, given as a callable ``chain(c, r) -> (u, v, ok)``
(level pixels; tile pixels c, r as 1-D float64 arrays), so that the masks do not depend on
the node spacing or the tiling.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from rectify.resample.source_maps import MapBuffers


def cone_test(N: np.ndarray, c: np.ndarray, r: np.ndarray, rho: float) -> np.ndarray:
    """In front (W > 0) and inside normalised radius ``rho`` for tile pixels (c, r); N (3, 3)
    maps tile pixels to (s x, s y, s)."""
    x = N[0, 0] * c + N[0, 1] * r + N[0, 2]
    y = N[1, 0] * c + N[1, 1] * r + N[1, 2]
    W = N[2, 0] * c + N[2, 1] * r + N[2, 2]
    if math.isinf(rho):
        return W > 0
    return (W > 0) & (x * x + y * y < (rho * W) ** 2)


def cone_mask(N: np.ndarray, height: int, width: int, rho_sure: float, rho: float, chain_ok) -> np.ndarray | None:
    """None when the whole tile is in front and inside ``rho_sure`` (convexity: test the
    corners), else a (height, width) uint8 mask; pixels between rho_sure and the fold radius
    ``rho`` are decided by ``chain_ok(cols, rows)`` -> (M,) bool (the float64 chain)."""
    cc = np.array([0.0, width - 1.0, 0.0, width - 1.0])
    rr = np.array([0.0, 0.0, height - 1.0, height - 1.0])
    if cone_test(N, cc, rr, rho_sure).all():
        return None
    c = np.arange(width, dtype=np.float64)[None, :]
    r = np.arange(height, dtype=np.float64)[:, None]
    sure = cone_test(N, c, r, rho_sure)
    if rho_sure < rho:
        rows, cols = np.nonzero(cone_test(N, c, r, rho) & ~sure)
        sure[rows, cols] = chain_ok(cols.astype(np.float64), rows.astype(np.float64))
    return sure.astype(np.uint8) * np.uint8(255)


def border_inside(map_u: np.ndarray, map_v: np.ndarray, source_size, delta: float = 0.0) -> bool:
    """Every border pixel of the (h, w) maps lies at least ``delta`` inside the
    ``source_size`` (w, h) level image (False for NaN as well)."""
    wl, hl = source_size
    for m, hi in ((map_u, wl - 0.5), (map_v, hl - 0.5)):
        for edge in (m[0], m[-1], m[:, 0], m[:, -1]):
            if not (edge.min() >= -0.5 + delta and edge.max() <= hi - delta):  # False for NaN as well
                return False
    return True


def validity(map_u, map_v, cone, delta: float, buffers: MapBuffers, source_size, chain) -> np.ndarray | None:
    """uint8 mask (None: all valid) of a tile whose maps are within ``delta`` level pixels
    of the exact chain; ``cone`` its cone mask or None. Pixels whose map lies within delta
    of the photo edge are decided by ``chain(c, r)`` -> (u, v, ok), so that the mask is that
    of :meth:`rectify.resample.resampler.Resampler.source_points`."""
    if cone is None and border_inside(map_u, map_v, source_size, delta):
        # Inside the fold the map is one-to-one and continuous, so the tile's image is the
        # region its border encloses: border inside the (convex) photo => all inside.
        return None
    hu, hv = source_size[0] - 0.5, source_size[1] - 0.5
    inner, near, tmp = (buffers.get(k, map_u.shape, dtype=np.uint8) for k in ("valid", "near", "tmp"))
    cv2.inRange(map_u, -0.5 + delta, hu - delta, dst=inner)
    cv2.bitwise_and(inner, cv2.inRange(map_v, -0.5 + delta, hv - delta, dst=tmp), dst=inner)
    cv2.inRange(map_u, -0.5 - delta, hu + delta, dst=near)
    cv2.bitwise_and(near, cv2.inRange(map_v, -0.5 - delta, hv + delta, dst=tmp), dst=near)
    if cone is not None:
        cv2.bitwise_and(inner, cone, dst=inner)
        cv2.bitwise_and(near, cone, dst=near)
    cv2.bitwise_xor(near, inner, dst=near)  # within delta of an edge
    pts = cv2.findNonZero(near)
    if pts is not None:
        c, r = pts.reshape(-1, 2).T
        u, v, ok = chain(c.astype(np.float64), r.astype(np.float64))
        ok &= (u >= -0.5) & (u <= hu) & (v >= -0.5) & (v <= hv)
        inner[r[ok], c[ok]] = 255
    return inner
