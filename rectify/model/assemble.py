"""Assemble rectified facades on the building footprint into a textured 3D model.

Coordinates: site (E, N, Z) metres, Z up (docs/ARCHITECTURE.md). Exporters convert (glTF to Y-up)
and subtract :attr:`Model.origin`; nothing here does.

Every surface (a wall or the roof) is a planar polygon given in its own facade system
(X, Y) metres together with the affine map (X, Y) -> (E, N, Z) that puts it on the site:

- a wall on footprint edge i -> i + 1 (corners P_i, P_j, unit direction t, length L):
  (E, N) = P_i + (X - x_offset) t, Z = base + Y. Its polygon is the rectangle
  [x_offset, x_offset + L] x [0, height], or the wall's ``outline``;
- a surveyed wall: (E, N, Z) = plane.to_world(X, Y) (the FacadePlane of its control
  points); its rectangle has the corners where the plane meets the vertical lines through
  the footprint corners at Z = base and Z = base + height;
- the flat roof: the footprint at Z = base + height; its (X, Y) are the plan (E, N), or,
  for a roof facade with a plane, the orthogonal projection into that plane.

Texture coordinates come from the same Affine that placed the GeoTIFF: a surface point at
facade (X, Y) has ``uv = (~T) * (X, Y) / (w, h)``, with T the texture's own grid (the
raster's transform, moved to the cropped window and scaled by the downsampling).
``uv`` is corner based, (0, 0) at the top-left corner of the image, v down -- glTF's
convention; OBJ and COLLADA flip v.

A facade narrower (or lower) than its wall leaves the rest grey, never stretched: the
wall's triangles are split along the raster's extent into a textured part (inside the
extent) and grey parts (outside), which become separate surfaces. Pixels inside the
extent without photo (alpha 0) are composited onto the same grey in the texture, so the
exporters need no alpha. Textures larger than ``max_texture_px`` on a side are reduced
(area average) and the factor is recorded per wall.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np
from affine import Affine

from rectify.errors import SettingsError
from rectify.geometry import signed_area
from rectify.grid import OutputGrid
from rectify.model import TextureFormat
from rectify.model.building import Building, check_wall_plane, fit_footprint, point_on_plane, triangulate
from rectify.model.raster import GREY_BGR, FacadeRaster, as_facade_raster

#: Default largest texture side, pixels (GPUs and SketchUp handle 8192).
MAX_TEXTURE_PX = 8192
#: Plan coordinates beyond this (metres) are moved to a local origin by the exporters,
#: since float32 vertex positions hold only ~0.5 m at 5e6 m (a UTM northing).
LOCAL_ORIGIN_LIMIT = 1.0e4
#: A closure gap larger than this (metres) is reported as a warning.
CLOSURE_WARN_M = 0.05


# ================================================================ the model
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


# ================================================================ geometry helpers
@dataclass(frozen=True, eq=False)
class _Frame:
    """Affine map facade (X, Y) -> site: P = o + X ax + Y ay; ``normal`` outward."""

    o: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    normal: np.ndarray

    def to_site(self, XY) -> np.ndarray:
        XY = np.asarray(XY, dtype=np.float64).reshape(-1, 2)
        return self.o + XY[:, :1] * self.ax + XY[:, 1:] * self.ay


def _split(poly: np.ndarray, axis: int, c: float) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Split a convex polygon (K, 2) by the line coordinate[axis] = c into (below, above)."""
    below: list[np.ndarray] = []
    above: list[np.ndarray] = []
    n = len(poly)
    for k in range(n):
        p, q = poly[k], poly[(k + 1) % n]
        sp, sq = p[axis] - c, q[axis] - c
        (below if sp < 0 else above).append(p)
        if (sp < 0) != (sq < 0) and sp != sq:
            a, b = (p, q) if tuple(p) < tuple(q) else (q, p)  # same rounding from both sides
            t = (c - a[axis]) / (b[axis] - a[axis])
            x = a + t * (b - a)
            x[axis] = c
            below.append(x)
            above.append(x)

    def keep(pts):
        if len(pts) < 3:
            return None
        arr = np.array(pts)
        return arr if abs(signed_area(arr)) > 1e-12 else None

    return keep(below), keep(above)


