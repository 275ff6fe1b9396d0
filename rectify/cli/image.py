"""``rectify image``: rectify one photo into a metric photo-plane (GeoTIFF, PNG/JPEG, report)."""

from __future__ import annotations

import os
import sys

import click

from rectify.actions.image import rectify_image
from rectify.actions.inputs import GeometricInputs, load_inputs, read_geometric_inputs
from rectify.actions.solve import raster_solve_settings
from rectify.cli.image_block import print_block, run_block
from rectify.cli.image_surface import develop_command, stepped_command, surface_lines
from rectify.cli.options import (
    auto_targets_from,
    common_solve_options,
    elements_option,
    enum_choice,
    force_option,
    gsd_option,
    parse_extent,
    parse_plane_ids,
    plane_points_option,
    points_frame_option,
    points_option,
    solve_settings_from,
    surface_options,
    target_options,
)
from rectify.cli.output import print_solution, progress_bar
from rectify.errors import SettingsError
from rectify.formats import read_elements
from rectify.formats.photo import is_colour_jpeg
from rectify.formats.shapefile import check_shapefile
from rectify.settings import (
    DEFAULT_FORMATS,
    Antialias,
    Compression,
    DxfUnits,
    Interpolation,
    OutputFormat,
    RasterSettings,
)
from rectify.writers import staging
from rectify.writers.dxf import retarget_underlay


def raster_settings(
    *,
    gsd,
    extent,
    interpolation,
    antialias,
    formats,
    compress,
    cog,
    force,
    no_dxf,
    dxf_units,
    dxf_absolute_image_path,
    **_,
) -> RasterSettings:
    """The :class:`RasterSettings` of the command's options (the others ignored)."""
    return RasterSettings(
        gsd_m=gsd,
        extent=parse_extent(extent),
        interpolation=interpolation,
        antialias=antialias,
        formats=tuple(formats) or DEFAULT_FORMATS,
        force=force,
        dxf=not no_dxf,
        dxf_units=dxf_units,
        dxf_absolute_image_path=dxf_absolute_image_path,
        compress=compress,
        cog=cog,
    )


def geometric_inputs(
    inputs, *, pixels_path, lines_path, distances, rectangle, distances_path, line_sigma_px, check_path, **_
) -> GeometricInputs:
    """The lines, pixels and distances the command's options name, read into data
    (:func:`rectify.actions.inputs.read_geometric_inputs`; the other options are ignored)."""
    return read_geometric_inputs(
        inputs,
        pixels_path=pixels_path,
        lines_path=lines_path,
        distances=tuple(distances),
        rectangle=rectangle,
        distances_path=distances_path,
        line_sigma_px=line_sigma_px,
        check_path=check_path,
    )


