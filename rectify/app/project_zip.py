"""The app's project archive: a zip with project.toml, photos, points and cameras.

Saved atomically (:func:`save_project_zip`) and unpacked only inside its own folder
(:func:`safe_extract`: zip-slip, symbolic links and zip bombs refused). Besides the
``rectify batch`` layout (project.toml, photos/, points/, cameras/) the archive holds
``app/state.json``, the app's own state (unfinished points, elements, loupe), from which
:func:`load_project_zip` restores a session exactly; an archive without it is read
through :func:`rectify.batch.project.load_project`.

The session data it stores (facades, points rows) is that of :mod:`rectify.app.state`.
"""

from __future__ import annotations

import io
import json
import os
import re
import stat
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from rectify.app import block as app_block
from rectify.app import surfaces as app_surfaces
from rectify.app.epoch_state import epoch_entry, epoch_from_entry
from rectify.app.state import (
    check_id,
    clean_rows,
    is_complete,
    new_facade,
    new_project,
    pointset_from_rows,
    rows_from_pointset,
    safe_file_name,
)
from rectify.atomic import atomic_path, write_bytes_atomic
from rectify.batch.project import load_project
from rectify.errors import InputFileError, RectifyError, SettingsError
from rectify.formats import read_points
from rectify.formats.geojson import planes_geojson_text, read_planes_geojson
from rectify.formats.photo import read_header
from rectify.formats.points_csv import points_csv_text
from rectify.formats.report_json import parse_json_text
from rectify.points import MIN_CONTROL

STATE_FILE = "app/state.json"
STATE_VERSION = 1
#: Largest app/state.json read (bytes): it holds points, lines and elements, not the photos.
MAX_STATE_BYTES = 50_000_000
#: Caps when unpacking an uploaded project archive (it may come from anyone).
MAX_MEMBERS = 2000
MAX_UNPACKED_BYTES = 4 << 30
MAX_RATIO = 200  # uncompressed / compressed per member: beyond it, a zip bomb


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return json.dumps(str(v), ensure_ascii=False).replace("\x7f", "\\u007f")


def project_toml(project: dict, paths: dict) -> str:
    """project.toml (the schema of :mod:`rectify.batch.project`) for the facades that have a
    photo. ``paths`` : facade id -> {"image", "points", "camera_file" | None,
    "camera_preset" | None}, paths inside the zip."""
    s = project["settings"]
    lines = [
        "# Written by the rectify app. Points are in the display frame of each photo.",
        "[project]",
        f"name = {_toml(project['name'])}",
        'points_frame = "display"',
    ]
    for key, name in (
        ("scale", "scale"),
        ("graphical_error_mm", "graphical_error_mm"),
        ("tolerance", "tolerance"),
        ("spec", "spec"),
        ("gsd_m", "gsd"),
    ):
        if s.get(key) not in (None, "", []) and not (key == "spec" and s[key] == "egr"):  # egr: the default
            lines.append(f"{name} = {_toml(s[key])}")
    formats = list(s.get("formats") or ["tif", "jpg"])
    if s.get("sheet", True) and s.get("scale"):  # the drawing sheets need a scale to draw at
        formats.append("pdf")
        lines.append(f"paper = {_toml(str(s.get('paper') or 'A3'))}")
    lines.append(f"formats = {_toml(formats)}")
    for fid, p in paths.items():
        if p.get("camera_preset"):
            lines += ["", "[[camera]]", f"id = {_toml(fid + '-camera')}", f"preset = {_toml(p['camera_preset'])}"]
        elif p.get("camera_file"):
            lines += ["", "[[camera]]", f"id = {_toml(fid + '-camera')}", f"file = {_toml(p['camera_file'])}"]
    for fid, p in paths.items():
        f = project["facades"][fid]
        lines += ["", "[[facade]]", f"id = {_toml(fid)}"]
        if f.get("extent"):
            lines.append(f"extent = {_toml([float(x) for x in f['extent']])}")
        if f.get("gsd_m"):
            lines.append(f"gsd = {_toml(float(f['gsd_m']))}")
        if f.get("plane") and not app_surfaces.is_developable(f):  # a curved wall has no wall plane
            lines.append(f"plane = {_toml([str(p) for p in f['plane']])}")
        lines += [f"{k} = {_toml(v)}" for k, v in app_surfaces.project_keys(f, p.get("planes")).items()]
        for ph in [p, *p.get("block", ())]:  # photo 1, then the block's other photos
            lines += ["[[facade.photo]]", f"image = {_toml(ph['image'])}", f"points = {_toml(ph['points'])}"]
            if p.get("camera_preset") or p.get("camera_file"):
                lines.append(f"camera = {_toml(fid + '-camera')}")
    body = (project.get("building_toml") or "").strip()
    if body:  # the 3D model's table, as the user typed it (checked by rectify.batch.project)
        lines += ["", body if body.startswith("[building") else "[building]\n" + body]
    return "\n".join(lines) + "\n"


