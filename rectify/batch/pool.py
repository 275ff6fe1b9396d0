"""The batch's executors: a process pool (safe import path, workers that die with the
batch, clean stops) and a Dask cluster (quiet, and honest when it is lost).

- **Import path.** A pool started from a folder holding ``concurrent.py`` (or any name of a
  standard module) must not import it. The fork server and the resource tracker are
  started with ``PYTHONSAFEPATH=1`` in their environment (no current folder on
  ``sys.path``; Python >= 3.11) and each worker drops the current folder from the
  ``sys.path`` it inherits (:func:`worker_init`).
- **Death with the batch.** A worker's parent is the fork server, which exits only when
  every holder of its "alive" pipe is gone -- the batch *and* the workers. So each worker
  runs a watchdog thread that sees the batch process end (a pidfd on Linux, else a poll;
  a zombie counts as ended) and asks the kernel for SIGTERM should the fork server die
  first (``prctl(PR_SET_PDEATHSIG)``). On SIGTERM, SIGINT or a lost batch a worker
  removes its staging folder and exits at once, so it never installs a facade for a run
  that is over; then the fork server and the resource tracker see their pipes close and
  exit too.
- **Stops.** When the batch itself is interrupted (:func:`run_pool` sees a
  BaseException), it cancels what has not started, terminates the workers, waits for
  them and re-raises; the caller then removes what they left.
- **Dask.** :func:`dask_client` connects before anything is written; :func:`quiet_logging`
  keeps dask's log lines (a lost cluster's tracebacks) off stderr; :func:`run_dask` hands
  a task whose future failed, or that never came back because the client is gone, to the
  caller, who looks on disk for what really happened.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading

from rectify.errors import SettingsError
from rectify.writers import staging

#: Imported once by the fork server, so that each worker starts without re-importing them:
#: rectify's modules, and the heavy third-party ones that a facade's default outputs import
#: on demand (GeoTIFF: rasterio; DXF: ezdxf; PDF sheet: reportlab; headers: Pillow), about
#: 0.4 s a worker otherwise. The server's start-up is longer by as much, but the batch
#: process runs a facade meanwhile (:func:`run_pool` ``local``). A module that is not
#: installed is skipped by the server.
WORKER_PRELOAD = (
    "rectify.batch.runner",
    "rectify.actions.image",
    "rectify.resample.resampler",
    "rectify.gsd_map",
    "rectify.writers.geotiff",
    "rectify.writers.raster_view",
    "rectify.writers.report_html",
    "rasterio",
    "rasterio.crs",
    "rasterio.enums",
    "rasterio.shutil",
    "rasterio.windows",
    "ezdxf",
    "ezdxf.enums",
    "ezdxf.math",
    "reportlab.lib.utils",
    "reportlab.pdfbase.ttfonts",
    "reportlab.pdfgen.canvas",
    "PIL.Image",
)
WATCH_S = 0.5  # how often a worker checks that the batch process is still there
STOP_WAIT_S = 20.0  # how long a terminated worker may take before it is killed
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def pool_context(multiprocessing):
    """Never plain fork: forking a process that runs threads (OpenCV's pool, a progress bar,
    a Dask client) can deadlock the child. A fork server is a fresh single-threaded
    process that imports rectify once and forks the workers from there (POSIX); spawn,
    a fresh interpreter per worker, elsewhere."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(list(WORKER_PRELOAD))
        return ctx
    return multiprocessing.get_context("spawn")


@contextlib.contextmanager
def safe_path_environment():
    """PYTHONSAFEPATH=1 for the processes started inside (fork server, resource tracker,
    spawned workers): ``python -c`` would otherwise put the current folder first on their
    ``sys.path``."""
    old = os.environ.get("PYTHONSAFEPATH")
    os.environ["PYTHONSAFEPATH"] = "1"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("PYTHONSAFEPATH", None)
        else:
            os.environ["PYTHONSAFEPATH"] = old


# ---------------------------------------------------------------------------- in the worker
def _exit_now(code: int = 143) -> None:
    staging.remove_active()
    os._exit(code)


