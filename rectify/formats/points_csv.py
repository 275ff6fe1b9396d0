"""Our control-points CSV (2D or surveyed 3D) and the photo-pixels CSV; the table both share
with the QGIS ``.points`` reader.

Conventions: see :mod:`rectify.points` (pixels: centre of the top-left pixel = (0, 0), u
right, v down; facade X, Y metres, X right as seen from outside, Y up).

A header, then one point per line. Columns (names case-insensitive, any order,
surrounding spaces ignored) are ``id, x_px, y_px`` plus either ``X, Y`` or ``E, N, H``;
optional ``role`` (control [default], check, off), ``sigma_px`` (pixel precision),
``sigma_m`` (precision of X, Y). Other columns are ignored. Comma-separated, or ';' or
tab when the header uses those instead of commas (then a decimal comma, ``12,5``, is
accepted too). Blank lines and lines starting with '#' are skipped. A file with both
E, N, H and X, Y (as :func:`write_points_csv` writes for surveyed points) keeps the X, Y
given after checking they are the projection of E, N, H into one plane.

A file that is not UTF-8 is read as Latin-1 (Excel on Windows; only ids can be affected).
Files are read, never modified; outputs are written to a temporary name and renamed.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, overload

import numpy as np

from rectify.atomic import write_text_atomic
from rectify.bounds import MAX_FACADE_M, MAX_PIXEL, MAX_SITE_M, check_bounded
from rectify.errors import PointsError
from rectify.formats.text import excerpt, read_numbered_lines
from rectify.ids import check_new_id, first_repeat
from rectify.points import MIN_CONTROL, ROLES, SIGMA_RANGES, ControlPoint, PointSet, require_control, sigma_problem
from rectify.spatial.facade_plane import facade_plane_from_xy, fit_facade_plane, robust_wall_points

#: Points named by --plane must spread at least this far (RMS, metres) across their best line.
PLANE_MIN_WIDTH_M = 0.05
#: X, Y given together with E, N, H must be their projection into one plane within this.
XY_CONSISTENCY_M = 1e-3

_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
_DECIMAL_COMMA = re.compile(r"[+-]?\d*,\d+([eE][+-]?\d+)?")
_NONFINITE = re.compile(r"[+-]?(nan|inf|infinity)", re.IGNORECASE)

#: (line number, column -> text, number of fields on the line)
Row = tuple[int, dict[str, str], int]

#: (bound, unit) of each numeric column (rectify.bounds); other columns are facade metres
_COLUMN_BOUNDS = {
    **{c: (MAX_PIXEL, "px") for c in ("x_px", "y_px", "sigma_px", "sourcex", "sourcey", "pixelx", "pixely")},
    **{c: (MAX_SITE_M, "m") for c in ("e", "n", "h")},
}
_FACADE_BOUND = (MAX_FACADE_M, "m")


# ---------------------------------------------------------------------------- the table
@dataclass
class PointsTable:
    """A points file split into its header and rows of text cells, for the readers' messages.

    name : the file, for messages; delimiter : ',', ';' or tab; columns : lower-case header
    names; display : lower-case name -> as written in the header; header_line : its line
    number; rows : (line number, column -> text, fields on the line) per data line.
    """

    name: str
    delimiter: str
    columns: list[str]
    display: dict[str, str]
    header_line: int
    rows: list[Row]

    def require_columns(self, required: list[str], alternatives: str = "") -> None:
        """PointsError listing the columns found and required when one of ``required`` is missing."""
        missing = [c for c in required if c.lower() not in self.columns]
        if missing:
            # Names quoted short and escaped: the "header" may be the first line of any file.
            names = [excerpt(self.display[c], 16, quote=False) for c in self.columns if c]
            found = ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "") or "none"
            raise PointsError(
                f"{self.name}, line {self.header_line}: column(s) {', '.join(missing)} missing; found {found}; "
                f"required are {', '.join(required)}{alternatives} (names are case-insensitive, "
                "separated by ',', ';' or tab); fix the header line"
            )

    def label(self, col: str) -> str:
        """The column's name as the header wrote it."""
        return self.display.get(col, col)

    def text(self, row: Row, col: str) -> str:
        """A non-empty cell; PointsError naming file, line and column if it is empty."""
        lineno, values, nfields = row
        s = values.get(col, "")
        if not s:
            short = (
                f" (the line has {nfields} values, the header names {len(self.columns)} columns)"
                if nfields < len(self.columns)
                else ""
            )
            raise PointsError(f"{self.name}, line {lineno}: column {self.label(col)} is empty{short}; give a value")
        return s

    @overload
    def number(self, row: Row, col: str, optional: Literal[False] = False) -> float: ...
    @overload
    def number(self, row: Row, col: str, optional: bool) -> float | None: ...

    def number(self, row: Row, col: str, optional: bool = False) -> float | None:
        """Parse one numeric cell within its bound (rectify.bounds); None for an empty optional cell."""
        lineno, values, _ = row
        s = values.get(col, "")
        if not s:
            if optional:
                return None
            s = self.text(row, col)
        if self.delimiter != "," and "," in s and _DECIMAL_COMMA.fullmatch(s):
            s = s.replace(",", ".")
        limit, unit = _COLUMN_BOUNDS.get(col, _FACADE_BOUND)
        if _NUMBER.fullmatch(s):  # the common case first: 100,000 points read in about a second
            f = float(s)
            if -limit <= f <= limit:
                return f
        where = f"{self.name}, line {lineno}: column {self.label(col)}"
        if _NONFINITE.fullmatch(s):
            raise PointsError(f"{where} is {excerpt(s, 40)}; give a finite number")
        if not _NUMBER.fullmatch(s):
            raise PointsError(f"{where} has {excerpt(s, 40)}, which is not a number; write numbers like 12.5 or -3e-2")
        return check_bounded(float(s), limit, where, PointsError, unit=unit)

    def precision(self, row: Row, col: str, pid: str) -> float | None:
        """An optional precision ("sigma_px", "sigma_m"): None when empty, else a number in
        its sane range (:data:`rectify.points.SIGMA_RANGES`); PointsError naming file, line, point."""
        f = self.number(row, col, optional=True)
        if f is None:
            return None
        lo, hi, unit = SIGMA_RANGES[col]
        if f <= 0:
            raise PointsError(
                f"{self.name}, line {row[0]}: point {pid}: {self.label(col)} must be positive, got "
                f"{excerpt(row[1][col], 40)}; give a precision > 0 or leave it empty"
            )
        if sigma_problem(col, f):
            raise PointsError(
                f"{self.name}, line {row[0]}: point {pid}: {self.label(col)} is {excerpt(row[1][col], 40)}, "
                f"outside the sane range {lo:g} to {hi:g} {unit}; give a realistic precision or leave it empty"
            )
        return f

    def point_id(self, row: Row, first: dict[str, int]) -> str:
        """The row's id; PointsError if empty or already used (``first``: id -> line, updated)."""
        lineno, values, _ = row
        return check_new_id(values.get("id", ""), first, lineno, f"{self.name}, line {lineno}", "point")