@click.command(short_help="Rectify a photo: GeoTIFF, PNG/JPEG + world file, JSON and HTML report.")
@click.argument("photos", metavar="PHOTO [PHOTO...]", nargs=-1, required=True)
@points_option(
    "Control/check points (see `rectify solve --help`). Or, without coordinates, --lines or --distances. "
    "Several photos of one facade: one --points per photo, in order (a photo may hold 0, 1 or more control "
    "points); they are adjusted as one block with tie points.",
    multiple=True,
)
@click.option(
    "--lines",
    "lines_path",
    metavar="CSV",
    help="Lines horizontal/vertical on the facade: id,x1_px,y1_px,x2_px,y2_px,direction (h|v); "
    "at least two of each. Needs a scale: --distance or --rectangle.",
)
@click.option(
    "--pixels",
    "pixels_path",
    metavar="CSV",
    help="Marked points id,x_px,y_px named by --distance, --rectangle or --distances.",
)
@click.option(
    "--distance",
    "distances",
    multiple=True,
    metavar="A,B,METRES[,SIGMA]",
    help="A known length between two marked points (repeatable); A is the origin, X along AB.",
)
@click.option(
    "--rectangle",
    metavar="P1,P2,P3,P4,W,H",
    help="Four marked corners of a rectangle of known width and height (metres).",
)
@click.option(
    "--distances",
    "distances_path",
    metavar="CSV",
    help="Measured distances from,to,distance_m[,sigma_m] between marked points (tape, laser "
    "meter): plane coordinates by trilateration, then the usual least squares.",
)
@click.option(
    "--line-sigma-px",
    type=float,
    default=1.0,
    show_default=True,
    help="Precision of the marked line end points, pixels (propagated to the result).",
)
@click.option(
    "--check", "check_path", metavar="CSV", help="With --lines: points CSV whose points all serve as check points."
)
@points_frame_option(
    "Frame of the pixel coordinates: as a viewer shows the photo (EXIF orientation applied) or the stored pixel grid."
)
@gsd_option("Output pixel size (default: design GSD of --scale).")
@click.option(
    "--extent",
    metavar="X0,Y0,X1,Y1",
    help="Output extent in facade metres (outer pixel edges). Default: what the photo sees, "
    "clipped to the control and check points plus 5 %.",
)
@click.option(
    "--interp",
    "interpolation",
    type=enum_choice(Interpolation),
    help="Interpolation (default: cubic, chosen by measurement).",
)
@click.option(
    "--antialias",
    type=enum_choice(Antialias),
    default="auto",
    show_default=True,
    help="Reduce the photo first when the output is much coarser than the photo.",
)
@click.option(
    "--format",
    "formats",
    multiple=True,
    type=enum_choice(OutputFormat),
    help="Outputs to write (repeatable). Default: tif and jpg (PNG is lossless and transparent "
    "but slow to encode for large rasters).",
)
@click.option(
    "--compress",
    type=enum_choice(Compression),
    default="deflate",
    show_default=True,
    help="GeoTIFF compression: deflate and lzw every TIFF reader opens; zstd is "
    "smaller but GDAL-only (not OpenCV, Pillow, Photoshop); jpeg is lossy.",
)
@click.option("--cog", is_flag=True, help="Write the GeoTIFF as a Cloud-Optimised GeoTIFF with overviews.")
@force_option()
@click.option("--no-dxf", is_flag=True, help="Do not write the CAD drawing <stem>.dxf.")
@click.option(
    "--dxf-units",
    type=enum_choice(DxfUnits),
    default="m",
    show_default=True,
    help="Drawing units of the DXF (architects often draw in millimetres).",
)
@click.option(
    "--dxf-absolute-image-path",
    is_flag=True,
    help="Reference the DXF's image underlay by absolute path (some CAD programs need it).",
)
@elements_option(
    "Architectural elements (polygons/lines in facade metres with layer and id) to draw "
    "into the DXF and export as GeoJSON and Shapefile."
)
@click.option(
    "--mask",
    "mask_paths",
    multiple=True,
    metavar="MASK",
    help="Several photos: per photo, in their order, an image of its size, nonzero where tie points may be "
    "(sky, trees, cars painted 0); - for a photo without one.",
)
@click.option("-o", "--out", "out_dir", required=True, metavar="OUTDIR", help="Output folder.")
@plane_points_option
@surface_options
@target_options
@common_solve_options
def command(photos, out_dir, strict, **params):
    """Rectify PHOTO onto the facade plane with one resampling.

    For every output pixel: facade X, Y -> inverse transform -> lens distortion -> photo
    pixel -> interpolation. Writes <stem>.tif, <stem>.jpg (or .png) with its world file,
    <stem>.dxf (CAD drawing with the image underlay, points, residuals and a title block),
    <stem>.report.json and <stem>.report.html into OUTDIR.

    The transform comes from control points (--points), or without coordinates from
    lines (--lines with --distance or --rectangle) or from measured distances
    (--distances with --pixels).

    Several photos of one facade (PHOTO PHOTO ... with one --points each) are adjusted as one
    block: tie points join them, a few control points for the whole block fix it, and one
    mosaic <stem>_block.* is written with the report's block and tie_points sections.
    """
    surface = params["surface_kind"] != "plane" or params["planes_path"]
    if len(photos) > 1 or len(params["points_path"]) > 1:
        if surface:
            raise SettingsError("--planes and --surface develop one photo; give one PHOTO with one --points")
        report = run_block(photos, out_dir, raster_settings(**params), solve_settings_from(params), params)
        print_solution(report)
        print_block(report)
        print_raster(report, out_dir)
        if strict and report["verdict"] in ("fail", "not verifiable"):
            sys.exit(1)
        return
    if params["mask_paths"]:
        raise SettingsError("--mask says where the tie points of several photos may be; with one photo leave it out")
    photo = photos[0]
    points_path = params["points_path"] = params["points_path"][0] if params["points_path"] else None
    if surface:  # its own path (rectify.cli.image_surface)
        run = develop_command if params["surface_kind"] != "plane" else stepped_command
        report = run(photo, out_dir, raster_settings(**params), params)
        print_solution(report)
        for line in surface_lines(report):
            click.echo(line)
        print_raster(report, out_dir)
        if strict and report["verdict"] in ("fail", "not verifiable"):
            sys.exit(1)
        return
    geometric = params["lines_path"] or params["distances_path"]
    auto = auto_targets_from(
        points_path,
        params["coords_path"],
        params["auto_targets"],
        params["seed_path"],
        params["marker_rule"],
        params["target_size"],
    )
    if bool(points_path or auto) == bool(geometric):
        raise SettingsError(
            "give control points (--points, or --coords for targets measured on the photo) or, "
            "without coordinates, --lines or --distances (exactly one of them)"
        )
    plane_ids = parse_plane_ids(params["plane_text"])
    if plane_ids is not None and geometric:
        raise SettingsError("--plane names control points surveyed in E, N, H: give them with --points, not lines")
    elements = None
    if params["elements_path"]:  # read first: a bad elements file fails before any work
        elements = read_elements(params["elements_path"])
        stem = os.path.splitext(os.path.basename(photo))[0]
        check_shapefile(elements, os.path.join(out_dir, f"{stem}_elements"))  # what products will write
        for note in elements.notes:
            click.echo(f"note: {note}", err=True)
    raster = raster_settings(**params)
    settings = solve_settings_from(params)
    # A colour JPEG is decoded after the solve, at the resolution the output needs
    # (rectify.actions.image.decode_for_output: 1/2, 1/4 or 1/8 for a much coarser output); other photos first.
    inputs = load_inputs(
        points_path,
        params["camera"],
        image_path=photo,
        points_frame=params["points_frame"],
        decode_image=not is_colour_jpeg(photo),
        auto_targets=auto,
        plane_ids=plane_ids,
    )
    geo_in = None
    if not (points_path or auto):
        raster_solve_settings(raster, settings)  # a missing GSD fails before the geometric files are read
        geo_in = geometric_inputs(inputs, **params)
    with progress_bar(total=None, unit="rows", desc="rectifying", leave=False) as bar:

        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)

        # The whole set is written into a staging folder inside OUTDIR and installed at once:
        # a failure leaves OUTDIR as it was (rectify.writers.staging).
        stem = os.path.splitext(os.path.basename(inputs.image_info["path"]))[0]
        with staging.staged_outputs(out_dir, stem) as stage:
            report = rectify_image(
                inputs, stage, raster, settings, geometric=geo_in, elements=elements, progress=progress
            )
            if raster.dxf and raster.dxf_absolute_image_path:
                retarget_underlay(os.path.join(stage, f"{stem}.dxf"), stage, os.path.abspath(out_dir))
    print_solution(report)
    print_raster(report, out_dir)
    if strict and report["verdict"] in ("fail", "not verifiable"):
        sys.exit(1)


def print_raster(report: dict, out_dir: str) -> None:
    """The raster's size, GSD and extent, the source GSD over the facade and the files written."""
    r = report["raster"]
    click.echo(
        f"raster {r['width']}x{r['height']} px at {r['gsd_m'] * 1e3:.2f} mm, extent "
        + ", ".join(f"{v:.3f}" for v in r["extent"])
        + " m"
    )
    g = report.get("gsd_map") or {}
    if g.get("share_meeting_design") is not None:
        which = "design" if report.get("scale") else "output"  # without a scale: the raster's GSD
        click.echo(
            f"source GSD {g['min_m'] * 1e3:.1f}-{g['max_m'] * 1e3:.1f} mm; "
            f"{100 * g['share_meeting_design']:.0f} % of the facade meets the {which} GSD "
            f"{g['design_gsd_m'] * 1e3:.1f} mm"
        )
    click.echo(f"wrote {', '.join(r['files'])} to {out_dir}")
