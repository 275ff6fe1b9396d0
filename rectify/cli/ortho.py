"""``rectify ortho``: a true facade orthophoto from a mesh (+ photo) or a coloured point cloud."""

from __future__ import annotations

import os

import click

from rectify.actions.ortho import make_ortho, write_ortho
from rectify.cli.options import (
    force_option,
    gsd_option,
    parse_extent,
    points_frame_option,
    points_option,
    scale_option,
)
from rectify.ortho.settings import ORTHO_FORMATS, OrthoSettings
from rectify.settings import RasterSettings, SolveSettings
from rectify.writers import staging


@click.command(short_help="True orthophoto of a facade from a mesh (+ photo) or a coloured point cloud.")
@click.option("--mesh", metavar="FACADE.ply|.obj|.glb", help="Triangle mesh of the facade (E, N, H metres).")
@click.option("--cloud", metavar="SCAN.las|.laz|.e57|.ply", help="Coloured point cloud of the facade.")
@click.option("--photo", metavar="PHOTO", help="Photo that colours the mesh (needs --camera and --points).")
@click.option("--camera", metavar="FILE|preset:NAME", help="Calibration of the photo.")
@points_option(
    "3D points id,E,N,H[,x_px,y_px][,role]: control of the photo's pose (with pixels), the "
    "plane's points, checks of the mesh's frame.",
    metavar="CSV",
)
@points_frame_option("Frame of the pixel coordinates (as a viewer shows the photo, or the stored grid).")
@click.option(
    "--plane",
    metavar="P1,P2,P3",
    help="Facade frame from three point ids of --points, or nine numbers E,N,H x 3: origin P1, "
    "X towards P2, Y towards P3 (bottom-left, bottom-right, top-left seen from outside).",
)
@click.option("--plane-from-points", is_flag=True, help="Facade plane fitted to the --points.")
@click.option("--plane-fit", is_flag=True, help="Facade plane fitted to the mesh/cloud (the dominant wall).")
@gsd_option("Output pixel size in metres.")
@scale_option("Drawing scale: output GSD = design GSD (E_GR / 2).")
@click.option(
    "--graphical-error-mm",
    type=float,
    default=0.2,
    show_default=True,
    help="Graphical error of the drawing in mm (for --scale).",
)
@click.option("--extent", metavar="X0,Y0,X1,Y1", help="Output extent in facade metres (default: the data's).")
@click.option(
    "--fill-gap",
    "fill_gap_px",
    type=int,
    default=2,
    show_default=True,
    help="Cloud: fill holes up to about twice this many pixels wide (0: none).",
)
@click.option("--no-visibility", is_flag=True, help="Mesh + photo: skip the visibility test (for comparison).")
@force_option()
@click.option("-o", "--out", "out_dir", required=True, metavar="OUTDIR", help="Output folder.")
def command(
    mesh,
    cloud,
    photo,
    camera,
    points_path,
    points_frame,
    plane,
    plane_from_points,
    plane_fit,
    gsd,
    scale,
    graphical_error_mm,
    extent,
    fill_gap_px,
    no_visibility,
    force,
    out_dir,
):
    """Project every visible surface point of a mesh or cloud orthogonally onto the facade plane.

    Writes <stem>.tif (RGB + alpha) with its world file, <stem>.png with its world file,
    <stem>.depth.tif (metres off the plane, float32), <stem>.density.tif for a cloud,
    <stem>.dxf (the drawing, PNG underlay), <stem>.report.json with the plane (origin,
    x_axis, y_axis, normal in E, N, H) and <stem>.report.html into OUTDIR.
    """
    settings = OrthoSettings(
        mesh=mesh,
        cloud=cloud,
        photo=photo,
        camera=camera,
        points=points_path,
        points_frame=points_frame,
        plane=plane,
        plane_from_points=plane_from_points,
        plane_fit=plane_fit,
        solve=SolveSettings(scale=scale, graphical_error_mm=graphical_error_mm),
        raster=RasterSettings(gsd_m=gsd, extent=parse_extent(extent), force=force, formats=ORTHO_FORMATS),
        fill_gap_px=fill_gap_px,
        visibility=not no_visibility,
    )
    stem = os.path.splitext(os.path.basename(settings.source))[0] + ".ortho"
    result = make_ortho(settings, stem)
    # The whole set is written into a staging folder inside OUTDIR and installed at once:
    # a failure leaves OUTDIR as it was (rectify.writers.staging).
    with staging.staged_outputs(out_dir, stem) as stage:
        names = write_ortho(result, stage, stem, settings.raster)
    rep = result.report
    g = rep["raster"]
    click.echo(
        f"orthophoto {g['width']}x{g['height']} px at {1000 * g['gsd_m']:.1f} mm, "
        f"{100 * rep['coverage']['valid_fraction']:.0f} % with data"
    )
    if rep["depth_range_m"]:
        click.echo(f"depth off the plane {rep['depth_range_m'][0]:+.3f} .. {rep['depth_range_m'][1]:+.3f} m")
    if rep["resection"]:
        s = rep["resection"]
        click.echo(
            f"photo pose by resection on {s['n_control']} points: sigma0 "
            f"{s['sigma0_px'] if s['sigma0_px'] is None else round(s['sigma0_px'], 2)} px, "
            f"camera {s['pose']['distance_to_plane_m']:.2f} m from the plane"
        )
    for note in rep["notes"]:
        click.echo(f"note: {note}")
    for name in names:
        click.echo(f"wrote {os.path.join(out_dir, name)}")