def _read_lines(path: Any) -> tuple[str, list[tuple[int, str]]]:
    """(file name, [(line number, text)]) without blank and '#' lines; InputFileError if unreadable."""
    name, text, lines = read_numbered_lines(
        path, "points", content_error=PointsError, latin1_fallback=True, hint="give a CSV or .points file"
    )
    if not text.strip():
        raise PointsError(
            f"{name}: the file is empty; it needs a header line such as id,x_px,y_px,X,Y and one line per point"
        )
    if not lines:
        raise PointsError(
            f"{name}: the file has only comments; it needs a header line such as "
            "id,x_px,y_px,X,Y and one line per point"
        )
    return name, lines


def read_points_table(path: str | os.PathLike) -> PointsTable:
    """The header and cells of a points file (our CSV, a pixels CSV or QGIS .points)."""
    name, lines = _read_lines(path)
    header_line, header = lines[0]
    delimiter = next((d for d in ",;\t" if d in header), ",")
    fields = [_split(name, header_line, header, delimiter)]
    columns = [c.lower() for c in fields[0]]
    if any(_NUMBER.fullmatch(c) for c in columns):
        raise PointsError(
            f"{name}, line {header_line}: this line looks like data, but the first line must "
            "name the columns, e.g. id,x_px,y_px,X,Y; put a header line first"
        )
    dupes = sorted({c for c in columns if c and columns.count(c) > 1})
    if dupes:
        raise PointsError(
            f"{name}, line {header_line}: column(s) {', '.join(dupes)} appear more than once "
            "in the header; keep one of each"
        )
    rows = []
    for lineno, text in lines[1:]:
        values = _split(name, lineno, text, delimiter)
        extra = values[len(columns) :]
        if any(extra):
            hint = " (a decimal comma? use '.' for decimals, or ';' between columns)" if delimiter == "," else ""
            raise PointsError(
                f"{name}, line {lineno}: {len(values)} values but the header (line {header_line}) "
                f"names {len(columns)} columns{hint}; fix the line or the header"
            )
        rows.append((lineno, dict(zip(columns, values + [""] * (len(columns) - len(values)))), len(values)))
    return PointsTable(name, delimiter, columns, dict(zip(columns, fields[0])), header_line, rows)


