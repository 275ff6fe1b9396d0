"""A plan and a later photo of one facade with ground truth, for the registration tests.

The plan: a photo from slightly left, rectified from its targets (``rectify image``) on a
1 cm grid. The later photo: another viewpoint and lens, 0.7 x the exposure with a brightness
gradient across it, and three painted changes -- a walled-up window, graffiti, a patch of lost
render -- whose true masks on the plan's grid are known. Ties from the truth (``truth_ties``)
stand in for a matcher. Import as ``from register_scene import ...`` (tests/ is on sys.path)."""

from __future__ import annotations

import dataclasses
import functools
import os

import cv2
import numpy as np

from rectify.actions.image import rectify_photo
from rectify.actions.inputs import load_inputs
from rectify.formats.camera_files import write_camera
from rectify.register.fit import Ties
from rectify.settings import RasterSettings
from rectify.synthetic import facade_texture, make_points, oblique_scene, window_grid, write_points_csv

WIDTH_M, HEIGHT_M = 7.2, 5.8
PPM = 150.0
GSD = 0.01
IMAGE = (1400, 1050)
PLAN_VIEW = dict(yaw_deg=8.0, pitch_deg=3.0, distortion="mild")
LATER_VIEW = dict(yaw_deg=-24.0, pitch_deg=7.0, roll_deg=2.0, distortion="moderate", focal=1.1)
PLASTER_BGR = (168.0, 196.0, 220.0)


def _walled_window():
    cols, floors = window_grid(WIDTH_M, HEIGHT_M)
    fh = HEIGHT_M / floors
    ww, wh = min(1.1, 0.45 * WIDTH_M / len(cols)), min(1.45, 0.55 * fh)
    x, y0 = cols[1], fh + 0.33 * fh
    return [
        (x - ww / 2 - 0.07, y0 - 0.09),
        (x + ww / 2 + 0.07, y0 - 0.09),
        (x + ww / 2 + 0.07, y0 + wh + 0.04),
        (x - ww / 2 - 0.07, y0 + wh + 0.04),
    ]


#: (name, kind, facade metres, colour BGR, thickness m): the three changes
CHANGES = (
    ("walled opening", "poly", _walled_window(), PLASTER_BGR, 0.0),
    ("graffiti", "line", [(4.3, 3.2), (4.6, 3.75), (4.9, 3.2), (5.2, 3.8), (5.5, 3.25)], (60.0, 200.0, 40.0), 0.06),
    ("graffiti", "line", [(4.35, 3.0), (5.45, 3.05)], (200.0, 40.0, 220.0), 0.05),
    ("lost render", "poly", [(1.2, 1.75), (2.15, 1.8), (2.1, 2.45), (1.3, 2.5)], (95.0, 110.0, 150.0), 0.0),
)


def _px(coords, ppm: float) -> np.ndarray:
    """Facade metres -> fixed-point (4 bits) pixel corners of a raster of ``ppm`` px per metre."""
    c = np.asarray(coords, float)
    return np.rint(np.column_stack([c[:, 0] * ppm, (HEIGHT_M - c[:, 1]) * ppm]) * 16).astype(np.int32)


def paint(img: np.ndarray, ppm: float, colour_of=None) -> np.ndarray:
    """``img`` (a raster of ``ppm`` px per metre over the facade) with the changes painted on."""
    out = img.copy()
    for name, kind, coords, bgr, thick in CHANGES:
        colour = bgr if colour_of is None else colour_of(name)
        pts = _px(coords, ppm) - 8  # pixel corners -> OpenCV's pixel-centre coordinates, at 1/16 px
        if kind == "poly":
            cv2.fillPoly(out, [pts], colour, cv2.LINE_AA, shift=4)
        else:
            cv2.polylines(out, [pts], False, colour, max(1, round(thick * ppm)), cv2.LINE_AA, shift=4)
    return out


def truth_masks(shape: tuple[int, int]) -> dict[str, np.ndarray]:
    """name -> (H, W) bool mask of each change on the plan's grid."""
    out: dict[str, np.ndarray] = {}
    for name, kind, coords, _, thick in CHANGES:
        m = np.zeros(shape, np.uint8)
        pts = _px(coords, 1.0 / GSD) - 8
        if kind == "poly":
            cv2.fillPoly(m, [pts], 1, cv2.LINE_8, shift=4)
        else:
            cv2.polylines(m, [pts], False, 1, max(1, round(thick / GSD)), cv2.LINE_8, shift=4)
        out[name] = out.get(name, np.zeros(shape, bool)) | (m > 0)
    return out


