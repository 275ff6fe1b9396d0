"""True facade orthophotos from a 3D mesh (+ a photo) or a coloured point cloud.

A photo-plane (``rectify image``) is exact only on the facade plane. Where the facade has
relief (balconies, cornices, deep reveals) a true orthophoto projects every visible
surface point orthogonally onto the plane instead:

- :mod:`rectify.ortho.frame` -- the facade frame from three points or a plane fit;
- :mod:`rectify.ortho.control` -- the named 3D points of a ``--plane`` (the points file and the
  mesh and cloud readers are :mod:`rectify.formats.points3d`, :mod:`~rectify.formats.mesh`,
  :mod:`~rectify.formats.cloud`);
- :mod:`rectify.ortho.raster` -- the numpy z-buffer rasteriser and the point splat;
- :mod:`rectify.ortho.mesh` -- mesh seen orthogonally, coloured from a resected photo with
  a visibility test (what the camera could not see is nodata);
- :mod:`rectify.ortho.cloud` -- orthographic splat of a coloured cloud, bounded hole
  filling and a density map.

The library action behind ``rectify ortho`` and its outputs is :mod:`rectify.actions.ortho`.
Import the module you need; nothing is re-exported here.
"""
