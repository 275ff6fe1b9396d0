"""The solve / image report as JSON (``<stem>.report.json``): its writer and its one reader.

Writing (:func:`write_report_json`): strict JSON that any reader accepts: numpy scalars
and arrays become numbers and lists, NaN and infinities become ``null`` (JSON has no NaN;
Python's ``json`` would write the invalid token ``NaN``), tuples become lists, paths and
datetimes become strings, dataclasses become dicts. Written atomically, UTF-8, indent 2.

Reading (:func:`read_report`): a report file is data read back from disk (the DXF, the
sheet, the batch and the app read them), so it goes through :func:`read_json_file`
(size capped, UTF-8, no NaN / Infinity literals, no integer literals of more than
:data:`~rectify.bounds.MAX_INT_DIGITS` digits, no nesting deeper than Python can parse;
:func:`parse_json_text` makes the same checks on text or bytes already in memory, such
as the state file of a zip, and is the one place these files are parsed) and :func:`report_from_dict` checks the type of every key a consumer reads, so that a
report rectify did not write fails with one line naming the file and the key. The
result is a :class:`Report`: the dict itself, and one :class:`~rectify.results.PointResult`
per point (:func:`point_from_entry` is the inverse of :func:`rectify.report.point_entry`).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import enum
import functools
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from json.encoder import encode_basestring
from numbers import Real
from typing import Any

import numpy as np
from affine import Affine

from rectify.atomic import write_text_atomic
from rectify.bounds import NumberOutOfBounds, json_int
from rectify.errors import InputFileError, RectifyError
from rectify.formats.text import decode_text, excerpt, read_capped_bytes
from rectify.grid import OutputGrid
from rectify.homography import ProjectiveTransform
from rectify.results import PointResult
from rectify.tolerance import parse_scale

#: Largest report file read (bytes): a report of 100,000 points is about 30 MB.
MAX_REPORT_BYTES = 50_000_000
#: The point lists of a report, in the order of :attr:`Report.points`.
POINT_ROLES = ("control", "check", "dropped")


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
_SCALAR_TEXT: dict[type, Callable[[Any], str]] = {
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


# ============================================================================ reading
def _json_constant(name: str):
    raise NumberOutOfBounds(f"holds the literal {name}, which is not JSON")


def _json_float(text: str) -> float:
    f = float(text)
    if not math.isfinite(f):
        raise NumberOutOfBounds(f"holds the number {excerpt(text, 24, quote=False)}, beyond the range of a float")
    return f


def _utf8_size(text: str, limit: int) -> int:
    """The UTF-8 length of ``text`` in bytes, exact when it matters against ``limit``
    (a character is 1 to 4 bytes, so most texts are decided without encoding them)."""
    if text.isascii() or len(text) > limit or 4 * len(text) <= limit:
        return len(text)
    return len(text.encode("utf-8", "surrogatepass"))


def parse_json_text(
    data: str | bytes,
    source: str,
    kind: str = "report",
    *,
    max_bytes: int = MAX_REPORT_BYTES,
    error: type[RectifyError] = InputFileError,
) -> Any:
    """The JSON value of the text (or UTF-8 bytes) of a file rectify wrote and reads back.

    data : the text, or its bytes (UTF-8, a byte-order mark removed)
    source : what the text is, the start of every message ("report out/f.report.json",
        "project archive: app/state.json")
    kind : what the file is, for messages ("report", "state")
    max_bytes : the size cap (bytes; of the UTF-8 text when ``data`` is a str)
    error : the RectifyError subclass raised

    Refused with one line starting with ``source``: more than ``max_bytes``, binary data
    or bytes that are not UTF-8, text that is not JSON, the literals NaN / Infinity, a
    number beyond the range of a float, an integer literal of more than
    :data:`~rectify.bounds.MAX_INT_DIGITS` digits, nesting too deep to parse.
    """
    size = len(data) if isinstance(data, bytes) else _utf8_size(data, max_bytes)
    if size > max_bytes:
        raise error(
            f"{source}: too large for a {kind} file (more than {max_bytes:,} bytes); it is not a file rectify wrote"
        )
    text = decode_text(data, source, kind, content_error=error) if isinstance(data, bytes) else data
    try:
        return json.loads(text, parse_int=json_int, parse_float=_json_float, parse_constant=_json_constant)
    except NumberOutOfBounds as exc:
        raise error(f"{source}: {exc}; it is not a file rectify wrote") from None
    except RecursionError:
        raise error(f"{source}: nested too deeply to be a {kind} rectify wrote") from None
    except ValueError as exc:  # json.JSONDecodeError
        raise error(f"{source}: cannot be read as JSON ({exc})") from None


def read_json_file(
    path: str | os.PathLike,
    kind: str = "report",
    *,
    max_bytes: int = MAX_REPORT_BYTES,
    error: type[RectifyError] = InputFileError,
) -> Any:
    """The JSON value of a file rectify wrote and reads back (a report, a batch state file).

    kind : what the file is, for messages ("report", "state")
    max_bytes : the size cap, checked before reading
    error : the RectifyError subclass for bad content (a missing file is InputFileError)

    Refused with one line naming the file: a missing or unreadable file, a file over the
    cap, binary or non-UTF-8 text, and what :func:`parse_json_text` refuses.
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise InputFileError(f"{kind} {name}: no such file")
    data = read_capped_bytes(name, kind, max_bytes=max_bytes, content_error=error)
    text = decode_text(data, name, kind, content_error=error)
    return parse_json_text(text, f"{kind} {name}", kind, max_bytes=max_bytes, error=error)


