"""World files (rectify.formats.world_file): names, the pixel-centre convention, errors."""

from __future__ import annotations

import pytest
from affine import Affine
from hypothesis import given, settings
from hypothesis import strategies as st

from rectify.errors import InputFileError
from rectify.formats.world_file import read_world_file, world_file_path, world_file_text, write_world_file
from rectify.grid import OutputGrid


@pytest.fixture
def grid():
    return OutputGrid.from_extent(0.0, 0.0, 0.8, 0.64, 0.001)  # the graffiti contract: 800 x 640


@settings(max_examples=60, deadline=None)
@given(st.floats(1e-5, 10), st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.floats(-1e-3, 1e-3))
def test_world_file_round_trip(gsd, x0, y1, rot):
    t = Affine(gsd, rot, x0, -rot, -gsd, y1)
    a, d, b, e, c, f = (float(x) for x in world_file_text(t).split())
    back = Affine(a, b, c, d, e, f) @ Affine.translation(-0.5, -0.5)
    assert back.almost_equals(t, precision=1e-9 * max(1.0, abs(x0), abs(y1)))


def test_world_file_names():
    assert world_file_path("x/a.png") == "x/a.pgw"
    assert world_file_path("x/a.TIF") == "x/a.TFW"
    assert world_file_path("a.bmp") == "a.bpw"


def test_read_world_file_errors(tmp_path):
    (tmp_path / "a.pgw").write_text("1\n0\n0\n")
    with pytest.raises(InputFileError, match="3 numbers"):
        read_world_file(tmp_path / "a.pgw")
    with pytest.raises(InputFileError, match="cannot read"):
        read_world_file(tmp_path / "missing.png")


def test_write_world_file_for_any_image(tmp_path, grid):
    p = write_world_file(tmp_path / "x.tif", grid.transform)
    assert p.endswith("x.tfw") and read_world_file(p) == grid.transform
