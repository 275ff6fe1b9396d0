"""``rectify plan``: graphical error, design GSD and shooting distance for a drawing scale."""

from __future__ import annotations

import click

from rectify.cli.options import camera_option, graphical_error_option, parse_size, scale_option
from rectify.errors import SettingsError
from rectify.formats.camera_files import read_camera
from rectify.tolerance import gsd_look_angle_m, plan


@click.command(short_help="Plan a survey: E_GR, design GSD, maximum shooting distance.")
@camera_option
@scale_option()
@graphical_error_option
@click.option(
    "--look-angle",
    type=float,
    default=0.0,
    show_default=True,
    metavar="DEG",
    help="Angle between the line of sight and the facade normal.",
)
@click.option("--size", metavar="WxH", help="Photo size, for calibrations that do not state it.")
def command(camera, scale, graphical_error_mm, look_angle, size):
    """Graphical error E_GR = 0.2 mm x N (eq. 12), design GSD = E_GR / 2, maximum distance
    d = c x GSD / pixel size = f_px x GSD (eq. 14), and with a look angle theta the GSD
    p R / (f cos theta)."""

    if camera is None or scale is None:
        raise SettingsError("rectify plan needs --camera FILE|preset:NAME and --scale 1:N")
    cam = read_camera(camera, image_size=parse_size(size))
    p = plan(cam.fx, scale, graphical_error_mm, look_angle_deg=look_angle, focal_mm=None, pixel_size_mm=None)
    echo = click.echo
    echo(f"camera            {cam.name}: f = {cam.fx:.1f} px, {cam.width}x{cam.height} px")
    echo(f"scale             1:{p['denominator']:g}")
    echo(
        f"graphical error   E_GR = {p['graphical_error_mm']:g} mm x {p['denominator']:g} = "
        f"{p['graphical_error_m'] * 1e3:.1f} mm"
    )
    echo(f"design GSD        {p['design_gsd_m'] * 1e3:.2f} mm (E_GR / 2)")
    echo(f"max distance      {p['max_distance_m']:.1f} m (facing the facade)")
    for line in distance_equation(cam, p["design_gsd_m"]):
        echo(f"                  {line}")
    if look_angle:
        echo(
            f"look angle        {look_angle:g} deg: max range {p['max_range_m']:.1f} m along the line of "
            f"sight, {p['max_standoff_m']:.1f} m from the facade"
        )
        echo(
            f"GSD at max distance and this look angle: "
            f"{gsd_look_angle_m(p['max_distance_m'], cam.fx, look_angle) * 1e3:.2f} mm"
        )
    cover_w = cam.width * p["design_gsd_m"]
    cover_h = cam.height * p["design_gsd_m"]
    echo(f"one photo at max distance covers about {cover_w:.1f} m x {cover_h:.1f} m of facade")


def distance_equation(cam, gsd_m: float) -> list[str]:
    """'= c x GSD / pixel = ...' lines that evaluate to the distance f_px x GSD printed above.

    The distance uses the calibrated focal length f in pixels, so the equation's c is
    f x pixel (the principal distance in mm) when the pixel size is stated, else the pixel
    is c / f. Every operand has six significant digits, so the product agrees with the
    distance to 1e-5. A nominal focal length that differs from f x pixel by more than 1 %
    is named (the four cameras of Table 1 all do: the P20 Pro states 3.95 mm and 1.00 um
    for f = 9700 px).
    """
    if cam.pixel_size_mm:
        pixel_mm, focal_mm, how = cam.pixel_size_mm, cam.fx * cam.pixel_size_mm, "c = f x pixel"
    elif cam.focal_mm:
        pixel_mm, focal_mm, how = cam.focal_mm / cam.fx, cam.focal_mm, "pixel = c / f"
    else:
        return []
    lines = [
        f"= c x GSD / pixel = {focal_mm:.6g} mm x {gsd_m * 1e3:.6g} mm / {pixel_mm * 1e3:.6g} um "
        f"({how}, f = {cam.fx:g} px)"
    ]
    if cam.pixel_size_mm and cam.focal_mm and abs(cam.focal_mm / focal_mm - 1) > 0.01:
        lines.append(
            f"(the nominal focal length {cam.focal_mm:g} mm differs from f x pixel: the calibration's f is used)"
        )
    return lines
