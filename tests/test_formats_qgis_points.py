"""Tests for rectify.formats.qgis_points: QGIS georeferencer .points files, the half-pixel
convention, errors and round trips."""

from __future__ import annotations

import numpy as np
import pytest
from affine import Affine
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rasterio.transform import xy as raster_xy

from rectify.errors import PointsError
from rectify.formats import read_points
from rectify.formats.qgis_points import write_qgis_points
from rectify.points import PointSet

num = st.floats(-1e7, 1e7, allow_nan=False)


def write(tmp_path, text, name="points.points"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# ------------------------------------------------------------------------- QGIS

QGIS = """\
#CRS: LOCAL_CS["facade"]
mapX,mapY,sourceX,sourceY,enable,dX,dY,residual
0,0,0.5,-0.5,1,0,0,0
10,0,1000.5,-0.5,1,0.1,0.2,0.22
10,7,1000.5,-700.5,1,0,0,0
0,7,0.5,-700.5,1,0,0,0
5,3.5,500.75,-350.25,0,0,0,0
"""


def test_read_qgis_points_half_pixel_convention(tmp_path):
    ps = read_points(write(tmp_path, QGIS, name="photo.jpg.points"))
    assert ps.ids == ("p1", "p2", "p3", "p4", "p5")
    np.testing.assert_array_equal(ps.uv("all"), [[0, 0], [1000, 0], [1000, 700], [0, 700], [500.25, 349.75]])
    np.testing.assert_array_equal(ps.XY(), [[0, 0], [10, 0], [10, 7], [0, 7]])
    assert ps.get("p5").role == "off" and ps.get("p1").line == 3


def test_qgis_convention_matches_rasterio_for_a_flipped_identity_grid():
    """QGIS shows an image without georeferencing with the transform (1, 0, 0, 0, -1, 0):
    the centre of pixel (col, row) is then at sourceX, sourceY as we read and write them."""
    ps = PointSet.from_arrays([[0, 0], [17, 3], [640, 480], [5.25, 99.75]], np.zeros((4, 2)))
    flipped = Affine(1, 0, 0, 0, -1, 0)
    for p in ps:
        sx, sy = raster_xy(flipped, p.v, p.u, offset="center")
        assert (sx, sy) == (p.u + 0.5, -(p.v + 0.5))


@pytest.mark.parametrize(
    "header", ["mapX,mapY,sourceX,sourceY,enable", "mapX,mapY,pixelX,pixelY,enable,dX,dY,residual"]
)
def test_qgis_without_residuals_legacy_names_and_any_extension(tmp_path, header):
    text = (
        header
        + "\n"
        + "".join(
            f"{x},{y},{sx},{sy},1" + (",0,0,0" if "dX" in header else "") + "\n"
            for x, y, sx, sy in [(0, 0, 1, -1), (1, 0, 9, -1), (1, 1, 9, -9), (0, 1, 1, -9)]
        )
    )
    ps = read_points(write(tmp_path, text, name="gcps.txt"))
    np.testing.assert_array_equal(ps.uv(), [[0.5, 0.5], [8.5, 0.5], [8.5, 8.5], [0.5, 8.5]])


def test_qgis_errors(tmp_path):
    with pytest.raises(PointsError, match=r"q\.points, line 3: .*mapY.*'x'"):
        read_points(write(tmp_path, "mapX,mapY,sourceX,sourceY,enable\n0,0,1,-1,1\n1,x,2,-2,1\n", name="q.points"))
    with pytest.raises(PointsError, match="line 2: enable"):
        read_points(write(tmp_path, "mapX,mapY,sourceX,sourceY,enable\n0,0,1,-1,yes\n", name="q.points"))
    with pytest.raises(PointsError, match="negate sourceY"):
        read_points(
            write(
                tmp_path,
                "mapX,mapY,sourceX,sourceY,enable\n" + "0,0,1,1,1\n1,0,9,1,1\n1,1,9,9,1\n0,1,1,9,1\n",
                name="q.points",
            )
        )
    with pytest.raises(PointsError, match="3 control point"):
        read_points(write(tmp_path, QGIS.replace("0,7,0.5,-700.5,1", "0,7,0.5,-700.5,0"), name="q.points"))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.lists(
        st.tuples(st.floats(-0.5, 20000), st.floats(-0.5, 20000), num, num, st.booleans()), min_size=4, max_size=15
    ),
    st.none() | st.just('PROJCRS["local"]'),
)
def test_qgis_round_trip(tmp_path, rows, crs):
    roles = ["control"] * 4 + ["control" if r[4] else "off" for r in rows[4:]]
    ps = PointSet.from_arrays([r[:2] for r in rows], [r[2:4] for r in rows], roles=roles)
    path = tmp_path / "rt.points"
    write_qgis_points(ps, path, crs=crs)
    back = read_points(path)
    assert back.ids == ps.ids and [p.role for p in back] == roles
    np.testing.assert_allclose(back.uv("all"), ps.uv("all"), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(back.XY("all"), ps.XY("all"))
    assert path.read_text().startswith("#CRS: " if crs else "mapX,mapY,sourceX,sourceY,enable,dX,dY,residual\n")
