"""The library action behind ``rectify dxf``: the DXF of an already rectified facade from its
``<stem>.report.json`` (:func:`facade_dxf_from_report`), and the elements of a DXF drawn over
rectify's output read back as GeoJSON and shapefiles (:func:`elements_from_dxf`)."""

from __future__ import annotations

import os

from rectify.errors import InputFileError
from rectify.formats.dxf_elements import read_dxf_elements
from rectify.formats.geojson import write_geojson
from rectify.formats.report_json import Report, grid_from_report, read_report, underlay_from_report
from rectify.formats.shapefile import check_shapefile, write_shapefile
from rectify.formats.world_file import read_world_file, world_file_path
from rectify.writers.dxf import write_facade_dxf


def _checked_underlay(report: Report, report_path: str, grid, folder: str, image_path) -> str:
    """The underlay image: ``image_path`` or the view listed in the report; its world file,
    when there is one, must agree with the report's grid."""
    image = os.fspath(image_path) if image_path else underlay_from_report(report, folder)
    if image is None:
        raise InputFileError(f"{report_path} lists no PNG or JPEG of the raster; give --image or --no-image")
    if not os.path.isfile(image):
        raise InputFileError(f"underlay image {image}: no such file; give --image or --no-image")
    if os.path.exists(world_file_path(image)):
        t = read_world_file(image)
        err = max(abs(a - b) for a, b in zip(tuple(t)[:6], tuple(grid.transform)[:6]))
        if err > 1e-9 * max(1.0, abs(grid.transform.c), abs(grid.transform.f)):
            raise InputFileError(
                f"the world file of {image} does not match the raster grid in "
                f"{report_path}: the image belongs to another run"
            )
    return image


def facade_dxf_from_report(
    report_path,
    out_path=None,
    *,
    elements=None,
    image_path=None,
    no_image=False,
    units: str = "m",
    absolute_image_path: bool = False,
    residual_exaggeration: float | None = None,
    dxfversion: str = "R2010",
    shapefile_stem=None,
) -> dict:
    """``rectify dxf REPORT.json``: write the DXF of an already rectified facade from its
    ``<stem>.report.json``.

    out_path : default ``<stem>.dxf`` beside the report. elements : Elements or None.
    image_path : the underlay (default: the PNG, else the JPEG, listed in the report's
        raster.files, beside the report); when its world file exists it must agree with
        the report's grid (else the image belongs to another run). no_image : no underlay.
    units, absolute_image_path, residual_exaggeration, dxfversion : as
        :func:`rectify.writers.dxf.write_facade_dxf`. shapefile_stem : also write the
        elements as ``<stem>_polygons.shp`` / ``<stem>_lines.shp``.
    Returns {"path", "image", "grid", "report"}.
    """
    report_path = os.fspath(report_path)
    report = read_report(report_path)
    grid = grid_from_report(report)
    folder = os.path.dirname(os.path.abspath(report_path))
    name = os.path.basename(report_path)
    stem = name[: -len(".report.json")] if name.endswith(".report.json") else os.path.splitext(name)[0]
    out_path = os.fspath(out_path) if out_path else os.path.join(folder, f"{stem}.dxf")
    image = None if no_image else _checked_underlay(report, report_path, grid, folder, image_path)
    if shapefile_stem:
        check_shapefile(elements, shapefile_stem)  # before the DXF: a refusal writes nothing
    write_facade_dxf(
        out_path,
        report,
        grid,
        image,
        elements=elements,
        facade=stem,
        units=units,
        absolute_image_path=absolute_image_path,
        residual_exaggeration=residual_exaggeration,
        dxfversion=dxfversion,
    )
    if shapefile_stem:
        write_shapefile(elements, shapefile_stem, os.path.splitext(os.path.basename(out_path))[0])
    return {"path": out_path, "image": image, "grid": grid, "report": report.data}


def elements_from_dxf(drawing_path, out_path=None, *, shapefile_stem=None, units: str | None = None):
    """``rectify dxf --import``: the elements (polylines per layer) of a DXF drawn over
    rectify's output, written as GeoJSON (``out_path``, default ``<drawing>.geojson``) and,
    with ``shapefile_stem``, as shapefiles. Returns (Elements, paths written: the GeoJSON
    and the .shp files)."""
    elements = read_dxf_elements(drawing_path, units=units)
    if shapefile_stem:
        check_shapefile(elements, shapefile_stem)  # before the GeoJSON: a refusal writes nothing
    stem = os.path.splitext(drawing_path)[0]
    out = out_path or stem + ".geojson"
    write_geojson(elements, out, name=os.path.basename(stem))
    written = [out]
    if shapefile_stem:
        written += [p for p in write_shapefile(elements, shapefile_stem, os.path.basename(stem)) if p.endswith(".shp")]
    return elements, written
