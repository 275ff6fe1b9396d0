"""Facade elements read back from a DXF drawn over rectify's output (ezdxf).

The inverse of the element side of :func:`rectify.writers.dxf.write_facade_dxf`: every
polyline outside rectify's own layers is an element, its id, layer name and properties
taken from the RECTIFY XDATA that the writer attached (:func:`rectify.formats.dxf_xdata.parse_xdata`),
else from a text inside it, else generated.
"""

from __future__ import annotations

import contextlib
import logging
import os
from typing import Any, NamedTuple

import numpy as np

from rectify.bounds import MAX_FACADE_M, bound_text
from rectify.elements import Element, Elements, points_in_polygon
from rectify.errors import ElementsError, InputFileError, RectifyError, SettingsError
from rectify.formats.dxf_xdata import APPID, OWN_LAYERS, parse_xdata
from rectify.geometry import signed_area


def _drawing_units(insunits, units: str | None, path: str) -> float:
    from ezdxf import units as dxf_units  # imported where used: ezdxf costs 0.7 s at start-up

    if units is not None:
        factors = {"m": 1.0, "cm": 0.01, "mm": 0.001}
        if units not in factors:
            raise SettingsError(f"units {units!r}: use m, cm or mm")
        return factors[units]
    code = insunits if isinstance(insunits, int) and not isinstance(insunits, bool) else -1
    if code == -1:
        raise ElementsError(
            f"{path}: the drawing's units $INSUNITS = {_excerpt(insunits)} is not a unit code; give --units m or mm"
        )
    if code == 0:
        raise ElementsError(f"{path}: the drawing has no units ($INSUNITS = 0); say which (--units m or mm)")
    try:
        # ezdxf annotates InsertUnits (an IntEnum) but only indexes its factor table with the value, so the
        # raw $INSUNITS code is valid; it raises TypeError/ValueError itself for codes it cannot convert
        return dxf_units.conversion_factor(code, 6)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ElementsError(
            f"{path}: drawing units $INSUNITS = {code} cannot be converted to metres; give --units"
        ) from None


def _rectify_xdata(entity) -> tuple[str | None, dict]:
    return parse_xdata(entity.get_xdata(APPID)) if entity.has_xdata(APPID) else (None, {})


def _polyline_coords(entity, unit: float):
    """(xy (N, 2) metres, closed) of an LWPOLYLINE or 2D/3D POLYLINE in WCS; arcs flattened to 0.5 mm."""
    from ezdxf import path as dxf_path  # imported where used: ezdxf costs 0.7 s at start-up

    if entity.dxftype() == "LWPOLYLINE":
        closed, arcs = entity.closed, entity.has_arc
        pts = list(entity.vertices_in_wcs())
    else:
        closed, arcs = entity.is_closed, any(v.dxf.bulge for v in entity.vertices)
        pts = list(entity.points_in_wcs())
    if arcs:
        p = dxf_path.make_path(entity)
        pts = list(p.flattening(0.0005 / unit))
        if closed and len(pts) > 1 and pts[0].isclose(pts[-1]):
            pts = pts[:-1]
    xy = np.array([[v.x, v.y] for v in pts], np.float64).reshape(-1, 2) * unit
    return xy, closed, arcs


class _Drawn(NamedTuple):
    """A polyline of the drawing that may become an element."""

    entity: Any
    layer: str  # the DXF layer name
    xy: np.ndarray  # (N, 2) metres
    closed: bool
    fields: dict  # its RECTIFY element XDATA, else {}


class _Label(NamedTuple):
    """A TEXT or MTEXT that may name the polygon it lies in."""

    layer: str  # the DXF layer name, lower case
    pos: np.ndarray  # (2,) metres
    text: str