def split_by_extent(triangles_xy: list[np.ndarray], extent) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Cut triangles (each (3, 2), facade metres) along an extent (x0, y0, x1, y1).

    Returns (inside, outside): convex polygons (K, 2) keeping the input orientation.
    """
    x0, y0, x1, y1 = extent
    inside, outside = [], []
    for tri in triangles_xy:
        rest = np.asarray(tri, dtype=np.float64)
        for axis, c, keep_above in ((0, x0, True), (0, x1, False), (1, y0, True), (1, y1, False)):
            lo, hi = _split(rest, axis, c)
            out, kept = (lo, hi) if keep_above else (hi, lo)
            if out is not None:
                outside.append(out)
            if kept is None:
                break
            rest = kept
        else:  # a part of the triangle is left on the inner side of all four lines
            inside.append(rest)
    return inside, outside


def _mesh(polys: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate convex polygons; merge equal vertices. -> (xy (N, 2), tris (M, 3))."""
    index: dict[tuple[float, float], int] = {}
    xy: list[tuple[float, float]] = []
    tris: list[tuple[int, int, int]] = []

    def vid(p):
        key = (round(float(p[0]), 9) + 0.0, round(float(p[1]), 9) + 0.0)
        if key not in index:
            index[key] = len(xy)
            xy.append(key)
        return index[key]

    for poly in polys:
        ids = [vid(p) for p in poly]
        for k in range(1, len(ids) - 1):
            t = (ids[0], ids[k], ids[k + 1])
            if len(set(t)) == 3:
                tris.append(t)
    return np.array(xy, dtype=np.float64).reshape(-1, 2), np.array(tris, dtype=np.int64).reshape(-1, 3)


def _surface(name, group, kind, polys, frame: _Frame, texture=None) -> Surface | None:
    xy, tris = _mesh(polys)
    if len(tris) == 0:
        return None
    v = frame.to_site(xy)
    n = np.cross(v[tris[:, 1]] - v[tris[:, 0]], v[tris[:, 2]] - v[tris[:, 0]])
    if float(np.sum(n @ frame.normal)) < 0:  # the frame is mirrored: keep CCW seen from outside
        tris = tris[:, ::-1].copy()
    uv = texture.uv(xy) if texture is not None else None
    return Surface(name, group, kind, v, tris, frame.normal.copy(), xy, texture, uv)


def _window(grid: OutputGrid, bbox) -> tuple[int, int, int, int]:
    """Whole raster pixels (col0, row0, col1, row1) covering bbox (x0, y0, x1, y1) metres."""
    corners = np.array([[x, y] for x in (bbox[0], bbox[2]) for y in (bbox[1], bbox[3])])
    cols, rows = (grid.xy_to_colrow(corners) + 0.5).T  # corner-based (col, row) of the same Affine
    eps = 1e-6
    c0 = max(0, int(math.floor(min(cols) + eps)))
    r0 = max(0, int(math.floor(min(rows) + eps)))
    c1 = min(grid.width, int(math.ceil(max(cols) - eps)))
    r1 = min(grid.height, int(math.ceil(max(rows) - eps)))
    return c0, r0, max(c1, c0 + 1), max(r1, r0 + 1)


def _textured(name, group, kind, tris_xy, frame, raster: FacadeRaster | None, texturing: _Texturing, tex_name):
    """Surfaces (textured part, grey part) of one wall or roof, and the report fields."""
    info: dict = {"textured_share": 0.0}
    if raster is None:
        return [_surface(name, group, kind, tris_xy, frame)], info
    grid = raster.grid
    inside, outside = split_by_extent(tris_xy, grid.extent)
    total = sum(abs(signed_area(t)) for t in tris_xy)
    tex_area = sum(abs(signed_area(p)) for p in inside)
    info["textured_share"] = tex_area / total if total > 0 else 0.0
    info["raster_extent"] = [round(v, 6) for v in grid.extent]
    info["raster_gsd_m"] = grid.gsd
    surfaces = []
    if inside:
        pts = np.vstack(inside)
        c0, r0, c1, r1 = _window(grid, (*pts.min(axis=0), *pts.max(axis=0)))
        wc, hc = c1 - c0, r1 - r0
        s = min(1.0, texturing.max_px / max(wc, hc))
        w, h = max(1, int(round(wc * s))), max(1, int(round(hc * s)))
        image, photo_share = raster.read((c0, r0, c1, r1), (w, h), texturing.grey_bgr)
        transform = grid.transform @ Affine.translation(c0, r0) @ Affine.scale(wc / w, hc / h)
        tex = Texture(
            name=tex_name,
            image=image,
            transform=transform,
            downsample=w / wc,
            raster_gsd_m=grid.gsd,
            photo_share=photo_share,
            format=texturing.fmt,
        )
        surfaces.append(_surface(name, group, kind, inside, frame, tex))
        info.update(
            texture_px=[w, h],
            raster_window_px=[wc, hc],
            downsample=w / wc,
            texture_gsd_m=tex.gsd_m,
            photo_share=photo_share,
        )
    else:
        info["note"] = "the facade raster does not overlap this surface: check x_offset and the extent"
    if outside:
        surfaces.append(_surface(f"{name} grey", group, kind, outside, frame))
    return surfaces, info


