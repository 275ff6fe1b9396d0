"""A re-survey in a project: a facade's ``plan`` key registers its photo to the earlier plan
(rectify.batch.facade through rectify.actions.register), on the plan's grid."""

from __future__ import annotations

import json
import shutil

import pytest
import rasterio
import register_scene as rs

from rectify.batch.project import load_project
from rectify.batch.runner import run_project
from rectify.errors import SettingsError


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    d = tmp_path_factory.mktemp("resurvey")
    rs.make_plan(str(d / "2024"))
    (d / "2025").mkdir()
    rs.make_later(str(d / "2025"))
    shutil.copy(d / "2025" / "later_cam.json", d / "cam.json")
    return d


def _toml(d, *, photos=1) -> str:
    lines = ["[project]", 'name = "re-survey"', "gsd = 0.01", "", "[[camera]]", 'id = "c"', 'file = "cam.json"', ""]
    lines += ["[[facade]]", 'id = "south"', 'plan = "2024/plan_photo.report.json"', ""]
    for _ in range(photos):
        lines += ["[[facade.photo]]", 'image = "2025/later.png"', 'camera = "c"', ""]
    (d / "project.toml").write_text("\n".join(lines))
    return str(d / "project.toml")


def test_each_new_photo_is_registered_to_its_plan(survey):
    project = load_project(_toml(survey))
    assert project.facades[0].plan.endswith("plan_photo.report.json")
    out = survey / "out"
    run = run_project(project, out, jobs=1)
    assert [r.status for r in run.results] == ["ok"], [r.error for r in run.results]
    report = json.loads((out / "south" / "south.report.json").read_text())
    assert report["registration"]["ties"]["stable"] > 0 and report["change"]["n"] >= 3
    with rasterio.open(survey / "2024" / "plan_photo.tif") as a, rasterio.open(out / "south" / "south.tif") as b:
        assert (a.width, a.height, a.transform) == (b.width, b.height, b.transform)
    again = run_project(load_project(_toml(survey)), out, jobs=1)
    assert [r.status for r in again.results] == ["skipped"]


def test_a_plan_takes_one_photo(survey):
    with pytest.raises(SettingsError, match="plan"):
        load_project(_toml(survey, photos=2))
