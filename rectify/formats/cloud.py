"""Readers of point clouds (LAS, LAZ, E57, PLY), and the file checks and PLY colour rules
that :mod:`rectify.formats.mesh` shares.

Coordinates in the survey system (E, N, H) metres, H up, plain arrays out (the
trimesh/exchange habit):

- :func:`iter_cloud`: chunks of (xyz (n, 3) float64, rgb (n, 3) uint8 or None), so a cloud
  of 50 M points never sits in memory whole: laspy's chunk iterator for LAS/LAZ (LAZ
  through lazrs), plyfile with a memory map for binary PLY, pye57 one scan at a time for
  E57 (pye57 reads a scan whole; each scan is then handed out in chunks). 16-bit colours
  are scaled to 8 bits. :func:`cloud_info` gives the point count and, where the header
  holds them, the bounds without reading the points.

laspy, lazrs, pye57 and plyfile are the optional ``[ortho]`` extra, imported where used;
without them a cloud is refused with one line saying what to install.

Every failure a user can cause (missing, empty, corrupt or unknown file, a header that
promises more points than the file holds, a coordinate that is not finite or beyond the
bound of site coordinates, :data:`rectify.bounds.MAX_SITE_M`) raises
:class:`~rectify.errors.InputFileError` naming the file (and the point) and what to do.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from rectify.bounds import MAX_SITE_M, bound_text
from rectify.errors import InputFileError

__all__ = ["CloudInfo", "cloud_info", "iter_cloud", "CLOUD_EXTENSIONS", "DEFAULT_CHUNK"]

CLOUD_EXTENSIONS = (".las", ".laz", ".e57", ".ply")
DEFAULT_CHUNK = 2_000_000


@dataclass(frozen=True)
class CloudInfo:
    """count : points; bounds : (2, 3) min/max E, N, H from the header, or None;
    has_colour : bool; source : the file."""

    count: int
    bounds: np.ndarray | None
    has_colour: bool
    source: str


def _optional(module: str, what: str):
    """Import an optional reader (the [ortho] extra) or say how to install it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputFileError(
            f"reading {what} needs the Python package {module}, which is not installed: pip install 'rectify[ortho]'"
        ) from None


def file_ext(path) -> str:
    """The lower-case extension of ``path`` (".las")."""
    return os.path.splitext(os.fspath(path))[1].lower()


