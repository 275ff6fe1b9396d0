"""The one resampling for surfaces that are not one plane (a developed cylinder or cone,
stepped planes): the same chain and the same tiles as :class:`rectify.resample.resampler.Resampler`,
asked of the surface through its protocol instead of a 3 x 3.

For every output pixel centre (col, row):

    (X, Y) = grid.transform @ (col + 0.5, row + 0.5)          facade metres (developed, stepped)
    (u_u, v_u) = surface.to_photo(X, Y)                        undistorted photo pixels
    (u, v) = camera.distort(u_u, v_u)                          photo pixels (raw frame)
    out[row, col] = photo interpolated at (u, v)               cv2.remap, once

and the pixel is valid where ``surface.visible(X, Y)`` (facing the camera, not hidden),
the undistorted point lies inside the lens model's fold and the source on the photo. The
maps are exact float64 per pixel (rounded to float32 for cv2.remap); the antialias level,
the reduced decode and the tiling are the plane's.
"""

from __future__ import annotations

import numpy as np

from rectify.resample.resampler import Resampler
from rectify.resample.source_maps import MapBuffers

__all__ = ["SurfaceResampler", "resampler_for", "ROWS_PER_CHUNK"]

#: Output rows evaluated at once (memory: about 200 bytes per pixel of the chunk).
ROWS_PER_CHUNK = 128


class SurfaceResampler(Resampler):
    """A :class:`Resampler` whose surface has no 3 x 3: the maps come from
    ``surface.to_photo`` and the validity from ``surface.visible`` (module docstring)."""

    def _xy(self, c, r, row0: int = 0, col0: int = 0) -> np.ndarray:
        t = self.grid.transform
        cc, rr = c + col0 + 0.5, r + row0 + 0.5
        return np.column_stack([t.a * cc + t.b * rr + t.c, t.d * cc + t.e * rr + t.f])

    def _undistorted(self, XY) -> tuple[np.ndarray, np.ndarray]:
        """(uv_u (N, 2) undistorted pixels, ok (N,) visible and inside the fold)."""
        uv_u = np.asarray(self.surface.to_photo(XY), dtype=np.float64)
        ok = np.isfinite(uv_u).all(axis=1) & np.asarray(self.surface.visible(XY), dtype=bool)
        if self.camera is not None:
            ok[ok] = np.asarray(self.camera.valid_undistorted(uv_u[ok]), dtype=bool)
        return uv_u, ok

    def source_points(self, colrow) -> tuple[np.ndarray, np.ndarray]:
        """(uv (N, 2) full-resolution photo pixels, valid (N,) bool) of (N, 2) output pixels."""
        p = np.asarray(colrow, dtype=np.float64).reshape(-1, 2)
        uv_u, ok = self._undistorted(self._xy(p[:, 0], p[:, 1]))
        uv = np.full_like(uv_u, np.nan)
        if ok.any():
            uv[ok] = uv_u[ok] if self.camera is None else self.camera.distort(uv_u[ok])
        w, h = self.photo_size
        with np.errstate(invalid="ignore"):
            ok &= (uv[:, 0] >= -0.5) & (uv[:, 0] <= w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= h - 0.5)
        return uv, ok

    def node_spacing(self, row0: int, col0: int, height: int, width: int) -> tuple[int, float]:
        """Always (1, 0.0): the maps are exact per pixel."""
        return 1, 0.0

    def _maps(self, row0: int, col0: int, height: int, width: int, buffers: MapBuffers | None = None):
        """(map_u, map_v) float32 in level pixels and valid uint8 (None when all valid)."""
        buffers = buffers or MapBuffers(reuse=False)
        self.node_spacings[(row0, col0)] = 1
        map_u = buffers.get("u", (height, width))
        map_v = buffers.get("v", (height, width))
        valid = buffers.get("valid", (height, width), dtype=np.uint8)
        wl, hl = self.source_size
        cols = np.arange(width, dtype=np.float64)
        for r0 in range(0, height, ROWS_PER_CHUNK):
            r1 = min(height, r0 + ROWS_PER_CHUNK)
            C, R = np.meshgrid(cols, np.arange(r0, r1, dtype=np.float64))
            uv_u, ok = self._undistorted(self._xy(C.ravel(), R.ravel(), row0, col0))
            uv = np.full_like(uv_u, -1e6)
            if ok.any():
                uv[ok] = uv_u[ok] if self.camera is None else self.camera.distort(uv_u[ok])
            uv = uv @ self._A[:2, :2].T + self._A[:2, 2]
            ok &= (uv[:, 0] >= -0.5) & (uv[:, 0] <= wl - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= hl - 0.5)
            map_u[r0:r1] = uv[:, 0].reshape(r1 - r0, width)
            map_v[r0:r1] = uv[:, 1].reshape(r1 - r0, width)
            valid[r0:r1] = ok.reshape(r1 - r0, width).astype(np.uint8) * np.uint8(255)
        return map_u, map_v, (None if valid.all() else valid)


def resampler_for(photo_image, camera, surface, grid, *args, **kwargs) -> Resampler:
    """The resampler of ``surface``: the fused plane path when it has a 3 x 3
    (``photo_homography``), else :class:`SurfaceResampler`; arguments as :class:`Resampler`."""
    cls = Resampler if hasattr(surface, "photo_homography") else SurfaceResampler
    return cls(photo_image, camera, surface, grid, *args, **kwargs)
