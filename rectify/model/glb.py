"""glTF 2.0 binary (.glb) writer, built with pygltflib: one file with the meshes and embedded textures.

What is written (checked with the Khronos glTF validator, tests/js/validate_gltf.mjs):

- Units metres. glTF is Y-up and right-handed; the model is site (E, N, Z), Z up. The
  conversion is done here and only here: ``(x, y, z) = (E - E0, Z - Z0, -(N - N0))`` with
  (E0, N0, Z0) = :attr:`Model.origin` (zeros unless the site coordinates are large; it is
  stored in ``asset.extras.site_origin_ENZ``). The map is a proper rotation, so the
  counter-clockwise winding seen from outside survives and ``doubleSided`` can be false.
- One node and mesh per wall (and the roof), one primitive per surface (textured part,
  grey part), each with POSITION, NORMAL (flat) and, if textured, TEXCOORD_0 (float32),
  and uint16/uint32 indices.
- One material per textured surface: ``baseColorTexture`` (sRGB JPEG/PNG embedded in the
  binary chunk, the same bytes as the COLLADA and OBJ texture files), metallic 0,
  roughness 1; one shared grey material whose ``baseColorFactor`` is the linear value of
  the sRGB grey used for the texture fill, so grey walls and unphotographed texture areas
  look the same. Samplers clamp to edge (a texture ends where the photo ends) with
  trilinear minification.
- glTF texture coordinates have (0, 0) at the image's top-left corner, v down: exactly
  :meth:`Texture.uv`, no flip.

The document (asset, scenes, nodes, meshes, materials, images, accessors, bufferViews)
is a :class:`pygltflib.GLTF2`, and pygltflib writes the GLB container (header, JSON and
BIN chunks, 4-byte alignment). Only the binary data of the accessors and images is
laid out here, one bufferView each, in the single buffer of the BIN chunk.
"""

from __future__ import annotations

import numpy as np
import pygltflib as gl

from rectify import __version__
from rectify.atomic import write_bytes_atomic


