"""The plane of one facade in a building-wide 3D survey, and the facade's own 2D system.

In the field, points are measured with a total station in one 3D system for the whole
building: (E, N, H) in metres, H up. Each facade needs its own 2D system (X, Y) in metres,
X to the right along the facade *as seen from outside*, Y up (see docs/ARCHITECTURE.md). This module
fits the plane through a facade's surveyed points and defines that system:

- the plane is the total-least-squares plane: the right singular vector of the centred
  coordinates with the smallest singular value is its normal, so the sum of squared
  *orthogonal* distances is minimal;
- axes (always right-handed, ``normal = x_axis × y_axis``):

  * a wall or any plane that is not near-horizontal: ``y_axis`` is world up (0, 0, 1)
    projected into the plane, i.e. the line of steepest ascent; ``x_axis = y_axis × normal``
    is then exactly horizontal;
  * a near-horizontal plane (roof, floor: ``|normal · up| > HORIZONTAL_COS``): ``x_axis`` is
    East projected into the plane, ``y_axis`` lies in the plane at right angles to it,
    pointing north;

- which side is outside: the photo was taken from outside, and the rectified facade must
  not come out mirrored. Given the photo pixels ``uv`` of the same points, the sign of
  ``x_axis`` (and with it of ``normal``) is chosen so that (X, Y) has the orientation of
  (u, -v) — the sign of the determinant of the least-squares affine map uv -> XY. The
  normal then points towards the camera. Y is never flipped (up stays up).
  Without ``uv`` nothing tells which side is outside; the deterministic rule is that
  ``x_axis`` has a positive East component (exactly north-south: positive North
  component), i.e. a wall is seen from its southern side. It does not depend on the order
  of the points;
- origin: X = 0 at the leftmost and Y = 0 at the lowest of the fitted points, so facade
  coordinates of the surveyed points are non-negative and easy to read.

``facade_plane_from_xy`` does the reverse: given E, N, H *and* X, Y of the same points (a
file written by :func:`rectify.formats.points_csv.write_points_csv`, or a facade system of the user's
own), it recovers the plane by orthogonal Procrustes and reports how far each X, Y is from
being the orthogonal projection of its E, N, H.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rectify.errors import PointsError

UP = np.array([0.0, 0.0, 1.0])
EAST = np.array([1.0, 0.0, 0.0])
NORTH = np.array([0.0, 1.0, 0.0])

#: |normal · up| above this: a roof or floor (within about 11.5° of horizontal).
HORIZONTAL_COS = 0.98
#: Second singular value below this fraction of the first: the points are collinear.
COLLINEAR_RATIO = 1e-6
#: Third singular value above this fraction of the second: the points do not define a plane.
NOT_PLANAR_RATIO = 0.5

_AXES = ("origin", "x_axis", "y_axis", "normal")


def _prefix(source: str) -> str:
    return f"{source}: " if source else ""


def _as_array(a: Any, name: str, ncols: int, source: str = "") -> np.ndarray:
    """(N, ncols) float64 copy of ``a``; PointsError on a wrong shape or non-finite values."""
    try:
        arr = np.array(a, dtype=float)
    except (TypeError, ValueError):
        raise PointsError(f"{_prefix(source)}{name} must be numbers, shape (N, {ncols})") from None
    if arr.ndim == 1 and arr.size == ncols:
        arr = arr.reshape(1, ncols)
    if arr.ndim != 2 or arr.shape[1] != ncols:
        raise PointsError(f"{_prefix(source)}{name} must have shape (N, {ncols}), got {arr.shape}")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise PointsError(
            f"{_prefix(source)}{name} has NaN or infinite values in row(s) "
            f"{np.flatnonzero(bad).tolist()}; give finite coordinates"
        )
    return arr


def _names(ids: Sequence[str] | None, index: Iterable[int]) -> str:
    return ", ".join(str(ids[i]) if ids is not None else f"#{i}" for i in index)


@dataclass(frozen=True, eq=False)
class FacadePlane:
    """A facade's 2D system in the 3D survey system.

    origin : (3,) float — metres (E, N, H) of the facade point X = Y = 0, on the plane
    x_axis : (3,) float — unit vector of +X (to the right as seen from outside)
    y_axis : (3,) float — unit vector of +Y (up the facade)
    normal : (3,) float — unit normal ``x_axis × y_axis``, pointing out of the facade
             towards the viewer
    rms_m, max_abs_m : float — RMS and largest absolute out-of-plane distance (metres) of
             the points the plane was fitted to
    n_points : int — number of those points (0 if unknown)

    The arrays are read-only copies; the axes must be orthonormal and right-handed.
    """

    origin: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    normal: np.ndarray
    rms_m: float = 0.0
    max_abs_m: float = 0.0
    n_points: int = 0

    def __post_init__(self) -> None:
        for name in _AXES:
            try:
                arr = np.array(getattr(self, name), dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise PointsError(f"facade plane: {name} must be 3 numbers") from None
            if arr.shape != (3,) or not np.isfinite(arr).all():
                raise PointsError(f"facade plane: {name} must be 3 finite numbers, got {arr.tolist()}")
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        R = self.rotation
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise PointsError(
                "facade plane: x_axis, y_axis, normal must be orthonormal and right-handed (normal = x_axis × y_axis)"
            )
        for name in ("rms_m", "max_abs_m"):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value < 0:
                raise PointsError(f"facade plane: {name} must be a non-negative number, got {value}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "n_points", int(self.n_points))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FacadePlane):
            return NotImplemented
        return all(np.array_equal(getattr(self, k), getattr(other, k)) for k in _AXES) and (
            (self.rms_m, self.max_abs_m, self.n_points) == (other.rms_m, other.max_abs_m, other.n_points)
        )

    def __hash__(self) -> int:
        return hash(tuple(getattr(self, k).tobytes() for k in _AXES) + (self.rms_m, self.max_abs_m))

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3): rows x_axis, y_axis, normal; maps world offsets to (X, Y, d)."""
        return np.stack([self.x_axis, self.y_axis, self.normal])

    @property
    def inclination_deg(self) -> float:
        """Angle between the plane and the horizontal, degrees: 90 for a vertical wall."""
        return float(np.degrees(np.arccos(min(1.0, abs(float(self.normal @ UP))))))

    def to_plane(self, ENH: Any) -> tuple[np.ndarray, np.ndarray]:
        """World (N, 3) metres -> (XY (N, 2) metres, d (N,) metres).

        XY is the orthogonal projection into the plane; d the signed distance along
        ``normal`` (positive towards the viewer, i.e. standing out of the facade).
        """
        rel = _as_array(ENH, "ENH", 3) - self.origin
        return rel @ np.stack([self.x_axis, self.y_axis]).T, rel @ self.normal

    def to_world(self, XY: Any, d: Any = None) -> np.ndarray:
        """Facade (N, 2) metres [+ distance d (N,) along the normal] -> world (N, 3) metres."""
        xy = _as_array(XY, "XY", 2)
        out = self.origin + xy[:, :1] * self.x_axis + xy[:, 1:] * self.y_axis
        if d is not None:
            dd = np.asarray(d, dtype=float).reshape(-1)
            if dd.shape != (len(xy),):
                raise PointsError(f"d must have shape ({len(xy)},), got {np.shape(d)}")
            out = out + dd[:, None] * self.normal
        return out

    def to_dict(self) -> dict:
        """Plain JSON-ready dict: origin, axes and normal as lists, rms/max in metres."""
        d: dict[str, Any] = {k: [float(x) for x in getattr(self, k)] for k in _AXES}
        d.update(
            rms_m=self.rms_m, max_abs_m=self.max_abs_m, n_points=self.n_points, inclination_deg=self.inclination_deg
        )
        return d

    @classmethod
    def from_dict(cls, d: dict, source: str = "") -> FacadePlane:
        """Inverse of :meth:`to_dict` (``inclination_deg`` is derived and ignored, and so are a
        report's ``defined_by`` and ``method``)."""
        where = _prefix(source) + "facade plane"
        if not isinstance(d, dict):
            raise PointsError(f"{where}: expected a table of keys, got {type(d).__name__}")
        derived = {"inclination_deg", "defined_by", "method"}  # a report's: not part of the plane
        known = set(_AXES) | {"rms_m", "max_abs_m", "n_points"} | derived
        unknown = sorted(set(d) - known)
        if unknown:
            raise PointsError(f"{where}: unknown key(s) {unknown}; allowed are {sorted(known)}")
        missing = [k for k in _AXES if k not in d]
        if missing:
            raise PointsError(f"{where}: missing key(s) {missing}")
        kwargs = {k: d[k] for k in known - derived if k in d}
        for k in ("rms_m", "max_abs_m", "n_points"):
            if k in kwargs and (isinstance(kwargs[k], bool) or not isinstance(kwargs[k], (int, float))):
                raise PointsError(f"{where}: {k} must be a number, got {kwargs[k]!r}")
        try:
            return cls(**kwargs)
        except PointsError as e:
            raise PointsError(f"{_prefix(source)}{e}") from None


