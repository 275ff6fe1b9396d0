"""Surfaces of one wall or roof: its triangles placed on the site, cut into a textured and a grey part.

Texture coordinates come from the same Affine that placed the GeoTIFF: a surface point at
facade (X, Y) has ``uv = (~T) * (X, Y) / (w, h)``, with T the texture's own grid (the
raster's transform, moved to the cropped window and scaled by the downsampling).
``uv`` is corner based, (0, 0) at the top-left corner of the image, v down -- glTF's
convention; OBJ and COLLADA flip v.

A facade narrower (or lower) than its wall leaves the rest grey, never stretched: the
wall's triangles are split along the raster's extent into a textured part (inside the
extent) and grey parts (outside), which become separate surfaces. Pixels inside the
extent without photo (alpha 0) are composited onto the same grey in the texture, so the
exporters need no alpha. Textures larger than ``max_texture_px`` on a side are reduced
(area average) and the factor is recorded per wall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from affine import Affine

from rectify.geometry import signed_area
from rectify.grid import OutputGrid
from rectify.model.raster import FacadeRaster
from rectify.model.scene import Surface, Texture


@dataclass(frozen=True, eq=False)
class Frame:
    """Affine map facade (X, Y) -> site: P = o + X ax + Y ay; ``normal`` outward."""

    o: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    normal: np.ndarray

    def to_site(self, XY) -> np.ndarray:
        XY = np.asarray(XY, dtype=np.float64).reshape(-1, 2)
        return self.o + XY[:, :1] * self.ax + XY[:, 1:] * self.ay


@dataclass(frozen=True)
class Texturing:
    """How textures are cut (:func:`textured_surfaces`): largest side, format, grey, and the
    texture names used so far (case-insensitive, filled as surfaces are made)."""

    max_px: int
    fmt: str
    grey_bgr: tuple
    names: set


def _split(poly: np.ndarray, axis: int, c: float) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Split a convex polygon (K, 2) by the line coordinate[axis] = c into (below, above)."""
    below: list[np.ndarray] = []
    above: list[np.ndarray] = []
    n = len(poly)
    for k in range(n):
        p, q = poly[k], poly[(k + 1) % n]
        sp, sq = p[axis] - c, q[axis] - c
        (below if sp < 0 else above).append(p)
        if (sp < 0) != (sq < 0) and sp != sq:
            a, b = (p, q) if tuple(p) < tuple(q) else (q, p)  # same rounding from both sides
            t = (c - a[axis]) / (b[axis] - a[axis])
            x = a + t * (b - a)
            x[axis] = c
            below.append(x)
            above.append(x)

    def keep(pts):
        if len(pts) < 3:
            return None
        arr = np.array(pts)
        return arr if abs(signed_area(arr)) > 1e-12 else None

    return keep(below), keep(above)


def split_by_extent(triangles_xy: list[np.ndarray], extent) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Cut triangles (each (3, 2), facade metres) along an extent (x0, y0, x1, y1).

    Returns (inside, outside): convex polygons (K, 2) keeping the input orientation.
    """
    x0, y0, x1, y1 = extent
    inside, outside = [], []
    for tri in triangles_xy:
        rest = np.asarray(tri, dtype=np.float64)
        for axis, c, keep_above in ((0, x0, True), (0, x1, False), (1, y0, True), (1, y1, False)):
            lo, hi = _split(rest, axis, c)
            out, kept = (lo, hi) if keep_above else (hi, lo)
            if out is not None:
                outside.append(out)
            if kept is None:
                break
            rest = kept
        else:  # a part of the triangle is left on the inner side of all four lines
            inside.append(rest)
    return inside, outside


def _mesh(polys: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate convex polygons; merge equal vertices. -> (xy (N, 2), tris (M, 3))."""
    index: dict[tuple[float, float], int] = {}
    xy: list[tuple[float, float]] = []
    tris: list[tuple[int, int, int]] = []

    def vid(p):
        key = (round(float(p[0]), 9) + 0.0, round(float(p[1]), 9) + 0.0)
        if key not in index:
            index[key] = len(xy)
            xy.append(key)
        return index[key]

    for poly in polys:
        ids = [vid(p) for p in poly]
        for k in range(1, len(ids) - 1):
            t = (ids[0], ids[k], ids[k + 1])
            if len(set(t)) == 3:
                tris.append(t)
    return np.array(xy, dtype=np.float64).reshape(-1, 2), np.array(tris, dtype=np.int64).reshape(-1, 3)