def _split(name: str, lineno: int, text: str, delimiter: str) -> list[str]:
    if '"' not in text:  # what the csv module would do without quotes, five times faster
        return [f.strip() for f in text.split(delimiter)]
    try:
        return [f.strip() for f in next(csv.reader([text], delimiter=delimiter, strict=True))]
    except csv.Error as e:
        raise PointsError(
            f"{name}, line {lineno}: cannot split the line into columns ({e}); check the quotes"
        ) from None


# ---------------------------------------------------------------------------- reading
def points_from_table(
    t: PointsTable, *, min_control: int = MIN_CONTROL, plane_ids: Sequence[str] | None = None, fit_plane: bool = True
) -> PointSet:
    """Control points of our CSV (2D, or 3D with E, N, H) from its table.

    plane_ids : the control points that define the facade plane (3D input only); None: the
    control points within the wall band of a robust fit.
    fit_plane : False keeps 3D points as surveyed (``enh``; X, Y = 0) for a curved surface.

    Returns a PointSet with ``source`` = the file; for 3D input its ``plane`` is set and
    each point has ``enh`` and ``out_of_plane_m``. PointsError naming the file and line
    for bad content, duplicate ids, unknown roles, non-positive sigmas or fewer than
    ``min_control`` control points.
    """
    cols = set(t.columns)
    has_xy, has_enh = bool({"x", "y"} & cols), bool({"e", "n", "h"} & cols)
    base = ["id", "x_px", "y_px"]
    if has_enh:
        t.require_columns(base + ["E", "N", "H"] + (["X", "Y"] if has_xy else []))
    elif has_xy:
        t.require_columns(base + ["X", "Y"])
    else:
        t.require_columns(
            base + ["X", "Y"], alternatives=" (facade metres), or E, N, H (surveyed metres) instead of X, Y"
        )
    if not t.rows:
        raise PointsError(f"{t.name}: the file has a header but no points; add one line per point")
    points: list[ControlPoint] = []
    given: list[bool] = []
    first: dict[str, int] = {}
    for row in t.rows:
        pid = t.point_id(row, first)
        lineno, values, _ = row
        role = values.get("role", "").lower() or "control"
        if role not in ROLES:
            raise PointsError(
                f"{t.name}, line {lineno}: role {excerpt(values['role'], 40)} is unknown; use one of "
                f"{', '.join(ROLES)} (or leave it empty for control)"
            )
        u, v = t.number(row, "x_px"), t.number(row, "y_px")
        enh = (t.number(row, "e"), t.number(row, "n"), t.number(row, "h")) if has_enh else None
        X = t.number(row, "x", optional=has_enh) if has_xy else None
        Y = t.number(row, "y", optional=has_enh) if has_xy else None
        if (X is None) != (Y is None):
            raise PointsError(f"{t.name}, line {lineno}: give both X and Y or neither")
        points.append(
            ControlPoint(
                pid,
                u,
                v,
                X if X is not None else 0.0,
                Y if Y is not None else 0.0,
                role=role,
                sigma_px=t.precision(row, "sigma_px", pid),
                sigma_m=t.precision(row, "sigma_m", pid),
                line=lineno,
                enh=enh,
            )
        )
        given.append(X is not None)
    pts = tuple(points)
    require_control(pts, t.name, minimum=min_control)
    if has_enh and not fit_plane:
        return PointSet(pts, source=t.name)
    if not has_enh:
        if plane_ids is not None:
            raise PointsError(
                f"--plane names wall points in E, N, H, but {t.name} gives facade X, Y only; "
                "leave --plane out or give the points' E, N, H"
            )
        return PointSet(pts, source=t.name)
    return points_with_plane(pts, t.name, given, plane_ids)


