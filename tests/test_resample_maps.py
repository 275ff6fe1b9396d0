"""rectify.resample.resampler: source maps interpolated from coarse nodes, against the exact float64 chain.

Every test compares every pixel of every tile of its grid with ``Resampler.source_points``
(float64, camera.distort), the maps brought back from the level they address to
full-resolution photo pixels: the error stays under ``map_tolerance`` and the validity mask
is the chain's, pixel for pixel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from affine import Affine
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rectify import synthetic
from rectify.camera import BrownCamera
from rectify.grid import OutputGrid, auto_extent
from rectify.homography import ProjectiveTransform
from rectify.resample.resampler import MAP_TOLERANCE, NODE_SPACINGS, Resampler
from rectify.surface import PlaneSurface

# The bench camera (bench/bench_image.py): Huawei P20 Pro of the method paper, off-centre
# principal point, Agisoft P1 P2 as OpenCV p1 p2.
P20_BENCH = dict(
    width=7296,
    height=5472,
    fx=9700.0,
    fy=9700.0,
    cx=3797.32,
    cy=2783.57,
    k1=0.139159,
    k2=-0.722893,
    k3=-1.369630,
    p1=-0.000434,
    p2=0.001312,
)


def all_pixels(h, w, row0=0, col0=0):
    C, R = np.meshgrid(np.arange(col0, col0 + w), np.arange(row0, row0 + h))
    return np.column_stack([C.ravel(), R.ravel()]).astype(np.float64)


def check_grid(rs: Resampler, tile: int = 1024, tolerance: float = MAP_TOLERANCE) -> tuple[float, dict]:
    """(largest map error in full-resolution photo pixels over every valid pixel of every
    tile, {node spacing: number of tiles}); asserts the masks equal the exact chain's."""
    (wl, hl), (w, h) = rs.source_size, rs.photo_size
    sx, sy = wl / w, hl / h  # level = (raw + 0.5) s - 0.5 (decoded_scale 1)
    worst, spacings = 0.0, {}
    for row0, col0, th, tw in rs.windows(tile):
        map_u, map_v, valid = rs.maps(row0, col0, th, tw)
        s = rs.node_spacings[(row0, col0)]
        assert rs.node_spacing(row0, col0, th, tw)[0] == s
        spacings[s] = spacings.get(s, 0) + 1
        uv, ok = rs.source_points(all_pixels(th, tw, row0, col0))
        assert np.array_equal(valid.ravel() > 0, ok), f"tile {row0},{col0} (s = {s}): mask differs"
        if ok.any():
            u = (map_u.ravel()[ok].astype(np.float64) + 0.5) / sx - 0.5
            v = (map_v.ravel()[ok].astype(np.float64) + 0.5) / sy - 0.5
            err = float(np.hypot(u - uv[ok, 0], v - uv[ok, 1]).max())
            bound = rs.node_spacing(row0, col0, th, tw)[1] if s > 1 else 1e-3
            assert err < bound, f"tile {row0},{col0} (s = {s}): {err:.2e} px over its bound {bound:.2e}"
            worst = max(worst, err)
    assert worst < max(tolerance, 1e-3)
    return worst, spacings


def bench_scene():
    """bench/bench_image.py's scene(): 25 degrees oblique to a 30 m x 20 m facade, the grid
    over what the photo sees within its 9 control points at about the photo's GSD
    (7191 x 5542 px)."""
    cam = BrownCamera(**P20_BENCH)
    shot = synthetic.SyntheticShot.from_angles(cam, C=(10.0, 8.0, 30.0), yaw_deg=25.0, pitch_deg=3.0)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    frac = np.array([(fu, fv) for fu in (0.1, 0.5, 0.9) for fv in (0.1, 0.5, 0.9)])
    ctrl = transform(cam.undistort(frac * [cam.width, cam.height]))
    x0, y0, x1, y1 = auto_extent(PlaneSurface(transform), cam, ctrl, margin=0.0)
    gsd = round(float(np.sqrt((x1 - x0) * (y1 - y0) / (cam.width * cam.height))), 5)
    return cam, transform, OutputGrid.from_extent(x0, y0, x1, y1, gsd)


