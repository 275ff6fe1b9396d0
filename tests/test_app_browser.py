"""The app in a real browser: photo -> points clicked in the loupe -> GeoTIFF download.

Starts ``streamlit run app.py`` on 127.0.0.1 and drives Debian's Chromium with
Playwright (no browser download: ``executable_path=/usr/bin/chromium``). Click positions
are computed from the sample's known target pixels through the app's own mapping
functions (rectify.app.state), so the test proves the whole chain: displayed pixel ->
photo pixel -> loupe -> point -> fit -> raster. Screenshots of the main screens go to
``tests/artifacts/browser/`` (or $RECTIFY_TEST_ARTIFACTS).
"""
from __future__ import annotations

import csv
import json
import os
import re
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from rectify.app import state as sup

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
#: Must match the defaults in rectify/app_session.py (OVERVIEW_PX, LOUPE_PX, zoom 10).
OVERVIEW_PX, LOUPE_PX, ZOOM = 560, 400, 10
#: Corners and edges of the sample facade: enough for a fit with redundancy 2.
CLICKED = ("T01", "T06", "T13", "T19", "T24")
COMPONENT = 'iframe[title="streamlit_image_coordinates.streamlit_image_coordinates"]'

playwright_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed "
                                     "(pip install playwright; it uses Debian's chromium, no browser download)")
if not os.path.exists(CHROMIUM):
    pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)", allow_module_level=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def artifacts() -> Path:
    path = Path(os.environ.get("RECTIFY_TEST_ARTIFACTS") or ROOT / "tests" / "artifacts") / "browser"
    path.mkdir(parents=True, exist_ok=True)   # overwritten file by file: runs may overlap
    return path


