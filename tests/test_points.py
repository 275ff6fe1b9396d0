"""Tests for rectify.points: the ControlPoint / PointSet model (roles, validation, check_inside)."""

from __future__ import annotations

import numpy as np
import pytest

from rectify.errors import PointsError
from rectify.points import ControlPoint, PointSet

# ------------------------------------------------------------------ check_inside


def test_check_inside_uses_pixel_edges(tmp_path):
    ps = PointSet.from_arrays(
        [[-0.5, -0.5], [99.5, 49.5], [50, 20], [0, 49.5], [3, 3], [200, -3]],
        np.zeros((6, 2)) + np.arange(6)[:, None],
        roles=["control", "control", "control", "control", "check", "off"],
        source="f.csv",
    )
    ps.check_inside(100, 50)  # the off point outside is not checked
    bad = ps.with_roles({"p6": "check"})
    with pytest.raises(PointsError) as info:
        bad.check_inside(100, 50)
    msg = str(info.value)
    for needle in ("f.csv", "p6", "x_px=200", "y_px=-3", "100 x 50", "1 point"):
        assert needle in msg
    assert "p1" not in msg and "p2" not in msg
    with pytest.raises(PointsError, match="outside"):
        ps.check_inside(99, 50)  # p2 at u = 99.5 > 98.5


# --------------------------------------------------------------- objects, roles


def test_with_roles_and_validation():
    ps = PointSet.from_arrays(np.arange(10.0).reshape(5, 2), np.arange(10.0).reshape(5, 2) * 2)
    out = ps.with_roles({"p2": "CHECK"})
    assert [p.role for p in out] == ["control", "check", "control", "control", "control"]
    assert [p.role for p in ps] == ["control"] * 5  # original unchanged
    with pytest.raises(PointsError, match="no point"):
        ps.with_roles({"zz": "off"})
    with pytest.raises(PointsError, match="control, check, off"):
        ps.with_roles({"p1": "disabled"})
    with pytest.raises(PointsError, match="3 control point.*at least 4"):
        ps.with_roles({"p1": "off", "p2": "check"})
    with pytest.raises(PointsError, match="used twice"):
        PointSet((ControlPoint("a", 0, 0, 0, 0), ControlPoint("a", 1, 1, 1, 1)))
    with pytest.raises(PointsError, match="role"):
        ControlPoint("a", 0, 0, 0, 0, role="Control")
    with pytest.raises(PointsError, match="finite"):
        ControlPoint("a", float("nan"), 0, 0, 0)
    with pytest.raises(PointsError, match="id"):
        ControlPoint(" a", 0, 0, 0, 0)
    with pytest.raises(PointsError, match="positive"):
        ControlPoint("a", 0, 0, 0, 0, sigma_px=0.0)
    with pytest.raises(PointsError, match="E, N, H"):
        ps.ENH()
    hash(ps)
