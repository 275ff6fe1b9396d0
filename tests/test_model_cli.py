"""rectify/cli/model.py: `rectify model PROJECT.toml -o OUTDIR` on a batch output folder."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from helpers import invoke
from test_model_support import HEIGHT, IDS, make_raster

from rectify.cli.model import command
from rectify.errors import InputFileError, SettingsError
from rectify.writers.geotiff import write_geotiff


def write_project(root, building: str | None = None, facades=IDS) -> str:
    """A project file whose [[facade]] entries point at placeholder photos (never decoded here)."""
    (root / "photo.jpg").write_bytes(b"not decoded by rectify model")
    (root / "points.csv").write_text("id,x_px,y_px,X,Y\n")
    text = '[project]\nname = "box"\ngsd = 0.02\n\n'
    for fid in facades:
        text += f'[[facade]]\nid = "{fid}"\n[[facade.photo]]\nimage = "photo.jpg"\npoints = "points.csv"\n\n'
    if building is None:
        building = f"[building]\nfootprint = [[0, 0], [12, 0], [12, 8], [0, 8]]\nheight = {HEIGHT}\n" + "".join(
            f'[[building.wall]]\nfacade = "{f}"\nedge = [{k}, {(k + 1) % 4}]\n' for k, f in enumerate(IDS)
        )
    path = root / "project.toml"
    path.write_text(text + building)
    return str(path)


def write_batch_output(folder, ids=IDS, planes=None):
    """What `rectify batch` leaves: <folder>/<id>/<id>.tif and <id>.report.json."""
    for seed, fid in enumerate(ids):
        image, valid, grid, _ = make_raster(fid, seed)
        os.makedirs(folder / fid, exist_ok=True)
        write_geotiff(folder / fid / f"{fid}.tif", grid, image, valid)
        plane = None if planes is None else planes[fid].to_dict()
        (folder / fid / f"{fid}.report.json").write_text(json.dumps({"plane": plane}))


def run(*args):
    return invoke(command, *args)


def test_writes_every_format(tmp_path):
    project = write_project(tmp_path)
    write_batch_output(tmp_path / "rectified")  # the project's default output folder
    out = tmp_path / "model"
    r = run(project, "-o", out)
    assert r.exit_code == 0, r.output + repr(r.exception)
    names = set(os.listdir(out))
    expected = {
        "model.glb",
        "model.dae",
        "model.obj",
        "model.mtl",
        "model.dxf",
        "model.preview.png",
        "model.report.json",
    } | {f"model_{i}.jpg" for i in IDS}
    assert names == expected
    report = json.loads((out / "model.report.json").read_text())
    assert sorted(report["files"]) == sorted(expected)
    east = next(w for w in report["walls"] if w["name"] == "east")
    assert east["textured_share"] == pytest.approx(5 / 8)
    assert "wall east" in r.output and "62 % textured" in r.output and "largest gap 0.0 mm" in r.output


def test_options_formats_texture_and_reduction(tmp_path):
    project = write_project(tmp_path)
    write_batch_output(tmp_path / "batch")
    out = tmp_path / "m"
    r = run(
        project,
        "-o",
        out,
        "--rectified",
        tmp_path / "batch",
        "--format",
        "glb",
        "--format",
        "obj",
        "--max-texture",
        300,
        "--texture-format",
        "png",
        "--stem",
        "house",
    )
    assert r.exit_code == 0, r.output + repr(r.exception)
    assert set(os.listdir(out)) == {"house.glb", "house.obj", "house.mtl", "house.report.json"} | {
        f"house_{i}.png" for i in IDS
    }
    assert "reduced x0.500" in r.output


def test_errors(tmp_path):
    project = write_project(tmp_path, building="")
    r = run(project, "-o", tmp_path / "o")
    assert isinstance(r.exception, SettingsError) and "no [building] table" in str(r.exception)

    project = write_project(tmp_path)
    r = run(project, "-o", tmp_path / "o")
    assert isinstance(r.exception, InputFileError) and "rectify batch" in str(r.exception)

    write_batch_output(tmp_path / "rectified", ids=("south", "east", "west"))
    r = run(project, "-o", tmp_path / "o")
    assert isinstance(r.exception, SettingsError) and "facade 'north'" in str(r.exception)
    r = run(project, "-o", tmp_path / "o", "--allow-missing")
    assert r.exit_code == 0, repr(r.exception)
    assert "warning: facade 'north' has no rectified raster" in r.output

    bad = write_project(tmp_path, building="[building]\nfootprint = [[0, 0], [0, 8], [12, 8], [12, 0]]\nheight = 6\n")
    r = run(bad, "-o", tmp_path / "o")
    assert isinstance(r.exception, SettingsError) and "clockwise" in str(r.exception)
    assert "project.toml" in str(r.exception)


def test_surveyed_planes_from_the_facade_reports(tmp_path):
    from test_model_assemble import CORNERS, H0, surveyed_setup

    planes, rasters, _ = surveyed_setup()
    building = f"[building]\nheight = {HEIGHT}\nbase = {H0}\n" + "".join(
        f'[[building.wall]]\nfacade = "{f}"\nedge = [{k}, {(k + 1) % 4}]\nplacement = "surveyed"\n'
        for k, f in enumerate(IDS)
    )
    project = write_project(tmp_path, building=building)
    folder = tmp_path / "rectified"
    for fid in IDS:
        image, valid = rasters[fid]._array
        os.makedirs(folder / fid)
        write_geotiff(folder / fid / f"{fid}.tif", rasters[fid].grid, image, valid)
        (folder / fid / f"{fid}.report.json").write_text(json.dumps({"plane": planes[fid].to_dict()}))
    out = tmp_path / "o"
    r = run(project, "-o", out, "--format", "dxf")
    assert r.exit_code == 0, r.output + repr(r.exception)
    report = json.loads((out / "model.report.json").read_text())
    assert report["footprint_fitted"]
    np.testing.assert_allclose(report["footprint"], CORNERS, atol=1e-6)
    assert "footprint fitted from the surveyed planes" in r.output


def test_registered_in_the_cli_group():
    from rectify.cli import cli

    if "model" not in cli.commands:
        pytest.skip("`rectify model` is not registered in rectify/cli/__init__.py yet (the lead registers it)")
    assert cli.commands["model"] is command
