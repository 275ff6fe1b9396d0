"""Cylinders and cones fitted to surveyed control points: the developable surfaces of round
towers, apses, silos, spires and chimneys.

Both are surfaces of revolution with a straight generator: about an axis through the point
``p`` (E, N, H metres) with unit direction ``a`` (pointing up), the radius at height h
along the axis (h = (P - p) . a) is ``rho(h) = r0 + k h``: k = 0 is a cylinder of radius
r0, k != 0 a cone of half-angle atan|k| whose apex lies at h = -r0 / k.

The orthogonal distance of a point P from the surface is

    d = (|w_perp| - r0 - k h) / sqrt(1 + k^2),   w = P - p, h = w . a, w_perp = w - h a,

positive outside. The fit minimises sum d^2 over the axis direction (two small rotations
of a reference direction), the axis point (two shifts at right angles to it), r0 and, for
a cone, k, by Levenberg-Marquardt (:func:`rectify.lsq.levenberg_marquardt`), started from
an algebraic fit with a vertical axis: for a vertical axis through (x0, y0),
x^2 + y^2 = 2 x0 x + 2 y0 y + c + d H + e H^2 is linear in (x0, y0, c, d, e) (the cylinder
drops d and e). Statistics as for the photo-plane: redundancy r = n - u, sigma0 = sqrt(v'v / r),
the covariance sigma0^2 (J'J)^-1 of the parameters, evaluated at the solution.

Axis: ``vertical`` holds a = (0, 0, 1) (u = 3 for a cylinder, 4 for a cone); ``free`` fits
it (u = 5 or 6); ``auto`` fits it and keeps the vertical axis when the tilt is not
significant (under 3 of its sigmas) or cannot be determined.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rectify.errors import DegenerateError, PointsError
from rectify.lsq import levenberg_marquardt

__all__ = ["RevolutionFit", "fit_revolution", "MIN_POINTS", "AXIS_MODES"]

UP = np.array([0.0, 0.0, 1.0])
#: Fewest control points for a fit of each kind (a redundancy of at least 2 with a vertical axis).
MIN_POINTS = {"cylinder": 5, "cone": 6}
AXIS_MODES = ("auto", "vertical", "free")
#: A tilt of the fitted axis under this many of its sigmas is not significant (``auto``).
TILT_SIGNIFICANCE = 3.0
_MAX_ITER = 200


def _perpendicular_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors at right angles to unit ``a`` and to each other (e1 horizontal when it can be)."""
    e1 = np.cross(UP, a)
    if np.linalg.norm(e1) < 1e-9:
        e1 = np.array([1.0, 0.0, 0.0])
    e1 = e1 - (e1 @ a) * a
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


class _Model:
    """The parametrisation about a reference axis (a0 through c0): q = (alpha, beta, s, t, r0[, k]);
    a fixed vertical axis drops alpha and beta."""

    def __init__(self, a0, c0, cone: bool, free_axis: bool):
        self.a0, self.c0 = np.asarray(a0, float), np.asarray(c0, float)
        self.e1, self.e2 = _perpendicular_basis(self.a0)
        self.cone, self.free = cone, free_axis

    def unpack(self, q):
        q = list(q)
        alpha, beta = (q.pop(0), q.pop(0)) if self.free else (0.0, 0.0)
        s, t, r0 = q.pop(0), q.pop(0), q.pop(0)
        k = q.pop(0) if self.cone else 0.0
        a = self.a0 + alpha * self.e1 + beta * self.e2
        a /= np.linalg.norm(a)
        return a, self.c0 + s * self.e1 + t * self.e2, r0, k

    def distances(self, q, P):
        a, p, r0, k = self.unpack(q)
        w = P - p
        h = w @ a
        radial = np.linalg.norm(w - h[:, None] * a, axis=1)
        return (radial - r0 - k * h) / math.sqrt(1.0 + k * k)

    def jacobian(self, q, P, scale):
        J = np.empty((len(P), len(q)))
        for j in range(len(q)):
            step = 1e-7 if (self.free and j < 2) else 1e-7 * scale
            e = np.zeros(len(q))
            e[j] = step
            J[:, j] = (self.distances(q + e, P) - self.distances(q - e, P)) / (2 * step)
        return J