def _is_number(v) -> bool:
    return isinstance(v, (Real, np.floating, np.integer)) and not isinstance(v, (bool, np.bool_))


#: What each key a consumer of a report reads must be, when it is there and not null:
#: "a.b" is key b of section a, "a[].b" key b of each item of the list a.
_KINDS = {
    "object": (lambda v: isinstance(v, dict), "an object"),
    "list": (lambda v: isinstance(v, (list, tuple)), "a list"),  # a tuple: a report just built
    "objects": (lambda v: isinstance(v, (list, tuple)) and all(isinstance(e, dict) for e in v), "a list of objects"),
    "strings": (lambda v: isinstance(v, (list, tuple)) and all(isinstance(e, str) for e in v), "a list of strings"),
    "number": (_is_number, "a number"),
    "int": (lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)), "an integer"),
    "string": (lambda v: isinstance(v, str), "a string"),
    "pair": (lambda v: isinstance(v, (list, tuple)) and len(v) == 2 and all(map(_is_number, v)), "2 numbers"),
    "extent": (lambda v: isinstance(v, (list, tuple)) and len(v) == 4 and all(map(_is_number, v)), "4 numbers"),
}
_SCHEMA = {
    **dict.fromkeys(POINT_ROLES, "objects"),
    **dict.fromkeys(("n_control", "n_check"), "int"),
    **dict.fromkeys(("verdict", "tolerance_rule", "created", "rectify_version", "accuracy_from", "model"), "string"),
    **dict.fromkeys(
        ("tolerance_m", "rmse_control_m", "rmse_check_m", "sigma0_m", "sigma0_px", "ce90_m", "nssda95_m", "gsd_m"),
        "number",
    ),
    **dict.fromkeys(("scale", "raster", "camera", "camera.model", "image", "statistics", "plane"), "object"),
    **dict.fromkeys(("gsd_map", "relief", "resolution", "statistics.control", "statistics.check"), "object"),
    "specification": "object",
    **{f"specification.{k}": "string" for k in ("name", "title", "statistic", "points_used", "verdict", "text")},
    **{f"specification.{k}": "number" for k in ("threshold_m", "value_m")},
    "specification.notes": "strings",
    "warnings": "list",
    "scale.denominator": "number",
    "scale.design_gsd_m": "number",
    "raster.files": "strings",
    "raster.gsd_m": "number",
    **{f"gsd_map.{k}": "number" for k in ("design_gsd_m", "share_meeting_design", "min_m", "median_m", "max_m")},
    **{f"statistics.{r}.{k}": "number" for r in ("control", "check") for k in ("rmse_x", "rmse_y", "rmse_r", "max_r")},
    **{f"relief.{k}": "number" for k in ("tolerance_m", "distance_m", "look_angle_deg", "reference_depth_m")},
    **{f"relief.{k}": "pair" for k in ("foot_point_m", "rho_range_m")},
    "relief.extent_m": "extent",
    "relief.sentence": "string",
    "relief.source": "string",
    "relief.elements": "objects",
    "relief.elements_failed": "list",
    **{f"relief.elements[].{k}": "number" for k in ("depth_m", "displacement_m", "allowance_m")},
}
#: Keys a section must have when it says so: (section, condition key, needed keys).
_NEEDED = (
    ("relief", "pose_known", ("distance_m", "extent_m", "foot_point_m")),  # the relief pictures
    ("relief.elements[]", "verdict", ("id", "depth_m", "displacement_m")),  # a failed element is drawn
)