def points_with_plane(
    pts: tuple[ControlPoint, ...],
    source: str,
    given: Sequence[bool],
    plane_ids: Sequence[str] | None = None,
    *,
    named_by: str = "--plane",
) -> PointSet:
    """Facade X, Y and out-of-plane distances for points given as E, N, H (each ``enh`` set).

    The plane comes from control points only (check points never move it): the points named
    in ``plane_ids``, else the control points of the wall band (:func:`robust_wall_points`).
    given : (N,) whether each point's X, Y were given (all or none: given X, Y must be the
    projection of E, N, H into one plane); source : the points' file, for messages;
    named_by : what named ``plane_ids``, for messages (the CLI's ``--plane``, the app's picker).
    """
    ENH = np.array([p.enh for p in pts])
    ids = [p.id for p in pts]
    if any(given) and not all(given):
        p = pts[given.index(False)] if given[0] else pts[given.index(True)]
        raise PointsError(
            f"{source}, line {p.line}: some points give X, Y and others do not; with E, N, H "
            "either give X, Y on every line or leave the X, Y columns out (they are then "
            "computed from a plane fitted to E, N, H)"
        )
    used, method = plane_points(pts, ENH, plane_ids, source=source, named_by=named_by)
    if all(given):
        XY = np.array([(p.X, p.Y) for p in pts])
        plane, misfit = facade_plane_from_xy(ENH, XY, used, ids=ids, source=source)
        bad = np.flatnonzero(misfit > XY_CONSISTENCY_M)
        if bad.size:
            listed = "; ".join(f"line {pts[i].line} ({pts[i].id}): {misfit[i]:.4f} m" for i in bad[:10])
            raise PointsError(
                f"{source}: both X, Y and E, N, H are given but they disagree: X, Y are not the projection "
                f"of E, N, H into one facade plane ({listed}; tolerance {XY_CONSISTENCY_M} m); keep only "
                "one set of columns (delete X, Y to have them computed from E, N, H) or correct the points"
            )
    else:
        plane = fit_facade_plane(
            ENH[used], np.array([(p.u, p.v) for p in pts])[used], ids=[i for i, k in zip(ids, used) if k], source=source
        )
        XY = plane.to_plane(ENH)[0]
    d = plane.to_plane(ENH)[1]
    pts = tuple(
        dataclasses.replace(p, X=float(xy[0]), Y=float(xy[1]), out_of_plane_m=float(di))
        for p, xy, di in zip(pts, XY, d)
    )
    defined_by = tuple(i for i, k in zip(ids, used) if k)
    return PointSet(pts, source=source, plane=plane, plane_ids=defined_by, plane_method=method)


