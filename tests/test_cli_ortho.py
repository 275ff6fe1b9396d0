"""``rectify ortho`` through click's CliRunner: outputs, report, and one-line errors (exit 2,
nothing written)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest
import rasterio
from helpers import invoke
from refusal import assert_refused
from test_formats_cloud import write_las

from rectify.cli import cli
from rectify.formats.world_file import read_world_file
from rectify.synthetic import find_targets
from rectify.synthetic.relief import facade_to_world, relief_scene, relief_shot, world_plane


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("ortho")
    scene, shot, wp = relief_scene(), relief_shot("mild"), world_plane(30.0)
    cv2.imwrite(str(d / "photo.png"), scene.render(shot, supersample=1))
    (d / "cam.json").write_text(json.dumps(shot.camera.to_dict()))
    mesh = scene.mesh()
    mesh.vertices = facade_to_world(mesh.vertices, wp)
    mesh.export(d / "facade.ply")
    ids = list(scene.targets)
    XYZ = scene.target_xyz(ids)
    uv = shot.project(XYZ)[0]
    ENH = facade_to_world(XYZ, wp)
    rows = ["id,E,N,H,x_px,y_px,role"] + [
        f"{i},{e[0]:.4f},{e[1]:.4f},{e[2]:.4f},{u[0]:.3f},{u[1]:.3f},{'check' if i in ('W9', 'B4') else 'control'}"
        for i, e, u in zip(ids, ENH, uv)
    ]
    (d / "pts.csv").write_text("\n".join(rows) + "\n")
    corners = facade_to_world(np.array([[0, 0, 0], [8, 0, 0], [0, 6, 0], [4, 0, 0]], float), wp)
    (d / "frame.csv").write_text(
        "id,E,N,H\n" + "\n".join(f"{n},{c[0]},{c[1]},{c[2]}" for n, c in zip(("A", "B", "C", "M"), corners)) + "\n"
    )
    shifted = ENH + [5.0, -3.0, 2.0]
    (d / "far.csv").write_text(
        "id,E,N,H,x_px,y_px\n"
        + "\n".join(f"{i},{e[0]},{e[1]},{e[2]},{u[0]},{u[1]}" for i, e, u in zip(ids, shifted, uv))
        + "\n"
    )
    P, rgb = scene.sample_cloud(400_000, seed=5)
    write_las(d / "scan.laz", facade_to_world(P, wp), rgb)
    return d, scene, wp


def _run(args):
    return invoke(cli, "ortho", *args)


def test_mesh_and_photo(files, tmp_path):
    d, scene, wp = files
    out = tmp_path / "out"
    r = _run(
        [
            "--mesh",
            d / "facade.ply",
            "--photo",
            d / "photo.png",
            "--camera",
            d / "cam.json",
            "--points",
            d / "pts.csv",
            "--plane",
            "W1,W3,W6",
            "--gsd",
            "0.005",
            "--extent",
            "0,0,7.2,5.2",
            "-o",
            out,
        ]
    )
    assert r.exit_code == 0, r.output
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "facade.ortho.depth.tif",
        "facade.ortho.dxf",
        "facade.ortho.pgw",
        "facade.ortho.png",
        "facade.ortho.report.html",
        "facade.ortho.report.json",
        "facade.ortho.tfw",
        "facade.ortho.tif",
    ]
    rep = json.loads((out / "facade.ortho.report.json").read_text())
    assert np.allclose(rep["plane"]["normal"], wp.normal, atol=1e-3)
    assert rep["plane"]["origin"] == pytest.approx(list(facade_to_world([[0.4, 0.4, 0.0]], wp)[0]), abs=1e-3)
    assert rep["resection"]["n_control"] == 12 and rep["resection"]["statistics_check"]["rmse_r"] < 0.003
    with rasterio.open(out / "facade.ortho.tif") as ds:
        assert ds.count == 4 and ds.res == (0.005, 0.005)
        img = np.transpose(ds.read([3, 2, 1]), (1, 2, 0)).copy()
        assert read_world_file(out / "facade.ortho.tfw") == ds.transform
    with rasterio.open(out / "facade.ortho.depth.tif") as ds:
        depth = ds.read(1)
        assert ds.dtypes[0] == "float32" and np.nanmax(depth) == pytest.approx(1.0, abs=1e-4)
    # frame origin at W1: balcony-front target B3 (3.4, 1.2) is at (3.0, 0.8) in it
    approx = np.array([[3.0 / 0.005 - 0.5, (5.2 - 0.8) / 0.005 - 0.5]])
    found = find_targets(img, approx, 16)[0]
    assert np.hypot(*(found - approx[0])) < 1.0
    assert "orthophoto 1440x1040 px" in r.output


def test_cloud_with_plane_from_three_triples(files, tmp_path):
    d, _, wp = files
    c = facade_to_world(np.array([[0, 0, 0], [8, 0, 0], [0, 6, 0]], float), wp).ravel()
    out = tmp_path / "cloud"
    r = _run(
        [
            "--cloud",
            d / "scan.laz",
            "--plane",
            ",".join(f"{v:.6f}" for v in c),
            "--scale",
            "1:100",
            "--extent",
            "0,0,8,6",
            "-o",
            out,
        ]
    )
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "scan.ortho.report.json").read_text())
    assert rep["raster"]["gsd_m"] == pytest.approx(0.01)  # design GSD of 1:100
    assert rep["coverage"]["density_per_m2"]["median"] > 1000
    assert (out / "scan.ortho.density.tif").exists()


@pytest.mark.parametrize(
    "case,match",
    [
        ("collinear", "collinear"),
        ("extent", "does not cover the extent"),
        ("far", "not in the same coordinate system"),
        ("empty", "no points"),
        ("corrupt", "cannot read the PLY"),
        ("both", "exactly one of --mesh"),
        ("mirrored", "other side of this plane"),
    ],
)
def test_errors_one_line_exit_2_nothing_written(files, tmp_path, case, match):
    d, _, _ = files
    out = tmp_path / "out"
    base = ["--gsd", "0.01", "-o", out]
    if case == "collinear":
        args = ["--mesh", d / "facade.ply", "--points", d / "frame.csv", "--plane", "A,B,M"]
    elif case == "extent":
        args = ["--mesh", d / "facade.ply", "--points", d / "frame.csv", "--plane", "A,B,C", "--extent", "-2,0,8,6"]
    elif case == "far":
        args = ["--mesh", d / "facade.ply", "--points", d / "far.csv", "--plane-fit"]
    elif case == "empty":
        write_las(tmp_path / "empty.las", np.zeros((0, 3)), np.zeros((0, 3), np.uint8))
        args = ["--cloud", tmp_path / "empty.las", "--plane-fit"]
    elif case == "corrupt":
        (tmp_path / "bad.ply").write_bytes(
            b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\nend_header\n\x00\x01"
        )
        args = ["--cloud", tmp_path / "bad.ply", "--plane-fit"]
    elif case == "mirrored":
        args = [
            "--mesh",
            d / "facade.ply",
            "--photo",
            d / "photo.png",
            "--camera",
            d / "cam.json",
            "--points",
            d / "pts.csv",
            "--plane",
            "W3,W1,W8",
        ]
    else:
        args = ["--mesh", d / "facade.ply", "--cloud", d / "scan.laz", "--plane-fit"]
    r = _run(args + base)
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rectify: error:") and match in lines[0], r.output
    assert not out.exists() or not any(out.iterdir())


def test_facade_ortho_in_the_frame_of_the_photo_plane(files, tmp_path):
    from rectify.actions.ortho import facade_ortho
    from rectify.formats import read_points

    d, _, wp = files
    pts = tmp_path / "pp.csv"  # the photo-plane's points file: id,x_px,y_px,E,N,H (wall targets)
    rows = [r for r in (d / "pts.csv").read_text().splitlines()[1:] if r.startswith("W")]
    pts.write_text("id,E,N,H,x_px,y_px,role\n" + "\n".join(rows) + "\n")
    frame = read_points(pts).plane
    names = facade_ortho(
        tmp_path / "o",
        "south",
        frame=frame,
        mesh=str(d / "facade.ply"),
        photo=str(d / "photo.png"),
        camera=str(d / "cam.json"),
        points=str(pts),
        gsd_m=0.01,
        extent=(0.0, 0.0, 7.0, 5.0),
    )
    assert names == [
        "south.ortho.tif",
        "south.ortho.tfw",
        "south.ortho.depth.tif",
        "south.ortho.png",
        "south.ortho.pgw",
        "south.ortho.dxf",
        "south.ortho.report.json",
        "south.ortho.report.html",
    ]
    rep = json.loads((tmp_path / "o" / "south.ortho.report.json").read_text())
    assert (
        np.allclose(rep["plane"]["origin"], frame.origin) and rep["resection"]["n_control"] == 9
    )  # W9 is a check point


def test_dxf_and_html_report_like_rectify_image(files, tmp_path):
    """The same products as ``rectify image``: the DXF has the PNG view as underlay exactly on
    the GeoTIFF's grid, and the HTML report states the plane and the coverage."""
    import ezdxf

    d, _, wp = files
    out = tmp_path / "out"
    r = _run(
        [
            "--mesh",
            d / "facade.ply",
            "--points",
            d / "frame.csv",
            "--plane",
            "A,B,C",
            "--gsd",
            "0.02",
            "--extent",
            "0,0,8,6",
            "-o",
            out,
        ]
    )
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "facade.ortho.report.json").read_text())
    assert {"facade.ortho.dxf", "facade.ortho.png", "facade.ortho.pgw", "facade.ortho.report.html"} <= set(
        rep["raster"]["files"]
    )
    assert all((out / n).is_file() for n in rep["raster"]["files"])
    with rasterio.open(out / "facade.ortho.tif") as ds:
        transform, size = ds.transform, (ds.width, ds.height)
    assert read_world_file(out / "facade.ortho.pgw") == transform
    doc = ezdxf.readfile(out / "facade.ortho.dxf")
    assert not doc.audit().has_errors
    (image,) = doc.modelspace().query("IMAGE")
    assert image.dxf.layer == "RECT_IMAGE" and image.image_def.dxf.filename == "facade.ortho.png"
    assert tuple(image.dxf.insert)[:2] == pytest.approx((transform.c, transform.f - size[1] * 0.02))
    assert tuple(image.dxf.u_pixel)[:2] == (0.02, 0.0) and tuple(image.image_def.dxf.image_size)[:2] == size
    frame = [e for e in doc.modelspace().query("LWPOLYLINE") if e.dxf.layer == "FRAME"]
    assert any(
        np.allclose(sorted((x, y) for x, y, *_ in f.get_points()), [(0, 0), (0, 6), (8, 0), (8, 6)]) for f in frame
    )
    page = (out / "facade.ortho.report.html").read_text()
    assert '<section id="ortho">' in page and "True orthophoto" in page
    origin = ", ".join(f"{x:.4f}" for x in rep["plane"]["origin"])
    assert origin in page and f"{100 * rep['coverage']['valid_fraction']:.1f} %" in page