def _surface(name, group, kind, polys, frame: Frame, texture=None) -> Surface | None:
    xy, tris = _mesh(polys)
    if len(tris) == 0:
        return None
    v = frame.to_site(xy)
    n = np.cross(v[tris[:, 1]] - v[tris[:, 0]], v[tris[:, 2]] - v[tris[:, 0]])
    if float(np.sum(n @ frame.normal)) < 0:  # the frame is mirrored: keep CCW seen from outside
        tris = tris[:, ::-1].copy()
    uv = texture.uv(xy) if texture is not None else None
    return Surface(name, group, kind, v, tris, frame.normal.copy(), xy, texture, uv)


def _window(grid: OutputGrid, bbox) -> tuple[int, int, int, int]:
    """Whole raster pixels (col0, row0, col1, row1) covering bbox (x0, y0, x1, y1) metres."""
    corners = np.array([[x, y] for x in (bbox[0], bbox[2]) for y in (bbox[1], bbox[3])])
    cols, rows = (grid.xy_to_colrow(corners) + 0.5).T  # corner-based (col, row) of the same Affine
    eps = 1e-6
    c0 = max(0, int(math.floor(min(cols) + eps)))
    r0 = max(0, int(math.floor(min(rows) + eps)))
    c1 = min(grid.width, int(math.ceil(max(cols) - eps)))
    r1 = min(grid.height, int(math.ceil(max(rows) - eps)))
    return c0, r0, max(c1, c0 + 1), max(r1, r0 + 1)


def textured_surfaces(name, group, kind, tris_xy, frame, raster: FacadeRaster | None, texturing: Texturing, tex_name):
    """Surfaces (textured part, grey part) of one wall or roof, and the report fields.

    tris_xy : triangles (each (3, 2)) in the facade system, metres; frame : places them on the
    site; raster : the facade's raster, or None (all grey); tex_name : the texture's unique name.
    Returns ([Surface or None, ...], {report field: value}).
    """
    info: dict = {"textured_share": 0.0}
    if raster is None:
        return [_surface(name, group, kind, tris_xy, frame)], info
    grid = raster.grid
    inside, outside = split_by_extent(tris_xy, grid.extent)
    total = sum(abs(signed_area(t)) for t in tris_xy)
    tex_area = sum(abs(signed_area(p)) for p in inside)
    info["textured_share"] = tex_area / total if total > 0 else 0.0
    info["raster_extent"] = [round(v, 6) for v in grid.extent]
    info["raster_gsd_m"] = grid.gsd
    surfaces = []
    if inside:
        pts = np.vstack(inside)
        c0, r0, c1, r1 = _window(grid, (*pts.min(axis=0), *pts.max(axis=0)))
        wc, hc = c1 - c0, r1 - r0
        s = min(1.0, texturing.max_px / max(wc, hc))
        w, h = max(1, int(round(wc * s))), max(1, int(round(hc * s)))
        image, photo_share = raster.read((c0, r0, c1, r1), (w, h), texturing.grey_bgr)
        transform = grid.transform @ Affine.translation(c0, r0) @ Affine.scale(wc / w, hc / h)
        tex = Texture(
            name=tex_name,
            image=image,
            transform=transform,
            downsample=w / wc,
            raster_gsd_m=grid.gsd,
            photo_share=photo_share,
            format=texturing.fmt,
        )
        surfaces.append(_surface(name, group, kind, inside, frame, tex))
        info.update(
            texture_px=[w, h],
            raster_window_px=[wc, hc],
            downsample=w / wc,
            texture_gsd_m=tex.gsd_m,
            photo_share=photo_share,
        )
    else:
        info["note"] = "the facade raster does not overlap this surface: check x_offset and the extent"
    if outside:
        surfaces.append(_surface(f"{name} grey", group, kind, outside, frame))
    return surfaces, info
