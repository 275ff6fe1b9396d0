"""Architectural elements drawn on a facade: polygons and lines with an id and a layer.

An element is a window, a door, a plaster patch, a stone, a downpipe or a railing drawn
on the rectified photo-plane, in **facade metres** (X right along the facade as seen
from outside, Y up; the facade's own local system, not georeferenced). Each has a
unique ``id`` (so it can be joined to restoration notes in a GIS), a ``layer``
(its class: "window", "stone" ...) and any other properties.

Files (converters come in pairs, each a tested round trip):

- **GeoJSON** (:func:`read_geojson` / :func:`write_geojson`): a FeatureCollection of
  ``Polygon`` and ``LineString`` features whose properties hold ``id``, ``layer`` and the
  rest. A ``MultiPolygon`` / ``MultiLineString`` with exactly one part (what QGIS often
  saves) is read as that part; one with several parts, a polygon with holes, or any
  other geometry type is refused with the feature named: give each part its own
  feature and id. ``id`` may also be the feature's own ``"id"`` member when the
  properties lack it. No ``crs`` member is written (RFC 7946 has none; the
  coordinates are local facade metres): QGIS takes such a file as WGS 84, so set the
  layer's CRS to the raster's, or use the shapefile, whose .prj carries the same local
  CRS as the GeoTIFF.
- **ESRI Shapefile** via pyshp (:func:`write_shapefile` / :func:`read_shapefile`): one
  geometry type per shapefile, so polygons go to ``<stem>_polygons.shp`` and lines to
  ``<stem>_lines.shp`` (a set is written only when there are such elements), each with
  .shx, .dbf, a .cpg saying UTF-8 and a .prj holding the local engineering CRS of the
  GeoTIFF (``LOCAL_CS``, metres). Attributes: ``id``, ``layer``, then every other
  property as text (dBase C fields, at most 254 bytes). Field names are dBase's: ASCII,
  at most 10 characters; longer or non-ASCII property names are shortened (a number is
  appended on a clash), so those names do not come back unchanged. Values other than
  text are written as JSON text and read back as text; trailing spaces and NUL
  characters are lost (dBase pads with them); an empty field reads as "no such
  property" (so None and "" are not kept apart).
- **DXF** (:func:`read_dxf_elements`): closed and open polylines per layer of a drawing
  made over rectify's DXF, see :func:`rectify.writers.dxf.read_dxf_elements`.

Geometry is normalised once, here: polygons are rings without the repeated closing
vertex, **counter-clockwise** (RFC 7946's rule for exterior rings), starting at the
vertex they were given with; so a clockwise ring is stored with the order of all but
its first vertex reversed. Self-intersection is not checked.
"""
from __future__ import annotations

import json
import math
import os
import re
import types
import unicodedata
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping

import numpy as np

from rectify.atomic import atomic_path, write_text_atomic
from rectify.errors import ElementsError, InputFileError, RectifyError  # ElementsError re-exported

KINDS = ("polygon", "line")
#: Largest GeoJSON accepted (bytes); a bigger file is refused unread (the app may run on a server).
MAX_FILE_BYTES = 200_000_000
#: Longest text a dBase character field holds (bytes).
DBF_MAX_BYTES = 254
_RESERVED_PROPS = ("id", "layer")
_SHAPEFILE_SET = (".shp", ".shx", ".dbf", ".cpg", ".prj")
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


