"""Golden outputs of the ``rectify`` command line: inputs, runs, canonical summaries, comparison.

tests/test_golden.py runs every command below once and compares each output file with the
summary recorded in ``tests/data/golden/``. The point is a refactor of the internals: it must
change no output. So the commands are run **only through the public click CLI**
(``rectify.cli.cli`` in click's CliRunner), never through internal modules, whose paths are
expected to move. The inputs are made from the shipped samples (``samples/``) and from the
deterministic synthetic relief scene (``rectify.synthetic.relief``, the one input-side import);
their digests are recorded too, so a changed input is reported as such and not as a changed
output.

Re-record only when an output is *meant* to change (a fixed bug, a new report key, a new
output file), in a commit that says why, after reading the failing test's diff::

    PYTHONPATH=. python tests/golden_outputs.py --record        # rewrites tests/data/golden/*.json

Never re-record to make a refactor pass: a refactor that changes a golden output changed an
output. Re-record also after an upgrade of OpenCV, NumPy, Pillow or GDAL on the recording
machine if you want bit-identical raster checks there again (see below).

Summaries (one JSON-able dict per output file, ``kind`` says which):

- report JSON: the parsed JSON minus volatile keys (:data:`VOLATILE_KEYS`: timestamps,
  durations, the rectify version, the batch's file-system stamps), strings normalised by
  :func:`normalise_text` (the run folder becomes ``<ROOT>``, dates and times placeholders);
- rasters (GeoTIFF, float TIFF, PNG, JPEG, and the images embedded in HTML, PDF and GLB):
  shape, dtype, geotransform, CRS, tags, band names, sha256 of the decoded pixels per band
  and a block-mean thumbnail (at most :data:`THUMB` x :data:`THUMB` values per band);
- world files: their six numbers; DXF: layers, styles, header units and the sorted list of
  entities with their geometry (read with ezdxf); PDF: pages, page sizes, text per page,
  embedded images as rasters; HTML: the text with data URIs replaced by numbered
  placeholders (their images summarised as rasters), sha256 and length of the whole and of
  each ``<section>``; GLB: the JSON chunk, every accessor's values (or their sha256 when
  large), the textures as rasters; other text files (OBJ, MTL, DAE, CSV, ...): sha256,
  length and line count of the normalised text; anything else: sha256 of its bytes.

Comparison (:func:`compare`): same keys, same strings, same list lengths, JSON numbers
within 1e-9 relative (absolute floor 1e-12), an int never equal to a float. Rasters: when
the platform facts recorded with the goldens (:func:`platform_facts`: machine, OS, OpenCV,
NumPy, Pillow and GDAL versions) equal this machine's, the pixels must be bit-identical
(sha256 equal); elsewhere (another platform or library build, whose codecs and remap may
round differently) only shape, dtype and metadata must be equal and the thumbnails agree
within one grey level (float rasters: 1e-3 of the band's range).
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import hashlib
import importlib
import json
import math
import platform
import re
import shutil
import struct
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SAMPLES = REPO / "samples"
GOLDEN_DIR = HERE / "data" / "golden"

#: Largest side of a raster's block-mean thumbnail (values per band at most THUMB x THUMB).
THUMB = 16
#: JSON numbers: relative tolerance and the absolute floor for values near zero.
REL_TOL, ABS_TOL = 1e-9, 1e-12
#: Keys dropped from every JSON summary wherever they occur: wall-clock timestamps, durations
#: (they change run to run) and the version (it is not an output of the refactored code).
#: ``seconds`` (per facade), ``written`` and ``hashed_at_ns`` are the batch's.
VOLATILE_KEYS = frozenset({"created", "rectify_version", "seconds", "written", "hashed_at_ns"})
ROOT_TOKEN = "<ROOT>"
#: The file in which `rectify batch` records what it wrote for a facade (or the model).
BATCH_STATE = ".rectify-state.json"

#: Where the pixel CSV of ``solve --locate`` points: the photo centre, a corner, and a pixel
#: outside the photo (its X, Y are null with a note).
LOCATE_PIXELS = (("centre", 1199.5, 799.5), ("top_left", 0.0, 0.0), ("outside", -400.0, 800.0))
#: The project's second photo of the east facade: the sample's right part, darker (the mosaic
#: then fits an exposure gain) with its own calibration (principal point moved by the crop).
CROP_X0, CROP_GAIN = 1000, 0.7
#: Relief scene: half the standard photo size (same field of view) keeps the render short.
RELIEF_SIZE, RELIEF_F_PX, CLOUD_POINTS = (800, 600), 750.0, 120_000
CHECK_TARGETS = ("W9", "B4")
#: Runs that need an optional package (the [ortho] extra's PLY reader) -> (package, the input
#: made with it). Without the package the run and that input are left out (the test skips).
OPTIONAL = {"ortho_cloud": ("plyfile", "relief/scan.ply")}


def missing_optional() -> dict[str, str]:
    """{run name: package} for the runs of :data:`OPTIONAL` whose package cannot be imported."""
    missing = {}
    for run, (package, _) in OPTIONAL.items():
        try:
            importlib.import_module(package)
        except ImportError:
            missing[run] = package
    return missing


# ================================================================== inputs
def build_inputs(root: Path) -> None:
    """Write every input of :data:`RUNS` into ``root`` (folders sample/, project/, relief/)."""
    build_sample(root / "sample")
    build_project(root / "project")
    build_relief(root / "relief")


def build_sample(folder: Path) -> None:
    """The shipped sample (photo, points, camera) and a pixels CSV for ``solve --locate``."""
    folder.mkdir(parents=True)
    for name in ("facade.jpg", "facade_points.csv", "camera.json"):
        shutil.copyfile(SAMPLES / name, folder / name)
    rows = ["id,x_px,y_px"] + [f"{i},{x},{y}" for i, x, y in LOCATE_PIXELS]
    (folder / "pixels.csv").write_text("\n".join(rows) + "\n")


def write_points_subset(path: Path, keep, roles: dict[str, str], x_shift: float = 0.0) -> None:
    """The sample's points whose row ``keep(id, x_px)`` accepts, pixels moved ``x_shift`` to
    the left (a crop), roles replaced by ``roles`` where it names the point."""
    header, *rows = (SAMPLES / "facade_points.csv").read_text().splitlines()
    names = header.split(",")
    ix, irole = names.index("x_px"), names.index("role")
    out = [header]
    for row in (r.split(",") for r in rows if r.strip()):
        if keep(row[0], float(row[ix])):
            row[ix] = f"{float(row[ix]) - x_shift:.3f}"
            row[irole] = roles.get(row[0], row[irole])
            out.append(",".join(row))
    path.write_text("\n".join(out) + "\n")


def build_project(folder: Path) -> None:
    """A two-facade project on the sample photo, with a ``[building]`` for ``rectify model``.

    ``west``: the whole sample photo on its own (12 x 8 m at 4 cm). ``east``: a 2-photo mosaic
    (5..12 m at 2.5 cm) of the sample, with only its points left of x = 1450 px (so its fit
    extrapolates to the right), and of a darker crop of the sample's right part with the
    points inside it: each photo locates its own side best, so both contribute, and the
    exposure gain is fitted. The building is a 12 x 7 m box with both facades on two walls.
    """
    import cv2  # the crop is written losslessly as PNG, so its pixels are those decoded here

    for sub in ("photos", "points", "cameras"):
        (folder / sub).mkdir(parents=True)
    shutil.copyfile(SAMPLES / "facade.jpg", folder / "photos" / "facade.jpg")
    shutil.copyfile(SAMPLES / "facade_points.csv", folder / "points" / "facade.csv")
    shutil.copyfile(SAMPLES / "camera.json", folder / "cameras" / "sample.json")
    photo = cv2.imread(str(SAMPLES / "facade.jpg"), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    crop = np.clip(np.rint(photo[:, CROP_X0:].astype(np.float64) * CROP_GAIN), 0, 255).astype(np.uint8)
    cv2.imwrite(str(folder / "photos" / "east_crop.png"), crop)
    camera = json.loads((SAMPLES / "camera.json").read_text())
    camera.update(width=camera["width"] - CROP_X0, cx=camera["cx"] - CROP_X0, name="sample camera, cropped")
    (folder / "cameras" / "crop.json").write_text(json.dumps(camera, indent=2) + "\n")
    write_points_subset(
        folder / "points" / "east_left.csv", lambda _, x: x < 1450, {"T09": "control", "T16": "control"}
    )
    write_points_subset(
        folder / "points" / "east_crop.csv",
        lambda _, x: x - CROP_X0 >= 40,
        {"T09": "control", "T15": "control", "T11": "check", "T16": "check"},
        CROP_X0,
    )
    (folder / "project.toml").write_text(PROJECT_TOML)


PROJECT_TOML = """\
[project]
name = "Golden sample project"
scale = "1:50"