def _points_csv(rows, plane=None) -> str:
    """Our points CSV of the complete rows (E, N, H and X, Y for surveyed points); only the
    header line when there are none."""
    ps, _ = pointset_from_rows([r for r in rows if is_complete(r)], source="app", plane=plane)
    return points_csv_text(ps) if len(ps) else points_csv_text(ps, comments=())


def project_zip_bytes(project: dict) -> bytes:
    """The project as a zip: project.toml (usable by ``rectify batch``), photos/, points/,
    cameras/ and app/state.json (the app's own state: unfinished points, elements, loupe)."""
    buf = io.BytesIO()
    state = {
        "version": STATE_VERSION,
        "name": project["name"],
        "uid": project.get("uid"),
        "settings": project["settings"],
        "current": project.get("current"),
        "building_toml": project.get("building_toml") or "",
        "facades": [],
    }
    paths = {}
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for fid, f in project["facades"].items():
            entry = {
                k: f.get(k)
                for k in (
                    "id",
                    "orientation",
                    "raw_size",
                    "rows",
                    "elements",
                    "loupe",
                    "view",
                    "extent",
                    "gsd_m",
                    "plane",
                    "photo_name",
                    "mode",
                    "lines",
                    "line_start",
                    "geo_scale",
                    "distances",
                )
            }
            entry["surface"] = app_surfaces.surface_of(f)
            cam = dict(f["camera"])
            data = cam.pop("file_bytes", None)
            if cam["kind"] == "file" and not data:  # chosen but not uploaded yet
                cam = {"kind": "none"}
            if cam["kind"] == "file":
                cam["path"] = f"cameras/{fid}/{safe_file_name(cam.get('file_name') or 'camera.json')}"
                z.writestr(cam["path"], data or b"")
            entry["camera"] = cam
            entry["epoch"] = epoch_entry(f.get("epoch"), fid, z.writestr)  # a later photo on a plan
            if f.get("photo_bytes"):
                image = f"photos/{fid}/{safe_file_name(f['photo_name'] or 'photo.jpg')}"
                z.writestr(image, f["photo_bytes"], compress_type=zipfile.ZIP_STORED)  # already compressed
                points = f"points/{fid}.csv"
                z.writestr(points, _points_csv(f["rows"], f.get("plane")))
                entry["photo"] = image
                paths[fid] = {
                    "image": image,
                    "points": points,
                    "camera_file": cam.get("path"),
                    "camera_preset": cam.get("preset") if cam["kind"] == "preset" else None,
                    "planes": _planes_member(z, f),
                    "block": _write_block(z, fid, f, entry),
                }
            state["facades"].append(entry)
        z.writestr("project.toml", project_toml(project, paths))
        z.writestr(STATE_FILE, json.dumps(state, indent=1))
    return buf.getvalue()


def _planes_member(z: zipfile.ZipFile, f: dict) -> str | None:
    """Write a stepped facade's parts as ``planes/<id>.planes.geojson`` (the GeoJSON ``--planes``
    reads); its path, or None when the facade has no valid parts (the project file then has no
    ``planes`` and ``rectify batch`` rectifies the wall as one plane)."""
    if app_surfaces.surface_of(f)["kind"] != "stepped":
        return None
    try:
        parts = app_surfaces.parts_of(f)
    except RectifyError:
        return None
    path = f"planes/{f['id']}.planes.geojson"
    z.writestr(path, planes_geojson_text(parts, name=f["id"]))
    return path


