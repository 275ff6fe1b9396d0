"""A session's work folder: made, bounded and removed (rectify.app.workspace)."""

from __future__ import annotations

import gc
import io
import os
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from rectify.app.project_zip import load_project_zip
from rectify.app.workspace import MARKER, UNMARKED_AGE_S, Workspace, session_budget_bytes, sweep_orphans
from rectify.errors import InputFileError


def test_the_folder_goes_with_the_session(tmp_path):
    ws = Workspace(str(tmp_path))
    path = Path(ws.path)
    (path / "out.tif").write_bytes(b"x" * 1000)
    assert path.is_dir() and ws.used_bytes() >= 1000
    del ws
    gc.collect()
    assert not path.exists()
    ws = Workspace(str(tmp_path))
    ws.remove()
    ws.remove()  # twice is harmless
    assert not Path(ws.path).exists()


def test_a_stopped_servers_folders_are_swept(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    gone = tmp_path / "rectify-app-gone"
    gone.mkdir()
    (gone / MARKER).write_text(dead.stdout.strip())
    (gone / "big.bin").write_bytes(b"0" * 10_000)
    live = Workspace(str(tmp_path))
    young = tmp_path / "rectify-app-unmarked"
    young.mkdir()
    old = tmp_path / "rectify-app-old"
    old.mkdir()
    os.utime(old, (time.time() - UNMARKED_AGE_S - 60,) * 2)
    other = tmp_path / "someone-else"
    other.mkdir()
    removed = sweep_orphans(str(tmp_path))
    assert sorted(removed) == sorted([str(gone), str(old)])
    assert Path(live.path).is_dir() and young.is_dir() and other.is_dir()


def test_an_archive_beyond_the_sessions_bound_is_refused_unwritten(tmp_path, monkeypatch):
    monkeypatch.setenv("RECTIFY_APP_SESSION_MB", "1")
    assert session_budget_bytes() == 1 << 20
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("photos/a.raw", os.urandom(3 << 20))  # 3 MB a photo does not compress
        z.writestr("project.toml", "[project]\nname = 'x'\n")
    ws = Workspace(str(tmp_path))
    dest = Path(ws.path) / "load"
    with pytest.raises(InputFileError, match=r"unpacks to 3 MB, more than the 1 MB this session may still hold"):
        load_project_zip(buf.getvalue(), dest, max_bytes=ws.budget_left())
    assert not any(p.is_file() for p in dest.rglob("*"))
