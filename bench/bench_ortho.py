"""Benchmark: true orthophotos of a 10-million-point coloured cloud and of a 5-million-face
mesh coloured from a photo, at 5 mm GSD (not a test).

The synthetic facade with relief of :func:`rectify.synthetic.relief.relief_scene` (8 x 6 m,
balconies, window reveals), 10 M points sampled over its faces with their colours, placed
in a survey system (E, N, H about 1000, 2000, 50) and written once into a cache folder as
LAS 1.2 (point format 2, RGB) and as LAZ (lazrs). Each case is ``rectify ortho --cloud F
--plane-fit --gsd 0.005 -o OUT`` end to end in its own process (start to end: imports,
reading in 2 M-point chunks, the plane fit, the bounds pass, the splat and the colour pass,
hole filling, writing): wall time, CPU time and peak RSS (``os.wait4``), median of
``--repeat`` runs, interleaved. The mesh case: the same facade as a 5.1 M-face mesh (every
face cut into 5 mm cells, binary PLY), a 1600 x 1200 photo rendered through a distorted
camera, 14 targets as 3D control: ``rectify ortho --mesh --photo --camera --points --plane
W1,W3,W6 --gsd 0.005`` (resection, two z-buffers of 5 M faces, colouring). Writes a
Markdown table to stdout and bench/results_ortho.md.

    .venv/bin/python bench/bench_ortho.py [--cache /tmp/rectify_bench_ortho] [--repeat 3] [--points 10000000]
        [--cases las,laz,mesh]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))


def make_inputs(cache: Path, n: int) -> dict[str, Path]:
    """The cloud as LAS and LAZ (made once; the driver process then stays small)."""
    paths = {"las": cache / f"facade_{n}.las", "laz": cache / f"facade_{n}.laz"}
    if all(p.exists() for p in paths.values()):
        return paths
    code = f"""
import numpy as np, laspy
from rectify.synthetic.relief import relief_scene, world_plane, facade_to_world
P, rgb = relief_scene().sample_cloud({n}, seed=0)
W = facade_to_world(P, world_plane(30.0))
del P
las = laspy.create(point_format=2, file_version="1.2")
las.header.scales = [0.0001] * 3
las.header.offsets = np.floor(W.min(axis=0))
las.x, las.y, las.z = W[:, 0], W[:, 1], W[:, 2]
las.red, las.green, las.blue = (rgb.astype(np.uint16) * 257).T
las.write({str(paths["las"])!r})
las.write({str(paths["laz"])!r})
"""
    cache.mkdir(parents=True, exist_ok=True)
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)
    return paths


MESH_CODE = """
import json, cv2, numpy as np
from rectify.synthetic.relief import relief_scene, relief_shot, world_plane, facade_to_world
sc, shot, wp = relief_scene(), relief_shot("moderate"), world_plane(30.0)
d = {d!r}
cv2.imwrite(d + "/photo.png", sc.render(shot, 2))
open(d + "/cam.json", "w").write(json.dumps(shot.camera.to_dict()))
m = sc.mesh(0.005)
m.vertices = facade_to_world(m.vertices, wp)
m.export(d + "/facade_5M.ply")
ids = list(sc.targets); XYZ = sc.target_xyz(ids); uv = shot.project(XYZ)[0]; E = facade_to_world(XYZ, wp)
rows = ["id,E,N,H,x_px,y_px"] + [f"{{i}},{{e[0]:.4f}},{{e[1]:.4f}},{{e[2]:.4f}},{{u[0]:.3f}},{{u[1]:.3f}}"
                                 for i, e, u in zip(ids, E, uv)]
open(d + "/pts.csv", "w").write("\\n".join(rows) + "\\n")
print(len(m.faces))
"""


def make_mesh_inputs(cache: Path) -> Path:
    mesh = cache / "facade_5M.ply"
    if not mesh.exists():
        subprocess.run([sys.executable, "-c", MESH_CODE.format(d=str(cache))], check=True, cwd=REPO)
    return mesh


def command(kind: str, path: Path, out: Path) -> list[str]:
    exe = str(Path(sys.executable).with_name("rectify"))
    if kind == "mesh":
        d = path.parent
        return [
            exe,
            "ortho",
            "--mesh",
            str(path),
            "--photo",
            str(d / "photo.png"),
            "--camera",
            str(d / "cam.json"),
            "--points",
            str(d / "pts.csv"),
            "--plane",
            "W1,W3,W6",
            "--gsd",
            "0.005",
            "-o",
            str(out),
        ]
    return [exe, "ortho", "--cloud", str(path), "--plane-fit", "--gsd", "0.005", "-o", str(out)]


def run_case(kind: str, path: Path, out: Path) -> dict:
    cmd = command(kind, path, out)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    text = proc.stdout.read().decode()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{text}")
    return {
        "wall": wall,
        "cpu": ru.ru_utime + ru.ru_stime,
        "rss_mb": ru.ru_maxrss / 1024.0,
        "summary": text.splitlines()[0],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default="/tmp/rectify_bench_ortho")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--points", type=int, default=10_000_000)
    ap.add_argument("--cases", default="las,laz,mesh", help="comma-separated subset of las, laz, mesh")
    args = ap.parse_args()
    cache = Path(args.cache)
    paths = make_inputs(cache, args.points)
    paths["mesh"] = make_mesh_inputs(cache)
    paths = {k: v for k, v in paths.items() if k in args.cases.split(",")}
    runs: dict[str, list[dict]] = {k: [] for k in paths}
    for _ in range(args.repeat):
        for k, p in paths.items():
            runs[k].append(run_case(k, p, cache / f"out_{k}"))
    load = os.getloadavg()[0]
    head = (
        f"{args.points / 1e6:.0f} M points (LAS, LAZ) and 5.1 M faces + a 1600 x 1200 photo (mesh), 8 x 6 m "
        f"facade with relief, GSD 5 mm; {os.cpu_count()} cores, "
        f"{platform.machine()}, Python {platform.python_version()}; median of {args.repeat} runs, each its own "
        f"process; load average {load:.1f} at the end"
    )
    lines = [
        head,
        "",
        "| input | size (MB) | wall time, median (s) | min (s) | CPU (s) | peak RSS (MB) | output |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for k, rs in runs.items():
        lines.append(
            f"| {k.upper()} | {paths[k].stat().st_size / 1e6:.0f} | {statistics.median(r['wall'] for r in rs):.1f} "
            f"| {min(r['wall'] for r in rs):.1f} | {statistics.median(r['cpu'] for r in rs):.1f} | "
            f"{max(r['rss_mb'] for r in rs):.0f} | {rs[0]['summary']} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    (HERE / "results_ortho.md").write_text("# rectify ortho: 10 M-point cloud, 5 M-face mesh\n\n" + text)


if __name__ == "__main__":
    main()
