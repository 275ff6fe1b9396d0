"""Run a survey project: rectify every facade, skip what is up to date, report the project.

:func:`run_project` takes a loaded :class:`~rectify.batch.entries.Project` and, for each facade,

1. computes its **key**: a SHA-256 over the content of its inputs (photos, points files,
   calibration files; preset names), every setting that affects its outputs (the
   effective raster and solve settings, extent, points frame) and the rectify version
   (:mod:`rectify.batch.state`);
2. **skips** it when ``OUTDIR/<id>/.rectify-state.json`` holds that key and every output
   it lists still exists with the recorded size (``force`` redoes it);
3. otherwise **runs** :func:`rectify.batch.facade.run_facade` -- one photo:
   :func:`rectify.actions.image.rectify_photo`, several: :func:`rectify.mosaic.rectify_mosaic`;
   then the DXF drawing (:func:`rectify.writers.dxf.write_facade_dxf`) -- in-process
   (``jobs=1``), in a process pool (``jobs=N``) or on a Dask cluster
   (``scheduler="tcp://host:8786"``). Every executor runs the same function on the same
   picklable :class:`~rectify.batch.facade.FacadeTask`, so the outputs do not depend on the executor.

A facade task never raises: it returns a :class:`~rectify.batch.facade.FacadeResult` with status "ok" or
"failed" and the error (RectifyError message; type and message for anything else), so
one bad facade does not stop the others. Its outputs are written into a hidden staging
folder inside ``OUTDIR/<id>/`` and moved into place only when all of them exist; the state
file is removed before the move and written last (atomically), so an interrupted or
failed facade has no state file and is redone next time.

The whole run holds the lock of ``OUTDIR`` (:class:`rectify.writers.staging.OutputLock`: a second
batch into it says so and stops, or waits); it writes and deletes only inside real folders
of ``OUTDIR`` and only files of its own (:mod:`rectify.writers.staging`); staging folders of a
killed run are removed at the start; an interrupt stops the workers, removes the staging
folders and propagates (see :mod:`rectify.batch.pool` for the workers and the Dask cluster).

Then the optional 3D model step (:func:`rectify.batch.building.build_building_model`) and the project report,
``OUTDIR/project.report.json`` and ``OUTDIR/project.report.html``: one row per facade
(see :func:`rectify.batch.report.facade_row`).
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass, field
from typing import cast

from rectify.actions.image import prefetch_imports
from rectify.atomic import write_text_atomic
from rectify.batch.building import MODEL_DIR, build_building_model, load_rectified
from rectify.batch.entries import Project
from rectify.batch.facade import FacadeResult, FacadeTask, make_task, run_facade
from rectify.batch.pool import dask_client, quiet_logging, run_dask, run_pool, start_forkserver
from rectify.batch.report import project_report
from rectify.batch.schedule import longest_first
from rectify.batch.state import facade_inputs, facade_key, read_state, up_to_date
from rectify.errors import OutputError, RectifyError
from rectify.formats.report_json import write_report_json
from rectify.model import DEFAULT_FORMATS as MODEL_FORMATS
from rectify.model import export_model
from rectify.model.assemble import build_model
from rectify.model.building import Building
from rectify.settings import BatchOptions
from rectify.writers import staging
from rectify.writers.project_html import render_project_html
from rectify.writers.sheet.cover import write_cover_pdf

PROJECT_REPORT = "project.report"
DASK_CONNECT_TIMEOUT = "20s"  # waiting for a scheduler that is starting up, not for a typo
COVER_FILE = "project.sheets.pdf"  # the cover of the facades' drawing sheets
DASK_MISSING = "Dask is not installed: pip install 'rectify[cluster]'"  # the optional extra


# ---------------------------------------------------------------------------- executors
def _failed(task: FacadeTask, err: BaseException, where: str) -> FacadeResult:
    """What a facade whose worker failed really became: "ok" when it had been installed
    (its folder holds the task's key and all its outputs: the worker died, or the cluster
    was lost, after the work was done), else "failed" with ``where`` and the error."""
    report = up_to_date(task.out_dir, task.key, task.facade.id)
    if report is not None:
        files = tuple(sorted((read_state(task.out_dir) or {}).get("files", {})))
        return FacadeResult(task.facade.id, "ok", report=report, files=files)
    text = " ".join(str(err).split())  # one line: a cluster's messages span several
    return FacadeResult(task.facade.id, "failed", error=f"{where}: {type(err).__name__}: {text}")


def _run_local(tasks, done):
    for t in tasks:
        done(run_facade(t))


def _run_pool(tasks, jobs: int, done):
    """The tasks on ``jobs`` workers, longest first; the shortest one in this process while
    the workers start (see :func:`rectify.batch.pool.run_pool`)."""
    run_pool(
        run_facade,
        tasks[:-1],
        min(jobs, len(tasks) - 1),
        done,
        lambda task, err: _failed(task, err, "the worker process failed"),
        local=tasks[-1],
    )


def _run_dask(tasks, client, done):
    run_dask(
        run_facade,
        tasks,
        client,
        done,
        lambda task, err: _failed(task, err, "the Dask worker failed"),
        lambda task, err: _failed(task, err, "the Dask cluster was lost"),
    )


# ---------------------------------------------------------------------------- the run
@dataclass(frozen=True)
class ProjectRun:
    """The outcome of :func:`run_project`. results : one per facade, in project order;
    model : the 3D model step's outcome (see :func:`rectify.batch.building.build_building_model`); report : the
    project report dict written to ``out_dir``."""

    project: Project
    out_dir: str
    results: tuple[FacadeResult, ...]
    model: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)

    @property
    def failed(self) -> tuple[FacadeResult, ...]:
        return tuple(r for r in self.results if r.status == "failed")

    def exit_code(self, strict: bool = False) -> int:
        """2 if a facade or the model failed; with ``strict`` 1 if a facade's verdict is
        "fail" or "not verifiable"; else 0."""
        if self.failed or self.model.get("status") == "failed":
            return 2
        if strict and any((r.report or {}).get("verdict") in ("fail", "not verifiable") for r in self.results):
            return 1
        return 0


def run_project(
    project: Project,
    out_dir: str | os.PathLike | None = None,
    *,
    jobs: int | None = None,
    scheduler=None,
    force: bool = False,
    progress=None,
    wait: bool = False,
) -> ProjectRun:
    """Rectify the facades of ``project`` into ``out_dir`` and write the project report.

    out_dir : default ``project.settings.output``
    jobs : worker processes (default ``os.cpu_count()``; 1 runs in this process)
    scheduler : a Dask scheduler address ("tcp://host:8786") or a dask.distributed Client;
        overrides ``jobs``
    force : redo facades that are up to date
    progress : optional callable(result: FacadeResult, done: int, total: int), called in
        this process as each facade is skipped or finishes
    wait : when another run holds the output folder's lock, wait for it instead of
        raising :class:`rectify.writers.staging.OutputBusyError`
    Raises SettingsError for bad arguments, an unreachable scheduler (before the output
    folder is made) or a busy output folder, OutputError when the output folder cannot be
    created. Facade errors do not raise: see the results. An interrupt (KeyboardInterrupt)
    stops the workers, removes the staging folders and propagates.
    """
    out_dir = os.path.abspath(os.fspath(out_dir if out_dir is not None else project.settings.output))
    opts = BatchOptions(jobs=jobs, scheduler=scheduler, force=force)  # checked before any work
    with quiet_logging() if opts.scheduler is not None else contextlib.nullcontext():
        client, own = (
            dask_client(opts.scheduler, DASK_CONNECT_TIMEOUT, DASK_MISSING)
            if opts.scheduler is not None
            else (None, False)
        )
        try:
            try:
                os.makedirs(out_dir, exist_ok=True)
            except OSError as err:
                raise OutputError(f"cannot create the output folder {out_dir}: {err.strerror or err}") from None
            with staging.OutputLock(out_dir, wait=wait):
                return _run_locked(project, out_dir, opts, client, progress)
        finally:
            if own and client is not None:
                with contextlib.suppress(Exception):
                    client.close()


def _plan(project: Project, out_dir: str, force: bool, done, first=None) -> list[FacadeTask]:
    """The tasks of the facades that must be (re)done; the others are reported to ``done``.
    ``first``: called once, when a second facade to do is found (a pool will be used: its
    fork server starts while the others are hashed)."""
    tasks: list[FacadeTask] = []
    for facade in project.facades:
        fdir = os.path.join(out_dir, facade.id)
        cache = (read_state(fdir) or {}).get("hashes")
        seen: dict = {}
        hashed_at = time.time_ns()
        try:
            key = facade_key(facade_inputs(project, facade, cache if isinstance(cache, dict) else None, seen))
        except RectifyError as err:  # an input vanished or became unreadable since loading
            done(FacadeResult(facade.id, "failed", error=str(err)))
            continue
        stored = None if force else up_to_date(fdir, key, facade.id)
        if stored is not None:
            files = tuple(sorted((read_state(fdir) or {}).get("files", {})))
            done(FacadeResult(facade.id, "skipped", report=stored, files=files))
        else:
            if len(tasks) == 1 and first is not None:
                first()
            tasks.append(make_task(project, facade, out_dir, key, {"hashed_at_ns": hashed_at, "files": seen}))
    return tasks


def _remove_leftovers(out_dir: str, names) -> None:
    """Staging folders of killed runs in OUT/<name>/ (real folders only; we hold the lock)."""
    for name in names:
        folder = os.path.join(out_dir, name)
        if os.path.isdir(folder) and not os.path.islink(folder):
            staging.remove_leftovers(folder)


def _run_locked(project: Project, out_dir: str, opts: BatchOptions, client, progress) -> ProjectRun:
    total = len(project.facades)
    results: dict[str, FacadeResult] = {}

    def done(result: FacadeResult) -> None:
        results[result.id] = result
        if progress:
            progress(result, len(results), total)

    _remove_leftovers(out_dir, project.facade_ids + (MODEL_DIR,))
    jobs = min(opts.jobs or os.cpu_count() or 1, total)
    pool = client is None and jobs > 1
    tasks = longest_first(_plan(project, out_dir, opts.force, done, first=start_forkserver if pool else None))
    if tasks and project.building_table is not None:
        # trimesh, the model exporters' heavy import (0.7-1.5 s, measured: the model step of 4
        # walls of 20 MP facades 6.2 s -> 5.2 s), loads while the facades run
        prefetch_imports("trimesh")
    try:
        if tasks and client is not None:
            _run_dask(tasks, client, done)
        elif tasks:
            n = min(jobs, len(tasks))
            _run_local(tasks, done) if n <= 1 else _run_pool(tasks, n, done)
    finally:  # an interrupt, a lost worker or cluster: nothing half-made stays
        _remove_leftovers(out_dir, [t.facade.id for t in tasks])

    ordered = tuple(results[f.id] for f in project.facades)
    model = build_building_model(project, out_dir, ordered, force=opts.force)
    run = ProjectRun(project=project, out_dir=out_dir, results=ordered, model=model)
    report = project_report(run)
    write_project_report(out_dir, report)
    if project.settings.sheets:  # the facades' sheets are <id>/<id>.pdf, made with their products
        write_cover_pdf(os.path.join(out_dir, COVER_FILE), report, project.settings.paper)
    return ProjectRun(project=project, out_dir=out_dir, results=ordered, model=model, report=report)


# ---------------------------------------------------------------------------- reports
def write_project_report(out_dir: str, report: dict) -> list[str]:
    """Write ``project.report.json`` and ``project.report.html`` atomically; return the paths."""
    base = os.path.join(out_dir, PROJECT_REPORT)
    return [
        write_report_json(base + ".json", report),
        write_text_atomic(base + ".html", render_project_html(report, out_dir)),
    ]


# ---------------------------------------------------------------------------- rectify model
def build_project_model(
    project: Project,
    out_dir,
    *,
    rectified_dir=None,
    formats=(),
    max_texture_px: int = 8192,
    texture_format: str = "jpg",
    stem: str = "model",
    allow_missing: bool = False,
    on_failed=None,
):
    """``rectify model``: the 3D model of the project's [building] written to ``out_dir``;
    returns (model, file names written, the report last).

    Without ``rectified_dir`` the facades are first brought up to date in the project's
    output folder (:func:`run_project`; unchanged facades are skipped), and ``on_failed``
    (optional callable(FacadeResult)) hears of each facade that failed. ``formats``:
    rectify.model formats (default all); ``allow_missing``: grey walls for facades without
    a rectified raster instead of an error.
    """
    if rectified_dir is None:
        for r in run_project(project).results:
            if r.status == "failed" and on_failed:
                on_failed(r)
    facades = load_rectified(project, rectified_dir)
    model = build_model(
        cast(Building, project.building),  # load_rectified refused a project without one
        facades,
        max_texture_px,
        texture_format=texture_format,
        missing="grey" if allow_missing else "error",
    )
    os.makedirs(out_dir, exist_ok=True)
    files = export_model(model, out_dir, stem=stem, formats=tuple(formats) or MODEL_FORMATS)
    files.append(f"{stem}.report.json")
    write_report_json(os.path.join(out_dir, f"{stem}.report.json"), model.report(files))
    return model, files
