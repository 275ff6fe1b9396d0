"""`rectify image` end to end on a facade rendered through a known distorted camera,
and on the real graffiti pair."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest
import rasterio
from helpers import invoke
from refusal import assert_refused

from rectify.cli import cli
from rectify.formats.camera_files import write_camera
from rectify.formats.world_file import read_world_file
from rectify.synthetic import find_targets, make_points, oblique_scene, write_points_csv

DATA = os.path.join(os.path.dirname(__file__), "data")


@pytest.fixture(scope="module")
def facade(tmp_path_factory):
    """A 12 m x 8 m facade photographed obliquely (1200x900 px) with strong distortion."""
    root = tmp_path_factory.mktemp("image")
    texture, shot = oblique_scene(yaw_deg=30, pitch_deg=5, image_size=(1200, 900), distortion="strong", seed=4)
    photo = shot.render(texture, supersample=2)
    cv2.imwrite(str(root / "south.png"), photo)
    ids = list(texture.targets)
    XY = texture.target_xy(ids)
    uv_true, _ = shot.project(XY)
    r_px = np.full(len(ids), 0.6 * texture.target_radius_m / np.median(shot.gsd(XY)))
    measured = find_targets(photo, uv_true, r_px)
    roles = ["control" if k % 2 == 0 else "check" for k in range(len(ids))]
    rows = make_points(shot, dict(zip(ids, XY)), roles, uv=measured)
    write_points_csv(root / "south.csv", rows)
    write_camera(shot.camera, root / "camera.json", "json")
    return root, texture, shot, rows


def run(*args):
    return invoke(cli, *args)


def test_outputs_georeferenced_and_targets_in_place(facade, tmp_path):
    root, texture, shot, rows = facade
    out = tmp_path / "out"
    gsd = 0.01
    r = run(
        "image",
        root / "south.png",
        "--points",
        root / "south.csv",
        "--camera",
        root / "camera.json",
        "--gsd",
        gsd,
        "--extent=0,0,12,8",
        "--scale",
        "1:100",
        "--format",
        "tif",
        "--format",
        "png",
        "-o",
        out,
    )
    assert r.exit_code == 0, r.output + r.stderr
    names = set(os.listdir(out))
    assert {"south.tif", "south.png", "south.pgw", "south.report.json", "south.report.html"} <= names
    assert not [n for n in names if n.startswith(".") or n.endswith(".tmp")], names

    with rasterio.open(out / "south.tif") as ds:
        assert (ds.width, ds.height) == (1200, 800)
        t = ds.transform
        assert (t.a, t.e, t.c, t.f) == pytest.approx((gsd, -gsd, 0.0, 8.0), abs=1e-12)
        img = ds.read([3, 2, 1]).transpose(1, 2, 0)  # RGB bands -> BGR
        alpha = ds.read(4)
        assert ds.tags()["verdict"] in ("pass", "fail")
    # World file of the PNG: the same grid, stated at the centre of the top-left pixel.
    assert read_world_file(out / "south.pgw") == t

    # Targets in the rectified image lie where the truth says (check points included).
    XY = np.array([[r_["X_true"], r_["Y_true"]] for r_ in rows])
    approx = np.c_[(XY[:, 0] - t.c) / gsd - 0.5, (t.f - XY[:, 1]) / gsd - 0.5]
    found = find_targets(img, approx, 0.6 * texture.target_radius_m / gsd, strict=False)
    err_px = np.hypot(*(found - approx).T)
    ok = np.isfinite(err_px)
    assert ok.sum() >= 0.8 * len(rows)
    assert np.median(err_px[ok]) < 0.15 and err_px[ok].max() < 0.5, err_px

    rep = json.loads((out / "south.report.json").read_text())
    assert rep["raster"]["extent"] == pytest.approx([0, 0, 12, 8])
    assert rep["raster"]["gsd_m"] == pytest.approx(gsd)
    assert rep["rmse_check_m"] < 0.5 * gsd
    assert rep["verdict"] == "pass"
    # The photo resolves 11-16 mm per pixel on this facade: none of it meets 1:100's 10 mm.
    truth = shot.gsd(np.array([[x, y] for x in np.linspace(0, 12, 25) for y in np.linspace(0, 8, 17)]))
    g = rep["gsd_map"]
    assert g["min_m"] == pytest.approx(truth.min(), rel=0.05)
    assert g["max_m"] == pytest.approx(truth.max(), rel=0.05)
    assert g["share_meeting_design"] == (0.0 if truth.min() > 0.01 else pytest.approx(np.mean(truth <= 0.01), abs=0.05))
    # Alpha: opaque where the photo sees the facade.
    assert alpha.max() == 255


def test_nodata_outside_the_photo(facade, tmp_path):
    root, *_ = facade
    out = tmp_path / "wide"
    r = run(
        "image",
        root / "south.png",
        "--points",
        root / "south.csv",
        "--camera",
        root / "camera.json",
        "--gsd",
        0.05,
        "--extent=-30,-20,40,30",
        "--format",
        "tif",
        "-o",
        out,
    )
    assert r.exit_code == 0, r.stderr
    with rasterio.open(out / "wide.tif" if (out / "wide.tif").exists() else out / "south.tif") as ds:
        alpha = ds.read(ds.count)
        data = ds.read(1)
    assert alpha[0, 0] == 0 and alpha[-1, -1] == 0 and alpha.min() == 0 and alpha.max() == 255
    assert (data[alpha == 0] == 0).all()


def test_automatic_extent_covers_control_points(facade, tmp_path):
    root, texture, shot, rows = facade
    out = tmp_path / "auto"
    r = run(
        "image",
        root / "south.png",
        "--points",
        root / "south.csv",
        "--camera",
        root / "camera.json",
        "--scale",
        "1:100",
        "--format",
        "jpg",
        "-o",
        out,
    )
    assert r.exit_code == 0, r.stderr
    rep = json.loads((out / "south.report.json").read_text())
    x0, y0, x1, y1 = rep["raster"]["extent"]
    XY = np.array([[p["X"], p["Y"]] for p in rep["control"] + rep["check"]])
    assert x0 <= XY[:, 0].min() and x1 >= XY[:, 0].max() and y0 <= XY[:, 1].min() and y1 >= XY[:, 1].max()
    assert rep["raster"]["gsd_m"] == pytest.approx(0.01)  # design GSD of 1:100
    assert {"south.jpg", "south.jgw"} <= set(os.listdir(out))
    assert "south.tif" not in os.listdir(out)


def test_default_outputs(facade, tmp_path):
    root, *_ = facade
    r = run("image", root / "south.png", "--points", root / "south.csv", "--gsd", 0.02, "-o", tmp_path)
    assert r.exit_code == 0, r.stderr
    assert {"south.tif", "south.jpg", "south.jgw", "south.dxf", "south.report.json", "south.report.html"} <= set(
        os.listdir(tmp_path)
    )
    r = run(
        "image", root / "south.png", "--points", root / "south.csv", "--gsd", 0.02, "--no-dxf", "-o", tmp_path / "n"
    )
    assert r.exit_code == 0 and "south.dxf" not in os.listdir(tmp_path / "n")


@pytest.mark.parametrize(
    "extra, needles",
    [
        (["--gsd", "0.01", "--extent=3,3,3,5"], ["extent"]),
        (["--gsd", "0.00001"], ["--force"]),
        (["--scale", "1:50", "--interp", "lanczos", "--extent=0,0,1,x"], ["--extent"]),
        ([], ["--gsd", "--scale"]),
    ],
)
def test_bad_settings_one_line(facade, tmp_path, extra, needles):
    root, *_ = facade
    r = run(
        "image",
        root / "south.png",
        "--points",
        root / "south.csv",
        "--camera",
        root / "camera.json",
        *extra,
        "-o",
        tmp_path / "o",
    )
    assert r.exit_code == 2, r.output
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err
    for n in needles:
        assert n in err
    assert not (tmp_path / "o").exists() or not os.listdir(tmp_path / "o")


def test_bad_photos_one_line(facade, tmp_path):
    root, *_ = facade
    bad = tmp_path / "broken.jpg"
    bad.write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    r = run("image", bad, "--points", root / "south.csv", "--gsd", 0.01, "-o", tmp_path / "o")
    assert r.exit_code == 2 and "broken.jpg" in r.stderr
    square = tmp_path / "square.png"
    cv2.imwrite(str(square), np.zeros((900, 900, 3), np.uint8))
    r = run(
        "image",
        square,
        "--points",
        root / "south.csv",
        "--camera",
        root / "camera.json",
        "--gsd",
        0.01,
        "-o",
        tmp_path / "o",
    )
    assert r.exit_code == 2 and "900x900" in r.stderr.replace(" x ", "x"), r.stderr
    r = run("image", tmp_path / "nothere.jpg", "--points", root / "south.csv", "--gsd", 0.01, "-o", tmp_path / "o")
    assert r.exit_code == 2 and "nothere.jpg" in r.stderr


def test_inputs_not_modified(facade, tmp_path):
    root, *_ = facade
    before = {p: (root / p).read_bytes() for p in ("south.png", "south.csv", "camera.json")}
    run(
        "image",
        root / "south.png",
        "--points",
        root / "south.csv",
        "--camera",
        root / "camera.json",
        "--gsd",
        0.02,
        "-o",
        tmp_path / "o",
    )
    assert before == {p: (root / p).read_bytes() for p in before}


def test_graffiti_real_pair(tmp_path):
    """graf3 rectified into graf1's frame (H13 maps graf1 pixels to graf3 pixels) from five
    points correlates with graf1 as well as rectifying with the exact H does."""
    fs = cv2.FileStorage(os.path.join(DATA, "H1to3p.xml"), cv2.FILE_STORAGE_READ)
    H = fs.getNode("H13").mat()
    fs.release()
    u1 = np.array([[120, 100], [680, 90], [700, 540], [110, 560], [400, 320], [250, 450]], float)
    u3 = cv2.perspectiveTransform(u1.reshape(-1, 1, 2), H).reshape(-1, 2)
    gsd = 0.001
    XY = np.c_[(u1[:, 0] + 0.5) * gsd, (640 - (u1[:, 1] + 0.5)) * gsd]
    pts = tmp_path / "graf.csv"
    pts.write_text(
        "id,x_px,y_px,X,Y\n" + "".join(f"g{i},{u3[i, 0]},{u3[i, 1]},{XY[i, 0]},{XY[i, 1]}\n" for i in range(len(u1)))
    )
    out = tmp_path / "g"
    r = run("image", os.path.join(DATA, "graf3.png"), "--points", pts, "--gsd", gsd, "--extent=0,0,0.8,0.64", "-o", out)
    assert r.exit_code == 0, r.stderr
    with rasterio.open(out / "graf3.tif") as ds:
        rect = ds.read([3, 2, 1]).transpose(1, 2, 0)
        alpha = ds.read(4) > 0
    g1 = cv2.imread(os.path.join(DATA, "graf1.png"))
    a = cv2.cvtColor(rect, cv2.COLOR_BGR2GRAY)[alpha].astype(float)
    b = cv2.cvtColor(g1, cv2.COLOR_BGR2GRAY)[alpha].astype(float)
    ncc = np.corrcoef(a, b)[0, 1]
    print(f"graffiti NCC {ncc:.4f}")
    assert ncc > 0.84, ncc


SAMPLES = os.path.join(os.path.dirname(__file__), "..", "samples")


@pytest.mark.parametrize("scale, sufficient", [("1:50", False), ("1:200", True)])
def test_resolution_is_part_of_the_verdict(tmp_path, scale, sufficient):
    """The sample's photo resolves 5.7-12 mm: not enough for 1:50 (design GSD 5 mm) anywhere,
    enough for 1:200 (20 mm) everywhere. The CLI, the JSON and the HTML report all say so."""
    r = invoke(
        cli,
        "image",
        os.path.join(SAMPLES, "facade.jpg"),
        "--points",
        os.path.join(SAMPLES, "facade_points.csv"),
        "--camera",
        os.path.join(SAMPLES, "camera.json"),
        "--scale",
        scale,
        "--no-dxf",
        "-o",
        tmp_path,
    )
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "facade.report.json").read_text())
    res = report["resolution"]
    g = report["gsd_map"]
    assert res["sufficient"] is sufficient and res["verdict"] == ("pass" if sufficient else "fail")
    assert res["share_insufficient"] == pytest.approx(1.0 - g["share_meeting_design"])
    line = next(ln for ln in r.output.splitlines() if ln.startswith("verdict:"))
    assert "for geometry" in line and f"resolution {'sufficient' if sufficient else 'insufficient'} for {scale}" in line
    html = (tmp_path / "facade.report.html").read_text()
    assert 'id="resolution"' in html and ("insufficient" in html) is not sufficient


def test_hostile_camera_and_points_named_nothing_written(facade, tmp_path):
    """A focal length of 1e-300 px, a precision of 1e-300 px and collinear points: one line
    naming the file (and key, line, point), no numpy warnings, no outputs."""
    root, _, _, rows = facade
    cam = tmp_path / "tiny.json"
    d = json.loads((root / "camera.json").read_text())
    d["fx"] = 1e-300
    cam.write_text(json.dumps(d))
    sig = tmp_path / "sigmas.csv"
    sig.write_text(
        "id,x_px,y_px,X,Y,role,sigma_px\n"
        + "".join(
            f"{r['id']},{r['x_px']},{r['y_px']},{r['X']},{r['Y']},{r['role']},{'1e-300' if k == 2 else ''}\n"
            for k, r in enumerate(rows)
        )
    )
    flat = tmp_path / "collinear.csv"
    flat.write_text("id,x_px,y_px,X,Y\na,100,100,0,0\nb,200,200,1,1\nc,300,300,2,2\nd,100,800,0,1\n")
    out = tmp_path / "o"
    for extra, named, fragments in (
        (["--points", root / "south.csv", "--camera", cam], cam, ["fx", "at least"]),
        (["--points", sig, "--camera", root / "camera.json"], sig, ["line 4", f"point {rows[2]['id']}", "sane range"]),
        (["--points", flat], flat, ["a, b, c", "straight line"]),
    ):
        assert_refused(["image", root / "south.png", *extra, "--gsd", 0.01, "-o", out], named, *fragments)
        assert not out.exists() or not os.listdir(out)


def test_size_mismatch_names_the_photo_and_the_calibration_file(facade, tmp_path):
    root, *_ = facade
    square = tmp_path / "square.png"
    cv2.imwrite(str(square), np.zeros((900, 900, 3), np.uint8))
    out = tmp_path / "o"
    args = ["image", square, "--points", root / "south.csv", "--camera", root / "camera.json", "--gsd", 0.01, "-o", out]
    line = assert_refused(args, square, "900x900", "1200x900")
    assert f"read from {root / 'camera.json'}" in line or str(root / "camera.json") in line, line
    assert not out.exists() or not os.listdir(out)


def test_failed_run_leaves_no_new_output_folder(tmp_path):
    """A run that fails after -o is named (here: the JPEG decoded after the solve is cut
    short) leaves no new folder, not even the parents it would have created; an existing
    folder keeps exactly what it had."""
    from refusal import assert_refused, tree_digest

    samples = os.path.join(os.path.dirname(DATA), "..", "samples")
    photo = tmp_path / "cut.jpg"
    with open(os.path.join(samples, "facade.jpg"), "rb") as fh:
        photo.write_bytes(fh.read()[:300_000])
    args = ["--points", os.path.join(samples, "facade_points.csv"), "--camera", os.path.join(samples, "camera.json")]
    args += ["--scale", "1:50", "--gsd", "0.02"]
    out = tmp_path / "new" / "deeper" / "out"
    assert_refused(["image", photo, *args, "-o", out], photo, "cut short")
    assert not (tmp_path / "new").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "cut.report.json").write_text("{}")
    before = tree_digest(kept)
    assert_refused(["image", photo, *args, "-o", kept], photo, "cut short")
    assert tree_digest(kept) == before and sorted(os.listdir(kept)) == ["cut.report.json"]


def test_staged_outputs_removes_only_the_folders_it_made(tmp_path):
    from rectify.writers import staging

    with pytest.raises(RuntimeError), staging.staged_outputs(tmp_path / "a" / "b", "x") as stage:
        open(os.path.join(stage, "x.tif"), "w").close()
        raise RuntimeError("the run fails")
    assert os.listdir(tmp_path) == []
    with staging.staged_outputs(tmp_path / "a" / "b", "x") as stage:
        open(os.path.join(stage, "x.tif"), "w").close()
    assert os.listdir(tmp_path / "a" / "b") == ["x.tif"]


def test_note_too_long_for_the_shapefile_names_the_elements_file(tmp_path):
    """The elements' shapefile cannot hold a 300-byte note: one line naming the GeoJSON it
    came from, exit 2, no output folder."""
    from refusal import assert_refused

    from rectify.elements import Element, Elements
    from rectify.formats.geojson import write_geojson

    samples = os.path.join(os.path.dirname(DATA), "..", "samples")
    long = tmp_path / "long.geojson"
    write_geojson(Elements((Element("a", "L", "line", [(0, 0), (1, 1)], {"note": "x" * 300}),)), long)
    out = tmp_path / "out"
    args = ["--points", os.path.join(samples, "facade_points.csv"), "--camera", os.path.join(samples, "camera.json")]
    args += ["--scale", "1:50", "--gsd", "0.02", "--elements", long, "-o", out]
    line = assert_refused(["image", os.path.join(samples, "facade.jpg"), *args], long, "note is 300 bytes long")
    assert str(long) in line and "shorten it" in line
    assert not out.exists()
    # checked before any work: before the photo is even looked at
    line = assert_refused(["image", tmp_path / "no-such.jpg", *args], long, "note is 300 bytes long")
    assert not out.exists()