def unique_name(name: str, used: set) -> str:
    """``name``, or ``name_2``, ``name_3``... if already in ``used`` (case-insensitive); adds it."""
    out, k = name, 1
    while out.lower() in used:
        k += 1
        out = f"{name}_{k}"
    used.add(out.lower())
    return out


def safe_name(text: str) -> str:
    """ASCII letters, digits, '-' and '_' only: usable in file names, XML ids and MTL."""
    s = "".join(ch if ch.isascii() and (ch.isalnum() or ch in "-_") else "_" for ch in str(text))
    return s.strip("_") or "surface"


# ================================================================ build
def build_model(
    building: Building,
    facades: Mapping[str, object],
    max_texture_px: int = MAX_TEXTURE_PX,
    *,
    texture_format: str = "jpg",
    missing: str = "error",
    grey_bgr: tuple[int, int, int] = GREY_BGR,
) -> Model:
    """Assemble the model.

    building : :class:`~rectify.model.building.Building`.
    facades : facade id -> :class:`FacadeRaster` (or a GeoTIFF path, or (image, valid,
        grid)); needed for every facade the building uses.
    max_texture_px : largest texture side; bigger windows are area-averaged down.
    texture_format : "jpg" (photos, default) or "png".
    missing : "error" (default) raises SettingsError for a facade without raster;
        "grey" makes its wall grey with a warning (a batch where one facade failed).
    """
    if texture_format not in set(TextureFormat):
        raise SettingsError(f"texture format must be 'jpg' or 'png', got {texture_format!r}")
    if not (isinstance(max_texture_px, int) and max_texture_px >= 16):
        raise SettingsError(f"max_texture_px must be an integer >= 16, got {max_texture_px!r}")
    warnings: list[str] = []
    rasters, planes = _facade_rasters(building, facades, missing, warnings)
    fitted = building.footprint is None
    fp = fit_footprint(building, planes) if fitted else np.asarray(building.footprint, dtype=np.float64)
    texturing = _Texturing(max_texture_px, texture_format, grey_bgr, set())
    surfaces: list[Surface] = []
    walls: list[dict] = []
    ends = []
    for k in range(len(fp)):
        parts, row, corner_pts = _wall(building, k, fp, rasters, planes, texturing, warnings)
        surfaces.extend(parts)
        walls.append(row)
        ends.append(corner_pts)
    closure = _closure(fp, walls, ends, warnings)
    roof = None
    if building.roof == "flat":
        parts, roof = _flat_roof(building, fp, rasters, texturing)
        surfaces.extend(parts)
    return Model(
        surfaces=tuple(surfaces),
        footprint=fp,
        base=building.base,
        height=building.height,
        origin=_local_origin(surfaces, building.base),
        walls=tuple(walls),
        closure=tuple(closure),
        roof=roof,
        footprint_fitted=fitted,
        warnings=tuple(warnings),
        grey_bgr=(int(grey_bgr[0]), int(grey_bgr[1]), int(grey_bgr[2])),
    )


@dataclass(frozen=True)
class _Texturing:
    """How textures are cut (:func:`_textured`): largest side, format, grey, and the
    texture names used so far (case-insensitive, filled as surfaces are made)."""

    max_px: int
    fmt: str
    grey_bgr: tuple
    names: set


