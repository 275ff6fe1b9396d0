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

:mod:`rectify.model.texturing` cuts each surface into its textured and grey parts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from rectify.errors import SettingsError
from rectify.geometry import signed_area
from rectify.model import TextureFormat
from rectify.model.building import Building, check_wall_plane, fit_footprint, point_on_plane, triangulate
from rectify.model.names import safe_name, unique_name
from rectify.model.raster import GREY_BGR, FacadeRaster, as_facade_raster
from rectify.model.scene import Model, Surface
from rectify.model.texturing import Frame, Texturing, textured_surfaces

#: Default largest texture side, pixels (GPUs and SketchUp handle 8192).
MAX_TEXTURE_PX = 8192
#: Plan coordinates beyond this (metres) are moved to a local origin by the exporters,
#: since float32 vertex positions hold only ~0.5 m at 5e6 m (a UTM northing).
LOCAL_ORIGIN_LIMIT = 1.0e4
#: A closure gap larger than this (metres) is reported as a warning.
CLOSURE_WARN_M = 0.05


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
    texturing = Texturing(max_texture_px, texture_format, grey_bgr, set())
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
    frame = Frame(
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
    frame = Frame(np.array([fp_i[0], fp_i[1], base]) - x0 * t, t, up, np.array([t[1], -t[0], 0.0]))
    outline = (
        np.asarray(wall.outline)
        if wall is not None and wall.outline
        else np.array([[x0, 0.0], [x0 + L, 0.0], [x0 + L, h], [x0, h]])
    )
    P = [np.array([*fp_i, base]), np.array([*fp_j, base])]
    return frame, outline, (P[0], P[1], P[0] + h * up, P[1] + h * up)


def _wall(
    building: Building, k: int, fp: np.ndarray, rasters: dict, planes: dict, texturing: Texturing, warnings: list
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
    parts, info = textured_surfaces(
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


def _flat_roof(building: Building, fp: np.ndarray, rasters: dict, texturing: Texturing):
    """(surfaces, report dict) of the flat roof at base + height: plan (E, N) as its (X, Y),
    or, for a roof facade with a surveyed plane, the projection into that plane."""
    top = building.base + building.height
    raster = rasters.get(building.roof_facade) if building.roof_facade else None
    plane = raster.plane if raster is not None else None
    if plane is None:
        frame = Frame(np.array([0.0, 0.0, top]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]))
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
        frame = Frame(
            o + (top - o[2]) / nn[2] * nn, x - x[2] / nn[2] * nn, y - y[2] / nn[2] * nn, np.array([0, 0, 1.0])
        )
        outline = plane.to_plane(np.column_stack([fp, np.full(len(fp), top)]))[0]
    tris = [outline[t] for t in triangulate(outline)]
    parts, info = textured_surfaces(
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
