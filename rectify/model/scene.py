"""The data of a textured building model: :class:`Texture`, :class:`Surface`, :class:`Model`.

Coordinates: site (E, N, Z) metres, Z up (docs/ARCHITECTURE.md); exporters convert (glTF to Y-up)
and subtract :attr:`Model.origin`. :func:`rectify.model.assemble.build_model` makes a Model,
:mod:`rectify.model.texturing` its surfaces and textures.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from affine import Affine

from rectify.errors import SettingsError
from rectify.model.raster import GREY_BGR


@dataclass(frozen=True, eq=False)
class Texture:
    """The image of one textured surface.

    name : str — unique in the model, safe as a file name part.
    image : (h, w, 3) uint8 BGR, grey where the raster has no photo.
    transform : Affine — the texture's own grid: (col, row) of texel corners -> facade
        (X, Y) metres (the raster's Affine, moved to the window and scaled).
    downsample : float — texels per raster pixel (1.0 = full resolution).
    raster_gsd_m : float — GSD of the rectified raster, metres.
    photo_share : float — share of texels that show photo (not grey fill).
    format : "jpg" | "png" — how exporters encode it.
    """

    name: str
    image: np.ndarray
    transform: Affine
    downsample: float
    raster_gsd_m: float
    photo_share: float = 1.0
    format: str = "jpg"

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) pixels."""
        return int(self.image.shape[1]), int(self.image.shape[0])

    @property
    def gsd_m(self) -> float:
        """Texel size in metres (the larger of the two axes)."""
        return float(max(abs(self.transform.a), abs(self.transform.e)))

    def uv(self, XY) -> np.ndarray:
        """Facade (N, 2) metres -> (N, 2) uv, corner based, (0, 0) top-left, v down."""
        XY = np.asarray(XY, dtype=np.float64).reshape(-1, 2)
        inv = ~self.transform
        w, h = self.size
        col = inv.a * XY[:, 0] + inv.b * XY[:, 1] + inv.c
        row = inv.d * XY[:, 0] + inv.e * XY[:, 1] + inv.f
        return np.column_stack([col / w, row / h])

    def encode(self) -> bytes:
        """The image file's bytes (JPEG quality 92, or PNG); encoded once, shared by the exporters."""
        cached = self.__dict__.get("_encoded")
        if cached is not None:
            return cached
        ext = ".png" if self.format == "png" else ".jpg"
        params = [] if ext == ".png" else [cv2.IMWRITE_JPEG_QUALITY, 92]
        ok, buf = cv2.imencode(ext, self.image, params)
        if not ok:
            raise SettingsError(f"could not encode texture {self.name} as {ext}")
        self.__dict__["_encoded"] = buf.tobytes()  # a cache, not state: frozen otherwise
        return self.__dict__["_encoded"]

    @property
    def mime_type(self) -> str:
        return "image/png" if self.format == "png" else "image/jpeg"

    @property
    def extension(self) -> str:
        return "png" if self.format == "png" else "jpg"


@dataclass(frozen=True, eq=False)
class Surface:
    """A planar, single-material mesh.

    name : str — unique (e.g. "south", "south grey", "roof").
    group : str — the wall (facade id, "edge i-j") or "roof" it belongs to; one DXF layer.
    kind : "wall" | "roof".
    vertices : (N, 3) float64 — site (E, N, Z) metres.
    triangles : (M, 3) int64 — counter-clockwise seen from outside (right-hand rule
        gives ``normal``).
    normal : (3,) float64 — unit outward normal.
    facade_xy : (N, 2) float64 — the vertices in the surface's facade system, metres.
    texture : Texture or None (grey); uv : (N, 2) or None — see :meth:`Texture.uv`.
    """

    name: str
    group: str
    kind: str
    vertices: np.ndarray
    triangles: np.ndarray
    normal: np.ndarray
    facade_xy: np.ndarray
    texture: Texture | None = None
    uv: np.ndarray | None = None

    @property
    def area_m2(self) -> float:
        v = self.vertices
        t = self.triangles
        return float(0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum())


@dataclass(frozen=True, eq=False)
class Model:
    """A textured building model (site coordinates E, N, Z metres).

    surfaces : the meshes; footprint : (n, 2) corners used (given or fitted);
    base, height : metres; origin : (3,) — the glTF, COLLADA and OBJ exporters write
    coordinates minus this: zeros, unless E or N exceed 10 km (survey coordinates), then
    (whole metres south-west of the building, base); walls : one dict per footprint
    edge (see :meth:`report`); closure : one dict per corner; warnings : sentences;
    grey_bgr : the sRGB grey of untextured surfaces (and of texture areas without photo).
    """

    surfaces: tuple[Surface, ...]
    footprint: np.ndarray
    base: float
    height: float
    origin: np.ndarray
    walls: tuple[dict, ...] = ()
    closure: tuple[dict, ...] = ()
    roof: dict | None = None
    footprint_fitted: bool = False
    warnings: tuple[str, ...] = ()
    grey_bgr: tuple[int, int, int] = GREY_BGR

    @property
    def textures(self) -> list[Texture]:
        """Distinct textures, in surface order."""
        out: list[Texture] = []
        for s in self.surfaces:
            if s.texture is not None and all(s.texture is not t for t in out):
                out.append(s.texture)
        return out

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3): min and max (E, N, Z) over all vertices."""
        v = np.vstack([s.vertices for s in self.surfaces])
        return np.stack([v.min(axis=0), v.max(axis=0)])

    def report(self, files=()) -> dict:
        """JSON-ready summary for the project report; ``files``: the names written."""
        return {
            "footprint": [[float(e), float(n)] for e, n in self.footprint],
            "footprint_fitted": self.footprint_fitted,
            "base_m": self.base,
            "height_m": self.height,
            "origin": [float(c) for c in self.origin],
            "coordinates": "site E, N, Z metres (Z up); glTF is converted to Y-up (x=E, y=Z, z=-N); "
            "mesh formats are written relative to 'origin'",
            "walls": [dict(w) for w in self.walls],
            "roof": dict(self.roof) if self.roof else None,
            "closure": [dict(c) for c in self.closure],
            "warnings": list(self.warnings),
            "files": [str(f) for f in files],
        }
