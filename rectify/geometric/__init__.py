"""Rectification without surveyed coordinates: from facade lines, or from measured distances.

Import from here; the parts are

- :mod:`rectify.geometric.inputs` -- the inputs (:class:`FacadeLine`, :class:`KnownDistance`,
  :class:`KnownRectangle`, :class:`MeasuredDistance`) and the ``--distance`` / ``--rectangle``
  parsers (marked pixels and lines from the displayed to the raw frame: :mod:`rectify.formats.photo`);
- :mod:`rectify.geometric.lines` -- vanishing points -> homography
  (:func:`solve_from_lines`, :func:`solution_from_lines`);
- :mod:`rectify.geometric.distances` -- trilateration and adjustment of distances
  (:func:`solve_from_distances`, :func:`solution_from_distances`, :func:`propagated_covariance`);
- :func:`geometric_report` (from :mod:`rectify.report`): the report with the section of either.

Their files: :mod:`rectify.formats.lines_csv` (lines and distances CSV).
"""

from __future__ import annotations

from rectify.geometric.distances import (
    DEFAULT_DISTANCE_SIGMA_M,
    DistanceSolution,
    propagated_covariance,
    solution_from_distances,
    solve_from_distances,
)
from rectify.geometric.inputs import (
    FacadeLine,
    KnownDistance,
    KnownRectangle,
    MeasuredDistance,
    parse_known_distance,
    parse_rectangle,
)
from rectify.geometric.lines import (
    DEFAULT_SIGMA_PX,
    MC_SAMPLES,
    MIN_LINE_PX,
    LineRectification,
    solution_from_lines,
    solve_from_lines,
)
from rectify.report import geometric_report

__all__ = [
    "FacadeLine",
    "KnownDistance",
    "KnownRectangle",
    "MeasuredDistance",
    "parse_known_distance",
    "parse_rectangle",
    "LineRectification",
    "solve_from_lines",
    "solution_from_lines",
    "DistanceSolution",
    "solve_from_distances",
    "solution_from_distances",
    "propagated_covariance",
    "geometric_report",
    "DEFAULT_SIGMA_PX",
    "DEFAULT_DISTANCE_SIGMA_M",
    "MC_SAMPLES",
    "MIN_LINE_PX",
]
