"""DXF photo-plane drawings: a real (synthetic) rectification drawn, reloaded, audited and
measured against the GeoTIFF it belongs to."""

from __future__ import annotations

import math
import os

import cv2
import ezdxf
import numpy as np
import pytest
import rasterio
from helpers import every_other
from hypothesis import given
from hypothesis import strategies as st

from rectify.actions.image import rectify_photo
from rectify.elements import Element, Elements, points_in_polygon
from rectify.errors import InputFileError, SettingsError
from rectify.formats.dxf_xdata import APPID, INVALID_LAYER_CHARS, OWN_LAYERS, dxf_layer_names, parse_xdata, xdata_tags
from rectify.formats.report_json import grid_from_report, report_from_dict
from rectify.settings import RasterSettings, SolveSettings
from rectify.writers.dxf import nice_number, write_facade_dxf

BLUNDER = "T03"


@pytest.fixture(scope="module")
def rectified(facade_photo):
    """An 800x600 oblique photo of a 12 m x 8 m facade, rectified twice at 20 mm: with the
    blunder in T03 flagged (fixed extent) and with it dropped (automatic extent, whose
    bounds are not round numbers)."""
    root, inputs = facade_photo(
        "east", yaw_deg=25, seed=3, roles=every_other(), points_seed=1, shift_m={BLUNDER: (0.25, 0.0)}
    )
    out = {}
    for name, raster, drop in (
        ("flagged", RasterSettings(gsd_m=0.02, extent=(0, 0, 12, 8), formats=("tif", "png")), False),
        ("dropped", RasterSettings(gsd_m=0.02, formats=("tif", "png")), True),
    ):
        folder = root / name
        report = rectify_photo(inputs, folder, raster, SolveSettings(scale="1:100", drop_outliers=drop))
        out[name] = (folder, report, grid_from_report(report_from_dict(report)))
    return out


def elements() -> Elements:
    return Elements(
        (
            Element("W-1", "Window", "polygon", [(1, 1), (2.2, 1), (2.2, 2.8), (1, 2.8)], {"glass": "float"}),
            Element("W-2", "Window", "polygon", [(4, 1), (5.2, 1), (5.2, 2.8), (4, 2.8)]),
            Element("ü:1/2", 'Stone "lime" <old>', "polygon", [(6, 0), (9, 0), (9, 3), (8, 3), (8, 1), (6, 1)]),
            Element("D1", "door", "polygon", [(10, 0), (11, 0), (11, 2.2), (10, 2.2)]),
            Element("DP1", "Downpipe", "line", [(11.8, 0), (11.8, 7.9)]),
            Element("D2", "DOOR", "polygon", [(7, 4), (8, 4), (8, 6), (7, 6)]),  # same layer name, other case
        )
    )


def on(msp, layer, dxftype):
    return [e for e in msp.query(dxftype) if e.dxf.layer == layer]


def reload(path):
    doc = ezdxf.readfile(path)
    auditor = doc.audit()
    assert not auditor.has_errors, [str(e.message) for e in auditor.errors]
    assert not auditor.has_fixes, [str(f.message) for f in auditor.fixes]
    return doc


@pytest.mark.parametrize("case", ["flagged", "dropped"])
def test_image_sits_exactly_on_the_geotiff_grid(rectified, tmp_path, case):
    folder, report, grid = rectified[case]
    path = folder / "east.dxf"
    write_facade_dxf(path, report_from_dict(report), grid, str(folder / "east.png"))
    doc = reload(path)
    assert doc.header["$INSUNITS"] == 6 and doc.header["$MEASUREMENT"] == 1 and doc.dxfversion == "AC1024"
    (image,) = doc.modelspace().query("IMAGE")
    assert image.dxf.layer == "RECT_IMAGE"
    assert image.image_def.dxf.filename == "east.png"  # beside the DXF: its name only
    assert tuple(image.image_def.dxf.image_size)[:2] == (grid.width, grid.height)
    with rasterio.open(folder / "east.tif") as ds:
        t, w, h = ds.transform, ds.width, ds.height
    insert, u, v = image.dxf.insert, image.dxf.u_pixel, image.dxf.v_pixel
    # Exactly, not approximately: the lower-left corner and the pixel vectors of the GeoTIFF.
    assert (insert.x, insert.y) == tuple(grid.extent[:2]) == (t.c, t.f + t.e * h)
    assert (u.x, u.y, v.x, v.y) == (t.a, 0.0, 0.0, -t.e)
    assert (u.x * image.dxf.image_size.x, v.y * image.dxf.image_size.y) == (w * grid.gsd, h * grid.gsd)
    assert image.dxf.flags & image.USE_TRANSPARENCY


