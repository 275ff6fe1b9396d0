"""Benchmark: rectifying a 40-megapixel photo (a benchmark, not a test).

One run, one machine, side by side, on a 7296 x 5472 synthetic photo (JPEG q95, made
once into a cache folder outside the repo) taken with the Huawei P20 Pro of the
method paper (f = 9700 px, k1 0.139159, k2 -0.722893, k3 -1.369630; the Agisoft P1, P2
are used as OpenCV p1, p2 here), rectified to an output of about the same size:

  a   floor: one cv2.remap (linear) with precomputed maps, photo in memory
  a3  the same floor with the default interpolation (cubic)
  b   our resampling: rectify_array (default interpolation), maps included, photo in memory
  bl  the same with linear interpolation
  bm  our map building alone (all tiles, no remap)
  c   the user's two-pass script: cv2.imread, cv2.undistort + cv2.warpPerspective,
      cv2.imwrite PNG with default flags (timed in its own process, start to end)
  d   `rectify image` end to end with its default outputs (subprocess, start to end);
      skipped with a note when `rectify image --help` fails
  f   the floor of a whole process: cv2.imread, one cv2.remap (linear, maps precomputed and
      loaded before the clock starts), cv2.imwrite JPEG (the script's own time)
  c2, d2, f2  the same three for an output much coarser than the photo: the same extent at
      COARSE_GSD (about 2 photo pixels per output pixel where the photo is coarsest)

Each case runs in a fresh subprocess (3 times; the median wall time is reported) and
reports its own peak RSS (``ru_maxrss``; for c and d the whole process including the
interpreter and imports). Writes a Markdown table to stdout and to bench/results.md.

    .venv/bin/python bench/bench_image.py [--cache /tmp/rectify_bench] [--repeat 3] [--cases a,b,c,d]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

# numpy, OpenCV and rectify are imported inside the functions on purpose: the driver
# process stays small, because on Linux a child's ru_maxrss starts from the parent's
# resident size at fork/exec, and every case runs in its own child.
HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))

W, H = 7296, 5472
#: The coarse case's GSD, metres: the photo's GSD over the bench extent is 3.0-5.3 mm, so
#: every output pixel covers at least 2 photo pixels (rectify decodes the JPEG at 1/2).
COARSE_GSD = 0.011

P20 = dict(
    width=W,
    height=H,
    fx=9700.0,
    fy=9700.0,
    cx=3797.32,
    cy=2783.57,
    k1=0.139159,
    k2=-0.722893,
    k3=-1.369630,
    p1=-0.000434,
    p2=0.001312,
    name="huawei-p20-pro (bench)",
)


# ---- the scene ------------------------------------------------------------------------------


def scene():
    """(camera, transform px->m, grid, control XY) of the bench: the camera 25 degrees
    oblique to a 30 m x 20 m facade, the output grid over what the photo sees at a GSD
    that gives about 40 MP."""
    import numpy as np

    from rectify import synthetic
    from rectify.camera import BrownCamera
    from rectify.grid import OutputGrid, auto_extent
    from rectify.homography import ProjectiveTransform
    from rectify.surface import PlaneSurface

    cam = BrownCamera(**P20)
    shot = synthetic.SyntheticShot.from_angles(cam, C=(10.0, 8.0, 30.0), yaw_deg=25.0, pitch_deg=3.0)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    ctrl = []
    for fu in (0.1, 0.5, 0.9):
        for fv in (0.1, 0.5, 0.9):
            uv_u = cam.undistort(np.array([[fu * W, fv * H]]))
            ctrl.append(transform(uv_u)[0])
    ctrl = np.array(ctrl)
    x0, y0, x1, y1 = auto_extent(PlaneSurface(transform), cam, ctrl, margin=0.0)
    gsd = float(np.sqrt((x1 - x0) * (y1 - y0) / (W * H)))
    grid = OutputGrid.from_extent(x0, y0, x1, y1, round(gsd, 5))
    return cam, shot, transform, grid, ctrl


def make_inputs(cache: Path) -> dict:
    """Write (once) the photo, the camera and the points into ``cache``."""
    import cv2
    import numpy as np

    from rectify import synthetic
    from rectify.formats.camera_files import write_camera

    cache.mkdir(parents=True, exist_ok=True)
    photo = cache / "photo40mp.jpg"
    if not photo.exists():
        rng = np.random.default_rng(0)
        img = np.zeros((H, W, 3), np.float32)
        for cell, amp in ((400, 60), (60, 40), (8, 25)):  # coarse to fine texture
            g = rng.standard_normal((H // cell + 2, W // cell + 2, 3)).astype(np.float32)
            img += amp * cv2.resize(g, (W, H), interpolation=cv2.INTER_CUBIC)
        img += 8 * rng.standard_normal((H, W, 3)).astype(np.float32)  # sensor noise / grain
        img = np.clip(img + 128, 0, 255).astype(np.uint8)
        cv2.imwrite(str(photo), img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    cam, shot, transform, grid, ctrl = scene()
    camera = cache / "p20.json"
    write_camera(cam, camera, "json")
    rows = synthetic.make_points(shot, ctrl, ids=[f"C{i + 1}" for i in range(len(ctrl))])
    points = cache / "points.csv"
    synthetic.write_points_csv(points, rows)
    x0, y0, x1, y1 = grid.extent
    return {
        "photo": str(photo),
        "camera": str(camera),
        "points": str(points),
        "gsd": grid.gsd,
        "extent": f"{x0!r},{y0!r},{x1!r},{y1!r}",
        "grid": f"{grid.width}x{grid.height}",
    }


# ---- the cases (each runs in its own process) -----------------------------------------------


def timed(fn) -> tuple[float, float]:
    """(wall s, CPU s of all threads) of fn()."""
    t, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t, time.process_time() - c


def case_floor(inputs: dict, interp: str) -> tuple[float, float]:
    import cv2

    from rectify.resample.resampler import Resampler
    from rectify.resample.sampling import INTERPOLATIONS
    from rectify.surface import PlaneSurface

    cam, shot, transform, grid, _ = scene()
    photo = cv2.imread(inputs["photo"], cv2.IMREAD_UNCHANGED)
    rs = Resampler(photo, cam, PlaneSurface(transform), grid, antialias="off")
    map_u, map_v, _ = rs.maps(0, 0, grid.height, grid.width)  # precomputed: not timed
    return timed(lambda: cv2.remap(photo, map_u, map_v, INTERPOLATIONS[interp], borderMode=cv2.BORDER_CONSTANT))


def case_ours(inputs: dict, interp: str | None) -> tuple[float, float]:
    import cv2

    from rectify.resample.resampler import rectify_array
    from rectify.resample.sampling import DEFAULT_INTERPOLATION
    from rectify.surface import PlaneSurface

    cam, shot, transform, grid, _ = scene()
    photo = cv2.imread(inputs["photo"], cv2.IMREAD_UNCHANGED)
    return timed(lambda: rectify_array(photo, cam, PlaneSurface(transform), grid, interp or DEFAULT_INTERPOLATION))


def case_maps(inputs: dict) -> tuple[float, float]:
    import numpy as np

    from rectify.resample.resampler import DEFAULT_TILE, Resampler
    from rectify.surface import PlaneSurface

    cam, shot, transform, grid, _ = scene()
    rs = Resampler(np.zeros((H, W), np.uint8), cam, PlaneSurface(transform), grid, antialias="off")

    def all_maps():
        for row0 in range(0, grid.height, DEFAULT_TILE):
            for col0 in range(0, grid.width, DEFAULT_TILE):
                rs.maps(row0, col0, min(DEFAULT_TILE, grid.height - row0), min(DEFAULT_TILE, grid.width - col0))

    return timed(all_maps)


TWO_PASS = """
import sys, time, cv2, numpy as np
t = time.perf_counter()
photo, out, K, D, M, w, h = sys.argv[1], sys.argv[2], np.array({K}), np.array({D}), np.array({M}), {w}, {h}
img = cv2.imread(photo)
und = cv2.undistort(img, K, D)
res = cv2.warpPerspective(und, M, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
cv2.imwrite(out, res)
print(time.perf_counter() - t)
"""


FLOOR = """
import sys, time, cv2, numpy as np
maps = np.load(sys.argv[3])
map_u, map_v = maps["u"], maps["v"]
t = time.perf_counter()
img = cv2.imread(sys.argv[1])
res = cv2.remap(img, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
cv2.imwrite(sys.argv[2], res)
print(time.perf_counter() - t)
"""


def coarse_grid(grid):
    """The bench extent at COARSE_GSD."""
    from rectify.grid import OutputGrid

    x0, y0, x1, y1 = grid.extent
    return OutputGrid.from_extent(x0, y0, x1, y1, COARSE_GSD)


def write_floor(inputs: dict, cache: Path, coarse: bool) -> list[str]:
    """The floor script and its maps (exact, linear, no antialias); its command line."""
    import numpy as np

    from rectify.resample.resampler import Resampler
    from rectify.surface import PlaneSurface

    cam, shot, transform, grid, _ = scene()
    grid = coarse_grid(grid) if coarse else grid
    rs = Resampler(np.zeros((H, W), np.uint8), cam, PlaneSurface(transform), grid, antialias="off")
    map_u, map_v, _ = rs.maps(0, 0, grid.height, grid.width)
    tag = "_coarse" if coarse else ""
    np.savez(cache / f"floor_maps{tag}.npz", u=map_u, v=map_v)
    script = cache / "floor.py"
    script.write_text(FLOOR)
    return [
        sys.executable,
        str(script),
        inputs["photo"],
        str(cache / "work" / f"floor{tag}.jpg"),
        str(cache / f"floor_maps{tag}.npz"),
    ]


def write_two_pass(inputs: dict, cache: Path, coarse: bool = False) -> list[str]:
    """Write the user's two-pass script; return its command line (it prints its own time)."""
    import numpy as np

    from rectify.surface import PlaneSurface

    cam, shot, transform, grid, _ = scene()
    grid = coarse_grid(grid) if coarse else grid
    t = grid.transform
    G = np.array([[t.a, 0, t.c + 0.5 * t.a], [0, t.e, t.f + 0.5 * t.e], [0, 0, 1]])
    M = PlaneSurface(transform).photo_homography() @ G  # output pixel -> undistorted pixel
    tag = "_coarse" if coarse else ""
    script = cache / f"two_pass{tag}.py"
    script.write_text(
        TWO_PASS.format(K=cam.K.tolist(), D=cam.dist_opencv.tolist(), M=M.tolist(), w=grid.width, h=grid.height)
    )
    return [sys.executable, str(script), inputs["photo"], str(cache / "work" / f"two_pass{tag}.png")]


def rectify_cli() -> list[str] | None:
    exe = Path(sys.executable).with_name("rectify")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "rectify.cli"]
    try:
        ok = subprocess.run(cmd + ["image", "--help"], capture_output=True, timeout=120).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        ok = False
    return cmd if ok else None


def cli_command(inputs: dict, cache: Path, coarse: bool = False) -> list[str] | None:
    cmd = rectify_cli()
    if cmd is None:
        return None
    gsd = COARSE_GSD if coarse else inputs["gsd"]
    return cmd + [
        "image",
        inputs["photo"],
        "--points",
        inputs["points"],
        "--points-frame",
        "raw",
        "--camera",
        inputs["camera"],
        "--gsd",
        repr(gsd),
        "--extent",
        inputs["extent"],
        "-o",
        str(cache / "work" / ("cli_out_coarse" if coarse else "cli_out")),
    ]


def run_case(name: str, inputs: dict, work: Path) -> dict:
    """Inside the case's own process: wall and CPU (all threads) time of the operation."""
    if name == "a":
        t = case_floor(inputs, "linear")
    elif name == "a3":
        from rectify.resample.sampling import DEFAULT_INTERPOLATION

        t = case_floor(inputs, DEFAULT_INTERPOLATION)
    elif name == "b":
        t = case_ours(inputs, None)
    elif name == "bl":
        t = case_ours(inputs, "linear")
    elif name == "bm":
        t = case_maps(inputs)
    else:
        raise SystemExit(f"unknown case {name}")
    return {"time": t[0], "cpu": t[1]}


def spawn(cmd: list[str]) -> tuple[float, float, float, str, str, int]:
    """Run ``cmd``; (wall s, peak RSS MB and CPU s of that process and its children, stdout, stderr, rc).

    os.wait4 gives the rusage of this one child. The driver imports nothing heavy: on
    Linux a child's ru_maxrss starts from the parent's resident size at fork/exec.
    """
    import tempfile

    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=out, stderr=err, text=True)
        _, status, usage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        cpu = usage.ru_utime + usage.ru_stime
        return wall, usage.ru_maxrss / 1024, cpu, out.read(), err.read(), p.returncode


