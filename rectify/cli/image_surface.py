"""``rectify image --surface cylinder|cone`` (the development of a curved wall,
:func:`rectify.actions.surfaces.develop_image`) and ``rectify image --planes`` (a stepped wall,
:func:`rectify.actions.surfaces.rectify_stepped`), read and written as ``rectify image`` does."""

from __future__ import annotations

import os

from rectify.actions.inputs import load_inputs
from rectify.actions.surfaces import develop_image, rectify_stepped
from rectify.cli.options import parse_plane_ids, solve_settings_from, surface_settings_from
from rectify.cli.output import progress_bar
from rectify.errors import SettingsError
from rectify.formats import read_elements
from rectify.formats.geojson import read_planes_geojson
from rectify.formats.photo import is_colour_jpeg
from rectify.settings import RasterSettings
from rectify.writers import staging
from rectify.writers.dxf import retarget_underlay


def _refuse(params: dict, what: str, options) -> None:
    if not params["points_path"]:
        raise SettingsError(f"{what} needs control points (--points), in E, N, H")
    for key, option in options:
        if params.get(key):
            raise SettingsError(f"{what}: leave {option} out")


def _staged(out_dir, inputs, raster: RasterSettings, desc: str, run) -> dict:
    """``run(stage, progress)`` inside the staging folder of ``out_dir`` (installed whole)."""
    stem = os.path.splitext(os.path.basename(inputs.image_info["path"]))[0]
    with progress_bar(total=None, unit="rows", desc=desc, leave=False) as bar:

        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)

        with staging.staged_outputs(out_dir, stem) as stage:
            report = run(stage, progress)
            if raster.dxf and raster.dxf_absolute_image_path:
                retarget_underlay(os.path.join(stage, f"{stem}.dxf"), stage, os.path.abspath(out_dir))
    return report


_NOT_WITH = (
    ("lines_path", "--lines"),
    ("distances_path", "--distances"),
    ("coords_path", "--coords"),
)


def develop_command(photo, out_dir, raster: RasterSettings, params: dict) -> dict:
    """Read, develop and write one photo of a cylinder or cone; return the report."""
    surface = surface_settings_from(**params)
    what = f"--surface {surface.kind}"
    _refuse(params, what, _NOT_WITH + (("plane_text", "--plane"), ("planes_path", "--planes")))
    elements = read_elements(params["elements_path"]) if params["elements_path"] else None
    settings = solve_settings_from(params)
    inputs = load_inputs(
        params["points_path"],
        params["camera"],
        image_path=photo,
        points_frame=params["points_frame"],
        decode_image=not is_colour_jpeg(photo),
        fit_plane=False,
    )
    return _staged(
        out_dir,
        inputs,
        raster,
        "developing",
        lambda stage, progress: develop_image(
            inputs, stage, raster, settings, surface, elements=elements, progress=progress
        ),
    )


def stepped_command(photo, out_dir, raster: RasterSettings, params: dict) -> dict:
    """Read, rectify and write one photo of a stepped wall (``--planes``); return the report."""
    _refuse(params, "--planes", _NOT_WITH)
    parts_path = params["planes_path"]
    parts = read_planes_geojson(parts_path)  # first: a bad file fails before any work
    elements = read_elements(params["elements_path"]) if params["elements_path"] else None
    settings = solve_settings_from(params)
    inputs = load_inputs(
        params["points_path"],
        params["camera"],
        image_path=photo,
        points_frame=params["points_frame"],
        decode_image=not is_colour_jpeg(photo),
        plane_ids=parse_plane_ids(params["plane_text"]),
    )
    return _staged(
        out_dir,
        inputs,
        raster,
        "rectifying",
        lambda stage, progress: rectify_stepped(
            inputs, stage, raster, settings, parts, parts_source=parts_path, elements=elements, progress=progress
        ),
    )


def surface_lines(report: dict) -> list[str]:
    """What the summary says of a report's ``surface`` section (none for a plain plane)."""
    s = report.get("surface") or {}
    if s.get("type") == "stepped":
        parts = ", ".join(f"{p['id']} {p['depth_m']:+.3f} m" for p in s["parts"])
        return [f"surface stepped: {len(s['parts'])} part(s): {parts}"]
    if s.get("type") not in ("cylinder", "cone"):
        return []
    mm = lambda v: "-" if v is None else f"{v * 1e3:.1f} mm"  # noqa: E731
    line = f"surface {s['type']}: radius {s['radius_m']:.4f} m (sigma {mm(s['sigma_radius_m'])}), "
    if s["type"] == "cone":
        line += f"half-angle {s['half_angle_deg']:.3f} deg, "
    line += f"axis {s['axis_mode']} (tilt {s['axis_tilt_deg']:.3f} deg), sigma0 {mm(s['sigma0_m'])}, "
    line += f"RMS from the surface {mm(s['rms_from_surface_m'])}"
    arc = s.get("developed") or {}
    out = [line]
    if arc.get("arc_deg"):
        a0, a1 = arc["arc_deg"]
        out.append(
            f"developed {a0:.1f} to {a1:.1f} deg from the zero line ({arc['arc_m']:.3f} m of arc), "
            f"where the view is within {arc['max_incidence_deg']:g} deg of the wall's normal"
        )
    return out