def _facade_rasters(building: Building, facades: Mapping[str, object], missing: str, warnings: list):
    """({facade id: FacadeRaster or None}, {facade id: surveyed plane}) of the facades the
    building uses; a missing raster raises SettingsError, or is grey with missing="grey"."""
    src = building.source or "[building]"
    rasters: dict[str, FacadeRaster | None] = {}
    for fid in building.facade_ids:
        if fid in facades and facades[fid] is not None:
            rasters[fid] = as_facade_raster(facades[fid])
        elif missing == "grey":
            rasters[fid] = None
            warnings.append(f"facade '{fid}' has no rectified raster: its surface is grey")
        else:
            raise SettingsError(f"{src}: facade '{fid}' is used by [building] but has no rectified raster")
    planes = {fid: r.plane for fid, r in rasters.items() if r is not None and r.plane is not None}
    for w in building.walls:
        if w.placement == "surveyed" and w.facade not in planes:
            raise SettingsError(
                f"{src}: [[building.wall]] #{w.index + 1} (facade '{w.facade}') has placement = "
                '"surveyed" but the facade has no surveyed plane; give its control points in '
                '3D (E, N, H) or use placement = "footprint"'
            )
    return rasters, planes


def _surveyed_frame(plane, wall, fp_i, fp_j, base: float, h: float, warnings: list):
    """(frame, outline (K, 2), the wall's four corners (base i, base j, top i, top j)) of a
    wall placed on its surveyed plane, its normal turned outwards."""
    check_wall_plane(plane, wall.facade)
    normal = np.asarray(plane.normal, float)
    edge = fp_j - fp_i
    if float(normal[:2] @ [edge[1], -edge[0]]) < 0:  # outside is right of i -> j (CCW footprint)
        # every facade point is still placed where it was measured; only the side
        # the surface shows (and its winding) is turned outwards
        normal = -normal
        warnings.append(
            f"the surveyed plane of facade '{wall.facade}' faces into the building "
            "(was it photographed from outside?); the wall is shown outwards"
        )
    frame = _Frame(
        np.asarray(plane.origin, float), np.asarray(plane.x_axis, float), np.asarray(plane.y_axis, float), normal
    )
    corner_pts = [
        point_on_plane(plane, fp_i, base),
        point_on_plane(plane, fp_j, base),
        point_on_plane(plane, fp_j, base + h),
        point_on_plane(plane, fp_i, base + h),
    ]
    rect = plane.to_plane(np.array(corner_pts))[0]
    outline = np.asarray(wall.outline) if wall.outline else rect
    return frame, outline, (corner_pts[0], corner_pts[1], corner_pts[3], corner_pts[2])


def _footprint_frame(wall, fp_i, fp_j, base: float, h: float):
    """(frame, outline, the four corners) of a vertical wall standing on footprint edge i -> j."""
    L = float(np.linalg.norm(fp_j - fp_i))
    t = np.append((fp_j - fp_i) / L, 0.0)
    x0 = wall.x_offset if wall is not None else 0.0
    up = np.array([0.0, 0.0, 1.0])
    frame = _Frame(np.array([fp_i[0], fp_i[1], base]) - x0 * t, t, up, np.array([t[1], -t[0], 0.0]))
    outline = (
        np.asarray(wall.outline)
        if wall is not None and wall.outline
        else np.array([[x0, 0.0], [x0 + L, 0.0], [x0 + L, h], [x0, h]])
    )
    P = [np.array([*fp_i, base]), np.array([*fp_j, base])]
    return frame, outline, (P[0], P[1], P[0] + h * up, P[1] + h * up)


def _wall(
    building: Building, k: int, fp: np.ndarray, rasters: dict, planes: dict, texturing: _Texturing, warnings: list
):
    """(surfaces, report row, corners) of the wall on footprint edge k -> k + 1."""
    i, j = k, (k + 1) % len(fp)
    wall = building.wall_on_edge(k)
    name = wall.name if wall is not None else f"edge {i}-{j}"
    h = wall.height if wall is not None and wall.height is not None else building.height
    raster = rasters.get(wall.facade) if wall is not None and wall.facade is not None else None
    row = {
        "name": name,
        "facade": wall.facade if wall else None,
        "edge": [i, j],
        "length_m": float(np.linalg.norm(fp[j] - fp[i])),
        "placement": wall.placement if wall else "footprint",
    }
    if wall is not None and wall.placement == "surveyed":
        plane = planes[wall.facade]
        frame, outline, corners = _surveyed_frame(plane, wall, fp[i], fp[j], building.base, h, warnings)
        row["plane_rms_m"] = plane.rms_m
    else:
        frame, outline, corners = _footprint_frame(wall, fp[i], fp[j], building.base, h)
    tris = [outline[t] for t in triangulate(outline)]
    parts, info = _textured(
        name, name, "wall", tris, frame, raster, texturing, unique_name(safe_name(name), texturing.names)
    )
    ys = outline[:, 1]
    row.update(
        height_m=float(ys.max() - ys.min()),
        area_m2=abs(signed_area(outline)),
        outline=wall is not None and wall.outline is not None,
        **info,
    )
    if raster is not None:
        ex = raster.grid.extent
        row["raster_beyond_wall_m"] = max(0.0, float(outline[:, 0].min() - ex[0]), float(ex[2] - outline[:, 0].max()))
    return [s for s in parts if s is not None], row, corners


