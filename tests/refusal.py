"""How a refused input must end, shared by the hardening and fuzz tests.

:func:`run_cli` runs the ``rectify`` command in-process (click's CliRunner) with every
Python warning recorded ("always", so a warning already shown elsewhere in the session is
not missed); :func:`assert_refused` checks the ending the issue asks for: exit 2, one line
on stderr that names the file, no traceback, no warning.
"""

from __future__ import annotations

import hashlib
import os
import re
import warnings
from pathlib import Path

from helpers import invoke

from rectify.cli import cli

_FOREIGN_WARNING = re.compile(r"[A-Z]\w*Warning\b|^WARNING\b|^\w+:\d+: ")


def run_cli(*args):
    """(click Result, [warning messages]) of ``rectify ARGS``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = invoke(cli, *args)
    return result, [f"{w.category.__name__}: {w.message}" for w in caught]


def assert_clean(result, caught, codes=(0, 2)) -> None:
    """Exit code in ``codes``, no traceback or warning line, an error is one line."""
    text = result.output + result.stderr
    assert result.exit_code in codes, (result.exit_code, text, result.exception)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise AssertionError(f"uncaught {type(result.exception).__name__}: {result.exception}")
    assert "Traceback" not in text
    assert not caught, caught
    # Python warnings (UserWarning, RuntimeWarning ...) and logging's WARNING lines; rectify's
    # own "warning: ..." lines about the result are part of its output
    assert not [ln for ln in text.splitlines() if _FOREIGN_WARNING.search(ln)], text
    if result.exit_code == 2:
        # click's own usage errors (an option value of the wrong type) too: one line
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("rectify: error: "), result.stderr


def assert_refused(args, file, *fragments) -> str:
    """``rectify ARGS`` exits 2 with one stderr line naming ``file`` and holding ``fragments``."""
    result, caught = run_cli(*args)
    assert_clean(result, caught, codes=(2,))
    line = result.stderr.strip()
    assert line.startswith("rectify: error: "), line
    assert os.path.basename(str(file)) in line, line
    for fragment in fragments:
        assert fragment in line, (fragment, line)
    return line


def tree_digest(root) -> dict[str, str]:
    """{relative path: sha256} of every file under ``root`` (inputs must stay unchanged)."""
    root = Path(root)
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }
