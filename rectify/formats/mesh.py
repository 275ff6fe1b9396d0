"""The reader of triangle meshes (PLY, OBJ, GLB/glTF) of a facade.

:func:`read_mesh` (trimesh) gives plain arrays (the trimesh/exchange habit) in the survey
system (E, N, H) metres, H up: vertices (V, 3), faces (F, 3), optional vertex colours.
glTF/GLB is Y-up: ``(x, y, z) -> (E, N, H) = (x, -z, y)``, the inverse of
:mod:`rectify.model.glb`'s conversion. A scene of several meshes is concatenated with
its node transforms applied. A triangle-only PLY is read with plyfile (the optional
``[ortho]`` extra) when it is installed, much faster than trimesh.

Every failure a user can cause (missing, empty, corrupt or unknown file, no triangles, a
vertex that is not finite or beyond the bound of site coordinates) raises
:class:`~rectify.errors.InputFileError` naming the file (and the vertex) and what to do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rectify.errors import InputFileError
from rectify.formats.cloud import check_coordinates, colour_to_u8, existing_file, file_ext, ply_colour_names

__all__ = ["MeshData", "read_mesh", "MESH_EXTENSIONS"]

MESH_EXTENSIONS = (".ply", ".obj", ".glb", ".gltf")


@dataclass(frozen=True, eq=False)
class MeshData:
    """A triangle mesh: vertices (V, 3) float64 E, N, H metres, faces (F, 3) int64,
    colours (V, 3) uint8 BGR or None; source: the file."""

    vertices: np.ndarray
    faces: np.ndarray
    colours: np.ndarray | None
    source: str


def read_mesh(path) -> MeshData:
    """Read a triangle mesh (PLY, OBJ, GLB/glTF) with trimesh; see the module docstring."""
    path = existing_file(path, "mesh")
    ext = file_ext(path)
    if ext not in MESH_EXTENSIONS:
        raise InputFileError(f"{path}: unknown mesh format {ext!r}; give a .ply, .obj or .glb file")
    if ext == ".ply":
        fast = _read_ply_triangles(path)
        if fast is not None:
            return fast
    import trimesh  # heavy: only where a mesh is read

    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for a corrupt file
        raise InputFileError(
            f"{path}: cannot read the mesh ({type(exc).__name__}: {exc}); check that it is "
            f"a valid {ext[1:].upper()} file"
        ) from None
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), np.int64).reshape(-1, 3)
    V = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), np.float64).reshape(-1, 3)
    _check_mesh(path, V, faces)
    if ext in (".glb", ".gltf"):
        V = np.column_stack([V[:, 0], -V[:, 2], V[:, 1]])
    colours = None
    visual = getattr(mesh, "visual", None)
    try:
        if visual is not None and visual.kind in ("vertex", "texture"):
            vc = np.asarray(visual.to_color().vertex_colors if visual.kind == "texture" else visual.vertex_colors)
            if vc.shape[0] == len(V) and not (vc[:, :3] == vc[0, :3]).all():
                colours = np.ascontiguousarray(vc[:, [2, 1, 0]], dtype=np.uint8)
    except Exception:  # a texture trimesh cannot bake: the mesh stays uncoloured
        colours = None
    return MeshData(V, faces, colours, path)


def _check_mesh(path: str, V: np.ndarray, faces: np.ndarray) -> None:
    """InputFileError naming ``path`` for a mesh without triangles, with a vertex that is not
    finite or beyond the bound of site coordinates, or with faces of missing vertices."""
    if len(faces) == 0 or len(V) < 3:
        raise InputFileError(
            f"{path}: the mesh has no triangles (a point cloud? use --cloud); export the facade as a triangle mesh"
        )
    check_coordinates(path, V, "vertex")
    if faces.min() < 0 or faces.max() >= len(V):
        raise InputFileError(f"{path}: the mesh's faces refer to vertices that do not exist")


def _read_ply_triangles(path: str) -> MeshData | None:
    """A triangle-only PLY read with plyfile's fixed-length lists (a 5 M-face mesh in 0.3 s
    and 100 MB, where trimesh needs 10 s and 1 GB); None when the file has other polygons
    or plyfile is missing, and trimesh reads it instead."""
    try:
        from plyfile import PlyData  # optional ([ortho]); trimesh reads PLY without it
    except ImportError:
        return None
    try:
        ply = PlyData.read(path, known_list_len={"face": {"vertex_indices": 3}})
        v, f = ply["vertex"].data, ply["face"].data
        F = np.asarray(f["vertex_indices"], np.int64).reshape(-1, 3)
    except Exception:  # quads, other list names, a corrupt file: let trimesh decide
        return None
    V = np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64)
    _check_mesh(path, V, F)
    names = ply_colour_names(v.dtype.names)
    colours = None if names is None else np.column_stack([colour_to_u8(v[n]) for n in names[::-1]])
    return MeshData(V, F, colours, path)
