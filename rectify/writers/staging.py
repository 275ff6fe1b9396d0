"""Output folders that survive kills, symbolic links and a second run: staging, install, lock.

A run writes a whole set of outputs (a facade's raster, view, DXF and reports; a 3D model)
into a hidden staging folder ``.partial-XXXX`` beside its final place and moves the set in
only when it is complete (:func:`install`), so an interrupted or failed run leaves the
folder as it was. What it deletes is only what it wrote itself (:func:`own_output`):

- a file of the previous set, named ``<stem>.*`` or ``<stem>_*``, a regular file (never
  through a symbolic link), in the real folder;
- staging folders of an earlier, killed run (:func:`remove_leftovers`), under the lock;
- a folder that should be a real one but is a symbolic link is refused
  (:func:`real_subfolder`), so nothing is written or deleted where the link leads.

:class:`OutputLock` takes ``OUT/.rectify.lock`` (``fcntl.flock``) for the whole run, so two
batches never write to one output folder at the same time.

``ACTIVE`` holds the staging folders this process has open; a signal handler that must
exit at once removes them with :func:`remove_active` (see rectify.batch.pool).
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import stat
import tempfile
import time

from rectify.errors import OutputError, RectifyError, SettingsError
from rectify.formats.report_json import read_report

STAGING_PREFIX = ".partial-"
LOCK_FILE = ".rectify.lock"
#: Staging folders this process has created and not yet removed.
ACTIVE: set[str] = set()


class OutputBusyError(SettingsError):
    """Another rectify run holds the output folder's lock."""


# ---------------------------------------------------------------------------- folders
def real_subfolder(parent: str, name: str) -> str:
    """``parent/name`` as a real folder (created when absent). OutputError when it is a
    symbolic link or not a folder: the batch never writes or deletes through a link."""
    path = os.path.join(parent, name)
    try:
        os.mkdir(path)
    except FileExistsError:
        pass
    except OSError as err:
        raise OutputError(f"cannot create the folder {path}: {err.strerror or err}") from None
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        raise OutputError(
            f"{path} is a symbolic link; rectify writes only into real folders inside "
            f"{parent}: remove the link (its target is left alone)"
        )
    if not stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{path} is a file, not a folder; move it away so that the outputs can go there")
    return path


def own_output(name, stem: str) -> bool:
    """Whether ``name`` (read back from a state file or an old report) can be one of the
    outputs named after ``stem``: a plain name ``<stem>.*`` or ``<stem>_*``, nothing hidden."""
    return (
        isinstance(name, str)
        and name == os.path.basename(name)
        and not name.startswith(".")
        and name not in (os.curdir, os.pardir)
        and "\x00" not in name
        and (name.startswith(stem + ".") or name.startswith(stem + "_"))
    )


def remove_own_file(folder: str, name: str) -> None:
    """Delete ``folder/name`` when it is a regular file (a link, folder or other thing is
    left alone); a missing file is fine."""
    path = os.path.join(folder, name)
    try:
        if stat.S_ISREG(os.lstat(path).st_mode):
            os.remove(path)
    except FileNotFoundError:
        pass


def _remove_tree(path: str) -> None:
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if stat.S_ISDIR(st.st_mode):
        shutil.rmtree(path, ignore_errors=True)  # rmtree never follows links inside
    else:
        with contextlib.suppress(OSError):
            os.remove(path)


def _stage_owner_alive(name: str) -> bool:
    """Whether the process that made the staging folder ``name`` (``.partial-<pid>-...``)
    still runs; False for a name without a pid."""
    pid = name[len(STAGING_PREFIX) :].split("-", 1)[0]
    if not pid.isdigit():
        return False
    if int(pid) == os.getpid():
        return True
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return int(pid) > 0
    return True


def remove_leftovers(folder: str, *, only_dead: bool = False) -> None:
    """Remove the staging folders an interrupted run left in ``folder`` (a real folder).

    only_dead : remove only those whose process is gone (for a writer without the lock,
    ``rectify image``, which must not remove a concurrent run's folder)."""
    try:
        names = os.listdir(folder)
    except OSError:
        return
    for name in names:
        if name.startswith(STAGING_PREFIX) and not (only_dead and _stage_owner_alive(name)):
            _remove_tree(os.path.join(folder, name))


# ---------------------------------------------------------------------------- staging
def new_stage(folder: str) -> str:
    """A fresh staging folder ``.partial-<pid>-XXXX`` inside ``folder``, registered in
    :data:`ACTIVE`."""
    stage = tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=folder)
    ACTIVE.add(stage)
    return stage


def drop_stage(stage: str) -> None:
    _remove_tree(stage)
    ACTIVE.discard(stage)


def remove_active() -> None:
    """Remove every staging folder of this process (called on the way out of a signal)."""
    for stage in list(ACTIVE):
        drop_stage(stage)


