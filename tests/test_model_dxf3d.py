"""rectify/model/dxf3d.py: 3DFACEs on per-wall layers, ezdxf audit clean."""

from __future__ import annotations

import ezdxf
import numpy as np
import pytest
from test_model_support import box_table

from rectify.model.assemble import build_model
from rectify.model.building import Building
from rectify.model.dxf3d import export_dxf, layer_name


@pytest.fixture(scope="module")
def dxf(tmp_path_factory, box_model):
    model = box_model[-1]
    path = tmp_path_factory.mktemp("dxf") / "model.dxf"
    assert export_dxf(model, path) == [str(path)]
    return path, model


def test_audit_layers_and_faces(dxf):
    path, model = dxf
    doc = ezdxf.readfile(str(path))
    auditor = doc.audit()
    assert not auditor.has_errors and not auditor.fixes, [str(e) for e in auditor.errors]
    assert doc.header["$INSUNITS"] == 6
    layers = sorted(layer.dxf.name for layer in doc.layers if layer.dxf.name not in ("0", "Defpoints"))
    assert layers == ["ROOF", "WALL_EAST", "WALL_NORTH", "WALL_SOUTH", "WALL_WEST"]
    faces = doc.modelspace().query("3DFACE")
    assert len(faces) == sum(len(s.triangles) for s in model.surfaces)
    assert {f.dxf.layer for f in faces} == set(layers)
    pts = np.array([[tuple(f.dxf.get(f"vtx{k}")) for k in range(4)] for f in faces]).reshape(-1, 3)
    np.testing.assert_allclose(pts.max(axis=0) - pts.min(axis=0), [12, 8, 6], atol=1e-9)
    # the east wall (textured + grey parts) is the rectangle 8 x 6: visible edges make up its outline
    east = [f for f in faces if f.dxf.layer == "WALL_EAST"]
    visible = 0.0
    for f in east:
        v = [np.array(f.dxf.get(f"vtx{k}")) for k in range(3)]
        for m, bit in ((0, 1), (1, 2), (2, 8)):
            if not f.dxf.invisible_edges & bit:
                visible += np.linalg.norm(v[(m + 1) % 3] - v[m])
    assert visible == pytest.approx(2 * (8 + 6))


def test_layer_names_sanitised_and_distinct(tmp_path):
    assert layer_name("Süd-Fassade 1", "wall") == "WALL_S_D_FASSADE_1"
    assert layer_name("edge 1-2", "wall") == "WALL_EDGE_1_2"
    assert layer_name("anything", "roof") == "ROOF"
    t = box_table(wall=[{"facade": "a b", "edge": [0, 1]}, {"facade": "a_b", "edge": [1, 2]}], roof="none")
    model = build_model(Building.from_table(t, {"a b", "a_b"}, "x.toml"), {}, missing="grey")
    export_dxf(model, tmp_path / "m.dxf")
    doc = ezdxf.readfile(str(tmp_path / "m.dxf"))
    names = {layer.dxf.name for layer in doc.layers}
    assert {"WALL_A_B", "WALL_A_B_2", "WALL_EDGE_2_3", "WALL_EDGE_3_0"} <= names
    assert not doc.audit().has_errors
