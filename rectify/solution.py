"""Solve one photo: camera + control points -> transform, statistics, tolerance verdict.

This is the library action behind ``rectify solve`` (and the first half of
``rectify image``). Data flows one way:

    points (photo pixels, facade metres) --camera.undistort--> undistorted pixels
      --quality.adjust / drop_outliers--> ProjectiveTransform + statistics
      [3D control, calibrated camera, points not coplanar: --spatial.control3d--> the
       resection replaces that adjustment (spatial.resection_fit)]
      --check points, tolerance--> verdict --> one PointResult per point (Solution.results)

The report dict is built from the Solution by :func:`rectify.report.solve_report`.

Weights. When no point states a precision, all points weigh the same (the classic
unweighted least squares of the method paper, eq. 6). When some do, each point's
object-space variance is sigma_m^2 + (s_i sigma_px)^2, with s_i the local scale in metres
per pixel at the point (from an unweighted first fit); missing values default to
:data:`DEFAULT_SIGMA_PX` and :data:`DEFAULT_SIGMA_M`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import CameraError, DegenerateError, PointsError, RectifyError
from rectify.homography import ProjectiveTransform
from rectify.points import ControlPoint, PointSet
from rectify.quality import Adjustment, adjust, check_residuals, drop_outliers
from rectify.results import LocatedPoint, LocateRequest, PointResult, finite_or_none, point_results
from rectify.settings import SolveSettings
from rectify.spatial.control3d import relief_allowances, resection_for_solution, solution_pose
from rectify.spatial.pose import CameraPose, Resection
from rectify.spatial.resection_fit import locate_undistorted, resection_pixel_residuals
from rectify.specs import Judgement, Statistic, judge
from rectify.surface import PlaneSurface

DEFAULT_SIGMA_PX = 0.5  # pixels: a point marked by hand on a sharp target
DEFAULT_SIGMA_M = 0.003  # metres: a reflectorless total-station shot (the paper's R-325N: 3 mm)


@dataclass(frozen=True)
class Solution:
    """The result of :func:`solve`.

    camera : the camera fitted to the photo size (uncalibrated when none was given)
    adjustment : the final least-squares fit of the control points: the homography's, or the
        resection's when 3D control chose it (:mod:`rectify.spatial.resection_fit`); every
        residual, statistic and the verdict come from it
    transform : undistorted photo pixels -> facade metres (= adjustment.transform: for a
        resection the wall plane of the resected camera, K [r1 r2 t] inverted);
        surface : the same as a :class:`~rectify.surface.PlaneSurface`
    check_ids, check_residuals : (M,) ids and (M, 2) metres of the check points (of a
        resection: at each check point's own depth)
    tolerance_m : float | None, the specification's threshold; verdict : "pass" | "fail" |
        "not verifiable" | "none" (no tolerance known), its :attr:`judgement`
    results : one :class:`PointResult` per control, check and dropped point (built once)
    control3d : the report's ``resection`` section (3D control with a calibrated camera)
    resection : the :class:`~rectify.spatial.pose.Resection` when it is the photo's model, else None
    """

    points: PointSet
    camera: BrownCamera
    image_size: tuple[int, int]
    settings: SolveSettings
    adjustment: Adjustment
    check_ids: tuple[str, ...]
    check_residuals: np.ndarray
    tolerance_m: float | None
    warnings: tuple[str, ...] = ()
    located: tuple[LocatedPoint, ...] = ()
    image_info: dict = field(default_factory=dict)
    control3d: dict | None = None
    resection: Resection | None = None

    @property
    def transform(self) -> ProjectiveTransform:
        """The photo-plane: the adjustment's transform (of a resection: its wall plane)."""
        return self.adjustment.transform

    @property
    def model(self) -> str:
        """ "resection" when the resected camera is the photo's model, else "homography"."""
        return "homography" if self.resection is None else "resection"

    @property
    def pose(self) -> CameraPose | None:
        """The camera pose: the resected one, else from the homography with a calibrated
        camera (:func:`rectify.spatial.control3d.solution_pose`), else None."""
        return solution_pose(self)

    @cached_property
    def surface(self) -> PlaneSurface:
        """The facade surface of :attr:`transform`: facade metres <-> undistorted photo pixels."""
        return PlaneSurface(self.transform)

    def point_verdict(self, residual_m: float) -> str:
        """A point's |v| against the threshold; "none" without one, or when the specification
        judges a statistic of all check points (an RMSE or sigma says nothing of one point)."""
        if self.tolerance_m is None or self.settings.spec.statistic is not Statistic.MAX:
            return "none"
        return "pass" if residual_m <= self.tolerance_m else "fail"

    def planar_offsets_m(self) -> list[float]:
        """How far the photo-plane misplaces each point surveyed in 3D (role not "off") because
        it is off the facade plane, metres, for the verdict to compare with the threshold.

        For a homography that is its distance off the plane (the point entered the fit as if
        it lay on it). For a resection it is the relief displacement |d| x rho / D, i.e.
        |d| x tol / allowance with the relief allowance tol x D / rho at the point
        (:func:`off_plane_points` lists the points beyond it); a point whose allowance is
        unknown is not counted."""
        off = [(p.id, abs(d)) for p in self.points if p.role != "off" and (d := p.out_of_plane_m) is not None]
        tol = self.tolerance_m
        if self.resection is None or tol is None:
            return [d for _, d in off]
        allowance = relief_allowances(self, self.resection.pose)
        return [d * tol / a for pid, d in off if (a := allowance.get(pid))]

    @cached_property
    def judgement(self) -> Judgement:
        """The solve judged against the settings' specification (:func:`rectify.specs.judge`)."""
        return judge(self.settings.spec, self.tolerance_m, **self.judge_inputs())

    def judge_inputs(self) -> dict:
        """What :func:`rectify.specs.judge` takes besides the spec: the control and check residuals,
        the planar offsets and the control's (id, sigma_m, stated) -- the default where none is stated."""
        control = self.results_of("control")
        sigma = [(r.id, DEFAULT_SIGMA_M if r.sigma_m is None else r.sigma_m, r.sigma_m is not None) for r in control]
        return {
            "control": [r.residual for r in control],
            "check": [r.residual for r in self.results_of("check")],
            "planar_m": self.planar_offsets_m(),
            "control_sigma": sigma,
        }

    @property
    def verdict(self) -> str:
        """ "pass" or "fail" against the specification (the default: every control and check
        point within the tolerance, and for 3D input no point drawn displaced by more than it:
        :meth:`planar_offsets_m`), "not verifiable" (a named specification with too few check
        points), "none" without a tolerance."""
        return self.judgement.verdict

    @cached_property
    def results(self) -> tuple[PointResult, ...]:
        """The per-point records (:func:`point_results`), built once per Solution."""
        return point_results(
            self.points,
            self.camera,
            self.adjustment,
            self.check_ids,
            self.check_residuals,
            self.point_verdict,
            None if self.resection is None else resection_pixel_residuals(self.resection, self.points.check),
        )

    def results_of(self, role: str) -> tuple[PointResult, ...]:
        """The records of one role: "control", "check" or "dropped"."""
        return tuple(r for r in self.results if r.role == role)

    def locate(self, pixels: Sequence[LocateRequest]) -> list[LocatedPoint]:
        """Facade X, Y and their precision for photo pixels measured on the unrectified photo.

        pixels : (id, u, v) in raw photo pixels, or (id, u, v, depth_m) for a point off the
        wall plane (metres, + towards the camera): X, Y are then where the pixel's ray cuts
        the plane Z = depth_m, which needs the camera pose (a calibrated camera). sigma_X,
        sigma_Y propagate the parameter covariance of the fit (of a resection: its pose
        covariance; None when the fit has no redundancy, and off the wall plane of a
        homography, whose pose has no covariance); the uncertainty of the pixel measurement
        itself is not included.

        A pixel the facade cannot be located at — outside the photo, beyond the
        calibration's fold, or above the facade's horizon — gets X, Y = None and a
        ``note`` saying why, so one stray pixel does not lose the others.
        Returns one :class:`LocatedPoint` per pixel, in order.
        """
        if not pixels:
            return []
        ids = [p[0] for p in pixels]
        uv = np.array([[p[1], p[2]] for p in pixels], dtype=float)
        depth = np.array([float(p[3]) if len(p) > 3 else 0.0 for p in pixels])
        w, h = self.image_size
        inside = (uv[:, 0] >= -0.5) & (uv[:, 0] <= w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= h - 0.5)
        ok = inside & self.camera.valid_distorted(uv)
        uu = np.full_like(uv, np.nan)
        if ok.any():
            uu[ok] = self.camera.undistort(uv[ok], ids=[i for i, good in zip(ids, ok) if good])
        XY, sigma, notes = locate_undistorted(
            self.transform, self.pose if (ok & (depth != 0)).any() else None, uu, depth, ok
        )
        for k in np.flatnonzero(~inside):
            notes[k] = f"outside the {w}x{h} photo"
        for k in np.flatnonzero(inside & ~ok):
            notes[k] = "beyond the region where the calibration can be inverted"
        return [
            LocatedPoint(
                id=pid,
                pixel=(float(uv[k, 0]), float(uv[k, 1])),
                X=None if notes[k] else float(XY[k, 0]),
                Y=None if notes[k] else float(XY[k, 1]),
                sigma_X=None if notes[k] else finite_or_none(sigma[k, 0]),
                sigma_Y=None if notes[k] else finite_or_none(sigma[k, 1]),
                note=notes[k],
                depth_m=float(depth[k]),
            )
            for k, pid in enumerate(ids)
        ]


def point_weights(points: tuple[ControlPoint, ...], uu: np.ndarray, XY: np.ndarray) -> np.ndarray | None:
    """(N,) relative weights 1/sigma^2 in object space, or None for equal weights.

    uu : (N, 2) undistorted pixels; XY : (N, 2) metres (for the local scale s_i).
    """
    if all(p.sigma_px is None and p.sigma_m is None for p in points):
        return None
    first = ProjectiveTransform.from_estimate(uu, XY, ids=[p.id for p in points])
    J = first.jacobian_points(uu)  # (N, 2, 2) metres per pixel
    scale = np.sqrt(np.abs(np.linalg.det(J)))  # local metres per pixel
    s_px = np.array([DEFAULT_SIGMA_PX if p.sigma_px is None else p.sigma_px for p in points])
    s_m = np.array([DEFAULT_SIGMA_M if p.sigma_m is None else p.sigma_m for p in points])
    return 1.0 / (s_m**2 + (scale * s_px) ** 2)


@lru_cache(maxsize=16)
def coverage_warning(camera: BrownCamera) -> str | None:
    """:meth:`BrownCamera.coverage_warning`, once per calibration: it samples the whole frame,
    which costs more than the fit itself, and the app solves again on every click."""
    return camera.coverage_warning()


def solve(
    points: PointSet,
    camera: BrownCamera | None,
    image_size: tuple[int, int],
    settings: SolveSettings = SolveSettings(),
    *,
    image_info: dict | None = None,
    locate: Sequence[LocateRequest] | None = None,
) -> Solution:
    """Fit the projective transform of one photo and judge it.

    points : the photo's points (raw photo pixels, facade metres)
    camera : its calibration (fitted to ``image_size``; a resized photo of the same aspect
        ratio is handled) or None for no distortion correction
    image_size : (width, height) of the photo in pixels
    locate : optional (id, u, v) or (id, u, v, depth_m) photo pixels to map to the facade with
        their precision (:meth:`Solution.locate`)

    Raises PointsError (points outside the photo, too few), CameraError (points beyond the
    calibration's valid region, size mismatch), DegenerateError (configuration),
    SettingsError (scale, tolerance).
    """
    w, h = (int(x) for x in image_size)
    warnings: list[str] = []
    if camera is None:
        camera = BrownCamera.uncalibrated(w, h)
        warnings.append("no camera given: lens distortion is not corrected, so residuals include it")
    else:
        if (camera.width, camera.height) != (w, h):
            warnings.append(
                f"the calibration is for {camera.width}x{camera.height} px and the photo is "
                f"{w}x{h} px: the calibration was scaled to the resized photo"
            )
        camera = camera.fit_to_image(w, h, photo=str((image_info or {}).get("path") or ""))
        folded = coverage_warning(camera)
        if folded:
            warnings.append(folded)
    tol = settings.tolerance_m()  # validates scale and tolerance before any work
    if tol is None:
        warnings.append(
            f"no tolerance: the rule {settings.tolerance_rule().describe()} needs a "
            "drawing scale (--scale 1:N); no verdict is given"
        )
    points.check_inside(w, h)
    points.check_distinct()

    try:  # the points' configuration and the fit: the messages name the points, add their file
        adj, k_ids, k_res = _fit_and_check(points, camera, settings)
    except (CameraError, DegenerateError, PointsError) as err:
        raise _in_file(err, points.source) from None

    sol = Solution(
        points=points,
        camera=camera,
        image_size=(w, h),
        settings=settings,
        adjustment=adj,
        check_ids=k_ids,
        check_residuals=k_res,
        tolerance_m=tol,
        warnings=tuple(warnings),
        image_info=dict(image_info or {}),
    )
    try:
        sol, chosen_because = _with_resection(sol)
    except (CameraError, DegenerateError, PointsError) as err:
        raise _in_file(err, points.source) from None
    sol = dataclasses.replace(sol, warnings=sol.warnings + _fit_warnings(sol) + chosen_because)
    if locate:
        sol = dataclasses.replace(sol, located=tuple(sol.locate(locate)))
    return sol


def _fit_and_check(
    points: PointSet, camera: BrownCamera, settings: SolveSettings
) -> tuple[Adjustment, tuple[str, ...], np.ndarray]:
    """The homography's adjustment of the control points and the residuals of the check points.

    Returns (adjustment, check ids, (K, 2) check residuals in metres).
    """
    control, check = points.control, points.check
    c_ids = [p.id for p in control]
    c_uu = camera.undistort(points.uv("control"), ids=c_ids)
    c_XY = points.XY("control")
    weights = point_weights(control, c_uu, c_XY)
    fit = drop_outliers if settings.drop_outliers else adjust
    adj = fit(c_uu, c_XY, c_ids, weights, alpha=settings.alpha)
    k_ids = tuple(p.id for p in check)
    if check:
        k_uu = camera.undistort(points.uv("check"), ids=list(k_ids))
        k_res = check_residuals(adj.transform, k_uu, points.XY("check"))
    else:
        k_res = np.zeros((0, 2))
    return adj, k_ids, k_res


def _fit_warnings(sol: Solution) -> tuple[str, ...]:
    """The remarks on the final fit: its blunders, missing check points, points too far off the plane."""
    adj, out = sol.adjustment, []
    if adj.dropped:
        out.append("excluded as blunders: " + "; ".join(d.describe() for d in adj.dropped))
    elif adj.flagged_ids:
        out.append(
            f"data snooping flags {', '.join(adj.flagged_ids)} as probable blunders "
            "(kept in the fit; --drop-outliers excludes them)"
        )
    if not sol.check_ids:
        out.append(
            "no check points: accuracy figures come from the control points, which "
            "took part in the fit and look better than the truth"
        )
    far = off_plane_points(sol)
    if far and sol.resection is None:
        out.append(
            "the facade is not planar enough for a 2D photo-plane at this tolerance: "
            + ", ".join(f"{pid} is {off * 1e3:+.1f} mm off the plane" for pid, off, _ in far)
        )
    elif far:
        out.append(
            "the photo-plane draws these points displaced by more than the tolerance, beyond the relief "
            "allowance tol x D / rho at their position (they are measured right in 3D, drawn wrong on the "
            "wall plane): "
            + ", ".join(
                f"{pid} is {off * 1e3:+.1f} mm off the plane, allowance {lim * 1e3:.1f} mm" for pid, off, lim in far
            )
        )
    return tuple(out)


def off_plane_points(sol: Solution) -> list[tuple[str, float, float]]:
    """(id, distance off the facade plane m, the limit m) of every point surveyed in 3D (role not
    "off") that lies too far off the plane for the photo-plane; empty without a tolerance.

    The limit is the tolerance for a homography (a point off the plane enters it as if it lay
    on it) and, for a resection, the relief allowance tol x D / rho at the point
    (:func:`rectify.spatial.control3d.relief_allowances`): the photo-plane draws a point
    farther off the plane displaced by more than the tolerance. The verdict fails on any.
    """
    tol = sol.tolerance_m
    if tol is None:
        return []
    off = {p.id: d for p in sol.points if p.role != "off" and (d := p.out_of_plane_m) is not None}
    if sol.resection is None:
        return [(pid, d, tol) for pid, d in off.items() if abs(d) > tol]
    allowance = relief_allowances(sol, sol.resection.pose)
    out = []
    for pid, d in off.items():
        lim = allowance.get(pid)
        if lim is not None and abs(d) > lim:
            out.append((pid, d, lim))
    return out


def _in_file(err: RectifyError, source: str) -> RectifyError:
    """``err`` with the points file ``source`` named after its message, unless it names it already.

    After, not in front: the message starts with the points it is about ("points a, b, c lie
    nearly on one straight line"), which the app shows under its own heading.
    """
    msg = str(err)
    if not source or msg.startswith((f"{source}:", f"{source},")):
        return err
    return type(err)(f"{msg} (in {source})")


def _with_resection(sol: Solution) -> tuple[Solution, tuple[str, ...]]:
    """3D control with a calibrated camera: the resection compared with the homography
    (:mod:`rectify.spatial.control3d`). When the points are not coplanar the resection is the
    photo's model: its adjustment, check residuals and pose replace the homography's. Returns
    (solution, the warning that says why the resection was chosen, or nothing)."""
    control = sol.points.control
    precision = None
    if any(p.sigma_px is not None or p.sigma_m is not None for p in control):
        precision = (
            np.array([DEFAULT_SIGMA_PX if p.sigma_px is None else p.sigma_px for p in control]),
            np.array([DEFAULT_SIGMA_M if p.sigma_m is None else p.sigma_m for p in control]),
        )
    c3 = resection_for_solution(sol, sol.settings.alpha, precision, drop=sol.settings.drop_outliers)
    if c3 is None:
        return sol, ()
    if not c3.chosen or c3.adjustment is None or c3.check_residuals is None:  # chosen only when it succeeded
        return dataclasses.replace(sol, control3d=c3.section), ()
    chosen = dataclasses.replace(
        sol,
        adjustment=c3.adjustment,
        check_residuals=c3.check_residuals,
        control3d=c3.section,
        resection=c3.resection,
    )
    return chosen, ("3D control: " + c3.section["reason"],)
