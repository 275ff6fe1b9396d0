"""Benchmark: does `rectify batch` keep the machine busy? (a benchmark, not a test)

The case: **8 facades of 20 MP photos**. Synthetic photos (5472 x 3648 JPEG
q92, textured noise from coarse to fine as in bench/bench_image.py, a different texture per
photo), made once into a cache folder outside the repo (``--work``, default
/tmp/rectify_bench_batch20), with their camera (mild distortion) and exact points (7 control,
2 check per photo, from :func:`rectify.synthetic.make_points`). The facades differ: view
angle, distance, output GSD (outputs of about 7 to 20 MP), and the *last* facade of the
project is a **mosaic of 2 photos** with the largest output, the longest facade, so that a
batch that takes the facades in project order leaves it running alone at the end. Default
outputs (GeoTIFF, JPEG + world file, DXF, PDF sheet, JSON and HTML reports; scale 1:50).

`rectify batch --force --no-progress` runs with ``--jobs 1`` and ``--jobs 2`` (``--jobs``
to choose), each run its own process, interleaved, ``--repeat`` times.

**CPU time, honestly.** Pool workers are started by a fork server, which the batch starts
but does not wait for, so neither their CPU nor the fork server's is in the batch
process's own rusage (that was this bench's blind spot before: it showed 0.9 s of CPU for
a 2-worker run). This driver makes itself a *child subreaper* (Linux
``prctl(PR_SET_CHILD_SUBREAPER)``): every descendant of the batch that outlives its parent
(the fork server, the resource tracker, a worker) is re-parented to the driver, which waits
for all of them after the batch exits. A process's children rusage includes that of every
descendant it, or a waited-for descendant, reaped; so ``RUSAGE_CHILDREN`` after minus
before is the user + system CPU time of the **whole process tree** of the run, counted by
the kernel, every thread included. The wall time is the batch process's, start to exit.

**Other work on the machine.** Before each run the driver waits (up to ``--patience`` s) for
a second in which the machine is busy less than ``--quiet-share`` of its cores, and it
reads /proc/stat around each run: the machine's busy time minus the tree's CPU is what
other processes used meanwhile. Another user's work inflates the wall time, not the CPU
time, so the table gives all runs and, apart, the quiet ones (others below the share).

The target reads wall(--jobs 2) <= 1.1 x CPU(--jobs 2 run, whole tree) / cores; the table
gives that ratio for every run and the --jobs 1 CPU time beside it (more CPU with 2 workers
than with 1 is work added by running in parallel: start-up, contention, oversubscription).
Writes a Markdown table to stdout and bench/results_batch.md.

    .venv/bin/python bench/bench_batch.py [--repeat 3] [--jobs 1,2] [--work /tmp/rectify_bench_batch20]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

W, H = 5472, 3648  # 20 MP
FX = 5000.0
PR_SET_CHILD_SUBREAPER = 36  # <linux/prctl.h>
#: (yaw deg, pitch deg, camera distance m, output pixels per photo pixel) of the single-photo facades.
SINGLES = (
    (0.0, 2.0, 20.0, 1.0),
    (12.0, 4.0, 22.0, 0.75),
    (20.0, 3.0, 18.0, 0.9),
    (-15.0, 5.0, 24.0, 0.6),
    (5.0, 0.0, 16.0, 0.5),
    (25.0, 6.0, 21.0, 0.8),
    (-8.0, 2.0, 19.0, 0.35),
)
#: The mosaic: two photos from either side, and its output pixels per photo pixel (of one photo).
MOSAIC = ((-6.0, 12.0), (6.0, -12.0))
MOSAIC_SCALE = 1.0
ROLES = ["control", "control", "control", "control", "check", "control", "control", "check", "control"]


# ---- the inputs (made once) -------------------------------------------------------------------


def write_photo(path: Path, seed: int) -> None:
    import cv2
    import numpy as np

    if path.exists():
        return
    rng = np.random.default_rng(seed)
    img = np.zeros((H, W, 3), np.float32)
    for cell, amp in ((400, 60), (60, 40), (8, 25)):  # coarse to fine texture
        g = rng.standard_normal((H // cell + 2, W // cell + 2, 3)).astype(np.float32)
        img += amp * cv2.resize(g, (W, H), interpolation=cv2.INTER_CUBIC)
    img += 8 * rng.standard_normal((H, W, 3)).astype(np.float32)
    img = np.clip(img + 128, 0, 255).astype(np.uint8)
    tmp = path.with_suffix(".tmp.jpg")
    cv2.imwrite(str(tmp), img, [cv2.IMWRITE_JPEG_QUALITY, 92])
    os.replace(tmp, path)


def shot_points(cam, C, yaw: float, pitch: float, prefix: str):
    """(shot, point rows, facade XY of the points) of a photo taken from ``C``."""
    import numpy as np

    from rectify import synthetic
    from rectify.homography import ProjectiveTransform

    shot = synthetic.SyntheticShot.from_angles(cam, C=C, yaw_deg=yaw, pitch_deg=pitch)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    uv = np.array([[fu * W, fv * H] for fv in (0.1, 0.5, 0.9) for fu in (0.1, 0.5, 0.9)])
    XY = transform(cam.undistort(uv))
    rows = synthetic.make_points(shot, XY, roles=ROLES, ids=[f"{prefix}{i + 1}" for i in range(len(XY))])
    return shot, rows, XY, transform


def output_gsd(cam, transforms, XYs, scale: float) -> float:
    """The GSD that gives ``scale`` x (one photo's pixels) output pixels over the automatic
    extent (the points plus 5 %) of the facade's photos."""
    import numpy as np

    from rectify.grid import auto_extent
    from rectify.surface import PlaneSurface

    boxes = [auto_extent(PlaneSurface(t), cam, xy, margin=0.05) for t, xy in zip(transforms, XYs)]
    x0, y0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
    x1, y1 = max(b[2] for b in boxes), max(b[3] for b in boxes)
    return round(float(np.sqrt((x1 - x0) * (y1 - y0) / (scale * W * H))), 4)


def make_project(work: Path) -> Path:
    """The 8-facade project in ``work`` (photos made once; the rest is cheap and rewritten)."""
    from rectify import synthetic
    from rectify.formats.camera_files import write_camera

    work.mkdir(parents=True, exist_ok=True)
    cam = synthetic.make_camera(W, H, FX, distortion="mild", name="bench 20 MP")
    write_camera(cam, work / "camera.json", "json")
    lines = [
        "[project]",
        'name = "batch bench: 8 facades of 20 MP photos"',
        'scale = "1:50"',
        'points_frame = "raw"',
        "",
        "[[camera]]",
        'id = "c"',
        'file = "camera.json"',
        "",
    ]
    seed = 0
    for k, (yaw, pitch, dist, scale) in enumerate(SINGLES):
        fid, seed = f"f{k + 1}", seed + 1
        write_photo(work / f"{fid}.jpg", seed)
        _, rows, XY, tr = shot_points(cam, (0.0, 6.0, dist), yaw, pitch, "P")
        synthetic.write_points_csv(work / f"{fid}.csv", rows)
        lines += [
            "[[facade]]",
            f'id = "{fid}"',
            f"gsd = {output_gsd(cam, [tr], [XY], scale)}",
            "",
            "[[facade.photo]]",
            f'image = "{fid}.jpg"',
            f'points = "{fid}.csv"',
            'camera = "c"',
            "",
        ]
    trs, XYs, photos = [], [], []
    for j, (x, yaw) in enumerate(MOSAIC):
        name, seed = f"m{j + 1}", seed + 1
        write_photo(work / f"{name}.jpg", seed)
        _, rows, XY, tr = shot_points(cam, (x, 6.0, 20.0), yaw, 2.0, "AB"[j])
        synthetic.write_points_csv(work / f"{name}.csv", rows)
        trs.append(tr)
        XYs.append(XY)
        photos += ["[[facade.photo]]", f'image = "{name}.jpg"', f'points = "{name}.csv"', 'camera = "c"', ""]
    lines += ["[[facade]]", 'id = "mosaic"', f"gsd = {output_gsd(cam, trs, XYs, MOSAIC_SCALE)}", ""] + photos
    path = work / "project.toml"
    path.write_text("\n".join(lines))
    return path


# ---- one run ----------------------------------------------------------------------------------


def become_subreaper() -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
        raise SystemExit(
            f"prctl(PR_SET_CHILD_SUBREAPER) failed ({os.strerror(ctypes.get_errno())}): "
            "this bench needs Linux to count the CPU of the pool's processes"
        )


def cpu_of(usage) -> float:
    return usage.ru_utime + usage.ru_stime


def machine_busy() -> float:
    """CPU seconds the whole machine has been busy (all cores; /proc/stat minus idle and iowait)."""
    with open("/proc/stat", encoding="ascii") as fh:
        ticks = [int(v) for v in fh.readline().split()[1:]]
    return (sum(ticks[:8]) - ticks[3] - ticks[4]) / os.sysconf("SC_CLK_TCK")


def wait_quiet(share: float, patience: float) -> float:
    """Wait (at most ``patience`` s) until the machine was busy less than ``share`` of its
    cores over one second; return the share seen last."""
    cores = os.cpu_count() or 1
    end = time.monotonic() + patience
    while True:
        b0 = machine_busy()
        time.sleep(1.0)
        seen = (machine_busy() - b0) / cores
        if seen < share or time.monotonic() > end:
            return seen
        time.sleep(2.0)


def run(cmd: list[str]) -> tuple[float, float, float, float, int, str]:
    """(wall s of the batch, CPU s of the batch process alone, CPU s of its whole process
    tree, CPU s of everything else on the machine meanwhile, exit code, stderr tail). The
    batch's descendants are reaped here (subreaper)."""
    before = cpu_of(resource.getrusage(resource.RUSAGE_CHILDREN))
    busy0 = machine_busy()
    with tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, text=True)
        _, status, usage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        while True:  # the fork server, resource tracker, workers: all of them
            try:
                os.wait()
            except ChildProcessError:
                break
        busy = machine_busy() - busy0
        err.seek(0)
        tail = err.read()[-800:]
    total = cpu_of(resource.getrusage(resource.RUSAGE_CHILDREN)) - before
    return wall, cpu_of(usage), total, max(0.0, busy - total), p.returncode, tail


