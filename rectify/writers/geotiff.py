"""GeoTIFF writer for rectified facades, tile by tile, in facade metres.

What is written (measured choices, see ``bench/``):

- Tiled 512 x 512, ``NUM_THREADS=ALL_CPUS``, ``BIGTIFF=IF_SAFER``; compression
  (:data:`COMPRESSIONS`) by default ``COMPRESS=DEFLATE``, ``ZLEVEL=1``,
  ``PREDICTOR=2``: as fast as ZSTD level 1 and readable by every TIFF reader
  (OpenCV's wheels, Pillow, Photoshop and CAD programs cannot read ZSTD). ``lzw``
  (+ predictor) is the oldest lossless choice, ``zstd`` the smallest and fastest for
  GDAL-based programs only, ``jpeg`` lossy (8-bit only; the alpha band becomes an
  internal 1-bit mask, which GDAL readers apply), ``none`` uncompressed.
- ``cog=True``: a Cloud-Optimised GeoTIFF (GDAL's COG driver) with overviews, for web
  viewers; the same compression, written from a plain GeoTIFF on close.
- ``INTERLEAVE=BAND``: measured on a 40 MP RGBA image, 0.37 s / 67 MB against
  0.58 s / 80 MB for pixel interleave (the nearly constant alpha band then
  compresses to almost nothing). Every TIFF reader built on libtiff/GDAL reads it.
- Bands: red, green, blue (OpenCV arrays are BGR: they are reordered here), or one
  grey band; then an alpha band (``ColorInterp.alpha``, 0 = outside the photo,
  255 / 65535 = valid). Colour values are 0 where alpha is 0. ``float32`` data gets
  no alpha band but ``nodata = NaN``.
- Transform: ``grid.transform`` (corner of the top-left pixel, facade metres,
  facade-up is north-up; docs/ARCHITECTURE.md).
- CRS: a local engineering CRS, WKT
  ``LOCAL_CS["<name>",LOCAL_DATUM["facade plane",0],UNIT["metre",1],AXIS["X",EAST],AXIS["Y",NORTH]]``.
  GDAL stores it as a user-defined GeoTIFF model with the name as citation and metre
  units; read back (rasterio 1.4 / GDAL 3.10) it is
  ``LOCAL_CS["<name>",UNIT["metre",1],AXIS["Easting",EAST],AXIS["Northing",NORTH]]``:
  the name and the unit survive, the datum name does not. QGIS shows it as an
  unknown engineering CRS in metres, which is what a facade system is.
  ``crs_name=None`` writes no CRS at all.
- Metadata tags (GDAL metadata, default domain): whatever the caller passes
  (see :func:`tags_from_report`: scale, gsd_m, tolerance_m, verdict, rmse_control_m,
  rmse_check_m), plus ``rectify_version``, ``facade_crs`` (a sentence explaining the
  coordinate system) and ``TIFFTAG_SOFTWARE``.

The file is written under a temporary name (:mod:`rectify.atomic`) and renamed when
the ``with`` block ends without an exception; otherwise it is removed.
"""

from __future__ import annotations

import contextlib
import os
from typing import Any

import cv2
import numpy as np

from rectify import __version__
from rectify.atomic import atomic_path
from rectify.errors import OutputError, SettingsError
from rectify.grid import local_crs_wkt

#: Block size of the tiled GeoTIFF (pixels).
TILE = 512

#: Explains the coordinates of every raster rectify writes (stored as tag ``facade_crs``).
FACADE_CRS_NOTE = (
    "Local facade plane system, not georeferenced: X in metres to the right along the "
    "facade as seen from outside, Y in metres up; the raster's north is facade-up. "
    "Each facade has its own origin (the control points' coordinate system)."
)

_CREATION_OPTIONS = dict(
    tiled=True,
    blockxsize=TILE,
    blockysize=TILE,
    num_threads="ALL_CPUS",
    bigtiff="IF_SAFER",
    interleave="band",
)

#: GDAL creation options of each ``compress`` choice (measured on 40 MP RGB, see the README).
COMPRESSIONS: dict[str, dict[str, str | int]] = {
    "deflate": dict(compress="DEFLATE", zlevel=1, predictor=2),
    "lzw": dict(compress="LZW", predictor=2),
    "zstd": dict(compress="ZSTD", zstd_level=1, predictor=2),
    "jpeg": dict(compress="JPEG", jpeg_quality=90),
    "none": dict(compress="NONE"),
}
DEFAULT_COMPRESSION = "deflate"

_DTYPES = {np.dtype("uint8"), np.dtype("uint16"), np.dtype("float32")}


