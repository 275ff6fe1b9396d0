"""`rectify batch --scheduler` when the cluster is not there or dies: per facade
what really happened, the model only from the facades that succeeded, no dask log lines on
stderr, no staging folder left, no output folder for an unreachable scheduler."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from test_interrupt import FACADES, Run, make_project, no_survivors, photo, poll, stages  # noqa: F401

import rectify.batch.runner as batch
from rectify.batch.project import load_project
from rectify.batch.runner import run_project
from rectify.batch.state import STATE_FILE
from rectify.errors import SettingsError
from rectify.writers.staging import STAGING_PREFIX

pytest.importorskip("dask.distributed")
DASK = str(Path(sys.executable).with_name("dask"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_makes_no_output_folder(photo, tmp_path, monkeypatch):
    monkeypatch.setattr(batch, "DASK_CONNECT_TIMEOUT", "1s")
    project = load_project(make_project(tmp_path / "proj", photo, facades=("a",)))
    out = tmp_path / "out"
    with pytest.raises(SettingsError, match="cannot reach the Dask scheduler 'tcp://127.0.0.1:1'"):
        run_project(project, out, scheduler="tcp://127.0.0.1:1")
    assert not out.exists()


def test_a_facade_installed_before_the_worker_was_lost_is_ok(photo, tmp_path):
    """The worker died after it had installed the facade (its result never came back):
    the facade is reported as it is on disk."""
    project = load_project(make_project(tmp_path / "proj", photo, facades=("a", "b")))
    out = tmp_path / "out"
    run_project(project, out, jobs=1)
    tasks = batch._plan(project, str(out), True, lambda r: None)
    a = batch._failed(tasks[0], ConnectionError("lost"), "the Dask worker failed")
    assert a.status == "ok" and a.report["raster"]["files"] and a.files
    (out / "b" / STATE_FILE).unlink()  # b was not finished
    b = batch._failed(tasks[1], ConnectionError("lost"), "the Dask worker failed")
    assert b.status == "failed" and b.error == "the Dask worker failed: ConnectionError: lost"


def test_cluster_dies_mid_batch(photo, tmp_path):
    project = make_project(tmp_path / "proj", photo)
    out = tmp_path / "out"
    port = free_port()
    logs = open(tmp_path / "cluster.log", "w")
    scheduler = subprocess.Popen(
        [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], stdout=logs, stderr=logs
    )
    worker = subprocess.Popen(
        [DASK, "worker", f"tcp://127.0.0.1:{port}", "--nthreads", "1", "--nworkers", "1", "--no-dashboard"],
        stdout=logs,
        stderr=logs,
    )
    try:
        run = Run(["batch", project, "-o", out, "--scheduler", f"tcp://127.0.0.1:{port}", "--no-progress"], tmp_path)
        poll(
            lambda: any((out / f / STATE_FILE).exists() for f in FACADES) or run.proc.poll() is not None,
            "the first facade to be installed",
            every=0.02,
        )
        assert run.proc.poll() is None, run.wait()
        for p in (worker, scheduler):
            p.send_signal(signal.SIGKILL)
        rc, stdout, stderr = run.wait()
    finally:
        for p in (worker, scheduler):
            if p.poll() is None:
                p.kill()
            p.wait()
        logs.close()
    no_survivors(run)
    assert rc == 2, stderr
    assert "Traceback" not in stderr
    assert all(line.startswith(("rectify: error: facade ", "3D model: ")) for line in stderr.splitlines()), stderr
    report = json.loads((out / "project.report.json").read_text())
    rows = {r["id"]: r["status"] for r in report["facades"]}
    done = [f for f in FACADES if (out / f / STATE_FILE).exists()]
    assert done and all(rows[f] == "ok" for f in done)  # what was installed is ok
    assert all(rows[f] == "failed" for f in FACADES if f not in done)
    missing = [f for f in FACADES if f not in done]
    if missing:  # the model from the facades that succeeded, naming the others
        assert f"3D model: ok (facades {', '.join(missing)} missing (failed): their walls are grey" in stdout
    assert not stages(out) and not list(out.rglob(f"{STAGING_PREFIX}*"))
