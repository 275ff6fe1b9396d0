"""Fixtures shared by several test files (plain helper functions are in helpers.py)."""

from __future__ import annotations

import pytest
from helpers import write_facade_photo
from hypothesis import settings
from test_model_support import box

from rectify.actions.inputs import load_inputs
from rectify.model.assemble import build_model

# Hypothesis' default 200 ms deadline per example is wall-clock time: on a loaded machine (two
# xdist workers beside the browser test) a DXF or mesh round trip can take longer. No property
# test here is about speed, so none may fail for it.
settings.register_profile("rectify", deadline=None)
settings.load_profile("rectify")


@pytest.fixture(scope="session")
def facade_photo(tmp_path_factory):
    """Factory: ``facade_photo(stem, **scene) -> (root, inputs)``. Writes the photo, points
    and camera of :func:`helpers.write_facade_photo` into a fresh folder and loads them as
    `rectify image` does (photo ``<stem>.png``, points ``<stem>.csv``, ``camera.json``)."""

    def make(stem: str, **scene):
        root = tmp_path_factory.mktemp(stem)
        write_facade_photo(root, stem, **scene)
        return root, load_inputs(root / f"{stem}.csv", root / "camera.json", image_path=root / f"{stem}.png")

    return make


@pytest.fixture(scope="session")
def box_model():
    """The synthetic 4-facade box of test_model_support and its model:
    (building, rasters, targets, model). Exporters only read the model."""
    building, rasters, targets = box()
    return building, rasters, targets, build_model(building, rasters)


@pytest.fixture(scope="session")
def box_export(tmp_path_factory, box_model):
    """Factory: ``box_export(exporter, name) -> (folder, files, model, targets)``: the box model
    written by ``exporter(model, folder / name)`` into a fresh folder; ``files`` is what it returns."""

    def export(exporter, name: str):
        *_, targets, model = box_model
        folder = tmp_path_factory.mktemp(name.replace(".", "_"))
        return folder, exporter(model, folder / name), model, targets

    return export
