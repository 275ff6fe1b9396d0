"""The resection as the photo's adjustment (rectify.spatial.resection_fit): every figure of the
solve report, the table and the verdict comes from the resected camera when 3D control chooses
it; against an independent resection of the same points and against synthetic ground truth."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from rectify.cli import cli
from rectify.formats import read_points
from rectify.formats.points_csv import read_locate_pixels
from rectify.formats.report_json import read_report
from rectify.quality import residual_stats
from rectify.report import solve_report
from rectify.settings import SolveSettings
from rectify.solution import off_plane_points, solve
from rectify.spatial.pose import CameraPose, resect
from rectify.spatial.resection_fit import local_scale, locate_at_depth, pixel_weights, wall_covariance
from rectify.synthetic.relief import facade_to_world, relief_scene, relief_shot, world_plane
from rectify.writers.sheet.data import title_fields

CHECK = ("W4", "W9", "W10")
SIZE = (1600, 1200)


@pytest.fixture(scope="module")
def shot():
    return relief_shot("moderate")


def _write(tmp_path, targets: dict, shot, *, noise=0.3, seed=0, roles=None, sigma=None, shift=None, name="pts.csv"):
    """A points CSV in E, N, H of ``targets`` (id -> facade X, Y, Z) photographed by ``shot`` with
    ``noise`` px; roles: id -> role (default: CHECK are check points); sigma: id -> (px, m);
    shift: id -> (du, dv) pixels added (a blunder)."""
    ids = list(targets)
    XYZ = np.array([targets[i] for i in ids], float)
    uv = shot.project(XYZ)[0] + np.random.default_rng(seed).normal(0, noise, (len(ids), 2))
    for pid, d in (shift or {}).items():
        uv[ids.index(pid)] += d
    ENH = facade_to_world(XYZ, world_plane(30.0))
    roles = roles or {}
    rows = ["id,x_px,y_px,E,N,H,role,sigma_px,sigma_m"]
    for i, u, e in zip(ids, uv, ENH):
        role = roles.get(i, "check" if i in CHECK else "control")
        sp, sm = (sigma or {}).get(i, ("", ""))
        rows.append(f"{i},{u[0]:.5f},{u[1]:.5f},{e[0]:.6f},{e[1]:.6f},{e[2]:.6f},{role},{sp},{sm}")
    path = tmp_path / name
    path.write_text("\n".join(rows) + "\n")
    return path


def _solve(path, shot, plane_ids=None, **settings):
    return solve(read_points(path, plane_ids=plane_ids), shot.camera, SIZE, SolveSettings(**settings))


def _independent(sol):
    """The resection of the solution's control points computed again here, from the points."""
    c = [p for p in sol.points.control if p.id in sol.adjustment.ids]
    XYZ = np.array([(p.X, p.Y, p.out_of_plane_m) for p in c])
    return resect(XYZ, [(p.u, p.v) for p in c], sol.camera, [p.id for p in c], alpha=sol.settings.alpha), c


def _scale_by_differences(pose, uu, Z, h=1e-3):
    """Metres per pixel on the plane at depth Z: central differences of the ray cut (not the
    plane transform's Jacobian that resection_fit uses)."""
    out = []
    for u, z in zip(uu, Z):
        d = [
            (pose.intersect([u + e], z)[0] - pose.intersect([u - e], z)[0]) / (2 * h)
            for e in (np.array([h, 0.0]), np.array([0.0, h]))
        ]
        out.append(np.sqrt(abs(np.linalg.det(np.column_stack(d)))))
    return np.array(out)


# ------------------------------------------------------------------ the done-when figures
def test_wall_check_rmse_with_balcony_control_is_within_1_1_of_a_wall_only_planar_solve(tmp_path, shot):
    """3D control on the wall and on the balcony fronts, 0.3 px noise, 1:50: the wall check
    points from the resection (all control) against a planar solve from wall control alone."""
    scene = relief_scene()
    wall = {k: v for k, v in scene.targets.items() if k.startswith("W")}
    v_res, v_wall, v_hom = [], [], []
    for seed in range(8):
        sol = _solve(_write(tmp_path, scene.targets, shot, seed=seed), shot, scale="1:50")
        planar = _solve(_write(tmp_path, wall, shot, seed=seed, name="wall.csv"), shot, scale="1:50")
        assert sol.model == "resection" and planar.model == "homography"
        rep, rep_wall = solve_report(sol), solve_report(planar)
        v_res += [(e["residual_x_m"], e["residual_y_m"]) for e in rep["check"]]
        v_wall += [(e["residual_x_m"], e["residual_y_m"]) for e in rep_wall["check"]]
        v_hom.append(rep["resection"]["homography"]["rmse_check_m"])
    rmse_res, rmse_wall = residual_stats(np.array(v_res))["rmse_r"], residual_stats(np.array(v_wall))["rmse_r"]
    print(
        f"wall check RMSE: resection with balcony control {1e3 * rmse_res:.2f} mm, planar solve from wall "
        f"control {1e3 * rmse_wall:.2f} mm (ratio {rmse_res / rmse_wall:.2f}); the homography of all control "
        f"{1e3 * np.sqrt(np.mean(np.square(v_hom))):.1f} mm"
    )
    assert rmse_res <= 1.1 * rmse_wall
    assert min(v_hom) > 10 * rmse_res  # the homography's figure, now only a comparison, is far off


