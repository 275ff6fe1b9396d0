"""Benchmark: automatic target measurement on a 20 MP photo with 30 targets.

Three photos 5472 x 3648 of a 12 x 8 m facade, 30 degrees oblique, moderate lens
distortion, 2 grey levels of noise, rendered once into ``--cache`` (supersample 1 to keep
the rendering under a minute; the timing does not depend on it):

(a) 30 quadrant targets from 4 seeds;  (b) 30 circular targets from 4 seeds;
(c) 30 ArUco markers (DICT_4X4_50), no seed.

Timed: :func:`rectify.targets.measure.measure_targets` on the decoded photo (grey
conversion included), median and minimum of ``--runs``; the JPEG decode is timed apart.
Also printed: RMSE against the true centres and the sigma ratio. Writes
bench/results_targets.md.

    .venv/bin/python bench/bench_targets.py
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import cv2
import numpy as np

from rectify.synthetic import facade_texture, oblique_scene
from rectify.synthetic.targets import with_circles, with_markers
from rectify.targets.measure import TargetSettings, measure_targets
from rectify.targets.records import FOUND, TargetCoord

SIZE = (5472, 3648)
RADIUS_M = 0.05


def layout() -> dict:
    xs, ys = np.linspace(0.6, 11.4, 6), np.linspace(0.6, 7.4, 5)
    return {f"T{k:02d}": (float(x), float(y)) for k, (y, x) in enumerate((y, x) for y in ys[::-1] for x in xs)}


def prepare(cache: str):
    """{case: (jpeg path, shot, ids, XY)}, rendering what the cache lacks."""
    os.makedirs(cache, exist_ok=True)
    lay = layout()
    ids, XY = list(lay), np.array(list(lay.values()))
    _, shot = oblique_scene(
        yaw_deg=30.0, image_size=SIZE, distortion="moderate", texture=facade_texture(12.0, 8.0, 50.0, targets={})
    )
    cases = {}
    for case in ("quadrant", "circle", "coded"):
        path = os.path.join(cache, f"{case}.jpg")
        if not os.path.exists(path):
            base = facade_texture(
                12.0,
                8.0,
                400.0,
                seed=3,
                targets=lay if case == "quadrant" else {},
                target_radius_m=RADIUS_M,
                labels=False,
            )
            tex = {
                "quadrant": lambda t: t,
                "circle": lambda t: with_circles(t, lay, RADIUS_M),
                "coded": lambda t: with_markers(
                    t, {p: (k, *xy) for k, (p, xy) in enumerate(lay.items())}, 2.5 * RADIUS_M
                ),
            }[case](base)
            t0 = time.perf_counter()
            img = shot.render(tex, supersample=1)
            rng = np.random.default_rng(1)
            img = np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)
            cv2.imwrite(path, img, [cv2.IMWRITE_JPEG_QUALITY, 95])
            print(f"rendered {path} in {time.perf_counter() - t0:.0f} s")
        cases[case] = path
    return cases, shot, ids, XY


def run_case(case: str, path: str, shot, ids, XY, runs: int) -> dict:
    t0 = time.perf_counter()
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    decode = time.perf_counter() - t0
    uv, _ = shot.project(XY)
    coords = [TargetCoord(i, *xy) for i, xy in zip(ids, XY)]
    seeds = [] if case == "coded" else [(ids[k], *(uv[k] + 0.3), None) for k in (0, 5, 24, 29)]
    settings = (
        TargetSettings(dictionary="DICT_4X4_50", marker_rule="T{id:02d}") if case == "coded" else TargetSettings()
    )
    wall, cpu = [], []
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        res = measure_targets(img, coords, shot.camera, seeds=seeds, settings=settings)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    e = np.array([[r.u - uv[k, 0], r.v - uv[k, 1]] for k, r in enumerate(res.records) if r.status == FOUND])
    s = np.array([r.sigma_px for r in res.records if r.status == FOUND])
    across = 2 * RADIUS_M / shot.gsd(XY) * (1.25 if case == "coded" else 1.0)
    return {
        "case": case,
        "found": res.counts["found"],
        "decode": decode,
        "wall": float(np.median(wall)),
        "min": float(np.min(wall)),
        "cpu": float(np.median(cpu)),
        "rmse": float(np.sqrt(np.mean(e**2))),
        "sigma": float(np.sqrt(np.mean(s**2))),
        "across": (float(across.min()), float(across.max())),
    }


def report(rows: list[dict]) -> str:
    lines = [
        f"Photo {SIZE[0]}x{SIZE[1]} ({SIZE[0] * SIZE[1] / 1e6:.0f} MP) JPEG q95, 30 targets, "
        f"{os.cpu_count()} cores, {platform.machine()}, Python {platform.python_version()}, OpenCV "
        f"{cv2.__version__}; load average {os.getloadavg()[0]:.1f} at the end.",
        "",
        "| case | found | measure, median (s) | min (s) | CPU (s) | JPEG decode (s) | targets across (px) "
        "| RMSE per coord (px) | RMS sigma_px |",
        "| --- | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['found']}/30 | {r['wall']:.2f} | {r['min']:.2f} | {r['cpu']:.2f} | "
            f"{r['decode']:.2f} | {r['across'][0]:.0f}-{r['across'][1]:.0f} | {r['rmse']:.3f} | "
            f"{r['sigma']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cache", default="/tmp/rectify_bench_targets")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    cases, shot, ids, XY = prepare(args.cache)
    rows = [run_case(c, p, shot, ids, XY, args.runs) for c, p in cases.items()]
    text = report(rows)
    print(text)
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results_targets.md")
    with open(out, "w") as fh:
        fh.write("# Automatic targets on a 20 MP photo (bench_targets.py)\n\n" + text)


if __name__ == "__main__":
    main()