def read_dxf_elements(path, units: str | None = None) -> Elements:
    """Facade elements from a DXF drawn over rectify's output (or any DXF in facade units).

    Every LWPOLYLINE and 2D/3D POLYLINE in modelspace outside rectify's own layers
    (RECT_IMAGE, CONTROL, CONTROL_OUTLIER, CHECK, RESIDUALS, FRAME) is an element:
    closed -> polygon, open -> line (an open one whose last vertex is its first is a
    polygon, unless its XDATA says line). Arc segments are flattened to 0.5 mm.
    Coordinates are converted to metres by ``$INSUNITS`` (or ``units``: m, cm, mm).

    Layer: the original name kept in the layer's RECTIFY XDATA, else the DXF name.
    Id, in this order: the element's RECTIFY XDATA (a copy of an element in CAD keeps
    it: the first in drawing order keeps the id, copies are treated as new); a TEXT or
    MTEXT on the same layer inside the polygon (the innermost polygon containing it; the
    text nearest the mean of its vertices if several); else ``<LAYER>-<n>``, n = 1, 2 ... per
    layer skipping ids in use. Properties come from XDATA. Block references and other
    entity types are not read; degenerate polylines are skipped; both are listed in
    ``Elements.notes``.
    """
    path = os.fspath(path)
    notes: list[str] = []
    with _ezdxf_log_as_notes(notes):
        doc, unit = _open_drawing(path, units)
        try:
            polys, texts = _walk_entities(doc, unit, notes)
        except RectifyError:
            raise
        except (IndexError, KeyError, AttributeError, TypeError, ValueError, OverflowError) as exc:
            # ezdxf's recover mode lets malformed entities through; they fail on first access
            # (DXFAttributeError is an AttributeError, DXFValueError a ValueError)
            raise InputFileError(
                f"{path}: cannot be read as a DXF drawing: an entity is malformed "
                f"({type(exc).__name__}: {_excerpt(exc)}); save it again from the CAD "
                "program (DXF R2010 or later)"
            ) from None
    _check_coordinates(path, polys, texts)
    used: set[str] = set()
    ids = _ids_from_xdata(polys, used, notes)
    _ids_from_texts(polys, texts, ids, used, notes)
    items = _elements(polys, ids, used, _original_layer_names(doc), notes)
    generated = sum(1 for eid in ids if eid is None)
    if generated:
        notes.append(
            f"{generated} element(s) had no id (no RECTIFY XDATA and no text inside): ids <LAYER>-<n> were generated"
        )
    return Elements(tuple(items), source=path, notes=tuple(notes))


def _excerpt(exc: Exception, limit: int = 80) -> str:
    text = " ".join(str(exc).split())
    return repr(text if len(text) <= limit else text[:limit] + "...")