def test_bench_camera_whole_grid_within_tolerance():
    cam, transform, grid = bench_scene()
    rs = Resampler(np.zeros((cam.height, cam.width), np.uint8), cam, PlaneSurface(transform), grid, antialias="off")
    worst, spacings = check_grid(rs)
    print(f"bench grid {grid.width}x{grid.height}: max map error {worst:.2e} px, spacings {spacings}")
    assert 1 not in spacings and max(spacings) >= 8  # every tile interpolated, coarsely


def test_strong_distortion_near_its_fold():
    # g(r) = r (1 - 0.3 r^2) folds at r = 1.054; the photo's corners reach r = 1.0. The grid
    # (the photo's top-right quarter and far beyond, at two output pixels per photo pixel)
    # runs from the photo's centre region across its edge to beyond the fold.
    cam = BrownCamera(width=1600, height=1200, fx=800.0, fy=800.0, cx=799.5, cy=599.5, k1=-0.3)
    assert 1.0 < cam.invertible_radius < 1.1
    shot = synthetic.SyntheticShot.from_angles(cam, C=(0.0, 0.0, 2.0), yaw_deg=5.0)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    grid = OutputGrid.from_extent(0.8, 0.4, 3.2, 2.6, 0.00125)  # 1920 x 1760
    rs = Resampler(np.zeros((1200, 1600), np.uint8), cam, PlaneSurface(transform), grid, antialias="off")
    folded = ~cam.valid_undistorted(transform.inverse(np.array([[3.1, 2.5]])))
    assert folded.all(), "test set-up: the grid's far corner lies beyond the fold"
    worst, spacings = check_grid(rs, tile=512)
    print(f"k1 = -0.3: max map error {worst:.2e} px, spacings {spacings}")
    assert spacings.get(1, 0) > 0 and sum(n for s, n in spacings.items() if s > 1) > 0


