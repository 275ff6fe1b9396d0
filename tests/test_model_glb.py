"""rectify/model/glb.py: the GLB validates (Khronos glTF validator), and read back with
pygltflib its walls have the footprint's dimensions and its textures show the targets
where they are on the walls.

The validator is the npm package ``gltf-validator`` pinned in tests/js/package.json
(with package-lock.json). It is installed on first use with ``npm ci --prefix tests/js``;
the test is skipped, saying why, only when node/npm are missing or npm cannot reach the
registry.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
import tempfile

import cv2
import numpy as np
import pygltflib
import pytest
from test_model_support import FOOTPRINT, HEIGHT, IDS, RADIUS_M, barycentric_uv, facade_to_site, locate_in_texture

from rectify.model.assemble import build_model
from rectify.model.glb import export_glb, from_gltf_axes, srgb_to_linear, to_gltf_axes

JS = os.path.join(os.path.dirname(__file__), "js")


@pytest.fixture(scope="module")
def validator():
    """Path of validate_gltf.mjs with gltf-validator installed beside it."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None:
        pytest.skip("node is not installed: cannot run the Khronos glTF validator")
    if not os.path.isdir(os.path.join(JS, "node_modules", "gltf-validator")):
        if npm is None:
            pytest.skip("npm is not installed: cannot install gltf-validator")
        lock_path = os.path.join(tempfile.gettempdir(), "rectify-gltf-validator.lock")
        with open(lock_path, "w") as lock:  # pytest-xdist workers install once
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not os.path.isdir(os.path.join(JS, "node_modules", "gltf-validator")):
                r = subprocess.run(
                    [npm, "ci", "--prefix", JS, "--no-audit", "--no-fund"], capture_output=True, text=True, timeout=300
                )
                if r.returncode != 0:
                    pytest.skip(f"npm could not install gltf-validator (registry unreachable?): {r.stderr[-400:]}")
    return [node, os.path.join(JS, "validate_gltf.mjs")]


