"""The rectified facade rasters a model's textures are cut from (part of :mod:`rectify.model`).

:class:`FacadeRaster` reads a window of a rectified GeoTIFF (or of an in-memory array),
area-averaged to the texture size, and composites it onto grey where there is no photo.
rasterio is imported when a GeoTIFF is read (it is slow to import and not needed for
arrays).
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from rectify.errors import InputFileError, SettingsError
from rectify.grid import OutputGrid

#: Colour of walls without photo (sRGB, BGR order) -- also the fill of a texture where
#: the raster has no photo, so the two meet without a seam.
GREY_BGR = (170, 170, 170)


class FacadeRaster:
    """A rectified facade: its raster and, for surveyed facades, its plane.

    source : path of the rectified GeoTIFF, or a tuple (image, valid, grid) with image
        (H, W) or (H, W, 3) BGR uint8/uint16/float32, valid (H, W) bool or None (all
        valid), grid :class:`~rectify.grid.OutputGrid` (facade metres).
    plane : :class:`~rectify.spatial.facade_plane.FacadePlane` or None.

    Colour conversion: uint16 is scaled by 255/65535; float32 by 255 if its values lie in
    [0, 1], else clipped to [0, 255]. A GeoTIFF's alpha band (or NaN for float32) marks
    pixels without photo; rectify's writer stores colour 0 there, so an area-averaged
    read is premultiplied and compositing onto grey is exact.
    """

    def __init__(self, source, plane=None):
        self.plane = plane
        if isinstance(source, (str, os.PathLike)):
            self.path = os.fspath(source)
            self._array = None
            self.grid = self._read_header()
        else:
            try:
                image, valid, grid = source
            except (TypeError, ValueError):
                raise SettingsError("FacadeRaster source must be a GeoTIFF path or (image, valid, grid)") from None
            image = np.asarray(image)
            if not isinstance(grid, OutputGrid) or image.shape[:2] != grid.shape:
                raise SettingsError(
                    f"FacadeRaster: image of shape {image.shape[:2]} does not match the grid "
                    f"{getattr(grid, 'shape', grid)}"
                )
            if valid is not None and np.asarray(valid).shape != grid.shape:
                raise SettingsError(f"FacadeRaster: valid mask of shape {np.shape(valid)} does not match the grid")
            self.path = None
            self._array = (image, None if valid is None else np.asarray(valid, bool))
            self.grid = grid

    def __repr__(self) -> str:
        return f"FacadeRaster({self.path or 'array'}, {self.grid.width}x{self.grid.height})"

    def _read_header(self) -> OutputGrid:
        import rasterio  # heavy: only when a GeoTIFF is read

        try:
            with rasterio.open(self.path) as ds:
                return OutputGrid(ds.transform, ds.width, ds.height)
        except rasterio.errors.RasterioIOError as exc:
            raise InputFileError(f"cannot read the rectified facade {self.path}: {exc}") from None
        except SettingsError as exc:
            raise InputFileError(f"{self.path}: not a rectified facade raster ({exc})") from None

    def read(
        self, window: tuple[int, int, int, int], size: tuple[int, int], grey_bgr=GREY_BGR
    ) -> tuple[np.ndarray, float]:
        """Pixels (col0, row0, col1, row1) of the raster, area-averaged to ``size``
        (width, height), composited onto grey where there is no photo.

        Returns (image (h, w, 3) uint8 BGR, share of the window that has photo). Memory:
        about one copy of the window in its own dtype plus the uint8 result (no float
        copy of a large texture).
        """
        if self._array is not None:
            colour, alpha = self._read_array(window, size)
        else:
            colour, alpha = self._read_file(window, size)
        return _composite(colour, alpha, grey_bgr)

    def _read_array(self, window, size):
        c0, r0, c1, r1 = window
        image, valid = self._array
        img = image[r0:r1, c0:c1]
        v = None if valid is None else valid[r0:r1, c0:c1]
        if img.dtype.kind == "f":
            finite = np.isfinite(img) if img.ndim == 2 else np.isfinite(img).all(axis=2)
            if not finite.all():
                v = finite if v is None else v & finite
                img = np.nan_to_num(img)
        if v is not None and not v.all():
            img = img * (v if img.ndim == 2 else v[..., None]).astype(img.dtype)  # premultiplied
        alpha = None if v is None else v.astype(np.uint8) * np.uint8(255)
        if tuple(size) != (c1 - c0, r1 - r0):
            img = cv2.resize(np.ascontiguousarray(img), tuple(size), interpolation=cv2.INTER_AREA)
            if alpha is not None:
                alpha = cv2.resize(alpha, tuple(size), interpolation=cv2.INTER_AREA)
        return img, alpha

    def _read_file(self, window, size):
        import rasterio  # heavy: only when a GeoTIFF is read
        from rasterio.enums import ColorInterp, Resampling
        from rasterio.windows import Window

        c0, r0, c1, r1 = window
        w, h = size
        with rasterio.open(self.path) as ds:
            interp = list(ds.colorinterp)
            alpha_band = interp.index(ColorInterp.alpha) + 1 if ColorInterp.alpha in interp else None
            colour = [b for b in range(1, ds.count + 1) if b != alpha_band]
            if len(colour) not in (1, 3):
                raise InputFileError(f"{self.path}: expected 1 or 3 colour bands, found {len(colour)}")
            win = Window(c0, r0, c1 - c0, r1 - r0)
            # area average when reducing; rectify's writer stores colour 0 without photo,
            # so the averaged colour is premultiplied by the averaged alpha
            bands = colour[::-1] if len(colour) == 3 else colour  # GeoTIFF RGB -> BGR
            data = ds.read(bands, window=win, out_shape=(len(bands), h, w), resampling=Resampling.average)
            alpha = None
            if alpha_band is not None:
                alpha = ds.read(alpha_band, window=win, out_shape=(h, w), resampling=Resampling.average)
        img = np.moveaxis(data, 0, -1)
        if img.dtype.kind == "f":
            finite = np.isfinite(img).all(axis=2)
            if not finite.all():
                alpha = finite.astype(np.float32) if alpha is None else alpha * finite
                img = np.nan_to_num(img)
        return (img[:, :, 0] if img.shape[2] == 1 else img), alpha


def _composite(colour: np.ndarray, alpha: np.ndarray | None, grey_bgr, strip: int = 512) -> tuple[np.ndarray, float]:
    """Premultiplied colour over grey -> (uint8 BGR (h, w, 3), mean alpha).

    colour : (h, w) or (h, w, 3) BGR, uint8 / uint16 / float (0 where there is no photo);
    uint16 is scaled by 255/65535, float by 255 if its values lie in [0, 1] (else clipped).
    alpha : (h, w), uint8 (0-255), uint16 (0-65535) or float (0-1), or None (all photo).
    Works in row strips so that the float temporaries stay small.
    """
    h, w = colour.shape[:2]
    if colour.dtype == np.uint8:
        cs = 1.0
    elif colour.dtype == np.uint16:
        cs = 255.0 / 65535.0
    else:
        cs = 255.0 if colour.size and float(np.max(colour)) <= 1.0 else 1.0
    a_scale = 1.0 if alpha is None or alpha.dtype.kind == "f" else 1.0 / np.iinfo(alpha.dtype).max
    grey = np.asarray(grey_bgr, np.float32)
    out = np.empty((h, w, 3), np.uint8)
    for r0 in range(0, h, strip):
        c = colour[r0 : r0 + strip].astype(np.float32) * cs
        if c.ndim == 2:
            c = c[..., None]
        if alpha is not None:
            a = alpha[r0 : r0 + strip].astype(np.float32) * a_scale
            c = c + (1.0 - a[..., None]) * grey
        out[r0 : r0 + strip] = np.clip(np.rint(c), 0, 255)
    share = 1.0 if alpha is None else float(alpha.mean() * a_scale)
    return out, share


def as_facade_raster(value) -> FacadeRaster:
    """A FacadeRaster from a FacadeRaster, a GeoTIFF path or (image, valid, grid)."""
    return value if isinstance(value, FacadeRaster) else FacadeRaster(value)