def test_layers_points_residuals_and_frame(rectified):
    folder, report, grid = rectified["flagged"]
    path = folder / "counts.dxf"
    write_facade_dxf(path, report_from_dict(report), grid, str(folder / "east.png"), elements=elements())
    doc = reload(path)
    msp = doc.modelspace()
    assert set(OWN_LAYERS) <= {layer.dxf.name for layer in doc.layers}
    ok = [e for e in report["control"] if not e["outlier"]]
    flagged = [e for e in report["control"] if e["outlier"]]
    assert [e["id"] for e in flagged] == [BLUNDER]
    assert len(on(msp, "CONTROL", "POINT")) == len(on(msp, "CONTROL", "CIRCLE")) == len(ok) == 11
    assert len(on(msp, "CONTROL_OUTLIER", "POINT")) == 1
    assert len(on(msp, "CHECK", "POINT")) == len(on(msp, "CHECK", "LWPOLYLINE")) == report["n_check"] == 12
    labels = {t.dxf.text for t in on(msp, "CONTROL", "TEXT")}
    assert labels == {e["id"] for e in ok}
    assert {t.dxf.text for t in on(msp, "CONTROL_OUTLIER", "TEXT")} == {f"{BLUNDER} (outlier)"}
    # Every point sits where the report says, and says who it is in XDATA.
    for pt in msp.query("POINT"):
        marker, fields = parse_xdata(pt.get_xdata(APPID))
        entry = next(e for e in report["control"] + report["check"] if e["id"] == fields["id"])
        assert marker == "point" and (pt.dxf.location.x, pt.dxf.location.y) == (entry["X"], entry["Y"])

    # Residual vectors: one per point, from (X, Y) to (X + k vX, Y + k vY), k stated in the drawing.
    lines = on(msp, "RESIDUALS", "LINE")
    assert len(lines) == report["n_control"] + report["n_check"]
    k = None
    for ln in lines:
        _, f = parse_xdata(ln.get_xdata(APPID))
        k = f["exaggeration"]
        e = next(e for e in report["control"] + report["check"] if e["id"] == f["id"])
        assert (ln.dxf.start.x, ln.dxf.start.y) == (e["X"], e["Y"])
        assert ln.dxf.end.x == pytest.approx(e["X"] + k * e["residual_x_m"], abs=1e-12)
        assert ln.dxf.end.y == pytest.approx(e["Y"] + k * e["residual_y_m"], abs=1e-12)
    vmax = max(math.hypot(e["residual_x_m"], e["residual_y_m"]) for e in report["control"] + report["check"])
    assert k == nice_number(0.05 * 12 / vmax) and k >= 1
    assert any(f"exaggerated {k:g} x" in t.dxf.text for t in on(msp, "RESIDUALS", "TEXT"))

    frame = " | ".join(t.dxf.text for t in on(msp, "FRAME", "TEXT"))
    for needle in (
        "counts",
        "1:100",
        "20.0 mm",
        f"{report['rmse_control_m'] * 1e3:.1f} mm",
        f"{report['rmse_check_m'] * 1e3:.1f} mm",
        f"{report['tolerance_m'] * 1e3:.1f} mm",
        report["verdict"].upper(),
        report["created"][:10],
        f"exaggerated {k:g} x",
        "2 m",
    ):
        assert needle in frame, needle
    extent = [
        p
        for p in on(msp, "FRAME", "LWPOLYLINE")
        if sorted(map(tuple, np.round(np.array(p.get_points("xy")), 9))) == [(0, 0), (0, 8), (12, 0), (12, 8)]
    ]
    assert len(extent) == 1 and extent[0].closed


def test_dropped_points_on_the_outlier_layer(rectified):
    folder, report, grid = rectified["dropped"]
    path = folder / "d.dxf"
    write_facade_dxf(path, report_from_dict(report), grid, str(folder / "east.png"))
    msp = reload(path).modelspace()
    assert [d["id"] for d in report["dropped"]] == [BLUNDER]
    assert {t.dxf.text for t in on(msp, "CONTROL_OUTLIER", "TEXT")} == {f"{BLUNDER} (dropped)"}
    assert len(on(msp, "CONTROL", "POINT")) == report["n_control"] == 11
    assert len(on(msp, "RESIDUALS", "LINE")) == 11 + 12 + 1


