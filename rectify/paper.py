"""Paper sizes for drawing sheets: ISO 216 names or a size in millimetres, and orientation.

Below the settings (:mod:`rectify.settings` checks a paper when it is given) and the sheet
writer (:mod:`rectify.writers.sheet`) alike.
"""

from __future__ import annotations

import enum
import re

from rectify.errors import SettingsError

#: ISO 216 A series, (short side, long side) in mm.
PAPER_SIZES_MM = {
    "A0": (841.0, 1189.0),
    "A1": (594.0, 841.0),
    "A2": (420.0, 594.0),
    "A3": (297.0, 420.0),
    "A4": (210.0, 297.0),
}


class PaperOrientation(enum.StrEnum):
    """How a sheet is turned: "auto" (the one needing fewer sheets), "landscape" or "portrait"."""

    AUTO = "auto"
    LANDSCAPE = "landscape"
    PORTRAIT = "portrait"


ORIENTATIONS = tuple(m.value for m in PaperOrientation)
_SIZE_RE = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*[x×]\s*(\d+(?:\.\d+)?)\s*(mm)?\s*$", re.IGNORECASE)


def parse_paper(text) -> tuple[float, float]:
    """Paper size (width, height) mm from "A0".."A4" (portrait, short side first) or "WxH[mm]".

    The orientation is applied later (:func:`oriented`). Raises SettingsError otherwise.
    """
    key = str(text).strip().upper()
    if key in PAPER_SIZES_MM:
        return PAPER_SIZES_MM[key]
    m = _SIZE_RE.match(str(text))
    if not m:
        raise SettingsError(f"paper {text!r}: give A0, A1, A2, A3, A4 or a size in mm such as 500x350mm")
    w, h = float(m.group(1)), float(m.group(2))
    if not (100.0 <= min(w, h) and max(w, h) <= 5000.0):
        raise SettingsError(f"paper {text!r}: each side must be between 100 and 5000 mm")
    return w, h


def oriented(size: tuple[float, float], orientation: str) -> tuple[float, float]:
    """(width, height) mm of the paper turned to "landscape" (wide) or "portrait" (tall)."""
    a, b = sorted(size)
    if orientation == "landscape":
        return b, a
    if orientation == "portrait":
        return a, b
    raise SettingsError(f"orientation {orientation!r}: use one of {', '.join(ORIENTATIONS)}")