LABELS = {
    "a": "(a) floor: one `cv2.remap` linear, maps precomputed",
    "a3": "(a') floor with the default interpolation (cubic)",
    "b": "(b) `rectify_array`, default (cubic), maps included",
    "bl": "(b') `rectify_array`, linear, maps included",
    "bm": "(b'') our maps alone (all tiles)",
    "c": "(c) two-pass script: imread, undistort + warpPerspective, imwrite PNG",
    "d": "(d) `rectify image` end to end (default outputs)",
    "f": "(f) floor, whole process: imread, one linear remap (maps precomputed), imwrite JPEG",
    "c2": "(c2) coarse output: two-pass script",
    "d2": "(d2) coarse output: `rectify image` end to end (default outputs)",
    "f2": "(f2) coarse output: floor (imread, one remap, imwrite JPEG)",
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cache", default="/tmp/rectify_bench")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cases", default="a,a3,b,bl,bm,c,d,f,c2,d2,f2")
    ap.add_argument("--case", help=argparse.SUPPRESS)  # internal: run one case in this process
    ap.add_argument("--out", default=str(HERE / "results.md"))
    args = ap.parse_args(argv)
    cache = Path(args.cache)
    work = cache / "work"
    work.mkdir(parents=True, exist_ok=True)
    if args.case == "prepare":
        prepare(cache)
        return 0
    if args.case:
        inputs = json.loads((cache / "inputs.json").read_text())
        print(json.dumps(run_case(args.case, inputs, work)))
        return 0

    me = [sys.executable, str(Path(__file__).resolve()), "--cache", str(cache)]
    wall, _, _, _, err, rc = spawn(me + ["--case", "prepare"])
    if rc != 0:
        raise SystemExit(f"preparing the inputs failed: {err.strip()[-2000:]}")
    inputs = json.loads((cache / "inputs.json").read_text())
    notes = []
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    for name in ("d", "d2"):
        if name in cases and inputs["cli"] is None:
            cases.remove(name)
            notes.append(f"({name}) skipped: `rectify image --help` failed (the CLI is not installed yet).")
    results, failed = run_all(cases, inputs, me, cache, args.repeat, notes)
    text = "\n".join(report_lines(summarise(cases, results, failed), results, inputs, args.repeat, notes)) + "\n"
    print(text)
    Path(args.out).write_text(text)
    return 0


