"""Epochs in a real browser (Playwright with Debian chromium, no mock): the sample facade is
rectified, a later photo of it with a planted change (rendered through the sample's own
camera from another viewpoint) is registered to that plan, the swipe, blink and side by side
views show, the change polygon is in the review, one polygon is discarded and another gets a
note, and the reviewed GeoJSON downloaded holds exactly that; a photo of another facade gets
the library's refusal line and leaves the project as it was. Helpers and the server fixture
are those of tests/test_app_browser.py."""

from __future__ import annotations

import dataclasses
import io
import json
import re
import sys
import zipfile

import cv2
import numpy as np
import pytest
from test_app_browser import (  # noqa: F401  (server and artifacts are fixtures)
    CHROMIUM,
    CHROMIUM_ARGS,
    SAMPLES,
    _choose,
    _idle,
    _run,
    _sample_in,
    _uploader,
    _wait_text,
    artifacts,
    playwright_api,
    server,
)

from rectify import synthetic as S

#: The planted change: a patch of lost render, facade metres (X0, Y0, X1, Y1).
CHANGE = (5.0, 3.0, 6.2, 3.8)
LATER = (1200, 800)  # half the sample's size: the sample's camera, resized


def _sample_scene():
    sys.path.insert(0, str(SAMPLES))
    try:
        import make_sample
    finally:
        sys.path.remove(str(SAMPLES))
    return make_sample


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    """later.jpg: the sample facade from 10° right of it with CHANGE painted on, through the
    sample's lens at half its size; other.jpg: another facade through the same lens."""
    ms = _sample_scene()
    d = tmp_path_factory.mktemp("epoch-photos")
    tex, _ = ms.build()
    img = tex.image.copy()
    ppm, top = tex.px_per_m, tex.height_m
    x0, y0, x1, y1 = CHANGE
    cv2.rectangle(
        img, (int(x0 * ppm), int((top - y1) * ppm)), (int(x1 * ppm), int((top - y0) * ppm)), (40, 60, 200), -1
    )
    changed = dataclasses.replace(tex, image=img)
    _, shot = S.oblique_scene(
        -10.0, 3.0, 0.0, 12.0, 8.0, image_size=LATER, distortion=ms.LENS, focal=ms.FOCAL, fill=0.86, texture=changed
    )
    cv2.imwrite(str(d / "later.jpg"), shot.render(changed, supersample=1), [cv2.IMWRITE_JPEG_QUALITY, 92])
    other = S.facade_texture(9.0, 6.5, 120.0, seed=11)
    _, s2 = S.oblique_scene(
        -10.0, 4.0, 0.0, 9.0, 6.5, image_size=LATER, distortion=ms.LENS, focal=ms.FOCAL, texture=other
    )
    cv2.imwrite(str(d / "other.jpg"), s2.render(other, supersample=1), [cv2.IMWRITE_JPEG_QUALITY, 92])
    return d


def _download(page, name_pattern: str, path):
    button = page.get_by_role("button", name=re.compile(name_pattern))
    button.first.wait_for(timeout=30000)
    with page.expect_download() as info:
        button.first.click()
    info.value.save_as(path)
    return path


def _state(page, path) -> tuple[dict, list[str]]:
    """(app/state.json, member names) of the project as the sidebar's Save button gives it."""
    _idle(page)
    _download(page, r"^Save project \(\.zip\)", path)
    with zipfile.ZipFile(path) as z:
        return json.loads(z.read("app/state.json")), sorted(z.namelist())


def _rectify_sample(page, server):
    _sample_in(page, server)
    page.get_by_role("button", name="Rectify", exact=True).click()
    _wait_text(page, r"Rectified in", timeout=90)
    _idle(page)


def _register(page, photo):
    """Upload the later photo (again when a rerun of the page dropped it) and press Register."""
    page.get_by_text("Epochs: compare with an earlier plan").scroll_into_view_if_needed()
    enabled = (
        "() => [...document.querySelectorAll('button')].some(b => b.innerText.trim() === 'Register' && !b.disabled)"
    )
    for _ in range(3):
        _uploader(page, "Later photo (same facade, another day)").set_input_files(photo)
        _idle(page)
        try:
            page.wait_for_function(enabled, timeout=15000)
            break
        except playwright_api.TimeoutError:
            continue
    page.get_by_role("button", name="Register", exact=True).click()


