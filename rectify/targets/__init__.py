"""Automatic measurement of survey targets on a photo.

- :mod:`rectify.targets.coded` -- ArUco / AprilTag markers, found and identified with no seed;
- :mod:`rectify.targets.quadrant` -- quadrant (checker) targets: saddle point and precision;
- :mod:`rectify.targets.circle` -- circular targets: ellipse fit, perspective-corrected centre;
- :mod:`rectify.targets.predict` -- the prediction of a target's pixel and its sigma from a fit;
- :mod:`rectify.targets.measure` -- the whole loop: seeds or markers -> predict -> search ->
  refine -> re-fit, until no new target is found; one :class:`TargetRecord` per target;
- :mod:`rectify.targets.coords` -- how marker ids join the coordinate list (the list and the
  seeds are read by :mod:`rectify.formats.target_coords`);
- :mod:`rectify.targets.preview` -- the preview picture.

Pixels: raw photo frame, u right, v down, the centre of the top-left pixel is (0, 0).
"""