def _values(data: dict, path: str):
    """(shown key, value) for every value at ``path`` in ``data`` that is there and not null."""
    found = [("", data)]
    for part in path.split("."):
        each = part.endswith("[]")
        key = part[:-2] if each else part
        step = []
        for shown, d in found:
            v = d.get(key) if isinstance(d, dict) else None
            if v is None:
                continue
            name = f"{shown}.{key}" if shown else key
            if each:
                step += [(f"{name}[{i}]", e) for i, e in enumerate(v)] if isinstance(v, (list, tuple)) else []
            else:
                step.append((name, v))
        found = step
    return found


def _check_schema(data: dict, source: str) -> None:
    for path, kind in _SCHEMA.items():
        ok, what = _KINDS[kind]
        for name, v in _values(data, path):
            if not ok(v):
                raise InputFileError(
                    f"{source}: key '{name}' must be {what}, got {excerpt(repr(v), 30, quote=False)}"
                    " (not a report rectify wrote)"
                )
    for path, condition, keys in _NEEDED:
        for name, section in _values(data, path):
            if not isinstance(section, dict) or not section.get(condition):
                continue
            for key in keys:
                if section.get(key) is None:
                    raise InputFileError(
                        f"{source}: key '{name}.{key}' is missing, and '{name}.{condition}' needs it"
                        " (not a report rectify wrote)"
                    )


def _check_values(data: dict, source: str) -> None:
    """Refuse values of the right type that rectify would never have written: a drawing scale
    the command line refuses (:func:`~rectify.tolerance.parse_scale`, the same bounds as
    ``--scale``) and a homography that is not a finite, non-singular (3, 3) matrix (the one
    :class:`~rectify.homography.ProjectiveTransform` accepts)."""
    denominator = (data.get("scale") or {}).get("denominator")
    if denominator is not None:
        try:
            parse_scale(denominator)
        except RectifyError as exc:
            raise InputFileError(f"{source}: key 'scale.denominator': {exc} (not a report rectify wrote)") from None
    matrix = data.get("homography")
    if matrix is not None:
        try:
            ProjectiveTransform(matrix)
        except (RectifyError, TypeError, ValueError, OverflowError) as exc:
            raise InputFileError(
                f"{source}: key 'homography' must be a finite, non-singular 3 x 3 matrix ({exc}); "
                "not a report rectify wrote: run `rectify image` again"
            ) from None


