"""Plain, testable functions behind the Streamlit app (``app.py``).

The app holds no maths and no file formats; what it needs beyond the library's own
functions is here, free of Streamlit, so that it can be unit tested:

- the pixel mapping of the overview and the loupe (browser pixels <-> photo pixels);
- the loupe: a crop enlarged k times by nearest neighbour with a visible pixel grid;
- the editable points table (rows of plain dicts) <-> :class:`rectify.points.PointSet`;
- a rectangle of known size -> four points;
- (the rectified preview's pixels and the elements drawn on it: :mod:`rectify.app.elements`);
- the facades of the session as plain data.

The project archive (zip with project.toml, photos, points, cameras, saved atomically
and unpacked only inside its own folder) is :mod:`rectify.app.project_zip`; its names are
re-exported here (``app_support.load_project_zip`` etc.) for the app and older callers.

Pixel conventions. Photo pixels (u, v) are those of the photo *as displayed* (EXIF
orientation applied; :func:`rectify.formats.photo.display_to_raw` converts to the raw frame the
library works in), u right, v down, the centre of the top-left pixel = (0, 0).
``streamlit-image-coordinates`` reports a click as ``MouseEvent.offsetX/offsetY``: whole
CSS pixels d of the image as shown, plus the shown ``width`` and ``height``. A pointer at
whole position d points at the CSS pixel [d, d + 1) whose centre is d + 0.5, so with
s = photo pixels per CSS pixel (photo size / shown size, per axis)

    u = (d + 0.5) * s - 0.5        (and the inverse  d = (u + 0.5) / s - 0.5).

(Chromium rounds a fractional pointer position to the nearest whole offsetX, so a click
is good to +-0.5 CSS px = +-0.5 s photo px; in the loupe s = 1/k.)
"""

from __future__ import annotations

import math
import os
import re
import secrets
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rectify.app.surfaces import new_surface
from rectify.app.survey3d import ENH_COLUMNS, PICKER, enh_of
from rectify.atomic import write_bytes_atomic
from rectify.batch.project import check_facade_id
from rectify.errors import PointsError, SettingsError
from rectify.formats import read_points
from rectify.formats.camera_files import read_camera
from rectify.formats.photo import display_to_raw, raw_to_display, read_header
from rectify.formats.points_csv import points_with_plane
from rectify.formats.report_json import report_from_dict
from rectify.points import ControlPoint, PointSet
from rectify.specs import SPEC_CHOICES, Spec
from rectify.writers.raster_view import downsample, to_uint8

POINT_COLUMNS = ("id", "X", "Y", "role", "x_px", "y_px")
OVERVIEW_MAX_SIDE = 1600


# ---------------------------------------------------------------------------- pixel mapping
def _xy(a) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    return arr[None, :] if arr.shape == (2,) else arr


def display_to_photo(d, shown_size, photo_size) -> np.ndarray:
    """Clicked CSS pixels (N, 2) of an image shown at ``shown_size`` (w, h CSS px) that
    covers a photo of ``photo_size`` (W, H px) edge to edge -> photo pixels (N, 2).

    u = (d + 0.5) * s - 0.5 with s = W / w (and H / h for v).
    """
    s = np.asarray(photo_size, float) / np.asarray(shown_size, float)
    return (_xy(d) + 0.5) * s - 0.5


def photo_to_display(uv, shown_size, photo_size) -> np.ndarray:
    """Inverse of :func:`display_to_photo`: photo pixels (N, 2) -> CSS pixel coordinates
    (N, 2), pixel-centre convention (round them to get the CSS pixel to click)."""
    s = np.asarray(photo_size, float) / np.asarray(shown_size, float)
    return (_xy(uv) + 0.5) / s - 0.5


@dataclass(frozen=True)
class Loupe:
    """A square window of ``n`` x ``n`` photo pixels with top-left pixel (x0, y0),
    enlarged ``k`` times. x0, y0 may lie outside the photo for a photo smaller than n."""

    x0: int
    y0: int
    n: int
    k: int

    @property
    def size(self) -> int:
        """Side of the enlarged image, pixels."""
        return self.n * self.k