@contextlib.contextmanager
def _ezdxf_log_as_notes(notes: list[str], limit: int = 5):
    """What ezdxf logs while reading (recovered values, skipped handles) goes into ``notes``,
    not to stderr through logging's last-resort handler."""
    logger = logging.getLogger("ezdxf")
    records: list[str] = []

    class _Collect(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    handler, propagate = _Collect(logging.WARNING), logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate
        if records:
            more = f" and {len(records) - limit} more" if len(records) > limit else ""
            notes.append("ezdxf repaired the drawing while reading: " + "; ".join(records[:limit]) + more)


def _check_coordinates(path: str, polys: list[_Drawn], texts: list[_Label]) -> None:
    """ElementsError naming the entity for a vertex or text beyond the coordinate bound (rectify.bounds)."""
    for poly in polys:
        if not (np.abs(poly.xy) <= MAX_FACADE_M).all():
            raise ElementsError(
                f"{path}: entity {poly.entity.dxf.handle} on layer {poly.layer} has a vertex "
                f"beyond the bound of ±{bound_text(MAX_FACADE_M, 'm')} for facade "
                "coordinates (or not finite); check the drawing units or fix the entity"
            )
    for label in texts:
        if not (np.abs(label.pos) <= MAX_FACADE_M).all():
            raise ElementsError(
                f"{path}: the text {label.text[:40]!r} on layer {label.layer} lies beyond the "
                f"bound of ±{bound_text(MAX_FACADE_M, 'm')} for facade coordinates"
            )


def _open_drawing(path: str, units: str | None):
    """(ezdxf document, metres per drawing unit) of the DXF at ``path``."""
    import ezdxf  # imported where used: it costs 0.7 s at start-up
    from ezdxf import recover

    if not os.path.isfile(path):
        raise InputFileError(f"drawing {path}: no such file")
    try:
        doc, _ = recover.readfile(path)
        code = doc.header.get("$INSUNITS", 0)
    except (
        OSError,
        ezdxf.DXFError,
        UnicodeDecodeError,
        ValueError,
        IndexError,
        KeyError,
        AttributeError,
        TypeError,
        RecursionError,
    ) as exc:
        raise InputFileError(
            f"{path}: cannot be read as a DXF drawing ({type(exc).__name__}: {_excerpt(exc)})"
        ) from None
    return doc, _drawing_units(code, units, path)


def _original_layer_names(doc) -> dict[str, str | None]:
    """Lower-case DXF layer name -> the layer name rectify's writer kept in XDATA (else as in the DXF;
    None when the XDATA marks the layer but keeps no name)."""
    originals: dict[str, str | None] = {}
    for layer in doc.layers:
        marker, fields = _rectify_xdata(layer)
        originals[layer.dxf.name.lower()] = fields.get("layer") if marker == "layer" else layer.dxf.name
    return originals


def _walk_entities(doc, unit: float, notes: list[str]) -> tuple[list[_Drawn], list[_Label]]:
    """The polylines and texts of modelspace outside rectify's own layers; what is skipped goes to ``notes``."""
    own = {n.lower() for n in OWN_LAYERS}
    skipped: dict[str, int] = {}
    polys, texts = [], []
    for ent in doc.modelspace():
        dxftype, lname = ent.dxftype(), ent.dxf.layer
        if lname.lower() in own:
            continue
        if dxftype in ("TEXT", "MTEXT"):
            marker, fields = _rectify_xdata(ent)
            # Our label's XDATA holds the exact id; a text typed in CAD is taken as one line.
            text = fields.get("id") if marker == "label" else " ".join(ent.plain_text().split())
            pos = ent.dxf.insert if dxftype == "MTEXT" else ent.ocs().to_wcs(ent.get_placement()[1])
            if text:
                texts.append(_Label(lname.lower(), np.array([pos.x, pos.y]) * unit, text))
            continue
        if dxftype == "LWPOLYLINE" or (dxftype == "POLYLINE" and (ent.is_2d_polyline or ent.is_3d_polyline)):
            xy, closed, arcs = _polyline_coords(ent, unit)
            marker, fields = _rectify_xdata(ent)
            fields = fields if marker == "element" else {}
            if (
                not closed
                and len(xy) > 3
                and np.allclose(xy[0], xy[-1], rtol=0, atol=1e-9)
                and fields.get("kind") != "line"
            ):
                closed, xy = True, xy[:-1]
            if arcs:
                notes.append(f"entity {ent.dxf.handle} on layer {lname}: arcs flattened to 0.5 mm")
            polys.append(_Drawn(ent, lname, xy, closed, fields))
        else:
            skipped[dxftype] = skipped.get(dxftype, 0) + 1
    if skipped:
        notes.append(
            "not read (only polylines are elements; explode blocks first): "
            + ", ".join(f"{n} {t}" for t, n in sorted(skipped.items()))
        )
    return polys, texts


def _ids_from_xdata(polys: list[_Drawn], used: set[str], notes: list[str]) -> list[str | None]:
    """Each polyline's id from its RECTIFY XDATA (None without one, or for a copy's repeat)."""
    ids: list[str | None] = []
    for p in polys:
        eid = p.fields.get("id")
        if isinstance(eid, str) and eid in used:
            notes.append(
                f"entity {p.entity.dxf.handle} on layer {p.layer} repeats id {eid!r} (a copy?): given a new id"
            )
            eid = None
        if isinstance(eid, str):
            used.add(eid)
        ids.append(eid if isinstance(eid, str) else None)
    return ids


def _ids_from_texts(
    polys: list[_Drawn], texts: list[_Label], ids: list[str | None], used: set[str], notes: list[str]
) -> None:
    """Name polygons without an id by the text inside them (``ids`` and ``used`` updated).

    Each text goes to the innermost polygon on its layer without an id that contains it
    (bounding boxes first: a facade drawing has thousands of stones and labels); of several
    texts in one polygon, the one nearest the mean of its vertices.
    """
    open_ = [k for k, p in enumerate(polys) if p.closed and ids[k] is None and len(p.xy) >= 3]
    boxes = np.array([[*polys[k].xy.min(axis=0), *polys[k].xy.max(axis=0)] for k in open_]).reshape(-1, 4)
    layers = np.array([polys[k].layer.lower() for k in open_], dtype=object)
    areas = np.array([abs(signed_area(polys[k].xy)) for k in open_])
    owner: dict[int, list] = {}
    for tl, pos, text in texts:
        near = np.flatnonzero(
            (layers == tl)
            & (boxes[:, 0] <= pos[0])
            & (pos[0] <= boxes[:, 2])
            & (boxes[:, 1] <= pos[1])
            & (pos[1] <= boxes[:, 3])
        )
        inside = next(
            (
                open_[j]
                for j in near[np.argsort(areas[near], kind="stable")]
                if points_in_polygon(pos, polys[open_[j]].xy)[0]
            ),
            None,
        )
        if inside is not None:
            owner.setdefault(inside, []).append((pos, text))
    for k, cands in owner.items():
        centre = polys[k].xy.mean(axis=0)
        cands.sort(key=lambda c: float(np.hypot(*(c[0] - centre))))
        text = cands[0][1]
        if text in used:
            notes.append(f"entity {polys[k].entity.dxf.handle}: label {text!r} is already used; given a new id")
            continue
        ids[k] = text
        used.add(text)


def _elements(
    polys: list[_Drawn], ids: list[str | None], used: set[str], originals: dict[str, str | None], notes: list[str]
) -> list[Element]:
    """The Elements, ids ``<LAYER>-<n>`` generated where ``ids`` has None; degenerate ones skipped (noted)."""
    items: list[Element] = []
    counters: dict[str, int] = {}
    for p, eid in zip(polys, ids):
        layer = originals.get(p.layer.lower()) or p.layer
        if eid is None:
            n = counters.get(layer, 0)
            while True:
                n += 1
                if f"{layer}-{n}" not in used:
                    break
            counters[layer] = n
            eid = f"{layer}-{n}"
            used.add(eid)
        props = {key: v for key, v in p.fields.items() if key not in ("id", "layer", "kind")}
        try:
            items.append(Element(eid, layer, "polygon" if p.closed else "line", p.xy, props))
        except ElementsError as exc:
            notes.append(f"entity {p.entity.dxf.handle} on layer {p.layer} skipped: {exc}")
    return items