def _write_block(z: zipfile.ZipFile, fid: str, f: dict, entry: dict) -> list[dict]:
    """Write the block's other photos of facade ``fid`` and their points into ``z`` (photo k's
    points are ``points/<fid>/<k>.csv``); record them in the state ``entry``; return their
    {"image", "points"} paths for project.toml."""
    out, entry["block"] = [], []
    for k, e in enumerate(f.get("block") or [], 2):
        image = f"photos/{fid}/{safe_file_name(e['name'], 'photo.jpg')}"
        z.writestr(image, e["bytes"], compress_type=zipfile.ZIP_STORED)
        points = f"points/{fid}/{k}.csv"
        z.writestr(points, _points_csv(app_block.photo_rows(f, k - 1)))
        out.append({"image": image, "points": points})
        entry["block"].append({**{key: e[key] for key in ("name", "orientation", "raw_size", "marks")}, "photo": image})
    return out


def save_project_zip(project: dict, path) -> str:
    """Write the project zip to ``path`` atomically (temporary name, then rename)."""
    return write_bytes_atomic(path, project_zip_bytes(project))


def _member_path(name: str, dest: Path) -> Path:
    """The extraction path of a zip member, or InputFileError for anything that could
    leave ``dest``: absolute paths, drive letters, '..', backslash tricks."""
    norm = name.replace("\\", "/")
    parts = PurePosixPath(norm).parts
    if norm.startswith("/") or re.match(r"^[A-Za-z]:", norm) or ".." in parts or "\x00" in norm or not parts:
        raise InputFileError(
            f"project archive: member {name!r} points outside the project folder; refusing to unpack this archive"
        )
    target = (dest / Path(*parts)).resolve()
    if not target.is_relative_to(dest.resolve()):
        raise InputFileError(
            f"project archive: member {name!r} points outside the project folder; refusing to unpack this archive"
        )
    return target


def safe_extract(source, dest, max_bytes: int | None = None) -> list[str]:
    """Unpack a zip (path or bytes) inside ``dest`` only; return the member names.

    Refuses (InputFileError, before writing anything) absolute paths, '..', symbolic
    links, more than MAX_MEMBERS files and archives that would unpack to more than
    MAX_UNPACKED_BYTES or at a ratio beyond MAX_RATIO (zip bombs), or to more than
    ``max_bytes`` (what the session may still hold on the server). Each file is written
    under a temporary name and renamed.
    """
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    try:
        z = zipfile.ZipFile(io.BytesIO(source) if isinstance(source, (bytes, bytearray)) else source)
    except (zipfile.BadZipFile, OSError) as e:
        raise InputFileError(f"project archive: not a readable zip file ({e}); save the project again") from None
    with z:
        infos = z.infolist()
        if len(infos) > MAX_MEMBERS:
            raise InputFileError(f"project archive: {len(infos)} files, more than {MAX_MEMBERS}; not a project")
        total, plan = 0, []
        for info in infos:
            target = _member_path(info.filename, dest)
            if stat.S_ISLNK(info.external_attr >> 16):
                raise InputFileError(f"project archive: member {info.filename!r} is a symbolic link; refusing it")
            total += info.file_size
            if total > MAX_UNPACKED_BYTES or info.file_size > MAX_RATIO * max(info.compress_size, 1024):
                raise InputFileError(
                    "project archive: it would unpack to far more than it holds (a zip bomb?); refusing it"
                )
            plan.append((info, target))
        if max_bytes is not None and total > max_bytes:
            raise InputFileError(
                f"project archive: it unpacks to {total / 1e6:.0f} MB, more than the {max(max_bytes, 0) / 1e6:.0f} MB "
                "this session may still hold on the server; close other projects' outputs, or run rectify batch "
                "on the archive instead"
            )
        names = []
        for info, target in plan:
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                with z.open(info) as src, atomic_path(target) as tmp, open(tmp, "wb") as out:
                    left = info.file_size
                    while chunk := src.read(1 << 20):
                        left -= len(chunk)
                        if left < 0:  # the header lied about the size
                            raise InputFileError(
                                f"project archive: member {info.filename!r} is larger than its header says; refusing it"
                            )
                        out.write(chunk)
            except (zipfile.BadZipFile, zlib.error) as e:
                raise InputFileError(f"project archive: member {info.filename!r} is corrupt ({e})") from None
            names.append(info.filename)
    return names