def loupe_window(centre, photo_size, n: int = 48, k: int = 10) -> Loupe:
    """The loupe around ``centre`` (u, v photo px): centred on the pixel holding it, and
    shifted at the borders so that it stays inside the photo (a corner pixel can be
    reached); a photo smaller than n is centred in the window (padded)."""
    n, k = int(n), int(k)
    if n < 3 or k < 1:
        raise SettingsError(f"loupe of {n} px enlarged {k} times: use at least 3 px and 1x")
    origin = []
    for c, size in zip(_xy(centre)[0], photo_size):
        size = int(size)
        if size >= n:
            origin.append(int(min(max(math.floor(c + 0.5) - n // 2, 0), size - n)))
        else:
            origin.append(-((n - size) // 2))
    return Loupe(origin[0], origin[1], n, k)


def loupe_crop(image: np.ndarray, loupe: Loupe, fill: int = 128) -> np.ndarray:
    """The n x n crop of ``image`` (H, W[, C]) under the loupe; outside the photo ``fill``."""
    h, w = image.shape[:2]
    out = np.full((loupe.n, loupe.n) + image.shape[2:], fill, dtype=image.dtype)
    xa, ya = max(loupe.x0, 0), max(loupe.y0, 0)
    xb, yb = min(loupe.x0 + loupe.n, w), min(loupe.y0 + loupe.n, h)
    if xb > xa and yb > ya:
        out[ya - loupe.y0 : yb - loupe.y0, xa - loupe.x0 : xb - loupe.x0] = image[ya:yb, xa:xb]
    return out


def enlarge(crop: np.ndarray, k: int, grid: bool = True) -> np.ndarray:
    """Nearest-neighbour enlargement k times; with ``grid`` (and k >= 4) the first row and
    column of every enlarged pixel are drawn half dark so the pixel grid shows on light
    and dark parts alike."""
    big = np.repeat(np.repeat(crop, k, axis=0), k, axis=1)
    if grid and k >= 4:
        line = np.zeros(big.shape[:2], bool)
        line[::k] = True
        line[:, ::k] = True
        big[line] = big[line] // 2 + 40
    return big


def loupe_to_photo(d, shown_size, loupe: Loupe) -> np.ndarray:
    """Clicked CSS pixels (N, 2) in the loupe shown at ``shown_size`` -> photo px (N, 2).

    u = x0 + (d + 0.5) * n / w - 0.5: to 1/k photo pixel when shown at its own size."""
    return display_to_photo(d, shown_size, (loupe.n, loupe.n)) + (loupe.x0, loupe.y0)


def photo_to_loupe(uv, shown_size, loupe: Loupe) -> np.ndarray:
    """Inverse of :func:`loupe_to_photo` (pixel-centre convention)."""
    return photo_to_display(_xy(uv) - (loupe.x0, loupe.y0), shown_size, (loupe.n, loupe.n))


def overview_image(display_image: np.ndarray, max_side: int = OVERVIEW_MAX_SIDE) -> np.ndarray:
    """The 8-bit RGB overview (longest side <= max_side) of a BGR / grey photo as displayed."""
    small = to_uint8(downsample(display_image, max_side))
    if small.ndim == 2:
        return cv2.cvtColor(small, cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(small, cv2.COLOR_BGR2RGB)


def refine_corner(gray: np.ndarray, uv, half_window: int = 5) -> np.ndarray:
    """Sub-pixel corner / saddle point (u, v) near ``uv`` by :func:`cv2.cornerSubPix`.

    gray : (H, W) grey or (H, W, 3) BGR raw photo, any depth; uv : (2,) raw photo px. Works on a small crop
    so a 40 MP photo costs nothing. PointsError when the corner is not found within the
    search window (the click was not on a corner or target centre).
    """
    u, v = (float(x) for x in _xy(uv)[0])
    h, w = gray.shape[:2]
    r = half_window + 6
    xa, ya = int(max(math.floor(u) - r, 0)), int(max(math.floor(v) - r, 0))
    xb, yb = int(min(math.floor(u) + r + 2, w)), int(min(math.floor(v) + r + 2, h))
    crop: np.ndarray = np.ascontiguousarray(gray[ya:yb, xa:xb], dtype=np.float32)
    if crop.ndim == 3:  # a colour photo: only the crop is converted
        crop = cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY)
    edge = half_window + 1
    if not (edge <= u <= w - 1 - edge and edge <= v <= h - 1 - edge) or min(crop.shape[:2]) < 2 * half_window + 5:
        raise PointsError(
            f"point ({u:.1f}, {v:.1f}) is too close to the photo edge to refine; place it by hand in the loupe"
        )
    start = np.array([[u - xa, v - ya]], np.float32)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-3)
    found = cv2.cornerSubPix(crop, start.copy(), (half_window, half_window), (-1, -1), crit)
    local = np.asarray(found, float).reshape(-1, 2)[0]
    found = local + (xa, ya)
    if (
        not _is_corner(crop, local, half_window)
        or not np.all(np.isfinite(found))
        or np.hypot(*(found - (u, v))) > half_window
    ):
        raise PointsError(
            f"no corner found within {half_window} px of ({u:.1f}, {v:.1f}); click closer "
            "to the target centre, or place the point by hand"
        )
    return found


def _is_corner(gray: np.ndarray, uv, half_window: int) -> bool:
    """Whether the gradients around ``uv`` span two directions (a corner or the saddle of a
    target), not one (an edge) or none (a flat patch): the structure tensor's smaller
    eigenvalue is at least a tenth of the larger one, and there is contrast at all."""
    x, y = (int(round(c)) for c in uv)
    win = gray[max(y - half_window, 0) : y + half_window + 1, max(x - half_window, 0) : x + half_window + 1]
    if min(win.shape) < 3:
        return False
    gy, gx = np.gradient(win.astype(np.float64))
    t = np.array([[np.sum(gx * gx), np.sum(gx * gy)], [np.sum(gx * gy), np.sum(gy * gy)]])
    small, large = np.linalg.eigvalsh(t)
    return bool(large > win.size * 1.0 and small >= 0.1 * large)


# ---------------------------------------------------------------------------- clicks
def _fresh(seen: dict, key: str, value, field: str) -> dict | None:
    """``value`` of an image component when it holds ``field`` and is new, else None. A
    component keeps returning its last event on every rerun: ``seen[key]`` remembers the time
    of the event already handled."""
    if not value or field not in value:
        return None
    stamp = value.get("unix_time")
    if stamp is not None and seen.get(key) == stamp:
        return None
    seen[key] = stamp
    return value


def take_click(seen: dict, key: str, value) -> tuple[float, float, float, float] | None:
    """(x, y, shown_width, shown_height) of a *new* click of an image component, else None."""
    v = _fresh(seen, key, value, "x")
    return None if v is None else (float(v["x"]), float(v["y"]), float(v["width"]), float(v["height"]))


def take_drag(seen: dict, key: str, value) -> tuple[float, float, float, float, float, float] | None:
    """(x1, y1, x2, y2, shown_width, shown_height) of a *new* press-and-release on an image
    component with ``click_and_drag`` (a click has x2, y2 = x1, y1), else None."""
    v = _fresh(seen, key, value, "x1")
    if v is None:
        return None
    x1, y1, x2, y2, w, h = (float(v[k]) for k in ("x1", "y1", "x2", "y2", "width", "height"))
    return x1, y1, x2, y2, w, h


def place_loupe(f: dict, centre, photo_size, zoom: int, shown_px: int = 400) -> Loupe:
    """Handler of a click on the overview at ``centre`` (photo px as displayed): the loupe
    of facade ``f`` moves there, about ``shown_px`` CSS px wide at ``zoom``."""
    zoom = int(zoom)
    loupe = loupe_window(centre, photo_size, n=max(12, shown_px // zoom), k=zoom)
    f["loupe"] = {"x0": loupe.x0, "y0": loupe.y0, "n": loupe.n, "k": loupe.k}
    return loupe


def place_pending(f: dict, uv) -> dict | None:
    """Handler of a click in the loupe at ``uv`` (photo px as displayed): it becomes the
    pending pixel of facade ``f``. Returns the first point of the table without a pixel
    (to prefill the point form: {id, X, Y, role}), or None."""
    u, v = (float(c) for c in _xy(uv)[0])
    f["pending"] = [u, v]
    todo = next((r for r in f["rows"] if not is_marked(r)), None)
    return None if todo is None else {k: todo[k] for k in ("id", "X", "Y", "role")}


# ---------------------------------------------------------------------------- points table
def cell_number(value, row: int, col: str) -> float | None:
    """A table cell as a float (a decimal comma accepted), None when empty; PointsError naming
    the row and column otherwise."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    if isinstance(value, str):
        text = value.strip().replace(",", ".") if value.count(",") == 1 and "." not in value else value.strip()
        try:
            value = float(text)
        except ValueError:
            raise PointsError(f"points table, row {row}: {col} = {value!r} is not a number") from None
    try:
        f = float(value)
    except (TypeError, ValueError):
        return None  # pandas' missing values (NA, NaT)
    if math.isnan(f):
        return None
    if not math.isfinite(f):
        raise PointsError(f"points table, row {row}: {col} must be finite, got {value!r}")
    return f


def clean_rows(records) -> list[dict]:
    """Normalise table records (dicts, e.g. from ``DataFrame.to_dict('records')``) to rows
    {id, X, Y, role, x_px, y_px} (and E, N, H when the records have those columns): numbers
    or None, role lower-case (default control); blank rows are dropped. PointsError names
    the row of a non-number."""
    rows = []
    for i, rec in enumerate(records, 1):
        pid = rec.get("id")
        pid = "" if pid is None or (isinstance(pid, float) and math.isnan(pid)) else str(pid).strip()
        row = {"id": pid, **{c: cell_number(rec.get(c), i, c) for c in ("X", "Y", "x_px", "y_px")}}
        if any(c in rec for c in ENH_COLUMNS):
            row.update({c: cell_number(rec.get(c), i, c) for c in ENH_COLUMNS})
        role = rec.get("role")
        row["role"] = str(role).strip().lower() if isinstance(role, str) and role.strip() else "control"
        if not pid and all(v is None for k, v in row.items() if k not in ("id", "role")):
            continue
        rows.append(row)
    return rows


def is_marked(row: dict) -> bool:
    return row.get("x_px") is not None and row.get("y_px") is not None


def is_complete(row: dict) -> bool:
    return is_marked(row) and row.get("X") is not None and row.get("Y") is not None


def pointset_from_rows(rows, orientation: int = 1, raw_size=None, source: str = "points table", plane=None):
    """(PointSet in the RAW frame, notes) from table rows in the display frame.

    Rows lacking pixels or X, Y are left out with a note; a row without id, an unknown
    role or a duplicate id raises PointsError naming it. Rows surveyed in E, N, H (their
    X, Y projected by :func:`rectify.app.survey3d.project_rows`) make a 3D PointSet with its
    wall plane from the control points ``plane`` names (None: the robust fit).
    """
    pts, notes = [], []
    for i, r in enumerate(rows, 1):
        if not r["id"]:
            raise PointsError(f"{source}, row {i}: the id is empty; give every point a name")
        if not is_complete(r):
            notes.append(
                f"{r['id']}: " + ("not marked on the photo yet" if not is_marked(r) else "no X, Y yet") + ", left out"
            )
            continue
        u, v = r["x_px"], r["y_px"]
        if orientation != 1:
            u, v = display_to_raw([[u, v]], orientation, *raw_size)[0]
        enh = enh_of(r)
        pts.append(
            ControlPoint(r["id"], float(u), float(v), r["X"], r["Y"], role=r["role"] or "control", line=i, enh=enh)
        )
    if not any(p.enh is not None for p in pts):
        return PointSet(tuple(pts), source=source), notes
    flat = next((p for p in pts if p.enh is None), None)
    if flat is not None:
        raise PointsError(
            f"{source}, row {flat.line}: point {flat.id} has no E, N, H while other points do; give every "
            "point its E, N, H, or clear E, N, H of all points to work in facade X, Y"
        )
    PointSet(tuple(pts), source=source)  # refuses duplicate ids before the plane fit reads them
    named = [pid for pid in plane or () if pid in {p.id for p in pts}]
    if plane and len(named) < 3:
        notes.append("the picked wall points are not all marked yet: the plane is a robust fit meanwhile")
    named_or_none = named if len(named) >= 3 else None
    return points_with_plane(tuple(pts), source, [True] * len(pts), named_or_none, named_by=PICKER), notes


def rows_from_pointset(points, orientation: int = 1, raw_size=None, frame: str = "display") -> list[dict]:
    """Table rows (display frame) from a PointSet whose pixels are in ``frame``."""
    rows = []
    for p in points:
        u, v = p.u, p.v
        if frame == "raw" and orientation != 1:
            u, v = (float(x) for x in raw_to_display([[u, v]], orientation, *raw_size)[0])
        row = {"id": p.id, "X": p.X, "Y": p.Y, "role": p.role, "x_px": u, "y_px": v}
        if p.enh is not None:
            row.update(zip(ENH_COLUMNS, (float(c) for c in p.enh)))
        rows.append(row)
    return rows


def set_point(rows, pid: str, *, X=None, Y=None, role=None, uv=None) -> list[dict]:
    """Copy of ``rows`` with point ``pid`` added or updated (only the fields given)."""
    pid = str(pid).strip()
    if not pid:
        raise PointsError("give the point an id before placing it")
    rows = [dict(r) for r in rows]
    row = next((r for r in rows if r["id"] == pid), None)
    if row is None:
        row = {"id": pid, "X": None, "Y": None, "role": "control", "x_px": None, "y_px": None}
        rows.append(row)
    if X is not None:
        row["X"] = float(X)
    if Y is not None:
        row["Y"] = float(Y)
    if role is not None:
        row["role"] = role
    if uv is not None:
        row["x_px"], row["y_px"] = (float(c) for c in _xy(uv)[0])
    return rows


def next_free_id(used, head: str, start: int = 1, width: int = 1) -> str:
    """``head`` and the first number from ``start`` (zero-padded to ``width`` digits) that
    makes an id not in ``used``: the one rule behind the app's new point, line and element ids."""
    k = start
    while f"{head}{k:0{width}d}" in used:
        k += 1
    return f"{head}{k:0{width}d}"


def next_point_id(rows, prefix: str = "P") -> str:
    """A free id: the last id with its trailing number incremented (T09 -> T10), else P1.."""
    used = {r["id"] for r in rows}
    if rows:
        m = re.fullmatch(r"(.*?)(\d+)", rows[-1]["id"])
        if m:
            return next_free_id(used, m.group(1), int(m.group(2)) + 1, len(m.group(2)))
    return next_free_id(used, prefix)


def rectangle_points(
    width_m: float, height_m: float, origin=(0.0, 0.0), prefix: str = "R", role: str = "control"
) -> list[dict]:
    """Four rows for the corners of a rectangle of known size in the facade plane (e.g. a
    window measured with a laser distance meter): ids <prefix>-BL, -BR, -TR, -TL
    (bottom-left, counter-clockwise), X, Y in metres from ``origin`` (the bottom-left
    corner), photo positions still to be marked."""
    w, h = float(width_m), float(height_m)
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise SettingsError(f"rectangle {width_m} x {height_m} m: width and height must be positive lengths")
    x0, y0 = (float(c) for c in origin)
    prefix = str(prefix).strip() or "R"
    corners = (("BL", x0, y0), ("BR", x0 + w, y0), ("TR", x0 + w, y0 + h), ("TL", x0, y0 + h))
    return [{"id": f"{prefix}-{c}", "X": X, "Y": Y, "role": role, "x_px": None, "y_px": None} for c, X, Y in corners]


def add_rows(rows, new) -> list[dict]:
    """rows + new; PointsError if an id of ``new`` is already used."""
    clash = sorted({r["id"] for r in new} & {r["id"] for r in rows})
    if clash:
        raise PointsError(f"point id(s) {', '.join(clash)} already exist; choose another prefix")
    return [dict(r) for r in rows] + [dict(r) for r in new]


# ---------------------------------------------------------------------------- camera, residual vectors
def camera_from_choice(cam: dict, raw_size, folder):
    """BrownCamera or None for the facade's camera choice {"kind": "none" | "preset" |
    "file", ...}; an uploaded calibration is written to ``folder`` and read by
    :func:`rectify.formats.camera_files.read_camera` (format detected from the content)."""
    kind = cam.get("kind", "none")
    if kind == "none":
        return None
    if kind == "preset":
        return read_camera(f"preset:{cam['preset']}", image_size=tuple(raw_size) if raw_size else None)
    if kind == "file":
        os.makedirs(folder, exist_ok=True)
        path = os.path.join(folder, safe_file_name(cam.get("file_name") or "camera.json"))
        write_bytes_atomic(path, cam.get("file_bytes") or b"")
        return read_camera(path, image_size=tuple(raw_size) if raw_size else None)
    raise SettingsError(f"camera choice {kind!r}: use none, preset or file")


def residual_vectors(solution, report: dict, orientation: int = 1, share: float = 0.06) -> list[dict]:
    """Residual vectors to draw on the photo as displayed: for each control / check point
    the marked pixel ``start`` and ``end`` = start + f (marked - where the fit puts the
    given X, Y), f scaling the longest vector to ``share`` of the photo width.

    Returns [{id, role, start (2,), end (2,), residual_m, verdict}] in display pixels.
    """
    points = report_from_dict(report).points_of("control", "check")
    if not points:
        return []
    uv = np.array([p.pixel for p in points], float)
    XY = np.array([(p.X, p.Y) for p in points], float)
    fitted = solution.camera.distort(solution.transform.inverse(XY))
    delta = uv - fitted
    longest = float(np.max(np.hypot(*delta.T)))
    w, h = solution.image_size
    f = share * w / longest if longest > 0 else 0.0
    start = raw_to_display(uv, orientation, w, h)
    end = raw_to_display(uv + f * delta, orientation, w, h)
    return [
        {
            "id": p.id,
            "role": p.role,
            "start": start[i],
            "end": end[i],
            "residual_m": p.residual_m,
            "verdict": p.verdict,
        }
        for i, p in enumerate(points)
    ]


# ---------------------------------------------------------------------------- facades in the session
def new_facade(fid: str) -> dict:
    """A facade of the session (plain data: everything in it goes into the project zip)."""
    return {
        "id": fid,
        "photo_name": None,
        "photo_bytes": None,
        "orientation": 1,
        "raw_size": None,
        "camera": {"kind": "none"},
        "rows": [],
        "elements": [],
        "loupe": None,
        "view": None,
        "pending": None,
        "extent": None,
        "gsd_m": None,
        "plane": None,
        "mode": "points",
        "lines": [],
        "line_start": None,
        "geo_scale": {"kind": "distance", "a": "", "b": "", "metres": None, "ids": "", "width": None, "height": None},
        "distances": [],
        "surface": new_surface(),
        "block": [],  # the block's other photos (rectify.app.block)
        "epoch": None,  # a later photo registered to an earlier plan (rectify.app.epoch_state)
    }


def facade_from_files(fid: str, photo_path, points_path=None, camera_path=None, frame: str = "display") -> dict:
    """A session facade from files on disk (the sample, tests): photo, optional points
    (in ``frame``) and optional calibration file."""
    f = new_facade(check_id(fid))
    w, h, orientation = read_header(photo_path)
    f.update(
        photo_name=os.path.basename(photo_path),
        photo_bytes=Path(photo_path).read_bytes(),
        orientation=orientation,
        raw_size=[w, h],
    )
    if points_path is not None:
        f["rows"] = rows_from_pointset(read_points(points_path), orientation, (w, h), frame)
    if camera_path is not None:
        f["camera"] = {
            "kind": "file",
            "file_name": os.path.basename(camera_path),
            "file_bytes": Path(camera_path).read_bytes(),
        }
    return f


def new_project(name: str = "project") -> dict:
    """A project of the session; ``uid`` names its autosave (:mod:`rectify.app.history`)."""
    return {
        "name": name,
        "uid": secrets.token_hex(8),
        "settings": {
            "scale": "1:50",
            "graphical_error_mm": 0.2,
            "tolerance": "egr",
            "spec": "egr",
            "gsd_m": None,
            "formats": ["tif", "jpg"],
            "sheet": True,
            "paper": "A3",
        },
        "facades": {},
        "current": None,
        "building_toml": "",
    }


#: The specification select's entries: the presets, then "custom" (a text field then names it).
SPEC_OPTIONS = (*SPEC_CHOICES, "custom")


def spec_option(spec: str | None) -> tuple[str, str]:
    """(entry of :data:`SPEC_OPTIONS`, custom text) for a project's ``spec`` setting: a preset
    is its own entry; anything else is "custom" with the text as it was typed."""
    text = (spec or "egr").strip()
    return (text, "custom:15mm:rmse") if text in SPEC_CHOICES else ("custom", text)


def spec_option_label(option: str) -> str:
    """How the select shows an entry: "eckstein-III: Eckstein stage III (deformation-true survey)"."""
    if option == "custom":
        return "custom: a length and the statistic it applies to"
    return f"{option}: {Spec.parse(option).title}"


def check_id(fid: str) -> str:
    """A valid facade id (letters, digits, _ - .) or SettingsError saying why not."""
    fid = str(fid).strip()
    why = check_facade_id(fid)
    if why:
        raise SettingsError(f"facade id {fid!r}: {why}")
    return fid


def safe_file_name(name: str, default: str = "file") -> str:
    """A file name reduced to letters, digits, '_', '-' and '.' (never a path)."""
    base = re.sub(r"[^A-Za-z0-9_.\-]+", "_", os.path.basename(str(name).replace("\\", "/"))).strip("._")
    return base[:100] or default