def prepare(cache: Path) -> None:
    """Make (once) the photo, the two-pass script and the CLI command; write inputs.json.

    rectify's modules are byte-compiled first, as ``pip install`` does for a regular
    install: with an editable install and ``PYTHONDONTWRITEBYTECODE`` set (as on this
    machine) every run would otherwise compile ~150 modules at start-up (~0.2 s), which a
    user's installed copy never does, while OpenCV and numpy come compiled."""
    import compileall

    import rectify

    compileall.compile_dir(os.path.dirname(rectify.__file__), quiet=1)
    inputs = make_inputs(cache)
    import cv2
    import numpy as np

    inputs["two_pass"] = write_two_pass(inputs, cache)
    inputs["two_pass_coarse"] = write_two_pass(inputs, cache, coarse=True)
    inputs["floor"] = write_floor(inputs, cache, coarse=False)
    inputs["floor_coarse"] = write_floor(inputs, cache, coarse=True)
    inputs["cli"] = cli_command(inputs, cache)
    inputs["cli_coarse"] = cli_command(inputs, cache, coarse=True)
    inputs["coarse_grid"] = "{0.width}x{0.height}".format(coarse_grid(scene()[3]))
    inputs["versions"] = f"OpenCV {cv2.__version__}, numpy {np.__version__}"
    (cache / "inputs.json").write_text(json.dumps(inputs))