def local_crs(name: str):
    """The :class:`rasterio.crs.CRS` of :func:`local_crs_wkt`."""
    from rasterio.crs import CRS  # rasterio (GDAL) is heavy to import: only when a GeoTIFF is written

    return CRS.from_wkt(local_crs_wkt(name))


def _fmt_tag(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, (float, np.floating)):
        return "" if not np.isfinite(value) else repr(float(value))
    return str(value)


def tags_from_report(report: dict) -> dict[str, str]:
    """GeoTIFF metadata tags from a solve report (spec dict); absent values are left out.

    Returns ``{"scale": "1:50", "gsd_m": ..., "tolerance_m": ..., "tolerance_rule": ...,
    "verdict": ..., "rmse_control_m": ..., "rmse_check_m": ..., "design_gsd_m": ...}``.
    """
    tags: dict[str, Any] = {}
    scale = report.get("scale") or None
    if scale and scale.get("denominator"):
        tags["scale"] = f"1:{float(scale['denominator']):g}"
        if scale.get("design_gsd_m") is not None:
            tags["design_gsd_m"] = scale["design_gsd_m"]
    for key in (
        "gsd_m",
        "tolerance_m",
        "tolerance_rule",
        "verdict",
        "rmse_control_m",
        "rmse_check_m",
        "ce90_m",
        "nssda95_m",
    ):
        value = report.get(key)
        if value is not None and _fmt_tag(value) != "":
            tags[key] = value
    raster_gsd = (report.get("raster") or {}).get("gsd_m")
    if raster_gsd is not None:  # the raster's own GSD wins over the solve's design value
        tags["gsd_m"] = raster_gsd
    return {k: _fmt_tag(v) for k, v in tags.items()}


