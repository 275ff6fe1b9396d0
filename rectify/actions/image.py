"""``rectify image``: the photo-plane of one photo -- its output grid, one resampling, and
its products (GeoTIFF, views, DXF, reports) -- from control points (:func:`rectify_photo`)
or from lines or measured distances (:func:`rectify_image`)."""

from __future__ import annotations

import dataclasses
import functools
import importlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from rectify.actions.inputs import GeometricInputs, PhotoInputs
from rectify.actions.solve import geometric_solution, raster_solve_settings
from rectify.errors import SettingsError
from rectify.formats import photo as photo_io
from rectify.grid import OutputGrid, auto_extent
from rectify.gsd_map import gsd_map
from rectify.report import photo_note_lines, raster_report, with_extra, with_products
from rectify.resample.resampler import Resampler, decode_scale
from rectify.resample.sampling import DEFAULT_INTERPOLATION
from rectify.settings import OutputFormat, RasterSettings, SolveSettings
from rectify.solution import Solution, solve
from rectify.spatial.control3d import relief_for_solution
from rectify.spatial.relief import raster_grid as relief_raster_grid
from rectify.writers.float_tif import relief_geotiff_from_section
from rectify.writers.products import product_warnings, write_resampled
from rectify.writers.report_relief import relief_html

TILE = 1024  # output pixels per tile side: maps and one tile stay small next to the photo


def output_grid(solution: Solution, raster: RasterSettings, gsd_m: float):
    """The OutputGrid of a solved photo: the given extent, or the automatic one (what the
    photo sees, clipped to the control and check points plus a margin)."""

    extent = raster.extent
    if extent is None:
        # Check points count too: a surveyor wants to see them on the delivered raster.
        measured = np.vstack([solution.points.XY("control"), solution.points.XY("check")])
        extent = auto_extent(solution.surface, solution.camera, measured, margin=raster.margin)
    return OutputGrid.from_extent(*extent, gsd=gsd_m, force=raster.force)


def _decoded(inputs: PhotoInputs) -> photo_io.Photo:
    """The decoded photo of ``inputs``; SettingsError when only its header was read."""
    if inputs.photo is None:
        raise SettingsError("resampling needs the decoded photo: load_inputs(..., image_path=...)")
    return inputs.photo


def photo_resampler(inputs: PhotoInputs, solution: Solution, grid, raster: RasterSettings) -> Resampler:
    """The :class:`rectify.resample.resampler.Resampler` of one solved photo (decoded) onto ``grid``."""
    camera = solution.camera if solution.camera.calibrated else None
    return resampler_of(_decoded(inputs), camera, solution.surface, grid, raster)


def resampler_of(photo: photo_io.Photo, camera, surface, grid, raster: RasterSettings, kind=Resampler) -> Resampler:
    """A resampler of class ``kind`` of the decoded ``photo`` through ``surface`` onto ``grid``,
    with the raster's interpolation and antialias."""
    return kind(
        photo.image,
        camera,
        surface,
        grid,
        raster.interpolation or DEFAULT_INTERPOLATION,
        raster.antialias.resampler_value,
        decoded_scale=photo.scale,
        photo_size=(photo.width, photo.height),
    )


def write_photo_plane(out_dir, stem: str, resampler, grid, report: dict, raster: RasterSettings, **products) -> dict:
    """Resample once in tiles and write the products (:func:`rectify.writers.products.write_resampled`,
    ``products`` its keyword arguments); return ``report`` with the files written and the warnings."""
    files, _, valid = write_resampled(out_dir, stem, resampler, grid, report, raster, tile=TILE, **products)
    return with_products(report, files[len(report["raster"]["files"]) :], product_warnings(valid, raster))


def resample_photo(inputs: PhotoInputs, solution: Solution, grid, raster: RasterSettings, progress=None):
    """Resample one solved photo onto ``grid`` (one interpolation, tile by tile).

    Returns (data (H, W[, C]) photo dtype, valid (H, W) bool, resampler). ``progress`` is
    an optional callable(done_rows, total_rows).
    """
    resampler = photo_resampler(inputs, solution, grid, raster)
    data, valid = resampler.empty_output()
    resampler.fill(data, valid, TILE, progress=progress)
    return data, valid, resampler


def rectify_photo(
    inputs: PhotoInputs,
    out_dir,
    raster: RasterSettings = RasterSettings(),
    solve_settings: SolveSettings = SolveSettings(),
    *,
    elements=None,
    stem: str | None = None,
    progress=None,
) -> dict:
    """Solve, resample once and write the photo-plane of one photo; return the report.

    Writes into ``out_dir``, named after the photo's stem (see :func:`write_products`).
    A "k x GSD" tolerance of ``solve_settings`` refers to the raster's GSD. ``elements``
    (rectify.elements.Elements or None) go into the DXF, GeoJSON and Shapefile.
    ``progress`` is an optional callable(done_rows, total_rows).
    """
    if inputs.points is None:
        raise SettingsError("rectify_photo needs control points; see geometric_solution for lines or distances")
    settings, gsd = raster_solve_settings(raster, solve_settings)
    solution = solve(
        inputs.points, inputs.camera, inputs.image_size, settings, image_info=inputs.image_info, locate=inputs.locate
    )
    return rectify_solution(inputs, solution, out_dir, raster, gsd, elements=elements, stem=stem, progress=progress)


