"""What a drawing sheet shows, read from a ``rectify image`` report (:mod:`rectify.writers.sheet.pdf`).

- :func:`sheet_points`: one record per point (control, dropped, check) from the report;
- :func:`read_raster_image`: the rectified image beside the report (PNG, JPEG or GeoTIFF);
- :func:`report_gsd_map`: the GSD map over the raster, recomputed from the report's camera
  and transform (the report keeps only its summary);
- :func:`title_fields`: the title block's texts (verdicts, accuracy, the specification and the
  statistic it compares, camera).
"""

from __future__ import annotations

import math
import os
import warnings

import cv2
import numpy as np

from rectify.bounds import MAX_IMAGE_SIDE_PX
from rectify.camera import JSON_VERSION, BrownCamera
from rectify.errors import InputFileError, RectifyError, SettingsError
from rectify.formats.photo import DEFAULT_MAX_PIXELS, check_image_size, read_header, read_photo
from rectify.formats.report_json import Report
from rectify.grid import OutputGrid
from rectify.gsd_map import GsdMap, gsd_map
from rectify.homography import ProjectiveTransform
from rectify.results import PointResult
from rectify.surface import PlaneSurface
from rectify.tolerance import parse_scale

RASTER_PREFERENCE = ((".png",), (".jpg", ".jpeg"), (".tif", ".tiff"))


