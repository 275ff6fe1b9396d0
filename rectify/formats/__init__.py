"""Readers and writers of input and interchange formats, one module per format, and the
registry that picks the reader of a file.

=====================  ==========================================  ===============================
module                 format                                      read / write
=====================  ==========================================  ===============================
``text``               any text input: size cap, UTF-8, line no.   :func:`~.text.read_text`
``camera_files``       camera calibrations (detected by content)   ``read_camera`` / ``write_camera``
``points_csv``         our control-points CSV, photo-pixels CSV    ``read_pixels`` / ``points_csv_text``,
                                                                   ``write_points_csv``
``qgis_points``        QGIS georeferencer ``.points``              (:func:`read_points`) / ``write_qgis_points``
``points3d``           3D points of an orthophoto (id, E, N, H)    ``read_points_3d``
``target_coords``      target coordinate list, seed pixels         ``read_coordinates``, ``read_seeds``
``lines_csv``          lines CSV, distances CSV                    ``read_lines``, ``read_distances`` / ``write_lines_csv``
``geojson``            facade elements as GeoJSON                  ``read_geojson`` / ``write_geojson``
``shapefile``          facade elements as ESRI Shapefiles          ``read_shapefile`` / ``write_shapefile``
``dxf_elements``       facade elements drawn in a DXF              ``read_dxf_elements`` (writer:
                                                                   :mod:`rectify.writers.dxf`)
``dxf_xdata``          the DXF vocabulary (layers, XDATA)          shared by reader and writer
``world_file``         world files (.pgw, .jgw, .tfw)              ``read_world_file`` / ``write_world_file``
``photo``              photos: header, EXIF orientation, pixels    ``read_header``, ``read_photo``
``mesh``               triangle meshes (PLY, OBJ, GLB/glTF)        ``read_mesh``
``cloud``              point clouds (LAS, LAZ, E57, PLY)           ``cloud_info``, ``iter_cloud``
``report_json``        the solve / image report ``.report.json``   ``read_report`` / ``write_report_json``
=====================  ==========================================  ===============================

:func:`read_points` tells our CSV from QGIS ``.points`` by the header line, whatever the
extension; :func:`read_elements` picks the reader by the extension (:data:`ELEMENT_READERS`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

from rectify.elements import Elements
from rectify.errors import InputFileError, PointsError
from rectify.formats.dxf_elements import read_dxf_elements
from rectify.formats.geojson import read_geojson
from rectify.formats.points_csv import points_from_table, read_points_table
from rectify.formats.qgis_points import is_qgis_table, qgis_points_from_table
from rectify.formats.shapefile import read_shapefile, shapefile_paths
from rectify.points import MIN_CONTROL, PointSet

#: Element readers by file extension (lower case). Each takes the path and ``units``, the
#: drawing units of a DXF (m, cm, mm; None: the drawing's $INSUNITS); GeoJSON and
#: shapefiles are in facade metres by definition and ignore it.
ELEMENT_READERS: dict[str, Callable[..., Elements]] = {
    ".geojson": lambda path, units=None: read_geojson(path),
    ".json": lambda path, units=None: read_geojson(path),
    ".shp": lambda path, units=None: read_shapefile(path),
    ".dxf": read_dxf_elements,
}


def read_elements(path, units: str | None = None) -> Elements:
    """Read elements by file type: .geojson / .json, .shp (or a shapefile stem), .dxf."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in ELEMENT_READERS and any(os.path.exists(p) for p in shapefile_paths(path).values()):
        ext = ".shp"  # the stem of a <stem>_polygons.shp / <stem>_lines.shp pair
    if ext not in ELEMENT_READERS:
        raise InputFileError(f"elements file {path}: unknown type; give a .geojson, .shp or .dxf file")
    return ELEMENT_READERS[ext](path, units=units)


def read_points(
    path: str | os.PathLike,
    *,
    min_control: int = MIN_CONTROL,
    plane_ids: Sequence[str] | None = None,
    fit_plane: bool = True,
) -> PointSet:
    """Read control points from our CSV (2D or 3D, :mod:`~rectify.formats.points_csv`) or a
    QGIS ``.points`` file (:mod:`~rectify.formats.qgis_points`).

    min_control : control points required (0 for a file of check points only, as a
        geometric rectification uses).
    plane_ids : control points that define the facade plane of points surveyed in E, N, H
        (at least 3, not collinear); None: a robust fit to the control points decides.
    fit_plane : False keeps points given in E, N, H as surveyed, without a facade plane (a
        cylinder or cone is fitted to them instead).

    The format is told from the header line, not the extension. Returns a PointSet with
    ``source = str(path)``; for 3D input its ``plane`` is set and each point has ``enh``
    and ``out_of_plane_m``. Raises InputFileError for a missing or unreadable file and
    PointsError naming the file and line for bad content, duplicate ids, unknown roles,
    non-positive sigmas or fewer than 4 control points.
    """
    table = read_points_table(path)
    if is_qgis_table(table):
        if plane_ids is not None:
            raise PointsError(
                f"--plane names wall points in E, N, H, but {path} is a QGIS .points file (2D); "
                "leave --plane out or give a points CSV with E, N, H"
            )
        return qgis_points_from_table(table, min_control=min_control)
    return points_from_table(table, min_control=min_control, plane_ids=plane_ids, fit_plane=fit_plane)
