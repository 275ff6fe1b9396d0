"""The solve / image report as JSON (``<stem>.report.json``).

Strict JSON that any reader accepts: numpy scalars and arrays become numbers and
lists, NaN and infinities become ``null`` (JSON has no NaN; Python's ``json`` would
write the invalid token ``NaN``), tuples become lists, paths and datetimes become
strings, dataclasses become dicts. Written atomically, UTF-8, indent 2.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import enum
import json
import math
import os
from json.encoder import encode_basestring
from typing import Any

import numpy as np

from rectify.atomic import write_text_atomic


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` recursively into plain JSON types (dict, list, str, int, float, bool, None).

    NaN / +-inf -> None. Mapping keys are converted with ``str``. Raises TypeError naming
    the type of anything else (a report must not silently lose a field).
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (int, np.integer)) and not isinstance(obj, np.bool_):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, (_dt.datetime, _dt.date, _dt.time)):
        return obj.isoformat()
    if isinstance(obj, enum.Enum):
        return to_jsonable(obj.value)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        to_dict = getattr(obj, "to_dict", None)
        return to_jsonable(to_dict() if callable(to_dict) else dataclasses.asdict(obj))
    if hasattr(obj, "to_dict") and callable(obj.to_dict):
        return to_jsonable(obj.to_dict())
    raise TypeError(f"cannot write a {type(obj).__name__} into the JSON report")


def _float_text(x: float) -> str:
    return float.__repr__(x) if math.isfinite(x) else "null"


#: The text of a plain scalar by its exact type, as ``json`` writes it (``ensure_ascii=False``).
_SCALAR_TEXT = {
    str: encode_basestring,
    float: _float_text,
    int: int.__repr__,
    bool: lambda b: "true" if b else "false",
    type(None): lambda _: "null",
}


_RECORDS_MIN = 50  # list length from which _records_text is tried
_ONE_LINE = json.JSONEncoder(ensure_ascii=False, allow_nan=False)  # the C encoder (it has no indent)


def _records_text(items, newline: str) -> str | None:
    """The indent-2 text of a list of flat records (the points of a report: non-empty dicts
    whose values are str, int, float, bool or None), made from the C encoder's one-line
    text; None when ``items`` are not such records or hold a NaN or infinity.

    The line breaks go in where the one-line text has ``, "`` (before a key) and ``}, {``
    (between records). Outside strings, those occur exactly once per key after the first
    and once per pair of records; a string can hold them too (one ending in ", ", one
    holding "}, {"; an escaped quote is ``\\"``), and then the counts are larger and None
    is returned (the caller writes the list the slow way).
    """
    plain = _SCALAR_TEXT.__contains__
    for d in items:
        if type(d) is not dict or not d or not all(map(plain, map(type, d.values()))):
            return None
    if not all(type(k) is str for k in set().union(*items)):  # to_jsonable writes str(key)
        return None
    try:
        text = _ONE_LINE.encode(items)
    except ValueError:
        return None
    if text.count(', "') != sum(map(len, items)) - len(items) or text.count("}, {") != len(items) - 1:
        return None
    inner, field = newline + "  ", newline + "    "
    text = text[2:-2].replace(', "', f',{field}"').replace("}, {", f"{inner}}},{inner}{{{field}")
    return f"[{inner}{{{field}{text}{inner}}}{newline}]"


def _append_value(v, indent: str, out: list) -> None:
    """One value of an object or array: a plain scalar's text at once, anything else recursively."""
    text = _SCALAR_TEXT.get(type(v))
    if text is not None:
        out.append(text(v))
    else:
        _append_json(v, indent, out)


def _append_json(obj: Any, newline: str, out: list[str]) -> None:
    """Append to ``out`` the text of ``obj`` exactly as ``json.dumps(to_jsonable(obj), indent=2,
    ensure_ascii=False)`` writes it, nested where ``newline`` (a line break and the current
    indent) starts a line. Plain dicts, lists and scalars are written in one pass; anything
    else goes through :func:`to_jsonable` first. (``json`` with an indent runs its pure
    Python encoder, which with to_jsonable took 4 s for a report of 100,000 points.)"""
    text = _SCALAR_TEXT.get(type(obj))
    if text is not None:
        out.append(text(obj))
        return
    kind = type(obj)
    if kind is dict:
        if not obj:
            out.append("{}")
            return
        if not all(type(k) is str for k in obj):
            obj = {str(k): v for k, v in obj.items()}
        inner = newline + "  "
        sep = "{" + inner
        for k, v in obj.items():
            out.append(sep)
            out.append(encode_basestring(k))
            out.append(": ")
            _append_value(v, inner, out)
            sep = "," + inner
        out.append(newline + "}")
    elif kind is list or kind is tuple:
        if not obj:
            out.append("[]")
            return
        records = _records_text(obj, newline) if len(obj) >= _RECORDS_MIN else None
        if records is not None:
            out.append(records)
            return
        inner = newline + "  "
        sep = "[" + inner
        for v in obj:
            out.append(sep)
            _append_value(v, inner, out)
            sep = "," + inner
        out.append(newline + "]")
    else:
        plain = to_jsonable(obj)  # plain types; a str subclass (a StrEnum) comes back as it is
        if isinstance(plain, str):
            out.append(encode_basestring(plain))
        else:
            _append_json(plain, newline, out)


def report_json_text(report: dict) -> str:
    """The report as JSON text (indent 2, UTF-8 characters kept, final newline): the text of
    ``json.dumps(to_jsonable(report), indent=2, ensure_ascii=False)``, written in one pass."""
    out: list[str] = []
    _append_json(report, "\n", out)
    out.append("\n")
    return "".join(out)


def write_report_json(path: str | os.PathLike, report: dict) -> str:
    """Write ``report`` (the spec's report dict) to ``path`` atomically; return the path."""
    return write_text_atomic(path, report_json_text(report))
