"""``rectify change``: what changed between two photo-planes on one frame."""

from __future__ import annotations

import os

import click

from rectify.actions.register import compare_plans, write_comparison
from rectify.cli.register import change_options, echo_change
from rectify.settings import RegisterSettings
from rectify.writers import staging


@click.command(short_help="Map what changed between two rectified outputs on the same frame.")
@click.argument("plan", metavar="A.report.json")
@click.argument("later", metavar="B.report.json")
@change_options
@click.option("-o", "--out", "out_dir", required=True, metavar="OUTDIR", help="Output folder.")
def command(plan, later, min_area, k_mad, out_dir):
    """Compare the photo-plane of B.report.json with that of A.report.json (the same grid:
    B registered to A, or both made on A's extent and GSD) and map what changed.

    Writes <B>.change.jpg + .jgw, <B>.change_plan.jpg + .jgw, <B>.change.dxf (both underlays,
    CHANGE layer), <B>.change.elements.geojson and Shapefile, <B>.change.difference.tif and
    the JSON and HTML reports into OUTDIR.
    """
    result = compare_plans(plan, later, RegisterSettings(min_area_m2=min_area, k_mad=k_mad))
    with staging.staged_outputs(out_dir, result.stem) as stage:
        names = write_comparison(result, stage)
    echo_change(result.report)
    click.echo(f"wrote {', '.join(names)} to {os.fspath(out_dir)}")
