"""A facade's key and its state file: what makes a facade (or the model) up to date.

The **key** of a facade is a SHA-256 over the content of its inputs (photos, points files,
calibration files; preset names), every setting that affects its outputs (the effective
raster and solve settings, extent, points frame) and the rectify version
(:func:`facade_inputs`, :func:`facade_key`). ``OUTDIR/<id>/.rectify-state.json`` holds the
key of the outputs in that folder, their sizes, and the content hashes of the inputs (so an
unchanged photo is not read again); a facade is **up to date** when its state file holds
its key and every output it lists still exists with the recorded size (:func:`up_to_date`).
The state file is removed before new outputs are moved in and written last, atomically
(:func:`install_outputs`), so an interrupted or failed facade has none and is redone.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import os
import stat
from dataclasses import asdict

from rectify import __version__
from rectify.atomic import write_text_atomic
from rectify.batch.entries import FacadeEntry, Project
from rectify.errors import InputFileError, RectifyError
from rectify.formats.report_json import read_json_file, read_report
from rectify.writers import staging

STATE_FILE = ".rectify-state.json"
RACY_NS = 3_000_000_000  # 3 s: coarser than any common file system's timestamps (FAT: 2 s)


# ---------------------------------------------------------------------------- key
def _sha256_file(path: str, cache: dict | None = None, seen: dict | None = None) -> str:
    """SHA-256 hex of a file's content.

    cache : {"hashed_at_ns": int, "files": {path: [size, mtime_ns, sha256]}} from the
        facade's previous state file. A file whose size and modification time are those
        recorded is not read again (a large survey would otherwise read every photo on
        every run just to find it unchanged) -- unless it was modified less than
        :data:`RACY_NS` before it was hashed: it may have changed again within the file
        system's timestamp resolution without a new mtime ("racily clean", as git says).
    seen : filled with {path: [size, mtime_ns, sha256]} for this run's state file
    """
    try:
        st = os.stat(path)
        files = (cache or {}).get("files") or {}
        old = files.get(path) if isinstance(files, dict) else None
        hashed_at = (cache or {}).get("hashed_at_ns")
        if (
            isinstance(old, list)
            and len(old) == 3
            and old[:2] == [st.st_size, st.st_mtime_ns]
            and isinstance(hashed_at, int)
            and st.st_mtime_ns < hashed_at - RACY_NS
        ):
            digest = str(old[2])
        else:
            with open(path, "rb") as fh:
                digest = hashlib.file_digest(fh, "sha256").hexdigest()
    except OSError as err:
        raise InputFileError(f"{path}: cannot read ({err.strerror or err})") from None
    if seen is not None:
        seen[path] = [st.st_size, st.st_mtime_ns, digest]
    return digest


def facade_inputs(project: Project, facade: FacadeEntry, cache: dict | None = None, seen: dict | None = None) -> dict:
    """The plain data the facade key is computed from: content hashes of its files (see
    :func:`_sha256_file` for ``cache`` and ``seen``), its effective settings, the version."""
    s = project.settings
    raster = project.raster_settings(facade)
    digest = lambda path: _sha256_file(path, cache, seen)  # noqa: E731
    photos = []
    for p in facade.photos:
        cam = project.camera(p.camera)
        photos.append(
            {
                "image": digest(p.image),
                "points": digest(p.points) if p.points else None,
                # The photo's path is in its report, so a moved photo changes the outputs.
                "image_path": p.image,
                "points_path": p.points,
                "camera": None if cam is None else (f"preset:{cam.preset}" if cam.preset else digest(cam.file)),
                "points_frame": p.points_frame or s.points_frame,
                **(
                    {"coords": digest(p.coords), "targets": p.targets, "seed": digest(p.seed) if p.seed else None}
                    if p.coords
                    else {}
                ),
            }
        )
    three_d: dict[str, object] = {
        k: digest(v)
        for k, v in (("mesh", facade.mesh), ("cloud", facade.cloud), ("planes", facade.planes), ("plan", facade.plan))
        if v
    }
    if facade.surface is not None:
        three_d["surface"] = asdict(facade.surface)
    return {
        "rectify_version": __version__,
        "facade": facade.id,
        "raster": asdict(raster),
        "solve": asdict(project.solve_settings(facade)),
        "blend": facade.blend,
        "photos": photos,
        **three_d,
    }


def facade_key(inputs: dict) -> str:
    """SHA-256 hex of :func:`facade_inputs` (canonical JSON)."""
    text = json.dumps(inputs, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


# ---------------------------------------------------------------------------- state
def read_state(facade_dir: str) -> dict | None:
    """The facade's state file as a dict, or None when absent or unreadable."""
    try:
        state = read_json_file(os.path.join(facade_dir, STATE_FILE), "state")
    except (OSError, RectifyError):
        return None
    return state if isinstance(state, dict) else None


def _state_matches(folder: str, key: str, stem: str) -> dict | None:
    """The state of ``folder`` when it holds ``key`` and every output it lists is one of
    ``stem``'s (a state file is data read back from disk: see staging.own_output) and still
    exists as a regular file with its recorded size; else None."""
    if os.path.islink(folder):
        return None
    state = read_state(folder)
    if not state or state.get("key") != key or not isinstance(state.get("files"), dict):
        return None
    for name, size in state["files"].items():
        try:
            st = os.lstat(os.path.join(folder, name))
            if not staging.own_output(name, stem) or not stat.S_ISREG(st.st_mode) or st.st_size != size:
                return None
        except (OSError, ValueError):
            return None
    return state


def up_to_date(facade_dir: str, key: str, stem: str) -> dict | None:
    """The stored facade report when the facade's outputs were made from ``key`` and are all
    still there (see :func:`_state_matches`); None when it must be (re)done."""
    if _state_matches(facade_dir, key, stem) is None:
        return None
    try:
        return read_report(os.path.join(facade_dir, f"{stem}.report.json")).data
    except (OSError, RectifyError):
        return None


def remove_state(facade_dir: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.remove(os.path.join(facade_dir, STATE_FILE))


def install_outputs(stage: str, facade_dir: str, stem: str, key: str, hashes: dict | None = None) -> list[str]:
    """Move every file of ``stage`` into ``facade_dir``, drop outputs of the previous run
    that this run did not make (only regular files named after ``stem``: see
    :func:`rectify.writers.staging.install`), and write the state file last. Returns the names."""
    old = read_state(facade_dir) or {}
    old_files = old.get("files") if isinstance(old.get("files"), dict) else {}
    remove_state(facade_dir)  # from here until the end, the folder is not "up to date"
    names = staging.install(stage, facade_dir, stem, old_files)
    state = {
        "key": key,
        "rectify_version": __version__,
        "written": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "files": {n: os.path.getsize(os.path.join(facade_dir, n)) for n in names},
    }
    if hashes:
        state["hashes"] = hashes
    write_text_atomic(os.path.join(facade_dir, STATE_FILE), json.dumps(state, indent=2) + "\n")
    return names
