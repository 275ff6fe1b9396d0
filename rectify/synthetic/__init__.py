"""Synthetic facades, cameras and photos with exact ground truth.

Everything the test suite, the benchmark and the shipped sample need to know *the
answer*: a facade texture with surveyor targets at known metres, a posed pinhole +
Brown camera that photographs it, the exact homography, the exact ground sample
distance, and control-point files. Import from here; the parts are

- :mod:`rectify.synthetic.texture` -- the facade as an image in metres
  (:class:`FacadeTexture`, :func:`facade_texture`, :func:`default_target_layout`,
  :func:`window_grid`) and the sub-pixel target finder :func:`find_targets`;
- :mod:`rectify.synthetic.shot` -- cameras (:func:`make_camera`, :data:`DISTORTIONS`),
  the posed :class:`SyntheticShot` and its render (:func:`undistort_grid`,
  :func:`distortion_jacobian`), :func:`gsd_truth`, control-point
  rows and files (:func:`make_points`, :func:`write_points_csv`) and the scene builders
  :func:`oblique_scene`, :func:`frontal_scene`;
- :mod:`rectify.synthetic.targets` -- coded markers and circular targets painted on a texture;
- :mod:`rectify.synthetic.glazing` -- ring targets on masonry, dark and reflective glass and
  window frames, with lamps and dark discs beside them, photographed with blur, noise and
  JPEG (:func:`~rectify.synthetic.glazing.glazed_scene`).
"""

from __future__ import annotations

from rectify.synthetic.shot import (
    DISTORTIONS,
    GROUND_BGR,
    SKY_BGR,
    SyntheticShot,
    distortion_jacobian,
    frontal_scene,
    gsd_truth,
    make_camera,
    make_points,
    oblique_scene,
    points_csv_text,
    undistort_grid,
    write_points_csv,
)
from rectify.synthetic.texture import (
    GRAIN,
    TARGET_BLACK,
    TARGET_WHITE,
    FacadeTexture,
    default_target_layout,
    facade_texture,
    find_targets,
    window_grid,
)

__all__ = [
    "FacadeTexture",
    "facade_texture",
    "default_target_layout",
    "find_targets",
    "make_camera",
    "DISTORTIONS",
    "SyntheticShot",
    "gsd_truth",
    "distortion_jacobian",
    "undistort_grid",
    "window_grid",
    "make_points",
    "points_csv_text",
    "write_points_csv",
    "oblique_scene",
    "frontal_scene",
    "TARGET_BLACK",
    "TARGET_WHITE",
    "GRAIN",
    "SKY_BGR",
    "GROUND_BGR",
]
