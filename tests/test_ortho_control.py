"""What rectify ortho does with its 3D points (rectify.ortho.control)."""

from __future__ import annotations

import pytest

from rectify.errors import PointsError
from rectify.formats.points3d import read_points_3d
from rectify.ortho.control import enh_of


def test_enh_of_named_points(tmp_path):
    p = tmp_path / "p.csv"
    p.write_text("id,E,N,H\nA,1000.5,2000,50\nC,1000,2000,56\n")
    pts = read_points_3d(p)
    assert enh_of(pts, ["C", "A"], "p.csv").tolist() == [[1000, 2000, 56], [1000.5, 2000, 50]]
    with pytest.raises(PointsError, match="no point"):
        enh_of(pts, ["Z"], "p.csv")
