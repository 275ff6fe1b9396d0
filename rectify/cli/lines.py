"""``rectify lines``: propose facade lines (h/v) from the line segments of a photo."""

from __future__ import annotations

import click

from rectify.cli.options import camera_option
from rectify.formats.camera_files import read_camera
from rectify.formats.lines_csv import write_lines_csv
from rectify.formats.photo import read_photo
from rectify.geometric.detect import line_proposal, write_preview


@click.command(short_help="Propose horizontal and vertical facade lines from detected line segments.")
@click.argument("photo", metavar="PHOTO")
@camera_option
@click.option(
    "-o",
    "--out",
    "csv_path",
    default="lines.csv",
    show_default=True,
    metavar="lines.csv",
    help="The lines CSV (id,x1_px,y1_px,x2_px,y2_px,direction), raw photo pixels.",
)
@click.option(
    "--preview",
    "preview_path",
    metavar="lines.png",
    help="Also draw the lines over the photo (horizontal orange, vertical blue).",
)
@click.option(
    "--max-lines",
    type=int,
    default=40,
    show_default=True,
    metavar="N",
    help="Most lines written, about half of each direction (at least 4).",
)
@click.option(
    "--min-length",
    "min_length",
    type=float,
    metavar="PX",
    help="Shortest line, photo pixels. Default: 3 % of the photo diagonal.",
)
def command(photo, camera, csv_path, preview_path, max_lines, min_length):
    """Detect line segments in PHOTO (OpenCV's LSD, or Hough where the build lacks it),
    remove the lens distortion (--camera), join collinear pieces, group them by their two
    vanishing points and write the longest as a lines CSV for ``rectify image --lines``.

    The family whose vanishing point lies nearer the horizontal of the displayed photo is
    labelled h, the other v. End points are in RAW photo pixels (the stored pixel grid,
    EXIF orientation not applied). Check the proposal (--preview) and delete lines that are
    not on the facade plane before using it.
    """
    ph = read_photo(photo)
    cam = None if camera is None else read_camera(camera, image_size=(ph.width, ph.height))
    result = line_proposal(
        ph.image, cam, min_length_px=min_length, max_lines=max_lines, orientation=ph.exif_orientation
    )
    n_h = sum(ln.direction == "h" for ln in result.lines)
    n_v = len(result.lines) - n_h
    click.echo(
        f"{result.detector}: {result.n_segments} segments, {result.n_merged} lines after joining; "
        f"consistent with the vanishing points: {result.n_candidates['h']} horizontal, "
        f"{result.n_candidates['v']} vertical"
    )
    for d, name in (("h", "horizontal"), ("v", "vertical")):
        res = result.residual_px[d]
        rms = float((res**2).mean() ** 0.5) if len(res) else 0.0
        click.echo(f"  {name}: {n_h if d == 'h' else n_v} kept, vanishing point residual rms {rms:.2f} px")
    write_lines_csv(csv_path, result.lines)
    written = [csv_path]
    if preview_path:
        write_preview(preview_path, ph.image, result.lines)
        written.append(preview_path)
    click.echo(f"wrote {', '.join(written)} (end points in raw photo pixels)")
    if ph.exif_orientation != 1:
        click.echo(
            f"note: the photo has EXIF orientation {ph.exif_orientation}; the lines are in the raw frame, "
            "so give rectify image --points-frame raw",
            err=True,
        )