def srgb_to_linear(c: float) -> float:
    """sRGB-encoded value in [0, 1] -> linear (IEC 61966-2-1)."""
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def to_gltf_axes(ENZ: np.ndarray, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Site (N, 3) (E, N, Z) metres -> glTF (N, 3) (x, y, z) = (E, Z, -N) after subtracting origin."""
    p = np.asarray(ENZ, dtype=np.float64).reshape(-1, 3) - np.asarray(origin, dtype=np.float64)
    return np.column_stack([p[:, 0], p[:, 2], -p[:, 1]])


def from_gltf_axes(xyz: np.ndarray, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Inverse of :func:`to_gltf_axes`."""
    p = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    return np.column_stack([p[:, 0], -p[:, 2], p[:, 1]]) + np.asarray(origin, dtype=np.float64)


_COMPONENT = {
    np.dtype(np.float32): gl.FLOAT,
    np.dtype(np.uint16): gl.UNSIGNED_SHORT,
    np.dtype(np.uint32): gl.UNSIGNED_INT,
}


class _Blob:
    """The BIN chunk being filled: each piece of data gets a 4-byte aligned bufferView of ``gltf``."""

    def __init__(self, gltf: gl.GLTF2):
        self.gltf = gltf
        self.data = bytearray()

    def view(self, data: bytes, target: int | None = None) -> int:
        self.data.extend(b"\0" * (-len(self.data) % 4))
        self.gltf.bufferViews.append(
            gl.BufferView(buffer=0, byteOffset=len(self.data), byteLength=len(data), target=target)
        )
        self.data.extend(data)
        return len(self.gltf.bufferViews) - 1

    def accessor(self, arr: np.ndarray, kind: str, target: int, minmax: bool = False) -> int:
        view = self.view(np.ascontiguousarray(arr).tobytes(), target)
        acc = gl.Accessor(bufferView=view, componentType=_COMPONENT[arr.dtype], count=int(arr.shape[0]), type=kind)
        if minmax:  # required for POSITION
            acc.min = [float(x) for x in arr.min(axis=0)]
            acc.max = [float(x) for x in arr.max(axis=0)]
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def finish(self) -> bytes:
        self.data.extend(b"\0" * (-len(self.data) % 4))
        self.gltf.buffers = [gl.Buffer(byteLength=len(self.data))]
        return bytes(self.data)


def _pbr(**kw) -> gl.PbrMetallicRoughness:
    return gl.PbrMetallicRoughness(metallicFactor=0.0, roughnessFactor=1.0, **kw)


class _Materials:
    """The grey material (added on first use: an unused one is a validator warning) and
    one material per textured surface, with the texture and image of each distinct
    :class:`~rectify.model.scene.Texture` embedded once."""

    def __init__(self, gltf: gl.GLTF2, blob: _Blob, grey_bgr):
        self.gltf, self.blob = gltf, blob
        self.grey_factor = [srgb_to_linear(c / 255.0) for c in grey_bgr[::-1]] + [1.0]
        self.grey: int | None = None
        self.texture_index: dict[int, int] = {}

    def _add(self, material: gl.Material) -> int:
        # opaque, no alphaCutoff: pygltflib 1.16.0 defaults it to 0.5, a validator warning
        material.alphaMode, material.alphaCutoff = gl.OPAQUE, None
        self.gltf.materials.append(material)
        return len(self.gltf.materials) - 1

    def for_surface(self, s) -> int:
        if s.texture is None:
            if self.grey is None:
                self.grey = self._add(
                    gl.Material(
                        name="grey", doubleSided=False, pbrMetallicRoughness=_pbr(baseColorFactor=self.grey_factor)
                    )
                )
            return self.grey
        key = id(s.texture)
        if key not in self.texture_index:
            g = self.gltf
            if not g.samplers:
                g.samplers.append(
                    gl.Sampler(
                        magFilter=gl.LINEAR,
                        minFilter=gl.LINEAR_MIPMAP_LINEAR,
                        wrapS=gl.CLAMP_TO_EDGE,
                        wrapT=gl.CLAMP_TO_EDGE,
                    )
                )
            g.images.append(
                gl.Image(
                    name=s.texture.name, bufferView=self.blob.view(s.texture.encode()), mimeType=s.texture.mime_type
                )
            )
            g.textures.append(gl.Texture(sampler=0, source=len(g.images) - 1, name=s.texture.name))
            self.texture_index[key] = len(g.textures) - 1
        return self._add(
            gl.Material(
                name=s.name,
                doubleSided=False,
                pbrMetallicRoughness=_pbr(baseColorTexture=gl.TextureInfo(index=self.texture_index[key])),
            )
        )


def _primitive(s, origin, blob: _Blob, materials: _Materials) -> gl.Primitive:
    pos = to_gltf_axes(s.vertices, origin).astype(np.float32)
    nrm = np.repeat(to_gltf_axes(s.normal[None]).astype(np.float32), len(pos), axis=0)
    attrs = gl.Attributes(
        POSITION=blob.accessor(pos, gl.VEC3, gl.ARRAY_BUFFER, minmax=True),
        NORMAL=blob.accessor(nrm, gl.VEC3, gl.ARRAY_BUFFER),
    )
    if s.texture is not None:
        attrs.TEXCOORD_0 = blob.accessor(s.uv.astype(np.float32), gl.VEC2, gl.ARRAY_BUFFER)
    idx = s.triangles.reshape(-1).astype(np.uint16 if len(pos) < 65535 else np.uint32)
    return gl.Primitive(
        attributes=attrs,
        indices=blob.accessor(idx, gl.SCALAR, gl.ELEMENT_ARRAY_BUFFER),
        material=materials.for_surface(s),
        mode=gl.TRIANGLES,
    )


def gltf_document(model) -> gl.GLTF2:
    """The :class:`pygltflib.GLTF2` of a :class:`~rectify.model.scene.Model`, its
    binary blob set (``binary_blob()``), ready for ``save_to_bytes``."""
    gltf = gl.GLTF2(
        asset=gl.Asset(
            version="2.0",
            generator=f"rectify {__version__}",
            extras={
                "site_origin_ENZ": [float(c) for c in model.origin],
                "axes": "x = E - E0, y = Z - Z0, z = -(N - N0); metres",
            },
        )
    )
    blob = _Blob(gltf)
    materials = _Materials(gltf, blob, model.grey_bgr)
    groups: dict[str, list] = {}
    for s in model.surfaces:
        groups.setdefault(s.group, []).append(s)
    for group, surfaces in groups.items():
        gltf.meshes.append(
            gl.Mesh(name=group, primitives=[_primitive(s, model.origin, blob, materials) for s in surfaces])
        )
        gltf.nodes.append(gl.Node(name=group, mesh=len(gltf.meshes) - 1))
    gltf.nodes.append(gl.Node(name="building", children=list(range(len(gltf.nodes)))))
    gltf.scenes = [gl.Scene(name="site", nodes=[len(gltf.nodes) - 1])]
    gltf.scene = 0
    gltf.set_binary_blob(blob.finish())
    return gltf


def glb_bytes(model) -> bytes:
    """The .glb file (pygltflib's GLB container: header, JSON chunk, BIN chunk)."""
    return b"".join(gltf_document(model).save_to_bytes())


def export_glb(model, path) -> list[str]:
    """Write ``model`` as a .glb at ``path`` (atomically); return [path]."""
    return [write_bytes_atomic(path, glb_bytes(model))]
