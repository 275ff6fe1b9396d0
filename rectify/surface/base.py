"""The protocol every surface kind implements.

A surface maps facade coordinates (X, Y metres; X right as seen from outside, Y up) to
undistorted photo pixels (u right, v down, centre of the top-left pixel = (0, 0)) and
back. Every method is vectorised over (N, 2) float64 arrays; nothing assumes a 3 x 3
matrix, so a kind whose mapping is not projective (a cylinder, stacked planes) fits the
same callers.

The mappings are *unmasked*: a point the photo cannot see (behind the camera, beyond
the horizon) still gets numbers, possibly on the wrong side; :meth:`Surface.sees` says
which pixels are valid.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Surface(Protocol):
    """Facade metres <-> undistorted photo pixels (see the module docstring for the frames)."""

    #: short name of the kind ("plane", ...), for messages and reports
    kind: str

    def to_photo(self, XY) -> np.ndarray:
        """(N, 2) undistorted photo pixels of (N, 2) facade metres (unmasked)."""
        ...

    def to_facade(self, uv) -> np.ndarray:
        """(N, 2) facade metres of (N, 2) undistorted photo pixels (unmasked)."""
        ...

    def sees(self, uv) -> np.ndarray:
        """(N,) bool: the undistorted pixel looks at the surface from its front (the side of
        the control points), so :meth:`to_facade` of it is a point the photo shows."""
        ...

    def visible(self, XY) -> np.ndarray:
        """(N,) bool: the photo shows the surface at (N, 2) facade metres (in front of the
        camera, facing it, not hidden by a nearer part of the surface)."""
        ...

    def jacobian(self, XY) -> np.ndarray:
        """(N, 2, 2) d(u, v)/d(X, Y), undistorted pixels per metre, at (N, 2) facade metres."""
        ...

    def to_photo_and_jacobian(self, XY) -> tuple[np.ndarray, np.ndarray]:
        """(:meth:`to_photo`, :meth:`jacobian`) of (N, 2) metres in one pass."""
        ...

    def footprint(self, border_uv) -> np.ndarray:
        """Facade points (M, 2) metres outlining what the photo sees.

        border_uv : (N, 2) undistorted pixels along the photo border, in order around it
            (a closed loop; NaN rows for border pixels that have no undistorted position).
        The border points in front are mapped; where the border crosses the horizon the
        seen region is unbounded, and a point just in front of the horizon is added on
        each such step. M = 0 when no border point is in front.
        """
        ...

    def view_cosine(self, K, XY) -> np.ndarray:
        """(N,) |cos| of the angle between the view ray and the surface normal at (N, 2)
        facade metres, for the (3, 3) camera matrix K of undistorted pixels."""
        ...
