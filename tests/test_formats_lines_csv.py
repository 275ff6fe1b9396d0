"""Tests for rectify.formats.lines_csv: the lines and distances CSV files, and their errors."""

from __future__ import annotations

import pytest

from rectify.errors import InputFileError, PointsError
from rectify.formats.lines_csv import read_distances, read_lines
from rectify.geometric.inputs import FacadeLine, MeasuredDistance


def refused(tmp_path, reader, name, text) -> str:
    """The message of the PointsError, naming the file, that ``reader`` raises for ``text``."""
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(PointsError, match=name) as exc:
        reader(p)
    return str(exc.value)


def test_read_lines_and_distances(tmp_path):
    p = tmp_path / "lines.csv"
    p.write_text(
        "# marked on the photo\nid;x1_px;y1_px;x2_px;y2_px;direction\nh1;10,5;20;300;22;H\nv1;15;30;18;400;vertical\n"
    )
    lines = read_lines(p)
    assert lines == [
        FacadeLine("h1", 10.5, 20.0, 300.0, 22.0, "h", 3),
        FacadeLine("v1", 15.0, 30.0, 18.0, 400.0, "v", 4),
    ]
    q = tmp_path / "d.csv"
    q.write_text("from,to,distance_m,sigma_m\nA,B,12.30,0.003\nB,C,4.5,\n")
    assert read_distances(q) == [MeasuredDistance("A", "B", 12.3, 0.003, 2), MeasuredDistance("B", "C", 4.5, None, 3)]


@pytest.mark.parametrize(
    "text, needle",
    [
        ("id,x1_px,y1_px,x2_px,y2_px,direction\nh1,1,2,3,4,diagonal\n", "line 2: direction"),
        ("id,x1_px,y1_px,x2_px,y2_px,direction\nh1,1,2,x,4,h\n", "line 2: column x2_px"),
        ("id,x1_px,y1_px,x2_px,direction\nh1,1,2,3,h\n", "y2_px missing"),
        (
            "id,x1_px,y1_px,x2_px,y2_px,direction\nh1,1,2,3,4,h\nh1,5,6,7,8,v\n",
            "line 3: id 'h1' was already used on line 2",
        ),
        ("id,x1_px,y1_px,x2_px,y2_px,direction\n", "no entries"),
    ],
)
def test_lines_file_errors_name_file_and_line(tmp_path, text, needle):
    assert needle in refused(tmp_path, read_lines, "bad_lines.csv", text)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("from,to,distance_m\nA,B,-1\n", "line 2: distance_m must be positive"),
        ("from,to,distance_m\nA,A,3\n", "to itself"),
        ("from,to,distance_m\nA,B,3\nB,A,3.1\n", "line 3: distance B-A is already given on line 2"),
        ("from,to\nA,B\n", "distance_m missing"),
    ],
)
def test_distances_file_errors(tmp_path, text, needle):
    assert needle in refused(tmp_path, read_distances, "bad_d.csv", text)


def test_missing_files(tmp_path):
    with pytest.raises(InputFileError, match="nothere.csv"):
        read_lines(tmp_path / "nothere.csv")
    with pytest.raises(InputFileError, match="distances file not found"):
        read_distances(tmp_path / "nothere.csv")