def _review_cell(page, row: int, col: int):
    """Select the review table's cell (row, column counted from 0). The grid is a canvas: its
    first cell of the row is clicked (35 px rows under a 35 px header) until its accessible
    table says it is selected, and the keyboard moves to the column."""
    grid = page.locator('[data-testid="stDataFrame"]').filter(
        has=page.locator('th[role="columnheader"]', has_text=re.compile(r"^keep$"))
    )
    grid.scroll_into_view_if_needed()
    selected = grid.locator('td[aria-selected="true"]')
    for _ in range(5):
        grid.click(position={"x": 30, "y": 36 + 35 * row + 17})
        page.wait_for_timeout(400)
        if selected.count() == 1 and selected.get_attribute("id") == f"glide-cell-0-{row}":
            break
    for _ in range(col):
        page.keyboard.press("ArrowRight")
        page.wait_for_timeout(50)
    page.wait_for_timeout(300)
    assert selected.get_attribute("id") == f"glide-cell-{col}-{row}", selected.get_attribute("id")
    return grid


def test_register_a_later_photo_compare_review_and_download(server, artifacts, photos, tmp_path):
    def body(page):
        _rectify_sample(page, server)
        page.get_by_text("Epochs: compare with an earlier plan").scroll_into_view_if_needed()
        _register(page, photos / "later.jpg")
        m = _wait_text(page, r"Registered to sample: (\d+) of (\d+) ties.*?(\d+) change polygons", timeout=120)
        assert int(m.group(1)) >= 50, m.group(0)
        _idle(page)
        # swipe: the slider moves the split line
        _wait_text(page, r"Swipe at 50 %: plan \| later photo")
        _idle(page)
        page.screenshot(path=artifacts / "41_epoch_swipe.png", full_page=True)
        before = page.locator('[data-testid="stImage"] img').last.get_attribute("src")
        thumb = page.get_by_role("slider", name=re.compile("Swipe"))
        thumb.focus()
        page.wait_for_timeout(300)
        for _ in range(5):
            page.keyboard.press("ArrowRight")
            page.wait_for_timeout(100)
        m = _wait_text(page, r"Swipe at (5[1-9]|[6-9]\d) %: plan")
        _idle(page)
        assert int(m.group(1)) > 50, m.group(0)
        assert page.locator('[data-testid="stImage"] img').last.get_attribute("src") != before  # a new picture
        # blink: a CSS animation that chromium runs (the later raster's opacity alternates)
        page.get_by_text("Blink", exact=True).click()
        later = page.locator("img.rectify-blink-later")
        later.wait_for(timeout=30000)
        assert page.locator("div.rectify-blink img").count() == 2
        assert later.evaluate("e => getComputedStyle(e).animationName") == "rectify-blink"
        seen = set()
        for _ in range(12):
            seen.add(later.evaluate("e => getComputedStyle(e).opacity"))
            page.wait_for_timeout(200)
        assert seen == {"0", "1"}, seen
        page.screenshot(path=artifacts / "42_epoch_blink.png", full_page=True)
        # side by side
        page.get_by_text("Side by side", exact=True).click()
        _wait_text(page, r"Later photo, registered")
        assert page.get_by_text("Plan", exact=True).count() >= 1
        page.screenshot(path=artifacts / "43_epoch_side_by_side.png", full_page=True)
        # the review: the planted change is a polygon whose centroid lies in it
        report = json.loads(_download(page, r"^JSON report \(later\.report\.json\)", tmp_path / "r.json").read_text())
        assert "/tmp/" not in json.dumps(report) and "rectify-app-" not in json.dumps(report)
        polys = report["change"]["polygons"]
        x0, y0, x1, y1 = CHANGE
        inside = [p for p in polys if x0 < p["centroid"][0] < x1 and y0 < p["centroid"][1] < y1]
        assert len(inside) == 1 and inside[0]["area_m2"] > 0.5 * (x1 - x0) * (y1 - y0), polys
        found = inside[0]["id"]
        others = [p["id"] for p in polys if p["id"] != found]
        assert others, "the scene's edges give more than one polygon to review"
        gone = others[0]
        rows = {p["id"]: i for i, p in enumerate(polys)}
        cells = page.locator('[data-testid="stDataFrame"] td[role="gridcell"]')
        assert cells.filter(has_text=re.compile(rf"^{found}$")).count() == 1  # the review lists it
        # discard one (its keep box), add a note to the planted change
        _review_cell(page, rows[gone], 6)
        page.keyboard.press("Space")
        _idle(page)
        _review_cell(page, rows[found], 7)
        page.keyboard.press("Enter")  # opens the cell's editor
        editor = page.locator("#portal textarea")
        editor.wait_for(timeout=10000)
        editor.fill("render lost")
        editor.press("Enter")
        _idle(page)
        _wait_text(page, rf"Epoch downloads \({len(polys) - 1} of {len(polys)} change polygons kept\)")
        page.screenshot(path=artifacts / "44_epoch_review.png", full_page=True)
        gj = json.loads(
            _download(
                page, r"^reviewed changes GeoJSON \(later\.reviewed\.geojson\)", tmp_path / "c.geojson"
            ).read_text()
        )
        props = {f["properties"]["id"]: f["properties"] for f in gj["features"]}
        assert gone not in props and found in props and len(props) == len(polys) - 1
        assert props[found]["note"] == "render lost" and props[found]["layer"] == "CHANGE"
        _download(page, r"^GeoTIFF \(later\.tif\)", tmp_path / "later.tif")
        assert (tmp_path / "later.tif").read_bytes()[:4] in (b"II*\x00", b"MM\x00*")
        dxf = _download(page, r"^reviewed changes DXF \(later\.reviewed\.dxf\)", tmp_path / "c.dxf").read_text()
        assert "CHANGE" in dxf and "PLAN_IMAGE" in dxf
        # the review is project data: in the saved project, and one Undo takes the note back
        state, names = _state(page, tmp_path / "p.zip")
        ep = next(f for f in state["facades"] if f["id"] == "sample")["epoch"]
        assert ep["plan"] == "sample" and ep["review"][gone]["keep"] is False
        assert ep["review"][found] == {"keep": True, "note": "render lost"}
        assert any(n.startswith("epochs/sample/photo/") for n in names)
        page.get_by_role("button", name="↶ Undo").click()
        _wait_text(page, r"Undone")
        _wait_text(page, rf"Epoch downloads \({len(polys) - 1} of {len(polys)} change polygons kept\)")
        state, _ = _state(page, tmp_path / "p2.zip")
        ep = next(f for f in state["facades"] if f["id"] == "sample")["epoch"]
        assert ep["review"][found]["note"] == "" and ep["review"][gone]["keep"] is False

    _run("epochs", artifacts, body, size=(1600, 1200))


