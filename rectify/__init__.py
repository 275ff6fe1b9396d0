"""rectify: metric photo-planes of building facades from photos.

Data flows one way: read the inputs, solve (lens correction, least-squares projective transform,
statistics, verdict), rectify (one resampling), write the products; a written report can be read
back. The functions below are the library's face; each hands the work to the module that owns it
(see docs/ARCHITECTURE.md for the rooms and the conventions, and the README for the commands).

They import their module when first called, so that ``import rectify`` (and so the command line's
start) stays light: OpenCV, SciPy, rasterio and ezdxf load only when a function needs them.

Examples
--------
>>> import rectify
>>> inputs = rectify.load_inputs("samples/facade_points.csv", "samples/camera.json",
...                              image_path="samples/facade.jpg")
>>> solution = rectify.solve_photo(inputs)
>>> solution.adjustment.redundancy
8
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # only for the annotations: the real imports happen in each function
    from rectify.actions.inputs import PhotoInputs
    from rectify.camera import BrownCamera
    from rectify.formats.report_json import Report
    from rectify.points import PointSet
    from rectify.settings import RasterSettings, SolveSettings
    from rectify.solution import Solution

__version__ = "0.1.0"

__all__ = [
    "read_points",
    "read_camera",
    "load_inputs",
    "solve",
    "solve_photo",
    "rectify_photo",
    "rectify_solution",
    "read_report",
]


def read_points(path: str | os.PathLike, *, min_control: int = 4) -> PointSet:
    """Read control and check points from a points CSV or a QGIS ``.points`` file.

    Parameters
    ----------
    path : str or os.PathLike
        Our CSV (``id,x_px,y_px,X,Y[,role][,sigma_px][,sigma_m]``, or ``E,N,H`` for 3D control) or a
        QGIS georeferencer ``.points`` file; the format is told from the header line.
    min_control : int, default 4
        Control points required (0 for a file of check points only).

    Returns
    -------
    PointSet
        The points, pixels in the frame the file gives them (see ``load_inputs`` for the conversion
        to the photo's raw frame), facade metres, roles and precisions.

    Raises
    ------
    rectify.errors.InputFileError
        The file is missing or unreadable.
    rectify.errors.PointsError
        Bad content, naming the file and line: a missing column, NaN, a duplicate id, an unknown
        role, a non-positive sigma, fewer than ``min_control`` control points.

    Examples
    --------
    >>> points = read_points("samples/facade_points.csv")
    >>> len(points.control), len(points.check)
    (8, 6)
    """
    from rectify.formats import read_points as read

    return read(path, min_control=min_control)


def read_camera(spec: str | os.PathLike, image_size: tuple[int, int] | None = None) -> BrownCamera:
    """Read a camera calibration (Brown model) from a file or a named preset.

    Parameters
    ----------
    spec : str or os.PathLike
        ``"preset:NAME"`` or a calibration file: OpenCV YAML/XML, Metashape or Agisoft Lens XML, or
        rectify's JSON; the format is detected from the content.
    image_size : (int, int), optional
        (width, height) in pixels, used only when the file does not state the calibrated size.

    Returns
    -------
    BrownCamera
        fx, fy, cx, cy (pixels, OpenCV convention: the centre of the top-left pixel at (0, 0)),
        k1, k2, k3, p1, p2 and the calibrated image size.

    Raises
    ------
    rectify.errors.InputFileError
        A missing, unreadable, too large or unknown file.
    rectify.errors.CameraError
        Malformed or unsupported content (terms the model cannot hold are refused, never dropped).

    Examples
    --------
    >>> camera = read_camera("samples/camera.json")
    >>> camera.width, camera.height, camera.fx
    (2400, 1600, 2200.0)
    """
    from rectify.formats.camera_files import read_camera as read

    return read(spec, image_size)


def load_inputs(
    points_path: str | os.PathLike | None,
    camera_spec: str | os.PathLike | None = None,
    *,
    image_path: str | os.PathLike | None = None,
    size: tuple[int, int] | None = None,
    locate_path: str | os.PathLike | None = None,
    decode_image: bool = True,
    points_frame: str = "display",
    auto_targets: Any = None,
) -> PhotoInputs:
    """Read the points, the camera and the photo (or only its size) of one facade photo.

    Parameters
    ----------
    points_path : str or os.PathLike or None
        The points file (see :func:`read_points`); None with ``auto_targets``.
    camera_spec : str or os.PathLike, optional
        The calibration (see :func:`read_camera`); None leaves the lens distortion uncorrected.
    image_path : str or os.PathLike, optional
        The photo; it is read in its raw sensor frame, EXIF orientation recorded, not applied.
    size : (int, int), optional
        (width, height) instead of a photo, for a solve without one.
    locate_path : str or os.PathLike, optional
        A CSV ``id,x_px,y_px`` of photo pixels to map to the facade with their precision.
    decode_image : bool, default True
        False reads only the photo's header (size, orientation).
    points_frame : {"display", "raw"}, default "display"
        The frame the pixel coordinates are in: as a viewer shows the photo, or the stored grid.
    auto_targets : rectify.targets.run.AutoTargets, optional
        Measure coded or seeded targets on the photo instead of reading pixels from a file.

    Returns
    -------
    PhotoInputs
        Points in raw photo pixels, the camera (not yet fitted to the photo size), the raw
        (width, height), the decoded photo or None, the pixels to locate and the image record.

    Raises
    ------
    rectify.errors.RectifyError
        Any unreadable or malformed input, naming the file and what to do. Inputs are never
        modified.

    Examples
    --------
    >>> inputs = load_inputs("samples/facade_points.csv", "samples/camera.json",
    ...                      image_path="samples/facade.jpg", decode_image=False)
    >>> inputs.image_size
    (2400, 1600)
    """
    from rectify.actions.inputs import load_inputs as load

    return load(
        points_path,
        camera_spec,
        image_path=image_path,
        size=size,
        locate_path=locate_path,
        decode_image=decode_image,
        points_frame=points_frame,
        auto_targets=auto_targets,
    )


def solve(
    points: PointSet,
    camera: BrownCamera | None,
    image_size: tuple[int, int],
    settings: SolveSettings | None = None,
    *,
    image_info: dict | None = None,
    locate: list[tuple[str, float, float]] | None = None,
) -> Solution:
    """Fit the projective transform of one photo by least squares, check it and judge it.

    The points are undistorted with the Brown model, a Hartley-normalised DLT starts a weighted
    Levenberg-Marquardt on the facade-space residuals; then come sigma0, the redundancy, the
    covariance, leave-one-out residuals, data snooping, the check points (which take no part in the
    fit), RMSE, CE90, NSSDA and the verdict against the drawing scale's tolerance.

    Parameters
    ----------
    points : PointSet
        The photo's points in raw photo pixels and facade metres.
    camera : BrownCamera or None
        Its calibration (scaled to a resized photo of the same aspect ratio), or None.
    image_size : (int, int)
        (width, height) of the photo in pixels.
    settings : SolveSettings, optional
        Scale, tolerance rule, blunder test; the defaults of :class:`rectify.settings.SolveSettings`.
    image_info : dict, optional
        The photo's record for the report (path, orientation, frame of the points).
    locate : list of (str, float, float), optional
        (id, u, v) photo pixels to map to the facade with their precision.

    Returns
    -------
    Solution
        The fit (``adjustment``), its surface (facade <-> photo), one ``PointResult`` per point
        (``results``), the check residuals, the tolerance and the ``verdict``.

    Raises
    ------
    rectify.errors.PointsError
        Points outside the photo, or too few.
    rectify.errors.DegenerateError
        A configuration that cannot fix the transform (collinear points, a fold).
    rectify.errors.CameraError
        A calibration that does not fit the photo, or points beyond its valid region.

    Examples
    --------
    >>> from rectify.settings import SolveSettings
    >>> points = read_points("samples/facade_points.csv")
    >>> solution = solve(points, read_camera("samples/camera.json"), (2400, 1600),
    ...                  SolveSettings.from_values(scale="1:50"))
    >>> solution.verdict, solution.adjustment.redundancy
    ('pass', 8)
    """
    from rectify.settings import SolveSettings
    from rectify.solution import solve as fit

    return fit(points, camera, image_size, settings or SolveSettings(), image_info=image_info, locate=locate)


def solve_photo(inputs: PhotoInputs, settings: SolveSettings | None = None) -> Solution:
    """:func:`solve` on the inputs :func:`load_inputs` read.

    Parameters
    ----------
    inputs : PhotoInputs
        From :func:`load_inputs`.
    settings : SolveSettings, optional
        Scale, tolerance rule, blunder test.

    Returns
    -------
    Solution
        As :func:`solve` returns it.

    Examples
    --------
    >>> inputs = load_inputs("samples/facade_points.csv", "samples/camera.json",
    ...                      image_path="samples/facade.jpg", decode_image=False)
    >>> round(1000 * solve_photo(inputs).adjustment.sigma0_m, 1)   # millimetres
    1.5
    """
    from rectify.actions.solve import solve_photo as fit
    from rectify.settings import SolveSettings

    return fit(inputs, settings or SolveSettings())


def rectify_photo(
    inputs: PhotoInputs,
    out_dir: str | os.PathLike,
    raster: RasterSettings | None = None,
    solve_settings: SolveSettings | None = None,
    *,
    elements: Any = None,
    stem: str | None = None,
    progress: Any = None,
) -> dict:
    """Solve, resample once and write the photo-plane of one photo.

    Parameters
    ----------
    inputs : PhotoInputs
        From :func:`load_inputs`, with control points.
    out_dir : str or os.PathLike
        The output folder (created if needed); files are named after the photo's stem.
    raster : RasterSettings, optional
        GSD, extent, interpolation, formats, compression; the defaults of
        :class:`rectify.settings.RasterSettings` (the design GSD of the scale).
    solve_settings : SolveSettings, optional
        Scale, tolerance rule, blunder test; a "k x GSD" tolerance refers to the raster's GSD.
    elements : rectify.elements.Elements, optional
        Drawn elements for the DXF, GeoJSON and Shapefile.
    stem : str, optional
        The file names' stem instead of the photo's.
    progress : callable, optional
        ``progress(done_rows, total_rows)`` while resampling.

    Returns
    -------
    dict
        The report as written to ``<stem>.report.json`` (``raster["files"]`` lists every file).

    Examples
    --------
    >>> import tempfile
    >>> from rectify.settings import RasterSettings, SolveSettings
    >>> inputs = load_inputs("samples/facade_points.csv", "samples/camera.json",
    ...                      image_path="samples/facade.jpg")
    >>> out = tempfile.mkdtemp()
    >>> report = rectify_photo(inputs, out, RasterSettings(gsd_m=0.02), SolveSettings.from_values(scale="1:100"))
    >>> report["raster"]["width"], report["raster"]["height"]
    (628, 428)
    >>> sorted(report["raster"]["files"])[:3]
    ['facade.dxf', 'facade.jgw', 'facade.jpg']
    """
    from rectify.actions.image import rectify_photo as run
    from rectify.settings import RasterSettings, SolveSettings

    return run(
        inputs,
        out_dir,
        raster or RasterSettings(),
        solve_settings or SolveSettings(),
        elements=elements,
        stem=stem,
        progress=progress,
    )


def rectify_solution(
    inputs: PhotoInputs,
    solution: Solution,
    out_dir: str | os.PathLike,
    raster: RasterSettings,
    gsd: float,
    *,
    elements: Any = None,
    stem: str | None = None,
    progress: Any = None,
) -> dict:
    """Write the products of an already solved photo: grid, one resampling, rasters, DXF, reports.

    Parameters
    ----------
    inputs : PhotoInputs
        From :func:`load_inputs` (the photo is decoded here if it was not).
    solution : Solution
        From :func:`solve` or :func:`solve_photo`.
    out_dir : str or os.PathLike
        The output folder.
    raster : RasterSettings
        Extent, interpolation, formats, compression.
    gsd : float
        The output pixel size in metres.
    elements : rectify.elements.Elements, optional
        Drawn elements for the DXF, GeoJSON and Shapefile.
    stem : str, optional
        The file names' stem instead of the photo's.
    progress : callable, optional
        ``progress(done_rows, total_rows)`` while resampling.

    Returns
    -------
    dict
        The report as written to ``<stem>.report.json``.

    Examples
    --------
    >>> import tempfile
    >>> from rectify.settings import RasterSettings
    >>> inputs = load_inputs("samples/facade_points.csv", "samples/camera.json",
    ...                      image_path="samples/facade.jpg", decode_image=False)
    >>> solution = solve_photo(inputs)
    >>> report = rectify_solution(inputs, solution, tempfile.mkdtemp(), RasterSettings(), 0.05)
    >>> report["raster"]["gsd_m"]
    0.05
    """
    from rectify.actions.image import rectify_solution as run

    return run(inputs, solution, out_dir, raster, gsd, elements=elements, stem=stem, progress=progress)


def read_report(path: str | os.PathLike) -> Report:
    """Read a report that ``rectify image``, ``solve --json``, ``batch`` or ``ortho`` wrote.

    Parameters
    ----------
    path : str or os.PathLike
        A ``<stem>.report.json``.

    Returns
    -------
    Report
        The typed record: one ``PointResult`` per point, the output grid, the underlay, the scale
        and the statistics, and the whole parsed report.

    Raises
    ------
    rectify.errors.InputFileError
        A missing, unreadable, oversized or malformed file, or a report lacking what is needed,
        naming the file and the key.

    Examples
    --------
    >>> import os, tempfile
    >>> from rectify.settings import RasterSettings
    >>> inputs = load_inputs("samples/facade_points.csv", "samples/camera.json",
    ...                      image_path="samples/facade.jpg")
    >>> out = tempfile.mkdtemp()
    >>> _ = rectify_photo(inputs, out, RasterSettings(gsd_m=0.05))
    >>> report = read_report(os.path.join(out, "facade.report.json"))
    >>> len(report.points)
    14
    """
    from rectify.formats.report_json import read_report as read

    return read(path)
