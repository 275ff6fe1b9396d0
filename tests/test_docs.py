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
    text = open(os.path.join(ROOT, "docs", "ARCHITECTURE.md"), encoding="utf-8").read()
    paths = set(re.findall(r"`(rectify/[\w/.]*|app\.py)`", text))
    # a bare module name in the table of rooms is one of the package's root
    bare = set(re.findall(r"`(\w+\.py)`", text)) - {"app.py"}
    assert len(paths) + len(bare) > 20
    missing = sorted(p for p in paths if not os.path.exists(os.path.join(ROOT, p)))
    missing += sorted(m for m in bare if not os.path.exists(os.path.join(ROOT, "rectify", m)))
    assert not missing, missing


def test_no_citation_outside_the_repository_and_no_issue_history():
    bad = []
    for path in _package_sources():
        for k, line in enumerate(open(path, encoding="utf-8"), 1):
            if "DESIGN.md" in line or re.search(r"\bissues? \d+", line, re.IGNORECASE):
                bad.append(f"{os.path.relpath(path, ROOT)}:{k}: {line.strip()}")
    assert not bad, "\n".join(bad)