def _plane_axes(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right-handed (x_axis, y_axis, normal) for a unit normal of either sign."""
    if abs(float(normal @ UP)) > HORIZONTAL_COS:
        x = EAST - (EAST @ normal) * normal  # |EAST·normal| < 0.2: never degenerate
        x /= np.linalg.norm(x)
        y = np.cross(normal, x)
        if y @ NORTH < 0:
            y = -y
    else:
        y = UP - (UP @ normal) * normal  # steepest ascent within the plane
        y /= np.linalg.norm(y)
        x = np.cross(y, normal)  # horizontal: y and normal span a vertical plane
        x /= np.linalg.norm(x)
    return x, y, np.cross(x, y)


def _photo_is_mirrored(XY: np.ndarray, uv: np.ndarray, ids, source: str) -> bool:
    """True if (X, Y) has the opposite orientation of (u, -v) in the photo.

    Least-squares affine map XY ≈ A uv + t; (X, Y) agrees with (u, -v) when
    det(A · diag(1, -1)) = -det(A) > 0.
    """
    uvc = uv - uv.mean(axis=0)
    s = np.linalg.svd(uvc, compute_uv=False)
    if s[0] == 0 or s[1] <= COLLINEAR_RATIO * s[0]:
        raise PointsError(
            f"{_prefix(source)}the photo positions of the points {_names(ids, range(len(uv)))} "
            "are collinear, so they cannot tell which side of the facade was photographed; "
            "measure points that are not on one line"
        )
    At, *_ = np.linalg.lstsq(uvc, XY - XY.mean(axis=0), rcond=None)
    det = float(np.linalg.det(At))
    if abs(det) <= 1e-12 * float(np.sum(At * At)):
        raise PointsError(
            f"{_prefix(source)}the photo positions of the points do not match their 3D layout "
            "(the affine fit is singular); check that the pixels belong to these points"
        )
    return det > 0


def fit_facade_plane(ENH: Any, uv: Any = None, *, ids: Sequence[str] | None = None, source: str = "") -> FacadePlane:
    """Fit a facade plane and its 2D system to surveyed points.

    ENH : (N, 3) float — metres, survey system (E, N, H), H up; N >= 3, not collinear
    uv : (N, 2) float or None — photo pixels (u right, v down) of the same points; decides
         which side is outside (see the module docstring). Without it X has a positive
         East component.
    ids, source : only for error messages (point ids, the file the points came from)

    Returns a :class:`FacadePlane` with rms_m / max_abs_m of the orthogonal distances.
    Raises PointsError for fewer than 3 points, collinear points, points that do not
    define a plane (spread out of the plane comparable to the spread within it), or
    pixels that are collinear.
    """
    P = _as_array(ENH, "ENH", 3, source)
    n = len(P)
    if ids is not None and len(ids) != n:
        raise PointsError(f"{_prefix(source)}{len(ids)} ids for {n} points")
    if n < 3:
        raise PointsError(
            f"{_prefix(source)}a facade plane needs at least 3 surveyed points (E, N, H), "
            f"got {n}; survey more points on the facade"
        )
    centroid = P.mean(axis=0)
    Q = P - centroid
    _, s, vt = np.linalg.svd(Q, full_matrices=False)
    if s[0] == 0 or s[1] <= COLLINEAR_RATIO * s[0]:
        raise PointsError(
            f"{_prefix(source)}the surveyed points {_names(ids, range(n))} are collinear "
            "(or coincide), so they do not define a facade plane; survey points that are "
            "spread over the facade, not on one line"
        )
    if s[2] > NOT_PLANAR_RATIO * s[1]:
        raise PointsError(
            f"{_prefix(source)}the surveyed points do not lie on a plane: their spread out of "
            f"the best plane (RMS {s[2] / np.sqrt(n):.3f} m) is comparable to the spread within "
            f"it (RMS {s[1] / np.sqrt(n):.3f} m); use only the points of one facade"
        )
    x, y, normal = _plane_axes(vt[2])
    XY = Q @ np.stack([x, y]).T
    if uv is not None:
        uvs = _as_array(uv, "uv", 2, source)
        if len(uvs) != n:
            raise PointsError(f"{_prefix(source)}{len(uvs)} photo positions for {n} surveyed points")
        flip = _photo_is_mirrored(XY, uvs, ids, source)
    else:
        flip = (x @ EAST < 0) if abs(float(x @ EAST)) > 1e-12 else (x @ NORTH < 0)
    if flip:
        x, normal = -x, -normal
        XY[:, 0] = -XY[:, 0]
    d = Q @ normal
    origin = centroid + XY[:, 0].min() * x + XY[:, 1].min() * y
    return FacadePlane(
        origin, x, y, normal, rms_m=float(np.sqrt(np.mean(d * d))), max_abs_m=float(np.abs(d).max()), n_points=n
    )


def facade_plane_from_xy(
    ENH: Any, XY: Any, fit: Any = None, *, ids: Sequence[str] | None = None, source: str = ""
) -> tuple[FacadePlane, np.ndarray]:
    """Recover the facade plane from points given both in 3D and in facade coordinates.

    Assumes that each X, Y is the orthogonal projection of its E, N, H into the facade:
    min Σ |XY_i - X̄ - M (P_i - P̄)|² over M (2, 3) with orthonormal rows (the facade's x and
    y axes), solved by Gauss-Newton on a rotation started from the orthogonal-Procrustes
    estimate (the SVD of Σ (P_i - P̄)(XY_i - X̄)ᵀ). The start alone is exact only when the
    points are coplanar: with points off the plane (balconies) |M (P_i - P̄)| depends on M
    and the shortcut tilts the plane towards them.

    ENH : (N, 3) float — metres; XY : (N, 2) float — metres; N >= 3, XY not collinear
    fit : (N,) bool or None — points that set the plane's offset along the normal and its
          rms_m / max_abs_m (default: all)
    Returns (plane, misfit (N,) metres): misfit is |XY_i - plane.to_plane(P_i)|; a large
    value means the X, Y of that point is not consistent with its E, N, H.
    """
    P = _as_array(ENH, "ENH", 3, source)
    F = _as_array(XY, "XY", 2, source)
    n = len(P)
    if len(F) != n:
        raise PointsError(f"{_prefix(source)}{len(F)} facade positions for {n} surveyed points")
    mask = np.ones(n, bool) if fit is None else np.asarray(fit, dtype=bool).reshape(-1)
    if mask.shape != (n,) or mask.sum() < 1:
        raise PointsError(f"{_prefix(source)}fit must select at least one of the {n} points")
    if n < 3:
        raise PointsError(f"{_prefix(source)}a facade plane needs at least 3 points, got {n}")
    Pm, Fm = P.mean(axis=0), F.mean(axis=0)
    C = (P - Pm).T @ (F - Fm)  # (3, 2)
    U, S, Vt = np.linalg.svd(C, full_matrices=False)
    s_xy = np.linalg.svd(F - Fm, compute_uv=False)
    if s_xy[0] == 0 or s_xy[1] <= COLLINEAR_RATIO * s_xy[0] or S[1] <= COLLINEAR_RATIO * S[0]:
        raise PointsError(
            f"{_prefix(source)}the points {_names(ids, range(n))} are collinear in X, Y or in "
            "E, N, H, so they do not define the facade plane; use points spread over the facade"
        )
    Mt = _projection_axes(P - Pm, F - Fm, U @ Vt)  # (3, 2): columns x_axis, y_axis
    x, y = Mt[:, 0], Mt[:, 1]
    normal = np.cross(x, y)
    normal /= np.linalg.norm(normal)
    y = np.cross(normal, x)  # re-orthogonalise against rounding
    x = x / np.linalg.norm(x)
    y = y / np.linalg.norm(y)
    offset = float(np.mean(P[mask] @ normal) - Pm @ normal)
    origin = Pm - Mt @ Fm + offset * normal
    rel = P - origin
    d = rel[mask] @ normal
    misfit = np.hypot(*(F - rel @ np.stack([x, y]).T).T)
    plane = FacadePlane(
        origin,
        x,
        y,
        normal,
        rms_m=float(np.sqrt(np.mean(d * d))),
        max_abs_m=float(np.abs(d).max()),
        n_points=int(mask.sum()),
    )
    return plane, misfit


def _projection_axes(Q: np.ndarray, G: np.ndarray, Mt0: np.ndarray, max_iter: int = 50) -> np.ndarray:
    """(3, 2) orthonormal columns M^T minimising Σ |G_i - M Q_i|² (Q (N, 3) and G (N, 2)
    centred), by Gauss-Newton on the rotation R = [x y x×y]^T started from ``Mt0``.

    M (R exp[w]x) q ≈ M q + M (w × q) = M q - M [q]x w: the Jacobian of row pair i is
    -M [Q_i]x (2, 3)."""
    R = np.stack([Mt0[:, 0], Mt0[:, 1], np.cross(Mt0[:, 0], Mt0[:, 1])])
    for _ in range(max_iter):
        M = R[:2]
        r = G - Q @ M.T  # (N, 2)
        skew = np.zeros((len(Q), 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -Q[:, 2], Q[:, 1], -Q[:, 0]
        skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = Q[:, 2], -Q[:, 1], Q[:, 0]
        J = -np.einsum("ab,nbc->nac", M, skew).reshape(-1, 3)
        w = np.linalg.lstsq(J, r.reshape(-1), rcond=1e-10)[0]  # coplanar points leave two rotations free
        angle = float(np.linalg.norm(w))
        if angle > 0:
            k = w / angle
            K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            R = R @ (np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K))
        if angle < 1e-13:
            break
    return R[:2].T


#: Points off the robust plane by more than this many robust scales are not wall points.
ROBUST_BAND_SCALES = 3.5
#: Floor of the robust band, metres: a survey and a real wall are never flatter than this.
ROBUST_BAND_FLOOR_M = 0.01
#: At most this many point triples are tried for the robust start (all of them when fewer).
ROBUST_MAX_TRIPLES = 4000


def _tls_plane(P: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(centroid (3,), unit normal (3,)) of the total-least-squares plane, None if collinear."""
    c = P.mean(axis=0)
    _, s, vt = np.linalg.svd(P - c, full_matrices=False)
    if s[0] == 0 or s[1] <= COLLINEAR_RATIO * s[0]:
        return None
    return c, vt[2]


def _least_median_start(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(point (3,), unit normal (3,)) of the plane through three of the points ``P`` (N, 3)
    metres with the least median |distance| of all points.

    Deterministic: every triple when there are few points, else a fixed pseudo-random sample.
    Almost half of the points may lie off the wall (balcony fronts) without moving this start.
    """
    n = len(P)
    triples = np.array([(i, j, k) for i in range(n) for j in range(i + 1, n) for k in range(j + 1, n)])
    if len(triples) > ROBUST_MAX_TRIPLES:
        triples = triples[np.random.default_rng(0).choice(len(triples), ROBUST_MAX_TRIPLES, replace=False)]
    best, best_med = None, np.inf
    for t in triples:
        normal = np.cross(P[t[1]] - P[t[0]], P[t[2]] - P[t[0]])
        size = float(np.linalg.norm(normal))
        if size <= COLLINEAR_RATIO * float(np.sum((P[t[1:]] - P[t[0]]) ** 2)):
            continue  # a collinear triple defines no plane
        normal = normal / size
        med = float(np.median(np.abs((P - P[t[0]]) @ normal)))
        if med < best_med:
            best, best_med = (P[t[0]], normal), med
    if best is None:  # every triple collinear: fit_facade_plane refuses the points
        return P.mean(axis=0), UP.copy()
    return best


def robust_wall_points(ENH: Any, *, band_m: float | None = None, source: str = "") -> np.ndarray:
    """Which of the points lie on the wall plane, the others (balcony fronts, reveals) not.

    ENH : (N, 3) float — metres, the control points' survey coordinates
    band_m : float or None — half-width of the wall band, metres; None: ``ROBUST_BAND_SCALES``
             robust scales (1.4826 × the median |distance|), at least ``ROBUST_BAND_FLOOR_M``

    Returns (N,) bool: the points within the band of the plane refitted to the points within
    it, iterated from a least-median-of-distances start until the set no longer changes. With
    fewer than 5 points (no redundancy to tell a wall from a balcony) all are kept; so they
    are when fewer than 3 points stand out as a plane.
    """
    P = _as_array(ENH, "ENH", 3, source)
    n = len(P)
    keep = np.ones(n, bool)
    if n < 5:
        return keep
    c, normal = _least_median_start(P)
    for _ in range(50):
        d = np.abs((P - c) @ normal)
        scale = ROBUST_BAND_SCALES * 1.4826 * float(np.median(d))
        new = d <= (band_m if band_m is not None else max(scale, ROBUST_BAND_FLOOR_M))
        fitted = _tls_plane(P[new]) if new.sum() >= 3 else None
        if fitted is None:
            return np.ones(n, bool)  # no wall plane stands out: the plain fit decides
        c, normal = fitted
        if np.array_equal(new, keep):
            break
        keep = new
    return keep