def test_every_figure_of_the_report_comes_from_the_resection(tmp_path, shot):
    path = _write(tmp_path, relief_scene().targets, shot, seed=4)
    sol = _solve(path, shot, scale="1:50")
    res, control = _independent(sol)
    rep = solve_report(sol)
    assert rep["model"] == "resection" and rep["resection"]["used"] == "resection"
    by_id = {e["id"]: e for e in rep["control"]}
    assert list(by_id) == list(res.ids)
    got = np.array([(by_id[i]["residual_x_m"], by_id[i]["residual_y_m"]) for i in res.ids])
    np.testing.assert_allclose(got, res.residuals_m, atol=1e-10)
    np.testing.assert_allclose([by_id[i]["residual_px"] for i in res.ids], res.residual_norm_px, atol=1e-9)
    np.testing.assert_allclose(
        [by_id[i]["loo_residual_m"] for i in res.ids], np.hypot(*res.loo_residuals_m.T), atol=1e-9
    )
    np.testing.assert_allclose([by_id[i]["test_statistic"] for i in res.ids], res.snooping.statistic, rtol=1e-6)
    np.testing.assert_allclose([by_id[i]["redundancy_number"] for i in res.ids], res.redundancy_numbers, atol=1e-9)
    assert rep["redundancy"] == res.redundancy == 2 * len(control) - 6 and rep["n_control"] == len(control)
    assert rep["sigma0_px"] == pytest.approx(res.sigma0_px, rel=1e-9)
    # sigma0 in facade metres: sigma0_px times the RMS local scale at the control points' depths
    uu = sol.camera.undistort(res.uv)
    scale = _scale_by_differences(res.pose, uu, res.XYZ[:, 2])
    assert rep["sigma0_m"] == pytest.approx(res.sigma0_px * np.sqrt(np.mean(scale**2)), rel=1e-5)
    assert rep["rmse_control_m"] == pytest.approx(residual_stats(res.residuals_m)["rmse_r"], rel=1e-9)
    k = list(sol.points.check)
    k_res = res.object_residuals([(p.X, p.Y, p.out_of_plane_m) for p in k], [(p.u, p.v) for p in k])
    assert rep["rmse_check_m"] == pytest.approx(residual_stats(k_res)["rmse_r"], rel=1e-9)
    assert rep["rmse_check_m"] == pytest.approx(rep["resection"]["resection"]["rmse_check_m"], rel=1e-12)
    # the verdict: every residual is within the 10 mm of 1:50, but the balcony fronts stand
    # beyond the relief allowance: the photo-plane draws them displaced, so it fails, naming them
    tol = rep["tolerance_m"]
    assert max(e["residual_m"] for e in rep["control"] + rep["check"]) < tol
    assert rep["verdict"] == "fail"
    assert [f[0] for f in off_plane_points(sol)] == ["B1", "B2", "B3", "B4"]
    warning = next(w for w in rep["warnings"] if "relief allowance" in w)
    assert all(f"B{i} is +" in warning for i in range(1, 5))
    assert all(e["verdict"] == "pass" for e in rep["control"] + rep["check"])


def test_solve_table_and_json_show_the_resection(tmp_path, shot):
    path = _write(tmp_path, relief_scene().targets, shot, seed=5)
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps(shot.camera.to_dict()))
    r = CliRunner().invoke(
        cli,
        ["solve", "--points", str(path), "--camera", str(cam), "--size", "1600x1200", "--scale", "1:50"]
        + ["--json", str(tmp_path / "r.json")],
    )
    assert r.exit_code == 0, r.output
    sol = _solve(path, shot, scale="1:50")
    res, _ = _independent(sol)
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["model"] == "resection" and "model   resection" in r.output
    assert f"sigma0 {res.sigma0_px:.3f} px" in r.output
    lines = {ln.split()[0]: ln.split() for ln in r.output.splitlines() if ln.split() and ln.split()[0][:1] in "WB"}
    for k, pid in enumerate(res.ids):
        row = lines[pid]
        assert row[1] == "control"
        assert float(row[4]) == pytest.approx(1e3 * np.hypot(*res.residuals_m[k]), abs=0.06)
        assert float(row[5]) == pytest.approx(res.residual_norm_px[k], abs=0.006)
    np.testing.assert_allclose([e["residual_x_m"] for e in report["control"]], res.residuals_m[:, 0], atol=1e-10)


