"""`rectify.batch.runner` on a synthetic survey rendered with known cameras: outputs, accuracy
against the truth and OpenCV, skipping, --force, a broken facade, and the same outputs
in-process, in a process pool and on a Dask cluster."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil

import cv2
import numpy as np
import pytest
import rasterio

import rectify.batch.facade as batch_facade
import rectify.batch.runner as batch
import rectify.batch.state as batch_state
from rectify.batch.project import load_project
from rectify.batch.runner import run_project
from rectify.batch.state import STATE_FILE
from rectify.formats.camera_files import write_camera
from rectify.synthetic import facade_texture, find_targets, make_points, oblique_scene, write_points_csv
from rectify.synthetic.relief import facade_to_world, relief_scene, relief_shot, world_plane
from rectify.writers.staging import LOCK_FILE

SIZE = (600, 450)
GSD = 0.01  # design GSD of 1:100
HAS_MOSAIC = True
try:
    import rectify.mosaic  # noqa: F401
except ModuleNotFoundError:
    HAS_MOSAIC = False


def _targets(width_m, height_m, nx, ny):
    xs, ys = np.linspace(0.5, width_m - 0.5, nx), np.linspace(0.5, height_m - 0.5, ny)
    return {f"T{i}{j}": (float(x), float(y)) for i, x in enumerate(xs) for j, y in enumerate(ys)}


def _shoot(root, name, texture, shot):
    """Render, find the targets in the photo, write photo + points; return the rows."""
    photo = shot.render(texture, supersample=1)
    cv2.imwrite(str(root / "photos" / f"{name}.png"), photo)
    ids = list(texture.targets)
    XY = texture.target_xy(ids)
    uv, _ = shot.project(XY)
    measured = find_targets(photo, uv, 0.6 * texture.target_radius_m / np.median(shot.gsd(XY)))
    roles = ["control" if (int(i[1]) + int(i[2])) % 2 == 0 else "check" for i in ids]
    rows = make_points(shot, dict(zip(ids, XY)), roles, uv=measured)
    write_points_csv(root / "points" / f"{name}.csv", rows)
    return rows


PROJECT = """\
[project]
name = "Synthetic survey"
scale = "1:100"
tolerance = "2.5gsd"

[[camera]]
id = "a"
file = "cam_a.json"

[[facade]]
id = "north"
extent = [0, 0, 6, 4]
[[facade.photo]]
image = "photos/north.png"
points = "points/north.csv"
camera = "a"

[[facade]]
id = "east"
[[facade.photo]]
image = "photos/east.png"
points = "points/east.csv"