class GeoTiffWriter:
    """Write a rectified raster tile by tile into a GeoTIFF (context manager).

    Parameters
    ----------
    path : str or PathLike -- the final ``.tif``; written atomically.
    grid : OutputGrid -- uses ``grid.transform`` (affine.Affine, pixel corners -> facade
        metres), ``grid.width`` and ``grid.height`` (pixels).
    count : int -- colour bands of the data, 1 (grey) or 3 (BGR, as OpenCV gives it).
    dtype : "uint8", "uint16" or "float32".
    alpha : bool -- add an alpha band from ``valid`` (integer dtypes only; float32 uses
        ``nodata=NaN`` instead).
    tags : dict -- metadata written as GDAL tags (values converted with ``str``; None and
        NaN become empty strings).
    crs_name : str or None -- name of the local engineering CRS (the facade's name);
        None writes no CRS.
    bgr : bool -- colour data is in OpenCV's BGR order (default) and is written as RGB.
    compress : one of :data:`COMPRESSIONS` (default ``"deflate"``).
    cog : bool -- write a Cloud-Optimised GeoTIFF with overviews.

    Use::

        with GeoTiffWriter("f.tif", grid, 3, "uint8", tags=tags_from_report(rep)) as w:
            for row0, col0, tile, valid in tiles:
                w.write_tile(row0, col0, tile, valid)

    Pixels never written are 0 with alpha 0 (transparent).
    """

    def __init__(
        self,
        path,
        grid,
        count: int = 3,
        dtype="uint8",
        alpha: bool = True,
        tags: dict | None = None,
        crs_name: str | None = "facade plane",
        *,
        bgr: bool = True,
        compress: str = DEFAULT_COMPRESSION,
        cog: bool = False,
    ):
        self.path = os.fspath(path)
        self.grid = grid
        self.width, self.height = int(grid.width), int(grid.height)
        if self.width <= 0 or self.height <= 0:
            raise OutputError(f"cannot write {self.path}: the output grid is {self.width} x {self.height} pixels")
        if count not in (1, 3):
            raise ValueError(f"count must be 1 (grey) or 3 (colour), got {count}")
        self.count = count
        self.dtype = np.dtype(dtype)
        if self.dtype not in _DTYPES:
            raise ValueError(f"dtype must be uint8, uint16 or float32, got {self.dtype}")
        self.alpha = bool(alpha) and self.dtype.kind == "u"
        self.compress, self.cog = _check_compression(compress, self.dtype), bool(cog)
        # lossy JPEG would blur the alpha band's 0/255 edge: validity goes to a 1-bit mask instead
        self.mask_alpha = self.alpha and self.compress == "jpeg"
        self.opaque = np.iinfo(self.dtype).max if self.dtype.kind == "u" else None
        self.tags = dict(tags or {})
        self.crs_name = crs_name
        self.bgr = bgr
        self._stack: contextlib.ExitStack | None = None
        self._ds = None

    # -- context manager -------------------------------------------------------------
    def __enter__(self) -> GeoTiffWriter:
        import rasterio  # heavy (GDAL): only when a GeoTIFF is written
        from rasterio.enums import ColorInterp

        stack = contextlib.ExitStack()
        try:
            tmp = stack.enter_context(atomic_path(self.path))
            nbands = self.count + (1 if self.alpha and not self.mask_alpha else 0)
            options = dict(_CREATION_OPTIONS, **COMPRESSIONS[self.compress])
            if self.compress == "jpeg" and self.count == 3:
                options.update(interleave="pixel", photometric="YCBCR")  # what JPEG-in-TIFF readers expect
            profile = dict(
                driver="GTiff",
                width=self.width,
                height=self.height,
                count=nbands,
                dtype=self.dtype.name,
                transform=self.grid.transform,
                **options,
            )
            if self.crs_name is not None:
                profile["crs"] = local_crs(self.crs_name)
            if self.dtype.kind == "f":
                profile["nodata"] = float("nan")
            if self.width * self.height * nbands * self.dtype.itemsize > 2**32 * 0.9:
                profile["bigtiff"] = "YES"  # IF_SAFER guesses from the uncompressed size; be explicit
            if self.cog:  # a plain GeoTIFF first, copied to COG on close
                plain = tmp + ".plain.tif"
                stack.push(_cog_on_exit(plain, tmp, self.compress))
                tmp = plain
            ds = stack.enter_context(rasterio.open(tmp, "w", **profile))
            colour = [ColorInterp.gray] if self.count == 1 else [ColorInterp.red, ColorInterp.green, ColorInterp.blue]
            names = ["grey"] if self.count == 1 else ["red", "green", "blue"]
            if self.alpha and not self.mask_alpha:
                colour.append(ColorInterp.alpha)
                names.append("alpha (0 = outside the photo)")
            ds.colorinterp = colour
            for i, name in enumerate(names, start=1):
                ds.set_band_description(i, name)
            tags = {
                "rectify_version": __version__,
                "facade_crs": FACADE_CRS_NOTE,
                "TIFFTAG_SOFTWARE": f"rectify {__version__}",
            }
            # GDAL drops empty tags anyway: leave out None / NaN instead of writing ""
            tags.update({str(k): _fmt_tag(v) for k, v in self.tags.items() if _fmt_tag(v) != ""})
            ds.update_tags(**tags)
        except BaseException:
            stack.close()
            raise
        self._stack, self._ds = stack, ds
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        stack, self._stack, self._ds = self._stack, None, None
        if stack is not None:
            # ExitStack unwinds LIFO: the dataset is closed (flushed) first, then the
            # atomic rename runs -- or, with an exception, the temporary file is removed.
            return bool(stack.__exit__(exc_type, exc, tb))
        return False

    # -- writing -----------------------------------------------------------------------
    def write_tile(self, row0: int, col0: int, data: np.ndarray, valid: np.ndarray | None = None) -> None:
        """Write one window of the output.

        row0, col0 : int -- output pixel of the window's top-left corner.
        data : (h, w) or (h, w, count) array of the writer's dtype, BGR if colour.
        valid : (h, w) bool or None (all valid) -- False where the output sees no photo.

        Windows may have any size and need not align with the 512 px blocks; GDAL keeps
        partly written blocks in its cache until they are complete, so writing row strips
        (or tiles) in order keeps memory at about one strip of blocks.
        """
        if self._ds is None:
            raise RuntimeError("GeoTiffWriter.write_tile called outside its 'with' block")
        from rasterio.windows import Window

        data = np.asarray(data)
        if data.ndim == 2:
            data = data[:, :, None]
        h, w, c = data.shape
        if c != self.count:
            raise ValueError(f"tile has {c} channels, the writer was opened for {self.count}")
        if data.dtype != self.dtype:
            raise ValueError(f"tile dtype {data.dtype} differs from the writer's {self.dtype}")
        if row0 < 0 or col0 < 0 or row0 + h > self.height or col0 + w > self.width:
            raise ValueError(
                f"tile rows {row0}:{row0 + h}, cols {col0}:{col0 + w} lie outside the {self.height} x {self.width} grid"
            )
        if h == 0 or w == 0:
            return
        if valid is not None:
            valid = np.asarray(valid, dtype=bool)
            if valid.shape != (h, w):
                raise ValueError(f"valid mask has shape {valid.shape}, expected {(h, w)}")
            if valid.all():
                valid = None
        band_alpha = self.alpha and not self.mask_alpha
        buf = np.empty((self.count + (1 if band_alpha else 0), h, w), self.dtype)
        order = [2, 1, 0] if (self.count == 3 and self.bgr) else list(range(self.count))
        for band, ch in enumerate(order):
            buf[band] = data[:, :, ch]
        if self.dtype.kind == "f":
            if valid is not None:
                buf[:, ~valid] = np.nan
        elif valid is not None:
            # alpha = all bits set where valid, 0 elsewhere; AND-ing the colour bands with
            # it zeroes them outside (measured 3x faster than boolean indexing on 40 MP)
            mask = buf[-1] if band_alpha else np.empty((h, w), self.dtype)
            if self.dtype == np.uint8:
                np.negative(valid.view(np.uint8), out=mask)  # 1 -> 255 (wraps), 0 -> 0
            else:
                mask[...] = valid.view(np.uint8)
                mask *= self.opaque
            for band in range(self.count):
                cv2.bitwise_and(buf[band], mask, dst=buf[band])
        elif band_alpha:
            buf[-1].fill(self.opaque)
        self._ds.write(buf, window=Window(col0, row0, w, h))
        if self.mask_alpha:
            self._ds.write_mask(
                np.full((h, w), 255, np.uint8) if valid is None else valid.view(np.uint8) * 255,
                window=Window(col0, row0, w, h),
            )


