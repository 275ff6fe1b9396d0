"""One resampling from the photo to the output grid: output pixel -> facade -> surface -> lens -> photo.

- :mod:`rectify.resample.resampler` -- the tiled resampler;
- :mod:`rectify.resample.sampling` -- the interpolation, antialiasing and reduced-decode rules;
- :mod:`rectify.resample.source_maps` -- the source-pixel maps, exact or interpolated on a node grid;
- :mod:`rectify.resample.masks` -- the nodata masks of the maps (in front, inside the fold, on the photo).
"""