def _number(entry: dict, key: str, role: str, source: str, *, required: bool = True) -> float | None:
    """The float of entry[key]; None for null (a point without that value). A report just
    built may hold NaN, which stays NaN (its file holds null)."""
    v = entry[key] if required else entry.get(key)
    if type(v) is float or v is None:  # nearly every value: the checks below cost more than the rest
        return v
    if not _is_number(v):
        raise InputFileError(
            f"{source}: {role} point {entry.get('id')!r}: key '{key}' must be a number, "
            f"got {excerpt(repr(v), 30, quote=False)} (not a rectify report entry)"
        )
    return float(v)


def _points(entries, source: str) -> tuple[PointResult, ...]:
    """The PointResults of [(entry, role)]; the residual lengths from one np.hypot."""
    fields = []
    for entry, role in entries:
        try:
            pid = str(entry["id"])
            num = functools.partial(_number, entry, role=role, source=source)
            pixel, X, Y = (num("x_px"), num("y_px")), num("X"), num("Y")
            residual, verdict = (num("residual_x_m"), num("residual_y_m")), entry["verdict"]
            control = role == "control"
            fields.append(
                dict(
                    id=pid,
                    role=role,
                    pixel=pixel,
                    X=X,
                    Y=Y,
                    residual=residual,
                    verdict=verdict,
                    out_of_plane_m=num("out_of_plane_m", required=False),  # only for points surveyed in 3D
                    loo_residual_m=num("loo_residual_m") if role != "check" else None,
                    outlier=bool(entry["outlier"]) if control else False,
                    tested="test_statistic" in entry,
                    test_statistic=num("test_statistic", required=False),
                    redundancy_number=num("redundancy_number") if control else None,
                    reason=entry["reason"] if role == "dropped" else None,
                    photo=entry.get("photo"),
                    residual_px=num("residual_px", required=False),  # a resection's pixel residual
                )
            )
        except (KeyError, TypeError) as exc:
            said = entry.get("id") if isinstance(entry, dict) else None
            raise InputFileError(f"{source}: {role} point {said!r} has no {exc} (not a rectify report entry)") from None
    v = np.array([[np.nan if c is None else c for c in f["residual"]] for f in fields], float).reshape(-1, 2)
    lengths: list = np.hypot(v[:, 0], v[:, 1]).tolist()  # None where the file has no residual
    for k, f in enumerate(fields):
        if None in f["residual"]:
            lengths[k] = None
    return tuple(PointResult(**f, residual_m=r) for f, r in zip(fields, lengths))


def point_from_entry(entry: dict, role: str, source: str = "report") -> PointResult:
    """The :class:`PointResult` of a report entry made by :func:`rectify.report.point_entry`
    (the undistorted pixel and the stated precision are not in the report and come back as
    None, and so does a number that is null; the residual length is None when a component is).

    Raises InputFileError naming ``source``, the point and the key when the entry lacks one
    or holds something else than a number where a number belongs.
    """
    return _points([(entry, role)], source)[0]


def report_points(report: dict, source: str = "report") -> tuple[PointResult, ...]:
    """The control, check and dropped points of a report dict, in that order (missing lists: none)."""
    return _points([(e, role) for role in POINT_ROLES for e in report.get(role) or []], source)


