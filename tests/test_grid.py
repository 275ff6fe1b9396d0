"""rectify.grid: output raster grid (corner convention) and the automatic extent."""

from __future__ import annotations

import numpy as np
import pytest
from affine import Affine

from rectify import synthetic
from rectify.errors import SettingsError
from rectify.grid import DEFAULT_MAX_PIXELS, OutputGrid, auto_extent
from rectify.homography import ProjectiveTransform
from rectify.surface import PlaneSurface


def test_from_extent_edges_on_bounds():
    g = OutputGrid.from_extent(2.0, 1.0, 12.0, 6.0, 0.01)
    assert (g.width, g.height) == (1000, 500)
    assert g.extent == pytest.approx((2.0, 1.0, 12.0, 6.0), abs=1e-12)
    assert g.gsd == 0.01 and g.shape == (500, 1000)
    assert g.transform == Affine.translation(2.0, 6.0) @ Affine.scale(0.01, -0.01)
    # corner of pixel (0, 0) is (X0, Y1); its centre half a pixel in
    assert g.transform @ (0, 0) == (2.0, 6.0)
    X, Y = g.pixel_centres(slice(0, 2), slice(0, 3))
    np.testing.assert_allclose(X, [[2.005, 2.015, 2.025]] * 2)
    np.testing.assert_allclose(Y, [[5.995] * 3, [5.985] * 3])
    assert g.world_file_transform @ (0, 0) == pytest.approx((2.005, 5.995))
    # bottom-right pixel centre and the (col, row) inverse
    X, Y = g.pixel_centres(slice(-1, None), slice(-1, None))
    assert (X[0, 0], Y[0, 0]) == pytest.approx((11.995, 1.005))
    np.testing.assert_allclose(g.xy_to_colrow([[11.995, 1.005], [2.005, 5.995]]), [[999, 499], [0, 0]], atol=1e-9)


def test_floating_point_extent_is_still_whole():
    # 0.3 / 0.1 is 2.9999999999999996 in floating point: still 3 pixels, not 4.
    g = OutputGrid.from_extent(0.0, 0.0, 0.3, 0.7, 0.1)
    assert (g.width, g.height) == (3, 7)


def test_fractional_extent_enlarges_right_and_bottom():
    g = OutputGrid.from_extent(0.0, 0.0, 1.005, 0.503, 0.01)
    assert (g.width, g.height) == (101, 51)
    x0, y0, x1, y1 = g.extent
    assert x0 == 0.0 and y1 == 0.503  # the left and top edges stay put
    assert x1 == pytest.approx(1.01) and y0 == pytest.approx(0.503 - 0.51)
    assert x1 >= 1.005 and y0 <= 0.0  # it covers what was asked


@pytest.mark.parametrize("bounds", [(0, 0, 0, 1), (0, 0, 1, 0), (1, 0, 0, 1), (0, 1, 1, 0)])
def test_zero_or_negative_area_refused(bounds):
    with pytest.raises(SettingsError, match="zero or negative area"):
        OutputGrid.from_extent(*bounds, 0.01)


@pytest.mark.parametrize("gsd", [0.0, -0.01, float("nan"), float("inf")])
def test_bad_gsd_refused(gsd):
    with pytest.raises(SettingsError):
        OutputGrid.from_extent(0, 0, 10, 10, gsd)


def test_absurd_size_refused_unless_forced():
    # 10 m x 10 m at 0.1 mm (a GSD typed in mm instead of m) = 10 gigapixels
    with pytest.raises(SettingsError) as err:
        OutputGrid.from_extent(0, 0, 10, 10, 0.0001)
    msg = str(err.value)
    assert "100000x100000" in msg and f"{DEFAULT_MAX_PIXELS / 1e6:.0f} megapixels" in msg
    assert "--force" in msg and "larger GSD" in msg
    g = OutputGrid.from_extent(0, 0, 10, 10, 0.0001, force=True)  # no pixels are allocated
    assert g.width == 100_000
    with pytest.raises(SettingsError):
        OutputGrid.from_extent(0, 0, 1, 1, 0.01, max_pixels=1000)


