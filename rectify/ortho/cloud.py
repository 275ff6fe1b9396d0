"""True orthophoto of a coloured point cloud: orthographic splat with a z-buffer.

Each point is projected along the facade normal onto the output grid (facade frame of
:mod:`rectify.spatial.pose`); in each pixel the point with the largest Z (the outermost, what an
observer looking along -normal sees) gives the depth; the colour is the mean of the
points of that pixel lying within ``band`` of it (kept as a running sum in the same pass,
restarted when the outermost point rises by more than the band), so an edge inside a
pixel comes out as the area-weighted mix a camera would record instead of one point's
colour. Chunks of points
come from :func:`rectify.formats.cloud.iter_cloud`; only the grid-sized buffers are kept
(depth float32, colour 3 x uint8, count uint32, colour sums 4 x float32: 27 bytes per
output pixel).

Holes are filled only where they are small: an empty pixel is filled when the
morphological closing of the covered mask with a (2 g + 1)² square covers it (a hole at
most about 2 g pixels wide), by taking the outermost of its covered neighbours, g rounds at
most. Larger gaps stay nodata. The square takes (2 g + 1)² bytes, so g is bounded by a
memory budget (:data:`rectify.settings.MAX_FILL_GAP_PX`); one wider than the grid fills
nothing and is not made. The density map (points per m² per pixel) goes to the
report (percentiles) and to its own raster.
"""

from __future__ import annotations

from collections.abc import Iterable

import cv2
import numpy as np

from rectify.grid import OutputGrid
from rectify.ortho.mesh import OrthoRaster
from rectify.ortho.raster import splat_max
from rectify.ortho.settings import DEFAULT_FILL_GAP_PX, check_fill_gap_memory
from rectify.spatial.facade_plane import FacadePlane

__all__ = ["CloudSplat", "cloud_ortho", "fill_holes"]
_SHIFTS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


class CloudSplat:
    """Accumulates chunks of points into the z-buffer of ``grid`` (see module docstring).

    band_m : colour band below the outermost point (metres; 0: the outermost point's colour)."""

    def __init__(self, plane: FacadePlane, grid: OutputGrid, band_m: float = 0.0):
        self.plane, self.grid = plane, grid
        n = grid.width * grid.height
        self.band = float(band_m)
        self.zbuf = np.full(n, -np.inf, np.float32)
        self.rgb = np.zeros((n, 3), np.uint8)
        self.count = np.zeros(n, np.uint32)
        self.rgb_sum = np.zeros((n, 4), np.float32) if self.band > 0 else None
        self.n_points = 0
        self.n_in_grid = 0
        self.has_colour = True
        self.bounds = np.array([[np.inf] * 3, [-np.inf] * 3])

    def add(self, xyz: np.ndarray, rgb: np.ndarray | None) -> None:
        """Add (n, 3) E, N, H points with (n, 3) uint8 RGB (or None)."""
        XY, Z = self.plane.to_plane(xyz)
        self.n_points += len(Z)
        if not len(Z):
            return
        F = np.column_stack([XY, Z])
        self.bounds = np.array([np.minimum(self.bounds[0], F.min(axis=0)), np.maximum(self.bounds[1], F.max(axis=0))])
        t = self.grid.transform
        col = np.floor((XY[:, 0] - t.c) / t.a).astype(np.int64)
        row = np.floor((XY[:, 1] - t.f) / t.e).astype(np.int64)
        ok = (col >= 0) & (col < self.grid.width) & (row >= 0) & (row < self.grid.height)
        pix = row[ok] * self.grid.width + col[ok]
        Z = Z[ok].astype(np.float32)
        self.n_in_grid += int(ok.sum())
        np.add.at(self.count, pix, 1)
        if rgb is None:
            self.has_colour = False
        bgr = None if rgb is None else np.ascontiguousarray(rgb[ok][:, ::-1])  # RGB -> BGR
        if self.rgb_sum is None or bgr is None:
            splat_max(self.zbuf, pix, Z, bgr, self.rgb if bgr is not None else None)
            return
        # one pass: a running sum of the colours within the band below each pixel's outermost
        # point so far; when the outermost rises by more than the band, the sum starts again
        old = self.zbuf[pix]
        splat_max(self.zbuf, pix, Z)
        new = self.zbuf[pix]
        self.rgb_sum[pix[new - old > self.band]] = 0.0
        top = Z >= new - self.band
        p, c = pix[top], bgr[top].astype(np.float32)
        for k in range(3):
            np.add.at(self.rgb_sum[:, k], p, c[:, k])
        np.add.at(self.rgb_sum[:, 3], p, 1.0)

    def result(self, fill_gap_px: int = DEFAULT_FILL_GAP_PX) -> OrthoRaster:
        """The orthophoto (image, valid, depth, density) after bounded hole filling."""
        g = self.grid
        if self.rgb_sum is not None:
            n = self.rgb_sum[:, 3]
            has = n > 0
            self.rgb[has] = np.clip(np.rint(self.rgb_sum[has, :3] / n[has, None]), 0, 255).astype(np.uint8)
            self.rgb_sum = None
        z = self.zbuf.reshape(g.shape)
        img = self.rgb.reshape(g.shape + (3,))
        covered = np.isfinite(z)
        filled = fill_holes(z, img, covered, fill_gap_px)
        valid = np.isfinite(z)
        density = (self.count.reshape(g.shape) / (g.gsd * g.gsd)).astype(np.float32)
        depth = np.where(valid, z, np.nan).astype(np.float32)
        if not self.has_colour:
            img[:] = 0
        d = density[covered]
        stats = {
            "points": self.n_points,
            "points_in_extent": self.n_in_grid,
            "pixels": int(g.width * g.height),
            "covered_pixels": int(covered.sum()),
            "filled_pixels": int(filled),
            "valid_pixels": int(valid.sum()),
            "fill_gap_px": int(fill_gap_px),
            "colour": "points" if self.has_colour else "none",
            "points_per_pixel_mean": float(self.n_in_grid / max(1, covered.sum())),
            "density_per_m2": None
            if not len(d)
            else {
                "p5": float(np.percentile(d, 5)),
                "median": float(np.median(d)),
                "p95": float(np.percentile(d, 95)),
                "mean": float(d.mean()),
            },
        }
        return OrthoRaster(g, img, valid, depth, density, stats)


