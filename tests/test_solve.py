"""rectify.solution: the whole metric core on synthetic facades with exact ground truth."""

from __future__ import annotations

import copy
import dataclasses
import json

import cv2
import numpy as np
import pytest

from rectify.actions.image import output_grid
from rectify.errors import CameraError, DegenerateError, InputFileError, PointsError, SettingsError
from rectify.formats.report_json import point_from_entry, report_points
from rectify.gsd_map import gsd_map
from rectify.points import ControlPoint, PointSet
from rectify.report import point_entry, raster_report, solve_report
from rectify.settings import Interpolation, OutputFormat, RasterSettings, SolveSettings
from rectify.solution import solve
from rectify.synthetic import SyntheticShot, make_camera, make_points
from rectify.writers.products import write_products

STRONG = {"k1": -0.32, "k2": 0.12, "p1": 0.0008, "p2": -0.0005, "k3": -0.02}


def scene(distortion=STRONG):
    """A 1600x1200 camera with strong distortion looking obliquely at a 12 m x 8 m facade."""
    cam = make_camera(1600, 1200, 1300.0, cx=812.0, cy=590.0, distortion=distortion)
    return cam, SyntheticShot.look_at(cam, C=(2.0, 3.5, 14.0), target=(6.0, 4.0))


def grid_xy(nx=7, ny=5, w=12.0, h=8.0, inset=0.8):
    xs, ys = np.linspace(inset, w - inset, nx), np.linspace(inset, h - inset, ny)
    return np.array([[x, y] for y in ys for x in xs])


def pointset(rows):
    return PointSet(
        tuple(ControlPoint(id=r["id"], u=r["x_px"], v=r["y_px"], X=r["X"], Y=r["Y"], role=r["role"]) for r in rows),
        source="synthetic",
    )


def rows_for(shot, XY, control_idx, noise_px=0.0, noise_m=0.0, seed=0):
    roles = ["control" if i in control_idx else "check" for i in range(len(XY))]
    return make_points(shot, XY, roles, noise_px=noise_px, noise_m=noise_m, seed=seed)


def test_exact_data_recovers_truth_at_check_points():
    cam, shot = scene()
    XY = grid_xy()
    ctl = {0, 6, 28, 34, 17, 3, 31}
    sol = solve(pointset(rows_for(shot, XY, ctl)), cam, (1600, 1200), SolveSettings(scale="1:50"))
    assert sol.adjustment.residual_norm.max() < 1e-7
    assert np.abs(sol.check_residuals).max() < 1e-7
    H_true = shot.homography_px_to_m()
    np.testing.assert_allclose(sol.transform.coefficients, (H_true / H_true[2, 2]).ravel()[:8], rtol=1e-6, atol=1e-9)
    assert sol.verdict == "pass"


def test_at_least_as_accurate_as_opencv_two_step():
    """Noisy marks under strong distortion: check-point RMSE no worse than OpenCV's
    undistortPoints (default 5 iterations) + findHomography(method 0), over many trials."""
    cam, shot = scene()
    XY = grid_xy()
    ctl = {0, 2, 4, 6, 14, 20, 28, 30, 32, 34}
    ours, theirs = [], []
    for seed in range(20):
        rows = rows_for(shot, XY, ctl, noise_px=0.3, noise_m=0.001, seed=seed)
        sol = solve(pointset(rows), cam, (1600, 1200))
        truth = np.array([[r["X_true"], r["Y_true"]] for r in rows if r["role"] == "check"])
        ck = np.array([[r["x_px"], r["y_px"]] for r in rows if r["role"] == "check"])
        ours.append(np.sqrt(np.mean(np.sum((sol.transform(cam.undistort(ck)) - truth) ** 2, 1))))
        c_px = np.array([[r["x_px"], r["y_px"]] for r in rows if r["role"] == "control"])
        c_xy = np.array([[r["X"], r["Y"]] for r in rows if r["role"] == "control"])

        def und(p):
            return cv2.undistortPoints(p.reshape(-1, 1, 2), cam.K, cam.dist_opencv, P=cam.K).reshape(-1, 2)

        H, _ = cv2.findHomography(und(c_px), c_xy, 0)
        pred = cv2.perspectiveTransform(und(ck).reshape(-1, 1, 2), H).reshape(-1, 2)
        theirs.append(np.sqrt(np.mean(np.sum((pred - truth) ** 2, 1))))
    print("check RMSE ours %.5f opencv %.5f" % (np.mean(ours), np.mean(theirs)))
    assert np.mean(ours) <= np.mean(theirs) * 1.0001, (np.mean(ours), np.mean(theirs))


