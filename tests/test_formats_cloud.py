"""Readers of point clouds (rectify.formats.cloud): round trips and bad files."""

from __future__ import annotations

import re

import numpy as np
import pytest

from rectify.errors import InputFileError
from rectify.formats.cloud import cloud_info, iter_cloud


@pytest.fixture(scope="module")
def cloud():
    rng = np.random.default_rng(0)
    xyz = rng.uniform([1000, 2000, 50], [1008, 2003, 56], (5000, 3))
    rgb = rng.integers(0, 256, (5000, 3)).astype(np.uint8)
    return xyz, rgb


def write_las(path, xyz, rgb):
    import laspy

    las = laspy.create(point_format=2, file_version="1.2")
    las.header.scales = [0.0001] * 3
    las.header.offsets = xyz.min(axis=0) if len(xyz) else [0.0, 0.0, 0.0]
    las.x, las.y, las.z = xyz.T
    las.red, las.green, las.blue = (rgb.astype(np.uint16) * 257).T
    las.write(str(path))


def write_e57(path, xyz, rgb):
    import pye57

    e = pye57.E57(str(path), mode="w")
    e.write_scan_raw(
        {
            "cartesianX": xyz[:, 0],
            "cartesianY": xyz[:, 1],
            "cartesianZ": xyz[:, 2],
            "colorRed": rgb[:, 0],
            "colorGreen": rgb[:, 1],
            "colorBlue": rgb[:, 2],
        }
    )
    e.close()


def write_ply(path, xyz, rgb):
    from plyfile import PlyData, PlyElement

    v = np.empty(len(xyz), [("x", "f8"), ("y", "f8"), ("z", "f8"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    v["x"], v["y"], v["z"] = xyz.T
    v["red"], v["green"], v["blue"] = rgb.T
    PlyData([PlyElement.describe(v, "vertex")]).write(str(path))


@pytest.mark.parametrize(
    "ext,writer,tol",
    [
        (".las", write_las, 1e-4),
        (".laz", write_las, 1e-4),
        # pye57 writes cartesianX/Y/Z as float32 (61 um at 2 km)
        (".e57", write_e57, 1.3e-4),
        (".ply", write_ply, 1e-9),
    ],
)
def test_cloud_round_trip_in_chunks(tmp_path, cloud, ext, writer, tol):
    xyz, rgb = cloud
    path = tmp_path / f"scan{ext}"
    writer(path, xyz, rgb)
    info = cloud_info(path)
    assert info.count == len(xyz) and info.has_colour
    chunks = list(iter_cloud(path, chunk_points=1500))
    assert [len(c[0]) for c in chunks] == [1500, 1500, 1500, 500]
    got = np.concatenate([c[0] for c in chunks])
    col = np.concatenate([c[1] for c in chunks])
    assert np.abs(got - xyz).max() <= tol
    assert np.array_equal(col, rgb)


def test_bad_clouds_are_refused(tmp_path, cloud):
    empty = tmp_path / "empty.las"
    write_las(empty, cloud[0][:0], cloud[1][:0])
    with pytest.raises(InputFileError, match="no points"):
        list(iter_cloud(empty))
    for name, data in (
        ("junk.las", b"LASF" + b"\x00" * 50),
        ("junk.ply", b"ply\nformat nonsense\n"),
        ("junk.e57", b"not an e57 file at all" * 10),
        ("zero.laz", b""),
    ):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(InputFileError, match=name):
            list(iter_cloud(tmp_path / name))
    with pytest.raises(InputFileError, match="unknown point cloud format"):
        (tmp_path / "a.xyz").write_text("1 2 3\n")
        cloud_info(tmp_path / "a.xyz")


def test_missing_extra_says_what_to_install(tmp_path, cloud, monkeypatch):
    write_las(tmp_path / "a.las", *cloud)
    monkeypatch.setitem(__import__("sys").modules, "laspy", None)
    with pytest.raises(InputFileError, match=r"pip install 'rectify\[ortho\]'"):
        cloud_info(tmp_path / "a.las")


def _las_cut(tmp_path, cloud, keep: int, name: str):
    """A LAS whose header promises all the points of ``cloud`` and that holds ``keep`` of them."""
    write_las(tmp_path / "full.las", *cloud)
    data = (tmp_path / "full.las").read_bytes()
    start = int.from_bytes(data[96:100], "little")  # offset to the point data
    (tmp_path / name).write_bytes(data[: start + 26 * keep])  # 26 bytes a point in format 2
    return tmp_path / name


def test_a_cloud_cut_short_says_how_many_points_its_header_promises(tmp_path, cloud):
    with pytest.raises(InputFileError, match=r"header\.las: the header promises 5000 points but the file holds none"):
        list(iter_cloud(_las_cut(tmp_path, cloud, 0, "header.las")))
    with pytest.raises(InputFileError, match=r"short\.las: .*promises 5000 points but the file holds 1200"):
        list(iter_cloud(_las_cut(tmp_path, cloud, 1200, "short.las")))


def _write_las_metre_steps(path, xyz, rgb):
    """A LAS with 1 m steps, so a point 1e9 m away fits its int32 coordinates."""
    import laspy

    las = laspy.create(point_format=2, file_version="1.2")
    las.header.scales, las.header.offsets = [1.0] * 3, [0.0] * 3
    las.x, las.y, las.z = xyz.T
    las.red, las.green, las.blue = (rgb.astype(np.uint16) * 257).T
    las.write(str(path))


@pytest.mark.parametrize(
    "ext,writer,value",
    [
        (".ply", write_ply, 1e300),
        (".ply", write_ply, np.nan),
        (".las", _write_las_metre_steps, 1e9),  # LAS holds scaled int32: 1e9 m is as absurd and storable
        (".e57", write_e57, 1e9),  # pye57 writes float32, which holds no 1e300 (nor writes a NaN)
    ],
)
def test_a_stray_or_non_finite_point_is_named_with_its_file(tmp_path, cloud, ext, writer, value):
    xyz = cloud[0].copy()
    xyz[3000] = (value, 2000.0, value)
    path = tmp_path / f"stray{ext}"
    writer(path, xyz, cloud[1])
    message = "not a finite number" if np.isnan(value) else f"{value:.3g} m, beyond the bound of ±1e+08 m"
    with pytest.raises(InputFileError, match=rf"stray\{ext}: point 3001 has a coordinate .*{re.escape(message)}"):
        list(iter_cloud(path, chunk_points=1000))