def _algebraic_start(P: np.ndarray, cone: bool) -> tuple[np.ndarray, float, float]:
    """(axis point (3,) at the points' mean height, r0, k) of the vertical-axis algebraic fit."""
    Hc = P[:, 2].mean()
    x, y, z = P[:, 0], P[:, 1], P[:, 2] - Hc
    cols = [2 * x, 2 * y, np.ones_like(x)] + ([z, z * z] if cone else [])
    A = np.column_stack(cols)
    sol, *_ = np.linalg.lstsq(A, x * x + y * y, rcond=None)
    x0, y0, c = sol[:3]
    # r(z)^2 = r0^2 + 2 r0 k z + k^2 z^2: r0 from the constant, k from the linear term
    r0 = math.sqrt(max(c + x0 * x0 + y0 * y0, 1e-12))
    k = float(sol[3]) / (2 * r0) if cone else 0.0
    return np.array([x0, y0, Hc]), float(r0), float(k)


@dataclass(frozen=True, eq=False)
class RevolutionFit:
    """A least-squares cylinder or cone through control points (arrays read-only).

    kind : "cylinder" | "cone"; axis_mode : "vertical" | "free" (what was fitted)
    axis_point : (3,) E, N, H metres on the axis, at the control points' mean height
    axis : (3,) unit direction, pointing up; r0 : radius at ``axis_point``, metres
    k : d(radius)/d(height along the axis) (0 for a cylinder)
    ids : (n,) point ids; distances_m : (n,) each point's signed distance from the surface
        (positive outside), metres
    sigma0_m : sqrt(v'v / r) metres (None when r = 0); redundancy : r = n - u
    parameters : names of the u fitted parameters; covariance : (u, u) or None
    notes : remarks for the report (why the axis is vertical, ...)
    """

    kind: str
    axis_mode: str
    axis_point: np.ndarray
    axis: np.ndarray
    r0: float
    k: float
    ids: tuple[str, ...]
    distances_m: np.ndarray
    sigma0_m: float | None
    redundancy: int
    parameters: tuple[str, ...]
    covariance: np.ndarray | None
    notes: tuple[str, ...] = ()

    # ------------------------------------------------------------------ geometry
    def height(self, ENH) -> np.ndarray:
        """(N,) metres along the axis from :attr:`axis_point` of (N, 3) E, N, H points."""
        return (np.asarray(ENH, float).reshape(-1, 3) - self.axis_point) @ self.axis

    def radius_at(self, h) -> np.ndarray:
        """Radius (metres) at heights ``h`` along the axis from the axis point."""
        return self.r0 + self.k * np.asarray(h, float)

    def distance(self, ENH) -> np.ndarray:
        """(N,) signed orthogonal distances (metres, positive outside) of (N, 3) points."""
        P = np.asarray(ENH, float).reshape(-1, 3)
        w = P - self.axis_point
        h = w @ self.axis
        radial = np.linalg.norm(w - h[:, None] * self.axis, axis=1)
        return (radial - self.r0 - self.k * h) / math.sqrt(1.0 + self.k * self.k)

    @property
    def half_angle_deg(self) -> float:
        """The cone's half-angle (0 for a cylinder), degrees."""
        return math.degrees(math.atan(abs(self.k)))

    @property
    def apex(self) -> np.ndarray | None:
        """(3,) E, N, H of the cone's apex, None for a cylinder."""
        if self.k == 0.0:
            return None
        return self.axis_point - (self.r0 / self.k) * self.axis

    @property
    def tilt_deg(self) -> float:
        """Angle between the axis and the vertical, degrees."""
        return math.degrees(math.acos(min(1.0, float(self.axis @ UP))))

    def sigma(self, name: str) -> float | None:
        """Standard deviation of one fitted parameter (None when not fitted or no redundancy)."""
        if self.covariance is None or name not in self.parameters:
            return None
        i = self.parameters.index(name)
        return float(math.sqrt(max(self.covariance[i, i], 0.0)))

    def to_dict(self) -> dict:
        """The report's ``surface`` fit figures (metres, degrees)."""
        rms = float(np.sqrt(np.mean(self.distances_m**2))) if len(self.distances_m) else None
        s_tilt = self.sigma("alpha")
        d = {
            "type": self.kind,
            "axis_mode": self.axis_mode,
            "axis_point_enh_m": [float(x) for x in self.axis_point],
            "axis_direction": [float(x) for x in self.axis],
            "axis_tilt_deg": self.tilt_deg,
            "sigma_axis_tilt_deg": None if s_tilt is None else math.degrees(max(s_tilt, self.sigma("beta") or 0.0)),
            "sigma_axis_point_m": None
            if self.sigma("s") is None
            else float(math.hypot(self.sigma("s") or 0.0, self.sigma("t") or 0.0)),
            "radius_m": float(self.r0),
            "sigma_radius_m": self.sigma("r0"),
            "sigma0_m": self.sigma0_m,
            "redundancy": self.redundancy,
            "rms_from_surface_m": rms,
            "parameters": list(self.parameters),
            "covariance": None if self.covariance is None else self.covariance.tolist(),
            "points": [{"id": i, "distance_m": float(v)} for i, v in zip(self.ids, self.distances_m)],
            "notes": list(self.notes),
        }
        if self.kind == "cone":
            apex = self.apex
            d.update(
                half_angle_deg=self.half_angle_deg,
                sigma_half_angle_deg=None
                if self.sigma("k") is None
                else math.degrees((self.sigma("k") or 0.0) / (1 + self.k * self.k)),
                apex_enh_m=None if apex is None else [float(x) for x in apex],
            )
        return d


