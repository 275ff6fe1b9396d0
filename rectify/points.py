"""Control points: photo pixels paired with facade coordinates (the data model).

Conventions (docs/ARCHITECTURE.md):

- photo pixels (u, v) = columns ``x_px, y_px``: u right, v down, the *centre* of the
  top-left pixel is (0, 0) (OpenCV), in the frame of the photo the points were marked on;
- facade (X, Y): metres, X right along the facade as seen from outside, Y up;
- surveyed 3D (E, N, H): metres in the building's survey system, H up. A facade plane is
  fitted (:mod:`rectify.spatial.facade_plane`) and X, Y are the points' orthogonal projections.

The files live in :mod:`rectify.formats`: our CSV (:mod:`rectify.formats.points_csv`),
QGIS georeferencer ``.points`` (:mod:`rectify.formats.qgis_points`), and
:func:`rectify.formats.read_points`, which tells them apart by the header line.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rectify.errors import PointsError
from rectify.ids import first_repeat
from rectify.spatial.facade_plane import FacadePlane

ROLES = ("control", "check", "off")
MIN_CONTROL = 4
#: (smallest, largest, unit) of a stated precision. Below: no marking (the best target
#: centroids reach 0.01 px) or survey is a million times more precise than a pixel or a
#: metre, and weights 1/sigma² of 1e-300 overflow; above: a point that imprecise says nothing.
SIGMA_RANGES = {"sigma_px": (1e-6, 1e4, "px"), "sigma_m": (1e-6, 1e3, "m")}


def sigma_problem(name: str, value: float) -> str | None:
    """Why ``value`` cannot be the precision ``name`` ("sigma_px" or "sigma_m"), or None."""
    lo, hi, unit = SIGMA_RANGES[name]
    if lo <= value <= hi:
        return None
    if value <= 0:
        return f"{name} must be positive, got {value!r}"
    return f"{name} is {value!r} {unit}, outside the sane range {lo:g} to {hi:g} {unit}"


@dataclass(frozen=True)
class ControlPoint:
    """One point: photo pixel (u, v) and facade position (X, Y).

    id : str — unique name, no leading/trailing spaces
    u, v : float — photo pixels, centre of the top-left pixel = (0, 0)
    X, Y : float — facade metres (X right as seen from outside, Y up)
    role : "control" (used in the fit), "check" (withheld, only tested) or "off" (ignored)
    sigma_px : float | None — precision of (u, v), pixels
    sigma_m : float | None — precision of (X, Y), metres
    line : int | None — line in the file it was read from (for messages)
    out_of_plane_m : float | None — signed distance from the fitted facade plane, metres
        (towards the viewer positive); only for points given in 3D
    enh : (E, N, H) | None — surveyed 3D position, metres; only for points given in 3D
    """

    id: str
    u: float
    v: float
    X: float
    Y: float
    role: str = "control"
    sigma_px: float | None = None
    sigma_m: float | None = None
    line: int | None = None
    out_of_plane_m: float | None = None
    enh: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if (
            not isinstance(self.id, str)
            or not self.id
            or self.id != self.id.strip()
            or ("\n" in self.id or "\r" in self.id)
        ):
            raise PointsError(f"point id {self.id!r} must be non-empty text without surrounding spaces or line breaks")
        if self.role not in ROLES:
            raise PointsError(f"point {self.id}: role {self.role!r} is unknown; use one of {', '.join(ROLES)}")
        for name in ("u", "v", "X", "Y"):
            object.__setattr__(self, name, _finite(getattr(self, name), f"point {self.id}: {name}"))
        for name in ("sigma_px", "sigma_m", "out_of_plane_m"):
            value = getattr(self, name)
            if value is not None:
                value = _finite(value, f"point {self.id}: {name}")
                problem = None if name == "out_of_plane_m" else sigma_problem(name, value)
                if problem:
                    raise PointsError(f"point {self.id}: {problem}; give a realistic precision or leave it out")
                object.__setattr__(self, name, value)
        if self.enh is not None:
            enh = tuple(_finite(c, f"point {self.id}: E, N, H") for c in self.enh)
            if len(enh) != 3:
                raise PointsError(f"point {self.id}: enh must be 3 numbers (E, N, H), got {len(enh)}")
            object.__setattr__(self, "enh", enh)


def _finite(value: Any, what: str) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise PointsError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(f):
        raise PointsError(f"{what} must be finite, got {f}")
    return f


@dataclass(frozen=True)
class PointSet:
    """The points of one photo, in file order.

    points : tuple[ControlPoint, ...] — unique ids
    source : str — where they came from (a file path), for messages
    plane : FacadePlane | None — the fitted facade plane when the points were given in 3D
    plane_ids : tuple[str, ...] — the points that defined ``plane`` (control points only)
    plane_method : str — how they were chosen: "given" (named by the user), "robust fit"
    """

    points: tuple[ControlPoint, ...]
    source: str = ""
    plane: FacadePlane | None = None
    plane_ids: tuple[str, ...] = ()
    plane_method: str = ""

    def __post_init__(self) -> None:
        pts = tuple(self.points)
        if not all(isinstance(p, ControlPoint) for p in pts):
            raise PointsError("a PointSet holds ControlPoint objects only")
        repeat = first_repeat(p.id for p in pts)
        if repeat is not None:
            first, again = pts[repeat[0]], pts[repeat[1]]
            raise PointsError(
                f"{_where(self.source)}point id {again.id!r} is used twice{_lines(first, again)}; ids must be unique"
            )
        object.__setattr__(self, "points", pts)

    @classmethod
    def from_arrays(cls, uv: Any, XY: Any, ids: Any = None, roles: Any = None, source: str = "") -> PointSet:
        """Build from uv (N, 2) pixels and XY (N, 2) metres; ids default to p1..pN."""
        uv, XY = np.asarray(uv, dtype=float), np.asarray(XY, dtype=float)
        if uv.ndim != 2 or uv.shape[1] != 2 or XY.shape != uv.shape:
            raise PointsError(f"uv and XY must both have shape (N, 2), got {uv.shape} and {XY.shape}")
        n = len(uv)
        ids = [f"p{i + 1}" for i in range(n)] if ids is None else [str(i) for i in ids]
        roles = ["control"] * n if roles is None else list(roles)
        if len(ids) != n or len(roles) != n:
            raise PointsError(f"{n} points need {n} ids and {n} roles, got {len(ids)} and {len(roles)}")
        return cls(
            tuple(ControlPoint(i, a[0], a[1], b[0], b[1], role=r) for i, a, b, r in zip(ids, uv, XY, roles)),
            source=source,
        )

    def __len__(self) -> int:
        return len(self.points)

    def __iter__(self) -> Iterator[ControlPoint]:
        return iter(self.points)

    def select(self, role: str = "control") -> tuple[ControlPoint, ...]:
        """Points with this role ("control", "check", "off"), or all with role="all"."""
        if role == "all":
            return self.points
        if role not in ROLES:
            raise PointsError(f"role {role!r} is unknown; use one of {', '.join(ROLES)} or 'all'")
        return tuple(p for p in self.points if p.role == role)

    @property
    def control(self) -> tuple[ControlPoint, ...]:
        return self.select("control")

    @property
    def check(self) -> tuple[ControlPoint, ...]:
        return self.select("check")

    @property
    def ids(self) -> tuple[str, ...]:
        """Ids of all points, in file order."""
        return tuple(p.id for p in self.points)

    def get(self, point_id: str) -> ControlPoint:
        for p in self.points:
            if p.id == point_id:
                return p
        raise PointsError(f"{_where(self.source)}no point with id {point_id!r}")

    def uv(self, role: str = "control") -> np.ndarray:
        """(N, 2) float — photo pixels (u, v) of the points with this role."""
        return np.array([(p.u, p.v) for p in self.select(role)], dtype=float).reshape(-1, 2)

    def XY(self, role: str = "control") -> np.ndarray:
        """(N, 2) float — facade metres (X, Y) of the points with this role."""
        return np.array([(p.X, p.Y) for p in self.select(role)], dtype=float).reshape(-1, 2)

    def ENH(self, role: str = "control") -> np.ndarray:
        """(N, 3) float — surveyed metres (E, N, H); PointsError if a point has none."""
        pts = self.select(role)
        missing = [p.id for p in pts if p.enh is None]
        if missing:
            raise PointsError(f"{_where(self.source)}points {', '.join(missing)} have no E, N, H")
        return np.array([p.enh for p in pts], dtype=float).reshape(-1, 3)

    def with_roles(self, mapping: Mapping[str, str]) -> PointSet:
        """Copy with the roles of some points changed (role names case-insensitive).

        The facade plane is *not* refitted, so X, Y of every point stay as they were and
        results with different roles remain comparable. PointsError for an unknown id or
        role, or when fewer than 4 control points would remain.
        """
        unknown = [k for k in mapping if k not in set(self.ids)]
        if unknown:
            raise PointsError(
                f"{_where(self.source)}no point(s) with id {', '.join(map(str, unknown))}; "
                f"the ids are {', '.join(self.ids)}"
            )
        new = {}
        for k, role in mapping.items():
            r = str(role).strip().lower()
            if r not in ROLES:
                raise PointsError(
                    f"{_where(self.source)}point {k}: role {role!r} is unknown; use one of {', '.join(ROLES)}"
                )
            new[k] = r
        pts = tuple(dataclasses.replace(p, role=new[p.id]) if p.id in new else p for p in self.points)
        out = dataclasses.replace(self, points=pts)
        require_control(out.points, self.source, after="after changing roles, ")
        return out

    def check_inside(self, width: int, height: int) -> None:
        """PointsError naming every control or check point outside a width x height photo.

        Inside means -0.5 <= u <= width - 0.5 and -0.5 <= v <= height - 0.5 (the pixel
        edges, with pixel centres at integers). Points with role "off" are not checked.
        """
        if int(width) != width or int(height) != height or width <= 0 or height <= 0:
            raise PointsError(f"image size must be positive whole pixels, got {width} x {height}")
        outside = [
            p
            for p in self.points
            if p.role != "off" and not (-0.5 <= p.u <= width - 0.5 and -0.5 <= p.v <= height - 0.5)
        ]
        if outside:
            listed = "; ".join(
                f"{p.id} (x_px={p.u:g}, y_px={p.v:g}" + (f", line {p.line})" if p.line else ")") for p in outside[:20]
            )
            more = f" and {len(outside) - 20} more" if len(outside) > 20 else ""
            raise PointsError(
                f"{_where(self.source)}{len(outside)} point(s) lie outside the {int(width)} x {int(height)} px "
                f"photo (x_px from -0.5 to {width - 0.5:g}, y_px from -0.5 to {height - 0.5:g}): {listed}{more}; "
                "check that the points belong to this photo, in the same size and orientation "
                "(a rotated or resized photo moves the pixels), or set their role to off"
            )

    def check_distinct(self) -> None:
        """PointsError naming the file, the ids and lines when two control points share a
        pixel or a facade position (a copied line, a point marked twice): the transform
        would be undetermined. Exact repeats; the fit also refuses near repeats, relative
        to the spread of the points, without knowing the lines."""
        control = self.control
        for what, xy in (("pixel", self.uv("control")), ("facade", self.XY("control"))):
            if len(control) < 2:
                return
            _, first, inverse = np.unique(xy, axis=0, return_index=True, return_inverse=True)
            owner = first[inverse.ravel()]
            repeats = [(control[owner[k]], control[k]) for k in np.flatnonzero(owner != np.arange(len(control)))]
            if repeats:
                listed = "; ".join(f"{a.id} and {b.id}{_lines(a, b)}" for a, b in repeats[:5])
                more = f" and {len(repeats) - 5} more" if len(repeats) > 5 else ""
                raise PointsError(
                    f"{_where(self.source)}control points {listed}{more} have the same {what} "
                    "position; remove the duplicate line or fix its coordinates"
                )


def _where(source: str) -> str:
    return f"{source}: " if source else ""


def _lines(a: ControlPoint, b: ControlPoint) -> str:
    return f" (lines {a.line} and {b.line})" if a.line and b.line else ""


def require_control(points: tuple[ControlPoint, ...], source: str, after: str = "", minimum: int = MIN_CONTROL) -> None:
    """PointsError counting the roles when fewer than ``minimum`` control points are given."""
    count = {r: sum(p.role == r for p in points) for r in ROLES}
    if count["control"] < minimum:
        raise PointsError(
            f"{_where(source)}{after}{count['control']} control point(s) found ({count['check']} check, "
            f"{count['off']} off); at least {MIN_CONTROL} control points are needed (check points do not "
            "count); add control points or change roles"
        )
