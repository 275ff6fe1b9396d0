"""A z-buffer rasteriser of triangles in numpy, chunked, and the point splat's z-buffer.

:func:`rasterise_max` keeps, at every pixel centre covered by a triangle, the largest
value of an attribute interpolated linearly over the triangle (barycentric weights in
the raster plane). Two uses:

- the orthophoto: triangles in output-grid pixels with the height Z off the facade plane
  as the attribute; the largest Z is the surface seen orthogonally from outside
  (Z is linear in X, Y over a planar triangle, so the interpolation is exact);
- visibility from the camera: triangles in undistorted photo pixels with w = 1/depth as
  the attribute (1/z, not z, is affine in the image of a plane: perspective-correct);
  the largest w is the nearest surface.

Pixel centres are at integer (col, row), as for photo pixels (docs/ARCHITECTURE.md). A centre on a
shared edge belongs to both triangles (the max decides). Triangles seen edge-on (zero
area in the raster) cover nothing.

Work is bounded: small triangles are expanded to their bounding-box pixels in chunks of
at most ``max_samples`` candidates; a triangle with a large box is done alone in strips.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rasterise_max", "splat_max", "SMALL_BOX"]

#: Triangles whose pixel bounding box holds up to this many pixels are expanded in bulk.
SMALL_BOX = 256


def _edge(ax, ay, bx, by, px, py):
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


def _update(zbuf, fid, pix, val, face):
    """Keep the largest val per pixel (within this batch and against zbuf); the face of a
    winner is written after the maximum is known (ties: any of them)."""
    if not len(pix):
        return
    np.maximum.at(zbuf, pix, val)  # numpy >= 1.25: a fast unbuffered loop (sorting is 10x slower)
    if fid is not None:
        win = val >= zbuf[pix]
        fid[pix[win]] = face[win]


def _candidates(x, y, v, fidx, c0, r0, bw, nk, width, height):
    """Expand triangles to the pixels of their boxes; return inside (pix, val, face)."""
    total = int(nk.sum())
    rep = np.repeat(np.arange(len(nk)), nk)
    start = np.repeat(np.cumsum(nk) - nk, nk)
    k = np.arange(total) - start
    bwr = bw[rep]
    px = c0[rep] + k % bwr
    py = r0[rep] + k // bwr
    ax, ay, bx, by, cx, cy = (x[rep, 0], y[rep, 0], x[rep, 1], y[rep, 1], x[rep, 2], y[rep, 2])
    area = _edge(ax, ay, bx, by, cx, cy)
    w0 = _edge(bx, by, cx, cy, px, py) / area
    w1 = _edge(cx, cy, ax, ay, px, py) / area
    w2 = 1.0 - w0 - w1
    tol = -1e-9
    inside = (w0 >= tol) & (w1 >= tol) & (w2 >= tol)
    val = w0 * v[rep, 0] + w1 * v[rep, 1] + w2 * v[rep, 2]
    return (py * width + px)[inside], val[inside], fidx[rep][inside]


def rasterise_max(xy, value, faces, shape, *, face_ids: bool = False, max_samples: int = 1 << 22):
    """Largest interpolated ``value`` per pixel.

    xy : (V, 2) float — vertex positions in raster pixels (col, row), centres at integers
    value : (V,) float — the attribute (Z off the plane, or 1/depth)
    faces : (F, 3) int — vertex indices; triangles with a non-finite vertex are skipped
    shape : (height, width)
    returns (zbuf (H, W) float64, -inf where nothing covers the pixel,
             fid (H, W) int32 winning face, -1 where empty — only with ``face_ids``, else None)
    """
    height, width = int(shape[0]), int(shape[1])
    xy = np.asarray(xy, np.float64)
    value = np.asarray(value, np.float64)
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    zbuf = np.full(height * width, -np.inf)
    fid = np.full(height * width, -1, np.int32) if face_ids else None
    step = max(1, max_samples // SMALL_BOX)
    for f0 in range(0, len(faces), step):
        F = faces[f0 : f0 + step]
        x, y, v = xy[F, 0], xy[F, 1], value[F]
        ok = np.isfinite(x).all(1) & np.isfinite(y).all(1) & np.isfinite(v).all(1)
        with np.errstate(invalid="ignore"):
            c0 = np.maximum(np.ceil(x.min(1) - 1e-9), 0)
            c1 = np.minimum(np.floor(x.max(1) + 1e-9), width - 1)
            r0 = np.maximum(np.ceil(y.min(1) - 1e-9), 0)
            r1 = np.minimum(np.floor(y.max(1) + 1e-9), height - 1)
            area = _edge(x[:, 0], y[:, 0], x[:, 1], y[:, 1], x[:, 2], y[:, 2])
        ok &= (c1 >= c0) & (r1 >= r0) & (np.abs(area) > 1e-12)
        idx = np.flatnonzero(ok)
        c0, c1, r0, r1 = (a[idx].astype(np.int64) for a in (c0, c1, r0, r1))
        bw, bh = c1 - c0 + 1, r1 - r0 + 1
        nk = bw * bh
        small = nk <= SMALL_BOX
        s = np.flatnonzero(small)
        if len(s):
            pix, val, face = _candidates(
                x[idx[s]], y[idx[s]], v[idx[s]], f0 + idx[s], c0[s], r0[s], bw[s], nk[s], width, height
            )
            _update(zbuf, fid, pix, val, face)
        for j in np.flatnonzero(~small):
            _large(
                zbuf, fid, x[idx[j]], y[idx[j]], v[idx[j]], f0 + idx[j], c0[j], c1[j], r0[j], r1[j], width, max_samples
            )
    return zbuf.reshape(height, width), (fid.reshape(height, width) if fid is not None else None)


def _large(zbuf, fid, x, y, v, face, c0, c1, r0, r1, width, max_samples):
    """One triangle with a big box, in strips of rows."""
    bw = int(c1 - c0 + 1)
    rows = max(1, max_samples // bw)
    cols = np.arange(c0, c1 + 1, dtype=np.float64)
    area = _edge(x[0], y[0], x[1], y[1], x[2], y[2])
    for ra in range(int(r0), int(r1) + 1, rows):
        rb = min(int(r1) + 1, ra + rows)
        py, px = np.meshgrid(np.arange(ra, rb, dtype=np.float64), cols, indexing="ij")
        w0 = _edge(x[1], y[1], x[2], y[2], px, py) / area
        w1 = _edge(x[2], y[2], x[0], y[0], px, py) / area
        w2 = 1.0 - w0 - w1
        inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
        if not inside.any():
            continue
        val = (w0 * v[0] + w1 * v[1] + w2 * v[2])[inside]
        pix = (py * width + px)[inside].astype(np.int64)
        better = val > zbuf[pix]
        zbuf[pix[better]] = val[better]
        if fid is not None:
            fid[pix[better]] = face


def splat_max(zbuf, pix, val, payload=None, out=None):
    """Point splat into a flat z-buffer: keep the point with the largest ``val`` per pixel.

    zbuf : (H*W,) float64, updated in place; pix : (N,) int64 flat pixel index; val : (N,)
    payload, out : (N, k) values of each point and the (H*W, k) array that receives the
    winner's (e.g. colours); ties: any of the tied points."""
    if not len(pix):
        return
    np.maximum.at(zbuf, pix, val)
    if payload is not None:
        win = val >= zbuf[pix]
        out[pix[win]] = payload[win]
