"""Architectural elements drawn on a facade: polygons and lines with an id and a layer (the data model).

An element is a window, a door, a plaster patch, a stone, a downpipe or a railing drawn
on the rectified photo-plane, in **facade metres** (X right along the facade as seen
from outside, Y up; the facade's own local system, not georeferenced). Each has a
unique ``id`` (so it can be joined to restoration notes in a GIS), a ``layer``
(its class: "window", "stone" ...) and any other properties.

The files live in :mod:`rectify.formats` (converters in pairs, each a tested round trip):
GeoJSON (:mod:`rectify.formats.geojson`), ESRI Shapefile (:mod:`rectify.formats.shapefile`),
DXF import (:mod:`rectify.formats.dxf_elements`; the DXF writer is
:mod:`rectify.writers.dxf`), and :func:`rectify.formats.read_elements` by extension.

Geometry is normalised once, here: polygons are rings without the repeated closing
vertex, **counter-clockwise** (RFC 7946's rule for exterior rings), starting at the
vertex they were given with; so a clockwise ring is stored with the order of all but
its first vertex reversed. Self-intersection is not checked.
"""

from __future__ import annotations

import math
import types
import unicodedata
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rectify.errors import ElementsError
from rectify.geometry import signed_area
from rectify.ids import first_repeat

KINDS = ("polygon", "line")
#: Attributes of every element, so not the names of properties.
RESERVED_PROPERTIES = ("id", "layer")
# Characters that would break a line-based file (DXF) or a single-line label.
_BAD_CATEGORIES = {"Cc", "Cs", "Zl", "Zp"}


def _clean_name(value, what: str, trimmed: bool = True) -> str:
    """An id, layer (or, ``trimmed=False``, property name) as text: str or int accepted, no
    control characters or line breaks, no surrounding spaces."""
    if isinstance(value, bool) or not isinstance(value, (str, int, np.integer)):
        raise ElementsError(f"{what} must be text, got {type(value).__name__} {value!r}")
    text = str(value)
    if not text.strip() or (trimmed and text != text.strip()):
        raise ElementsError(f"{what} {text!r} must be non-empty text without surrounding spaces")
    if any(unicodedata.category(ch) in _BAD_CATEGORIES for ch in text):
        raise ElementsError(f"{what} {text!r} contains a control character or line break; remove it")
    return text


