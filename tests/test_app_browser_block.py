"""The block section in a real browser (Playwright, Debian chromium): a second photo of the
facade uploaded, its points marked by clicks (view, then loupe), the block adjusted, its tie
points, mosaic preview, verdict and GeoTIFF shown; a photo that overlaps nothing and holds no
control named in the error with the work kept. The photos are rendered with the truth
(tests/app_block_scene.py), so the clicks are aimed at the true pixels through the app's own
mapping (rectify.app.state) and the marks saved in the project zip are checked against them."""

from __future__ import annotations

import json
import re
import time
import zipfile

import numpy as np
import pytest
from app_block_scene import CHECK, CONTROL, block_project, scene_files, seen_in
from test_app_browser import (  # noqa: F401  (server and artifacts are fixtures)
    COMPONENT,
    _choose,
    _idle,
    _run,
    _uploader,
    _wait_text,
    artifacts,
    server,
)

from rectify.app import state as sup
from rectify.app.project_zip import project_zip_bytes

W, H = 1200, 800


def _load(page, server, project, tmp_path) -> None:
    path = tmp_path / "block.zip"
    path.write_bytes(project_zip_bytes(project))
    page.goto(server)
    _wait_text(page, "Upload the photo of the facade")
    _idle(page)
    _uploader(page, "Load project").set_input_files(path)
    _wait_text(page, r"Loaded project block")
    _idle(page)


def _add_photo(page, k: int) -> None:
    _uploader(page, "More photos of this facade").set_input_files(scene_files()["photos"][k])
    _wait_text(page, rf"Block photo 2: p{k + 1}\.jpg \(1200 × 800 px\)")
    _idle(page)


def _column(page, text: str):
    """The innermost column holding ``text``."""
    return page.locator('[data-testid="stColumn"]').filter(has_text=text).last


def _image(page, text: str):
    img = _column(page, text).frame_locator(COMPONENT).locator("#image")
    deadline = time.monotonic() + 20
    box = img.bounding_box()
    while (box is None or box["width"] < 1) and time.monotonic() < deadline:  # its frame still loading
        page.wait_for_timeout(50)
        box = img.bounding_box()
    return img, box


def _mark(page, target) -> None:
    """Click ``target`` (photo 2 px) on the view, then in the loupe at the enlarged pixel over it."""
    view, box = _image(page, "Block photo 2:")
    d = np.floor(sup.photo_to_display(target, (box["width"], box["height"]), (W, H))[0] + 0.5)
    before = re.search(r"Block loupe: \d+ × \d+ photo px from \((-?\d+), (-?\d+)\)", page.inner_text("body"))
    view.click(position={"x": float(d[0]), "y": float(d[1])})
    if before is not None:
        page.wait_for_function("(t) => !document.body.innerText.includes(t)", arg=before.group(0), timeout=30000)
    _idle(page)
    m = _wait_text(page, r"Block loupe: (\d+) × \d+ photo px from \((-?\d+), (-?\d+)\), enlarged (\d+)×")
    n, x0, y0, k = (int(m.group(i)) for i in (1, 2, 3, 4))
    lp = sup.Loupe(x0, y0, n, k)
    img, box = _image(page, "Block loupe:")
    assert round(box["width"]) == lp.size, "the loupe is shown at its own size"
    dl = np.floor(sup.photo_to_loupe(target, (lp.size, lp.size), lp)[0] + 0.5)
    assert np.all((dl >= 0) & (dl < lp.size)), f"target {target} is outside the loupe {lp}"
    img.click(position={"x": float(dl[0]), "y": float(dl[1])})


def _saved(page, tmp_path) -> dict:
    """The app's state in the project zip the sidebar's Save button gives."""
    with page.expect_download() as info:
        page.get_by_role("button", name="Save project (.zip)").click()
    path = tmp_path / "saved.zip"
    info.value.save_as(path)
    with zipfile.ZipFile(path) as z:
        return {"state": json.loads(z.read("app/state.json")), "names": z.namelist(), "toml": z.read("project.toml")}


