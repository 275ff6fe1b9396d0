"""rectify/model/assemble.py: geometry, texture coordinates, grey parts, roof, surveyed walls."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from affine import Affine
from test_model_support import (
    EXTENTS,
    FOOTPRINT,
    GSD,
    HEIGHT,
    IDS,
    RADIUS_M,
    barycentric_uv,
    box,
    box_table,
    facade_to_site,
    locate_in_texture,
    make_raster,
)

from rectify.errors import SettingsError
from rectify.geometry import signed_area
from rectify.grid import OutputGrid
from rectify.model.assemble import build_model
from rectify.model.building import Building
from rectify.model.raster import GREY_BGR, FacadeRaster
from rectify.spatial.facade_plane import FacadePlane
from rectify.writers.geotiff import write_geotiff


@pytest.fixture(scope="module")
def model(box_model):
    *_, targets, m = box_model
    return m, targets


def textured(model, group):
    return next(s for s in model.surfaces if s.group == group and s.texture is not None)


def target_errors_gsd(surface, P) -> np.ndarray:
    """Distance (in raster GSD) between where the texture shows each target and where the
    uv of its true 3D position P (N, 3) points."""
    uv = barycentric_uv(surface.vertices, surface.triangles, surface.uv, P)
    assert np.isfinite(uv).all(), "a target is not on the textured surface"
    tex = surface.texture
    w, h = tex.size
    found = locate_in_texture(tex.image, uv, RADIUS_M / tex.gsd_m)
    assert np.isfinite(found).all(), "a target was not found in the texture"
    err_texels = np.hypot(*(found - (uv * [w, h] - 0.5)).T)
    return err_texels * tex.gsd_m / tex.raster_gsd_m


# ---- geometry ---------------------------------------------------------------------------
def test_walls_match_footprint_and_height(model):
    m, _ = model
    centroid = np.array([6.0, 4.0])
    for k, fid in enumerate(IDS):
        parts = [s for s in m.surfaces if s.group == fid]
        v = np.vstack([s.vertices for s in parts])
        Pi, Pj = np.array(FOOTPRINT[k]), np.array(FOOTPRINT[(k + 1) % 4])
        t = (Pj - Pi) / np.linalg.norm(Pj - Pi)
        along = (v[:, :2] - Pi) @ t
        off = (v[:, :2] - Pi) @ np.array([t[1], -t[0]])
        assert np.abs(off).max() < 1e-9  # in the wall's vertical plane
        assert along.min() == pytest.approx(0, abs=1e-9)
        assert along.max() == pytest.approx(np.linalg.norm(Pj - Pi), abs=1e-9)
        assert v[:, 2].min() == pytest.approx(0, abs=1e-9) and v[:, 2].max() == pytest.approx(HEIGHT, abs=1e-9)
        assert sum(s.area_m2 for s in parts) == pytest.approx(np.linalg.norm(Pj - Pi) * HEIGHT, rel=1e-12)
        for s in parts:
            # outward: away from the footprint's centre; winding: counter-clockwise from outside
            assert float(s.normal[:2] @ ((Pi + Pj) / 2 - centroid)) > 0
            tri = s.vertices[s.triangles]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            assert (n @ s.normal > 0).all()
    roof = [s for s in m.surfaces if s.kind == "roof"]
    assert len(roof) == 1 and roof[0].texture is None
    assert roof[0].area_m2 == pytest.approx(96.0) and np.allclose(roof[0].vertices[:, 2], HEIGHT)
    assert np.allclose(roof[0].normal, [0, 0, 1])
    tri = roof[0].vertices[roof[0].triangles]
    assert (np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2] > 0).all()
    assert np.allclose(m.origin, 0)
    assert all(c["gap_base_m"] == 0 and c["gap_top_m"] == 0 for c in m.closure)
    assert [c["interior_angle_deg"] for c in m.closure] == pytest.approx([90] * 4)


def test_texture_coordinates_place_targets(model):
    """Sample each texture at the uv of every target's true 3D position: the target is
    there (measured with the quadrant-target finder), within a small fraction of a GSD."""
    m, targets = model
    worst = 0.0
    for fid in IDS:
        s = textured(m, fid)
        assert (s.uv >= -1e-12).all() and (s.uv <= 1 + 1e-12).all()
        XY = np.array(list(targets[fid].values()))
        err = target_errors_gsd(s, facade_to_site(fid, XY))
        worst = max(worst, float(err.max()))
    assert worst < 0.5, worst  # the issue asks for 2 GSD


def test_uv_uses_the_rasters_affine():
    """uv of a point = (~T) * (X, Y) / (w, h), T = the raster's transform moved to the window."""
    building, rasters, _ = box()
    m = build_model(building, rasters)
    s = textured(m, "south")
    grid = rasters["south"].grid  # extent -0.2, -0.1, 12.3, 6.2 m
    col, row = (grid.xy_to_colrow(s.facade_xy) + 0.5).T  # corner based, whole raster
    w, h = s.texture.size
    # the window starts at the wall's top-left corner X = 0, Y = 6: 10 px right, 10 px down
    np.testing.assert_allclose(s.uv[:, 0] * w, col - 10, atol=1e-9)
    np.testing.assert_allclose(s.uv[:, 1] * h, row - 10, atol=1e-9)
    assert s.texture.transform == grid.transform @ Affine.translation(10, 10)
    np.testing.assert_allclose(s.texture.uv(s.facade_xy), s.uv)