def _json_value(value, what: str):
    """A property value as plain JSON data (numpy scalars unwrapped, NaN -> None, tuples -> lists)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None  # JSON has no NaN
    if isinstance(value, (list, tuple)):
        return [_json_value(v, what) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _json_value(v, what) for k, v in value.items()}
    raise ElementsError(f"{what}: a {type(value).__name__} cannot be stored; use text, numbers, lists or objects")


def points_in_polygon(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """(K,) bool: which of ``points`` (K, 2) lie inside ``ring`` (M, 2), even-odd rule."""
    p = np.asarray(points, np.float64).reshape(-1, 2)
    a, b = ring, np.roll(ring, -1, axis=0)
    px, py = p[:, 0:1], p[:, 1:2]
    crosses = (a[:, 1] > py) != (b[:, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.count_nonzero(crosses & (px < xs), axis=1) % 2) == 1


@dataclass(frozen=True, eq=False)
class Element:
    """One facade element.

    id : str — unique within its collection; any characters but control characters and
        line breaks, no surrounding spaces.
    layer : str — its class ("window", "Stone/limestone" ...), as given; the DXF writer
        sanitises it for CAD and keeps the original in XDATA.
    kind : "polygon" | "line".
    coords : (N, 2) float64, facade metres, read-only. Polygons: N >= 3, no closing
        vertex, counter-clockwise, non-zero area. Lines: N >= 2.
    properties : read-only mapping of other JSON-compatible properties (not id/layer).
    """

    id: str
    layer: str
    kind: str
    coords: np.ndarray
    properties: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        eid = _clean_name(self.id, "element id")
        object.__setattr__(self, "id", eid)
        object.__setattr__(self, "layer", _clean_name(self.layer, f"element {eid}: layer"))
        if self.kind not in KINDS:
            raise ElementsError(f"element {eid}: kind {self.kind!r} is unknown; use 'polygon' or 'line'")
        try:
            xy = np.array(self.coords, dtype=np.float64)
        except (TypeError, ValueError):
            raise ElementsError(f"element {eid}: coordinates must be numbers (X, Y) in metres") from None
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ElementsError(f"element {eid}: coordinates must have shape (N, 2), got {xy.shape}")
        if not np.all(np.isfinite(xy)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(xy), axis=1))[0])
            raise ElementsError(f"element {eid}: vertex {bad} is not finite ({xy[bad, 0]}, {xy[bad, 1]})")
        if self.kind == "polygon":
            if len(xy) >= 2 and np.array_equal(xy[0], xy[-1]):
                xy = xy[:-1]
            if len(xy) < 3:
                raise ElementsError(f"element {eid}: a polygon needs at least 3 vertices, got {len(xy)}")
            area = signed_area(xy)
            scale = float(np.ptp(xy, axis=0).max()) ** 2
            if not abs(area) > 1e-12 * scale:
                raise ElementsError(f"element {eid}: the polygon has zero area (collinear or repeated vertices)")
            if area < 0:
                xy = np.vstack([xy[:1], xy[:0:-1]])  # counter-clockwise, same first vertex
        elif len(xy) < 2:
            raise ElementsError(f"element {eid}: a line needs at least 2 vertices, got {len(xy)}")
        xy.setflags(write=False)
        object.__setattr__(self, "coords", xy)
        props = {}
        for k, v in dict(self.properties or {}).items():
            key = _clean_name(k, f"element {eid}: property name", trimmed=False)
            if key in RESERVED_PROPERTIES:
                raise ElementsError(f"element {eid}: '{key}' is an attribute of the element, not a property")
            props[key] = _json_value(v, f"element {eid}: property {key!r}")
        object.__setattr__(self, "properties", types.MappingProxyType(props))

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, Element)
            and (self.id, self.layer, self.kind) == (other.id, other.layer, other.kind)
            and np.array_equal(self.coords, other.coords)
            and dict(self.properties) == dict(other.properties)
        )

    # mutable-looking contents (array, mapping): not hashable; typeshed types object.__hash__ as a
    # method, so it rejects None, the data model's own marker of an unhashable class
    __hash__ = None  # type: ignore[assignment]

    @property
    def closed_coords(self) -> np.ndarray:
        """(N+1, 2) ring with the first vertex repeated (polygons), else ``coords``."""
        return np.vstack([self.coords, self.coords[:1]]) if self.kind == "polygon" else self.coords

    def label_point(self) -> np.ndarray:
        """(2,) metres: where the id is written. Polygons: the centroid when it lies inside,
        else the middle of the widest inside span of the horizontal line through it (so
        an L- or U-shape is labelled inside). Lines: half way along."""
        xy = self.coords
        if self.kind == "line":
            cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
            half = cum[-1] / 2
            if not half > 0:
                return xy[0].copy()
            k = min(int(np.searchsorted(cum, half, side="right")) - 1, len(xy) - 2)
            t = (half - cum[k]) / (cum[k + 1] - cum[k])
            return xy[k] + t * (xy[k + 1] - xy[k])
        a = xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1]
        area = a.sum() / 2
        c = np.array(
            [((xy[:, 0] + np.roll(xy[:, 0], -1)) * a).sum(), ((xy[:, 1] + np.roll(xy[:, 1], -1)) * a).sum()]
        ) / (6 * area)
        if points_in_polygon(c, xy)[0]:
            return c
        for y in (c[1], 0.5 * (xy[:, 1].min() + xy[:, 1].max())):
            p, q = xy, np.roll(xy, -1, axis=0)
            hit = (p[:, 1] > y) != (q[:, 1] > y)
            xs = np.sort(p[hit, 0] + (y - p[hit, 1]) * (q[hit, 0] - p[hit, 0]) / (q[hit, 1] - p[hit, 1]))
            if len(xs) >= 2:
                spans = xs[1::2][: len(xs) // 2] - xs[0::2][: len(xs) // 2]
                k = int(np.argmax(spans))
                return np.array([0.5 * (xs[2 * k] + xs[2 * k + 1]), y])
        return xy.mean(axis=0)


@dataclass(frozen=True)
class Elements:
    """An ordered collection of elements with unique ids.

    items : tuple[Element, ...]; source : the file they came from (for messages);
    notes : what a reader noticed and did (e.g. ids it generated), for the user.
    """

    items: tuple[Element, ...] = ()
    source: str = ""
    notes: tuple[str, ...] = ()

    def __post_init__(self):
        items = tuple(self.items)
        if not all(isinstance(e, Element) for e in items):
            raise ElementsError("Elements holds Element objects only")
        repeat = first_repeat(e.id for e in items)
        if repeat is not None:
            first, again = repeat
            raise ElementsError(
                f"{_where(self.source)}element id {items[again].id!r} is used twice (elements "
                f"{first} and {again}); ids must be unique: renumber one of them"
            )
        object.__setattr__(self, "items", items)
        object.__setattr__(self, "notes", tuple(self.notes))

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self) -> Iterator[Element]:
        return iter(self.items)

    def __getitem__(self, key: int | str) -> Element:
        if isinstance(key, str):
            for e in self.items:
                if e.id == key:
                    return e
            raise KeyError(key)
        return self.items[key]

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(e.id for e in self.items)

    @property
    def layers(self) -> tuple[str, ...]:
        """Layer names in order of first appearance."""
        return tuple(dict.fromkeys(e.layer for e in self.items))

    def of_kind(self, kind: str) -> tuple[Element, ...]:
        return tuple(e for e in self.items if e.kind == kind)


def _where(source: str) -> str:
    return f"{source}: " if source else ""
