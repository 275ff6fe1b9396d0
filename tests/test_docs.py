"""docs/: the architecture page names only modules that exist, and the package's docstrings cite
nothing outside the repository and carry no issue history."""

from __future__ import annotations

import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _package_sources():
    for folder, _, files in os.walk(os.path.join(ROOT, "rectify")):
        for f in files:
            if f.endswith(".py"):
                yield os.path.join(folder, f)
    yield os.path.join(ROOT, "app.py")


def test_architecture_names_existing_paths():
    """Every path in backquotes exists; a bare module name (``text.py``) exists in the
    package root or in a folder named on the same line (``rectify/formats/``)."""
    text = open(os.path.join(ROOT, "docs", "ARCHITECTURE.md"), encoding="utf-8").read()
    missing, named = [], 0
    for line in text.splitlines():
        paths = re.findall(r"`(rectify/[\w/.]*|app\.py)`", line)
        folders = ["rectify"] + [p.rstrip("/") for p in paths if p.endswith("/")]
        for path in paths:
            named += 1
            if not os.path.exists(os.path.join(ROOT, path)):
                missing.append(path)
        for module in set(re.findall(r"`(\w+\.py)`", line)) - {"app.py"}:
            named += 1
            if not any(os.path.isfile(os.path.join(ROOT, f, module)) for f in folders):
                missing.append(f"{module} (in {', '.join(folders)})")
    assert named > 40
    assert not missing, missing


def test_no_citation_outside_the_repository_and_no_issue_history():
    bad = []
    for path in _package_sources():
        for k, line in enumerate(open(path, encoding="utf-8"), 1):
            if "DESIGN.md" in line or re.search(r"\bissues? \d+", line, re.IGNORECASE):
                bad.append(f"{os.path.relpath(path, ROOT)}:{k}: {line.strip()}")
    assert not bad, "\n".join(bad)