def load_project_zip(source, dest, max_bytes: int | None = None) -> tuple[dict, list[str]]:
    """(project dict, notes) from a project zip unpacked safely into ``dest`` (at most
    ``max_bytes``, see :func:`safe_extract`).

    An archive saved by the app restores everything from app/state.json; any other
    archive with a project.toml (``rectify batch``'s schema) is read with
    :func:`rectify.batch.project.load_project`, taking the first photo of each facade.
    """
    dest = Path(dest)
    names = safe_extract(source, dest, max_bytes)
    if STATE_FILE in names:
        return _from_state(dest), []
    if "project.toml" not in names:
        raise InputFileError("project archive: no project.toml inside; this is not a rectify project")
    return _from_toml(dest)


def _read_member(dest: Path, rel, what: str) -> bytes:
    if not isinstance(rel, str):
        raise SettingsError(f"project archive: {what} must be a path inside the archive")
    path = _member_path(rel, dest)
    if not path.is_file():
        raise InputFileError(f"project archive: {what} {rel!r} is missing from the archive")
    return path.read_bytes()


def _from_state(dest: Path) -> dict:
    with open(dest / STATE_FILE, "rb") as fh:
        data = fh.read(MAX_STATE_BYTES + 1)  # more is refused unread
    state = parse_json_text(
        data, f"project archive: {STATE_FILE}", "state", max_bytes=MAX_STATE_BYTES, error=SettingsError
    )
    if not isinstance(state, dict) or state.get("version") != STATE_VERSION:
        raise SettingsError(f"project archive: {STATE_FILE} has an unknown version; save it with this app")
    project = new_project(str(state.get("name") or "project"))
    if isinstance(state.get("uid"), str) and re.fullmatch(r"[0-9a-f]{16}", state["uid"]):
        project["uid"] = state["uid"]
    project["building_toml"] = str(state.get("building_toml") or "")
    if isinstance(state.get("settings"), dict):
        project["settings"].update({k: v for k, v in state["settings"].items() if k in project["settings"]})
    for entry in state.get("facades") or []:
        fid = check_id(entry.get("id", ""))
        f = new_facade(fid)
        for key in ("orientation", "raw_size", "loupe", "view", "extent", "gsd_m", "photo_name", "line_start"):
            if entry.get(key) is not None:
                f[key] = entry[key]
        if entry.get("mode") in ("points", "lines", "distances"):
            f["mode"] = entry["mode"]
        for key in ("lines", "distances"):  # geometric modes (rectify.app.geometric)
            f[key] = [dict(r) for r in entry.get(key) or [] if isinstance(r, dict)]
        if isinstance(entry.get("geo_scale"), dict):
            f["geo_scale"].update({k: v for k, v in entry["geo_scale"].items() if k in f["geo_scale"]})
        f["rows"] = clean_rows(entry.get("rows") or [])
        plane = entry.get("plane")
        if isinstance(plane, list) and len(plane) >= 3 and all(isinstance(p, str) for p in plane):
            f["plane"] = plane
        f["elements"] = [dict(e) for e in entry.get("elements") or [] if isinstance(e, dict)]
        f["surface"] = app_surfaces.clean_surface(entry.get("surface"))
        if entry.get("photo"):
            f["photo_bytes"] = _read_member(dest, entry["photo"], f"photo of facade {fid}")
            f["block"] = app_block.entries_from_state(
                entry.get("block"), lambda rel, what: _read_member(dest, rel, what), fid
            )
        cam = entry.get("camera") or {"kind": "none"}
        if cam.get("kind") == "file":
            cam = {
                "kind": "file",
                "file_name": cam.get("file_name") or "camera.json",
                "file_bytes": _read_member(dest, cam.get("path"), f"calibration of facade {fid}"),
            }
        elif cam.get("kind") == "preset":
            cam = {"kind": "preset", "preset": str(cam.get("preset"))}
        else:
            cam = {"kind": "none"}
        f["camera"] = cam
        f["epoch"] = epoch_from_entry(entry.get("epoch"), lambda rel, what: _read_member(dest, rel, what), fid)
        if fid in project["facades"]:
            raise SettingsError(f"project archive: facade {fid!r} appears twice")
        project["facades"][fid] = f
    cur = state.get("current")
    project["current"] = cur if cur in project["facades"] else next(iter(project["facades"]), None)
    return project


