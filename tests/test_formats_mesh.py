"""Reader of triangle meshes (rectify.formats.mesh): round trips and bad files."""

from __future__ import annotations

import numpy as np
import pytest

from rectify.errors import InputFileError
from rectify.formats.mesh import read_mesh
from rectify.synthetic.relief import relief_scene


@pytest.mark.parametrize("ext", [".ply", ".obj", ".glb"])
def test_mesh_round_trip(tmp_path, ext):
    mesh = relief_scene().mesh()
    mesh.vertices = mesh.vertices + [1000.0, 2000.0, 50.0]
    path = tmp_path / f"facade{ext}"
    if ext == ".glb":  # glTF is Y-up: (E, N, H) -> (x, y, z) = (E, H, -N)
        V = np.asarray(mesh.vertices)
        mesh.vertices = np.column_stack([V[:, 0], V[:, 2], -V[:, 1]])
    mesh.export(path)
    m = read_mesh(path)
    assert len(m.faces) == 162
    ref = relief_scene().mesh()
    got = np.sort(np.round(m.vertices - [1000.0, 2000.0, 50.0], 4), axis=0)
    want = np.sort(np.round(np.asarray(ref.vertices), 4), axis=0)
    if ext == ".obj":  # OBJ export merges duplicate vertices
        got, want = np.unique(got, axis=0), np.unique(want, axis=0)
    assert np.allclose(got, want, atol=1e-4)


def test_bad_meshes_are_refused(tmp_path):
    (tmp_path / "x.obj").write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(InputFileError, match="no triangles"):
        read_mesh(tmp_path / "x.obj")
    (tmp_path / "x.glb").write_bytes(b"glTF" + b"\x02" * 40)
    with pytest.raises(InputFileError, match="x.glb"):
        read_mesh(tmp_path / "x.glb")
    with pytest.raises(InputFileError, match="no such"):
        read_mesh(tmp_path / "missing.ply")


@pytest.mark.parametrize("ext", [".obj", ".ply"])
@pytest.mark.parametrize(
    "value,message", [("1e300", r"1e\+300 m, beyond the bound of ±1e\+08 m"), ("nan", "not a finite number")]
)
def test_a_stray_or_non_finite_vertex_is_named_with_its_file(tmp_path, ext, value, message):
    path = tmp_path / f"stray{ext}"
    if ext == ".obj":
        path.write_text(f"v 0 0 0\nv 1 0 0\nv 0 0 1\nv {value} 0 1\nf 1 2 3\nf 2 4 3\n")
    else:  # the fast plyfile path
        path.write_text(
            "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\n"
            "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
            f"0 0 0\n1 0 0\n0 0 1\n{value} 0 1\n3 0 1 2\n3 1 3 2\n"
        )
    with pytest.raises(InputFileError, match=rf"stray\{ext}: vertex 4 has a coordinate .*{message}"):
        read_mesh(path)
