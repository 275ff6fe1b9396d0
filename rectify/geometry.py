"""Plane polygon helpers shared by the drawing elements (:mod:`rectify.elements`) and the
building model (:mod:`rectify.model`); they know nothing of either."""

from __future__ import annotations

import numpy as np


def signed_area(poly) -> float:
    """Shoelace area of a polygon (N, 2) without the closing vertex: positive when
    counter-clockwise (Y up)."""
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
