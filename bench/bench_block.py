"""Benchmark: a photo block along a long synthetic facade (a benchmark, not a test).

N photos (default 12) of W x H pixels (default 3000 x 2000) taken along a facade with about
40 % overlap, mild distortion, a calibrated camera; control points at the bottom and the top
every 6 m (each photo sees about four), check points at mid-height every 3 m. Each case runs
in its own process (peak RSS from ``os.wait4``), from photos cached as JPEG (quality 95; rendered
once, in a process of their own, from a texture drawn in segments as fine as the photos):

  block      ``rectify.block.solve.solve_block`` on the photos' files (each decoded when a step
             needs it, reduced for SIFT, in full for the refinement, one at a time: the
             peak RSS stays far below the photos' size); ties + adjustment, the adjustment
             timed alone by running it again on the same observations
  per-photo  every photo solved alone with the same control (``rectify.solution.solve``)

and both give the check RMSE against the surveyed positions. Writes a Markdown table to stdout.

    .venv/bin/python bench/bench_block.py [--photos 12] [--size 3000x2000] [--cache DIR] [--profile]
    .venv/bin/python bench/bench_block.py --photos 50 --size 5472x3648      # the issue's 50 x 20 MP
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
STEP_M, HEIGHT_M = 6.0, 8.0


#: The facade texture is drawn in segments of this length (metres), each with its own seed, so a
#: photo is rendered from the one or two segments it sees: the texture can match the photos'
#: resolution (about 420 px/m for 20 MP) along a facade of 300 m without being held whole.
SEGMENT_M = 20.0
#: Margin around a photo's centre for the part of the texture it is rendered from, metres.
HALF_VIEW_M = 9.5


class _Segments:
    """The long facade texture, drawn segment by segment on demand (the last two kept)."""

    def __init__(self, ppm: float):
        self.ppm, self.cache = ppm, {}

    def get(self, k: int):
        from rectify.synthetic import facade_texture

        if k not in self.cache:
            if len(self.cache) >= 2:
                self.cache.pop(min(self.cache))
            self.cache[k] = facade_texture(SEGMENT_M, HEIGHT_M, self.ppm, seed=5 + k, targets={}, labels=False).image
        return self.cache[k]

    def around(self, x0: float, x1: float):
        """A FacadeTexture of the facade between x0 and x1 metres (x0 >= 0), in the facade's frame."""
        import numpy as np
        from affine import Affine

        from rectify.synthetic.texture import FacadeTexture

        k0, k1 = int(x0 // SEGMENT_M), int(x1 // SEGMENT_M)
        strip = np.hstack([self.get(k) for k in range(k0, k1 + 1)])
        c0 = int(round((x0 - k0 * SEGMENT_M) * self.ppm))
        c1 = int(round((x1 - k0 * SEGMENT_M) * self.ppm))
        image = np.ascontiguousarray(strip[:, c0:c1])
        left = k0 * SEGMENT_M + c0 / self.ppm
        transform = Affine.translation(left, image.shape[0] / self.ppm) * Affine.scale(1.0 / self.ppm, -1.0 / self.ppm)
        return FacadeTexture(image, transform, {}, left + image.shape[1] / self.ppm, HEIGHT_M, self.ppm)


def make_inputs(cache: Path, n: int, w: int, h: int) -> None:
    """Render (once per configuration) the photos as JPEG (quality 95) and write the block description."""
    import cv2
    import numpy as np

    from rectify.synthetic import SyntheticShot, make_camera

    if (cache / "block.json").exists():
        return
    cache.mkdir(parents=True, exist_ok=True)
    length = STEP_M * (n - 1) + 12.0
    fx = 1.0 * w  # a 3:2 frame
    distance = 13.0 * fx / w  # a photo about 13 m wide and 8.7 m high
    # the texture as fine as the photos at their centre, a whole number of pixels per segment
    segments = _Segments(round(SEGMENT_M * fx / distance) / SEGMENT_M)
    cam = make_camera(w, h, fx, distortion="mild")
    spots = [(float(x), y) for x in np.arange(0.5, length, STEP_M) for y in (1.0, 7.0)]
    control = {f"C{i:03d}": xy for i, xy in enumerate(spots)}
    check = {f"K{i:03d}": (float(x), 4.0) for i, x in enumerate(np.arange(1.5, length - 1, 3.0))}
    photos = []
    rng = np.random.default_rng(1)
    for j in range(n):
        x = 6.0 + STEP_M * j
        shot = SyntheticShot.from_angles(cam, (x, HEIGHT_M / 2, distance), yaw_deg=3.0 if j % 2 else -3.0)
        img = shot.render(segments.around(max(0.0, x - HALF_VIEW_M), min(length, x + HALF_VIEW_M)), supersample=1)
        path = cache / f"p{j:03d}.jpg"
        cv2.imwrite(str(path), img, [cv2.IMWRITE_JPEG_QUALITY, 95])
        del img
        pts = []
        for pid, (X, Y) in {**control, **check}.items():
            uv, front = shot.project(np.array([[X, Y]]))
            u, v = uv[0]
            if front[0] and 20 <= u <= w - 21 and 20 <= v <= h - 21:
                du, dv = rng.normal(0.0, 0.3, 2)  # marking noise, pixels
                pts.append([pid, float(u + du), float(v + dv), X, Y, "control" if pid in control else "check"])
        photos.append({"image": str(path), "points": pts})
        print(f"rendered {path}", file=sys.stderr, flush=True)
    camera = {k: getattr(cam, k) for k in ("width", "height", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")}
    (cache / "block.json").write_text(json.dumps({"camera": camera, "photos": photos}))


def _load(cache: Path):
    from rectify.block.photos import BlockPhoto
    from rectify.camera import BrownCamera
    from rectify.points import ControlPoint, PointSet

    spec = json.loads((cache / "block.json").read_text())
    cam = BrownCamera(**spec["camera"], name="bench")
    photos = [
        BlockPhoto(
            f"p{j:03d}",
            cam,
            (cam.width, cam.height),
            PointSet(tuple(ControlPoint(i, u, v, X, Y, r) for i, u, v, X, Y, r in p["points"]), source=f"p{j}"),
        )
        for j, p in enumerate(spec["photos"])
    ]
    return photos, [p["image"] for p in spec["photos"]]


def child(case: str, cache: Path, n: int, w: int, h: int, profile: bool = False) -> dict:
    if case == "make":  # in a process of its own: a child's peak RSS starts at its parent's
        make_inputs(cache, n, w, h)
        return {}
    import numpy as np

    photos, paths = _load(cache)
    t0 = time.perf_counter()
    if case == "block":
        from rectify.block.adjust import adjust_block
        from rectify.block.report import tie_points_section
        from rectify.block.solve import solve_block
        from rectify.block.sources import PhotoSource

        # the photos as files: each decoded when a step needs it (reduced for SIFT, in full for
        # the refinement), one at a time
        sources = [PhotoSource(p.size, path) for p, path in zip(photos, paths)]
        if profile:
            import cProfile
            import pstats

            prof = cProfile.Profile()
            sol = prof.runcall(solve_block, photos, sources)
            pstats.Stats(prof, stream=sys.stderr).sort_stats("cumulative").print_stats(25)
        else:
            sol = solve_block(photos, sources)
        total = time.perf_counter() - t0
        t2 = time.perf_counter()
        adjust_block(photos, sol.fit.obs, sol.fit.transforms)
        adjust = time.perf_counter() - t2
        v = np.array([c["XY"] - np.array(c["surveyed"]) for c in sol.checks.values()])
        return {
            "wall": total,
            "ties": total - adjust,
            "adjust": adjust,
            "ties_n": sol.fit.obs.point_ids.__len__() - int(sol.fit.obs.is_control.sum()),
            "unknowns": sol.fit.n_unknowns,
            "rmse_check_m": float(np.sqrt(np.mean(np.sum(v**2, axis=1)))),
            "sigma0": sol.fit.sigma0,
            "tie_rms_px": tie_points_section(sol)["rms_px"],
        }
    from rectify.solution import solve

    res = []
    for p in photos:
        s = solve(p.points, p.camera, p.size)
        res += list(s.check_residuals)
    v = np.array(res)
    return {"wall": time.perf_counter() - t0, "rmse_check_m": float(np.sqrt(np.mean(np.sum(v**2, axis=1))))}


def run(case: str, cache: Path, argv: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    cmd = [sys.executable, __file__, "--child", case, "--cache", str(cache), *argv]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, env=env)
    out = p.stdout.read() if p.stdout else b""
    _, status, usage = os.wait4(p.pid, 0)
    if status != 0:
        raise SystemExit(f"{case} failed")
    return dict(json.loads(out.decode().strip().splitlines()[-1]), rss_mb=usage.ru_maxrss / 1024)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--photos", type=int, default=12)
    ap.add_argument("--size", default="3000x2000")
    ap.add_argument("--cache", default=None)
    ap.add_argument("--child", default=None)
    ap.add_argument("--profile", action="store_true", help="the block case under cProfile (top 25 on stderr)")
    a = ap.parse_args()
    w, h = (int(x) for x in a.size.split("x"))
    cache = Path(a.cache or f"/tmp/rectify_bench_block_{a.photos}_{w}x{h}")
    if a.child:
        print(json.dumps(child(a.child, cache, a.photos, w, h, a.profile)))
        return
    argv = ["--photos", str(a.photos), "--size", a.size] + (["--profile"] if a.profile else [])
    run("make", cache, argv)
    b, p = run("block", cache, argv), run("per-photo", cache, argv)
    mp = w * h / 1e6
    rgb_mb = a.photos * w * h * 3 / 2**20
    print(
        f"{a.photos} photos of {mp:.0f} MP ({w}x{h}; {rgb_mb:.0f} MB as RGB), {os.cpu_count()} cores, "
        f"load {os.getloadavg()[0]:.1f}; sigma0 {b['sigma0']:.2f}\n"
    )
    print(
        "| case | wall (s) | ties (s) | adjustment (s) | tie points | tie RMS (px) | unknowns | peak RSS (MB) "
        "| check RMSE (mm) |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    print(
        f"| block | {b['wall']:.1f} | {b['ties']:.1f} | {b['adjust']:.1f} | {b['ties_n']} | {b['tie_rms_px']:.3f} | "
        f"{b['unknowns']} | {b['rss_mb']:.0f} | {b['rmse_check_m'] * 1e3:.2f} |"
    )
    print(
        f"| photo by photo | {p['wall']:.1f} | - | - | - | - | - | {p['rss_mb']:.0f} | {p['rmse_check_m'] * 1e3:.2f} |"
    )


if __name__ == "__main__":
    main()
