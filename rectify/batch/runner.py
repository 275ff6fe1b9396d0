"""Run a survey project: rectify every facade, skip what is up to date, report the project.

:func:`run_project` takes a loaded :class:`~rectify.batch.project.Project` and, for each facade,

1. computes its **key**: a SHA-256 over the content of its inputs (photos, points files,
   calibration files; preset names), every setting that affects its outputs (the
   effective raster and solve settings, extent, points frame) and the rectify version;
2. **skips** it when ``OUTDIR/<id>/.rectify-state.json`` holds that key and every output
   it lists still exists with the recorded size (``force`` redoes it);
3. otherwise **runs** :func:`run_facade` -- one photo: :func:`rectify.actions.image.rectify_photo`,
   several: :func:`rectify.mosaic.rectify_mosaic`; then the DXF drawing
   (:func:`rectify.writers.dxf.write_facade_dxf`) -- in-process (``jobs=1``), in a
   process pool (``jobs=N``) or on a Dask cluster (``scheduler="tcp://host:8786"``).
   Every executor runs the same function on the same picklable :class:`FacadeTask`, so
   the outputs do not depend on the executor.

A facade task never raises: it returns a :class:`FacadeResult` with status "ok" or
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

Then the optional 3D model step (:func:`build_building_model`) and the project report,
``OUTDIR/project.report.json`` and ``OUTDIR/project.report.html``: one row per facade
(see :func:`facade_row`).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import os
import stat
import time
from dataclasses import asdict, dataclass, field

from rectify import __version__
from rectify.actions.image import prefetch_imports, rectify_photo
from rectify.actions.inputs import load_inputs
from rectify.actions.ortho import facade_ortho
from rectify.atomic import write_text_atomic
from rectify.batch.pool import dask_client, quiet_logging, run_dask, run_pool, start_forkserver
from rectify.batch.project import FacadeEntry, Project
from rectify.batch.schedule import longest_first
from rectify.errors import InputFileError, OutputError, RectifyError, SettingsError
from rectify.model import DEFAULT_FORMATS as MODEL_FORMATS
from rectify.model import export_model
from rectify.model.assemble import FacadeRaster, build_model
from rectify.mosaic import rectify_mosaic
from rectify.report import FACADE_STATUSES, project_report, with_products
from rectify.settings import BatchOptions, Blend, RasterSettings, SolveSettings
from rectify.spatial.facade_plane import FacadePlane
from rectify.targets.run import AutoTargets
from rectify.writers import staging
from rectify.writers.project_html import render_project_html
from rectify.writers.report_json import write_report_json
from rectify.writers.sheet.cover import write_cover_pdf

STATE_FILE = ".rectify-state.json"
STAGING_PREFIX = staging.STAGING_PREFIX
PROJECT_REPORT = "project.report"
MODEL_DIR = "model"
MODEL_STEM = "model"  # OUTDIR/model/model.glb ..., as `rectify model` names them
STATUSES = FACADE_STATUSES
RACY_NS = 3_000_000_000  # 3 s: coarser than any common file system's timestamps (FAT: 2 s)
DASK_CONNECT_TIMEOUT = "20s"  # waiting for a scheduler that is starting up, not for a typo
COVER_FILE = "project.sheets.pdf"  # the cover of the facades' drawing sheets
DASK_MISSING = "Dask is not installed: pip install 'rectify[cluster]'"  # the optional extra


# ---------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class FacadeTask:
    """Everything a worker needs to rectify one facade, as picklable plain data.

    cameras : camera id -> spec ("preset:NAME" or an absolute file path) of the cameras
    this facade's photos use; raster, solve : its settings; out_dir : the facade's output
    folder; key : its input/settings hash.
    """

    facade: FacadeEntry
    cameras: dict
    raster: RasterSettings
    solve: SolveSettings
    points_frame: str
    out_dir: str
    key: str
    hashes: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FacadeResult:
    """What a facade task returns. status : "ok" | "skipped" | "failed"; report : the
    facade report dict (None when failed); files : output file names in its folder;
    seconds : wall time of the task (0 when skipped)."""

    id: str
    status: str
    error: str | None = None
    report: dict | None = None
    files: tuple[str, ...] = ()
    seconds: float = 0.0


def _sha256_file(path: str, cache: dict | None = None, seen: dict | None = None) -> str:
    """SHA-256 hex of a file's content.

    cache : {"hashed_at_ns": int, "files": {path: [size, mtime_ns, sha256]}} from the
        facade's previous state file. A file whose size and modification time are those
        recorded is not read again (a large survey would otherwise read every photo on
        every run just to find it unchanged) -- unless it was modified less than
        :data:`RACY_NS` before it was hashed: it may have changed again within the file
        system's timestamp resolution without a new mtime ("racily clean", as git says).
    seen : filled with {path: [size, mtime_ns, sha256]} for this run's state file
    """
    try:
        st = os.stat(path)
        files = (cache or {}).get("files") or {}
        old = files.get(path) if isinstance(files, dict) else None
        hashed_at = (cache or {}).get("hashed_at_ns")
        if (
            isinstance(old, list)
            and len(old) == 3
            and old[:2] == [st.st_size, st.st_mtime_ns]
            and isinstance(hashed_at, int)
            and st.st_mtime_ns < hashed_at - RACY_NS
        ):
            digest = str(old[2])
        else:
            with open(path, "rb") as fh:
                digest = hashlib.file_digest(fh, "sha256").hexdigest()
    except OSError as err:
        raise InputFileError(f"{path}: cannot read ({err.strerror or err})") from None
    if seen is not None:
        seen[path] = [st.st_size, st.st_mtime_ns, digest]
    return digest


def facade_inputs(project: Project, facade: FacadeEntry, cache: dict | None = None, seen: dict | None = None) -> dict:
    """The plain data the facade key is computed from: content hashes of its files (see
    :func:`_sha256_file` for ``cache`` and ``seen``), its effective settings, the version."""
    s = project.settings
    raster = project.raster_settings(facade)
    digest = lambda path: _sha256_file(path, cache, seen)  # noqa: E731
    photos = []
    for p in facade.photos:
        cam = project.camera(p.camera)
        photos.append(
            {
                "image": digest(p.image),
                "points": digest(p.points) if p.points else None,
                # The photo's path is in its report, so a moved photo changes the outputs.
                "image_path": p.image,
                "points_path": p.points,
                "camera": None if cam is None else (f"preset:{cam.preset}" if cam.preset else digest(cam.file)),
                "points_frame": p.points_frame or s.points_frame,
                **(
                    {"coords": digest(p.coords), "targets": p.targets, "seed": digest(p.seed) if p.seed else None}
                    if p.coords
                    else {}
                ),
            }
        )
    three_d = {k: digest(v) for k, v in (("mesh", facade.mesh), ("cloud", facade.cloud)) if v}
    return {
        "rectify_version": __version__,
        "facade": facade.id,
        "raster": asdict(raster),
        "solve": asdict(project.settings.solve_settings()),
        "blend": facade.blend,
        "photos": photos,
        **three_d,
    }


def facade_key(inputs: dict) -> str:
    """SHA-256 hex of :func:`facade_inputs` (canonical JSON)."""
    text = json.dumps(inputs, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def make_task(project: Project, facade: FacadeEntry, out_dir: str, key: str, hashes: dict | None = None) -> FacadeTask:
    cams = {p.camera: project.camera(p.camera).spec for p in facade.photos if p.camera is not None}
    return FacadeTask(
        facade=facade,
        cameras=cams,
        raster=project.raster_settings(facade),
        solve=project.settings.solve_settings(),
        points_frame=project.settings.points_frame,
        out_dir=os.path.join(out_dir, facade.id),
        key=key,
        hashes=dict(hashes or {}),
    )


# ---------------------------------------------------------------------------- state
def read_state(facade_dir: str) -> dict | None:
    """The facade's state file as a dict, or None when absent or unreadable."""
    try:
        with open(os.path.join(facade_dir, STATE_FILE), encoding="utf-8") as fh:
            state = json.load(fh)
    except (OSError, ValueError):
        return None
    return state if isinstance(state, dict) else None