[[facade]]
id = "wall"
extent = [0, 0, 8, 4]
[[facade.photo]]
image = "photos/wall_left.png"
points = "points/wall_left.csv"
camera = "a"
[[facade.photo]]
image = "photos/wall_right.png"
points = "points/wall_right.csv"
camera = "a"
"""


def build_survey(root):
    """A three-facade survey: "north" through a distorted camera, "east" without camera
    (a distortion-free lens), "wall" a two-photo mosaic. Returns {facade: (texture, shots, rows)}."""
    (root / "photos").mkdir(parents=True)
    (root / "points").mkdir()
    truth = {}
    tex, shot = oblique_scene(
        yaw_deg=25,
        pitch_deg=5,
        width_m=6,
        height_m=4,
        image_size=SIZE,
        distortion="moderate",
        seed=1,
        targets=_targets(6, 4, 4, 3),
        px_per_m=60,
    )
    write_camera(shot.camera, root / "cam_a.json", "json")
    truth["north"] = (tex, [shot], _shoot(root, "north", tex, shot))
    tex, shot = oblique_scene(
        yaw_deg=-20,
        pitch_deg=3,
        width_m=6,
        height_m=4,
        image_size=SIZE,
        distortion="none",
        seed=2,
        targets=_targets(6, 4, 4, 3),
        px_per_m=60,
    )
    truth["east"] = (tex, [shot], _shoot(root, "east", tex, shot))
    tex = facade_texture(8, 4, 60, seed=3, targets=_targets(8, 4, 5, 3))
    rows, shots = [], []
    for name, yaw in (("wall_left", 22), ("wall_right", -22)):
        _, shot = oblique_scene(
            yaw_deg=yaw, pitch_deg=4, width_m=8, height_m=4, image_size=SIZE, distortion="moderate", texture=tex
        )
        shots.append(shot)
        rows.append(_shoot(root, name, tex, shot))
    truth["wall"] = (tex, shots, rows)
    (root / "project.toml").write_text(PROJECT)
    return truth


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    root = tmp_path_factory.mktemp("survey")
    truth = build_survey(root)
    return root, load_project(root / "project.toml"), truth


@pytest.fixture(scope="module")
def first(survey, tmp_path_factory):
    root, project, _ = survey
    out = tmp_path_factory.mktemp("out1")
    calls = []
    run = run_project(project, out, jobs=1, progress=lambda r, done, total: calls.append((r.id, r.status, done, total)))
    return run, out, calls


def _files(folder):
    """relative path -> mtime_ns of every file below ``folder`` (not the lock file, which
    each run rewrites with its pid: rectify.writers.staging.OutputLock)."""
    out = {}
    for dp, _, fs in os.walk(folder):
        for f in fs:
            if f == LOCK_FILE:
                continue
            p = os.path.join(dp, f)
            out[os.path.relpath(p, folder)] = os.stat(p).st_mtime_ns
    return out


def _status(run):
    return {r.id: r.status for r in run.results}


# ---------------------------------------------------------------------------- first run
def test_layout_and_project_report(first):
    run, out, calls = first
    expect = {"north": "ok", "east": "ok", "wall": "ok" if HAS_MOSAIC else "failed"}
    assert _status(run) == expect, [r.error for r in run.results]
    assert sorted(c[0] for c in calls) == ["east", "north", "wall"] and [c[2] for c in calls] == [1, 2, 3]
    assert all(c[3] == 3 for c in calls)
    for fid in ("north", "east") + (("wall",) if HAS_MOSAIC else ()):
        names = set(os.listdir(out / fid))
        assert {f"{fid}.tif", f"{fid}.dxf", f"{fid}.report.json", f"{fid}.report.html", STATE_FILE} <= names, names
        assert {f"{fid}.jpg", f"{fid}.jgw"} <= names or {f"{fid}.png", f"{fid}.pgw"} <= names
        assert not [n for n in names if n.startswith(".") and n != STATE_FILE], names  # no staging left
        state = json.loads((out / fid / STATE_FILE).read_text())
        assert set(state["files"]) == names - {STATE_FILE}
    if not HAS_MOSAIC:
        wall = run.results[2]
        assert "mosaics need rectify.mosaic" in wall.error
        assert not (out / "wall" / STATE_FILE).exists()
    rep = json.loads((out / "project.report.json").read_text())
    assert rep == json.loads(json.dumps(run.report))
    assert [row["id"] for row in rep["facades"]] == ["north", "east", "wall"]
    assert rep["summary"]["facades"] == 3 and rep["summary"]["failed"] == (0 if HAS_MOSAIC else 1)
    for row in rep["facades"]:
        if row["status"] != "ok":
            continue
        facade = json.loads((out / row["report_json"]).read_text())
        assert row["rmse_control_m"] == facade["rmse_control_m"] and row["rmse_check_m"] == facade["rmse_check_m"]
        assert row["n_control"] == facade["n_control"] and row["n_check"] == facade["n_check"]
        assert row["tolerance_m"] == pytest.approx(2.5 * GSD) and row["verdict"] == "pass"
        assert row["gsd_m"] == pytest.approx(GSD) and row["design_gsd_m"] == pytest.approx(GSD)
        assert row["share_meeting_design"] == facade["gsd_map"]["share_meeting_design"]
        assert (out / row["report_html"]).is_file() and (out / row["raster"]).is_file()
        assert row["dxf"] == f"{row['id']}/{row['id']}.dxf" and (out / row["dxf"]).is_file()
        assert row["photos"] == (2 if row["id"] == "wall" else 1) and row["mosaic"] == (row["id"] == "wall")
    page = (out / "project.report.html").read_text()
    for fid in ("north", "east", "wall"):
        assert fid in page
    assert 'href="north/north.report.html"' in page


def test_accuracy_against_truth_and_opencv(first, survey):
    run, out, _ = first
    _, project, truth = survey
    for fid in ("north", "east"):
        tex, (shot,), rows = truth[fid]
        rep = json.loads((out / fid / f"{fid}.report.json").read_text())
        # Independent reference: OpenCV undistorts the measured pixels and fits the
        # least-squares homography to the control points; its check RMSE is the report's.
        uv = np.array([[r["x_px"], r["y_px"]] for r in rows])
        XY = np.array([[r["X"], r["Y"]] for r in rows])
        ctl = np.array([r["role"] == "control" for r in rows])
        cam = shot.camera
        if fid == "north":
            K = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]])
            uv = cv2.undistortPoints(
                uv.reshape(-1, 1, 2),
                K,
                np.array([cam.k1, cam.k2, cam.p1, cam.p2, cam.k3]),
                P=K,
                criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12),
            ).reshape(-1, 2)
        H, _ = cv2.findHomography(uv[ctl], XY[ctl], 0)
        res = cv2.perspectiveTransform(uv[~ctl].reshape(-1, 1, 2), H).reshape(-1, 2) - XY[~ctl]
        rmse = float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
        assert rep["rmse_check_m"] == pytest.approx(rmse, rel=0.02, abs=2e-5), fid
        assert rep["rmse_check_m"] < 0.3 * GSD, fid  # targets found to ~0.1 px of a ~14 mm pixel
        assert rep["n_control"] == ctl.sum() and rep["n_check"] == (~ctl).sum()
        # The targets in the rectified GeoTIFF lie where the truth says.
        with rasterio.open(out / fid / f"{fid}.tif") as ds:
            img = ds.read([3, 2, 1]).transpose(1, 2, 0)
            t = ds.transform
        XYt = np.array([[r["X_true"], r["Y_true"]] for r in rows])
        approx = np.c_[(XYt[:, 0] - t.c) / t.a - 0.5, (t.f - XYt[:, 1]) / -t.e - 0.5]
        found = find_targets(img, approx, 0.6 * tex.target_radius_m / t.a, strict=False)
        err = np.hypot(*(found - approx).T)
        assert np.isfinite(err).sum() >= 10 and np.nanmax(err) < 0.35, (fid, err)
    if HAS_MOSAIC:
        rep = json.loads((out / "wall" / "wall.report.json").read_text())
        # adjusted as one block (the default): n_control counts points, "control" their observations
        assert rep["rmse_check_m"] < 0.3 * GSD and len(rep["control"]) >= 14 and rep["verdict"] == "pass"
        assert rep["n_control"] == len({e["id"] for e in rep["control"]}) and rep["tie_points"]["count"] > 20
        assert rep["raster"]["extent"] == pytest.approx([0, 0, 8, 4])


# ---------------------------------------------------------------------------- skip / force
def test_second_run_skips_everything(first, survey):
    run1, out, _ = first
    _, project, _ = survey
    before = _files(out)
    run2 = run_project(project, out, jobs=1)
    ok = {r.id for r in run1.results if r.status == "ok"}
    assert {r.id for r in run2.results if r.status == "skipped"} == ok
    after = _files(out)
    facade_files = {k: v for k, v in before.items() if not k.startswith("project.report")}
    assert {k: after[k] for k in facade_files} == facade_files  # not one output was touched
    for r1, r2 in zip(run1.results, run2.results):
        if r1.status == "ok":
            assert r2.report["rmse_check_m"] == r1.report["rmse_check_m"] and r2.seconds == 0
            assert set(r2.files) == set(r1.files)
    assert run2.report["summary"]["skipped"] == len(ok)


def test_force_redoes_and_copies_stay_up_to_date(first, survey, tmp_path):
    _, out, _ = first
    _, project, _ = survey
    north = dataclasses.replace(project, facades=project.facades[:1])
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)  # a copied output folder is still up to date
    assert _status(run_project(north, copy, jobs=1)) == {"north": "skipped"}
    before = os.stat(copy / "north" / "north.tif").st_mtime_ns
    assert _status(run_project(north, copy, jobs=1, force=True)) == {"north": "ok"}
    assert os.stat(copy / "north" / "north.tif").st_mtime_ns != before
    # A deleted or altered output makes its facade run again.
    os.remove(copy / "north" / "north.report.html")
    assert _status(run_project(north, copy, jobs=1)) == {"north": "ok"}
    assert (copy / "north" / "north.report.html").is_file()
    with open(copy / "north" / "north.tif", "ab") as fh:
        fh.write(b"\0")
    assert _status(run_project(north, copy, jobs=1)) == {"north": "ok"}


def test_changed_inputs_and_settings(survey, tmp_path, monkeypatch):
    root, _, _ = survey
    proj = tmp_path / "proj"
    shutil.copytree(root, proj)
    text = (proj / "project.toml").read_text()
    # Only the single-photo facades, to stay quick.
    (proj / "project.toml").write_text(text[: text.index('[[facade]]\nid = "wall"')])
    out = tmp_path / "out"
    assert _status(run_project(load_project(proj / "project.toml"), out, jobs=1)) == {"north": "ok", "east": "ok"}
    # New content in one points file (same name): only that facade is redone.
    pts = (proj / "points" / "east.csv").read_text().splitlines()
    (proj / "points" / "east.csv").write_text("\n".join(pts[:-1]) + "\n")
    north_mtime = os.stat(out / "north" / "north.tif").st_mtime_ns
    run = run_project(load_project(proj / "project.toml"), out, jobs=1)
    assert _status(run) == {"north": "skipped", "east": "ok"}
    assert os.stat(out / "north" / "north.tif").st_mtime_ns == north_mtime
    assert run.results[1].report["n_control"] + run.results[1].report["n_check"] == len(pts) - 2
    # An unchanged input (size and time, hashed long after it was written) is not even
    # read again; a touched one with the same content is read and found unchanged.
    north = load_project(proj / "project.toml")
    north = dataclasses.replace(north, facades=north.facades[:1])
    hour_ago = os.stat(proj / "photos" / "north.png").st_mtime - 3600
    for f in ("photos/north.png", "points/north.csv", "cam_a.json"):
        os.utime(proj / f, (hour_ago, hour_ago))
    assert _status(run_project(north, out, jobs=1, force=True)) == {"north": "ok"}

    def no_reading(*a, **k):
        raise AssertionError("an unchanged input was read again")

    with monkeypatch.context() as m:
        m.setattr(batch_state.hashlib, "file_digest", no_reading)
        assert _status(run_project(north, out, jobs=1)) == {"north": "skipped"}
    os.utime(proj / "photos" / "north.png")
    assert _status(run_project(north, out, jobs=1)) == {"north": "skipped"}
    # A setting that changes the outputs redoes every facade, and outputs it no longer
    # makes are removed.
    text = (
        (proj / "project.toml").read_text().replace('tolerance = "2.5gsd"', 'tolerance = "2.5gsd"\nformats = ["tif"]')
    )
    (proj / "project.toml").write_text(text)
    run = run_project(load_project(proj / "project.toml"), out, jobs=1)
    assert _status(run) == {"north": "ok", "east": "ok"}
    assert sorted(os.listdir(out / "north")) == sorted(
        [STATE_FILE, "north.tif", "north.relief.tif", "north.report.json", "north.report.html"]
    )


# ---------------------------------------------------------------------------- failures
def test_corrupted_photo_fails_only_its_facade(survey, tmp_path):
    root, _, _ = survey
    proj = tmp_path / "proj"
    shutil.copytree(root, proj)
    good = (proj / "photos" / "east.png").read_bytes()
    (proj / "photos" / "east.png").write_bytes(good[:200])  # a truncated PNG
    project = load_project(proj / "project.toml")
    project = dataclasses.replace(project, facades=project.facades[:2])
    out = tmp_path / "out"
    run = run_project(project, out, jobs=1)
    assert _status(run) == {"north": "ok", "east": "failed"}
    east = run.results[1]
    assert "east.png" in east.error and "unexpected" not in east.error, east.error
    assert run.exit_code() == 2 and run.exit_code(strict=True) == 2
    assert (out / "north" / "north.tif").is_file()
    assert not (out / "east").exists() or os.listdir(out / "east") == []  # nothing half-written
    row = run.report["facades"][1]
    assert row["status"] == "failed" and "east.png" in row["error"] and row["report_html"] is None
    assert "east.png" in (out / "project.report.html").read_text()
    # Repaired, the facade is done and the others are skipped.
    (proj / "photos" / "east.png").write_bytes(good)
    run = run_project(project, out, jobs=1)
    assert _status(run) == {"north": "skipped", "east": "ok"} and run.exit_code() == 0
    # Broken again after a good run: the facade fails, its state file goes (so it is redone
    # next time) and its earlier, complete outputs stay as they were.
    before = _files(out / "east")
    (proj / "photos" / "east.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 100)
    assert _status(run_project(project, out, jobs=1)) == {"north": "skipped", "east": "failed"}
    assert not (out / "east" / STATE_FILE).exists()
    assert _files(out / "east") == {k: v for k, v in before.items() if k != STATE_FILE}


def test_unexpected_error_is_contained(survey, tmp_path, monkeypatch):
    _, project, _ = survey
    project = dataclasses.replace(project, facades=project.facades[:2])
    real = batch_facade._rectify

    def flaky(task, stage):
        if task.facade.id == "east":
            (open(os.path.join(stage, "east.tif"), "wb")).write(b"half")
            raise ZeroDivisionError("boom")
        return real(task, stage)

    monkeypatch.setattr(batch_facade, "_rectify", flaky)
    out = tmp_path / "out"
    run = run_project(project, out, jobs=1)
    assert _status(run) == {"north": "ok", "east": "failed"}
    assert run.results[1].error == "unexpected ZeroDivisionError: boom"
    assert os.listdir(out / "east") == []  # the staging folder went with the error


def test_bad_arguments(survey, tmp_path):
    from rectify.errors import SettingsError

    _, project, _ = survey
    for jobs in (0, -1, 1.5, True):
        with pytest.raises(SettingsError, match="--jobs"):
            run_project(project, tmp_path / "o", jobs=jobs)


# ---------------------------------------------------------------------------- executors
def _untimed(obj):
    """A report without its timestamps ("created", also in nested photo reports)."""
    if isinstance(obj, dict):
        return {k: _untimed(v) for k, v in obj.items() if k != "created"}
    if isinstance(obj, list):
        return [_untimed(v) for v in obj]
    return obj


def _same_outputs(a, b, facades):
    for fid in facades:
        names = sorted(os.listdir(a / fid))
        assert names == sorted(os.listdir(b / fid)), fid
        ra = json.loads((a / fid / f"{fid}.report.json").read_text())
        rb = json.loads((b / fid / f"{fid}.report.json").read_text())
        assert "created" in ra and _untimed(ra) == _untimed(rb), fid
        with rasterio.open(a / fid / f"{fid}.tif") as da, rasterio.open(b / fid / f"{fid}.tif") as db:
            assert da.transform == db.transform and da.count == db.count
            assert np.array_equal(da.read(), db.read()), fid
        for n in names:
            if n.endswith((".jpg", ".png", ".jgw", ".pgw")):
                assert (a / fid / n).read_bytes() == (b / fid / n).read_bytes(), n
        sa = json.loads((a / fid / STATE_FILE).read_text())
        sb = json.loads((b / fid / STATE_FILE).read_text())
        assert sa["key"] == sb["key"]


def test_process_pool_gives_the_same_outputs(first, survey, tmp_path):
    run1, out1, _ = first
    _, project, _ = survey
    run2 = run_project(project, tmp_path / "out2", jobs=2)
    assert _status(run2) == _status(run1)
    _same_outputs(out1, tmp_path / "out2", [r.id for r in run1.results if r.status == "ok"])
    if not HAS_MOSAIC:
        assert run2.results[2].error == run1.results[2].error


def test_dask_cluster_gives_the_same_outputs(first, survey, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    run1, out1, _ = first
    _, project, _ = survey
    # One in-process worker thread: quick to start on 2 cores. The scheduler address is
    # passed as a string, as `--scheduler tcp://host:8786` would be.
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        run = run_project(project, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert _status(run) == _status(run1)
    _same_outputs(out1, tmp_path / "dask", [r.id for r in run1.results if r.status == "ok"])
    # And it skips like the local run.
    again = run_project(project, tmp_path / "dask", jobs=1)
    assert {r.status for r in again.results if r.id != "wall" or HAS_MOSAIC} == {"skipped"}


def test_unreachable_scheduler(survey, tmp_path, monkeypatch):
    from rectify.errors import SettingsError

    monkeypatch.setattr(batch, "DASK_CONNECT_TIMEOUT", "1s")
    pytest.importorskip("dask.distributed")
    _, project, _ = survey
    north = dataclasses.replace(project, facades=project.facades[:1])
    with pytest.raises(SettingsError, match="tcp://127.0.0.1:1"):
        run_project(north, tmp_path / "o", scheduler="tcp://127.0.0.1:1", force=True)


# ---------------------------------------------------------------- the wall plane of 3D control
@pytest.fixture(scope="module")
def relief_project(tmp_path_factory):
    """A one-facade project of the relief scene: its 14 targets in E, N, H (W9 a check point)."""
    d = tmp_path_factory.mktemp("relief_proj")
    scene, shot, wp = relief_scene(), relief_shot("mild", size=(800, 600), f_px=700.0), world_plane(30.0)
    cv2.imwrite(str(d / "south.png"), scene.render(shot, supersample=1))
    (d / "cam.json").write_text(json.dumps(shot.camera.to_dict()))
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    uv, ENH = shot.project(XYZ)[0], facade_to_world(XYZ, wp)
    (d / "south.csv").write_text(
        "id,x_px,y_px,E,N,H,role\n"
        + "".join(
            f"{i},{u[0]:.3f},{u[1]:.3f},{e[0]:.4f},{e[1]:.4f},{e[2]:.4f},{'check' if i == 'W9' else 'control'}\n"
            for i, u, e in zip(ids, uv, ENH)
        )
    )
    return d


def _relief_toml(d, facade_extra: str, name: str) -> str:
    path = d / f"{name}.toml"
    path.write_text(
        f"""[project]