def test_gross_blunder_flagged_and_dropped():
    cam, shot = scene()
    XY = grid_xy()
    ctl = set(range(0, 35, 3))
    rows = rows_for(shot, XY, ctl, noise_px=0.2, noise_m=0.002, seed=3)
    bad = next(r for r in rows if r["role"] == "control" and r["id"] == "P13")
    bad["X"] += 0.25
    pts = pointset(rows)
    kept = solve(pts, cam, (1600, 1200), SolveSettings(scale="1:50"))
    assert "P13" in kept.adjustment.flagged_ids
    rep = solve_report(kept)
    assert [e["id"] for e in rep["control"] if e["outlier"]] == ["P13"]
    assert any("P13" in w for w in rep["warnings"])
    dropped = solve(pts, cam, (1600, 1200), SolveSettings(scale="1:50", drop_outliers=True))
    assert [d.id for d in dropped.adjustment.dropped] == ["P13"]
    assert "P13" not in dropped.adjustment.ids
    assert solve_report(dropped)["rmse_check_m"] < 0.3 * solve_report(kept)["rmse_check_m"]
    assert solve_report(dropped)["dropped"][0]["id"] == "P13"


def test_no_camera_means_no_correction_and_says_so():
    cam, shot = scene()
    rows = rows_for(shot, grid_xy(), {0, 6, 28, 34, 17})
    sol = solve(pointset(rows), None, (1600, 1200))
    rep = solve_report(sol)
    assert rep["camera"]["calibrated"] is False
    assert "no distortion correction" in rep["camera"]["note"]
    # Uncorrected strong distortion shows up in the check residuals.
    assert rep["rmse_check_m"] > 0.01
    with_cam = solve_report(solve(pointset(rows), cam, (1600, 1200)))
    assert with_cam["rmse_check_m"] < 1e-6


def test_resized_photo_uses_scaled_calibration():
    cam, shot = scene()
    rows = rows_for(shot, grid_xy(), {0, 6, 28, 34, 17})
    half = [dict(r, x_px=(r["x_px"] + 0.5) / 2 - 0.5, y_px=(r["y_px"] + 0.5) / 2 - 0.5) for r in rows]
    sol = solve(pointset(half), cam, (800, 600))
    assert solve_report(sol)["rmse_check_m"] < 1e-6
    assert any("scaled" in w for w in sol.warnings)
    with pytest.raises(CameraError, match="1600x1200"):
        solve(pointset(half), cam, (800, 800))


def test_points_outside_image_and_beyond_calibration_refused():
    cam, shot = scene()
    rows = rows_for(shot, grid_xy(), {0, 6, 28, 34, 17})
    rows[3] = dict(rows[3], x_px=1700.0)
    with pytest.raises(PointsError, match="P4"):
        solve(pointset(rows), cam, (1600, 1200))


def test_tolerance_rules_and_verdict():
    cam, shot = scene()
    rows = rows_for(shot, grid_xy(), {0, 6, 28, 34, 17, 3}, noise_px=0.5, seed=1)
    pts = pointset(rows)
    loose = solve(pts, cam, (1600, 1200), SolveSettings(scale="1:100"))
    assert loose.tolerance_m == pytest.approx(0.02)
    assert loose.verdict == "pass"
    gsd = solve(pts, cam, (1600, 1200), SolveSettings(scale="1:50", tolerance="2.5gsd"))
    assert gsd.tolerance_m == pytest.approx(2.5 * 0.005)
    tight = solve(pts, cam, (1600, 1200), SolveSettings(tolerance="0.1mm"))
    assert tight.verdict == "fail"
    rep = solve_report(tight)
    assert {e["verdict"] for e in rep["check"]} == {"fail"}
    none = solve(pts, cam, (1600, 1200), SolveSettings())
    assert none.verdict == "none" and none.tolerance_m is None
    with pytest.raises(SettingsError):
        solve(pts, cam, (1600, 1200), SolveSettings(scale="1:x"))