def _on_signal(signum, frame) -> None:
    _exit_now(128 + signum)


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs: not gone, and not a zombie that its parent has yet to reap (a
    killed batch stays one while its caller waits for the pipes that workers hold open)."""
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, PermissionError):  # gone, or the pid reused by someone else
        return False
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] not in (b"Z", b"X")
    except (OSError, IndexError):
        return True  # no /proc (not Linux): the signal test is all there is


def _watch(batch_pid: int, parent_pid: int, pidfd: int | None) -> None:
    """Exit when the batch process ends. A pidfd (Linux >= 5.3) becomes readable the
    moment it does; else poll every WATCH_S. The fork server is no guide: it stays up as
    long as any worker holds its "alive" pipe, and each worker does."""
    import select  # only in the watchdog thread

    while True:
        if pidfd is not None:
            select.select([pidfd], [], [], WATCH_S)
        else:
            threading.Event().wait(WATCH_S)
        if os.getppid() != parent_pid or not _alive(batch_pid):
            _exit_now()


def _open_pidfd(pid: int) -> int | None:
    try:
        return os.pidfd_open(pid)
    except (AttributeError, OSError):  # not Linux, or a kernel before 5.3
        return None


def _die_with_parent() -> None:
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(Exception):  # no libc to be found: the watchdog still works
        import ctypes  # the standard library's FFI, for prctl (no Python binding)

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


def worker_init(batch_pid: int) -> None:
    """The pool's initializer, in each worker: safe ``sys.path``, death with the batch,
    signals that clean up and exit."""
    here = os.getcwd()
    sys.path[:] = [p for p in sys.path if p not in ("", ".") and os.path.abspath(p) != here]
    parent = os.getppid()
    _die_with_parent()
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    pidfd = _open_pidfd(batch_pid)
    if os.getppid() != parent or not _alive(batch_pid):  # it died before prctl took effect
        _exit_now()
    threading.Thread(target=_watch, args=(batch_pid, parent, pidfd), name="rectify-watchdog", daemon=True).start()


# ---------------------------------------------------------------------------- in the batch
def _stop_workers(pool) -> None:
    """Cancel what has not started and terminate the running workers, waiting for them."""
    # concurrent.futures has no public handle on its processes; _processes (pid -> Process)
    # has been there since Python 3.2.
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(STOP_WAIT_S)
            if p.is_alive():
                p.kill()
                p.join(STOP_WAIT_S)


def start_forkserver() -> None:
    """Start the fork server now, without waiting for it (POSIX; else nothing): it imports
    :data:`WORKER_PRELOAD` while this process goes on planning, so that the workers fork
    from a ready server instead of after it. The first worker's start would otherwise
    wait for it; a later :func:`run_pool` uses the same server."""
    import multiprocessing  # the pool's machinery only when a pool is used
    from multiprocessing import forkserver

    if pool_context(multiprocessing).get_start_method() != "forkserver":
        return
    with safe_path_environment():
        forkserver.ensure_running()


def _submit_all(pool, fn, tasks, futures: dict, refused: list, stop: threading.Event) -> None:
    """Submit the tasks in order (in a thread: the first submit waits for the fork server
    and the first worker to start); a task the pool refuses (it broke, or was shut down by
    a stop) goes to ``refused`` with the error."""
    for t in tasks:
        if stop.is_set():
            return
        try:
            futures[pool.submit(fn, t)] = t
        except Exception as err:  # BrokenProcessPool (a worker could not start), RuntimeError (shut down)
            refused.append((t, err))


def run_pool(fn, tasks, jobs: int, done, failed, local=None) -> None:
    """Run ``fn(task)`` for each task on ``jobs`` worker processes, calling ``done(result)``
    in completion order (always in this thread); a task whose worker died gives
    ``failed(task, error)``. ``local``: one more task that this process runs itself while
    the workers start (their start-up would otherwise leave this core idle), before it
    collects theirs. An interrupt (KeyboardInterrupt, SystemExit) stops the workers and
    propagates."""
    import multiprocessing  # the pool's machinery only when a pool is used
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = pool_context(multiprocessing)
    with safe_path_environment():
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=worker_init, initargs=(os.getpid(),))
        futures: dict = {}
        refused: list = []
        stop = threading.Event()
        submitter = threading.Thread(
            target=_submit_all, args=(pool, fn, tasks, futures, refused, stop), name="rectify-submit", daemon=True
        )
        try:
            submitter.start()
            if local is not None:
                done(fn(local))
            submitter.join()
            for task, err in refused:
                done(failed(task, err))
            for fut in as_completed(futures):
                try:
                    result = fut.result()
                except Exception as err:  # the worker died (out of memory, killed) or could not start
                    result = failed(futures[fut], err)
                done(result)
        except BaseException:
            stop.set()
            submitter.join()  # a submit under way ends when its worker has started (no worker is missed)
            _stop_workers(pool)
            raise
        pool.shutdown(wait=True)


# ---------------------------------------------------------------------------- Dask
@contextlib.contextmanager
def quiet_logging():
    """No dask/distributed/tornado log lines (tracebacks of a lost cluster) on stderr while
    the batch talks to the cluster: what happened is in each facade's result."""
    logging.disable(logging.CRITICAL)
    try:
        yield
    finally:
        logging.disable(logging.NOTSET)


def dask_client(scheduler, timeout: str, missing: str):
    """(client, own): a dask.distributed Client connected to ``scheduler`` (an address:
    ``own`` is True and the caller closes it) or ``scheduler`` itself when it is a Client.
    SettingsError ``missing`` without Dask, or naming the address when it cannot be reached."""
    try:
        from dask.distributed import Client  # the optional [cluster] extra
    except ImportError:
        raise SettingsError(missing) from None
    if hasattr(scheduler, "submit"):
        return scheduler, False
    try:
        return Client(scheduler, timeout=timeout, set_as_default=False), True
    except (OSError, TimeoutError, ValueError) as err:
        raise SettingsError(
            f"cannot reach the Dask scheduler {scheduler!r} ({err}); check --scheduler, e.g. tcp://host:8786"
        ) from None


def run_dask(fn, tasks, client, done, failed, lost) -> None:
    """Run ``fn(task)`` for each task on the cluster of ``client``, calling ``done(result)``
    in completion order; ``failed(task, error)`` for a future that failed, ``lost(task,
    error)`` for each task left when the client is gone (no callback will come)."""
    import queue

    token = os.urandom(4).hex()
    finished: queue.Queue = queue.Queue()
    left = {}
    for t in tasks:
        # pure=False and a fresh key: a re-run must run again, not return a cached result.
        fut = client.submit(fn, t, key=f"rectify-facade-{t.facade.id}-{token}", pure=False)
        left[fut.key] = (fut, t)
        # Callbacks run on the client's event loop; the queue hands them to this thread
        # in completion order (as_completed would need a default client).
        fut.add_done_callback(lambda f: finished.put(f.key))
    while left:
        try:
            key = finished.get(timeout=2.0)
        except queue.Empty:
            if client.status in ("running", "connecting", "newly-created"):
                continue
            for _fut, task in left.values():
                done(lost(task, ConnectionError(f"the Dask client is {client.status}")))
            return
        if key not in left:
            continue
        fut, task = left.pop(key)
        try:
            result = fut.result()
        except Exception as err:  # the worker could not run it (rectify not importable, lost worker)
            result = failed(task, err)
        done(result)
