"""The sampling rules of one rectification: interpolation kernels, antialiasing and reduced decodes.

Interpolation: one of :data:`INTERPOLATIONS` (OpenCV's remap kernels), default
:data:`DEFAULT_INTERPOLATION`.

Antialiasing: when an output pixel covers more than ANTIALIAS_THRESHOLD photo pixels
everywhere, the photo is first reduced by that factor with INTER_AREA (box average)
(:func:`choose_level`) and the maps address the reduced level.

Reduced decodes: a JPEG can be decoded at 1/2, 1/4 or 1/8 by libjpeg's DCT scaling
(:data:`REDUCED_COLOR`, :data:`REDUCED_GRAYSCALE`); the reduced image of a photo of
(w, h) pixels is ceil(w / s) x ceil(h / s) pixels (:func:`check_decoded`).
"""

from __future__ import annotations

import math

import cv2

from rectify.errors import ImageError, SettingsError

#: Interpolation name -> OpenCV remap flag.
INTERPOLATIONS = {
    "nearest": cv2.INTER_NEAREST,
    "linear": cv2.INTER_LINEAR,
    "cubic": cv2.INTER_CUBIC,
    "lanczos": cv2.INTER_LANCZOS4,
}

#: Default interpolation, chosen by measurement (bench/bench_interpolation.py, table in
#: bench/README.md): synthetic facades photographed through a distorted camera, output GSD
#: 0.4x-1.3x the photo's, compared with the exact box-averaged texture. Cubic beats linear
#: in all six cases (NCC +0.002..0.007, RMSE -11..-24 %; oblique 35 deg at 0.8x: NCC
#: 0.9897 vs 0.9844, RMSE 8.07 vs 10.10 grey levels) and the two-pass pipeline by more
#: (0.9751, 12.73). Lanczos adds at most +0.002 NCC (0.9909 there) for 4-9x the remap time
#: of linear where cubic costs 2x (one 40 MP remap, quiet machine: linear 0.11-0.21 s,
#: cubic 0.24-0.5 s, lanczos 1.1 s). Target centres: within 0.017-0.11 output px for
#: linear, cubic and lanczos alike (nearest 0.15-0.47 px).
DEFAULT_INTERPOLATION = "cubic"

#: "auto" antialiasing reduces the photo when every output pixel covers more than this
#: many photo pixels (linear scale, sqrt of the area ratio).
ANTIALIAS_THRESHOLD = 1.5

#: "auto" antialiasing on a reduced JPEG decode (1/s): when the level it needs is at most
#: this factor above s, the decoded image is used as it is.
DECODED_CLOSE_ENOUGH = 1.1

#: Reduced JPEG decodes (libjpeg DCT scaling) by factor, colour and grey.
REDUCED_COLOR = {2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4, 8: cv2.IMREAD_REDUCED_COLOR_8}
REDUCED_GRAYSCALE = {
    2: cv2.IMREAD_REDUCED_GRAYSCALE_2,
    4: cv2.IMREAD_REDUCED_GRAYSCALE_4,
    8: cv2.IMREAD_REDUCED_GRAYSCALE_8,
}


def check_decoded(scale, photo_size, decoded_wh) -> int:
    """The decode scale (1, 2, 4 or 8) of an image of ``decoded_wh`` (w, h) pixels decoded from a
    photo of ``photo_size`` (w, h) raw pixels at 1/``scale``: ceil(w / s) x ceil(h / s) pixels."""
    if scale not in (1, 2, 4, 8):
        raise SettingsError(f"decoded_scale {scale!r}: must be 1, 2, 4 or 8")
    if scale == 1:
        return 1
    if photo_size is None:
        raise SettingsError("a photo decoded at a reduced scale needs photo_size, the raw (width, height)")
    w, h = (int(v) for v in photo_size)
    if tuple(decoded_wh) != (-(-w // scale), -(-h // scale)):
        raise ImageError(
            f"a {w}x{h} photo decoded at 1/{scale} is {-(-w // scale)}x{-(-h // scale)} pixels, "
            f"not {decoded_wh[0]}x{decoded_wh[1]}"
        )
    return scale


def choose_level(antialias, footprint) -> float:
    """The antialias reduction factor (photo pixels per output pixel, >= 1; 1: none).

    antialias : "auto" | "off" | False | True | float — "auto" reduces when every output pixel
        covers more than ANTIALIAS_THRESHOLD photo pixels; True ("on") when more than 1; a
        float >= 1 is an explicit factor.
    footprint : callable() -> (M,) photo pixels covered by one output pixel at sample output
        pixels (:meth:`rectify.resample.resampler.Resampler.footprint`); called only for
        "auto" and True.
    """
    if antialias in (False, None, "off", "none", 0):
        return 1.0
    if isinstance(antialias, (int, float)) and not isinstance(antialias, bool):
        if not (math.isfinite(antialias) and antialias >= 1.0):
            raise SettingsError(
                f"antialias factor {antialias!r}: must be a number >= 1 (photo pixels per output pixel)"
            )
        return float(antialias)
    if antialias not in ("auto", True, "on"):
        raise SettingsError(f"antialias {antialias!r}: use 'auto', 'off' or a reduction factor >= 1")
    fp = footprint()
    if fp.size == 0:
        return 1.0
    smallest = float(fp.min())  # reduce no part of the facade below its output resolution
    threshold = 1.0 if antialias is True or antialias == "on" else ANTIALIAS_THRESHOLD
    return smallest if smallest > threshold else 1.0
