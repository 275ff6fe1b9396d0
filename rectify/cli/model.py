"""``rectify model``: assemble the rectified facades of a project into a textured 3D model."""

from __future__ import annotations

import click

from rectify.batch.project import load_project
from rectify.batch.runner import build_project_model
from rectify.cli.options import enum_choice
from rectify.model import ModelFormat, TextureFormat


@click.command(short_help="Textured 3D model of the [building]: GLB, COLLADA (SketchUp), OBJ, 3D DXF, preview.")
@click.argument("project_file", metavar="PROJECT.toml")
@click.option("-o", "--out", "out_dir", required=True, metavar="OUTDIR", help="Folder for the model files.")
@click.option(
    "--rectified",
    "rectified_dir",
    metavar="DIR",
    help="Where `rectify batch` wrote the facades (DIR/<id>/<id>.tif and <id>.report.json). "
    "Default: the project's output folder ([project] output, else 'rectified' beside it).",
)
@click.option(
    "--format",
    "formats",
    multiple=True,
    type=enum_choice(ModelFormat),
    help="Outputs to write (repeatable; png is the preview). Default: all.",
)
@click.option(
    "--max-texture",
    "max_texture_px",
    type=click.IntRange(min=16),
    default=8192,
    show_default=True,
    metavar="PX",
    help="Largest texture side; larger facades are reduced (stated in the report).",
)
@click.option(
    "--texture-format",
    type=enum_choice(TextureFormat),
    default="jpg",
    show_default=True,
    help="Encoding of the texture images.",
)
@click.option("--stem", default="model", show_default=True, help="Base name of the model files.")
@click.option(
    "--allow-missing", is_flag=True, help="Make walls grey whose facade has no rectified raster (default: an error)."
)
@click.option(
    "--allow-outside",
    is_flag=True,
    help="Allow paths in the project file that lead outside its folder (absolute, '../', '~').",
)
def command(
    project_file, out_dir, rectified_dir, formats, max_texture_px, texture_format, stem, allow_missing, allow_outside
):
    """Build the 3D model of PROJECT.toml's [building] from its rectified facades.

    Without --rectified, first brings the facades up to date in the project's output folder
    (as `rectify batch` does; unchanged facades are skipped), then reads each facade's
    GeoTIFF (and, for facades surveyed in 3D, its plane from the facade report). Writes OUTDIR/<stem>.glb,
    .dae, .obj + .mtl, .dxf, texture images, <stem>.preview.png and <stem>.report.json.
    """

    def warn_failed(result):
        click.echo(f"warning: facade {result.id} failed: {result.error}", err=True)

    model, files = build_project_model(
        load_project(project_file, allow_outside=allow_outside),
        out_dir,
        rectified_dir=rectified_dir,
        formats=tuple(formats),
        max_texture_px=max_texture_px,
        texture_format=texture_format,
        stem=stem,
        allow_missing=allow_missing,
        on_failed=warn_failed,
    )
    print_model(model)
    click.echo(f"wrote {', '.join(files)} to {out_dir}")


def print_model(model) -> None:
    """One line per wall: texture coverage and reduction; then closure and warnings."""
    for w in model.walls:
        tex = ""
        if w.get("texture_px"):
            tex = f", texture {w['texture_px'][0]}x{w['texture_px'][1]} px" + (
                f" (reduced x{w['downsample']:.3f})" if w["downsample"] < 1 else ""
            )
        click.echo(
            f"wall {w['name']:<12} {w['length_m']:7.3f} x {w['height_m']:6.3f} m, "
            f"{100 * w['textured_share']:3.0f} % textured{tex}"
        )
    if model.roof:
        click.echo(f"roof at Z = {model.roof['Z_m']:.3f} m, {100 * model.roof['textured_share']:.0f} % textured")
    worst = max((max(c["gap_base_m"], c["gap_top_m"]) for c in model.closure), default=0.0)
    click.echo(
        f"closure at the corners: largest gap {worst * 1e3:.1f} mm"
        + (" (footprint fitted from the surveyed planes)" if model.footprint_fitted else "")
    )
    for text in model.warnings:
        click.echo(f"warning: {text}", err=True)
