"""One root exception for every failure a user can cause.

Each subclass also inherits the builtin a caller would expect (``ValueError`` for bad
content, ``OSError`` for unreadable files), as rasterio does. Messages are written for
the person at the keyboard: they name the file, the line or point, and what to do.
The CLI prints ``str(error)`` as one line and exits 2; the app shows it.
"""

from __future__ import annotations


class RectifyError(Exception):
    """Root of all user-facing errors of rectify."""


class InputFileError(RectifyError, OSError):
    """An input file is missing, unreadable or of an unknown format."""


class CameraError(RectifyError, ValueError):
    """A calibration is malformed, unsupported, or does not fit the photo."""


class PointsError(RectifyError, ValueError):
    """Control points are malformed (missing column, NaN, duplicate id, outside the image...)."""


class DegenerateError(RectifyError, ValueError):
    """The point configuration cannot determine a projective transform."""


class ElementsError(RectifyError, ValueError):
    """Facade elements (CAD/GIS polygons) are malformed: missing id or layer, duplicate id,
    bad geometry..."""


class ImageError(RectifyError, ValueError):
    """A photo cannot be decoded, is too large, or its size does not match."""


class SettingsError(RectifyError, ValueError):
    """An option value is invalid (scale, tolerance, extent, GSD...)."""


class OutputError(RectifyError, OSError):
    """An output cannot be written."""
