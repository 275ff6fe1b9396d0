"""The lean core install and its extras (pyproject.toml): the library and the CLI work
without Streamlit and Dask, and reaching for a missing extra stops with one line naming it.

The extras are hidden in a child interpreter by setting ``sys.modules[name] = None``,
which makes ``import name`` fail as if the package were not installed.
"""

from __future__ import annotations

import os
import pkgutil
import re
import shutil
import subprocess
import sys
import tomllib

import pytest

import rectify
from rectify.batch.project import load_project
from rectify.batch.runner import DASK_MISSING, run_project
from rectify.errors import SettingsError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SAMPLES = os.path.join(ROOT, "samples")
EXTRAS_ONLY = ("streamlit", "streamlit_image_coordinates", "pandas", "dask", "distributed", "matplotlib")
#: distribution name -> import name, where they differ
IMPORT_NAME = {"opencv-python-headless": "cv2", "pillow": "PIL", "pyshp": "shapefile", "pycollada": "collada"}
#: modules of the Streamlit app that import streamlit (everything else must not need it)
APP_UI = ("rectify.app.",)
APP_PLAIN = ("rectify.app.state", "rectify.app.project_zip")


def _pyproject() -> dict:
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        return tomllib.load(f)


def _name(requirement: str) -> str:
    return re.match(r"[A-Za-z0-9_.-]+", requirement).group(0).lower()


def _hide(*names) -> str:
    return "import sys\n" + "".join(f"sys.modules[{n!r}] = None\n" for n in names)


def test_core_dependencies_are_lean_and_all_imported():
    project = _pyproject()["project"]
    core = [_name(r) for r in project["dependencies"]]
    assert not {"streamlit", "streamlit-image-coordinates", "dask", "matplotlib"} & set(core)
    extras = project["optional-dependencies"]
    assert {_name(r) for r in extras["app"]} >= {"streamlit", "streamlit-image-coordinates"}
    assert [_name(r) for r in extras["cluster"]] == ["dask"]
    assert "rectify[app,cluster]" in extras["test"]  # the suite exercises both
    sources = []
    for folder, _, files in os.walk(os.path.join(ROOT, "rectify")):
        sources += [open(os.path.join(folder, f), encoding="utf-8").read() for f in files if f.endswith(".py")]
    text = "\n".join(sources)
    for dist in core:
        mod = IMPORT_NAME.get(dist, dist.replace("-", "_"))
        assert re.search(rf"^\s*(import|from) {re.escape(mod)}\b", text, re.M), (
            f"{dist} is a core dependency but rectify never imports {mod} (drop it, or map its import name here)"
        )


def test_core_modules_import_without_the_extras():
    names = [
        m.name
        for m in pkgutil.walk_packages(rectify.__path__, "rectify.")
        if not m.name.endswith("__main__") and (not m.name.startswith(APP_UI) or m.name in APP_PLAIN)
    ]
    code = _hide(*EXTRAS_ONLY) + "import importlib\nfor n in sys.argv[1:]:\n    importlib.import_module(n)\n"
    r = subprocess.run([sys.executable, "-c", code, *names], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]


def _project(tmp_path) -> str:
    """A project of the sample photo with its files inside the project folder (paths outside
    it are refused unless allowed, rectify.batch.project)."""
    for name in ("camera.json", "facade.jpg", "facade_points.csv"):
        shutil.copyfile(os.path.join(SAMPLES, name), tmp_path / name)
    path = tmp_path / "p.toml"
    path.write_text("""[project]
scale = "1:50"

[[camera]]
id = "c"
file = "camera.json"

[[facade]]
id = "south"

[[facade.photo]]
image = "facade.jpg"
points = "facade_points.csv"
camera = "c"
""")
    return str(path)


def test_batch_scheduler_without_dask_is_one_line_naming_the_extra(tmp_path):
    out = tmp_path / "out"
    code = _hide("dask", "dask.distributed", "distributed") + "from rectify.cli import main\nmain(sys.argv[1:])\n"
    r = subprocess.run(
        [sys.executable, "-c", code, "batch", _project(tmp_path), "-o", str(out), "--scheduler", "tcp://127.0.0.1:1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    assert r.stderr.splitlines() == ["rectify: error: Dask is not installed: pip install 'rectify[cluster]'"]
    assert not out.exists()  # stopped before any output


def test_run_project_scheduler_without_dask(tmp_path, monkeypatch):
    project = load_project(_project(tmp_path))
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(SettingsError) as err:
        run_project(project, tmp_path / "out", scheduler="tcp://127.0.0.1:1")
    assert str(err.value) == DASK_MISSING and "rectify[cluster]" in DASK_MISSING


@pytest.mark.parametrize("missing", ["streamlit", "streamlit_image_coordinates"])
def test_app_without_the_app_extra_is_one_line_naming_it(missing):
    code = _hide(missing) + "import runpy\nrunpy.run_path(sys.argv[1], run_name='__main__')\n"
    r = subprocess.run(
        [sys.executable, "-c", code, os.path.join(ROOT, "app.py")], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 1
    assert r.stderr.splitlines() == [
        f"rectify's app needs {missing}, which is not installed: pip install 'rectify[app]'"
    ]