def test_the_set_is_installed_at_once_replacing_the_previous_one(files, tmp_path):
    """The files are staged and installed as one set (as ``rectify image``'s): a file of the
    previous set that this one does not have is removed, nothing hidden is left behind."""
    d, _, _ = files
    out = tmp_path / "out"
    args = ["--mesh", d / "facade.ply", "--points", d / "frame.csv", "--plane", "A,B,C", "--gsd", "0.05", "-o", out]
    assert _run(args).exit_code == 0
    rep = json.loads((out / "facade.ortho.report.json").read_text())
    rep["raster"]["files"].append("facade.ortho.density.tif")  # as if an earlier run had written it
    (out / "facade.ortho.report.json").write_text(json.dumps(rep))
    (out / "facade.ortho.density.tif").write_bytes(b"old")
    (out / "other.tif").write_bytes(b"not ours")
    r = _run(args)
    assert r.exit_code == 0, r.output
    names = sorted(p.name for p in out.iterdir())
    assert "facade.ortho.density.tif" not in names and "other.tif" in names
    assert not [n for n in names if n.startswith(".")]
    assert sorted(json.loads((out / "facade.ortho.report.json").read_text())["raster"]["files"]) == sorted(
        set(names) - {"other.tif"}
    )


# ---------------------------------------------------------------------- hostile 3D data and options
PLANE = ("--plane", "0,0,0,1,0,0,0,0,1")  # the facade in the E, H plane: X = E, Y = H


