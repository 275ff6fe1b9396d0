"""Small ray-cast scenes with ground truth for the app's non-planar facades: the relief facade
with balconies and recessed windows (rectify.synthetic.relief) and the round tower
(rectify.synthetic.tower), written as photo, calibration and points in E, N, H (raw pixels,
no EXIF: the display frame is the raw one)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from rectify.synthetic.relief import facade_to_world, relief_planes, relief_scene, relief_shot, world_plane
from rectify.synthetic.tower import tower_camera, tower_points_csv, tower_scene

#: The relief facade's output frame in the scene: its leftmost (W1) and lowest (W2) wall points.
RELIEF_ORIGIN = np.array([0.4, 0.3])
RELIEF_CHECK = ("W3", "W9", "B4")
TOWER_RADIUS_M = 3.0


def write_relief(d: Path, size=(800, 600), f_px: float = 700.0) -> dict:
    """photo.png, cam.json, pts.csv (E, N, H + pixels) and planes.geojson (the true parts in the
    output frame) of the relief facade in ``d``; returns their paths and the scene."""
    d.mkdir(parents=True, exist_ok=True)
    scene, shot, wp = relief_scene(), relief_shot("mild", size=size, f_px=f_px), world_plane(30.0)
    cv2.imwrite(str(d / "photo.png"), scene.render(shot, supersample=1))
    (d / "cam.json").write_text(json.dumps(shot.camera.to_dict()))
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    uv, ENH = shot.project(XYZ)[0], facade_to_world(XYZ, wp)
    rows = ["id,E,N,H,x_px,y_px,role"] + [
        f"{i},{e[0]:.4f},{e[1]:.4f},{e[2]:.4f},{u[0]:.3f},{u[1]:.3f},{'check' if i in RELIEF_CHECK else 'control'}"
        for i, e, u in zip(ids, ENH, uv)
    ]
    (d / "pts.csv").write_text("\n".join(rows) + "\n")
    (d / "planes.geojson").write_text(json.dumps(relief_planes(scene, RELIEF_ORIGIN)))
    return {"photo": d / "photo.png", "camera": d / "cam.json", "points": d / "pts.csv", "scene": scene}


def write_tower(d: Path, size=(800, 600), f_px: float = 700.0) -> dict:
    """photo.png, cam.json and pts.csv (E, N, H + pixels) of a round tower of radius 3 m in ``d``."""
    d.mkdir(parents=True, exist_ok=True)
    tower = tower_scene(radius=TOWER_RADIUS_M)
    cam, R, C = tower_camera(tower, size=size, f_px=f_px)
    cv2.imwrite(str(d / "photo.png"), tower.render(cam, R, C, supersample=1))
    (d / "cam.json").write_text(json.dumps(cam.to_dict()))
    (d / "pts.csv").write_text(tower_points_csv(tower, cam, R, C))
    return {"photo": d / "photo.png", "camera": d / "cam.json", "points": d / "pts.csv", "scene": tower}
