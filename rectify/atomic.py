"""Write outputs under a temporary name and rename them into place.

An interrupted run (exception, Ctrl-C, a full disk) must never leave a half-written
GeoTIFF or report where a user or a CAD program would take it for a finished one
(docs/ARCHITECTURE.md, "Conventions"). Every writer of rectify therefore writes to a
temporary file in the *same folder* as the target -- so that the final
``os.replace`` is an atomic rename on one file system -- and renames it only
when the write has succeeded.

    with atomic_path("out/facade.tif") as tmp:
        write_something(tmp)          # any library that takes a file name
    # here out/facade.tif exists and is complete; on an exception it was not touched

The temporary name keeps the target's extension (``.facade.tif.3f9a1c.tmp.tif``)
because some libraries pick a format from it, and starts with a dot so that file
browsers and globbing (``*.tif``) skip it. GDAL may leave a PAM sidecar
(``<tmp>.aux.xml``) beside the temporary file; it is moved or removed with it.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator

from rectify.errors import OutputError, RectifyError

#: Sidecar suffixes that libraries may create next to a file they write (GDAL PAM).
SIDECARS = (".aux.xml",)


def _temp_name(path: str) -> str:
    folder, name = os.path.split(path)
    ext = os.path.splitext(name)[1]
    return os.path.join(folder, f".{name}.{secrets.token_hex(4)}.tmp{ext}")


def _remove_quietly(path: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.remove(path)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Yield a temporary file name beside ``path``; rename it to ``path`` on success.

    Parameters
    ----------
    path : str or PathLike -- the final file name. Its folder must exist.

    Yields
    ------
    str -- a fresh, empty, exclusively created file in the same folder, with the same
    extension and the permissions a normal ``open(path, "w")`` would give (umask).
    The caller may overwrite, truncate or delete-and-recreate it.

    On normal exit the temporary file replaces ``path`` atomically (an existing file
    is overwritten); a sidecar ``<tmp>.aux.xml`` becomes ``<path>.aux.xml``. On any
    exception (including KeyboardInterrupt) the temporary file and its sidecars are
    removed, ``path`` is left untouched, and the exception propagates.

    Raises
    ------
    OutputError -- the folder does not exist or is not writable, or the rename fails.
    """
    path = os.fspath(path)
    folder = os.path.dirname(path) or "."
    if not os.path.isdir(folder):
        raise OutputError(f"cannot write {path}: the folder {folder} does not exist; create it first")
    tmp = _temp_name(path)
    try:
        # O_EXCL: never share a temp file with a concurrent writer; mode 0o666 & ~umask
        # gives the final file ordinary permissions (mkstemp would make it 0600).
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        os.close(fd)
    except OSError as exc:
        raise OutputError(
            f"cannot write {path}: {exc.strerror or exc}; check the folder's permissions and free space"
        ) from exc
    try:
        yield tmp
        if not os.path.exists(tmp):
            raise OutputError(f"cannot write {path}: the writer removed its temporary file {tmp}")
        os.replace(tmp, path)
    except BaseException as exc:
        _remove_quietly(tmp)
        for ext in SIDECARS:
            _remove_quietly(tmp + ext)
        if isinstance(exc, OSError) and not isinstance(exc, RectifyError):
            raise OutputError(
                f"cannot write {path}: {exc.strerror or exc}; check the folder's permissions and free space"
            ) from exc
        raise
    for ext in SIDECARS:
        if os.path.exists(tmp + ext):
            os.replace(tmp + ext, path + ext)
        else:
            # A stale sidecar from an older version of the file would now be wrong.
            _remove_quietly(path + ext)


def write_bytes_atomic(path: str | os.PathLike, data: bytes | bytearray | memoryview) -> str:
    """Write ``data`` to ``path`` atomically; return ``path`` as str."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
    return os.fspath(path)


def write_text_atomic(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> str:
    """Write ``text`` to ``path`` atomically (no newline translation); return ``path``."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding=encoding, newline="") as fh:
            fh.write(text)
    return os.fspath(path)
