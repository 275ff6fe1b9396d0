"""True orthophoto of a mesh: every output pixel is the mesh point seen orthogonally from
the facade plane, coloured from a photo through its pose and lens, or from vertex colours.

Steps (frames of :mod:`rectify.spatial.pose`: facade X, Y, Z; Z towards the viewer):

1. vertices to the facade frame; :func:`rectify.ortho.raster.rasterise_max` of Z over the
   output grid: the largest Z at each pixel centre is the surface an observer looking
   along -normal sees (the depth raster, metres off the plane);
2. with a photo and its pose (resection on 3D control): a z-buffer of the mesh *from the
   camera* (1/depth over undistorted pixels, perspective-correct); an output pixel's surface
   point is visible when its depth from the camera is within ``eps`` of the buffer's at
   its (rounded) undistorted position: ``eps = VIS_ABS_M + VIS_REL x depth``;
3. visible points: undistorted -> Brown distortion -> photo pixel -> ``cv2.remap`` (one
   resampling); not visible, outside the photo or beyond the calibration's fold: nodata.

Work is done in strips of output rows, so memory is a few arrays of one strip plus the
depth raster and the camera's z-buffer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from rectify.grid import OutputGrid
from rectify.ortho.raster import rasterise_max
from rectify.spatial.pose import CameraPose

__all__ = [
    "OrthoRaster",
    "grid_colrow",
    "surface_depth",
    "CameraDepth",
    "camera_depth",
    "mesh_ortho",
    "VIS_ABS_M",
    "VIS_REL",
]

#: Visibility tolerance: a point is seen when no surface lies more than this in front of it.
VIS_ABS_M = 0.02
VIS_REL = 0.002
_STRIP = 512
_REMAP_COLS = 16384  # cv2.remap needs fewer than 32767 columns


@dataclass(frozen=True, eq=False)
class OrthoRaster:
    """An orthophoto on ``grid``: image (H, W, 3) uint8 BGR, valid (H, W) bool, depth
    (H, W) float32 metres off the plane (NaN where no surface), density (H, W) float32
    points per m² or None, stats: counts for the report."""

    grid: OutputGrid
    image: np.ndarray
    valid: np.ndarray
    depth: np.ndarray
    density: np.ndarray | None = None
    stats: dict = field(default_factory=dict)


def grid_colrow(grid: OutputGrid, XY: np.ndarray) -> np.ndarray:
    """(N, 2) facade metres -> (N, 2) (col, row) with pixel centres at integers."""
    return grid.xy_to_colrow(XY)


def surface_depth(V_frame: np.ndarray, faces: np.ndarray, grid: OutputGrid, face_ids: bool = False):
    """(zbuf (H, W) float64 Z of the outermost surface, -inf where none; fid or None)."""
    cr = grid_colrow(grid, V_frame[:, :2])
    return rasterise_max(cr, V_frame[:, 2], faces, grid.shape, face_ids=face_ids)


@dataclass(frozen=True, eq=False)
class CameraDepth:
    """The mesh's z-buffer from the camera: w = 1/depth (largest = nearest) over undistorted
    pixels offset by (u0, v0): buffer[r, c] is at undistorted (u0 + c, v0 + r)."""

    w: np.ndarray
    u0: float
    v0: float

    def depth_at(self, uu: np.ndarray) -> np.ndarray:
        """(N,) depth (metres) of the nearest surface at undistorted pixels (N, 2); inf outside."""
        c = np.rint(uu[:, 0] - self.u0)
        r = np.rint(uu[:, 1] - self.v0)
        h, w = self.w.shape
        ok = np.isfinite(c) & np.isfinite(r) & (c >= 0) & (c < w) & (r >= 0) & (r < h)
        out = np.full(len(uu), np.inf)
        wv = self.w[r[ok].astype(np.int64), c[ok].astype(np.int64)]
        with np.errstate(divide="ignore"):
            out[ok] = np.where(wv > 0, 1.0 / wv, np.inf)
        return out


def _undistorted_frame(camera, margin: float = 4.0) -> tuple[float, float, float, float]:
    """Bounding box of the photo's border in undistorted pixels (valid part only)."""
    w, h = camera.width, camera.height
    t = np.linspace(0.0, 1.0, 200)
    border = np.concatenate(
        [
            np.column_stack([t * (w - 1), np.zeros_like(t)]),
            np.column_stack([t * (w - 1), np.full_like(t, h - 1)]),
            np.column_stack([np.zeros_like(t), t * (h - 1)]),
            np.column_stack([np.full_like(t, w - 1), t * (h - 1)]),
        ]
    )
    ok = camera.valid_distorted(border)
    uu = camera.undistort(border[ok]) if ok.any() else border
    lo, hi = uu.min(axis=0) - margin, uu.max(axis=0) + margin
    # a folding lens can undistort its corners far out: never more than 3x the frame
    lo = np.maximum(lo, [-w, -h])
    hi = np.minimum(hi, [2 * w, 2 * h])
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def camera_depth(pose: CameraPose, V_frame: np.ndarray, faces: np.ndarray) -> CameraDepth:
    """Rasterise the mesh from the camera (faces with a vertex behind it are left out)."""
    uu, z = pose.project_undistorted(V_frame)
    u0, v0, u1, v1 = _undistorted_frame(pose.camera)
    shape = (int(math.ceil(v1 - v0)) + 1, int(math.ceil(u1 - u0)) + 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        wv = np.where(z > 0, 1.0 / z, np.nan)
    w, _ = rasterise_max(uu - [u0, v0], wv, faces, shape)
    return CameraDepth(w, u0, v0)


def _sample_photo(photo: np.ndarray, uv: np.ndarray, ok: np.ndarray, shape, interpolation) -> np.ndarray:
    """(h, w, 3) uint8: photo sampled at (h*w, 2) photo pixels where ok, else 0."""
    h, w = shape
    mx = np.where(ok, uv[:, 0], -10.0).astype(np.float32).reshape(h, w)
    my = np.where(ok, uv[:, 1], -10.0).astype(np.float32).reshape(h, w)
    out = np.zeros((h, w, 3), np.uint8)
    for c0 in range(0, w, _REMAP_COLS):
        c1 = min(w, c0 + _REMAP_COLS)
        out[:, c0:c1] = cv2.remap(
            photo,
            np.ascontiguousarray(mx[:, c0:c1]),
            np.ascontiguousarray(my[:, c0:c1]),
            interpolation,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
    out[~ok.reshape(h, w)] = 0
    return out


def _colour_photo_strip(photo, pose, cam_depth, X, Y, Z, interpolation):
    """Colour one strip from the photo; returns (image, valid, n_occluded, n_outside)."""
    h, w = X.shape
    P = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    has = np.isfinite(P[:, 2])
    uu, z = pose.project_undistorted(np.where(has[:, None], P, 0.0))
    cam = pose.camera
    inside = has & np.isfinite(uu).all(axis=1) & (z > 0)
    inside[inside] &= cam.valid_undistorted(uu[inside])
    uv = np.full_like(uu, np.nan)
    uv[inside] = cam.distort(uu[inside])
    inside &= (uv[:, 0] >= -0.5) & (uv[:, 0] <= cam.width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= cam.height - 0.5)
    seen = inside.copy()
    if cam_depth is not None and inside.any():
        zs = cam_depth.depth_at(uu[inside])
        seen[inside] = z[inside] <= zs + VIS_ABS_M + VIS_REL * z[inside]
    img = _sample_photo(photo, uv, seen, (h, w), interpolation)
    return img, seen.reshape(h, w), int((inside & ~seen).sum()), int((has & ~inside).sum())


def _colour_vertices_strip(colours, V_frame, faces, fid, grid, rows):
    """Barycentric vertex colours of the winning face at each pixel of a strip."""
    f = fid[rows]
    h, w = f.shape
    ok = f >= 0
    img = np.zeros((h, w, 3), np.uint8)
    if not ok.any():
        return img, ok
    r_idx, c_idx = np.nonzero(ok)
    F = faces[f[ok]]
    cr = grid_colrow(grid, V_frame[:, :2])
    a, b, c = cr[F[:, 0]], cr[F[:, 1]], cr[F[:, 2]]
    px, py = c_idx.astype(float), (r_idx + rows.start).astype(float)
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    w0 = ((c[:, 0] - b[:, 0]) * (py - b[:, 1]) - (c[:, 1] - b[:, 1]) * (px - b[:, 0])) / area
    w1 = ((a[:, 0] - c[:, 0]) * (py - c[:, 1]) - (a[:, 1] - c[:, 1]) * (px - c[:, 0])) / area
    w2 = 1.0 - w0 - w1
    col = w0[:, None] * colours[F[:, 0]] + w1[:, None] * colours[F[:, 1]] + w2[:, None] * colours[F[:, 2]]
    img[r_idx, c_idx] = np.clip(np.rint(col), 0, 255).astype(np.uint8)
    return img, ok


def mesh_ortho(
    V_frame: np.ndarray,
    faces: np.ndarray,
    grid: OutputGrid,
    *,
    photo: np.ndarray | None = None,
    pose: CameraPose | None = None,
    colours: np.ndarray | None = None,
    interpolation: int = cv2.INTER_CUBIC,
    visibility: bool = True,
    zbuf=None,
) -> OrthoRaster:
    """Orthophoto of a mesh given in the facade frame (V (N, 3) X, Y, Z metres).

    photo + pose : colour from the photo (BGR uint8, raw sensor frame) with the visibility
        test (``visibility=False`` skips it: what is hidden is then smeared, for comparison)
    colours : (V, 3) uint8 BGR vertex colours, used without a photo
    Without either, the image is the depth as grey (near = bright) and ``stats`` says so.
    zbuf : the result of :func:`surface_depth` when the caller has it already
    """
    need_ids = photo is None and colours is not None
    fid = None
    if zbuf is None or need_ids:
        zbuf, fid = surface_depth(V_frame, faces, grid, face_ids=need_ids)
    has_surface = np.isfinite(zbuf)
    depth = np.where(has_surface, zbuf, np.nan).astype(np.float32)
    image = np.zeros(grid.shape + (3,), np.uint8)
    valid = np.zeros(grid.shape, bool)
    stats: dict[str, object] = {"pixels": int(grid.width * grid.height), "surface_pixels": int(has_surface.sum())}
    if photo is not None:
        if pose is None:
            raise ValueError("mesh_ortho: a photo needs its camera pose (pose=...)")
        cam_depth = camera_depth(pose, V_frame, faces) if visibility else None
        occluded = outside = 0
        for r0 in range(0, grid.height, _STRIP):
            rows = slice(r0, min(grid.height, r0 + _STRIP))
            X, Y = grid.pixel_centres(rows=rows)
            img, ok, n_occ, n_out = _colour_photo_strip(photo, pose, cam_depth, X, Y, zbuf[rows], interpolation)
            image[rows], valid[rows] = img, ok
            occluded += n_occ
            outside += n_out
        stats.update(
            colour="photo", occluded_pixels=occluded, outside_photo_pixels=outside, visibility_test=bool(visibility)
        )
    elif colours is not None:
        for r0 in range(0, grid.height, _STRIP):
            rows = slice(r0, min(grid.height, r0 + _STRIP))
            image[rows], valid[rows] = _colour_vertices_strip(colours, V_frame, faces, fid, grid, rows)
        stats.update(colour="vertex colours")
    else:
        if has_surface.any():
            lo, hi = float(np.nanmin(depth)), float(np.nanmax(depth))
            g = np.clip(np.rint(255 * (np.nan_to_num(depth, nan=lo) - lo) / max(hi - lo, 1e-9)), 0, 255)
            image[:] = g.astype(np.uint8)[..., None]
        valid = has_surface
        stats.update(
            colour="none: the image shows the depth as grey (near = bright); give --photo or a mesh with vertex colours"
        )
    stats["valid_pixels"] = int(valid.sum())
    return OrthoRaster(grid, image, valid, depth, None, stats)
