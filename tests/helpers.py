"""Plain helpers shared by several test files (fixtures are in conftest.py).

Import them as ``from helpers import ...``: pytest puts tests/ on sys.path because it
holds conftest.py and no __init__.py (the default "prepend" import mode).
"""

from __future__ import annotations

import cv2
import numpy as np
from click.testing import CliRunner, Result

from rectify.app import survey3d
from rectify.formats.camera_files import write_camera
from rectify.points import ControlPoint, PointSet
from rectify.synthetic import SyntheticShot, make_camera, make_points, oblique_scene, write_points_csv
from rectify.synthetic.relief import facade_to_world, relief_scene, relief_shot, world_plane


def invoke(command, *args, **kwargs) -> Result:
    """Run a click command or group in-process as a shell would, every argument str()-ed
    (paths and numbers may be passed as they are); returns click's Result (exit_code,
    output, stdout, stderr, exception)."""
    return CliRunner().invoke(command, [str(a) for a in args], **kwargs)


def rot(axis: str, deg: float) -> np.ndarray:
    """(3, 3) right-handed rotation by ``deg`` degrees about the x, y or z axis."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def every_other(kind: str = "control", other: str = "check", step: int = 2):
    """Roles for n points: ``kind`` for every ``step``-th point from the first, ``other`` for the rest."""
    return lambda n: [kind if k % step == 0 else other for k in range(n)]


def write_facade_photo(
    root,
    stem: str,
    *,
    yaw_deg: float,
    seed: int,
    roles,
    points_seed: int,
    image_size=(800, 600),
    distortion: str = "mild",
    noise_px: float = 0.2,
    shift_m: dict | None = None,
):
    """A 12 m x 8 m synthetic facade photographed obliquely (pitch 5 deg): writes
    ``root/<stem>.png`` (rendered at supersample 2), ``root/<stem>.csv`` (its targets with
    ``noise_px`` marking noise, roles from ``roles(n)``) and ``root/camera.json``.

    shift_m : {target id: (dX, dY)} added to the surveyed X, Y (a blunder).
    Returns (texture, shot, rows)."""
    texture, shot = oblique_scene(yaw_deg=yaw_deg, pitch_deg=5, image_size=image_size, distortion=distortion, seed=seed)
    cv2.imwrite(str(root / f"{stem}.png"), shot.render(texture, supersample=2))
    ids = list(texture.targets)
    rows = make_points(
        shot, dict(zip(ids, texture.target_xy(ids))), roles(len(ids)), noise_px=noise_px, seed=points_seed
    )
    for row in rows:
        dx, dy = (shift_m or {}).get(row["id"], (0.0, 0.0))
        row["X"] += dx
        row["Y"] += dy
    write_points_csv(root / f"{stem}.csv", rows)
    write_camera(shot.camera, root / "camera.json", "json")
    return texture, shot, rows


def facade_view(yaw=0.0, pitch=0.0, roll=0.0, dist=20.0, f=3000.0, size=(4000, 3000), target=(10.0, 6.0)):
    """Pinhole camera (no distortion) looking at ``target`` on the facade from ``dist`` metres.

    Returns (params (3,3) pixels->metres with [2,2] = 1, H (3,3) metres->pixels).
    World: facade plane Z = 0, X right, Y up, Z towards the viewer; camera x right,
    y down, z forward, so the unrotated camera has R0 = diag(1, -1, -1); angles in degrees.
    """
    K = np.array([[f, 0, (size[0] - 1) / 2], [0, f, (size[1] - 1) / 2], [0, 0, 1.0]])
    R = rot("z", roll) @ rot("x", pitch) @ rot("y", yaw) @ np.diag([1.0, -1.0, -1.0])
    C = np.array([target[0], target[1], 0.0]) - dist * (R.T @ np.array([0, 0, 1.0]))
    H = K @ np.column_stack([R[:, 0], R[:, 1], -R @ C])
    P = np.linalg.inv(H)
    return P / P[2, 2], H


def assert_one_line_error(result: Result, *needles: str) -> None:
    """A user error from the `rectify` group: exit code 2, one line on stderr starting
    "rectify: error:" and naming every needle, no traceback anywhere."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.stderr)
    err = result.stderr.strip()
    assert err.startswith("rectify: error:") and "\n" not in err, err
    assert "Traceback" not in result.output + result.stderr
    for n in needles:
        assert n in err, (n, err)


RELIEF_CHECK = ("W9", "W10", "W4")


def relief_table_rows(noise: float = 0.3, seed: int = 0, check_off_plane: float = 0.0) -> tuple[list[dict], object]:
    """Table rows (display = raw frame) of the relief facade's targets: wall and balcony
    fronts in E, N, H, with pixels from the known camera; and that camera."""
    scene, shot, wp = relief_scene(), relief_shot("moderate"), world_plane(30.0)
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    uv = shot.project(XYZ)[0] + np.random.default_rng(seed).normal(0, noise, (len(ids), 2))
    ENH = facade_to_world(XYZ, wp)
    rows = []
    for pid, (u, v), enh in zip(ids, uv, ENH):
        row = {"id": pid, "X": None, "Y": None, "role": "check" if pid in RELIEF_CHECK else "control"}
        row.update(x_px=float(u), y_px=float(v), E=float(enh[0]), N=float(enh[1]), H=float(enh[2]))
        rows.append(row)
    if check_off_plane:  # check points planted far off the plane, along its normal
        n = np.asarray(wp.normal, float)
        for r in rows:
            if r["role"] == "check":
                r["E"], r["N"], r["H"] = (float(c) for c in np.array([r["E"], r["N"], r["H"]]) + check_off_plane * n)
    return survey3d.project_rows(rows, None), shot.camera


def gray_jpeg() -> bytes:
    ok, buf = cv2.imencode(".jpg", np.full((1200, 1600, 3), 128, np.uint8))
    assert ok
    return buf.tobytes()


def spec_scene(n_check: int, noise_px: float = 0.3, seed: int = 2):
    """(PointSet, camera) of a 9 m x 7 m facade seen frontally: 16 points, the first ``n_check``
    of them check points, marked with ``noise_px`` of noise (for the survey-specification tests)."""
    cam = make_camera(2000, 1500, 1800.0, cx=1000.0, cy=750.0)
    shot = SyntheticShot.look_at(cam, C=(5.0, 4.0, 14.0), target=(5.0, 4.0))
    XY = np.array([[x, y] for y in np.linspace(1, 7, 4) for x in np.linspace(1, 9, 4)])
    roles = ["check" if k < n_check else "control" for k in range(len(XY))]
    rows = make_points(shot, XY, roles, noise_px=noise_px, seed=seed)
    return PointSet([ControlPoint(r["id"], r["x_px"], r["y_px"], r["X"], r["Y"], role=r["role"]) for r in rows]), cam
