"""The coordinate list and seed files of automatic targets (rectify.formats.target_coords)."""

from __future__ import annotations

import pytest

from rectify.errors import InputFileError, PointsError
from rectify.formats.target_coords import read_coordinates, read_seeds


def test_coordinates_with_roles_markers_and_sigmas(tmp_path):
    p = tmp_path / "c.csv"
    p.write_text("# site grid\nid;X;Y;role;marker;sigma_m\nT1;1,5;2;;7;\n\nT2;3;4;check;;0.002\n")
    c = read_coordinates(p)
    assert [(t.id, t.X, t.Y, t.role, t.marker, t.sigma_m) for t in c] == [
        ("T1", 1.5, 2.0, "control", 7, None),
        ("T2", 3.0, 4.0, "check", None, 0.002),
    ]


def test_a_file_that_is_not_utf8_is_read_as_latin1(tmp_path):
    p = tmp_path / "c.csv"
    p.write_bytes("id,X,Y\nPfeiler-\u00e9,1,2\n".encode("latin-1"))
    assert read_coordinates(p)[0].id == "Pfeiler-\u00e9"


def test_seeds(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("id,x_px,y_px,sigma_px\nT1,10.5,20,\nT2,30,40,0.5\n")
    assert read_seeds(p) == [("T1", 10.5, 20.0, None), ("T2", 30.0, 40.0, 0.5)]


@pytest.mark.parametrize(
    "data,match",
    [
        (b"", "the file is empty"),
        (b"id,X\nA,1\n", "column\\(s\\) Y missing"),
        (b"id,X,Y\n", "header but no points"),
        (b"id,X,Y\nA,1,2\nA,3,4\n", "already used on line 2"),
        (b"id,X,Y\nA,1,x\n", "column Y has 'x', which is not a number"),
        (b"id,X,Y,marker\nA,1,2,M7\n", "must be a whole number"),
        (b"id,X,Y\x00\n", "binary file"),
    ],
)
def test_bad_coordinates_files(tmp_path, data, match):
    p = tmp_path / "c.csv"
    p.write_bytes(data)
    with pytest.raises(PointsError, match=match):
        read_coordinates(p)


def test_missing_file_or_folder(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        read_coordinates(tmp_path / "none.csv")
    with pytest.raises(InputFileError, match="is a folder"):
        read_seeds(tmp_path)
