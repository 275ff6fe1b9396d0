"""Options shared by several subcommands, defined once."""

from __future__ import annotations

import enum

import click

from rectify.errors import SettingsError
from rectify.settings import AxisMode, PointsFrame, SolveSettings, SurfaceKind, SurfaceSettings
from rectify.targets.run import AutoTargets


def enum_choice(enum_cls: type[enum.StrEnum]) -> click.Choice:
    """A click choice of the text values of ``enum_cls``, in the order of its members
    (case-sensitive, as click's default)."""
    return click.Choice(tuple(m.value for m in enum_cls))


def parse_size(text: str | None) -> tuple[int, int] | None:
    """``"4000x3000"`` -> (4000, 3000)."""
    if text is None:
        return None
    try:
        w, h = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise SettingsError(f"--size {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 4000x3000") from None
    if w <= 0 or h <= 0:
        raise SettingsError(f"--size {text!r}: width and height must be positive")
    return w, h


def parse_extent(text: str | None) -> tuple[float, float, float, float] | None:
    """``"X0,Y0,X1,Y1"`` in facade metres."""
    if text is None:
        return None
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise SettingsError(f"--extent {text!r}: expected four numbers X0,Y0,X1,Y1 in metres")
    return values


camera_option = click.option(
    "--camera",
    "camera",
    metavar="FILE|preset:NAME",
    help="Calibration (OpenCV YAML/XML, Metashape XML, Agisoft Lens XML, rectify JSON) or a preset "
    "(preset:canon-eos-100d, preset:pentax-kx, preset:huawei-p20-pro, preset:xiaomi-mi-4k). "
    "Omitted: no distortion correction.",
)


def scale_option(help: str = "Scale of representation, e.g. 1:50."):
    """--scale 1:N, the drawing scale."""
    return click.option("--scale", metavar="1:N", help=help)


def points_option(help: str, metavar: str = "CSV|.points", multiple: bool = False):
    """--points, the control/check points file (``points_path``; a tuple of them with ``multiple``)."""
    return click.option("--points", "points_path", metavar=metavar, help=help, multiple=multiple)


def plane_points_option(fn):
    """--plane A,B,C[,...]: the control points that define the facade plane (``plane_text``)."""
    return click.option(
        "--plane",
        "plane_text",
        metavar="A,B,C[,...]",
        help="With points in E, N, H: the control points on the wall that define the facade plane "
        "(at least 3, not on one line). Default: a robust fit to the control points (balcony fronts "
        "and other points off the wall are left out of the plane).",
    )(fn)


def parse_plane_ids(text: str | None) -> tuple[str, ...] | None:
    """``"A,B,C"`` -> ("A", "B", "C"); None stays None (the robust fit decides)."""
    if text is None:
        return None
    ids = tuple(part.strip() for part in text.split(","))
    if any(not i for i in ids):
        raise SettingsError(f"--plane {text!r}: an empty point id; give point ids separated by commas, e.g. W1,W3,W6")
    return ids


def points_frame_option(help: str):
    """--points-frame display|raw: the frame of the pixel coordinates (:class:`PointsFrame`)."""
    return click.option(
        "--points-frame",
        type=enum_choice(PointsFrame),
        default=PointsFrame.DISPLAY.value,
        show_default=True,
        help=help,
    )


def gsd_option(help: str):
    """--gsd METRES, the output pixel size."""
    return click.option("--gsd", type=float, metavar="METRES", help=help)


def force_option(help: str = "Allow an output larger than the size limit."):
    """--force, a flag."""
    return click.option("--force", is_flag=True, help=help)


def elements_option(help: str, metavar: str = "GEOJSON|SHP|DXF"):
    """--elements, the architectural elements file (``elements_path``)."""
    return click.option("--elements", "elements_path", metavar=metavar, help=help)


def image_option(help: str, metavar: str):
    """--image, an image file (``image_path``)."""
    return click.option("--image", "image_path", metavar=metavar, help=help)


graphical_error_option = click.option(
    "--graphical-error-mm",
    type=float,
    default=0.2,
    show_default=True,
    help="Graphical error of the drawing in mm (0.1-0.2); E_GR = this x scale denominator.",
)
tolerance_option = click.option(
    "--tolerance",
    default="egr",
    show_default=True,
    metavar="egr|K gsd|METRES",
    help="Tolerance for residuals: 'egr' (graphical error), '2.5gsd', or a length such as 0.01 or 12mm.",
)
spec_option = click.option(
    "--spec",
    "spec",
    default="egr",
    show_default=True,
    metavar="egr|eckstein-I..IV|din18710-OGL0..5|custom:LENGTH:STAT",
    help="Survey specification the verdict is judged by, naming its statistic: 'egr' (every point's "
    "|v| within --tolerance, the graphical error); 'eckstein-III' (Eckstein's documentation stage, "
    "each check point's |v|; needs its scale, e.g. III at 1:50); 'din18710-OGL3' (DIN 18710-1 "
    "class, sigma per coordinate of the check points); 'custom:15mm:rmse' (statistic max, rmse, "
    "sigma or circ95). Named specifications need at least 3 check points, else 'not verifiable'.",
)
drop_outliers_option = click.option(
    "--drop-outliers", is_flag=True, help="Exclude control points flagged by data snooping and refit."
)
strict_option = click.option(
    "--strict", is_flag=True, help="Exit with code 1 when the verdict is 'fail' or 'not verifiable'."
)


