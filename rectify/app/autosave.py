"""The autosave of the app's projects (plain, no Streamlit).

An autosave is the project zip (:mod:`rectify.app.project_zip`), one file per project named by
the project's uid, in the folder of the browser that made it:
``$RECTIFY_APP_DATA/autosave/<owner>/<uid>.zip`` (``~/.cache/rectify-app`` without the
variable; ``<owner>`` from :func:`rectify.app.identity.owner_folder`, never a path from an
upload). A browser lists and restores only its own folder, all of it.

Newer work is never overwritten by older work. Each session remembers the signature
(modification time and size) of the file it wrote or restored last; when the file on disk
is no longer that one -- another tab saved the same project since, or this session loaded
an older copy of it from a zip -- the session's project gets a uid of its own and is saved
beside it (:meth:`AutosaveStore.write` returns ``forked``), and both are offered with
their times.
"""

from __future__ import annotations

import os
import re
import secrets
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

from rectify.app.identity import owner_folder
from rectify.app.project_zip import MAX_STATE_BYTES, STATE_FILE
from rectify.atomic import write_bytes_atomic
from rectify.errors import RectifyError
from rectify.formats.report_json import parse_json_text

__all__ = ["AutosaveStore", "Saved", "data_root", "describe", "has_content"]

#: A signature of an autosave file: (modification time in ns, size in bytes).
Signature = tuple[int, int]


def data_root() -> Path:
    """The app's data folder: $RECTIFY_APP_DATA or ~/.cache/rectify-app."""
    return Path(os.environ.get("RECTIFY_APP_DATA") or os.path.join(os.path.expanduser("~"), ".cache", "rectify-app"))


def has_content(project: dict) -> bool:
    """Whether there is anything to lose: a photo, a point, a line, a distance or an element."""
    return any(
        f.get("photo_bytes") or f.get("rows") or f.get("lines") or f.get("distances") or f.get("elements")
        for f in project["facades"].values()
    )


def _signature(path: Path) -> Signature | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


@dataclass(frozen=True)
class Saved:
    """What :meth:`AutosaveStore.write` did: the file, its signature, and whether the project
    was given a uid of its own because newer work held its old one."""

    path: Path
    signature: Signature
    forked: bool


class AutosaveStore:
    """The autosaves of one browser identity (``owner``, a token of :mod:`rectify.app.identity`)."""

    def __init__(self, owner: str):
        self.folder = data_root() / "autosave" / owner_folder(owner)

    def path(self, uid) -> Path:
        """The file of project ``uid`` (only letters and digits of it: never a path)."""
        clean = re.sub(r"[^A-Za-z0-9]", "", str(uid or "")) or "project"
        return self.folder / f"{clean}.zip"

    def signature(self, uid) -> Signature | None:
        """The signature of project ``uid``'s autosave, None when there is none."""
        return _signature(self.path(uid))

    def write(self, project: dict, data_of, last: Signature | None) -> Saved:
        """Autosave ``project`` (``data_of(project)`` -> its zip bytes, made after a fork so that
        the zip holds the new uid). ``last`` is the signature this session wrote or restored
        last (None: it has not saved this project yet)."""
        path = self.path(project.get("uid"))
        on_disk = _signature(path)
        forked = on_disk is not None and on_disk != last
        if forked:  # newer work (another tab, a later state) holds this file: keep it
            project["uid"] = secrets.token_hex(8)
            path = self.path(project["uid"])
        self.folder.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, data_of(project))
        sig = _signature(path)
        assert sig is not None  # just written
        return Saved(path, sig, forked)

    def list(self, exclude_uid: str | None = None, limit: int | None = None) -> list[dict]:
        """This owner's autosaves, newest first: [{path, uid, mtime, size, modified
        (time.struct_time), signature, name, facades, photos (names), points}]; files that
        are no project zip are skipped."""
        out: list[dict] = []
        for p in self.folder.glob("*.zip") if self.folder.is_dir() else ():
            if p.stem == exclude_uid:
                continue
            sig = _signature(p)
            label = _label(p)
            if sig is None or label is None:
                continue
            mtime = sig[0] / 1e9
            out.append(
                {"path": p, "uid": p.stem, "mtime": mtime, "size": sig[1], "signature": sig}
                | {"modified": time.localtime(mtime)}
                | label
            )
        out.sort(key=lambda d: -d["mtime"])
        return out if limit is None else out[:limit]


def _label(path: Path) -> dict | None:
    """{name, facades, photos, points} of an autosave, None when it cannot be read."""
    try:
        with zipfile.ZipFile(path) as z, z.open(STATE_FILE) as fh:
            data = fh.read(MAX_STATE_BYTES + 1)  # more is refused unread
        state = parse_json_text(data, f"autosave {path.name}: {STATE_FILE}", "state", max_bytes=MAX_STATE_BYTES)
        if not isinstance(state.get("facades") or [], list):
            return None
        facades = [f for f in state.get("facades") or [] if isinstance(f, dict)]
        return {
            "name": str(state.get("name") or "project")[:80],
            "facades": len(facades),
            "photos": [str(f.get("photo_name"))[:60] for f in facades if f.get("photo_name")],
            "points": sum(len(f.get("rows") or []) for f in facades if isinstance(f.get("rows") or [], list)),
        }
    except (RectifyError, OSError, KeyError, ValueError, zipfile.BadZipFile, AttributeError, TypeError):
        return None


def describe(save: dict) -> str:
    """The label of an autosave in the restore box: name, photos, points and time."""
    photos = save["photos"]
    shown = ", ".join(photos[:2]) + (f" +{len(photos) - 2}" if len(photos) > 2 else "")
    k = save["facades"]
    return (
        f"{save['name']} — {k} facade{'s' if k != 1 else ''}"
        + (f" ({shown})" if shown else "")
        + f", {save['points']} point{'s' if save['points'] != 1 else ''}, saved "
        + time.strftime("%d %b %H:%M:%S", save["modified"])
    )