def run_all(cases: list[str], inputs: dict, me: list[str], cache: Path, repeat: int, notes: list):
    """({case: [run dicts]}, failed cases): every case ``repeat`` times, each in its own process."""
    results = {name: [] for name in cases}
    failed = set()
    # Interleaved (a b c d a b c d ...) so that load from other work hits every case alike.
    for _ in range(repeat):
        for name in cases:
            if name in failed:
                continue
            scripts = {"c": "two_pass", "c2": "two_pass_coarse", "f": "floor", "f2": "floor_coarse"}
            if name in scripts:
                cmd = inputs[scripts[name]]
            elif name in ("d", "d2"):
                shutil.rmtree(cache / "work" / ("cli_out" if name == "d" else "cli_out_coarse"), ignore_errors=True)
                cmd = inputs["cli" if name == "d" else "cli_coarse"]
            else:
                cmd = me + ["--case", name]
            wall, peak, cpu, out, err, rc = spawn(cmd)
            if rc != 0:
                notes.append(f"{LABELS[name]}: failed ({rc}): {err.strip()[-500:]}")
                failed.add(name)
                continue
            if name in scripts:
                run = {"time": wall, "cpu": cpu, "inner": float(out.strip().splitlines()[-1])}
            elif name in ("d", "d2"):
                run = {"time": wall, "cpu": cpu}
            else:
                run = json.loads(out.strip().splitlines()[-1])
            results[name].append({**run, "peak_mb": peak})
    return results, failed


