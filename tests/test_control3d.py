"""Relief and 3D control sections of a solved photo (rectify.spatial.control3d)."""

from __future__ import annotations

import numpy as np
import pytest

from rectify.camera import BrownCamera
from rectify.formats import read_points
from rectify.settings import SolveSettings
from rectify.solution import solve
from rectify.spatial.control3d import relief_for_solution, resection_for_solution, solution_pose
from rectify.synthetic.relief import facade_to_world, relief_scene, relief_shot, world_plane

CHECK = ("W9", "W10", "W4")


def _solve(tmp_path, ids, camera=True, noise=0.3, seed=0):
    scene, shot, wp = relief_scene(), relief_shot("moderate"), world_plane(30.0)
    XYZ = scene.target_xyz(ids)
    uv = shot.project(XYZ)[0] + np.random.default_rng(seed).normal(0, noise, (len(ids), 2))
    ENH = facade_to_world(XYZ, wp)
    rows = ["id,x_px,y_px,E,N,H,role"] + [
        f"{i},{u[0]:.4f},{u[1]:.4f},{e[0]:.5f},{e[1]:.5f},{e[2]:.5f},{'check' if i in CHECK else 'control'}"
        for i, u, e in zip(ids, uv, ENH)
    ]
    path = tmp_path / "pts.csv"
    path.write_text("\n".join(rows) + "\n")
    cam = shot.camera if camera else None
    return solve(read_points(path), cam, (1600, 1200), SolveSettings(tolerance="5mm"))


def test_off_plane_control_chooses_the_resection_and_it_is_clearly_better(tmp_path):
    ids = [i for i in relief_scene().targets]
    sol = _solve(tmp_path, ids)
    c3 = resection_for_solution(sol)
    s = c3.section
    print("homography check RMSE", s["homography"]["rmse_check_m"], "resection", s["resection"]["rmse_check_m"])
    assert c3.chosen and s["used"] == "resection" and s["max_out_of_plane_m"] > 0.3
    # the wall plane comes from the wall control alone (balcony fronts are outside its band),
    # so the homography of that plane is as good as the resection on the wall check points
    assert s["resection"]["rmse_check_m"] <= 1.1 * s["homography"]["rmse_check_m"]
    assert s["resection"]["rmse_check_m"] < 0.005 and s["homography"]["rmse_check_m"] < 0.005


def test_planar_control_keeps_the_homography(tmp_path):
    ids = [i for i in relief_scene().targets if i.startswith("W")]
    sol = _solve(tmp_path, ids)
    c3 = resection_for_solution(sol)
    assert not c3.chosen and c3.section["used"] == "homography"
    assert c3.section["resection"]["rmse_check_m"] <= 1.5 * c3.section["homography"]["rmse_check_m"]


def test_relief_section_of_a_solution(tmp_path):
    ids = [i for i in relief_scene().targets if i.startswith("W")]
    sol = _solve(tmp_path, ids, noise=0.0)
    pose = solution_pose(sol)
    assert pose.distance_m == pytest.approx(10.0, abs=0.01)
    s = relief_for_solution(sol)
    assert s["pose_known"] and s["tolerance_m"] == pytest.approx(0.005)
    assert "proud of the plane are out of tolerance" in s["sentence"]
    nocam = _solve(tmp_path, ids, camera=False)
    assert relief_for_solution(nocam)["pose_known"] is False
    assert resection_for_solution(nocam) is None
    assert solution_pose(nocam) is None and not BrownCamera.uncalibrated(10, 10).calibrated


def test_solve_uses_the_resection_for_off_plane_control(tmp_path):
    ids = list(relief_scene().targets)
    sol = _solve(tmp_path, ids)
    assert sol.control3d["used"] == "resection" and sol.model == "resection"
    assert sol.resection is not None and sol.pose is sol.resection.pose and solution_pose(sol) is sol.pose
    # the photo-plane is the wall plane of the resected camera, K [r1 r2 t] inverted
    np.testing.assert_allclose(sol.transform.params, sol.resection.pose.plane_transform(0.0).params, rtol=1e-12)
    assert sol.transform is sol.adjustment.transform
    # check points (wall) come out of the resected camera at their own depth
    k = [p for p in sol.points.check]
    expected = sol.resection.object_residuals(
        [(p.X, p.Y, p.out_of_plane_m) for p in k], [(p.u, p.v) for p in k], [p.id for p in k]
    )
    np.testing.assert_allclose(sol.check_residuals, expected, atol=1e-12)
    assert any(w.startswith("3D control: ") for w in sol.warnings)
    planar = _solve(tmp_path, [i for i in ids if i.startswith("W")])
    assert planar.control3d["used"] == "homography" and planar.resection is None and planar.model == "homography"


def test_every_report_states_the_relief_allowance(tmp_path):
    import json

    import cv2
    from click.testing import CliRunner

    from rectify.cli import cli
    from rectify.report import solve_report

    ids = [i for i in relief_scene().targets if i.startswith("W")]
    sol = _solve(tmp_path, ids, noise=0.0)
    rep = solve_report(sol)
    assert rep["relief"]["pose_known"] and rep["resection"]["used"] == "homography"
    scene, shot = relief_scene(), relief_shot("moderate")
    cv2.imwrite(str(tmp_path / "photo.png"), scene.render(shot, supersample=1))
    (tmp_path / "cam.json").write_text(json.dumps(shot.camera.to_dict()))
    r = CliRunner().invoke(
        cli,
        [
            "image",
            str(tmp_path / "photo.png"),
            "--points",
            str(tmp_path / "pts.csv"),
            "--camera",
            str(tmp_path / "cam.json"),
            "--gsd",
            "0.02",
            "--tolerance",
            "5mm",
            "-o",
            str(tmp_path / "out"),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "relief: relief up to" in r.output and "proud of the plane are out of tolerance" in r.output
    out = tmp_path / "out"
    report = json.loads((out / "photo.report.json").read_text())
    assert "photo.relief.tif" in report["raster"]["files"] and (out / "photo.relief.tif").exists()
    assert report["relief"]["extent_m"] == report["raster"]["extent"]
    assert '<section id="relief">' in (out / "photo.report.html").read_text()
    nocam = _solve(tmp_path, ids, camera=False)
    assert solve_report(nocam)["relief"]["pose_known"] is False