def signed_area(ring: np.ndarray) -> float:
    """Shoelace area of a ring (M, 2) without the closing vertex: > 0 counter-clockwise (Y up)."""
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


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
                xy = np.vstack([xy[:1], xy[:0:-1]])   # counter-clockwise, same first vertex
        elif len(xy) < 2:
            raise ElementsError(f"element {eid}: a line needs at least 2 vertices, got {len(xy)}")
        xy.setflags(write=False)
        object.__setattr__(self, "coords", xy)
        props = {}
        for k, v in dict(self.properties or {}).items():
            key = _clean_name(k, f"element {eid}: property name", trimmed=False)
            if key in _RESERVED_PROPS:
                raise ElementsError(f"element {eid}: '{key}' is an attribute of the element, not a property")
            props[key] = _json_value(v, f"element {eid}: property {key!r}")
        object.__setattr__(self, "properties", types.MappingProxyType(props))

    def __eq__(self, other) -> bool:
        return (isinstance(other, Element) and (self.id, self.layer, self.kind) == (other.id, other.layer, other.kind)
                and np.array_equal(self.coords, other.coords) and dict(self.properties) == dict(other.properties))

    __hash__ = None  # mutable-looking contents (array, mapping): not hashable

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
        c = np.array([((xy[:, 0] + np.roll(xy[:, 0], -1)) * a).sum(),
                      ((xy[:, 1] + np.roll(xy[:, 1], -1)) * a).sum()]) / (6 * area)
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

    def to_feature(self) -> dict:
        """The element as a GeoJSON Feature dict (polygon ring closed)."""
        coords = self.closed_coords.tolist()
        geometry = ({"type": "Polygon", "coordinates": [coords]} if self.kind == "polygon"
                    else {"type": "LineString", "coordinates": coords})
        return {"type": "Feature", "geometry": geometry,
                "properties": {"id": self.id, "layer": self.layer, **self.properties}}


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
        seen: dict[str, int] = {}
        for k, e in enumerate(items):
            if e.id in seen:
                raise ElementsError(f"{_where(self.source)}element id {e.id!r} is used twice (elements "
                                    f"{seen[e.id]} and {k}); ids must be unique: renumber one of them")
            seen[e.id] = k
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


# ============================================================================ GeoJSON
def _positions(coords, where: str) -> np.ndarray:
    if not isinstance(coords, list) or not all(isinstance(p, list) for p in coords):
        raise ElementsError(f"{where}: coordinates must be a list of [X, Y] positions")
    out = np.empty((len(coords), 2))
    for k, p in enumerate(coords):
        if len(p) < 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p):
            raise ElementsError(f"{where}: position {k} is {p!r}, expected [X, Y] numbers in metres")
        out[k] = p[0], p[1]   # a Z value, if any, is dropped: elements lie in the facade plane
    return out


def _feature_geometry(geom, where: str) -> tuple[str, np.ndarray]:
    """(kind, coords) of a GeoJSON geometry object."""
    if not isinstance(geom, dict):
        raise ElementsError(f"{where}: has no geometry; draw it or remove the feature")
    gtype = geom.get("type")
    coords = geom.get("coordinates")
    if gtype in ("MultiPolygon", "MultiLineString"):
        if not isinstance(coords, list):
            raise ElementsError(f"{where}: {gtype} coordinates must be a list of parts")
        if len(coords) != 1:
            raise ElementsError(f"{where}: is a {gtype} of {len(coords)} parts; give each part its own "
                                "feature and id (QGIS: Vector > Geometry Tools > Multipart to Singleparts)")
        gtype, coords = gtype[5:], coords[0]
    if gtype == "Polygon":
        if not isinstance(coords, list) or not coords:
            raise ElementsError(f"{where}: a Polygon needs one ring of [X, Y] positions")
        if len(coords) > 1:
            raise ElementsError(f"{where}: the polygon has {len(coords) - 1} hole(s); holes are not "
                                "supported: draw the hole as an element of its own")
        return "polygon", _positions(coords[0], where)
    if gtype == "LineString":
        return "line", _positions(coords, where)
    raise ElementsError(f"{where}: geometry type {gtype!r} is not supported; elements are Polygon or "
                        "LineString (or a single-part MultiPolygon / MultiLineString)")


