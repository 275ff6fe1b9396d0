"""A tie-point mask: an image of the photo's size, nonzero where tie points may be (sky,
vegetation, cars, a changing shop window painted 0), read through the photo reader."""

from __future__ import annotations

import numpy as np

from rectify.errors import SettingsError
from rectify.formats.photo import read_photo

__all__ = ["read_mask"]


def read_mask(path: str, size: tuple[int, int], photo: str = "the photo") -> np.ndarray:
    """(H, W) bool of mask ``path``: True where its pixels are nonzero (any band).

    size : (width, height) of the photo it belongs to, in the photo's raw frame; a mask of
    another size is refused (SettingsError naming both), as is a file that is no image
    (the photo reader's error)."""
    m = read_photo(path)
    if (m.width, m.height) != tuple(size):
        raise SettingsError(
            f"--mask {path} is {m.width}x{m.height} px but {photo} is {size[0]}x{size[1]}: give a mask of the "
            "photo's size (nonzero where tie points may be)"
        )
    img = m.image
    return (img.max(axis=2) if img.ndim == 3 else img) > 0
