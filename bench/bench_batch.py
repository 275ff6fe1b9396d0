"""Benchmark: does `rectify batch` keep the machine busy? (a benchmark, not a test)

A project of N copies of the sample facade (samples/facade.jpg, 2400 x 1600, its camera and
points), run with `rectify batch --force --jobs 1` and `--jobs <cores>`, each run its own
process, interleaved, ``--repeat`` times. For each run: wall time and the CPU time of the
process (os.wait4). Pool workers are started by a forkserver, not by the batch process,
so their CPU is not in its rusage: the work's CPU time is that of the ``--jobs 1`` run (all
in one process), and the target of issue 15 reads wall(--jobs cores) <= 1.1 x CPU(--jobs 1)
/ cores.
Writes a Markdown table to stdout and bench/results_batch.md.

    .venv/bin/python bench/bench_batch.py [--facades 8] [--repeat 3] [--work /tmp/rectify_bench_batch]
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SAMPLES = HERE.parent / "samples"


def make_project(work: Path, n: int) -> Path:
    """N facades, each the sample photo with its points and camera (copied once)."""
    work.mkdir(parents=True, exist_ok=True)
    for name in ("facade.jpg", "facade_points.csv", "camera.json"):
        shutil.copy(SAMPLES / name, work / name)
    lines = ['[project]', 'name = "batch bench"', 'scale = "1:50"', '',
             '[[camera]]', 'id = "c"', 'file = "camera.json"', '']
    for k in range(n):
        lines += ['[[facade]]', f'id = "f{k + 1:02d}"', '', '[[facade.photo]]', 'image = "facade.jpg"',
                  'points = "facade_points.csv"', 'camera = "c"', '']
    path = work / "project.toml"
    path.write_text("\n".join(lines))
    return path


def run(cmd: list[str]) -> tuple[float, float, int, str]:
    """(wall s, CPU s of the process and its reaped children, exit code, stderr tail)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    err = p.stderr.read() if p.stderr else ""
    return wall, usage.ru_utime + usage.ru_stime, os.waitstatus_to_exitcode(status), err[-500:]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--facades", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--work", default="/tmp/rectify_bench_batch")
    ap.add_argument("--out", default=str(HERE / "results_batch.md"))
    args = ap.parse_args(argv)
    work = Path(args.work)
    project = make_project(work, args.facades)
    exe = Path(sys.executable).with_name("rectify")
    base = [str(exe)] if exe.exists() else [sys.executable, "-m", "rectify.cli"]
    cores = os.cpu_count() or 1
    jobs = sorted({1, cores})
    runs = {j: [] for j in jobs}
    for _ in range(args.repeat):
        for j in jobs:
            wall, cpu, rc, err = run(base + ["batch", str(project), "-o", str(work / "out"), "--force",
                                             "--no-progress", "--jobs", str(j)])
            if rc != 0:
                raise SystemExit(f"rectify batch --jobs {j} failed ({rc}): {err}")
            runs[j].append((wall, cpu))
    lines = [f"{args.facades} copies of the sample facade (2400 x 1600 JPEG), `rectify batch --force`; "
             f"{cores} cores; {args.repeat} runs each, interleaved; load average {os.getloadavg()[0]:.1f} "
             "at the end (other work on the machine inflates wall time, not the CPU time).", "",
             "| jobs | wall, median (s) | min (s) | CPU of the process, median (s) | "
             "wall / (CPU of --jobs 1 / jobs) |",
             "| ---: | ---: | ---: | ---: | ---: |"]
    work_cpu = statistics.median(c for _, c in runs[1])
    for j in jobs:
        wall = statistics.median(w for w, _ in runs[j])
        cpu = statistics.median(c for _, c in runs[j])
        lines.append(f"| {j} | {wall:.2f} | {min(w for w, _ in runs[j]):.2f} | {cpu:.2f} | "
                     f"{wall / (work_cpu / j):.2f} (min {min(w for w, _ in runs[j]) / (work_cpu / j):.2f}) |")
    text = "\n".join(lines) + "\n"
    print(text)
    Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