def test_narrower_facade_leaves_grey_not_stretched(model):
    m, _ = model
    east = [s for s in m.surfaces if s.group == "east"]
    tex = [s for s in east if s.texture is not None]
    grey = [s for s in east if s.texture is None]
    assert len(tex) == 1 and len(grey) == 1
    assert tex[0].facade_xy[:, 0].min() == pytest.approx(1.0) and tex[0].facade_xy[:, 0].max() == pytest.approx(6.0)
    assert tex[0].area_m2 == pytest.approx(5 * 6) and grey[0].area_m2 == pytest.approx(3 * 6)
    gx = grey[0].facade_xy[:, 0]
    assert set(np.round(gx, 9)) <= {0.0, 1.0, 6.0, 8.0}
    row = next(w for w in m.walls if w["name"] == "east")
    assert row["textured_share"] == pytest.approx(5 / 8)
    # the corner without photo is grey in the texture (top right: X 5.2..6, Y 5.4..6.2 m)
    img = tex[0].texture.image
    assert (img[:20, -40:] == GREY_BGR).all()
    assert row["photo_share"] < 1.0


def test_texture_downsampling_is_recorded():
    building, rasters, targets = box()
    m = build_model(building, rasters, max_texture_px=400)
    for w in m.walls:
        tw, th = w["texture_px"]
        ww, wh = w["raster_window_px"]
        assert max(tw, th) <= 400
        assert w["downsample"] == pytest.approx(tw / ww)
        assert w["texture_gsd_m"] == pytest.approx(GSD * ww / tw, rel=1e-9)
    south = next(w for w in m.walls if w["name"] == "south")
    assert south["texture_px"] == [400, 200] and south["downsample"] == pytest.approx(400 / 600)
    west = next(w for w in m.walls if w["name"] == "west")
    assert west["texture_px"] == [400, 300] and west["downsample"] == 1.0  # 400 px: not reduced
    # still in place: within half a texel of the reduced texture
    s = textured(m, "south")
    err = target_errors_gsd(s, facade_to_site("south", np.array(list(targets["south"].values()))))
    assert (err * s.texture.raster_gsd_m / s.texture.gsd_m).max() < 0.5
    assert m.report()["walls"][0]["downsample"] == south["downsample"]


def test_gable_outline_and_grey_walls():
    gable = [[0, 0], [8, 0], [8, 6], [4, 9], [0, 6]]
    t = box_table(
        wall=[
            {"facade": "south", "edge": [0, 1]},
            {"edge": [1, 2], "outline": gable},
            {"facade": "west", "edge": [3, 0], "height": 4.5},
        ],
        roof="none",
    )
    b = Building.from_table(t, set(IDS), "gable.toml")
    _, rasters, _ = box()
    m = build_model(b, {k: rasters[k] for k in ("south", "west")})
    east = [s for s in m.surfaces if s.group == "edge 1-2"]
    assert len(east) == 1 and east[0].texture is None
    assert east[0].area_m2 == pytest.approx(48 + 12)
    assert np.isclose(east[0].vertices, [12, 4, 9]).all(axis=1).any()  # the apex
    assert [s.group for s in m.surfaces if s.group == "edge 2-3"]  # no wall entry: grey
    west = [s for s in m.surfaces if s.group == "west"]
    assert max(s.vertices[:, 2].max() for s in west) == pytest.approx(4.5)
    assert not [s for s in m.surfaces if s.kind == "roof"]
    assert {w["name"] for w in m.walls} == {"south", "edge 1-2", "edge 2-3", "west"}