def test_locate_matches_truth_with_sensible_sigma():
    cam, shot = scene()
    XY = grid_xy()
    rows = rows_for(shot, XY, set(range(0, 35, 2)), noise_px=0.3, seed=5)
    px, _ = shot.project(np.array([[5.5, 4.5], [1.0, 7.0]]))
    sol = solve(pointset(rows), cam, (1600, 1200), locate=[("a", *px[0]), ("b", *px[1])])
    loc = {e["id"]: e for e in solve_report(sol)["located"]}
    assert abs(loc["a"]["X"] - 5.5) < 0.01 and abs(loc["a"]["Y"] - 4.5) < 0.01
    assert 0 < loc["a"]["sigma_X"] < 0.01
    # Outside the control area the precision degrades.
    assert loc["b"]["sigma_X"] + loc["b"]["sigma_Y"] > loc["a"]["sigma_X"] + loc["a"]["sigma_Y"]


def test_stated_precision_weights_the_fit():
    """A point stated as imprecise pulls the fit less: its residual grows."""
    cam, shot = scene()
    rows = rows_for(shot, grid_xy(), set(range(0, 35, 3)), noise_px=0.1, seed=2)
    rows[0]["X"] += 0.02
    base = pointset(rows)
    loose = PointSet(
        tuple(ControlPoint(**{**p.__dict__, "sigma_m": 0.05 if p.id == "P1" else 0.002}) for p in base), source="w"
    )
    v_equal = solve_report(solve(base, cam, (1600, 1200)))["control"][0]["residual_m"]
    v_weighted = solve_report(solve(loose, cam, (1600, 1200)))["control"][0]["residual_m"]
    assert v_weighted > v_equal


def test_report_has_contract_keys():
    cam, shot = scene()
    rows = rows_for(shot, grid_xy(), {0, 6, 28, 34, 17, 3})
    rep = solve_report(solve(pointset(rows), cam, (1600, 1200), SolveSettings(scale="1:50")))
    for key in (
        "homography",
        "sigma0_m",
        "redundancy",
        "control",
        "check",
        "rmse_control_m",
        "rmse_check_m",
        "tolerance_m",
        "verdict",
        "located",
        "ce90_m",
        "nssda95_m",
    ):
        assert key in rep
    assert rep["redundancy"] == 2 * 6 - 8
    for e in rep["control"]:
        assert {"id", "residual_x_m", "residual_y_m", "residual_m", "loo_residual_m", "outlier"} <= set(e)
    assert rep["ce90_m"] == pytest.approx(1.5175 * rep["rmse_check_m"])
    assert rep["nssda95_m"] == pytest.approx(1.7308 * rep["rmse_check_m"])


def test_surveyed_3d_points_give_plane_pose_and_flag_non_planar(tmp_path):
    """Points in building coordinates (E, N, H): the facade plane is fitted, the pose is
    reported and a point 5 cm proud of the wall is flagged at a 1:50 tolerance."""
    from rectify.formats import read_points

    cam, shot = scene(distortion="none")
    XY = grid_xy(5, 4)
    rows = rows_for(shot, XY, set(range(12)))
    az = np.radians(30.0)
    e_dir = np.array([np.cos(az), np.sin(az), 0.0])
    lines = ["id,x_px,y_px,E,N,H,role"]
    for k, r in enumerate(rows):
        off = 0.05 if k == 15 else 0.0
        P = (
            np.array([1000.0, 2000.0, 100.0])
            + r["X"] * e_dir
            + np.array([0, 0, r["Y"]])
            + off * np.array([np.sin(az), -np.cos(az), 0.0])
        )
        lines.append(f"{r['id']},{r['x_px']},{r['y_px']},{P[0]},{P[1]},{P[2]},{r['role']}")
    path = tmp_path / "enh.csv"
    path.write_text("\n".join(lines) + "\n")
    sol = solve(read_points(path), cam, (1600, 1200), SolveSettings(scale="1:50"))
    rep = solve_report(sol)
    assert rep["plane"] is not None and "normal" in rep["plane"]
    assert any("not planar" in w and "P16" in w for w in rep["warnings"])
    assert rep["verdict"] == "fail"