def rectify_solution(
    inputs: PhotoInputs,
    solution: Solution,
    out_dir,
    raster: RasterSettings,
    gsd: float,
    *,
    elements=None,
    stem: str | None = None,
    progress=None,
    extra_report: dict | None = None,
) -> dict:
    """Grid, resample once, and write the products of an already solved photo.

    ``extra_report`` keys are added to the report (a geometric rectification's details).
    """
    grid = output_grid(solution, raster, gsd)
    stem = stem or os.path.splitext(os.path.basename(inputs.image_info.get("path") or _decoded(inputs).path))[0]
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="rectify-decode") as pool:
        decoding = None if inputs.photo is not None else pool.submit(decode_for_output, inputs, solution, grid, raster)
        # meanwhile (libjpeg releases the GIL): the GSD map, the relief section and the writers'
        # heavy imports, these last (the decode's own start needs the GIL for a moment)
        gmap = gsd_map(solution.camera, solution.surface, grid)
        relief = relief_for_solution(solution, grid.extent, elements)
        prefetch_imports(
            *(["rasterio"] if OutputFormat.TIF in raster.formats else []), *(["ezdxf"] if raster.dxf else [])
        )
        if decoding is not None:
            inputs = decoding.result()
    resampler = photo_resampler(inputs, solution, grid, raster)
    report = with_extra(
        raster_report(solution, grid, raster, stem, gmap, relief=relief, reduced_by=resampler.level_factor),
        extra_report,
    )
    report = _with_decoder_notes(report, inputs, solution)
    side = _relief_raster_writer(out_dir, stem, grid, relief, raster)
    report = with_products(report, [f"{stem}.relief.tif"] if side else [])
    # The GeoTIFF is compressed band by band while the next band is resampled (rectify.writers.products).
    return write_photo_plane(
        out_dir,
        stem,
        resampler,
        grid,
        report,
        raster,
        progress=progress,
        side_writers=side,
        elements=elements,
        photo=_decoded(inputs).image,
        camera=resampler.camera,
        gsd=gmap,
        extra_sections=(relief_html(relief, elements),),
    )


def _with_decoder_notes(report: dict, inputs: PhotoInputs, solution: Solution) -> dict:
    """The report with what the decoder said about the photo (libjpeg's warnings) when it
    was decoded after the solve (:func:`decode_for_output`), as the solve's notes say them."""
    known = set(solution.image_info.get("notes", ()))
    new = photo_note_lines(inputs.image_info.get("path"), [n for n in _decoded(inputs).notes if n not in known])
    return dict(report, notes=list(report["notes"]) + new) if new else report


def prefetch_imports(*modules: str) -> None:
    """Import heavy third-party dependencies (ezdxf for the DXF, about 0.3-0.5 s; rasterio
    for the GeoTIFF; trimesh for a batch's model step) one after the other in a daemon
    thread, so that they load while other work releases the GIL (the photo's decode and
    resampling, a batch's facades); the user's own import then finds its module loaded, or
    waits for it. One thread, not one each: fewer threads contending for the GIL."""

    def load():
        for module in modules:
            try:
                importlib.import_module(module)
            except ImportError:  # the writer's own import says what to install
                pass

    if modules:
        threading.Thread(target=load, daemon=True, name=f"import {', '.join(modules)}").start()


def decode_for_output(inputs: PhotoInputs, solution: Solution, grid, raster: RasterSettings) -> PhotoInputs:
    """``inputs`` with its photo decoded at the coarsest JPEG scale the output allows
    (:func:`rectify.resample.resampler.decode_scale`: 1/2, 1/4 or 1/8 when every output pixel covers
    at least that many photo pixels; in full otherwise, and for PNG and TIFF)."""
    path = inputs.image_info.get("path")
    if path is None:
        raise SettingsError("rectifying needs the photo: load_inputs(..., image_path=...)")
    camera = solution.camera if solution.camera.calibrated else None
    scale = decode_scale(camera, solution.surface, grid, inputs.image_size, raster.antialias.resampler_value)
    return dataclasses.replace(inputs, photo=photo_io.read_photo(path, scale=scale))


def _relief_raster_writer(out_dir, stem: str, grid, relief: dict, raster: RasterSettings) -> list:
    """[the writer of ``<stem>.relief.tif``] beside the GeoTIFF when the pose is known
    (rectify.spatial.relief), on a coarse grid over the raster's extent; [] when it is not written."""
    if OutputFormat.TIF not in raster.formats or not relief.get("pose_known"):
        return []
    path = os.path.join(out_dir, f"{stem}.relief.tif")
    return [
        functools.partial(
            relief_geotiff_from_section, path, relief_raster_grid(grid), relief, crs_name=f"facade {stem}"
        )
    ]


def rectify_image(
    inputs: PhotoInputs,
    out_dir,
    raster: RasterSettings = RasterSettings(),
    solve_settings: SolveSettings = SolveSettings(),
    *,
    geometric: GeometricInputs | None = None,
    elements=None,
    stem: str | None = None,
    progress=None,
) -> dict:
    """``rectify image``: the photo-plane of one photo from its control points
    (:func:`rectify_photo`) or, given ``geometric``, from lines or measured distances
    (:func:`geometric_solution`, the report with its ``geometric`` section); return the report."""
    if geometric is None:
        return rectify_photo(inputs, out_dir, raster, solve_settings, elements=elements, stem=stem, progress=progress)
    settings, gsd = raster_solve_settings(raster, solve_settings)
    solution, extra = geometric_solution(inputs, geometric, settings)
    return rectify_solution(
        inputs, solution, out_dir, raster, gsd, elements=elements, stem=stem, progress=progress, extra_report=extra
    )