def summarise(cases: list[str], results: dict, failed: set) -> list[tuple]:
    """(name, median, min, CPU, peak MB, note) per case that ran; failed ones leave ``results``."""
    rows = []
    for name in cases:
        runs = results.get(name)
        if not runs or name in failed:
            results.pop(name, None)
            continue
        med = statistics.median(r["time"] for r in runs)
        best = min(r["time"] for r in runs)
        cpu = statistics.median(r["cpu"] for r in runs)
        peak = max(r["peak_mb"] for r in runs)
        extra = ""
        if "inner" in runs[0]:
            extra = f" (script body {statistics.median(r['inner'] for r in runs):.2f} s)"
        rows.append((name, med, best, cpu, peak, extra))
        print(f"{name}: {med:.3f} s (min {best:.3f}, cpu {cpu:.2f}), peak {peak:.0f} MB{extra}", file=sys.stderr)
    return rows


def report_lines(rows: list[tuple], results: dict, inputs: dict, repeat: int, notes: list) -> list[str]:
    """The Markdown of bench/results.md."""
    mb = lambda n: n / 2**20  # noqa: E731
    photo_mb = mb(W * H * 3)
    gw, gh = (int(x) for x in inputs["grid"].split("x"))
    out_mb = mb(gw * gh * 3)
    floor = results.get("a") and statistics.median(r["time"] for r in results["a"])
    floor3 = results.get("a3") and statistics.median(r["time"] for r in results["a3"])
    lines = [
        f"Photo {W}x{H} (40 MP) JPEG q95 -> output {inputs['grid']} at GSD {inputs['gsd']:.5f} m; "
        f"{os.cpu_count()} cores, {platform.machine()}, Python {platform.python_version()}, "
        f"{inputs['versions']}; median of {repeat} runs, each in its own process; "
        f"load average {os.getloadavg()[0]:.1f} at the end (other work on the machine slows every case).",
        "",
        "| case | wall time, median (s) | min (s) | CPU (s) | median vs floor | peak RSS (MB) |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, med, best, cpu, peak, extra in rows:
        ratio = ""
        if name in ("b", "bl", "bm", "a3") and floor:
            ratio = f"{med / floor:.2f}x"
            if name == "b" and floor3:
                ratio += f" ({med / floor3:.2f}x cubic floor)"
        lines.append(f"| {LABELS[name]}{extra} | {med:.2f} | {best:.2f} | {cpu:.2f} | {ratio} | {peak:.0f} |")
    lines += [
        "",
        f"Input {photo_mb:.0f} MB + output {out_mb:.0f} MB (8-bit BGR): the 3x memory target is "
        f"{3 * (photo_mb + out_mb):.0f} MB. Times of (a)-(b'') are the operation alone (photo decoded, "
        "not timed); (c) and (d) are whole processes, start-up and imports included. Peak RSS is "
        "per process (os.wait4) and includes the interpreter, numpy and OpenCV, and for (a) the "
        "two whole-image float32 maps.",
    ]
    med = {k: statistics.median(r["time"] for r in v) for k, v in results.items() if v}
    lo = {k: min(r["time"] for r in v) for k, v in results.items() if v}
    for d, c, f, what in (
        ("d", "c", "f", f"40 MP -> {inputs['grid']}"),
        ("d2", "c2", "f2", f"40 MP -> {inputs.get('coarse_grid')} (coarse)"),
    ):
        if d in med and c in med:
            line = (
                f"End to end, {what}: `rectify image` / two-pass script = {med[d] / med[c]:.2f} "
                f"(medians; minima {lo[d] / lo[c]:.2f})"
            )
            if f in med:
                body = statistics.median(r["inner"] for r in results[f])
                line += (
                    f", / floor process = {med[d] / med[f]:.2f} (minima {lo[d] / lo[f]:.2f}; the floor "
                    f"process includes start-up, imports and loading its maps), / floor body "
                    f"(read + remap + write, {body:.2f} s) = {med[d] / body:.2f}"
                )
            lines.append(line + ".")
    lines += [f"Note: {n}" for n in notes]
    return lines


if __name__ == "__main__":
    raise SystemExit(main())