def validate(validator, path) -> dict:
    r = subprocess.run(validator + [str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode in (0, 1), r.stderr
    return json.loads(r.stdout.splitlines()[0])


@pytest.fixture(scope="module")
def glb(tmp_path_factory, box_model):
    *_, targets, model = box_model
    path = tmp_path_factory.mktemp("glb") / "model.glb"
    assert export_glb(model, path) == [str(path)]
    return path, model, targets


def test_validates_with_zero_errors(validator, glb):
    path, _, _ = glb
    report = validate(validator, path)
    assert report["validatorVersion"] == "2.0.0-dev.3.10"
    assert report["numErrors"] == 0, report["messages"]
    # nothing worse than "info" (non-power-of-two images are fine in glTF 2.0)
    assert report["numWarnings"] == 0, report["messages"]
    assert {m["code"] for m in report["messages"]} <= {"IMAGE_NPOT_DIMENSIONS"}


def test_validator_catches_a_broken_file(validator, glb, tmp_path):
    """The harness can fail: a GLB with a wrong accessor bound is reported with errors."""
    path, model, _ = glb
    g = pygltflib.GLTF2().load(str(path))
    g.accessors[0].max = [0.0, 0.0, 0.0]
    bad = tmp_path / "bad.glb"
    g.save_binary(str(bad))
    assert validate(validator, bad)["numErrors"] > 0


def _positions(g, blob, accessor_index) -> np.ndarray:
    acc = g.accessors[accessor_index]
    view = g.bufferViews[acc.bufferView]
    n = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[acc.type]
    dtype = {5126: np.float32, 5123: np.uint16, 5125: np.uint32}[acc.componentType]
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    return np.frombuffer(blob, dtype, acc.count * n, start).reshape(acc.count, n).astype(np.float64)


def read_back(path):
    """{mesh name: [(ENZ (N, 3), triangles (M, 3), uv or None, image or None, material)]}."""
    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    out = {}
    for mesh in g.meshes:
        prims = []
        for p in mesh.primitives:
            xyz = _positions(g, blob, p.attributes.POSITION)
            # glTF is Y-up: the site is (E, N, Z) = (x, -z, y) -- written out here on purpose,
            # not with the library's from_gltf_axes
            enz = np.column_stack([xyz[:, 0], -xyz[:, 2], xyz[:, 1]])
            tris = _positions(g, blob, p.indices).astype(int).reshape(-1, 3)
            mat = g.materials[p.material]
            uv = image = None
            if p.attributes.TEXCOORD_0 is not None:
                uv = _positions(g, blob, p.attributes.TEXCOORD_0)
                src = g.images[g.textures[mat.pbrMetallicRoughness.baseColorTexture.index].source]
                view = g.bufferViews[src.bufferView]
                data = blob[view.byteOffset : view.byteOffset + view.byteLength]
                image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
            prims.append((enz, tris, uv, image, mat))
        out[mesh.name] = prims
    return g, out


def test_wall_dimensions_match_footprint_and_height(glb):
    path, _, _ = glb
    g, meshes = read_back(path)
    assert g.asset.version == "2.0"
    worst = 0.0
    for k, fid in enumerate(IDS):
        v = np.vstack([p[0] for p in meshes[fid]])
        Pi, Pj = np.array(FOOTPRINT[k]), np.array(FOOTPRINT[(k + 1) % 4])
        t = (Pj - Pi) / np.linalg.norm(Pj - Pi)
        along = (v[:, :2] - Pi) @ t
        length = along.max() - along.min()
        height = v[:, 2].max() - v[:, 2].min()
        off = np.abs((v[:, :2] - Pi) @ [t[1], -t[0]]).max()
        worst = max(worst, abs(length - np.linalg.norm(Pj - Pi)), abs(height - HEIGHT), off, abs(along.min()))
    print(f"GLB wall dimension error: {worst * 1e3:.4f} mm")
    assert worst < 0.01  # the issue: 1 cm
    assert worst < 1e-5  # float32 at 12 m
    roof = np.vstack([p[0] for p in meshes["roof"]])
    np.testing.assert_allclose(roof[:, 2], HEIGHT, atol=1e-6)


def test_textures_place_targets_on_the_walls(glb):
    """Sample each embedded texture at the uv of every target's true 3D position."""
    path, model, targets = glb
    _, meshes = read_back(path)
    errors = []
    for fid in IDS:
        enz, tris, uv, image, mat = next(p for p in meshes[fid] if p[2] is not None)
        assert mat.doubleSided is False
        P = facade_to_site(fid, np.array(list(targets[fid].values())))
        uvs = barycentric_uv(enz, tris, uv, P)
        h, w = image.shape[:2]
        tex = next(s.texture for s in model.surfaces if s.group == fid and s.texture is not None)
        found = locate_in_texture(image, uvs, RADIUS_M / tex.gsd_m)
        err_gsd = np.hypot(*(found - (uvs * [w, h] - 0.5)).T) * tex.gsd_m / tex.raster_gsd_m
        errors.extend(err_gsd)
    errors = np.array(errors)
    print(
        f"GLB target placement: max {errors.max():.3f} GSD, RMS {np.sqrt(np.mean(errors**2)):.3f} GSD "
        f"over {len(errors)} targets"
    )
    assert np.isfinite(errors).all()
    assert errors.max() < 2.0  # the issue: 2 GSD
    assert errors.max() < 0.5


def test_materials_and_normals(glb):
    path, model, _ = glb
    g, meshes = read_back(path)
    grey = [m for m in g.materials if m.pbrMetallicRoughness.baseColorTexture is None]
    assert len(grey) == 1
    lin = srgb_to_linear(model.grey_bgr[0] / 255)
    assert grey[0].pbrMetallicRoughness.baseColorFactor == pytest.approx([lin, lin, lin, 1.0])
    assert len(g.materials) == 1 + len(model.textures)
    assert all(m.doubleSided is False for m in g.materials)
    # winding: counter-clockwise seen from outside, in the Y-up file too
    for name, prims in meshes.items():
        for enz, tris, *_ in prims:
            n = np.cross(enz[tris[:, 1]] - enz[tris[:, 0]], enz[tris[:, 2]] - enz[tris[:, 0]])
            out = np.array([0, 0, 1.0]) if name == "roof" else np.append(enz.mean(axis=0)[:2] - [6, 4], 0)
            assert (n @ out > 0).all(), name


def test_axes_round_trip_and_local_origin():
    p = np.array([[500000.5, 5200000.25, 212.0], [1.0, 2.0, 3.0]])
    o = np.array([500000.0, 5200000.0, 0.0])
    np.testing.assert_allclose(to_gltf_axes(p[1:]), [[1.0, 3.0, -2.0]])
    np.testing.assert_allclose(from_gltf_axes(to_gltf_axes(p, o), o), p)
    assert np.linalg.det(np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])) == 1  # a rotation: winding kept


def test_trimesh_reads_it(glb):
    import trimesh

    path, _, _ = glb
    scene = trimesh.load(str(path))
    lo, hi = scene.bounds
    np.testing.assert_allclose(hi - lo, [12.0, 6.0, 8.0], atol=1e-5)  # x = E, y = Z, z = -N
    assert (
        sum(
            isinstance(getattr(gm.visual, "material", None), trimesh.visual.material.PBRMaterial)
            and gm.visual.material.baseColorTexture is not None
            for gm in scene.geometry.values()
        )
        == 4
    )


def test_complex_model_validates(validator, tmp_path):
    """Surveyed walls far from the origin (a local origin is used), a mirrored plane, a
    reduced texture, grey parts and a grey roof: still 0 errors and 0 warnings."""
    from test_model_assemble import CORNERS, surveyed_setup, surveyed_table

    from rectify.model.building import Building

    _, rasters, _ = surveyed_setup(offset_south=0.03)
    model = build_model(
        Building.from_table(surveyed_table(CORNERS.tolist()), set(IDS), "s.toml"), rasters, max_texture_px=300
    )
    assert model.origin[0] > 0
    path = tmp_path / "survey.glb"
    export_glb(model, path)
    report = validate(validator, path)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    g, meshes = read_back(path)
    assert g.asset.extras["site_origin_ENZ"] == list(model.origin)
    v = np.vstack([p[0] for prims in meshes.values() for p in prims])
    assert np.abs(v).max() < 100  # float32 positions stay small
