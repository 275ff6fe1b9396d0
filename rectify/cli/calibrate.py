"""``rectify calibrate``: calibrate a camera from photos of a chessboard or a ChArUco board."""

from __future__ import annotations

import click

from rectify.calibration.charuco import DEFAULT_DICTIONARY, calibrate_charuco, parse_charuco
from rectify.calibration.chessboard import calibrate_chessboard, parse_board
from rectify.calibration.core import write_coverage_png
from rectify.cli.options import enum_choice
from rectify.errors import SettingsError
from rectify.formats.camera_files import write_camera
from rectify.formats.photo import read_photo
from rectify.formats.report_json import write_report_json
from rectify.settings import FixK3


@click.command(short_help="Calibrate a camera from chessboard or ChArUco photos (OpenCV YAML, JSON, Metashape XML).")
@click.argument("images", nargs=-1, metavar="IMAGES...")
@click.option(
    "--board",
    metavar="COLSxROWS",
    help="Inner corners of the chessboard (where four squares meet), columns x rows. [default: 9x6]",
)
@click.option(
    "--charuco",
    metavar="COLSxROWS",
    help="Calibrate from a ChArUco board instead: its squares, columns x rows (e.g. 7x5); "
    "needs --marker. Not with --board.",
)
@click.option(
    "--square",
    "square_m",
    type=float,
    required=True,
    metavar="METRES",
    help="Side of one square in metres, e.g. 0.025.",
)
@click.option(
    "--marker",
    "marker_m",
    type=float,
    metavar="METRES",
    help="ChArUco: side of one ArUco marker in metres (smaller than --square), e.g. 0.03.",
)
@click.option(
    "--dictionary",
    metavar="NAME",
    help="ChArUco: the predefined ArUco dictionary the board was printed with. [default: DICT_5X5_100]",
)
@click.option(
    "--legacy-charuco",
    is_flag=True,
    help="ChArUco: the marker layout of boards made with OpenCV before 4.6 (even number of rows).",
)
@click.option(
    "-o",
    "--out",
    "yaml_path",
    metavar="camera.yml",
    help="Write the calibration as OpenCV YAML (usable with --camera).",
)
@click.option("--json", "json_path", metavar="camera.json", help="Write the calibration as rectify camera JSON.")
@click.option("--metashape", "metashape_path", metavar="camera.xml", help="Write a Metashape calibration XML.")
@click.option(
    "--coverage",
    "coverage_path",
    metavar="coverage.png",
    help="Draw the corners of all views over the frame, uncovered cells in red.",
)
@click.option(
    "--report",
    "report_path",
    metavar="calibration.json",
    help="Write the full calibration report (views, errors, coverage) as JSON.",
)
@click.option(
    "--window",
    type=int,
    metavar="PIXELS",
    help="Corner refinement window (odd). Default: a quarter of the corner spacing (ChArUco: within "
    "the white gap to the markers), 5..17 px.",
)
@click.option(
    "--fix-k3",
    type=enum_choice(FixK3),
    default="auto",
    show_default=True,
    help="Fix the r^6 term k3 to 0; auto fixes it unless it is significant.",
)
@click.option(
    "--outlier-factor",
    type=float,
    default=3.0,
    show_default=True,
    help="Drop a view whose RMS exceeds this times the median RMS.",
)
def command(
    images,
    board,
    charuco,
    square_m,
    marker_m,
    dictionary,
    legacy_charuco,
    yaml_path,
    json_path,
    metashape_path,
    coverage_path,
    report_path,
    window,
    fix_k3,
    outlier_factor,
):
    """Calibrate the Brown model (k1, k2, p1, p2, k3) from chessboard photos IMAGES
    (or ChArUco board photos: --charuco 7x5 --square 0.04 --marker 0.03).

    Finds the board in every photo (raw sensor frame, EXIF orientation not applied),
    calibrates with OpenCV, drops views that fail or whose RMS reprojection error is an
    outlier and recalibrates. Prints a table of the views and the parameters with their
    standard deviations, and warns when the corners cover too little of the frame.
    """
    k3 = FixK3(fix_k3).calibration_value
    if charuco is not None:
        if board is not None:
            raise SettingsError(
                "--board and --charuco exclude each other: --board gives a chessboard's inner "
                "corners, --charuco a ChArUco board's squares"
            )
        if marker_m is None:
            raise SettingsError("--charuco needs --marker, the side of one ArUco marker in metres (e.g. 0.03)")
        result = calibrate_charuco(
            list(images),
            parse_charuco(charuco),
            square_m,
            marker_m,
            dictionary or DEFAULT_DICTIONARY,
            legacy=legacy_charuco,
            window=window,
            fix_k3=k3,
            outlier_factor=outlier_factor,
        )
    else:
        extra = [
            name
            for name, val in (
                ("--marker", marker_m),
                ("--dictionary", dictionary),
                ("--legacy-charuco", legacy_charuco or None),
            )
            if val is not None
        ]
        if extra:
            raise SettingsError(f"{', '.join(extra)} only apply to a ChArUco board: add --charuco COLSxROWS")
        result = calibrate_chessboard(
            list(images), parse_board(board or "9x6"), square_m, window=window, fix_k3=k3, outlier_factor=outlier_factor
        )
    click.echo(result.summary())
    written = []
    for path, fmt in ((yaml_path, "opencv-yaml"), (json_path, "json"), (metashape_path, "metashape-xml")):
        if path:
            write_camera(result.camera, path, fmt)
            written.append(path)
    if coverage_path:
        background = read_photo(result.used[0].path).image
        write_coverage_png(result, coverage_path, background)
        written.append(coverage_path)
    if report_path:
        write_report_json(report_path, result.to_dict())
        written.append(report_path)
    for note in result.notes:
        click.echo(f"note: {note}")
    for warning in result.warnings:
        click.echo(f"warning: {warning}", err=True)
    click.echo(f"wrote {', '.join(written)}" if written else "no files written (give -o camera.yml to save)")
