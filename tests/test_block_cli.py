"""``rectify image P1 P2 ... --points ...``: a block of photos through the command line, its
mosaic against the true texture, its report, its refusals; and the real graffiti photos
(graf1, graf3) of the OpenCV sample data with one control point in the second."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest
import rasterio
from block_scene import HEIGHT_M, WIDTH_M, block_photos, rendered, write_block
from refusal import assert_refused, run_cli, tree_digest
from test_block_support import APART, three_photos

from rectify.formats.camera_files import write_camera

DATA = os.path.join(os.path.dirname(__file__), "data")  # graf1, graf3, H1to3p.xml: see data/PROVENANCE.md


@pytest.fixture(scope="module")
def block_dir(tmp_path_factory):
    tex, shots, imgs = rendered()
    folder = tmp_path_factory.mktemp("block")
    paths, csvs = write_block(folder / "in", imgs, block_photos(shots))
    cam = str(folder / "in" / "cam.yml")
    write_camera(shots[0].camera, cam)
    return folder, paths, csvs, cam


@pytest.fixture(scope="module")
def written(block_dir):
    folder, paths, csvs, cam = block_dir
    out = folder / "out"
    args = ["image", *paths]
    for c in csvs:
        args += ["--points", c]
    result, caught = run_cli(*args, "--camera", cam, "--gsd", "0.01", "--format", "tif", "--no-dxf", "-o", out)
    assert result.exit_code == 0, result.output + result.stderr
    assert not caught, caught
    with open(out / "p1_block.report.json") as fh:
        return out, json.load(fh), result.output


def test_the_block_report(written):
    out, r, text = written
    t, b = r["tie_points"], r["block"]
    assert t["count"] > 100 and t["rms_px"] <= 0.3 and t["rms_m"] < 0.005
    assert [p["photos"] for p in t["pairs"]] == [["p1", "p2"], ["p2", "p3"], ["p3", "p4"]]
    assert all(p["ties"] >= 30 and p["rms_px"] <= 0.3 for p in t["pairs"])
    assert any(p["photos"] == ["p1", "p3"] for p in t["rejected_pairs"])  # windows of photos that do not overlap
    assert b["n_photos"] == 4 and 0.7 < b["sigma0"] < 1.3 and b["redundancy"] == r["redundancy"]
    assert r["n_control"] == 6 and r["n_check"] == 11 and len(b["check"]) == 11
    assert r["rmse_check_m"] == pytest.approx(b["rmse_check_m"]) and r["rmse_check_m"] < 0.012
    assert {e["photo"] for e in r["control"]} == {"p1", "p2", "p3", "p4"}
    assert "block" in text and "tie points" in text
    assert sorted(os.listdir(out)) == sorted(r["raster"]["files"])
    pic = b["picture"]
    assert pic["file"] == "p1_block.block.png" and 0 < pic["sigma_median_m"] <= pic["sigma_max_m"] < 0.05
    assert cv2.imread(str(out / pic["file"])).shape[1] == 1400
    html = (out / "p1_block.report.html").read_text()
    assert 'id="block"' in html and "Block adjustment" in html


def _truth_on_grid(tex, transform, shape, gsd):
    """The true texture (grey, float) sampled at the output pixel centres, box-filtered to the GSD."""
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    X = transform.c + (cols + 0.5) * gsd
    Y = transform.f - (rows + 0.5) * gsd
    grey = cv2.cvtColor(tex.image, cv2.COLOR_BGR2GRAY).astype(np.float32)
    k = max(1, int(round(gsd * tex.px_per_m)))
    grey = cv2.blur(grey, (k, k))
    mx = (X * tex.px_per_m - 0.5).astype(np.float32)
    my = ((tex.height_m - Y) * tex.px_per_m - 0.5).astype(np.float32)
    return cv2.remap(grey, mx, my, cv2.INTER_LINEAR, borderValue=np.nan)


def _ncc(a, b):
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


def test_the_overlaps_are_as_sharp_as_the_rest(written):
    out, r, _ = written
    tex, shots, _ = rendered()
    with rasterio.open(out / "p1_block.tif") as src:
        data = src.read([1, 2, 3]).transpose(1, 2, 0)
        alpha = src.read(4) > 0
        transform = src.transform
    grey = cv2.cvtColor(np.ascontiguousarray(data), cv2.COLOR_RGB2GRAY).astype(np.float32)
    truth = _truth_on_grid(tex, transform, grey.shape, r["raster"]["gsd_m"])
    seen = np.zeros(len(np.arange(0.5, WIDTH_M - 0.5, 0.5)), int)
    strips = []
    for i, x0 in enumerate(np.arange(0.5, WIDTH_M - 0.5, 0.5)):  # 0.5 m strips over the wall
        XY = np.array([[x0 + 0.25, y] for y in np.linspace(0.3, HEIGHT_M - 0.3, 9)])
        seen[i] = sum(bool(np.all((s.project(XY)[0] >= 5) & (s.project(XY)[0] <= [1195, 795]))) for s in shots)
        c0 = int((x0 - transform.c) / transform.a)
        rows = slice(int((transform.f - (HEIGHT_M - 0.3)) / -transform.e), int((transform.f - 0.3) / -transform.e))
        sl = (rows, slice(c0, c0 + 50))
        ok = alpha[sl] & np.isfinite(truth[sl])
        strips.append(_ncc(grey[sl][ok], truth[sl][ok]))
    strips = np.array(strips)
    overlap, single = strips[seen >= 2], strips[seen == 1]
    assert len(overlap) >= 6 and len(single) >= 20
    assert single.mean() > 0.9
    assert abs(overlap.mean() - single.mean()) <= 0.02


def test_counts_that_differ_are_refused(block_dir, tmp_path):
    _, paths, csvs, cam = block_dir
    before = tree_digest(os.path.dirname(paths[0]))
    out = tmp_path / "out"
    assert_refused(
        ["image", *paths[:3], "--points", csvs[0], "--points", csvs[1], "-o", out, "--gsd", "0.01"],
        "",
        "3 photos and 2 points files",
    )
    assert not out.exists() and tree_digest(os.path.dirname(paths[0])) == before


def test_a_duplicate_photo_is_refused(block_dir, tmp_path):
    _, paths, csvs, _ = block_dir
    assert_refused(
        ["image", paths[0], paths[0], "--points", csvs[0], "--points", csvs[0], "-o", tmp_path / "o", "--gsd", "0.01"],
        paths[0],
        "given twice",
    )


def test_single_photo_options_are_refused_with_several(block_dir, tmp_path):
    _, paths, csvs, _ = block_dir
    assert_refused(
        ["image", *paths[:2], "--points", csvs[0], "--points", csvs[1], "--lines", csvs[0], "-o", tmp_path / "o"],
        "",
        "--lines applies to one photo",
    )


def test_an_unconnected_photo_is_refused_by_name(block_dir, tmp_path):
    _, paths, csvs, cam = block_dir
    line = assert_refused(
        [
            "image",
            paths[0],
            paths[3],
            "--points",
            csvs[0],
            "--points",
            csvs[3],
            "--camera",
            cam,
            "--gsd",
            "0.01",
            "-o",
            tmp_path / "o",
        ],
        "p1",
        "no path of ties",
    )
    assert "4 needed" in line and not (tmp_path / "o").exists()


def _graf_points(folder):
    fs = cv2.FileStorage(os.path.join(DATA, "H1to3p.xml"), cv2.FILE_STORAGE_READ)
    H = fs.getNode("H13").mat()
    fs.release()
    u1 = np.array([[120, 100], [680, 90], [700, 540], [110, 560], [400, 320]], float)
    u3 = cv2.perspectiveTransform(u1.reshape(-1, 1, 2), H).reshape(-1, 2)
    XY = np.c_[(u1[:, 0] + 0.5) * 0.001, (640 - (u1[:, 1] + 0.5)) * 0.001]
    for name, u, ids in (("b1.csv", u1, range(5)), ("b3.csv", u3, [4])):
        with open(folder / name, "w") as fh:
            fh.write("id,x_px,y_px,X,Y\n" + "".join(f"g{i},{u[i, 0]},{u[i, 1]},{XY[i, 0]},{XY[i, 1]}\n" for i in ids))
    return H


def test_real_photos_with_one_control_point_in_the_second(tmp_path):
    H = _graf_points(tmp_path)
    g1, g3 = os.path.join(DATA, "graf1.png"), os.path.join(DATA, "graf3.png")
    out = tmp_path / "out"
    result, _ = run_cli(
        "image", g1, g3, "--points", tmp_path / "b1.csv", "--points", tmp_path / "b3.csv", "--gsd", "0.001", "-o", out
    )
    assert result.exit_code == 0, result.stderr
    with open(out / "graf1_block.report.json") as fh:
        r = json.load(fh)
    assert r["tie_points"]["count"] > 50 and r["tie_points"]["rms_px"] < 0.5
    # graf3's adjusted photo-plane against the published homography, over graf1's frame
    H3 = np.array(r["block"]["photos"][1]["homography"])
    u3 = np.array([[x, y] for x in range(100, 700, 100) for y in range(100, 600, 100)], float)
    u1 = cv2.perspectiveTransform(u3.reshape(-1, 1, 2), np.linalg.inv(H)).reshape(-1, 2)
    inside = (u1[:, 0] > 0) & (u1[:, 0] < 800) & (u1[:, 1] > 0) & (u1[:, 1] < 640)
    truth = np.c_[(u1[:, 0] + 0.5) * 0.001, (640 - (u1[:, 1] + 0.5)) * 0.001]
    got = cv2.perspectiveTransform(u3.reshape(-1, 1, 2), H3).reshape(-1, 2)
    assert np.median(np.hypot(*(got - truth)[inside].T)) < 0.001  # one output pixel


def _one_file(csvs, path, rename=None):
    """The points files as one CSV with a photo column (``rename``: photo stem -> the name written)."""
    lines = ["photo,id,x_px,y_px,X,Y,role"]
    for c in csvs:
        stem = os.path.splitext(os.path.basename(c))[0]
        with open(c) as fh:
            lines += [f"{(rename or {}).get(stem, stem)},{row}" for row in fh.read().splitlines()[1:]]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_one_points_file_with_a_photo_column(block_dir, written, tmp_path):
    _, paths, csvs, cam = block_dir
    out = tmp_path / "one"
    one = _one_file(csvs, tmp_path / "all.csv")
    result, caught = run_cli(
        "image", *paths, "--points", one, "--camera", cam, "--gsd", "0.01", "--format", "tif", "--no-dxf", "-o", out
    )
    assert result.exit_code == 0 and not caught, result.stderr
    with open(out / "p1_block.report.json") as fh:
        r = json.load(fh)
    assert r["rmse_check_m"] == pytest.approx(written[1]["rmse_check_m"], rel=1e-6)
    assert r["mosaic"]["photos"][1]["points_file"] == f"{one} (photo p2.png)"


def test_a_points_file_naming_an_unknown_photo_is_refused(block_dir, tmp_path):
    _, paths, csvs, cam = block_dir
    one = _one_file(csvs, tmp_path / "all.csv", rename={"p3": "p9"})
    assert_refused(
        ["image", *paths, "--points", one, "--camera", cam, "--gsd", "0.01", "-o", tmp_path / "o"],
        "all.csv",
        "photo 'p9' is not among the photos given",
    )
    assert not (tmp_path / "o").exists()


def _mask(path, size, value: int = 255):
    cv2.imwrite(str(path), np.full((size[1], size[0]), value, np.uint8))
    return str(path)


def test_masks_pair_with_the_photos_and_keep_ties_out(block_dir, tmp_path):
    _, paths, csvs, cam = block_dir
    base = ["image", *paths, *[a for c in csvs for a in ("--points", c)], "--camera", cam, "--gsd", "0.01"]
    rest = ["--mask", "-"] * 3
    full = _mask(tmp_path / "full.png", (1200, 800))
    assert_refused([*base, "--mask", full, "-o", tmp_path / "a"], "", "1 --mask for 4 photos")
    small = _mask(tmp_path / "small.png", (100, 100))
    assert_refused([*base, "--mask", small, *rest, "-o", tmp_path / "b"], small, "100x100 px but photo p1")
    # p1 masked out entirely: it has no tie, and its two control points cannot hold it alone
    empty = _mask(tmp_path / "empty.png", (1200, 800), 0)
    assert_refused([*base, "--mask", empty, *rest, "-o", tmp_path / "c"], "p1", "no path of ties")
    assert not any((tmp_path / d).exists() for d in "abc")


def test_a_mask_with_one_photo_is_refused(block_dir, tmp_path):
    _, paths, csvs, _ = block_dir
    m = _mask(tmp_path / "m.png", (1200, 800))
    assert_refused(
        ["image", paths[0], "--points", csvs[0], "--mask", m, "--gsd", "0.01", "-o", tmp_path / "o"],
        "",
        "--mask says where the tie points of several photos may be",
    )


def test_a_photo_without_control_matched_on_repeated_windows_is_refused(tmp_path):
    ss, imgs, photos = three_photos(APART)
    paths, csvs = write_block(tmp_path / "in", imgs, photos)
    cam = str(tmp_path / "in" / "cam.yml")
    write_camera(ss[0].camera, cam)
    args = ["image", *paths, *[a for c in csvs for a in ("--points", c)], "--camera", cam, "--gsd", "0.01"]
    args += ["-o", tmp_path / "o"]
    assert_refused(args, "p3", "holds no control", "ties with p1", "mark 1 control point in it")
    assert not (tmp_path / "o").exists()