def test_locate_reports_pixels_it_cannot_place_without_losing_the_others():
    cam, shot = scene()
    rows = rows_for(shot, grid_xy(), set(range(0, 35, 2)), noise_px=0.2, seed=6)
    px, _ = shot.project(np.array([[6.0, 4.0]]))
    sol = solve(pointset(rows), cam, (1600, 1200), locate=[("ok", *px[0]), ("off", 1700.0, 10.0), ("sky", 800.0, -0.4)])
    loc = {e["id"]: e for e in solve_report(sol)["located"]}
    assert abs(loc["ok"]["X"] - 6.0) < 0.01 and loc["ok"]["sigma_X"] > 0
    assert loc["off"]["X"] is None and "outside" in loc["off"]["note"]
    # The top edge of this photo sees the facade, so a pixel there is located.
    assert loc["sky"]["X"] is not None


def test_locate_beyond_the_fold_of_a_real_calibration():
    """The Pentax K-x of the method paper folds before its frame corners: a corner pixel
    gets a note, the rest is located."""
    from rectify.formats.camera_files import read_camera

    cam = read_camera("preset:pentax-kx")
    shot = SyntheticShot.look_at(cam, C=(6.0, 4.0, 9.0), target=(6.0, 4.0))
    XY = grid_xy(5, 4, inset=2.5)
    rows = rows_for(shot, XY, set(range(12)))
    mid, _ = shot.project(np.array([[6.0, 4.0]]))
    sol = solve(pointset(rows), cam, (cam.width, cam.height), locate=[("mid", *mid[0]), ("corner", 0.0, 0.0)])
    loc = {e["id"]: e for e in solve_report(sol)["located"]}
    assert abs(loc["mid"]["X"] - 6.0) < 1e-6 and abs(loc["mid"]["Y"] - 4.0) < 1e-6
    assert loc["corner"]["X"] is None and "calibration" in loc["corner"]["note"]
    assert any("folds" in w for w in sol.warnings)


def test_point_records_carry_the_fit_and_round_trip_through_the_report():
    """One PointResult per point from the adjustment; the report entry reads back to the same
    record (less what the report does not hold: the undistorted pixel and stated precision)."""
    cam, shot = scene()
    XY = grid_xy()
    rows = rows_for(shot, XY, set(range(0, 35, 3)), noise_px=0.2, noise_m=0.002, seed=3)
    next(r for r in rows if r["id"] == "P13")["X"] += 0.25
    sol = solve(pointset(rows), cam, (1600, 1200), SolveSettings(scale="1:50", drop_outliers=True))
    roles = [r.role for r in sol.results]
    assert roles == sorted(roles, key=["control", "check", "dropped"].index)
    control = sol.results_of("control")
    assert [r.id for r in control] == list(sol.adjustment.ids)
    np.testing.assert_array_equal([r.residual for r in control], sol.adjustment.residuals)
    np.testing.assert_array_equal([r.undistorted for r in control], sol.adjustment.src_px)
    np.testing.assert_array_equal([r.residual for r in sol.results_of("check")], sol.check_residuals)
    (drop,) = sol.results_of("dropped")
    assert drop.id == "P13" and drop.reason.startswith("point P13 removed")
    report = solve_report(sol)
    back = report_points(report)
    plain = [dataclasses.replace(r, undistorted=None, sigma_px=None, sigma_m=None) for r in sol.results]
    assert list(back) == plain
    assert [point_entry(r) for r in back] == report["control"] + report["check"] + report["dropped"]
    with pytest.raises(InputFileError, match="control point 'P1' has no 'residual_x_m'"):
        point_from_entry({k: v for k, v in report["control"][0].items() if k != "residual_x_m"}, "control")


