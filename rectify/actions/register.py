"""``rectify register`` and ``rectify change``: a later photo on an earlier plan's grid, and
what changed between two photo-planes of one frame.

:func:`register_photo` and :func:`compare_plans` do all the work and write nothing, so every
error a person can cause (a plan that is not a rectify report or whose raster is missing, a
photo of another facade, two outputs on different frames) is raised before a file exists;
:func:`write_registration` and :func:`write_comparison` then write the set through the
products writer of ``rectify image`` (:func:`rectify.writers.products.write_products`): the
GeoTIFF on the plan's grid, the JPEG + world file, the plan's view beside it (the DXF's
second underlay), the DXF with a ``CHANGE`` layer, the change polygons as GeoJSON (and
Shapefile), the predicted sigma map and the difference as float GeoTIFFs, and the JSON and
HTML reports. The caller stages the set (:func:`rectify.writers.staging.staged_outputs`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from rectify.actions.inputs import load_inputs
from rectify.camera import BrownCamera
from rectify.elements import Element, Elements
from rectify.errors import SettingsError
from rectify.formats import read_points
from rectify.formats.mask import read_mask
from rectify.formats.photo import points_to_raw
from rectify.grid import OutputGrid
from rectify.register.change import ChangeResult, detect_changes
from rectify.register.fit import Registration, Ties, check_points, fit_registration
from rectify.register.matching import find_ties
from rectify.register.plan import Plan, read_plan
from rectify.register.report import change_report, registration_report
from rectify.resample.resampler import Resampler
from rectify.resample.sampling import DEFAULT_INTERPOLATION
from rectify.settings import OutputFormat, RasterSettings, RegisterSettings
from rectify.surface.plane import PlaneSurface
from rectify.writers.products import FloatRaster, write_products
from rectify.writers.raster_view import write_view
from rectify.writers.report_register import change_html, registration_html

__all__ = [
    "RegisterResult",
    "register_photo",
    "write_registration",
    "compare_plans",
    "write_comparison",
    "change_elements",
]

TILE = 1024
#: The layer of the plan's underlay in the DXF (the new raster's is the photo-plane's own).
PLAN_LAYER = "PLAN_IMAGE"
#: The layer of the change polygons (DXF, GeoJSON, Shapefile).
CHANGE_LAYER = "CHANGE"
#: Below this share of the plan covered, the report says the photo covers only part of it.
PARTIAL_SHARE = 0.98


@dataclass(frozen=True, eq=False)
class RegisterResult:
    """A later raster on a plan's grid and what changed.

    plan : the :class:`Plan` (or the earlier one of ``rectify change``); registration : the
    :class:`Registration` (None for ``rectify change``); change : the :class:`ChangeResult`;
    data (H, W, 3) uint8 BGR and valid (H, W) bool : the later raster on the plan's grid;
    report : the report dict without its files; stem : the files' stem; photo, camera : the
    new photo's array and BrownCamera for the HTML report (None for ``rectify change``).
    """

    plan: Plan
    registration: Registration | None
    change: ChangeResult
    data: np.ndarray
    valid: np.ndarray
    report: dict
    stem: str
    photo: np.ndarray | None = None
    camera: BrownCamera | None = None


TieFinder = Callable[[np.ndarray, BrownCamera, Plan, "np.ndarray | None"], Ties]


def _check_points(inputs, camera: BrownCamera, path: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The check points of ``--points``: (undistorted pixels (N, 2), facade metres (N, 2), ids)."""
    points = read_points(path, min_control=0)
    w, h = inputs.image_size
    if inputs.image_info.get("points_frame") == "display" and inputs.image_info.get("exif_orientation", 1) != 1:
        points = points_to_raw(points, inputs.image_info["exif_orientation"], w, h)
    use = [p for p in points.points if p.role != "off"]
    if not use:
        raise SettingsError(f"{path}: no check points (every point has role off)")
    uv = camera.undistort(np.array([[p.u, p.v] for p in use]), ids=[p.id for p in use])
    return uv, np.array([[p.X, p.Y] for p in use]), [p.id for p in use]


def _overlap(plan: Plan, valid: np.ndarray) -> dict:
    both = plan.valid & valid
    share = float(both.sum()) / float(plan.valid.sum())
    return {"share_of_plan": share, "area_m2": float(both.sum()) * plan.grid.gsd**2}


