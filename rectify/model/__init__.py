"""Textured 3D building model: rectified facades assembled on the footprint.

Library entry points (the CLI ``rectify model`` and ``rectify batch`` call these):

- :meth:`rectify.model.building.Building.from_table` -- validate the ``[building]`` table;
- :func:`rectify.model.assemble.build_model` -- walls, grey parts and roof from the
  rectified facades (:class:`~rectify.model.raster.FacadeRaster`), site (E, N, Z);
- :func:`export_model` -- write every format into one folder; or one exporter per format
  (one module each, ``export_x(model, path) -> [paths written]``, all atomic):

  ======  =====================================  ==================================
  ext     module                                 what
  ======  =====================================  ==================================
  glb     :mod:`rectify.model.glb`               glTF 2.0 binary, embedded textures, Y-up
  dae     :mod:`rectify.model.collada`           COLLADA 1.4.1 + texture files (SketchUp)
  obj     :mod:`rectify.model.obj`               OBJ + MTL + texture files
  dxf     :mod:`rectify.model.dxf3d`             3DFACE per triangle, a layer per wall
  png     :mod:`rectify.model.preview`           two oblique views for the report
  ======  =====================================  ==================================

Importing this package is cheap: the exporters (and pycollada, ezdxf) load when used.
"""

from __future__ import annotations

import enum
import importlib
import os

from rectify.errors import SettingsError


class ModelFormat(enum.StrEnum):
    """Files of the 3D model: glTF binary, COLLADA (SketchUp), OBJ, 3D DXF, the preview PNG."""

    GLB = "glb"
    DAE = "dae"
    OBJ = "obj"
    DXF = "dxf"
    PNG = "png"


class TextureFormat(enum.StrEnum):
    """Encoding of the model's texture images."""

    JPG = "jpg"
    PNG = "png"


#: extension -> (module, function); the registry of exporters.
EXPORTERS = {
    "glb": ("rectify.model.glb", "export_glb"),
    "dae": ("rectify.model.collada", "export_collada"),
    "obj": ("rectify.model.obj", "export_obj"),
    "dxf": ("rectify.model.dxf3d", "export_dxf"),
    "png": ("rectify.model.preview", "export_preview"),
}
DEFAULT_FORMATS = tuple(m.value for m in ModelFormat)


def exporter(ext: str):
    """The export function for a file extension (``"glb"``, ``".dae"`` ...)."""
    key = ext.lower().lstrip(".")
    if key not in EXPORTERS:
        raise SettingsError(f"no 3D model exporter for '{ext}'; formats: {', '.join(EXPORTERS)}")
    module, name = EXPORTERS[key]
    return getattr(importlib.import_module(module), name)


def export_model(model, folder, stem: str = "model", formats=DEFAULT_FORMATS) -> list[str]:
    """Write ``<folder>/<stem>.<ext>`` for each format (plus textures, MTL); return the
    file names written, relative to ``folder``, without duplicates. ``folder`` must exist.

    The preview is ``<stem>.preview.png``. Every file is written atomically.
    """
    folder = os.fspath(folder)
    names: list[str] = []
    for ext in formats:
        fn = exporter(ext)
        key = ext.lower().lstrip(".")
        path = os.path.join(folder, f"{stem}.preview.png" if key == "png" else f"{stem}.{key}")
        for written in fn(model, path):
            rel = os.path.relpath(written, folder)
            if rel not in names:
                names.append(rel)
    return names


__all__ = ["EXPORTERS", "DEFAULT_FORMATS", "exporter", "export_model"]
