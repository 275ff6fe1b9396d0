"""Wavefront OBJ writer: ``<stem>.obj`` + ``<stem>.mtl`` + texture files beside them.

- Coordinates: the site (E, N, Z) metres, Z up, minus :attr:`Model.origin` (OBJ has no
  unit or up-axis field; the header comment says which. Only glTF is converted to Y-up).
- One ``o`` object per surface (wall part or roof), ``usemtl`` per surface, flat normals,
  faces counter-clockwise seen from outside.
- ``vt`` from the same Affine as the GeoTIFF: OBJ's texture origin is the image's
  bottom-left, so ``vt = (u, 1 - v)`` of :meth:`Texture.uv`.
- Materials: textured ones are white diffuse ``Kd 1 1 1`` with ``map_Kd`` (viewers
  multiply the texture by Kd, so anything darker would darken the photo), no specular
  (``Ks 0 0 0``, ``illum 1``); grey surfaces ``Kd`` = the sRGB grey of the texture fill.
- Texture file names carry no spaces (``map_Kd`` is split on whitespace by many readers).

The OBJ text is written by trimesh (``trimesh.exchange.obj.export_obj`` on a Scene of one
``Trimesh`` per surface with ``TextureVisuals``): vertices, normals, texture coordinates,
faces, objects, ``usemtl`` and ``mtllib``. Two things of its writer (the same in trimesh 4.4
and 5.2.5, both checked) are worked around here, measured on this model:

- ``SimpleMaterial.to_obj`` re-encodes each texture through Pillow (JPEG quality 75: a
  second lossy generation, not the bytes embedded in the GLB and DAE), names it
  ``<material>.jpeg`` and prints ``Kd 1.00000000 ...`` with ``Ns`` but no ``d``/``illum``.
  :class:`_MtlMaterial` overrides ``to_obj`` to give the MTL block itself and no image,
  and the textures are the shared ``<stem>_<wall>.jpg`` files of :func:`write_textures`.
- Faces refer to ``vt`` with the running *vertex* count (``f v/v/v``), so a textured
  surface after a grey one (which has no ``vt``) would point past its texture
  coordinates (the tests' box in model order: faces refer to vt 28 of 18). The textured
  surfaces are therefore written first, then the grey ones.
"""

from __future__ import annotations

import os

import numpy as np
import trimesh
from trimesh.exchange.obj import export_obj as trimesh_export_obj
from trimesh.visual.material import SimpleMaterial
from trimesh.visual.texture import TextureVisuals

from rectify import __version__
from rectify.atomic import write_text_atomic
from rectify.model.collada import write_textures
from rectify.model.names import safe_name, unique_name


def _f(x: float) -> str:
    return f"{x:.6f}".rstrip("0").rstrip(".") if abs(x) < 1e15 else repr(x)


class _MtlMaterial(SimpleMaterial):
    """A trimesh material whose MTL block is ours: white (or grey) diffuse, ``map_Kd`` to a
    texture file already written, no specular. Materials with the same name are one."""

    def __init__(self, name: str, kd, map_kd: str | None = None):
        super().__init__()
        self.name = name  # set here: SimpleMaterial's name argument is not in every trimesh 4.x
        self.kd, self.map_kd = tuple(kd), map_kd

    def __hash__(self):  # trimesh de-duplicates materials by hash
        return hash(("rectify-mtl", self.name))

    def to_obj(self, name=None):
        name = name or self.name
        lines = [f"newmtl {name}", "Kd " + " ".join(_f(c) for c in self.kd), "Ka 0 0 0", "Ks 0 0 0", "d 1", "illum 1"]
        if self.map_kd is not None:
            lines.append(f"map_Kd {self.map_kd}")
        return {f"{name}.mtl": ("\n".join(lines) + "\n").encode("utf-8")}, name


def obj_scene(model, texture_names: dict[int, str]) -> trimesh.Scene:
    """One trimesh mesh per surface (textured surfaces first), coordinates minus the origin;
    ``texture_names``: id(texture) -> file name beside the MTL."""
    grey = _MtlMaterial("grey", [c / 255.0 for c in model.grey_bgr[::-1]])
    materials: dict[int, _MtlMaterial] = {}
    mat_used: set = {"grey"}
    used: set = set()
    scene = trimesh.Scene()
    names = {id(s): unique_name(safe_name(s.name), used) for s in model.surfaces}  # in model order
    for s in sorted(model.surfaces, key=lambda s: s.texture is None):  # stable: textured first
        visual = None
        if s.texture is not None:
            key = id(s.texture)
            if key not in materials:
                materials[key] = _MtlMaterial(
                    unique_name("tex_" + safe_name(s.texture.name), mat_used), (1.0, 1.0, 1.0), texture_names[key]
                )
            uv = np.column_stack([s.uv[:, 0], 1.0 - s.uv[:, 1]])
            visual = TextureVisuals(uv=uv, material=materials[key])
        else:
            visual = TextureVisuals(material=grey)
        mesh = trimesh.Trimesh(vertices=s.vertices - model.origin, faces=s.triangles, visual=visual, process=False)
        scene.add_geometry(mesh, geom_name=names[id(s)], node_name=names[id(s)])
    return scene


def obj_text(model, mtl_name: str, texture_names: dict[int, str]) -> tuple[str, str]:
    """(OBJ text, MTL text) written by trimesh; ``texture_names``: id(texture) -> file name."""
    o = model.origin
    header = (
        f"rectify {__version__}: textured building model\n"
        f"# site coordinates E, N, Z in metres (Z up) minus origin {o[0]:g} {o[1]:g} {o[2]:g}"
    )
    text, files = trimesh_export_obj(
        obj_scene(model, texture_names),
        include_normals=True,
        include_color=False,
        include_texture=True,
        return_texture=True,
        write_texture=False,
        mtl_name=mtl_name,
        header=header,
    )
    return text, files[mtl_name].decode("utf-8")


def export_obj(model, path) -> list[str]:
    """Write ``<path>`` (.obj), the .mtl beside it and the textures; return the paths.

    Textures are written first, then the MTL, then the OBJ (all atomically), so a
    finished .obj always has its materials.
    """
    path = os.fspath(path)
    folder = os.path.dirname(path) or "."
    stem = os.path.splitext(os.path.basename(path))[0]
    names = write_textures(model, folder, stem)
    mtl_name = f"{safe_name(stem)}.mtl"
    obj, mtl = obj_text(model, mtl_name, names)
    write_text_atomic(os.path.join(folder, mtl_name), mtl)
    write_text_atomic(path, obj)
    return [path, os.path.join(folder, mtl_name)] + [os.path.join(folder, n) for n in names.values()]
