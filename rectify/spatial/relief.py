"""Relief allowance: how far off the facade plane a photo-plane is still within tolerance.

A photo-plane is exact only on the plane. A point standing ``h`` metres proud of it
(positive towards the camera; a recess is negative) is drawn where its ray from the
camera cuts the plane. With the camera's projection centre at height ``D`` above the plane
and its foot point F (the centre dropped onto the plane), a point drawn at Q on the
photo-plane, ``rho = |Q - F|`` from the foot point, really lies at
``F + (Q - F) (D - h) / D``: it is displaced radially, away from F for a point proud of
the plane, by exactly

    delta = rho |h| / D                                  (exact, in photo-plane positions)

So the largest relief whose displacement stays within the tolerance ``tol`` is

    h_max = tol D / rho        (the relief allowance; infinite at the foot point)

and the displacement per 10 cm of relief is ``0.1 rho / D``. Both need the camera pose,
i.e. a calibrated camera (:mod:`rectify.spatial.pose`); without one the map cannot be drawn and
the report says so.

Elements (:mod:`rectify.elements`) may carry a ``depth_m`` property (metres off the plane,
+ proud, - recessed): each one is checked with the displacement at its farthest vertex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rectify.elements import Elements
from rectify.errors import ElementsError, SettingsError
from rectify.grid import OutputGrid
from rectify.spatial.pose import CameraPose

__all__ = [
    "ReliefAllowance",
    "relief_section",
    "element_checks",
    "summary_line",
    "section_rasters",
    "raster_grid",
    "NO_POSE_NOTE",
    "REFERENCE_DEPTHS_M",
    "RASTER_MAX_SIDE",
]

#: Depths a summary sentence may quote (metres): the first one above the smallest allowance.
REFERENCE_DEPTHS_M = (0.01, 0.02, 0.04, 0.05, 0.1, 0.2, 0.25, 0.5, 1.0, 2.0)
#: Longest side (pixels) of the relief allowance raster beside a photo-plane. The map is
#: smooth (1 / rho and rho from one foot point), so a coarse grid holds it: at 1024 px the
#: cell is 1/1024 of the extent, and the allowance changes across one cell by that over
#: rho/extent, e.g. 0.3 % where rho is a third of the extent. Sampling the photo-plane's
#: full grid (40 MP) cost 2.8 s and 160 MB for no information.
RASTER_MAX_SIDE = 1024
NO_POSE_NOTE = (
    "the camera pose is unknown without a calibrated camera, so the relief allowance (how far "
    "off the plane objects may stand and stay within tolerance) cannot be given: anything not "
    "on the facade plane is displaced by an unknown amount"
)


@dataclass(frozen=True, eq=False)
class ReliefAllowance:
    """The relief allowance of one photo-plane.

    pose : CameraPose in the facade frame (D = pose.distance_m > 0)
    tolerance_m : float or None (then only displacements, no allowance)
    """

    pose: CameraPose
    tolerance_m: float | None

    def __post_init__(self):
        if not self.pose.distance_m > 0:
            raise SettingsError(
                f"relief allowance: the camera is {self.pose.distance_m:.3f} m from the plane, "
                "on the wrong side (a mirrored fit); the allowance is undefined"
            )
        if self.tolerance_m is not None and not (math.isfinite(self.tolerance_m) and self.tolerance_m > 0):
            raise SettingsError(f"relief allowance: tolerance {self.tolerance_m!r} m must be positive")

    @property
    def D(self) -> float:
        return self.pose.distance_m

    def rho(self, XY) -> np.ndarray:
        """(N,) distance of photo-plane positions (N, 2) from the foot point, metres."""
        XY = np.asarray(XY, np.float64).reshape(-1, 2)
        fx, fy = self.pose.foot_xy
        return np.hypot(XY[:, 0] - fx, XY[:, 1] - fy)

    def displacement(self, XY, depth_m) -> np.ndarray:
        """(N,) metres: displacement on the photo-plane of relief ``depth_m`` drawn at XY."""
        return self.rho(XY) * np.abs(np.asarray(depth_m, np.float64)) / self.D

    def allowance(self, XY) -> np.ndarray:
        """(N,) metres: largest relief within tolerance at photo-plane positions XY (inf at F)."""
        if self.tolerance_m is None:
            raise SettingsError("the relief allowance needs a tolerance (--scale or --tolerance)")
        with np.errstate(divide="ignore"):
            return self.tolerance_m * self.D / self.rho(XY)

    def rasters(self, grid: OutputGrid, rows: slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """(allowance, per_10cm) float32 (h, w) on ``grid`` rows: metres; the allowance is NaN
        without a tolerance and capped at D (nothing stands higher than the camera)."""
        X, Y = grid.pixel_centres(rows=rows)
        rho = self.rho(np.stack([X.ravel(), Y.ravel()], axis=1)).reshape(X.shape)
        per = (0.1 * rho / self.D).astype(np.float32)
        if self.tolerance_m is None:
            return np.full(X.shape, np.nan, np.float32), per
        with np.errstate(divide="ignore"):
            allow = np.minimum(self.tolerance_m * self.D / rho, self.D).astype(np.float32)
        return allow, per

    def rho_range(self, extent) -> tuple[float, float]:
        """(nearest, farthest) distance of the extent (x0, y0, x1, y1) from the foot point."""
        x0, y0, x1, y1 = extent
        fx, fy = self.pose.foot_xy
        near = math.hypot(max(x0 - fx, 0.0, fx - x1), max(y0 - fy, 0.0, fy - y1))
        far = max(math.hypot(x - fx, y - fy) for x in (x0, x1) for y in (y0, y1))
        return near, far

    def summary(self, extent) -> dict:
        """Range of the allowance over the extent and one sentence (see :func:`summary_line`)."""
        near, far = self.rho_range(extent)
        D, fx, fy = self.D, *self.pose.foot_xy
        out = {
            "pose_known": True,
            "distance_m": D,
            "foot_point_m": [fx, fy],
            "look_angle_deg": self.pose.look_angle_deg,
            "extent_m": [float(v) for v in extent],
            "rho_range_m": [near, far],
            "tolerance_m": self.tolerance_m,
            "displacement_per_10cm_m": [0.1 * near / D, 0.1 * far / D],
            "formula": "allowance = tolerance x D / rho; displacement = rho x depth / D",
        }
        if self.tolerance_m is None:
            out["allowance_range_m"] = None
            out["sentence"] = (
                f"camera {D:.2f} m from the plane: relief is displaced by up to "
                f"{1000 * 0.1 * far / D:.1f} mm per 10 cm of depth; no tolerance was given"
            )
            return out
        tol = self.tolerance_m
        lo = tol * D / far if far > 0 else math.inf
        hi = tol * D / near if near > 0 else None  # None: unbounded at the foot point
        out["allowance_range_m"] = [lo, hi]
        h = next((d for d in REFERENCE_DEPTHS_M if d > lo), None)
        if h is None:
            out["sentence"] = (
                f"relief up to {lo:.2f} m off the plane stays within the tolerance of "
                f"{1000 * tol:.0f} mm everywhere on this photo-plane"
            )
        else:
            rr = tol * D / h
            out["reference_depth_m"], out["reference_radius_m"] = h, rr
            where = f"X < {fx - rr:.1f} m or X > {fx + rr:.1f} m at Y = {fy:.1f} m"
            out["sentence"] = (
                f"relief up to {1000 * lo:.0f} mm is within the tolerance of {1000 * tol:.0f} mm "
                f"everywhere; objects more than {_cm(h)} proud of the plane are out of tolerance "
                f"beyond {rr:.1f} m from the camera's foot point (X = {fx:.1f} m, Y = {fy:.1f} m; "
                f"{where})"
            )
        return out


def _cm(h: float) -> str:
    return f"{100 * h:g} cm"


def _depth_of(e) -> float | None:
    if "depth_m" not in e.properties:
        return None
    value = e.properties["depth_m"]
    try:
        d = float(str(value).replace(",", ".")) if not isinstance(value, bool) else None
    except ValueError:
        d = None
    if d is None or not math.isfinite(d):
        raise ElementsError(
            f"element {e.id}: depth_m must be a number of metres off the facade plane "
            f"(+ proud, - recessed), got {value!r}"
        )
    return d


def element_checks(elements: Elements | None, relief: ReliefAllowance) -> list[dict]:
    """One dict per element with a ``depth_m`` property: its largest displacement (at the
    vertex farthest from the foot point), the allowance there, and a verdict."""
    out = []
    for e in elements or ():
        depth = _depth_of(e)
        if depth is None:
            continue
        disp = relief.displacement(e.coords, depth)
        k = int(np.argmax(disp))
        entry = {
            "id": e.id,
            "layer": e.layer,
            "depth_m": depth,
            "displacement_m": float(disp[k]),
            "at_m": [float(v) for v in e.coords[k]],
        }
        if relief.tolerance_m is not None:
            entry["allowance_m"] = float(relief.allowance(e.coords[k : k + 1])[0])
            entry["verdict"] = "pass" if disp[k] <= relief.tolerance_m else "fail"
        else:
            entry["verdict"] = "none"
        out.append(entry)
    return out


def relief_section(
    pose: CameraPose | None,
    tolerance_m: float | None,
    extent,
    elements: Elements | None = None,
    camera_calibrated: bool = True,
) -> dict:
    """The report's ``relief`` section: the allowance range and sentence, element checks,
    or — without a pose — a note saying that the pose is unknown."""
    if pose is None or not camera_calibrated:
        return {"pose_known": False, "note": NO_POSE_NOTE, "elements": []}
    if not pose.distance_m > 0:
        return {
            "pose_known": False,
            "note": "the fit is mirrored (the camera comes out behind the plane); the relief allowance is undefined",
            "elements": [],
        }
    relief = ReliefAllowance(pose, tolerance_m)
    out = relief.summary(extent)
    out["source"] = pose.source
    checks = element_checks(elements, relief)
    out["elements"] = checks
    failed = [c["id"] for c in checks if c["verdict"] == "fail"]
    out["elements_failed"] = failed
    return out


def section_rasters(section: dict, grid: OutputGrid, rows: slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
    """(allowance, per_10cm) float32 rasters from a report's ``relief`` section (its distance,
    foot point and tolerance), as :meth:`ReliefAllowance.rasters` gives them."""
    X, Y = grid.pixel_centres(rows=rows)
    fx, fy = section["foot_point_m"]
    D, tol = section["distance_m"], section["tolerance_m"]
    rho = np.hypot(X - fx, Y - fy)
    per = (0.1 * rho / D).astype(np.float32)
    if tol is None:
        return np.full(X.shape, np.nan, np.float32), per
    with np.errstate(divide="ignore"):
        return np.minimum(tol * D / rho, D).astype(np.float32), per


def raster_grid(grid: OutputGrid, max_side: int = RASTER_MAX_SIDE) -> OutputGrid:
    """The grid of the relief raster beside a photo-plane on ``grid``: the same top-left
    corner at a whole multiple of its GSD, no side longer than ``max_side`` pixels."""
    return grid.coarsened(max(1, -(-max(grid.width, grid.height) // int(max_side))))


def summary_line(section: dict) -> str:
    """One line for the CLI summary."""
    if not section.get("pose_known"):
        return "relief: " + section.get("note", NO_POSE_NOTE)
    line = "relief: " + section["sentence"]
    if section.get("elements_failed"):
        line += f"; elements out of tolerance by their depth: {', '.join(section['elements_failed'])}"
    return line
