"""rectify/model/texturing.py: cutting a surface's triangles along the raster's extent."""

from __future__ import annotations

import numpy as np
import pytest

from rectify.geometry import signed_area
from rectify.model.texturing import split_by_extent


def test_split_by_extent_keeps_area_and_orientation():
    tri = np.array([[-1.0, -1.0], [5.0, 0.0], [1.0, 4.0]])
    inside, outside = split_by_extent([tri], (0, 0, 3, 3))
    a_in = sum(signed_area(p) for p in inside)
    a_out = sum(signed_area(p) for p in outside)
    assert a_in + a_out == pytest.approx(signed_area(tri))
    assert all(signed_area(p) > 0 for p in inside + outside)
    for p in inside:
        assert (p >= -1e-12).all() and (p <= 3 + 1e-12).all()
