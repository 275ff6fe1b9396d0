"""The block section of the app (rectify.app.ui.block) under Streamlit's AppTest: a seeded
block is adjusted with the button, a refusal is shown as the library's line with the work
kept. Clicks on the photos are the browser tests' (tests/test_app_browser_block.py)."""

from __future__ import annotations

import copy
import os
import re
import tempfile
from pathlib import Path

import pytest

pytest.importorskip("streamlit")
from app_block_scene import block_project, photo_bytes, seeded_block_project  # noqa: E402
from streamlit.testing.v1 import AppTest  # noqa: E402

from rectify.app import block as ab  # noqa: E402
from rectify.app.history import snapshot  # noqa: E402

os.environ.setdefault("RECTIFY_APP_DATA", tempfile.mkdtemp(prefix="rectify-app-data-"))
APP = str(Path(__file__).resolve().parents[1] / "app.py")


def _texts(at) -> str:
    parts = []
    for kind in ("markdown", "success", "error", "warning", "info", "caption"):
        parts += [str(e.value) for e in getattr(at, kind)]
    return "\n".join(parts)


def _run(project: dict) -> AppTest:
    at = AppTest.from_file(APP, default_timeout=180)
    at.session_state["rectify_project"] = project
    at.run()
    assert not at.exception, [e.message for e in at.exception]
    return at


def _adjust(at) -> AppTest:
    next(b for b in at.button if b.label == "Adjust the block").click()
    at.run()
    assert not at.exception, [e.message for e in at.exception]
    return at


def test_a_seeded_block_is_adjusted_and_shown():
    p = seeded_block_project()
    at = _run(p)
    assert "Block photo 2: **p2.jpg** (1200 × 800 px)" in _texts(at)
    at = _adjust(at)
    ok = " ".join(str(s.value) for s in at.success)
    assert "Block adjusted" in ok and "2 photos" in ok and "verdict PASS" in ok, ok
    res = at.session_state["rectify_results"]["wall#block"]
    assert {"wall_block.tif", "wall_block.jpg", "wall_block.block.png", "wall_block.report.json"} <= set(res["files"])
    assert res["preview"] is not None and res["picture"] is not None
    assert len(res["views"]) == 2 and len(res["views"][1]["ties"]) > 30
    assert [t.label for t in at.tabs][-2:] == ["p1.jpg", "p2.jpg"]
    assert any(d.label.startswith("GeoTIFF (wall_block.tif)") for d in at.get("download_button"))
    assert re.search(r"p2\.jpg: \d+ tie points \(green\), residuals median 0\.\d\d px", _texts(at))
    # an edit after the adjustment says so; a mark and the photo are removed with their buttons
    next(b for b in at.button if b.label == "Remove mark").click()  # the first mark: C3
    at.run()
    assert "changed since this adjustment" in _texts(at)
    marks = at.session_state["rectify_project"]["facades"]["wall"]["block"][0]["marks"]
    assert [m["id"] for m in marks] == ["C4", "K1"]
    next(b for b in at.button if b.label == "Remove photo p2.jpg from the block").click()
    at.run()
    assert at.session_state["rectify_project"]["facades"]["wall"]["block"] == []
    assert "wall#block" not in at.session_state["rectify_results"]
    assert "Add at least one more photo" in _texts(at)


def test_an_unconnected_photo_is_named_and_the_work_kept():
    p = block_project(extra=True)
    f = p["facades"]["wall"]
    name, data = photo_bytes(2)
    ab.add_photo(f, name, data, (1200, 800, 1))
    at = _run(p)
    before = copy.deepcopy(snapshot(at.session_state["rectify_project"]))
    at = _adjust(at)
    errors = [str(e.value) for e in at.error]
    assert any(e.startswith("Block: photo p3: no path of ties to the control") for e in errors), errors
    assert snapshot(at.session_state["rectify_project"]) == before
    assert not any("/tmp" in e or "Traceback" in e for e in errors)
