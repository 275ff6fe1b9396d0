"""Relief allowance (rectify.spatial.relief) and its GeoTIFF (rectify.writers.float_tif)."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio

from rectify.elements import Element, Elements
from rectify.errors import ElementsError
from rectify.grid import OutputGrid
from rectify.homography import ProjectiveTransform
from rectify.spatial.pose import pose_from_homography
from rectify.spatial.relief import NO_POSE_NOTE, ReliefAllowance, element_checks, relief_section, summary_line
from rectify.surface import PlaneSurface
from rectify.synthetic.relief import relief_scene, relief_shot
from rectify.writers.float_tif import relief_geotiff

TOL = 0.01


@pytest.fixture(scope="module")
def case():
    """Photo-plane of the wall from the wall targets (exact pixels), its pose, and the
    positions where the balcony-front targets land on it."""
    scene, shot = relief_scene(), relief_shot("moderate")
    wall = [i for i in scene.targets if i.startswith("W")]
    Xw = scene.target_xyz(wall)
    cam = shot.camera
    H = ProjectiveTransform.from_estimate(cam.undistort(shot.project(Xw)[0]), Xw[:, :2])
    pose = pose_from_homography(PlaneSurface(H), cam, Xw[:, :2])
    balcony = [i for i in scene.targets if i.startswith("B")]
    Xb = scene.target_xyz(balcony)
    drawn = H(cam.undistort(shot.project(Xb)[0]))  # where the photo-plane draws them
    return scene, shot, pose, Xb, drawn


def test_displacement_formula_is_exact_at_balcony_targets(case):
    _, _, pose, Xb, drawn = case
    relief = ReliefAllowance(pose, TOL)
    measured = np.hypot(*(drawn - Xb[:, :2]).T)
    predicted = relief.displacement(drawn, Xb[:, 2])
    print("balcony targets: measured", np.round(1000 * measured, 1), "mm, predicted", np.round(1000 * predicted, 1))
    assert np.all(measured > 0.1)  # 0.5-1 m proud at rho 1.6-3 m, D = 10 m
    assert np.allclose(predicted, measured, rtol=1e-6)


def test_allowance_map_agrees_with_measured_displacement_within_10_percent(case, tmp_path):
    _, _, pose, Xb, drawn = case
    grid = OutputGrid.from_extent(0.0, 0.0, 8.0, 6.0, 0.02)
    relief = ReliefAllowance(pose, TOL)
    path = relief_geotiff(tmp_path / "relief.tif", grid, relief)
    with rasterio.open(path) as ds:
        assert ds.count == 2 and ds.dtypes == ("float32", "float32")
        assert ds.transform == grid.transform
        allowance, per10 = ds.read(1), ds.read(2)
        assert ds.tags()["quantity"] == "relief allowance"
    cr = np.rint(grid.xy_to_colrow(drawn)).astype(int)
    a = allowance[cr[:, 1], cr[:, 0]]
    predicted = TOL * Xb[:, 2] / a  # depth x tol / allowance = depth x rho / D
    measured = np.hypot(*(drawn - Xb[:, :2]).T)
    ratio = predicted / measured
    print("map / measured at balcony targets:", np.round(ratio, 4))
    assert np.all(np.abs(ratio - 1) < 0.10)
    assert np.allclose(per10[cr[:, 1], cr[:, 0]] * Xb[:, 2] / 0.1, measured, rtol=0.10)


def test_summary_sentence_and_range(case):
    _, _, pose, _, _ = case
    s = relief_section(pose, TOL, (0.0, 0.0, 8.0, 6.0))
    D, (fx, fy) = pose.distance_m, pose.foot_xy
    far = max(np.hypot(x - fx, y - fy) for x in (0, 8) for y in (0, 6))
    assert s["allowance_range_m"][0] == pytest.approx(TOL * D / far)
    assert s["allowance_range_m"][1] is None  # foot point inside the extent
    h = s["reference_depth_m"]
    assert s["reference_radius_m"] == pytest.approx(TOL * D / h)
    assert f"more than {100 * h:g} cm proud" in s["sentence"]
    assert summary_line(s).startswith("relief: relief up to")


def test_no_pose_says_so():
    s = relief_section(None, TOL, (0, 0, 8, 6))
    assert s["pose_known"] is False and s["note"] == NO_POSE_NOTE
    assert "pose is unknown" in summary_line(s)


def test_element_depth_checks(case):
    _, _, pose, _, _ = case
    relief = ReliefAllowance(pose, TOL)
    els = Elements(
        (
            Element(
                "balcony-1", "balcony", "polygon", [(2.9, 0.6), (5.1, 0.6), (5.1, 1.8), (2.9, 1.8)], {"depth_m": 1.0}
            ),
            Element("plaque", "detail", "polygon", [(1.9, 1.6), (2.1, 1.6), (2.1, 1.8)], {"depth_m": "0,02"}),
            Element("pipe", "downpipe", "line", [(0.1, 0.0), (0.1, 6.0)]),
        )
    )
    checks = {c["id"]: c for c in element_checks(els, relief)}
    assert set(checks) == {"balcony-1", "plaque"}
    assert checks["balcony-1"]["verdict"] == "fail"
    assert checks["balcony-1"]["displacement_m"] == pytest.approx(
        float(relief.displacement(np.array([checks["balcony-1"]["at_m"]]), 1.0)[0])
    )
    assert checks["plaque"]["verdict"] == "pass" and checks["plaque"]["depth_m"] == 0.02
    s = relief_section(pose, TOL, (0, 0, 8, 6), els)
    assert s["elements_failed"] == ["balcony-1"]
    bad = Elements((Element("x", "l", "line", [(0, 0), (1, 1)], {"depth_m": "deep"}),))
    with pytest.raises(ElementsError, match="depth_m"):
        element_checks(bad, relief)


def test_html_section(case):
    from rectify.writers.report_relief import allowance_image, relief_html

    _, _, pose, _, _ = case
    els = Elements(
        (
            Element(
                "balcony-1", "balcony", "polygon", [(2.9, 0.6), (5.1, 0.6), (5.1, 1.8), (2.9, 1.8)], {"depth_m": 1.0}
            ),
        )
    )
    s = relief_section(pose, TOL, (0.0, 0.0, 8.0, 6.0), els)
    anchor, title, html = relief_html(s, els)
    assert (anchor, title) == ("relief", "Relief") and html.startswith('<section id="relief">')
    assert "data:image/png;base64," in html and "balcony-1" in html and 'stroke="#c00"' in html
    img, s_px = allowance_image(s)
    assert img.shape == (360, 480, 3) and s_px == pytest.approx(8.0 / 480)
    assert NO_POSE_NOTE[:40] in relief_html(relief_section(None, TOL, (0, 0, 8, 6)))[2]


def test_geotiff_from_the_report_section_equals_the_pose_one(case, tmp_path):
    from rectify.writers.float_tif import relief_geotiff_from_section

    _, _, pose, _, _ = case
    grid = OutputGrid.from_extent(0.0, 0.0, 8.0, 6.0, 0.05)
    a = relief_geotiff(tmp_path / "a.tif", grid, ReliefAllowance(pose, TOL))
    b = relief_geotiff_from_section(tmp_path / "b.tif", grid, relief_section(pose, TOL, grid.extent))
    with rasterio.open(a) as da, rasterio.open(b) as db:
        assert np.array_equal(da.read(), db.read())
    assert relief_geotiff_from_section(tmp_path / "c.tif", grid, relief_section(None, TOL, grid.extent)) is None
    assert not (tmp_path / "c.tif").exists()


def test_relief_raster_grid_is_coarse_and_exact_at_its_cell_centres(case):
    from rectify.spatial.relief import RASTER_MAX_SIDE, raster_grid, section_rasters

    _, _, pose, _, _ = case
    fine = OutputGrid.from_extent(0.0, 0.0, 8.0, 6.0, 0.001)  # 8000 x 6000 px
    coarse = raster_grid(fine)
    assert max(coarse.width, coarse.height) <= RASTER_MAX_SIDE < max(fine.width, fine.height)
    assert coarse.gsd == pytest.approx(8 * fine.gsd) and coarse.transform.c == fine.transform.c
    small = OutputGrid.from_extent(0.0, 0.0, 8.0, 6.0, 0.02)  # already small: kept as it is
    assert raster_grid(small) == small
    section = relief_section(pose, TOL, fine.extent)
    allow, per = section_rasters(section, coarse)
    X, Y = coarse.pixel_centres()
    relief = ReliefAllowance(pose, TOL)
    rho = relief.rho(np.column_stack([X.ravel(), Y.ravel()])).reshape(X.shape)
    assert np.allclose(per, 0.1 * rho / pose.distance_m, rtol=1e-6)
    assert np.allclose(allow, np.minimum(TOL * pose.distance_m / rho, pose.distance_m), rtol=1e-6)