def elements_from_geojson(data, source: str = "") -> Elements:
    """Elements from parsed GeoJSON (a FeatureCollection or a single Feature)."""
    where0 = source or "GeoJSON"
    if isinstance(data, dict) and data.get("type") == "Feature":
        features = [data]
    elif isinstance(data, dict) and data.get("type") == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise InputFileError(f"{where0}: 'features' must be a list of Feature objects")
    else:
        kind = data.get("type") if isinstance(data, dict) else type(data).__name__
        raise InputFileError(f"{where0}: expected a GeoJSON FeatureCollection of facade elements, got {kind!r}")
    items, first = [], {}
    for i, feat in enumerate(features):
        where = f"{where0}: features[{i}]"
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise ElementsError(f"{where}: is not a GeoJSON Feature object")
        props = feat.get("properties") or {}
        if not isinstance(props, dict):
            raise ElementsError(f"{where}: 'properties' must be an object")
        props = dict(props)
        eid = props.pop("id", None)
        if eid is None:
            eid = feat.get("id")
        if eid is None or (isinstance(eid, str) and not eid.strip()):
            raise ElementsError(f"{where}: has no 'id' property; give every element a unique id")
        layer = props.pop("layer", None)
        if layer is None or (isinstance(layer, str) and not layer.strip()):
            raise ElementsError(f"{where} (id {eid!r}): has no 'layer' property; say which layer it belongs to")
        eid, layer = (v.strip() if isinstance(v, str) else v for v in (eid, layer))
        where = f"{where} (id {eid!r})"
        kind, xy = _feature_geometry(feat.get("geometry"), where)
        try:
            elem = Element(eid, layer, kind, xy, props)
        except ElementsError as exc:
            raise ElementsError(f"{where}: {exc}") from None
        if elem.id in first:
            raise ElementsError(f"{where0}: features[{first[elem.id]}] and features[{i}] both have id "
                                f"{elem.id!r}; ids must be unique: renumber one of them")
        first[elem.id] = i
        items.append(elem)
    return Elements(tuple(items), source=source)


def read_geojson(path) -> Elements:
    """Read facade elements from a GeoJSON file (see the module docstring for what is accepted).

    Raises InputFileError (missing, unreadable, too big, not JSON, not a FeatureCollection)
    and ElementsError (a feature without id or layer, duplicate ids, unsupported
    geometry, too few vertices, non-finite coordinates), naming the file and the index
    of the feature (``features[3]``, counted from 0).
    """
    path = os.fspath(path)
    try:
        size = os.path.getsize(path)
        if size > MAX_FILE_BYTES:
            raise InputFileError(f"{path}: {size / 1e6:.0f} MB is too big for an elements file "
                                 f"(limit {MAX_FILE_BYTES / 1e6:.0f} MB)")
        with open(path, encoding="utf-8-sig") as fh:
            data = json.load(fh)
    except FileNotFoundError:
        raise InputFileError(f"elements file {path}: no such file") from None
    except json.JSONDecodeError as exc:
        raise InputFileError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except (UnicodeDecodeError, RecursionError) as exc:
        raise InputFileError(f"{path}: cannot be read as GeoJSON text ({type(exc).__name__})") from None
    except OSError as exc:
        if isinstance(exc, RectifyError):
            raise
        raise InputFileError(f"elements file {path}: {exc.strerror or exc}") from None
    return elements_from_geojson(data, source=path)


def geojson_text(elements: Elements, name: str | None = None) -> str:
    """The elements as GeoJSON text (UTF-8 characters kept, exact float repr, final newline)."""
    doc: dict[str, Any] = {"type": "FeatureCollection"}
    if name:
        doc["name"] = name
    doc["features"] = [e.to_feature() for e in elements]
    return json.dumps(doc, ensure_ascii=False, allow_nan=False, indent=1) + "\n"


def write_geojson(elements: Elements, path, name: str | None = None) -> str:
    """Write elements as a GeoJSON FeatureCollection (facade metres, no CRS) atomically; return the path.

    ``name`` becomes the collection's ``name`` member (GDAL's layer name).
    """
    return write_text_atomic(path, geojson_text(elements, name))


# ============================================================================ Shapefile
def shapefile_paths(stem) -> dict[str, str]:
    """{"polygon": "<stem>_polygons.shp", "line": "<stem>_lines.shp"}."""
    stem = os.fspath(stem)
    if stem.lower().endswith(".shp"):
        stem = stem[:-4]
    return {"polygon": f"{stem}_polygons.shp", "line": f"{stem}_lines.shp"}


def dbf_field_names(keys) -> dict[str, str]:
    """Property name -> dBase field name (ASCII letters, digits, _; at most 10; unique
    ignoring case; ``id`` and ``layer`` reserved)."""
    taken = {"id", "layer"}
    out = {}
    for key in keys:
        name = unicodedata.normalize("NFKD", key).encode("ascii", "ignore").decode("ascii")
        name = re.sub(r"[^A-Za-z0-9_]", "_", name) or "f"
        if not name[0].isalpha():
            name = "f" + name
        name, base, n = name[:10], name, 1
        while name.lower() in taken:
            n += 1
            name = base[: 10 - len(str(n)) - 1] + "_" + str(n)
        taken.add(name.lower())
        out[key] = name
    return out


