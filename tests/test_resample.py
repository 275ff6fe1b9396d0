"""rectify.resample.resampler: the one resampling, its fused map, nodata masks, antialiasing."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest
from affine import Affine

from rectify import synthetic
from rectify.camera import BrownCamera
from rectify.errors import ImageError, SettingsError
from rectify.grid import OutputGrid
from rectify.homography import ProjectiveTransform
from rectify.resample.resampler import (
    DEFAULT_INTERPOLATION,
    MAP_TOLERANCE,
    Resampler,
    rectify_array,
    rectify_tiles,
)
from rectify.surface import PlaneSurface

DATA = Path(__file__).parent / "data"

# Huawei P20 Pro of the method paper's Table 1 (Agisoft P1, P2 used as OpenCV p1, p2 here).
P20 = dict(
    width=7296,
    height=5472,
    fx=9700.0,
    fy=9700.0,
    cx=3647.5,
    cy=2735.5,
    k1=0.139159,
    k2=-0.722893,
    k3=-1.369630,
    p1=-0.000434,
    p2=0.001312,
)


def ncc(a, b, mask):
    a = a[mask].astype(np.float64).ravel()
    b = b[mask].astype(np.float64).ravel()
    a -= a.mean()
    b -= b.mean()
    return float(a @ b / np.sqrt((a @ a) * (b @ b)))


def all_pixels(h, w, row0=0, col0=0):
    C, R = np.meshgrid(np.arange(col0, col0 + w), np.arange(row0, row0 + h))
    return np.column_stack([C.ravel(), R.ravel()]).astype(np.float64)


@pytest.fixture(scope="module")
def scene():
    """A 640x480 photo of a 4 m x 3 m facade with targets, 30 degrees oblique, strong distortion."""
    tex, shot = synthetic.oblique_scene(
        yaw_deg=30, width_m=4, height_m=3, image_size=(640, 480), distortion="strong", target_radius_m=0.12
    )
    photo = shot.render(tex, supersample=2)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    gsd = 2 / tex.px_per_m  # 2 texture pixels: about the photo's GSD at the facade centre
    grid = OutputGrid.from_extent(0, 0, tex.width_m, tex.height_m, gsd)
    return tex, shot, photo, transform, grid


def texture_truth(tex, grid):
    """The true texture at the output grid: each output pixel the mean of the k x k texture
    pixels it covers (the grid's corner is on the texture's, GSD = k texture pixels)."""
    k = grid.gsd * tex.px_per_m
    assert abs(k - round(k)) < 1e-9 and grid.transform.c == 0 and grid.transform.f == tex.height_m
    k = int(round(k))
    h, w = tex.image.shape[:2]
    img = cv2.copyMakeBorder(tex.image, 0, -(-h // k) * k - h, 0, -(-w // k) * k - w, cv2.BORDER_REPLICATE)
    small = cv2.resize(img, (img.shape[1] // k, img.shape[0] // k), interpolation=cv2.INTER_AREA)
    return small[: grid.height, : grid.width]


# ---- the fused map ------------------------------------------------------------------------


@pytest.mark.parametrize("tolerance, bound", [(0.0, 1e-3), (MAP_TOLERANCE, MAP_TOLERANCE)])
def test_fused_map_matches_numpy_chain_on_40mp_photo(tolerance, bound):
    """Exact maps (map_tolerance 0) within float32 rounding; the default maps, interpolated
    from nodes, within MAP_TOLERANCE."""
    cam = BrownCamera(**P20, name="huawei-p20-pro")
    shot = synthetic.SyntheticShot.look_at(cam, C=(2.0, 1.0, 12.0), target=(4.5, 3.0))
    transform = ProjectiveTransform(shot.homography_px_to_m())
    grid = OutputGrid.from_extent(-1.0, -1.0, 9.0, 7.0, 0.002)  # 5000 x 4000
    photo = np.zeros((cam.height, cam.width), np.uint8)  # maps only: no pixels needed
    rs = Resampler(photo, cam, PlaneSurface(transform), grid, antialias="off", map_tolerance=tolerance)
    assert rs.opencv_model
    worst = 0.0
    w, h = cam.width, cam.height
    # first tile, an interior tile, and the partial tiles at the right and bottom edges
    for row0, col0, th, tw in [
        (0, 0, 1024, 1024),
        (2048, 2048, 1024, 1024),
        (3072, 4096, 928, 904),
        (0, 4096, 1024, 904),
    ]:
        map_u, map_v, valid = rs.maps(row0, col0, th, tw)
        # independent chain: pixel centres -> H^-1 -> Brown forward model, float64
        X, Y = grid.pixel_centres(slice(row0, row0 + th), slice(col0, col0 + tw))
        uv_u = transform.inverse(np.column_stack([X.ravel(), Y.ravel()]))
        uv = cam.distort(uv_u)
        ok = (
            cam.valid_undistorted(uv_u)
            & (uv[:, 0] >= -0.5)
            & (uv[:, 0] <= w - 0.5)
            & (uv[:, 1] >= -0.5)
            & (uv[:, 1] <= h - 0.5)
        )
        assert ok.sum() > 0.3 * ok.size
        err = np.hypot(map_u.ravel()[ok] - uv[ok, 0], map_v.ravel()[ok] - uv[ok, 1])
        worst = max(worst, float(err.max()))
        # validity agrees except within float32 rounding of the photo edge
        edge = (np.minimum(np.abs(uv[:, 0] + 0.5), np.abs(uv[:, 0] - (w - 0.5))) < 1e-3) | (
            np.minimum(np.abs(uv[:, 1] + 0.5), np.abs(uv[:, 1] - (h - 0.5))) < 1e-3
        )
        assert np.array_equal((valid.ravel() > 0)[~edge], ok[~edge])
    print(f"fused map: max deviation {worst:.2e} px")
    # float32 maps: beyond 4096 px (the P20 is 7296 px wide) a float32 step is 4.9e-4 px, so
    # rounding alone reaches 2.4e-4 px (3.5e-4 px seen); 1e-3 px is two steps, far below 0.1 px.
    assert worst < bound, f"fused map deviates {worst:.2e} px from camera.distort(H^-1(XY))"
    spacings = set(rs.node_spacings.values())
    assert spacings == {1} if tolerance == 0 else max(spacings) > 1, spacings


def test_numpy_path_for_k4_and_skew_matches_chain_and_opencv():
    cam = synthetic.make_camera(320, 240, 300.0, distortion="moderate")
    shot = synthetic.SyntheticShot.from_angles(cam, C=(2.0, 1.5, 5.0), yaw_deg=10)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    grid = OutputGrid.from_extent(-1, -1, 5, 4, 0.02)
    photo = np.zeros((240, 320), np.uint8)
    fast = Resampler(photo, cam, PlaneSurface(transform), grid, antialias="off", map_tolerance=0)
    slow = Resampler(photo, cam, PlaneSurface(transform), grid, antialias="off", map_tolerance=0)
    slow.opencv_model = False  # force the numpy path
    a, b = fast.maps(10, 20, 100, 150), slow.maps(10, 20, 100, 150)
    np.testing.assert_allclose(a[0], b[0], atol=1e-3)
    np.testing.assert_allclose(a[1], b[1], atol=1e-3)
    assert np.array_equal(a[2], b[2])

    odd = dataclasses.replace(cam, k4=0.01, skew=0.8)
    uv, ok = Resampler(photo, odd, PlaneSurface(transform), grid).source_points(all_pixels(grid.height, grid.width))
    assert ok.any()
    for tolerance, bound in ((0.0, 1e-3), (MAP_TOLERANCE, MAP_TOLERANCE)):
        rs = Resampler(photo, odd, PlaneSurface(transform), grid, antialias="off", map_tolerance=tolerance)
        assert not rs.opencv_model
        map_u, map_v, valid = rs.maps(0, 0, grid.height, grid.width)
        assert np.abs(map_u.ravel()[ok] - uv[ok, 0]).max() < bound
        assert np.abs(map_v.ravel()[ok] - uv[ok, 1]).max() < bound
        assert np.array_equal(valid.ravel() > 0, ok)
    # the numpy path interpolates from nodes too, where the node region is inside the fold
    # and the output fine enough (here 3.3 output pixels per photo pixel)
    assert rs.node_spacings[(0, 0)] == 1  # this grid crosses the fold
    fine = OutputGrid.from_extent(-1, -1, 5, 4, 0.005)
    rs = Resampler(photo, odd, PlaneSurface(transform), fine, antialias="off")
    interpolated = 0
    for row0, col0, th, tw in rs.windows(256):
        s, bound = rs.node_spacing(row0, col0, th, tw)
        map_u, map_v, valid = rs.maps(row0, col0, th, tw)
        uv, ok = rs.source_points(all_pixels(th, tw, row0, col0))
        assert np.array_equal(valid.ravel() > 0, ok)
        if s > 1 and ok.any():
            interpolated += 1
            assert bound < MAP_TOLERANCE
            assert np.hypot(map_u.ravel() - uv[:, 0], map_v.ravel() - uv[:, 1])[ok].max() < bound
    assert interpolated > 10


def test_tiles_agree_with_the_whole(scene):
    tex, shot, photo, transform, grid = scene
    whole, valid = rectify_array(photo, shot.camera, PlaneSurface(transform), grid, tile=1024, map_tolerance=0)
    # assembling the iterator's tiles gives the array bit for bit
    assembled = np.zeros_like(whole)
    seen = np.zeros(grid.shape, bool)
    for t in rectify_tiles(photo, shot.camera, PlaneSurface(transform), grid, tile=1024, map_tolerance=0):
        assembled[t.window] = t.data
        seen[t.window] = t.valid
    assert np.array_equal(assembled, whole) and np.array_equal(seen, valid)
    # small tiles (many edges) differ at most by one float32 ulp of the map: <= 1 grey level
    small, valid_small = rectify_array(photo, shot.camera, PlaneSurface(transform), grid, tile=48, map_tolerance=0)
    assert np.array_equal(valid_small, valid)
    diff = np.abs(small.astype(int) - whole.astype(int))
    assert diff.max() <= 1 and (diff > 0).mean() < 1e-3
    # interpolated maps (the default; on this grid at one texture pixel, fine enough for
    # nodes) differ from exact ones by < MAP_TOLERANCE px: the same mask, and grey levels
    # within that shift times the photo's steepest gradient, plus rounding
    grid1 = OutputGrid.from_extent(0, 0, tex.width_m, tex.height_m, 1 / tex.px_per_m)
    exact, valid_e = rectify_array(photo, shot.camera, PlaneSurface(transform), grid1, map_tolerance=0)
    interp, valid_i = rectify_array(photo, shot.camera, PlaneSurface(transform), grid1)
    rs = Resampler(photo, shot.camera, PlaneSurface(transform), grid1)
    assert max(rs.node_spacing(*w)[0] for w in rs.windows()) > 1
    assert np.array_equal(valid_i, valid_e)
    gy, gx = np.gradient(photo.astype(float), axis=(0, 1))[:2]
    steepest = float(np.hypot(gx, gy).max())
    diff = np.abs(interp.astype(int) - exact.astype(int))
    assert diff.max() <= 2 * MAP_TOLERANCE * steepest + 1 and diff.mean() < 0.1


# ---- nodata ---------------------------------------------------------------------------------


def test_nodata_outside_the_photo_is_never_stretched_edge():
    cam = synthetic.make_camera(200, 150, 220.0, distortion="moderate")
    shot = synthetic.SyntheticShot.from_angles(cam, C=(3.0, 2.0, 4.0), yaw_deg=15)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    grid = OutputGrid.from_extent(-3, -3, 9, 7, 0.05)  # far more than the photo sees
    photo = np.full((150, 200), 50000, np.uint16)
    for interp in ("nearest", "linear", "cubic", "lanczos"):
        data, valid = rectify_array(photo, cam, PlaneSurface(transform), grid, interp, tile=64)
        assert data.dtype == np.uint16 and data.shape == grid.shape
        _, ok = Resampler(photo, cam, PlaneSurface(transform), grid, interp).source_points(all_pixels(*grid.shape))
        assert 0.1 < valid.mean() < 0.9
        assert np.array_equal(valid.ravel(), ok)
        assert np.all(data[~valid] == 0)
        assert np.all(data[valid] == 50000), f"{interp}: edge pixels darkened or stretched"


def test_behind_the_horizon_is_nodata():
    # Looking along the facade: the facade's horizon crosses the photo, and the grid reaches
    # far behind it. Facade points there map (mirrored) onto the sky part of the photo.
    cam = synthetic.make_camera(300, 200, 150.0)
    shot = synthetic.SyntheticShot.from_angles(cam, C=(0.0, 1.5, 4.0), yaw_deg=70.0)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    grid = OutputGrid.from_extent(-60, -20, 60, 20, 0.25)
    photo = np.full((200, 300), 200, np.uint8)
    data, valid = rectify_array(photo, None, PlaneSurface(transform), grid, "linear", tile=128)
    q = np.column_stack([all_pixels(*grid.shape) + 0.5, np.ones(grid.width * grid.height)])
    X = q.copy()
    X[:, :2] = np.column_stack([grid.transform.c + grid.gsd * q[:, 0], grid.transform.f - grid.gsd * q[:, 1]])
    p = X @ PlaneSurface(transform).photo_homography().T  # (s u, s v, s)
    behind = transform.front_sign * p[:, 2] < 0
    uv = p[:, :2] / p[:, 2:]
    lands = behind & (uv[:, 0] > 0) & (uv[:, 0] < 299) & (uv[:, 1] > 0) & (uv[:, 1] < 199)
    assert lands.sum() > 100, "test set-up: mirrored points must land on the photo"
    assert not valid.ravel()[behind].any()
    assert valid.any() and np.all(data[~valid] == 0)


def test_beyond_the_lens_fold_is_nodata():
    # g(r) = r (1 - 0.5 r^2) folds at r = 0.816; far beyond it it comes back into the photo.
    cam = BrownCamera(width=300, height=200, fx=120.0, fy=120.0, cx=149.5, cy=99.5, k1=-0.5)
    shot = synthetic.SyntheticShot.from_angles(cam, C=(0.0, 0.0, 1.0), yaw_deg=0.0)
    transform = ProjectiveTransform(shot.homography_px_to_m())
    grid = OutputGrid.from_extent(-3, -3, 3, 3, 0.02)
    photo = np.full((200, 300), 99, np.uint8)
    rs = Resampler(photo, cam, PlaneSurface(transform), grid, "linear", antialias="off")
    data, valid = rectify_array(photo, cam, PlaneSurface(transform), grid, "linear", tile=100, antialias="off")
    X, Y = grid.pixel_centres()
    uv_u = transform.inverse(np.column_stack([X.ravel(), Y.ravel()]))
    folded = ~cam.valid_undistorted(uv_u)
    uv = cam.distort(uv_u)
    inside = (uv[:, 0] > 0) & (uv[:, 0] < 299) & (uv[:, 1] > 0) & (uv[:, 1] < 199)
    assert (folded & inside).sum() > 100, "test set-up: folded points must land on the photo"
    assert not valid.ravel()[folded].any()
    assert np.array_equal(valid.ravel(), rs.source_points(all_pixels(*grid.shape))[1])


# ---- image quality --------------------------------------------------------------------------


def test_synthetic_targets_and_correlation_beat_two_pass(scene):
    tex, shot, photo, transform, grid = scene
    cam = shot.camera
    data, valid = rectify_array(photo, cam, PlaneSurface(transform), grid)
    assert valid.all()
    truth_xy = tex.target_xy()
    truth_px = grid.xy_to_colrow(truth_xy)
    found = synthetic.find_targets(data, truth_px, tex.target_radius_m / grid.gsd)
    err = np.hypot(*(found - truth_px).T)
    assert err.max() < 0.15, f"targets off by up to {err.max():.3f} output px"

    # the two-pass pipeline a user would write: undistort, then warp (two interpolations)
    G = np.array(
        [[grid.gsd, 0, grid.transform.c + 0.5 * grid.gsd], [0, -grid.gsd, grid.transform.f - 0.5 * grid.gsd], [0, 0, 1]]
    )
    und = cv2.undistort(photo, cam.K, cam.dist_opencv)
    two = cv2.warpPerspective(
        und,
        PlaneSurface(transform).photo_homography() @ G,
        (grid.width, grid.height),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
    )
    truth = texture_truth(tex, grid)
    inner = valid.copy()
    inner[:4], inner[-4:], inner[:, :4], inner[:, -4:] = False, False, False, False  # two-pass edges are black
    ours, theirs = ncc(data, truth, inner), ncc(two, truth, inner)
    assert ours > theirs + 0.005, (ours, theirs)
    found2 = synthetic.find_targets(two, truth_px, tex.target_radius_m / grid.gsd)
    err2 = np.hypot(*(found2 - truth_px).T)
    # both are at the ~0.03 px noise of the target finder; ours must not be worse than that
    assert np.sqrt(np.mean(err**2)) <= np.sqrt(np.mean(err2**2)) + 0.02, (err, err2)


def test_default_interpolation_is_the_measured_best(scene):
    tex, shot, photo, transform, grid = scene
    truth = texture_truth(tex, grid)
    score = {}
    for interp in ("nearest", "linear", "cubic"):
        data, valid = rectify_array(photo, shot.camera, PlaneSurface(transform), grid, interp)
        score[interp] = ncc(data, truth, valid)
    assert DEFAULT_INTERPOLATION == "cubic"
    assert score["nearest"] < score["linear"] < score["cubic"], score


def test_graffiti_real_pair():
    g1 = cv2.imread(str(DATA / "graf1.png"), cv2.IMREAD_GRAYSCALE)
    g3 = cv2.imread(str(DATA / "graf3.png"), cv2.IMREAD_GRAYSCALE)
    fs = cv2.FileStorage(str(DATA / "H1to3p.xml"), cv2.FILE_STORAGE_READ)
    H13 = fs.getNode("H13").mat()
    fs.release()
    # "facade" = graf1's pixel grid with Y up: (X, Y) = (u1, -v1), 1 unit per pixel
    F = np.diag([1.0, -1.0, 1.0])
    P = F @ np.linalg.inv(H13)  # graf3 pixel -> facade
    sign = 1 if (P[2] @ [400.0, 320.0, 1.0]) / P[2, 2] > 0 else -1
    transform = ProjectiveTransform(P, front_sign=sign)
    h, w = g1.shape
    grid = OutputGrid(Affine.translation(-0.5, 0.5) @ Affine.scale(1.0, -1.0), w, h)
    data, valid = rectify_array(g3, None, PlaneSurface(transform), grid)
    assert 0.5 < valid.mean() < 1.0
    score = ncc(data, g1, valid)
    assert score > 0.8, score
    # the same in metres at 2 mm per pixel
    grid_m = OutputGrid(Affine.translation(-0.001, 0.001) @ Affine.scale(0.002, -0.002), w, h)
    P_m = np.diag([0.002, 0.002, 1.0]) @ P
    data_m, valid_m = rectify_array(g3, None, PlaneSurface(ProjectiveTransform(P_m, front_sign=sign)), grid_m)
    assert np.abs(data_m.astype(int) - data.astype(int)).max() <= 1 and np.array_equal(valid_m, valid)


# ---- antialiasing ---------------------------------------------------------------------------


def _noise_photo_and_transform(n=512, mm_per_px=1.0):
    photo = (np.random.default_rng(3).random((n, n)) * 255).astype(np.uint8)
    s = mm_per_px / 1000.0
    transform = ProjectiveTransform(np.array([[s, 0, 0], [0, -s, 0], [0, 0, 1.0]]))  # X = u s, Y = -v s
    return photo, transform, s


def test_antialias_removes_aliasing_for_coarse_output():
    photo, transform, s = _noise_photo_and_transform()
    n = photo.shape[0]
    grid = OutputGrid.from_extent(-0.5 * s, -(n - 0.5) * s, (n - 0.5) * s, 0.5 * s, 4 * s)  # 4 px per output px
    assert grid.shape == (n // 4, n // 4)
    truth = cv2.resize(photo, (n // 4, n // 4), interpolation=cv2.INTER_AREA).astype(float)  # box average
    plain, v1 = rectify_array(photo, None, PlaneSurface(transform), grid, antialias="off")
    smooth, v2 = rectify_array(photo, None, PlaneSurface(transform), grid, antialias="auto")
    assert v1.all() and v2.all()
    rmse_plain = np.sqrt(np.mean((plain - truth) ** 2))
    rmse_smooth = np.sqrt(np.mean((smooth - truth) ** 2))
    assert Resampler(photo, None, PlaneSurface(transform), grid).level_factor == pytest.approx(4.0)
    assert rmse_smooth < 0.1 * rmse_plain, (rmse_smooth, rmse_plain)
    assert rmse_smooth < 1.0  # level pixels are hit at their centres


def test_antialias_factor_keeps_geometry():
    # A non-integer reduction (2.5) must not shift the image: compare a smooth pattern.
    n = 500
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
    photo = (127 + 100 * np.sin(xx / 23.0) * np.cos(yy / 31.0)).astype(np.uint8)
    _, transform, s = _noise_photo_and_transform(n)
    grid = OutputGrid.from_extent(-0.5 * s, -(n - 0.5) * s, (n - 0.5) * s, 0.5 * s, 2.5 * s)
    rs = Resampler(photo, None, PlaneSurface(transform), grid, antialias="auto")
    assert rs.level_factor == pytest.approx(2.5)
    smooth, _ = rectify_array(photo, None, PlaneSurface(transform), grid, antialias="auto")
    plain, _ = rectify_array(photo, None, PlaneSurface(transform), grid, antialias="off")
    assert np.abs(smooth.astype(int) - plain.astype(int))[5:-5, 5:-5].mean() < 1.5
    # no antialiasing at about the photo's resolution
    grid1 = OutputGrid.from_extent(-0.5 * s, -(n - 0.5) * s, (n - 0.5) * s, 0.5 * s, 1.2 * s)
    assert Resampler(photo, None, PlaneSurface(transform), grid1).level_factor == 1.0


# ---- input checks and limits ----------------------------------------------------------------


def test_bad_input_refused(scene):
    tex, shot, photo, transform, grid = scene
    with pytest.raises(SettingsError, match="interpolation"):
        rectify_array(photo, shot.camera, PlaneSurface(transform), grid, "bicubic")
    with pytest.raises(ImageError, match="fit_to_image"):
        rectify_array(photo[:, :600], shot.camera, PlaneSurface(transform), grid)
    with pytest.raises(SettingsError, match="tile"):
        rectify_array(photo, shot.camera, PlaneSurface(transform), grid, tile=4)
    with pytest.raises(ImageError):
        rectify_array(photo.astype(np.float64), shot.camera, PlaneSurface(transform), grid)
    with pytest.raises(SettingsError, match="antialias"):
        rectify_array(photo, shot.camera, PlaneSurface(transform), grid, antialias=0.5)


def test_source_wider_than_opencv_remap_limit():
    # cv2.remap refuses sources of 32767 px or more: the resampler crops per tile.
    w = 33000
    photo = np.tile((np.arange(w) % 251).astype(np.uint8), (6, 1))
    transform = ProjectiveTransform(np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, 1]]))
    grid = OutputGrid(Affine.translation(32000 - 0.5, 0.5) @ Affine.scale(1.0, -1.0), 900, 6)
    data, valid = rectify_array(photo, None, PlaneSurface(transform), grid, "linear", tile=256)
    assert valid.all()
    assert np.array_equal(data, photo[:, 32000:32900])


# ---------------------------------------------------------------------------- reduced JPEG decode
def _phase_shift(a, b, margin=8):
    """(dx, dy) of b relative to a in pixels: least squares b - a = -(dx a_x + dy a_y) over
    the interior (one Lucas-Kanade step; exact to first order for shifts well below a pixel)."""
    ga, gb = (cv2.cvtColor(x, cv2.COLOR_BGR2GRAY).astype(np.float64) for x in (a, b))
    ax, ay = np.gradient(ga, axis=1), np.gradient(ga, axis=0)
    inner = (slice(margin, -margin), slice(margin, -margin))
    A = np.column_stack([ax[inner].ravel(), ay[inner].ravel()])
    d, *_ = np.linalg.lstsq(A, -(gb - ga)[inner].ravel(), rcond=None)
    return float(d[0]), float(d[1])


@pytest.fixture(scope="module")
def smooth_jpeg(tmp_path_factory):
    """A 1003 x 757 JPEG (q95; not a multiple of 8 x 8: partial blocks at the right and
    bottom) of band-limited texture, so that a DCT-scaled decode and a box average agree."""
    rng = np.random.default_rng(4)
    h, w = 757, 1003
    img = np.zeros((h, w, 3), np.float32)
    for cell, amp in ((60, 60), (16, 40)):
        g = rng.standard_normal((h // cell + 3, w // cell + 3, 3)).astype(np.float32)
        img += amp * cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)
    path = tmp_path_factory.mktemp("jpeg") / "smooth.jpg"
    cv2.imwrite(str(path), np.clip(img + 128, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 95])
    return path


@pytest.mark.parametrize("s", [2, 4, 8])
def test_reduced_decode_is_the_box_average_at_the_stated_centres(smooth_jpeg, s):
    """cv2.IMREAD_REDUCED_COLOR_s is a box of s x s raw pixels: raw pixel centre u is at
    (u + 0.5) / s - 0.5 of the reduced image, as full decode + INTER_AREA (no shift)."""
    from rectify.resample.sampling import REDUCED_COLOR

    full = cv2.imread(str(smooth_jpeg), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    red = cv2.imread(str(smooth_jpeg), REDUCED_COLOR[s] | cv2.IMREAD_IGNORE_ORIENTATION)
    h, w = full.shape[:2]
    assert red.shape[:2] == (-(-h // s), -(-w // s))
    hw, ww = h // s, w // s  # whole boxes only
    area = cv2.resize(full[: hw * s, : ww * s], (ww, hw), interpolation=cv2.INTER_AREA)
    dx, dy = _phase_shift(area, red[:hw, :ww])
    assert abs(dx) < 0.02 and abs(dy) < 0.02, (dx, dy)
    diff = red[:hw, :ww].astype(float) - area
    assert np.sqrt(np.mean(diff**2)) < 2.0 and abs(diff.mean()) < 0.5


@pytest.mark.parametrize("s, over", [(2, 1.05), (4, 1.05), (2, 1.3), (4, 1.3)])
def test_resampler_on_a_reduced_decode_matches_the_full_photo(smooth_jpeg, s, over):
    """The same output from the reduced decode (decoded_scale=s) as from the full photo:
    same geometry (phase shift < 0.02 output px), same grey levels. Where the level the
    output needs is within DECODED_CLOSE_ENOUGH of the decode's, no further box filter is
    applied; beyond, the same antialias factor as the full photo's."""
    from rectify.resample.resampler import decode_scale
    from rectify.resample.sampling import DECODED_CLOSE_ENOUGH, REDUCED_COLOR

    full = cv2.imread(str(smooth_jpeg), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    h, w = full.shape[:2]
    cam = BrownCamera(width=w, height=h, fx=900.0, fy=900.0, cx=(w - 1) / 2 + 6, cy=(h - 1) / 2 - 4, k1=-0.2, k2=0.05)
    H = np.array([[0.004, 0.0004, -1.0], [0.0002, -0.004, 2.0], [1e-5, 2e-5, 1.0]])
    transform = ProjectiveTransform(H)
    corners = transform(cam.undistort(np.array([[150.0, 120.0], [850.0, 120.0], [850.0, 640.0], [150.0, 640.0]])))
    x0, y0 = corners.min(axis=0)
    x1, y1 = corners.max(axis=0)
    probe = OutputGrid.from_extent(x0, y0, x1, y1, gsd=0.004)
    fp = Resampler(full, cam, PlaneSurface(transform), probe, "nearest", antialias="off").footprint().min()
    grid = OutputGrid.from_extent(x0, y0, x1, y1, gsd=0.004 * s * over / fp)  # the finest output pixel: over x s
    assert decode_scale(cam, PlaneSurface(transform), grid, (w, h)) == s
    red = cv2.imread(str(smooth_jpeg), REDUCED_COLOR[s] | cv2.IMREAD_IGNORE_ORIENTATION)
    rs_full = Resampler(full, cam, PlaneSurface(transform), grid, "linear")
    rs_red = Resampler(red, cam, PlaneSurface(transform), grid, "linear", decoded_scale=s, photo_size=(w, h))
    if over < DECODED_CLOSE_ENOUGH:
        assert rs_full.level_factor <= DECODED_CLOSE_ENOUGH * s, "test set-up: the level must be close to s"
        assert rs_red.level_factor == s and rs_red.source is red  # the decoded image as it is
    else:
        assert rs_red.level_factor == pytest.approx(rs_full.level_factor)
    a, va = rectify_array(full, cam, PlaneSurface(transform), grid, "linear")
    b = np.empty_like(a)
    vb = np.empty(grid.shape, bool)
    for _ in rs_red.tiles(out=b, out_valid=vb):
        pass
    assert np.array_equal(va, vb)
    inner = cv2.erode(va.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
    r0, c0 = np.argwhere(inner).min(axis=0)
    r1, c1 = np.argwhere(inner).max(axis=0)
    box = (slice(r0 + (r1 - r0) // 4, r1 - (r1 - r0) // 4), slice(c0 + (c1 - c0) // 4, c1 - (c1 - c0) // 4))
    dx, dy = _phase_shift(a[box], b[box])
    assert abs(dx) < 0.02 and abs(dy) < 0.02, (dx, dy)
    assert np.sqrt(np.mean((a[inner].astype(float) - b[inner]) ** 2)) < 2.0


def test_reduced_decode_refused_when_too_coarse(smooth_jpeg):
    from rectify.resample.sampling import REDUCED_COLOR

    red = cv2.imread(str(smooth_jpeg), REDUCED_COLOR[4])
    cam = BrownCamera(width=1003, height=757, fx=900.0, fy=900.0, cx=501.0, cy=378.0)
    transform = ProjectiveTransform(np.array([[0.004, 0, -1.0], [0, -0.004, 2.0], [0, 0, 1.0]]))
    grid = OutputGrid.from_extent(-0.8, -0.8, 2.5, 1.8, gsd=0.008)  # 2 photo px per output px
    with pytest.raises(SettingsError, match="decoded at 1/4"):
        Resampler(red, cam, PlaneSurface(transform), grid, decoded_scale=4, photo_size=(1003, 757))
    with pytest.raises(ImageError, match="decoded at 1/2"):
        Resampler(red, cam, PlaneSurface(transform), grid, decoded_scale=2, photo_size=(1003, 757))
    with pytest.raises(SettingsError, match="1, 2, 4 or 8"):
        Resampler(red, cam, PlaneSurface(transform), grid, decoded_scale=3, photo_size=(1003, 757))
