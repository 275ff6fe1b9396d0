"""Rectification from measured distances (part of :mod:`rectify.geometric`).

Points marked in the photo and tape or laser distances between them
(:func:`solve_from_distances`): trilateration (A at the origin, B on +X, each further
point from two placed ones, on the side that keeps the photo's orientation), then a
Gauss-Newton adjustment of all distances with the datum A = (0, 0), Y_B = 0, with
residuals, redundancy numbers, normalised residuals and sigma0 per distance. The plane
coordinates then go into the usual control point solve (:func:`solution_from_distances`),
whose transform covariance also carries the distances' covariance.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import DegenerateError, PointsError
from rectify.formats.photo import display_matrix
from rectify.geometric.inputs import MeasuredDistance
from rectify.homography import ProjectiveTransform
from rectify.points import ControlPoint, PointSet
from rectify.solution import SolveSettings, point_weights, solve

DEFAULT_DISTANCE_SIGMA_M = 0.002  # metres: a hand-held laser distance meter


# ============================================================================ distances
class DistanceSolution(NamedTuple):
    """Result of :func:`solve_from_distances`.

    points : PointSet (raw photo pixels, adjusted facade X, Y), role control unless changed
    residuals : per distance {from, to, measured_m, adjusted_m, residual_m (adjusted -
        measured), sigma_m, redundancy_number, normalised_residual (None if uncontrolled)}
    info : {method, datum, n_points, n_distances, redundancy, sigma0 (unitless: 1 = as the
        sigmas say), covariance_m2 ((2N, 2N), X, Y per point in order), sigma_m per point, notes}
    """

    points: PointSet
    residuals: list
    info: dict


def _circle_point(pa, pb, ra, rb, sign):
    """Point at distances ra from pa and rb from pb on the side ``sign`` (+1 left of pa->pb)."""
    d = float(np.hypot(*(pb - pa)))
    x = (d * d + ra * ra - rb * rb) / (2 * d)
    y = math.sqrt(max(ra * ra - x * x, 0.0))  # circles that miss: the closest point; the adjustment shows it
    ex = (pb - pa) / d
    ey = np.array([-ex[1], ex[0]])
    return pa + x * ex + sign * y * ey


def _check_distances(table: dict, distances: list, where: str) -> None:
    """Every distance names marked points, every point has 2 distances, 4 points or more
    and at least 2N - 3 distances."""
    ids = list(table)
    for d in distances:
        for pid in (d.a, d.b):
            if pid not in table:
                raise PointsError(
                    f"{where}distance {d.a}-{d.b}{f' (line {d.line})' if d.line else ''} names point "
                    f"{pid!r}, which is not in the points file ({', '.join(ids)})"
                )
    count = {i: sum(i in (d.a, d.b) for d in distances) for i in ids}
    lonely = [i for i in ids if count[i] < 2]
    if lonely:
        raise PointsError(
            f"{where}point(s) {', '.join(lonely)} have fewer than 2 distances; each point needs at "
            "least two distances to placed points (remove unmeasured points from the points file)"
        )
    n, m = len(ids), len(distances)
    if n < 4:
        raise PointsError(f"{where}{n} points given; at least 4 are needed for a projective rectification")
    if m < 2 * n - 3:
        raise DegenerateError(
            f"{where}{n} points need at least {2 * n - 3} distances to fix their shape, {m} given; "
            "for a quadrilateral measure the four sides and both diagonals"
        )


def _best_placement(ids, P: dict, dist: dict, img: np.ndarray, index: dict):
    """(sin, point, qa, qb): the unplaced point whose rays to two placed points qa, qb (with
    distances to both) are closest to perpendicular in the photo; None if there is none."""
    best = None
    for pid in ids:
        if pid in P:
            continue
        known = [q for q in P if frozenset((pid, q)) in dist]
        for i in range(len(known)):
            for j in range(i + 1, len(known)):
                qa, qb = known[i], known[j]
                pa, pb = img[index[qa]], img[index[qb]]
                pp = img[index[pid]]
                va, vb = pa - pp, pb - pp
                sin = abs(va[0] * vb[1] - va[1] * vb[0]) / (np.hypot(*va) * np.hypot(*vb) + 1e-300)
                if best is None or sin > best[0]:
                    best = (sin, pid, qa, qb)
    return best


def _trilaterate(ids, dist: dict, img: np.ndarray, a_id: str, b_id: str, where: str) -> np.ndarray:
    """(N, 2) first facade positions: A at the origin, B on +X, then each point from two
    placed ones (best-conditioned pair first) on the side it lies on in the photo ``img``
    ((N, 2) displayed pixels with y up)."""
    index = {pid: k for k, pid in enumerate(ids)}
    P = {a_id: np.zeros(2), b_id: np.array([dist[frozenset((a_id, b_id))], 0.0])}
    while len(P) < len(ids):
        best = _best_placement(ids, P, dist, img, index)
        if best is None:
            left = [i for i in ids if i not in P]
            raise DegenerateError(
                f"{where}the distances do not fix the shape: point(s) {', '.join(left)} cannot be "
                "placed, each needs distances to two points that are fixed by the others"
            )
        _, pid, qa, qb = best
        pa, pb, pp = img[index[qa]], img[index[qb]], img[index[pid]]
        side = 1.0 if (pb - pa)[0] * (pp - pa)[1] - (pb - pa)[1] * (pp - pa)[0] > 0 else -1.0
        P[pid] = _circle_point(P[qa], P[qb], dist[frozenset((pid, qa))], dist[frozenset((pid, qb))], side)
    return np.array([P[i] for i in ids])


class _Network(NamedTuple):
    """The adjusted distance network: positions X (N, 2), adjusted lengths L (M,),
    residuals v = L - measured (M,), redundancy r, weights Wt (M,), the free-coordinate
    mask (2N,), the cofactors Qxx (free x free) and Qvv (M, M)."""

    X: np.ndarray
    L: np.ndarray
    v: np.ndarray
    r: int
    Wt: np.ndarray
    free: np.ndarray
    Qxx: np.ndarray
    Qvv: np.ndarray


def _adjust_network(
    X: np.ndarray, ia: np.ndarray, ib: np.ndarray, obs: np.ndarray, sig: np.ndarray, fixed: list[int], where: str
) -> _Network:
    """Gauss-Newton on the distances obs (M,) between points ia, ib with sigmas sig,
    from the positions X (N, 2); ``fixed`` coordinate indices (2k: X_k, 2k+1: Y_k) are held."""
    n, m = len(X), len(obs)
    free = np.ones(2 * n, bool)
    free[fixed] = False
    Wt = 1.0 / sig**2

    def jac(X):
        diff = X[ia] - X[ib]
        L = np.hypot(*diff.T)
        J = np.zeros((m, 2 * n))
        u = diff / L[:, None]
        rows = np.arange(m)
        J[rows, 2 * ia], J[rows, 2 * ia + 1] = u[:, 0], u[:, 1]
        J[rows, 2 * ib], J[rows, 2 * ib + 1] = -u[:, 0], -u[:, 1]
        return L, J[:, free]

    for _ in range(100):
        L, J = jac(X)
        N = J.T @ (J * Wt[:, None])
        dn = 1.0 / np.sqrt(np.diag(N))
        if not np.isfinite(dn).all() or np.linalg.cond(N * np.outer(dn, dn)) > 1e10:
            raise DegenerateError(
                f"{where}the distances do not fix the shape of the points (a flexible network: "
                "measure diagonals as well as sides, and avoid three points on a line)"
            )
        step = np.linalg.solve(N, J.T @ (Wt * (obs - L)))
        x = X.ravel().copy()
        x[free] += step
        X = x.reshape(n, 2)
        if np.abs(step).max() < 1e-11:
            break
    else:
        raise DegenerateError(f"{where}the distance adjustment did not converge; check the distances for gross errors")
    L, J = jac(X)
    Qxx = np.linalg.inv(J.T @ (J * Wt[:, None]))
    Qvv = np.diag(1.0 / Wt) - J @ Qxx @ J.T
    return _Network(X, L, L - obs, m - int(free.sum()), Wt, free, Qxx, Qvv)


def _distance_table(distances: list, net: _Network, sig: np.ndarray) -> list[dict]:
    """Per distance: measured, adjusted, residual, sigma, redundancy number and the
    normalised residual (None when the distance is not controlled)."""
    r_i = np.clip(np.diag(net.Qvv) * net.Wt, 0.0, 1.0)
    table_out = []
    for k, d in enumerate(distances):
        norm = float(net.v[k] / math.sqrt(net.Qvv[k, k])) if r_i[k] > 1e-6 else None
        table_out.append(
            {
                "from": d.a,
                "to": d.b,
                "measured_m": d.distance_m,
                "adjusted_m": float(net.L[k]),
                "residual_m": float(net.v[k]),
                "sigma_m": float(sig[k]),
                "redundancy_number": float(r_i[k]),
                "normalised_residual": norm,
                "line": d.line,
            }
        )
    return table_out


def _distance_notes(table_out: list[dict], r: int) -> list[str]:
    """Sentences for the user: no redundancy, or the distance that is probably a gross error."""
    notes = []
    if r == 0:
        notes.append("no redundant distance: the shape is not checked; measure more distances (e.g. both diagonals)")
    worst = int(np.nanargmax([abs(t["normalised_residual"] or 0.0) for t in table_out]))
    if r > 0 and abs(table_out[worst]["normalised_residual"] or 0.0) > 3.29:  # 0.1 % two-sided
        t = table_out[worst]
        notes.append(
            f"distance {t['from']}-{t['to']} has a normalised residual of {t['normalised_residual']:.1f} "
            f"({1000 * t['residual_m']:+.1f} mm): probably a gross error; measure it again"
        )
    return notes


def solve_from_distances(
    pixels,
    distances: Sequence[MeasuredDistance],
    camera: BrownCamera | None = None,
    image_size: tuple[int, int] | None = None,
    *,
    datum: tuple[str, str] | None = None,
    default_sigma_m: float = DEFAULT_DISTANCE_SIGMA_M,
    orientation: int = 1,
    roles: dict | None = None,
    source: str = "",
) -> DistanceSolution:
    """Facade coordinates of marked points from distances measured between them.

    pixels : [(id, u, v)] raw photo pixels (:func:`rectify.formats.points_csv.read_pixels`)
    distances : MeasuredDistance list; sigma_m defaults to ``default_sigma_m``
    camera, image_size : to undistort the pixels before judging orientation (optional)
    datum : (A, B): A = (0, 0), B on +X; default the first distance's points, A the one on the
        left in the displayed photo. List the bottom edge first so that X is horizontal.
    roles : optional {id: role} (e.g. some points as "check")
    Raises PointsError (unknown ids, points without enough distances) and DegenerateError
    (the distances do not fix the shape).
    """
    table = {str(p[0]): np.array([float(p[1]), float(p[2])]) for p in pixels}
    ids = list(table)
    where = f"{source}: " if source else ""
    distances = list(distances)
    _check_distances(table, distances, where)
    n, m = len(ids), len(distances)
    uv = np.array([table[i] for i in ids])
    if camera is not None and image_size is not None:
        cam = camera.fit_to_image(*image_size)
        uv = cam.undistort(uv, ids=ids) if cam.has_distortion else uv
    disp = display_matrix(orientation) if image_size is not None else np.diag([1.0, 1.0])
    shown = uv @ disp.T
    img = shown * np.array([1.0, -1.0])  # displayed photo with y up: orientation as on the facade
    index = {pid: k for k, pid in enumerate(ids)}
    sig = np.array([d.sigma_m or default_sigma_m for d in distances])
    dist = {frozenset((d.a, d.b)): d.distance_m for d in distances}
    a_id, b_id = datum if datum is not None else (distances[0].a, distances[0].b)
    if frozenset((a_id, b_id)) not in dist:
        raise PointsError(f"{where}datum {a_id}-{b_id}: no distance was measured between these points")
    if datum is None and shown[index[a_id], 0] > shown[index[b_id], 0]:
        a_id, b_id = b_id, a_id  # X runs to the right
    X = _trilaterate(ids, dist, img, a_id, b_id, where)
    # unknowns: all coordinates except A (x, y) and B (y)
    net = _adjust_network(
        X,
        np.array([index[d.a] for d in distances]),
        np.array([index[d.b] for d in distances]),
        np.array([d.distance_m for d in distances]),
        sig,
        [2 * index[a_id], 2 * index[a_id] + 1, 2 * index[b_id] + 1],
        where,
    )
    r = net.r
    sigma0 = float(np.sqrt((net.Wt * net.v * net.v).sum() / r)) if r > 0 else None
    cov = np.zeros((2 * n, 2 * n))
    cov[np.ix_(net.free, net.free)] = net.Qxx  # a-priori: the stated sigmas (r is often 1 or 2)
    table_out = _distance_table(distances, net, sig)
    roles = roles or {}
    unknown = sorted(set(roles) - set(ids))
    if unknown:
        raise PointsError(f"{where}roles given for unknown point(s) {', '.join(unknown)}")
    pts = tuple(
        ControlPoint(
            pid,
            float(table[pid][0]),
            float(table[pid][1]),
            float(net.X[k, 0]),
            float(net.X[k, 1]),
            role=roles.get(pid, "control"),
        )
        for k, pid in enumerate(ids)
    )
    s_pt = np.sqrt(np.maximum(np.diag(cov).reshape(n, 2), 0.0))
    info = {
        "method": "distances",
        "datum": [a_id, b_id],
        "n_points": n,
        "n_distances": m,
        "redundancy": r,
        "sigma0": sigma0,
        "covariance_m2": cov,
        "ids": ids,
        "sigma_m": {pid: s_pt[k].tolist() for k, pid in enumerate(ids)},
        "notes": _distance_notes(table_out, r),
    }
    return DistanceSolution(PointSet(pts, source=source), table_out, info)


# ============================================================================ solution
def propagated_covariance(uu: np.ndarray, XY: np.ndarray, cov_xy: np.ndarray, weights=None) -> np.ndarray:
    """(8, 8) covariance of a1..a8 caused by the covariance ``cov_xy`` (2N, 2N) of the
    control points' facade coordinates XY (N, 2), at fixed undistorted pixels uu (N, 2):
    J cov_xy J' with J = d(a1..a8)/d(XY) by central differences of the refit."""
    n = len(XY)
    J = np.zeros((8, 2 * n))
    eps = 1e-6 * max(1.0, float(np.abs(XY).max()))
    for k in range(2 * n):
        d = np.zeros(2 * n)
        d[k] = eps
        plus = ProjectiveTransform.from_estimate(uu, XY + d.reshape(n, 2), weights=weights).coefficients
        minus = ProjectiveTransform.from_estimate(uu, XY - d.reshape(n, 2), weights=weights).coefficients
        J[:, k] = (plus - minus) / (2 * eps)
    C = J @ cov_xy @ J.T
    return 0.5 * (C + C.T)