def _state_matches(folder: str, key: str, stem: str) -> dict | None:
    """The state of ``folder`` when it holds ``key`` and every output it lists is one of
    ``stem``'s (a state file is data read back from disk: see staging.own_output) and still
    exists as a regular file with its recorded size; else None."""
    if os.path.islink(folder):
        return None
    state = read_state(folder)
    if not state or state.get("key") != key or not isinstance(state.get("files"), dict):
        return None
    for name, size in state["files"].items():
        try:
            st = os.lstat(os.path.join(folder, name))
            if not staging.own_output(name, stem) or not stat.S_ISREG(st.st_mode) or st.st_size != size:
                return None
        except (OSError, ValueError):
            return None
    return state


def up_to_date(facade_dir: str, key: str, stem: str) -> dict | None:
    """The stored facade report when the facade's outputs were made from ``key`` and are all
    still there (see :func:`_state_matches`); None when it must be (re)done."""
    if _state_matches(facade_dir, key, stem) is None:
        return None
    try:
        with open(os.path.join(facade_dir, f"{stem}.report.json"), encoding="utf-8") as fh:
            report = json.load(fh)
    except (OSError, ValueError):
        return None
    return report if isinstance(report, dict) else None


def _remove_state(facade_dir: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.remove(os.path.join(facade_dir, STATE_FILE))


def _install(stage: str, facade_dir: str, stem: str, key: str, hashes: dict | None = None) -> list[str]:
    """Move every file of ``stage`` into ``facade_dir``, drop outputs of the previous run
    that this run did not make (only regular files named after ``stem``: see
    :func:`rectify.writers.staging.install`), and write the state file last. Returns the names."""
    old = read_state(facade_dir) or {}
    old_files = old.get("files") if isinstance(old.get("files"), dict) else {}
    _remove_state(facade_dir)  # from here until the end, the folder is not "up to date"
    names = staging.install(stage, facade_dir, stem, old_files)
    state = {
        "key": key,
        "rectify_version": __version__,
        "written": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "files": {n: os.path.getsize(os.path.join(facade_dir, n)) for n in names},
    }
    if hashes:
        state["hashes"] = hashes
    write_text_atomic(os.path.join(facade_dir, STATE_FILE), json.dumps(state, indent=2) + "\n")
    return names


# ---------------------------------------------------------------------------- one facade
def _rectify(task: FacadeTask, stage: str) -> dict:
    """Write the facade's products (the DXF too, as its raster settings say) into ``stage``;
    return its report."""
    f = task.facade
    inputs = [
        load_inputs(
            p.points,
            task.cameras.get(p.camera) if p.camera else None,
            image_path=p.image,
            points_frame=p.points_frame or task.points_frame,
            auto_targets=AutoTargets(p.coords, p.targets, p.seed) if p.coords else None,
        )
        for p in f.photos
    ]
    if len(inputs) == 1:
        report = rectify_photo(inputs[0], stage, task.raster, task.solve, stem=f.id)
    else:
        report = rectify_mosaic(inputs, stage, task.raster, task.solve, stem=f.id, blend=f.blend or Blend.FEATHER)
    if f.mesh or f.cloud:
        report = _orthophoto(task, inputs[0], report, stage)
    return report


def _orthophoto(task: FacadeTask, first, report: dict, stage: str) -> dict:
    """The facade's true orthophoto (``mesh`` or ``cloud``) in its photo-plane's frame and grid."""
    f, p = task.facade, task.facade.photos[0]
    if first.points is None or first.points.plane is None:
        raise SettingsError(
            f"facade {f.id}: a mesh or cloud needs the photo's points in E, N, H (the facade "
            "plane in the survey system); its points file gives X, Y only"
        )
    r = report["raster"]
    names = facade_ortho(
        stage,
        f.id,
        frame=first.points.plane,
        mesh=f.mesh,
        cloud=f.cloud,
        photo=p.image,
        camera=task.cameras.get(p.camera) if p.camera else None,
        points=p.points,
        points_frame=p.points_frame or task.points_frame,
        gsd_m=r["gsd_m"],
        extent=tuple(r["extent"]),
    )
    return with_products(report, names)


def run_facade(task: FacadeTask) -> FacadeResult:
    """Rectify one facade into ``task.out_dir``; never raises (see the module docstring).

    This is the unit of work of every executor: a top-level function of plain data, so a
    process pool or a Dask worker (which must be able to import rectify, and read the
    input paths and write the output folder) runs it unchanged.
    """
    t0 = time.perf_counter()
    fid = task.facade.id
    fdir = task.out_dir
    try:
        # A real folder inside OUT, never a symbolic link to elsewhere (see rectify.writers.staging).
        fdir = staging.real_subfolder(os.path.dirname(task.out_dir), os.path.basename(task.out_dir))
        staging.remove_leftovers(fdir)  # left by a killed run of this facade: one task per facade
        stage = staging.new_stage(fdir)
        try:
            report = _rectify(task, stage)
            listed = set((report.get("raster") or {}).get("files") or ())
            missing = sorted(n for n in listed if not os.path.isfile(os.path.join(stage, n)))
            if missing:
                raise RuntimeError(f"the report lists outputs that were not written: {', '.join(missing)}")
            files = _install(stage, fdir, fid, task.key, task.hashes)
        finally:
            staging.drop_stage(stage)
        return FacadeResult(fid, "ok", report=report, files=tuple(files), seconds=time.perf_counter() - t0)
    except RectifyError as err:
        message = str(err)
    except Exception as err:  # a bug or a resource problem: report it, go on with the others
        message = f"unexpected {type(err).__name__}: {err}"
    if not os.path.islink(fdir):
        with contextlib.suppress(OSError):
            _remove_state(fdir)
    return FacadeResult(fid, "failed", error=message, seconds=time.perf_counter() - t0)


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
    model : the 3D model step's outcome (see :func:`build_building_model`); report : the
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
        "fail"; else 0."""
        if self.failed or self.model.get("status") == "failed":
            return 2
        if strict and any((r.report or {}).get("verdict") == "fail" for r in self.results):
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
            if own:
                with contextlib.suppress(Exception):
                    client.close()


def _plan(project: Project, out_dir: str, force: bool, done, first=None) -> list[FacadeTask]:
    """The tasks of the facades that must be (re)done; the others are reported to ``done``.
    ``first``: called once, when a second facade to do is found (a pool will be used: its
    fork server starts while the others are hashed)."""
    tasks = []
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


# ---------------------------------------------------------------------------- 3D model
def build_building_model(project: Project, out_dir: str, results, *, force: bool = False) -> dict:
    """The 3D model step, after the facades: assemble the ``[building]`` model from the
    facade GeoTIFFs and write every format of :func:`rectify.model.export_model` (GLB,
    COLLADA, OBJ, 3D DXF, preview) and ``model.report.json`` into ``OUTDIR/model/``.
    All of it is in this one function.

    The model is built from the facades that succeeded (rectified now or up to date); the
    walls of those that failed are grey, and the result's note names them. With none of
    them, no model is built. Returns {"status": "none" | "ok" | "skipped" | "failed",
    "note" | "error", "files", "missing"}: "none" without a [building] table; "skipped"
    when nothing changed since the model was built (a state file as for facades).
    """
    if project.building_table is None:
        return {"status": "none"}
    model_dir = os.path.join(out_dir, MODEL_DIR)
    rasters, keys = {}, {}
    for r in results:
        tif = os.path.join(out_dir, r.id, f"{r.id}.tif")
        if r.status in ("ok", "skipped") and os.path.isfile(tif):
            rasters[r.id] = (tif, (r.report or {}).get("plane"))
            keys[r.id] = (read_state(os.path.dirname(tif)) or {}).get("key")
    wanted = getattr(project.building, "facade_ids", None) or [r.id for r in results]
    missing = [fid for fid in wanted if fid not in rasters]
    if missing and len(missing) == len(wanted):
        return {
            "status": "failed",
            "missing": missing,
            "error": f"not built: none of its facades ({', '.join(missing)}) was rectified",
        }
    note = {"note": f"facades {', '.join(missing)} missing (failed): their walls are grey"} if missing else {}
    key = facade_key({"rectify_version": __version__, "building": project.building_table, "facades": keys})
    state = None if force else _state_matches(model_dir, key, MODEL_STEM)
    if state is not None:
        return {
            "status": "skipped",
            "note": "up to date",
            "files": [f"{MODEL_DIR}/{n}" for n in sorted(state["files"])],
        }
    try:
        facades = {
            fid: FacadeRaster(tif, plane=None if plane is None else FacadePlane.from_dict(plane, tif))
            for fid, (tif, plane) in rasters.items()
        }
        model = build_model(project.building, facades, missing="grey")
        model_dir = staging.real_subfolder(out_dir, MODEL_DIR)
        staging.remove_leftovers(model_dir)
        stage = staging.new_stage(model_dir)
        try:
            names = export_model(model, stage, stem=MODEL_STEM) + [f"{MODEL_STEM}.report.json"]
            write_report_json(os.path.join(stage, f"{MODEL_STEM}.report.json"), model.report(names))
            files = _install(stage, model_dir, MODEL_STEM, key)
        finally:
            staging.drop_stage(stage)
    except RectifyError as err:
        _remove_model_state(model_dir)
        return {"status": "failed", "error": str(err)}
    except Exception as err:
        _remove_model_state(model_dir)
        return {"status": "failed", "error": f"unexpected {type(err).__name__}: {err}"}
    return {
        "status": "ok",
        "files": [f"{MODEL_DIR}/{n}" for n in files],
        "missing": missing,
        **note,
        "warnings": list(getattr(model, "warnings", ())),
    }


def _remove_model_state(model_dir: str) -> None:
    if os.path.isdir(model_dir) and not os.path.islink(model_dir):
        _remove_state(model_dir)


# ---------------------------------------------------------------------------- reports
def write_project_report(out_dir: str, report: dict) -> list[str]:
    """Write ``project.report.json`` and ``project.report.html`` atomically; return the paths."""
    base = os.path.join(out_dir, PROJECT_REPORT)
    return [
        write_report_json(base + ".json", report),
        write_text_atomic(base + ".html", render_project_html(report, out_dir)),
    ]


# ---------------------------------------------------------------------------- rectify model
def load_rectified(project, rectified_dir=None) -> dict:
    """facade id -> FacadeRaster for every facade the [building] uses that was rectified.

    Looks for DIR/<id>/<id>.tif (the layout of `rectify batch`) and takes the facade's
    plane from DIR/<id>/<id>.report.json when its points were surveyed in 3D. A facade
    without a GeoTIFF is left out (build_model then refuses, or greys it with
    --allow-missing).
    """
    building = project.building
    if building is None:
        raise SettingsError(
            f'{project.path}: no [building] table; add one to build a 3D model (see the README, "3D model")'
        )
    root = os.path.abspath(rectified_dir) if rectified_dir else project.settings.output
    if not os.path.isdir(root):
        raise InputFileError(
            f"{root}: no rectified facades found (folder missing); run "
            f"`rectify batch {project.path}` first or give --rectified DIR"
        )
    out = {}
    for fid in building.facade_ids:
        tif = os.path.join(root, fid, f"{fid}.tif")
        if not os.path.isfile(tif):
            continue
        plane = None
        report = os.path.join(root, fid, f"{fid}.report.json")
        if os.path.isfile(report):
            try:
                with open(report, encoding="utf-8") as fh:
                    data = json.load(fh)
            except (OSError, ValueError) as err:
                raise InputFileError(f"{report}: cannot read the facade report ({err})") from None
            if isinstance(data, dict) and data.get("plane"):
                plane = FacadePlane.from_dict(data["plane"], report)
        out[fid] = FacadeRaster(tif, plane=plane)
    missing = [f for f in building.facade_ids if f not in out]
    if missing and not out:
        raise InputFileError(
            f"{root}: none of the facades {', '.join(missing)} has a rectified GeoTIFF "
            f"(<id>/<id>.tif); run `rectify batch {project.path}` first"
        )
    return out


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
        project.building,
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