@dataclass(frozen=True)
class Report:
    """A solve / image report as its consumers read it (the DXF, the sheet, the batch, the app).

    data : the report dict itself (every section; see the README, "Report")
    source : the file it was read from (or "report"), for messages
    points : one record per point, control then check then dropped points
    """

    data: dict
    source: str
    points: tuple[PointResult, ...]

    def points_of(self, *roles: str) -> tuple[PointResult, ...]:
        """The points of ``roles``, in the order of the roles given."""
        return tuple(p for role in roles for p in self.points if p.role == role)

    def get(self, key: str, default=None):
        """``data.get(key, default)``."""
        return self.data.get(key, default)

    def section(self, key: str) -> dict:
        """The section ``key`` (an object; {} when absent or null)."""
        return self.data.get(key) or {}

    @property
    def scale_denominator(self) -> float | None:
        """N of the drawing scale 1:N (None: no scale given)."""
        return self.section("scale").get("denominator")

    @property
    def raster_gsd_m(self) -> float | None:
        """The raster's pixel size in metres (None: a solve report, without a raster)."""
        return self.section("raster").get("gsd_m")

    @property
    def tolerance_m(self) -> float | None:
        """The positional tolerance, metres (None: no scale or tolerance given)."""
        return self.data.get("tolerance_m")

    @property
    def verdict(self) -> str | None:
        """ "pass", "fail", "not verifiable" or "none" against the specification (None: not stated)."""
        return self.data.get("verdict")

    @property
    def n_control(self) -> int | None:
        return self.data.get("n_control")

    @property
    def n_check(self) -> int | None:
        return self.data.get("n_check")

    @property
    def rmse_control_m(self) -> float | None:
        """RMSE of the control points' residuals, metres."""
        return self.data.get("rmse_control_m")

    @property
    def rmse_check_m(self) -> float | None:
        """RMSE of the check points' residuals, metres (None: no check points)."""
        return self.data.get("rmse_check_m")

    @property
    def files(self) -> tuple[str, ...]:
        """The names of the files written beside the report (``raster.files``)."""
        return tuple(self.section("raster").get("files") or ())


def report_from_dict(data: dict, source: str = "report") -> Report:
    """The :class:`Report` of a report dict (read from a file or just built), its keys checked.

    Raises InputFileError naming ``source`` and the key for a key of the wrong type, a drawing
    scale or a homography rectify would not have written, or a point entry without its keys.
    """
    if not isinstance(data, dict):
        raise InputFileError(f"report {source}: not a rectify report (a JSON object is expected)")
    _check_schema(data, source)
    _check_values(data, source)
    return Report(data, source, report_points(data, source))


def read_report(path: str | os.PathLike, *, max_bytes: int = MAX_REPORT_BYTES) -> Report:
    """The :class:`Report` of a ``<stem>.report.json`` file (:func:`read_json_file`, then
    :func:`report_from_dict`); every failure is one InputFileError naming the file."""
    name = os.fspath(path)
    return report_from_dict(read_json_file(name, "report", max_bytes=max_bytes), name)


def grid_from_report(report: Report) -> OutputGrid:
    """The OutputGrid of the report's ``raster`` section (extent, gsd_m, width, height)."""
    raster, source = report.data.get("raster"), report.source
    if not raster:
        raise InputFileError(
            f"{source} has no 'raster' section: it is a solve report; run `rectify image` "
            "first and give its <stem>.report.json"
        )
    try:
        x0, y0, x1, y1 = (float(v) for v in raster["extent"])
        gsd, width, height = float(raster["gsd_m"]), int(raster["width"]), int(raster["height"])
        if (width, height) != (raster["width"], raster["height"]):
            raise ValueError(f"width and height must be whole numbers, got {raster['width']!r}, {raster['height']!r}")
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise InputFileError(f"{source}: raster section is incomplete or malformed ({exc})") from None
    try:
        grid = OutputGrid(Affine.translation(x0, y1) @ Affine.scale(gsd, -gsd), width, height)
    except RectifyError as exc:
        raise InputFileError(f"{source}: key 'raster': {exc} (not a report rectify wrote)") from None
    if max(abs(a - b) for a, b in zip(grid.extent, (x0, y0, x1, y1))) > 1e-6 * max(1.0, abs(x1), abs(y1)):
        raise InputFileError(
            f"{source}: raster extent {x0:g},{y0:g},{x1:g},{y1:g} does not match {width}x{height} px at {gsd:g} m"
        )
    return grid


def underlay_from_report(report: Report, folder: str) -> str | None:
    """The PNG (else JPEG) listed in the report's ``raster.files``, as a path in ``folder``."""
    for exts in ((".png",), (".jpg", ".jpeg")):
        for name in report.files:
            if os.path.splitext(name)[1].lower() in exts:
                return os.path.join(folder, name)
    return None
