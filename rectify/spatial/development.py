"""One photo of a curved wall solved for its development: the cylinder or cone fitted to the
control points (:mod:`rectify.spatial.developable`), the camera resected on the same points,
the developed surface (:mod:`rectify.surface.cylinder`, :mod:`rectify.surface.cone`) and one
:class:`rectify.results.PointResult` per control and check point in the developed frame.

The resection (:func:`rectify.spatial.pose.resect`) works in a facade frame; here that frame
has its origin on the axis at the control points' mean height, Y along the axis, Z (the
"normal") the control points' mean direction away from the axis (towards the camera, which
sees them) and X = Y x Z. The pose found in it is turned into the survey frame once:
x_cam = R (F - C_F) with F = Q (P - o) gives R_world = R Q and C_world = o + Q^T C_F.

Residuals: each point's photo ray is cut with the fitted surface and developed; the
residual is that minus the development of the point's surveyed E, N, H (projected along the
normal onto the surface): metres on the developed raster, what a check point measures there.
Its distance from the surface is the point's ``out_of_plane_m`` (the relief of a curved wall).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import CameraError, DegenerateError, PointsError, RectifyError
from rectify.points import PointSet
from rectify.results import PointResult
from rectify.settings import SolveSettings, SurfaceKind, SurfaceSettings
from rectify.spatial.developable import RevolutionFit, fit_revolution
from rectify.spatial.facade_plane import FacadePlane
from rectify.spatial.pose import Resection, resect
from rectify.surface.cone import ConeSurface
from rectify.surface.cylinder import CylinderSurface, RevolutionSurface

__all__ = ["Development", "solve_development", "resection_frame"]


@dataclass(frozen=True, eq=False)
class Development:
    """A photo of a curved wall, solved.

    fit : the surface fit; resection : the camera resected on the control points;
    surface : the developed surface seen by that camera; camera : the calibrated camera
    frame : the resection's frame in E, N, H; zero : how the zero line was given
    results : one PointResult per control and check point (developed metres)
    tolerance_m : float | None; warnings : tuple of str
    """

    fit: RevolutionFit
    resection: Resection
    surface: RevolutionSurface
    camera: BrownCamera
    frame: FacadePlane
    zero: dict
    results: tuple[PointResult, ...]
    tolerance_m: float | None
    warnings: tuple[str, ...] = ()

    def results_of(self, role: str) -> tuple[PointResult, ...]:
        return tuple(r for r in self.results if r.role == role)

    @property
    def verdict(self) -> str:
        """ "pass" when every point's developed residual and distance from the surface are
        within the tolerance, "fail" otherwise, "none" without a tolerance."""
        if self.tolerance_m is None:
            return "none"
        worst = [r.residual_m for r in self.results] + [abs(r.out_of_plane_m or 0.0) for r in self.results]
        return "pass" if all(np.isfinite(worst)) and max(worst) <= self.tolerance_m else "fail"


def resection_frame(fit: RevolutionFit, ENH: np.ndarray) -> FacadePlane:
    """The facade frame the camera is resected in (module docstring), from the fit and the
    (N, 3) control points."""
    a = fit.axis
    w = ENH - fit.axis_point
    perp = w - np.outer(w @ a, a)
    n = (perp / np.linalg.norm(perp, axis=1)[:, None]).mean(axis=0)
    n = n - (n @ a) * a
    if np.linalg.norm(n) < 1e-6:
        raise DegenerateError(
            "the control points surround the axis evenly: one photo cannot see them all; "
            "use the points this photo shows"
        )
    n /= np.linalg.norm(n)
    return FacadePlane(fit.axis_point, np.cross(a, n), a, n)


def _zero_direction(fit: RevolutionFit, settings: SurfaceSettings, by_id: dict) -> tuple[np.ndarray, dict]:
    """(direction (3,) of theta = 0, the report's ``zero``)."""
    azimuth = settings.zero_azimuth_deg(by_id)
    if azimuth is None:
        pid = str(settings.zero)
        w = np.asarray(by_id[pid], float) - fit.axis_point
        d = w - (w @ fit.axis) * fit.axis
        A = math.degrees(math.atan2(d[0], d[1])) % 360.0
        return d, {"point": pid, "azimuth_deg": A}
    A = math.radians(azimuth)
    d = np.array([math.sin(A), math.cos(A), 0.0])
    if np.linalg.norm(d - (d @ fit.axis) * fit.axis) < 1e-6:
        raise DegenerateError(f"--zero {azimuth:g}: that azimuth runs along the axis; give a control point id")
    return d, {"azimuth_deg": azimuth % 360.0}


def _surface(fit, zero, pose_R, pose_C, camera, ENH, settings) -> RevolutionSurface:
    kw = dict(max_incidence_deg=settings.max_incidence_deg)
    if fit.kind == "cone":
        s: RevolutionSurface = ConeSurface(
            fit.axis_point, fit.axis, fit.r0, fit.k, zero, camera.K, pose_R, pose_C, **kw
        )
    else:
        s = CylinderSurface(fit.axis_point, fit.axis, fit.r0, zero, camera.K, pose_R, pose_C, **kw)
    theta = s.cylindrical(ENH)[0]
    centre = float(np.angle(np.exp(1j * theta).mean()))  # the controls' mean direction: one branch for all
    s.theta_centre = centre
    return s


def _points(points: PointSet, surface, camera, resection: Resection, tol) -> tuple[PointResult, ...]:
    verdict = (lambda v: "none") if tol is None else (lambda v: "pass" if v <= tol else "fail")
    snoop = resection.snooping
    idx = {pid: i for i, pid in enumerate(resection.ids)}
    out = []
    for role in ("control", "check"):
        pts = points.select(role)
        if not pts:
            continue
        ENH = np.array([p.enh for p in pts], float)
        XY = surface.to_developed(ENH)
        uu = camera.undistort(np.array([(p.u, p.v) for p in pts]), ids=[p.id for p in pts])
        seen = surface.to_facade(uu, facing_only=False)  # a point at grazing incidence still has its ray
        dist = surface_distance(surface, ENH)
        for k, p in enumerate(pts):
            v = seen[k] - XY[k]
            norm = float(np.hypot(*v))
            i = idx.get(p.id)
            out.append(
                PointResult(
                    id=p.id,
                    role=role,
                    pixel=(p.u, p.v),
                    X=float(XY[k, 0]),
                    Y=float(XY[k, 1]),
                    residual=(float(v[0]), float(v[1])),
                    residual_m=norm,
                    verdict=verdict(norm) if np.isfinite(norm) else "fail",
                    out_of_plane_m=float(dist[k]),
                    outlier=bool(snoop is not None and i is not None and snoop.flagged[i]),
                    tested=snoop is not None and i is not None,
                    test_statistic=None if snoop is None or i is None else float(snoop.statistic[i]),
                    redundancy_number=None if i is None else float(resection.redundancy_numbers[i]),
                )
            )
    return tuple(out)


def surface_distance(surface: RevolutionSurface, ENH) -> np.ndarray:
    """(N,) signed distances (metres, positive outside) of (N, 3) points from the surface."""
    _, h, radial = surface.cylindrical(ENH)
    return (radial - surface.r0 - surface.k * h) / math.sqrt(1.0 + surface.k**2)


def solve_development(
    points: PointSet,
    camera: BrownCamera | None,
    image_size: tuple[int, int],
    settings: SolveSettings,
    surface_settings: SurfaceSettings,
) -> Development:
    """Fit the surface, resect the camera and place every point in the developed frame.

    points : read without a facade plane (``enh`` on every point); camera : calibrated
    Raises CameraError (no calibration), DegenerateError and PointsError (too few or badly
    spread control, a point without E, N, H, a zero line that is not a point or an azimuth).
    """
    if surface_settings.kind not in (SurfaceKind.CYLINDER, SurfaceKind.CONE):
        raise PointsError(f"--surface {surface_settings.kind}: a development needs a cylinder or a cone")
    if camera is None or not camera.calibrated:
        raise CameraError(
            f"--surface {surface_settings.kind} resects the camera on the control points: give its calibration (--camera)"
        )
    w, h = image_size
    camera = camera.fit_to_image(w, h)
    missing = [p.id for p in points if p.role != "off" and p.enh is None]
    if missing:
        raise PointsError(
            f"{points.source}: --surface {surface_settings.kind} needs every point in E, N, H; "
            f"{', '.join(missing[:10])} have none"
        )
    points.check_inside(w, h)
    control = points.control
    ids = [p.id for p in control]
    ENH = np.array([p.enh for p in control], float)
    tol = settings.tolerance_m()
    try:
        fit = fit_revolution(ENH, ids, str(surface_settings.kind), str(surface_settings.axis), source=points.source)
        frame = resection_frame(fit, ENH)
        XY, d = frame.to_plane(ENH)
        res = resect(np.column_stack([XY, d]), points.uv("control"), camera, ids, alpha=settings.alpha)
    except RectifyError as err:
        msg = str(err)
        raise type(err)(msg if points.source in msg else f"{msg} (in {points.source})") from None
    R_world = res.pose.R @ frame.rotation
    C_world = frame.to_world(res.pose.C[None, :2], res.pose.C[2:3])[0]
    by_id = {p.id: p.enh for p in control}
    zero_dir, zero = _zero_direction(fit, surface_settings, by_id)
    surface = _surface(fit, zero_dir, R_world, C_world, camera, ENH, surface_settings)
    results = _points(points, surface, camera, res, tol)
    warnings = []
    unseen = [r.id for r in results if not np.isfinite(r.residual_m)]
    if unseen:
        warnings.append(
            f"points {', '.join(unseen)} do not face the camera within {surface_settings.max_incidence_deg:g} deg: "
            "their residuals are unknown"
        )
    if not points.check:
        warnings.append(
            "no check points: accuracy figures come from the control points, which "
            "took part in the fit and look better than the truth"
        )
    return Development(fit, res, surface, camera, frame, zero, results, tol, tuple(warnings + list(res.notes)))