def plane_points(
    pts: Sequence[ControlPoint],
    ENH: np.ndarray,
    plane_ids: Sequence[str] | None,
    *,
    source: str,
    named_by: str = "--plane",
) -> tuple[np.ndarray, str]:
    """(N,) bool of the points that define the facade plane, and how they were chosen
    ("robust fit", "given", or "fit to all points (no control)").

    ENH : (N, 3) metres of ``pts``; plane_ids : the control points named to define it, or
    None for the robust fit to the control points. PointsError (naming ``source`` and what
    ``named_by`` named) for an unknown, duplicate, non-control, too few or collinear point.
    """
    control = np.array([p.role == "control" for p in pts])
    if plane_ids is None and control.sum() < 3:  # a file of check points only: its own plane
        return np.array([p.role != "off" for p in pts]), "fit to all points (no control)"
    if plane_ids is None:
        used = control.copy()
        used[control] = robust_wall_points(ENH[control], source=source)
        return used, "robust fit"
    index = {p.id: i for i, p in enumerate(pts)}
    repeat = first_repeat(plane_ids)
    if repeat is not None:
        raise PointsError(f"{named_by} names point {plane_ids[repeat[1]]} twice; name each wall point once")
    for pid in plane_ids:
        if pid not in index:
            raise PointsError(f"{named_by} names point {pid}, which is not in {source}; name points of that file")
        if not control[index[pid]]:
            raise PointsError(
                f"{named_by} names point {pid}, which is a {pts[index[pid]].role} point in {source}; "
                "name control points only (a check point must not take part in the plane)"
            )
    if len(plane_ids) < 3:
        raise PointsError(
            f"{named_by} names {len(plane_ids)} point(s) ({', '.join(plane_ids)}); name at least 3 control points on the wall"
        )
    used = np.zeros(len(pts), bool)
    used[[index[pid] for pid in plane_ids]] = True
    s = np.linalg.svd(ENH[used] - ENH[used].mean(axis=0), compute_uv=False) / np.sqrt(used.sum())
    if s[1] < max(PLANE_MIN_WIDTH_M, 10 * s[2]):  # the tilt about their line would be a guess
        raise PointsError(
            f"{named_by} {','.join(plane_ids)}: these points of {source} lie (nearly) on one line, collinear "
            f"within {1000 * s[1]:.0f} mm (RMS); name at least 3 wall points that are not on one line"
        )
    return used, "given"


def read_pixels(path: str | os.PathLike) -> list[tuple[str, float, float]]:
    """Read photo pixels to locate on the facade: CSV ``id, x_px, y_px`` (other columns ignored).

    Same conventions and error messages as :func:`rectify.formats.read_points`; returns
    [(id, u, v), ...] in file order, pixels with the centre of the top-left pixel at (0, 0).
    """
    t = read_points_table(path)
    t.require_columns(["id", "x_px", "y_px"])
    if not t.rows:
        raise PointsError(f"{t.name}: the file has a header but no points; add one line per point")
    first: dict[str, int] = {}
    return [(t.point_id(row, first), t.number(row, "x_px"), t.number(row, "y_px")) for row in t.rows]


#: The columns of a locate CSV that may give a pixel's depth off the wall plane (metres).
DEPTH_COLUMNS = ("depth_m", "z")


def read_locate_pixels(path: str | os.PathLike) -> list[tuple[str, float, float, float]]:
    """Read photo pixels to locate (``--locate``): CSV ``id, x_px, y_px[, depth_m]`` (or ``Z`` for
    the depth; other columns ignored). depth_m : metres off the wall plane, + towards the camera
    (proud), - recessed; an empty cell or no such column: 0, the wall plane.

    Returns [(id, u, v, depth_m), ...] in file order; errors as :func:`read_pixels`.
    """
    t = read_points_table(path)
    t.require_columns(["id", "x_px", "y_px"])
    if not t.rows:
        raise PointsError(f"{t.name}: the file has a header but no points; add one line per point")
    given = [c for c in DEPTH_COLUMNS if c in t.columns]
    if len(given) > 1:
        raise PointsError(
            f"{t.name}, line {t.header_line}: columns {t.label(given[0])} and {t.label(given[1])} both give the "
            "depth off the wall plane; keep one"
        )
    first: dict[str, int] = {}
    depth = given[0] if given else None
    return [
        (
            t.point_id(row, first),
            t.number(row, "x_px"),
            t.number(row, "y_px"),
            (t.number(row, depth, optional=True) or 0.0) if depth else 0.0,
        )
        for row in t.rows
    ]


# ---------------------------------------------------------------------------- writing
#: The columns of our points CSV for points without E, N, H, in order.
POINT_COLUMNS = ("id", "x_px", "y_px", "X", "Y", "role", "sigma_px", "sigma_m")

#: The comment line our points CSV starts with: the pixel and facade conventions.
POINTS_COMMENT = (
    "# rectify control points. x_px, y_px: photo pixels, centre of the top-left pixel = (0, 0), "
    "x right, y down. X, Y: facade metres, X right as seen from outside, Y up."
)


