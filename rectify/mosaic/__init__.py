"""Mosaics: several photos of one facade resampled once onto a common grid.

- :mod:`rectify.mosaic.compose` -- :func:`rectify_mosaic`: solve each photo, choose per pixel
  the photo that locates the facade best, feather the seams, write the products;
- :mod:`rectify.mosaic.parts` -- the photos as parts: names, common pixel format, each one's solve;
- :mod:`rectify.mosaic.scoring` -- per photo a score map, per output pixel the best-scored photo;
- :mod:`rectify.mosaic.blending` -- feather or multi-band blending of the resampled photos;
- :mod:`rectify.mosaic.reporting` -- the mosaic's report, the shared points' agreement;
- :mod:`rectify.mosaic.quality` -- each photo's predicted precision over the grid and the
  exposure gains fitted on the overlaps;
- :mod:`rectify.mosaic.pictures` -- the contribution map and its report section.
"""

from __future__ import annotations

from rectify.mosaic.compose import rectify_mosaic
from rectify.mosaic.reporting import shared_points

__all__ = ["rectify_mosaic", "shared_points"]
