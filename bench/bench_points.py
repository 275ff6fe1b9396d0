"""Benchmark: large point counts (a benchmark, not a test).

A small synthetic photo (1200 x 800, moderate distortion, the facade seen obliquely) and
N points (default 100 000) at random facade positions projected through the known
camera with 0.3 px marking noise, all control points except every tenth (check). Each
command runs in its own subprocess, end to end, and reports its wall time and peak RSS
(the child's own ``ru_maxrss``, from ``os.wait4``):

  solve   ``rectify solve --json R.json``
  image   ``rectify image`` with its default outputs (GeoTIFF, DXF, HTML report, JSON, CSV)
  sheet   ``rectify sheet`` on the report ``image`` wrote

Also prints the size of each output. Writes a Markdown table to stdout.

    .venv/bin/python bench/bench_points.py [--n 100000] [--cache /tmp/rectify_bench_points] [--profile image]

``--profile CMD`` runs that command once more under cProfile and prints the 40 most
expensive functions (cumulative time).
"""

from __future__ import annotations

import argparse
import json
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
W, H = 1200, 800


def make_inputs(cache: Path, n: int) -> dict:
    """Write (once per n) the photo, the camera and the points into ``cache``."""
    import cv2
    import numpy as np

    sys.path.insert(0, str(REPO))
    from rectify import synthetic
    from rectify.formats.camera_files import write_camera

    cache.mkdir(parents=True, exist_ok=True)
    photo, camera, points = cache / "photo.jpg", cache / "camera.json", cache / f"points_{n}.csv"
    texture, shot = synthetic.oblique_scene(yaw_deg=25.0, image_size=(W, H), width_m=12.0, height_m=8.0)
    if not photo.exists():
        cv2.imwrite(str(photo), shot.render(texture, supersample=1), [cv2.IMWRITE_JPEG_QUALITY, 90])
    if not camera.exists():
        write_camera(shot.camera, camera, "json")
    if not points.exists():
        rng = np.random.default_rng(1)
        XY = np.column_stack([rng.uniform(0.2, 11.8, n), rng.uniform(0.2, 7.8, n)])
        roles = ["check" if i % 10 == 9 else "control" for i in range(n)]
        rows = synthetic.make_points(shot, XY, roles=roles, noise_px=0.3, seed=2)
        synthetic.write_points_csv(points, rows)
    return {"photo": str(photo), "camera": str(camera), "points": str(points)}


def commands(inputs: dict, out: Path) -> dict[str, list[str]]:
    """The three command lines (argv after ``python -m rectify``)."""
    common = ["--points", inputs["points"], "--camera", inputs["camera"], "--scale", "1:50"]
    return {
        "solve": ["solve", "--image", inputs["photo"], *common, "--json", str(out / "solve.report.json")],
        "image": ["image", inputs["photo"], *common, "-o", str(out / "image")],
        "sheet": ["sheet", str(out / "image" / "photo.report.json"), "-o", str(out / "sheet.pdf")],
    }


def run(argv: list[str], profile: bool = False) -> tuple[float, float, int]:
    """(wall s, peak RSS MB of this child, exit code) of ``python -m rectify argv``; the peak is the
    child's own ``ru_maxrss``, from ``os.wait4``."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    prof = Path(tempfile.gettempdir()) / f"rectify_bench_points_{os.getpid()}.prof"
    pre = ["-m", "cProfile", "-o", str(prof)] if profile else []
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t = time.perf_counter()
        proc = subprocess.Popen([sys.executable, *pre, "-m", "rectify", *argv], env=env, stdout=out, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t
        proc.returncode = rc = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if profile:
            pstats.Stats(str(prof)).sort_stats("cumulative").print_stats(40)
            prof.unlink()
        if rc:
            print(f"{argv[0]} exit {rc}: {err.read().strip()[-500:]}", file=sys.stderr)
    return wall, usage.ru_maxrss / 1024, rc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--cache", default="/tmp/rectify_bench_points")
    ap.add_argument("--cases", default="solve,image,sheet")
    ap.add_argument("--profile", default="")
    ap.add_argument("--make-only", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    cache = Path(a.cache)
    if a.make_only:
        print(json.dumps(make_inputs(cache, a.n)))
        return
    # the inputs are made in a child: a child's ru_maxrss starts from its parent's resident size at fork
    made = subprocess.run(
        [sys.executable, __file__, "--make-only", "--n", str(a.n), "--cache", a.cache],
        check=True,
        capture_output=True,
        text=True,
    )
    inputs = json.loads(made.stdout)
    out = cache / f"out_{a.n}"
    out.mkdir(exist_ok=True)
    cmds = commands(inputs, out)
    print(f"{a.n} points, photo {W} x {H}\n")
    print("| command | wall (s) | peak RSS (MB) | exit |\n|---|---:|---:|---:|")
    for name in a.cases.split(","):
        wall, peak, rc = run(cmds[name])
        print(f"| {name} | {wall:.1f} | {peak:.0f} | {rc} |", flush=True)
    for f in sorted((out / "image").glob("*")) + [out / "sheet.pdf"]:
        if f.exists():
            print(f"  {f.name}: {f.stat().st_size / 1e6:.1f} MB")
    if a.profile:
        run(cmds[a.profile], profile=True)


if __name__ == "__main__":
    main()
