"""``rectify dxf``: the CAD drawing of a rectified facade, and CAD elements back to GIS."""

from __future__ import annotations

import os

import click

from rectify.actions.dxf import elements_from_dxf, facade_dxf_from_report
from rectify.cli.options import elements_option, enum_choice, image_option
from rectify.errors import SettingsError
from rectify.formats import read_elements
from rectify.settings import DxfUnits, DxfVersion


def _summary(elements) -> str:
    n_poly = len(elements.of_kind("polygon"))
    return (
        f"{len(elements)} elements ({n_poly} polygons, {len(elements) - n_poly} lines) on {len(elements.layers)} layers"
    )


@click.command(short_help="DXF drawing of a rectified facade; or elements of a DXF to GeoJSON/Shapefile.")
@click.argument("report", required=False, metavar="[REPORT.json]")
@elements_option(
    "Elements to draw: GeoJSON (.geojson/.json), shapefile (.shp, or the stem of "
    "<stem>_polygons.shp/<stem>_lines.shp) or DXF.",
    metavar="FILE",
)
@click.option(
    "--units",
    type=enum_choice(DxfUnits),
    help="Drawing units (default m). With --import: the drawing's units when its $INSUNITS is unset or wrong.",
)
@image_option("Underlay image (default: the PNG, else JPEG, listed in the report, beside it).", metavar="PNG|JPEG")
@click.option("--no-image", is_flag=True, help="Draw without the image underlay.")
@click.option(
    "--absolute-image-path",
    is_flag=True,
    help="Reference the image by its absolute path (some CAD programs show only those at once).",
)
@click.option(
    "--exaggeration",
    type=float,
    metavar="K",
    help="Scale factor of the residual vectors (default: automatic, stated in the drawing).",
)
@click.option("--dxf-version", type=enum_choice(DxfVersion), default=DxfVersion.R2010.value, show_default=True)
@click.option(
    "--import",
    "import_path",
    metavar="DRAWING.dxf",
    help="Read the elements (polylines per layer) of a DXF drawn over rectify's output instead.",
)
@click.option(
    "--shapefile",
    "shapefile_stem",
    metavar="STEM",
    help="Also write the elements as <STEM>_polygons.shp / <STEM>_lines.shp.",
)
@click.option(
    "-o",
    "--out",
    "out_path",
    metavar="FILE",
    help="Output: the DXF (default <stem>.dxf beside the report); with --import the GeoJSON "
    "(default <drawing>.geojson beside the drawing).",
)
def command(
    report,
    elements_path,
    units,
    image_path,
    no_image,
    absolute_image_path,
    exaggeration,
    dxf_version,
    import_path,
    shapefile_stem,
    out_path,
):
    """Two directions between the photo-plane and CAD/GIS.

    \b
    rectify dxf REPORT.json [--elements FILE] [--units m|mm] [-o OUT.dxf]
        The DXF of a facade rectified by `rectify image`: the PNG/JPEG as an IMAGE at its
        true size and position, layers CONTROL, CONTROL_OUTLIER, CHECK, RESIDUALS, FRAME
        (scale bar, title block) and every element on its own layer with its id.
    rectify dxf --import DRAWING.dxf [-o ELEMENTS.geojson] [--shapefile STEM]
        Closed/open polylines of a drawing (rectify's own layers ignored) as GeoJSON
        (and shapefiles) in facade metres; ids from rectify's XDATA, else a text inside
        the polygon, else <LAYER>-<n>.
    """
    if bool(report) == bool(import_path):
        raise SettingsError(
            "give either REPORT.json (draw a DXF) or --import DRAWING.dxf (read one), not "
            + ("both" if report else "neither")
        )
    if import_path:
        for flag, value in (
            ("--elements", elements_path),
            ("--image", image_path),
            ("--no-image", no_image),
            ("--absolute-image-path", absolute_image_path),
            ("--exaggeration", exaggeration),
        ):
            if value:
                raise SettingsError(f"{flag} is for drawing a DXF from a report, not with --import")
        if out_path and os.path.splitext(out_path)[1].lower() not in (".geojson", ".json"):
            raise SettingsError(
                f"-o {out_path}: with --import the output is GeoJSON (.geojson); shapefiles go to --shapefile STEM"
            )
        elements, written = elements_from_dxf(import_path, out_path, shapefile_stem=shapefile_stem, units=units)
        for note in elements.notes:
            click.echo(f"note: {note}", err=True)
        click.echo(f"read {_summary(elements)} from {import_path}")
        click.echo("wrote " + ", ".join(written))
        return

    if out_path and os.path.splitext(out_path)[1].lower() != ".dxf":
        raise SettingsError(f"-o {out_path}: the drawing is written as DXF; give a name ending in .dxf")
    if shapefile_stem and not elements_path:
        raise SettingsError("--shapefile needs --elements (or --import)")
    elements = read_elements(elements_path) if elements_path else None
    done = facade_dxf_from_report(
        report,
        out_path,
        elements=elements,
        image_path=image_path,
        no_image=no_image,
        units=units or "m",
        absolute_image_path=absolute_image_path,
        residual_exaggeration=exaggeration,
        dxfversion=dxf_version,
        shapefile_stem=shapefile_stem,
    )
    if elements is not None:
        for note in elements.notes:
            click.echo(f"note: {note}", err=True)
    r = done["report"]
    image = os.path.basename(done["image"]) if done["image"] else "none"
    click.echo(
        f"wrote {done['path']} ({units or 'm'}; image {image}; "
        f"{len(r.get('control', []))} control, {len(r.get('check', []))} check, "
        f"{len(r.get('dropped', []))} dropped points"
        + (f"; {_summary(elements)}" if elements is not None else "")
        + ")"
    )
