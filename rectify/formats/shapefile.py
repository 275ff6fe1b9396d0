"""Facade elements as ESRI Shapefiles via pyshp (:func:`write_shapefile` / :func:`read_shapefile`,
a tested round trip).

One geometry type per shapefile, so polygons go to ``<stem>_polygons.shp`` and lines to
``<stem>_lines.shp`` (a set is written only when there are such elements), each with
.shx, .dbf, a .cpg saying UTF-8 and a .prj holding the local engineering CRS of the
GeoTIFF (``LOCAL_CS``, metres). Attributes: ``id``, ``layer``, then every other property
as text (dBase C fields, at most 254 bytes). Field names are dBase's: ASCII, at most 10
characters; longer or non-ASCII property names are shortened (a number is appended on a
clash), so those names do not come back unchanged. Values other than text are written as
JSON text and read back as text; trailing spaces and NUL characters are lost (dBase pads
with them); an empty field reads as "no such property" (so None and "" are not kept apart).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import unicodedata
import warnings

import numpy as np

from rectify.atomic import atomic_path, write_text_atomic
from rectify.bounds import MAX_FACADE_M, bound_text
from rectify.elements import RESERVED_PROPERTIES, Element, Elements
from rectify.errors import ElementsError, InputFileError, OutputError, RectifyError
from rectify.formats.text import excerpt
from rectify.grid import local_crs_wkt
from rectify.ids import first_repeat

#: Longest text a dBase character field holds (bytes).
DBF_MAX_BYTES = 254
_SHAPEFILE_SET = (".shp", ".shx", ".dbf", ".cpg", ".prj")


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
    return text.rstrip(" \x00")  # dBase pads with these: they would not come back anyway


# ---------------------------------------------------------------------------- writing
def _attribute_table(items: tuple[Element, ...], shp: str, source: str) -> tuple[list[str], list[list[str]], list[int]]:
    """(property keys, rows of field text, field widths in bytes) of one set's .dbf
    (``shp``: the shapefile, ``source``: the elements' file, both for the message)."""
    keys = list(dict.fromkeys(k for e in items for k in e.properties))
    rows = [[e.id, e.layer] + [_dbf_text(e.properties.get(k)) for k in keys] for e in items]
    widths = []
    for j, label in enumerate(["id", "layer"] + keys):
        lengths = [len(r[j].encode("utf-8")) for r in rows]
        worst = int(np.argmax(lengths))
        if lengths[worst] > DBF_MAX_BYTES:
            where = f"{source}: " if source else ""
            raise ElementsError(
                f"{where}element {items[worst].id}: {label} is {lengths[worst]} bytes long; the "
                f"shapefile {shp} holds at most {DBF_MAX_BYTES}: shorten it"
                + (f" in {source}" if source else "")
                + " (the GeoJSON keeps it)"
            )
        widths.append(max(1, max(lengths)))
    return keys, rows, widths


def _write_set(shp: str, kind: str, items: tuple[Element, ...], crs_name: str, source: str = "") -> list[str]:
    """Write one shapefile set (.shp, .shx, .dbf, .cpg, .prj) of elements of one kind; its paths."""
    import shapefile  # pyshp: imported where used, it costs 0.16 s at start-up

    keys, rows, widths = _attribute_table(items, shp, source)
    names = dbf_field_names(keys)
    base = shp[:-4]
    with contextlib.ExitStack() as stack:
        tmp = {ext: stack.enter_context(atomic_path(base + ext)) for ext in (".shp", ".shx", ".dbf")}
        fhs = {ext: stack.enter_context(open(p, "wb")) for ext, p in tmp.items()}
        w = shapefile.Writer(
            shp=fhs[".shp"],
            shx=fhs[".shx"],
            dbf=fhs[".dbf"],
            shapeType=shapefile.POLYGON if kind == "polygon" else shapefile.POLYLINE,
            encoding="utf-8",
        )
        for label, width in zip(["id", "layer"] + [names[k] for k in keys], widths):
            w.field(label, "C", size=width)
        for e, row in zip(items, rows):
            if kind == "polygon":
                ring = e.closed_coords[::-1]  # shapefile outer rings are clockwise
                w.poly([ring.tolist()])
            else:
                w.line([e.coords.tolist()])
            w.record(*row)
        w.close()
        for fh in fhs.values():
            fh.close()
    written = [base + ext for ext in (".shp", ".shx", ".dbf")]
    written.append(write_text_atomic(base + ".cpg", "UTF-8"))
    written.append(write_text_atomic(base + ".prj", local_crs_wkt(crs_name)))
    return written


def check_shapefile(elements: Elements, stem) -> None:
    """ElementsError, naming the elements' file and the shapefile, when a value of
    ``elements`` does not fit a shapefile's attribute table (254 bytes): called before
    anything is written, so that a refused export writes no file at all."""
    paths = shapefile_paths(stem)
    for kind in ("polygon", "line"):
        items = elements.of_kind(kind)
        if items:
            _attribute_table(items, paths[kind], elements.source)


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
    paths = shapefile_paths(stem)
    folder = os.path.dirname(paths["polygon"]) or "."
    if not os.path.isdir(folder):
        raise OutputError(f"cannot write {paths['polygon']}: the folder {folder} does not exist; create it first")
    check_shapefile(elements, stem)
    written = []
    for kind in ("polygon", "line"):
        items = elements.of_kind(kind)
        if items:
            written += _write_set(paths[kind], kind, items, crs_name, elements.source)
            continue
        # A set of this kind from an earlier export would be read back with the new one.
        for ext in _SHAPEFILE_SET:
            if os.path.exists(paths[kind][:-4] + ext):
                os.remove(paths[kind][:-4] + ext)
    return written


# ---------------------------------------------------------------------------- reading
def _open_reader(path: str):
    import shapefile  # pyshp: imported where used, it costs 0.16 s at start-up

    encoding = "utf-8"
    cpg = path[:-4] + ".cpg"
    if os.path.exists(cpg):
        with open(cpg, encoding="ascii", errors="replace") as fh:
            encoding = fh.read().strip() or "utf-8"
    try:
        return shapefile.Reader(path, encoding=encoding, encodingErrors="replace")
    except LookupError:
        return shapefile.Reader(path, encoding="utf-8", encodingErrors="replace")
    except (shapefile.ShapefileException, OSError, ValueError) as exc:
        raise InputFileError(f"{path}: cannot be read as a shapefile ({excerpt(str(exc), 80, quote=False)})") from None


def _record_element(sr, lower: dict[str, str], where: str) -> Element:
    """The Element of one shape record; ElementsError naming ``where`` and the id."""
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
    st = shape.shapeType % 10  # 5/15/25 polygon, 3/13/23 polyline (Z, M ignored)
    if st not in (3, 5):
        raise ElementsError(f"{where} (id {eid!r}): shape type {shape.shapeTypeName} is not a polygon or polyline")
    if len(shape.parts) != 1:
        raise ElementsError(
            f"{where} (id {eid!r}): has {len(shape.parts)} parts (or holes); give each part its own record and id"
        )
    props = {k: (v.isoformat() if hasattr(v, "isoformat") else v) for k, v in rec.items() if v is not None and v != ""}
    xy = np.asarray(shape.points, np.float64)
    xy = xy[:, :2] if xy.ndim == 2 else xy.reshape(-1, 2)
    if not (np.abs(xy) <= MAX_FACADE_M).all():
        raise ElementsError(
            f"{where} (id {eid!r}): a vertex lies beyond the bound of "
            f"±{bound_text(MAX_FACADE_M, 'm')} for facade coordinates (or is not finite); "
            "fix the shape"
        )
    try:
        return Element(eid, layer, "polygon" if st == 5 else "line", xy, props)
    except ElementsError as exc:
        raise ElementsError(f"{where} (id {eid!r}): {exc}") from None


def _read_one_shapefile(path: str, notes: list[str]) -> list[Element]:
    """The elements of one .shp (with its .shx, .dbf); what pyshp warns about goes to ``notes``."""
    import struct

    import shapefile  # pyshp: imported where used, it costs 0.16 s at start-up

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with _open_reader(path) as reader:
                fields = [f[0] for f in reader.fields[1:]]
                lower = {f.lower(): f for f in fields}
                for need in RESERVED_PROPERTIES:
                    if need not in lower:
                        raise ElementsError(
                            f"{path}: has no '{need}' attribute (fields: "
                            f"{excerpt(', '.join(fields), 80, quote=False)}); add it in the GIS"
                        )
                # pyshp reads lazily: a damaged file fails here, with whatever its parser meets
                items = [
                    _record_element(sr, lower, f"{path}: record {i}") for i, sr in enumerate(reader.iterShapeRecords())
                ]
        except RectifyError:
            raise
        except (
            shapefile.ShapefileException,
            struct.error,
            KeyError,
            IndexError,
            ValueError,
            TypeError,
            AttributeError,
            OSError,
            UnicodeError,
            EOFError,
            OverflowError,
            MemoryError,
        ) as exc:
            raise InputFileError(
                f"{path}: cannot be read as a shapefile, it is damaged ({type(exc).__name__}: "
                f"{excerpt(str(exc), 60)}); export it again from the GIS"
            ) from None
    notes.extend(dict.fromkeys(f"{os.path.basename(path)}: {w.message}" for w in caught))
    return items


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
    notes: list[str] = []
    found = [(f, i, e) for f in files for i, e in enumerate(_read_one_shapefile(f, notes))]
    repeat = first_repeat(e.id for _, _, e in found)
    if repeat is not None:
        (f0, i0, _), (f, i, e) = found[repeat[0]], found[repeat[1]]
        raise ElementsError(f"{f}: record {i} has id {e.id!r}, already used by {f0} record {i0}; ids must be unique")
    return Elements(tuple(e for _, _, e in found), source=" + ".join(files), notes=tuple(notes))
