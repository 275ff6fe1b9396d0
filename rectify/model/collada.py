"""COLLADA 1.4.1 (.dae) writer with textures, via pycollada -- the format SketchUp imports.

trimesh's DAE exporter drops textures, hence pycollada. What is written:

- ``<unit name="meter" meter="1"/>``, ``<up_axis>Z_UP</up_axis>``: the site (E, N, Z) as it
  is, minus :attr:`Model.origin` (zeros unless the site coordinates are large).
- One ``<node>`` and ``<geometry>`` per wall (and the roof), one ``<triangles>`` per
  surface with VERTEX, NORMAL and, if textured, TEXCOORD (set 0) inputs; triangles are
  counter-clockwise seen from outside (SketchUp shows the front face outside).
- One lambert material per textured surface whose diffuse is the texture, bound with
  ``<bind_vertex_input semantic="UVSET0" input_semantic="TEXCOORD" input_set="0"/>``;
  a grey lambert material for the rest (the sRGB grey of the texture fill).
- Texture images are files beside the .dae, referenced by relative paths
  (``<stem>_<texture>.jpg``), so the folder can be moved as a whole.
- COLLADA texture coordinates have (0, 0) at the image's bottom-left: t = 1 - v.
"""

from __future__ import annotations

import io
import os

import numpy as np

from rectify.atomic import write_bytes_atomic
from rectify.model.names import safe_name, unique_name


def texture_file_name(stem: str, texture) -> str:
    """File name of a texture written beside a model file ``<stem>.<ext>``."""
    return f"{safe_name(stem)}_{texture.name}.{texture.extension}"


def write_textures(model, folder: str, stem: str) -> dict[int, str]:
    """Write each distinct texture beside the model (atomically); id(texture) -> file name."""
    names = {}
    for tex in model.textures:
        name = texture_file_name(stem, tex)
        write_bytes_atomic(os.path.join(folder, name), tex.encode())
        names[id(tex)] = name
    return names


def _xml_id(text: str, used: set) -> str:
    base = safe_name(text)
    if not (base[0].isalpha() or base[0] == "_"):
        base = "s_" + base
    return unique_name(base, used)


def collada_document(model, texture_names: dict[int, str]):
    """The :class:`collada.Collada` of a model; ``texture_names``: id(texture) -> relative path."""
    import collada  # pycollada loads only when a .dae is written (slow import)
    from collada import asset, geometry, material, scene, source

    doc = collada.Collada()
    doc.assetInfo.unitname = "meter"
    doc.assetInfo.unitmeter = 1.0
    doc.assetInfo.upaxis = asset.UP_AXIS.Z_UP
    used: set = set()
    grey = tuple(c / 255.0 for c in model.grey_bgr[::-1]) + (1.0,)
    grey_mat = None
    tex_mats: dict[int, object] = {}

    def grey_material():
        nonlocal grey_mat
        if grey_mat is None:
            eff = material.Effect(_xml_id("grey-effect", used), [], "lambert", diffuse=grey)
            grey_mat = material.Material(_xml_id("grey", used), "grey", eff)
            doc.effects.append(eff)
            doc.materials.append(grey_mat)
        return grey_mat

    def texture_material(tex, name):
        if id(tex) not in tex_mats:
            base = _xml_id(f"{name}-texture", used)
            image = material.CImage(base + "-image", texture_names[id(tex)])
            surf = material.Surface(base + "-surface", image)
            sampler = material.Sampler2D(base + "-sampler", surf)
            eff = material.Effect(base + "-effect", [surf, sampler], "lambert", diffuse=material.Map(sampler, "UVSET0"))
            mat = material.Material(base + "-material", name, eff)
            doc.images.append(image)
            doc.effects.append(eff)
            doc.materials.append(mat)
            tex_mats[id(tex)] = mat
        return tex_mats[id(tex)]

    groups: dict[str, list] = {}
    for s in model.surfaces:
        groups.setdefault(s.group, []).append(s)
    nodes = []
    for group, surfaces in groups.items():
        gid = _xml_id(group, used)
        instances = []
        for k, s in enumerate(surfaces):
            # one <geometry> per surface: a COLLADA <mesh> has a single <vertices>
            sid = _xml_id(f"{gid}-{k}", used)
            v = (s.vertices - model.origin).astype(np.float64)
            srcs = [
                source.FloatSource(sid + "-positions", v.ravel(), ("X", "Y", "Z")),
                source.FloatSource(sid + "-normals", np.asarray(s.normal, float), ("X", "Y", "Z")),
            ]
            inputs = source.InputList()
            inputs.addInput(0, "VERTEX", "#" + sid + "-positions")
            inputs.addInput(1, "NORMAL", "#" + sid + "-normals")
            cols = [s.triangles, np.zeros_like(s.triangles)]
            if s.texture is not None:
                st = np.column_stack([s.uv[:, 0], 1.0 - s.uv[:, 1]])  # COLLADA: t up from the bottom
                srcs.append(source.FloatSource(sid + "-uv", st.ravel(), ("S", "T")))
                inputs.addInput(2, "TEXCOORD", "#" + sid + "-uv", set="0")
                cols.append(s.triangles)
                bind = scene.MaterialNode(
                    "material", texture_material(s.texture, s.name), inputs=[("UVSET0", "TEXCOORD", "0")]
                )
            else:
                bind = scene.MaterialNode("material", grey_material(), inputs=[])
            geom = geometry.Geometry(doc, sid + "-geometry", s.name, srcs)
            indices = np.stack(cols, axis=-1).reshape(-1).astype(np.int64)
            geom.primitives.append(geom.createTriangleSet(indices, inputs, "material"))
            doc.geometries.append(geom)
            instances.append(scene.GeometryNode(geom, [bind]))
        nodes.append(scene.Node(gid, children=instances))
    root = scene.Node(_xml_id("building", used), children=nodes)
    sc = scene.Scene("site", [root])
    doc.scenes.append(sc)
    doc.scene = sc
    return doc


def export_collada(model, path) -> list[str]:
    """Write ``model`` as COLLADA at ``path`` plus its textures beside it; return the paths.

    All files are written atomically, the textures first.
    """
    path = os.fspath(path)
    folder = os.path.dirname(path) or "."
    stem = os.path.splitext(os.path.basename(path))[0]
    names = write_textures(model, folder, stem)
    doc = collada_document(model, names)
    buf = io.BytesIO()
    doc.write(buf)
    write_bytes_atomic(path, buf.getvalue())
    return [path] + [os.path.join(folder, n) for n in names.values()]
