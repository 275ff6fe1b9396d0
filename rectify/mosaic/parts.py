"""The photos of a mosaic as parts: their names, their common pixel format and each one's own solve.

A :class:`MosaicPart` carries one photo through :func:`rectify.mosaic.compose.rectify_mosaic`:
its inputs and solution first, then its coarse score maps (:func:`rectify.mosaic.scoring.score_inputs`),
its exposure gain and what its resampling reports (:func:`rectify.mosaic.blending.blend_parts`).
"""

from __future__ import annotations

import dataclasses
import os
from typing import cast

import numpy as np

from rectify.actions.inputs import PhotoInputs
from rectify.errors import ImageError, RectifyError, SettingsError
from rectify.formats.photo import Photo
from rectify.solution import solve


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

    @property
    def image(self) -> np.ndarray:
        """The decoded photo (H, W) or (H, W, 3); :func:`~rectify.mosaic.compose.rectify_mosaic` refuses a
        photo without one (load_inputs reads a Photo)."""
        return cast(Photo, self.inputs.photo).image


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


def common_format(photos, names) -> tuple[np.dtype, int]:
    """(dtype, channels) of the mosaic: the photos' one bit depth, 3 channels if any photo is in colour."""
    dtypes = {np.dtype(p.photo.image.dtype) for p in photos}
    if len(dtypes) > 1:
        raise ImageError(
            "the photos of a mosaic must have the same bit depth: "
            + ", ".join(f"{n} is {p.photo.image.dtype}" for n, p in zip(names, photos))
            + "; convert them to one depth first"
        )
    channels = 3 if any(p.photo.image.ndim == 3 for p in photos) else 1
    return dtypes.pop(), channels