def test_missing_raster_is_an_error_or_grey():
    building, rasters, _ = box()
    del rasters["north"]
    with pytest.raises(SettingsError, match="facade 'north'.*no rectified raster"):
        build_model(building, rasters)
    m = build_model(building, rasters, missing="grey")
    assert all(s.texture is None for s in m.surfaces if s.group == "north")
    assert any("north" in w for w in m.warnings)


def test_concave_footprint_roof():
    fp = [[0, 0], [10, 0], [10, 4], [4, 4], [4, 9], [0, 9]]
    b = Building.from_table({"footprint": fp, "height": 3.0}, set(), "l.toml")
    m = build_model(b, {})
    roof = next(s for s in m.surfaces if s.kind == "roof")
    assert roof.area_m2 == pytest.approx(abs(signed_area(fp)))
    assert len(m.surfaces) == 7 and all(s.texture is None for s in m.surfaces)
    closure = {c["corner"]: c["interior_angle_deg"] for c in m.closure}
    assert closure[3] == pytest.approx(270)


def test_textured_roof_in_plan_coordinates():
    """A roof facade without a plane is rectified in plan (E, N): X = E, Y = N."""
    image, valid, _, _ = make_raster("south")  # 12.5 x 6.3 m of targets
    x0, y0, x1, y1 = EXTENTS["south"]
    # place it on the roof: plan E = facade X, N = facade Y + 1
    grid = OutputGrid(Affine.translation(x0, y1 + 1.0) @ Affine.scale(GSD, -GSD), image.shape[1], image.shape[0])
    b = Building.from_table(box_table(roof_facade="roof"), set(IDS) | {"roof"}, "r.toml", roof_ids={"roof"})
    _, rasters, targets = box()
    rasters["roof"] = FacadeRaster((image, valid, grid))
    m = build_model(b, rasters)
    parts = [s for s in m.surfaces if s.kind == "roof"]
    tex = next(s for s in parts if s.texture is not None)
    assert sum(s.area_m2 for s in parts) == pytest.approx(96)
    assert m.roof["textured_share"] == pytest.approx((12 * (7.2 - 0.9)) / 96)  # N from 0.9 to 7.2
    XY = np.array(list(targets["south"].values()))
    P = np.column_stack([XY[:, 0], XY[:, 1] + 1.0, np.full(len(XY), HEIGHT)])
    inside = (P[:, 1] < 8) & (P[:, 0] < 12)
    assert target_errors_gsd(tex, P[inside]).max() < 0.5


def test_rasters_from_geotiff_match_arrays(tmp_path):
    building, rasters, targets = box()
    files = {}
    for seed, fid in enumerate(IDS):
        image, valid, grid, _ = make_raster(fid, seed)
        files[fid] = FacadeRaster(write_geotiff(tmp_path / f"{fid}.tif", grid, image, valid))
    for max_px in (8192, 200):
        a = build_model(building, rasters, max_px)
        b = build_model(building, files, max_px)
        for sa, sb in zip(a.surfaces, b.surfaces):
            assert sa.name == sb.name
            np.testing.assert_allclose(sa.vertices, sb.vertices)
            if sa.texture is not None:
                np.testing.assert_allclose(sa.uv, sb.uv)
                diff = np.abs(sa.texture.image.astype(int) - sb.texture.image.astype(int))
                # full resolution: identical; reduced: GDAL's and OpenCV's area averages agree closely
                assert diff.max() <= (0 if max_px == 8192 else 40) and diff.mean() < 1.0, (fid, max_px)
    with pytest.raises(Exception, match="cannot read"):
        FacadeRaster(tmp_path / "nope.tif")


