"""Solve one photo: camera + control points -> transform, statistics, tolerance verdict.

This is the library action behind ``rectify solve`` (and the first half of
``rectify image``). Data flows one way:

    points (photo pixels, facade metres) --camera.undistort--> undistorted pixels
      --quality.adjust / drop_outliers--> ProjectiveTransform + statistics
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
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import CameraError, DegenerateError, PointsError, RectifyError
from rectify.homography import ProjectiveTransform
from rectify.points import ControlPoint, PointSet
from rectify.quality import Adjustment, adjust, check_residuals, drop_outliers
from rectify.settings import SolveSettings
from rectify.spatial.control3d import resection_for_solution
from rectify.specs import Judgement, Statistic, judge
from rectify.surface import PlaneSurface

DEFAULT_SIGMA_PX = 0.5  # pixels: a point marked by hand on a sharp target
DEFAULT_SIGMA_M = 0.003  # metres: a reflectorless total-station shot (the paper's R-325N: 3 mm)


@dataclass(frozen=True)
class PointResult:
    """Everything known about one point after the fit, in one record from the adjustment
    to the writers (nothing is rejoined by id later).

    id : the point's id; role : "control" (in the fit), "check" (not in the fit) or
        "dropped" (a control point removed as a blunder by --drop-outliers)
    pixel : (u, v) raw photo pixels as measured; undistorted : (u, v) after removing the
        lens distortion (None when not known, e.g. read back from a report file)
    X, Y : the surveyed facade coordinates, metres
    residual : (vX, vY) metres, fitted - surveyed (a dropped point: in the fit that flagged it)
    residual_m : |v| metres, np.hypot of ``residual`` (given, not derived per record, so that
        100,000 records come from one vectorised np.hypot)
    verdict : "pass" | "fail" | "none" against the tolerance (a dropped point: its
        left-out residual)
    out_of_plane_m : distance off the fitted facade plane for 3D input, else None
    loo_residual_m : |v| with the point left out of the fit (control and dropped points;
        None when it cannot be computed)
    outlier : flagged by the blunder test; tested : the blunder test ran for this point's
        fit, and then test_statistic is its F (None when the point could not be tested)
    redundancy_number : local redundancy r_i of a control point (None for the others)
    reason : why a dropped point was removed
    sigma_px, sigma_m : the precision stated for the point (None: the default)
    photo : the mosaic photo the point belongs to (None for a single photo)
    """

    id: str
    role: str
    pixel: tuple[float, float]
    X: float
    Y: float
    residual: tuple[float, float]
    residual_m: float
    verdict: str
    undistorted: tuple[float, float] | None = None
    out_of_plane_m: float | None = None
    loo_residual_m: float | None = None
    outlier: bool = False
    tested: bool = False
    test_statistic: float | None = None
    redundancy_number: float | None = None
    reason: str | None = None
    sigma_px: float | None = None
    sigma_m: float | None = None
    photo: str | None = None


@dataclass(frozen=True)
class LocatedPoint:
    """A photo pixel mapped to the facade (``--locate``): pixel (u, v) raw photo pixels;
    X, Y metres and their precision sigma_X, sigma_Y from the parameter covariance (None
    without redundancy); X, Y = None with a ``note`` when the pixel does not see the facade."""

    id: str
    pixel: tuple[float, float]
    X: float | None
    Y: float | None
    sigma_X: float | None = None
    sigma_Y: float | None = None
    note: str | None = None


def _finite_or_none(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _norms(v) -> list[float]:
    """|v| of each row of (N, 2) ``v``, as Python floats."""
    v = np.asarray(v, float).reshape(-1, 2)
    return np.hypot(v[:, 0], v[:, 1]).tolist()


def _finite_list(x, n: int) -> list[float | None]:
    """(n,) ``x`` as Python floats, None where not finite (all None when ``x`` is None)."""
    if x is None:
        return [None] * n
    x = np.asarray(x, float).reshape(n)
    return [v if ok else None for v, ok in zip(x.tolist(), np.isfinite(x).tolist())]


def point_results(
    points: PointSet, camera: BrownCamera, adjustment: Adjustment, check_ids, check_residuals, verdict
) -> tuple[PointResult, ...]:
    """The records of every control, check and dropped point, in that order.

    adjustment : the fit (its rows are the control points it kept); check_ids (M,) and
    check_residuals (M, 2) metres; verdict : callable(|v| metres) -> "pass" | "fail" | "none".
    The per-point numbers are computed as arrays first (100,000 points in a fraction of a
    second); each record then only collects its row.
    """
    adj = adjustment
    by_id = {p.id: p for p in points}

    def record(p: ControlPoint, role: str, v, norm: float, judged: float, **more) -> PointResult:
        """``norm`` = |v|; ``judged``: the |v| the verdict is about (a dropped point: its LOO)."""
        return PointResult(
            id=p.id,
            role=role,
            pixel=(p.u, p.v),
            X=p.X,
            Y=p.Y,
            residual=(v[0], v[1]),
            residual_m=norm,
            verdict=verdict(judged),
            out_of_plane_m=p.out_of_plane_m,
            sigma_px=p.sigma_px,
            sigma_m=p.sigma_m,
            **more,
        )

    n, snoop = adj.n, adj.snooping
    loo = adj.loo_residuals
    loo_m = (
        [None] * n
        if loo is None
        else _finite_list(np.where(np.isfinite(loo).all(axis=1), np.hypot(loo[:, 0], loo[:, 1]), np.nan), n)
    )
    stat = _finite_list(None if snoop is None else snoop.statistic, n)
    flagged = set(adj.flagged_ids)
    rows = zip(
        adj.ids,
        adj.residuals.tolist(),
        _norms(adj.residuals),
        adj.src_px.tolist(),
        loo_m,
        stat,
        np.asarray(adj.redundancy_numbers, float).tolist(),
    )
    out = [
        record(
            by_id[pid],
            "control",
            v,
            norm,
            norm,
            undistorted=tuple(uu),
            loo_residual_m=lo,
            outlier=pid in flagged,
            tested=snoop is not None,
            test_statistic=st,
            redundancy_number=rn,
        )
        for pid, v, norm, uu, lo, st, rn in rows
    ]
    check_ids = list(check_ids)
    if check_ids:
        uu = camera.undistort(np.array([[by_id[i].u, by_id[i].v] for i in check_ids], float), ids=check_ids)
        k_res = np.asarray(check_residuals, float).reshape(-1, 2)
        out += [
            record(by_id[pid], "check", v, norm, norm, undistorted=tuple(u))
            for pid, v, norm, u in zip(check_ids, k_res.tolist(), _norms(k_res), uu.tolist())
        ]
    for d in adj.dropped:
        loo_norm = float(np.hypot(*d.loo_residual_m))
        vx, vy = (float(x) for x in d.residual_m)
        out.append(
            record(
                by_id[d.id],
                "dropped",
                [vx, vy],
                float(np.hypot(vx, vy)),
                loo_norm,
                loo_residual_m=loo_norm,
                reason=d.describe(),
            )
        )
    return tuple(out)


@dataclass(frozen=True)
class Solution:
    """The result of :func:`solve`.

    camera : the camera fitted to the photo size (uncalibrated when none was given)
    adjustment : the final least-squares fit of the control points
    transform : undistorted photo pixels -> facade metres (= adjustment.transform, or the
        resected photo-plane); surface : the same as a :class:`~rectify.surface.PlaneSurface`
    check_ids, check_residuals : (M,) ids and (M, 2) metres of the check points
    tolerance_m : float | None, the specification's threshold; verdict : "pass" | "fail" |
        "not verifiable" | "none" (no tolerance known), its :attr:`judgement`
    results : one :class:`PointResult` per control, check and dropped point (built once)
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
    photo_plane: ProjectiveTransform | None = None

    @property
    def transform(self) -> ProjectiveTransform:
        """The photo-plane: the resected camera's projection onto the plane when 3D control
        chose it (``control3d``), else the adjustment's homography."""
        return self.photo_plane if self.photo_plane is not None else self.adjustment.transform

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
        """|distance off the facade plane| in metres of each point surveyed in 3D (not "off")."""
        return [abs(p.out_of_plane_m) for p in self.points if p.out_of_plane_m is not None and p.role != "off"]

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
        point, and for 3D input its distance off the facade plane, within the tolerance),
        "not verifiable" (a named specification with too few check points), "none" without a
        tolerance."""
        return self.judgement.verdict

    @cached_property
    def results(self) -> tuple[PointResult, ...]:
        """The per-point records (:func:`point_results`), built once per Solution."""
        return point_results(
            self.points, self.camera, self.adjustment, self.check_ids, self.check_residuals, self.point_verdict
        )

    def results_of(self, role: str) -> tuple[PointResult, ...]:
        """The records of one role: "control", "check" or "dropped"."""
        return tuple(r for r in self.results if r.role == role)

    def locate(self, pixels: list[tuple[str, float, float]]) -> list[LocatedPoint]:
        """Facade X, Y and their precision for photo pixels measured on the unrectified photo.

        pixels : (id, u, v) in raw photo pixels. sigma_X, sigma_Y propagate the parameter
        covariance of the fit (None when the fit has no redundancy); the uncertainty of
        the pixel measurement itself is not included.

        A pixel the facade cannot be located at — outside the photo, beyond the
        calibration's fold, or above the facade's horizon — gets X, Y = None and a
        ``note`` saying why, so one stray pixel does not lose the others.
        Returns one :class:`LocatedPoint` per pixel, in order.
        """
        if not pixels:
            return []
        ids = [p[0] for p in pixels]
        uv = np.array([[p[1], p[2]] for p in pixels], dtype=float)
        w, h = self.image_size
        inside = (uv[:, 0] >= -0.5) & (uv[:, 0] <= w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= h - 0.5)
        ok = inside & self.camera.valid_distorted(uv)
        uu = np.full_like(uv, np.nan)
        if ok.any():
            uu[ok] = self.camera.undistort(uv[ok], ids=[i for i, good in zip(ids, ok) if good])
        front = np.zeros(len(uv), bool)
        front[ok] = self.transform.in_front(uu[ok])
        XY, cov = self.transform.locate(np.where(front[:, None], uu, 0.0))
        notes = [
            None
            if front[k]
            else f"outside the {w}x{h} photo"
            if not inside[k]
            else "beyond the region where the calibration can be inverted"
            if not ok[k]
            else "above the facade's horizon: this pixel does not see the facade"
            for k in range(len(ids))
        ]
        sigma = (
            np.full((len(ids), 2), np.nan)
            if cov is None
            else np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0))
        )
        return [
            LocatedPoint(
                id=pid,
                pixel=(float(uv[k, 0]), float(uv[k, 1])),
                X=float(XY[k, 0]) if front[k] else None,
                Y=float(XY[k, 1]) if front[k] else None,
                sigma_X=_finite_or_none(sigma[k, 0]) if front[k] else None,
                sigma_Y=_finite_or_none(sigma[k, 1]) if front[k] else None,
                note=notes[k],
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


def solve(
    points: PointSet,
    camera: BrownCamera | None,
    image_size: tuple[int, int],
    settings: SolveSettings = SolveSettings(),
    *,
    image_info: dict | None = None,
    locate: list[tuple[str, float, float]] | None = None,
) -> Solution:
    """Fit the projective transform of one photo and judge it.

    points : the photo's points (raw photo pixels, facade metres)
    camera : its calibration (fitted to ``image_size``; a resized photo of the same aspect
        ratio is handled) or None for no distortion correction
    image_size : (width, height) of the photo in pixels
    locate : optional (id, u, v) photo pixels to map to the facade with their precision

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
        folded = camera.coverage_warning()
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
        adj, k_ids, k_uu, k_res = _fit_and_check(points, camera, settings, warnings)
    except (CameraError, DegenerateError, PointsError) as err:
        raise _in_file(err, points.source) from None
    if tol is not None:
        far = [
            (p.id, off) for p in points if p.role != "off" and (off := p.out_of_plane_m) is not None and abs(off) > tol
        ]
        if far:
            warnings.append(
                "the facade is not planar enough for a 2D photo-plane at this tolerance: "
                + ", ".join(f"{pid} is {off * 1e3:+.1f} mm off the plane" for pid, off in far)
            )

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
        sol = _with_resection(sol, k_uu)
    except (CameraError, DegenerateError, PointsError) as err:
        raise _in_file(err, points.source) from None
    if locate:
        sol = dataclasses.replace(sol, located=tuple(sol.locate(locate)))
    return sol


