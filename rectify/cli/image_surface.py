"""``rectify image --surface cylinder|cone``: the development of a curved wall
(:func:`rectify.actions.surfaces.develop_image`), read and written as ``rectify image`` does."""

from __future__ import annotations

import os

from rectify.actions.inputs import load_inputs
from rectify.actions.surfaces import develop_image
from rectify.cli.options import surface_settings_from
from rectify.cli.output import progress_bar
from rectify.errors import SettingsError
from rectify.formats import read_elements
from rectify.formats.photo import is_colour_jpeg
from rectify.settings import RasterSettings, SolveSettings
from rectify.writers import staging
from rectify.writers.dxf import retarget_underlay


def develop_command(photo, out_dir, raster: RasterSettings, params: dict) -> dict:
    """Read, develop and write one photo of a cylinder or cone; return the report."""
    surface = surface_settings_from(**params)
    kind = surface.kind
    if not params["points_path"]:
        raise SettingsError(f"--surface {kind} needs control points in E, N, H (--points)")
    for key, option in (
        ("lines_path", "--lines"),
        ("distances_path", "--distances"),
        ("coords_path", "--coords"),
        ("plane_text", "--plane"),
    ):
        if params.get(key):
            raise SettingsError(f"--surface {kind} develops a curved wall from points in E, N, H: leave {option} out")
    elements = read_elements(params["elements_path"]) if params["elements_path"] else None
    settings = SolveSettings.from_values(
        scale=params["scale"],
        graphical_error_mm=params["graphical_error_mm"],
        tolerance=params["tolerance"],
        drop_outliers=params["drop_outliers"],
    )
    inputs = load_inputs(
        params["points_path"],
        params["camera"],
        image_path=photo,
        points_frame=params["points_frame"],
        decode_image=not is_colour_jpeg(photo),
        fit_plane=False,
    )
    stem = os.path.splitext(os.path.basename(inputs.image_info["path"]))[0]
    with progress_bar(total=None, unit="rows", desc="developing", leave=False) as bar:

        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)

        with staging.staged_outputs(out_dir, stem) as stage:
            report = develop_image(inputs, stage, raster, settings, surface, elements=elements, progress=progress)
            if raster.dxf and raster.dxf_absolute_image_path:
                retarget_underlay(os.path.join(stage, f"{stem}.dxf"), stage, os.path.abspath(out_dir))
    return report
