"""The photos of a mosaic as parts: their names, their common pixel format and each one's own solve.

A :class:`MosaicPart` carries one photo through :func:`rectify.mosaic.compose.rectify_mosaic`:
its inputs and solution first, then its coarse score maps (:func:`rectify.mosaic.scoring.score_inputs`),
its exposure gain and what its resampling reports (:func:`rectify.mosaic.blending.blend_parts`).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from rectify.actions.inputs import PhotoInputs
from rectify.errors import ImageError, RectifyError, SettingsError
from rectify.formats import photo as photo_io
from rectify.formats.photo import Photo
from rectify.formats.photo_format import pixel_format
from rectify.solution import solve
from rectify.writers.raster_view import MAX_SIDE


@dataclasses.dataclass
class MosaicPart:
    """One photo of the mosaic while it is being made."""

    inputs: PhotoInputs
    solution: object
    name: str
    colour: tuple
    gmap: object = None
    quality: np.ndarray | None = None  # coarse cos(theta) / sigma, NaN where unseen
    sigma: np.ndarray | None = None  # coarse predicted sigma (metres), NaN where unseen
    gain: np.ndarray | None = None  # exposure gain per channel (the photo's order)
    data_info: dict = dataclasses.field(default_factory=dict)

    def decoded(self, scale: int = 1) -> Photo:
        """The photo: the one its inputs hold, or decoded from its file now (at 1/``scale``
        for a colour JPEG, see :func:`rectify.formats.photo.read_photo`) and not kept, so that
        a block's photos are never all held at once."""
        if self.inputs.photo is not None:
            return self.inputs.photo
        return photo_io.read_photo(self.inputs.image_info["path"], scale=scale)

    def preview(self) -> np.ndarray:
        """The photo for the HTML report's picture (which reduces it to MAX_SIDE pixels): a photo
        not held decoded at the coarsest JPEG scale that still gives twice that."""
        scale = max(s for s in (1, 2, 4, 8) if s == 1 or max(self.inputs.image_size) / s >= 2 * MAX_SIDE)
        return self.decoded(scale).image


def photo_names(photos) -> list[str]:
    """One distinct name per photo: its file's stem (``photo<k>`` without a path), ``#<k>`` added to a repeat."""
    names = []
    for k, p in enumerate(photos):
        path = p.image_info.get("path") or getattr(p.photo, "path", None) or f"photo{k + 1}"
        name = os.path.splitext(os.path.basename(str(path)))[0] or f"photo{k + 1}"
        names.append(name if name not in names else f"{name}#{k + 1}")
    return names


def solve_photo(inputs: PhotoInputs, settings, name: str):
    """The photo's own solution; its errors are prefixed by the photo's name."""
    if inputs.points is None:
        raise SettingsError(f"mosaic photo {name}: needs control points (a points file)")
    try:
        return solve(
            inputs.points,
            inputs.camera,
            inputs.image_size,
            settings,
            image_info=inputs.image_info,
            locate=inputs.locate,
        )
    except RectifyError as exc:
        raise type(exc)(f"mosaic photo {name}: {exc}") from exc


def _pixel_format(inputs: PhotoInputs) -> tuple[np.dtype, int]:
    """(dtype, channels) of one photo: of its decoded image, or read from its file."""
    if inputs.photo is None:
        return pixel_format(inputs.image_info["path"])
    image = inputs.photo.image
    return np.dtype(image.dtype), 1 if image.ndim == 2 else 3


def common_format(photos, names) -> tuple[np.dtype, int]:
    """(dtype, channels) of the mosaic: the photos' one bit depth, 3 channels if any photo is in
    colour; a photo not decoded (its inputs hold only its header) is read for its format alone."""
    formats = [_pixel_format(p) for p in photos]
    dtypes = {d for d, _ in formats}
    if len(dtypes) > 1:
        raise ImageError(
            "the photos of a mosaic must have the same bit depth: "
            + ", ".join(f"{n} is {d}" for n, (d, _) in zip(names, formats))
            + "; convert them to one depth first"
        )
    channels = 3 if any(c == 3 for _, c in formats) else 1
    return dtypes.pop(), channels
