"""Which points the drawn outputs (HTML report, DXF, PDF sheet) draw and tabulate one by one.

A photo block or a dense target field has tens of thousands of points; one SVG element, DXF
entity or table row per point makes outputs of a hundred megabytes that no one reads. Up to
:data:`POINT_CAP` points every point is drawn. Above it the drawn outputs show the
:data:`POINT_CAP` largest residuals plus every flagged outlier and dropped point, say so in a
sentence (:func:`cap_note`, which also counts the points beyond the tolerance), and summarise
the rest (statistics, a density picture). The JSON report and the CSV keep every point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: The most points drawn and tabulated one by one, beyond the flagged ones (see the module).
POINT_CAP = 500


@dataclass(frozen=True)
class ShownPoints:
    """The points to draw, in their original order; how many there are in all, how many of
    all are beyond the tolerance, and the cap."""

    points: list
    total: int
    cap: int
    failing: int = 0

    @property
    def capped(self) -> bool:
        """Whether some points are left out."""
        return len(self.points) < self.total


def _size(p) -> float:
    r = getattr(p, "residual_m", None)
    return float(r) if isinstance(r, (int, float)) and math.isfinite(r) else -math.inf


def _flagged(p) -> bool:
    return bool(getattr(p, "outlier", False)) or p.role == "dropped"


def shown_points(points, cap: int | None = None) -> ShownPoints:
    """The points of ``points`` (records with ``residual_m``, ``outlier``, ``verdict``, ``role``)
    to draw: all of them up to ``cap`` (default :data:`POINT_CAP`); above it the ``cap``
    largest |v| and every outlier and dropped point, in input order. Points beyond the
    tolerance are not all added (a dense block at a strict tolerance has thousands): the
    largest of them are among the ``cap``, and the note counts them all."""
    points = list(points)
    cap = POINT_CAP if cap is None else cap
    if len(points) <= cap:
        return ShownPoints(points, len(points), cap)
    order = sorted(range(len(points)), key=lambda i: _size(points[i]), reverse=True)
    keep = set(order[:cap]) | {i for i, p in enumerate(points) if _flagged(p)}
    failing = sum(1 for p in points if getattr(p, "verdict", None) == "fail")
    return ShownPoints([p for i, p in enumerate(points) if i in keep], len(points), cap, failing)


def density_cells(xy: np.ndarray, values: np.ndarray, extent, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Points per cell and the median of ``values`` per cell, on a grid of ``cols`` cells across
    ``extent`` (x0, y0, x1, y1) and as many rows as keep the cells square.

    xy : (N, 2) positions in the extent's units; values : (N,) (e.g. |v| in mm); rows and
    points outside the extent or not finite are left out.
    returns (count, median), each (rows, cols) float, row 0 at y0, NaN where a cell has no point.
    """
    x0, y0, x1, y1 = (float(v) for v in extent)
    rows = max(1, round(cols * (y1 - y0) / (x1 - x0)))
    xy, values = np.asarray(xy, float).reshape(-1, 2), np.asarray(values, float).reshape(-1)
    ok = np.isfinite(xy).all(axis=1) & np.isfinite(values)
    ok &= (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
    ci = np.clip(((xy[ok, 0] - x0) / (x1 - x0) * cols).astype(int), 0, cols - 1)
    ri = np.clip(((xy[ok, 1] - y0) / (y1 - y0) * rows).astype(int), 0, rows - 1)
    cell, vals = ri * cols + ci, values[ok]
    count = np.bincount(cell, minlength=rows * cols).astype(float)
    median = np.full(rows * cols, np.nan)
    order = np.argsort(cell, kind="stable")
    starts = np.searchsorted(cell[order], np.arange(rows * cols + 1))
    for j in np.flatnonzero(count):
        median[j] = float(np.median(vals[order[starts[j] : starts[j + 1]]]))
    count[count == 0] = np.nan
    return count.reshape(rows, cols), median.reshape(rows, cols)


def _count(n: int) -> str:
    """An integer with thin spaces between thousands ("100 000")."""
    return f"{n:,}".replace(",", " ")


def cap_note(shown: ShownPoints) -> str:
    """The sentence stating the cap, e.g. "Showing 503 of 100 000 points: the 500 largest
    residuals and every outlier and dropped point (8 623 points are beyond the tolerance);
    every point is in the JSON report and the CSV." Empty when nothing is left out."""
    if not shown.capped:
        return ""
    beyond = f" ({_count(shown.failing)} point{'s are' if shown.failing != 1 else ' is'} beyond the tolerance)"
    return (
        f"Showing {_count(len(shown.points))} of {_count(shown.total)} points: the {_count(shown.cap)} largest "
        f"residuals and every outlier and dropped point{beyond if shown.failing else ''}; every point is in the "
        "JSON report and the CSV."
    )
