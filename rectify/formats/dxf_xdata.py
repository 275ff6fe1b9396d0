"""The DXF vocabulary shared by the drawing writer (:mod:`rectify.writers.dxf`) and the
elements reader (:mod:`rectify.formats.dxf_elements`): rectify's layer names, layer-name
sanitising, and the RECTIFY XDATA encoding (a marker string ``rectify:<kind>`` followed by
``{ name, type, text... }`` fields: 1002 braces, 1000 name, 1070 type -- 0 text, 1 text given as
a JSON string because it holds control characters, 2 a JSON value -- and the text split into
1000 strings of at most 255 bytes).
"""

from __future__ import annotations

import json
import unicodedata

from rectify.errors import OutputError

APPID = "RECTIFY"
LAYER_IMAGE, LAYER_CONTROL, LAYER_OUTLIER = "RECT_IMAGE", "CONTROL", "CONTROL_OUTLIER"
LAYER_CHECK, LAYER_RESIDUALS, LAYER_FRAME = "CHECK", "RESIDUALS", "FRAME"
LAYER_RELIEF = "RELIEF_OUT_OF_TOLERANCE"
OWN_LAYERS = (LAYER_IMAGE, LAYER_CONTROL, LAYER_OUTLIER, LAYER_CHECK, LAYER_RESIDUALS, LAYER_FRAME, LAYER_RELIEF)
#: The parts of a stepped facade (``--planes``); added to a drawing only when it has parts.
LAYER_PARTS = "STEPPED_PARTS"
INVALID_LAYER_CHARS = set('<>/\\":;?*|=`')
MAX_LAYER_NAME = 255
_XDATA_CHUNK = 255  # bytes per 1000 string (AutoCAD's limit)
XDATA_MAX = 16000  # bytes of XDATA per entity (AutoCAD allows 16 kB)


def one_line(text) -> str:
    """Text safe for a DXF TEXT: control characters and line breaks become spaces."""
    return "".join(" " if unicodedata.category(ch) in ("Cc", "Cs", "Zl", "Zp") else ch for ch in str(text))


def dxf_layer_name(name: str) -> str:
    """One layer name made valid for DXF (see the module docstring); never empty."""
    s = "".join(
        "_"
        if ch in INVALID_LAYER_CHARS or unicodedata.category(ch)[0] == "C" or unicodedata.category(ch) in ("Zl", "Zp")
        else ch
        for ch in str(name)
    )
    return s.strip()[:MAX_LAYER_NAME].strip() or "_"


def dxf_layer_names(layers) -> dict[str, str]:
    """Element layer -> unique DXF layer name, in order of first appearance."""
    taken = {n.lower() for n in OWN_LAYERS + (LAYER_PARTS,)} | {
        "0",
        "defpoints",
    }  # 0: the default layer of every drawing
    out: dict[str, str] = {}
    for layer in layers:
        if layer in out:
            continue
        base = dxf_layer_name(layer)
        name, n = base, 1
        while name.lower() in taken:
            n += 1
            name = f"{base[: MAX_LAYER_NAME - len(str(n)) - 1]}_{n}"
        taken.add(name.lower())
        out[layer] = name
    return out


def _chunks(text: str) -> list[str]:
    out: list[str] = []
    cur: list[str] = []
    size = 0
    for ch in text:
        n = len(ch.encode("utf-8"))
        if size + n > _XDATA_CHUNK:
            out.append("".join(cur))
            cur, size = [], 0
        cur.append(ch)
        size += n
    out.append("".join(cur))
    return out


def xdata_tags(marker: str, fields) -> list[tuple[int, object]]:
    """XDATA tags for ``fields`` [(name, value), ...] after the marker ``rectify:<marker>``."""
    tags: list[tuple[int, object]] = [(1000, f"rectify:{marker}")]
    for name, value in fields:
        name = str(name)
        if len(name.encode("utf-8")) > _XDATA_CHUNK or one_line(name) != name:
            raise OutputError(f"property name {name[:40]!r}...: too long or not one line for DXF XDATA; rename it")
        if isinstance(value, str):
            bad = any(unicodedata.category(ch) in ("Cc", "Cs", "Zl", "Zp") for ch in value)
            kind, text = (1, json.dumps(value)) if bad else (0, value)
        else:
            kind, text = 2, json.dumps(value, ensure_ascii=True, allow_nan=False)
        tags += [(1002, "{"), (1000, name), (1070, kind)] + [(1000, c) for c in _chunks(text)]
        tags.append((1002, "}"))
    return tags


def parse_xdata(tags) -> tuple[str | None, dict]:
    """(marker, {name: value}) of RECTIFY XDATA written by :func:`xdata_tags`; (None, {}) otherwise."""
    tags = [(t[0], t[1]) for t in tags]
    if not tags or tags[0][0] != 1000 or not str(tags[0][1]).startswith("rectify:"):
        return None, {}
    fields, k = {}, 1
    try:
        while k < len(tags):
            if tags[k] != (1002, "{"):
                return None, {}
            name, kind = str(tags[k + 1][1]), int(tags[k + 2][1])
            k += 3
            parts = []
            while tags[k] != (1002, "}"):
                parts.append(str(tags[k][1]))
                k += 1
            k += 1
            text = "".join(parts)
            fields[name] = text if kind == 0 else json.loads(text)
    except (IndexError, ValueError, TypeError):
        return None, {}
    return str(tags[0][1])[len("rectify:") :], fields
