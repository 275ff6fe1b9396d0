"""One facade's task: the picklable :class:`FacadeTask` every executor runs, with
:func:`run_facade`, and the :class:`FacadeResult` it returns.

:func:`run_facade` rectifies one photo (:func:`rectify.actions.image.rectify_photo`) or
several, adjusted as one block (:func:`rectify.actions.block.rectify_block`, the default) or
each alone and montaged (:func:`rectify.mosaic.rectify_mosaic`, ``block = false``), with the facade's true orthophoto when it
has a mesh or a cloud, into a hidden staging folder inside ``OUTDIR/<id>/``, and installs
the outputs with the state file last (:func:`rectify.batch.state.install_outputs`). It never
raises: a failure is a result with status "failed" and the error, so one bad facade does not
stop the others.
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass, field

from rectify.actions.block import load_block_photo, rectify_block
from rectify.actions.image import rectify_photo
from rectify.actions.inputs import load_inputs
from rectify.actions.ortho import facade_ortho
from rectify.actions.register import register_photo, write_registration
from rectify.actions.surfaces import develop_image, rectify_stepped
from rectify.batch.entries import FacadeEntry, Project
from rectify.batch.state import install_outputs, remove_state
from rectify.errors import RectifyError, SettingsError
from rectify.formats.geojson import read_planes_geojson
from rectify.mosaic import rectify_mosaic
from rectify.report import with_products
from rectify.settings import Blend, PointsFrame, RasterSettings, SolveSettings
from rectify.targets.run import AutoTargets
from rectify.writers import staging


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


def make_task(project: Project, facade: FacadeEntry, out_dir: str, key: str, hashes: dict | None = None) -> FacadeTask:
    cams = {}
    for p in facade.photos:
        cam = project.camera(p.camera)
        if cam is not None:
            cams[p.camera] = cam.spec
    return FacadeTask(
        facade=facade,
        cameras=cams,
        raster=project.raster_settings(facade),
        solve=project.solve_settings(facade),
        points_frame=project.settings.points_frame,
        out_dir=os.path.join(out_dir, facade.id),
        key=key,
        hashes=dict(hashes or {}),
    )


# ---------------------------------------------------------------------------- one facade
def _rectify(task: FacadeTask, stage: str) -> dict:
    """Write the facade's products (the DXF too, as its raster settings say) into ``stage``;
    return its report."""
    f = task.facade
    if f.plan is not None:  # a re-survey: the photo registered to its earlier plan
        p = f.photos[0]
        camera = task.cameras.get(p.camera) if p.camera else None
        result = register_photo(p.image, f.plan, camera=camera, points=p.points, stem=f.id)
        return dict(result.report, raster=dict(result.report["raster"], files=write_registration(result, stage)))
    block = len(f.photos) > 1 and f.block
    inputs = [
        load_block_photo(
            p.points,
            task.cameras.get(p.camera) if p.camera else None,
            p.image,
            points_frame=p.points_frame or task.points_frame,
            plane_ids=p.plane,
        )
        if block and not p.coords
        else load_inputs(
            p.points,
            task.cameras.get(p.camera) if p.camera else None,
            image_path=p.image,
            points_frame=p.points_frame or task.points_frame,
            auto_targets=AutoTargets(p.coords, p.targets, p.seed, target_size_m=p.target_size) if p.coords else None,
            plane_ids=p.plane,
            fit_plane=f.surface is None,
        )
        for p in f.photos
    ]
    if f.surface is not None:  # one photo (the project file's check)
        report = develop_image(inputs[0], stage, task.raster, task.solve, f.surface, stem=f.id)
    elif f.planes is not None:
        parts = read_planes_geojson(f.planes)
        report = rectify_stepped(inputs[0], stage, task.raster, task.solve, parts, parts_source=f.planes, stem=f.id)
    elif len(inputs) == 1:
        report = rectify_photo(inputs[0], stage, task.raster, task.solve, stem=f.id)
    elif block:
        report = rectify_block(inputs, stage, task.raster, task.solve, stem=f.id, blend=f.blend or Blend.FEATHER)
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
        points_frame=PointsFrame(p.points_frame or task.points_frame),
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
            files = install_outputs(stage, fdir, fid, task.key, task.hashes)
        finally:
            staging.drop_stage(stage)
        return FacadeResult(fid, "ok", report=report, files=tuple(files), seconds=time.perf_counter() - t0)
    except RectifyError as err:
        message = str(err)
    except Exception as err:  # a bug or a resource problem: report it, go on with the others
        message = f"unexpected {type(err).__name__}: {err}"
    if not os.path.islink(fdir):
        with contextlib.suppress(OSError):
            remove_state(fdir)
    return FacadeResult(fid, "failed", error=message, seconds=time.perf_counter() - t0)
