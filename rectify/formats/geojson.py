"""Facade elements as GeoJSON (:func:`read_geojson` / :func:`write_geojson`, a tested round trip).

A FeatureCollection of ``Polygon`` and ``LineString`` features in facade metres whose
properties hold ``id``, ``layer`` and the rest (:class:`rectify.elements.Element`). A
``MultiPolygon`` / ``MultiLineString`` with exactly one part (what QGIS often saves) is
read as that part; one with several parts, a polygon with holes, or any other geometry
type is refused with the feature named: give each part its own feature and id. ``id`` may
also be the feature's own ``"id"`` member when the properties lack it. A Z value is
dropped (elements lie in the facade plane). No ``crs`` member is written (RFC 7946 has
none; the coordinates are local facade metres): QGIS takes such a file as WGS 84, so set
the layer's CRS to the raster's, or use the shapefile (:mod:`rectify.formats.shapefile`),
whose .prj carries the same local CRS as the GeoTIFF.

The parts of a stepped facade (:func:`read_planes_geojson`, ``--planes``) are Polygon
features of the same kind with an ``id`` and ``depth_m`` each, written back by
:func:`write_planes_geojson` (a tested round trip).
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np

from rectify.atomic import write_text_atomic
from rectify.bounds import MAX_FACADE_M, NumberOutOfBounds, bound_text, json_int
from rectify.elements import Element, Elements
from rectify.errors import ElementsError, InputFileError
from rectify.formats.text import read_text
from rectify.geometry import self_intersection, signed_area
from rectify.ids import first_repeat
from rectify.surface.stepped import SteppedPart

#: Largest GeoJSON accepted (bytes), above the text cap of the other inputs: a facade
#: drawing holds thousands of stones and GeoJSON spells every coordinate out.
MAX_GEOJSON_BYTES = 200_000_000


def _positions(coords, where: str) -> np.ndarray:
    if not isinstance(coords, list) or not all(isinstance(p, list) for p in coords):
        raise ElementsError(f"{where}: coordinates must be a list of [X, Y] positions")
    out = np.empty((len(coords), 2))
    for k, p in enumerate(coords):
        if len(p) < 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p):
            raise ElementsError(f"{where}: position {k} is {p!r}, expected [X, Y] numbers in metres")
        try:
            out[k] = p[0], p[1]  # a Z value, if any, is dropped: elements lie in the facade plane
        except OverflowError:  # an integer beyond float range
            out[k] = math.inf, math.inf
    bad = np.flatnonzero(~(np.abs(out) <= MAX_FACADE_M).all(axis=1))
    if bad.size:
        k = int(bad[0])
        raise ElementsError(
            f"{where}: position {k} is {_short_position(coords[k])}, beyond the bound of "
            f"±{bound_text(MAX_FACADE_M, 'm')} for facade coordinates (or not finite); "
            "fix the file (a wrong unit?)"
        )
    return out


def _short_position(p) -> str:
    def one(v) -> str:
        try:
            return f"{float(v):.6g}"
        except OverflowError:  # an integer beyond float range
            return "an integer beyond 1e308"

    return f"[{', '.join(one(v) for v in p[:2])}]"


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
            raise ElementsError(
                f"{where}: is a {gtype} of {len(coords)} parts; give each part its own "
                "feature and id (QGIS: Vector > Geometry Tools > Multipart to Singleparts)"
            )
        gtype, coords = gtype[5:], coords[0]
    if gtype == "Polygon":
        if not isinstance(coords, list) or not coords:
            raise ElementsError(f"{where}: a Polygon needs one ring of [X, Y] positions")
        if len(coords) > 1:
            raise ElementsError(
                f"{where}: the polygon has {len(coords) - 1} hole(s); holes are not "
                "supported: draw the hole as an element of its own"
            )
        return "polygon", _positions(coords[0], where)
    if gtype == "LineString":
        return "line", _positions(coords, where)
    raise ElementsError(
        f"{where}: geometry type {gtype!r} is not supported; elements are Polygon or "
        "LineString (or a single-part MultiPolygon / MultiLineString)"
    )


def _features(data, where0: str) -> list:
    """The Feature objects of a FeatureCollection or of a single Feature."""
    if isinstance(data, dict) and data.get("type") == "Feature":
        return [data]
    if isinstance(data, dict) and data.get("type") == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise InputFileError(f"{where0}: 'features' must be a list of Feature objects")
        return features
    kind = data.get("type") if isinstance(data, dict) else type(data).__name__
    raise InputFileError(f"{where0}: expected a GeoJSON FeatureCollection of facade elements, got {kind!r}")


def _element(feat, where: str) -> Element:
    """The Element of one Feature object; ElementsError naming ``where`` and the id."""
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
        return Element(eid, layer, kind, xy, props)
    except ElementsError as exc:
        raise ElementsError(f"{where}: {exc}") from None


def elements_from_geojson(data, source: str = "") -> Elements:
    """Elements from parsed GeoJSON (a FeatureCollection or a single Feature)."""
    where0 = source or "GeoJSON"
    items = [_element(feat, f"{where0}: features[{i}]") for i, feat in enumerate(_features(data, where0))]
    repeat = first_repeat(e.id for e in items)
    if repeat is not None:
        raise ElementsError(
            f"{where0}: features[{repeat[0]}] and features[{repeat[1]}] both have id "
            f"{items[repeat[1]].id!r}; ids must be unique: renumber one of them"
        )
    return Elements(tuple(items), source=source)


def _load_geojson(path: str, what: str):
    """The parsed JSON of GeoJSON file ``path`` (capped; integers bounded); InputFileError naming
    the file for what cannot be read as JSON."""
    text = read_text(path, what, max_bytes=MAX_GEOJSON_BYTES)
    try:
        return json.loads(text, parse_int=json_int)
    except NumberOutOfBounds as exc:
        raise InputFileError(f"{path}: the GeoJSON holds {exc}; no coordinate needs that, fix the file") from None
    except json.JSONDecodeError as exc:
        raise InputFileError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except RecursionError:
        raise InputFileError(f"{path}: cannot be read as GeoJSON text (RecursionError)") from None


def read_geojson(path) -> Elements:
    """Read facade elements from a GeoJSON file (see the module docstring for what is accepted).

    Raises InputFileError (missing, unreadable, too big, not UTF-8 JSON, not a
    FeatureCollection) and ElementsError (a feature without id or layer, duplicate ids,
    unsupported geometry, too few vertices, non-finite coordinates), naming the file and
    the index of the feature (``features[3]``, counted from 0).
    """
    path = os.fspath(path)
    return elements_from_geojson(_load_geojson(path, "GeoJSON elements"), source=path)


def element_feature(element: Element) -> dict:
    """The element as a GeoJSON Feature dict (polygon ring closed)."""
    coords = element.closed_coords.tolist()
    geometry = (
        {"type": "Polygon", "coordinates": [coords]}
        if element.kind == "polygon"
        else {"type": "LineString", "coordinates": coords}
    )
    return {
        "type": "Feature",
        "geometry": geometry,
        "properties": {"id": element.id, "layer": element.layer, **element.properties},
    }


def geojson_text(elements: Elements, name: str | None = None) -> str:
    """The elements as GeoJSON text (UTF-8 characters kept, exact float repr, final newline)."""
    doc: dict[str, Any] = {"type": "FeatureCollection"}
    if name:
        doc["name"] = name
    doc["features"] = [element_feature(e) for e in elements]
    return json.dumps(doc, ensure_ascii=False, allow_nan=False, indent=1) + "\n"


def write_geojson(elements: Elements, path, name: str | None = None) -> str:
    """Write elements as a GeoJSON FeatureCollection (facade metres, no CRS) atomically; return the path.

    ``name`` becomes the collection's ``name`` member (GDAL's layer name).
    """
    return write_text_atomic(path, geojson_text(elements, name))


# ---------------------------------------------------------------------------- stepped planes
#: Largest |depth_m| of a stepped part, metres: a balcony or a bay, not another building.
MAX_PART_DEPTH_M = 50.0


def _part(feat, where: str) -> SteppedPart:
    """The SteppedPart of one Feature object (Polygon with an id and ``depth_m``)."""
    if not isinstance(feat, dict) or feat.get("type") != "Feature":
        raise ElementsError(f"{where}: is not a GeoJSON Feature object")
    props = feat.get("properties") or {}
    if not isinstance(props, dict):
        raise ElementsError(f"{where}: 'properties' must be an object")
    pid = props.get("id", feat.get("id"))
    if pid is None or (isinstance(pid, str) and not pid.strip()) or isinstance(pid, (bool, dict, list)):
        raise ElementsError(f"{where}: has no 'id' property; give every part a unique id")
    pid = str(pid).strip()
    where = f"{where} (id {pid!r})"
    depth = props.get("depth_m")
    if depth is None:
        raise ElementsError(
            f"{where}: has no 'depth_m' property; give its distance in front of the wall in metres "
            "(positive towards the camera, negative for a recess)"
        )
    if isinstance(depth, bool) or not isinstance(depth, (int, float)) or not abs(depth) <= MAX_PART_DEPTH_M:
        raise ElementsError(
            f"{where}: depth_m {depth!r} must be a number of metres within ±{bound_text(MAX_PART_DEPTH_M, 'm')}"
        )
    kind, xy = _feature_geometry(feat.get("geometry"), where)
    if kind != "polygon":
        raise ElementsError(f"{where}: a stepped part is a Polygon, got a line")
    if len(xy) > 1 and np.array_equal(xy[0], xy[-1]):
        xy = xy[:-1]
    crossing = self_intersection(xy) if len(xy) >= 4 else None
    if crossing is not None:
        i, j = crossing
        raise ElementsError(
            f"{where}: the polygon intersects itself (edges {i} and {j} cross); draw its outline without crossings"
        )
    if len(xy) < 3 or abs(signed_area(xy)) <= 1e-9:
        raise ElementsError(
            f"{where}: the polygon has no area (fewer than 3 distinct corners); draw the part's outline"
        )
    return SteppedPart(pid, xy, float(depth))


def parts_from_geojson(data, source: str = "") -> tuple[SteppedPart, ...]:
    """Stepped parts from parsed GeoJSON (a FeatureCollection or a single Feature)."""
    where0 = source or "GeoJSON"
    parts = tuple(_part(feat, f"{where0}: features[{i}]") for i, feat in enumerate(_features(data, where0)))
    if not parts:
        raise ElementsError(f"{where0}: holds no parts; draw at least one polygon with depth_m")
    repeat = first_repeat(p.id for p in parts)
    if repeat is not None:
        raise ElementsError(
            f"{where0}: features[{repeat[0]}] and features[{repeat[1]}] both have id "
            f"{parts[repeat[1]].id!r}; ids must be unique: renumber one of them"
        )
    return parts


def read_planes_geojson(path) -> tuple[SteppedPart, ...]:
    """Read the parts of a stepped facade (``--planes``): Polygon features in the wall's facade
    metres with ``id`` and ``depth_m`` (metres in front of the wall, positive towards the camera).

    Raises InputFileError (missing, unreadable, not JSON, not a FeatureCollection) and
    ElementsError naming the file and the feature (``features[2] (id 'B1')``) for a missing
    id or depth_m, a geometry that is not one polygon, a polygon without area or one that
    intersects itself, duplicate ids.
    """
    path = os.fspath(path)
    return parts_from_geojson(_load_geojson(path, "GeoJSON planes"), source=path)


def part_feature(part: SteppedPart) -> dict:
    """The part as a GeoJSON Feature dict (polygon ring closed) with ``id`` and ``depth_m``."""
    ring = part.polygon.tolist()
    return {
        "type": "Feature",
        "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]},
        "properties": {"id": part.id, "depth_m": part.depth_m},
    }


def planes_geojson_text(parts, name: str | None = None) -> str:
    """The stepped parts as the GeoJSON text :func:`read_planes_geojson` reads (exact float repr)."""
    doc: dict[str, Any] = {"type": "FeatureCollection"}
    if name:
        doc["name"] = name
    doc["features"] = [part_feature(p) for p in parts]
    return json.dumps(doc, ensure_ascii=False, allow_nan=False, indent=1) + "\n"


def write_planes_geojson(parts, path, name: str | None = None) -> str:
    """Write stepped parts (``--planes``) as a GeoJSON FeatureCollection atomically; return the path."""
    return write_text_atomic(path, planes_geojson_text(parts, name))
