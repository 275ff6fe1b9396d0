"""Make the shipped SYNTHETIC sample: a rendered facade photo with exact ground truth.

    python samples/make_sample.py            # writes samples/facade.jpg, camera.json,
                                             # facade_points.csv, truth.json
    python samples/make_sample.py --out DIR  # somewhere else

Nothing here is a real photograph. A 12 m x 8 m facade texture with 24 quadrant survey
targets (rectify.synthetic.facade_texture) is photographed obliquely (28 deg yaw, 4 deg
pitch) by a 2400 x 1600 camera with noticeable Brown distortion; every pixel is
integrated over 3 x 3 sub-pixel rays (rectify.synthetic.SyntheticShot.render). The
target centres are then *measured* in the written JPEG with find_targets, as a person
or a target detector would, and their facade coordinates get ~2 mm of simulated survey
noise. truth.json keeps the exact answer: pose, homography, true and measured target
positions. Deterministic: the same seed gives the same files.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import sys
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a checkout without installing

from rectify import synthetic as S  # noqa: E402
from rectify.atomic import write_bytes_atomic, write_text_atomic  # noqa: E402
from rectify.formats.camera_files import write_camera  # noqa: E402

SEED = 20240
WIDTH_M, HEIGHT_M = 12.0, 8.0
PHOTO = (2400, 1600)
YAW_DEG, PITCH_DEG, ROLL_DEG = 28.0, 4.0, 0.8
#: a wide-angle lens: 5 % barrel distortion at the frame corner (~75 px), some decentring
LENS = {"k1": -0.12, "k2": 0.045, "k3": -0.004, "p1": 4e-4, "p2": -2.5e-4}
FOCAL = 2200.0 / PHOTO[0]
TEXTURE_PX_PER_M = 400.0
TARGET_RADIUS_M = 0.1
SURVEY_NOISE_M = 0.002
#: corners and edges control the fit; interior targets check it
CONTROL = ["T01", "T03", "T06", "T13", "T18", "T19", "T22", "T24"]
CHECK = ["T08", "T09", "T11", "T15", "T16", "T20"]
LABEL = "SYNTHETIC facade rendered by rectify samples/make_sample.py (not a real photograph)"


def build():
    """(texture, shot) of the sample scene."""
    texture = S.facade_texture(WIDTH_M, HEIGHT_M, px_per_m=TEXTURE_PX_PER_M, seed=SEED, target_radius_m=TARGET_RADIUS_M)
    _, shot = S.oblique_scene(
        YAW_DEG,
        PITCH_DEG,
        ROLL_DEG,
        WIDTH_M,
        HEIGHT_M,
        image_size=PHOTO,
        distortion=LENS,
        focal=FOCAL,
        fill=0.86,
        texture=texture,
    )
    named = dataclasses.replace(shot.camera, name="synthetic sample camera (samples/make_sample.py)")
    return texture, S.SyntheticShot(named, shot.R, shot.C, meta=dict(shot.meta))


def encode_jpeg(photo_bgr: np.ndarray, quality: int = 92) -> bytes:
    """JPEG bytes with the synthetic label in the COM segment and EXIF ImageDescription."""
    im = Image.fromarray(np.ascontiguousarray(photo_bgr[..., ::-1]))
    exif = Image.Exif()
    exif[0x010E] = LABEL  # ImageDescription
    exif[0x0131] = "rectify make_sample.py"  # Software
    buf = io.BytesIO()
    im.save(buf, "JPEG", quality=quality, comment=LABEL.encode("ascii"), exif=exif.tobytes())
    return buf.getvalue()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE, help="output folder (default: samples/)")
    ap.add_argument("--supersample", type=int, default=3)
    args = ap.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)

    texture, shot = build()
    cam = shot.camera
    photo = shot.render(texture, supersample=args.supersample)
    # a little sensor noise, so measured targets are not better than a real photo allows
    rng = np.random.default_rng(SEED)
    photo = np.clip(photo + rng.normal(0.0, 1.5, photo.shape), 0, 255).astype(np.uint8)
    jpeg = encode_jpeg(photo)
    write_bytes_atomic(out / "facade.jpg", jpeg)
    write_camera(cam, out / "camera.json", fmt="json")

    # measure the targets in the photo as delivered (decoded JPEG)
    seen = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    ids = CONTROL + CHECK
    XY = texture.target_xy(ids)
    uv_true, _ = shot.project(XY)
    radius = TARGET_RADIUS_M / S.gsd_truth(shot, XY)
    uv_meas = S.find_targets(seen, uv_true, radius)
    rows = S.make_points(
        shot,
        ids,
        ["control"] * len(CONTROL) + ["check"] * len(CHECK),
        texture=texture,
        uv=uv_meas,
        noise_m=SURVEY_NOISE_M,
        seed=SEED,
    )
    write_text_atomic(out / "facade_points.csv", S.points_csv_text(rows, decimals_px=3, decimals_m=4))

    all_ids = list(texture.targets)
    all_xy = texture.target_xy(all_ids)
    uv_all, front = shot.project(all_xy)
    uvu_all, _ = shot.project_undistorted(all_xy)
    gsd_all = S.gsd_truth(shot, all_xy)
    meas = dict(zip(ids, uv_meas))
    err = np.hypot(*(uv_meas - uv_true).T)
    truth = {
        "synthetic": True,
        "description": LABEL,
        "generator": "samples/make_sample.py",
        "seed": SEED,
        "conventions": {
            "photo_px": "u right, v down, centre of the top-left pixel = (0, 0); raw distorted photo",
            "undistorted_px": "same K as camera.json without distortion",
            "facade_m": "X right along the facade seen from outside, Y up; facade plane Z = 0, camera at Z > 0",
            "camera_frame": "OpenCV: x_cam = R (X - C); rvec/tvec for cv2.projectPoints",
        },
        "facade": {
            "width_m": texture.width_m,
            "height_m": texture.height_m,
            "texture_px_per_m": texture.px_per_m,
            "target_radius_m": TARGET_RADIUS_M,
            "target": "4-quadrant circle; the centre is the saddle point",
        },
        "camera": cam.to_dict(),
        "pose": {
            "C_m": shot.C.tolist(),
            "R": shot.R.tolist(),
            "rvec": shot.rvec.tolist(),
            "tvec": shot.tvec.tolist(),
            "yaw_deg": YAW_DEG,
            "pitch_deg": PITCH_DEG,
            "roll_deg": ROLL_DEG,
        },
        "homography_px_to_m": shot.homography_px_to_m().tolist(),
        "homography_m_to_px": shot.homography_m_to_px().tolist(),
        "render": {"supersample": args.supersample, "sensor_noise_sigma": 1.5, "jpeg_quality": 92},
        "points_file": {
            "file": "facade_points.csv",
            "survey_noise_sigma_m": SURVEY_NOISE_M,
            "control": CONTROL,
            "check": CHECK,
            "measurement_error_px": {"max": float(err.max()), "rms": float(np.sqrt(np.mean(err**2)))},
        },
        "targets": {
            t: {
                "X": float(all_xy[i, 0]),
                "Y": float(all_xy[i, 1]),
                "u": float(uv_all[i, 0]),
                "v": float(uv_all[i, 1]),
                "u_undistorted": float(uvu_all[i, 0]),
                "v_undistorted": float(uvu_all[i, 1]),
                "in_photo": bool(front[i] and 0 <= uv_all[i, 0] <= PHOTO[0] - 1 and 0 <= uv_all[i, 1] <= PHOTO[1] - 1),
                "gsd_m": float(gsd_all[i]),
                **({"u_measured": float(meas[t][0]), "v_measured": float(meas[t][1])} if t in meas else {}),
            }
            for i, t in enumerate(all_ids)
        },
    }
    write_text_atomic(out / "truth.json", json.dumps(truth, indent=1) + "\n")
    for name in ("facade.jpg", "camera.json", "facade_points.csv", "truth.json"):
        print(f"{out / name}: {(out / name).stat().st_size:,} bytes")
    print(f"target measurement error: max {err.max():.3f} px, rms {np.sqrt(np.mean(err**2)):.3f} px")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