# ---- surveyed walls -------------------------------------------------------------------
E0, N0, H0, THETA = 500123.4, 5200456.7, 212.3, math.radians(30)
R = np.array([[math.cos(THETA), -math.sin(THETA)], [math.sin(THETA), math.cos(THETA)]])
CORNERS = np.array(FOOTPRINT) @ R.T + [E0, N0]
SHIFT = (-0.7, 0.4)  # each facade system starts 0.7 m left of its corner and 0.4 m above the base
#: What "exactly" means for a distance computed from survey coordinates near N0 = 5.2e6 m: their
#: float64 spacing is 0.93 nm, and a gap or offset taken from them is exact to a few of those.
SURVEY_ULPS = 8 * np.spacing(N0)


def surveyed_setup(offset_south=0.0):
    """Planes and rasters of the box placed in survey coordinates; facade systems offset by SHIFT."""
    planes, rasters, truth = {}, {}, {}
    for k, fid in enumerate(IDS):
        Pi, Pj = CORNERS[k], CORNERS[(k + 1) % 4]
        t = np.append((Pj - Pi) / np.linalg.norm(Pj - Pi), 0)
        n = np.array([t[1], -t[0], 0.0])
        o = np.array([*Pi, H0 + SHIFT[1]]) + SHIFT[0] * t + (offset_south if fid == "south" else 0) * n
        planes[fid] = FacadePlane(o, t, [0, 0, 1], n)
        image, valid, grid, tg = make_raster(fid, k)
        shifted = OutputGrid(Affine.translation(-SHIFT[0], -SHIFT[1]) @ grid.transform, grid.width, grid.height)
        rasters[fid] = FacadeRaster((image, valid, shifted), plane=planes[fid])
        XY = np.array(list(tg.values()))
        truth[fid] = np.column_stack([Pi + XY[:, :1] * t[:2], H0 + XY[:, 1]])  # wall-local -> survey
    return planes, rasters, truth


def surveyed_table(footprint=None):
    t = {
        "height": HEIGHT,
        "base": H0,
        "wall": [{"facade": f, "edge": [k, (k + 1) % 4], "placement": "surveyed"} for k, f in enumerate(IDS)],
    }
    if footprint is not None:
        t["footprint"] = footprint
    return t


def test_surveyed_walls_fit_the_footprint_and_place_textures():
    planes, rasters, truth = surveyed_setup()
    b = Building.from_table(surveyed_table(), set(IDS), "survey.toml")
    m = build_model(b, rasters)
    assert m.footprint_fitted
    np.testing.assert_allclose(m.footprint, CORNERS, atol=1e-6)
    assert max(max(c["gap_base_m"], c["gap_top_m"]) for c in m.closure) < 1e-6
    assert m.origin[0] > 5e5 and m.origin[1] > 5e6 and m.origin[2] == H0  # large: a local origin
    for fid in IDS:
        parts = [s for s in m.surfaces if s.group == fid]
        assert sum(s.area_m2 for s in parts) == pytest.approx((12 if fid in ("south", "north") else 8) * HEIGHT)
        z = np.vstack([s.vertices for s in parts])[:, 2]
        assert z.min() == pytest.approx(H0) and z.max() == pytest.approx(H0 + HEIGHT)
        assert target_errors_gsd(textured(m, fid), truth[fid]).max() < 0.5


def test_surveyed_closure_error_is_stated():
    planes, rasters, truth = surveyed_setup(offset_south=0.08)  # south wall measured 8 cm out
    b = Building.from_table(surveyed_table(CORNERS.tolist()), set(IDS), "survey.toml")
    m = build_model(b, rasters)
    gaps = {c["corner"]: c["gap_base_m"] for c in m.closure}
    assert gaps[0] == pytest.approx(0.08) and gaps[1] == pytest.approx(0.08)
    assert gaps[2] == pytest.approx(0, abs=SURVEY_ULPS) and gaps[3] == pytest.approx(0, abs=SURVEY_ULPS)
    assert any("corner 0" in w and "0.080 m" in w for w in m.warnings)
    # the texture is still where the wall was measured
    s = textured(m, "south")
    n = planes["south"].normal
    assert target_errors_gsd(s, truth["south"] + 0.08 * n).max() < 0.5
    # fitted instead: the footprint follows the measured wall, closure is zero again
    m2 = build_model(Building.from_table(surveyed_table(), set(IDS), "survey.toml"), rasters)
    d = (m2.footprint[:2] - CORNERS[:2]) @ n[:2]
    np.testing.assert_allclose(d, 0.08, atol=SURVEY_ULPS)