def _dbf_text(value) -> str:
    if value is None:
        return ""
    text = value if isinstance(value, str) else json.dumps(value, ensure_ascii=False, allow_nan=False)
    return text.rstrip(" \x00")   # dBase pads with these: they would not come back anyway


def write_shapefile(elements: Elements, stem, crs_name: str = "facade plane") -> list[str]:
    """Write elements as ESRI Shapefiles ``<stem>_polygons.shp`` / ``<stem>_lines.shp``.

    Each set: .shp, .shx, .dbf (fields ``id``, ``layer``, then the other properties as
    text), .cpg ("UTF-8") and .prj (the local engineering CRS ``crs_name``, metres, as
    in the GeoTIFF). Polygon rings are written clockwise and closed, as the format
    requires. Each file is written under a temporary name and renamed.
    A set of the other kind left by an earlier export to the same stem is removed, so
    that the stem reads back as what was written. Returns the paths written. Raises
    ElementsError for a value longer than 254 bytes (the dBase limit; the GeoJSON keeps it).
    """
    import contextlib

    import shapefile

    from rectify.writers.geotiff import local_crs_wkt

    paths = shapefile_paths(stem)
    folder = os.path.dirname(paths["polygon"]) or "."
    if not os.path.isdir(folder):
        from rectify.errors import OutputError
        raise OutputError(f"cannot write {paths['polygon']}: the folder {folder} does not exist; create it first")
    written = []
    for kind, shape_type in (("polygon", shapefile.POLYGON), ("line", shapefile.POLYLINE)):
        items = elements.of_kind(kind)
        if not items:
            # A set of this kind from an earlier export would be read back with the new one.
            for ext in _SHAPEFILE_SET:
                if os.path.exists(paths[kind][:-4] + ext):
                    os.remove(paths[kind][:-4] + ext)
            continue
        keys = list(dict.fromkeys(k for e in items for k in e.properties))
        names = dbf_field_names(keys)
        rows = [[e.id, e.layer] + [_dbf_text(e.properties.get(k)) for k in keys] for e in items]
        widths = []
        for j, label in enumerate(["id", "layer"] + keys):
            lengths = [len(r[j].encode("utf-8")) for r in rows]
            worst = int(np.argmax(lengths))
            if lengths[worst] > DBF_MAX_BYTES:
                raise ElementsError(f"element {items[worst].id}: {label} is {lengths[worst]} bytes long; a "
                                    f"shapefile holds at most {DBF_MAX_BYTES}: shorten it (the GeoJSON keeps it)")
            widths.append(max(1, max(lengths)))
        shp = paths[kind]
        base = shp[:-4]
        with contextlib.ExitStack() as stack:
            tmp = {ext: stack.enter_context(atomic_path(base + ext)) for ext in (".shp", ".shx", ".dbf")}
            fhs = {ext: stack.enter_context(open(p, "wb")) for ext, p in tmp.items()}
            w = shapefile.Writer(shp=fhs[".shp"], shx=fhs[".shx"], dbf=fhs[".dbf"], shapeType=shape_type,
                                 encoding="utf-8")
            for label, width in zip(["id", "layer"] + [names[k] for k in keys], widths):
                w.field(label, "C", size=width)
            for e, row in zip(items, rows):
                if kind == "polygon":
                    ring = e.closed_coords[::-1]   # shapefile outer rings are clockwise
                    w.poly([ring.tolist()])
                else:
                    w.line([e.coords.tolist()])
                w.record(*row)
            w.close()
            for fh in fhs.values():
                fh.close()
        written += [base + ext for ext in (".shp", ".shx", ".dbf")]
        written.append(write_text_atomic(base + ".cpg", "UTF-8"))
        written.append(write_text_atomic(base + ".prj", local_crs_wkt(crs_name)))
    return written