def _resample(photo: np.ndarray, camera: BrownCamera, reg: Registration, grid: OutputGrid):
    resampler = Resampler(
        photo,
        camera if camera.calibrated else None,
        PlaneSurface(reg.transform),
        grid,
        DEFAULT_INTERPOLATION,
        RasterSettings().antialias.resampler_value,
        photo_size=(photo.shape[1], photo.shape[0]),
    )
    data, valid = resampler.empty_output()
    resampler.fill(data, valid, TILE)
    return _bgr(data), valid


def _bgr(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 of a grey or colour raster of any depth."""
    img = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=2)
    img = img[:, :, :3]
    if img.dtype == np.uint16:
        img = (img // 257).astype(np.uint8)
    elif img.dtype != np.uint8:
        img = np.clip(np.rint(img.astype(np.float64) * 255.0), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


def register_photo(
    photo_path,
    plan_path,
    *,
    camera: str | None = None,
    points: str | None = None,
    mask: str | None = None,
    settings: RegisterSettings = RegisterSettings(),
    ties: TieFinder | None = None,
    stem: str | None = None,
) -> RegisterResult:
    """Register the photo ``photo_path`` to the plan of the report ``plan_path`` and map what
    changed (writes nothing; module docstring).

    camera : the new photo's calibration (file or preset; None: no distortion correction);
    points : check points measured again (id, x_px, y_px on the new photo, X, Y); mask : an
    image of the photo's size, nonzero where ties may be; ties : the tie finder (the block's
    SIFT matcher; tests give ties from the truth); stem : the files' stem (default the photo's).
    """
    plan = read_plan(plan_path)
    inputs = load_inputs(None, camera, image_path=photo_path)
    assert inputs.photo is not None  # load_inputs decodes the photo it is given
    w, h = inputs.image_size
    cam = (inputs.camera or BrownCamera.uncalibrated(w, h)).fit_to_image(w, h, photo=str(photo_path))
    mask_img = None if mask is None else read_mask(mask, (w, h))
    found = (ties or find_ties)(inputs.photo.image, cam, plan, mask_img)
    what = f"{photo_path}"
    reg = fit_registration(found, plan.grid, alpha=settings.alpha, photo_size=(w, h), camera=cam, what=what)
    data, valid = _resample(inputs.photo.image, cam, reg, plan.grid)
    overlap = _overlap(plan, valid)
    check = None
    if points is not None:
        uv, XY, ids = _check_points(inputs, cam, points)
        check = check_points(reg.transform, uv, XY, ids)
    change = detect_changes(
        plan.image, plan.valid, data, valid, plan.grid, min_area_m2=settings.min_area_m2, k_mad=settings.k_mad
    )
    notes = []
    if overlap["share_of_plan"] < PARTIAL_SHARE:
        notes.append(
            f"the new photo covers {100 * overlap['share_of_plan']:.0f} % of the plan: it is registered, and "
            "compared, where it overlaps"
        )
    stem = stem or os.path.splitext(os.path.basename(os.fspath(photo_path)))[0]
    image = {k: v for k, v in inputs.image_info.items() if k != "notes"}
    report = registration_report(
        plan,
        reg,
        change,
        camera=cam,
        image={"width": w, "height": h, **image},
        stem=stem,
        tif=True,
        overlap=overlap,
        check=check,
        notes=notes,
    )
    return RegisterResult(plan, reg, change, data, valid, report, stem, inputs.photo.image, cam)


def change_elements(change: ChangeResult, source: str, review: Mapping[str, Mapping] | None = None) -> Elements:
    """The change polygons as :class:`Elements` on the ``CHANGE`` layer, with their area,
    mean difference and mean luminance change; what the DXF, GeoJSON and Shapefile of a
    registration hold.

    review : polygon id -> {"keep": bool, "note": str} (a person's review of the changes):
    polygons with keep False are left out, a non-empty note becomes the ``note`` property;
    None keeps every polygon.
    """
    out = []
    for p in change.polygons:
        seen = (review or {}).get(p["id"]) or {}
        if not seen.get("keep", True):
            continue
        props = {
            "area_m2": round(p["area_m2"], 6),
            "mean_difference": round(p["mean_difference"], 2),
            "mean_luminance_change": round(p["mean_luminance_change"], 2),
        }
        note = str(seen.get("note") or "").strip()
        if note:
            props["note"] = note
        out.append(Element(p["id"], CHANGE_LAYER, "polygon", p["coords"], props))
    return Elements(tuple(out), source=source)


def _floats(result: RegisterResult) -> list[FloatRaster]:
    diff = result.change.difference
    out = [
        FloatRaster(
            ".difference.tif",
            ("colour distance after normalisation (0-255 levels)",),
            lambda rows: [diff[rows]],
            {"quantity": "change difference", "threshold": f"{result.change.threshold:.3f}"},
        )
    ]
    if result.registration is not None:
        sig = result.registration.sigma.full(result.plan.grid)
        out.append(
            FloatRaster(
                ".sigma.tif",
                ("predicted 1-sigma position error of the registration (m)",),
                lambda rows: [sig[rows]],
                {"quantity": "registration sigma, metres"},
            )
        )
    return out


def _write_set(result: RegisterResult, out_dir, raster: RasterSettings, extra_sections) -> list[str]:
    os.makedirs(out_dir, exist_ok=True)
    stem, plan = result.stem, result.plan
    plan_view = os.path.join(out_dir, f"{stem}_plan.jpg")
    written = write_view(plan_view, plan.image, plan.valid, plan.grid, "jpg")
    underlays = [(plan_view, PLAN_LAYER)] if raster.dxf and raster.views else []
    report = dict(result.report)
    report["raster"] = dict(report["raster"], files=[os.path.basename(p) for p in written])
    return write_products(
        out_dir,
        stem,
        result.data,
        result.valid,
        plan.grid,
        report,
        raster,
        elements=change_elements(result.change, stem),
        photo=result.photo,
        camera=result.camera if result.camera is not None and result.camera.calibrated else None,
        extra_sections=extra_sections,
        floats=_floats(result),
        underlays=underlays,
    )


def write_registration(result: RegisterResult, out_dir, raster: RasterSettings = RasterSettings()) -> list[str]:
    """Write the set of ``rectify register`` into ``out_dir`` (module docstring); return the
    file names as the written report lists them."""
    sections = (registration_html(result.report, result.plan, result.data, result.valid, result.change),)
    return _write_set(result, out_dir, raster, sections)


def compare_plans(a_path, b_path, settings: RegisterSettings = RegisterSettings()) -> RegisterResult:
    """What changed from the photo-plane of report ``a_path`` to that of ``b_path`` (writes
    nothing). SettingsError when they are not on the same frame (grid)."""
    a, b = read_plan(a_path), read_plan(b_path)
    if not _same_grid(a.grid, b.grid):
        raise SettingsError(
            f"{b_path} is not on the grid of {a_path} ({b.grid.width}x{b.grid.height} px at {b.grid.gsd:g} m from "
            f"{b.grid.extent[0]:g}, {b.grid.extent[3]:g} against {a.grid.width}x{a.grid.height} px at "
            f"{a.grid.gsd:g} m from {a.grid.extent[0]:g}, {a.grid.extent[3]:g}): register the later photo to "
            "the plan first (rectify register NEW --to PLAN.report.json)"
        )
    change = detect_changes(
        a.image, a.valid, b.image, b.valid, a.grid, min_area_m2=settings.min_area_m2, k_mad=settings.k_mad
    )
    stem = f"{b.stem}.change"
    report = change_report(a, b, change, stem=stem)
    return RegisterResult(a, None, change, b.image, b.valid, report, stem)


def _same_grid(a: OutputGrid, b: OutputGrid) -> bool:
    if (a.width, a.height) != (b.width, b.height):
        return False
    tol = 1e-6 * a.gsd
    return all(abs(x - y) <= tol for x, y in zip(tuple(a.transform)[:6], tuple(b.transform)[:6]))


def write_comparison(result: RegisterResult, out_dir) -> list[str]:
    """Write the set of ``rectify change`` (the later view, the plan's view, the DXF with both
    underlays and the CHANGE layer, the polygons, the difference, the reports)."""
    raster = RasterSettings(formats=(OutputFormat.JPG,))
    sections = (change_html(result.report, result.plan, result.data, result.valid, result.change),)
    return _write_set(result, out_dir, raster, sections)
