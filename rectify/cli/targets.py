"""``rectify targets``: measure the survey targets of a photo automatically."""

from __future__ import annotations

import click

from rectify.cli.options import camera_option, enum_choice, points_frame_option
from rectify.targets.coded import parse_targets_spec
from rectify.targets.measure import TargetKind, TargetSettings
from rectify.targets.preview import write_preview
from rectify.targets.run import measure_photo, result_in_frame
from rectify.targets.write import table_lines, write_json, write_points


@click.command(short_help="Find and measure the targets of a photo (coded markers, or from 4 seeds).")
@click.argument("photo", metavar="PHOTO")
@click.option(
    "--coords",
    "coords_path",
    required=True,
    metavar="CSV",
    help="The targets: id,X,Y[,role][,marker][,sigma_m] in facade metres (no pixels needed).",
)
@camera_option
@click.option(
    "--aruco",
    "dictionary",
    metavar="DICT",
    help="Coded markers of this dictionary (DICT_4X4_50, DICT_APRILTAG_36H11, ...; "
    "aruco:DICT also accepted), found and identified with no seed.",
)
@click.option(
    "--seed",
    "seed_path",
    metavar="CSV",
    help="At least four targets marked by hand: id,x_px,y_px[,sigma_px]. The others are "
    "predicted from them, searched for and refined.",
)
@click.option(
    "--kind",
    type=enum_choice(TargetKind),
    default="auto",
    show_default=True,
    help="Uncoded targets: quadrant (checker) or circle (disc on a ring); auto tells them apart.",
)
@click.option(
    "--marker-rule",
    metavar="TEMPLATE",
    help="Point id of a marker id, e.g. 'T{id:02d}' (marker 7 is point T07); a marker column in the coordinates wins.",
)
@click.option(
    "--target-size",
    "target_size",
    type=float,
    metavar="METRES",
    help="Radius of the uncoded targets' disc, metres (default: measured at the seeds).",
)
@points_frame_option(
    "Frame of the seed pixels and of the written points: as a viewer shows the photo "
    "(EXIF orientation applied) or the stored pixel grid."
)
@click.option(
    "-o",
    "--out",
    "out_path",
    required=True,
    metavar="points.csv",
    help="The points CSV id,x_px,y_px,X,Y,role,sigma_px,sigma_m (suspects with role off, "
    "targets not found listed as comments).",
)
@click.option(
    "--json",
    "json_path",
    metavar="targets.json",
    help="Also write every target as JSON: pixel, sigma_px, status, and why a target was not "
    "found (out of frame, partly outside, too small, too oblique, low contrast, occluded or "
    "missing, not found, ambiguous) with where it was predicted.",
)
@click.option(
    "--preview",
    "preview_path",
    metavar="targets.png",
    help="Also draw each target's search window, found centre and id over the photo.",
)
def command(
    photo,
    coords_path,
    camera,
    dictionary,
    seed_path,
    kind,
    marker_rule,
    target_size,
    points_frame,
    out_path,
    json_path,
    preview_path,
):
    """Measure the targets listed in the coordinates file on PHOTO.

    Coded markers (--aruco) are found and identified anywhere on the photo; their centre is
    the intersection of the refined corner diagonals. Uncoded targets start from at least
    four seeds (--seed): each other target is predicted from the fit, searched for in a
    window sized from the prediction's sigma, refined (saddle point, or ellipse centre
    corrected for perspective), and the fit repeated until nothing new is found. A target
    found more than 3 sigma from its prediction is a suspect and not used.

    Writes the points CSV for `rectify solve/image --points` with sigma_px from the
    refinement, prints a table (found / suspect / not found per id). Exit 2 on bad input.
    """
    settings = TargetSettings(
        kind=kind,
        dictionary=parse_targets_spec(dictionary) if dictionary else None,
        marker_rule=marker_rule,
        target_radius_m=target_size,
    )
    ph, result = measure_photo(
        photo, coords_path, camera=camera, seed_path=seed_path, settings=settings, frame=points_frame
    )
    shown = result_in_frame(result, ph, points_frame)
    write_points(shown, out_path, photo=str(photo), frame=points_frame)
    if json_path:
        write_json(shown, json_path, photo=str(photo), frame=points_frame)
    if preview_path:
        write_preview(preview_path, ph.image, result)
    for line in table_lines(shown):
        click.echo(line)
    for note in result.notes:
        click.echo(f"note: {note}", err=True)
    missing = [r.id for r in result.missing()]
    if missing:
        click.echo(f"not used: {', '.join(missing)} (listed in {out_path})", err=True)
    extra = [p for p in (json_path, preview_path) if p]
    click.echo(f"wrote {out_path}" + (f" and {' and '.join(extra)}" if extra else ""))
