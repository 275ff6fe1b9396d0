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
import zipfile
from pathlib import Path

import numpy as np
import pytest

from rectify.app import state as sup

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
#: Must match the defaults in rectify/app_session.py (OVERVIEW_PX, LOUPE_PX, zoom 10).
OVERVIEW_PX, LOUPE_PX, ZOOM = 560, 400, 10
#: Corners and edges of the sample facade: enough for a fit with redundancy 2.
CLICKED = ("T01", "T06", "T13", "T19", "T24")
COMPONENT = 'iframe[title="streamlit_image_coordinates.streamlit_image_coordinates"]'

playwright_api = pytest.importorskip(
    "playwright.sync_api",
    reason="playwright is not installed (pip install playwright; it uses Debian's chromium, no browser download)",
)
if not os.path.exists(CHROMIUM):
    pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)", allow_module_level=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def app_server_argv(port: int) -> list[str]:
    """The command that serves app.py headless on 127.0.0.1:``port`` (no file watcher, no stats)."""
    return [
        sys.executable,
        "-m",
        "streamlit",
        "run",
        str(ROOT / "app.py"),
        "--server.headless",
        "true",
        "--server.port",
        str(port),
        "--server.address",
        "127.0.0.1",
        "--browser.gatherUsageStats",
        "false",
        "--server.fileWatcherType",
        "none",
    ]


@pytest.fixture(scope="module")
def artifacts() -> Path:
    path = Path(os.environ.get("RECTIFY_TEST_ARTIFACTS") or ROOT / "tests" / "artifacts") / "browser"
    path.mkdir(parents=True, exist_ok=True)  # overwritten file by file: runs may overlap
    return path


@pytest.fixture(scope="module")
def server(artifacts, tmp_path_factory):
    port = _free_port()
    env = dict(os.environ, RECTIFY_APP_DATA=str(tmp_path_factory.mktemp("app-data")))
    log = open(artifacts / "streamlit.log", "w")
    proc = subprocess.Popen(
        app_server_argv(port),
        cwd=ROOT,
        stdout=log,
        stderr=subprocess.STDOUT,
        env=env,
    )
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
        " return !w || !/Running/i.test(w.innerText); }",
        timeout=timeout * 1000,
    )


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
    rgb = np.moveaxis(img[:3], 0, -1)[..., ::-1].copy()  # BGR for find_targets (grey conversion)
    truth = json.loads((SAMPLES / "truth.json").read_text())["targets"]
    ids = [t for t in ("T08", "T09", "T11", "T15", "T16", "T20")]
    XY = np.array([[truth[t]["X"], truth[t]["Y"]] for t in ids])
    expected_px = np.column_stack([XY[:, 0] / 0.005 - 0.5, (8 - XY[:, 1]) / 0.005 - 0.5])
    found = find_targets(rgb, expected_px, radius_px=0.1 / 0.005)
    err_m = np.hypot(*(found - expected_px).T) * 0.005
    # check points the fit never saw, 2 mm survey noise on the 5 clicked points: 1:50 tolerance
    assert err_m.max() < 0.010, dict(zip(ids, err_m.round(4)))
    (artifacts / "timing.txt").write_text(
        f"browser flow {time.monotonic() - t_start:.1f} s\ncheck-point errors (m): {dict(zip(ids, err_m.round(4)))}\n"
    )


def _flow(page, server, points, artifacts, tmp_path, W, H):
    """Upload, camera, click CLICKED in the loupe, type their X, Y, rectify, download."""
    page.goto(server)
    _wait_text(page, "Upload the photo of the facade")
    _idle(page)
    page.screenshot(path=artifacts / "01_start.png", full_page=True)

    # 1. photo and camera
    page.locator('[data-testid="stFileUploader"]').filter(has_text="Photo of the facade").locator(
        'input[type="file"]'
    ).set_input_files(SAMPLES / "facade.jpg")
    _wait_text(page, "Click the photo to place the loupe")
    _idle(page)
    page.get_by_text("Calibration file", exact=True).click()
    _idle(page)
    page.locator('[data-testid="stFileUploader"]').filter(has_text="Calibration (OpenCV").locator(
        'input[type="file"]'
    ).set_input_files(SAMPLES / "camera.json")
    _wait_text(page, r"synthetic sample camera.*f = 2200\.0 px")
    _idle(page)
    page.screenshot(path=artifacts / "02_photo_camera.png", full_page=True)

    for k, pid in enumerate(CLICKED, 1):
        row = points[pid]
        target = np.array([float(row["x_px"]), float(row["y_px"])])
        # overview: the CSS pixel over the target (the app maps it back with the same rule), no
        # wider than the overview's own width; then the enlarged pixel over it in the loupe
        box = page.frame_locator(COMPONENT).nth(0).locator("#image").bounding_box()
        assert 200 <= box["width"] <= OVERVIEW_PX + 0.5, f"overview shown {box['width']} px wide"
        lp = _mark(page, target, W, H)
        assert lp.k == ZOOM and lp.n == LOUPE_PX // ZOOM, lp
        if k == 1:
            page.screenshot(path=artifacts / "03_loupe.png", full_page=True)
        m = _wait_text(page, r"at x_px = ([\d.]+), y_px = ([\d.]+)")
        placed = np.array([float(m.group(1)), float(m.group(2))])
        assert np.all(np.abs(placed - target) <= 0.5 / ZOOM + 0.005), (pid, placed, target)
        _idle(page)
        _input(page, "Point id").fill(pid)  # exact: not "Point id of marker" (targets)
        _input(page, "X (m)").fill(row["X"])
        _input(page, "Y (m)").fill(row["Y"])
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
    # the rectified preview is the last click component of the page (elements are drawn on it)
    page.locator(COMPONENT).last.screenshot(path=artifacts / "06_rectified_preview.png")
    page.get_by_text("Report: residuals, distortion, GSD map").click()
    report = page.frame_locator('iframe[srcdoc*="Rectification report"]')
    report.get_by_role("heading", name=re.compile("GSD map")).wait_for(timeout=20000)
    page.locator('iframe[srcdoc*="Rectification report"]').screenshot(path=artifacts / "07_report.png")
    with page.expect_download() as info:
        page.get_by_role("button", name=re.compile(r"^GeoTIFF \(facade1\.tif\)")).click()
    tif = tmp_path / "facade1.tif"
    info.value.save_as(tif)