@pytest.fixture(scope="module")
def server(artifacts):
    port = _free_port()
    log = open(artifacts / "streamlit.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "streamlit", "run", str(ROOT / "app.py"), "--server.headless", "true",
         "--server.port", str(port), "--server.address", "127.0.0.1", "--browser.gatherUsageStats", "false",
         "--server.fileWatcherType", "none"],
        cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 40
        while True:
            try:
                with urllib.request.urlopen(url + "/_stcore/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                log.flush()
                pytest.fail("streamlit did not start:\n" + (artifacts / "streamlit.log").read_text()[-3000:])
            time.sleep(0.3)
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


def _sample_points() -> dict[str, dict]:
    with open(SAMPLES / "facade_points.csv", newline="") as fh:
        return {r["id"]: r for r in csv.DictReader(fh)}


def _wait_text(page, pattern: str, timeout: float = 30):
    """The first match of ``pattern`` (regex) in the page's text, waiting for it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = re.search(pattern, page.inner_text("body"))
        if m:
            return m
        page.wait_for_timeout(150)
    raise AssertionError(f"{pattern!r} did not appear in the page")


def _idle(page, timeout: float = 60):
    """Wait until Streamlit has finished the current run."""
    page.wait_for_timeout(250)
    page.wait_for_function(
        "() => { const w = document.querySelector('[data-testid=\"stStatusWidget\"]');"
        " return !w || !/Running/i.test(w.innerText); }", timeout=timeout * 1000)


def test_photo_to_geotiff_in_browser(server, artifacts, tmp_path):
    rasterio = pytest.importorskip("rasterio")
    from affine import Affine

    from rectify.synthetic import find_targets

    t_start = time.monotonic()
    points = _sample_points()
    W, H = 2400, 1600
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1600, "height": 3200}, accept_downloads=True)
        try:
            _flow(page, server, points, artifacts, tmp_path, W, H)
        except BaseException:
            page.screenshot(path=artifacts / "failure.png", full_page=True)
            raise
        finally:
            browser.close()
    tif = tmp_path / "facade1.tif"

    with rasterio.open(tif) as ds:
        assert ds.driver == "GTiff"
        assert (ds.width, ds.height) == (2400, 1600)
        assert ds.transform.almost_equals(Affine.translation(0, 8) @ Affine.scale(0.005, -0.005), precision=1e-9)
        img = ds.read()
    rgb = np.moveaxis(img[:3], 0, -1)[..., ::-1].copy()    # BGR for find_targets (grey conversion)
    truth = json.loads((SAMPLES / "truth.json").read_text())["targets"]
    ids = [t for t in ("T08", "T09", "T11", "T15", "T16", "T20")]
    XY = np.array([[truth[t]["X"], truth[t]["Y"]] for t in ids])
    expected_px = np.column_stack([XY[:, 0] / 0.005 - 0.5, (8 - XY[:, 1]) / 0.005 - 0.5])
    found = find_targets(rgb, expected_px, radius_px=0.1 / 0.005)
    err_m = np.hypot(*(found - expected_px).T) * 0.005
    # check points the fit never saw, 2 mm survey noise on the 5 clicked points: 1:50 tolerance
    assert err_m.max() < 0.010, dict(zip(ids, err_m.round(4)))
    (artifacts / "timing.txt").write_text(f"browser flow {time.monotonic() - t_start:.1f} s\n"
                                          f"check-point errors (m): {dict(zip(ids, err_m.round(4)))}\n")


def _flow(page, server, points, artifacts, tmp_path, W, H):
    """Upload, camera, click CLICKED in the loupe, type their X, Y, rectify, download."""
    page.goto(server)
    _wait_text(page, "Upload the photo of the facade")
    _idle(page)
    page.screenshot(path=artifacts / "01_start.png", full_page=True)

    # 1. photo and camera
    page.locator('[data-testid="stFileUploader"]').filter(has_text="Photo of the facade") \
        .locator('input[type="file"]').set_input_files(SAMPLES / "facade.jpg")
    _wait_text(page, "Click the photo to place the loupe")
    _idle(page)
    page.get_by_text("Calibration file", exact=True).click()
    _idle(page)
    page.locator('[data-testid="stFileUploader"]').filter(has_text="Calibration (OpenCV") \
        .locator('input[type="file"]').set_input_files(SAMPLES / "camera.json")
    _wait_text(page, r"synthetic sample camera.*f = 2200\.0 px")
    _idle(page)
    page.screenshot(path=artifacts / "02_photo_camera.png", full_page=True)

    overview = page.frame_locator(COMPONENT).nth(0).locator("#image")
    loupe_img = page.frame_locator(COMPONENT).nth(1).locator("#image")
    for k, pid in enumerate(CLICKED, 1):
        row = points[pid]
        target = np.array([float(row["x_px"]), float(row["y_px"])])
        # overview: the CSS pixel over the target (the app maps it back with the same rule)
        box = overview.bounding_box()
        shown = (round(box["width"]), round(box["height"]))
        assert shown[0] == OVERVIEW_PX, f"overview shown {shown[0]} px wide, expected {OVERVIEW_PX}"
        d = np.round(sup.photo_to_display(target, shown, (W, H))[0])
        overview.click(position={"x": float(d[0]), "y": float(d[1])})
        centre = sup.display_to_photo(d, shown, (W, H))[0]
        lp = sup.loupe_window(centre, (W, H), n=LOUPE_PX // ZOOM, k=ZOOM)
        _wait_text(page, rf"Loupe: {lp.n} × {lp.n} photo px from \({lp.x0}, {lp.y0}\)")
        _idle(page)
        if k == 1:
            page.screenshot(path=artifacts / "03_loupe.png", full_page=True)
        # loupe: the enlarged pixel over the target, to 1/ZOOM photo px
        box = loupe_img.bounding_box()
        assert round(box["width"]) == lp.size
        dl = np.round(sup.photo_to_loupe(target, (lp.size, lp.size), lp)[0])
        loupe_img.click(position={"x": float(dl[0]), "y": float(dl[1])})
        m = _wait_text(page, r"at x_px = ([\d.]+), y_px = ([\d.]+)")
        placed = np.array([float(m.group(1)), float(m.group(2))])
        assert np.all(np.abs(placed - target) <= 0.5 / ZOOM + 0.005), (pid, placed, target)
        _idle(page)
        page.get_by_label("Point id").fill(pid)
        page.get_by_label("X (m)").fill(row["X"])
        page.get_by_label("Y (m)").fill(row["Y"])
        page.get_by_role("button", name="Save point").click()
        _wait_text(page, rf"{k} points, {k} with photo position and X, Y")
        _idle(page)

    verdict = _wait_text(page, r"Verdict: (PASS|FAIL)")
    assert verdict.group(1) == "PASS"
    page.screenshot(path=artifacts / "04_quality.png", full_page=True)

    # 2. rectify on a fixed extent: the raster grid is then known exactly
    ext = page.get_by_label("Extent x0, y0, x1, y1 (m, empty: automatic)")
    ext.fill("0, 0, 12, 8")
    ext.press("Enter")
    _idle(page)
    page.get_by_role("button", name="Rectify", exact=True).click()
    _wait_text(page, r"Rectified in", timeout=60)
    _idle(page)
    page.get_by_text("Downloads", exact=True).scroll_into_view_if_needed()
    page.screenshot(path=artifacts / "05_rectified.png", full_page=True)
    page.locator('[data-testid="stImage"]').last.screenshot(path=artifacts / "06_rectified_preview.png")
    page.get_by_text("Report: residuals, distortion, GSD map").click()
    report = page.frame_locator('iframe[srcdoc*="Rectification report"]')
    report.get_by_role("heading", name=re.compile("GSD map")).wait_for(timeout=20000)
    page.locator('iframe[srcdoc*="Rectification report"]').screenshot(path=artifacts / "07_report.png")
    with page.expect_download() as info:
        page.get_by_role("button", name=re.compile(r"^GeoTIFF \(facade1\.tif\)")).click()
    tif = tmp_path / "facade1.tif"
    info.value.save_as(tif)
