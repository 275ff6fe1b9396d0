"""Facades that are not one plane, through the surface spine, one resampling each
(:class:`rectify.resample.general.SurfaceResampler`) and the products of a photo-plane:

- :func:`develop_image` (``rectify image --surface cylinder|cone``): the development of a
  curved wall -- the surface fitted to the control points, the camera resected on them, the
  GeoTIFF in the developed frame;
- :func:`rectify_stepped` (``rectify image --planes``): a wall with parts in front of it or
  set back, each shown orthographically at its depth, the wall behind a part nodata.
"""

from __future__ import annotations

import math
import os

import numpy as np

from rectify.actions.image import output_grid, resampler_of, write_photo_plane
from rectify.actions.inputs import PhotoInputs
from rectify.actions.solve import raster_solve_settings
from rectify.errors import SettingsError
from rectify.formats import photo as photo_io
from rectify.grid import OutputGrid
from rectify.gsd_map import gsd_map
from rectify.report import developed_report, raster_report
from rectify.resample.general import SurfaceResampler
from rectify.resample.resampler import decode_scale
from rectify.settings import RasterSettings, SolveSettings, SurfaceSettings
from rectify.solution import solve
from rectify.spatial.control3d import relief_for_solution, solution_pose
from rectify.spatial.development import Development, solve_development
from rectify.spatial.stepped import check_parts_extent, elements_on_parts, stepped_section, stepped_solution
from rectify.writers.report_relief import relief_html
from rectify.writers.report_surface import surface_html

__all__ = ["develop_image", "developed_grid", "developed_arc", "rectify_stepped"]

_ARC_SAMPLES = 3600


