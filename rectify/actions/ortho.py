"""The library action behind ``rectify ortho``: a true facade orthophoto from a mesh (+ photo)
or a coloured point cloud, with its report, and the writing of its outputs.

:func:`make_ortho` does all the work and writes nothing, so every error a user can cause
(a plane from collinear points, data that does not cover the extent, control points off
the mesh, an empty or corrupt file) is raised before a file exists (and a bad option when
its :class:`rectify.settings.OrthoSettings` is made); :func:`write_ortho` then writes,
through the products writer of ``rectify image`` (:func:`rectify.writers.products.write_products`),
the GeoTIFF (RGB + alpha) with its world file, the depth raster (float32, metres off the
plane), the density raster for a cloud, the PNG view with its world file, the DXF
photo-plane drawing (PNG underlay on the orthophoto's grid), and the JSON and HTML reports
(:func:`rectify.report.ortho_report`), each under a temporary name renamed when complete.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rectify.bounds import MAX_IMAGE_SIDE_PX, MAX_SITE_M, bound_text
from rectify.camera import BrownCamera
from rectify.errors import PointsError, SettingsError
from rectify.formats.camera_files import read_camera
from rectify.formats.cloud import DEFAULT_CHUNK, cloud_info, iter_cloud
from rectify.formats.mesh import MeshData, read_mesh
from rectify.formats.photo import display_to_raw, read_photo
from rectify.formats.points3d import Point3D, read_points_3d
from rectify.grid import OutputGrid, pixel_count_text
from rectify.ortho.cloud import cloud_ortho
from rectify.ortho.control import enh_of
from rectify.ortho.frame import fit_plane_robust, orient_plane, plane_from_three
from rectify.ortho.mesh import OrthoRaster, mesh_ortho, surface_depth
from rectify.ortho.settings import ORTHO_FORMATS, OrthoSettings, PlaneMode
from rectify.quality import residual_stats
from rectify.report import ortho_report
from rectify.settings import PointsFrame, RasterSettings, SolveSettings
from rectify.spatial.facade_plane import FacadePlane, fit_facade_plane
from rectify.spatial.pose import Resection, resect
from rectify.writers.products import FloatRaster, GeoTiffLabels, write_products
from rectify.writers.report_ortho import ortho_html

__all__ = ["OrthoResult", "make_ortho", "write_ortho", "facade_ortho", "OFF_SURFACE_M"]

#: Control points farther than this from the mesh/cloud surface (along the normal) are
#: not on it; when all are, the points and the 3D data are in different systems.
OFF_SURFACE_M = 0.5
#: The data must cover the extent to within this many output pixels at each side.
COVER_TOL_PX = 2.0
#: Longest side of an orthophoto, pixels, whatever ``--force`` says (the largest image side
#: a reader accepts).
MAX_SIDE_PX = MAX_IMAGE_SIDE_PX


@dataclass(frozen=True, eq=False)
class OrthoResult:
    """raster : OrthoRaster; plane : FacadePlane; report : JSON-ready dict;
    resection : Resection or None."""

    raster: OrthoRaster
    plane: FacadePlane
    report: dict
    resection: Resection | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)


# ---------------------------------------------------------------------- the frame
def _parse_plane(text: str, points, source: str) -> FacadePlane:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) == 3:
        P = enh_of(points or (), parts, source)
        return plane_from_three(*P, names=parts, source=source)
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        nums = []
    if len(nums) != 9 or not all(math.isfinite(v) for v in nums):
        raise SettingsError(
            f"--plane {text!r}: give three point ids of --points (P1,P2,P3) or three E,N,H "
            "triples as nine numbers E1,N1,H1,E2,N2,H2,E3,N3,H3"
        )
    if not all(abs(v) <= MAX_SITE_M for v in nums):
        raise SettingsError(
            f"--plane {text!r}: E, N, H must lie within ±{bound_text(MAX_SITE_M, 'm')} (site coordinates); "
            "give the three points in the system of the mesh or cloud"
        )
    P = np.array(nums).reshape(3, 3)
    return plane_from_three(*P, source="--plane")


def _sample_surface(data, settings: OrthoSettings, n: int = 200_000):
    """(points (m, 3), towards or None) for a plane fit: area-weighted face centroids and the
    mean outward normal of a mesh, or a subsample of the cloud (no side known)."""
    if isinstance(data, MeshData):
        V, F = data.vertices, data.faces
        cr = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        area = np.linalg.norm(cr, axis=1)
        rng = np.random.default_rng(0)
        k = rng.choice(len(F), size=min(n, len(F)), p=area / area.sum()) if area.sum() > 0 else np.arange(len(F))
        return V[F[k]].mean(axis=1), ("direction", cr.sum(axis=0))
    pts, seen = [], 0
    info = cloud_info(data)
    step = max(1, info.count // n)
    for xyz, _ in iter_cloud(data, _chunk(settings)):
        pts.append(xyz[(np.arange(len(xyz)) + seen) % step == 0])
        seen += len(xyz)
    return np.concatenate(pts), None


def _frame(settings: OrthoSettings, points, data, notes: list) -> FacadePlane:
    if settings.plane_mode is PlaneMode.PLANE:
        return _parse_plane(settings.plane or "", points, settings.points or "--plane")
    if settings.plane_mode is PlaneMode.FROM_POINTS:
        use = [p for p in points if p.role != "off"]
        uv = [p.uv for p in use]
        return fit_facade_plane(
            np.array([p.enh for p in use]),
            None if any(u is None for u in uv) else np.array(uv),
            ids=[p.id for p in use],
            source=settings.points or "",  # set: the settings require points for a plane from them
        )
    P, towards = _sample_surface(data, settings)
    if towards is None:
        notes.append(
            "the plane was fitted to the cloud, which does not say which side is outside: X has a "
            "positive East component; give --plane P1,P2,P3 to fix the frame"
        )
    return fit_plane_robust(P, source=settings.source, towards=towards)


# ---------------------------------------------------------------------- grid and coverage
def _data_bounds_xy(plane: FacadePlane, data, settings) -> tuple[np.ndarray, np.ndarray]:
    """(min (3,), max (3,)) of the data in the facade frame (X, Y, Z)."""
    if isinstance(data, MeshData):
        XY, Z = plane.to_plane(data.vertices)
        F = np.column_stack([XY, Z])
        return F.min(axis=0), F.max(axis=0)
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for xyz, _ in iter_cloud(data, _chunk(settings)):
        XY, Z = plane.to_plane(xyz)
        F = np.column_stack([XY, Z])
        lo, hi = np.minimum(lo, F.min(axis=0)), np.maximum(hi, F.max(axis=0))
    return lo, hi


def _grid(settings, plane, data, source: str) -> OutputGrid:
    gsd = settings.gsd()
    lo, hi = _data_bounds_xy(plane, data, settings)
    if settings.raster.extent is None:
        extent = (lo[0], lo[1], hi[0], hi[1])
    else:
        extent = settings.raster.extent
        tol = COVER_TOL_PX * gsd
        outside = (
            extent[0] < lo[0] - tol or extent[1] < lo[1] - tol or extent[2] > hi[0] + tol or extent[3] > hi[1] + tol
        )
        if settings.require_cover and outside:
            raise SettingsError(
                f"{source} does not cover the extent X {extent[0]:g}..{extent[2]:g}, Y {extent[1]:g}..{extent[3]:g} m: "
                f"in this facade frame it spans X {lo[0]:.2f}..{hi[0]:.2f}, Y {lo[1]:.2f}..{hi[1]:.2f} m; give an "
                "--extent inside it, or check the plane (--plane) and that the data is the facade's"
            )
    _check_sides(extent, gsd, "--extent" if settings.raster.extent is not None else source)
    return OutputGrid.from_extent(*extent, gsd, max_pixels=settings.max_pixels, force=settings.raster.force)


def _check_sides(extent, gsd: float, given_by: str) -> None:
    """SettingsError naming ``given_by`` (the data's file or ``--extent``) when a side of the
    grid would exceed :data:`MAX_SIDE_PX`, whatever ``--force`` says: the orthophoto is made
    in memory whole, and such a side means a stray point or a wrong unit, not a facade."""
    x0, y0, x1, y1 = (float(v) for v in extent)
    w, h = (x1 - x0) / gsd, (y1 - y0) / gsd
    if max(w, h) <= MAX_SIDE_PX:
        return
    what = "the extent" if given_by == "--extent" else f"{given_by}: the data"
    raise SettingsError(
        f"{what} spans X {x0:.4g}..{x1:.4g}, Y {y0:.4g}..{y1:.4g} m in the facade frame: "
        f"{pixel_count_text(w)} x {pixel_count_text(h)} px at GSD {gsd:g} m, over {MAX_SIDE_PX:.0e} px a side even "
        "with --force; remove stray points far from the facade, or give a larger GSD or a smaller --extent"
    )


def _surface_check(points, plane: FacadePlane, grid: OutputGrid, depth: np.ndarray, source: str | None) -> list[dict]:
    """Distance of each point from the surface along the normal; PointsError when all
    points are off it by more than OFF_SURFACE_M (different coordinate systems)."""
    if not points:
        return []
    ENH = np.array([p.enh for p in points])
    XY, Z = plane.to_plane(ENH)
    cr = np.rint(grid.xy_to_colrow(XY)).astype(np.int64)
    inside = (cr[:, 0] >= 0) & (cr[:, 0] < grid.width) & (cr[:, 1] >= 0) & (cr[:, 1] < grid.height)
    off = np.full(len(points), np.nan)
    off[inside] = Z[inside] - depth[cr[inside, 1], cr[inside, 0]]
    far = ~(np.abs(off) <= OFF_SURFACE_M)
    if far.all():
        med = np.nanmedian(np.abs(off)) if np.isfinite(off).any() else float(np.abs(Z).max())
        raise PointsError(
            f"{source}: none of the {len(points)} points lies on the surface of the 3D data (typically "
            f"{med:.2f} m off it, or outside it): the points and the mesh/cloud are not in the same "
            "coordinate system; transform one into the other's system"
        )
    return [{"id": p.id, "off_surface_m": None if not np.isfinite(o) else float(o)} for p, o in zip(points, off)]


# ---------------------------------------------------------------------- photo
def _resect_photo(settings, points, plane) -> tuple[Resection, np.ndarray, BrownCamera, dict]:
    photo = read_photo(settings.photo)
    w, h = photo.width, photo.height
    camera = read_camera(settings.camera, (w, h)).fit_to_image(w, h, photo=str(settings.photo))
    marked = [p for p in points if p.uv is not None and p.role != "off"]
    ctrl = [p for p in marked if p.role == "control"]
    check = [p for p in marked if p.role == "check"]
    if len(ctrl) < 4:
        raise PointsError(
            f"{settings.points}: {len(ctrl)} control points have x_px, y_px; the photo's pose needs "
            "at least 4 (6 or more for the blunder test)"
        )

    def frame_uv(pts):
        uv = np.array([p.uv for p in pts], float).reshape(-1, 2)
        if settings.points_frame is PointsFrame.DISPLAY and photo.exif_orientation != 1:
            uv = display_to_raw(uv, photo.exif_orientation, w, h)
        return uv

    def xyz(pts):
        XY, Z = plane.to_plane(np.array([p.enh for p in pts]))
        return np.column_stack([XY, Z])

    res = resect(xyz(ctrl), frame_uv(ctrl), camera, [p.id for p in ctrl], alpha=settings.solve.alpha)
    info = res.to_dict()
    if check:
        v = res.object_residuals(xyz(check), frame_uv(check), [p.id for p in check])
        info["check"] = [{"id": p.id, "residual_m": float(np.hypot(*r))} for p, r in zip(check, v)]
        info["statistics_check"] = residual_stats(v)
    image = photo.image
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if image.dtype != np.uint8:
        image = (
            (image / 257.0).round().astype(np.uint8)
            if image.dtype == np.uint16
            else np.clip(image, 0, 255).astype(np.uint8)
        )
    info["photo"] = {"path": photo.path, "width": w, "height": h, "camera": camera.name}
    return res, image, camera, info


# ---------------------------------------------------------------------- action
def _chunk(settings: OrthoSettings) -> int:
    return DEFAULT_CHUNK if settings.chunk_points is None else settings.chunk_points


def _pose_photo(settings: OrthoSettings, points, plane: FacadePlane, given: bool):
    """(plane, resection, photo (h, w, 3) uint8, resection section) of ``settings.photo``;
    the frame turned to face the camera when it came from a fit (a plane from ``--plane`` or
    the caller that faces away is an error)."""
    res, photo, _, info = _resect_photo(settings, points, plane)
    if res.pose.distance_m < 0:  # the frame's normal points away from the camera
        if given:
            raise SettingsError(
                f"--plane {settings.plane}: the photo was taken from the other side of this "
                "plane; give the points as bottom-left, bottom-right, top-left seen from outside"
            )
        plane = orient_plane(plane, plane.to_world(np.array([res.pose.C[:2]]), np.array([res.pose.C[2]]))[0])
        res, photo, _, info = _resect_photo(settings, points, plane)
    return plane, res, photo, info


def make_ortho(settings: OrthoSettings, stem: str, frame: FacadePlane | None = None) -> OrthoResult:
    """Compute the orthophoto and its report (writes nothing); see the module docstring.

    stem : the name of its files (the report's ``raster.path`` is ``<stem>.tif``).
    frame : the facade frame, when the caller has it (a project's photo-plane: the plane of
        its points); required when, and only used when, ``settings.plane_mode`` is
        :attr:`PlaneMode.GIVEN`."""
    if (frame is not None) != (settings.plane_mode is PlaneMode.GIVEN):
        raise ValueError("make_ortho: pass the frame exactly when settings.plane_mode is PlaneMode.GIVEN")
    notes: list[str] = []
    points: tuple[Point3D, ...] = read_points_3d(settings.points) if settings.points else ()
    data = read_mesh(settings.mesh) if settings.mesh else settings.cloud
    if settings.cloud:
        cloud_info(settings.cloud)
    plane = frame if frame is not None else _frame(settings, points, data, notes)
    res = photo = info = None
    if settings.photo:
        given = settings.plane_mode in (PlaneMode.PLANE, PlaneMode.GIVEN)
        plane, res, photo, info = _pose_photo(settings, points, plane, given)
    grid = _grid(settings, plane, data, settings.source)
    if isinstance(data, MeshData):
        XY, Z = plane.to_plane(data.vertices)
        V = np.column_stack([XY, Z])
        zbuf, _ = surface_depth(V, data.faces, grid)
        surface = _surface_check(points, plane, grid, zbuf, settings.points)
        raster = mesh_ortho(
            V,
            data.faces,
            grid,
            photo=photo,
            pose=None if res is None else res.pose,
            colours=data.colours,
            visibility=settings.visibility,
            zbuf=zbuf,
        )
    else:
        raster, _ = cloud_ortho(iter_cloud(settings.cloud, _chunk(settings)), plane, grid, settings.fill_gap_px)
        surface = _surface_check(points, plane, grid, np.nan_to_num(raster.depth, nan=np.inf), settings.points)
    if raster.valid.mean() < 0.5:
        notes.append(f"only {100 * raster.valid.mean():.0f} % of the output has data")
    report = ortho_report(settings, plane, grid, raster, stem, resection=info, surface=surface, notes=notes)
    return OrthoResult(raster, plane, report, res, tuple(notes))


def write_ortho(result: OrthoResult, out_dir, stem: str, raster: RasterSettings) -> list[str]:
    """Write <stem>.tif (+ .tfw), <stem>.depth.tif, <stem>.density.tif (cloud), <stem>.png
    (+ .pgw), <stem>.dxf, <stem>.report.json and <stem>.report.html into out_dir (created),
    as ``raster`` (the settings' :attr:`OrthoSettings.raster`) asks; returns the file names
    in that order, as the written report lists them (``raster.files``)."""
    r, grid = result.raster, result.raster.grid
    labels = GeoTiffLabels(
        tags={
            "gsd_m": grid.gsd,
            "kind": "true orthophoto",
            "plane_origin_ENH": ",".join(f"{v:.4f}" for v in result.plane.origin),
        },
        crs_name=stem,
        world_file=True,
    )
    floats = [
        FloatRaster(
            ".depth.tif",
            ("depth off the facade plane (m)",),
            lambda rows: [r.depth[rows]],
            {"quantity": "depth, metres along the normal"},
        )
    ]
    if (density := r.density) is not None:
        floats.append(
            FloatRaster(
                ".density.tif",
                ("points per square metre",),
                lambda rows: [density[rows]],
                {"quantity": "point density"},
            )
        )
    return write_products(
        out_dir,
        stem,
        r.image,
        r.valid,
        grid,
        result.report,
        raster,
        extra_sections=(ortho_html(result.report),),
        labels=labels,
        floats=floats,
    )


def facade_ortho(
    out_dir,
    stem: str,
    *,
    frame: FacadePlane,
    mesh: str | None = None,
    cloud: str | None = None,
    photo: str | None = None,
    camera: str | None = None,
    points: str | None = None,
    points_frame: PointsFrame = PointsFrame.DISPLAY,
    gsd_m: float,
    extent=None,
) -> list[str]:
    """A project facade's true orthophoto in the frame of its photo-plane (``frame``: the plane
    of its E, N, H points), on the photo-plane's grid when ``extent`` is given (parts of it the
    data does not cover are nodata, not an error); writes
    :func:`write_ortho`'s files as ``<stem>.ortho.*`` and returns their names. A mesh is
    coloured from ``photo`` when one is given with its camera and points (3D, with pixels)."""
    coloured = bool(mesh and photo and camera and points)
    settings = OrthoSettings(
        mesh=mesh,
        cloud=cloud,
        photo=photo if coloured else None,
        camera=camera if coloured else None,
        points=points,
        points_frame=points_frame,
        plane_mode=PlaneMode.GIVEN,
        solve=SolveSettings(),
        raster=RasterSettings(gsd_m=gsd_m, extent=extent, formats=ORTHO_FORMATS),
        require_cover=False,
    )
    ortho_stem = f"{stem}.ortho"
    return write_ortho(make_ortho(settings, ortho_stem, frame=frame), out_dir, ortho_stem, settings.raster)