# ---------------------------------------------------------------------------- nothing changes silently
def _page(p, size=(1600, 1000)):
    browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
    page = browser.new_page(viewport={"width": size[0], "height": size[1]}, accept_downloads=True)
    return browser, page


def _run(name, artifacts, body, size=(1600, 1000)):
    """Run ``body(page)`` in a fresh browser session; a screenshot of the failure otherwise."""
    with playwright_api.sync_playwright() as p:
        browser, page = _page(p, size)
        try:
            body(page)
        except BaseException:
            page.screenshot(path=artifacts / f"failure_{name}.png", full_page=True)
            raise
        finally:
            browser.close()


def _choose(page, combobox: str, option):
    """Pick ``option`` (a name or a compiled pattern) in the select box labelled ``combobox``; a
    rerun still under way closes the list it opened, so open it again until the option shows."""
    item = page.get_by_role("option", name=option, exact=True) if isinstance(option, str) else None
    item = item or page.get_by_role("option", name=option)
    for _ in range(5):
        _idle(page)
        page.get_by_role("combobox", name=combobox).click()
        try:
            item.wait_for(timeout=3000)
            break
        except playwright_api.TimeoutError:
            continue
    item.click()


def _uploader(page, label: str):
    return page.locator('[data-testid="stFileUploader"]').filter(has_text=label).locator('input[type="file"]')


def _sample_in(page, server):
    """A session with the synthetic sample facade (14 marked points, camera) open."""
    page.goto(server)
    _wait_text(page, "Upload the photo of the facade")
    _idle(page)
    page.get_by_role("button", name="Try the synthetic sample facade").click()
    _wait_text(page, r"Verdict: PASS")
    _idle(page)


def _mark(page, target, W=2400, H=1600, overview=True):
    """Click ``target`` (photo px as displayed): on the overview first (unless the loupe is
    already there), then in the loupe at the enlarged pixel over it. Returns the loupe."""
    if overview:
        ov = page.frame_locator(COMPONENT).nth(0).locator("#image")
        box = ov.bounding_box()
        shown = (box["width"], box["height"])
        d = np.floor(sup.photo_to_display(target, shown, (W, H))[0] + 0.5)
        before = re.search(r"Loupe: \d+ × \d+ photo px from \((-?\d+), (-?\d+)\)", page.inner_text("body"))
        ov.click(position={"x": float(d[0]), "y": float(d[1])})
        if before is not None:
            page.wait_for_function("(t) => !document.body.innerText.includes(t)", arg=before.group(0), timeout=30000)
        _idle(page)
    m = _wait_text(page, r"Loupe: (\d+) × \d+ photo px from \((-?\d+), (-?\d+)\), enlarged (\d+)×")
    n, x0, y0, k = (int(m.group(i)) for i in (1, 2, 3, 4))
    lp = sup.Loupe(x0, y0, n, k)
    img = page.frame_locator(COMPONENT).nth(1).locator("#image")
    deadline = time.monotonic() + 20
    box = img.bounding_box()
    while (box is None or box["width"] < 1) and time.monotonic() < deadline:  # its frame still loading
        page.wait_for_timeout(50)
        box = img.bounding_box()
    assert round(box["width"]) == lp.size, "the loupe is shown at its own size"
    dl = np.floor(sup.photo_to_loupe(target, (lp.size, lp.size), lp)[0] + 0.5)
    assert np.all((dl >= 0) & (dl < lp.size)), f"target {target} is outside the loupe {lp}"
    img.click(position={"x": float(dl[0]), "y": float(dl[1])})
    return lp


def _mark_and_save(page, target, pid: str) -> None:
    """Mark the photo pixel ``target`` (overview, then loupe) and save it as point ``pid`` in the form."""
    _mark(page, target)
    _wait_text(page, r"at x_px = [\d.]+, y_px = [\d.]+")
    _idle(page)
    _input(page, "Point id").fill(pid)
    page.get_by_role("button", name="Save point").click()
    _wait_text(page, rf"Point {pid} saved")
    _idle(page)


def _export_points(page, tmp_path, name="export.csv") -> dict[str, dict]:
    """The complete points of the table, through the app's own Export CSV button."""
    _idle(page)
    button = page.get_by_role("button", name="Export CSV")
    deadline = time.monotonic() + 30
    while button.count() != 1 and time.monotonic() < deadline:  # a rerun still shows the old one too
        page.wait_for_timeout(100)
    with page.expect_download() as info:
        button.click()
    path = tmp_path / name
    info.value.save_as(path)
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    return {r["id"]: r for r in csv.DictReader(lines)}