@functools.cache
def texture():
    return facade_texture(WIDTH_M, HEIGHT_M, PPM, seed=5)


@functools.cache
def changed_texture():
    tex = texture()
    img = paint(tex.image.astype(np.float32), tex.px_per_m)
    rng = np.random.default_rng(1)
    img += rng.normal(0.0, 4.0, img.shape[:2] + (1,)).astype(np.float32)  # the new paint's grain
    return dataclasses.replace(tex, image=np.clip(np.rint(img), 0, 255).astype(np.uint8))


def shot(view: dict):
    return oblique_scene(width_m=WIDTH_M, height_m=HEIGHT_M, image_size=IMAGE, texture=texture(), **view)[1]


def exposure(img: np.ndarray, gain: float = 0.7, spread: float = 0.35) -> np.ndarray:
    """``img`` at ``gain`` x the exposure, with light falling off by ``spread`` across it."""
    h, w = img.shape[:2]
    g = (
        gain
        * (1.0 + spread * (np.arange(w) / (w - 1) - 0.5))[None, :, None]
        * (1.0 + 0.1 * (np.arange(h) / (h - 1) - 0.5))[:, None, None]
    )
    return np.clip(np.rint(img.astype(np.float32) * g), 0, 255).astype(np.uint8)


def make_plan(folder: str) -> str:
    """Write the plan (``rectify image`` of the plan photo from its targets) into ``folder``;
    return its report's path."""
    os.makedirs(folder, exist_ok=True)
    s1 = shot(PLAN_VIEW)
    photo = os.path.join(folder, "plan_photo.png")
    cv2.imwrite(photo, s1.render(texture()))
    cam = os.path.join(folder, "plan_cam.json")
    write_camera(s1.camera, cam)
    pts = os.path.join(folder, "plan.csv")
    write_points_csv(pts, make_points(s1, list(texture().targets), texture=texture()))
    inputs = load_inputs(pts, cam, image_path=photo)
    rectify_photo(inputs, folder, RasterSettings(gsd_m=GSD, extent=(0.0, 0.0, WIDTH_M, HEIGHT_M)))
    return os.path.join(folder, "plan_photo.report.json")


def make_later(folder: str, *, changed: bool = True, view: dict = LATER_VIEW, dark: bool = True, name="later"):
    """Write the later photo and its camera into ``folder``; return (photo path, camera path, shot)."""
    s2 = shot(view)
    img = s2.render(changed_texture() if changed else texture())
    if dark:
        img = exposure(img)
    photo = os.path.join(folder, f"{name}.png")
    cv2.imwrite(photo, img)
    cam = os.path.join(folder, f"{name}_cam.json")
    write_camera(s2.camera, cam)
    return photo, cam, s2


def truth_ties(s2, *, n=(24, 18), noise_px: float = 0.15, outliers: int = 12, seed: int = 0):
    """A tie finder (rectify.actions.register's ``ties``) from the truth: facade nodes seen by
    ``s2`` with ``noise_px`` of matching noise, and ``outliers`` mismatches in the changes."""

    def find(image, camera, plan, mask=None):
        rng = np.random.default_rng(seed)
        X, Y = np.meshgrid(np.linspace(0.15, WIDTH_M - 0.15, n[0]), np.linspace(0.15, HEIGHT_M - 0.15, n[1]))
        XY = np.column_stack([X.ravel(), Y.ravel()])
        bad = np.array([[1.6, 2.1], [1.4, 1.9], [1.9, 2.3], [4.8, 3.5], [4.5, 3.3], [5.1, 3.6]])
        bad = np.vstack([bad, bad + 0.05])[:outliers] if outliers else np.zeros((0, 2))
        uv, front = s2.project(np.vstack([XY, bad]))
        uv = uv + rng.normal(0.0, noise_px, uv.shape)
        plan_xy = np.vstack([XY, bad + rng.uniform(0.04, 0.12, bad.shape) * rng.choice([-1, 1], bad.shape)])
        w, h = image.shape[1], image.shape[0]
        ok = front & (uv[:, 0] > 5) & (uv[:, 1] > 5) & (uv[:, 0] < w - 6) & (uv[:, 1] < h - 6)
        return Ties(uv[ok], camera.undistort(uv[ok]), plan_xy[ok], (), int(ok.sum()), "given")

    return find