# ------------------------------------------------------------------ weights, blunders
def test_stated_precisions_weigh_the_resection_in_pixels(tmp_path, shot):
    targets = relief_scene().targets
    sigma = {"B3": ("0.5", "0.02"), "W1": ("2.0", "")}  # a poor total-station shot, a poorly marked target
    sol = _solve(_write(tmp_path, targets, shot, seed=6, sigma=sigma), shot, tolerance="10mm")
    assert sol.model == "resection"
    c = list(sol.points.control)
    XYZ = np.array([(p.X, p.Y, p.out_of_plane_m) for p in c])
    uv = np.array([(p.u, p.v) for p in c])
    first = resect(XYZ, uv, sol.camera, [p.id for p in c], loo=False)
    s_px = np.array([p.sigma_px or 0.5 for p in c])
    s_m = np.array([p.sigma_m or 0.003 for p in c])
    scale = _scale_by_differences(first.pose, sol.camera.undistort(uv), XYZ[:, 2])
    w = 1.0 / (s_px**2 + (s_m / scale) ** 2)
    np.testing.assert_allclose(pixel_weights(first.pose, XYZ, sol.camera.undistort(uv), s_px, s_m), w, rtol=1e-5)
    np.testing.assert_allclose(sol.adjustment.weights[:, 0], w / w.mean(), rtol=1e-5)
    ids = [p.id for p in c]
    assert sol.adjustment.weights[ids.index("B3"), 0] < 0.5 * np.median(sol.adjustment.weights[:, 0])
    weighted = resect(XYZ, uv, sol.camera, ids, w)
    np.testing.assert_allclose(sol.adjustment.residuals, weighted.residuals_m, atol=1e-8)


def test_drop_outliers_drops_the_blunder_from_the_resection(tmp_path, shot):
    path = _write(tmp_path, relief_scene().targets, shot, seed=3, shift={"B2": (12.0, -8.0)})
    kept = _solve(path, shot, tolerance="10mm")
    assert kept.model == "resection" and kept.adjustment.flagged_ids == ("B2",)
    assert any("data snooping flags B2" in w for w in kept.warnings)
    sol = _solve(path, shot, tolerance="10mm", drop_outliers=True)
    (drop,) = sol.results_of("dropped")
    assert drop.id == "B2" and drop.reason.startswith("point B2 removed as a blunder")
    assert "B2" not in sol.adjustment.ids and sol.adjustment.redundancy == 2 * len(sol.adjustment.ids) - 6
    assert drop.loo_residual_m > 0.08  # ~14 px at ~7 mm/px
    res, _ = _independent(sol)
    np.testing.assert_allclose(sol.adjustment.residuals, res.residuals_m, atol=1e-10)
    assert any(w.startswith("excluded as blunders: point B2") for w in sol.warnings)
    rep = solve_report(sol)
    assert [e["id"] for e in rep["dropped"]] == ["B2"] and rep["resection"]["resection"]["dropped"] == ["B2"]


# ------------------------------------------------------------------ the verdict's relief term
def test_points_off_the_plane_are_judged_by_the_relief_allowance(tmp_path, shot):
    """Control 30 mm proud near the camera's foot point: within the relief allowance of a 10 mm
    tolerance (about 10 x 10 / 2 = 50 mm there), so the photo-plane passes where the old rule
    |Z| <= tol failed; a check point 200 mm proud far from the foot point does not."""
    wall = {k: v for k, v in relief_scene().targets.items() if k.startswith("W")}
    proud = {"P1": (1.4, 1.2, 0.03), "P2": (2.6, 2.2, 0.03), "P3": (2.0, 1.0, -0.03)}
    plane = [k for k in wall if k not in CHECK]
    sol = _solve(_write(tmp_path, {**wall, **proud}, shot, noise=0.0), shot, plane_ids=plane, tolerance="10mm")
    assert sol.model == "resection" and sol.verdict == "pass" and off_plane_points(sol) == []
    assert not any("relief allowance" in w for w in sol.warnings)
    far = {"F": (7.6, 5.0, 0.2)}
    sol = _solve(
        _write(tmp_path, {**wall, **proud, **far}, shot, noise=0.0, roles={"F": "check"}),
        shot,
        plane_ids=plane,
        tolerance="10mm",
    )
    assert max(r.residual_m for r in sol.results) < 1e-6  # F is measured right in 3D ...
    ((pid, off, limit),) = off_plane_points(sol)  # ... but drawn displaced on the wall plane
    D, (fx, fy) = sol.pose.distance_m, sol.pose.foot_xy
    f = next(p for p in sol.points if p.id == "F")  # X, Y in the frame of the fitted wall plane
    assert pid == "F" and off == pytest.approx(0.2, abs=1e-6)
    assert limit == pytest.approx(0.01 * D / np.hypot(f.X - fx, f.Y - fy), rel=1e-9)
    assert sol.verdict == "fail" and any("F is +200.0 mm off the plane" in w for w in sol.warnings)