def _from_toml(dest: Path) -> tuple[dict, list[str]]:
    proj = load_project(dest / "project.toml", confine=True)  # S1: nothing outside the upload
    s = proj.settings
    project = new_project(s.name)
    project["settings"].update(
        {
            "scale": s.solve.scale,
            "graphical_error_mm": s.solve.graphical_error_mm,
            "tolerance": s.solve.tolerance,
            "spec": s.solve.spec.name,
            "gsd_m": s.raster.gsd_m,
            "formats": [f for f in s.formats or ("tif", "jpg") if f not in ("dxf", "pdf")],
            "sheet": s.sheets,
            "paper": s.paper,
        }
    )
    notes = []
    for fe in proj.facades:
        f = new_facade(fe.id)
        ph = fe.photos[0]
        if fe.is_mosaic and not fe.block:
            notes.append(
                f"facade {fe.id}: a montage of {len(fe.photos)} photos (block = false); the app loaded the first only"
            )
        f["photo_name"] = os.path.basename(ph.image)
        f["photo_bytes"] = Path(ph.image).read_bytes()
        w, h, orientation = read_header(ph.image)
        f["orientation"], f["raw_size"] = orientation, [w, h]
        frame = ph.points_frame or s.points_frame
        if ph.points is None:  # coords + targets/seed: measured by rectify batch, not the app
            raise SettingsError(
                f"facade {fe.id}: its targets are measured automatically (coords); the app "
                "loads marked points only: run `rectify targets` and give points = the CSV it writes"
            )
        least = 0 if fe.is_mosaic and fe.block else MIN_CONTROL  # a block photo may hold any number of control
        f["rows"] = rows_from_pointset(
            read_points(ph.points, plane_ids=ph.plane, min_control=least), orientation, (w, h), frame
        )
        cam = proj.camera(ph.camera)
        if cam is None:
            f["camera"] = {"kind": "none"}
        elif cam.file is None:  # the project reader gives a [[camera]] exactly one of file and preset
            f["camera"] = {"kind": "preset", "preset": cam.preset}
        else:
            f["camera"] = {
                "kind": "file",
                "file_name": os.path.basename(cam.file),
                "file_bytes": Path(cam.file).read_bytes(),
            }
        f["extent"], f["gsd_m"] = (list(fe.extent) if fe.extent else None), fe.gsd_m
        f["plane"] = list(ph.plane) if ph.plane else None
        f["surface"] = app_surfaces.surface_from_batch(fe.planes and read_planes_geojson(fe.planes), fe.surface)
        if fe.is_mosaic and fe.block:
            _block_from_toml(f, fe.photos[1:], s.points_frame)
        project["facades"][fe.id] = f
    project["current"] = next(iter(project["facades"]), None)
    return project, notes


def _block_from_toml(f: dict, photos, points_frame: str) -> None:
    """The block's other photos of a project file's facade into ``f["block"]``: each photo's
    points become its marks; a point the table of photo 1 does not hold joins it without pixels."""
    for ph in photos:
        if ph.points is None:
            raise SettingsError(
                f"facade {f['id']}: photo {os.path.basename(ph.image)} has no points file; the app loads marked "
                "points only"
            )
        data = Path(ph.image).read_bytes()
        w, h, orientation = read_header(ph.image)
        entry = app_block.add_photo(f, os.path.basename(ph.image), data, (w, h, orientation))
        pts = read_points(ph.points, min_control=0)
        known = {r["id"] for r in f["rows"]}
        for r in rows_from_pointset(pts, orientation, (w, h), ph.points_frame or points_frame):
            if r["id"] not in known:
                f["rows"].append(dict(r, x_px=None, y_px=None))
                known.add(r["id"])
            entry["marks"].append({"id": r["id"], "u": r["x_px"], "v": r["y_px"]})