def _one(page, loc, timeout: float = 30):
    """``loc`` once it matches one element (waiting while a rerun still shows the old widget beside the new)."""
    deadline = time.monotonic() + timeout
    while loc.count() != 1 and time.monotonic() < deadline:
        page.wait_for_timeout(100)
    return loc


def _input(page, label: str, timeout: float = 30):
    """The one widget labelled ``label``."""
    return _one(page, page.get_by_label(label, exact=True), timeout)


def test_loaded_project_is_what_the_widgets_show_and_keep(server, artifacts, tmp_path):
    """After loading a zip every widget shows the loaded value and the next click keeps it
    (a saved 1:20 project came back at 1:50; an open facade1 showed "No camera" and dropped the lens)."""
    from rectify.app.project_zip import project_zip_bytes

    p = sup.new_project("survey")
    p["settings"]["scale"] = "1:20"
    p["facades"]["facade1"] = sup.facade_from_files(
        "facade1", SAMPLES / "facade.jpg", SAMPLES / "facade_points.csv", SAMPLES / "camera.json"
    )
    p["current"] = "facade1"
    zpath = tmp_path / "survey.zip"
    zpath.write_bytes(project_zip_bytes(p))

    def body(page):
        page.goto(server)
        _wait_text(page, "Upload the photo of the facade")
        _idle(page)
        _uploader(page, "Load project").set_input_files(zpath)
        _wait_text(page, r"Loaded project survey")
        _idle(page)

        def shows_the_project():
            assert _input(page, "Scale 1:N").input_value() == "1:20"
            assert _input(page, "Project name").input_value() == "survey"
            assert page.get_by_role("radio", name="Calibration file").is_checked()
            _wait_text(page, r"synthetic sample camera.*f = 2200\.0 px")
            _wait_text(page, r"Design GSD\s+2\.0 mm")  # 1:20, not 1:50

        shows_the_project()
        page.screenshot(path=artifacts / "10_loaded.png", full_page=True)
        # the next interactions of any kind: a click on the overview, a widget elsewhere
        ov = page.frame_locator(COMPONENT).nth(0).locator("#image")
        ov.click(position={"x": 100, "y": 80})
        _wait_text(page, r"Loupe: \d+ × \d+ photo px")
        _idle(page)
        shows_the_project()
        _input(page, "Graphical error (mm on paper)").fill("0.2")
        _input(page, "Graphical error (mm on paper)").press("Enter")
        _idle(page)
        shows_the_project()

    _run("load", artifacts, body)


def test_point_form_saves_the_Y_it_shows(server, artifacts, tmp_path):
    """After a point saved with Enter in the Y field, the prefilled form of the next
    point (coordinates, no pixel yet) saves exactly what it shows."""
    pts = _sample_points()

    def body(page):
        page.goto(server)
        _wait_text(page, "Upload the photo of the facade")
        _idle(page)
        _uploader(page, "Photo of the facade").set_input_files(SAMPLES / "facade.jpg")
        _wait_text(page, "Click the photo to place the loupe")
        _idle(page)
        # four points with coordinates but no pixel yet: the corners of a known rectangle
        page.get_by_role("button", name="Add its 4 corners").click()
        _wait_text(page, r"Added W1-BL")
        _idle(page)
        toggle = page.get_by_text("One click per point", exact=False)
        if toggle.count():  # the form path (the one-click path is tested below)
            toggle.first.click()
            _idle(page)
        t01 = np.array([float(pts["T01"]["x_px"]), float(pts["T01"]["y_px"])])
        _mark(page, t01)
        _wait_text(page, r"at x_px = [\d.]+, y_px = [\d.]+")
        _idle(page)
        _input(page, "Point id").fill("T01")
        _input(page, "X (m)").fill(pts["T01"]["X"])
        _input(page, "Y (m)").fill(pts["T01"]["Y"])
        _input(page, "Y (m)").press("Enter")
        _wait_text(page, r"Point T01 saved")
        _idle(page)
        # a loupe click for the first rectangle corner: the form shows its id and coordinates
        _mark(page, t01 + (8, 6), overview=False)
        _wait_text(page, r"at x_px = [\d.]+, y_px = [\d.]+")
        _idle(page)
        shown = {k: _input(page, k).input_value() for k in ("Point id", "X (m)", "Y (m)")}
        assert shown == {"Point id": "W1-BL", "X (m)": "0.0000", "Y (m)": "0.0000"}, shown
        page.get_by_role("button", name="Save point").click()
        _wait_text(page, r"Point W1-BL saved")
        rows = _export_points(page, tmp_path)
        assert float(rows["W1-BL"]["X"]) == 0.0 and float(rows["W1-BL"]["Y"]) == 0.0, rows["W1-BL"]
        assert float(rows["T01"]["Y"]) == float(pts["T01"]["Y"])

    _run("form_y", artifacts, body)