def fill_holes(z: np.ndarray, img: np.ndarray, covered: np.ndarray, gap_px: int) -> int:
    """Fill small holes in place (see module docstring); returns the number filled.

    A square wider than the grid fills nothing (the closing, with nothing covered outside
    the grid, is empty), so it is not made; one that fits the grid takes (2 g + 1)² bytes,
    refused above :data:`rectify.settings.FILL_GAP_MEMORY_BYTES` (naming ``--fill-gap``)."""
    gap = int(gap_px)
    if gap <= 0 or covered.all() or not covered.any() or 2 * gap + 1 > min(z.shape):
        return 0
    check_fill_gap_memory(gap)
    kernel = np.ones((2 * gap + 1, 2 * gap + 1), np.uint8)
    closed = cv2.morphologyEx(
        covered.astype(np.uint8), cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0
    ).astype(bool)
    todo = closed & ~covered
    n = int(todo.sum())
    H, W = z.shape
    for _ in range(gap):
        if not todo.any():
            break
        best = np.full(z.shape, -np.inf, np.float32)
        bcol = np.zeros_like(img)
        zp = np.pad(z, 1, constant_values=-np.inf)
        ip = np.pad(img, ((1, 1), (1, 1), (0, 0)))
        for dr, dc in _SHIFTS:
            zs = zp[1 + dr : 1 + dr + H, 1 + dc : 1 + dc + W]
            better = zs > best
            best[better] = zs[better]
            bcol[better] = ip[1 + dr : 1 + dr + H, 1 + dc : 1 + dc + W][better]
        now = todo & np.isfinite(best)
        z[now] = best[now]
        img[now] = bcol[now]
        todo &= ~now
    return n - int(todo.sum())


def cloud_ortho(
    chunks: Iterable,
    plane: FacadePlane,
    grid: OutputGrid,
    fill_gap_px: int = DEFAULT_FILL_GAP_PX,
    band_m: float | None = None,
) -> tuple[OrthoRaster, CloudSplat]:
    """Splat all chunks (xyz E, N, H, rgb) in one pass and return (orthophoto, the splat with
    its bounds). band_m : colour band below the outermost point (default 2 GSD, at least
    5 mm); 0 takes the outermost point's colour alone."""
    band = max(0.005, 2.0 * grid.gsd) if band_m is None else float(band_m)
    splat = CloudSplat(plane, grid, band)
    for xyz, rgb in chunks:
        splat.add(xyz, rgb)
    return splat.result(fill_gap_px), splat
