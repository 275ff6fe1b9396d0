"""Tests for rectify.formats.dxf_elements (and read_elements by extension): facade elements
drawn in a DXF, from rectify's own drawing and from a hand-made one."""

from __future__ import annotations

import ezdxf
import numpy as np
import pytest

from rectify.elements import Element, Elements
from rectify.errors import ElementsError, InputFileError
from rectify.formats import read_elements
from rectify.formats.dxf_elements import read_dxf_elements
from rectify.formats.report_json import report_from_dict
from rectify.grid import OutputGrid
from rectify.writers.dxf import write_facade_dxf


def sample() -> Elements:
    return Elements(
        (
            Element("W1", "window", "polygon", [(1, 1), (2, 1), (2, 2.5), (1, 2.5)], {"note": "sash\nrotten", "n": 3}),
            Element("S-ü/1", "stone <lime>", "polygon", [(3, 1), (5, 1), (5, 3), (4, 3), (4, 2), (3, 2)]),
            Element("P1", "downpipe", "line", [(6, 0), (6, 7.5), (6.2, 7.8)], {"material": "zinc"}),
        )
    )


# ---------------------------------------------------------------- DXF import
def _grid():
    return OutputGrid.from_extent(0.0, 0.0, 12.0, 8.0, 0.02)


def test_dxf_import_of_our_drawing_restores_everything(tmp_path):
    els = sample()
    for units in ("m", "mm"):
        path = tmp_path / f"f_{units}.dxf"
        write_facade_dxf(path, report_from_dict({}), _grid(), None, elements=els, units=units)
        back = read_dxf_elements(path)
        assert list(back) == list(els) if units == "m" else back.ids == els.ids
        for e in els:
            assert np.abs(back[e.id].coords - e.coords).max() <= 1e-12 * 8
            assert back[e.id].layer == e.layer and dict(back[e.id].properties) == dict(e.properties)
        assert back.notes == ()


def test_dxf_import_of_a_hand_made_drawing(tmp_path):
    """Polylines drawn in CAD: ids from texts inside, generated ids, mm units, arcs, copies,
    rectify's own layers and other entity types ignored."""
    doc = ezdxf.new("R2010", units=4)  # millimetres
    msp = doc.modelspace()
    for name in ("Window", "Pipe", "CONTROL"):
        doc.layers.add(name)
    msp.add_lwpolyline(
        [(1000, 1000), (2000, 1000), (2000, 2000), (1000, 2000)], close=True, dxfattribs={"layer": "Window"}
    )
    msp.add_text("W-7", height=100, dxfattribs={"layer": "Window", "insert": (1200, 1500)})
    # Closed by snapping the last vertex onto the first, no text: a generated id.
    msp.add_lwpolyline([(3000, 1000), (4000, 1000), (4000, 2000), (3000, 1000)], dxfattribs={"layer": "Window"})
    # An arched window head (bulge): flattened.
    msp.add_lwpolyline(
        [(5000, 1000, 0, 0, 0), (6000, 1000, 0, 0, 1), (6000, 2000, 0, 0, 0), (5000, 2000, 0, 0, 0)],
        format="xyseb",
        close=True,
        dxfattribs={"layer": "Window"},
    )
    msp.add_lwpolyline([(7000, 0), (7000, 5000)], dxfattribs={"layer": "Pipe"})
    msp.add_lwpolyline([(0, 0), (100, 0), (100, 100)], close=True, dxfattribs={"layer": "CONTROL"})  # ours: ignored
    msp.add_circle((0, 0), 10, dxfattribs={"layer": "Window"})
    # A frame around W-7, drawn last: the label belongs to the innermost polygon.
    msp.add_lwpolyline([(500, 500), (2500, 500), (2500, 2500), (500, 2500)], close=True, dxfattribs={"layer": "Window"})
    doc.saveas(tmp_path / "hand.dxf")
    els = read_dxf_elements(tmp_path / "hand.dxf")
    assert els.ids == ("W-7", "Window-1", "Window-2", "Pipe-1", "Window-3")
    assert els["W-7"].coords.tolist() == [[1, 1], [2, 1], [2, 2], [1, 2]]
    assert els["Window-1"].kind == "polygon" and len(els["Window-1"].coords) == 3
    arch = els["Window-2"].coords
    assert len(arch) > 10 and arch[:, 0].max() == pytest.approx(6.5, abs=5e-4)  # semicircle of radius 0.5 m
    assert els["Pipe-1"].kind == "line" and els["Pipe-1"].coords.tolist() == [[7, 0], [7, 5]]
    assert any("CIRCLE" in n for n in els.notes) and any("flattened" in n for n in els.notes)
    assert read_dxf_elements(tmp_path / "hand.dxf", units="m")["W-7"].coords.max() == 2000


def test_dxf_import_copied_element_gets_a_new_id_and_moved_layer_wins(tmp_path):
    els = sample()
    path = tmp_path / "f.dxf"
    write_facade_dxf(path, report_from_dict({}), _grid(), None, elements=els)
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    original = next(e for e in msp.query("LWPOLYLINE") if e.dxf.layer == "window")
    copy = original.copy()
    copy.translate(5, 0, 0)
    msp.add_entity(copy)
    pipe = next(e for e in msp.query("LWPOLYLINE") if e.dxf.layer == "downpipe")
    pipe.dxf.layer = "window"  # the user moved the pipe to the window layer
    doc.saveas(path)
    back = read_dxf_elements(path)
    assert back["W1"].coords.tolist() == els["W1"].coords.tolist()
    assert back["P1"].layer == "window"
    assert "window-1" in back.ids and any("repeats id 'W1'" in n for n in back.notes)


def test_dxf_import_errors(tmp_path):
    (tmp_path / "junk.dxf").write_text("this is not a dxf\n")
    with pytest.raises(InputFileError, match="junk.dxf"):
        read_dxf_elements(tmp_path / "junk.dxf")
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 0
    doc.saveas(tmp_path / "nounits.dxf")
    with pytest.raises(ElementsError, match=r"no units.*--units"):
        read_dxf_elements(tmp_path / "nounits.dxf")
    assert len(read_dxf_elements(tmp_path / "nounits.dxf", units="mm")) == 0
    with pytest.raises(InputFileError, match="unknown type"):
        read_elements(tmp_path / "e.txt")
