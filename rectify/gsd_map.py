"""Effective source resolution over the facade: the GSD map.

The output raster has one GSD, but the photo does not resolve the facade equally
well everywhere: an oblique photo sees its far side at a coarser resolution. Paper 001
eq. 3 gives the planning figure GSD = p R / (f cos theta) (pixel pitch p, range R, focal
length f, look angle theta). Here it is computed exactly for the solved geometry:

    photo px = distort(surface.to_photo(X, Y)) (the same chain the resampler uses)
    J(X, Y)  = d(photo px) / d(X, Y)           (2 x 2, photo pixels per metre)
    GSD      = 1 / sigma_min(J)                (metres per photo pixel, worst direction)

sigma_min is the smallest singular value: the direction in which one metre of facade
covers the fewest photo pixels. For a frontal pinhole camera at distance d with focal
length f pixels, J = (f/d) * diag(1, -1) and GSD = d / f everywhere. The surface's
Jacobian is analytic; the distortion Jacobian d(photo px)/d(undistorted px) is a central difference
of ``camera.distort`` (step 0.25 px: its truncation error, ~h^2/6 times the third
derivative, is far below 1e-9 relative for real lenses).

A facade point is *seen* when it lies in front of the camera (``surface.visible``),
inside the calibration's invertible region (``camera.valid_undistorted``) and inside
the photo frame [-0.5, w - 0.5] x [-0.5, h - 0.5]; elsewhere the map is NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from affine import Affine

from rectify.errors import SettingsError

_FD_STEP_PX = 0.25


def _photo_size(camera, image_size) -> tuple[int, int]:
    if image_size is not None:
        return int(image_size[0]), int(image_size[1])
    if camera is None:
        raise SettingsError("the GSD map without a camera needs the photo size (width, height)")
    return int(camera.width), int(camera.height)


def chain_jacobian(camera, surface, XY):
    """The unmasked chain XY -> surface -> distort and its Jacobian.

    camera : BrownCamera or None; surface : Surface (facade metres -> undistorted px);
    XY : (N, 2) metres. Returns (uv_u (N, 2) undistorted px, uv (N, 2) photo px,
    J (N, 2, 2) d(photo px)/d(X, Y)).
    Nothing is masked: points behind the camera or beyond the fold get numbers too.
    """
    uv_u, Jh = surface.to_photo_and_jacobian(XY)
    if camera is None or not getattr(camera, "has_distortion", False):
        return uv_u, uv_u, Jh
    finite = np.isfinite(uv_u).all(axis=1)
    base = np.where(finite[:, None], uv_u, 0.0)
    uv = np.asarray(camera.distort(base), dtype=np.float64)
    h = _FD_STEP_PX
    Jd = np.empty((len(base), 2, 2))
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        Jd[:, :, k] = (camera.distort(base + e) - camera.distort(base - e)) / (2 * h)
    uv[~finite] = np.nan
    return uv_u, uv, Jd @ Jh


def photo_jacobian(camera, surface, XY, image_size: tuple[int, int] | None = None):
    """Photo position and d(photo px)/d(X, Y) of facade points, with visibility.

    Parameters
    ----------
    camera : BrownCamera or None -- None: undistorted pixels are photo pixels.
    surface : Surface -- facade metres <-> undistorted photo px (:mod:`rectify.surface`).
    XY : (N, 2) facade metres.
    image_size : (width, height) pixels, default the camera's.

    Returns
    -------
    uv : (N, 2) photo pixels (distorted), NaN where unseen.
    J : (N, 2, 2) d(u, v)/d(X, Y), photo pixels per metre.
    seen : (N,) bool -- in front of the camera, inside the invertible region, inside the frame.
    """
    width, height = _photo_size(camera, image_size)
    uv_u, uv, J = chain_jacobian(camera, surface, XY)
    # finite undistorted pixels also mean a non-zero denominator
    seen = np.isfinite(uv_u).all(axis=1)
    seen &= np.asarray(surface.visible(XY), dtype=bool)
    if camera is not None and getattr(camera, "has_distortion", False):
        seen &= np.asarray(camera.valid_undistorted(np.where(seen[:, None], uv_u, 0.0)), dtype=bool)
    with np.errstate(invalid="ignore"):
        seen &= (uv[:, 0] >= -0.5) & (uv[:, 0] <= width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= height - 0.5)
    return np.where(seen[:, None], uv, np.nan), J, seen


def gsd_at(camera, surface, XY, image_size: tuple[int, int] | None = None) -> np.ndarray:
    """(N,) metres per photo pixel in the worst direction at facade points XY (N, 2); NaN where unseen."""
    _, J, seen = photo_jacobian(camera, surface, XY, image_size)
    out = np.full(len(seen), np.nan)
    if seen.any():
        smin = np.linalg.svd(J[seen], compute_uv=False)[:, -1]
        with np.errstate(divide="ignore"):
            out[seen] = 1.0 / smin
    return out


@dataclass(frozen=True, eq=False)
class GsdMap:
    """The GSD map on a coarse grid over the output raster.

    values : (h', w') float64 -- metres per photo pixel, worst direction, NaN where the
        photo does not see the facade. Cell (i, j) is sampled at the centre of the part of
        output pixels [i*step, (i+1)*step) x [j*step, (j+1)*step) that lies in the grid.
    transform : Affine -- coarse cell corners (col, row) -> facade metres
        (``grid.transform @ Affine.scale(step_px)``).
    step_px : int -- output pixels per coarse cell side.
    cell_fraction : (h', w') float64 -- share of each cell inside the output grid
        (1 except along the right and bottom edges); the area weight of the cell.
    """

    values: np.ndarray
    transform: Affine
    step_px: int
    cell_fraction: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) metres of the output grid the map covers."""
        t = self.transform
        h, w = self.values.shape
        fh = self.cell_fraction[:, 0].sum() if w else 0.0
        fw = self.cell_fraction[0, :].sum() if h else 0.0
        x0, y1 = t.c, t.f
        return (float(x0), float(y1 + t.e * fh), float(x0 + t.a * fw), float(y1))

    @property
    def seen(self) -> np.ndarray:
        """(h', w') bool: cells where the photo sees the facade."""
        return np.isfinite(self.values)

    @property
    def seen_fraction(self) -> float:
        """Share of the output grid's area that the photo sees (0..1)."""
        total = float(self.cell_fraction.sum())
        return float(self.cell_fraction[self.seen].sum() / total) if total > 0 else 0.0

    def summary(self, design_gsd_m: float | None = None) -> dict:
        """Figures for the report.

        Returns dict(design_gsd_m, share_meeting_design, min_m, median_m, max_m):
        share_meeting_design is the fraction (0..1) of the *seen* facade area with
        GSD <= design_gsd_m (None when no design GSD is given or nothing is seen);
        min/median/max over the seen cells (None when nothing is seen).
        """
        seen = self.seen
        vals = self.values[seen]
        wts = self.cell_fraction[seen]
        out = {
            "design_gsd_m": None if design_gsd_m is None else float(design_gsd_m),
            "share_meeting_design": None,
            "min_m": None,
            "median_m": None,
            "max_m": None,
        }
        if vals.size == 0:
            return out
        out.update(min_m=float(vals.min()), median_m=float(np.median(vals)), max_m=float(vals.max()))
        if design_gsd_m is not None:
            if not (math.isfinite(design_gsd_m) and design_gsd_m > 0):
                raise SettingsError(f"design GSD {design_gsd_m!r} m: must be a positive number")
            # a relative epsilon so that a frontal photo exactly at the design GSD passes
            ok = vals <= design_gsd_m * (1 + 1e-9)
            out["share_meeting_design"] = float(wts[ok].sum() / wts.sum())
        return out


