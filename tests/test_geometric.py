"""Rectification from lines and from measured distances, on synthetic facades with exact truth."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from rectify.errors import DegenerateError, PointsError, SettingsError
from rectify.formats.photo import raw_to_display
from rectify.formats.report_json import report_json_text
from rectify.geometric import (
    FacadeLine,
    KnownDistance,
    KnownRectangle,
    MeasuredDistance,
    geometric_report,
    parse_known_distance,
    parse_rectangle,
    solution_from_distances,
    solution_from_lines,
    solve_from_distances,
    solve_from_lines,
)
from rectify.points import ControlPoint, PointSet
from rectify.solution import SolveSettings
from rectify.synthetic import oblique_scene, window_grid
from rectify.writers.products import write_products

W, H = 12.0, 8.0
SIZE = (1600, 1200)


def scene(distortion="strong", yaw=35.0, pitch=5.0, roll=0.0):
    # a coarse texture: nothing is rendered, only projected
    return oblique_scene(
        yaw_deg=yaw,
        pitch_deg=pitch,
        roll_deg=roll,
        width_m=W,
        height_m=H,
        image_size=SIZE,
        distortion=distortion,
        px_per_m=10,
    )


def window_block():
    """Facade metres of the window grid of rectify.synthetic.facade_texture:
    (lines [(P, Q, 'h'|'v')], outer rectangle corners LL, LR, UR, UL)."""
    cols, floors = window_grid(W, H)
    fh = H / floors
    ww, wh = min(1.1, 0.45 * W / len(cols)), min(1.45, 0.55 * fh)
    xl, xr = cols[0] - ww / 2, cols[-1] + ww / 2
    yb, yt = 0.33 * fh, (floors - 1) * fh + 0.33 * fh + wh
    segs = []
    for k in range(floors):  # window heads and sills of a storey, marked from the first to the last window
        y0 = k * fh + 0.33 * fh
        segs += [((xl, y0), (xr, y0), "h"), ((xl, y0 + wh), (xr, y0 + wh), "h")]
    for x in cols:  # jambs of a column of windows, marked from the lowest to the highest
        segs += [((x - ww / 2, yb), (x - ww / 2, yt), "v"), ((x + ww / 2, yb), (x + ww / 2, yt), "v")]
    return segs, np.array([[xl, yb], [xr, yb], [xr, yt], [xl, yt]])


def marked_lines(shot, noise_px, rng):
    segs, _ = window_block()
    out = []
    for i, (p, q, d) in enumerate(segs):
        uv = shot.project(np.array([p, q]))[0] + rng.normal(0.0, noise_px, (2, 2))
        out.append(FacadeLine(f"L{i}", *uv[0], *uv[1], d))
    return out


def targets(texture, shot):
    ids = list(texture.targets)
    XY = texture.target_xy(ids)
    return ids, XY, shot.project(XY)[0]


def located(rect, camera, uv):
    cam = camera.fit_to_image(*SIZE) if camera is not None else None
    uu = cam.undistort(uv) if cam is not None and cam.has_distortion else uv
    return rect.transform.locate(uu)


def line_case(distortion, use_camera, scale, noise_px=0.5, seed=1, **kw):
    """(errors (N,) m of all targets, predicted sigma (N,) m, rect)."""
    texture, shot = scene(distortion, **kw)
    rng = np.random.default_rng(seed)
    lines = marked_lines(shot, noise_px, rng)
    ids, XY, uv = targets(texture, shot)
    if scale == "distance":
        a, b = ids.index("T19"), ids.index("T24")  # bottom row, left and right end
        sb = KnownDistance(
            tuple(uv[a] + rng.normal(0, noise_px, 2)),
            tuple(uv[b] + rng.normal(0, noise_px, 2)),
            float(np.hypot(*(XY[b] - XY[a]))),
        )
        origin = XY[a]
    elif scale == "distances":
        a, b, c = ids.index("T19"), ids.index("T24"), ids.index("T01")  # along the bottom, up the left side
        n = lambda k: tuple(uv[k] + rng.normal(0, noise_px, 2))  # noqa: E731
        pa = n(a)  # one marked point A
        sb = [
            KnownDistance(pa, n(b), float(np.hypot(*(XY[b] - XY[a])))),
            KnownDistance(pa, n(c), float(np.hypot(*(XY[c] - XY[a]))), ids=("A", "C")),
        ]
        origin = XY[a]
    else:
        _, rect_xy = window_block()
        uvr = shot.project(rect_xy)[0] + rng.normal(0, noise_px, (4, 2))
        order = [2, 0, 3, 1]  # any order will do
        sb = KnownRectangle(
            tuple(map(tuple, uvr[order])), float(rect_xy[1, 0] - rect_xy[0, 0]), float(rect_xy[3, 1] - rect_xy[0, 1])
        )
        origin = rect_xy[0]
    camera = shot.camera if use_camera else None
    rect = solve_from_lines(lines, camera, SIZE, sb, sigma_px=max(noise_px, 0.1), n_samples=100)
    XYp, cov = located(rect, camera, uv)
    err = np.hypot(*(XYp + origin - XY).T)
    return err, np.sqrt(cov[:, 0, 0] + cov[:, 1, 1]), rect


@pytest.mark.parametrize(
    "distortion, use_camera, scale",
    [
        ("strong", True, "distance"),
        ("none", True, "distance"),
        ("none", False, "rectangle"),
        ("strong", True, "rectangle"),
        ("none", False, "distances"),
    ],
)
def test_exact_lines_give_the_exact_facade(distortion, use_camera, scale):
    err, _, rect = line_case(distortion, use_camera, scale, noise_px=0.0)
    assert err.max() < 1e-6
    assert rect.info["line_rms_px"]["h"] < 1e-6 and rect.info["line_rms_px"]["v"] < 1e-6
    assert rect.transform.orientation == 1


@pytest.mark.parametrize(
    "distortion, use_camera, scale",
    [
        ("strong", True, "distance"),  # distortion removed first, K gives the aspect
        ("none", True, "distance"),
        ("none", False, "rectangle"),  # no camera at all: the rectangle gives the aspect
        ("strong", True, "rectangle"),
        ("none", False, "distances"),  # no camera: a second distance in the other direction
    ],
)
def test_noisy_lines_place_targets_well_within_one_percent(distortion, use_camera, scale):
    err, sigma, rect = line_case(distortion, use_camera, scale, noise_px=0.5)
    assert err.max() < 0.005 * W, err.max()  # the goal is 1 % of the facade size
    assert (err < 4 * sigma + 1e-3).all()  # and the predicted precision is honest
    assert rect.info["monte_carlo"]["samples"] == 100


def test_undistortion_matters():
    with_cam, _, _ = line_case("strong", True, "rectangle")
    without, _, rect = line_case("strong", False, "rectangle")
    assert without.max() > 3 * with_cam.max()
    bent = rect.info["line_rms_px"]
    straight = line_case("strong", True, "rectangle")[2].info["line_rms_px"]
    assert bent["h"] > 2 * straight["h"] and bent["v"] > 2 * straight["v"]  # the residuals show it
    assert any("no calibrated camera" in w for w in rect.info["warnings"])


def test_monte_carlo_sigma_matches_the_spread():
    """sigma_X, sigma_Y from the covariance agree with the scatter of repeated solutions."""
    runs, sig = [], None
    texture, shot = scene("none")
    ids, XY, uv = targets(texture, shot)
    a, b = ids.index("T19"), ids.index("T24")
    for seed in range(16):
        rng = np.random.default_rng(100 + seed)
        lines = marked_lines(shot, 1.0, rng)
        sb = KnownDistance(
            tuple(uv[a] + rng.normal(0, 1.0, 2)),
            tuple(uv[b] + rng.normal(0, 1.0, 2)),
            float(np.hypot(*(XY[b] - XY[a]))),
        )
        rect = solve_from_lines(lines, shot.camera, SIZE, sb, sigma_px=1.0, n_samples=150, seed=seed)
        XYp, cov = located(rect, shot.camera, uv[[ids.index("T01"), ids.index("T06")]])
        runs.append(XYp)
        sig = np.sqrt(np.einsum("nii->ni", cov)) if sig is None else sig
    spread = np.array(runs).std(axis=0, ddof=1)
    ratio = spread / sig
    assert (ratio > 0.45).all() and (ratio < 1.8).all(), ratio


def test_rolled_camera_with_exif_orientation():
    """A portrait photo stored sideways: with the EXIF orientation Y is up as displayed."""
    texture, shot = scene("none", roll=90.0)
    rng = np.random.default_rng(0)
    lines = marked_lines(shot, 0.0, rng)
    ids, XY, uv = targets(texture, shot)
    a, b = ids.index("T19"), ids.index("T24")
    sb = KnownDistance(tuple(uv[a]), tuple(uv[b]), float(np.hypot(*(XY[b] - XY[a]))))
    up = shot.project(np.array([[6.0, 2.0], [6.0, 6.0]]))[0]
    orient = next(o for o in (6, 8) if np.diff(raw_to_display(up, o, *SIZE)[:, 1])[0] < 0)
    good = solve_from_lines(lines, shot.camera, SIZE, sb, orientation=orient, n_samples=0)
    assert np.abs(located(good, shot.camera, uv)[0] + XY[a] - XY).max() < 1e-6
    wrong = solve_from_lines(lines, shot.camera, SIZE, sb, orientation=14 - orient, n_samples=0)  # 6 <-> 8
    assert np.abs(located(wrong, shot.camera, uv)[0] + XY[a] - XY).max() > 1.0
    assert good.transform.orientation == wrong.transform.orientation == 1  # never mirrored
    upright = solve_from_lines(lines, shot.camera, SIZE, sb, orientation=1, n_samples=0)
    assert upright.transform.orientation == 1


def test_report_from_lines_with_check_points():
    texture, shot = scene("strong")
    rng = np.random.default_rng(5)
    lines = marked_lines(shot, 0.5, rng)
    ids, XY, uv = targets(texture, shot)
    a, b = ids.index("T19"), ids.index("T24")
    sb = KnownDistance(tuple(uv[a]), tuple(uv[b]), float(np.hypot(*(XY[b] - XY[a]))), ids=("T19a", "T24a"))
    rect = solve_from_lines(lines, shot.camera, SIZE, sb, n_samples=60)
    check = PointSet(tuple(ControlPoint(i, *uv[k], *(XY[k] - XY[a]), role="check") for k, i in enumerate(ids)))
    sol = solution_from_lines(
        rect, shot.camera, SIZE, SolveSettings(scale="1:200"), check=check, locate=[("T01", *uv[0])]
    )
    rep = geometric_report(sol, rect)
    assert rep["n_check"] == len(ids) and rep["n_control"] == 2 * len(lines) + 2
    assert rep["rmse_check_m"] < 0.02 and rep["rmse_control_m"] < 1e-9
    assert rep["located"][0]["sigma_X"] > 0 and rep["geometric"]["method"] == "lines"
    assert len(rep["geometric"]["lines"]) == len(lines)
    assert rep["verdict"] in ("pass", "fail")
    json.loads(report_json_text(rep))  # JSON-ready
    no_check = solution_from_lines(rect, shot.camera, SIZE)
    assert any("no check points" in w for w in no_check.warnings)


def test_line_errors():
    texture, shot = scene("none")
    lines = marked_lines(shot, 0.0, np.random.default_rng(0))
    ids, XY, uv = targets(texture, shot)
    sb = KnownDistance(tuple(uv[18]), tuple(uv[23]), 11.4)
    hs = [ln for ln in lines if ln.direction == "h"]
    vs = [ln for ln in lines if ln.direction == "v"]
    with pytest.raises(PointsError, match="at least 2 of each"):
        solve_from_lines(hs + vs[:1], shot.camera, SIZE, sb)
    with pytest.raises(DegenerateError, match="aspect ratio"):
        solve_from_lines(lines, None, SIZE, sb)  # uncalibrated: one distance is not enough
    relabelled = [FacadeLine(ln.id, ln.u1, ln.v1, ln.u2, ln.v2, "v") for ln in hs[:2]]
    with pytest.raises(DegenerateError, match="same vanishing point"):
        solve_from_lines(hs[2:4] + relabelled, shot.camera, SIZE, sb)
    a, b = hs[0], hs[0]
    twice = [a, FacadeLine("copy", b.u1, b.v1, b.u2, b.v2, "h")]
    with pytest.raises(DegenerateError, match="one straight line"):
        solve_from_lines(twice + vs, shot.camera, SIZE, sb)
    short = FacadeLine("tiny", 10.0, 10.0, 11.0, 11.0, "h")
    with pytest.raises(PointsError, match="tiny"):
        solve_from_lines(lines + [short], shot.camera, SIZE, sb)
    with pytest.raises(SettingsError, match="scale_by"):
        solve_from_lines(lines, shot.camera, SIZE, 12.0)
    with pytest.raises(DegenerateError, match="rectangle"):
        corners = tuple(map(tuple, uv[[0, 1, 2, 3]]))  # four targets on one row: no rectangle
        solve_from_lines(lines, None, SIZE, KnownRectangle(corners, 2.0, 1.0))


# ---------------------------------------------------------------------------- distances
def frame_of(XY, A, B):
    """Truth in the datum of the distance solution: A at the origin, B on +X."""
    t = np.arctan2(*(B - A)[::-1])
    R = np.array([[np.cos(t), np.sin(t)], [-np.sin(t), np.cos(t)]])
    return (XY - A) @ R.T


def distance_case(names, pairs=None, noise_m=0.002, seed=0, blunder=None, distortion="strong"):
    texture, shot = scene(distortion)
    ids, XY, uv = targets(texture, shot)
    rng = np.random.default_rng(seed)
    k = [ids.index(n) for n in names]
    pairs = pairs or list(itertools.combinations(names, 2))
    dist = []
    for j, (p, q) in enumerate(pairs):
        d = float(np.hypot(*(XY[ids.index(p)] - XY[ids.index(q)]))) + rng.normal(0.0, noise_m)
        dist.append(MeasuredDistance(p, q, d + (0.05 if j == blunder else 0.0), sigma_m=noise_m))
    pixels = [(ids[i], *uv[i]) for i in k]
    ds = solve_from_distances(pixels, dist, shot.camera, SIZE)
    return ds, shot, ids, XY, uv


QUAD = ["T19", "T24", "T06", "T01"]  # the four outer targets: bottom left, bottom right, top right, top left
QUAD_PAIRS = [("T19", "T24"), ("T24", "T06"), ("T06", "T01"), ("T01", "T19"), ("T19", "T06"), ("T24", "T01")]


def test_four_points_six_distances_exact():
    ds, shot, ids, XY, uv = distance_case(QUAD, QUAD_PAIRS, noise_m=1e-9)
    truth = frame_of(XY, XY[ids.index("T19")], XY[ids.index("T24")])
    got = ds.points.XY("control")
    assert np.abs(got - truth[[ids.index(n) for n in QUAD]]).max() < 1e-6
    assert ds.info["datum"] == ["T19", "T24"] and ds.info["redundancy"] == 1
    assert got[2, 1] > 0 and got[3, 1] > 0  # the upper side has Y up: not mirrored
    sol = solution_from_distances(ds, shot.camera, SIZE)
    assert sol.transform.orientation == 1


def test_four_points_within_what_the_distances_allow():
    """2 mm distances: the check targets are placed as well as a Monte Carlo of the whole
    procedure says, and the propagated sigma_X, sigma_Y agree with that Monte Carlo."""
    errors, sigmas = [], []
    for seed in range(25):
        ds, shot, ids, XY, uv = distance_case(QUAD, QUAD_PAIRS, seed=seed)
        sol = solution_from_distances(ds, shot.camera, SIZE, locate=[(i, *uv[k]) for k, i in enumerate(ids)])
        truth = frame_of(XY, XY[ids.index("T19")], XY[ids.index("T24")])
        got = np.array([[p.X, p.Y] for p in sol.located])
        errors.append(np.hypot(*(got - truth).T))
        sigmas.append(np.hypot([p.sigma_X for p in sol.located], [p.sigma_Y for p in sol.located]))
    errors, sigmas = np.array(errors), np.array(sigmas)
    rms_err = np.sqrt((errors**2).mean(axis=0))  # per target, over the Monte Carlo runs
    rms_sig = np.sqrt((sigmas**2).mean(axis=0))
    datum = rms_sig < 1e-6  # A = (0, 0) exactly
    assert datum.sum() == 1 and rms_err[datum].max() < 1e-6
    rms_err, rms_sig = rms_err[~datum], rms_sig[~datum]
    assert (rms_err / rms_sig > 0.5).all() and (rms_err / rms_sig < 1.6).all(), rms_err / rms_sig
    assert errors.max() < 5 * 0.002 * 4  # never more than a few times the noise, scaled
    assert rms_err.max() < 0.006


def test_more_distances_residuals_and_blunder():
    names = QUAD + ["T03", "T13"]
    pairs = list(itertools.combinations(names, 2))
    blunder = pairs.index(("T24", "T13"))
    ds, shot, ids, XY, uv = distance_case(names, pairs, blunder=blunder)
    res = ds.residuals
    assert len(res) == 15 and ds.info["redundancy"] == 15 - (2 * 6 - 3)
    worst = max(range(15), key=lambda j: abs(res[j]["residual_m"]))
    worst_n = max(range(15), key=lambda j: abs(res[j]["normalised_residual"]))
    assert worst == blunder and worst_n == blunder
    assert abs(res[blunder]["normalised_residual"]) > 3.29
    assert any("T24-T13" in n for n in ds.info["notes"])
    assert sum(r["redundancy_number"] for r in res) == pytest.approx(ds.info["redundancy"], rel=1e-6)
    clean, *_ = distance_case(names, pairs)
    assert 0.3 < clean.info["sigma0"] < 2.0
    assert not clean.info["notes"]
    sol = solution_from_distances(clean, shot.camera, SIZE)
    rep = geometric_report(sol, clean)
    assert rep["n_control"] == 6 and len(rep["geometric"]["distances"]) == 15
    json.loads(report_json_text(rep))


def test_distance_errors():
    texture, shot = scene("none")
    ids, XY, uv = targets(texture, shot)
    pix = [(n, *uv[ids.index(n)]) for n in QUAD]
    d = {frozenset(p): float(np.hypot(*(XY[ids.index(p[0])] - XY[ids.index(p[1])]))) for p in QUAD_PAIRS}
    md = [MeasuredDistance(a, b, d[frozenset((a, b))]) for a, b in QUAD_PAIRS]
    with pytest.raises(DegenerateError, match="at least 5 distances"):
        solve_from_distances(pix, md[:4])  # four sides, no diagonal
    with pytest.raises(PointsError, match="T99"):
        solve_from_distances(pix, md + [MeasuredDistance("T19", "T99", 3.0)])
    with pytest.raises(PointsError, match="fewer than 2 distances"):
        solve_from_distances(pix + [("T03", *uv[2])], md + [MeasuredDistance("T03", "T19", 3.0)])
    # a hinge: two rigid bodies sharing one point; enough distances by count, but flexible
    six = ["T19", "T24", "T06", "T01", "T03", "T04"]
    pix6 = [(n, *uv[ids.index(n)]) for n in six]
    dd = lambda a, b: float(np.hypot(*(XY[ids.index(a)] - XY[ids.index(b)])))  # noqa: E731
    hinge = [MeasuredDistance(a, b, dd(a, b)) for a, b in QUAD_PAIRS] + [
        MeasuredDistance(a, b, dd(a, b)) for a, b in (("T06", "T03"), ("T06", "T04"), ("T03", "T04"))
    ]
    with pytest.raises(DegenerateError, match="do not fix the shape"):
        solve_from_distances(pix6, hinge)
    # three points on one line: trilateration works, the normal equations are singular
    line3 = [("P1", 100.0, 500.0), ("P2", 400.0, 500.0), ("P3", 700.0, 500.0), ("P4", 400.0, 200.0)]
    md3 = [
        MeasuredDistance(a, b, v)
        for a, b, v in (("P1", "P2", 3.0), ("P2", "P3", 3.0), ("P1", "P3", 6.0), ("P1", "P4", 4.0), ("P3", "P4", 4.0))
    ]
    with pytest.raises(DegenerateError, match="do not fix the shape"):
        solve_from_distances(line3, md3)


def test_parse_options():
    pixels = [("A", 1.0, 2.0), ("B", 3.0, 4.0), ("C", 5.0, 6.0), ("D", 7.0, 9.0)]
    kd = parse_known_distance("A,B,12.30", pixels)
    assert kd == KnownDistance((1.0, 2.0), (3.0, 4.0), 12.3, None, ("A", "B"))
    assert parse_known_distance("A, B, 2, 0.003", pixels).sigma_m == 0.003
    kr = parse_rectangle("A,B,C,D,2.4,1.5", pixels)
    assert kr.corners[3] == (7.0, 9.0) and (kr.width_m, kr.height_m) == (2.4, 1.5)
    for bad in ("A,B", "A,B,-3", "A,B,x"):
        with pytest.raises(SettingsError, match="--distance"):
            parse_known_distance(bad, pixels)
    with pytest.raises(SettingsError, match="Z"):
        parse_known_distance("A,Z,3", pixels)
    with pytest.raises(SettingsError, match="--rectangle"):
        parse_rectangle("A,B,C,2,1", pixels)


def test_lines_to_raw_round_trip():
    from rectify.formats.photo import lines_to_raw

    lines = [FacadeLine("a", 10.0, 20.0, 300.0, 40.0, "h")]
    assert lines_to_raw(lines, 1, 640, 480) == lines
    raw = lines_to_raw(lines, 6, 640, 480)[0]
    shown = raw_to_display(np.array([[raw.u1, raw.v1], [raw.u2, raw.v2]]), 6, 640, 480)
    assert np.allclose(shown, [[10, 20], [300, 40]]) and raw.direction == "h"


def test_rendered_photo_through_the_raster_pipeline(tmp_path):
    """A rendered photo rectified from lines + one distance with the library's resampling:
    the targets land where the truth says (relative to the datum point A)."""
    from rectify.actions.image import output_grid, resample_photo
    from rectify.actions.inputs import PhotoInputs
    from rectify.formats.photo import Photo
    from rectify.gsd_map import gsd_map
    from rectify.report import raster_report
    from rectify.settings import RasterSettings
    from rectify.synthetic import find_targets

    texture, shot = oblique_scene(
        yaw_deg=30, pitch_deg=5, image_size=(800, 600), distortion="strong", seed=4, target_radius_m=0.2
    )  # large targets: ~9 px in this small photo
    photo = shot.render(texture, supersample=1)
    rng = np.random.default_rng(0)
    lines = marked_lines(shot, 0.3, rng)
    ids, XY, uv = targets(texture, shot)
    a, b = ids.index("T19"), ids.index("T24")
    sb = KnownDistance(tuple(uv[a]), tuple(uv[b]), float(np.hypot(*(XY[b] - XY[a]))))
    rect = solve_from_lines(lines, shot.camera, (800, 600), sb, sigma_px=0.3)
    gsd = 0.02
    sol = solution_from_lines(rect, shot.camera, (800, 600), SolveSettings(scale="1:200", gsd_m=gsd))
    inputs = PhotoInputs(
        points=sol.points,
        camera=shot.camera,
        image_size=(800, 600),
        photo=Photo(image=photo, path="south.png", width=800, height=600),
    )
    raster = RasterSettings(gsd_m=gsd, extent=(-0.5, -0.5, 11.5, 7.6))
    grid = output_grid(sol, raster, gsd)
    data, valid, resampler = resample_photo(inputs, sol, grid, raster)
    report = raster_report(sol, grid, raster, "south", gsd_map(sol.camera, sol.surface, grid))
    report["geometric"] = rect.info
    files = write_products(
        tmp_path,
        "south",
        data,
        valid,
        grid,
        report,
        RasterSettings(formats=("tif",), dxf=False),
        photo=photo,
        camera=resampler.camera,
    )
    assert "south.tif" in files and json.loads((tmp_path / "south.report.json").read_text())["geometric"]
    rel = XY - XY[a]
    t = grid.transform
    approx = np.c_[(rel[:, 0] - t.c) / gsd - 0.5, (t.f - rel[:, 1]) / gsd - 0.5]
    found = find_targets(data, approx, 0.6 * texture.target_radius_m / gsd, strict=False)
    err_m = np.hypot(*(found - approx).T) * gsd
    ok = np.isfinite(err_m)
    assert ok.sum() >= 0.8 * len(ids)
    assert np.median(err_m[ok]) < 0.01 and err_m[ok].max() < 0.02  # 0.2 % of the facade width


def test_line_residuals_estimate_the_marking_precision():
    rects = [line_case("none", True, "distance", noise_px=1.0, seed=s)[2] for s in range(6)]
    est = [r.info["sigma_px_estimated"] for r in rects]
    assert 0.8 < np.mean(est) < 1.2, est  # the end points had 1 px noise
    rect = rects[0]
    assert all(ln["residual_px"] >= 0 for ln in rect.info["lines"])
    # a line that is not horizontal on the facade, labelled "h": the residuals betray it
    texture, shot = scene("none")
    lines = marked_lines(shot, 0.3, np.random.default_rng(2))
    uv = shot.project(np.array([[1.0, 1.0], [11.0, 3.0]]))[0]
    bad = lines + [FacadeLine("slope", *uv[0], *uv[1], "h")]
    ids, XY, uvt = targets(texture, shot)
    sb = KnownDistance(tuple(uvt[18]), tuple(uvt[23]), 11.4)
    rect = solve_from_lines(bad, shot.camera, SIZE, sb, sigma_px=0.3, n_samples=0)
    worst = max(rect.info["lines"], key=lambda ln: ln["residual_px"])
    assert worst["id"] == "slope"
    assert any("miss their vanishing points" in w for w in rect.info["warnings"])


@pytest.mark.parametrize(
    "use_camera, scale, red_scale", [(True, "distances", 1), (False, "distances", 0), (True, "rectangle", 5)]
)
def test_line_fit_reports_its_observations_and_redundancy(use_camera, scale, red_scale):
    _, _, rect = line_case("strong", use_camera, scale, noise_px=1.0)
    info = rect.info
    n = info["n_lines"]["h"] + info["n_lines"]["v"]
    obs = info["observations"]
    lines = [o for o in obs if o["kind"] == "line"]
    assert [o["id"] for o in lines] == [ln["id"] for ln in info["lines"]]
    # 1 px of marking noise: no line comes out exactly horizontal or vertical, within a few cm over ~10 m
    assert all(1e-6 < abs(o["residual"]) < 0.1 and o["unit"] == "m" for o in lines)
    for o in lines:  # the offset is the angle at the line's length
        assert o["residual"] == pytest.approx(o["length_m"] * np.sin(np.radians(o["angle_deg"])), rel=1e-9)
    scale_obs = [o for o in obs if o["kind"] != "line"]
    assert [o["residual"] for o in scale_obs] == pytest.approx(info["scale"]["residuals_m"])
    if red_scale:  # an over-determined scale misses by a little
        assert all(abs(o["residual"]) > 1e-6 for o in scale_obs)
    assert info["redundancy_by"] == {"lines": n - 4, "scale": red_scale}
    assert info["redundancy"] == n - 4 + red_scale
    assert len(obs) == n + len(info["scale"]["residuals_m"]) < len(rect.points.points)  # not the virtual points
