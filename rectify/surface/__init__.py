"""Surfaces: the mapping between facade coordinates and undistorted photo pixels.

One protocol (:class:`~rectify.surface.base.Surface`) over several kinds, the way one
transformer interface serves several kinds of georeferencing in rasterio:

- :class:`~rectify.surface.plane.PlaneSurface` — one facade plane, the fitted
  8-parameter projective transform (:class:`rectify.homography.ProjectiveTransform`);
- :class:`~rectify.surface.stepped.SteppedSurface` — a wall with parts at depths in front of
  it (or set back), each by its own plane mapping, the wall behind a part hidden;
- :class:`~rectify.surface.cylinder.CylinderSurface`, :class:`~rectify.surface.cone.ConeSurface`
  — a developed cylinder or cone seen by a posed camera.

Conventions (every kind): facade X, Y in metres, X right as seen from outside, Y up;
undistorted photo pixels u right, v down, the centre of the top-left pixel at (0, 0)
(lens distortion is the camera's business, not the surface's).
"""

from rectify.surface.base import Surface
from rectify.surface.plane import PlaneSurface

__all__ = ["Surface", "PlaneSurface"]
