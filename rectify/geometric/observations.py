"""The real observations of a line rectification and their residuals, for the report.

A line rectification (:mod:`rectify.geometric.lines`) maps its marks through virtual control
points whose residuals are zero by construction; what was observed is the lines (each should
come out horizontal or vertical) and the scale (known distances, or a rectangle's corners).
Each observation is a dict ``{"kind": "line" | "distance" | "corner", "id", "residual",
"unit": "m", ...}``: the residual in facade metres, so that lines, distances and corners read
on one scale.
"""

from __future__ import annotations

import numpy as np


def line_observations(lines: list, is_h: np.ndarray, XY: np.ndarray) -> list[dict]:
    """One observation per line: how far the rectified line is from horizontal ("h") or
    vertical ("v").

    lines : the FacadeLine list (Nl); is_h : (Nl,) bool; XY : (2 Nl, 2) facade metres of the
    lines' first end points, then their second end points (as the marks are ordered).
    residual : the offset across the line between its two ends, metres (Y of the right end
    minus Y of the left end for "h", X of the upper minus X of the lower end for "v");
    angle_deg : the rectified line's angle from its direction, degrees (same sign);
    length_m : its rectified length.
    """
    nl = len(lines)
    out = []
    for i, ln in enumerate(lines):
        d = XY[nl + i] - XY[i]
        along, across = (d[0], d[1]) if is_h[i] else (d[1], d[0])
        if along < 0:  # read left to right (h) or bottom to top (v)
            along, across = -along, -across
        out.append(
            {
                "kind": "line",
                "id": ln.id,
                "direction": ln.direction,
                "residual": float(across),
                "unit": "m",
                "angle_deg": float(np.degrees(np.arctan2(across, along))),
                "length_m": float(np.hypot(along, across)),
            }
        )
    return out


def scale_observations(kind: str, scale, ids: list[str], pairs: list, residuals_m) -> list[dict]:
    """The scale's observations: per known distance (kind "distance") its rectified minus its
    measured length; per rectangle corner (kind "rectangle") its distance from the corner of
    the fitted rectangle.

    scale : the KnownDistance list or the KnownRectangle; ids : the scale points' ids;
    pairs : per distance the indices into ``ids`` of its two points; residuals_m : (K,) metres.
    """
    res = np.asarray(residuals_m, float)
    if kind == "distance":
        return [
            {
                "kind": "distance",
                "id": f"{ids[i]}-{ids[j]}",
                "residual": float(r),
                "unit": "m",
                "measured_m": float(d.distance_m),
                "rectified_m": float(d.distance_m + r),
            }
            for (i, j), d, r in zip(pairs, scale, res)
        ]
    return [{"kind": "corner", "id": pid, "residual": float(r), "unit": "m"} for pid, r in zip(ids, res)]


def redundancy(n_h: int, n_v: int, kind: str, n_scale: int, calibrated: bool) -> dict:
    """The redundancy of a line rectification: observations minus unknowns.

    lines : each family's vanishing point takes 2 of its lines, ``n_h + n_v - 4``;
    scale : known distances fix 1 scale (calibrated) or 2 (an aspect ratio, uncalibrated),
    a rectangle's 4 corners (8 coordinates) fix a scale and a shift (3, calibrated) or two
    scales and a shift (4). Returns {"total", "lines", "scale"} (integers).
    """
    lines = n_h + n_v - 4
    if kind == "distance":
        scale = n_scale - (1 if calibrated else 2)
    else:
        scale = 2 * n_scale - (3 if calibrated else 4)
    return {"total": int(lines + scale), "lines": int(lines), "scale": int(scale)}
