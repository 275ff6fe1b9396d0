"""Source maps from a coarse grid of nodes, and where the lens model is sure to be one-to-one.

:class:`rectify.resample.resampler.Resampler` maps every output pixel to the photo. Building that map
exactly costs about 0.8x a linear remap of the tile, yet inside the fold and in front of the
camera the map is analytic and smooth, so most tiles compute it exactly only on nodes every
s output pixels and interpolate bilinearly to every pixel:

* nodes k = 0 .. n+1 of a tile sit at tile pixel (k - 1) s + (s - 1) / 2: then
  ``cv2.resize`` by exactly s (dst x -> src (x + 0.5) / s - 0.5, float32 weights, measured
  within one float32 ulp of float64 bilinear interpolation of the same nodes) lands tile
  pixel x on node coordinate (x + 0.5) / s + 0.5, and the one node of margin each side
  keeps the border pixels interpolated, never clamped (:func:`upsample_nodes`);
* the exact map is evaluated once at half the node spacing (:func:`node_grid`): its even
  rows and columns are the nodes, the others every cell's edge midpoints and centre, where
  the error of bilinear interpolation of the map's quadratic part,
  (x (s - x) f_xx + y (s - y) f_yy) / 2 over a cell, takes its largest values (the
  mixed term is interpolated exactly; the maximum of a linear function of x (s - x) and
  y (s - y) over the cell is at those three points), so the measured error there is that
  part's maximum; :func:`interpolation_bound` doubles it (NODE_SAFETY) for the
  higher-order terms and the measurement's own float32 rounding, and adds two ulp for the
  float32 upsampling.
"""

from __future__ import annotations

import math
import sys

import cv2
import numpy as np

from rectify.camera import FOLD_MARGIN

#: Node spacings (output pixels) tried for the interpolated maps, coarsest first. Coarser
#: than 16 gains nothing (upsampling costs the same for any s; the half-node grid of a
#: 1024^2 tile is already 131^2). Finer than 8 loses: measured on a 1024^2 bench tile, trying
#: s costs 0.4 ms at 16, 0.9 ms at 8, 12 ms at 4 and 40 ms at 2, against 5.3 ms for the
#: exact map, and below s = 8 the bound is mostly float32 rounding anyway (2.3e-3 px at 8,
#: 1.3e-3 at 4). Tiles that need finer nodes are mapped exactly.
NODE_SPACINGS = (16, 8)
#: Factor on the error measured at the cells' midpoints (module docstring).
NODE_SAFETY = 2.0
#: Tiles smaller than this (pixels) are mapped exactly: the node plan would cost more.
MIN_NODE_PIXELS = 64 * 64


def fold_radius(camera) -> float:
    """rho: normalised undistorted radius below which the lens model is one-to-one."""
    if camera is None:
        return math.inf
    r = float(getattr(camera, "invertible_radius", math.inf))
    if math.isinf(r):
        return math.inf
    return FOLD_MARGIN * r


def sure_radius(camera, rho: float, cap: float = 10.0, n: int = 256) -> float:
    """Normalised radius below which ``camera.valid_undistorted`` holds at every angle.

    Without tangential terms the Jacobian determinant is g'(r) g(r) / r > 0 up to the fold,
    so that is rho. With them the 2-D map can fold a little earlier (measured: from 0.992 rho
    at p1 = p2 = 0.002 with k1 = -0.3): sample n radii up to rho (or ``cap`` for a lens
    without a radial fold) at n angles, and keep 0.98 of the last radius valid all round.
    Pixels between this radius and rho are tested one by one by the resampler.
    """
    if camera is None or (camera.p1 == 0.0 and camera.p2 == 0.0):
        return rho
    top = min(rho, cap)
    r = top * np.arange(1, n + 1) / n
    t = 2 * np.pi * np.arange(n) / n
    x, y = (r[:, None] * np.cos(t)[None, :]), (r[:, None] * np.sin(t)[None, :])
    uv = np.stack([x, y, np.ones_like(x)], axis=-1) @ np.asarray(camera.K, np.float64).T
    ok = np.asarray(camera.valid_undistorted(uv[..., :2].reshape(-1, 2)), bool).reshape(n, n).all(axis=1)
    bad = np.flatnonzero(~ok)
    last = top if bad.size == 0 else (0.0 if bad[0] == 0 else float(r[bad[0] - 1]))
    return 0.98 * last


