"""A solved photo of a stepped facade: the wall's photo-plane and the parts in front of it
(:class:`rectify.surface.stepped.SteppedSurface`) seen by the photo's camera pose.

Each point is judged on the part its (X, Y) lies in: its residual is its photo ray cut with
the plane at that part's depth, minus its surveyed X, Y (what the stepped raster shows), and
its distance off the surface is its distance from the wall minus the part's depth. A
balcony-front point inside its balcony's polygon is then not "off the plane", neither in the
verdict nor in the relief allowance of the report.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rectify.errors import CameraError, ElementsError
from rectify.geometry import segments_cross_polygon
from rectify.points import PointSet
from rectify.results import PointResult
from rectify.solution import Solution
from rectify.spatial.control3d import solution_pose
from rectify.spatial.pose import CameraPose
from rectify.surface.stepped import SteppedPart, SteppedSurface

__all__ = ["SteppedSolution", "stepped_solution", "stepped_section", "check_parts_extent", "elements_on_parts"]


@dataclass(frozen=True)
class SteppedSolution(Solution):
    """A :class:`rectify.solution.Solution` whose points are judged on their parts (module
    docstring); ``stepped`` : the surface, ``part_results`` : the per-point records."""

    stepped: SteppedSurface | None = None
    part_results: tuple[PointResult, ...] = ()

    @cached_property
    def results(self) -> tuple[PointResult, ...]:
        return self.part_results


def _relative_points(points: PointSet, surface: SteppedSurface) -> PointSet:
    """The points with ``out_of_plane_m`` measured from their part instead of the wall."""
    XY = np.array([(p.X, p.Y) for p in points], float)
    depth = surface.depth(XY)
    pts = tuple(
        p if p.out_of_plane_m is None else dataclasses.replace(p, out_of_plane_m=float(p.out_of_plane_m - d))
        for p, d in zip(points, depth)
    )
    return dataclasses.replace(points, points=pts)


def _part_results(solution: Solution, pose: CameraPose, surface: SteppedSurface, verdict) -> tuple[PointResult, ...]:
    out = []
    by_id = {p.id: p for p in solution.points}
    records = [r for r in solution.results if r.role in ("control", "check")]
    if not records:
        return ()
    uu = solution.camera.undistort(np.array([r.pixel for r in records], float), ids=[r.id for r in records])
    XY = np.array([(r.X, r.Y) for r in records], float)
    seen = pose.intersect(uu, surface.depth(XY))
    for r, v_xy, d in zip(records, seen - XY, surface.depth(XY)):
        norm = float(np.hypot(*v_xy))
        off = by_id[r.id].out_of_plane_m
        out.append(
            dataclasses.replace(
                r,
                residual=(float(v_xy[0]), float(v_xy[1])),
                residual_m=norm,
                verdict=verdict(norm),
                out_of_plane_m=None if off is None else float(off - d),
                loo_residual_m=None,
            )
        )
    return tuple(out) + solution.results_of("dropped")


def stepped_solution(solution: Solution, parts: tuple[SteppedPart, ...]) -> SteppedSolution:
    """The stepped facade of a solved photo (its camera pose, :func:`rectify.spatial.control3d.solution_pose`).

    Raises CameraError without a calibrated camera (the parts' mappings need the pose)."""
    pose = solution_pose(solution)
    if pose is None:
        raise CameraError(
            "--planes maps each part by the camera pose: give the camera's calibration (--camera) "
            "and, best, control points in E, N, H"
        )
    surface = SteppedSurface(pose.camera.K, pose.R, pose.C, parts)
    fields = {f.name: getattr(solution, f.name) for f in dataclasses.fields(Solution)}
    fields["points"] = _relative_points(solution.points, surface)
    results = _part_results(solution, pose, surface, solution.point_verdict)
    return SteppedSolution(**fields, stepped=surface, part_results=results)


def elements_on_parts(elements, surface: SteppedSurface):
    """``elements`` (rectify.elements.Elements or None) with each ``depth_m`` (metres off the wall)
    measured from the part the element lies on (all its vertices inside that part's polygon),
    for the relief allowance: a balcony's railing drawn at the balcony's depth is on its plane."""
    if elements is None or not len(elements):
        return elements
    items = []
    for e in elements:
        depth = e.properties.get("depth_m")
        if isinstance(depth, (int, float)) and not isinstance(depth, bool):
            idx = surface.part_index(e.coords)
            if (idx >= 0).all() and len(set(idx.tolist())) == 1:
                part = surface.parts[int(idx[0])]
                e = dataclasses.replace(e, properties={**e.properties, "depth_m": float(depth) - part.depth_m})
        items.append(e)
    return dataclasses.replace(elements, items=tuple(items))


def check_parts_extent(parts, extent, source: str = "") -> None:
    """ElementsError naming the first part wholly outside ``extent`` (x0, y0, x1, y1) metres."""
    x0, y0, x1, y1 = extent
    for p in parts:
        lo, hi = p.polygon.min(axis=0), p.polygon.max(axis=0)
        if hi[0] <= x0 or lo[0] >= x1 or hi[1] <= y0 or lo[1] >= y1:
            raise ElementsError(
                f"{source + ': ' if source else ''}part {p.id!r} lies outside the output extent "
                f"{x0:.3f},{y0:.3f},{x1:.3f},{y1:.3f}; check its coordinates are in the wall's facade metres"
            )


def _overlaps(parts: tuple[SteppedPart, ...]) -> list[str]:
    """Sentences naming each pair of parts at different depths whose polygons overlap."""
    notes = []
    for i, a in enumerate(parts):
        for b in parts[i + 1 :]:
            if a.depth_m == b.depth_m:
                continue
            edges_cross = segments_cross_polygon(a.polygon, np.roll(a.polygon, -1, axis=0), b.polygon).any()
            if edges_cross or a.contains(b.polygon).any() or b.contains(a.polygon).any():
                near, far = (a, b) if a.depth_m > b.depth_m else (b, a)
                notes.append(
                    f"parts {near.id!r} ({near.depth_m:+.3f} m) and {far.id!r} ({far.depth_m:+.3f} m) overlap: "
                    f"the nearer, {near.id!r}, is shown where they do"
                )
    return notes


def stepped_section(solution: SteppedSolution) -> dict:
    """The report's ``surface`` section of a stepped facade."""
    surface = solution.stepped
    assert surface is not None
    return {
        "type": "stepped",
        "parts": [p.to_dict() for p in surface.parts],
        "overlaps": _overlaps(surface.parts),
        "frame_note": "the wall's facade frame; each part at its depth_m in front of the wall (positive towards "
        "the camera), shown orthographically; wall behind a nearer part is nodata",
        "camera_position_m": [float(x) for x in surface.C],
    }