def test_oblique_view():
    # 50 degrees along the facade: from 2 m to 35 m away, the GSD changes tenfold.
    cam = synthetic.make_camera(2000, 1500, 1800.0, distortion="strong")
    shot = synthetic.SyntheticShot.from_angles(cam, C=(0.0, 1.5, 6.0), yaw_deg=50.0)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    corners = transform(cam.undistort(np.array([[100.0, 100.0], [1900.0, 100.0], [1900.0, 1400.0], [100.0, 1400.0]])))
    (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
    grid = OutputGrid.from_extent(x0, y0, x1, y1, (x1 - x0) / 1800)
    rs = Resampler(np.zeros((1500, 2000), np.uint8), cam, PlaneSurface(transform), grid, antialias="off")
    fp = rs.footprint()
    assert fp.max() > 10 * fp.min(), "test set-up: a strongly oblique view"
    worst, spacings = check_grid(rs, tile=512)
    print(f"oblique: max map error {worst:.2e} px, spacings {spacings}")
    assert 1 in spacings and max(spacings) > 1  # the spacing follows the curvature


def test_affine_maps_are_interpolated_at_the_coarsest_spacing_exactly():
    # No camera, an affine transform: the map is linear, bilinear interpolation is exact, so
    # any misplaced node (half a pixel off, or a clamped border) would show as a ~0.5 px error.
    photo = np.zeros((3000, 4000), np.uint8)
    A = np.array([[0.0021, 0.0003, 1.0], [0.0002, -0.0019, 8.0], [0.0, 0.0, 1.0]])  # px -> m
    transform = ProjectiveTransform(A)
    grid = OutputGrid(Affine.translation(1.3, 7.9) @ Affine.scale(0.0023, -0.0023), 3000, 2100)
    rs = Resampler(photo, None, PlaneSurface(transform), grid, antialias="off")
    worst, spacings = check_grid(rs, tile=1000)
    assert set(spacings) == {max(NODE_SPACINGS)}
    assert worst < 1e-3, worst  # float32 rounding only


def test_interpolation_refused_where_it_cannot_meet_the_tolerance():
    cam, transform, grid = bench_scene()
    photo = np.zeros((cam.height, cam.width), np.uint8)
    # a tolerance below float32 rounding: every tile exact
    rs = Resampler(photo, cam, PlaneSurface(transform), grid, antialias="off", map_tolerance=1e-5)
    assert rs.node_spacing(2048, 2048, 1024, 1024) == (1, 0.0)
    # an output 60x coarser than the photo without antialiasing: the map's curvature per
    # output pixel is 3600x larger, beyond what even 2-pixel nodes interpolate within 0.01 px
    coarse = OutputGrid.from_extent(*grid.extent, grid.gsd * 60)
    rs = Resampler(photo, cam, PlaneSurface(transform), coarse, antialias="off")
    assert rs.node_spacing(0, 0, coarse.height, coarse.width)[0] == 1
    check_grid(rs, tile=coarse.width)
    # a tile across the facade's horizon (W = 0 inside it): exact, and nodata behind
    side = synthetic.make_camera(1200, 800, 700.0, distortion="moderate")
    shot = synthetic.SyntheticShot.from_angles(side, C=(0.0, 1.5, 4.0), yaw_deg=75.0)
    along = ProjectiveTransform(shot.homography_px_to_m())
    far = OutputGrid.from_extent(-80, -20, 80, 20, 0.1)
    rs = Resampler(np.zeros((800, 1200), np.uint8), side, PlaneSurface(along), far, antialias="off")
    _, spacings = check_grid(rs, tile=256)
    assert spacings.get(1, 0) > 0


def test_antialiased_level_error_in_full_resolution_pixels():
    # With a reduced level the maps address it; the bound holds in full-resolution photo
    # pixels, so that an output pixel covering L photo pixels gets an L-times finer budget
    # per output pixel for a map curvature L^2 times larger: finer nodes, or exact.
    cam, transform, grid = bench_scene()
    coarse = OutputGrid.from_extent(*grid.extent, grid.gsd * 4)
    rs = Resampler(np.zeros((cam.height, cam.width), np.uint8), cam, PlaneSurface(transform), coarse)
    assert rs.level_factor > 2
    worst, spacings = check_grid(rs)
    assert max(spacings) < 8 and worst < MAP_TOLERANCE


def test_map_tolerance_checked():
    cam, transform, grid = bench_scene()
    photo = np.zeros((cam.height, cam.width), np.uint8)
    from rectify.errors import SettingsError

    for bad in (-0.1, 1.5, math.nan, "0.01"):
        with pytest.raises(SettingsError, match="map_tolerance"):
            Resampler(photo, cam, PlaneSurface(transform), grid, antialias="off", map_tolerance=bad)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    k1=st.floats(-0.3, 0.2),
    k2=st.floats(-0.3, 0.3),
    k3=st.floats(-0.5, 0.5),
    p1=st.floats(-0.002, 0.002),
    p2=st.floats(-0.002, 0.002),
    f=st.floats(500.0, 2500.0),
    yaw=st.floats(-60.0, 60.0),
    pitch=st.floats(-30.0, 30.0),
    dist=st.floats(2.0, 20.0),
    zoom=st.floats(0.3, 3.0),
)
def test_random_cameras_and_views(k1, k2, k3, p1, p2, f, yaw, pitch, dist, zoom):
    cam = BrownCamera(width=1200, height=900, fx=f, fy=f, cx=611.0, cy=441.0, k1=k1, k2=k2, k3=k3, p1=p1, p2=p2)
    shot = synthetic.SyntheticShot.from_angles(cam, C=(0.0, 0.0, dist), yaw_deg=yaw, pitch_deg=pitch)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    centre = transform(np.array([[611.0, 441.0]]))[0]
    gsd = dist / f * zoom  # about `zoom` photo pixels per output pixel
    half = 350 * gsd
    grid = OutputGrid.from_extent(
        centre[0] - 1.3 * half, centre[1] - half, centre[0] + 1.3 * half, centre[1] + half, gsd
    )
    rs = Resampler(np.zeros((900, 1200), np.uint8), cam, PlaneSurface(transform), grid, antialias="off")
    check_grid(rs, tile=320)


def test_maps_kept_by_the_caller_are_never_overwritten():
    # maps() reuses its arrays only once the caller has let go of them
    cam, transform, grid = bench_scene()
    rs = Resampler(np.zeros((cam.height, cam.width), np.uint8), cam, PlaneSurface(transform), grid, antialias="off")
    first = rs.maps(0, 0, 1024, 1024)
    kept = [a.copy() for a in first]
    for row0, col0 in ((1024, 1024), (0, 0), (2048, 0)):
        later = rs.maps(row0, col0, 1024, 1024)
        assert not any(np.shares_memory(a, b) for a in first for b in later)
    assert all(np.array_equal(a, b) for a, b in zip(first, kept))
    again = rs.maps(0, 0, 1024, 1024)
    assert all(np.array_equal(a, b) for a, b in zip(again, kept))