def test_moving_a_check_point_keeps_its_role(server, artifacts, tmp_path):
    """Marking an existing check point again moves its pixel; its role stays."""
    pts = _sample_points()

    def body(page):
        _sample_in(page, server)
        _wait_text(page, r"redundancy 8")
        target = np.array([float(pts["T09"]["x_px"]), float(pts["T09"]["y_px"])]) + (0.3, -0.2)
        _mark_and_save(page, target, "T09")
        _wait_text(page, r"redundancy 8")
        rows = _export_points(page, tmp_path)
        assert rows["T09"]["role"] == "check"
        assert abs(float(rows["T09"]["x_px"]) - target[0]) < 0.06 and abs(float(rows["T09"]["y_px"]) - target[1]) < 0.06
        assert sum(r["role"] == "check" for r in rows.values()) == 6
        assert rows["T09"]["X"] == pts["T09"]["X"] and rows["T09"]["Y"] == pts["T09"]["Y"]

    _run("move", artifacts, body)


def test_keyboard_nudges_the_point_marked_last_and_undoes(server, artifacts, tmp_path):
    """Alt+Right moves the point marked last by 0.1 px as displayed; Alt+Z undoes it."""
    pts = _sample_points()

    def body(page):
        _sample_in(page, server)
        target = np.array([float(pts["T09"]["x_px"]), float(pts["T09"]["y_px"])])
        _mark_and_save(page, target, "T09")
        marked = float(_export_points(page, tmp_path, "marked.csv")["T09"]["x_px"])
        page.get_by_role("heading", name=re.compile("Mark points")).click()  # focus off the inputs
        page.keyboard.press("Alt+ArrowRight")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            _idle(page)
            moved = float(_export_points(page, tmp_path, "moved.csv")["T09"]["x_px"])
            if abs(moved - marked) > 0.05:
                break
        assert abs(moved - marked - 0.1) < 0.005, (marked, moved)
        page.keyboard.press("Alt+z")
        _wait_text(page, r"Undone")
        _idle(page)
        assert abs(float(_export_points(page, tmp_path, "undone.csv")["T09"]["x_px"]) - marked) < 0.005

    _run("nudge", artifacts, body)


def test_a_specification_is_named_in_the_verdict_and_the_sheet_downloads(server, artifacts, tmp_path):
    """The Specification select: the verdict says which statistic met which threshold; after
    rectifying, the facade's PDF drawing sheet is offered and is a PDF."""

    def body(page):
        _sample_in(page, server)
        _choose(page, "Specification", re.compile(r"^din18710-OGL3"))
        _wait_text(page, r"DIN 18710-1 OGL3: 1 sigma per coordinate of the check points [\d.]+ mm, within 15 mm")
        _idle(page)
        page.get_by_role("button", name="Rectify", exact=True).click()
        _wait_text(page, r"Rectified in", timeout=90)
        _idle(page)
        button = page.get_by_role("button", name=re.compile(r"^PDF drawing sheet \("))
        with page.expect_download() as info:
            button.first.click()
        path = tmp_path / "sheet.pdf"
        info.value.save_as(path)
        assert path.read_bytes().startswith(b"%PDF")
        page.screenshot(path=artifacts / "31_spec_sheet.png", full_page=True)

    _run("spec_sheet", artifacts, body)


def test_two_browsers_never_see_each_others_work_and_an_undo_survives_a_reload(server, artifacts, tmp_path):
    """Browser A edits and undoes, reloads and restores: the state before the reload. Browser B
    (another profile: no cookie of A's) on the same server is offered none of A's projects."""
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            a = browser.new_context(viewport={"width": 1600, "height": 1000}, accept_downloads=True).new_page()
            _sample_in(a, server)
            scale = a.get_by_label("Scale 1:N")
            scale.fill("1:20")
            scale.press("Enter")
            _wait_text(a, r"tolerance E_GR = 4\.0 mm")
            _idle(a)
            a.get_by_role("button", name="↶ Undo").click()
            _wait_text(a, r"Undone")
            _wait_text(a, r"tolerance E_GR = 10\.0 mm")
            _idle(a)
            a.reload()
            restore = a.get_by_role("button", name=re.compile(r"^Restore "))
            restore.first.wait_for(timeout=30000)
            assert restore.count() == 1, restore.count()
            restore.first.click()
            _wait_text(a, r"Loaded project")
            _idle(a)
            assert a.get_by_label("Scale 1:N").input_value() == "1:50"  # the undo held across the reload
            b = browser.new_context(viewport={"width": 1600, "height": 1000}).new_page()
            b.goto(server)
            _wait_text(b, "Upload the photo of the facade")
            _idle(b)
            b.wait_for_timeout(1500)
            assert b.get_by_role("button", name=re.compile(r"^Restore ")).count() == 0
            b.screenshot(path=artifacts / "32_other_browser.png", full_page=True)
        finally:
            browser.close()