def node_grid(s: int, height: int, width: int) -> tuple[np.ndarray, int, int]:
    """(S (3, 3), rows, cols): the half-node grid of a height x width tile at spacing s.
    S takes half-node index (j, i, 1) to tile pixel (j s/2 + o, i s/2 + o) with
    o = (s - 1) / 2 - s, so that even indices 2k are nodes k = 0 .. n+1."""
    rows, cols = 2 * (-(-height // s) + 2) - 1, 2 * (-(-width // s) + 2) - 1
    o = (s - 1) / 2 - s
    return np.array([[s / 2, 0.0, o], [0.0, s / 2, o], [0.0, 0.0, 1.0]]), rows, cols


def interpolation_bound(fine_u: np.ndarray, fine_v: np.ndarray) -> float:
    """Bound (the map's units) on |exact - bilinear from the nodes| over the tile, from the
    map sampled on :func:`node_grid`: NODE_SAFETY x the largest error (hypot of u and v)
    at the cells' edge midpoints and centres, plus two float32 ulp of the largest value.
    NaN when the map is not finite."""
    with np.errstate(invalid="ignore", over="ignore"):
        f = np.stack([fine_u, fine_v]).astype(np.float64)
        n = f[:, ::2, ::2]
        across = 0.5 * (n[:, :, :-1] + n[:, :, 1:])  # bilinear at the horizontal edges' midpoints
        down = 0.5 * (n[:, :-1] + n[:, 1:])
        centre = 0.5 * (across[:, :-1] + across[:, 1:])
        worst = max(
            float((e * e).sum(axis=0).max())
            for e in (f[:, ::2, 1::2] - across, f[:, 1::2, ::2] - down, f[:, 1::2, 1::2] - centre)
        )
        top = float(np.abs(f).max())
    if not (worst >= 0 and math.isfinite(top)):
        return math.nan
    return NODE_SAFETY * math.sqrt(worst) + 2.0 * float(np.spacing(np.float32(top)))


def upsample_nodes(nodes: np.ndarray, s: int, height: int, width: int, dst: np.ndarray | None = None) -> np.ndarray:
    """(height, width) float32 bilinear map at every tile pixel from the nodes of
    :func:`node_grid` (the even rows and columns); ``dst``: an (rows s, cols s) buffer."""
    big = cv2.resize(nodes, (nodes.shape[1] * s, nodes.shape[0] * s), dst=dst, interpolation=cv2.INTER_LINEAR)
    return big[s : s + height, s : s + width]


class MapBuffers:
    """Arrays reused from tile to tile, by name: a fresh multi-megabyte array costs its page
    faults (measured: 2.5 ms for a 4 MB float32 map, about a third of building it exactly).

    reuse : False — a fresh array every time.
    shared : the arrays are handed to callers who may keep them: one is reused only when no
        view of it is alive any more (its reference count, as numpy's ``resize(refcheck=True)``
        checks), else a fresh one replaces it.
    """

    def __init__(self, reuse: bool = True, shared: bool = False):
        self.reuse, self.shared = reuse, shared
        self._flat: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, int], scale: int = 1, dtype=np.float32) -> np.ndarray:
        """A C-contiguous (shape * scale) array; its contents are undefined."""
        shape = (shape[0] * scale, shape[1] * scale)
        n = shape[0] * shape[1]
        if not self.reuse:
            return np.empty(shape, dtype)
        flat = self._flat.get(name)
        # references to a free buffer: the dict's, ``flat``'s and getrefcount's argument
        if flat is None or flat.size < n or flat.dtype != dtype or (self.shared and sys.getrefcount(flat) > 3):
            flat = self._flat[name] = np.empty(n, dtype)
        return flat[:n].reshape(shape)

    def drop(self, *names: str) -> None:
        """Forget these buffers (temporaries not worth keeping between calls)."""
        for name in names:
            self._flat.pop(name, None)
