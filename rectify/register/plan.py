"""The plan a later photo is registered to: an earlier ``rectify image`` output, read back
through its report (:func:`rectify.formats.report_json.read_report`), with its grid and
its raster on that grid."""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np

from rectify.errors import InputFileError
from rectify.formats.report_json import Report, grid_from_report, read_report
from rectify.grid import OutputGrid
from rectify.writers.sheet.data import raster_image_path, read_raster_image

__all__ = ["Plan", "read_plan"]


@dataclass(frozen=True, eq=False)
class Plan:
    """An earlier photo-plane.

    report : its :class:`Report`; path : the report file (or "" for one made in memory);
    stem : the stem of its files; grid : its :class:`OutputGrid`; image : (H, W, 3) uint8
    BGR raster on ``grid``; valid : (H, W) bool, where the raster has photo; raster_path :
    the file ``image`` was read from.
    """

    report: Report
    path: str
    stem: str
    grid: OutputGrid
    image: np.ndarray
    valid: np.ndarray
    raster_path: str = ""

    @property
    def camera_name(self) -> str | None:
        return (self.report.section("camera") or {}).get("name")


def _raster_file(report: Report, folder: str) -> str:
    """The plan's GeoTIFF (lossless, its alpha the valid mask), else its PNG or JPEG view."""
    raster = report.section("raster")
    name = raster.get("path")
    if isinstance(name, str) and name:
        path = os.path.join(folder, os.path.basename(name))
        if os.path.isfile(path):
            return path
    try:
        return raster_image_path(report, folder, report.source)
    except InputFileError:
        missing = os.path.join(folder, os.path.basename(name)) if isinstance(name, str) and name else folder
        raise InputFileError(
            f"{report.source}: the plan's raster {missing} is missing; keep the report beside its "
            "GeoTIFF (or its PNG/JPEG view), or run `rectify image` again"
        ) from None


def read_plan(path) -> Plan:
    """The :class:`Plan` of a ``<stem>.report.json`` written by ``rectify image``.

    Raises InputFileError (one line naming the file) for a file that is not a rectify report,
    a report without a raster (a solve report), or a raster that is missing or not the
    report's size.
    """
    name = os.fspath(path)
    report = read_report(name)
    if not isinstance(report.get("rectify_version"), str) or not report.get("raster"):
        raise InputFileError(
            f"{name}: not the report of a rectify photo-plane (no rectify_version or raster section); "
            "give the <stem>.report.json that `rectify image` wrote"
        )
    grid = grid_from_report(report)
    folder = os.path.dirname(os.path.abspath(name))
    raster_path = _raster_file(report, folder)
    rgba = read_raster_image(raster_path, grid)
    image = cv2.cvtColor(np.ascontiguousarray(rgba[:, :, :3]), cv2.COLOR_RGB2BGR)
    valid = rgba[:, :, 3] > 127 if rgba.shape[2] == 4 else np.ones(grid.shape, bool)
    if not valid.any():
        raise InputFileError(f"{raster_path}: the plan's raster holds no photo (all of it is nodata)")
    stem = os.path.basename(name)
    stem = stem[: -len(".report.json")] if stem.endswith(".report.json") else os.path.splitext(stem)[0]
    return Plan(report, name, stem, grid, image, valid, raster_path)
