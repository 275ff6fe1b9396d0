"""rectify/__init__.py: the library API. Every exported name is documented in numpydoc with
Parameters, Returns and Examples, its examples run (as doctests, from the repository root, where
samples/ is), it hands the work to the function it names with the same parameters, and
``import rectify`` stays light."""

from __future__ import annotations

import doctest
import importlib
import inspect
import json
import os
import subprocess
import sys

import pytest
from numpydoc.docscrape import FunctionDoc

import rectify

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Each API name -> the function that does the work (module, name).
TARGETS = {
    "read_points": ("rectify.formats", "read_points"),
    "read_camera": ("rectify.formats.camera_files", "read_camera"),
    "load_inputs": ("rectify.actions.inputs", "load_inputs"),
    "solve": ("rectify.solution", "solve"),
    "solve_photo": ("rectify.actions.solve", "solve_photo"),
    "rectify_photo": ("rectify.actions.image", "rectify_photo"),
    "rectify_solution": ("rectify.actions.image", "rectify_solution"),
    "read_report": ("rectify.formats.report_json", "read_report"),
}


def test_all_is_the_api():
    assert sorted(rectify.__all__) == sorted(TARGETS)
    for name in rectify.__all__:
        assert callable(getattr(rectify, name)), name


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_numpydoc_sections(name):
    doc = FunctionDoc(getattr(rectify, name))
    assert doc["Summary"], name
    assert doc["Parameters"], f"{name}: no Parameters section"
    assert doc["Returns"], f"{name}: no Returns section"
    assert "".join(doc["Examples"]).count(">>>") >= 1, f"{name}: no Examples"
    documented = {p.name.split(":")[0].strip() for p in doc["Parameters"]}
    assert documented == set(inspect.signature(getattr(rectify, name)).parameters), name


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_same_parameters_as_the_function_it_calls(name):
    module, attr = TARGETS[name]
    target = getattr(importlib.import_module(module), attr)
    ours = inspect.signature(getattr(rectify, name)).parameters
    theirs = inspect.signature(target).parameters
    assert list(ours) == [p for p in theirs if p in ours], name
    missing = [p for p, v in theirs.items() if p not in ours and v.default is inspect.Parameter.empty]
    assert not missing, f"{name}: {missing} are required by {module}.{attr}"


@pytest.mark.parametrize("name", [None, *sorted(TARGETS)])
def test_examples_run(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    obj = rectify if name is None else getattr(rectify, name)
    finder = doctest.DocTestFinder(recurse=False)
    tests = finder.find(obj, name or "rectify", globs=dict(vars(rectify)))
    assert tests and tests[0].examples, name
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in tests:
        runner.run(test)
    assert runner.failures == 0, f"{name or 'rectify'}: {runner.failures} example(s) failed (see the output above)"


def test_import_stays_light():
    code = "import json, sys, rectify; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    loaded = set(json.loads(out.stdout))
    heavy = {"cv2", "scipy", "rasterio", "ezdxf", "reportlab", "trimesh"}
    assert not heavy & {m.split(".")[0] for m in loaded}
    assert not [m for m in loaded if m.startswith("rectify.")], "import rectify loads no submodule"