def test_a_photo_of_another_facade_is_refused_and_the_project_is_unchanged(server, artifacts, photos, tmp_path):
    def body(page):
        _rectify_sample(page, server)
        before = _state(page, tmp_path / "before.zip")
        _register(page, photos / "other.jpg")
        m = _wait_text(page, r"Register: ([^\n]+)", timeout=120)
        line = m.group(1)
        assert re.match(r"other\.jpg: \d+ tie points with the plan, at least \d+ are needed", line), line
        assert "/tmp/" not in page.inner_text("body") and "Traceback" not in page.inner_text("body")
        _wait_text(page, r"Registration refused")
        _idle(page)
        page.screenshot(path=artifacts / "45_epoch_refused.png", full_page=True)
        assert page.get_by_text(re.compile(r"^Registered to")).count() == 0
        after = _state(page, tmp_path / "after.zip")
        assert after == before  # state.json and the archive's files: nothing of the refused photo

    _run("epoch_refused", artifacts, body, size=(1600, 1200))


def test_an_uploaded_plan_archive_is_a_plan(server, artifacts, photos, tmp_path):
    """The plan as an upload: the sample's report and GeoTIFF zipped (as the rectify section
    downloads them), the same later photo registered to it."""

    def body(page):
        _rectify_sample(page, server)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as z:
            for name, pattern in (
                ("sample.report.json", r"^JSON report \(sample\.report\.json\)"),
                ("sample.tif", r"^GeoTIFF \(sample\.tif\)"),
            ):
                z.writestr(name, _download(page, pattern, tmp_path / name).read_bytes())
        (tmp_path / "plan.zip").write_bytes(buf.getvalue())
        _choose(page, "Plan: the earlier photo-plane", re.compile("an uploaded plan"))
        _idle(page)
        _uploader(page, "Plan archive").set_input_files(tmp_path / "plan.zip")
        _idle(page)
        _register(page, photos / "later.jpg")
        _wait_text(page, r"Registered to plan\.zip: \d+ of \d+ ties", timeout=120)
        _idle(page)
        state, names = _state(page, tmp_path / "p.zip")
        ep = next(f for f in state["facades"] if f["id"] == "sample")["epoch"]
        assert ep["plan"] == "plan.zip" and ep["plan_upload"]["name"] == "plan.zip"
        assert "epochs/sample/plan_upload/plan.zip" in names
        np.testing.assert_equal(len(ep["review"]) >= 1, True)

    _run("epoch_upload", artifacts, body, size=(1600, 1200))
