"""The one reader of small text input files: size-capped, UTF-8 (BOM removed), line-numbered.

Every input format that is text (points and lines CSV, QGIS .points, GeoJSON, camera
calibrations, project TOML) reads its file through here, so that all of them refuse the
same things the same way, with the file named:

- a missing file, a folder, a file without read permission: :class:`InputFileError`;
- a file larger than the cap, checked before reading (the app may run on a server, and a
  photo given as a points file should not be read into memory): ``content_error``;
- a binary file (a NUL byte) or text that is not UTF-8: ``content_error``.

``content_error`` is :class:`InputFileError` unless a format has always reported these as
bad content of its own kind (points and lines CSV: :class:`~rectify.errors.PointsError`).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from rectify.errors import InputFileError, RectifyError

#: Largest text input accepted (bytes): far above any real points, lines, camera or project
#: file, so a bigger one is the wrong file and is refused unread.
MAX_TEXT_BYTES = 20_000_000

_LINE_BREAK = re.compile(r"\r\n|\r|\n")


def excerpt(text: str, limit: int = 24, *, quote: bool = True) -> str:
    """A short, escaped quotation of ``text`` for an error message: its ``ascii()`` repr
    (control and non-ASCII characters escaped; without the quotes when ``quote`` is
    false), cut to ``limit`` characters with "...". A message may quote a file that was
    not what it was meant to be (a system file given as points), so it never shows more
    of it than this."""
    text = str(text)
    cut = ascii(text[:limit])
    return (cut if quote else cut[1:-1]) + ("..." if len(text) > limit else "")


def _size(n: int) -> str:
    return f"{n / 1e6:.0f} MB" if n >= 1e6 else f"{n} bytes"


def read_capped_bytes(
    path: str | os.PathLike,
    kind: str,
    *,
    max_bytes: int = MAX_TEXT_BYTES,
    content_error: type[RectifyError] = InputFileError,
    hint: str = "",
) -> bytes:
    """The bytes of a file of at most ``max_bytes``, or an error naming the file.

    kind : what the file should be, for messages ("points", "camera calibration" ...)
    hint : what to give instead, appended to the message for a missing file, a folder or
        a binary file
    The size is checked before reading, and again while reading (a pipe or a file that
    grows has no trustworthy size).
    """
    p = Path(os.fspath(path))
    name = str(p)
    tail = f"; {hint}" if hint else ""
    too_large = f"too large for a {kind} file (limit {_size(max_bytes)}); check that this is the right file"
    try:
        if p.is_dir():
            raise InputFileError(f"{name}: is a folder, not a {kind} file{tail or '; give the file itself'}")
        size = p.stat().st_size
        if size > max_bytes:
            raise content_error(f"{name}: {_size(size)} is {too_large}")
        with open(p, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except FileNotFoundError:
        raise InputFileError(f"{name}: {kind} file not found (no such file); check the path{tail}") from None
    except PermissionError:
        raise InputFileError(f"{name}: no permission to read the {kind} file") from None
    except RectifyError:
        raise
    except OSError as err:
        raise InputFileError(f"{name}: cannot read the {kind} file ({err.strerror or err})") from None
    if len(data) > max_bytes:
        raise content_error(f"{name}: more than {_size(max_bytes)} to read, {too_large}")
    return data


def decode_text(
    data: bytes,
    name: str,
    kind: str,
    *,
    content_error: type[RectifyError] = InputFileError,
    latin1_fallback: bool = False,
    hint: str = "",
) -> str:
    """UTF-8 text of ``data`` with a byte-order mark removed.

    latin1_fallback : read text that is not UTF-8 as Latin-1 (spreadsheets on Windows save
        CSV so) instead of refusing it
    Raises ``content_error`` for binary data (a NUL byte) or, without the fallback, text
    that is not UTF-8.
    """
    tail = f"; {hint}" if hint else ""
    if b"\x00" in data:
        raise content_error(f"{name}: is a binary file, not a text {kind} file{tail}")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        if latin1_fallback:
            return data.decode("latin-1")
        raise content_error(
            f"{name}: is not UTF-8 text (byte {err.start}), so not a {kind} file; save it as UTF-8"
        ) from None


def read_text(
    path: str | os.PathLike,
    kind: str,
    *,
    max_bytes: int = MAX_TEXT_BYTES,
    content_error: type[RectifyError] = InputFileError,
    latin1_fallback: bool = False,
    hint: str = "",
) -> str:
    """The text of a capped UTF-8 file (:func:`read_capped_bytes` then :func:`decode_text`)."""
    data = read_capped_bytes(path, kind, max_bytes=max_bytes, content_error=content_error, hint=hint)
    return decode_text(
        data, str(Path(os.fspath(path))), kind, content_error=content_error, latin1_fallback=latin1_fallback, hint=hint
    )


def numbered_lines(text: str, comment: str | None = "#") -> list[tuple[int, str]]:
    """[(line number from 1, line)] of ``text`` without blank lines and, unless ``comment``
    is None, lines starting with it (after spaces). Any of \\r\\n, \\r, \\n ends a line."""
    return [
        (i, t)
        for i, t in enumerate(_LINE_BREAK.split(text), start=1)
        if t.strip() and not (comment and t.strip().startswith(comment))
    ]


def read_numbered_lines(
    path: str | os.PathLike,
    kind: str,
    *,
    max_bytes: int = MAX_TEXT_BYTES,
    content_error: type[RectifyError] = InputFileError,
    latin1_fallback: bool = False,
    hint: str = "",
    comment: str | None = "#",
) -> tuple[str, str, list[tuple[int, str]]]:
    """(file name, whole text, numbered lines) of a capped text file (:func:`numbered_lines`)."""
    text = read_text(
        path, kind, max_bytes=max_bytes, content_error=content_error, latin1_fallback=latin1_fallback, hint=hint
    )
    return str(Path(os.fspath(path))), text, numbered_lines(text, comment)
