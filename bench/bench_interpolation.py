"""Which interpolation should be the default? A measurement on synthetic truth.

Synthetic facades (rectify.synthetic: brick, plaster, windows, quadrant targets) are
photographed through a distorted camera (each photo pixel integrates 3x3 sub-pixel
rays), then rectified with each interpolation and compared with the true texture
resampled at the same output grid (each output pixel the exact mean of the k x k
texture pixels it covers):

- NCC and RMSE (grey levels) against the true texture, over the valid pixels;
- target error: quadrant-target centres found in the output vs their true positions
  (output pixels, RMS and max);
- the two-pass pipeline (cv2.undistort, then cv2.warpPerspective, both linear) for
  comparison.

    .venv/bin/python bench/bench_interpolation.py      (about a minute)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rectify import synthetic  # noqa: E402
from rectify.grid import OutputGrid  # noqa: E402
from rectify.homography import ProjectiveTransform  # noqa: E402
from rectify.resample.resampler import rectify_array  # noqa: E402
from rectify.resample.sampling import INTERPOLATIONS  # noqa: E402
from rectify.surface import PlaneSurface


def ncc(a, b, m):
    a = a[m].astype(np.float64).ravel()
    b = b[m].astype(np.float64).ravel()
    a -= a.mean()
    b -= b.mean()
    return float(a @ b / np.sqrt((a @ a) * (b @ b)))


def truth_at(tex, k: int):
    """The texture box-averaged over each output pixel: output GSD = k texture pixels and the
    grid's top-left corner on the texture's, so each output pixel is exactly a k x k block."""
    img = tex.image
    h, w = img.shape[:2]
    H, W = -(-h // k) * k, -(-w // k) * k
    img = cv2.copyMakeBorder(img, 0, H - h, 0, W - w, cv2.BORDER_REPLICATE)
    return cv2.resize(img, (W // k, H // k), interpolation=cv2.INTER_AREA)


def two_pass(photo, cam, transform, grid):
    t = grid.transform
    G = np.array([[t.a, 0, t.c + 0.5 * t.a], [0, t.e, t.f + 0.5 * t.e], [0, 0, 1]])
    und = cv2.undistort(photo, cam.K, cam.dist_opencv)
    return cv2.warpPerspective(
        und,
        PlaneSurface(transform).photo_homography() @ G,
        (grid.width, grid.height),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
    )


SCENES = {
    "oblique 35 deg, strong distortion": dict(yaw_deg=35, pitch_deg=5, distortion="strong"),
    "frontal, moderate distortion": dict(yaw_deg=0, pitch_deg=0, distortion="moderate"),
}


def main() -> int:
    rows = []
    for label, kw in SCENES.items():
        tex, shot = synthetic.oblique_scene(width_m=6, height_m=4, image_size=(1200, 900), target_radius_m=0.12, **kw)
        t0 = time.perf_counter()
        photo = shot.render(tex, supersample=3)
        print(f"{label}: rendered in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        transform = ProjectiveTransform(shot.homography_px_to_m())
        photo_gsd = float(np.median(shot.gsd(tex.target_xy())))
        for k in (1, 2, 3):  # output GSD in texture pixels (the texture has ~2x the photo's resolution)
            gsd = k / tex.px_per_m
            grid = OutputGrid.from_extent(0, 0, tex.width_m, tex.height_m, gsd)
            truth = truth_at(tex, k)[: grid.height, : grid.width]
            rel = gsd / photo_gsd
            tpx = grid.xy_to_colrow(tex.target_xy())
            radius = tex.target_radius_m / gsd
            candidates = {
                name: rectify_array(photo, shot.camera, PlaneSurface(transform), grid, name) for name in INTERPOLATIONS
            }
            ref_valid = candidates["linear"][1].copy()
            ref_valid[:4], ref_valid[-4:], ref_valid[:, :4], ref_valid[:, -4:] = False, False, False, False
            candidates["two-pass (linear x2)"] = (two_pass(photo, shot.camera, transform, grid), ref_valid)
            for name, (data, valid) in candidates.items():
                m = valid & ref_valid
                found = synthetic.find_targets(data, tpx, radius, strict=False)
                err = np.hypot(*(found - tpx).T)
                rmse = float(np.sqrt(np.mean((data[m].astype(float) - truth[m].astype(float)) ** 2)))
                rows.append(
                    (
                        label,
                        f"{rel:.1f}x",
                        name,
                        ncc(data, truth, m),
                        rmse,
                        float(np.sqrt(np.nanmean(err**2))),
                        float(np.nanmax(err)),
                    )
                )
    lines = [
        "| scene | output GSD / photo GSD | interpolation | NCC | RMSE (grey) | target RMS (px) | target max (px) |",
        "| --- | ---: | --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.4f} | {r[4]:.2f} | {r[5]:.3f} | {r[6]:.3f} |")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
