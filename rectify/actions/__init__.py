"""Library actions behind the CLI and the app: each subcommand calls one of these; they hold
the order of the pipeline (load -> camera -> estimate -> quality -> resample -> write) and
nothing else.

- :mod:`rectify.actions.inputs` -- what is read from disk for one photo (:class:`~rectify.actions.inputs.PhotoInputs`)
  and the lines, marks and distances of a geometric rectification as data
  (:class:`~rectify.actions.inputs.GeometricInputs`);
- :mod:`rectify.actions.solve` -- the solve of one photo from control points, or from lines or
  measured distances (the one geometric solve of the CLI and the app);
- :mod:`rectify.actions.image` -- ``rectify image``: output grid, resampling and the products of
  one photo;
- :mod:`rectify.actions.dxf` -- ``rectify dxf``: the DXF from a written report, elements from a DXF;
- :mod:`rectify.actions.ortho` -- ``rectify ortho``: a true orthophoto from a mesh or a cloud.

Import the module you need; nothing is re-exported here.
"""
