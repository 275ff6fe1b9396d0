"""The 3D points file of an orthophoto: ``id, E, N, H`` with optional photo pixels.

CSV with a header (names case-insensitive, any order, surrounding spaces ignored):
``id, E, N, H`` (survey metres, H up), optionally ``x_px, y_px`` (the point marked on the
photo: u right, v down, centre of the top-left pixel = (0, 0)) and ``role`` (control
[default], check, off). Comma-, semicolon- or tab-separated; blank lines and lines
starting with '#' are skipped. A point without pixels still serves to define the plane
(``--plane A,B,C``, ``--plane-from-points``) and to check the mesh's frame. This is the
same column vocabulary as :mod:`rectify.points`, without its requirement that every
point has pixels. The file is read through :func:`rectify.formats.text.read_text` (size
cap, UTF-8, no binary).
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass

from rectify.bounds import MAX_PIXEL, MAX_SITE_M, check_bounded
from rectify.errors import PointsError
from rectify.formats.text import excerpt, read_text

__all__ = ["Point3D", "read_points_3d"]

_ROLES = ("control", "check", "off")


@dataclass(frozen=True)
class Point3D:
    """id; enh (3,) metres; uv (2,) photo pixels or None; role; line in the file."""

    id: str
    enh: tuple[float, float, float]
    uv: tuple[float, float] | None = None
    role: str = "control"
    line: int = 0


def _num(text: str, path: str, line: int, col: str) -> float:
    """One number within the bound of its kind (survey metres E, N, H; pixels x_px, y_px)."""
    try:
        v = float(text.strip().replace(",", ".")) if text is not None else math.nan
    except ValueError:
        raise PointsError(f"{path}, line {line}: {col} = {excerpt(text, 40)} is not a number") from None
    if not math.isfinite(v):
        raise PointsError(f"{path}, line {line}: {col} = {excerpt(text, 40)} must be a finite number")
    limit, unit = (MAX_PIXEL, "px") if col.endswith("_px") else (MAX_SITE_M, "m")
    return check_bounded(v, limit, f"{path}, line {line}: {col}", PointsError, unit=unit)


def read_points_3d(path) -> tuple[Point3D, ...]:
    """Read the points file; raises InputFileError (missing, too large, binary, not UTF-8) and
    PointsError (missing column, bad number, duplicate id, unknown role)."""
    path = os.fspath(path)
    text = read_text(path, "points")
    rows = [(k + 1, ln) for k, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise PointsError(f"{path}: no points: the file is empty")
    head_line, head = rows[0]
    delim = max((",", ";", "\t"), key=head.count)
    names = [h.strip().lower() for h in next(csv.reader(io.StringIO(head), delimiter=delim))]
    need = ["id", "e", "n", "h"]
    missing = [c for c in need if c not in names]
    if missing:
        raise PointsError(
            f"{path}, line {head_line}: missing column(s) {', '.join(m.upper() if m != 'id' else m for m in missing)}; "
            "the header needs id, E, N, H (and x_px, y_px for points marked on the photo)"
        )
    col = {n: i for i, n in enumerate(names)}
    has_px = "x_px" in col and "y_px" in col
    out: list[Point3D] = []
    seen: dict[str, int] = {}
    for line, ln in rows[1:]:
        f = next(csv.reader(io.StringIO(ln), delimiter=delim))
        f += [""] * (len(names) - len(f))
        pid = f[col["id"]].strip()
        if not pid:
            raise PointsError(f"{path}, line {line}: the point has no id")
        if pid in seen:
            raise PointsError(f"{path}, line {line}: point id {pid!r} is used twice (also on line {seen[pid]})")
        seen[pid] = line
        enh = (
            _num(f[col["e"]], path, line, "E"),
            _num(f[col["n"]], path, line, "N"),
            _num(f[col["h"]], path, line, "H"),
        )
        uv = None
        if has_px and (f[col["x_px"]].strip() or f[col["y_px"]].strip()):
            uv = (_num(f[col["x_px"]], path, line, "x_px"), _num(f[col["y_px"]], path, line, "y_px"))
        role = f[col["role"]].strip().lower() if "role" in col and f[col["role"]].strip() else "control"
        if role not in _ROLES:
            raise PointsError(f"{path}, line {line}: role {role!r} is unknown; use control, check or off")
        out.append(Point3D(pid, enh, uv, role, line))
    if not out:
        raise PointsError(f"{path}: the header is there but no points follow")
    return tuple(out)
