"""Where the pixels of a block's photos come from, decoded when a step needs them and dropped after.

A block of 50 photos of 20 MP is 3 GB of RGB: the photos are never all held. Each step asks a
:class:`PhotoSource` for what it needs, one photo at a time:

- the features: :meth:`PhotoSource.reduced_gray`, the grey image SIFT runs on
  (:func:`rectify.block.ties.reduced`). A colour JPEG is decoded reduced by libjpeg's DCT
  scaling (1/2, 1/4 or 1/8, the largest factor not above SIFT's reduction), so its full
  resolution is never in memory; any other photo is decoded, reduced, and its full array dropped
  at once;
- the refinement of the ties: :meth:`PhotoSource.full_gray`, the full-resolution grey image, from
  which the refinement cuts the small templates and search windows it needs before the next
  photo is decoded (:func:`rectify.block.solve.refined_tracks`);
- the mask where ties may be (:meth:`PhotoSource.tie_mask`), read with the photo's features.

Every decode goes through :func:`rectify.formats.photo.read_photo`, with its checks (size cap,
a cut or corrupt file). A source may also hold an image already in memory (tests, the app).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from rectify.block import ties as tp
from rectify.formats import photo as photo_io
from rectify.formats.mask import read_mask


@dataclass(frozen=True, eq=False)
class PhotoSource:
    """One photo of a block as pixels on demand.

    path : its file (decoded on each request, nothing kept), or None with ``image`` (H, W[, C])
    already decoded (raw frame, full resolution); size : its raw (width, height);
    mask : None, an (H, W) array nonzero where ties may be, or the path of a mask image of the
    photo's size; label : how errors name the photo.
    """

    size: tuple[int, int]
    path: str | None = None
    image: np.ndarray | None = None
    mask: np.ndarray | str | os.PathLike | None = None
    label: str = "the photo"

    @classmethod
    def of(cls, image, mask=None, label: str = "the photo") -> PhotoSource:
        """The source of ``image``: a decoded (H, W[, C]) array, or a PhotoSource (returned as it is)."""
        if isinstance(image, PhotoSource):
            return image
        arr = np.asarray(image)
        return cls((int(arr.shape[1]), int(arr.shape[0])), image=arr, mask=mask, label=label)

    def _decode(self, scale: int = 1) -> np.ndarray:
        if self.image is not None:
            return self.image
        return photo_io.read_photo(self.path, scale=scale).image

    def reduced_gray(self) -> np.ndarray:
        """(h, w) uint8: the grey image SIFT runs on (:func:`rectify.block.ties.reduced`)."""
        f = tp.reduction(self.size)
        scale = max(s for s in (1, 2, 4, 8) if s <= f * (1 + 1e-9))
        return tp.reduced(tp.to_gray(self._decode(scale)), self.size)

    def full_gray(self) -> np.ndarray:
        """(H, W) uint8: the full-resolution grey image (the colour decode dropped once converted)."""
        return tp.to_gray(self._decode())

    def tie_mask(self) -> np.ndarray | None:
        """(H, W) nonzero where ties may be, or None (no mask)."""
        if self.mask is None or isinstance(self.mask, np.ndarray):
            return self.mask
        return read_mask(os.fspath(self.mask), self.size, self.label)

    def features(self, camera) -> tp.Features:
        """The photo's SIFT features (:func:`rectify.block.ties.detect_reduced`), its fitted ``camera``."""
        return tp.detect_reduced(self.reduced_gray(), self.size, camera, self.tie_mask())