def _check_points(ENH, ids, kind: str, source: str) -> tuple[np.ndarray, list[str]]:
    where = f"{source}: " if source else ""
    P = np.asarray(ENH, float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise PointsError(f"{where}a {kind} fit needs (N, 3) E, N, H points, got shape {P.shape}")
    ids = [f"#{i + 1}" for i in range(len(P))] if ids is None else [str(i) for i in ids]
    bad = ~np.isfinite(P).all(axis=1)
    if bad.any():
        raise PointsError(f"{where}points {', '.join(ids[i] for i in np.flatnonzero(bad))} have no finite E, N, H")
    need = MIN_POINTS[kind]
    if len(P) < need:
        raise DegenerateError(
            f"{where}a {kind} needs at least {need} control points with E, N, H spread around it, "
            f"got {len(P)} ({', '.join(ids)}); survey more points on the curved wall"
        )
    s = np.linalg.svd(P - P.mean(axis=0), compute_uv=False)
    if s[1] <= 1e-3 * s[0]:
        raise DegenerateError(
            f"{where}the control points {', '.join(ids)} lie on one line, so they do not define a {kind}; "
            "survey points spread around the wall and over its height"
        )
    return P, ids


def _solve(P, model: _Model, q0, scale) -> tuple[np.ndarray, np.ndarray]:
    """(q, J at q) of the least-squares fit from q0."""

    def converged(q, step, lam, drop, cost):
        return bool(np.abs(step).max() < 1e-13 * max(scale, 1.0) or (lam <= 1e-2 and drop <= 1e-16 * max(cost, 1e-300)))

    q = levenberg_marquardt(
        q0,
        lambda q: model.distances(q, P),
        lambda q: model.jacobian(q, P, scale),
        converged,
        max_iter=_MAX_ITER,
        failure=f"the surface fit did not converge in {_MAX_ITER} iterations; check the control points",
    )
    return q, model.jacobian(q, P, scale)


def _fit_mode(P, ids, kind: str, free: bool, start: RevolutionFit | None, where: str) -> RevolutionFit:
    cone = kind == "cone"
    scale = float(np.sqrt(((P - P.mean(axis=0)) ** 2).sum(axis=1).mean()))
    if start is None:
        c0, r0, k = _algebraic_start(P, cone)
        a0 = UP
    else:
        a0, c0, r0, k = start.axis, start.axis_point, start.r0, start.k
    model = _Model(a0, c0, cone, free)
    q0 = np.array(([0.0, 0.0] if free else []) + [0.0, 0.0, r0] + ([k] if cone else []))
    q, _ = _solve(P, model, q0, scale)
    a, p, r0, k = model.unpack(q)
    if a @ UP < 0:  # the axis points up
        a = -a
        k = -k
    # re-centre: the axis point at the points' mean height along the axis, then the
    # covariance in the parametrisation about the solution (q = 0 there)
    h_mean = float(((P - p) @ a).mean())
    p = p + h_mean * a
    r0 = r0 + k * h_mean
    final = _Model(a, p, cone, free)
    qf = np.array(([0.0, 0.0] if free else []) + [0.0, 0.0, r0] + ([k] if cone else []))
    J = final.jacobian(qf, P, scale)
    v = final.distances(qf, P)
    names = tuple((["alpha", "beta"] if free else []) + ["s", "t", "r0"] + (["k"] if cone else []))
    r = len(P) - len(names)
    N = J.T @ J
    cond = np.linalg.cond(N)
    if not np.isfinite(cond) or cond > 1e14:
        raise DegenerateError(
            f"{where}the control points {', '.join(ids)} do not fix the {kind}"
            f"{' axis' if free else ''} (singular normal equations); spread them around the wall and over its height"
        )
    if r0 <= 0 or r0 > 1e3 * scale:
        raise DegenerateError(
            f"{where}the control points {', '.join(ids)} do not define a {kind} (fitted radius {r0:.3g} m): "
            "they lie (nearly) on a plane; rectify them as a plane, or survey more of the curve"
        )
    sigma0 = float(math.sqrt(float(v @ v) / r)) if r > 0 else None
    cov = None if sigma0 is None else sigma0**2 * np.linalg.inv(N)
    return RevolutionFit(
        kind=kind,
        axis_mode="free" if free else "vertical",
        axis_point=_frozen(p),
        axis=_frozen(a),
        r0=float(r0),
        k=float(k),
        ids=tuple(ids),
        distances_m=_frozen(v),
        sigma0_m=sigma0,
        redundancy=r,
        parameters=names,
        covariance=None if cov is None else _frozen(cov),
    )


def _frozen(a) -> np.ndarray:
    a = np.array(a, float)
    a.flags.writeable = False
    return a


def fit_revolution(
    ENH, ids: Sequence[str] | None = None, kind: str = "cylinder", axis: str = "auto", *, source: str = ""
) -> RevolutionFit:
    """Fit a cylinder or a cone to control points surveyed in E, N, H (module docstring).

    ENH : (N, 3) metres, H up; ids : their ids (for messages and the report)
    kind : "cylinder" | "cone"; axis : "auto" | "vertical" | "free"
    Raises DegenerateError for too few points (fewer than :data:`MIN_POINTS`), points on one
    line or on a plane, an axis the points cannot fix; PointsError for bad values.
    """
    if kind not in MIN_POINTS:
        raise PointsError(f"surface {kind!r}: choose cylinder or cone")
    if axis not in AXIS_MODES:
        raise PointsError(f"axis {axis!r}: choose one of {', '.join(AXIS_MODES)}")
    where = f"{source}: " if source else ""
    P, ids = _check_points(ENH, ids, kind, source)
    vertical = _fit_mode(P, ids, kind, False, None, where)
    if axis == "vertical":
        return vertical
    try:
        free = _fit_mode(P, ids, kind, True, vertical, where)
    except DegenerateError as exc:
        if axis == "free":
            raise
        note = f"the axis is held vertical: a free axis cannot be fitted ({exc})"
        return _with_notes(vertical, note)
    if axis == "free":
        return free
    s_tilt = max(free.sigma("alpha") or 0.0, free.sigma("beta") or 0.0)
    tilt = math.radians(free.tilt_deg)
    if free.covariance is None or tilt <= TILT_SIGNIFICANCE * s_tilt:
        return _with_notes(
            vertical,
            f"the axis is held vertical: the fitted tilt {free.tilt_deg:.3f} deg is not significant "
            f"(sigma {math.degrees(s_tilt):.3f} deg)",
        )
    return _with_notes(
        free,
        f"the axis is fitted: its tilt {free.tilt_deg:.3f} deg from the vertical is significant "
        f"(sigma {math.degrees(s_tilt):.3f} deg)",
    )


def _with_notes(fit: RevolutionFit, *notes: str) -> RevolutionFit:
    return dataclasses.replace(fit, notes=fit.notes + notes)
