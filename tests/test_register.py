"""``rectify register`` against the truth (rectify.actions.register with the block's SIFT
matcher): a plan rectified from its targets, a later photo from another viewpoint and lens at
0.7 x the exposure with a brightness gradient and three painted changes; the new raster on the
plan's grid, the overlay measured on the targets of both rasters, the changes against their
true masks, the plan's own photo, a photo of another facade, a photo of part of the facade, the
written set and ``compare_plans``."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest
import rasterio
import register_scene as rs

from rectify.actions.register import compare_plans, register_photo, write_registration
from rectify.errors import InputFileError, SettingsError
from rectify.formats.report_json import read_report
from rectify.register.fit import RegistrationError
from rectify.synthetic import facade_texture, find_targets, oblique_scene
from rectify.writers import staging


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("register")
    plan = rs.make_plan(str(d))
    photo, cam, s2 = rs.make_later(str(d))
    return {"dir": d, "plan": plan, "photo": photo, "camera": cam, "shot": s2}


@pytest.fixture(scope="module")
def result(scene):
    return register_photo(scene["photo"], scene["plan"], camera=scene["camera"])


def _polygon_mask(polygons, grid) -> np.ndarray:
    m = np.zeros(grid.shape, np.uint8)
    for p in polygons:
        cr = grid.xy_to_colrow(p["coords"])
        cv2.fillPoly(m, [np.rint(cr * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
    return m > 0


def test_overlay_on_the_targets_of_both_rasters(result):
    grid = result.plan.grid
    approx = grid.xy_to_colrow(rs.texture().target_xy())
    radius = rs.texture().target_radius_m / grid.gsd
    a = find_targets(result.plan.image, approx, radius, strict=False)
    b = find_targets(result.data, approx, radius, strict=False)
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    assert ok.sum() >= 10
    rms = np.sqrt(np.mean(np.sum((a[ok] - b[ok]) ** 2, axis=1)))
    assert rms <= 0.3  # plan pixels (GSD)
    reg = result.registration
    assert reg.ties.source == "sift" and reg.stable.sum() >= 100
    assert reg.sigma0_px < 0.3


def test_changes_against_their_true_masks(result):
    grid = result.plan.grid
    truth = rs.truth_masks(grid.shape)
    found = _polygon_mask(result.change.polygons, grid)
    changed = np.zeros(grid.shape, bool)
    for name, m in truth.items():
        changed |= m
        assert (found & m).sum() / m.sum() >= 0.5, name
    assert (found & changed).sum() / changed.sum() >= 0.8
    # flagged outside the changes (two pixels of outline tolerance) against the facade's area
    near = cv2.dilate(changed.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert (found & ~near).sum() / result.change.common.sum() <= 0.005
    sec = result.report["change"]
    assert sec["n"] == len(result.change.polygons) >= 3
    assert all(p["area_m2"] >= sec["min_area_m2"] and p["mean_difference"] > 0 for p in sec["polygons"])


def test_the_report(result):
    r = result.report["registration"]
    assert r["ties"]["n"] >= r["ties"]["stable"] >= 100
    assert r["sigma0_px"] == pytest.approx(r["sigma0_m"] / result.plan.grid.gsd)
    assert r["overlap"]["share_of_plan"] > 0.99 and not result.report["notes"]
    assert r["sigma_map"]["max_gsd"] < 0.2
    assert result.report["raster"]["extent"] == list(result.plan.grid.extent)


def test_the_plans_own_photo(scene):
    d = scene["dir"]
    res = register_photo(d / "plan_photo.png", scene["plan"], camera=d / "plan_cam.json")
    P = np.array(json.loads((d / "plan_photo.report.json").read_text())["homography"])
    g = res.plan.grid
    X, Y = g.pixel_centres(slice(0, None, 10), slice(0, None, 10))
    XY = np.column_stack([X.ravel(), Y.ravel()])
    uv = np.linalg.solve(P, np.column_stack([XY, np.ones(len(XY))]).T).T
    err = np.hypot(*(res.registration.transform(uv[:, :2] / uv[:, 2:]) - XY).T) / g.gsd
    assert np.sqrt(np.mean(err**2)) <= 0.05  # GSD, over the whole plan
    assert err.max() <= 0.1  # at its corners, beyond the ties
    assert res.change.polygons == ()


def test_a_photo_of_another_facade_is_refused(scene, tmp_path):
    tex = facade_texture(9.0, 6.5, 150.0, seed=11)
    _, s = oblique_scene(-10.0, 4.0, width_m=9.0, height_m=6.5, image_size=rs.IMAGE, texture=tex, distortion="mild")
    photo = tmp_path / "other.png"
    cv2.imwrite(str(photo), s.render(tex))
    with pytest.raises(RegistrationError, match="other.png"):
        register_photo(photo, scene["plan"])


def test_a_photo_of_part_of_the_facade(scene, tmp_path):
    view = dict(rs.LATER_VIEW, fill=1.7)
    photo, cam, _ = rs.make_later(str(tmp_path), view=view, name="part")
    res = register_photo(photo, scene["plan"], camera=cam)
    share = res.report["registration"]["overlap"]["share_of_plan"]
    assert 0.2 < share < 0.8
    assert any("covers" in n for n in res.report["notes"])
    assert not (res.change.mask & ~res.valid).any()


def test_check_points(scene, tmp_path):
    s2 = scene["shot"]
    XY = rs.texture().target_xy()
    uv, _ = s2.project(XY)
    rows = "".join(f"K{i},{u[0]:.3f},{u[1]:.3f},{p[0]},{p[1]},check\n" for i, (u, p) in enumerate(zip(uv, XY)))
    (tmp_path / "check.csv").write_text("id,x_px,y_px,X,Y,role\n" + rows)
    res = register_photo(scene["photo"], scene["plan"], camera=scene["camera"], points=str(tmp_path / "check.csv"))
    c = res.report["registration"]["check"]
    assert c["n"] == len(XY) and c["rmse_m"] <= 0.3 * rs.GSD
    assert res.report["rmse_check_m"] == c["rmse_m"]


def test_the_written_set(result, scene, tmp_path):
    out = tmp_path / "out"
    with staging.staged_outputs(str(out), result.stem) as stage:
        names = write_registration(result, stage)
    assert set(names) == set(os.listdir(out)) - {".rectify.lock"}
    with rasterio.open(scene["dir"] / "plan_photo.tif") as a, rasterio.open(out / "later.tif") as b:
        assert (a.width, a.height, a.transform) == (b.width, b.height, b.transform)
    rep = read_report(out / "later.report.json")
    assert rep.get("registration")["ties"]["stable"] > 0 and rep.files == tuple(names)
    import ezdxf

    doc = ezdxf.readfile(str(out / "later.dxf"))
    images = {e.dxf.layer for e in doc.modelspace() if e.dxftype() == "IMAGE"}
    assert images == {"RECT_IMAGE", "PLAN_IMAGE"}
    assert sum(1 for e in doc.modelspace() if e.dxf.layer == "CHANGE" and e.dxftype() == "LWPOLYLINE") == len(
        result.change.polygons
    )
    gj = json.loads((out / "later.elements.geojson").read_text())
    assert len(gj["features"]) == len(result.change.polygons)
    assert all({"area_m2", "mean_difference"} <= set(f["properties"]) for f in gj["features"])
    html = (out / "later.report.html").read_text()
    assert "Swipe" in html and "Blink" in html and "Side by side" in html and 'type="range"' in html
    with rasterio.open(out / "later.sigma.tif") as s:
        assert s.transform == result.plan.grid.transform and np.nanmax(s.read(1)) < 0.2 * rs.GSD


def test_compare_plans(result, scene, tmp_path):
    out = tmp_path / "reg"
    with staging.staged_outputs(str(out), result.stem) as stage:
        write_registration(result, stage)
    cmp = compare_plans(scene["plan"], out / "later.report.json")
    assert len(cmp.change.polygons) == len(result.change.polygons)
    assert abs(cmp.change.changed_m2 - result.change.changed_m2) < 0.05 * result.change.changed_m2
    with pytest.raises(SettingsError, match="not on the grid"):
        compare_plans(scene["plan"], _other_grid(scene, tmp_path))


def _other_grid(scene, tmp_path) -> str:
    """A copy of the plan's report whose raster is one pixel narrower (another frame)."""
    d = scene["dir"]
    data = json.loads((d / "plan_photo.report.json").read_text())
    r = data["raster"]
    r["width"] -= 1
    r["extent"][2] -= r["gsd_m"]
    r["path"] = "narrow.tif"
    with rasterio.open(d / "plan_photo.tif") as src:
        profile = src.profile
        arr = src.read()[:, :, :-1]
        profile.update(width=arr.shape[2])
        with rasterio.open(tmp_path / "narrow.tif", "w", **profile) as dst:
            dst.write(arr)
    (tmp_path / "narrow.report.json").write_text(json.dumps(data))
    return str(tmp_path / "narrow.report.json")


def test_bad_plans(scene, tmp_path):
    (tmp_path / "x.report.json").write_text("{}")
    with pytest.raises(InputFileError, match="not the report of a rectify photo-plane"):
        register_photo(scene["photo"], tmp_path / "x.report.json")
    data = json.loads((scene["dir"] / "plan_photo.report.json").read_text())
    (tmp_path / "alone.report.json").write_text(json.dumps(data))  # beside no raster
    with pytest.raises(InputFileError, match="missing"):
        register_photo(scene["photo"], tmp_path / "alone.report.json")