def test_settings_are_checked_when_made():
    with pytest.raises(SettingsError, match="alpha"):
        SolveSettings(alpha=2.0)
    with pytest.raises(SettingsError, match="scale"):
        SolveSettings(scale="1:x")
    with pytest.raises(SettingsError, match="tolerance"):
        SolveSettings(tolerance="lots")
    with pytest.raises(SettingsError, match="output format bmp"):
        RasterSettings(formats=("tif", "bmp"))
    with pytest.raises(SettingsError, match="--antialias 'maybe'"):
        RasterSettings(antialias="maybe")
    with pytest.raises(SettingsError, match="--dxf-units"):
        RasterSettings(dxf_units="ft")
    with pytest.raises(SettingsError, match="--gsd"):
        RasterSettings(gsd_m=-0.01)
    r = RasterSettings(interpolation="lanczos", formats=("png", "tif"), antialias="off")
    assert r.interpolation is Interpolation.LANCZOS and r.interpolation == "lanczos"
    assert r.formats == (OutputFormat.PNG, OutputFormat.TIF) and r.views == ("png",)
    assert r.antialias.resampler_value is False
    assert SolveSettings(scale="1:50").for_raster(RasterSettings()).gsd_m == pytest.approx(0.005)
    with pytest.raises(SettingsError, match="--gsd METRES"):
        SolveSettings().for_raster(RasterSettings())


def test_solve_settings_from_values_one_constructor():
    """CLI, project file and app make SolveSettings alike: None is the default, numbers given as
    text are read, a number as scale or tolerance is kept as its text (as a project file gives it)."""
    assert SolveSettings.from_values() == SolveSettings()
    assert SolveSettings.from_values(scale=None, graphical_error_mm=None, tolerance=None) == SolveSettings()
    s = SolveSettings.from_values(scale=100, graphical_error_mm="0.1", tolerance=0.012, gsd_m="0.004", alpha="0.01")
    assert s == SolveSettings(scale="100", graphical_error_mm=0.1, tolerance="0.012", gsd_m=0.004, alpha=0.01)
    assert SolveSettings.from_values(scale="1:50", tolerance="2.5gsd").tolerance_m() == pytest.approx(0.0125)
    with pytest.raises(SettingsError, match="--graphical-error-mm 'x'"):
        SolveSettings.from_values(graphical_error_mm="x")
    with pytest.raises(SettingsError, match="scale"):
        SolveSettings.from_values(scale="1:x")
    with pytest.raises(SettingsError, match="--reference-gsd"):
        SolveSettings.from_values(gsd_m=-1.0)


def test_write_products_leaves_the_report_it_is_given(tmp_path):
    cam, shot = scene()
    sol = solve(
        pointset(rows_for(shot, grid_xy(), {0, 6, 28, 34, 17, 3, 31})), cam, (1600, 1200), SolveSettings(scale="1:50")
    )
    raster = RasterSettings(gsd_m=0.05, formats=("tif", "png"))
    grid = output_grid(sol, raster, 0.05)
    data, valid = np.zeros(grid.shape + (3,), np.uint8), np.zeros(grid.shape, bool)
    report = raster_report(sol, grid, raster, "f", gsd_map(sol.camera, sol.surface, grid))
    before = copy.deepcopy(report)
    files = write_products(tmp_path, "f", data, valid, grid, report, raster)
    assert report == before
    written = json.loads((tmp_path / "f.report.json").read_text())
    assert written["raster"]["files"] == files == ["f.tif", "f.png", "f.pgw", "f.dxf", "f.report.json", "f.report.html"]
    assert written["warnings"][len(report["warnings"]) :] == [
        "the output raster sees no part of the photo: check the extent"
    ]


def test_fit_errors_name_the_points_file(monkeypatch):
    """Configuration and convergence failures named the points but not their file."""
    cam, shot = scene()
    rows = rows_for(shot, grid_xy(), {0, 6, 28, 34, 17})
    ps = dataclasses.replace(pointset(rows), source="site/north.csv")

    def no_convergence(*args, **kwargs):
        raise DegenerateError("the least-squares adjustment did not converge in 50 iterations")

    monkeypatch.setattr("rectify.solution.adjust", no_convergence)
    with pytest.raises(
        DegenerateError, match=r"^the least-squares adjustment did not converge.* \(in site/north\.csv\)$"
    ):
        solve(ps, cam, (1600, 1200))
    flat = PointSet.from_arrays(
        [[10, 10], [20, 20], [30, 30], [10, 90]], [[0, 0], [1, 1], [2, 2], [0, 1]], source="flat.csv"
    )
    monkeypatch.undo()
    with pytest.raises(
        DegenerateError, match=r"^points p1, p2, p3 lie nearly on one straight line.* \(in flat\.csv\)$"
    ):
        solve(flat, None, (640, 480))