[[camera]]
id = "sample"
file = "cameras/sample.json"

[[camera]]
id = "crop"
file = "cameras/crop.json"

[[facade]]
id = "west"
extent = [0, 0, 12, 8]
gsd = 0.04

[[facade.photo]]
image = "photos/facade.jpg"
points = "points/facade.csv"
camera = "sample"

[[facade]]
id = "east"
extent = [5, 0, 12, 8]
gsd = 0.025
block = false  # each photo solved alone and montaged (the block, the default, has its own tests)

[[facade.photo]]
image = "photos/facade.jpg"
points = "points/east_left.csv"
camera = "sample"

[[facade.photo]]
image = "photos/east_crop.png"
points = "points/east_crop.csv"
camera = "crop"

[building]
footprint = [[0, 0], [12, 0], [12, 7], [0, 7]]
height = 8.0

[[building.wall]]
facade = "west"
edge = [0, 1]

[[building.wall]]
facade = "east"
edge = [1, 2]
x_offset = 5.0
"""


def build_relief(folder: Path) -> None:
    """The synthetic relief facade of tests/test_cli_ortho.py, smaller: an 800 x 600 photo
    (ray cast, one ray per pixel), its camera, the exact mesh and a PLY cloud in E, N, H, and
    the 14 targets in E, N, H with their projected pixels (W9 and B4 as check points)."""
    import cv2

    from rectify.synthetic.relief import facade_to_world, relief_scene, relief_shot, world_plane

    folder.mkdir(parents=True)
    scene, wp = relief_scene(), world_plane(30.0)
    shot = relief_shot("mild", size=RELIEF_SIZE, f_px=RELIEF_F_PX)
    cv2.imwrite(str(folder / "photo.png"), scene.render(shot, supersample=1))
    (folder / "cam.json").write_text(json.dumps(shot.camera.to_dict(), indent=2) + "\n")
    mesh = scene.mesh()
    write_ply(folder / "facade.ply", facade_to_world(mesh.vertices, wp), faces=mesh.faces)
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    uv = shot.project(XYZ)[0]
    ENH = facade_to_world(XYZ, wp)
    rows = ["id,E,N,H,x_px,y_px,role"] + [
        f"{i},{e[0]:.4f},{e[1]:.4f},{e[2]:.4f},{u[0]:.3f},{u[1]:.3f},{'check' if i in CHECK_TARGETS else 'control'}"
        for i, e, u in zip(ids, ENH, uv)
    ]
    (folder / "pts.csv").write_text("\n".join(rows) + "\n")
    if "ortho_cloud" not in missing_optional():
        P, rgb = scene.sample_cloud(CLOUD_POINTS, seed=5)
        write_ply(folder / "scan.ply", facade_to_world(P, wp), rgb)
    corners = facade_to_world(np.array([[0, 0, 0], [8, 0, 0], [0, 6, 0]], float), wp).ravel()
    (folder / "cloud_plane.txt").write_text(",".join(f"{v:.6f}" for v in corners) + "\n")


def write_ply(path: Path, xyz: np.ndarray, rgb: np.ndarray | None = None, faces: np.ndarray | None = None) -> None:
    """A binary little-endian PLY: vertices ``xyz`` (float32 or float64, kept as given: no
    quantisation, unlike LAS), optional uint8 colours, optional triangles. Written here rather
    than by trimesh or plyfile so that the input bytes do not depend on their versions."""
    kind = {"f4": "float", "f8": "double"}[xyz.dtype.str[1:]]
    fields = [(c, "<" + xyz.dtype.str[1:]) for c in "xyz"] + (
        [(c, "u1") for c in ("red", "green", "blue")] if rgb is not None else []
    )
    vertices = np.empty(len(xyz), fields)
    vertices["x"], vertices["y"], vertices["z"] = xyz.T
    if rgb is not None:
        vertices["red"], vertices["green"], vertices["blue"] = np.asarray(rgb, np.uint8).T
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(xyz)}"]
    header += [f"property {kind} {c}" for c in "xyz"]
    header += [f"property uchar {c}" for c in ("red", "green", "blue")] if rgb is not None else []
    body = [vertices.tobytes()]
    if faces is not None:
        tris = np.empty(len(faces), [("n", "u1"), ("v", "<i4", (3,))])
        tris["n"], tris["v"] = 3, faces
        header += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
        body.append(tris.tobytes())
    path.write_bytes("\n".join(header + ["end_header"]).encode("ascii") + b"\n" + b"".join(body))


# ================================================================== runs
#: name -> (CLI arguments, relative to the run folder; outputs to summarise: folders whose
#: every file is summarised, or single files). In order: later runs read earlier outputs.
#: ``@plane`` is replaced by the contents of relief/cloud_plane.txt.
SOLVE = [
    "solve",
    "--points",
    "sample/facade_points.csv",
    "--camera",
    "sample/camera.json",
    "--image",
    "sample/facade.jpg",
    "--scale",
    "1:50",
]
RELIEF_MESH = [
    "--mesh",
    "relief/facade.ply",
    "--photo",
    "relief/photo.png",
    "--camera",
    "relief/cam.json",
    "--points",
    "relief/pts.csv",
    "--plane",
    "W1,W3,W6",
]
RUNS = {
    "plan": (["plan", "--camera", "sample/camera.json", "--scale", "1:50", "--look-angle", "28"], []),
    "solve": (SOLVE + ["--json", "solve.report.json"], ["solve.report.json"]),
    "solve_locate": (SOLVE + ["--locate", "sample/pixels.csv", "--json", "locate.report.json"], ["locate.report.json"]),
    "image": (
        [
            "image",
            "sample/facade.jpg",
            "--points",
            "sample/facade_points.csv",
            "--camera",
            "sample/camera.json",
            "--scale",
            "1:50",
            "-o",
            "image",
        ],
        ["image"],
    ),
    "dxf": (["dxf", "dxf/facade.report.json"], ["dxf/facade.dxf"]),
    "dxf_mm": (["dxf", "image/facade.report.json", "--units", "mm", "-o", "dxf_mm/facade.dxf"], ["dxf_mm"]),
    "sheet": (["sheet", "image/facade.report.json", "-o", "sheet/facade.pdf"], ["sheet"]),
    "batch": (["batch", "project/project.toml", "-o", "batch", "--jobs", "1", "--no-progress"], ["batch"]),
    "model": (["model", "project/project.toml", "-o", "model", "--rectified", "batch"], ["model"]),
    "ortho_mesh": (
        ["ortho", *RELIEF_MESH, "--gsd", "0.02", "--extent", "0,0,7.2,5.2", "-o", "ortho_mesh"],
        ["ortho_mesh"],
    ),
    "ortho_cloud": (
        [
            "ortho",
            "--cloud",
            "relief/scan.ply",
            "--plane",
            "@plane",
            "--gsd",
            "0.04",
            "--extent",
            "0,0,8,6",
            "-o",
            "ortho_cloud",
        ],
        ["ortho_cloud"],
    ),
}


def _prepare(name: str, root: Path) -> None:
    """What a run needs beyond its arguments: ``rectify dxf`` without ``-o`` writes beside the
    report, so it runs on a copy of the image outputs (the image's own DXF stays as written);
    ``-o FILE`` wants FILE's folder to exist."""
    if name == "dxf":
        shutil.copytree(root / "image", root / "dxf")
        (root / "dxf" / "facade.dxf").unlink()
    elif name in ("dxf_mm", "sheet"):
        (root / name).mkdir()


def _arguments(args: list[str], root: Path) -> list[str]:
    plane = (root / "relief" / "cloud_plane.txt").read_text().strip() if "@plane" in args else ""
    return [plane if a == "@plane" else a for a in args]


def invoke_cli(args: list[str]):
    """``rectify ARGS`` in-process through click's CliRunner, as tests/helpers.invoke does."""
    from click.testing import CliRunner

    from rectify.cli import cli

    return CliRunner().invoke(cli, [str(a) for a in args])


def run_all(root: Path, names=None, seconds: dict | None = None) -> dict[str, dict]:
    """Build the inputs in ``root``, run ``names`` (default: all of :data:`RUNS`) in the
    order of RUNS with ``root`` as the working folder, and summarise them.

    Returns {run name: {"args", "exit_code", "stdout", "stderr", "files": {path: summary}}}
    plus "inputs" (digests of the inputs) and "platform"; a run's "exception" is set when it
    raised. ``seconds``, if given, is filled with each run's wall time."""
    root = Path(root)
    build_inputs(root)
    out = {"platform": platform_facts(), "inputs": summarise_inputs(root)}
    with contextlib.chdir(root):  # relative paths in the outputs are then relative to root
        for name, (args, outputs) in RUNS.items():
            if names is not None and name not in names:
                continue
            _prepare(name, root)
            t0 = time.perf_counter()
            result = invoke_cli(_arguments(args, root))
            out[name] = run_summary(root, args, result, outputs)
            if seconds is not None:
                seconds[name] = time.perf_counter() - t0
    return out


def run_summary(root: Path, args: list[str], result, outputs: list[str]) -> dict:
    """One run: its arguments, exit code, normalised stdout/stderr, and every output file."""
    summary = {
        "args": args,
        "exit_code": result.exit_code,
        "stdout": normalise_text(result.stdout, root),
        "stderr": normalise_text(result.stderr, root),
        "files": {},
    }
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        summary["exception"] = f"{type(result.exception).__name__}: {result.exception}"
    for rel in outputs:
        path = root / rel
        if not path.exists():
            summary["files"][rel] = {"kind": "missing"}
            continue
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for f in files:
            summary["files"][f.relative_to(root).as_posix()] = summarise_file(f, root)
    return summary


def summarise_inputs(root: Path) -> dict[str, dict]:
    """Digests of the generated inputs: photos by their decoded pixels, other files by bytes."""
    out = {}
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        if f.suffix.lower() in (".png", ".jpg"):
            out[f.relative_to(root).as_posix()] = image_file_summary(f, thumb=False)
        else:
            out[f.relative_to(root).as_posix()] = {
                "kind": "bytes",
                "size": f.stat().st_size,
                "sha256": sha256(f.read_bytes()),
            }
    return out


# ================================================================== normalisation
_TIMESTAMP = re.compile(r"\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}(:\d{2}(\.\d+)?)?(Z|[+-]\d{2}:?\d{2}| UTC)?")
_DATE = re.compile(r"(?<![\d.])\d{4}-\d{2}-\d{2}(?![\d.])")
_VERSION = re.compile(r"(rectify[ /-]v?)\d+\.\d+(\.\d+)?([+-][\w.]+)?")


def normalise_text(text: str | None, root: Path | None = None) -> str:
    """Text without what changes run to run: the run folder (absolute, resolved or not, in
    forward-slash form too) becomes ``<ROOT>``, timestamps ``<TIME>``, dates ``<DATE>``, and
    ``rectify X.Y.Z`` ``rectify <VERSION>``."""
    if not text:
        return text or ""
    if root is not None:
        for r in sorted({str(root), str(Path(root).resolve()), Path(root).resolve().as_posix()}, key=len, reverse=True):
            text = text.replace(r, ROOT_TOKEN)
    text = _TIMESTAMP.sub("<TIME>", text)
    text = _DATE.sub("<DATE>", text)
    return _VERSION.sub(r"\1<VERSION>", text)


def normalise_json(obj, root: Path | None = None):
    """A parsed JSON value with :data:`VOLATILE_KEYS` dropped and strings normalised."""
    if isinstance(obj, dict):
        return {normalise_text(k, root): normalise_json(v, root) for k, v in obj.items() if k not in VOLATILE_KEYS}
    if isinstance(obj, list):
        return [normalise_json(v, root) for v in obj]
    if isinstance(obj, str):
        return normalise_text(obj, root)
    return obj


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# ================================================================== file summaries
def summarise_file(path: Path, root: Path) -> dict:
    """The canonical summary of one output file, chosen by its suffix."""
    suffix = path.suffix.lower()
    name = path.name.lower()
    if name == BATCH_STATE:
        return batch_state_summary(path, root)
    if suffix in (".json", ".geojson"):
        return json_file_summary(path, root)
    if suffix in (".tif", ".tiff"):
        return tiff_summary(path)
    if suffix in (".png", ".jpg", ".jpeg"):
        return image_file_summary(path)
    if suffix in (".jgw", ".pgw", ".tfw", ".wld"):
        return {"kind": "world", "values": [float(v) for v in path.read_text().split()]}
    if suffix == ".dxf":
        return dxf_summary(path, root)
    if suffix == ".pdf":
        return pdf_summary(path, root)
    if suffix in (".html", ".htm"):
        return html_summary(path, root)
    if suffix == ".glb":
        return glb_summary(path, root)
    if suffix in (".obj", ".mtl", ".dae", ".csv", ".txt", ".svg", ".points", ".lock", ".toml"):
        return text_summary(path.read_bytes().decode("utf-8", "replace"), root)
    return {"kind": "bytes", "size": path.stat().st_size, "sha256": sha256(path.read_bytes())}


def json_file_summary(path: Path, root: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except ValueError:
        return text_summary(path.read_text(), root)
    return {"kind": "json", "data": normalise_json(data, root)}


def batch_state_summary(path: Path, root: Path) -> dict:
    """The batch's up-to-date record of a facade: the names of the files it wrote and the size
    and sha256 of every input. Left out: the key (a digest over the inputs' absolute paths,
    so it differs per run folder), the sizes of the outputs (the reports hold absolute paths)
    and the time stamps."""
    state = json.loads(path.read_text())
    hashes = state.get("hashes", {}).get("files", {})
    return {
        "kind": "batch-state",
        "files": sorted(state.get("files", {})),
        "inputs": {normalise_text(k, root): [v[0], v[-1]] for k, v in sorted(hashes.items())},
        "keys": sorted(k for k in state if k not in VOLATILE_KEYS),
    }


def text_summary(text: str, root: Path) -> dict:
    """Normalised text by its sha256, length and line count (the texts here are too long to store)."""
    norm = normalise_text(text, root)
    return {"kind": "text", "sha256": sha256(norm.encode()), "length": len(norm), "lines": norm.count("\n")}


# ------------------------------------------------------------------ rasters
def raster_summary(bands: np.ndarray, thumb: bool = True) -> dict:
    """A (bands, rows, cols) pixel array: shape, dtype, sha256 per band of the pixels (NaN made
    canonical: its bit pattern is not a value), finite min/max/mean and a block-mean thumbnail."""
    bands = np.asarray(bands)
    if bands.ndim == 2:
        bands = bands[None]
    out = {"kind": "raster", "shape": list(bands.shape), "dtype": str(bands.dtype), "bands": []}
    for band in bands:
        band = np.ascontiguousarray(band)
        if band.dtype.kind == "f":
            band = np.where(np.isnan(band), band.dtype.type(np.nan), band)
        entry = {"sha256": sha256(band.tobytes())}
        finite = band[np.isfinite(band)] if band.dtype.kind == "f" else band.ravel()
        entry["nan"] = int(band.size - finite.size)
        if finite.size:
            entry["min"], entry["max"] = float(finite.min()), float(finite.max())
            entry["mean"] = float(np.mean(finite, dtype=np.float64))
        if thumb:
            entry["thumb"] = block_means(band)
        out["bands"].append(entry)
    return out


def block_means(band: np.ndarray, n: int = THUMB) -> list[list[float | None]]:
    """Mean of each of at most n x n nearly equal blocks of a 2D array, NaN left out; None
    for a block with no finite value. Rounded (2 decimals for integers, 7 significant digits
    for floats): the thumbnail is only the tolerant fallback, and rounding keeps files small."""
    a = band.astype(np.float64)
    ok = np.isfinite(a)
    rows = np.array_split(np.arange(a.shape[0]), min(n, a.shape[0]))
    cols = np.array_split(np.arange(a.shape[1]), min(n, a.shape[1]))
    r0, c0 = [r[0] for r in rows], [c[0] for c in cols]
    sums = np.add.reduceat(np.add.reduceat(np.where(ok, a, 0.0), r0, axis=0), c0, axis=1)
    counts = np.add.reduceat(np.add.reduceat(ok.astype(np.int64), r0, axis=0), c0, axis=1)
    integer = band.dtype.kind in "uib"
    out = []
    for srow, crow in zip(sums, counts):
        out.append(
            [None if c == 0 else (round(s / c, 2) if integer else float(f"{s / c:.7g}")) for s, c in zip(srow, crow)]
        )
    return out


def image_file_summary(path: Path, thumb: bool = True) -> dict:
    """PNG/JPEG decoded with OpenCV as stored (bands in file order B, G, R[, A])."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED | cv2.IMREAD_IGNORE_ORIENTATION)
    if img is None:
        return {"kind": "bytes", "size": path.stat().st_size, "sha256": sha256(path.read_bytes())}
    return raster_summary(img.transpose(2, 0, 1) if img.ndim == 3 else img, thumb)


def image_bytes_summary(data: bytes, thumb: bool = True) -> dict:
    """An encoded image held in another file (HTML data URI, GLB buffer)."""
    import cv2

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        return {"kind": "bytes", "size": len(data), "sha256": sha256(data)}
    return raster_summary(img.transpose(2, 0, 1) if img.ndim == 3 else img, thumb)


def _tag_value(v: str):
    """GeoTIFF tags are strings; numbers among them compare as numbers."""
    try:
        return int(v) if re.fullmatch(r"[+-]?\d+", v) else float(v)
    except ValueError:
        return normalise_text(v)


def tiff_summary(path: Path) -> dict:
    """A (Geo)TIFF read with rasterio: the pixels and what GIS programs read beside them."""
    import rasterio

    with rasterio.open(path) as ds:
        out = raster_summary(ds.read())
        out.update(
            driver=ds.driver,
            transform=list(ds.transform)[:6],
            crs=ds.crs.to_wkt() if ds.crs else None,
            nodata=None if ds.nodata is None or math.isnan(ds.nodata) else ds.nodata,
            nodata_is_nan=ds.nodata is not None and math.isnan(ds.nodata),
            colorinterp=[c.name for c in ds.colorinterp],
            descriptions=list(ds.descriptions),
            compression=ds.compression.name if ds.compression else None,
            block_shapes=[list(s) for s in ds.block_shapes],
            overviews=ds.overviews(1),
            tags={k: _tag_value(v) for k, v in sorted(ds.tags().items()) if k not in VOLATILE_KEYS},
        )
    return out


# ------------------------------------------------------------------ DXF
_HANDLE_KEYS = {"handle", "owner"}


def _dxf_value(v):
    if hasattr(v, "x") and hasattr(v, "y"):  # ezdxf Vec2/Vec3
        return [float(c) for c in v]
    if isinstance(v, str):
        return v
    if isinstance(v, (list, tuple)):
        return [_dxf_value(x) for x in v]
    return v


def dxf_entity(e, root: Path) -> dict:
    """One DXF entity: type, layer, its DXF attributes without handles, and what ezdxf keeps
    beside them (polyline vertices, the image's file, XDATA)."""
    attrs = {
        k: _dxf_value(v)
        for k, v in sorted(e.dxfattribs().items())
        if k not in _HANDLE_KEYS and not k.endswith("_handle")
    }
    for k in ("text",):
        if k in attrs:
            attrs[k] = normalise_text(attrs[k], root)
    out = {"type": e.dxftype(), "attrs": attrs}
    kind = e.dxftype()
    if kind == "LWPOLYLINE":
        out["points"] = [[float(c) for c in p] for p in e.get_points("xyseb")]
    elif kind == "POLYLINE":
        out["points"] = [[float(c) for c in v.dxf.location] for v in e.vertices]
    elif kind == "MTEXT":
        out["text"] = normalise_text(e.text, root)
    elif kind == "IMAGE" and e.image_def is not None:
        out["image_def"] = {
            "filename": normalise_text(e.image_def.dxf.filename, root),
            "image_size": _dxf_value(e.image_def.dxf.image_size),
        }
    elif kind == "INSERT":
        out["block"] = e.dxf.name
    if e.xdata is not None:
        out["xdata"] = {
            app: [[code, _dxf_value(value)] for code, value in tags] for app, tags in sorted(e.xdata.data.items())
        }
    return out


def _sort_key(entity: dict) -> str:
    """Order-independent: the refactor may write the same entities in another order. Rounded
    to 1e-6 so that the order does not hang on the last bits the comparison forgives."""

    def rounded(v):
        if isinstance(v, float):
            return round(v, 6)
        if isinstance(v, list):
            return [rounded(x) for x in v]
        if isinstance(v, dict):
            return {k: rounded(x) for k, x in v.items()}
        return v

    return json.dumps(rounded(entity), sort_keys=True)


def dxf_summary(path: Path, root: Path) -> dict:
    """Version, units, layers, text styles, and the sorted entities of model space and of
    every block (GUIDs and creation dates of the header are left out: they change per run)."""
    import ezdxf

    doc = ezdxf.readfile(path)
    blocks = {}
    for block in doc.blocks:
        if block.name.lower() in ("*model_space", "*paper_space"):
            continue
        blocks[block.name] = sorted((dxf_entity(e, root) for e in block), key=_sort_key)
    return {
        "kind": "dxf",
        "dxfversion": doc.dxfversion,
        "insunits": doc.header.get("$INSUNITS"),
        "measurement": doc.header.get("$MEASUREMENT"),
        "layers": sorted(
            [{"name": la.dxf.name, "color": la.dxf.color, "linetype": la.dxf.linetype} for la in doc.layers],
            key=lambda la: la["name"],
        ),
        "styles": sorted([[s.dxf.name, s.dxf.font] for s in doc.styles]),
        "appids": sorted(a.dxf.name for a in doc.appids),
        "entities": sorted((dxf_entity(e, root) for e in doc.modelspace()), key=_sort_key),
        "paperspace": sorted((dxf_entity(e, root) for e in doc.paperspace()), key=_sort_key),
        "blocks": blocks,
    }


# ------------------------------------------------------------------ PDF
def pdf_summary(path: Path, root: Path) -> dict:
    """Pages (size, rotation, extracted text, embedded images as rasters) and the document
    information without its dates (read with pypdf)."""
    from pypdf import PdfReader

    reader = PdfReader(path)
    info = {
        k: normalise_text(str(v), root)
        for k, v in sorted((reader.metadata or {}).items())
        if k not in ("/CreationDate", "/ModDate")
    }
    pages = []
    for page in reader.pages:
        box = page.mediabox
        images = []
        for image in page.images:
            pixels = np.asarray(image.image)
            # not image.name: reportlab names the XObject by a digest of the image's path
            images.append(
                {"mode": image.image.mode, **raster_summary(pixels.transpose(2, 0, 1) if pixels.ndim == 3 else pixels)}
            )
        pages.append(
            {
                "size": [float(box.width), float(box.height)],
                "rotation": page.rotation,
                "text": normalise_text(page.extract_text(), root),
                "images": images,
            }
        )
    return {"kind": "pdf", "pages": pages, "info": info}


# ------------------------------------------------------------------ HTML
_DATA_URI = re.compile(r"data:([\w/+.-]+)((?:;[\w=-]+)*),([A-Za-z0-9+/=%\s]*)")


def html_summary(path: Path, root: Path) -> dict:
    """The page's text, its data URIs replaced by ``data:<mime>;#k`` (the images among them
    summarised as rasters, others by sha256), then normalised: sha256 and length of the whole
    page and of each ``<section``-delimited part (a failure then says which part changed)."""
    text = path.read_text()
    embedded = []

    def replace(m):
        mime, params, payload = m.group(1), m.group(2), m.group(3)
        data = base64.b64decode(payload) if "base64" in params else payload.encode()
        if mime in ("image/png", "image/jpeg"):
            embedded.append({"mime": mime, **image_bytes_summary(data, thumb=False)})
        else:
            embedded.append(
                {
                    "mime": mime,
                    "kind": "bytes",
                    "sha256": sha256(normalise_text(data.decode("utf-8", "replace"), root).encode()),
                }
            )
        return f"data:{mime};#{len(embedded) - 1}"

    norm = normalise_text(_DATA_URI.sub(replace, text), root)
    parts = re.split(r"(?=<section)", norm)
    return {
        "kind": "html",
        "sha256": sha256(norm.encode()),
        "length": len(norm),
        "sections": [
            {"start": re.sub(r"\s+", " ", p[:60]), "sha256": sha256(p.encode()), "length": len(p)} for p in parts
        ],
        "embedded": embedded,
    }


# ------------------------------------------------------------------ GLB
_GLTF_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_GLTF_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
#: Accessors with up to this many numbers are stored whole (a box model's geometry).
MAX_ACCESSOR_VALUES = 4096


def _glb_chunks(data: bytes) -> tuple[dict, bytes]:
    magic, _, length = struct.unpack_from("<4sII", data)
    assert magic == b"glTF", magic
    pos, doc, binary = 12, None, b""
    while pos < length:
        size, kind = struct.unpack_from("<I4s", data, pos)
        chunk = data[pos + 8 : pos + 8 + size]
        if kind == b"JSON":
            doc = json.loads(chunk)
        elif kind == b"BIN\x00":
            binary = chunk
        pos += 8 + size
    return doc, binary


def _accessor(doc: dict, binary: bytes, acc: dict) -> np.ndarray:
    view = doc["bufferViews"][acc["bufferView"]]
    dtype = np.dtype(_GLTF_COMPONENTS[acc["componentType"]])
    width = _GLTF_WIDTH[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    stride = view.get("byteStride", width * dtype.itemsize)
    rows = np.ndarray((acc["count"], width), dtype, buffer=binary, offset=start, strides=(stride, dtype.itemsize))
    return rows.copy()


def glb_summary(path: Path, root: Path) -> dict:
    """The JSON chunk (normalised, without the packing), each accessor's values (sha256 when
    large) and each image's pixels: the whole content of a glTF binary."""
    doc, binary = _glb_chunks(path.read_bytes())
    accessors = []
    for acc in doc.get("accessors", []):
        values = _accessor(doc, binary, acc)
        if values.size <= MAX_ACCESSOR_VALUES:
            accessors.append(values.tolist())
        else:
            accessors.append({"sha256": sha256(values.tobytes()), "shape": list(values.shape)})
    images = []
    for image in doc.get("images", []):
        if "bufferView" in image:
            view = doc["bufferViews"][image["bufferView"]]
            start = view.get("byteOffset", 0)
            images.append(image_bytes_summary(binary[start : start + view["byteLength"]]))
    # The packing (offsets and lengths of the buffer views) is left out: it follows from the
    # content compared above, and a JPEG texture's length depends on the JPEG encoder.
    for view in doc.get("bufferViews", []):
        view.pop("byteOffset", None)
        view.pop("byteLength", None)
    for buffer in doc.get("buffers", []):
        buffer.pop("byteLength", None)
    return {"kind": "glb", "json": normalise_json(doc, root), "accessors": accessors, "images": images}


# ================================================================== platform
def platform_facts() -> dict:
    """What the raster bytes depend on beyond rectify: the CPU architecture, the OS and the
    libraries that resample, encode and decode (OpenCV, NumPy, Pillow, GDAL)."""
    import cv2
    import PIL
    import rasterio

    return {
        "machine": platform.machine(),
        "system": platform.system(),
        "opencv": cv2.__version__,
        "numpy": np.__version__,
        "pillow": PIL.__version__,
        "gdal": rasterio.__gdal_version__,
    }


# ================================================================== comparison
def numbers_close(a, b) -> bool:
    """Within :data:`REL_TOL` relative (:data:`ABS_TOL` absolute near zero); NaN equals NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= max(REL_TOL * max(abs(a), abs(b)), ABS_TOL)


def _kind(v) -> str:
    """The JSON type of a value; bool before int (bool is an int in Python)."""
    for kind, types in (
        ("null", type(None)),
        ("bool", bool),
        ("int", int),
        ("float", float),
        ("str", str),
        ("list", list),
        ("dict", dict),
    ):
        if isinstance(v, types):
            return kind
    return type(v).__name__


def _first_line_diff(expected: str, actual: str) -> str:
    e, a = expected.splitlines(), actual.splitlines()
    for i, (x, y) in enumerate(zip(e, a)):
        if x != y:
            return f"line {i + 1}: expected {x!r}, got {y!r}"
    return f"expected {len(e)} lines, got {len(a)}" if len(e) != len(a) else "line endings differ"


def compare(
    expected, actual, path: str = "$", strict_rasters: bool = True, diffs: list | None = None, limit: int = 20
) -> list[str]:
    """Differences between two summaries, each "path: expected ..., got ...", depth first, at
    most ``limit``: the first is the first differing JSON path.

    Dicts: same keys; lists: same length; strings, booleans and nulls equal; numbers within
    :data:`REL_TOL` and of the same JSON type (an int that became a float changed the file).
    A raster summary with ``strict_rasters`` False is compared by :func:`compare_raster_tolerant`."""
    diffs = [] if diffs is None else diffs
    if len(diffs) >= limit:
        return diffs
    kind = _kind(expected)
    if not strict_rasters and kind == "dict" and expected.get("kind") == "raster":
        compare_raster_tolerant(expected, actual, path, diffs)
    elif kind != _kind(actual):
        diffs.append(f"{path}: expected {_short(expected)} ({kind}), got {_short(actual)} ({_kind(actual)})")
    elif kind == "dict":
        missing, extra = sorted(set(expected) - set(actual)), sorted(set(actual) - set(expected))
        if missing or extra:
            diffs.append(f"{path}: keys missing {missing}, unexpected {extra}")
        for k in expected:
            if k in actual:
                compare(expected[k], actual[k], f"{path}.{k}", strict_rasters, diffs, limit)
    elif kind == "list":
        if len(expected) != len(actual):
            diffs.append(f"{path}: expected {len(expected)} items, got {len(actual)}")
        for i, (e, a) in enumerate(zip(expected, actual)):
            compare(e, a, f"{path}[{i}]", strict_rasters, diffs, limit)
    elif kind in ("int", "float"):
        if not numbers_close(expected, actual):
            diffs.append(f"{path}: expected {expected!r}, got {actual!r}")
    elif kind == "str" and expected != actual and "\n" in expected + actual:
        diffs.append(f"{path}: {_first_line_diff(expected, actual)}")
    elif expected != actual:
        diffs.append(f"{path}: expected {_short(expected)}, got {_short(actual)}")
    return diffs[:limit]


def compare_raster_tolerant(expected: dict, actual, path: str, diffs: list) -> None:
    """Another platform: same shape and dtype (and metadata), thumbnails within one grey
    level (integer rasters) or 1e-3 of the band's range (float rasters); no sha256, no
    statistics (min/max hang on single pixels)."""
    if not isinstance(actual, dict) or actual.get("kind") != "raster":
        diffs.append(f"{path}: expected a raster, got {_short(actual)}")
        return
    skip = {"bands"}
    compare(
        {k: v for k, v in expected.items() if k not in skip},
        {k: v for k, v in actual.items() if k not in skip},
        path,
        True,
        diffs,
    )
    integer = np.dtype(expected["dtype"]).kind in "uib"
    for i, (eb, ab) in enumerate(zip(expected["bands"], actual.get("bands", []))):
        if "thumb" not in eb:
            continue
        e = np.array(eb["thumb"], dtype=float)
        a = np.array(ab.get("thumb"), dtype=float)
        if e.shape != a.shape or not np.array_equal(np.isnan(e), np.isnan(a)):
            diffs.append(f"{path}.bands[{i}].thumb: shape or empty blocks differ")
            continue
        span = (eb.get("max", 0.0) - eb.get("min", 0.0)) if "min" in eb else 0.0
        tol = 1.0 if integer else max(1e-3 * span, 1e-9)
        worst = float(np.nanmax(np.abs(e - a))) if e.size and not np.isnan(e).all() else 0.0
        if worst > tol:
            diffs.append(f"{path}.bands[{i}].thumb: differs by up to {worst:.4g} (tolerance {tol:.4g})")


def _short(v, n: int = 160) -> str:
    s = json.dumps(v) if not isinstance(v, str) else repr(v)
    return s if len(s) <= n else s[:n] + "..."


# ================================================================== golden files
def golden_path(name: str) -> Path:
    return GOLDEN_DIR / f"{name}.json"


def load_golden(name: str):
    return json.loads(golden_path(name).read_text())


def dumps_compact(obj, indent: int = 1, width: int = 110) -> str:
    """JSON with one item per line, except containers that fit in ``width`` characters and
    lists of scalars (thumbnail rows, coordinates), which stay on one line: diffable and small."""

    def enc(v, level):
        pad, inner = " " * (indent * level), " " * (indent * (level + 1))
        flat = json.dumps(v)
        if not isinstance(v, (dict, list)) or len(flat) <= width:
            return flat
        if isinstance(v, dict):
            items = [f"{inner}{json.dumps(k)}: {enc(x, level + 1)}" for k, x in v.items()]
            return "{\n" + ",\n".join(items) + "\n" + pad + "}"
        if all(not isinstance(x, (dict, list)) for x in v):
            return flat
        return "[\n" + ",\n".join(inner + enc(x, level + 1) for x in v) + "\n" + pad + "]"

    return enc(obj, 0) + "\n"


def record(root: Path) -> None:
    """Run everything in ``root`` and (re)write tests/data/golden/: one file per run, plus
    inputs.json and platform.json. Refuses to record a run that failed, or the code of
    another checkout (the goldens must be made by the code of this one)."""
    import rectify

    if Path(rectify.__file__).resolve().parent.parent != REPO:
        raise SystemExit(f"rectify is imported from {rectify.__file__}, not from {REPO}: run with PYTHONPATH={REPO}")
    seconds: dict[str, float] = {}
    results = run_all(root, seconds=seconds)
    failed = [n for n, r in results.items() if n in RUNS and (r["exit_code"] != 0 or "exception" in r)]
    if failed:
        raise SystemExit(
            f"not recorded: runs failed: {failed}: "
            + "; ".join(f"{n}: {results[n]['stderr'] or results[n].get('exception')}" for n in failed)
        )
    GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
    for old in GOLDEN_DIR.glob("*.json"):
        old.unlink()
    for name, summary in results.items():
        golden_path(name).write_text(dumps_compact(summary))
        if name in seconds:
            print(f"{name:<14} {seconds[name]:6.2f} s  {len(summary['files'])} files")
    total = sum(p.stat().st_size for p in GOLDEN_DIR.glob("*.json"))
    print(f"wrote {len(results)} files, {total / 1024:.0f} kB, to {GOLDEN_DIR}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--record", action="store_true", help="(re)write tests/data/golden/ (see the docstring)")
    parser.add_argument("--keep", metavar="DIR", help="run in DIR (must not exist) and keep the outputs")
    args = parser.parse_args(argv)
    if not args.record:
        parser.error("nothing to do: --record rewrites the golden files (the test is tests/test_golden.py)")
    if args.keep:
        record(Path(args.keep).resolve())
        return
    import tempfile

    with tempfile.TemporaryDirectory(prefix="rectify-golden-") as tmp:
        record(Path(tmp) / "run")


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    main()
