"""Photo blocks: overlapping photos of one facade adjusted together with a few control points.

- :mod:`rectify.block.photos` -- :class:`BlockPhoto`, one photo with its camera and its points;
- :mod:`rectify.block.ties` -- SIFT features, ratio-tested cross-checked matches, the MAGSAC
  pair model, bucketing, tracks by union-find, the full-resolution refinement;
- :mod:`rectify.block.overlap` -- the first estimate from the pair models and the control,
  which pairs overlap, the rejection of pairs shifted by a repeated facade element;
- :mod:`rectify.block.adjust` -- the one sparse weighted least-squares adjustment of the block
  and its statistics (sigma0, redundancy, data snooping, check points);
- :mod:`rectify.block.locate` -- points located by the adjusted photos (check points, rejected ties);
- :mod:`rectify.block.solve` -- :func:`solve_block`, the steps in order;
- :mod:`rectify.block.report` -- the ``block`` and ``tie_points`` report sections;
- :mod:`rectify.block.picture` -- the block picture: the sigma map, footprints, ties, control and check points.
"""

from __future__ import annotations
