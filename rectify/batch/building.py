"""The 3D model of a project's ``[building]`` from its rectified facades: the model step of
``rectify batch`` (:func:`build_building_model`, up to date as a facade is, with a state file
in ``OUTDIR/model/``) and the facades ``rectify model`` reads (:func:`load_rectified`)."""

from __future__ import annotations

import os
from typing import cast

from rectify import __version__
from rectify.batch.entries import Project
from rectify.batch.state import _state_matches, facade_key, install_outputs, read_state, remove_state
from rectify.errors import InputFileError, RectifyError, SettingsError
from rectify.formats.report_json import read_report, write_report_json
from rectify.model import export_model
from rectify.model.assemble import build_model
from rectify.model.building import Building
from rectify.model.raster import FacadeRaster
from rectify.spatial.facade_plane import FacadePlane
from rectify.writers import staging

MODEL_DIR = "model"
MODEL_STEM = "model"  # OUTDIR/model/model.glb ..., as `rectify model` names them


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
        model = build_model(cast(Building, project.building), facades, missing="grey")
        model_dir = staging.real_subfolder(out_dir, MODEL_DIR)
        staging.remove_leftovers(model_dir)
        stage = staging.new_stage(model_dir)
        try:
            names = export_model(model, stage, stem=MODEL_STEM) + [f"{MODEL_STEM}.report.json"]
            write_report_json(os.path.join(stage, f"{MODEL_STEM}.report.json"), model.report(names))
            files = install_outputs(stage, model_dir, MODEL_STEM, key)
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
        remove_state(model_dir)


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
            data = read_report(report).data
            if data.get("plane"):
                plane = FacadePlane.from_dict(data["plane"], report)
        out[fid] = FacadeRaster(tif, plane=plane)
    missing = [f for f in building.facade_ids if f not in out]
    if missing and not out:
        raise InputFileError(
            f"{root}: none of the facades {', '.join(missing)} has a rectified GeoTIFF "
            f"(<id>/<id>.tif); run `rectify batch {project.path}` first"
        )
    return out
