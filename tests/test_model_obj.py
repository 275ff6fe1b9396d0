"""rectify/model/obj.py: OBJ + MTL + textures reload with trimesh, white diffuse, vt from the Affine."""

from __future__ import annotations

import os

import numpy as np
import pytest
from test_model_support import IDS, RADIUS_M, barycentric_uv, facade_to_site, locate_in_texture

from rectify.model.obj import export_obj


@pytest.fixture(scope="module")
def obj(box_export):
    return box_export(export_obj, "model.obj")


def test_files(obj):
    folder, files, _, _ = obj
    names = sorted(os.path.basename(f) for f in files)
    assert names == sorted(["model.obj", "model.mtl"] + [f"model_{i}.jpg" for i in IDS])
    assert sorted(os.listdir(folder)) == names


def test_mtl_white_diffuse_with_maps(obj):
    folder, _, _, _ = obj
    blocks = (folder / "model.mtl").read_text().split("newmtl ")[1:]
    textured = [b for b in blocks if "map_Kd" in b]
    assert len(textured) == 4
    for b in textured:
        lines = b.splitlines()
        assert "Kd 1 1 1" in lines and "Ks 0 0 0" in lines
        (tex,) = [ln.split()[1] for ln in lines if ln.startswith("map_Kd")]
        assert (folder / tex).is_file() and " " not in tex
    grey = next(b for b in blocks if b.startswith("grey"))
    assert "Kd 0.666667 0.666667 0.666667" in grey


def test_trimesh_reloads_with_textures_and_targets(obj):
    import trimesh

    folder, _, model, targets = obj
    scene = trimesh.load(str(folder / "model.obj"), process=False)
    geoms = list(scene.geometry.values())
    with_image = [g for g in geoms if getattr(g.visual.material, "image", None) is not None]
    assert len(with_image) == 4
    v = np.vstack([g.vertices[np.unique(g.faces)] for g in geoms])
    np.testing.assert_allclose(v.max(axis=0) - v.min(axis=0), [12, 8, 6], atol=1e-6)
    for g in with_image:
        image = np.asarray(g.visual.material.image.convert("RGB"))[:, :, ::-1]
        h, w = image.shape[:2]
        # which wall: the one whose plane the mesh lies in
        used = g.vertices[np.unique(g.faces)]
        fid = next(
            f for f in IDS if np.allclose((used[:, :2] - facade_to_site(f, [[0, 0]])[0, :2]) @ _normal(f), 0, atol=1e-6)
        )
        uv = g.visual.uv.copy()
        uv[:, 1] = 1 - uv[:, 1]  # OBJ's vt has its origin at the bottom
        P = facade_to_site(fid, np.array(list(targets[fid].values())))
        uvs = barycentric_uv(g.vertices, g.faces, uv, P)
        tex = next(s.texture for s in model.surfaces if s.group == fid and s.texture is not None)
        found = locate_in_texture(image, uvs, RADIUS_M / tex.gsd_m)
        err = np.hypot(*(found - (uvs * [w, h] - 0.5)).T) * tex.gsd_m / tex.raster_gsd_m
        assert np.isfinite(err).all() and err.max() < 0.5, fid


def _normal(fid):
    a, b = facade_to_site(fid, [[0, 0], [1, 0]])[:, :2]
    t = b - a
    return np.array([t[1], -t[0]])


def test_obj_text_is_z_up_with_origin_comment(obj):
    folder, _, _, _ = obj
    text = (folder / "model.obj").read_text()
    assert "Z up" in text.splitlines()[1] and text.splitlines()[2] == "mtllib model.mtl"
    faces = [ln for ln in text.splitlines() if ln.startswith("f ")]
    assert len(faces) == sum(len(s.triangles) for s in obj[2].surfaces)
