"""Two-photo facade mosaics on a synthetic facade with known truth (rectify/mosaic/compose.py).

The scene: a 16 m x 6 m facade with 24 quadrant targets, photographed from the left and
from the right (900 x 600 px; mild and moderate distortion, different positions), each
photo seeing 62-69 % of the facade, overlapping in the middle. The points of each photo
are its targets as found by find_targets in that photo; the targets seen by both are the
shared points. The true facade in the output grid is the texture box-averaged 2 x 2
(texture 200 px/m, output GSD 10 mm, grid edges on texture pixel edges).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os

import cv2
import numpy as np
import pytest
import rasterio

from rectify.actions.image import output_grid, rectify_photo
from rectify.actions.inputs import load_inputs
from rectify.actions.solve import raster_solve_settings
from rectify.errors import ImageError, PointsError, RectifyError, SettingsError
from rectify.formats.camera_files import write_camera
from rectify.mosaic.blending import SEAM_PX
from rectify.mosaic.compose import rectify_mosaic
from rectify.mosaic.pictures import PALETTE, contribution_section_html, tint
from rectify.mosaic.scoring import FEATHER_PX, score_map, view_cosine
from rectify.settings import RasterSettings, SolveSettings
from rectify.solution import solve
from rectify.surface import PlaneSurface
from rectify.synthetic import SyntheticShot, facade_texture, find_targets, make_camera, make_points, write_points_csv

GSD = 0.01
EXTENT = (0.0, 0.0, 16.0, 6.0)
NAMES = ("left", "right")


def _shot(C, look, distortion, w=900, h=600):
    cam = make_camera(w, h, 0.95 * w, cx=(w - 1) / 2 + 7, cy=(h - 1) / 2 - 5, distortion=distortion)
    return SyntheticShot.look_at(cam, C, look)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("mosaic")
    texture = facade_texture(16.0, 6.0, 200.0, seed=3)
    shots = {
        "left": _shot((3.4, 2.6, 9.0), (5.0, 3.0), "mild"),
        "right": _shot((12.8, 3.3, 9.5), (11.2, 3.0), "moderate"),
    }
    seen = {}
    for name, shot in shots.items():
        photo = shot.render(texture, supersample=2)
        cv2.imwrite(str(root / f"{name}.png"), photo)
        ids = list(texture.targets)
        XY = texture.target_xy(ids)
        uv, front = shot.project(XY)
        inside = front & (uv[:, 0] > 15) & (uv[:, 0] < 885) & (uv[:, 1] > 15) & (uv[:, 1] < 585)
        ids = [i for i, k in zip(ids, inside) if k]
        measured = find_targets(photo, uv[inside], 0.6 * texture.target_radius_m / np.median(shot.gsd(XY[inside])))
        roles = ["control" if k % 2 == 0 else "check" for k in range(len(ids))]
        write_points_csv(root / f"{name}.csv", make_points(shot, dict(zip(ids, XY[inside])), roles, uv=measured))
        write_camera(shot.camera, root / f"{name}.json", "json")
        seen[name] = ids
    truth = cv2.resize(texture.image, (1600, 600), interpolation=cv2.INTER_AREA)
    return {"root": root, "texture": texture, "shots": shots, "seen": seen, "truth": truth}


def _inputs(scene, name, points=None):
    r = scene["root"]
    return load_inputs(
        points or r / f"{name}.csv", str(r / f"{name}.json"), image_path=r / f"{name}.png", points_frame="raw"
    )


def _read(path):
    with rasterio.open(path) as ds:
        return ds.read([3, 2, 1]).transpose(1, 2, 0), ds.read(4) > 0, ds.transform


@pytest.fixture(scope="module")
def runs(scene, tmp_path_factory):
    """The mosaic and each photo alone, on the same grid (0..16 m x 0..6 m at 10 mm)."""
    out = tmp_path_factory.mktemp("runs")
    raster = RasterSettings(gsd_m=GSD, extent=EXTENT, formats=("tif", "png"))
    calls = []
    report = rectify_mosaic(
        [_inputs(scene, n) for n in NAMES],
        out / "m",
        raster,
        stem="south",
        solve_settings=SolveSettings(scale="1:50"),
        progress=lambda done, total: calls.append((done, total)),
    )
    res = {"mosaic": _read(out / "m" / "south.tif"), "report": report, "dir": out / "m", "progress": calls}
    for n in NAMES:
        res[f"report_{n}"] = rectify_photo(
            _inputs(scene, n), out / n, raster, stem=n, solve_settings=SolveSettings(scale="1:50")
        )
        res[n] = _read(out / n / f"{n}.tif")
    return res


def _target_errors(img, texture):
    """{id: distance (output px) between the target found in ``img`` and its true place}."""
    ids = list(texture.targets)
    XY = texture.target_xy(ids)
    approx = np.c_[(XY[:, 0] - EXTENT[0]) / GSD - 0.5, (EXTENT[3] - XY[:, 1]) / GSD - 0.5]
    found = find_targets(img, approx, 0.6 * texture.target_radius_m / GSD, strict=False)
    err = np.hypot(*(found - approx).T)
    return {i: float(e) for i, e in zip(ids, err) if np.isfinite(e)}


def _grey(img):
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float64)


def _ncc(img, truth, mask):
    return float(np.corrcoef(_grey(img)[mask], _grey(truth)[mask])[0, 1])


def _gradient_energy(img, mask):
    g = _grey(img).astype(np.float32)
    return float((cv2.Sobel(g, cv2.CV_32F, 1, 0) ** 2 + cv2.Sobel(g, cv2.CV_32F, 0, 1) ** 2)[mask].sum())


def _contribution(runs):
    png = (runs["dir"] / runs["report"]["mosaic"]["contribution_png"]).read_bytes()
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)


# ---------------------------------------------------------------------------- accuracy
def test_targets_no_worse_than_the_better_single_photo(scene, runs):
    texture = scene["texture"]
    mosaic = _target_errors(runs["mosaic"][0], texture)
    single = {n: _target_errors(runs[n][0], texture) for n in NAMES}
    seen_by_any = set(single["left"]) | set(single["right"])
    assert seen_by_any <= set(mosaic), seen_by_any - set(mosaic)
    assert len(seen_by_any) >= 20
    better = {i: min(single[n][i] for n in NAMES if i in single[n]) for i in seen_by_any}
    # Each photo measures a target to ~0.05 px; which one is better at a target is chance, so
    # allow 0.1 output px (1 mm) per target, and the typical error must match the better one's.
    worse = {i: (mosaic[i], better[i]) for i in seen_by_any if mosaic[i] > better[i] + 0.1}
    assert not worse, worse
    assert np.median([mosaic[i] for i in seen_by_any]) <= np.median(list(better.values())) + 0.03
    assert max(mosaic.values()) < 0.3


def test_mosaic_covers_the_union(runs):
    _, valid, transform = runs["mosaic"]
    assert (transform.a, transform.c, transform.f) == pytest.approx((GSD, 0.0, 6.0))
    union = runs["left"][1] | runs["right"][1]
    assert np.array_equal(valid, union)
    assert valid.mean() > 0.95 and runs["left"][1].mean() < 0.7 and runs["right"][1].mean() < 0.75


def test_automatic_extent_is_the_union_snapped_to_the_gsd(scene, tmp_path):
    photos = [_inputs(scene, n) for n in NAMES]
    raster = RasterSettings(gsd_m=GSD, formats=("tif",))
    report = rectify_mosaic(photos, tmp_path, raster, stem="auto", solve_settings=SolveSettings(scale="1:50"))
    settings, gsd = raster_solve_settings(raster, SolveSettings(scale="1:50"))
    singles = np.array(
        [output_grid(solve(p.points, p.camera, p.image_size, settings), raster, gsd).extent for p in photos]
    )
    x0, y0, x1, y1 = report["raster"]["extent"]
    assert x0 <= singles[:, 0].min() < x0 + GSD and y0 <= singles[:, 1].min() < y0 + GSD
    assert x1 - GSD < singles[:, 2].max() <= x1 and y1 - GSD < singles[:, 3].max() <= y1
    for v in (x0, y0, x1, y1):
        assert abs(v / GSD - round(v / GSD)) < 1e-6
    with rasterio.open(tmp_path / "auto.tif") as ds:
        assert (ds.width, ds.height) == (report["raster"]["width"], report["raster"]["height"])
        assert ds.transform.c == pytest.approx(x0) and ds.transform.f == pytest.approx(y1)


def test_seams_correlate_with_the_truth_at_least_as_well(scene, runs):
    truth = scene["truth"]
    mosaic = runs["mosaic"][0]
    for n in NAMES:
        img, valid, _ = runs[n]
        assert _ncc(mosaic, truth, valid) >= _ncc(img, truth, valid) - 2e-4, n
    # The seam band: +-SEAM_PX/2 around the seams of the contribution map (half resolution).
    seams = cv2.resize(
        (_contribution(runs).max(axis=2) == 0).astype(np.uint8), (1600, 600), interpolation=cv2.INTER_NEAREST
    )
    band = (cv2.dilate(seams, np.ones((SEAM_PX + 1, SEAM_PX + 1), np.uint8)) > 0) & runs["left"][1] & runs["right"][1]
    assert band.sum() > 5000
    assert _ncc(mosaic, truth, band) >= min(_ncc(runs[n][0], truth, band) for n in NAMES)
    # sharpness across the seam: no blur beyond what the photos have
    assert _gradient_energy(mosaic, band) >= 0.97 * max(_gradient_energy(runs[n][0], band) for n in NAMES)


def test_away_from_seams_each_pixel_is_its_photo(runs):
    """Winner takes all: beyond the seam transition a pixel is the winning photo's own
    resampled value (so it keeps that photo's sharpness and geometry), not an average."""
    img = cv2.resize(_contribution(runs), (1600, 600), interpolation=cv2.INTER_NEAREST)
    seams = (img.max(axis=2) == 0).astype(np.uint8)
    near = cv2.dilate(seams, np.ones((2 * SEAM_PX + 5, 2 * SEAM_PX + 5), np.uint8)) > 0
    mosaic = runs["mosaic"][0].astype(int)
    for k, n in enumerate(NAMES):
        mine = (np.all(img == PALETTE[k][::-1], axis=2) | np.all(img == tint(PALETTE[k])[::-1], axis=2)) & ~near
        mine = cv2.erode(mine.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0  # half-resolution map edges
        assert mine.sum() > 100_000
        diff = np.abs(mosaic[mine] - runs[n][0][mine].astype(int))
        assert diff.max() <= 1 and (diff == 0).mean() > 0.99, (n, diff.max(), (diff == 0).mean())


def test_multiband_blend_keeps_targets(scene, runs, tmp_path):
    report = rectify_mosaic(
        [_inputs(scene, n) for n in NAMES],
        tmp_path,
        RasterSettings(gsd_m=GSD, extent=EXTENT),
        stem="mb",
        solve_settings=SolveSettings(scale="1:50"),
        blend="multiband",
    )
    img, valid, _ = _read(tmp_path / "mb.tif")
    assert report["mosaic"]["blend"] == "multiband"
    assert np.array_equal(valid, runs["mosaic"][1])
    err = _target_errors(img, scene["texture"])
    ref = _target_errors(runs["mosaic"][0], scene["texture"])
    assert set(err) == set(ref) and max(err.values()) < 0.3
    assert _ncc(img, scene["truth"], valid) == pytest.approx(_ncc(runs["mosaic"][0], scene["truth"], valid), abs=1e-3)


# ---------------------------------------------------------------------------- shared points
def test_shared_points_reported_and_small(scene, runs):
    mos = runs["report"]["mosaic"]
    expected = set(scene["seen"]["left"]) & set(scene["seen"]["right"])
    assert len(expected) >= 5
    shared = {e["id"]: e for e in mos["shared_points"]}
    assert set(shared) == expected
    # Independent reference: each photo's pixel through OpenCV's undistortion and the
    # homography of that photo's own single-photo report.
    ref = {}
    for n in NAMES:
        cam = scene["shots"][n].camera
        rows = {r["id"]: r for r in csv.DictReader(open(scene["root"] / f"{n}.csv"))}
        H = np.array(runs[f"report_{n}"]["homography"])
        uv = np.array([[float(rows[i]["x_px"]), float(rows[i]["y_px"])] for i in sorted(expected)])
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        uu = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, cam.dist_opencv, None, None, cam.K, crit).reshape(-1, 2)
        ref[n] = cv2.perspectiveTransform(uu.reshape(-1, 1, 2), H).reshape(-1, 2)
    d_ref = ref["left"] - ref["right"]
    for k, pid in enumerate(sorted(expected)):
        e = shared[pid]
        assert e["photos"] == ["left", "right"]
        assert (e["dX_m"], e["dY_m"]) == pytest.approx(tuple(d_ref[k]), abs=2e-5)
        assert e["d_m"] == pytest.approx(np.hypot(*d_ref[k]), abs=2e-5)
        assert e["d_m"] < 0.003 and not e["exceeds"]
    assert mos["shared_rms_m"] == pytest.approx(np.sqrt(np.mean(np.sum(d_ref**2, axis=1))), abs=2e-5)
    assert mos["shared_rms_m"] < 0.002
    assert mos["shared_tolerance_m"] == pytest.approx(runs["report"]["tolerance_m"])
    assert not any("shared points disagree" in w for w in runs["report"]["warnings"])


def _write_rows(path, rows):
    """Write csv.DictReader rows of a points CSV back (the columns of the first row); returns path."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


def test_shifted_shared_point_is_flagged(scene, tmp_path):
    rows = list(csv.DictReader(open(scene["root"] / "right.csv")))
    shared = set(scene["seen"]["left"]) & set(scene["seen"]["right"])
    moved = next(r for r in rows if r["id"] in shared and r["role"] == "check")
    moved["x_px"] = str(float(moved["x_px"]) + 4.0)  # ~5 cm on the facade
    path = _write_rows(tmp_path / "right_moved.csv", rows)
    report = rectify_mosaic(
        [_inputs(scene, "left"), _inputs(scene, "right", path)],
        tmp_path / "o",
        RasterSettings(gsd_m=0.02, extent=EXTENT, formats=("tif",)),
        stem="f",
        solve_settings=SolveSettings(scale="1:50"),
    )
    flagged = [e for e in report["mosaic"]["shared_points"] if e["exceeds"]]
    assert [e["id"] for e in flagged] == [moved["id"]]
    assert 0.03 < flagged[0]["d_m"] < 0.08
    assert any("shared points disagree" in w and moved["id"] in w for w in report["warnings"])
    # that check point fails its photo, so the facade fails
    assert report["mosaic"]["photos"][1]["verdict"] == "fail" and report["verdict"] == "fail"


def test_same_id_with_other_coordinates_is_not_compared(scene, tmp_path):
    rows = list(csv.DictReader(open(scene["root"] / "right.csv")))
    shared = sorted(set(scene["seen"]["left"]) & set(scene["seen"]["right"]))
    for r in rows:
        if r["id"] == shared[0]:
            r["X"] = str(float(r["X"]) + 0.5)
            r["role"] = "off"  # keep the solve unaffected
    for r in rows:
        if r["id"] == shared[1]:
            r["Y"] = str(float(r["Y"]) + 0.25)
            r["role"] = "check"
    path = _write_rows(tmp_path / "right_clash.csv", rows)
    report = rectify_mosaic(
        [_inputs(scene, "left"), _inputs(scene, "right", path)],
        tmp_path / "o",
        RasterSettings(gsd_m=0.02, extent=EXTENT, formats=("tif",)),
        stem="c",
        solve_settings=SolveSettings(scale="1:50"),
    )
    ids = {e["id"] for e in report["mosaic"]["shared_points"]}
    assert shared[0] not in ids and shared[1] not in ids and ids == set(shared[2:])
    assert any(shared[1] in w and "not compared" in w for w in report["warnings"])


# ---------------------------------------------------------------------------- map and report
def test_contribution_map_two_colours_and_shares(runs):
    report = runs["report"]
    photos = report["mosaic"]["photos"]
    assert [p["name"] for p in photos] == list(NAMES)
    shares = [p["share"] for p in photos]
    assert sum(shares) == pytest.approx(1.0, abs=1e-9) and min(shares) > 0.3
    img = _contribution(runs)
    assert max(img.shape[:2]) <= 800
    colours = {tuple(int(v) for v in c) for c in img.reshape(-1, 3)}
    own = [tuple(PALETTE[k][::-1]) for k in range(2)]
    light = [tuple(tint(PALETTE[k])[::-1]) for k in range(2)]
    assert colours <= set(own) | set(light) | {(0, 0, 0), (236, 236, 236)}, colours
    counts = [int(np.all(img == c, axis=2).sum()) for c in own + light]
    assert all(n > 1000 for n in counts), counts  # each photo alone and in the overlap
    # the shares are the label areas: left's colour to the left of right's
    left_cols = np.nonzero(np.all(img == own[0], axis=2) | np.all(img == light[0], axis=2))[1]
    right_cols = np.nonzero(np.all(img == own[1], axis=2) | np.all(img == light[1], axis=2))[1]
    assert np.median(left_cols) < np.median(right_cols)
    n_px = sum(counts)
    assert shares[0] == pytest.approx((counts[0] + counts[2]) / n_px, abs=0.01)


def test_report_keeps_the_single_photo_keys(scene, runs):
    report, single = runs["report"], runs["report_left"]
    assert set(single) <= set(report)
    mos = report["mosaic"]
    primary = max(range(2), key=lambda k: mos["photos"][k]["share"])
    assert mos["primary"] == NAMES[primary]
    assert report["homography"] == runs[f"report_{NAMES[primary]}"]["homography"]
    assert report["n_control"] == sum(runs[f"report_{n}"]["n_control"] for n in NAMES)
    assert report["n_check"] == sum(runs[f"report_{n}"]["n_check"] for n in NAMES)
    assert {e["photo"] for e in report["check"]} == set(NAMES)
    v = np.array([[e["residual_x_m"], e["residual_y_m"]] for n in NAMES for e in runs[f"report_{n}"]["check"]])
    assert report["rmse_check_m"] == pytest.approx(np.sqrt((v**2).sum(axis=1).mean()))
    assert report["verdict"] == "pass" and all(p["verdict"] == "pass" for p in mos["photos"])
    for k, n in enumerate(NAMES):
        assert mos["photos"][k]["rmse_check_m"] == pytest.approx(runs[f"report_{n}"]["rmse_check_m"])
        assert mos["photos"][k]["report"]["homography"] == runs[f"report_{n}"]["homography"]
    # files on disk: the products of one photo plus the contribution map; JSON = returned report
    names = set(os.listdir(runs["dir"]))
    assert set(report["raster"]["files"]) <= names
    assert {
        "south.tif",
        "south.png",
        "south.pgw",
        "south.report.json",
        "south.report.html",
        "south.mosaic.png",
    } <= names
    assert not [n for n in names if n.startswith(".")]
    assert json.loads((runs["dir"] / "south.report.json").read_text()) == json.loads(json.dumps(report))
    html = (runs["dir"] / "south.report.html").read_text()
    assert 'id="mosaic"' in html and "data:image/png;base64," in html and html.count('id="mosaic"') == 1
    assert report["gsd_map"]["min_m"] < report["gsd_map"]["max_m"]
    done = [d for d, _ in runs["progress"]]
    assert done == sorted(done) and runs["progress"][-1][0] == runs["progress"][-1][1] == 2 * 600


def test_section_html_escapes_and_lists_photos(runs):
    report = json.loads(json.dumps(runs["report"]))
    report["mosaic"]["photos"][0]["name"] = "<script>x</script>"
    report["mosaic"]["shared_points"][0]["id"] = "a&b"
    html = contribution_section_html(report, b"\x89PNG")
    assert "<script>" not in html and "&lt;script&gt;" in html and "a&amp;b" in html
    assert html.startswith('<section id="mosaic">') and html.count("<tr") >= 3
    assert "data:image/png;base64," in html


def test_view_cosine_matches_the_scene(scene):
    shot = scene["shots"]["left"]
    XY = np.array([[1.0, 1.0], [8.0, 3.0], [12.0, 5.0]])

    class T:  # the exact transform of the shot
        params = shot.homography_px_to_m()

    P = np.c_[XY, np.zeros(3)]
    ray = P - shot.C
    expected = np.abs(ray[:, 2]) / np.linalg.norm(ray, axis=1)
    assert view_cosine(shot.camera, PlaneSurface(T), XY) == pytest.approx(expected, abs=1e-9)


def test_seam_keeps_clear_of_a_better_photos_border():
    """Photo B is twice as fine as A but ends at column 150: the seam must not sit on B's
    border (where B's last pixels are resampled from its edge), but FEATHER_PX / 2 inside."""
    H, W = 60, 400
    valid_a = np.full((H, W), 255, np.uint8)
    valid_b = np.zeros((H, W), np.uint8)
    valid_b[:, 150:] = 255
    sa = score_map(np.full((H, W), 1.0, np.float32), valid_a)
    sb = score_map(np.full((H, W), 2.0, np.float32), valid_b)
    assert (sb[:, :150] == -1).all() and (sa >= 0).all()
    first_b = np.argmax(sb > sa, axis=1)
    assert np.all(np.abs(first_b - (150 + FEATHER_PX / 2)) <= 1.5), first_b
    assert np.all(sb[:, 150 + FEATHER_PX + 2 :] == 2.0)


# ---------------------------------------------------------------------------- errors
def test_bad_inputs_raise_clear_errors(scene, tmp_path):
    left = _inputs(scene, "left")
    with pytest.raises(SettingsError, match="at least one photo"):
        rectify_mosaic([], tmp_path, stem="x")
    with pytest.raises(SettingsError, match="blend"):
        rectify_mosaic([left], tmp_path, RasterSettings(gsd_m=GSD), stem="x", blend="median")
    with pytest.raises(SettingsError, match="right.*decoded"):
        rectify_mosaic(
            [left, dataclasses.replace(_inputs(scene, "right"), photo=None)],
            tmp_path,
            RasterSettings(gsd_m=GSD),
            stem="x",
        )
    deep = dataclasses.replace(left.photo, image=left.photo.image.astype(np.uint16) * 257)
    with pytest.raises(ImageError, match="bit depth"):
        rectify_mosaic(
            [left, dataclasses.replace(_inputs(scene, "right"), photo=deep)],
            tmp_path,
            RasterSettings(gsd_m=GSD),
            stem="x",
        )
    few = dataclasses.replace(left.points, points=left.points.points[:3])
    with pytest.raises(RectifyError, match="mosaic photo right") as info:
        rectify_mosaic(
            [left, dataclasses.replace(_inputs(scene, "right"), points=few)],
            tmp_path,
            RasterSettings(gsd_m=GSD),
            stem="x",
        )
    assert isinstance(info.value, (PointsError, SettingsError, ValueError))
    assert not os.listdir(tmp_path)


# ---------------------------------------------------------------------------- precision and exposure
def _rmse(errors, ids):
    return float(np.sqrt(np.mean([errors[i] ** 2 for i in ids])))


def _singles_and_mosaic(scene, right, out):
    """Target errors of the mosaic (left + ``right``) and of each photo alone; the report."""
    raster = RasterSettings(gsd_m=GSD, extent=EXTENT, formats=("tif",))
    report = rectify_mosaic(
        [_inputs(scene, "left"), right], out / "m", raster, stem="m", solve_settings=SolveSettings(scale="1:50")
    )
    errors = {"mosaic": _target_errors(_read(out / "m" / "m.tif")[0], scene["texture"])}
    for n, inp in (("left", _inputs(scene, "left")), ("right", right)):
        rectify_photo(inp, out / n, raster, stem=n, solve_settings=SolveSettings(scale="1:50"))
        errors[n] = _target_errors(_read(out / n / f"{n}.tif")[0], scene["texture"])
    return errors, report


def test_poorly_solved_photo_gives_way_to_the_better_one(scene, runs, tmp_path):
    """The right photo solved from 5 control points with 1.5 px noise: its predicted sigma is
    large, so the overlap goes to the left photo and the mosaic's targets are no worse than
    the best single photo's on the targets that photo covers."""
    rows = list(csv.DictReader(open(scene["root"] / "right.csv")))
    rng = np.random.default_rng(5)
    keep = {r["id"] for r in rows if r["role"] == "control"}
    keep = set(sorted(keep)[:5])
    for r in rows:
        if r["role"] == "control" and r["id"] not in keep:
            r["role"] = "check"
        if r["id"] in keep:
            r["x_px"], r["y_px"] = (str(float(r[k]) + rng.normal(0.0, 1.5)) for k in ("x_px", "y_px"))
    right = _inputs(scene, "right", _write_rows(tmp_path / "right_bad.csv", rows))
    errors, report = _singles_and_mosaic(scene, right, tmp_path)
    rmse = {n: _rmse(errors[n], errors[n]) for n in NAMES}
    best = min(NAMES, key=rmse.get)
    assert best == "left" and rmse["right"] > 5 * rmse["left"], rmse
    assert _rmse(errors["mosaic"], errors[best]) <= rmse[best]
    photos = {p["name"]: p for p in report["mosaic"]["photos"]}
    normal = {p["name"]: p for p in runs["report"]["mosaic"]["photos"]}
    assert photos["right"]["sigma_m"] > 3 * photos["left"]["sigma_m"]
    assert photos["right"]["sigma_max_m"] >= photos["right"]["sigma_m"]
    assert photos["right"]["share"] < normal["right"]["share"] - 0.1
    assert photos["left"]["share"] + photos["right"]["share"] == pytest.approx(1.0)


def test_one_ev_darker_photo_is_balanced(scene, runs, tmp_path):
    """The right photo at half the brightness: its gain is ~2, the two halves of the mosaic
    have the true texture's brightness ratio within 3 %, and the targets are as good as
    the best (normally exposed) single photo's."""
    dark = (cv2.imread(str(scene["root"] / "right.png")).astype(np.float64) * 0.5).round().astype(np.uint8)
    cv2.imwrite(str(tmp_path / "right.png"), dark)
    right = load_inputs(
        scene["root"] / "right.csv",
        str(scene["root"] / "right.json"),
        image_path=tmp_path / "right.png",
        points_frame="raw",
    )
    errors, report = _singles_and_mosaic(scene, right, tmp_path)
    mos = report["mosaic"]
    assert mos["exposure"]["reference"] == "left"
    gains = {p["name"]: p["gain"] for p in mos["photos"]}
    assert gains["left"] == [1.0, 1.0, 1.0]
    assert gains["right"] == pytest.approx([2.0] * 3, rel=0.02)
    assert mos["exposure"]["overlaps"][0]["ratio"] == pytest.approx(gains["right"], rel=1e-5)  # the prior: 1e-6
    img, valid, _ = _read(tmp_path / "m" / "m.tif")
    g, t = _grey(img), _grey(scene["truth"])
    half = np.zeros_like(valid)
    half[:, :800] = True
    ratio = (g[valid & half].mean() / t[valid & half].mean()) / (g[valid & ~half].mean() / t[valid & ~half].mean())
    assert abs(ratio - 1.0) < 0.03, ratio
    # without the gains the step would be the full 1 EV
    assert _grey(dark).mean() < 0.51 * _grey(cv2.imread(str(scene["root"] / "right.png"))).mean()
    # targets: against the normally exposed single photos (the dark photo alone measures its
    # targets from half the grey levels, which the finder sees as noise of a few 0.001 px)
    single = {n: _target_errors(runs[n][0], scene["texture"]) for n in NAMES}
    best = min(NAMES, key=lambda n: _rmse(single[n], single[n]))
    assert _rmse(errors["mosaic"], single[best]) <= _rmse(single[best], single[best])
    assert set(errors["mosaic"]) >= set(single["left"]) | set(single["right"])


def test_precision_and_gains_reported_for_the_normal_scene(runs):
    mos = runs["report"]["mosaic"]
    for p in mos["photos"]:
        assert 0.001 < p["sigma_m"] <= p["sigma_max_m"] < 0.02
        assert p["gain"] == [1.0, 1.0, 1.0]  # equal exposure: within the dead band, not applied
    assert mos["exposure"]["overlaps"][0]["pixels"] > 1000


def test_exact_fit_has_unknown_precision(scene):
    from rectify.mosaic.quality import precision_map

    left = _inputs(scene, "left")
    settings, _ = raster_solve_settings(RasterSettings(gsd_m=GSD), SolveSettings(scale="1:50"))
    four = dataclasses.replace(left.points, points=tuple(p for p in left.points.points if p.role == "control")[:4])
    sol = solve(four, left.camera, left.image_size, settings)
    sigma = precision_map(sol, np.array([0.01, np.nan]), np.array([[3.0, 3.0], [4.0, 3.0]]))
    assert np.isinf(sigma[0]) and np.isnan(sigma[1])