def _visible_box(dev: Development, XY: np.ndarray) -> tuple[float, float, float, float] | None:
    """(x0, y0, x1, y1) of the developed points the photo sees, sampled over the whole turn
    and the points' heights, on the branch of angles about the points (None: none seen)."""
    s = dev.surface
    theta = s.theta_centre + np.linspace(-math.pi, math.pi, _ARC_SAMPLES)
    _, h, _ = s.cylindrical(s.to_world(XY))
    hs = np.linspace(h.min(), h.max(), 9)
    T, Hh = np.meshgrid(theta, hs)
    dev_xy = s.develop(T.ravel(), Hh.ravel())
    ok = s.visible(dev_xy)
    if not ok.any():
        return None
    lo, hi = dev_xy[ok].min(axis=0), dev_xy[ok].max(axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def developed_grid(dev: Development, raster: RasterSettings, gsd: float) -> OutputGrid:
    """The developed output grid: ``raster.extent``, or the control and check points' box plus
    the margin, clipped (along the arc) to where the surface faces the camera."""
    extent = raster.extent
    if extent is None:
        XY = np.array([(r.X, r.Y) for r in dev.results], float)
        lo, hi = XY.min(axis=0), XY.max(axis=0)
        pad = raster.margin * float(max(hi - lo))
        x0, y0, x1, y1 = lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad
        seen = _visible_box(dev, XY)
        if seen is None:
            raise SettingsError("the photo sees no part of the fitted surface facing it: check the camera and points")
        if dev.fit.kind == "cylinder":  # along the arc only: the height is the points'
            x0, x1 = max(x0, seen[0]), min(x1, seen[2])
        extent = (x0, y0, x1, y1)
    return OutputGrid.from_extent(*extent, gsd=gsd, force=raster.force)


def developed_arc(dev: Development, gmap) -> dict:
    """The report's ``surface.developed``: the angles (degrees from the zero line) and the arc
    length at the axis point's radius (metres) over which the output shows the photo."""
    h, w = gmap.shape
    cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    t = gmap.transform
    XY = np.column_stack([(t.a * cols + t.c).ravel(), (t.e * rows + t.f).ravel()])
    seen = gmap.seen.ravel()
    out = {"max_incidence_deg": dev.surface.max_incidence_deg, "arc_deg": None, "arc_m": None}
    if seen.any():
        theta, _ = dev.surface.undevelop(XY[seen])
        a0, a1 = float(np.degrees(theta.min())), float(np.degrees(theta.max()))
        out.update(arc_deg=[a0, a1], arc_m=float(dev.fit.r0 * math.radians(a1 - a0)))
    return out


def _photo(inputs: PhotoInputs, camera, surface, grid, raster: RasterSettings) -> photo_io.Photo:
    """The decoded photo, a colour JPEG at the coarsest scale the output allows."""
    if inputs.photo is not None:
        return inputs.photo
    path = inputs.image_info.get("path")
    if path is None:
        raise SettingsError("resampling needs the photo: load_inputs(..., image_path=...)")
    scale = decode_scale(
        camera, surface, grid, inputs.image_size, raster.antialias.resampler_value, kind=SurfaceResampler
    )
    return photo_io.read_photo(path, scale=scale)


def develop_image(
    inputs: PhotoInputs,
    out_dir,
    raster: RasterSettings,
    solve_settings: SolveSettings,
    surface: SurfaceSettings,
    *,
    elements=None,
    stem: str | None = None,
    progress=None,
) -> dict:
    """Develop one photo of a cylinder or cone onto its developed frame; write the products
    into ``out_dir`` (as :func:`rectify.actions.image.rectify_photo`) and return the report.

    ``inputs.points`` must be read without a facade plane (``load_inputs(..., fit_plane=False)``).
    """
    if inputs.points is None:
        raise SettingsError(f"--surface {surface.kind} needs control points in E, N, H (--points)")
    settings, gsd = raster_solve_settings(raster, solve_settings)
    dev = solve_development(inputs.points, inputs.camera, inputs.image_size, settings, surface)
    grid = developed_grid(dev, raster, gsd)
    gmap = gsd_map(dev.camera, dev.surface, grid)
    photo = _photo(inputs, dev.camera, dev.surface, grid, raster)
    stem = stem or os.path.splitext(os.path.basename(inputs.image_info.get("path") or photo.path))[0]
    resampler = resampler_of(photo, dev.camera, dev.surface, grid, raster, SurfaceResampler)
    info = dict(inputs.image_info)
    report = developed_report(
        dev, settings, grid, raster, stem, gmap, inputs.image_size, info, developed_arc(dev, gmap)
    )
    report = dict(report, points_file=inputs.points.source)
    return write_photo_plane(
        out_dir,
        stem,
        resampler,
        grid,
        report,
        raster,
        progress=progress,
        elements=elements,
        photo=photo.image,
        camera=dev.camera,
        gsd=gmap,
        extra_sections=(surface_html(report["surface"]),),
    )


def rectify_stepped(
    inputs: PhotoInputs,
    out_dir,
    raster: RasterSettings,
    solve_settings: SolveSettings,
    parts,
    *,
    parts_source: str = "",
    elements=None,
    stem: str | None = None,
    progress=None,
) -> dict:
    """Rectify one photo of a stepped facade: the wall's photo-plane solved as usual, each of
    ``parts`` (:class:`rectify.surface.stepped.SteppedPart`) mapped by the camera pose at its
    depth, one resampling; the report's ``surface`` lists the parts (and the DXF draws them)."""
    if inputs.points is None:
        raise SettingsError("--planes needs control points (--points), best surveyed in E, N, H")
    settings, gsd = raster_solve_settings(raster, solve_settings)
    plain = solve(
        inputs.points, inputs.camera, inputs.image_size, settings, image_info=inputs.image_info, locate=inputs.locate
    )
    solution = stepped_solution(plain, tuple(parts))
    grid = output_grid(plain, raster, gsd)
    check_parts_extent(parts, grid.extent, parts_source)
    surface = solution.stepped
    assert surface is not None  # stepped_solution sets it
    gmap = gsd_map(solution.camera, surface, grid)
    relief = relief_for_solution(solution, grid.extent, elements_on_parts(elements, surface), solution_pose(plain))
    photo = _photo(inputs, solution.camera, surface, grid, raster)
    stem = stem or os.path.splitext(os.path.basename(inputs.image_info.get("path") or photo.path))[0]
    resampler = resampler_of(photo, solution.camera, surface, grid, raster, SurfaceResampler)
    report = raster_report(solution, grid, raster, stem, gmap, relief=relief, reduced_by=resampler.level_factor)
    section = stepped_section(solution)
    report = dict(report, surface=section, warnings=list(report["warnings"]) + section["overlaps"])
    return write_photo_plane(
        out_dir,
        stem,
        resampler,
        grid,
        report,
        raster,
        progress=progress,
        elements=elements,
        photo=photo.image,
        camera=solution.camera,
        gsd=gmap,
        extra_sections=(surface_html(section), relief_html(relief, elements)),
    )
