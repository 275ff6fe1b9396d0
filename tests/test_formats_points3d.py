"""The 3D points file of rectify ortho (rectify.formats.points3d)."""

from __future__ import annotations

import pytest

from rectify.errors import InputFileError, PointsError
from rectify.formats.points3d import read_points_3d


def test_points_with_and_without_pixels(tmp_path):
    p = tmp_path / "p.csv"
    p.write_text(
        "# survey of 2026-12-18\nID; e; N; H; x_px; y_px; role\nA;1000,5;2000;50;;;\n"
        "B;1008;2000.25;50.1;812.5;300;check\n\nC;1000;2000;56;10;20;off\n"
    )
    pts = read_points_3d(p)
    assert [q.id for q in pts] == ["A", "B", "C"]
    assert pts[0].enh == (1000.5, 2000.0, 50.0) and pts[0].uv is None and pts[0].role == "control"
    assert pts[1].uv == (812.5, 300.0) and pts[1].role == "check" and pts[1].line == 4


@pytest.mark.parametrize(
    "text,match",
    [
        ("id,E,N\nA,1,2\n", "missing column"),
        ("id,E,N,H\nA,1,2,x\n", "line 2: H = 'x' is not a number"),
        ("id,E,N,H\nA,1,2,3\nA,1,2,4\n", "used twice"),
        ("id,E,N,H,role\nA,1,2,3,maybe\n", "role 'maybe'"),
        ("id,E,N,H\n", "no points follow"),
        ("", "empty"),
        ("id,E,N,H\nA,1,2,1e300\n", r"line 2: H is 1e\+300, beyond the bound of ±1e\+08 m"),
        ("id,E,N,H,x_px,y_px\nA,1,2,3,5e9,1\n", r"line 2: x_px is 5000000000.0, beyond the bound of ±1e\+07 px"),
    ],
)
def test_bad_points_files(tmp_path, text, match):
    p = tmp_path / "p.csv"
    p.write_text(text)
    with pytest.raises(PointsError, match=match):
        read_points_3d(p)


def test_missing_file(tmp_path):
    with pytest.raises(InputFileError, match="no such"):
        read_points_3d(tmp_path / "none.csv")
