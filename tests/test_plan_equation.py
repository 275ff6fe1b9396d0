"""`rectify plan` prints the distance equation with operands that evaluate to the distance
beside it (a bug: '48.5 m = 3.95 mm x 5.00 mm / 1 um' was 19.75 m)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from refusal import assert_clean, run_cli

from rectify.formats.camera_files import PRESETS

EQUATION = re.compile(r"= c x GSD / pixel = (?P<c>[\d.e+-]+) mm x (?P<gsd>[\d.e+-]+) mm / (?P<p>[\d.e+-]+) um")
DISTANCE = re.compile(r"max distance\s+(?P<d>[\d.]+) m")


def printed_distance_and_equation(*args) -> tuple[float, float]:
    result, caught = run_cli("plan", *args)
    assert_clean(result, caught, codes=(0,))
    d = float(DISTANCE.search(result.output)["d"])
    m = EQUATION.search(result.output)
    assert m, result.output
    value = float(m["c"]) * 1e-3 * float(m["gsd"]) * 1e-3 / (float(m["p"]) * 1e-6)
    return d, value


@pytest.mark.parametrize("preset", sorted(PRESETS))
@pytest.mark.parametrize("scale", ["1:20", "1:50", "1:75", "1:333"])
def test_equation_evaluates_to_the_printed_distance(preset, scale):
    d, value = printed_distance_and_equation("--camera", f"preset:{preset}", "--scale", scale)
    # the distance is printed to 0.1 m; the operands to six digits (1e-5 relative)
    assert abs(value - d) <= 0.05 + 1e-4 * d, (value, d)


def test_p20_pro_of_the_issue():
    d, value = printed_distance_and_equation("--camera", "preset:huawei-p20-pro", "--scale", "1:50")
    assert d == 48.5 and value == pytest.approx(48.5, rel=1e-5)


def test_equation_from_the_focal_length_alone(tmp_path):
    cam = json.loads((Path(__file__).resolve().parent.parent / "samples" / "camera.json").read_text())
    cam.update(focal_mm=4.4, pixel_size_mm=None)
    path = tmp_path / "cam.json"
    path.write_text(json.dumps(cam))
    d, value = printed_distance_and_equation("--camera", path, "--scale", "1:50")
    assert abs(value - d) <= 0.05 + 1e-4 * d, (value, d)
