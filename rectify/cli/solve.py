"""``rectify solve``: fit the transform of one photo and print residuals and the verdict."""

from __future__ import annotations

import sys

import click

from rectify.actions.inputs import load_inputs
from rectify.actions.solve import solve_photo
from rectify.cli.options import (
    auto_targets_from,
    common_solve_options,
    image_option,
    parse_plane_ids,
    parse_size,
    plane_points_option,
    points_option,
    target_options,
)
from rectify.cli.output import print_solution
from rectify.errors import SettingsError
from rectify.formats.report_json import write_report_json
from rectify.report import solve_report
from rectify.settings import SolveSettings


@click.command(short_help="Fit the transform from control points; print residuals and verdict.")
@points_option(
    "Control/check points: CSV id,x_px,y_px,X,Y[,role,sigma_px,sigma_m] "
    "(or E,N,H instead of X,Y), or a QGIS .points file."
)
@image_option("The photo (for its size and EXIF orientation).", metavar="PHOTO")
@click.option("--size", metavar="WxH", help="Photo size in pixels when the photo itself is not given.")
@click.option(
    "--reference-gsd",
    type=float,
    metavar="METRES",
    help="GSD a 'K gsd' tolerance refers to (default E_GR / 2).",
)
@click.option("--gsd", "old_gsd", type=float, hidden=True, help="The old spelling of --reference-gsd.")
@click.option("--locate", "locate_path", metavar="CSV", help="CSV id,x_px,y_px of photo pixels to map to X, Y.")
@click.option("--json", "json_path", metavar="REPORT.json", help="Write the full report as JSON.")
@plane_points_option
@target_options
@common_solve_options
def command(
    points_path,
    plane_text,
    image_path,
    size,
    reference_gsd,
    old_gsd,
    locate_path,
    json_path,
    coords_path,
    auto_targets,
    seed_path,
    marker_rule,
    target_size,
    camera,
    scale,
    graphical_error_mm,
    tolerance,
    spec,
    drop_outliers,
    strict,
):
    """Fit the 8-parameter projective transform of one photo by least squares.

    Prints per-point residuals (control points with their leave-one-out residual and
    blunder test, check points), sigma0, RMSE, CE90/NSSDA figures and the tolerance
    verdict. Exit code 0 on success (also for a 'fail' or 'not verifiable' verdict unless --strict), 2 for
    bad input.
    """
    if old_gsd is not None:
        if reference_gsd is not None:
            raise SettingsError("--gsd is the old spelling of --reference-gsd: give --reference-gsd only")
        click.echo("rectify solve: --gsd is now --reference-gsd; the old spelling will go", err=True)
        reference_gsd = old_gsd
    settings = SolveSettings.from_values(
        scale=scale,
        graphical_error_mm=graphical_error_mm,
        tolerance=tolerance,
        gsd_m=reference_gsd,
        drop_outliers=drop_outliers,
        spec=spec,
    )
    auto = auto_targets_from(points_path, coords_path, auto_targets, seed_path, marker_rule, target_size)
    if points_path is None and auto is None:
        raise SettingsError(
            "give the control points (--points) or the targets' coordinates (--coords with "
            "--auto-targets or --seed, measured on --image)"
        )
    inputs = load_inputs(
        points_path,
        camera,
        image_path=image_path,
        size=parse_size(size),
        locate_path=locate_path,
        decode_image=False,
        auto_targets=auto,
        plane_ids=parse_plane_ids(plane_text),
    )
    report = solve_report(solve_photo(inputs, settings))
    print_solution(report)
    if json_path:
        write_report_json(json_path, report)
        click.echo(f"report written to {json_path}")
    if strict and report["verdict"] in ("fail", "not verifiable"):
        sys.exit(1)