def test_import_merges_after_a_preview_and_failed_uploads_change_nothing(server, artifacts, tmp_path):
    """An import merges by id after a preview and a confirm (14 points stay 14); a
    zero-byte photo and a bad calibration leave everything as it was and say why; undo; reload."""
    src = (SAMPLES / "facade_points.csv").read_text().splitlines()
    lines = src[:6]
    lines[1] = lines[1].replace("0.2985", "0.3000")  # T01's X corrected in the office
    imp = tmp_path / "five.csv"
    imp.write_text("\n".join(lines) + "\n")
    (tmp_path / "empty.jpg").write_bytes(b"")
    (tmp_path / "bad.xml").write_text("<opencv_storage><camera_matrix>nonsense</camera_matrix></opencv_storage>")

    def body(page):
        _sample_in(page, server)
        _uploader(page, "Import points").set_input_files(imp)
        _wait_text(page, r"Import five\.csv: 0 added, 1 updated \(T01\), 9 not in the file.*4 unchanged")
        _wait_text(page, r"14 points, 14 with photo position")
        page.get_by_role("button", name="Apply the import").click()
        _wait_text(page, r"Imported five\.csv")
        _idle(page)
        _wait_text(page, r"14 points, 14 with photo position")
        rows = _export_points(page, tmp_path, "after_import.csv")
        assert len(rows) == 14 and rows["T01"]["X"] == "0.3"

        _uploader(page, "Photo of the facade").set_input_files(tmp_path / "empty.jpg")
        _wait_text(page, r"Photo empty\.jpg: the file is empty \(0 bytes\); the photo in use is unchanged")
        _wait_text(page, r"facade\.jpg\*?\*?: 2400 × 1600 px")
        _wait_text(page, r"Verdict: PASS")
        _uploader(page, "Calibration (OpenCV").set_input_files(tmp_path / "bad.xml")
        _wait_text(page, r"Calibration bad\.xml: .*the calibration in use \(camera\.json\) is unchanged")
        assert "/tmp/" not in page.inner_text("body"), "a server path in a message"
        _wait_text(page, r"synthetic sample camera.*f = 2200\.0 px")
        _wait_text(page, r"Verdict: PASS")
        page.screenshot(path=artifacts / "11_failed_uploads.png", full_page=True)

        page.get_by_role("button", name="↶ Undo").click()  # the import, undone
        _wait_text(page, r"Undone")
        _idle(page)
        assert _export_points(page, tmp_path, "undone.csv")["T01"]["X"] == "0.2985"
        page.get_by_role("button", name="↷ Redo").click()
        _wait_text(page, r"Redone")
        _idle(page)
        assert _export_points(page, tmp_path, "redone.csv")["T01"]["X"] == "0.3"

        page.reload()  # a new session: the work is offered back
        restore = page.get_by_role(
            "button", name=re.compile(r"^Restore project — 2 facades")
        )  # facade1 and sample, this browser's
        restore.first.wait_for(timeout=30000)
        restore.first.click()
        _wait_text(page, r"Loaded project project")
        _wait_text(page, r"14 points, 14 with photo position")
        assert _export_points(page, tmp_path, "restored.csv")["T01"]["X"] == "0.3"

    _run("import", artifacts, body)


# ---------------------------------------------------------------------------- coordinates first, every screen size
def _saved_state(page, path) -> dict:
    """app/state.json of the project as the sidebar's *Save project* gives it now."""
    _idle(page)
    with page.expect_download() as info:
        page.get_by_role("button", name=re.compile(r"^Save project \(\.zip\)")).click()
    info.value.save_as(path)
    with zipfile.ZipFile(path) as z:
        return json.loads(z.read("app/state.json"))


def _inside(page, locator, what: str, size) -> dict:
    """The element's box, asserting that it lies wholly inside the window (nothing clipped)."""
    box = locator.bounding_box()
    assert box is not None, what
    assert box["x"] >= 0 and box["x"] + box["width"] <= size[0] + 0.5, (what, box, size)
    return box


