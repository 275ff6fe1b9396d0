"""A facade's epoch as plain project data, and its place in the project archive (plain, no
Streamlit).

``f["epoch"]`` (None until a later photo was registered) holds what a registration to an
earlier plan was made from, and the person's review of the change polygons:

- ``plan``: the id of the project's facade whose photo-plane is the plan, or the file name
  of an uploaded plan archive (then ``plan_upload`` = {"name", "bytes"}: a zip of a
  ``<stem>.report.json`` with the raster it names);
- ``photo``: the later photo {"name", "bytes"}; ``camera``: its calibration, a camera
  choice as the facade's own ({"kind": "none" | "preset" | "file", ...});
- ``mask``, ``points``: None or {"name", "bytes"} (where tie points may be; check points
  measured again);
- ``settings``: {"k_mad": float, "min_area_m2": float | None} of the change detection;
- ``review``: polygon id -> {"keep": bool, "note": str}.

:func:`epoch_entry` and :func:`epoch_from_entry` put it into a project archive's
``app/state.json`` (its files under ``epochs/<facade id>/``) and read it back.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from rectify.app.state import safe_file_name

__all__ = ["new_epoch", "clean_review", "epoch_entry", "epoch_from_entry", "FILES", "DEFAULT_K_MAD"]

#: The epoch's uploaded files (each None or {"name", "bytes"}).
FILES = ("plan_upload", "photo", "mask", "points")
#: The change threshold in robust standard deviations (``rectify register --k-mad``).
DEFAULT_K_MAD = 6.0
#: Longest note kept per change polygon, characters.
MAX_NOTE = 2000


def new_epoch(plan: str, photo: dict, camera: dict, *, plan_upload=None, mask=None, points=None, settings=None) -> dict:
    """An epoch (module docstring) with an empty review."""
    return {
        "plan": str(plan),
        "plan_upload": plan_upload,
        "photo": photo,
        "camera": dict(camera),
        "mask": mask,
        "points": points,
        "settings": clean_settings(settings),
        "review": {},
    }


def clean_settings(settings) -> dict:
    """{"k_mad", "min_area_m2"} of ``settings`` (a dict or None): positive finite numbers,
    the defaults otherwise."""
    s = settings if isinstance(settings, dict) else {}

    def positive(v):
        try:
            x = float(v)
        except (TypeError, ValueError):
            return None
        return x if math.isfinite(x) and x > 0 else None

    return {"k_mad": positive(s.get("k_mad")) or DEFAULT_K_MAD, "min_area_m2": positive(s.get("min_area_m2"))}


def clean_review(review) -> dict:
    """polygon id -> {"keep": bool, "note": str} of ``review`` (anything else dropped)."""
    out = {}
    for pid, r in (review or {}).items() if isinstance(review, dict) else ():
        if isinstance(pid, str) and isinstance(r, dict):
            out[pid] = {"keep": bool(r.get("keep", True)), "note": str(r.get("note") or "")[:MAX_NOTE]}
    return out


def _camera_out(cam: dict, folder: str, put) -> dict:
    cam = dict(cam or {"kind": "none"})
    data = cam.pop("file_bytes", None)
    if cam.get("kind") == "file":
        if not data:
            return {"kind": "none"}
        cam["path"] = f"{folder}/camera/{safe_file_name(cam.get('file_name') or 'camera.json')}"
        put(cam["path"], data)
    return cam


def epoch_entry(epoch: dict | None, fid: str, put: Callable[[str, bytes], None]) -> dict | None:
    """The JSON-able entry of ``epoch`` in ``app/state.json``; its files are given to
    ``put(path inside the archive, bytes)`` under ``epochs/<fid>/``. None for no epoch."""
    if not epoch:
        return None
    folder = f"epochs/{fid}"
    entry: dict = {
        "plan": epoch.get("plan"),
        "settings": clean_settings(epoch.get("settings")),
        "review": clean_review(epoch.get("review")),
    }
    for key in FILES:
        item = epoch.get(key)
        if item and item.get("bytes") is not None:
            path = f"{folder}/{key}/{safe_file_name(item.get('name') or key)}"
            put(path, item["bytes"])
            entry[key] = {"name": item.get("name") or key, "path": path}
        else:
            entry[key] = None
    entry["camera"] = _camera_out(epoch.get("camera") or {}, folder, put)
    return entry


def epoch_from_entry(entry, read: Callable[[str, str], bytes], fid: str) -> dict | None:
    """The epoch of an ``app/state.json`` entry; ``read(path, what)`` gives a member's bytes
    (InputFileError when it is missing). None when the entry holds no epoch (no later photo)."""
    if not isinstance(entry, dict) or not isinstance(entry.get("photo"), dict):
        return None
    files: dict[str, dict | None] = {}
    for key in FILES:
        item = entry.get(key)
        if isinstance(item, dict) and item.get("path") is not None:
            what = f"{key.replace('_', ' ')} of the epoch of facade {fid}"
            files[key] = {"name": str(item.get("name") or key), "bytes": read(item["path"], what)}
        else:
            files[key] = None
    if files["photo"] is None:  # an entry without its photo's path: no epoch to restore
        return None
    cam: dict = entry["camera"] if isinstance(entry.get("camera"), dict) else {"kind": "none"}
    if cam.get("kind") == "file":
        cam = {
            "kind": "file",
            "file_name": str(cam.get("file_name") or "camera.json"),
            "file_bytes": read(str(cam.get("path")), f"calibration of the epoch of facade {fid}"),
        }
    elif cam.get("kind") == "preset":
        cam = {"kind": "preset", "preset": str(cam.get("preset"))}
    else:
        cam = {"kind": "none"}
    epoch = new_epoch(
        str(entry.get("plan") or ""),
        files["photo"],
        cam,
        plan_upload=files["plan_upload"],
        mask=files["mask"],
        points=files["points"],
        settings=entry.get("settings"),
    )
    epoch["review"] = clean_review(entry.get("review"))
    return epoch
