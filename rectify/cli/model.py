"""``rectify model``: assemble the rectified facades of a project into a textured 3D model."""
from __future__ import annotations

import json
import os

import click

from rectify.batch import run_project
from rectify.errors import InputFileError, SettingsError
from rectify.facade_plane import FacadePlane
from rectify.model import DEFAULT_FORMATS, export_model
from rectify.model.assemble import FacadeRaster, build_model
from rectify.project import load_project
from rectify.writers.report_json import write_report_json


@click.command(short_help="Textured 3D model of the [building]: GLB, COLLADA (SketchUp), OBJ, 3D DXF, preview.")
@click.argument("project_file", metavar="PROJECT.toml")
@click.option("-o", "--out", "out_dir", required=True, metavar="OUTDIR", help="Folder for the model files.")
@click.option("--rectified", "rectified_dir", metavar="DIR",
              help="Where `rectify batch` wrote the facades (DIR/<id>/<id>.tif and <id>.report.json). "
                   "Default: the project's output folder ([project] output, else 'rectified' beside it).")
@click.option("--format", "formats", multiple=True, type=click.Choice(["glb", "dae", "obj", "dxf", "png"]),
              help="Outputs to write (repeatable; png is the preview). Default: all.")
@click.option("--max-texture", "max_texture_px", type=click.IntRange(min=16), default=8192, show_default=True,
              metavar="PX", help="Largest texture side; larger facades are reduced (stated in the report).")
@click.option("--texture-format", type=click.Choice(["jpg", "png"]), default="jpg", show_default=True,
              help="Encoding of the texture images.")
@click.option("--stem", default="model", show_default=True, help="Base name of the model files.")
@click.option("--allow-missing", is_flag=True,
              help="Make walls grey whose facade has no rectified raster (default: an error).")
def command(project_file, out_dir, rectified_dir, formats, max_texture_px, texture_format, stem, allow_missing):
    """Build the 3D model of PROJECT.toml's [building] from its rectified facades.

    Without --rectified, first brings the facades up to date in the project's output folder
    (as `rectify batch` does; unchanged facades are skipped), then reads each facade's
    GeoTIFF (and, for facades surveyed in 3D, its plane from the facade report). Writes OUTDIR/<stem>.glb,
    .dae, .obj + .mtl, .dxf, texture images, <stem>.preview.png and <stem>.report.json.
    """
    project = load_project(project_file)
    if rectified_dir is None:
        # Bring the facades up to date first (facades whose inputs did not change are
        # skipped by their content hash), so `rectify model` alone gives a current model.
        run = run_project(project)
        failed = [r for r in run.results if r.status == "failed"]
        for r in failed:
            click.echo(f"warning: facade {r.id} failed: {r.error}", err=True)
    facades = load_rectified(project, rectified_dir)
    model = build_model(project.building, facades, max_texture_px, texture_format=texture_format,
                        missing="grey" if allow_missing else "error")
    os.makedirs(out_dir, exist_ok=True)
    files = export_model(model, out_dir, stem=stem, formats=tuple(formats) or DEFAULT_FORMATS)
    files.append(f"{stem}.report.json")
    write_report_json(os.path.join(out_dir, f"{stem}.report.json"), model.report(files))
    print_model(model)
    click.echo(f"wrote {', '.join(files)} to {out_dir}")


def load_rectified(project, rectified_dir=None) -> dict:
    """facade id -> FacadeRaster for every facade the [building] uses that was rectified.

    Looks for DIR/<id>/<id>.tif (the layout of `rectify batch`) and takes the facade's
    plane from DIR/<id>/<id>.report.json when its points were surveyed in 3D. A facade
    without a GeoTIFF is left out (build_model then refuses, or greys it with
    --allow-missing).
    """
    building = project.building
    if building is None:
        raise SettingsError(f"{project.path}: no [building] table; add one to build a 3D model "
                            "(see the README, \"3D model\")")
    root = os.path.abspath(rectified_dir) if rectified_dir else project.settings.output
    if not os.path.isdir(root):
        raise InputFileError(f"{root}: no rectified facades found (folder missing); run "
                             f"`rectify batch {project.path}` first or give --rectified DIR")
    out = {}
    for fid in building.facade_ids:
        tif = os.path.join(root, fid, f"{fid}.tif")
        if not os.path.isfile(tif):
            continue
        plane = None
        report = os.path.join(root, fid, f"{fid}.report.json")
        if os.path.isfile(report):
            try:
                with open(report, encoding="utf-8") as fh:
                    data = json.load(fh)
            except (OSError, ValueError) as err:
                raise InputFileError(f"{report}: cannot read the facade report ({err})") from None
            if isinstance(data, dict) and data.get("plane"):
                plane = FacadePlane.from_dict(data["plane"], report)
        out[fid] = FacadeRaster(tif, plane=plane)
    missing = [f for f in building.facade_ids if f not in out]
    if missing and not out:
        raise InputFileError(f"{root}: none of the facades {', '.join(missing)} has a rectified GeoTIFF "
                             f"(<id>/<id>.tif); run `rectify batch {project.path}` first")
    return out


def print_model(model) -> None:
    """One line per wall: texture coverage and reduction; then closure and warnings."""
    for w in model.walls:
        tex = ""
        if w.get("texture_px"):
            tex = (f", texture {w['texture_px'][0]}x{w['texture_px'][1]} px"
                   + (f" (reduced x{w['downsample']:.3f})" if w["downsample"] < 1 else ""))
        click.echo(f"wall {w['name']:<12} {w['length_m']:7.3f} x {w['height_m']:6.3f} m, "
                   f"{100 * w['textured_share']:3.0f} % textured{tex}")
    if model.roof:
        click.echo(f"roof at Z = {model.roof['Z_m']:.3f} m, {100 * model.roof['textured_share']:.0f} % textured")
    worst = max((max(c["gap_base_m"], c["gap_top_m"]) for c in model.closure), default=0.0)
    click.echo(f"closure at the corners: largest gap {worst * 1e3:.1f} mm"
               + (" (footprint fitted from the surveyed planes)" if model.footprint_fitted else ""))
    for text in model.warnings:
        click.echo(f"warning: {text}", err=True)