def test_surveyed_wall_needs_a_plane():
    _, rasters, _ = surveyed_setup()
    rasters["east"] = FacadeRaster((np.zeros((10, 10, 3), np.uint8), None, rasters["east"].grid.window(0, 0, 10, 10)))
    b = Building.from_table(surveyed_table(CORNERS.tolist()), set(IDS), "survey.toml")
    with pytest.raises(SettingsError, match="facade 'east'.*no surveyed plane"):
        build_model(b, rasters)
    roofish = FacadePlane([0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1])
    rasters["east"] = FacadeRaster(rasters["south"]._array + (rasters["south"].grid,), plane=roofish)
    with pytest.raises(SettingsError, match="inclined 0 deg"):
        build_model(b, rasters)


def test_parallel_surveyed_walls_cannot_make_a_corner():
    planes, rasters, _ = surveyed_setup()
    rasters["east"] = FacadeRaster(rasters["east"]._array + (rasters["east"].grid,), plane=planes["south"])
    with pytest.raises(SettingsError, match="nearly parallel"):
        build_model(Building.from_table(surveyed_table(), set(IDS), "survey.toml"), rasters)


def test_surveyed_plane_facing_inwards_is_placed_and_turned_out():
    """A plane whose X runs the other way (normal inwards): the raster, rectified in that
    mirrored system, still lands point for point where it was measured, and the wall
    faces outwards."""
    planes, rasters, truth = surveyed_setup()
    p = planes["south"]
    flipped = FacadePlane(p.origin, -p.x_axis, p.y_axis, -p.normal)
    image, valid = rasters["south"]._array
    g = rasters["south"].grid
    x0, y0, x1, y1 = g.extent
    grid = OutputGrid(Affine.translation(-x1, y1) @ Affine.scale(GSD, -GSD), g.width, g.height)
    rasters["south"] = FacadeRaster((image[:, ::-1].copy(), valid[:, ::-1].copy(), grid), plane=flipped)
    m = build_model(Building.from_table(surveyed_table(CORNERS.tolist()), set(IDS), "survey.toml"), rasters)
    assert any("faces into the building" in w for w in m.warnings)
    s = textured(m, "south")
    np.testing.assert_allclose(s.normal, p.normal)
    tri = s.vertices[s.triangles]
    assert (np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) @ p.normal > 0).all()
    assert target_errors_gsd(s, truth["south"]).max() < 0.5


def test_reader_dtypes_grey_and_nan():
    """uint16, float [0, 1] and grey rasters give the same texture as uint8; NaN is no photo."""
    image, valid, grid, _ = make_raster("east")
    b = Building.from_table(box_table(wall=[{"facade": "east", "edge": [1, 2]}]), set(IDS), "d.toml")
    ref = textured(build_model(b, {"east": (image, valid, grid)}), "east").texture.image.astype(int)
    f = image.astype(np.float32) / 255
    f[~valid] = np.nan
    for variant, vmask, max_px in (
        ((image.astype(np.uint16) * 257), valid, 8192),
        (f, None, 8192),
        (image, valid, 100),
    ):
        m = build_model(b, {"east": (variant, vmask, grid)}, max_px)
        tex = textured(m, "east").texture.image.astype(int)
        if max_px == 8192:
            assert np.abs(tex - ref).max() <= 1
        else:
            small = cv2.resize(ref.astype(np.uint8), tex.shape[1::-1], interpolation=cv2.INTER_AREA)
            assert np.abs(tex - small).mean() < 2
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    tex = textured(build_model(b, {"east": (grey, valid, grid)}), "east").texture.image
    assert tex.shape[2] == 3 and (tex[..., 0] == tex[..., 2]).all()
    assert (tex[:20, -40:] == GREY_BGR).all()


def test_raster_that_misses_its_wall_leaves_it_grey():
    t = box_table(wall=[{"facade": "south", "edge": [0, 1], "x_offset": 100.0}])
    _, rasters, _ = box()
    m = build_model(Building.from_table(t, set(IDS), "x.toml"), rasters)
    row = next(w for w in m.walls if w["name"] == "south")
    assert row["textured_share"] == 0 and "does not overlap" in row["note"]
    assert all(s.texture is None for s in m.surfaces)
