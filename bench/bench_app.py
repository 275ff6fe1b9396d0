"""The app in a real browser: how long a click in the loupe takes until the residuals show it.

Starts ``streamlit run app.py`` (its own port, autosaves in a temporary folder) and drives
Debian's Chromium with Playwright, as tests/test_app_browser.py does. On the synthetic
sample's coordinates list it marks the 14 points as a surveyor does and times, for each
click, the span from the click to the page showing the marked point and the quality strip
(the run finished).
Prints medians and writes nothing else. Not a test: nothing asserts a time.

    .venv/bin/python bench/bench_app.py [--size 1366x768]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from playwright.sync_api import sync_playwright  # noqa: E402
from test_app_browser import (  # noqa: E402
    CHROMIUM,
    CHROMIUM_ARGS,
    COMPONENT,
    _free_port,
    _idle,
    _mark,
    _sample_points,
    _uploader,
    _wait_text,
)


def start_server(data_dir: str):
    port = _free_port()
    env = dict(os.environ, RECTIFY_APP_DATA=data_dir)
    proc = subprocess.Popen(
        [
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
            "--server.fileWatcherType",
            "none",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url + "/_stcore/health", timeout=2):
                return proc, url
        except OSError:
            time.sleep(0.3)
    proc.kill()
    raise SystemExit("streamlit did not start")


def run(size: tuple[int, int], tmp: Path) -> dict:
    """The coordinates-first path on the sample: import id,X,Y,role, mark the four corners
    (overview + loupe), then time each single loupe click on the remaining ten points."""
    pts = _sample_points()
    order = ["T01", "T06", "T19", "T24"] + [i for i in pts if i not in ("T01", "T06", "T19", "T24")]
    coords = tmp / "survey.csv"
    coords.write_text("id,X,Y,role\n" + "".join(f"{i},{pts[i]['X']},{pts[i]['Y']},{pts[i]['role']}\n" for i in order))
    proc, url = start_server(str(tmp / "data"))
    out = {"overview + loupe (first four points)": [], "one loupe click (points 5-14)": []}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            page.goto(url)
            _wait_text(page, "Upload the photo of the facade")
            _idle(page)
            _uploader(page, "Photo of the facade").set_input_files(ROOT / "samples" / "facade.jpg")
            _wait_text(page, "Click the photo to place the loupe")
            _idle(page)
            page.get_by_text("Calibration file", exact=True).click()
            _idle(page)
            _uploader(page, "Calibration (OpenCV").set_input_files(ROOT / "samples" / "camera.json")
            _wait_text(page, r"f = 2200\.0 px")
            _idle(page)
            _uploader(page, "Import points").set_input_files(coords)
            _wait_text(page, r"Import survey\.csv: 14 added")
            page.get_by_role("button", name="Apply the import").click()
            _wait_text(page, r"14 points, 0 with photo position")
            _idle(page)
            for k, pid in enumerate(order, 1):
                target = np.array([float(pts[pid]["x_px"]), float(pts[pid]["y_px"])])
                t0 = time.monotonic()
                _mark(page, target, overview=k <= 4)
                _wait_text(page, rf"Point {pid} marked at")
                _idle(page, timeout=60)
                out["overview + loupe (first four points)" if k <= 4 else "one loupe click (points 5-14)"].append(
                    time.monotonic() - t0
                )
            browser.close()
    finally:
        proc.terminate()
        proc.wait(10)
    return out


def _message(page) -> str:
    import re

    m = re.search(r"Point T09 marked at \([^)]*\)", page.inner_text("body"))
    return m.group(0) if m else ""


def _mark_overview_only(page, target, W=2400, H=1600) -> None:
    from rectify.app import state as sup

    ov = page.frame_locator(COMPONENT).nth(0).locator("#image")
    box = ov.bounding_box()
    d = np.floor(sup.photo_to_display(target, (box["width"], box["height"]), (W, H))[0] + 0.5)
    before = page.inner_text("body")
    ov.click(position={"x": float(d[0]), "y": float(d[1])})
    page.wait_for_function("(t) => document.body.innerText !== t", arg=before, timeout=30000)
    _idle(page, timeout=60)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="1366x768")
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        res = run(size, Path(tmp))
    load = os.getloadavg()[0]
    print(
        f"viewport {a.size}, {os.cpu_count()} cores, load average {load:.1f}; click -> point shown with the "
        "updated residuals (run finished)"
    )
    for k, v in res.items():
        print(f"{k}: median {statistics.median(v):.2f} s, min {min(v):.2f} s, max {max(v):.2f} s over {len(v)} clicks")


if __name__ == "__main__":
    main()
