"""Hypothesis fuzzing of the command line: for any input file and option value,
``rectify`` exits 0 or 2, an error is one line on stderr, no traceback, no warning line,
the inputs are unchanged, and a command that fails leaves nothing in its output folder.

Commands run in-process through click's CliRunner (with every Python warning recorded;
rectify.formats.photo catches what the C decoders print on fd 2). A few fixed hostile photos run
as real processes, where anything that reaches the terminal would show. Seeded and
bounded like tests/test_fuzz_readers.py (``RECTIFY_FUZZ_SCALE`` multiplies the examples).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import pytest
from fuzz_strategies import (
    LINES,
    POINTS_CSV,
    PROJECT,
    QGIS,
    cell,
    free_table,
    mutated_bytes,
    mutated_dxf,
    mutated_lines,
    number_text,
    toml_value,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from refusal import assert_clean, run_cli, tree_digest

SAMPLES = Path(__file__).resolve().parent.parent / "samples"
SCALE = int(os.environ.get("RECTIFY_FUZZ_SCALE", "1"))
FUZZ = settings(
    derandomize=True,
    max_examples=30 * SCALE,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

option_value = st.one_of(
    number_text,
    cell,
    st.sampled_from(
        ["1:50", "1:0", "1:-5", "1:1e400", "50", "1:" + "9" * 5000, "egr", "2.5gsd", "0.01", "1e-300", "-1", "0"]
    ),
)


def small_inputs(folder: Path) -> dict[str, Path]:
    """A 600 x 400 copy of the sample photo, its points scaled to it and the sample camera."""
    img = cv2.resize(cv2.imread(str(SAMPLES / "facade.jpg")), (600, 400), interpolation=cv2.INTER_AREA)
    photo = folder / "photo.jpg"
    cv2.imwrite(str(photo), img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    lines = POINTS_CSV.splitlines()
    out = [lines[0]]
    for line in lines[1:]:
        pid, u, v, X, Y, role = line.split(",")
        # pixel corners scale by 1/4: u' = (u + 0.5) / 4 - 0.5
        out.append(f"{pid},{(float(u) + 0.5) / 4 - 0.5:.3f},{(float(v) + 0.5) / 4 - 0.5:.3f},{X},{Y},{role}")
    points = folder / "points.csv"
    points.write_text("\n".join(out) + "\n")
    camera = folder / "camera.json"
    camera.write_bytes((SAMPLES / "camera.json").read_bytes())
    return {"photo": photo, "points": points, "camera": camera}


def check(args: list, inputs: Path, out: Path | None = None):
    """Run ``rectify ARGS``; the issue's property, with ``inputs`` the folder of the input files."""
    before = tree_digest(inputs)
    result, caught = run_cli(*args)
    assert_clean(result, caught)
    assert tree_digest(inputs) == before
    return result


# ---------------------------------------------------------------------------- solve, plan
@FUZZ
@given(
    st.one_of(mutated_lines(POINTS_CSV), mutated_lines(QGIS), free_table()),
    st.sampled_from(["none", "camera", "preset"]),
    option_value,
    option_value,
)
def test_solve(points_text, camera, scale, tolerance):
    with tempfile.TemporaryDirectory() as tmp:
        inputs = Path(tmp) / "in"
        inputs.mkdir()
        points = inputs / "points.csv"
        points.write_text(points_text)
        (inputs / "camera.json").write_bytes((SAMPLES / "camera.json").read_bytes())
        args = ["solve", "--points", points, "--size", "2400x1600", "--scale", scale, "--tolerance", tolerance]
        if camera != "none":
            args += ["--camera", inputs / "camera.json" if camera == "camera" else "preset:pentax-kx"]
        check(args, inputs)


@FUZZ
@given(
    st.sampled_from(["preset:huawei-p20-pro", "preset:nope", "samples/camera.json", ""]),
    option_value,
    option_value,
    st.one_of(number_text, st.sampled_from(["0", "89.9", "90", "-45"])),
)
def test_plan(camera, scale, graphical_error, look_angle):
    camera = str(SAMPLES / "camera.json") if camera == "samples/camera.json" else camera
    with tempfile.TemporaryDirectory() as tmp:
        check(
            [
                "plan",
                "--camera",
                camera,
                "--scale",
                scale,
                "--graphical-error-mm",
                graphical_error,
                "--look-angle",
                look_angle,
            ],
            Path(tmp),
        )


# ---------------------------------------------------------------------------- dxf --import
@settings(FUZZ, max_examples=20 * SCALE)
@given(mutated_dxf(), st.sampled_from(["m", "mm"]))
def test_dxf_import(text, units):
    with tempfile.TemporaryDirectory() as tmp:
        inputs, out = Path(tmp) / "in", Path(tmp) / "out"
        inputs.mkdir()
        out.mkdir()
        (inputs / "drawing.dxf").write_text(text)
        result = check(
            [
                "dxf",
                "--import",
                inputs / "drawing.dxf",
                "--units",
                units,
                "-o",
                out / "e.geojson",
                "--shapefile",
                out / "e",
            ],
            inputs,
        )
        if result.exit_code != 0:
            assert not list(out.iterdir())


# ---------------------------------------------------------------------------- image
_IMAGE_DIR = Path(tempfile.mkdtemp(prefix="rectify-fuzz-image-"))
IMAGE_INPUTS = small_inputs(_IMAGE_DIR)
IMAGE_OPTIONS = ["--scale", "1:200", "--gsd", "0.05"]