gsd = 0.02
tolerance = "5mm"
formats = ["tif"]
sheet = false

[[camera]]
id = "c"
file = "cam.json"

[[facade]]
id = "south"
{facade_extra}

[[facade.photo]]
image = "south.png"
points = "south.csv"
camera = "c"
points_frame = "raw"
"""
    )
    return str(path)


def test_batch_plane_key_defines_the_wall_plane(relief_project, tmp_path):
    robust = run_project(load_project(_relief_toml(relief_project, "", "robust")), tmp_path / "r", jobs=1).results[0]
    assert robust.status == "ok", robust.error
    assert robust.report["plane"]["method"] == "robust fit"
    assert robust.report["plane"]["defined_by"] == [f"W{i}" for i in range(1, 11) if i != 9]
    given = run_project(
        load_project(_relief_toml(relief_project, 'plane = ["W1", "W3", "W6", "W8"]', "given")), tmp_path / "g", jobs=1
    ).results[0]
    assert given.status == "ok", given.error
    assert given.report["plane"]["method"] == "given"
    assert given.report["plane"]["defined_by"] == ["W1", "W3", "W6", "W8"]


def test_batch_plane_naming_an_unknown_point_fails_the_facade(relief_project, tmp_path):
    run = run_project(
        load_project(_relief_toml(relief_project, 'plane = ["W1", "W3", "X9"]', "unknown")), tmp_path / "u", jobs=1
    )
    res = run.results[0]
    assert res.status != "ok" and "X9" in res.error, res.error
    assert not (tmp_path / "u" / "south" / "south.tif").exists()
