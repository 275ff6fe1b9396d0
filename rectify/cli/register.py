"""``rectify register``: a later photo on an earlier photo-plane's grid, and what changed."""

from __future__ import annotations

import os

import click

from rectify.actions.register import register_photo, write_registration
from rectify.settings import RegisterSettings
from rectify.writers import staging


def change_options(fn):
    """--min-area and --k-mad, shared with ``rectify change``."""
    fn = click.option(
        "--k-mad",
        type=float,
        default=6.0,
        show_default=True,
        help="Change threshold: median + K x 1.4826 MAD of the difference over the common area.",
    )(fn)
    return click.option(
        "--min-area", "min_area", type=float, metavar="M2", help="Smallest change kept, m² (default 64 plan pixels)."
    )(fn)


def echo_change(report: dict) -> None:
    c = report["change"]
    share = c["changed_share"]
    click.echo(
        f"change: {c['n']} polygons, {c['changed_area_m2']:.3f} m²"
        + ("" if share is None else f" ({100 * share:.2f} % of the common area)")
        + f", threshold {c['threshold']:.1f} levels"
    )


@click.command(short_help="Register a later photo to an earlier photo-plane and map what changed.")
@click.argument("photo", metavar="NEW_PHOTO")
@click.option("--to", "plan", required=True, metavar="PLAN.report.json", help="The plan's report (rectify image).")
@click.option("--camera", metavar="FILE|preset:NAME", help="Calibration of the new photo (default: none).")
@click.option(
    "--points",
    "points_path",
    metavar="CHECK.csv",
    help="Check points measured again: id,x_px,y_px,X,Y on the new photo.",
)
@click.option("--mask", metavar="MASK", help="Image of the photo's size, nonzero where tie points may be.")
@change_options
@click.option("-o", "--out", "out_dir", required=True, metavar="OUTDIR", help="Output folder.")
def command(photo, plan, camera, points_path, mask, min_area, k_mad, out_dir):
    """Register NEW_PHOTO to the plan of PLAN.report.json by tie points (no new control), on the
    plan's grid (same GSD, extent and origin), and map what changed.

    Writes <stem>.tif, <stem>.jpg + .jgw, <stem>_plan.jpg + .jgw (the plan's view), <stem>.dxf
    (both underlays, CHANGE layer), <stem>.elements.geojson and Shapefile (the change polygons),
    <stem>.sigma.tif, <stem>.difference.tif, <stem>.report.json and <stem>.report.html into OUTDIR.
    """
    settings = RegisterSettings(min_area_m2=min_area, k_mad=k_mad)
    result = register_photo(photo, plan, camera=camera, points=points_path, mask=mask, settings=settings)
    with staging.staged_outputs(out_dir, result.stem) as stage:
        names = write_registration(result, stage)
    r = result.report["registration"]
    t = r["ties"]
    click.echo(
        f"registered to {plan}: {t['stable']} of {t['n']} ties, sigma0 {r['sigma0_px']:.2f} plan px "
        f"({1000 * r['sigma0_m']:.2f} mm), {100 * r['overlap']['share_of_plan']:.0f} % of the plan covered"
    )
    if r["check"]:
        click.echo(f"check points: {r['check']['n']}, RMSE {1000 * r['check']['rmse_m']:.1f} mm")
    echo_change(result.report)
    for note in result.report["notes"]:
        click.echo(f"note: {note}")
    click.echo(f"wrote {', '.join(names)} to {os.fspath(out_dir)}")
