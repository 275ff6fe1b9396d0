"""The ``[building]`` table of a project file: footprint, height, walls, roof.

Conventions (docs/ARCHITECTURE.md, "Conventions"):

- Site / plan: (E, N) metres, Z up. The footprint lies at ``Z = base`` (default 0).
- Footprint corners are counter-clockwise seen from above, so walking from corner i to
  corner i + 1 the building is on the left and outside on the right.
- Facade (X, Y): metres, X to the right as seen from outside, Y up. For a wall on the
  footprint edge ``[i, i + 1]``, standing outside and looking at it, corner i is on the
  left: facade X runs from corner i (``X = x_offset``) to corner i + 1
  (``X = x_offset + edge length``), and ``Y = Z - base``. An edge written the other way
  (``[i + 1, i]``) would mirror the facade and is refused.

Schema (TOML)::

    [building]
    footprint = [[0, 0], [27, 0], [27, 11], [0, 11]]  # (E, N) m, counter-clockwise
    height = 12.0          # eaves height above base, metres (a wall may override it)
    base = 0.0             # Z of the footprint (the survey's H of the ground); default 0
    roof = "flat"          # "flat" (default) | "none"
    roof_facade = "roof"   # optional: a [[facade]] id with roof = true (nadir photo)

    [[building.wall]]
    facade = "south"       # a [[facade]] id; omitted: an untextured (grey) wall
    edge = [0, 1]          # footprint edge from corner i to corner i + 1
    x_offset = 0.0         # facade X of corner i (default 0)
    height = 9.0           # optional per-wall height, or:
    outline = [[0, 0], [27, 0], [27, 9], [13.5, 14], [0, 9]]   # gable, facade (X, Y) m
    placement = "footprint"  # "footprint" (default) | "surveyed"

``placement = "surveyed"``: the facade's control points were given in 3D (E, N, H), so
its :class:`~rectify.spatial.facade_plane.FacadePlane` is known and the wall is built in that
plane, where it was measured, with facade X, Y taken from the plane (``x_offset`` then
has no meaning and is refused). When *every* footprint edge has a surveyed wall, the
``footprint`` may be left out: its corners are then the intersections of neighbouring
walls' planes at ``Z = base`` (see :func:`fit_footprint`), and
``base`` should be the survey height of the ground.

This module validates strictly (unknown keys, wrong types, dangling facade ids, edges
out of range, a clockwise or self-intersecting footprint, non-positive heights) with a
:class:`~rectify.errors.SettingsError` naming the file, the table and the key. It also
holds the small polygon helpers (area, simplicity, ear clipping) the assembly uses.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from rectify.bounds import MAX_FACADE_M, MAX_SITE_M, check_bounded
from rectify.errors import SettingsError
from rectify.geometry import signed_area

#: Lengths below this (metres) count as zero: a zero-length edge, an outline point
#: outside its wall by less than this is accepted.
LENGTH_TOL = 0.01

_BUILDING_KEYS = {"footprint", "height", "base", "roof", "roof_facade", "wall"}
_WALL_KEYS = {"facade", "edge", "x_offset", "height", "outline", "placement"}
#: Neighbouring surveyed walls closer to parallel than this cannot define a corner.
MIN_CORNER_ANGLE_DEG = 5.0
ROOF_KINDS = ("flat", "none")
PLACEMENTS = ("footprint", "surveyed")


# ---------------------------------------------------------------- polygon helpers
def _segments_cross(a, b, c, d, eps: float) -> bool:
    """True if closed segments ab and cd intersect (touching included)."""

    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    def on_seg(p, q, r):  # r collinear with pq: is it within the box of pq?
        return (
            min(p[0], q[0]) - eps <= r[0] <= max(p[0], q[0]) + eps
            and min(p[1], q[1]) - eps <= r[1] <= max(p[1], q[1]) + eps
        )

    scale = max(1.0, float(np.abs(np.array([a, b, c, d])).max()))
    tol = eps * scale
    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if ((o1 > tol and o2 < -tol) or (o1 < -tol and o2 > tol)) and (
        (o3 > tol and o4 < -tol) or (o3 < -tol and o4 > tol)
    ):
        return True
    return (
        (abs(o1) <= tol and on_seg(a, b, c))
        or (abs(o2) <= tol and on_seg(a, b, d))
        or (abs(o3) <= tol and on_seg(c, d, a))
        or (abs(o4) <= tol and on_seg(c, d, b))
    )


def self_intersection(poly) -> tuple[int, int] | None:
    """First pair of non-adjacent edges (i, j) of a closed polygon (N, 2) that touch or
    cross, or None if the polygon is simple. Edge k runs from point k to point k + 1."""
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    n = len(p)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbours share a corner
            if _segments_cross(p[i], p[(i + 1) % n], p[j], p[(j + 1) % n], 1e-12):
                return i, j
    return None


def triangulate(poly) -> np.ndarray:
    """Ear-clipping triangulation of a simple polygon (N, 2), either orientation.

    Returns (N - 2, 3) int indices into ``poly``, every triangle counter-clockwise in the
    polygon's plane (so, for a CCW polygon, with the polygon's own orientation). Concave
    polygons are fine; collinear points are kept (they give zero-area ears only when
    nothing else is left, and those are dropped). O(N^3) worst case: footprints and
    gable outlines have tens of corners.
    """
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    idx = list(range(len(p)))
    if signed_area(p) < 0:
        idx.reverse()
    scale = max(1.0, float(np.abs(p).max()))
    eps = 1e-12 * scale * scale

    def cross(o, a, b):
        return (p[a, 0] - p[o, 0]) * (p[b, 1] - p[o, 1]) - (p[a, 1] - p[o, 1]) * (p[b, 0] - p[o, 0])

    tris: list[tuple[int, int, int]] = []
    guard = 0
    while len(idx) > 3 and guard < 10 * len(p) ** 2:
        guard += 1
        n = len(idx)
        for k in range(n):
            a, b, c = idx[k - 1], idx[k], idx[(k + 1) % n]
            if cross(a, b, c) <= eps:
                continue  # reflex or flat corner: not an ear
            inside = False
            for m in idx:
                if m in (a, b, c):
                    continue
                # a point inside or on the triangle blocks the ear (on: keeps it valid
                # for polygons with touching collinear runs)
                if cross(a, b, m) >= -eps and cross(b, c, m) >= -eps and cross(c, a, m) >= -eps:
                    if not np.array_equal(p[m], p[a]) and not np.array_equal(p[m], p[c]):
                        inside = True
                        break
            if inside:
                continue
            tris.append((a, b, c))
            del idx[k]
            break
        else:
            # only flat corners left (collinear remainder): drop a flat one
            for k in range(n):
                if abs(cross(idx[k - 1], idx[k], idx[(k + 1) % n])) <= eps:
                    del idx[k]
                    break
            else:
                raise SettingsError("polygon cannot be triangulated: it is not simple")
    if len(idx) == 3 and cross(*idx) > eps:
        tris.append((idx[0], idx[1], idx[2]))
    return np.array(tris, dtype=np.int64).reshape(-1, 3)


# ---------------------------------------------------------------- validation helpers
def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class _Where:
    """Builds messages '<file>: [building] key 'x': ...' naming the place of the error."""

    def __init__(self, source: str, table: str):
        self.source, self.table = source, table

    def label(self, key: str | None) -> str:
        pre = f"{self.source}: " if self.source else ""
        return f"{pre}{self.table}{f' key {key!r}' if key else ''}"

    def __call__(self, key: str | None, msg: str) -> SettingsError:
        return SettingsError(f"{self.label(key)}: {msg}")


def _number(where, key, v, *, positive=False, limit: float = MAX_FACADE_M) -> float:
    """A length in metres within ``limit`` (rectify.bounds: MAX_SITE_M for site coordinates,
    MAX_FACADE_M for lengths in a facade's own system)."""
    if not _is_number(v):
        raise where(key, f"must be a number (metres), got {_short(v)}")
    return check_bounded(v, limit, where.label(key), SettingsError, unit="m", positive=positive)


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _points(where, key, v, min_n: int, limit: float = MAX_FACADE_M) -> tuple[tuple[float, float], ...]:
    """[x, y] pairs in metres, each coordinate within ``limit`` (as :func:`_number`)."""
    if not isinstance(v, (list, tuple)) or len(v) < min_n:
        raise where(key, f"must be a list of at least {min_n} [x, y] pairs, got {_short(v)}")
    out: list[tuple[float, float]] = []
    for k, pt in enumerate(v):
        if not isinstance(pt, (list, tuple)) or len(pt) != 2 or not all(_is_number(c) for c in pt):
            raise where(key, f"point #{k} is {_short(pt)}; each point must be [x, y], two finite numbers in metres")
        x, y = (check_bounded(c, limit, f"{where.label(key)}: point #{k}", SettingsError, unit="m") for c in pt)
        out.append((x, y))
    return tuple(out)


def _check_polygon(where, key, pts, what: str) -> None:
    p = np.asarray(pts)
    n = len(p)
    for k in range(n):
        if math.dist(p[k], p[(k + 1) % n]) < 1e-9:
            raise where(key, f"{what} points #{k} and #{(k + 1) % n} coincide; remove the duplicate")
    hit = self_intersection(p)
    if hit is not None:
        i, j = hit
        raise where(
            key,
            f"{what} is self-intersecting: edge {i}-{(i + 1) % n} touches or crosses edge "
            f"{j}-{(j + 1) % n}; list the corners in order around the polygon",
        )
    if abs(signed_area(p)) < 1e-9:
        raise where(key, f"{what} has zero area")


# ---------------------------------------------------------------- the dataclasses
@dataclass(frozen=True)
class Wall:
    """One ``[[building.wall]]`` entry.

    facade : str or None — the [[facade]] id that textures it (None: grey wall).
    edge : (i, j) — footprint edge, j == (i + 1) % n_corners.
    x_offset : float — facade X of corner i, metres (footprint placement only).
    height : float or None — per-wall height above base, metres (None: the building's).
    outline : ((X, Y), ...) or None — wall polygon in facade metres, counter-clockwise as
        seen from outside (normalised on load), replaces the rectangle edge x height.
    placement : "footprint" | "surveyed".
    index : int — position in the table (for messages).
    """

    facade: str | None
    edge: tuple[int, int]
    x_offset: float = 0.0
    height: float | None = None
    outline: tuple[tuple[float, float], ...] | None = None
    placement: str = "footprint"
    index: int = 0

    @property
    def name(self) -> str:
        """The facade id, or ``edge i-j`` for a grey wall."""
        return self.facade if self.facade is not None else f"edge {self.edge[0]}-{self.edge[1]}"


@dataclass(frozen=True)
class Building:
    """The validated ``[building]`` table.

    footprint : ((E, N), ...) or None — counter-clockwise corners, metres; None when it
        is to be fitted from the surveyed walls' planes.
    n_corners : int — number of footprint corners (= number of edges).
    height : float — eaves height above base, metres.
    base : float — Z of the footprint, metres.
    roof : "flat" | "none"; roof_facade : str or None.
    walls : tuple of :class:`Wall`, at most one per edge, ordered by edge.
    source : str — the file, for messages.
    """

    footprint: tuple[tuple[float, float], ...] | None
    n_corners: int
    height: float
    walls: tuple[Wall, ...]
    base: float = 0.0
    roof: str = "flat"
    roof_facade: str | None = None
    source: str = ""

    # ---- queries --------------------------------------------------------------------
    def wall_on_edge(self, i: int) -> Wall | None:
        """The wall on footprint edge (i, i + 1), or None."""
        for w in self.walls:
            if w.edge[0] == i:
                return w
        return None

    @property
    def facade_ids(self) -> tuple[str, ...]:
        """Every facade the model uses (walls, then the roof)."""
        ids = [w.facade for w in self.walls if w.facade is not None]
        return tuple(ids + ([self.roof_facade] if self.roof_facade else []))

    @property
    def surveyed(self) -> bool:
        """True if any wall is placed by its surveyed plane."""
        return any(w.placement == "surveyed" for w in self.walls)

    # ---- loading --------------------------------------------------------------------
    @classmethod
    def from_table(
        cls, table: dict, facade_ids: Iterable[str], source: str = "", *, roof_ids: Iterable[str] | None = None
    ) -> Building:
        """Validate a parsed ``[building]`` table (a dict from ``tomllib``).

        table : the ``[building]`` table; facade_ids : every ``[[facade]]`` id of the
        project; source : the project file, named in messages; roof_ids : the ids of
        facades with ``roof = true`` (when given, ``roof_facade`` must be one of them and
        walls must not use them).
        Raises SettingsError naming the file, the table and the key.
        """
        where = _Where(source, "[building]")
        if not isinstance(table, dict):
            raise where(None, f"must be a table, got {type(table).__name__}")
        ids = set(facade_ids)
        roofs = None if roof_ids is None else set(roof_ids)
        unknown = sorted(set(table) - _BUILDING_KEYS)
        if unknown:
            raise where(unknown[0], f"unknown key; allowed keys are {sorted(_BUILDING_KEYS)}")

        if "height" not in table:
            raise where("height", "is missing; give the eaves height above base in metres, e.g. height = 12.0")
        height = _number(where, "height", table["height"], positive=True)
        base = _number(where, "base", table.get("base", 0.0), limit=MAX_SITE_M)
        roof = table.get("roof", "flat")
        if roof not in ROOF_KINDS:
            raise where("roof", f"must be one of {list(ROOF_KINDS)}, got {roof!r}")
        roof_facade = table.get("roof_facade")
        if roof_facade is not None:
            _check_facade_ref(where, "roof_facade", roof_facade, ids)
            if roofs is not None and roof_facade not in roofs:
                raise where(
                    "roof_facade",
                    f"facade '{roof_facade}' is not marked roof = true in its [[facade]] "
                    "table; a roof is textured from a nadir photo",
                )
            if roof != "flat":
                raise where("roof_facade", f'a textured roof needs roof = "flat", got roof = {roof!r}')

        footprint = None
        if "footprint" in table:
            footprint = _points(where, "footprint", table["footprint"], 3, limit=MAX_SITE_M)
            _check_polygon(where, "footprint", footprint, "footprint")
            if signed_area(footprint) < 0:
                raise where(
                    "footprint",
                    "corners are clockwise seen from above; list them counter-clockwise "
                    "(reverse the order), so that each wall's outside is on the right of "
                    "its edge",
                )

        raw_walls = table.get("wall", [])
        if isinstance(raw_walls, dict):
            raw_walls = [raw_walls]
        if not isinstance(raw_walls, list) or not all(isinstance(w, dict) for w in raw_walls):
            raise where("wall", "must be an array of tables, written [[building.wall]]")

        n = len(footprint) if footprint is not None else len(raw_walls)
        walls = [_wall(source, k, w, n, footprint, ids, roofs, roof_facade) for k, w in enumerate(raw_walls)]
        seen: dict[int, Wall] = {}
        used: dict[str, Wall] = {}
        for w in walls:
            wh = _Where(source, _wall_label(w.index, w.facade))
            if w.edge[0] in seen:
                raise wh(
                    "edge",
                    f"edge {list(w.edge)} already has wall #{seen[w.edge[0]].index + 1}; one wall "
                    "per edge (mosaic the facades of one wall first)",
                )
            seen[w.edge[0]] = w
            if w.facade is not None:
                if w.facade in used:
                    raise wh(
                        "facade",
                        f"facade '{w.facade}' is already on wall #{used[w.facade].index + 1}; "
                        "a facade textures one wall",
                    )
                used[w.facade] = w
        if footprint is None:
            missing = [k for k in range(n) if k not in seen or seen[k].placement != "surveyed"]
            if not walls or missing:
                edges = ", ".join(f"[{k}, {(k + 1) % max(n, 1)}]" for k in missing) or "all"
                raise where(
                    "footprint",
                    "is missing; it may be left out only when every edge has a wall with "
                    f'placement = "surveyed" (edges without one: {edges}); give the '
                    "footprint corners (E, N) in metres",
                )
        walls.sort(key=lambda w: w.edge[0])
        return cls(
            footprint=footprint,
            n_corners=n,
            height=height,
            walls=tuple(walls),
            base=base,
            roof=roof,
            roof_facade=roof_facade,
            source=source,
        )


def _wall_label(k: int, facade) -> str:
    label = f"[[building.wall]] #{k + 1}"
    return label + (f" (facade '{facade}')" if isinstance(facade, str) else "")


def _check_facade_ref(where, key: str, value, ids) -> None:
    """A key that names a [[facade]]: a string among the project's facade ids."""
    if not isinstance(value, str):
        raise where(key, f"must be a [[facade]] id (a string), got {value!r}")
    if value not in ids:
        raise where(key, f"'{value}' is not a [[facade]] id; known ids: {sorted(ids)}")


def _wall(source, k, w, n, footprint, ids, roofs, roof_facade) -> Wall:
    where = _Where(source, _wall_label(k, w.get("facade")))
    unknown = sorted(set(w) - _WALL_KEYS)
    if unknown:
        raise where(unknown[0], f"unknown key; allowed keys are {sorted(_WALL_KEYS)}")
    facade = w.get("facade")
    if facade is not None:
        _check_facade_ref(where, "facade", facade, ids)
        if (roofs is not None and facade in roofs) or facade == roof_facade:
            raise where("facade", f"'{facade}' is a roof facade (roof = true); it cannot texture a wall")
    if "edge" not in w:
        raise where("edge", "is missing; give the footprint edge [i, i + 1] the wall stands on")
    edge = w["edge"]
    if (
        not isinstance(edge, (list, tuple))
        or len(edge) != 2
        or not all(isinstance(c, int) and not isinstance(c, bool) for c in edge)
    ):
        raise where("edge", f"must be two corner indices [i, j] (integers), got {edge!r}")
    i, j = edge
    if not (0 <= i < n and 0 <= j < n):
        what = f"the footprint has {n} corners" if footprint is not None else f"there are {n} walls"
        raise where("edge", f"{list(edge)} is out of range: {what}, numbered 0 to {n - 1}")
    if j != (i + 1) % n:
        if i == (j + 1) % n:
            raise where(
                "edge",
                f"{list(edge)} runs clockwise; facade X runs to the right as seen from outside, "
                f"which is from corner {j} to corner {i} of a counter-clockwise footprint: "
                f"write edge = [{j}, {i}]",
            )
        raise where(
            "edge",
            f"{list(edge)} is not a footprint edge; an edge joins neighbouring corners "
            f"[i, i + 1] (the last one is [{n - 1}, 0])",
        )
    placement = w.get("placement", "footprint")
    if placement not in PLACEMENTS:
        raise where("placement", f"must be one of {list(PLACEMENTS)}, got {placement!r}")
    if placement == "surveyed":
        if facade is None:
            raise where("placement", "a surveyed wall needs a facade whose control points are in 3D (E, N, H)")
        if "x_offset" in w:
            raise where(
                "x_offset",
                'has no meaning with placement = "surveyed" (facade X comes from the surveyed plane); remove it',
            )
    x_offset = _number(where, "x_offset", w.get("x_offset", 0.0))
    height = None
    if "height" in w:
        height = _number(where, "height", w["height"], positive=True)
    outline = None
    if "outline" in w:
        if height is not None:
            raise where("outline", "give either a per-wall height or an outline, not both")
        outline = _points(where, "outline", w["outline"], 3)
        _check_polygon(where, "outline", outline, "outline")
        if signed_area(outline) < 0:
            outline = outline[::-1]
        ys = [p[1] for p in outline]
        if max(ys) <= LENGTH_TOL:
            raise where("outline", "lies at or below Y = 0; Y is metres up from the footprint")
        if footprint is not None and placement == "footprint":
            length = math.dist(footprint[i], footprint[j])
            xs = [p[0] for p in outline]
            lo, hi = x_offset, x_offset + length
            if min(xs) < lo - LENGTH_TOL or max(xs) > hi + LENGTH_TOL or min(ys) < -LENGTH_TOL:
                raise where(
                    "outline",
                    f"spans X {min(xs):g} to {max(xs):g}, Y from {min(ys):g} m, but the wall "
                    f"runs from X = {lo:g} to {hi:g} (x_offset + edge length {length:.3f} m) "
                    "and starts at Y = 0; give the outline in facade metres",
                )
    return Wall(
        facade=facade, edge=(i, j), x_offset=x_offset, height=height, outline=outline, placement=placement, index=k
    )


# ---------------------------------------------------------------- surveyed walls
def plane_level_line(plane, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Where a (non-horizontal) plane meets Z = z: (point (3,), unit direction (3,)).

    The direction is normal x up. The point is the one above/below the plane's origin
    along the plan projection h of the normal: p = (o_E, o_N, z) + s h with
    n . (p - o) = 0, i.e. s = -n_Z (z - o_Z) / |n_EN|.
    """
    n = np.asarray(plane.normal, float)
    o = np.asarray(plane.origin, float)
    nh = math.hypot(n[0], n[1])
    d = np.cross(n, [0.0, 0.0, 1.0])
    d /= np.linalg.norm(d)
    h = np.array([n[0], n[1], 0.0]) / nh
    p = np.array([o[0], o[1], z]) - (n[2] * (z - o[2]) / nh) * h
    return p, d


def point_on_plane(plane, EN, z: float) -> np.ndarray:
    """The point of the plane at height z nearest (in plan) to EN: (3,)."""
    p, d = plane_level_line(plane, z)
    q = np.array([EN[0], EN[1], z])
    return p + float((q - p) @ d) * d


def check_wall_plane(plane, name: str) -> None:
    """SettingsError unless the plane is steeper than 45 deg (a wall, not a roof)."""
    if plane.inclination_deg < 45.0:
        raise SettingsError(
            f"facade '{name}': its surveyed plane is inclined {plane.inclination_deg:.0f} deg from "
            'horizontal, so it cannot be a wall with placement = "surveyed"; is it a roof?'
        )


def fit_footprint(building: Building, planes: Mapping[str, object]) -> np.ndarray:
    """Footprint corners (n, 2) from the surveyed walls' planes.

    Corner k is where the planes of the walls on edges (k - 1, k) and (k, k + 1) meet at
    Z = base (for vertical walls: where their plan lines cross). Raises SettingsError for
    nearly parallel neighbours or a polygon that is not counter-clockwise and simple.
    """
    n = building.n_corners
    src = f"{building.source}: " if building.source else ""
    lines = []
    for k in range(n):
        wall = building.wall_on_edge(k)
        plane = planes.get(wall.facade) if wall is not None and wall.facade is not None else None
        if wall is None or wall.facade is None or plane is None:
            raise SettingsError(
                f"{src}[building] key 'footprint': is missing, and the wall on edge "
                f"[{k}, {(k + 1) % n}] has no surveyed plane to fit it from"
            )
        check_wall_plane(plane, wall.facade)
        lines.append((plane_level_line(plane, building.base), wall.facade))
    corners = []
    for k in range(n):
        (p1, d1), a = lines[k - 1]
        (p2, d2), b = lines[k]
        cross = d1[0] * d2[1] - d1[1] * d2[0]
        if abs(cross) < math.sin(math.radians(MIN_CORNER_ANGLE_DEG)):
            raise SettingsError(
                f"{src}facades '{a}' and '{b}' are nearly parallel "
                f"({math.degrees(math.asin(min(1.0, abs(cross)))):.1f} deg), so corner {k} of the "
                "footprint cannot be fitted from their planes; give the footprint"
            )
        r = p2[:2] - p1[:2]
        t = (r[0] * d2[1] - r[1] * d2[0]) / cross
        corners.append(p1[:2] + t * d1[:2])
    fp = np.array(corners)
    if signed_area(fp) <= 0 or self_intersection(fp) is not None:
        raise SettingsError(
            f"{src}the surveyed walls' planes do not close into a counter-clockwise "
            "footprint; check that the walls' edges follow each other counter-clockwise from above "
            "and that each facade was photographed from outside"
        )
    return fp