def _read_one_shapefile(path: str) -> list[tuple[int, Element]]:
    import shapefile

    encoding = "utf-8"
    cpg = path[:-4] + ".cpg"
    if os.path.exists(cpg):
        with open(cpg, encoding="ascii", errors="replace") as fh:
            encoding = fh.read().strip() or "utf-8"
    try:
        reader = shapefile.Reader(path, encoding=encoding, encodingErrors="replace")
    except LookupError:
        reader = shapefile.Reader(path, encoding="utf-8", encodingErrors="replace")
    except (shapefile.ShapefileException, OSError, ValueError) as exc:
        raise InputFileError(f"{path}: cannot be read as a shapefile ({exc})") from None
    out = []
    with reader:
        fields = [f[0] for f in reader.fields[1:]]
        lower = {f.lower(): f for f in fields}
        for need in _RESERVED_PROPS:
            if need not in lower:
                raise ElementsError(f"{path}: has no '{need}' attribute (fields: {', '.join(fields)}); "
                                    "add it in the GIS")
        for i, sr in enumerate(reader.iterShapeRecords()):
            where = f"{path}: record {i}"
            rec = sr.record.as_dict()
            eid = rec.pop(lower["id"])
            layer = rec.pop(lower["layer"])
            eid = str(eid).strip() if eid not in (None, "") else None
            layer = str(layer).strip() if layer not in (None, "") else None
            if not eid:
                raise ElementsError(f"{where}: has no id; give every element a unique id")
            if not layer:
                raise ElementsError(f"{where} (id {eid!r}): has no layer")
            shape = sr.shape
            st = shape.shapeType % 10   # 5/15/25 polygon, 3/13/23 polyline (Z, M ignored)
            if st not in (3, 5):
                raise ElementsError(f"{where} (id {eid!r}): shape type {shape.shapeTypeName} is not a "
                                    "polygon or polyline")
            if len(shape.parts) != 1:
                raise ElementsError(f"{where} (id {eid!r}): has {len(shape.parts)} parts (or holes); give each "
                                    "part its own record and id")
            props = {k: (v.isoformat() if hasattr(v, "isoformat") else v) for k, v in rec.items()
                     if v is not None and v != ""}
            try:
                out.append((i, Element(eid, layer, "polygon" if st == 5 else "line",
                                       np.asarray(shape.points, np.float64)[:, :2], props)))
            except ElementsError as exc:
                raise ElementsError(f"{where} (id {eid!r}): {exc}") from None
    return out


def read_shapefile(path) -> Elements:
    """Read elements from a shapefile, or from both sets ``<stem>_polygons.shp`` and
    ``<stem>_lines.shp`` when given the stem (or ``<stem>.shp`` that does not exist).

    Attributes ``id`` and ``layer`` are required (any case); the others become
    properties (text as stored; empty values are left out).
    """
    path = os.fspath(path)
    if path.lower().endswith(".shp") and os.path.exists(path):
        files = [path]
    else:
        files = [p for p in shapefile_paths(path).values() if os.path.exists(p)]
        if not files:
            raise InputFileError(f"shapefile {path}: no such file (nor {' or '.join(shapefile_paths(path).values())})")
    items, first = [], {}
    for f in files:
        for i, e in _read_one_shapefile(f):
            if e.id in first:
                raise ElementsError(f"{f}: record {i} has id {e.id!r}, already used by {first[e.id]}; "
                                    "ids must be unique")
            first[e.id] = f"{f} record {i}"
            items.append(e)
    return Elements(tuple(items), source=" + ".join(files))


# ============================================================================ any format
def read_dxf_elements(path, units: str | None = None) -> Elements:
    """Elements drawn in a DXF (see :func:`rectify.writers.dxf.read_dxf_elements`)."""
    from rectify.formats.dxf_elements import read_dxf_elements as _read

    return _read(path, units=units)


def read_elements(path, units: str | None = None) -> Elements:
    """Read elements by file type: .geojson / .json, .shp (or a shapefile stem), .dxf."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext in (".geojson", ".json"):
        return read_geojson(path)
    if ext == ".dxf":
        return read_dxf_elements(path, units=units)
    if ext == ".shp" or any(os.path.exists(p) for p in shapefile_paths(path).values()):
        return read_shapefile(path)
    raise InputFileError(f"elements file {path}: unknown type; give a .geojson, .shp or .dxf file")