def gsd_map(camera, surface, grid, step_px: int = 32, *, image_size: tuple[int, int] | None = None) -> GsdMap:
    """Compute the :class:`GsdMap` of a solved photo over an output grid.

    camera : BrownCamera or None -- None means no distortion and needs ``image_size``.
    surface : Surface -- facade metres <-> undistorted photo px (:mod:`rectify.surface`).
    grid : OutputGrid -- ``transform`` (Affine, pixel corners -> metres), ``width``, ``height``.
    step_px : int -- coarse cell size in output pixels (32: ~40 000 points for a 40 MP grid).
    image_size : (width, height) of the photo; default the camera's.
    """
    step = int(step_px)
    if step < 1:
        raise SettingsError(f"GSD map step {step_px!r}: must be a whole number of output pixels >= 1")
    W, H = int(grid.width), int(grid.height)
    nw, nh = -(-W // step), -(-H // step)
    c0 = np.arange(nw) * step
    r0 = np.arange(nh) * step
    c1 = np.minimum(c0 + step, W)
    r1 = np.minimum(r0 + step, H)
    cc = 0.5 * (c0 + c1)  # centre of each cell's part inside the grid, output pixel corners
    rc = 0.5 * (r0 + r1)
    t = grid.transform
    C, R = np.meshgrid(cc, rc)
    XY = np.column_stack([(t.a * C + t.b * R + t.c).ravel(), (t.d * C + t.e * R + t.f).ravel()])
    values = gsd_at(camera, surface, XY, image_size).reshape(nh, nw)
    frac = np.outer((r1 - r0) / step, (c1 - c0) / step)
    return GsdMap(values=values, transform=t @ Affine.scale(step), step_px=step, cell_fraction=frac)
