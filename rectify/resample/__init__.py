"""One resampling from the photo to the output grid: output pixel -> facade -> surface -> lens -> photo.

- :mod:`rectify.resample.resampler` -- the tiled resampler, interpolation and antialiasing rules;
- :mod:`rectify.resample.source_maps` -- the source-pixel maps, exact or interpolated on a node grid.
"""
