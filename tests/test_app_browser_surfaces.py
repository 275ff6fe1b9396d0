"""Non-planar facades in a real browser (Debian chromium, Playwright, no mock): a stepped part
drawn by clicks on the rectified preview of a ray-cast relief facade, and a round tower
developed as a cylinder (tests/surface_scenes.py holds the scenes and their truth).

The clicks are placed through the app's own preview mapping (rectify.app.elements), from the
true corners of the scene's upper balcony; the downloaded report is read back and compared with
the truth."""

from __future__ import annotations

import json
import re

import cv2
import numpy as np
from surface_scenes import RELIEF_ORIGIN, TOWER_RADIUS_M, write_relief, write_tower
from test_app_browser import (  # noqa: F401  (server and artifacts are fixtures)
    COMPONENT,
    _idle,
    _input,
    _run,
    _uploader,
    _wait_text,
    artifacts,
    server,
)

from rectify.app import elements as app_elements
from rectify.app import state as sup
from rectify.app.project_zip import project_zip_bytes
from rectify.formats.geojson import read_planes_geojson
from rectify.synthetic.texture import find_targets

#: The output frame of the relief test: a fixed extent at 1 cm GSD, so the preview's grid is known.
EXTENT, GSD = (-0.2, -0.2, 7.4, 5.5), 0.01


def _zip(tmp_path, scene: dict, fid: str, extent=None, gsd=None) -> str:
    p = sup.new_project("surfaces")
    f = sup.facade_from_files(fid, scene["photo"], scene["points"], scene["camera"])
    f["extent"], f["gsd_m"] = (list(extent) if extent else None), gsd
    p["facades"][fid], p["current"] = f, fid
    p["settings"]["formats"] = ["jpg"]
    path = tmp_path / f"{fid}.zip"
    path.write_bytes(project_zip_bytes(p))
    return str(path)


def _load(page, server, zpath: str) -> None:
    page.goto(server)
    _wait_text(page, "Upload the photo of the facade")
    _idle(page)
    _uploader(page, "Load project").set_input_files(zpath)
    _wait_text(page, r"Loaded project surfaces")
    _idle(page)


def _choose_surface(page, label: str) -> None:
    page.get_by_text(label, exact=True).click()
    _idle(page)


def _rectify(page, done: str = r"Rectified in") -> None:
    page.get_by_role("button", name="Rectify", exact=True).click()
    _wait_text(page, done, timeout=120)
    _idle(page)


def _download(page, label: str, path):
    with page.expect_download() as info:
        page.get_by_role("button", name=label).click()
    info.value.save_as(path)
    return path


def _report(page, tmp_path, fid: str) -> dict:
    return json.loads(_download(page, f"JSON report ({fid}.report.json)", tmp_path / f"{fid}.report.json").read_text())


def _target_errors(jpg, scene, ids) -> dict:
    """{id: found - true facade X, Y (m)} of the scene's targets on a downloaded raster of the
    test's grid (NaN: not found within a third of its radius of where it belongs)."""
    img = cv2.imread(str(jpg))
    T = scene.target_xyz(list(ids))[:, :2] - RELIEF_ORIGIN
    x0, _, _, y1 = EXTENT
    approx = np.column_stack([(T[:, 0] - x0) / GSD - 0.5, (y1 - T[:, 1]) / GSD - 0.5])
    px = find_targets(img, approx, 0.08 / GSD, strict=False)
    XY = np.column_stack([x0 + (px[:, 0] + 0.5) * GSD, y1 - (px[:, 1] + 0.5) * GSD])
    return {i: XY[k] - T[k] for k, i in enumerate(ids)}


