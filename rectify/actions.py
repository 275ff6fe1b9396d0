"""Library actions behind the CLI and the app: load inputs, solve, rectify.

Each subcommand calls one of these; they hold the order of the pipeline
(load -> camera -> estimate -> quality -> resample -> write) and nothing else.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from rectify import geometric as geo
from rectify.camera import BrownCamera
from rectify.errors import InputFileError, SettingsError
from rectify.formats import photo as photo_io
from rectify.formats import read_points
from rectify.formats.camera_files import read_camera
from rectify.formats.dxf_elements import read_dxf_elements
from rectify.formats.geojson import write_geojson
from rectify.formats.lines_csv import read_distances, read_lines
from rectify.formats.photo import lines_to_raw, pixels_to_raw, points_to_raw
from rectify.formats.points_csv import read_pixels
from rectify.formats.report_json import Report, grid_from_report, read_report, underlay_from_report
from rectify.formats.shapefile import write_shapefile
from rectify.formats.world_file import read_world_file, world_file_path
from rectify.grid import OutputGrid, auto_extent
from rectify.gsd_map import gsd_map
from rectify.points import PointSet
from rectify.report import geometric_section, photo_note_lines, raster_report, with_products
from rectify.resample.resampler import Resampler, decode_scale
from rectify.resample.sampling import DEFAULT_INTERPOLATION
from rectify.settings import (
    OutputFormat,
    PointsFrame,
    RasterSettings,
    SolveSettings,
    choice,
)
from rectify.solve import Solution, solve
from rectify.spatial.control3d import relief_for_solution
from rectify.spatial.relief import raster_grid as relief_raster_grid
from rectify.targets.run import points_from_targets
from rectify.writers.dxf import write_facade_dxf
from rectify.writers.float_tif import relief_geotiff_from_section
from rectify.writers.products import product_warnings, write_resampled
from rectify.writers.report_relief import relief_html

#: Frames a points file can be in (:class:`rectify.settings.PointsFrame`). "display": as a
#: viewer shows the photo (EXIF orientation applied) — what a person marking points saw,
#: the default; "raw": the stored pixel grid, in which the calibration is defined.
POINT_FRAMES = tuple(PointsFrame)
TILE = 1024  # output pixels per tile side: maps and one tile stay small next to the photo


@dataclass(frozen=True)
class PhotoInputs:
    """Everything read from disk for one photo, converted to the raw sensor frame.

    points : PointSet in raw photo pixels (None for a geometric rectification, which has
    no control points); camera : BrownCamera | None (not yet fitted to
    the photo size); image_size : raw (width, height); photo : decoded Photo or None;
    locate : (id, u, v) raw pixels to locate, or None; image_info : path, orientation and
    the frame the points were given in, for the report.
    """

    points: PointSet | None
    camera: BrownCamera | None
    image_size: tuple[int, int]
    photo: object | None = None
    locate: list[tuple[str, float, float]] | None = None
    image_info: dict = field(default_factory=dict)


def load_inputs(
    points_path,
    camera_spec=None,
    *,
    image_path=None,
    size=None,
    locate_path=None,
    decode_image: bool = True,
    points_frame: str = "display",
    auto_targets=None,
) -> PhotoInputs:
    """Read the points, the camera and the photo (or its size) of one facade photo.

    points_frame : "display" (default) or "raw", the frame the pixel coordinates of the
        points and locate files are in; display-frame points are rotated into the raw
        frame using the photo's EXIF orientation (a no-op for photos without one).
    decode_image : False reads only the photo's header (size, orientation).
    auto_targets : a :class:`rectify.targets.run.AutoTargets` instead of ``points_path``: the
        control points are measured on the photo (decoded for it in any case); the report's
        ``image.targets`` says how many were found automatically and which were not used.
    Inputs are only read, never modified.
    """
    points_frame = choice(PointsFrame, points_frame, "points frame")
    if image_path is None and size is None:
        raise SettingsError("give the photo (--image PHOTO) or its size (--size WIDTHxHEIGHT)")
    photo = None
    orientation, notes = 1, ()
    if image_path is not None:
        if decode_image:
            photo = photo_io.read_photo(image_path)
            width, height, orientation, notes = photo.width, photo.height, photo.exif_orientation, photo.notes
        else:
            width, height, orientation, notes = photo_io.read_header_notes(image_path)
        if size is not None and tuple(size) != (width, height):
            raise SettingsError(
                f"--size {size[0]}x{size[1]} does not match the photo {image_path} "
                f"({width}x{height}); leave --size out when the photo is given"
            )
    else:
        width, height = (int(x) for x in size)

    camera = None if camera_spec is None else read_camera(camera_spec, image_size=(width, height))
    targets = None
    if auto_targets is not None:
        if image_path is None:
            raise SettingsError("targets are measured on the photo: give it (--image PHOTO)")
        points, targets = points_from_targets(
            photo or photo_io.read_photo(image_path), auto_targets, camera, frame=points_frame
        )  # raw pixels
    else:
        points = None if points_path is None else read_points(points_path)
    locate = read_pixels(locate_path) if locate_path else None
    if points_frame == "display" and orientation != 1:
        points = points if auto_targets is not None else points and points_to_raw(points, orientation, width, height)
        locate = locate and pixels_to_raw(locate, orientation, width, height)
    info = {
        "path": None if image_path is None else os.fspath(image_path),
        "exif_orientation": int(orientation),
        "points_frame": points_frame,
    }
    if targets is not None:
        info["targets"] = targets
    if notes:  # what reading the photo noticed (a broken EXIF block, decoder messages): the report's notes
        info["notes"] = list(notes)
    return PhotoInputs(
        points=points, camera=camera, image_size=(width, height), photo=photo, locate=locate, image_info=info
    )


def solve_photo(inputs: PhotoInputs, settings: SolveSettings = SolveSettings()) -> Solution:
    """:func:`rectify.solve.solve` on loaded inputs."""
    return solve(
        inputs.points, inputs.camera, inputs.image_size, settings, image_info=inputs.image_info, locate=inputs.locate
    )


def output_grid(solution: Solution, raster: RasterSettings, gsd_m: float):
    """The OutputGrid of a solved photo: the given extent, or the automatic one (what the
    photo sees, clipped to the control and check points plus a margin)."""

    extent = raster.extent
    if extent is None:
        # Check points count too: a surveyor wants to see them on the delivered raster.
        measured = np.vstack([solution.points.XY("control"), solution.points.XY("check")])
        extent = auto_extent(solution.surface, solution.camera, measured, margin=raster.margin)
    return OutputGrid.from_extent(*extent, gsd=gsd_m, force=raster.force)


def raster_solve_settings(
    raster: RasterSettings, settings: SolveSettings = SolveSettings()
) -> tuple[SolveSettings, float]:
    """``settings`` with its "k x GSD" tolerance referred to the raster's GSD, and that GSD
    (:meth:`rectify.settings.SolveSettings.for_raster`)."""
    settings = settings.for_raster(raster)
    return settings, settings.gsd_m


def photo_resampler(inputs: PhotoInputs, solution: Solution, grid, raster: RasterSettings) -> Resampler:
    """The :class:`rectify.resample.resampler.Resampler` of one solved photo (decoded) onto ``grid``."""
    camera = solution.camera if solution.camera.calibrated else None
    photo = inputs.photo
    return Resampler(
        photo.image,
        camera,
        solution.surface,
        grid,
        raster.interpolation or DEFAULT_INTERPOLATION,
        raster.antialias.resampler_value,
        decoded_scale=photo.scale,
        photo_size=(photo.width, photo.height),
    )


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
    stem = stem or os.path.splitext(os.path.basename(inputs.image_info.get("path") or inputs.photo.path))[0]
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
    report = dict(
        raster_report(solution, grid, raster, stem, gmap, reduced_by=resampler.level_factor),
        **(extra_report or {}),
        relief=relief,
    )
    report = _with_decoder_notes(report, inputs, solution)
    side = _relief_raster_writer(out_dir, stem, grid, relief, raster)
    report = with_products(report, [f"{stem}.relief.tif"] if side else [])
    # The GeoTIFF is compressed band by band while the next band is resampled (rectify.writers.products).
    files, _, valid = write_resampled(
        out_dir,
        stem,
        resampler,
        grid,
        report,
        raster,
        tile=TILE,
        progress=progress,
        side_writers=side,
        elements=elements,
        photo=inputs.photo.image,
        camera=resampler.camera,
        gsd=gmap,
        extra_sections=(relief_html(relief, elements),),
    )
    return with_products(report, files[len(report["raster"]["files"]) :], product_warnings(valid, raster))


def _with_decoder_notes(report: dict, inputs: PhotoInputs, solution: Solution) -> dict:
    """The report with what the decoder said about the photo (libjpeg's warnings) when it
    was decoded after the solve (:func:`decode_for_output`), as the solve's notes say them."""
    known = set(solution.image_info.get("notes", ()))
    new = photo_note_lines(inputs.image_info.get("path"), [n for n in inputs.photo.notes if n not in known])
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


@dataclass(frozen=True)
class GeometricInputs:
    """A rectification without control points (rectify.geometric).

    pixels_path : CSV id,x_px,y_px of the marked points (line ends need none)
    lines_path : CSV of lines (id,x1_px,y1_px,x2_px,y2_px,direction h|v), with a scale from
        ``distances`` ("A,B,12.30[,sigma]" texts) or ``rectangle`` ("P1,P2,P3,P4,W,H")
    distances_path : CSV from,to,distance_m[,sigma_m] (trilateration instead of lines)
    check_path : optional points CSV whose points are all used as check points
    """

    pixels_path: str | None = None
    lines_path: str | None = None
    distances: tuple[str, ...] = ()
    rectangle: str | None = None
    distances_path: str | None = None
    line_sigma_px: float = 1.0
    check_path: str | None = None


def geometric_solution(inputs: PhotoInputs, geo_in: GeometricInputs, settings: SolveSettings):
    """Solve a photo from lines or measured distances; return (Solution, report extras)."""

    w, h = inputs.image_size
    orientation = inputs.image_info.get("exif_orientation", 1)
    display = inputs.image_info.get("points_frame", "display") == "display" and orientation != 1
    pixels = read_pixels(geo_in.pixels_path) if geo_in.pixels_path else []
    if display and pixels:
        pixels = pixels_to_raw(pixels, orientation, w, h)
    if geo_in.lines_path and geo_in.distances_path:
        raise SettingsError("give either --lines or --distances, not both")
    if geo_in.lines_path:
        lines = read_lines(geo_in.lines_path)
        if display:
            lines = lines_to_raw(lines, orientation, w, h)
        if geo_in.rectangle and geo_in.distances:
            raise SettingsError("scale the lines either by --distance or by --rectangle, not both")
        if geo_in.rectangle:
            scale = geo.parse_rectangle(geo_in.rectangle, pixels)
        elif geo_in.distances:
            scale = [geo.parse_known_distance(t, pixels) for t in geo_in.distances]
        else:
            raise SettingsError(
                "lines fix the shape only: give a known length (--distance A,B,METRES) or a "
                "rectangle of known size (--rectangle P1,P2,P3,P4,WIDTH,HEIGHT)"
            )
        result = geo.solve_from_lines(
            lines,
            inputs.camera,
            (w, h),
            scale,
            sigma_px=geo_in.line_sigma_px,
            orientation=orientation,
            source=geo_in.lines_path,
        )
        check = None
        if geo_in.check_path:
            raw = read_points(geo_in.check_path, min_control=0)
            if display:
                raw = points_to_raw(raw, orientation, w, h)
            # A check point that is also a scale point is exact by construction: leave it out.
            used = {p.id for p in result.points}
            check = dataclasses.replace(
                raw, points=tuple(dataclasses.replace(p, role="check") for p in raw if p.id not in used)
            )
        sol = geo.solution_from_lines(
            result, inputs.camera, (w, h), settings, check=check, image_info=inputs.image_info, locate=inputs.locate
        )
    elif geo_in.distances_path:
        if not pixels:
            raise SettingsError("--distances needs the marked points (--pixels id,x_px,y_px)")
        measured = read_distances(geo_in.distances_path)
        named = {i for d in measured for i in (d.a, d.b)}
        # Marks no distance refers to take no part (a marks file may serve several uses).
        result = geo.solve_from_distances(
            [p for p in pixels if p[0] in named],
            measured,
            inputs.camera,
            (w, h),
            orientation=orientation,
            source=geo_in.distances_path,
        )
        sol = geo.solution_from_distances(
            result, inputs.camera, (w, h), settings, image_info=inputs.image_info, locate=inputs.locate
        )
    else:
        raise SettingsError("give control points (--points), lines (--lines) or distances (--distances)")
    return sol, {"geometric": geometric_section(result)}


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


# ---------------------------------------------------------------------------- rectify dxf
def _checked_underlay(report: Report, report_path: str, grid, folder: str, image_path) -> str:
    """The underlay image: ``image_path`` or the view listed in the report; its world file,
    when there is one, must agree with the report's grid."""
    image = os.fspath(image_path) if image_path else underlay_from_report(report, folder)
    if image is None:
        raise InputFileError(f"{report_path} lists no PNG or JPEG of the raster; give --image or --no-image")
    if not os.path.isfile(image):
        raise InputFileError(f"underlay image {image}: no such file; give --image or --no-image")
    if os.path.exists(world_file_path(image)):
        t = read_world_file(image)
        err = max(abs(a - b) for a, b in zip(tuple(t)[:6], tuple(grid.transform)[:6]))
        if err > 1e-9 * max(1.0, abs(grid.transform.c), abs(grid.transform.f)):
            raise InputFileError(
                f"the world file of {image} does not match the raster grid in "
                f"{report_path}: the image belongs to another run"
            )
    return image


def facade_dxf_from_report(
    report_path,
    out_path=None,
    *,
    elements=None,
    image_path=None,
    no_image=False,
    units: str = "m",
    absolute_image_path: bool = False,
    residual_exaggeration: float | None = None,
    dxfversion: str = "R2010",
    shapefile_stem=None,
) -> dict:
    """``rectify dxf REPORT.json``: write the DXF of an already rectified facade from its
    ``<stem>.report.json``.

    out_path : default ``<stem>.dxf`` beside the report. elements : Elements or None.
    image_path : the underlay (default: the PNG, else the JPEG, listed in the report's
        raster.files, beside the report); when its world file exists it must agree with
        the report's grid (else the image belongs to another run). no_image : no underlay.
    units, absolute_image_path, residual_exaggeration, dxfversion : as
        :func:`rectify.writers.dxf.write_facade_dxf`. shapefile_stem : also write the
        elements as ``<stem>_polygons.shp`` / ``<stem>_lines.shp``.
    Returns {"path", "image", "grid", "report"}.
    """
    report_path = os.fspath(report_path)
    report = read_report(report_path)
    grid = grid_from_report(report)
    folder = os.path.dirname(os.path.abspath(report_path))
    name = os.path.basename(report_path)
    stem = name[: -len(".report.json")] if name.endswith(".report.json") else os.path.splitext(name)[0]
    out_path = os.fspath(out_path) if out_path else os.path.join(folder, f"{stem}.dxf")
    image = None if no_image else _checked_underlay(report, report_path, grid, folder, image_path)
    write_facade_dxf(
        out_path,
        report,
        grid,
        image,
        elements=elements,
        facade=stem,
        units=units,
        absolute_image_path=absolute_image_path,
        residual_exaggeration=residual_exaggeration,
        dxfversion=dxfversion,
    )
    if shapefile_stem:
        write_shapefile(elements, shapefile_stem, os.path.splitext(os.path.basename(out_path))[0])
    return {"path": out_path, "image": image, "grid": grid, "report": report.data}


def elements_from_dxf(drawing_path, out_path=None, *, shapefile_stem=None, units: str | None = None):
    """``rectify dxf --import``: the elements (polylines per layer) of a DXF drawn over
    rectify's output, written as GeoJSON (``out_path``, default ``<drawing>.geojson``) and,
    with ``shapefile_stem``, as shapefiles. Returns (Elements, paths written: the GeoJSON
    and the .shp files)."""
    elements = read_dxf_elements(drawing_path, units=units)
    stem = os.path.splitext(drawing_path)[0]
    out = out_path or stem + ".geojson"
    write_geojson(elements, out, name=os.path.basename(stem))
    written = [out]
    if shapefile_stem:
        written += [p for p in write_shapefile(elements, shapefile_stem, os.path.basename(stem)) if p.endswith(".shp")]
    return elements, written
