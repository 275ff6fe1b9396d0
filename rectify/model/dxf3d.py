"""3D DXF writer: the model as 3DFACE entities on one layer per wall, for CAD.

- Coordinates: the site (E, N, Z) metres as they are (DXF is double precision, and a CAD
  drawing is expected in survey coordinates; ``Model.origin`` is *not* subtracted),
  ``$INSUNITS = 6`` (metres), R2010.
- Layers: ``WALL_<facade id>`` (sanitised: A-Z, 0-9, _ ; unphotographed walls
  ``WALL_EDGE_<i>_<j>``) and ``ROOF``; a wall's textured and grey parts share its layer.
  DXF carries no textures: the rectified GeoTIFFs are the raster product.
- Each triangle is one 3DFACE (fourth vertex = third); edges inside a wall's polygon
  (triangulation diagonals, the cut between textured and grey parts) are flagged
  invisible, so CAD shows the wall outlines only.
- The document passes ``ezdxf`` audit without errors (tested).
"""

from __future__ import annotations

import os
import re
from collections import Counter
from typing import TYPE_CHECKING

import numpy as np

from rectify.atomic import atomic_path

if TYPE_CHECKING:  # ezdxf loads only when a DXF is written (slow import)
    from ezdxf.document import Drawing


def layer_name(group: str, kind: str) -> str:
    """DXF layer of a wall group or the roof."""
    if kind == "roof":
        return "ROOF"
    text = re.sub(r"[^A-Z0-9_]+", "_", str(group).upper()).strip("_") or "UNNAMED"
    return f"WALL_{text}"


def dxf_document(model) -> Drawing:
    """An :class:`ezdxf.document.Drawing` of the model."""
    import ezdxf  # loads only when a DXF is written (slow import)

    doc = ezdxf.new("R2010", setup=False)
    doc.header["$INSUNITS"] = 6
    msp = doc.modelspace()
    groups: dict[str, list] = {}
    for s in model.surfaces:
        groups.setdefault(s.group, []).append(s)
    names: dict[str, str] = {}
    for group, surfaces in groups.items():
        name = layer_name(group, surfaces[0].kind)
        base, k = name, 1
        while name in names.values():  # two ids that sanitise alike
            k += 1
            name = f"{base}_{k}"
        names[group] = name
        textured = any(s.texture is not None for s in surfaces)
        colour = 8 if surfaces[0].kind == "roof" else (7 if textured else 9)
        doc.layers.add(name, color=colour)

        # an edge is on the wall's outline if only one triangle of the whole wall has it
        def key(p, q):
            a, b = tuple(np.round(p, 6)), tuple(np.round(q, 6))
            return (a, b) if a < b else (b, a)

        count: Counter = Counter()
        for s in surfaces:
            for t in s.triangles:
                v = s.vertices[t]
                count.update(key(v[m], v[(m + 1) % 3]) for m in range(3))
        for s in surfaces:
            for t in s.triangles:
                v = s.vertices[t]
                flags = 4  # the degenerate third edge (vertex 3 -> 4) is never shown
                for m, bit in ((0, 1), (1, 2), (2, 8)):
                    if count[key(v[m], v[(m + 1) % 3])] > 1:
                        flags |= bit
                pts = [tuple(float(c) for c in p) for p in (v[0], v[1], v[2], v[2])]
                msp.add_3dface(pts, dxfattribs={"layer": name, "invisible_edges": flags})
    return doc


def export_dxf(model, path) -> list[str]:
    """Write ``model`` as a 3D DXF at ``path`` (atomically); return [path]."""
    path = os.fspath(path)
    doc = dxf_document(model)
    with atomic_path(path) as tmp:
        doc.saveas(tmp)
    return [path]
