"""Photos of a block for the app's tests, rendered with the truth (tests/block_scene.py's
facade and camera): p1 and p2 overlap by about a third of a photo; p3 is a photo of another
wall (the graffiti of OpenCV's samples, tests/data/graf1.png, at the same size) that overlaps
neither (a stretch of the same facade would not do: its window frames are all alike). Photo 1's points table holds two control points it sees, two it
does not (to be marked in p2) and check points. Import as ``from app_block_scene import ...``."""

from __future__ import annotations

import functools
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np
from block_scene import points_of, shots, texture

from rectify.app import block as ab
from rectify.app import state as sup
from rectify.formats.camera_files import write_camera

STATIONS = ((6.0, -4.0), (13.0, 3.0))
OTHER_WALL = Path(__file__).with_name("data") / "graf1.png"
#: C1, C2 only in p1; C3, C4 only in p2; A1, A2 in p1 (with C1, C2: photo 1 alone is solvable)
CONTROL = {"C1": (0.6, 0.6), "C2": (0.6, 7.4), "C3": (18.5, 0.8), "C4": (18.5, 7.2)}
EXTRA = {"A1": (11.0, 0.8), "A2": (11.0, 7.2)}
CHECK = {"K1": (9.5, 4.0), "K2": (3.0, 2.0)}


@functools.lru_cache(maxsize=1)
def scene_files() -> dict:
    """{"photos": [p1, p2, p3 JPEG paths], "camera": its calibration (JSON), "shots": the true shots of p1, p2}."""
    folder = Path(tempfile.mkdtemp(prefix="rectify-app-block-"))
    ss = shots(STATIONS)
    tex = texture()
    rng = np.random.default_rng(11)
    photos = []
    for j, s in enumerate(ss):
        img = s.render(tex, supersample=2).astype(np.float64) + rng.normal(0.0, 2.0, (800, 1200, 3))
        path = folder / f"p{j + 1}.jpg"
        cv2.imwrite(str(path), np.clip(np.rint(img), 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 95])
        photos.append(str(path))
    other = cv2.resize(cv2.imread(str(OTHER_WALL)), (1200, 800), interpolation=cv2.INTER_CUBIC)
    cv2.imwrite(str(folder / "p3.jpg"), other, [cv2.IMWRITE_JPEG_QUALITY, 95])
    photos.append(str(folder / "p3.jpg"))
    camera = folder / "camera.json"
    write_camera(ss[0].camera, camera)
    return {"photos": photos, "camera": str(camera), "shots": ss}


def true_pixel(k: int, XY) -> np.ndarray:
    """(2,) where photo k (0-based) sees facade point ``XY``."""
    return scene_files()["shots"][k].project(np.array([XY], float))[0][0]


def seen_in(k: int, points: dict, role: str) -> dict:
    """id -> (u, v) of the points of ``points`` photo k sees well inside its frame (no noise)."""
    return {c.id: (c.u, c.v) for c in points_of(scene_files()["shots"][k], points, role, noise_px=0.0)}


def table_rows(extra: bool = False) -> list[dict]:
    """Photo 1's points table: every point with X, Y; pixels of those photo 1 sees."""
    seen = {**seen_in(0, CONTROL, "control"), **seen_in(0, EXTRA, "control"), **seen_in(0, CHECK, "check")}
    rows = []
    for role, pts in (("control", CONTROL), ("control", EXTRA if extra else {}), ("check", CHECK)):
        for pid, (X, Y) in pts.items():
            u, v = seen.get(pid, (None, None))
            rows.append({"id": pid, "X": X, "Y": Y, "role": role, "x_px": u, "y_px": v})
    return sup.clean_rows(rows)  # as the app keeps them


def block_project(extra: bool = False, name: str = "block") -> dict:
    """A project whose facade ``wall`` has p1 as its main photo, the camera and :func:`table_rows`."""
    files = scene_files()
    p = sup.new_project(name)
    f = sup.facade_from_files("wall", files["photos"][0], camera_path=files["camera"])
    f["rows"] = table_rows(extra)
    f["gsd_m"] = 0.01
    p["settings"]["scale"] = "1:100"
    p["settings"]["formats"] = ["tif", "jpg"]
    p["settings"]["sheet"] = False
    p["facades"]["wall"], p["current"] = f, "wall"
    return p


def photo_bytes(k: int) -> tuple[str, bytes]:
    """(file name, bytes) of photo k (0-based)."""
    path = scene_files()["photos"][k]
    return os.path.basename(path), Path(path).read_bytes()


def seeded_block_project() -> dict:
    """:func:`block_project` with p2 added to the block and C3, C4, K1 marked in it where it sees them."""
    p = block_project()
    f = p["facades"]["wall"]
    name, data = photo_bytes(1)
    ab.add_photo(f, name, data, (1200, 800, 1))
    seen = {**seen_in(1, CONTROL, "control"), **seen_in(1, CHECK, "check")}
    for pid in ("C3", "C4", "K1"):
        ab.set_mark(f, name, pid, seen[pid])
    return p
