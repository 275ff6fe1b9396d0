"""Monitoring: a later photo registered to an earlier photo-plane, and what changed.

- :mod:`rectify.register.plan` -- the earlier photo-plane (its report, grid and raster);
- :mod:`rectify.register.fit` -- the least-squares projective transform from the new
  photo's undistorted pixels to the plan's facade frame, fitted to tie points, with the
  statistics of a control-point solve (sigma0, residuals, data snooping, a predicted
  sigma map, check points);
- :mod:`rectify.register.matching` -- the tie points between the new photo and the plan's
  raster (the block's SIFT matcher, :mod:`rectify.block.ties`);
- :mod:`rectify.register.change` -- change detection on the common grid: radiometric
  normalisation on the stable area, a difference robust to small misregistration, a
  threshold from the data, change polygons;
- :mod:`rectify.register.report` -- the ``registration`` and ``change`` report sections.
"""