def common_solve_options(fn):
    for option in reversed(
        [
            camera_option,
            scale_option(),
            graphical_error_option,
            tolerance_option,
            spec_option,
            drop_outliers_option,
            strict_option,
        ]
    ):
        fn = option(fn)
    return fn


def solve_settings_from(params: dict, **more) -> SolveSettings:
    """The SolveSettings of the options :func:`common_solve_options` adds (``more``: others,
    e.g. gsd_m), checked when made."""
    return SolveSettings.from_values(
        scale=params["scale"],
        graphical_error_mm=params["graphical_error_mm"],
        tolerance=params["tolerance"],
        drop_outliers=params["drop_outliers"],
        spec=params["spec"],
        **more,
    )


def target_options(fn):
    """--coords, --auto-targets, --seed, --marker-rule, --target-size: control points measured on
    the photo (:mod:`rectify.targets`) instead of read from --points."""
    for option in reversed(
        [
            click.option(
                "--coords",
                "coords_path",
                metavar="CSV",
                help="Instead of --points: the targets' coordinates id,X,Y[,role][,marker]; they are "
                "measured on the photo (see `rectify targets`).",
            ),
            click.option(
                "--auto-targets",
                "auto_targets",
                metavar="DICT",
                help="With --coords: coded markers of this dictionary (e.g. DICT_4X4_50), found with no click.",
            ),
            click.option(
                "--seed",
                "seed_path",
                metavar="CSV",
                help="With --coords: at least four uncoded targets marked by hand, id,x_px,y_px.",
            ),
            click.option(
                "--marker-rule",
                metavar="TEMPLATE",
                help="With --auto-targets: the point id of a marker id, e.g. 'T{id:02d}'.",
            ),
            click.option(
                "--target-size",
                "target_size",
                type=float,
                metavar="METRES",
                help="With --coords: radius of the uncoded targets' disc, metres (default: measured at the seeds).",
            ),
        ]
    ):
        fn = option(fn)
    return fn


def auto_targets_from(
    points_path, coords_path, auto_targets, seed_path, marker_rule, target_size=None
) -> AutoTargets | None:
    """The AutoTargets the target options ask for, or None; SettingsError for a wrong mix."""
    if coords_path is None:
        if auto_targets or seed_path or marker_rule or target_size is not None:
            raise SettingsError(
                "--auto-targets, --seed, --marker-rule and --target-size go with --coords (the "
                "targets' coordinates); add --coords COORDS.csv"
            )
        return None
    if points_path:
        raise SettingsError("give --points (marked points) or --coords (targets measured on the photo), not both")
    return AutoTargets(coords_path, auto_targets, seed_path, marker_rule=marker_rule, target_size_m=target_size)


def surface_options(fn):
    """--surface, --planes, --axis, --zero, --max-incidence: a facade that is not one plane
    (:class:`rectify.settings.SurfaceSettings`; the stepped parts of ``planes_path``)."""
    for option in reversed(
        [
            click.option(
                "--surface",
                "surface_kind",
                type=enum_choice(SurfaceKind),
                default="plane",
                show_default=True,
                help="The facade's surface: one plane, or a cylinder or cone fitted to the control "
                "points in E, N, H (round towers, apses, spires); a curved wall is developed "
                "(X along the arc, Y up its axis).",
            ),
            click.option(
                "--planes",
                "planes_path",
                metavar="PLANES.geojson",
                help="A wall with parts in front of it or set back (balconies, pilasters, loggias): "
                "polygons in the output's facade metres, each with depth_m (metres in front of the wall, "
                "positive towards the camera); each part is shown at its true position, the wall behind "
                "a part is nodata. Needs a calibrated camera, best with control in E, N, H.",
            ),
            click.option(
                "--axis",
                "surface_axis",
                type=enum_choice(AxisMode),
                default="auto",
                show_default=True,
                help="The cylinder's or cone's axis: fitted when its tilt is significant (auto), held vertical, or fitted.",
            ),
            click.option(
                "--zero",
                "surface_zero",
                metavar="ID|AZIMUTH",
                help="Zero line of the development: a control point id or an azimuth in degrees "
                "clockwise from north (default 0).",
            ),
            click.option(
                "--max-incidence",
                "max_incidence_deg",
                type=float,
                default=75.0,
                show_default=True,
                help="Develop only where the view ray meets the curved wall within this angle of its normal (degrees).",
            ),
        ]
    ):
        fn = option(fn)
    return fn


def surface_settings_from(surface_kind, surface_axis, surface_zero, max_incidence_deg, **_) -> SurfaceSettings:
    """The :class:`SurfaceSettings` of the command's options (the others ignored)."""
    return SurfaceSettings(kind=surface_kind, axis=surface_axis, zero=surface_zero, max_incidence_deg=max_incidence_deg)
