"""Undo / redo and the autosave of the app's project (plain, no Streamlit).

The project (:func:`rectify.app.state.new_project`) is the one source of truth of the
app. :class:`History` keeps snapshots of what the user edits -- the settings, each
facade's points, lines, distances, elements, camera, photo -- and not what only
follows the eye (the loupe, the pending click). Snapshots share the photo and
calibration bytes (immutable), so 100 steps cost little memory.

The autosave is the project zip (:mod:`rectify.app.project_zip`) written into a per-user
folder: $RECTIFY_APP_DATA, else ~/.cache/rectify-app (never a path that came from an
upload), one file per project named by the project's uid, offered back after a reload.
"""

from __future__ import annotations

import copy
import os
import re
import time
import zipfile
from pathlib import Path

from rectify.app.project_zip import MAX_STATE_BYTES, STATE_FILE
from rectify.atomic import write_bytes_atomic
from rectify.errors import RectifyError
from rectify.formats.report_json import parse_json_text

#: Facade fields that are not edits of the user's data (undo does not step through them).
VOLATILE = ("loupe", "pending", "photo_token", "line_start", "next")
HISTORY_STEPS = 100


def snapshot(project: dict) -> dict:
    """The user's data of ``project`` (a deep copy; bytes shared)."""
    return {
        "name": project["name"],
        "settings": copy.deepcopy(project["settings"]),
        "building_toml": project.get("building_toml") or "",
        "facades": {
            fid: {k: copy.deepcopy(v) for k, v in f.items() if k not in VOLATILE}
            for fid, f in project["facades"].items()
        },
    }


def restore(project: dict, snap: dict) -> None:
    """Put snapshot ``snap`` back into ``project`` in place; the loupe and pending click of
    facades that still exist are kept, the current facade too when it still exists."""
    project["name"], project["building_toml"] = snap["name"], snap["building_toml"]
    project["settings"] = copy.deepcopy(snap["settings"])
    old = project["facades"]
    project["facades"] = {}
    for fid, data in snap["facades"].items():
        f = copy.deepcopy(data)
        for k in VOLATILE:
            f[k] = old[fid].get(k) if fid in old else None
        project["facades"][fid] = f
    if project.get("current") not in project["facades"]:
        project["current"] = next(iter(project["facades"]), None)


class History:
    """Undo / redo over snapshots of a project (at most ``steps`` back)."""

    def __init__(self, steps: int = HISTORY_STEPS):
        self.steps = int(steps)
        self.past: list[dict] = []
        self.future: list[dict] = []

    def record(self, project: dict) -> bool:
        """Take a snapshot when the project differs from the last one; True if it did.

        A new edit clears the redo steps."""
        snap = snapshot(project)
        if self.past and self.past[-1] == snap:
            return False
        self.past.append(snap)
        del self.past[: -(self.steps + 1)]
        self.future.clear()
        return True

    @property
    def can_undo(self) -> bool:
        return len(self.past) > 1

    @property
    def can_redo(self) -> bool:
        return bool(self.future)

    def undo(self, project: dict) -> bool:
        """Back to the previous snapshot (False when there is none)."""
        if not self.can_undo:
            return False
        self.future.append(self.past.pop())
        restore(project, self.past[-1])
        return True

    def redo(self, project: dict) -> bool:
        """Forward again after an undo (False when there is nothing to redo)."""
        if not self.future:
            return False
        self.past.append(self.future.pop())
        restore(project, self.past[-1])
        return True

    def reset(self, project: dict) -> None:
        """Start the history afresh at ``project`` (after loading another project)."""
        self.past, self.future = [snapshot(project)], []


# ---------------------------------------------------------------------------- autosave
def app_data_dir() -> Path:
    """The per-user folder of the app's autosaves: $RECTIFY_APP_DATA or ~/.cache/rectify-app."""
    root = os.environ.get("RECTIFY_APP_DATA") or os.path.join(os.path.expanduser("~"), ".cache", "rectify-app")
    path = Path(root) / "autosave"
    path.mkdir(parents=True, exist_ok=True)
    return path


def has_content(project: dict) -> bool:
    """Whether there is anything to lose: a photo, a point, a line, a distance or an element."""
    return any(
        f.get("photo_bytes") or f.get("rows") or f.get("lines") or f.get("distances") or f.get("elements")
        for f in project["facades"].values()
    )


def autosave_path(project: dict) -> Path:
    uid = re.sub(r"[^A-Za-z0-9]", "", str(project.get("uid") or "")) or "project"
    return app_data_dir() / f"{uid}.zip"


def write_autosave(project: dict, data: bytes) -> Path:
    """Write the project zip ``data`` as the autosave of ``project`` (atomically)."""
    path = autosave_path(project)
    write_bytes_atomic(path, data)
    return path


def list_autosaves(exclude_uid: str | None = None, limit: int = 5) -> list[dict]:
    """The newest autosaves [{path, uid, name, facades, modified (time.struct_time), size}],
    newest first (files that are no project zip are skipped)."""
    out: list[dict] = []
    for p in app_data_dir().glob("*.zip"):
        if p.stem == exclude_uid:
            continue
        try:
            st = p.stat()
        except OSError:
            continue
        name, facades = _autosave_label(p)
        if name is None:
            continue
        out.append(
            {
                "path": p,
                "uid": p.stem,
                "mtime": st.st_mtime,
                "size": st.st_size,
                "name": name,
                "facades": facades,
                "modified": time.localtime(st.st_mtime),
            }
        )
    return sorted(out, key=lambda d: -d["mtime"])[:limit]


def _autosave_label(path: Path) -> tuple[str | None, int]:
    """(project name, number of facades) of an autosave, (None, 0) when it cannot be read."""
    try:
        with zipfile.ZipFile(path) as z, z.open(STATE_FILE) as fh:
            data = fh.read(MAX_STATE_BYTES + 1)  # more is refused unread
        state = parse_json_text(data, f"autosave {path.name}: {STATE_FILE}", "state", max_bytes=MAX_STATE_BYTES)
        return str(state.get("name") or "project")[:80], len(state.get("facades") or [])
    except (RectifyError, OSError, KeyError, ValueError, zipfile.BadZipFile, AttributeError, TypeError):
        return None, 0
