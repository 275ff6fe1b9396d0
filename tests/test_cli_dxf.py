"""`rectify dxf`: a facade rectified as by `rectify image` drawn as DXF, and a drawing's
elements carried back to GeoJSON and Shapefile."""

from __future__ import annotations

import json
import os

import ezdxf
import numpy as np
import pytest
import rasterio
from helpers import every_other, invoke

from rectify.actions.image import rectify_photo
from rectify.cli import cli
from rectify.elements import Element, Elements
from rectify.formats.geojson import read_geojson, write_geojson
from rectify.formats.shapefile import read_shapefile, write_shapefile
from rectify.settings import RasterSettings, SolveSettings


def run(*args):
    return invoke(cli, *args)


@pytest.fixture(scope="module")
def rectified(facade_photo):
    root, inputs = facade_photo(
        "west", yaw_deg=20, seed=5, roles=every_other("check", "control", step=3), points_seed=2
    )
    # What `rectify image --gsd 0.02 --scale 1:100 -o out` does, called as the library action.
    rectify_photo(
        inputs, root / "out", RasterSettings(gsd_m=0.02, formats=("tif", "png")), SolveSettings(scale="1:100")
    )
    els = Elements(
        (
            Element("W 1", "Fenster/Window", "polygon", [(1, 1), (2, 1), (2, 3), (1, 3)], {"state": "good"}),
            Element("S§2", "stone", "polygon", [(3, 0.2), (3.6, 0.2), (3.6, 0.5), (3, 0.5)]),
            Element("R1", "railing", "line", [(5, 2), (7, 2), (7, 2.5)]),
        )
    )
    write_geojson(els, root / "elements.geojson")
    return root, els


def test_dxf_from_report_with_elements(rectified):
    root, els = rectified
    report = root / "out" / "west.report.json"
    r = run("dxf", report, "--elements", root / "elements.geojson")
    assert r.exit_code == 0, r.output + r.stderr
    assert "west.dxf" in r.output and "3 elements (2 polygons, 1 lines) on 3 layers" in r.output
    doc = ezdxf.readfile(root / "out" / "west.dxf")
    assert not doc.audit().has_errors
    msp = doc.modelspace()
    (image,) = msp.query("IMAGE")
    with rasterio.open(root / "out" / "west.tif") as ds:
        t, h = ds.transform, ds.height
    assert (image.dxf.insert.x, image.dxf.insert.y) == (t.c, t.f + t.e * h)
    assert image.dxf.u_pixel.x == t.a and image.image_def.dxf.filename == "west.png"
    rep = json.loads(report.read_text())
    assert len([p for p in msp.query("POINT") if p.dxf.layer == "CHECK"]) == rep["n_check"] > 0
    assert {p.dxf.layer for p in msp.query("LWPOLYLINE")} >= {"Fenster_Window", "stone", "railing"}
    assert {t.dxf.text for t in msp.query("TEXT")} >= {"W 1", "S§2", "R1"}


def test_units_mm_absolute_path_and_out_elsewhere(rectified, tmp_path):
    root, _ = rectified
    out = tmp_path / "cad" / "drawing.dxf"
    out.parent.mkdir()
    r = run("dxf", root / "out" / "west.report.json", "--units", "mm", "--absolute-image-path", "-o", out)
    assert r.exit_code == 0, r.stderr
    doc = ezdxf.readfile(out)
    assert doc.header["$INSUNITS"] == 4
    (image,) = doc.modelspace().query("IMAGE")
    assert image.image_def.dxf.filename == str(root / "out" / "west.png")
    assert image.dxf.u_pixel.x == pytest.approx(20.0)  # 20 mm pixels in a millimetre drawing
    r = run("dxf", root / "out" / "west.report.json", "-o", tmp_path / "rel.dxf", "--exaggeration", 100)
    assert r.exit_code == 0, r.stderr
    name = ezdxf.readfile(tmp_path / "rel.dxf").objects.query("IMAGEDEF")[0].dxf.filename
    assert not os.path.isabs(name) and os.path.samefile(tmp_path / name, root / "out" / "west.png")