def test_elements_with_ids_on_sanitised_layers(rectified):
    folder, report, grid = rectified["flagged"]
    els = elements()
    path = folder / "el.dxf"
    write_facade_dxf(path, report_from_dict(report), grid, str(folder / "east.png"), elements=els)
    doc = reload(path)
    msp = doc.modelspace()
    names = dxf_layer_names(els.layers)
    assert names == {
        "Window": "Window",
        'Stone "lime" <old>': "Stone _lime_ _old_",
        "door": "door",
        "Downpipe": "Downpipe",
        "DOOR": "DOOR_2",
    }
    for orig, name in names.items():
        layer = doc.layers.get(name)
        assert not set(name) & INVALID_LAYER_CHARS
        assert layer.description == orig and parse_xdata(layer.get_xdata(APPID)) == ("layer", {"layer": orig})
        polylines = on(msp, name, "LWPOLYLINE")
        assert len(polylines) == sum(e.layer == orig for e in els)
        texts = on(msp, name, "TEXT")
        assert len(texts) == len(polylines)
    for e in els:
        (pl,) = [
            p
            for p in msp.query("LWPOLYLINE")
            if p.has_xdata(APPID) and parse_xdata(p.get_xdata(APPID))[1].get("id") == e.id
        ]
        marker, fields = parse_xdata(pl.get_xdata(APPID))
        assert marker == "element" and fields == {"id": e.id, "layer": e.layer, "kind": e.kind, **e.properties}
        assert pl.closed == (e.kind == "polygon") and pl.dxf.layer == names[e.layer]
        assert np.array_equal(np.array(pl.get_points("xy")), e.coords)
        (label,) = [t for t in on(msp, names[e.layer], "TEXT") if t.dxf.text == e.id]
        pos = np.array(label.dxf.align_point)[:2]
        assert parse_xdata(label.get_xdata(APPID)) == ("label", {"id": e.id})
        if e.kind == "polygon":
            assert points_in_polygon(pos, e.coords)[0]  # also for the L-shaped stone


def test_millimetres_scale_everything_by_1000(rectified):
    folder, report, grid = rectified["dropped"]
    m = reload(
        write_facade_dxf(
            folder / "m.dxf", report_from_dict(report), grid, str(folder / "east.png"), elements=elements()
        )
    )
    mm = reload(
        write_facade_dxf(
            folder / "mm.dxf", report_from_dict(report), grid, str(folder / "east.png"), elements=elements(), units="mm"
        )
    )
    assert (mm.header["$INSUNITS"], mm.header["$MEASUREMENT"]) == (4, 1)
    a, b = list(m.modelspace()), list(mm.modelspace())
    assert [e.dxftype() for e in a] == [e.dxftype() for e in b] and len(a) > 150
    for ea, eb in zip(a, b):
        for attr in ("insert", "location", "center", "start", "end", "align_point", "u_pixel", "v_pixel"):
            if ea.dxf.hasattr(attr):
                assert np.allclose(np.array(eb.dxf.get(attr)), 1000 * np.array(ea.dxf.get(attr)), rtol=1e-12, atol=0)
        for attr in ("height", "radius"):
            if ea.dxf.hasattr(attr):
                assert eb.dxf.get(attr) == pytest.approx(1000 * ea.dxf.get(attr), rel=1e-12)
        if ea.dxftype() == "LWPOLYLINE":
            assert np.allclose(np.array(eb.get_points("xy")), 1000 * np.array(ea.get_points("xy")), rtol=1e-12)
        if ea.dxftype() == "IMAGE":
            assert (eb.dxf.insert.x, eb.dxf.insert.y) == (1000 * grid.extent[0], 1000 * grid.extent[1])
            assert eb.dxf.u_pixel.x * grid.width == pytest.approx(1000 * grid.width * grid.gsd, rel=1e-15)
    assert m.header["$EXTMAX"][0] == pytest.approx(grid.extent[2]) and m.header["$EXTMIN"][1] < grid.extent[1]
    assert np.allclose(np.array(mm.header["$EXTMAX"]), 1000 * np.array(m.header["$EXTMAX"]))


