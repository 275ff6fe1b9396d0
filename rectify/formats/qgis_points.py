"""QGIS georeferencer ``.points`` files: control points of a photo without georeferencing.

Recognised by its header, whatever the extension (:func:`rectify.formats.read_points`): an
optional ``#CRS: ...`` line, then ``mapX,mapY,sourceX,sourceY,enable[,dX,dY,residual]``
(older files say pixelX, pixelY). For an image without georeferencing QGIS puts the
origin at the top-left *corner* and counts rows negative, so
``sourceX = u + 0.5, sourceY = -(v + 0.5)`` with (u, v) our pixels (centre of the top-left
pixel = (0, 0)). mapX, mapY are X, Y; ``enable = 0`` is role "off"; QGIS has no ids, so
points are named p1, p2, ... in file order.
"""

from __future__ import annotations

import os

from rectify.atomic import write_text_atomic
from rectify.errors import PointsError
from rectify.formats.points_csv import PointsTable
from rectify.formats.text import excerpt
from rectify.points import MIN_CONTROL, ControlPoint, PointSet, require_control

QGIS_HEADER = "mapX,mapY,sourceX,sourceY,enable,dX,dY,residual"


def is_qgis_table(t: PointsTable) -> bool:
    """Whether the header names QGIS's columns (mapX, mapY and sourceX, sourceY or pixelX, pixelY)."""
    cols = set(t.columns)
    return {"mapx", "mapy"} <= cols and ({"sourcex", "sourcey"} <= cols or {"pixelx", "pixely"} <= cols)


def qgis_points_from_table(t: PointsTable, *, min_control: int = MIN_CONTROL) -> PointSet:
    """The control points of a QGIS ``.points`` table (ids p1, p2, ...; enable = 0 -> "off")."""
    sx, sy = ("sourcex", "sourcey") if "sourcex" in t.columns else ("pixelx", "pixely")
    points = []
    for k, row in enumerate(t.rows, start=1):
        lineno, values, _ = row
        enable = values.get("enable", "").lower() or "1"
        if enable not in ("0", "1", "true", "false"):
            raise PointsError(
                f"{t.name}, line {lineno}: enable is {excerpt(values['enable'], 40)}; use 1 (used) or 0 (off)"
            )
        X, Y = t.number(row, "mapx"), t.number(row, "mapy")
        u, v = t.number(row, sx) - 0.5, -t.number(row, sy) - 0.5
        points.append(
            ControlPoint(f"p{k}", u, v, X, Y, role="control" if enable in ("1", "true") else "off", line=lineno)
        )
    sy = t.label(sy)
    if points and all(p.v < -0.5 for p in points):
        raise PointsError(
            f"{t.name}: every {sy} is positive, but QGIS writes the rows of an image without "
            f"georeferencing as negative numbers ({sy} = -(row + 0.5)); this file was written "
            f"for a georeferenced raster or by another tool: negate {sy}"
        )
    pts = tuple(points)
    require_control(pts, t.name, minimum=min_control)
    return PointSet(pts, source=t.name)


def write_qgis_points(pointset: PointSet, path: str | os.PathLike, crs: str | None = None) -> None:
    """Write a QGIS georeferencer ``.points`` file (image without georeferencing).

    sourceX = u + 0.5, sourceY = -(v + 0.5), mapX = X, mapY = Y, dX = dY = residual = 0.
    QGIS has no check role: check points are written with enable = 0, like "off" points,
    so they come back as "off". Ids, sigmas and E, N, H are not part of the format and are
    lost (ids come back as p1, p2, ...). ``crs`` (e.g. a WKT string) is written as the
    optional ``#CRS:`` line; facades in local metres usually have none.
    """
    lines = [f"#CRS: {crs}"] if crs else []
    lines.append(QGIS_HEADER)
    for p in pointset.points:
        values = (p.X, p.Y, p.u + 0.5, -(p.v + 0.5))
        lines.append(",".join(repr(float(v)) for v in values) + f",{1 if p.role == 'control' else 0},0,0,0")
    write_text_atomic(path, "\n".join(lines) + "\n")