def finite(v) -> float | None:
    """``float(v)`` for a finite number, else None (a value the sheet leaves blank)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def sheet_points(report: Report) -> list[PointResult]:
    """Control, dropped and check points of a report, in that order; points without facade
    X, Y (a geometric solution's) are not drawn, nor the virtual control points of a fit to
    lines (``geometric.observations``: their residuals are 0 by construction)."""
    virtual = bool((report.get("geometric") or {}).get("observations"))
    roles = ("check",) if virtual else ("control", "dropped", "check")
    return [p for p in report.points_of(*roles) if finite(p.X) is not None and finite(p.Y) is not None]


def point_flag(p: PointResult) -> str:
    """The flag column of the point table: "blunder, dropped", "OUTLIER", "over tolerance"."""
    flags = []
    if p.role == "dropped":
        flags.append("blunder, dropped")
    elif p.outlier:
        flags.append("OUTLIER")
    if p.verdict == "fail":
        flags.append("over tolerance")
    return ", ".join(flags)


def raster_image_path(report: Report, folder: str, source: str) -> str:
    """The rectified image listed in the report's raster.files: PNG, else JPEG, else GeoTIFF."""
    raster = report.get("raster") or {}
    files = [str(f) for f in raster.get("files") or []]
    # Only the photo-plane itself: not the side rasters beside it (<stem>.relief.tif, a mosaic's
    # <stem>.mosaic.png), whose stems are longer than the photo-plane's.
    stems = [os.path.splitext(f)[0] for f in files]
    main = (
        os.path.splitext(os.path.basename(str(raster["path"])))[0]
        if raster.get("path")
        else min(stems, key=len, default=None)
    )
    files = [f for f, s in zip(files, stems) if s == main]
    for exts in RASTER_PREFERENCE:
        for name in files:
            if os.path.splitext(name)[1].lower() in exts:
                path = os.path.join(folder, name)
                if not os.path.isfile(path):
                    raise InputFileError(
                        f"{source} lists the image {name}, but {path} does not exist; "
                        "keep the report beside its images or give --image"
                    )
                return path
    raise InputFileError(f"{source} lists no PNG, JPEG or GeoTIFF of the raster; give --image")


def read_raster_image(path: str, grid: OutputGrid) -> np.ndarray:
    """(h, w, 3) RGB or (h, w, 4) RGBA uint8 of the rectified image; must be grid's size.

    PNG and JPEG through :func:`rectify.formats.photo.read_photo` (the one capped reader:
    the header is read and its size checked, against the decompression-bomb cap and then
    against the report's raster, before any pixel is decoded); a GeoTIFF by rasterio (which
    reads every compression GDAL has), its mask as alpha, its header checked the same way.
    16-bit images are scaled to 8 bits.
    """
    ext = os.path.splitext(path)[1].lower()
    if ext in (".tif", ".tiff"):
        img = _read_geotiff(path, grid)
    else:
        cap = _underlay_cap(grid)
        width, height, _ = read_header(path, cap)
        _check_raster_size(path, width, height, grid)
        photo = read_photo(path, cap)
        raw = photo.image
        img = cv2.cvtColor(raw, cv2.COLOR_GRAY2RGB) if raw.ndim == 2 else cv2.cvtColor(raw, cv2.COLOR_BGR2RGB)
        if photo.alpha is not None:
            img = np.dstack([img, photo.alpha])
    if img.dtype != np.uint8:
        img = (img.astype(np.float64) / np.iinfo(img.dtype).max * 255.0 + 0.5).astype(np.uint8)
    return img


def _underlay_cap(grid: OutputGrid) -> float:
    """The decompression-bomb cap of an underlay: the photo cap, or the report's own raster
    when that is larger (an output made with --force); its size must equal that raster anyway."""
    return max(float(DEFAULT_MAX_PIXELS), float(grid.width) * float(grid.height))


def _check_raster_size(path: str, width: int, height: int, grid: OutputGrid) -> None:
    if (width, height) != (grid.width, grid.height):
        raise InputFileError(
            f"image {path} is {width} x {height} px but the report's raster is "
            f"{grid.width} x {grid.height} px: the image belongs to another run"
        )


def _read_geotiff(path: str, grid: OutputGrid) -> np.ndarray:
    import rasterio  # heavy third-party import, only for a GeoTIFF underlay

    try:
        with warnings.catch_warnings():
            # placed by the report's grid, not by its own georeference: a plain TIFF is fine
            warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
            with rasterio.open(path) as ds:
                check_image_size(path, ds.width, ds.height, _underlay_cap(grid))  # before any pixel is read
                _check_raster_size(path, ds.width, ds.height, grid)
                bands = ds.read()
                mask = ds.dataset_mask()
    except rasterio.errors.RasterioIOError as exc:
        raise InputFileError(f"image {path}: cannot be read ({exc})") from None
    img = np.moveaxis(bands, 0, -1)
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    img = img[:, :, :3] if img.shape[2] >= 3 else img
    if (mask == 0).any():
        alpha = (
            mask.astype(img.dtype) if img.dtype == np.uint8 else (mask > 0).astype(img.dtype) * np.iinfo(img.dtype).max
        )
        img = np.dstack([img, alpha])
    return np.ascontiguousarray(img)


def report_gsd_map(report: Report, grid: OutputGrid) -> GsdMap | None:
    """The GSD map over the raster from the report's camera model and transform; None when the
    report lacks them (a mosaic's report, a report of another version).

    Raises InputFileError naming the report and the key for a camera model or an image size
    that cannot be used (the homography is checked by the reader,
    :func:`rectify.formats.report_json.report_from_dict`).
    """
    matrix = report.get("homography")
    model = report.section("camera").get("model")
    image = report.section("image")
    if matrix is None or not (model or ("width" in image and "height" in image)):
        return None
    if isinstance(model, dict) and model.get("version") != JSON_VERSION:
        return None  # a camera model of another version of rectify
    size = None
    try:
        camera = BrownCamera.from_dict(model) if model else None
    except RectifyError as exc:
        raise InputFileError(f"{report.source}: key 'camera.model': {exc} (not a report rectify wrote)") from None
    if camera is None:
        size = (image["width"], image["height"])
        if not all(isinstance(v, int) and not isinstance(v, bool) and 0 < v <= MAX_IMAGE_SIDE_PX for v in size):
            raise InputFileError(
                f"{report.source}: keys 'image.width', 'image.height' must be whole numbers of pixels "
                f"(1 to {MAX_IMAGE_SIDE_PX:,}), got {size[0]!r}, {size[1]!r} (not a report rectify wrote)"
            )
    step = max(4, int(math.ceil(max(grid.width, grid.height) / 200)))  # ~200 cells across
    try:
        return gsd_map(camera, PlaneSurface(ProjectiveTransform(matrix)), grid, step, image_size=size)
    except (RectifyError, ValueError):  # a geometry the map cannot be computed for: the sheet goes without
        return None


def _mm(v) -> str:
    return "-" if v is None else f"{v * 1000:.1f} mm"


def resolution_text(report: Report) -> tuple[str | None, str]:
    """(verdict, sentence) on resolution: the report's own resolution verdict ("pass", "fail"
    or "none") when it has one; otherwise None and the GSD map's figures against the design
    GSD, stated without a verdict."""
    res = report.get("resolution")
    if isinstance(res, dict) and res.get("verdict") in ("pass", "fail", "none"):
        return res["verdict"], str(res.get("text") or f"resolution {res['verdict']}")
    g = report.get("gsd_map") or {}
    design = g.get("design_gsd_m") or (report.get("scale") or {}).get("design_gsd_m")
    if g.get("median_m") is None:
        return None, "no GSD map in the report"
    spread = (
        f"source GSD {_mm(g.get('min_m'))} to {_mm(g.get('max_m'))}, median {_mm(g.get('median_m'))}"
        f" (output raster {_mm(finite((report.get('raster') or {}).get('gsd_m')))})"
    )
    if not design or g.get("share_meeting_design") is None:
        return None, spread + "; no design GSD (the report has no drawing scale)"
    share = float(g["share_meeting_design"])
    return None, f"{spread}; design GSD {_mm(design)}: {100 * share:.0f} % of the seen facade meets it"


def title_fields(report: Report) -> dict:
    """Texts of the title block (all str)."""
    cam = report.get("camera") or {}
    model = cam.get("model") or {}
    calib = "calibrated" if cam.get("calibrated") else "not calibrated (nominal focal length)"
    size = f"{model.get('width')} x {model.get('height')} px" if model.get("width") else ""
    camera = "; ".join(
        s for s in (str(cam.get("name") or "unnamed camera"), calib, size, str(cam.get("note") or "")) if s
    )
    verdict = str(report.get("verdict") or "none")
    tol = report.get("tolerance_m")
    rule = str(report.get("tolerance_rule") or "")
    tolerance = f"{tol * 1000:.1f} mm ({rule})" if isinstance(tol, (int, float)) else "none (no scale or tolerance)"
    spec = report.get("specification") or {}
    if spec.get("name") not in (None, "egr"):  # a named specification: its statistic against its threshold
        tolerance = f"{spec.get('title')}; {spec.get('text')}"
    elif spec.get("text") and isinstance(tol, (int, float)):
        tolerance = f"{tol * 1000:.1f} mm ({spec['text']})"
    res_verdict, res_text = resolution_text(report)
    return {
        "camera": camera,
        "control": _control_text(report),
        "check": (
            f"{report.get('n_check', 0)} points, RMSE {_mm(finite(report.get('rmse_check_m')))}"
            if report.get("n_check")
            else "none"
        ),
        "tolerance": tolerance,
        "verdict": verdict,
        "resolution_verdict": res_verdict,  # None: the report has no resolution verdict
        "resolution": res_text,
        "date": str(report.get("created") or "")[:10],
        "report_version": str(report.get("rectify_version") or "?"),
        "gsd": _mm(finite((report.get("raster") or {}).get("gsd_m"))),
    }


def _control_text(report: Report) -> str:
    """The sheet's control line: the control points and their RMSE, or for a fit to lines its
    real observations and redundancy (its control points are virtual)."""
    geo = report.get("geometric") or {}
    obs = geo.get("observations") or []
    if not obs:
        model = " (camera resected in 3D)" if report.get("model") == "resection" else ""
        return f"{report.get('n_control', 0)} points{model}, RMSE {_mm(finite(report.get('rmse_control_m')))}"
    n_lines = sum(1 for o in obs if o.get("kind") == "line")
    return f"fit to {n_lines} lines and {len(obs) - n_lines} scale observations, redundancy {geo.get('redundancy')}"


def check_scale(report: Report, scale) -> float:
    """The drawing scale's denominator: ``scale`` (1:N text or number) or the report's."""
    if scale is None:
        scale = (report.get("scale") or {}).get("denominator")
        if scale is None:
            raise SettingsError("the report has no drawing scale; give --scale 1:N")
    return parse_scale(scale)