def _square_cloud(n=4000, seed=0):
    """n points on a 10 m x 10 m wall (E, H), with colours."""
    rng = np.random.default_rng(seed)
    return rng.uniform([0, 0, 0], [10, 0.01, 10], (n, 3)), rng.integers(0, 256, (n, 3)).astype(np.uint8)


def _hostile(tmp_path, case):
    """(args without -o, the file or option the message must name, a fragment) of one hostile case."""
    from test_formats_cloud import write_ply

    xyz, rgb = _square_cloud()
    wall = "v 0 0 0\nv 10 0 0\nv 0 0 10\nv 10 0 10\nf 1 2 3\nf 2 4 3\n"
    if case in ("mesh_1e300", "mesh_1e300_forced"):
        (tmp_path / "far.obj").write_text(wall + "v 1e300 0 1e300\nf 2 4 5\n")
        forced = ("--force",) if case.endswith("forced") else ()
        return ["--mesh", tmp_path / "far.obj", *PLANE, "--gsd", "0.02", *forced], "far.obj", "vertex 5"
    if case == "mesh_no_faces":
        (tmp_path / "nofaces.obj").write_text("v 0 0 0\nv 10 0 0\nv 0 0 10\n")
        return ["--mesh", tmp_path / "nofaces.obj", *PLANE, "--gsd", "0.02"], "nofaces.obj", "no triangles"
    if case == "mesh_nan":
        (tmp_path / "nan.obj").write_text(wall.replace("v 10 0 10", "v nan 0 10"))
        return ["--mesh", tmp_path / "nan.obj", *PLANE, "--gsd", "0.02"], "nan.obj", "not a finite number"
    if case in ("cloud_1e300", "cloud_nan"):
        bad = xyz.copy()
        bad[17] = (1e300, 0, 1e300) if case == "cloud_1e300" else (np.nan, 0, 1)
        write_ply(tmp_path / f"{case}.ply", bad, rgb)
        frag = "point 18 has a coordinate of 1e+300 m" if case == "cloud_1e300" else "point 18"
        return ["--cloud", tmp_path / f"{case}.ply", *PLANE, "--gsd", "0.02", "--force"], f"{case}.ply", frag
    if case == "cloud_tiny_gsd":  # 10 m at 1 um: 1e7 px a side, refused even with --force
        write_ply(tmp_path / "wall.ply", xyz, rgb)
        return ["--cloud", tmp_path / "wall.ply", *PLANE, "--gsd", "1e-6", "--force"], "wall.ply", "px a side"
    if case.startswith("extent_"):
        write_ply(tmp_path / "wall.ply", xyz, rgb)
        extent = {"extent_1e300": "0,0,1e300,1", "extent_inf": "0,0,inf,1", "extent_nan": "nan,0,1,1"}[case]
        return ["--cloud", tmp_path / "wall.ply", *PLANE, "--gsd", "0.02", "--extent", extent], "--extent", "1e+07"
    if case == "plane_1e300":
        write_ply(tmp_path / "wall.ply", xyz, rgb)
        args = ["--cloud", tmp_path / "wall.ply", "--plane", "1e300,0,0,1,0,0,0,0,1", "--gsd", "0.02"]
        return args, "--plane", "within ±1e+08 m"
    if case == "fill_gap":
        write_ply(tmp_path / "wall.ply", xyz, rgb)
        args = ["--cloud", tmp_path / "wall.ply", *PLANE, "--gsd", "0.02", "--fill-gap", "100000000"]
        return args, "--fill-gap", "give at most --fill-gap 15810"
    if case == "las_header_only":
        write_las(tmp_path / "full.las", xyz, rgb)
        data = (tmp_path / "full.las").read_bytes()
        (tmp_path / "header.las").write_bytes(data[: int.from_bytes(data[96:100], "little")])
        return ["--cloud", tmp_path / "header.las", *PLANE, "--gsd", "0.02"], "header.las", "promises 4000 points"
    if case == "las_cut_short":
        write_las(tmp_path / "full.las", xyz, rgb)
        data = (tmp_path / "full.las").read_bytes()
        (tmp_path / "short.las").write_bytes(data[: int.from_bytes(data[96:100], "little") + 26 * 1000])
        return ["--cloud", tmp_path / "short.las", *PLANE, "--gsd", "0.02"], "short.las", "holds 1000"
    if case == "ply_empty":
        write_ply(tmp_path / "empty.ply", xyz[:0], rgb[:0])
        return ["--cloud", tmp_path / "empty.ply", *PLANE, "--gsd", "0.02"], "empty.ply", "no points"
    assert case == "e57_empty"
    import pye57

    pye57.E57(str(tmp_path / "empty.e57"), mode="w").close()  # no scans
    return ["--cloud", tmp_path / "empty.e57", *PLANE, "--gsd", "0.02"], "empty.e57", "no points"