def test_a_stepped_part_drawn_on_the_preview_puts_the_balcony_in_place(server, artifacts, tmp_path):
    scene = write_relief(tmp_path / "relief")
    truth = {p.id: p for p in read_planes_geojson(tmp_path / "relief" / "planes.geojson")}["B1"]
    zpath = _zip(tmp_path, scene, "south", EXTENT, GSD)
    raster = {
        "extent": EXTENT,
        "gsd_m": GSD,
        "width": round((EXTENT[2] - EXTENT[0]) / GSD),
        "height": round((EXTENT[3] - EXTENT[1]) / GSD),
    }
    got = {}

    def body(page):
        _load(page, server, zpath)
        _choose_surface(page, "stepped: parts in front of the wall or set back")
        _wait_text(page, r"No parts yet: Rectify shows the wall as one plane")
        _rectify(page)
        got["plain"] = _report(page, tmp_path, "south")
        got["plain_jpg"] = _download(page, "JPEG (south.jpg)", tmp_path / "plain.jpg")
        _wait_text(page, r"Draw stepped parts.*a new part P1")
        preview = page.frame_locator(COMPONENT).last.locator("#image")
        preview.scroll_into_view_if_needed()

        def at(corner):
            box = preview.bounding_box()
            return box, np.floor(app_elements.facade_to_preview(corner, (box["width"], box["height"]), raster)[0] + 0.5)

        off = np.array([0.25, -0.2])  # the third corner is first clicked 25 cm right, 20 cm low
        for k, corner in enumerate(truth.polygon, 1):
            _, d = at(np.asarray(corner) + (off if k == 3 else 0))
            preview.click(position={"x": float(d[0]), "y": float(d[1])})
            _wait_text(page, r"adds a corner to part P1")
            _idle(page)
            if k == 1:  # the parts table lists the part being drawn
                page.get_by_text("being drawn").first.wait_for(state="attached", timeout=30000)
        # ... and dragged to where it belongs
        box, a = at(np.asarray(truth.polygon[2]) + off)
        _, b = at(truth.polygon[2])
        page.mouse.move(box["x"] + a[0] + 0.5, box["y"] + a[1] + 0.5)
        page.mouse.down()
        page.mouse.move(box["x"] + b[0] + 0.5, box["y"] + b[1] + 0.5, steps=8)
        page.mouse.up()
        page.wait_for_timeout(500)
        _idle(page)
        label = "Depth of the part (m in front of the wall, + towards the camera)"
        _input(page, label).fill("0.5")
        _input(page, label).press("Enter")  # found again: the fill may have started a rerun
        _idle(page)
        page.get_by_role("button", name="Close part").click()
        _wait_text(page, r"Closed part P1 \(4 corners, depth \+0\.500 m\)")
        _idle(page)
        page.screenshot(path=artifacts / "40_stepped_drawn.png", full_page=True)
        _rectify(page, r"Stepped facade: 1 part\(s\)")
        _wait_text(page, r"Rectified in")
        _idle(page)
        page.screenshot(path=artifacts / "41_stepped_rectified.png", full_page=True)
        got["report"] = _report(page, tmp_path, "south")
        got["jpg"] = _download(page, "JPEG (south.jpg)", tmp_path / "stepped.jpg")

    _run("stepped", artifacts, body, size=(1600, 1200))
    r = got["report"]
    (part,) = r["surface"]["parts"]
    assert part["id"] == "P1" and part["depth_m"] == 0.5
    # every corner within half a preview pixel (a click is whole CSS pixels) of the true corner
    assert np.abs(np.array(part["polygon"]) - truth.polygon).max() <= 0.5 * GSD + 1e-9
    # the balcony front's targets, 0.5 m proud, are on their part now: not off the surface ...
    off = {p["id"]: p["out_of_plane_m"] for p in r["control"] + r["check"]}
    off_plain = {p["id"]: p["out_of_plane_m"] for p in got["plain"]["control"] + got["plain"]["check"]}
    for pid in ("B1", "B2"):
        assert abs(off[pid]) < 0.004 and abs(off_plain[pid] - 0.5) < 0.004, (pid, off[pid], off_plain[pid])
    # ... and the stepped raster shows them where they are (the wall's too): 1.5 GSD + 4 mm, 1 GSD + 4 mm
    ids = ("B1", "B2", "W1", "W3", "W6", "W8", "W9")
    err = _target_errors(got["jpg"], scene["scene"], ids)
    for i, e in err.items():
        assert np.hypot(*e) <= (1.5 if i.startswith("B") else 1.0) * GSD + 0.004, (i, e)
    flat = _target_errors(got["plain_jpg"], scene["scene"], ("B1", "B2", "W1"))  # one plane misplaces them
    assert np.isnan(flat["B1"]).all() and np.isnan(flat["B2"]).all() and np.hypot(*flat["W1"]) <= GSD + 0.004


def test_a_round_tower_is_developed_as_a_cylinder_with_its_radius(server, artifacts, tmp_path):
    scene = write_tower(tmp_path / "tower")
    zpath = _zip(tmp_path, scene, "tower", gsd=0.01)
    got = {}

    def body(page):
        _load(page, server, zpath)
        _choose_surface(page, "cylinder (a round tower, an apse)")
        zero = _input(page, "Zero line (control point id or azimuth °)")
        zero.fill("180")
        zero.press("Enter")
        _idle(page)
        m = _wait_text(page, r"Fitted cylinder: radius ([\d.]+) m \(σ ([\d.]+) mm\)")
        got["shown"] = float(m.group(1))
        _rectify(page, r"Developed cylinder")
        _wait_text(page, r"Rectified in")
        _wait_text(page, r"Developed -?[\d.]+° to -?[\d.]+° from the zero line \([\d.]+ m of arc\)")
        _idle(page)
        box = page.frame_locator(COMPONENT).last.locator("#image").bounding_box()
        assert box is not None and box["width"] > 200
        page.screenshot(path=artifacts / "42_cylinder.png", full_page=True)
        got["report"] = _report(page, tmp_path, "tower")

    _run("cylinder", artifacts, body, size=(1600, 1200))
    s = got["report"]["surface"]
    assert s["type"] == "cylinder" and abs(s["radius_m"] - TOWER_RADIUS_M) < 0.01, s["radius_m"]
    assert abs(got["shown"] - s["radius_m"]) < 5e-5  # the fit shown before is the report's
    a0, a1 = s["developed"]["arc_deg"]
    assert a0 < 0 < a1  # the arc the camera faces, about the zero line it stands on
    assert re.fullmatch(r"raw", got["report"]["frame"])
