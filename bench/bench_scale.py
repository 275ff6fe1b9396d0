"""Benchmark: the adjustment and `rectify solve` for 1e3, 1e4 and 1e5 control points.

Not a test (nothing here runs in CI). Each case runs in its own process, so its peak RSS
(``os.wait4``) is its own; the driver imports nothing of rectify or numpy, because on
Linux a child's ``ru_maxrss`` starts at the parent's size. Cases:

- ``adjust``: :func:`rectify.quality.adjust` on N points (fit, residual cofactor blocks,
  redundancy numbers, linear leave-one-out, data snooping), arrays already in memory;
- ``solve``: ``rectify solve --points N.csv --size 6000x4000 --scale 1:50 --json R.json`` end
  to end (read the CSV, fit, build the records and the report, print the summary and the 20
  largest residuals, write the JSON report), one point in ten a check point. The points come
  from rectify.synthetic (an oblique shot, 0.5 px and 3 mm of noise).

Before, the DLT's full SVD built a (2N, 2N) matrix: 1.6 GB at 5,000 points,
"Unable to allocate 241 GiB" at 100,000.

``rectify solve --json`` of 100,000 points (2 cores shared, load 6-12, so CPU is the figure
to compare): 16.1 s CPU and 537 MB peak before the per-point work was vectorised (a record
built with scalar numpy calls per point, one printed line per point, json's pure-Python
indent encoder), 10.5 s CPU and 363 MB after; of those 10.5 s, the reader takes ~2.5, the
adjustment ~2.6 (the rest: start-up, the 100,000 records and report entries, the JSON text).

    .venv/bin/python bench/bench_scale.py [--sizes 1000,10000,100000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PYTHON = sys.executable
RECTIFY = str(Path(PYTHON).with_name("rectify"))

_MAKE = """
import sys
import numpy as np
from rectify.synthetic.shot import make_points, oblique_scene, write_points_csv
n, path = int(sys.argv[1]), sys.argv[2]
# a 6000 x 4000 photo 30 degrees off the normal of a 12 x 8 m facade, no lens distortion
_, shot = oblique_scene(30.0, 5.0, image_size=(6000, 4000), distortion="none", px_per_m=20)
rng = np.random.default_rng(0)
XY = np.column_stack([rng.uniform(0.5, 11.5, n), rng.uniform(0.5, 7.5, n)])
roles = ["check" if i % 10 == 0 else "control" for i in range(n)]
write_points_csv(path, make_points(shot, XY, roles, noise_px=0.5, noise_m=0.003, seed=1), 3, 4)
"""

_ADJUST = """
import sys, time
import numpy as np
from rectify.formats import read_points
from rectify.quality import adjust
ps = read_points(sys.argv[1])
uv, XY, ids = ps.uv("control"), ps.XY("control"), [p.id for p in ps.control]
t = time.perf_counter()
adjust(uv, XY, ids)
print(time.perf_counter() - t)
"""


def run(args: list[str]) -> tuple[float, float, float, str]:
    """(wall s, CPU s, peak RSS MB, stdout) of a child process."""
    t = time.perf_counter()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"failed: {' '.join(args)}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            csv = os.path.join(tmp, f"{n}.csv")
            subprocess.run([PYTHON, "-c", _MAKE, str(n), csv], check=True)
            fit, solve = [], []
            for _ in range(a.repeat):  # interleaved, so load from other work hits both alike
                wall, cpu, rss, out = run([PYTHON, "-c", _ADJUST, csv])
                fit.append((float(out.strip()), cpu, rss))
                solve.append(
                    run(
                        [
                            RECTIFY,
                            "solve",
                            "--points",
                            csv,
                            "--size",
                            "6000x4000",
                            "--scale",
                            "1:50",
                            "--json",
                            os.path.join(tmp, f"{n}.report.json"),
                        ]
                    )[:3]
                )
            rows.append((n, fit, solve))
    load = os.getloadavg()[0]
    print(
        f"2 cores shared, Python {sys.version.split()[0]}; median of {a.repeat} runs; load average "
        f"{load:.1f} at the end\n"
    )
    print(
        "| points | adjust (s) | adjust process peak RSS (MB) | rectify solve --json wall (s) | CPU (s) "
        "| peak RSS (MB) |"
    )
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    for n, fit, solve in rows:
        med = lambda xs, k: statistics.median(x[k] for x in xs)  # noqa: E731
        print(
            f"| {n:,} | {med(fit, 0):.2f} | {med(fit, 2):.0f} | {med(solve, 0):.2f} | {med(solve, 1):.2f} | "
            f"{med(solve, 2):.0f} |"
        )


if __name__ == "__main__":
    main()