def test_image_paths_relative_absolute_and_checked(rectified, tmp_path):
    folder, report, grid = rectified["flagged"]
    sub = tmp_path / "cad"
    sub.mkdir()
    doc = reload(write_facade_dxf(sub / "a.dxf", report_from_dict(report), grid, str(folder / "east.png")))
    name = doc.objects.query("IMAGEDEF")[0].dxf.filename
    assert not os.path.isabs(name) and os.path.samefile(sub / name, folder / "east.png")
    doc = reload(
        write_facade_dxf(
            sub / "b.dxf", report_from_dict(report), grid, str(folder / "east.png"), absolute_image_path=True
        )
    )
    assert doc.objects.query("IMAGEDEF")[0].dxf.filename == str(folder / "east.png")

    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((10, 20, 3), np.uint8))
    with pytest.raises(InputFileError, match=r"small.png is 20x10 px but the raster grid is 600x400"):
        write_facade_dxf(sub / "c.dxf", report_from_dict(report), grid, str(tmp_path / "small.png"))
    with pytest.raises(InputFileError, match="nothere.png: no such file"):
        write_facade_dxf(sub / "c.dxf", report_from_dict(report), grid, str(tmp_path / "nothere.png"))
    assert not (sub / "c.dxf").exists() and not [p for p in os.listdir(sub) if p.startswith(".")]
    doc = reload(write_facade_dxf(sub / "d.dxf", report_from_dict(report), grid, None))
    assert not doc.modelspace().query("IMAGE")
    assert any("No image underlay" in t.dxf.text for t in doc.modelspace().query("TEXT"))


def test_bad_options(rectified, tmp_path):
    folder, report, grid = rectified["flagged"]
    for kwargs, needle in (
        (dict(units="cm"), "'cm'"),
        (dict(dxfversion="R12"), "R12"),
        (dict(residual_exaggeration=-2), "-2"),
    ):
        with pytest.raises(SettingsError, match=needle):
            write_facade_dxf(tmp_path / "x.dxf", report_from_dict(report), grid, None, **kwargs)
    with pytest.raises(InputFileError, match="no 'raster' section"):
        grid_from_report(report_from_dict({"control": []}))
    doc = reload(
        write_facade_dxf(
            tmp_path / "k.dxf", report_from_dict(report), grid, None, residual_exaggeration=500, dxfversion="R2013"
        )
    )
    assert doc.dxfversion == "AC1027"
    assert any("exaggerated 500 x" in t.dxf.text for t in doc.modelspace().query("TEXT"))


def test_layer_names_sanitised():
    names = dxf_layer_names(["a/b", "a_b", "A/B", "control", "Defpoints", "0", " sp ", "x" * 300, "tab\there", "ok"])
    assert list(names.values()) == [
        "a_b",
        "a_b_2",
        "A_B_3",
        "control_2",
        "Defpoints_2",
        "0_2",
        "sp",
        "x" * 255,
        "tab_here",
        "ok",
    ]
    assert len({n.lower() for n in names.values()}) == len(names)


@given(
    st.lists(
        st.tuples(
            st.text(st.characters(blacklist_categories=("Cc", "Cs", "Zl", "Zp")), min_size=1, max_size=8),
            st.one_of(
                st.text(st.characters(blacklist_categories=("Cs",)), max_size=700),
                st.integers(-(2**40), 2**40),
                st.floats(allow_nan=False, allow_infinity=False),
                st.booleans(),
                st.none(),
                st.lists(st.integers(), max_size=3),
            ),
        ),
        max_size=5,
    )
)
def test_xdata_codec_round_trip(fields):
    tags = xdata_tags("element", fields)
    assert all(len(str(v).encode("utf-8")) <= 255 for c, v in tags if c == 1000)
    assert not any(ch in str(v) for _, v in tags for ch in "\r\n")  # a line break would corrupt the DXF
    marker, back = parse_xdata(tags)
    assert marker == "element" and back == dict(fields)


def test_xdata_survives_a_dxf_file(tmp_path):
    values = [("note", "line one\nline two\r\n"), ("long", "é" * 400), ("n", 3), ("f", 0.1), ("ok", True)]
    doc = ezdxf.new("R2010")
    doc.appids.add(APPID)
    doc.modelspace().add_point((0, 0)).set_xdata(APPID, xdata_tags("point", values))
    doc.saveas(tmp_path / "x.dxf")
    pt = ezdxf.readfile(tmp_path / "x.dxf").modelspace()[0]
    assert parse_xdata(pt.get_xdata(APPID)) == ("point", dict(values))
