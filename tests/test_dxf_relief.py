"""Elements out of tolerance by their depth (the report's relief section) flagged in the DXF."""

from __future__ import annotations

import ezdxf
import numpy as np
import pytest

from rectify.elements import Element, Elements
from rectify.formats.dxf_elements import read_dxf_elements
from rectify.formats.dxf_xdata import APPID, LAYER_RELIEF, OWN_LAYERS, parse_xdata
from rectify.formats.report_json import report_from_dict
from rectify.grid import OutputGrid
from rectify.homography import ProjectiveTransform
from rectify.spatial.pose import pose_from_homography
from rectify.spatial.relief import relief_section
from rectify.surface import PlaneSurface
from rectify.synthetic.relief import relief_scene, relief_shot
from rectify.writers.dxf import write_facade_dxf

TOL = 0.01
EXTENT = (0.0, 0.0, 8.0, 6.0)


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """A DXF of the relief scene's wall photo-plane with a balcony 1 m proud (out of
    tolerance), a plaque 2 cm proud (within) and a downpipe without depth."""
    scene, shot = relief_scene(), relief_shot("moderate")
    wall = [i for i in scene.targets if i.startswith("W")]
    Xw = scene.target_xyz(wall)
    H = ProjectiveTransform.from_estimate(shot.camera.undistort(shot.project(Xw)[0]), Xw[:, :2])
    pose = pose_from_homography(PlaneSurface(H), shot.camera, Xw[:, :2])
    els = Elements(
        (
            Element(
                "balcony-1", "balcony", "polygon", [(2.9, 0.6), (5.1, 0.6), (5.1, 1.8), (2.9, 1.8)], {"depth_m": 1.0}
            ),
            Element("plaque", "detail", "polygon", [(1.9, 1.6), (2.1, 1.6), (2.1, 1.8)], {"depth_m": "0,02"}),
            Element("pipe", "downpipe", "line", [(0.1, 0.0), (0.1, 6.0)]),
        )
    )
    relief = relief_section(pose, TOL, EXTENT, els)
    assert relief["elements_failed"] == ["balcony-1"]
    report = {"tolerance_m": TOL, "scale": {"denominator": 50}, "relief": relief}
    grid = OutputGrid.from_extent(*EXTENT, 0.02)
    path = tmp_path_factory.mktemp("dxf_relief") / "wall.dxf"
    write_facade_dxf(path, report_from_dict(report), grid, None, elements=els)
    return path, relief, els


def test_out_of_tolerance_element_on_the_relief_layer_with_its_displacement(drawn):
    path, relief, els = drawn
    check = next(c for c in relief["elements"] if c["id"] == "balcony-1")
    doc = ezdxf.readfile(path)
    assert LAYER_RELIEF in OWN_LAYERS and doc.layers.has_entry(LAYER_RELIEF)
    msp = doc.modelspace()
    polys = [e for e in msp.query("LWPOLYLINE") if e.dxf.layer == LAYER_RELIEF]
    texts = [e for e in msp.query("TEXT") if e.dxf.layer == LAYER_RELIEF]
    assert len(polys) == 1 and len(texts) == 1  # only the balcony: the plaque passes
    outline = [(x, y) for x, y, *_ in polys[0].get_points()]
    assert np.allclose(outline, els[0].coords) and polys[0].closed
    for ent in (polys[0], texts[0]):
        marker, fields = parse_xdata(ent.get_xdata(APPID))
        assert marker == "relief" and fields["id"] == "balcony-1"
        assert fields["depth_m"] == 1.0 and fields["tolerance_m"] == TOL
        assert fields["displacement_m"] == pytest.approx(check["displacement_m"], rel=1e-12)
        assert fields["allowance_m"] == pytest.approx(check["allowance_m"], rel=1e-12)
    mm = f"{1000 * check['displacement_m']:.1f} mm"
    assert texts[0].dxf.text == f"balcony-1: relief {mm} > 10.0 mm" and check["displacement_m"] > TOL
    # the element itself is still on its own layer with its own XDATA
    own = [e for e in msp.query("LWPOLYLINE") if e.dxf.layer == "balcony"]
    assert len(own) == 1 and parse_xdata(own[0].get_xdata(APPID))[0] == "element"


def test_flags_are_not_read_back_as_elements(drawn):
    path, _, els = drawn
    back = read_dxf_elements(path)
    assert sorted(e.id for e in back) == sorted(e.id for e in els)


def test_no_flag_without_failing_elements(drawn, tmp_path):
    path, relief, els = drawn
    report = {
        "tolerance_m": TOL,
        "relief": dict(relief, elements=[dict(c, verdict="pass") for c in relief["elements"]]),
    }
    grid = OutputGrid.from_extent(*EXTENT, 0.02)
    out = write_facade_dxf(tmp_path / "ok.dxf", report_from_dict(report), grid, None, elements=els)
    msp = ezdxf.readfile(out).modelspace()
    assert not [e for e in msp if e.dxf.layer == LAYER_RELIEF]
