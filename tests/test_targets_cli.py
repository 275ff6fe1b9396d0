"""`rectify targets`: points CSV, preview, table, partial results and one-line errors."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest
from helpers import assert_one_line_error, invoke
from PIL import Image
from refusal import assert_refused

from rectify.cli import cli
from rectify.formats import read_points
from rectify.formats.camera_files import write_camera
from rectify.formats.photo import raw_to_display
from rectify.formats.target_coords import read_coordinates
from rectify.synthetic import default_target_layout, facade_texture, oblique_scene
from rectify.synthetic.glazing import glazed_scene
from rectify.synthetic.targets import with_markers
from rectify.targets.coords import MarkerRule

SIZE = (1000, 750)
DATA = os.path.join(os.path.dirname(__file__), "data")


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """One photo with quadrant targets T01..T24 and markers 0..5 (points M0..M5), one without any."""
    root = tmp_path_factory.mktemp("targets")
    layout = default_target_layout(12.0, 8.0, inset_m=0.45)
    markers = {f"M{k}": (k, 1.2 + 2.0 * k, 4.0) for k in range(6)}
    _, shot = oblique_scene(
        yaw_deg=25.0, image_size=SIZE, distortion="mild", texture=facade_texture(12.0, 8.0, 120.0, targets={})
    )
    tex = with_markers(
        facade_texture(12.0, 8.0, 120.0, targets=layout, target_radius_m=0.16, labels=False), markers, 0.4
    )
    rng = np.random.default_rng(2)
    img = np.clip(shot.render(tex) + rng.normal(0, 2.0, (SIZE[1], SIZE[0], 3)), 0, 255).astype(np.uint8)
    cv2.imwrite(str(root / "photo.png"), img)
    blank = shot.render(facade_texture(12.0, 8.0, 120.0, targets={}, labels=False))
    cv2.imwrite(str(root / "blank.png"), blank)
    write_camera(shot.camera, root / "camera.yml", "opencv-yaml")
    ids = list(layout) + list(markers)
    XY = np.array(list(layout.values()) + [m[1:] for m in markers.values()])
    uv, _ = shot.project(XY)
    lines = ["id,X,Y,role,marker"] + [
        f"{i},{float(x)!r},{float(y)!r},{'check' if k % 4 == 3 else 'control'},{markers[i][0] if i in markers else ''}"
        for k, (i, (x, y)) in enumerate(zip(ids, XY))
    ]
    (root / "coords.csv").write_text("\n".join(lines) + "\n")
    (root / "seeds.csv").write_text(
        "id,x_px,y_px\n"
        + "".join(f"{ids[k]},{float(uv[k, 0]) + 0.3!r},{float(uv[k, 1]) - 0.2!r}\n" for k in (0, 5, 18, 23))
    )
    return dict(root=root, ids=ids, uv=uv, XY=XY)


def test_seeded_and_coded_targets_written_as_points(scene, tmp_path):
    root = scene["root"]
    out, prev = tmp_path / "points.csv", tmp_path / "targets.png"
    r = invoke(
        cli,
        "targets",
        root / "photo.png",
        "--coords",
        root / "coords.csv",
        "--camera",
        root / "camera.yml",
        "--seed",
        root / "seeds.csv",
        "--aruco",
        "aruco:DICT_4X4_50",
        "-o",
        out,
        "--preview",
        prev,
    )
    assert r.exit_code == 0, r.output + r.stderr
    assert "30 found (26 automatically), 0 suspect, 0 not found, of 30 targets" in r.output
    pts = read_points(out)
    assert len(pts) == 30
    for p in pts:
        k = scene["ids"].index(p.id)
        assert np.hypot(p.u - scene["uv"][k, 0], p.v - scene["uv"][k, 1]) < 0.15, p.id
        assert 0 < p.sigma_px < 0.2
        assert p.role == ("check" if k % 4 == 3 else "control")
    preview = cv2.imread(str(prev))
    assert preview.shape[:2] == (SIZE[1], SIZE[0])


def test_partial_result_lists_the_missing(scene, tmp_path):
    """A target off the photo and a marker id that is not on it: written, listed, not dropped."""
    root = scene["root"]
    coords = tmp_path / "coords.csv"
    coords.write_text((root / "coords.csv").read_text() + "FAR,40.0,4.0,control,\nM9,6.0,6.5,control,9\n")
    out = tmp_path / "points.csv"
    r = invoke(
        cli,
        "targets",
        root / "photo.png",
        "--coords",
        coords,
        "--camera",
        root / "camera.yml",
        "--seed",
        root / "seeds.csv",
        "--aruco",
        "DICT_4X4_50",
        "-o",
        out,
    )
    assert r.exit_code == 0, r.stderr
    text = out.read_text()
    assert "# not measured FAR:" in text and "# not measured M9: occluded or missing" in text
    assert "not used: FAR, M9" in r.stderr
    assert "FAR" in r.output and "not found" in r.output
    assert len(read_points(out)) == 30


def test_marker_rule_joins_marker_ids(tmp_path):
    (tmp_path / "c.csv").write_text("id,X,Y\nT07,1,2\nT08,3,4\n")
    rule = MarkerRule("T{id:02d}")
    assert rule(7) == "T07"
    assert [c.marker for c in read_coordinates(tmp_path / "c.csv")] == [None, None]
    for bad in ("T{id.__class__}", "{x}", "T{id!r}", "no field"):
        with pytest.raises(Exception, match="marker rule"):
            MarkerRule(bad)


def test_unknown_dictionary(scene, tmp_path):
    root = scene["root"]
    r = invoke(
        cli,
        "targets",
        root / "photo.png",
        "--coords",
        root / "coords.csv",
        "--aruco",
        "DICT_9X9_7",
        "-o",
        tmp_path / "p.csv",
    )
    assert_one_line_error(r, "DICT_9X9_7", "DICT_4X4_50", "DICT_APRILTAG_36H11")


def test_coordinates_without_ids(scene, tmp_path):
    (tmp_path / "c.csv").write_text("X,Y\n1,2\n3,4\n")
    r = invoke(
        cli,
        "targets",
        scene["root"] / "photo.png",
        "--coords",
        tmp_path / "c.csv",
        "--seed",
        scene["root"] / "seeds.csv",
        "-o",
        tmp_path / "p.csv",
    )
    assert_one_line_error(r, "c.csv", "id")


def test_seeds_that_do_not_belong_to_the_photo(scene, tmp_path):
    rng = np.random.default_rng(5)
    ids = scene["ids"]
    (tmp_path / "s.csv").write_text(
        "id,x_px,y_px\n"
        + "".join(f"{ids[k]},{rng.uniform(0, SIZE[0])},{rng.uniform(0, SIZE[1])}\n" for k in (0, 3, 5, 12, 18, 23))
    )
    r = invoke(
        cli,
        "targets",
        scene["root"] / "photo.png",
        "--coords",
        scene["root"] / "coords.csv",
        "--seed",
        tmp_path / "s.csv",
        "-o",
        tmp_path / "p.csv",
    )
    assert_one_line_error(r, "do not fit", "belong to this photo")


def test_photo_without_targets(scene, tmp_path):
    root = scene["root"]
    r = invoke(
        cli,
        "targets",
        root / "blank.png",
        "--coords",
        root / "coords.csv",
        "--camera",
        root / "camera.yml",
        "--seed",
        root / "seeds.csv",
        "-o",
        tmp_path / "p.csv",
    )
    assert_one_line_error(r, "blank.png", "no target was found")
    r = invoke(
        cli,
        "targets",
        root / "blank.png",
        "--coords",
        root / "coords.csv",
        "--aruco",
        "DICT_4X4_50",
        "-o",
        tmp_path / "p.csv",
    )
    assert_one_line_error(r, "blank.png", "0 target(s) found")
    assert not (tmp_path / "p.csv").exists()


def test_seed_not_in_coordinates(scene, tmp_path):
    (tmp_path / "s.csv").write_text("id,x_px,y_px\nNOPE,10,10\n")
    r = invoke(
        cli,
        "targets",
        scene["root"] / "photo.png",
        "--coords",
        scene["root"] / "coords.csv",
        "--seed",
        tmp_path / "s.csv",
        "-o",
        tmp_path / "p.csv",
    )
    assert_one_line_error(r, "NOPE", "not in the coordinates file")
    # one line naming the seed file with the line, and the coordinates file; nothing written
    line = assert_refused(
        ["targets", scene["root"] / "photo.png", "--coords", scene["root"] / "coords.csv"]
        + ["--seed", tmp_path / "s.csv", "-o", tmp_path / "p.csv"],
        tmp_path / "s.csv",
        "line 2",
        "seed NOPE",
        "coords.csv",
        "correct the id",
    )
    assert os.fspath(scene["root"] / "coords.csv") in line
    assert not (tmp_path / "p.csv").exists()


def test_display_frame_seeds_and_points_on_a_rotated_photo(tmp_path):
    """A photo stored sideways with EXIF orientation 6: seeds marked on the displayed photo
    give the same targets as raw seeds on the stored grid, written in the frame asked for."""
    src = cv2.imread(os.path.join(DATA, "left01.jpg"))
    exif = Image.Exif()
    exif[0x0112] = 6
    Image.fromarray(src[:, :, ::-1]).save(tmp_path / "rot.jpg", exif=exif.tobytes(), quality=98)
    g = cv2.imread(os.path.join(DATA, "left01.jpg"), cv2.IMREAD_GRAYSCALE)
    ok, c = cv2.findChessboardCorners(g, (9, 6))
    c = c.reshape(-1, 2)[[0, 8, 45, 53]].astype(float) + 0.3
    (tmp_path / "c.csv").write_text(
        "id,X,Y\n" + "".join(f"C{j}{i},{i * 0.025},{(5 - j) * 0.025}\n" for j in range(6) for i in range(9))
    )
    ids = ["C00", "C08", "C50", "C58"]
    shown = raw_to_display(c, 6, 640, 480)
    for name, pts in (("raw", c), ("display", shown)):
        (tmp_path / f"s_{name}.csv").write_text(
            "id,x_px,y_px\n" + "".join(f"{i},{u},{v}\n" for i, (u, v) in zip(ids, pts))
        )
    out = {}
    for name in ("raw", "display"):
        r = invoke(
            cli,
            "targets",
            tmp_path / "rot.jpg",
            "--coords",
            tmp_path / "c.csv",
            "--camera",
            os.path.join(DATA, "left_intrinsics.yml"),
            "--seed",
            tmp_path / f"s_{name}.csv",
            "--points-frame",
            name,
            "-o",
            tmp_path / f"p_{name}.csv",
        )
        assert r.exit_code == 0, r.stderr
        out[name] = read_points(tmp_path / f"p_{name}.csv")
    raw = np.array([(p.u, p.v) for p in out["raw"]])
    disp = np.array([(p.u, p.v) for p in out["display"]])
    assert len(raw) == 54
    assert np.allclose(raw_to_display(raw, 6, 640, 480), disp, atol=1e-6)


def test_json_lists_sigma_and_why_not_found(tmp_path):
    """Ring targets on glass (rectify.synthetic.glazing) with --target-size: the table, the
    CSV and --json give each target's sigma, and each hidden one's reason and prediction."""
    sc = glazed_scene(seed=5, radius_m=0.12)
    cv2.imwrite(str(tmp_path / "photo.png"), sc.image)
    write_camera(sc.shot.camera, tmp_path / "camera.yml", "opencv-yaml")
    (tmp_path / "coords.csv").write_text(
        "id,X,Y\n" + "".join(f"{i},{x!r},{y!r}\n" for i, (x, y) in zip(sc.ids, sc.XY.tolist()))
    )
    seeds = ("R01", "R06", "R19", "R24")
    (tmp_path / "seeds.csv").write_text(
        "id,x_px,y_px\n" + "".join(f"{i},{u!r},{v!r}\n" for i, (u, v) in zip(sc.ids, sc.uv.tolist()) if i in seeds)
    )
    out, js = tmp_path / "points.csv", tmp_path / "targets.json"
    r = invoke(
        cli,
        "targets",
        tmp_path / "photo.png",
        "--coords",
        tmp_path / "coords.csv",
        "--camera",
        tmp_path / "camera.yml",
        "--seed",
        tmp_path / "seeds.csv",
        "--kind",
        "circle",
        "--target-size",
        "0.12",
        "-o",
        out,
        "--json",
        js,
    )
    assert r.exit_code == 0, r.stderr
    data = json.loads(js.read_text())
    rows = {t["id"]: t for t in data["targets"]}
    assert data["target_radius_m"] == 0.12 and data["counts"]["found"] == len(sc.visible())
    for pid in sc.visible():
        assert rows[pid]["status"] == "found" and 0 < rows[pid]["sigma_px"] < 0.1
    assert rows["H1"]["reason"] == "occluded or missing" and rows["H1"]["predicted"] is not None
    assert rows["H2"]["reason"] == "low contrast" and rows["H3"]["reason"] == "out of frame"
    text = out.read_text()
    assert "# not measured H2: low contrast (predicted at " in text
    line = next(ln for ln in r.output.splitlines() if ln.startswith("H3 "))
    assert "out of frame (predicted at" in line
    assert f"wrote {out} and {js}" in r.output