def test_grid_validates_itself():
    with pytest.raises(SettingsError):
        OutputGrid(Affine.translation(0, 1) @ Affine.scale(0.01, 0.01), 10, 10)  # south-up
    with pytest.raises(SettingsError):
        OutputGrid(Affine.translation(0, 1) @ Affine.scale(0.01, -0.02), 10, 10)  # not square
    with pytest.raises(SettingsError):
        OutputGrid(Affine.scale(0.01, -0.01), 0, 10)
    w = OutputGrid.from_extent(0, 0, 1, 1, 0.01).window(10, 20, 5, 6)
    assert w.transform @ (0, 0) == pytest.approx((0.2, 0.9)) and w.shape == (5, 6)


# ---- automatic extent --------------------------------------------------------------------


def _transform(shot):
    return ProjectiveTransform(shot.homography_px_to_m())


def test_auto_extent_clips_to_control_plus_margin():
    tex, shot = synthetic.frontal_scene(12, 8, image_size=(400, 300), distortion="moderate", fill=0.7)
    # the photo sees beyond the facade; the control points span [1, 11] x [1, 7]
    ctrl = np.array([[1, 1], [11, 1], [11, 7], [1, 7]], float)
    ext = auto_extent(PlaneSurface(_transform(shot)), shot.camera, ctrl, margin=0.05)
    assert ext == pytest.approx((1 - 0.5, 1 - 0.5, 11 + 0.5, 7 + 0.5), abs=1e-9)  # 5 % of 10 m
    ext = auto_extent(PlaneSurface(_transform(shot)), shot.camera, ctrl, margin_m=0.2)
    assert ext == pytest.approx((0.8, 0.8, 11.2, 7.2), abs=1e-9)


def test_auto_extent_clips_to_what_the_photo_sees():
    # fill > 1: the photo shows only the middle of the facade; control points lie beyond it.
    tex, shot = synthetic.frontal_scene(12, 8, image_size=(400, 300), distortion="moderate", fill=1.6)
    ctrl = np.array([[0, 0], [12, 0], [12, 8], [0, 8]], float)
    x0, y0, x1, y1 = auto_extent(PlaneSurface(_transform(shot)), shot.camera, ctrl)
    # independent reference: the facade points of the photo's outer edge, by ray tracing
    w, h = shot.camera.width, shot.camera.height
    t = np.linspace(0, 1, 200)
    border = np.vstack(
        [
            np.column_stack([t * w - 0.5, np.full_like(t, -0.5)]),
            np.column_stack([t * w - 0.5, np.full_like(t, h - 0.5)]),
            np.column_stack([np.full_like(t, -0.5), t * h - 0.5]),
            np.column_stack([np.full_like(t, w - 0.5), t * h - 0.5]),
        ]
    )
    XY, hit = shot.photo_to_facade(border)
    assert hit.all()
    assert (x0, y0, x1, y1) == pytest.approx((*XY.min(axis=0), *XY.max(axis=0)), abs=0.01)
    assert 0 < x0 < x1 < 12 and 0 < y0 < y1 < 8