def _closure(fp: np.ndarray, walls: list, ends: list, warnings: list) -> list[dict]:
    """Per footprint corner: interior angle and the gaps between the neighbouring walls at
    the base and the top (plan distance), with a warning beyond CLOSURE_WARN_M."""
    n = len(fp)
    closure = []
    for k in range(n):
        prev, nxt = ends[k - 1], ends[k]
        gap_base = float(np.linalg.norm(prev[1] - nxt[0]))
        gap_top = float(np.linalg.norm((prev[3] - nxt[2])[:2]))
        d1, d2 = fp[k] - fp[k - 1], fp[(k + 1) % n] - fp[k]
        angle = 180.0 - math.degrees(math.atan2(d1[0] * d2[1] - d1[1] * d2[0], d1 @ d2))
        closure.append(
            {
                "corner": k,
                "E": float(fp[k][0]),
                "N": float(fp[k][1]),
                "interior_angle_deg": angle,
                "walls": [walls[k - 1]["name"], walls[k]["name"]],
                "gap_base_m": gap_base,
                "gap_top_m": gap_top,
            }
        )
        if max(gap_base, gap_top) > CLOSURE_WARN_M:
            warnings.append(
                f"walls '{walls[k - 1]['name']}' and '{walls[k]['name']}' miss each other at corner "
                f"{k} by {gap_base:.3f} m at the base and {gap_top:.3f} m at the top"
            )
    return closure


def _flat_roof(building: Building, fp: np.ndarray, rasters: dict, texturing: _Texturing):
    """(surfaces, report dict) of the flat roof at base + height: plan (E, N) as its (X, Y),
    or, for a roof facade with a surveyed plane, the projection into that plane."""
    top = building.base + building.height
    raster = rasters.get(building.roof_facade) if building.roof_facade else None
    plane = raster.plane if raster is not None else None
    if plane is None:
        frame = _Frame(np.array([0.0, 0.0, top]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]))
        outline = fp.copy()
    else:
        # facade (X, Y) of the roof plane -> the point at Z = top that projects onto it
        o, x, y, nn = (np.asarray(getattr(plane, a), float) for a in ("origin", "x_axis", "y_axis", "normal"))
        if abs(nn[2]) < 0.5:
            raise SettingsError(
                f"{building.source or '[building]'}: roof facade '{building.roof_facade}' has a "
                f"surveyed plane inclined {plane.inclination_deg:.0f} deg; a flat roof needs a "
                "near-horizontal one"
            )
        frame = _Frame(
            o + (top - o[2]) / nn[2] * nn, x - x[2] / nn[2] * nn, y - y[2] / nn[2] * nn, np.array([0, 0, 1.0])
        )
        outline = plane.to_plane(np.column_stack([fp, np.full(len(fp), top)]))[0]
    tris = [outline[t] for t in triangulate(outline)]
    parts, info = _textured(
        "roof", "roof", "roof", tris, frame, raster, texturing, unique_name("roof", texturing.names)
    )
    roof = {"facade": building.roof_facade, "Z_m": top, "area_m2": abs(signed_area(fp)), **info}
    return [s for s in parts if s is not None], roof


def _local_origin(surfaces: list, base: float) -> np.ndarray:
    """(3,) origin the mesh formats subtract: zeros, or for survey coordinates the whole
    metre south-west of the building on its base, so the formats hold small numbers."""
    allv = np.vstack([s.vertices for s in surfaces])
    if np.abs(allv[:, :2]).max() > LOCAL_ORIGIN_LIMIT or abs(base) > LOCAL_ORIGIN_LIMIT:
        return np.array([math.floor(allv[:, 0].min()), math.floor(allv[:, 1].min()), base])
    return np.zeros(3)