def _overview_pixels(page) -> np.ndarray | None:
    """The overview image as the browser holds it (decoded from its data URL), RGB."""
    import base64

    import cv2

    src = page.frame_locator(COMPONENT).nth(0).locator("#image").get_attribute("src", timeout=30000) or ""
    if "," not in src:
        return None
    img = cv2.imdecode(np.frombuffer(base64.b64decode(src.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
    return None if img is None else img[..., ::-1]


def _residual_rows(page) -> int | None:
    """The rows of the residuals table (section 4), header excluded."""
    return page.evaluate(
        """() => { for (const e of document.querySelectorAll('[data-testid="stTable"]')) {
             if (e.textContent.includes('vX (mm)')) return e.querySelectorAll('tbody tr').length; } return null; }"""
    )


def _facades_row(page) -> dict:
    """The first row of section 7's table of facades, header -> cell text."""
    return page.evaluate(
        """() => { for (const t of document.querySelectorAll('[data-testid="stTable"] table')) {
             const heads = [...t.querySelectorAll('thead th')].map(e => e.textContent.trim());
             if (!heads.includes('rectified')) continue;
             const cells = [...t.querySelectorAll('tbody tr')[0].querySelectorAll('td, th')].map(e => e.textContent.trim());
             return Object.fromEntries(heads.map((h, i) => [h, cells[i]])); } return {}; }"""
    )


def _shows_the_click(page, marked: dict, pid: str, before, W=2400, H=1600, timeout: float = 60) -> None:
    """After the click that marked ``pid`` (``marked``: every point marked so far, id -> role):
    the residuals table has a row per marked point, the verdict and the quality strip give the
    redundancy of the marked control points, and the overview (``before``: its pixels before the
    click) shows a new mark at the point."""
    n_control = sum(role == "control" for role in marked.values())
    deadline = time.monotonic() + timeout
    while True:
        text = page.inner_text("body")
        rows = _residual_rows(page)
        if n_control < 4:
            ok = rows is None and f"{n_control} control point(s) marked with X, Y; 4 needed" in text
        else:
            r = 2 * n_control - 8  # a homography: 8 parameters, two equations per control point
            ok = rows == len(marked) and f"redundancy {r}" in text and f" · r = {r}" in text
        now = _overview_pixels(page)
        if ok and now is not None and before is not None and now.shape == before.shape:
            x, y = np.round(sup.photo_to_display(_xy(marked, pid), (now.shape[1], now.shape[0]), (W, H))[0]).astype(int)
            win = (slice(max(y - 6, 0), y + 7), slice(max(x - 6, 0), x + 7))
            if np.abs(now[win].astype(int) - before[win].astype(int)).mean() > 8:  # a new marker there
                return
        if time.monotonic() > deadline:
            raise AssertionError(f"after marking {pid}: residual rows {rows}, {n_control} control; the page is stale")
        page.wait_for_timeout(100)


_POINTS: dict[str, dict] = {}


def _xy(marked, pid) -> np.ndarray:
    r = _POINTS[pid]
    return np.array([float(r["x_px"]), float(r["y_px"])])


def _visible_together(page, size, *locators) -> None:
    """Each locator's box lies wholly inside the viewport (no scrolling needed to see them all)."""
    for what, loc in locators:
        box = loc.bounding_box()
        assert box is not None, what
        assert 0 <= box["x"] and box["x"] + box["width"] <= size[0] + 0.5, (what, box, size)
        assert 0 <= box["y"] and box["y"] + box["height"] <= size[1] + 0.5, (what, box, size)


_CUT_LABELS_JS = """() => {
  const CUT_SELECTOR = '[data-testid="stWidgetLabel"] p, button p, [data-testid="stCaptionContainer"] p, label p, ' +
    'button [data-testid="stMarkdownContainer"], [data-testid="stWidgetLabel"] [data-testid="stMarkdownContainer"]';
  const heads = [...document.querySelectorAll('h2, h3')];
  const top = heads.find(h => h.textContent.includes('2 · Mark points'));
  const end = heads.find(h => h.textContent.includes('3 · Points'));
  if (!top || !end) return ['section 2 not found'];
  const y0 = top.getBoundingClientRect().top, y1 = end.getBoundingClientRect().top;
  const cut = [];
  for (const e of document.querySelectorAll(CUT_SELECTOR)) {
    const r = e.getBoundingClientRect();
    if (r.top < y0 || r.top > y1 || r.width === 0) continue;
    if (e.scrollWidth > e.clientWidth + 1) cut.push(e.textContent);
  }
  return cut;
}"""


_CUT_SIDEBAR_JS = """() => {
  const CUT_SELECTOR = '[data-testid="stWidgetLabel"] p, button p, [data-testid="stCaptionContainer"] p, label p, ' +
    'button [data-testid="stMarkdownContainer"], [data-testid="stWidgetLabel"] [data-testid="stMarkdownContainer"]';
  const bar = document.querySelector('[data-testid="stSidebar"]');
  if (!bar) return ['sidebar not found'];
  const cut = [];
  for (const e of bar.querySelectorAll(CUT_SELECTOR)) {
    if (e.getBoundingClientRect().width === 0) continue;
    if (e.scrollWidth > e.clientWidth + 1) cut.push(e.textContent);
  }
  return cut;
}"""


def open_facade(page, url, photo, camera, coords, camera_text=r"f = \d+\.\d px", photo_timeout: float = 30) -> None:
    """A fresh session with the photo, its calibration (the page then shows ``camera_text``) and
    a coordinates list of 14 points without pixels, imported."""
    page.goto(url)
    _wait_text(page, "Upload the photo of the facade")
    _idle(page)
    _uploader(page, "Photo of the facade").set_input_files(photo)
    _wait_text(page, "Click the photo to place the loupe", timeout=photo_timeout)
    _idle(page)
    page.get_by_text("Calibration file", exact=True).click()
    _idle(page)
    _uploader(page, "Calibration (OpenCV").set_input_files(camera)
    _wait_text(page, camera_text)
    _idle(page)
    _uploader(page, "Import points").set_input_files(coords)
    _wait_text(page, r"Import survey\.csv: 14 added")
    page.get_by_role("button", name="Apply the import").click()
    _wait_text(page, r"14 points, 0 with photo position")
    _idle(page)


@pytest.mark.parametrize("size", [(1366, 768), (1920, 1080)], ids=["1366x768", "1920x1080"])
def test_coordinates_first_one_click_per_point(server, artifacts, tmp_path, size):
    """The surveyor's workflow: import id,X,Y,role (no pixels), mark the first four points
    (overview + loupe), then every further point with ONE click in the loupe, which the app has
    moved to the point's predicted position. After EACH click the residuals table, the verdict,
    the quality strip and the overview's marks show it (they once stayed stale for most
    clicks); the point form and the loupe are in view together, no label of section 2 is cut."""
    pts = _sample_points()
    _POINTS.update(pts)
    # the four corners first (three points of one row are nearly collinear: no fit from them)
    pts = {i: pts[i] for i in ("T01", "T06", "T19", "T24", *[i for i in pts if i not in ("T01", "T06", "T19", "T24")])}
    coords = tmp_path / "survey.csv"
    coords.write_text("id,X,Y,role\n" + "".join(f"{i},{r['X']},{r['Y']},{r['role']}\n" for i, r in pts.items()))
    tag = f"{size[0]}x{size[1]}"
    clicks_after_fourth: list[float] = []

    def body(page):
        open_facade(
            page,
            server,
            SAMPLES / "facade.jpg",
            SAMPLES / "camera.json",
            coords,
            r"synthetic sample camera.*f = 2200\.0 px",
        )
        marked: dict[str, str] = {}
        for k, pid in enumerate(pts, 1):
            _wait_text(page, rf"Next click in the loupe marks {pid} \(X ")
            target = np.array([float(pts[pid]["x_px"]), float(pts[pid]["y_px"])])
            before = _overview_pixels(page)
            t0 = time.monotonic()
            lp = _mark(page, target, overview=k <= 4)  # after the fourth: the loupe is already there
            m = _wait_text(page, rf"Point {pid} marked at \(([\d.]+), ([\d.]+)\)")
            marked[pid] = pts[pid]["role"]
            _shows_the_click(page, marked, pid, before)
            if k > 4:
                clicks_after_fourth.append(time.monotonic() - t0)
            placed = np.array([float(m.group(1)), float(m.group(2))])
            assert np.all(np.abs(placed - target) <= 0.5 / lp.k + 0.006), (pid, placed, target)
            _idle(page)
            if k == 4:
                page.screenshot(path=artifacts / f"20_{tag}_four_marked.png")
        _wait_text(page, r"14 points, 14 with photo position")
        _wait_text(page, r"Verdict: PASS")
        assert _facades_row(page)["points"] == "14"  # section 7's table, though the clicks rerun 2-4 alone
        # the layout: overview, loupe, quality strip and the point form's Save wholly visible together
        page.get_by_text("2 · Mark points").evaluate("e => e.scrollIntoView({block: 'start'})")
        page.wait_for_timeout(300)
        comps = page.locator(COMPONENT)
        strip = page.get_by_text(re.compile(r"RMSE control [\d.]+ mm · check")).first
        save = page.get_by_role("button", name="Save point")
        _visible_together(page, size, ("overview", comps.nth(0)), ("loupe", comps.nth(1)), ("strip", strip))
        _visible_together(page, size, ("Save point", save), ("Point id", _input(page, "Point id")))
        assert page.evaluate(_CUT_LABELS_JS) == [], "labels of section 2 cut"
        assert page.evaluate(_CUT_SIDEBAR_JS) == [], "labels of the sidebar cut"
        page.screenshot(path=artifacts / f"21_{tag}_marking.png")
        # the sidebar's Save holds what the screen shows, though one-clicks rerun sections 2-4 alone
        saved = _saved_state(page, tmp_path / f"saved_{tag}.zip")
        rows = {r["id"]: r for r in saved["facades"][0]["rows"]}
        assert sorted(i for i, r in rows.items() if r.get("x_px") is not None) == sorted(pts), rows
        page.get_by_role("button", name="Rectify", exact=True).click()
        _wait_text(page, r"Rectified in", timeout=90)
        _idle(page)
        page.wait_for_function(  # the page runs again once section 5 has rectified the facade
            "() => [...document.querySelectorAll('[data-testid=\"stTable\"] tbody tr')]"
            ".some(r => r.textContent.includes('facade.jpg') && r.lastElementChild.textContent.trim() === 'yes')",
            timeout=30000,
        )
        preview = page.locator(COMPONENT).nth(2)
        preview.scroll_into_view_if_needed()
        frame_box = _inside(page, preview, "rectified preview", size)
        image = _inside(page, page.frame_locator(COMPONENT).nth(2).locator("#image"), "the preview's image", size)
        assert image["x"] + image["width"] <= frame_box["x"] + frame_box["width"] + 0.5, (image, frame_box)
        page.screenshot(path=artifacts / f"22_{tag}_preview.png")
        page.screenshot(path=artifacts / f"23_{tag}_full.png", full_page=True)

    _run(f"coordinates_first_{tag}", artifacts, body, size)
    assert len(clicks_after_fourth) == 10
    with open(artifacts / "timing.txt", "a") as fh:
        fh.write(
            f"{tag}: one loupe click -> point marked and shown, median "
            f"{np.median(clicks_after_fourth):.2f} s over 10 points\n"
        )


# ---------------------------------------------------------------------------- zoom, pan, the targets panel
def _coords_session(page, server, coords, photo=SAMPLES / "facade.jpg", camera=SAMPLES / "camera.json"):
    """A fresh session with the photo, the calibration and a coordinates list (no pixels)."""
    page.goto(server)
    _wait_text(page, "Upload the photo of the facade")
    _idle(page)
    _uploader(page, "Photo of the facade").set_input_files(photo)
    _wait_text(page, "Click the photo to place the loupe", timeout=60)
    _idle(page)
    if camera is not None:
        page.get_by_text("Calibration file", exact=True).click()
        _idle(page)
        _uploader(page, "Calibration (OpenCV").set_input_files(camera)
        _wait_text(page, r"f = \d+\.\d px")
        _idle(page)
    if coords is not None:
        _uploader(page, "Import points").set_input_files(coords)
        _wait_text(page, r"Import \w+\.csv: \d+ added")
        page.get_by_role("button", name="Apply the import").click()
        _wait_text(page, r"\d+ points, 0 with photo position")
        _idle(page)


def _window(page) -> tuple[int, int, int, int]:
    m = _wait_text(page, r"overview of (\d+) × (\d+) px from \((\d+), (\d+)\), (\d+)×")
    return int(m.group(3)), int(m.group(4)), int(m.group(1)), int(m.group(2))


def test_zoom_and_pan_on_a_large_photo_marks_the_expected_pixel(server, artifacts, tmp_path):
    """On a 4800 x 3200 photo the overview zooms in (4x), a click pans the view there,
    and a point marked through the zoomed overview and the loupe lands on its photo pixel."""
    import cv2

    from rectify.app import view as vw

    W, H = 4800, 3200
    img = cv2.imread(str(SAMPLES / "facade.jpg"), cv2.IMREAD_COLOR)
    photo = tmp_path / "large.jpg"
    cv2.imwrite(str(photo), cv2.resize(img, (W, H), interpolation=cv2.INTER_CUBIC), [cv2.IMWRITE_JPEG_QUALITY, 92])
    t09 = _sample_points()["T09"]
    target = (np.array([float(t09["x_px"]), float(t09["y_px"])]) + 0.5) * 2 - 0.5  # pixel centres scaled 2x

    def body(page):
        _coords_session(page, server, None, photo=photo, camera=None)
        page.get_by_text("4×", exact=True).click()  # the overview's zoom
        win = _window(page)
        assert win[2:] == (1200, 800), win
        _idle(page)
        ov = page.frame_locator(COMPONENT).nth(0).locator("#image")
        ov.click(position={"x": 10, "y": 10})  # near the view's top-left corner: the view pans there
        deadline = time.monotonic() + 30
        while _window(page) == win and time.monotonic() < deadline:
            page.wait_for_timeout(100)
        panned = _window(page)
        assert panned[0] < win[0] and panned[1] < win[1], (win, panned)
        _idle(page)
        assert panned[0] <= target[0] < panned[0] + panned[2] and panned[1] <= target[1] < panned[1] + panned[3]
        box = ov.bounding_box()
        d = np.floor(vw.photo_to_view(target, (box["width"], box["height"]), panned)[0] + 0.5)
        ov.click(position={"x": float(d[0]), "y": float(d[1])})  # the loupe onto T09 (and the view centred)
        _wait_text(page, r"Loupe: \d+ × \d+ photo px from \((1[89]\d\d|2[01]\d\d), (9\d\d|1[0-3]\d\d)\)")
        _idle(page)
        page.screenshot(path=artifacts / "40_zoomed_overview.png")
        lp = _mark(page, target, W, H, overview=False)
        _wait_text(page, r"at x_px = [\d.]+, y_px = [\d.]+")
        _idle(page)
        _input(page, "Point id").fill("T09")
        _input(page, "X (m)").fill(t09["X"])
        _input(page, "Y (m)").fill(t09["Y"])
        page.get_by_role("button", name="Save point").click()
        _wait_text(page, r"Point T09 saved")
        rows = _export_points(page, tmp_path)
        uv = np.array([float(rows["T09"]["x_px"]), float(rows["T09"]["y_px"])])
        assert np.all(np.abs(uv - target) <= 0.5 / lp.k + 0.006), (uv, target, lp)

    _run("zoom_pan", artifacts, body, size=(1366, 768))


def test_targets_panel_stays_open_when_a_coded_dictionary_is_chosen(server, artifacts):
    """Choosing a coded dictionary must not close the "Measure all targets" panel."""

    def body(page):
        _sample_in(page, server)
        page.get_by_text("Measure all targets automatically").click()
        targets = page.get_by_role("combobox", name="Targets")
        targets.wait_for(timeout=20000)
        _choose(page, "Targets", "coded: DICT_4X4_50")
        _idle(page)
        page.wait_for_timeout(500)
        rule = _input(page, "Point id of marker")
        assert rule.is_visible() and rule.is_enabled(), "the panel closed, or the rule stayed disabled"
        assert page.get_by_role("button", name="Measure all targets").is_visible()
        rule.fill("T{id:02d}")
        rule.press("Enter")
        _idle(page)
        assert _input(page, "Point id of marker").is_visible(), "the panel closed after typing the rule"

    _run("targets_panel", artifacts, body)


def test_measure_all_targets_works_right_after_the_fourth_seed_click(server, artifacts, tmp_path):
    """After the fourth target marked by clicks, "Measure all targets" measures at once
    (no other widget touched first)."""
    pts = _sample_points()
    order = ("T01", "T06", "T19", "T24", *[i for i in pts if i not in ("T01", "T06", "T19", "T24")])
    coords = tmp_path / "survey.csv"
    coords.write_text("id,X,Y,role\n" + "".join(f"{i},{pts[i]['X']},{pts[i]['Y']},{pts[i]['role']}\n" for i in order))

    def body(page):
        _coords_session(page, server, coords)
        page.get_by_text("Measure all targets automatically").click()
        _wait_text(page, r"mark 4 more target\(s\) by hand")
        for pid in order[:4]:
            _mark(page, np.array([float(pts[pid]["x_px"]), float(pts[pid]["y_px"])]))
            _wait_text(page, rf"Point {pid} marked at")
            _idle(page)
        _one(page, page.get_by_role("button", name="Measure all targets")).click()
        m = _wait_text(page, r"Targets measured: (\d+) found, (\d+) suspect, (\d+) not found", timeout=90)
        assert int(m.group(1)) >= 10, m.group(0)
        page.screenshot(path=artifacts / "41_measured_after_four_seeds.png", full_page=True)

    _run("measure_after_seeds", artifacts, body)