HOSTILE = [
    "mesh_1e300",
    "mesh_1e300_forced",
    "mesh_no_faces",
    "mesh_nan",
    "cloud_1e300",
    "cloud_nan",
    "cloud_tiny_gsd",
    "extent_1e300",
    "extent_inf",
    "extent_nan",
    "plane_1e300",
    "fill_gap",
    "las_header_only",
    "las_cut_short",
    "ply_empty",
    "e57_empty",
]


@pytest.mark.parametrize("case", HOSTILE)
def test_hostile_data_and_options_refused_in_one_line_naming_them(tmp_path, case):
    args, named, fragment = _hostile(tmp_path, case)
    out = tmp_path / "out"
    line = assert_refused(["ortho", *args, "-o", out], named, fragment)
    assert len(line.replace(str(tmp_path), "")) < 300, line  # short, whatever the path
    assert not out.exists() or not any(out.iterdir())


_PEAK = (
    "import sys\nfrom rectify.cli import cli\n"
    "try:\n    cli.main(sys.argv[1:], prog_name='rectify')\nexcept SystemExit as e:\n    code = e.code\n"
    "print('peak_kb', next(int(ln.split()[1]) for ln in open('/proc/self/status') if ln.startswith('VmHWM:')))\n"
    "sys.exit(code)\n"
)


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="peak memory read from /proc")
@pytest.mark.parametrize("case", ["mesh_1e300_forced", "cloud_1e300", "fill_gap", "cloud_tiny_gsd"])
def test_hostile_cases_are_refused_within_1_gb(tmp_path, case):
    """Measured in a fresh process: these once allocated 35 PiB, or failed in numpy."""
    args, named, _ = _hostile(tmp_path, case)
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-c", _PEAK, "ortho", *map(str, args), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 2, (run.stdout, run.stderr)
    err = run.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rectify: error: ") and named in err[0], run.stderr
    assert int(run.stdout.split("peak_kb")[-1]) < 1_000_000, run.stdout
    assert not out.exists() or not any(out.iterdir())
