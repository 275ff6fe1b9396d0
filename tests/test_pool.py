"""rectify.batch.pool's process pool (rectify batch keeps the machine busy): the fork
server starts ahead of the pool, one task runs in the batch process while the workers
start, every result reaches ``done`` in the batch's main thread, a dead worker is a failed
task, an interrupt in the local task stops the workers."""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

import pytest

from rectify.batch import pool

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork server and /proc: Linux")

DEADLINE_S = 120.0  # a loaded 2-core machine


# ---- task functions (top level: the workers import this module by name) ----------------------


def whoami(x):
    return x, os.getpid(), os.getppid(), "ezdxf" in sys.modules


def die_on_two(x):
    if x == 2:  # a worker killed (out of memory, say); the batch process runs task 0
        os._exit(3)
    return x, os.getpid()


def wait_or_sleep(arg):
    """In the batch process: wait until the workers run, then be interrupted (Ctrl-C). In a
    worker: say who it is, then sleep."""
    folder, k, batch_pid = arg
    if os.getpid() == batch_pid:
        end = time.monotonic() + DEADLINE_S
        while len(list(Path(folder).glob("*.pid"))) < 2:
            assert time.monotonic() < end, "the workers never started"
            time.sleep(0.05)
        raise KeyboardInterrupt
    Path(folder, f"{k}.pid").write_text(str(os.getpid()))
    time.sleep(DEADLINE_S)
    return k


# ---- helpers ---------------------------------------------------------------------------------


def _children_named(name: str) -> list[int]:
    """Pids of this process's children whose command line mentions ``name``."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_bytes()
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if int(stat.rsplit(b")", 1)[1].split()[1]) == os.getpid() and name in cmd:
            out.append(int(entry))
    return out


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[1].split()[0] not in (b"Z", b"X")
    except OSError:
        return False


def _collect(fn, tasks, jobs, local):
    results, threads, failures = [], [], []

    def done(r):
        results.append(r)
        threads.append(threading.current_thread())

    def failed(task, err):
        failures.append((task, type(err).__name__))
        return ("failed", task)

    pool.run_pool(fn, tasks, jobs, done, failed, local=local)
    return results, threads, failures


# ---- tests -----------------------------------------------------------------------------------


def test_fork_server_starts_ahead_and_the_workers_fork_from_it():
    pool.start_forkserver()
    servers = _children_named("multiprocessing.forkserver")
    assert len(servers) == 1  # started now, without a pool (or earlier in this process)
    results, _, _ = _collect(whoami, [1, 2, 3], 2, None)
    assert {ppid for _, _, ppid, _ in results} == set(servers)
    pool.start_forkserver()  # again: the same server
    assert _children_named("multiprocessing.forkserver") == servers


def test_local_task_runs_here_the_others_in_workers_every_result_in_the_main_thread():
    results, threads, failures = _collect(whoami, [1, 2, 3, 4, 5], 2, 0)
    assert sorted(x for x, *_ in results) == [0, 1, 2, 3, 4, 5] and not failures
    pid = {x: p for x, p, *_ in results}
    assert pid[0] == os.getpid()
    assert all(pid[k] != os.getpid() for k in (1, 2, 3, 4, 5))
    assert len({pid[k] for k in (1, 2, 3, 4, 5)}) <= 2  # two workers
    assert all(t is threading.main_thread() for t in threads)


def test_workers_start_with_the_heavy_modules_already_imported():
    results, _, _ = _collect(whoami, [1, 2], 2, None)
    assert all(preloaded for *_, preloaded in results)  # ezdxf: imported once, by the fork server


def test_a_dead_worker_fails_its_task_and_every_task_is_reported_once():
    results, _, failures = _collect(die_on_two, [1, 2, 3, 4], 2, 0)
    assert (0, os.getpid()) in results
    reported = sorted(r[1] if r[0] == "failed" else r[0] for r in results)
    assert reported == [0, 1, 2, 3, 4]
    assert (2, "BrokenProcessPool") in failures


def test_interrupt_in_the_local_task_stops_the_workers(tmp_path):
    tasks = [(str(tmp_path), k, os.getpid()) for k in (1, 2, 3)]
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        _collect(wait_or_sleep, tasks, 2, (str(tmp_path), 0, os.getpid()))
    assert time.monotonic() - t0 < DEADLINE_S / 2  # not after the workers' sleep
    pids = [int(p.read_text()) for p in tmp_path.glob("*.pid")]
    assert len(pids) == 2
    end = time.monotonic() + DEADLINE_S
    while any(_running(p) for p in pids):
        assert time.monotonic() < end, "a worker outlived the interrupt"
        time.sleep(0.05)