def _check_compression(compress, dtype: np.dtype) -> str:
    name = str(compress).lower()
    if name not in COMPRESSIONS:
        raise SettingsError(f"GeoTIFF compression {compress!r}: choose from {', '.join(COMPRESSIONS)}")
    if name == "jpeg" and dtype != np.uint8:
        raise SettingsError(f"JPEG compression needs 8-bit data, the raster is {dtype}; use deflate, lzw or zstd")
    return name


#: COG driver options of each ``compress`` choice (the COG driver names them differently).
_COG_OPTIONS: dict[str, dict[str, str | int]] = {
    "deflate": dict(compress="DEFLATE", level=1, predictor="YES"),
    "lzw": dict(compress="LZW", predictor="YES"),
    "zstd": dict(compress="ZSTD", level=1, predictor="YES"),
    "jpeg": dict(compress="JPEG", quality=90),
    "none": dict(compress="NONE"),
}


def _cog_on_exit(plain: str, dst: str, compress: str):
    """An ExitStack exit callback: copy ``plain`` to a COG at ``dst`` (no exception) and remove it."""

    def finish(exc_type, exc, tb) -> bool:
        try:
            if exc_type is None:
                import rasterio.shutil  # heavy (GDAL): only when a GeoTIFF is written

                rasterio.shutil.copy(
                    plain,
                    dst,
                    driver="COG",
                    blocksize=TILE,
                    overviews="AUTO",
                    resampling="AVERAGE",
                    num_threads="ALL_CPUS",
                    bigtiff="IF_SAFER",
                    **_COG_OPTIONS[compress],
                )
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.remove(plain)
        return False

    return finish


def write_geotiff(
    path,
    grid,
    data: np.ndarray,
    valid: np.ndarray | None = None,
    *,
    tags: dict | None = None,
    crs_name: str | None = "facade plane",
    alpha: bool = True,
    bgr: bool = True,
    strip_rows: int = 4 * TILE,
    compress: str = DEFAULT_COMPRESSION,
    cog: bool = False,
) -> str:
    """Write a whole array as a GeoTIFF (see :class:`GeoTiffWriter`); return the path.

    data : (grid.height, grid.width[, 3]) uint8/uint16/float32, BGR if colour.
    valid : (grid.height, grid.width) bool or None.
    The array is written in strips of ``strip_rows`` rows so that the band-planar copy
    stays small. compress, cog : as for :class:`GeoTiffWriter`.
    """
    data = np.asarray(data)
    if data.shape[:2] != (int(grid.height), int(grid.width)):
        raise ValueError(f"data has shape {data.shape[:2]}, the grid is {(grid.height, grid.width)}")
    count = 1 if data.ndim == 2 else data.shape[2]
    with GeoTiffWriter(
        path, grid, count, data.dtype, alpha=alpha, tags=tags, crs_name=crs_name, bgr=bgr, compress=compress, cog=cog
    ) as writer:
        for r0 in range(0, data.shape[0], strip_rows):
            r1 = min(data.shape[0], r0 + strip_rows)
            writer.write_tile(r0, 0, data[r0:r1], None if valid is None else valid[r0:r1])
    return os.fspath(path)