def existing_file(path, what: str) -> str:
    """``path`` as a string; InputFileError for a missing or empty ``what`` file ("mesh")."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputFileError(f"{path}: no such {what} file; check the path")
    if os.path.getsize(path) == 0:
        raise InputFileError(f"{path}: the {what} file is empty; export it again")
    return path


def cloud_info(path) -> CloudInfo:
    """Point count, header bounds (LAS/LAZ, E57) and whether there are colours."""
    path = existing_file(path, "point cloud")
    ext = file_ext(path)
    try:
        if ext in (".las", ".laz"):
            laspy = _optional("laspy", "LAS/LAZ clouds")
            with laspy.open(path) as f:
                h = f.header
                dims = set(h.point_format.dimension_names)
                return CloudInfo(
                    int(h.point_count), np.array([h.mins, h.maxs], float), {"red", "green", "blue"} <= dims, path
                )
        if ext == ".e57":
            pye57 = _optional("pye57", "E57 clouds")
            e = pye57.E57(path)
            n, has = 0, True
            for i in range(e.scan_count):
                hd = e.get_header(i)
                n += int(hd.point_count)
                has &= "colorRed" in hd.point_fields
            return CloudInfo(n, None, has and n > 0, path)
        if ext == ".ply":
            v = _ply_vertices(path)
            names = set(v.data.dtype.names)
            return CloudInfo(len(v.data), None, bool(ply_colour_names(names)), path)
    except InputFileError:
        raise
    except Exception as exc:
        raise InputFileError(
            f"{path}: cannot read the point cloud ({type(exc).__name__}: {exc}); check that "
            f"it is a valid {ext[1:].upper()} file"
        ) from None
    raise InputFileError(f"{path}: unknown point cloud format {ext!r}; give a .las, .laz, .e57 or .ply file")


def _ply_vertices(path):
    PlyData = _optional("plyfile", "PLY clouds").PlyData

    try:
        ply = PlyData.read(path, mmap="r")
    except Exception as exc:
        raise InputFileError(
            f"{path}: cannot read the PLY file ({type(exc).__name__}: {exc}); check that it is a valid PLY file"
        ) from None
    if "vertex" not in ply:
        raise InputFileError(f"{path}: the PLY file has no vertex element: no points")
    v = ply["vertex"]
    if not {"x", "y", "z"} <= set(v.data.dtype.names):
        raise InputFileError(f"{path}: the PLY vertices have no x, y, z properties")
    return v


def ply_colour_names(names) -> tuple[str, str, str] | None:
    """The (red, green, blue) property names among a PLY vertex's ``names``, or None."""
    for trio in (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue")):
        if set(trio) <= set(names):
            return trio
    return None


def colour_to_u8(c: np.ndarray) -> np.ndarray:
    """One colour channel as uint8: floats in 0..1 scaled by 255, 16-bit values shifted down."""
    c = np.asarray(c)
    if c.dtype.kind == "f":
        return np.clip(np.rint(c * (255.0 if c.max(initial=0) <= 1.0 else 1.0)), 0, 255).astype(np.uint8)
    if c.dtype.itemsize > 1 and c.max(initial=0) > 255:
        return (c >> 8).astype(np.uint8)
    return c.astype(np.uint8)


def check_coordinates(path, xyz: np.ndarray, what: str, first: int = 0) -> None:
    """InputFileError naming ``path`` and the first bad row when a coordinate of ``xyz`` (n, 3)
    E, N, H is not finite or beyond :data:`rectify.bounds.MAX_SITE_M` (a stray point at 1e300 m
    would make an output of more pixels than any raster has).

    what : "point" or "vertex", the name of a row; first : the index of the chunk's first row."""
    ok = np.abs(xyz) <= MAX_SITE_M  # False for NaN too
    if ok.all():
        return
    k = int(np.flatnonzero(~ok.all(axis=1))[0])
    v = xyz[k][~ok[k]][0]
    where = f"{path}: {what} {first + k + 1}"
    if not np.isfinite(v):
        raise InputFileError(f"{where} has a coordinate that is not a finite number ({v}); fix or re-export the file")
    raise InputFileError(
        f"{where} has a coordinate of {v:.3g} m, beyond the bound of ±{bound_text(MAX_SITE_M, 'm')} for site "
        "coordinates; remove the stray point or fix the file's units"
    )


def iter_cloud(path, chunk_points: int = DEFAULT_CHUNK) -> Iterator[tuple[np.ndarray, np.ndarray | None]]:
    """Yield (xyz (n, 3) float64 E, N, H, rgb (n, 3) uint8 RGB or None) chunks of at most
    ``chunk_points`` points. Raises InputFileError for an empty or corrupt file, or one whose
    header promises points it does not hold (raised when the chunks run out)."""
    info = cloud_info(path)
    if info.count == 0:
        raise InputFileError(f"{info.source}: the point cloud holds no points")
    ext = file_ext(path)
    reader = _iter_las if ext in (".las", ".laz") else _iter_e57 if ext == ".e57" else _iter_ply
    held = 0
    try:
        for xyz, rgb in reader(info, chunk_points):
            held += len(xyz)
            yield xyz, rgb
    except InputFileError:
        raise
    except Exception as exc:
        raise InputFileError(
            f"{info.source}: the point cloud is corrupt ({type(exc).__name__}: {exc}); export it again"
        ) from None
    if held < info.count:
        raise InputFileError(
            f"{info.source}: the header promises {info.count} points but the file holds "
            f"{'none' if held == 0 else held} (cut short?); export it again"
        )


def _iter_las(info, chunk):
    laspy = _optional("laspy", "LAS/LAZ clouds")
    seen = 0
    with laspy.open(info.source) as f:
        for pts in f.chunk_iterator(chunk):
            xyz = np.column_stack([np.asarray(pts.x), np.asarray(pts.y), np.asarray(pts.z)])
            check_coordinates(info.source, xyz, "point", seen)
            seen += len(xyz)
            rgb = None
            if info.has_colour:
                rgb = np.column_stack(
                    [
                        colour_to_u8(np.asarray(pts.red)),
                        colour_to_u8(np.asarray(pts.green)),
                        colour_to_u8(np.asarray(pts.blue)),
                    ]
                )
            yield xyz, rgb


def _iter_e57(info, chunk):
    e = _optional("pye57", "E57 clouds").E57(info.source)
    seen = 0
    for i in range(e.scan_count):
        data = e.read_scan(i, colors=info.has_colour, ignore_missing_fields=True, transform=True)
        xyz = np.column_stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]]).astype(np.float64)
        rgb = None
        if info.has_colour:
            rgb = np.column_stack(
                [colour_to_u8(data["colorRed"]), colour_to_u8(data["colorGreen"]), colour_to_u8(data["colorBlue"])]
            )
        del data
        for a in range(0, len(xyz), chunk):
            check_coordinates(info.source, xyz[a : a + chunk], "point", seen + a)
            yield xyz[a : a + chunk], None if rgb is None else rgb[a : a + chunk]
        seen += len(xyz)


def _iter_ply(info, chunk):
    v = _ply_vertices(info.source)
    names = ply_colour_names(v.data.dtype.names)
    for a in range(0, len(v.data), chunk):
        d = v.data[a : a + chunk]
        xyz = np.column_stack([d["x"], d["y"], d["z"]]).astype(np.float64)
        check_coordinates(info.source, xyz, "point", a)
        rgb = None if names is None else np.column_stack([colour_to_u8(d[n]) for n in names])
        yield xyz, rgb