def test_auto_extent_never_reaches_the_horizon():
    # Looking along the facade: the facade's horizon crosses the photo.
    cam = synthetic.make_camera(400, 300, fx=200.0)
    shot = synthetic.SyntheticShot.from_angles(cam, C=(0.0, 1.5, 4.0), yaw_deg=70.0)
    T = _transform(shot)
    corners = np.array([[-0.5, -0.5], [399.5, -0.5], [399.5, 299.5], [-0.5, 299.5]])
    assert not T.in_front(corners).all(), "test set-up: the horizon must cross the photo"
    ctrl = np.array([[2.0, 0.5], [8.0, 0.5], [8.0, 3.0], [2.0, 3.0]])
    uv, front = shot.project(ctrl)
    assert front.all() and (uv >= 0).all() and (uv[:, 0] < 400).all() and (uv[:, 1] < 300).all()
    ext = auto_extent(PlaneSurface(T), cam, ctrl, margin=0.1)
    assert np.all(np.isfinite(ext))
    x0, y0, x1, y1 = ext
    # bounded by the control box + 0.6 m, and the far side (+X, toward the horizon) reaches it
    assert x0 >= 2.0 - 0.6 - 1e-9 and x1 == pytest.approx(8.6) and y0 >= -0.1 - 1e-9 and y1 <= 3.6 + 1e-9
    assert x1 > x0 and y1 > y0


def test_auto_extent_refuses_a_photo_that_does_not_see_the_points():
    tex, shot = synthetic.frontal_scene(12, 8, image_size=(400, 300), distortion="none", fill=0.7)
    with pytest.raises(SettingsError, match="--extent"):
        auto_extent(PlaneSurface(_transform(shot)), shot.camera, np.array([[100.0, 100.0], [110.0, 105.0]]))


@pytest.mark.parametrize("factor", [1, 2, 7, 1024])
def test_coarsened_grid_keeps_the_corner_and_covers_the_extent(factor):
    g = OutputGrid.from_extent(13.786, 1.684, 36.150, 18.920, 0.00311)
    c = g.coarsened(factor)
    assert c.gsd == pytest.approx(factor * g.gsd, rel=1e-12)
    assert (c.transform.c, c.transform.f) == (g.transform.c, g.transform.f)
    assert c.width == -(-g.width // factor) and c.height == -(-g.height // factor)
    x0, y0, x1, y1 = c.extent
    gx0, gy0, gx1, gy1 = g.extent
    assert x0 == gx0 and y1 == gy1 and gx1 <= x1 < gx1 + factor * g.gsd and gy0 - factor * g.gsd < y0 <= gy0
    # the centre of coarse pixel (0, 0) is the centre of the first factor x factor block
    X, Y = c.pixel_centres(rows=slice(0, 1), cols=slice(0, 1))
    assert (X[0, 0], Y[0, 0]) == pytest.approx((gx0 + factor * g.gsd / 2, gy1 - factor * g.gsd / 2))


@pytest.mark.parametrize("factor", [0, -2, 1.5, True])
def test_coarsened_refuses_a_factor_that_is_not_a_whole_number(factor):
    with pytest.raises(SettingsError, match="coarsening factor"):
        OutputGrid.from_extent(0, 0, 1, 1, 0.1).coarsened(factor)


def test_the_size_refusal_gives_short_pixel_counts():
    """A stray point 1e300 m away once gave a 729-byte line of 600-digit counts."""
    with pytest.raises(SettingsError) as err:
        OutputGrid.from_extent(0, 0, 1e300, 1e300, 0.02)
    msg = str(err.value)
    assert "5e+301x5e+301 = 2.5e+603 px" not in msg  # the product overflows a float: no digits of it
    assert "5e+301x5e+301" in msg and len(msg) < 200, msg
    with pytest.raises(SettingsError) as err:
        OutputGrid.from_extent(0, 0, 1e7, 1e7, 0.001)
    assert "10000000000x10000000000 = 1e+20 px" not in str(err.value)
    assert "1e+10x1e+10 = 1e+20 px" in str(err.value), str(err.value)


@pytest.mark.parametrize("force", [False, True])
def test_a_grid_of_more_pixels_than_a_float_holds_is_refused_even_forced(force):
    with pytest.raises(SettingsError, match=r"output of inf x 1 px at GSD 1e-300 m: too large for any raster") as err:
        OutputGrid.from_extent(0, 0, 1e9, 1e-300, 1e-300, force=force)  # 1e309 px: a float's inf
    assert len(str(err.value)) < 200
