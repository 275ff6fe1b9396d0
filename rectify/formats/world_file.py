"""World files: the georeference of an image for CAD programs.

A world file (``.pgw`` beside a PNG, ``.jgw`` beside a JPEG, ``.tfw`` beside a TIFF)
holds six lines ``A, D, B, E, C, F`` with

    X = A * col + B * row + C
    Y = D * col + E * row + F

where (col, row) are pixel *centres* counted from 0: C, F are the coordinates of the
**centre of the top-left pixel**, half a pixel in from the grid's corner
(``grid.transform``, GDAL/rasterio convention). For a facade grid this is
``gsd, 0, 0, -gsd, X_left + gsd/2, Y_top - gsd/2``. :func:`read_world_file` converts
back to the corner convention, so ``read_world_file(p) == grid.transform``;
:func:`write_world_file` writes it atomically.
"""

from __future__ import annotations

import os

import numpy as np
from affine import Affine

from rectify.atomic import write_text_atomic
from rectify.errors import InputFileError

_WORLD_EXT = {".png": ".pgw", ".jpg": ".jgw", ".jpeg": ".jgw", ".tif": ".tfw", ".tiff": ".tfw"}


def world_file_path(image_path: str | os.PathLike) -> str:
    """The world file beside an image: ``a.png -> a.pgw``, ``a.jpg -> a.jgw``, ``a.tif -> a.tfw``.

    Other extensions get the generic ``<ext>w`` rule (first and last letter + ``w``).
    """
    stem, ext = os.path.splitext(os.fspath(image_path))
    low = ext.lower()
    if low in _WORLD_EXT:
        wext = _WORLD_EXT[low]
    elif len(low) >= 3:
        wext = low[:2] + low[-1] + "w"
    else:
        raise ValueError(f"no world-file rule for {image_path!r}: it has no extension")
    return stem + (wext.upper() if ext.isupper() else wext)


def _num(v: float) -> str:
    # Shortest round-trip decimal, never in exponent notation: some CAD readers choke on 1e-05.
    return np.format_float_positional(float(v), unique=True, trim="0")


def world_file_text(transform: Affine) -> str:
    """The six lines of a world file for a raster with ``transform`` (pixel-corner convention)."""
    t = transform
    centre = t @ (0.5, 0.5)
    return "\n".join(_num(v) for v in (t.a, t.d, t.b, t.e, centre[0], centre[1])) + "\n"


def write_world_file(image_path: str | os.PathLike, transform: Affine) -> str:
    """Write the world file for ``image_path`` (see :func:`world_file_path`); return its path.

    transform : affine.Affine -- ``grid.transform``, mapping pixel corners to facade metres.
    """
    return write_text_atomic(world_file_path(image_path), world_file_text(transform))


def read_world_file(path: str | os.PathLike) -> Affine:
    """Read a world file (or the world file beside an image) as a corner-convention Affine."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if not (len(ext) == 4 and ext.endswith("w")):
        path = world_file_path(path)
    try:
        with open(path, encoding="ascii") as fh:
            vals = [float(x) for x in fh.read().split()]
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputFileError(f"cannot read world file {path}: {exc}; it must hold six numbers") from exc
    if len(vals) != 6:
        raise InputFileError(f"world file {path} holds {len(vals)} numbers, expected 6 (A D B E C F)")
    a, d, b, e, c, f = vals
    centre_to_corner = Affine.translation(-0.5, -0.5)
    return Affine(a, b, c, d, e, f) @ centre_to_corner
