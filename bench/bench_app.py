"""The app in a real browser: how long a click in the loupe takes until the residuals show it.

Starts ``streamlit run app.py`` (its own port, autosaves in a temporary folder) and drives
Debian's Chromium with Playwright, as tests/test_app_browser.py does. On a coordinates list
(id, X, Y, role, no pixels) it marks the first four points with the overview and the loupe,
then each further point with ONE click in the loupe (the app has moved the loupe to the
point's predicted place), and times each of these clicks in the browser: from just before
the click to the frame in which the page shows the point marked AND the residuals table
holds one row more. Two photos: the synthetic sample (2400 x 1600)
and the same sample enlarged to 40 MP (7728 x 5152, its points and camera scaled with it).
Prints a table (median and max per photo and viewport) and writes nothing else. Not a test:
nothing asserts a time.

    .venv/bin/python bench/bench_app.py [--photo sample|40mp ...] [--size 1366x768 ...]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import cv2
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
    _wait_text,
    app_server_argv,
    open_facade,
)

from rectify.app import state as sup  # noqa: E402

#: The four corners first: three points of one row are nearly collinear (no fit from them).
FIRST = ("T01", "T06", "T19", "T24")
#: The frame in which the click's result shows: the message, and the residuals table with
#: ``rows`` rows (header excluded). Returns the time then (ms since the epoch, as the click's
#: time in the loupe's frame).
SHOWN_JS = """([pid, rows]) => {
  // the alerts only, not the whole page's text: the check runs every frame and must not slow it
  const said = [...document.querySelectorAll('[data-testid="stAlert"]')].some(e => e.textContent.includes(`Point ${pid} marked at`));
  if (!said) return false;
  for (const e of document.querySelectorAll('[data-testid="stTable"]')) {
    if (e.textContent.includes('vX (mm)') && e.querySelectorAll('tbody tr').length === rows)
      return performance.timeOrigin + performance.now();
  }
  return false;
}"""


def start_server(data_dir: str):
    port = _free_port()
    env = dict(os.environ, RECTIFY_APP_DATA=data_dir)
    proc = subprocess.Popen(
        app_server_argv(port),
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


def large_photo(tmp: Path, size=(7728, 5152)) -> tuple[Path, Path, dict]:
    """The sample enlarged to ``size`` (a 40 MP photo), with its camera and points scaled:
    u' = (u + 0.5) s - 0.5 (pixel centres), f' = s f; the distortion is in normalised
    coordinates and stays."""
    img = cv2.imread(str(ROOT / "samples" / "facade.jpg"), cv2.IMREAD_COLOR)
    s = size[0] / img.shape[1]
    assert abs(size[1] / img.shape[0] - s) < 1e-9, "the same aspect ratio"
    photo = tmp / "facade_40mp.jpg"
    cv2.imwrite(str(photo), cv2.resize(img, size, interpolation=cv2.INTER_CUBIC), [cv2.IMWRITE_JPEG_QUALITY, 92])
    cam = json.loads((ROOT / "samples" / "camera.json").read_text())
    cam.update(
        width=size[0],
        height=size[1],
        fx=cam["fx"] * s,
        fy=cam["fy"] * s,
        cx=(cam["cx"] + 0.5) * s - 0.5,
        cy=(cam["cy"] + 0.5) * s - 0.5,
    )
    camera = tmp / "camera_40mp.json"
    camera.write_text(json.dumps(cam))
    pts = {}
    for pid, r in _sample_points().items():
        pts[pid] = dict(r, x_px=(float(r["x_px"]) + 0.5) * s - 0.5, y_px=(float(r["y_px"]) + 0.5) * s - 0.5)
    return photo, camera, pts


def case_inputs(photo: str, tmp: Path):
    """(photo, camera, points, (W, H)) of the case ``photo`` ("sample" or "40mp")."""
    if photo == "40mp":
        p, c, pts = large_photo(tmp)
        return p, c, pts, (7728, 5152)
    return ROOT / "samples" / "facade.jpg", ROOT / "samples" / "camera.json", _sample_points(), (2400, 1600)


def timed_loupe_click(page, target, pid: str, rows: int) -> float:
    """One click in the loupe at ``target`` (photo px): seconds until the page shows it."""
    m = _wait_text(page, r"Loupe: (\d+) × \d+ photo px from \((-?\d+), (-?\d+)\), enlarged (\d+)×")
    lp = sup.Loupe(*(int(m.group(i)) for i in (2, 3, 1, 4)))
    img = page.frame_locator(COMPONENT).nth(1).locator("#image")
    img.wait_for(state="visible", timeout=60000)
    dl = np.floor(sup.photo_to_loupe(target, (lp.size, lp.size), lp)[0] + 0.5)
    assert np.all((dl >= 0) & (dl < lp.size)), f"{pid} {target} is outside the loupe {lp}"
    img.evaluate(  # the moment the button goes down in the loupe's frame (not Playwright's own overhead)
        "el => el.ownerDocument.addEventListener('pointerdown', () => {"
        " window.parent.__clicked = performance.timeOrigin + performance.now(); }, {capture: true, once: true})"
    )
    page.evaluate("window.__clicked = null")
    img.click(position={"x": float(dl[0]), "y": float(dl[1])})
    t1 = page.wait_for_function(SHOWN_JS, arg=[pid, rows], polling="raf", timeout=120000).json_value()
    return (t1 - page.evaluate("window.__clicked")) / 1000.0


def run(photo: str, size: tuple[int, int], tmp: Path) -> list[float]:
    """Seconds from each one-click (points 5-14) to the residuals showing it."""
    photo_path, camera, pts, (W, H) = case_inputs(photo, tmp)
    order = [*FIRST, *[i for i in pts if i not in FIRST]]
    coords = tmp / "survey.csv"
    coords.write_text("id,X,Y,role\n" + "".join(f"{i},{pts[i]['X']},{pts[i]['Y']},{pts[i]['role']}\n" for i in order))
    proc, url = start_server(str(tmp / "data"))
    times = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            open_facade(page, url, photo_path, camera, coords, photo_timeout=120)
            for k, pid in enumerate(order, 1):
                target = np.array([float(pts[pid]["x_px"]), float(pts[pid]["y_px"])])
                if k <= len(FIRST):
                    _mark(page, target, W, H, overview=True)
                    _wait_text(page, rf"Point {pid} marked at", timeout=60)
                else:
                    times.append(timed_loupe_click(page, target, pid, rows=k))
                _idle(page)
            browser.close()
    finally:
        proc.terminate()
        proc.wait(10)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photo", action="append", choices=["sample", "40mp"], help="default: both")
    ap.add_argument("--size", action="append", help="viewport WxH; default: 1366x768 and 1920x1080")
    a = ap.parse_args()
    rows = []
    for photo in a.photo or ["sample", "40mp"]:
        for text in a.size or ["1366x768", "1920x1080"]:
            size = tuple(int(v) for v in re.split("[x×]", text))
            with tempfile.TemporaryDirectory() as tmp:
                t = run(photo, size, Path(tmp))
            rows.append((photo, text, statistics.median(t), max(t), len(t)))
            print(
                f"{photo} {text}: median {rows[-1][2]:.2f} s, max {rows[-1][3]:.2f} s over {len(t)} clicks", flush=True
            )
    print(
        f"\n{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; loupe click -> point marked and the "
        "residuals table showing it"
    )
    print("| photo | viewport | median | max | clicks |\n| --- | --- | --- | --- | --- |")
    for photo, text, med, mx, n in rows:
        name = "sample 2400 × 1600" if photo == "sample" else "40 MP 7728 × 5152"
        print(f"| {name} | {text} | {med:.2f} s | {mx:.2f} s | {n} |")


if __name__ == "__main__":
    main()