def solution_from_distances(
    dsol: DistanceSolution,
    camera: BrownCamera | None,
    image_size,
    settings=None,
    *,
    image_info: dict | None = None,
    locate=None,
):
    """:func:`rectify.solution.solve` on the trilaterated points, with the transform covariance
    increased by the distances' covariance (:func:`propagated_covariance`), so that located
    points carry the precision the distances allow (also with exactly 4 points)."""
    settings = settings or SolveSettings()
    sol = solve(dsol.points, camera, image_size, settings, image_info=image_info)
    adj = sol.adjustment
    t = adj.transform
    order = [dsol.info["ids"].index(i) for i in adj.ids]
    sel = np.ravel([[2 * k, 2 * k + 1] for k in order])
    cov_xy = np.asarray(dsol.info["covariance_m2"])[np.ix_(sel, sel)]
    by_id = {p.id: p for p in dsol.points}
    weights = point_weights(tuple(by_id[i] for i in adj.ids), np.asarray(adj.src_px), np.asarray(adj.dst_m))
    extra = propagated_covariance(np.asarray(adj.src_px), np.asarray(adj.dst_m), cov_xy, weights)
    total = extra if t.covariance is None else np.asarray(t.covariance) + extra
    t2 = t.with_covariance(total)
    adj = dataclasses.replace(adj, transform=t2, covariance=t2.covariance)
    sol = dataclasses.replace(sol, adjustment=adj, warnings=sol.warnings + tuple(dsol.info["notes"]))
    if locate:
        sol = dataclasses.replace(sol, located=tuple(sol.locate(locate)))
    return sol