def test_import_to_geojson_and_shapefile(rectified, tmp_path):
    root, els = rectified
    drawing = tmp_path / "west.dxf"
    r = run(
        "dxf",
        root / "out" / "west.report.json",
        "--elements",
        root / "elements.geojson",
        "-o",
        drawing,
        "--units",
        "mm",
    )
    assert r.exit_code == 0, r.stderr
    # Somebody adds a window in CAD, with its label, on the window layer.
    doc = ezdxf.readfile(drawing)
    doc.modelspace().add_lwpolyline(
        [(8000, 1000), (9000, 1000), (9000, 3000), (8000, 3000)], close=True, dxfattribs={"layer": "Fenster_Window"}
    )
    doc.modelspace().add_text("W 9", dxfattribs={"layer": "Fenster_Window", "insert": (8200, 2000), "height": 100})
    doc.saveas(drawing)
    r = run("dxf", "--import", drawing, "--shapefile", tmp_path / "west")
    assert r.exit_code == 0, r.output + r.stderr
    assert "4 elements (3 polygons, 1 lines)" in r.output
    got = read_geojson(tmp_path / "west.geojson")
    assert got.ids == ("W 1", "S§2", "R1", "W 9")
    assert got["W 9"].layer == "Fenster/Window"  # the original layer name, from the layer's XDATA
    assert got["W 9"].coords.tolist() == [[8, 1], [9, 1], [9, 3], [8, 3]]
    for e in els:
        assert np.abs(got[e.id].coords - e.coords).max() < 1e-9 and got[e.id].layer == e.layer
    shp = read_shapefile(tmp_path / "west")
    assert sorted(shp.ids) == sorted(got.ids) and shp["W 1"].properties == {"state": "good"}


def test_elements_from_a_shapefile(rectified, tmp_path):
    root, els = rectified
    write_shapefile(els, tmp_path / "e")
    r = run("dxf", root / "out" / "west.report.json", "--elements", tmp_path / "e", "-o", tmp_path / "s.dxf")
    assert r.exit_code == 0, r.stderr
    assert (
        len(
            [
                p
                for p in ezdxf.readfile(tmp_path / "s.dxf").modelspace().query("LWPOLYLINE")
                if p.dxf.layer in ("stone", "railing", "Fenster_Window")
            ]
        )
        == 3
    )


@pytest.mark.parametrize(
    "args, needles",
    [
        ([], ["REPORT.json", "--import"]),
        (["{report}", "--import", "x.dxf"], ["both"]),
        (["{solve_report}"], ["no 'raster' section", "rectify image"]),
        (["{report}", "--image", "{root}/nothere.png"], ["nothere.png", "no such file"]),
        (["{report}", "--elements", "{bad}"], ["bad.geojson", "features[0]", "'Point'"]),
        (["{report}", "--shapefile", "x"], ["--elements"]),
        (["--import", "{root}/missing.dxf"], ["missing.dxf", "no such file"]),
        (["--import", "{root}/x.dxf", "--no-image"], ["--no-image"]),
        (["--import", "{root}/x.dxf", "-o", "e.shp"], ["GeoJSON", "--shapefile"]),
        (["{report}", "-o", "drawing.dwg"], ["drawing.dwg", ".dxf"]),
    ],
)
def test_errors_are_one_line(rectified, tmp_path, args, needles):
    root, _ = rectified
    solve = tmp_path / "solve.report.json"
    solve.write_text(json.dumps({"control": [], "verdict": "pass"}))
    bad = tmp_path / "bad.geojson"
    bad.write_text(
        json.dumps(
            {
                "type": "FeatureCollection",
                "features": [
                    {
                        "type": "Feature",
                        "properties": {"id": "p", "layer": "L"},
                        "geometry": {"type": "Point", "coordinates": [0, 0]},
                    }
                ],
            }
        )
    )
    subs = {"report": root / "out" / "west.report.json", "solve_report": solve, "root": root, "bad": bad}
    r = run("dxf", *[a.format(**subs) for a in args])
    assert r.exit_code == 2, r.output
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err
    for n in needles:
        assert n in err, err


def test_note_too_long_for_a_shapefile_refused_before_anything_is_written(rectified, tmp_path):
    """A 300-byte note fits the GeoJSON and the DXF but not a shapefile's table: one line
    naming the elements' file and the shapefile, exit 2, no DXF and no shapefile written."""
    from refusal import assert_refused

    root, _ = rectified
    long = tmp_path / "long.geojson"
    write_geojson(Elements((Element("a", "L", "line", [(0, 0), (1, 1)], {"note": "x" * 300}),)), long)
    out = tmp_path / "d.dxf"
    line = assert_refused(
        ["dxf", root / "out" / "west.report.json", "--elements", long, "--shapefile", tmp_path / "s", "-o", out],
        long,
        "element a: note is 300 bytes long",
        "s_lines.shp",
        "shorten it",
    )
    assert str(long) in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.geojson"]