# ------------------------------------------------------------------ located points and covariance
def test_wall_covariance_agrees_with_the_pose_and_with_sampling(tmp_path, shot):
    sol = _solve(_write(tmp_path, relief_scene().targets, shot, seed=7), shot, tolerance="10mm")
    pose = sol.pose
    cov8 = wall_covariance(pose)
    assert cov8.shape == (8, 8) and np.linalg.matrix_rank(cov8 / np.abs(cov8).max(), tol=1e-9) == 6
    uu = np.array([[300.0, 200.0], [800.0, 600.0], [1400.0, 1000.0]])
    XY, cov_h = sol.transform.locate(uu)
    XY_p, cov_p = locate_at_depth(pose, uu, 0.0)
    np.testing.assert_allclose(XY, XY_p, atol=1e-9)
    np.testing.assert_allclose(cov_h, cov_p, rtol=1e-4, atol=1e-14)
    # Monte Carlo: poses drawn from the covariance, rays cut with the wall
    rng = np.random.default_rng(0)
    p0 = np.concatenate([cv2.Rodrigues(pose.R)[0].ravel(), pose.C])
    draws = rng.multivariate_normal(p0, pose.covariance, 3000)
    pts = np.array([CameraPose(cv2.Rodrigues(d[:3])[0], d[3:], pose.camera, "x").intersect(uu, 0.0) for d in draws])
    sampled = pts.std(axis=0)
    np.testing.assert_allclose(np.sqrt(np.diagonal(cov_h, axis1=1, axis2=2)), sampled, rtol=0.08)


def test_located_points_on_the_wall_and_at_a_depth(tmp_path, shot):
    scene = relief_scene()
    sol = _solve(_write(tmp_path, scene.targets, shot, seed=8), shot, tolerance="10mm")
    truth = np.array([[3.0, 1.4, 1.0], [6.0, 4.0, 0.0], [4.2, 3.9, 0.5]])  # a balcony front, the wall, another front
    uv = shot.project(truth)[0]
    XY, depth = sol.points.plane.to_plane(facade_to_world(truth, world_plane(30.0)))  # the solution's frame
    located = sol.locate([("b", *uv[0], depth[0]), ("w", *uv[1]), ("c", *uv[2], depth[2])])
    got = np.array([(p.X, p.Y) for p in located])
    assert [p.depth_m for p in located] == [depth[0], 0.0, depth[2]]
    np.testing.assert_allclose(depth, truth[:, 2], atol=0.005)  # the wall plane of the control
    np.testing.assert_allclose(got, XY, atol=0.01)  # 0.3 px noise on the control
    uu = sol.camera.undistort(uv)
    np.testing.assert_allclose(got, sol.pose.intersect(uu, [depth[0], 0.0, depth[2]]), atol=1e-9)
    on_wall = sol.locate([("b", *uv[0])])[0]  # the same pixel on the wall plane: displaced
    assert np.hypot(on_wall.X - XY[0, 0], on_wall.Y - XY[0, 1]) > 0.1
    _, cov = locate_at_depth(sol.pose, uu, [depth[0], 0.0, depth[2]])
    assert located[0].sigma_X == pytest.approx(np.sqrt(cov[0, 0, 0]), rel=1e-9) and located[0].sigma_X < 0.005
    rep = solve_report(dataclasses.replace(sol, located=tuple(located)))
    assert [e["depth_m"] for e in rep["located"]] == [depth[0], 0.0, depth[2]]
    # a homography has its pose from K^-1 H, without a covariance: X, Y at the depth, no sigma
    wall_only = {k: v for k, v in scene.targets.items() if k.startswith("W")}
    planar = _solve(_write(tmp_path, wall_only, shot, seed=8, name="wall.csv"), shot, tolerance="10mm")
    (b,) = planar.locate([("b", *uv[0], depth[0])])
    assert planar.model == "homography" and b.sigma_X is None and b.depth_m == depth[0]
    assert np.hypot(b.X - got[0, 0], b.Y - got[0, 1]) < 0.02
    # without a calibrated camera the pose, and so a depth, is unknown
    nocam = solve(read_points(tmp_path / "pts.csv"), None, SIZE, SolveSettings(tolerance="10mm"))
    off, wall = nocam.locate([("b", *uv[0], 1.0), ("w", *uv[1])])
    assert off.X is None and "needs the camera pose" in off.note and wall.X is not None