def test_a_second_photo_marked_by_clicks_is_adjusted_with_the_first(server, artifacts, tmp_path):
    rasterio = pytest.importorskip("rasterio")
    seen = {**seen_in(1, CONTROL, "control"), **seen_in(1, CHECK, "check")}

    def body(page):
        _load(page, server, block_project(), tmp_path)
        _add_photo(page, 1)
        _choose(page, "Point to mark (from the points table)", "C3")
        _idle(page)
        for done in ("C3", "C3, C4", "C3, C4, K1"):  # the next point is selected after each mark
            _mark(page, seen[done.split(", ")[-1]])
            _wait_text(page, f"Marked in p2.jpg: {done}$|Marked in p2.jpg: {done}\n")
            _idle(page)
        page.screenshot(path=artifacts / "block_01_marked.png", full_page=True)
        saved = _saved(page, tmp_path)
        marks = {m["id"]: (m["u"], m["v"]) for m in saved["state"]["facades"][0]["block"][0]["marks"]}
        assert set(marks) == {"C3", "C4", "K1"}
        for pid, uv in marks.items():  # to the loupe's 1/10 px, from clicks aimed at the true pixels
            assert np.hypot(*np.subtract(uv, seen[pid])) < 0.1, (pid, uv, seen[pid])
        assert "photos/wall/p2.jpg" in saved["names"] and b'image = "photos/wall/p2.jpg"' in saved["toml"]

        page.get_by_role("button", name="Adjust the block").click()
        m = _wait_text(page, r"Block adjusted in [\d.]+ s: 2 photos, (\d+) tie points .*verdict (\w+)", timeout=180)
        assert int(m.group(1)) > 30 and m.group(2) == "PASS", m.group(0)
        _idle(page)
        page.get_by_role("tab", name="p2.jpg").click()
        ties = _wait_text(page, r"p2\.jpg: (\d+) tie points \(green\)")
        assert int(ties.group(1)) > 30
        preview = page.get_by_text("Mosaic preview").locator("xpath=ancestor::*[.//img][1]").locator("img").first
        assert preview.evaluate("(i) => i.complete && i.naturalWidth > 100")
        page.screenshot(path=artifacts / "block_02_adjusted.png", full_page=True)
        with page.expect_download() as info:
            page.get_by_role("button", name="GeoTIFF (wall_block.tif)").click()
        tif = tmp_path / "wall_block.tif"
        info.value.save_as(tif)
        with rasterio.open(tif) as ds:
            assert ds.transform.a == pytest.approx(0.01) and ds.count == 4
            assert ds.bounds.left < 1.0 and ds.bounds.right > 18.0  # both photos' stretch of the wall

    _run("block_adjusted", artifacts, body, size=(1366, 768))  # the loupe beside the view, at its own size


def test_a_photo_tied_to_nothing_is_named_and_the_work_is_kept(server, artifacts, tmp_path):
    def body(page):
        _load(page, server, block_project(extra=True), tmp_path)
        _add_photo(page, 2)  # another wall: no overlap, no control
        before = _saved(page, tmp_path)
        _uploader(page, "More photos of this facade").set_input_files(scene_files()["photos"][0])  # photo 1 again
        _wait_text(page, r"Block: photo p1\.jpg: a photo of that name is already in the block of facade wall")
        _idle(page)
        assert _saved(page, tmp_path)["state"]["facades"] == before["state"]["facades"]
        page.get_by_role("button", name="Adjust the block").click()
        line = _wait_text(page, r"Block: photo p3: no path of ties to the control[^\n]*", timeout=180).group(0)
        assert "measure 4 more control point(s) in it" in line and "/tmp" not in line
        _wait_text(page, "Nothing was written and the photos, marks and points are as they were")
        _idle(page)
        assert "Traceback" not in page.inner_text("body")
        page.screenshot(path=artifacts / "block_03_refused.png", full_page=True)
        after = _saved(page, tmp_path)
        a, b = after["state"]["facades"][0], before["state"]["facades"][0]
        assert a == b, {k: (a.get(k), b.get(k)) for k in set(a) | set(b) if a.get(k) != b.get(k)}
        assert "photos/wall/p3.jpg" in after["names"]
        _wait_text(page, r"Block photo 2: p3\.jpg")  # still in the block, to be replaced or removed

    _run("block_refused", artifacts, body, size=(1600, 1200))
