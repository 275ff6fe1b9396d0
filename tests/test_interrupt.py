"""Outputs and interrupted work: `rectify image` and `rectify batch` killed at
several moments (SIGKILL), interrupted (SIGINT -> 130) and terminated (SIGTERM -> 143);
every file left is whole, no process of the run survives it, nothing half-made stays after
a clean stop or a rerun; two batches into one folder; the pool's import path (S2).

The commands run as a user runs them: the ``rectify`` console script in a subprocess, from
a working folder of its own. Every wait is a poll with a generous deadline (a loaded
2-core machine), never a sleep taken as an assertion.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import cv2
import ezdxf
import pytest
import rasterio
from helpers import every_other, write_facade_photo

from rectify.batch.state import STATE_FILE
from rectify.writers.staging import STAGING_PREFIX

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signals and /proc: Linux")

RECTIFY = str(Path(sys.executable).with_name("rectify"))
DEADLINE_S = 240.0  # for anything to happen on a loaded machine
FACADES = ("a", "b", "c")

PROJECT = """\
[project]
scale = "1:50"

[[camera]]
id = "c"
file = "camera.json"
{facades}
[building]
footprint = [[0, 0], [12, 0], [12, 12], [0, 12]]
height = 8
{walls}"""


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    root = tmp_path_factory.mktemp("photo")
    write_facade_photo(root, "f", yaw_deg=20, seed=1, roles=every_other(), points_seed=2)
    return root


def make_project(root: Path, photo: Path, facades=FACADES) -> Path:
    """A project of identical synthetic facades (a few seconds each at 1:50) with a
    [building] whose walls they are."""
    root.mkdir(parents=True, exist_ok=True)
    for name in ("f.png", "f.csv", "camera.json"):
        shutil.copy(photo / name, root / name)
    body = "".join(
        f'\n[[facade]]\nid = "{f}"\n[[facade.photo]]\nimage = "f.png"\npoints = "f.csv"\ncamera = "c"\n'
        for f in facades
    )
    walls = "".join(f'\n[[building.wall]]\nfacade = "{f}"\nedge = [{k}, {k + 1}]\n' for k, f in enumerate(facades))
    (root / "project.toml").write_text(PROJECT.format(facades=body, walls=walls))
    return root / "project.toml"


# ---------------------------------------------------------------------------- processes
class Run:
    """A rectify command in a subprocess, tagged so that all its descendants can be found."""

    def __init__(self, args, cwd):
        self.tag = uuid.uuid4().hex
        env = dict(os.environ, RECTIFY_TEST_TAG=self.tag)
        env.pop("PYTHONSAFEPATH", None)
        self.proc = subprocess.Popen(
            [RECTIFY, *map(str, args)], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )

    def wait(self, timeout=DEADLINE_S):
        out, err = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, out, err

    def signal(self, sig):
        self.proc.send_signal(sig)


def tagged_processes(tag: str) -> list[int]:
    """Live processes (not zombies) whose environment carries ``tag``."""
    pids = []
    needle = f"RECTIFY_TEST_TAG={tag}".encode()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            env = Path(f"/proc/{entry}/environ").read_bytes()
            state = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if needle in env.split(b"\0") and state not in ("Z", "X"):
            pids.append(int(entry))
    return pids


def poll(condition, what: str, timeout=DEADLINE_S, every=0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"timed out waiting for {what}")


def no_survivors(run: Run):
    poll(lambda: not tagged_processes(run.tag), "every process of the run to be gone", timeout=60)


def stages(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(f"{STAGING_PREFIX}*")] if folder.exists() else []


def installed(out: Path, fid: str) -> bool:
    return (out / fid / STATE_FILE).exists()


# ---------------------------------------------------------------------------- files
def check_whole(folder: Path) -> int:
    """Open every visible output file below ``folder`` with the library that reads it;
    return how many were checked. Hidden staging folders are skipped (a SIGKILL leaves
    them; the next run removes them)."""
    n = 0
    for path in folder.rglob("*"):
        rel = path.relative_to(folder)
        if any(part.startswith(".") for part in rel.parts) or not path.is_file():
            continue
        ext = path.suffix.lower()
        if ext == ".tif":
            with rasterio.open(path) as ds:
                ds.read()
        elif ext in (".jpg", ".png"):
            assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED) is not None, path
        elif ext == ".json":
            json.loads(path.read_text())
        elif ext == ".dxf":
            ezdxf.readfile(path)
        elif ext in (".html", ".dae", ".obj", ".mtl"):
            text = path.read_text()
            assert text.rstrip().endswith((">", "</html>")) or ext in (".obj", ".mtl"), path
        elif ext == ".glb":
            data = path.read_bytes()
            assert data[:4] == b"glTF" and int.from_bytes(data[8:12], "little") == len(data), path
        n += 1
    return n


def rerun_completes(project: Path, out: Path, cwd: Path):
    run = Run(["batch", project, "-o", out, "--jobs", "2", "--no-progress"], cwd)
    code, stdout, stderr = run.wait()
    assert code == 0, stderr
    assert not stages(out), stages(out)
    for fid in FACADES:
        assert installed(out, fid) and (out / fid / f"{fid}.tif").is_file()
    assert (out / "model" / "model.glb").is_file()
    check_whole(out)
    no_survivors(run)


# ---------------------------------------------------------------------------- batch kills
KILL_POINTS = {
    "starting": lambda out: stages(out),  # a facade is being written
    "installed": lambda out: any(installed(out, f) for f in FACADES),  # one facade done
    "model": lambda out: stages(out / "model"),  # the 3D model step
}


@pytest.mark.parametrize("moment", list(KILL_POINTS))
def test_batch_sigkill(photo, tmp_path, moment):
    project = make_project(tmp_path / "proj", photo)
    out = tmp_path / "out"
    run = Run(["batch", project, "-o", out, "--jobs", "2", "--no-progress"], tmp_path)
    poll(lambda: KILL_POINTS[moment](out) or run.proc.poll() is not None, f"the batch to reach {moment!r}", every=0.01)
    assert run.proc.poll() is None, "the batch ended before the moment to kill it"
    run.signal(signal.SIGKILL)
    run.wait()
    no_survivors(run)  # workers, fork server and resource tracker die with it
    check_whole(out)
    for fid in FACADES:  # a facade folder with a state file holds its whole set
        if installed(out, fid):
            state = json.loads((out / fid / STATE_FILE).read_text())
            assert all((out / fid / n).stat().st_size == size for n, size in state["files"].items())
    rerun_completes(project, out, tmp_path)


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_batch_interrupted_cleans_up(photo, tmp_path, sig, code, jobs):
    project = make_project(tmp_path / "proj", photo)
    out = tmp_path / "out"
    run = Run(["batch", project, "-o", out, "--jobs", jobs, "--no-progress"], tmp_path)
    poll(lambda: stages(out) or run.proc.poll() is not None, "a staging folder", every=0.01)
    assert run.proc.poll() is None
    run.signal(sig)
    rc, stdout, stderr = run.wait()
    assert rc == code, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    no_survivors(run)
    assert not stages(out), stages(out)
    check_whole(out)
    rerun_completes(project, out, tmp_path)


# ---------------------------------------------------------------------------- two batches
def test_second_batch_refused_then_waits(photo, tmp_path):
    project = make_project(tmp_path / "proj", photo)
    out = tmp_path / "out"
    first = Run(["batch", project, "-o", out, "--jobs", "1", "--no-progress"], tmp_path)
    poll(lambda: stages(out) or first.proc.poll() is not None, "the first batch to start writing", every=0.01)
    assert first.proc.poll() is None
    second = Run(["batch", project, "-o", out, "--jobs", "1", "--no-progress"], tmp_path)
    rc, stdout, stderr = second.wait()
    assert rc == 2 and stdout == ""
    assert stderr.strip().splitlines() == [
        f"rectify: error: another rectify batch is writing to {out} (pid {first.proc.pid}); wait for it or pass --wait"
    ]
    waiting = Run(["batch", project, "-o", out, "--jobs", "1", "--no-progress", "--wait"], tmp_path)
    rc1, _, err1 = first.wait()
    rc2, out2, err2 = waiting.wait()
    assert rc1 == 0, err1
    assert rc2 == 0, err2
    assert "0 rectified, 3 up to date, 0 failed" in out2  # it ran after the first, not beside it
    assert not stages(out)
    check_whole(out)


# ---------------------------------------------------------------------------- S2
def test_pool_does_not_import_from_the_working_folder(photo, tmp_path):
    project = make_project(tmp_path / "proj", photo, facades=("a", "b"))
    work = tmp_path / "work"
    work.mkdir()
    for name in ("concurrent", "selectors", "rectify_marker"):  # names the pool's processes import
        (work / f"{name}.py").write_text(
            f"open({str(work / ('IMPORTED-' + name))!r}, 'w').close()\nraise ImportError('planted module')\n"
        )
    run = Run(["batch", project, "-o", tmp_path / "out", "--jobs", "2", "--no-progress"], work)
    rc, stdout, stderr = run.wait()
    assert rc == 0, stderr
    assert not list(work.glob("IMPORTED-*")), "a module from the working folder was imported"
    assert "2 rectified" in stdout
    no_survivors(run)


# ---------------------------------------------------------------------------- rectify image
def image_args(photo: Path, out: Path, *extra):
    return [
        "image",
        photo / "f.png",
        "--points",
        photo / "f.csv",
        "--camera",
        photo / "camera.json",
        "--scale",
        "1:50",
        "-o",
        out,
        *extra,
    ]


def snapshot(folder: Path) -> dict:
    return {p.name: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.iterdir()}


@pytest.mark.parametrize("how", ["sigkill", "sigterm", "sigint"])
def test_image_killed_leaves_the_earlier_set(photo, tmp_path, how):
    out = tmp_path / "out"
    rc, _, err = Run(image_args(photo, out), tmp_path).wait()
    assert rc == 0, err
    before = snapshot(out)
    run = Run(image_args(photo, out, "--gsd", "0.004", "--format", "png"), tmp_path)
    poll(
        lambda: list(out.glob(f"{STAGING_PREFIX}*/*")) or run.proc.poll() is not None,
        "the rerun to write into its staging folder",
        every=0.01,
    )
    assert run.proc.poll() is None
    sig = {"sigkill": signal.SIGKILL, "sigterm": signal.SIGTERM, "sigint": signal.SIGINT}[how]
    run.signal(sig)
    rc, _, err = run.wait()
    no_survivors(run)
    visible = {k: v for k, v in snapshot(out).items() if not k.startswith(".")}
    assert visible == before  # the earlier set, untouched
    check_whole(out)
    if how != "sigkill":
        assert rc == (143 if how == "sigterm" else 130), err
        assert not list(out.glob(".*")), list(out.glob(".*"))
    # A later run removes what a SIGKILL left and replaces the whole set.
    rc, _, err = Run(image_args(photo, out, "--gsd", "0.01", "--format", "png"), tmp_path).wait()
    assert rc == 0, err
    names = set(os.listdir(out))
    assert names == {"f.png", "f.pgw", "f.dxf", "f.report.json", "f.report.html"}, names  # no tif, jpg, jgw
    report = json.loads((out / "f.report.json").read_text())
    assert report["raster"]["gsd_m"] == pytest.approx(0.01)


def test_image_failing_rerun_leaves_the_folder_as_it_was(photo, tmp_path, monkeypatch):
    """A rerun at another GSD that fails after its raster and view are written (the DXF
    writer fails) leaves the earlier run's set whole and alone: no 10 mm raster beside a
    5 mm report and DXF."""
    from helpers import invoke

    from rectify.cli import cli
    from rectify.errors import OutputError
    from rectify.writers import products

    out = tmp_path / "out"
    r = invoke(cli, *image_args(photo, out))
    assert r.exit_code == 0, r.stderr
    before = snapshot(out)

    def failing_dxf(path, *args, **kwargs):
        assert os.path.exists(os.path.join(os.path.dirname(path), "f.tif"))  # after the raster
        raise OutputError(f"cannot write {path}: disk full")

    monkeypatch.setattr(products, "write_facade_dxf", failing_dxf)
    r = invoke(cli, *image_args(photo, out, "--gsd", "0.01"))
    assert r.exit_code == 2 and "disk full" in r.stderr and r.exception is not None
    assert snapshot(out) == before
