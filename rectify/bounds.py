"""What a number read from a file may be: the bounds every reader applies, named in messages.

A facade survey has no use for 1e200 m or a distortion term of 1.8e308, and such numbers
do not fail where they are read but far downstream (overflowing squares, infinite
Jacobians, "the same position" for points 8e200 m apart). So every reader checks each
number against the bound of its kind as it parses it, and the message names the bound.

=====================  ===========  ================================================================
kind                   bound        why this bound
=====================  ===========  ================================================================
site coordinate (m)    |E| ≤ 1e8    E, N, H: site grids with a zone prefix reach 3.3e7 m (ETRS89/UTM
                                    "32" eastings), northings 1e7 m; 1e8 m is 2.5 Earth circumferences
                                    and float64 still resolves 1e-8 m there
facade coordinate (m)  |X| ≤ 1e7    X, Y in a facade's own local system (elements, distances too):
                                    room for any UTM easting/northing pair typed as X, Y
pixel position (px)    |u| ≤ 1e7    ten times the largest image side (below); a point outside
                                    the photo is refused later, naming it
image size (px)        1 .. 1e6     stitched panoramas stay below 1e6 px a side
focal length (px)      ≤ 1e7        an 800 mm lens on 0.1 µm pixels; real cameras stay below 1e6
distortion term        |k| ≤ 1e3    OpenCV fisheye-like fits reach tens; beyond 1e3 r⁸ terms at
                                    the frame corner overflow nothing but mean nothing either
=====================  ===========  ================================================================

Integers are also limited in *length*: Python refuses to convert a literal of more than
4,300 digits (``ValueError: Exceeds the limit``). :func:`json_int` is the JSON parser's
``parse_int`` hook that refuses long literals before any conversion.
"""

from __future__ import annotations

import math
from numbers import Real

from rectify.errors import RectifyError

MAX_SITE_M = 1e8
MAX_FACADE_M = 1e7
MAX_PIXEL = 1e7
MAX_IMAGE_SIDE_PX = 1_000_000
MAX_FOCAL_PX = 1e7
MAX_DISTORTION = 1e3
#: Longest integer literal converted: far more than any bound above needs.
MAX_INT_DIGITS = 40


class NumberOutOfBounds(ValueError):
    """A number outside its bound; readers catch it and re-raise their own error naming the file."""


def bound_text(limit: float, unit: str = "") -> str:
    """'1e+08 m' for messages."""
    return f"{limit:g}{' ' + unit if unit else ''}"


def check_bounded(
    value, limit: float, what: str, error: type[RectifyError], *, unit: str = "", positive: bool = False
) -> float:
    """``float(value)`` if it is a finite real with |value| ≤ limit (and > 0 when ``positive``).

    what : the file, line and column or key, for the message ("pts.csv, line 4: column X")
    error : the RectifyError subclass raised otherwise, with the bound in its message
    """
    if isinstance(value, bool) or not isinstance(value, Real):
        raise error(f"{what} must be a number, got {value!r}")
    try:
        f = float(value)
    except OverflowError:  # an int too large for a float
        f = math.inf
    if not math.isfinite(f):
        raise error(f"{what} is {_short(value)}, not a finite number; fix the file")
    if abs(f) > limit:
        raise error(
            f"{what} is {_short(value)}, beyond the bound of ±{bound_text(limit, unit)} for this "
            "kind of number; fix the file (a wrong unit or a corrupted value?)"
        )
    if positive and not f > 0:
        raise error(f"{what} must be positive, got {_short(value)}")
    return f


def _short(value) -> str:
    if isinstance(value, int) and value.bit_length() > 600:  # str() of a huge int is slow or refused
        return f"an integer of about {int(value.bit_length() * 0.30103)} digits"
    s = repr(value)
    return s if len(s) <= 40 else s[:37] + "..."


def json_int(text: str):
    """The JSON parser's ``parse_int`` hook: an int, or NumberOutOfBounds for a literal of
    more than :data:`MAX_INT_DIGITS` digits (before Python's 4,300-digit conversion limit)."""
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise NumberOutOfBounds(f"an integer of {len(text.lstrip('-'))} digits (more than {MAX_INT_DIGITS})")
    return int(text)