def test_locate_csv_reads_a_depth_and_the_cli_reports_it(tmp_path, shot):
    path = _write(tmp_path, relief_scene().targets, shot, seed=9)
    uv = shot.project(np.array([[3.0, 1.4, 1.0], [6.0, 4.0, 0.0]]))[0]
    px = tmp_path / "px.csv"
    px.write_text(f"id,x_px,y_px,depth_m\nb,{uv[0, 0]:.4f},{uv[0, 1]:.4f},1.0\nw,{uv[1, 0]:.4f},{uv[1, 1]:.4f},\n")
    assert [p[3] for p in read_locate_pixels(px)] == [1.0, 0.0]
    plain = tmp_path / "plain.csv"
    plain.write_text("id,x_px,y_px\na,10,20\n")
    assert read_locate_pixels(plain) == [("a", 10.0, 20.0, 0.0)]
    both = tmp_path / "both.csv"
    both.write_text("id,x_px,y_px,depth_m,Z\na,10,20,1,1\n")
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps(shot.camera.to_dict()))
    base = ["solve", "--points", str(path), "--camera", str(cam), "--size", "1600x1200", "--tolerance", "10mm"]
    r = CliRunner().invoke(cli, base + ["--locate", str(both)])
    assert r.exit_code == 2 and "both give the depth" in r.output
    r = CliRunner().invoke(cli, base + ["--locate", str(px), "--json", str(tmp_path / "r.json")])
    assert r.exit_code == 0, r.output
    located = json.loads((tmp_path / "r.json").read_text())["located"]
    assert [e["depth_m"] for e in located] == [1.0, 0.0]
    sol = _solve(path, shot, tolerance="10mm")
    XY = sol.points.plane.to_plane(facade_to_world([[3.0, 1.4, 1.0]], world_plane(30.0)))[0][0]
    assert located[0]["X"] == pytest.approx(XY[0], abs=0.01) and located[0]["Y"] == pytest.approx(XY[1], abs=0.01)
    assert "located b at depth +1.000 m" in r.output


def test_local_scale_is_the_ray_cut_scale(shot):
    pose = CameraPose(shot.R, shot.C, shot.camera, "truth")
    uu = np.array([[100.0, 100.0], [800.0, 600.0], [1500.0, 1100.0]])
    Z = np.array([0.0, 0.5, -0.25])
    np.testing.assert_allclose(local_scale(pose, uu, Z), _scale_by_differences(pose, uu, Z), rtol=1e-6)


def test_image_report_html_and_sheet_follow_the_resection(tmp_path, shot):
    scene = relief_scene()
    path = _write(tmp_path, scene.targets, shot, seed=10)
    cv2.imwrite(str(tmp_path / "photo.png"), scene.render(shot, supersample=1))
    (tmp_path / "cam.json").write_text(json.dumps(shot.camera.to_dict()))
    args = ["image", str(tmp_path / "photo.png"), "--points", str(path), "--camera", str(tmp_path / "cam.json")]
    r = CliRunner().invoke(cli, args + ["--gsd", "0.02", "--scale", "1:50", "-o", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "out" / "photo.report.json").read_text())
    solved = solve_report(_solve(path, shot, scale="1:50"))
    assert report["model"] == solved["model"] == "resection" and "model   resection" in r.output
    for role in ("control", "check"):
        np.testing.assert_allclose(
            [e["residual_m"] for e in report[role]], [e["residual_m"] for e in solved[role]], atol=1e-12
        )
    assert report["sigma0_px"] == solved["sigma0_px"] and report["verdict"] == solved["verdict"] == "fail"
    html = (tmp_path / "out" / "photo.report.html").read_text()
    assert "space resection of the camera" in html and f"{solved['sigma0_px']:.3f} px" in html
    assert "(camera resected in 3D)" in title_fields(read_report(tmp_path / "out" / "photo.report.json"))["control"]