def facade_seconds(out: Path) -> dict:
    """facade id -> wall seconds of its task, from the project report."""
    with open(out / "project.report.json", encoding="utf-8") as fh:
        rows = json.load(fh)["facades"]
    return {r["id"]: r["seconds"] for r in rows}


def summary_row(j: int, rs: list, cores: int) -> str:
    ratios = [w / (t / cores) for w, _, t, _ in rs]
    med = lambda k: statistics.median(r[k] for r in rs)  # noqa: E731
    return (
        f"| {j} | {len(rs)} | {med(0):.2f} | {min(r[0] for r in rs):.2f} | {med(1):.2f} | {med(2):.2f} | "
        f"{med(3):.2f} | {statistics.median(ratios):.3f} | {min(ratios):.3f} |"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--jobs", default="1,2", help="comma-separated --jobs values (default 1,2)")
    ap.add_argument("--work", default="/tmp/rectify_bench_batch20")
    ap.add_argument("--out", default=str(HERE / "results_batch.md"))
    ap.add_argument(
        "--quiet-share",
        type=float,
        default=0.05,
        help="a run is 'quiet' when other processes used less than this share of the cores",
    )
    ap.add_argument(
        "--patience",
        type=float,
        default=120.0,
        help="before each run, wait up to this many seconds for the machine to be quiet",
    )
    ap.add_argument("--note", default="", help="a sentence for the table's caption (what changed)")
    args = ap.parse_args(argv)
    become_subreaper()
    work = Path(args.work)
    project = make_project(work)
    exe = Path(sys.executable).with_name("rectify")
    base = [str(exe)] if exe.exists() else [sys.executable, "-m", "rectify.cli"]
    cores = os.cpu_count() or 1
    jobs = [int(j) for j in args.jobs.split(",")]
    runs: dict = {j: [] for j in jobs}
    log = []
    load0 = os.getloadavg()
    for _ in range(args.repeat):
        for j in jobs:
            out = work / f"out{j}"
            wait_quiet(args.quiet_share, args.patience)
            wall, own, total, others, rc, err = run(
                base + ["batch", str(project), "-o", str(out), "--force", "--no-progress", "--jobs", str(j)]
            )
            if rc != 0:
                raise SystemExit(f"rectify batch --jobs {j} failed ({rc}): {err}")
            runs[j].append((wall, own, total, others))
            line = (
                f"jobs {j}: wall {wall:.2f} s, CPU: batch process {own:.2f} s, whole tree {total:.2f} s, "
                f"other processes {others:.2f} s; wall / (CPU / {cores}) = {wall / (total / cores):.3f}; "
                "facades (s): " + ", ".join(f"{k} {v:.1f}" for k, v in facade_seconds(out).items())
            )
            log.append(line)
            print(line, file=sys.stderr)
    load1 = os.getloadavg()
    quiet = {j: [r for r in rs if r[3] < args.quiet_share * cores * r[0]] for j, rs in runs.items()}
    head = (
        "| jobs | runs | wall, median (s) | min (s) | CPU of the batch process, median (s) | "
        "CPU of the whole tree, median (s) | CPU of other processes meanwhile, median (s) | "
        "wall / (CPU / cores), median | min |"
    )
    rule = "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
    lines = [
        f"8 facades of 20 MP photos (5472 x 3648 JPEG; 7 single-photo facades with outputs of 7-20 MP "
        f"and, last in the project, a 2-photo mosaic of 20 MP output), default outputs, `rectify batch "
        f"--force`; {cores} cores; {args.repeat} runs each, interleaved; load average "
        f"{load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f} (1 / 5 / 15 min) before, {load1[0]:.2f} / "
        f"{load1[1]:.2f} / {load1[2]:.2f} after. CPU = user + system time of the whole process tree "
        "(batch, fork server, workers; subreaper, see the docstring); other processes' CPU from "
        "/proc/stat. " + args.note,
        "",
        "All runs:",
        "",
        head,
        rule,
    ]
    lines += [summary_row(j, runs[j], cores) for j in jobs]
    lines += [
        "",
        f"Quiet runs only (other processes below {100 * args.quiet_share:.0f} % of the cores):",
        "",
        head,
        rule,
    ]
    lines += [summary_row(j, quiet[j], cores) if quiet[j] else f"| {j} | 0 | | | | | | | |" for j in jobs]
    lines += ["", "Each run:", "", "```"] + log + ["```"]
    text = "\n".join(lines) + "\n"
    print(text)
    Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
