"""A session's work folder on the server: made, bounded, and removed (plain, no Streamlit).

Each browser session works in a folder of its own under the system's temporary folder
(the decoded uploads, the outputs it offers for download, what a project archive
unpacks). The folder is removed when the session ends (:meth:`Workspace.remove`, called
by a finaliser when the session's state is dropped, or when the server stops), and any
folder a stopped or crashed server left behind is removed by the next one
(:func:`sweep_orphans`). What one session may hold there is bounded
($RECTIFY_APP_SESSION_MB, default :data:`DEFAULT_SESSION_MB`): an archive that would unpack
beyond it is refused before anything is written.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
import weakref
from pathlib import Path

__all__ = ["Workspace", "sweep_orphans", "session_budget_bytes", "DEFAULT_SESSION_MB"]

#: What one session may hold on the server's disk by default, MB.
DEFAULT_SESSION_MB = 4096
PREFIX = "rectify-app-"
MARKER = ".rectify-session"
#: A folder without a readable marker is left alone until it is this old (seconds).
UNMARKED_AGE_S = 24 * 3600


def session_budget_bytes() -> int:
    """The bound on one session's work folder, bytes ($RECTIFY_APP_SESSION_MB or the default)."""
    try:
        mb = float(os.environ.get("RECTIFY_APP_SESSION_MB") or DEFAULT_SESSION_MB)
    except ValueError:
        mb = DEFAULT_SESSION_MB
    return int(max(mb, 1.0) * (1 << 20))


def _folder_bytes(path: Path) -> int:
    total = 0
    for root, _dirs, files in os.walk(path):
        for name in files:
            try:
                total += os.lstat(os.path.join(root, name)).st_size
            except OSError:
                pass
    return total


class Workspace:
    """The work folder of one session. ``path``: the folder (str); it is removed when this
    object is collected or the process exits, or by :meth:`remove`."""

    def __init__(self, root: str | None = None):
        self.path = tempfile.mkdtemp(prefix=PREFIX, dir=root)
        Path(self.path, MARKER).write_text(str(os.getpid()))
        self._finalizer = weakref.finalize(self, shutil.rmtree, self.path, True)

    def used_bytes(self) -> int:
        """What the folder holds now, bytes."""
        return _folder_bytes(Path(self.path))

    def budget_left(self) -> int:
        """How much more this session may write, bytes (0 when it is over its bound)."""
        return max(session_budget_bytes() - self.used_bytes(), 0)

    def remove(self) -> None:
        """Remove the folder now (idempotent)."""
        self._finalizer()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def sweep_orphans(root: str | None = None, now: float | None = None) -> list[str]:
    """Remove the work folders under ``root`` (the temporary folder) whose server process is
    gone; return them. A folder of a running server, or one without a marker younger than
    :data:`UNMARKED_AGE_S`, is kept."""
    base = Path(root or tempfile.gettempdir())
    now = time.time() if now is None else now
    removed = []
    for path in base.glob(PREFIX + "*"):
        if not path.is_dir() or path.is_symlink():
            continue
        try:
            pid = int(Path(path, MARKER).read_text().strip())
            orphan = pid != os.getpid() and not _alive(pid)
        except (OSError, ValueError):
            try:
                orphan = now - path.stat().st_mtime > UNMARKED_AGE_S
            except OSError:
                continue
        if orphan:
            shutil.rmtree(path, ignore_errors=True)
            removed.append(str(path))
    return removed
