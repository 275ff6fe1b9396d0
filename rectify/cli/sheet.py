"""``rectify sheet``: the drawing sheet (PDF) of a rectified facade at a stated scale."""

from __future__ import annotations

import click

from rectify.cli.options import elements_option, enum_choice, image_option, scale_option
from rectify.formats import read_elements
from rectify.paper import PaperOrientation
from rectify.writers.sheet.pdf import sheet_from_report


@click.command(short_help="PDF drawing sheet of a rectified facade at scale, with title block and point table.")
@click.argument("report", metavar="REPORT.json")
@click.option("--paper", default="A3", show_default=True, metavar="A0..A4|WxHmm", help="Paper size.")
@click.option(
    "--orientation",
    type=enum_choice(PaperOrientation),
    default="auto",
    show_default=True,
    help="auto: the one needing fewer sheets.",
)
@scale_option("Drawing scale (default: the report's).")
@elements_option("Elements to draw, with their ids.")
@click.option("--project", default="", help="Project name for the title block (default: the report's).")
@click.option("--facade", default=None, help="Facade name for the title block (default: the report's stem).")
@image_option("The rectified image (default: the one listed in the report, beside it).", metavar="PNG|JPEG|TIF")
@click.option(
    "--exaggeration",
    type=float,
    metavar="K",
    help="Residual vectors drawn K times their size (default: automatic, stated on the sheet).",
)
@click.option(
    "-o", "--out", "out_path", metavar="facade.pdf", help="Output PDF (default: <stem>.pdf beside the report)."
)
def command(report, paper, orientation, scale, elements_path, project, facade, image_path, exaggeration, out_path):
    """Draw REPORT.json's rectified image at true scale (1 m = 1000/N mm on paper) with a
    coordinate grid in facade metres, scale bar, up arrow, control and check points with
    their residual vectors, drawn elements, and a title block with the verdicts; then a page
    with the point table and the GSD map. A facade that does not fit the paper at that scale
    is split over numbered sheets with overlaps, match lines and a key plan, never shrunk.
    """
    elements = read_elements(elements_path) if elements_path else None
    result = sheet_from_report(
        report,
        out_path,
        paper=paper,
        orientation=orientation,
        scale=scale,
        elements=elements,
        project=project,
        facade=facade,
        image_path=image_path,
        exaggeration=exaggeration,
    )
    t = result.tiling
    how = "1 sheet" if len(t.tiles) == 1 else f"{len(t.tiles)} sheets ({t.rows} x {t.cols}, key plan on each)"
    click.echo(
        f"wrote {result.path}: {how} of {t.frame.width:g} x {t.frame.height:g} mm at 1:{t.scale:g}, "
        f"{result.pages} pages in all; residuals drawn x {result.exaggeration:g}"
    )
