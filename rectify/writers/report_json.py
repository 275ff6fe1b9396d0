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


def report_json_text(report: dict) -> str:
    """The report as JSON text (indent 2, UTF-8 characters kept, final newline)."""
    return json.dumps(to_jsonable(report), indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def write_report_json(path: str | os.PathLike, report: dict) -> str:
    """Write ``report`` (the spec's report dict) to ``path`` atomically; return the path."""
    return write_text_atomic(path, report_json_text(report))