def run_image(tmp: Path, photo: bytes, points: str, extra=()):
    inputs, out = tmp / "in", tmp / "out"
    inputs.mkdir()
    (inputs / "photo.jpg").write_bytes(photo)
    (inputs / "points.csv").write_text(points)
    (inputs / "camera.json").write_bytes(IMAGE_INPUTS["camera"].read_bytes())
    result = check(
        [
            "image",
            inputs / "photo.jpg",
            "--points",
            inputs / "points.csv",
            "--camera",
            inputs / "camera.json",
            *IMAGE_OPTIONS,
            *extra,
            "-o",
            out,
        ],
        inputs,
    )
    return result, out


@settings(FUZZ, max_examples=15 * SCALE)
@given(st.data())
def test_image_photo_and_points(data):
    photo = IMAGE_INPUTS["photo"].read_bytes()
    points = IMAGE_INPUTS["points"].read_text()
    if data.draw(st.booleans()):
        photo = data.draw(mutated_bytes(photo))
    else:
        points = data.draw(mutated_lines(points))
    with tempfile.TemporaryDirectory() as tmp:
        result, out = run_image(Path(tmp), photo, points)
        if result.exit_code != 0:
            # nothing left in -o when the inputs are refused (outputs are staged: F12)
            assert not out.exists() or not list(out.iterdir()), sorted(os.listdir(out))


def test_image_unmutated_writes_its_products():
    with tempfile.TemporaryDirectory() as tmp:
        result, out = run_image(Path(tmp), IMAGE_INPUTS["photo"].read_bytes(), IMAGE_INPUTS["points"].read_text())
        assert result.exit_code == 0
        assert {p.suffix for p in out.iterdir()} >= {".tif", ".jpg", ".jgw", ".dxf", ".json", ".html"}


def test_image_failing_late_leaves_nothing_in_out():
    """A failure after the raster (here: an elements file that does not parse, read only for
    the DXF) must leave -o as it was; it takes staging of the whole set (F12)."""
    with tempfile.TemporaryDirectory() as tmp:
        bad = Path(tmp) / "elements.geojson"
        bad.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature"}]}')
        result, out = run_image(
            Path(tmp), IMAGE_INPUTS["photo"].read_bytes(), IMAGE_INPUTS["points"].read_text(), extra=["--elements", bad]
        )
        assert result.exit_code == 2
        assert not out.exists() or not list(out.iterdir()), sorted(os.listdir(out))


# ---------------------------------------------------------------------------- lines
@settings(FUZZ, max_examples=15 * SCALE)
@given(mutated_lines(LINES), option_value)
def test_image_from_lines(lines_text, distance):
    with tempfile.TemporaryDirectory() as tmp:
        inputs, out = Path(tmp) / "in", Path(tmp) / "out"
        inputs.mkdir()
        (inputs / "lines.csv").write_text(lines_text)
        (inputs / "pixels.csv").write_text("id,x_px,y_px\nA,10,20\nB,500,22\n")
        (inputs / "photo.jpg").write_bytes(IMAGE_INPUTS["photo"].read_bytes())
        result = check(
            [
                "image",
                inputs / "photo.jpg",
                "--lines",
                inputs / "lines.csv",
                "--pixels",
                inputs / "pixels.csv",
                "--distance",
                f"A,B,{distance}",
                *IMAGE_OPTIONS,
                "-o",
                out,
            ],
            inputs,
        )
        if result.exit_code != 0:
            assert not out.exists() or not list(out.iterdir()), sorted(os.listdir(out))


# ---------------------------------------------------------------------------- real processes
def _hostile_photos() -> dict[str, bytes]:
    good = IMAGE_INPUTS["photo"].read_bytes()
    corrupt = bytearray(good)
    sos = corrupt.find(b"\xff\xda")
    for k in range(sos + 400, min(len(corrupt) - 2, sos + 4000), 97):
        corrupt[k] ^= 0x5A
    return {
        "cut-1000": good[:1000],
        "cut-half": good[: len(good) // 2],
        "corrupt-scan": bytes(corrupt),
        "not-an-image": b"id,x_px\n" * 10,
        "empty": b"",
    }


@pytest.mark.parametrize("name", sorted(_hostile_photos()))
def test_hostile_photo_in_a_process(tmp_path, name):
    """Only a real process shows what native libraries print on the terminal."""
    photo = tmp_path / "photo.jpg"
    photo.write_bytes(_hostile_photos()[name])
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "rectify",
            "image",
            str(photo),
            "--points",
            str(IMAGE_INPUTS["points"]),
            "--camera",
            str(IMAGE_INPUTS["camera"]),
            *IMAGE_OPTIONS,
            "-o",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rectify: error: photo ") and "photo.jpg" in lines[0], lines
    assert not out.exists() or not list(out.iterdir())


# ---------------------------------------------------------------------------- batch
@settings(FUZZ, max_examples=10 * SCALE)
@given(
    st.builds(
        PROJECT.format, scale=toml_value, gsd=toml_value, tolerance=toml_value, camera=toml_value, facade=toml_value
    )
)
def test_batch_project(text):
    with tempfile.TemporaryDirectory() as tmp:
        inputs, out = Path(tmp) / "in", Path(tmp) / "out"
        inputs.mkdir()
        (inputs / "project.toml").write_text(text)
        for name, source in (
            ("photo.jpg", IMAGE_INPUTS["photo"]),
            ("points.csv", IMAGE_INPUTS["points"]),
            ("camera.json", IMAGE_INPUTS["camera"]),
        ):
            (inputs / name).write_bytes(source.read_bytes())
        result = check(["batch", inputs / "project.toml", "-o", out, "--jobs", "1", "--no-progress"], inputs)
        if result.exit_code == 2 and "project.toml" in result.stderr:  # the project itself refused
            assert not out.exists() or not list(out.iterdir()), sorted(os.listdir(out))
