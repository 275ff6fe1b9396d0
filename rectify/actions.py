"""Library actions behind the CLI and the app: load inputs, solve, rectify.

Each subcommand calls one of these; they hold the order of the pipeline
(load -> camera -> estimate -> quality -> resample -> write) and nothing else.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import SettingsError
from rectify.photo import lines_to_raw, pixels_to_raw, points_to_raw
from rectify.points import PointSet
from rectify.solve import Solution, SolveSettings, solve

#: Frames a points file can be in. "display": as a viewer shows the photo (EXIF
#: orientation applied) — what a person marking points saw, the default; "raw": the
#: stored pixel grid, in which the calibration is defined.
POINT_FRAMES = ("display", "raw")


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


def load_inputs(points_path, camera_spec=None, *, image_path=None, size=None, locate_path=None,
                decode_image: bool = True, points_frame: str = "display") -> PhotoInputs:
    """Read the points, the camera and the photo (or its size) of one facade photo.

    points_frame : "display" (default) or "raw", the frame the pixel coordinates of the
        points and locate files are in; display-frame points are rotated into the raw
        frame using the photo's EXIF orientation (a no-op for photos without one).
    decode_image : False reads only the photo's header (size, orientation).
    Inputs are only read, never modified.
    """
    from rectify import photo as photo_io
    from rectify.formats.camera_files import read_camera
    from rectify.points import read_pixels, read_points

    if points_frame not in POINT_FRAMES:
        raise SettingsError(f"points frame {points_frame!r}: use one of {', '.join(POINT_FRAMES)}")
    if image_path is None and size is None:
        raise SettingsError("give the photo (--image PHOTO) or its size (--size WIDTHxHEIGHT)")
    photo = None
    orientation = 1
    if image_path is not None:
        if decode_image:
            photo = photo_io.read_photo(image_path)
            width, height, orientation = photo.width, photo.height, photo.exif_orientation
        else:
            width, height, orientation = photo_io.read_header(image_path)
        if size is not None and tuple(size) != (width, height):
            raise SettingsError(f"--size {size[0]}x{size[1]} does not match the photo {image_path} "
                                f"({width}x{height}); leave --size out when the photo is given")
    else:
        width, height = (int(x) for x in size)

    points = None if points_path is None else read_points(points_path)
    locate = read_pixels(locate_path) if locate_path else None
    if points_frame == "display" and orientation != 1:
        points = points and points_to_raw(points, orientation, width, height)
        locate = locate and pixels_to_raw(locate, orientation, width, height)
    camera = None if camera_spec is None else read_camera(camera_spec, image_size=(width, height))
    info = {"path": None if image_path is None else os.fspath(image_path),
            "exif_orientation": int(orientation), "points_frame": points_frame}
    return PhotoInputs(points=points, camera=camera, image_size=(width, height), photo=photo,
                       locate=locate, image_info=info)


def solve_photo(inputs: PhotoInputs, **settings) -> Solution:
    """:func:`rectify.solve.solve` on loaded inputs; ``settings`` are SolveSettings fields."""
    return solve(inputs.points, inputs.camera, inputs.image_size, SolveSettings(**settings),
                 image_info=inputs.image_info, locate=inputs.locate)


#: Outputs of ``rectify image`` when --format is not given: the GeoTIFF (lossless, with
#: alpha) for GIS and a JPEG with its world file for CAD. Not PNG by default: on a 40 MP
#: raster PNG encoding takes 2-3 s, more than the whole rest of the run, and JPEG 0.3 s
#: (measured, see bench/); --format png gives a lossless, transparent view.
DEFAULT_FORMATS = ("tif", "jpg")
VIEW_FORMATS = ("png", "jpg")
TILE = 1024  # output pixels per tile side: maps and one tile stay small next to the photo
ANTIALIAS = {"auto": "auto", "on": True, "off": False}


@dataclass(frozen=True)
class RasterSettings:
    """How the rectified raster is made.

    gsd_m : output pixel size in metres (None: the design GSD of the scale)
    extent : (X0, Y0, X1, Y1) metres, outer pixel edges (None: what the photo sees, clipped
        to the control and check points plus ``margin``)
    interpolation : "nearest" | "linear" | "cubic" | "lanczos" (None: the measured default)
    antialias : "auto" | "off" | "on" — reduce the photo first when the output is much coarser
    formats : any of "tif", "png", "jpg" (default tif + jpg)
    force : allow outputs larger than the size limit
    dxf : also write the CAD drawing ``<stem>.dxf`` (image underlay, points, residuals,
        frame; units ``dxf_units`` "m" or "mm"; the image referenced by an absolute path
        with ``dxf_absolute_image_path``)
    elements : rectify.elements.Elements drawn into the DXF and exported as GeoJSON and
        Shapefile (``<stem>.elements.geojson``, ``<stem>_elements_*.shp``)
    """

    gsd_m: float | None = None
    extent: tuple[float, float, float, float] | None = None
    interpolation: str | None = None
    antialias: str = "auto"
    formats: tuple[str, ...] = DEFAULT_FORMATS
    margin: float = 0.05
    force: bool = False
    dxf: bool = True
    dxf_units: str = "m"
    dxf_absolute_image_path: bool = False
    elements: object | None = None


def output_grid(solution: Solution, raster: RasterSettings, gsd_m: float):
    """The OutputGrid of a solved photo: the given extent, or the automatic one (what the
    photo sees, clipped to the control and check points plus a margin)."""
    from rectify.grid import OutputGrid, auto_extent

    extent = raster.extent
    if extent is None:
        # Check points count too: a surveyor wants to see them on the delivered raster.
        measured = np.vstack([solution.points.XY("control"), solution.points.XY("check")])
        extent = auto_extent(solution.transform, solution.camera, measured, margin=raster.margin)
    return OutputGrid.from_extent(*extent, gsd=gsd_m, force=raster.force)


def raster_solve_settings(raster: RasterSettings, **solve_settings) -> tuple[SolveSettings, float]:
    """SolveSettings whose "k x GSD" tolerance refers to the raster's GSD, and that GSD.

    The GSD is ``raster.gsd_m`` or, without it, the design GSD of the drawing scale.
    """
    unknown = set(raster.formats) - {"tif", *VIEW_FORMATS}
    if unknown or not raster.formats:
        raise SettingsError(f"output format {', '.join(sorted(unknown)) or '(none)'}: choose from tif, png, jpg")
    if raster.antialias not in ANTIALIAS:
        raise SettingsError(f"--antialias {raster.antialias!r}: use auto, on or off")
    if raster.dxf_units not in ("m", "mm"):
        raise SettingsError(f"--dxf-units {raster.dxf_units!r}: use m or mm")
    settings = SolveSettings(**solve_settings)
    gsd = raster.gsd_m if raster.gsd_m is not None else settings.design_gsd_m()
    if gsd is None:
        raise SettingsError("give the output pixel size (--gsd METRES) or the drawing scale (--scale 1:N)")
    if not (np.isfinite(gsd) and gsd > 0):
        raise SettingsError(f"--gsd {gsd}: the output pixel size must be a positive length in metres")
    return dataclasses.replace(settings, gsd_m=float(gsd)), float(gsd)


def resample_photo(inputs: PhotoInputs, solution: Solution, grid, raster: RasterSettings,
                   progress=None):
    """Resample one solved photo onto ``grid`` (one interpolation, tile by tile).

    Returns (data (H, W[, C]) photo dtype, valid (H, W) bool, resampler). ``progress`` is
    an optional callable(done_rows, total_rows).
    """
    from rectify.resample import DEFAULT_INTERPOLATION, Resampler

    camera = solution.camera if solution.camera.calibrated else None
    resampler = Resampler(inputs.photo.image, camera, solution.transform, grid,
                          raster.interpolation or DEFAULT_INTERPOLATION, ANTIALIAS[raster.antialias])
    data = np.empty(grid.shape + resampler.source.shape[2:], resampler.source.dtype)
    valid = np.empty(grid.shape, bool)
    for t in resampler.tiles(TILE, out=data, out_valid=valid):   # maps of the next tile built meanwhile
        if progress and t.col0 + t.width == grid.width:
            progress(t.row0 + t.height, grid.height)
    return data, valid, resampler


def raster_report(solution: Solution, grid, raster: RasterSettings, stem: str, gmap, **extra) -> dict:
    """The solve report plus ``raster``, ``gsd_map`` and ``interpolation``."""
    from rectify.resample import DEFAULT_INTERPOLATION

    report = solution.report()
    report["interpolation"] = raster.interpolation or DEFAULT_INTERPOLATION
    x0, y0, x1, y1 = grid.extent
    report["raster"] = {"path": f"{stem}.tif" if "tif" in raster.formats else None, "gsd_m": grid.gsd,
                        "extent": [x0, y0, x1, y1], "width": grid.width, "height": grid.height,
                        "files": [], **extra}
    design = solution.settings.design_gsd_m() or grid.gsd
    report["gsd_map"] = gmap.summary(design)
    return report


def write_products(out_dir, stem: str, data, valid, grid, report: dict, raster: RasterSettings, *,
                   photo=None, camera=None, gsd=None, extra_sections=()) -> list[str]:
    """Write the rectified raster and its reports; return the file names written.

    ``<stem>.tif`` (GeoTIFF, tiled, ZSTD, alpha), ``<stem>.png|.jpg`` + world file,
    ``<stem>.dxf`` (with the view as underlay) and the elements' GeoJSON/Shapefile,
    ``<stem>.report.json`` and ``<stem>.report.html`` in ``out_dir`` (created if needed),
    as ``raster`` (formats, dxf, elements) asks.
    ``photo`` (raw photo array), ``camera`` (BrownCamera or None) and ``gsd`` (GsdMap)
    feed the pictures of the HTML report; ``extra_sections`` are more report sections
    (see :func:`rectify.writers.report_html.write_report_html`). Every file is written
    under a temporary name and renamed.
    """
    from rectify.writers.geotiff import tags_from_report, write_geotiff
    from rectify.writers.raster_view import write_view
    from rectify.writers.report_html import write_report_html
    from rectify.writers.report_json import write_report_json

    os.makedirs(out_dir, exist_ok=True)
    path = lambda ext: os.path.join(out_dir, f"{stem}{ext}")  # noqa: E731
    files = report["raster"]["files"]
    if not valid.any():
        report["warnings"].append("the output raster sees no part of the photo: check the extent")
    formats = raster.formats
    if "tif" in formats:
        write_geotiff(path(".tif"), grid, data, valid, tags=tags_from_report(report), crs_name=f"facade {stem}")
        files.append(f"{stem}.tif")
    for fmt in VIEW_FORMATS:
        if fmt in formats:
            files.extend(os.path.basename(f) for f in write_view(path(f".{fmt}"), data, valid, grid, fmt))
    elements = raster.elements
    if raster.dxf:
        from rectify.writers.dxf import write_facade_dxf

        view = next((path(f".{f}") for f in VIEW_FORMATS if f in formats), None)
        if view is None:
            report["warnings"].append("the DXF has no image underlay: write a PNG or JPEG view too")
        write_facade_dxf(path(".dxf"), report, grid, view, elements=elements, units=raster.dxf_units,
                         absolute_image_path=raster.dxf_absolute_image_path, facade=stem)
        files.append(f"{stem}.dxf")
    if elements is not None and len(elements):
        from rectify.elements import write_geojson, write_shapefile

        write_geojson(elements, path(".elements.geojson"), name=stem)
        files.append(f"{stem}.elements.geojson")
        files.extend(os.path.basename(p) for p in write_shapefile(elements, path("_elements"),
                                                                  crs_name=f"facade {stem}"))
    files.extend([f"{stem}.report.json", f"{stem}.report.html"])
    write_report_json(path(".report.json"), report)
    write_report_html(path(".report.html"), report, photo=photo, camera=camera,
                      rectified=(data, valid, grid), gsd=gsd, title=stem, extra_sections=extra_sections)
    return list(files)


def rectify_photo(inputs: PhotoInputs, out_dir, raster: RasterSettings = RasterSettings(), *,
                  stem: str | None = None, progress=None, **solve_settings) -> dict:
    """Solve, resample once and write the photo-plane of one photo; return the report.

    Writes into ``out_dir``, named after the photo's stem (see :func:`write_products`).
    ``solve_settings`` are :class:`SolveSettings` fields; a "k x GSD" tolerance refers to
    the raster's GSD. ``progress`` is an optional callable(done_rows, total_rows).
    """
    if inputs.points is None:
        raise SettingsError("rectify_photo needs control points; see geometric_solution for lines or distances")
    settings, gsd = raster_solve_settings(raster, **solve_settings)
    solution = solve(inputs.points, inputs.camera, inputs.image_size, settings,
                     image_info=inputs.image_info, locate=inputs.locate)
    return rectify_solution(inputs, solution, out_dir, raster, gsd, stem=stem, progress=progress)


def rectify_solution(inputs: PhotoInputs, solution: Solution, out_dir, raster: RasterSettings, gsd: float, *,
                     stem: str | None = None, progress=None, extra_report: dict | None = None) -> dict:
    """Grid, resample once, and write the products of an already solved photo.

    ``extra_report`` keys are added to the report (a geometric rectification's details).
    """
    from rectify.gsd_map import gsd_map

    if inputs.photo is None:
        raise SettingsError("rectifying needs the decoded photo (load_inputs(..., decode_image=True))")
    grid = output_grid(solution, raster, gsd)
    data, valid, resampler = resample_photo(inputs, solution, grid, raster, progress)
    stem = stem or os.path.splitext(os.path.basename(inputs.photo.path))[0]
    gmap = gsd_map(solution.camera, solution.transform, grid)
    report = raster_report(solution, grid, raster, stem, gmap, reduced_by=resampler.level_factor)
    report.update(extra_report or {})
    write_products(out_dir, stem, data, valid, grid, report, raster, photo=inputs.photo.image,
                   camera=resampler.camera, gsd=gmap)
    return report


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
    from rectify import geometric as geo
    from rectify.points import read_pixels, read_points

    w, h = inputs.image_size
    orientation = inputs.image_info.get("exif_orientation", 1)
    display = inputs.image_info.get("points_frame", "display") == "display" and orientation != 1
    pixels = read_pixels(geo_in.pixels_path) if geo_in.pixels_path else []
    if display and pixels:
        pixels = pixels_to_raw(pixels, orientation, w, h)
    if geo_in.lines_path and geo_in.distances_path:
        raise SettingsError("give either --lines or --distances, not both")
    if geo_in.lines_path:
        lines = geo.read_lines(geo_in.lines_path)
        if display:
            lines = lines_to_raw(lines, orientation, w, h)
        if geo_in.rectangle and geo_in.distances:
            raise SettingsError("scale the lines either by --distance or by --rectangle, not both")
        if geo_in.rectangle:
            scale = geo.parse_rectangle(geo_in.rectangle, pixels)
        elif geo_in.distances:
            scale = [geo.parse_known_distance(t, pixels) for t in geo_in.distances]
        else:
            raise SettingsError("lines fix the shape only: give a known length (--distance A,B,METRES) or a "
                                "rectangle of known size (--rectangle P1,P2,P3,P4,WIDTH,HEIGHT)")
        result = geo.solve_from_lines(lines, inputs.camera, (w, h), scale, sigma_px=geo_in.line_sigma_px,
                                      orientation=orientation, source=geo_in.lines_path)
        check = None
        if geo_in.check_path:
            raw = read_points(geo_in.check_path, min_control=0)
            if display:
                raw = points_to_raw(raw, orientation, w, h)
            # A check point that is also a scale point is exact by construction: leave it out.
            used = {p.id for p in result.points}
            check = dataclasses.replace(raw, points=tuple(dataclasses.replace(p, role="check") for p in raw
                                                          if p.id not in used))
        sol = geo.solution_from_lines(result, inputs.camera, (w, h), settings, check=check,
                                      image_info=inputs.image_info, locate=inputs.locate)
    elif geo_in.distances_path:
        if not pixels:
            raise SettingsError("--distances needs the marked points (--pixels id,x_px,y_px)")
        measured = geo.read_distances(geo_in.distances_path)
        named = {i for d in measured for i in (d.a, d.b)}
        # Marks no distance refers to take no part (a marks file may serve several uses).
        result = geo.solve_from_distances([p for p in pixels if p[0] in named], measured, inputs.camera,
                                          (w, h), orientation=orientation, source=geo_in.distances_path)
        sol = geo.solution_from_distances(result, inputs.camera, (w, h), settings,
                                          image_info=inputs.image_info, locate=inputs.locate)
    else:
        raise SettingsError("give control points (--points), lines (--lines) or distances (--distances)")
    return sol, {"geometric": geo.geometric_report(sol, result)["geometric"]}