def _cell(value: Any, decimals: int | None = None, number: bool = False) -> str:
    """The text of one cell, unquoted: ``number`` cells as floats with ``decimals`` (None:
    exactly, the shortest round-trip repr); other floats exactly, None empty, the rest ``str``."""
    if number:
        return repr(float(value)) if decimals is None else f"{float(value):.{decimals}f}"
    if value is None:
        return ""
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


def _quoted(s: str) -> str:
    """A cell quoted when a spreadsheet or our reader could split or skip it: a separator
    (',', ';', tab), a quote or a line break in it, a leading '#', surrounding spaces."""
    if any(c in s for c in ',;\t"\r\n') or s.startswith("#") or s != s.strip():
        return '"' + s.replace('"', '""') + '"'
    return s


def _pointset_rows(pointset: PointSet) -> tuple[tuple[str, ...], list[dict[str, Any]]]:
    """(columns, rows) of every column :func:`rectify.formats.read_points` reads; E, N, H
    only when all points have them. PointsError when some have them and others do not."""
    pts = pointset.points
    with_enh = [p.enh is not None for p in pts]
    if any(with_enh) and not all(with_enh):
        where = f"{pointset.source}: " if pointset.source else ""
        raise PointsError(
            f"{where}some points have E, N, H and others do not; a points file holds either kind, not both"
        )
    enh = bool(pts) and all(with_enh)
    columns = POINT_COLUMNS[:3] + (("E", "N", "H") if enh else ()) + POINT_COLUMNS[3:]
    rows = [
        {
            "id": p.id,
            "x_px": p.u,
            "y_px": p.v,
            **(dict(zip("ENH", p.enh)) if enh and p.enh is not None else {}),
            "X": p.X,
            "Y": p.Y,
            "role": p.role,
            "sigma_px": p.sigma_px,
            "sigma_m": p.sigma_m,
        }
        for p in pts
    ]
    return columns, rows


def points_csv_text(
    points: PointSet | Iterable[Mapping[str, Any]],
    columns: Sequence[str] | None = None,
    *,
    comments: Sequence[str] = (POINTS_COMMENT,),
    footer: Sequence[str] = (),
    decimals: Mapping[str, int | None] | None = None,
    minimal_quoting: bool = False,
) -> str:
    """The text of a points CSV that :func:`rectify.formats.read_points` reads back.

    Parameters
    ----------
    points : a PointSet (every column the reader reads: id, x_px, y_px, [E, N, H,] X, Y,
        role, sigma_px, sigma_m; E, N, H only when the points have them, and then X, Y as
        well, checked on reading), or rows, each a mapping with every one of ``columns``.
    columns : the header, in order; default: the PointSet's columns, or
        :data:`POINT_COLUMNS` for rows.
    comments : lines before the header (each starting with '#'); default
        :data:`POINTS_COMMENT`.
    footer : lines after the points ('#' comments).
    decimals : column -> number of decimals (None: exactly) of the columns that are numbers
        written as floats whatever their type; other floats are written exactly (shortest
        round-trip repr), None as an empty cell.
    minimal_quoting : quote only the cells the csv module quotes (a comma, a quote, a line
        break), instead of also a ';', a tab, a leading '#' and surrounding spaces.

    Lines end with "\n", the last one too. Raises PointsError for a PointSet of which some
    points have E, N, H and others do not.
    """
    default: tuple[str, ...]
    rows: Iterable[Mapping[str, Any]]
    if isinstance(points, PointSet):
        default, rows = _pointset_rows(points)
    else:
        default, rows = POINT_COLUMNS, points
    columns = tuple(default if columns is None else columns)
    decimals = decimals or {}
    texts = ([_cell(row[c], decimals.get(c), c in decimals) for c in columns] for row in rows)
    if minimal_quoting:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(texts)
        body = buf.getvalue()
    else:
        body = "".join(",".join(_quoted(t) for t in cells) + "\n" for cells in texts)
    return "".join(line + "\n" for line in (*comments, ",".join(columns))) + body + "".join(f + "\n" for f in footer)


def write_points_csv(path: str | os.PathLike, points: PointSet | Iterable[Mapping[str, Any]], **kw) -> str:
    """Write :func:`points_csv_text` (``kw`` as there) to ``path`` atomically; return the path."""
    return write_text_atomic(path, points_csv_text(points, **kw))