def staged_files(stage: str) -> list[str]:
    """The names of the regular files written into ``stage`` (hidden temporaries left out)."""
    return sorted(
        n for n in os.listdir(stage) if not n.startswith(".") and stat.S_ISREG(os.lstat(os.path.join(stage, n)).st_mode)
    )


def install(stage: str, folder: str, stem: str, old_files=()) -> list[str]:
    """Move every file of ``stage`` into ``folder``, then delete the files of the previous
    set (``old_files``) that this set does not have and that are :func:`own_output` of
    ``stem``. Returns the installed names."""
    names = staged_files(stage)
    for name in names:
        os.replace(os.path.join(stage, name), os.path.join(folder, name))
    for name in old_files:
        if own_output(name, stem) and name not in names:
            remove_own_file(folder, name)
    return names


def previous_outputs(folder: str, stem: str) -> list[str]:
    """The files of the set an earlier run wrote into ``folder``, as its
    ``<stem>.report.json`` lists them (``raster.files``); [] when there is none."""
    path = os.path.join(folder, f"{stem}.report.json")
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            return []
        files = read_report(path).files
    except (OSError, RectifyError):  # not a report rectify wrote: no files of its set are known
        return []
    return [n for n in files if own_output(n, stem)]


@contextlib.contextmanager
def staged_outputs(out_dir: str, stem: str):
    """``with staged_outputs(OUT, stem) as stage:`` write a whole set into ``stage``; on
    success it is installed into ``OUT`` (:func:`install`) and the files of an earlier
    run's set that this one does not have are removed; on any exception ``OUT`` is left as
    it was -- an ``OUT`` (and its parents) that this call created is removed again, so a
    failed run leaves no new folder. Staging folders of killed runs (their process gone)
    are removed first."""
    folder = os.path.abspath(os.fspath(out_dir))
    created = _missing_folders(folder)
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as err:
        _remove_empty(created)
        raise OutputError(f"cannot create the output folder {folder}: {err.strerror or err}") from None
    installed = False
    try:
        remove_leftovers(folder, only_dead=True)
        stage = new_stage(folder)
        try:
            yield stage
            install(stage, folder, stem, previous_outputs(folder, stem))
            installed = True
        finally:
            drop_stage(stage)
    finally:
        if not installed:
            _remove_empty(created)


def _missing_folders(folder: str) -> list[str]:
    """The folders of the absolute path ``folder`` that do not exist yet, deepest first:
    those ``os.makedirs`` will create."""
    missing = []
    while not os.path.lexists(folder):
        missing.append(folder)
        parent = os.path.dirname(folder)
        if parent == folder:
            break
        folder = parent
    return missing


def _remove_empty(folders: list[str]) -> None:
    """Remove ``folders`` (deepest first) this run created, each only while it is empty: a
    failed run leaves no new output folder, and never removes what another process put there."""
    for path in folders:
        try:
            os.rmdir(path)
        except OSError:
            return


# ---------------------------------------------------------------------------- lock
class OutputLock:
    """``with OutputLock(out_dir, wait=False):`` -- the one rectify run writing to
    ``out_dir``. A second run gets :class:`OutputBusyError` naming the holder's pid, or
    with ``wait`` blocks until the first is done. The lock is ``fcntl.flock`` on
    ``OUT/.rectify.lock`` (released by the kernel when its holder dies, even by SIGKILL);
    on systems without ``fcntl`` there is no lock."""

    def __init__(self, out_dir: str, wait: bool = False, *, poll_s: float = 0.2):
        self.out_dir, self.wait, self.poll_s = out_dir, wait, poll_s
        self.path = os.path.join(out_dir, LOCK_FILE)
        self.fd: int | None = None

    def _holder(self) -> str:
        try:
            with open(self.path, encoding="ascii", errors="replace") as fh:
                text = fh.read(32).strip()
        except OSError:
            return "pid unknown"
        return f"pid {text}" if text.isdigit() else "pid unknown"

    def __enter__(self) -> OutputLock:
        try:
            import fcntl  # POSIX only: without it there is no lock (Windows)
        except ImportError:
            return self
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
        try:
            fd = os.open(self.path, flags, 0o644)
        except OSError as err:
            raise OutputError(f"cannot create the lock file {self.path}: {err.strerror or err}") from None
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError as err:
                if err.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    os.close(fd)
                    raise OutputError(f"cannot lock {self.path}: {err.strerror or err}") from None
                if not self.wait:
                    holder = self._holder()
                    os.close(fd)
                    raise OutputBusyError(
                        f"another rectify batch is writing to {self.out_dir} ({holder}); wait for it or pass --wait"
                    ) from None
                time.sleep(self.poll_s)  # polled, so that Ctrl-C stops the wait at once
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, 0)
            os.close(self.fd)  # closing releases the flock
            self.fd = None
