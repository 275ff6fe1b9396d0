"""What an orthophoto does with its 3D points beyond reading them (the reader and
:class:`~rectify.formats.points3d.Point3D` are :mod:`rectify.formats.points3d`)."""

from __future__ import annotations

import numpy as np

from rectify.errors import PointsError

__all__ = ["enh_of"]


def enh_of(points, ids, source: str) -> np.ndarray:
    """(len(ids), 3) E, N, H of the named points; PointsError for an unknown id."""
    by = {p.id: p for p in points}
    missing = [i for i in ids if i not in by]
    if missing:
        raise PointsError(
            f"{source}: no point(s) {', '.join(missing)} in the points file; --plane names three "
            "point ids of --points or gives three E,N,H triples"
        )
    return np.array([by[i].enh for i in ids], np.float64)
