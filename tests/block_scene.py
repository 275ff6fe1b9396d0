"""A rendered photo block with ground truth: a long facade with repeating windows, photographed
along the street by overlapping cameras with lens distortion; control points few and spread,
check points all along. Import as ``from block_scene import ...`` (tests/ is on sys.path)."""

from __future__ import annotations

import functools
import os

import cv2
import numpy as np

from rectify.block.photos import BlockPhoto
from rectify.points import ControlPoint, PointSet
from rectify.synthetic import SyntheticShot, facade_texture, make_camera

WIDTH_M, HEIGHT_M = 40.0, 8.0
IMAGE = (1200, 800)
#: camera X positions along the facade and small yaws (degrees): about 40 % overlap
STATIONS = ((6.0, -4.0), (15.5, 3.0), (24.5, -2.0), (34.0, 4.0))
DISTANCE_M = 13.0
#: six control points for the whole block: two per end photo, one in each inner photo... and the
#: inner photos see one or two (one point lies in an overlap)
CONTROL = {
    "C1": (0.6, 0.6),
    "C2": (0.6, 7.4),
    "C3": (14.0, 7.2),
    "C4": (26.0, 0.8),
    "C5": (39.4, 0.6),
    "C6": (39.4, 7.4),
}
#: 24 control points: the per-photo solutions' control (about four times the block's)
DENSE = {
    f"D{i:02d}": (x, y)
    for i, (x, y) in enumerate(
        [(x, y) for x in (0.6, 5.0, 9.6, 11.0, 15.5, 20.0, 21.0, 25.0, 29.5, 30.5, 35.0, 39.4) for y in (0.8, 7.2)]
    )
}
CHECK = {f"K{i:02d}": (x, y) for i, (x, y) in enumerate([(2.5 + 3.5 * i, 2.2 + 3.6 * (i % 2)) for i in range(11)])}


@functools.lru_cache(maxsize=2)
def texture(periodic: bool = False):
    """The facade texture (no survey targets: points are placed by their projection);
    ``periodic``: one bay tiled along the facade, every window and stain identical."""
    tex = facade_texture(WIDTH_M, HEIGHT_M, 120.0, seed=3, targets={}, labels=False)
    if periodic:
        bay = int(round(tex.px_per_m * WIDTH_M / 16))  # window_grid: 16 bays of 2.5 m
        img = np.tile(tex.image[:, :bay], (1, tex.image.shape[1] // bay + 1, 1))[:, : tex.image.shape[1]]
        tex = type(tex)(np.ascontiguousarray(img), tex.transform, {}, tex.width_m, tex.height_m, tex.px_per_m)
    return tex


def shots(stations=STATIONS):
    cam = make_camera(*IMAGE, fx=1.0 * IMAGE[0], distortion="mild")
    return [SyntheticShot.from_angles(cam, (x, HEIGHT_M / 2, DISTANCE_M), yaw_deg=yaw) for x, yaw in stations]


@functools.lru_cache(maxsize=4)
def rendered(periodic: bool = False, stations=STATIONS, noise: float = 2.0):
    """(texture, shots, images) with Gaussian pixel noise (grey levels)."""
    tex = texture(periodic)
    ss = shots(stations)
    rng = np.random.default_rng(7)
    imgs = []
    for s in ss:
        img = s.render(tex, supersample=2).astype(np.float64)
        img += rng.normal(0.0, noise, img.shape)
        imgs.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
    return tex, ss, imgs


def points_of(shot, points: dict, role: str, noise_px: float = 0.3, seed: int = 0) -> list[ControlPoint]:
    """The points of ``points`` that ``shot`` sees (well inside the frame), marked with noise."""
    w, h = shot.camera.width, shot.camera.height
    rng = np.random.default_rng(seed)
    out = []
    for pid, (X, Y) in points.items():
        uv, front = shot.project(np.array([[X, Y]]))
        u, v = uv[0]
        if front[0] and 15 <= u <= w - 16 and 15 <= v <= h - 16:
            du, dv = rng.normal(0.0, noise_px, 2)
            out.append(ControlPoint(pid, u + du, v + dv, X, Y, role))
    return out


def block_photos(shots_, control=CONTROL, check=CHECK, seed: int = 0) -> list[BlockPhoto]:
    photos = []
    for j, s in enumerate(shots_):
        pts = points_of(s, control, "control", seed=seed + j) + points_of(s, check, "check", seed=seed + 50 + j)
        photos.append(BlockPhoto(f"p{j + 1}", s.camera, IMAGE, PointSet(tuple(pts), source=f"p{j + 1}.csv")))
    return photos


def write_block(folder, images, photos) -> tuple[list[str], list[str]]:
    """Photos as PNG and points as CSV in ``folder``: (photo paths, points paths)."""
    os.makedirs(folder, exist_ok=True)
    imgs, csvs = [], []
    for img, p in zip(images, photos):
        path = os.path.join(folder, f"{p.name}.png")
        cv2.imwrite(path, img)
        csv = os.path.join(folder, f"{p.name}.csv")
        with open(csv, "w") as fh:
            fh.write("id,x_px,y_px,X,Y,role\n")
            fh.writelines(f"{c.id},{c.u!r},{c.v!r},{c.X!r},{c.Y!r},{c.role}\n" for c in p.points)
        imgs.append(path)
        csvs.append(csv)
    return imgs, csvs
