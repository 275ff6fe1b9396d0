"""The solve of one photo: from its control points (:func:`solve_photo`), or without them from
lines or measured distances (:func:`geometric_solution`, the one geometric solve of the CLI
and the app), and the solve settings referred to a raster's GSD (:func:`raster_solve_settings`)."""

from __future__ import annotations

import dataclasses

from rectify import geometric as geo
from rectify.actions.inputs import GeometricInputs, PhotoInputs
from rectify.errors import SettingsError
from rectify.report import geometric_section
from rectify.settings import RasterSettings, SolveSettings
from rectify.solution import Solution, solve


def solve_photo(inputs: PhotoInputs, settings: SolveSettings = SolveSettings()) -> Solution:
    """:func:`rectify.solution.solve` on loaded inputs."""
    if inputs.points is None:
        raise SettingsError("solve_photo needs control points; see geometric_solution for lines or distances")
    return solve(
        inputs.points, inputs.camera, inputs.image_size, settings, image_info=inputs.image_info, locate=inputs.locate
    )


def raster_solve_settings(
    raster: RasterSettings, settings: SolveSettings = SolveSettings()
) -> tuple[SolveSettings, float]:
    """``settings`` with its "k x GSD" tolerance referred to the raster's GSD, and that GSD
    (:meth:`rectify.settings.SolveSettings.for_raster`)."""
    settings = settings.for_raster(raster)
    assert settings.gsd_m is not None  # for_raster sets it or raises
    return settings, settings.gsd_m


def geometric_solution(inputs: PhotoInputs, geo_in: GeometricInputs, settings: SolveSettings) -> tuple[Solution, dict]:
    """Solve a photo from lines or measured distances; return (Solution, report extras
    {"geometric": :func:`rectify.report.geometric_section`})."""
    w, h = inputs.image_size
    size = (w, h)
    if geo_in.lines is not None:
        rect = geo.solve_from_lines(
            geo_in.lines,
            inputs.camera,
            size,
            geo_in.scale,
            sigma_px=geo_in.line_sigma_px,
            orientation=geo_in.orientation,
            source=geo_in.source,
        )
        check = None
        if geo_in.check is not None:
            # A check point that is also a scale point is exact by construction: leave it out.
            used = {p.id for p in rect.points}
            check = dataclasses.replace(
                geo_in.check,
                points=tuple(dataclasses.replace(p, role="check") for p in geo_in.check if p.id not in used),
            )
        sol = geo.solution_from_lines(
            rect, inputs.camera, size, settings, check=check, image_info=inputs.image_info, locate=inputs.locate
        )
        section = geometric_section(rect)
    elif geo_in.distances is not None:
        named = {i for d in geo_in.distances for i in (d.a, d.b)}
        # Marks no distance refers to take no part (a marks file may serve several uses).
        dsol = geo.solve_from_distances(
            [p for p in geo_in.pixels if p[0] in named],
            geo_in.distances,
            inputs.camera,
            size,
            orientation=geo_in.orientation,
            source=geo_in.source,
        )
        sol = geo.solution_from_distances(
            dsol, inputs.camera, size, settings, image_info=inputs.image_info, locate=inputs.locate
        )
        section = geometric_section(dsol)
    else:
        raise SettingsError("give control points (--points), lines (--lines) or distances (--distances)")
    return sol, {"geometric": section}
