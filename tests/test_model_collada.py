"""rectify/model/collada.py: the DAE reloads with pycollada (and trimesh) with its images,
in metres and Z-up, and its texture coordinates put the targets where they are."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest
from test_model_support import IDS, RADIUS_M, barycentric_uv, facade_to_site, locate_in_texture

from rectify.model.collada import export_collada


@pytest.fixture(scope="module")
def dae(box_export):
    return box_export(export_collada, "model.dae")


def test_files_beside_with_relative_paths(dae):
    folder, files, model, _ = dae
    assert files[0] == str(folder / "model.dae")
    assert sorted(os.path.basename(f) for f in files[1:]) == sorted(f"model_{i}.jpg" for i in IDS)
    assert sorted(os.listdir(folder)) == sorted(os.path.basename(f) for f in files)  # no temp files left


def test_reloads_with_images_units_and_up_axis(dae):
    import collada

    folder, _, model, targets = dae
    doc = collada.Collada(str(folder / "model.dae"))
    assert doc.assetInfo.unitmeter == 1.0 and doc.assetInfo.unitname == "meter"
    assert doc.assetInfo.upaxis == "Z_UP"
    assert sorted(i.path for i in doc.images) == sorted(f"model_{i}.jpg" for i in IDS)
    for image in doc.images:
        assert not os.path.isabs(image.path)
        assert image.pilimage is not None and image.pilimage.size[0] > 100  # pycollada opened it
    prims = [p for g in doc.scene.objects("geometry") for p in g.primitives()]
    assert len(prims) == len(model.surfaces)
    textured = [p for p in prims if len(p.texcoordset)]
    assert len(textured) == 4
    lo = np.min([p.vertex.min(axis=0) for p in prims], axis=0)
    hi = np.max([p.vertex.max(axis=0) for p in prims], axis=0)
    np.testing.assert_allclose(hi - lo, [12, 8, 6], atol=1e-9)  # E, N, Z: Z up as declared
    # texture coordinates: COLLADA's t runs up from the image's bottom
    for p in textured:
        img_path = p.material.effect.diffuse.sampler.surface.image.path
        fid = img_path[len("model_") : -len(".jpg")]
        image = cv2.imread(str(folder / img_path))
        h, w = image.shape[:2]
        st = p.texcoordset[0]
        uv = np.column_stack([st[:, 0], 1 - st[:, 1]])
        tris = p.vertex_index
        P = facade_to_site(fid, np.array(list(targets[fid].values())))
        uvs = barycentric_uv(p.vertex, tris, uv, P)
        tex = next(s.texture for s in model.surfaces if s.group == fid and s.texture is not None)
        found = locate_in_texture(image, uvs, RADIUS_M / tex.gsd_m)
        err = np.hypot(*(found - (uvs * [w, h] - 0.5)).T) * tex.gsd_m / tex.raster_gsd_m
        assert np.isfinite(err).all() and err.max() < 0.5, fid
        # counter-clockwise seen from outside
        v = p.vertex[tris]
        n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        assert (n @ p.normal[0] > 0).all()


def test_trimesh_loads_textures(dae):
    import trimesh

    folder, _, _, _ = dae
    scene = trimesh.load(str(folder / "model.dae"))
    images = [
        getattr(g.visual.material, "baseColorTexture", None)
        for g in scene.geometry.values()
        if isinstance(g.visual, trimesh.visual.TextureVisuals)
    ]
    assert sorted(im.size for im in images if im is not None) == [(250, 300), (400, 300), (600, 300), (600, 300)]
