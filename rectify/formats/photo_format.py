"""A photo's pixel format (bit depth and colour) without holding its decoded pixels.

A colour JPEG says it in its frame header (8-bit, 3 components:
:func:`rectify.formats.photo.is_colour_jpeg`); any other photo is decoded once by
:func:`rectify.formats.photo.read_photo` (with its checks) and its pixels dropped at once.
"""

from __future__ import annotations

import os

import numpy as np

from rectify.formats import photo as photo_io


def pixel_format(path) -> tuple[np.dtype, int]:
    """(dtype, channels) of the photo at ``path`` as :func:`rectify.formats.photo.read_photo`
    decodes it: uint8 or uint16, 1 (grey) or 3 (colour) channels, alpha not counted."""
    path = os.fspath(path)
    if photo_io.is_colour_jpeg(path):
        return np.dtype(np.uint8), 3
    image = photo_io.read_photo(path).image
    return np.dtype(image.dtype), 1 if image.ndim == 2 else 3