def _fit_and_check(
    points: PointSet, camera: BrownCamera, settings: SolveSettings, warnings: list[str]
) -> tuple[Adjustment, tuple[str, ...], np.ndarray | None, np.ndarray]:
    """The adjustment of the control points and the residuals of the check points.

    Returns (adjustment, check ids, (K, 2) undistorted check pixels or None without check
    points, (K, 2) check residuals in metres); appends its remarks to ``warnings``.
    """
    control, check = points.control, points.check
    c_ids = [p.id for p in control]
    c_uu = camera.undistort(points.uv("control"), ids=c_ids)
    c_XY = points.XY("control")
    weights = point_weights(control, c_uu, c_XY)
    fit = drop_outliers if settings.drop_outliers else adjust
    adj = fit(c_uu, c_XY, c_ids, weights, alpha=settings.alpha)
    if adj.dropped:
        warnings.append("excluded as blunders: " + "; ".join(d.describe() for d in adj.dropped))
    elif adj.flagged_ids:
        warnings.append(
            f"data snooping flags {', '.join(adj.flagged_ids)} as probable blunders "
            "(kept in the fit; --drop-outliers excludes them)"
        )

    k_ids = tuple(p.id for p in check)
    if check:
        k_uu = camera.undistort(points.uv("check"), ids=list(k_ids))
        k_res = check_residuals(adj.transform, k_uu, points.XY("check"))
    else:
        k_uu, k_res = None, np.zeros((0, 2))
        warnings.append(
            "no check points: accuracy figures come from the control points, which "
            "took part in the fit and look better than the truth"
        )
    return adj, k_ids, k_uu, k_res


def _in_file(err: RectifyError, source: str) -> RectifyError:
    """``err`` with the points file ``source`` named after its message, unless it names it already.

    After, not in front: the message starts with the points it is about ("points a, b, c lie
    nearly on one straight line"), which the app shows under its own heading.
    """
    msg = str(err)
    if not source or msg.startswith((f"{source}:", f"{source},")):
        return err
    return type(err)(f"{msg} (in {source})")


def _with_resection(sol: Solution, k_uu) -> Solution:
    """3D control with a calibrated camera: the resection compared with the homography
    (:mod:`rectify.spatial.control3d`), and used for the photo-plane when the points are not coplanar."""
    c3 = resection_for_solution(sol, sol.settings.alpha)
    if c3 is None:
        return sol
    if not c3.chosen or c3.transform is None:  # chosen only when the resection succeeded
        return dataclasses.replace(sol, control3d=c3.section)
    k_res = sol.check_residuals if k_uu is None else check_residuals(c3.transform, k_uu, sol.points.XY("check"))
    return dataclasses.replace(
        sol,
        control3d=c3.section,
        photo_plane=c3.transform,
        check_residuals=k_res,
        warnings=sol.warnings + ("3D control: " + c3.section["reason"],),
    )
