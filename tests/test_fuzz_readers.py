"""Hypothesis fuzzing of every reader: whatever a file holds, a reader returns or
raises a RectifyError; nothing else escapes, no warning is raised or logged, and the file
is not modified.

Inputs are mutations of valid files (cells, values and bytes replaced by hostile ones:
1e400, a 5000-digit integer, NaN, text, nothing) and free-form text, so that most
examples get past the first check. Seeded (``derandomize=True``) and bounded
(``max_examples``, 500 in all): the suite runs the same examples everywhere, in about
15 s; ``RECTIFY_FUZZ_SCALE=10`` runs ten times as many.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
import warnings
from pathlib import Path
from xml.sax.saxutils import escape

import cv2
import numpy as np
import pytest
from fuzz_strategies import (
    DISTANCES,
    LINES,
    POINTS_3D,
    POINTS_CSV,
    PROJECT,
    PROJECT_SOUTH,
    QGIS,
    cell,
    free_table,
    mutated_bytes,
    mutated_dxf,
    mutated_lines,
    number_text,
    project_with_building,
    toml_value,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rectify.batch.project import load_project
from rectify.errors import RectifyError
from rectify.formats import read_elements, read_points
from rectify.formats.camera_files import read_camera
from rectify.formats.geojson import read_planes_geojson
from rectify.formats.lines_csv import read_distances, read_lines
from rectify.formats.photo import read_header, read_photo

SAMPLES = Path(__file__).resolve().parent.parent / "samples"
#: RECTIFY_FUZZ_SCALE=10 runs ten times the examples (a deeper run by hand; CI runs 1)
SCALE = int(os.environ.get("RECTIFY_FUZZ_SCALE", "1"))
FUZZ = settings(
    derandomize=True,
    max_examples=60 * SCALE,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "-"


class _Records(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.records: list[str] = []

    def emit(self, record):
        self.records.append(f"{record.name}: {record.getMessage()}")


def survives(read, *paths: Path):
    """read() returns or raises RectifyError; no warning raised or logged; ``paths`` unchanged."""
    before = [digest(p) for p in paths]
    handler = _Records()
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                read()
            except RectifyError as err:
                text = str(err)
                assert "\n" not in text.strip(), text
    finally:
        root.removeHandler(handler)
    assert not caught, [f"{w.category.__name__}: {w.message}" for w in caught]
    assert not handler.records, handler.records
    assert [digest(p) for p in paths] == before


def write(folder: str, name: str, data: bytes | str) -> Path:
    path = Path(folder) / name
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8", "surrogatepass"))
    return path


# ---------------------------------------------------------------------------- points
@FUZZ
@given(
    st.one_of(mutated_lines(POINTS_CSV), mutated_lines(POINTS_3D), mutated_lines(QGIS), free_table()),
    st.sampled_from([0, 4]),
)
def test_points_readers(text, min_control):
    with tempfile.TemporaryDirectory() as tmp:
        path = write(tmp, "points.csv", text)

        def read():
            ps = read_points(path, min_control=min_control)
            ps.check_distinct()
            ps.check_inside(6000, 4000)

        survives(read, path)


@FUZZ
@given(st.one_of(mutated_lines(LINES), mutated_lines(DISTANCES), free_table()))
def test_lines_and_distances_readers(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = write(tmp, "lines.csv", text)
        survives(lambda: read_lines(path), path)
        survives(lambda: read_distances(path), path)


# ---------------------------------------------------------------------------- cameras
CAMERA = json.loads((SAMPLES / "camera.json").read_text())
json_value = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers(-(10**20), 10**20) | st.text(max_size=6) | st.just("HUGE"),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6,
)


@st.composite
def camera_json(draw):
    d = dict(CAMERA)
    for key in draw(st.lists(st.sampled_from(sorted(CAMERA) + ["k5", "focal", ""]), max_size=3)):
        if draw(st.booleans()):
            d[key] = draw(json_value)
        else:
            d.pop(key, None)
    text = json.dumps(d)  # json.dumps writes NaN/Infinity: the reader must refuse them
    return text.replace('"HUGE"', "9" * 5000)


FILESTORAGE = """%YAML:1.0
---
image_width: {w}
image_height: {h}
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ {fx}, 0., {cx}, 0., {fy}, {cy}, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: {nd}
   cols: 1
   dt: d
   data: [ {d} ]
"""
XML_TAGS = [
    "width",
    "height",
    "f",
    "fx",
    "fy",
    "cx",
    "cy",
    "b1",
    "b2",
    "k1",
    "k2",
    "k3",
    "k4",
    "p1",
    "p2",
    "p3",
    "skew",
    "projection",
    "date",
    "resolution",
    "bogus",
]


@st.composite
def camera_text(draw):
    kind = draw(st.sampled_from(["yaml", "metashape", "lens", "opencv-xml"]))
    if kind == "yaml":
        nd = draw(st.sampled_from([4, 5, 8, 14, 3]))
        vals = {
            k: draw(st.one_of(number_text, st.sampled_from(["2400", "1600", "2200.", "1200.", "800."])))
            for k in ("w", "h", "fx", "fy", "cx", "cy")
        }
        ds = ", ".join(draw(number_text) if draw(st.booleans()) else "0." for _ in range(nd))
        return FILESTORAGE.format(nd=nd, d=ds, **vals)
    if kind == "opencv-xml":
        return (
            '<?xml version="1.0"?>\n<opencv_storage>\n<image_width>'
            + escape(draw(cell))
            + '</image_width><image_height>1600</image_height>\n<camera_matrix type_id="opencv-matrix">'
            "<rows>3</rows><cols>3</cols><dt>d</dt><data>2200. 0. "
            + escape(draw(number_text))
            + ' 0. 2200. 800. 0. 0. 1.</data></camera_matrix>\n<distortion_coefficients type_id="opencv-matrix">'
            "<rows>5</rows><cols>1</cols><dt>d</dt><data>"
            + escape(draw(number_text))
            + " 0. 0. 0. 0.</data></distortion_coefficients>\n</opencv_storage>\n"
        )
    base = (
        ["width", "height", "f", "cx", "cy", "k1", "p1"]
        if kind == "metashape"
        else ["width", "height", "fx", "fy", "cx", "cy", "k1", "p2"]
    )
    good = {"width": "2400", "height": "1600", "f": "2200", "fx": "2200", "fy": "2200", "cx": "3", "cy": "-2"}
    tags = base + draw(st.lists(st.sampled_from(XML_TAGS), max_size=2))
    body = "".join(
        f"<{t}>{escape(draw(cell) if draw(st.integers(0, 3)) == 0 else good.get(t, '0.01'))}</{t}>" for t in tags
    )
    return f'<?xml version="1.0"?>\n<calibration>{body}</calibration>\n'


@FUZZ
@given(st.one_of(camera_json(), camera_text(), st.text(max_size=60), st.binary(max_size=60)))
def test_camera_readers(content):
    with tempfile.TemporaryDirectory() as tmp:
        path = write(tmp, "camera.any", content)
        survives(lambda: read_camera(path), path)
        survives(lambda: read_camera(path, image_size=(2400, 1600)), path)


# ---------------------------------------------------------------------------- elements
coordinate = st.one_of(
    st.floats(-20, 20), st.floats(), st.integers(-(10**20), 10**20), st.just("HUGE"), st.text(max_size=2), st.none()
)


@st.composite
def geojson_text(draw):
    features = []
    for k in range(draw(st.integers(0, 3))):
        ring = draw(st.lists(st.lists(coordinate, min_size=0, max_size=3), min_size=0, max_size=5))
        gtype = draw(st.sampled_from(["Polygon", "LineString", "MultiPolygon", "Point", None]))
        coords = [ring] if gtype in ("Polygon", "MultiLineString") else [[ring]] if gtype == "MultiPolygon" else ring
        props = {
            "id": draw(st.one_of(st.just(f"e{k}"), json_value)),
            "layer": draw(st.one_of(st.just("W"), json_value)),
        }
        features.append({"type": "Feature", "properties": props, "geometry": {"type": gtype, "coordinates": coords}})
    doc = {"type": draw(st.sampled_from(["FeatureCollection", "Feature", "x"])), "features": features}
    return json.dumps(doc).replace('"HUGE"', "9" * 5000)


@FUZZ
@given(st.one_of(geojson_text(), st.text(max_size=40)))
def test_geojson_reader(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = write(tmp, "elements.geojson", text)
        survives(lambda: read_elements(path), path)


@st.composite
def planes_text(draw):
    """geojson_text with a depth_m of any JSON value (or none) on each feature."""
    doc = json.loads(draw(geojson_text()).replace("9" * 5000, '"HUGE"'))
    for f in doc["features"]:
        if draw(st.booleans()):
            f["properties"]["depth_m"] = draw(st.one_of(st.floats(-60, 60), json_value))
    return json.dumps(doc).replace('"HUGE"', "9" * 5000)


@FUZZ
@given(st.one_of(planes_text(), st.text(max_size=40)))
def test_planes_reader(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = write(tmp, "planes.geojson", text)
        survives(lambda: read_planes_geojson(path), path)


def _valid_shapefile(folder: Path) -> Path:
    import shapefile as pyshp

    stem = folder / "el_polygons"
    with pyshp.Writer(str(stem), shapeType=pyshp.POLYGON) as w:
        w.field("id", "C")
        w.field("layer", "C")
        w.field("note", "N", decimal=3)
        w.poly([[(0, 0), (3, 0), (3, 2), (0, 0)]])
        w.record("w1", "WINDOW", 1.5)
        w.poly([[(5, 0), (6, 0), (6, 1), (5, 0)]])
        w.record("w2", "DOOR", None)
    return stem


_SHP_DIR = Path(tempfile.mkdtemp(prefix="rectify-fuzz-shp-"))
_SHP_STEM = _valid_shapefile(_SHP_DIR)
SHAPEFILE = {ext: _SHP_STEM.with_suffix(ext).read_bytes() for ext in (".shp", ".shx", ".dbf")}


@FUZZ
@given(st.sampled_from(sorted(SHAPEFILE)), st.data())
def test_shapefile_reader(ext, data):
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for e, content in SHAPEFILE.items():
            paths.append(write(tmp, f"el_polygons{e}", data.draw(mutated_bytes(content)) if e == ext else content))
        survives(lambda: read_elements(paths[0]), *paths)


@settings(FUZZ, max_examples=40 * SCALE)
@given(st.one_of(mutated_dxf(), st.text(max_size=40)), st.sampled_from([None, "m", "mm"]))
def test_dxf_elements_reader(text, units):
    with tempfile.TemporaryDirectory() as tmp:
        path = write(tmp, "drawing.dxf", text)
        survives(lambda: read_elements(path, units=units), path)


# ---------------------------------------------------------------------------- project
@FUZZ
@given(
    st.one_of(
        st.builds(
            PROJECT.format, scale=toml_value, gsd=toml_value, tolerance=toml_value, camera=toml_value, facade=toml_value
        ),
        st.text(max_size=60),
    )
)
def test_project_reader(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = write(tmp, "project.toml", text)
        for name in ("photo.jpg", "points.csv", "camera.json"):
            write(
                tmp,
                name,
                (
                    SAMPLES
                    / ("facade.jpg" if name == "photo.jpg" else "facade_points.csv" if name == "points.csv" else name)
                ).read_bytes(),
            )
        survives(lambda: load_project(path), path)


@FUZZ
@given(project_with_building)
def test_project_building_reader(text):
    """The [building] table (footprint, height, base, a wall's edge and x_offset) with hostile
    numbers: loaded, or refused in one line (site coordinates are bounded)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = write(tmp, "project.toml", text)
        write(tmp, "photo.jpg", (SAMPLES / "facade.jpg").read_bytes())
        write(tmp, "points.csv", (SAMPLES / "facade_points.csv").read_bytes())
        write(tmp, "camera.json", (SAMPLES / "camera.json").read_bytes())
        survives(lambda: load_project(path), path)


def test_project_building_beyond_the_bound_is_refused():
    text = PROJECT_SOUTH + "\n[building]\nfootprint = [[0, 0], [1e200, 0], [12, 8], [0, 8]]\nheight = 6.0\n"
    with tempfile.TemporaryDirectory() as tmp:
        for name, src in (
            ("photo.jpg", "facade.jpg"),
            ("points.csv", "facade_points.csv"),
            ("camera.json", "camera.json"),
        ):
            write(tmp, name, (SAMPLES / src).read_bytes())
        assert load_project(write(tmp, "project.toml", PROJECT_SOUTH)).facades[0].id == "south"  # it loads
    with tempfile.TemporaryDirectory() as tmp:
        path = write(tmp, "project.toml", text)
        for name, src in (
            ("photo.jpg", "facade.jpg"),
            ("points.csv", "facade_points.csv"),
            ("camera.json", "camera.json"),
        ):
            write(tmp, name, (SAMPLES / src).read_bytes())
        with pytest.raises(RectifyError, match=r"footprint.*point #1 is 1e\+200, beyond the bound of ±1e\+08 m"):
            load_project(path)


# ---------------------------------------------------------------------------- photos
def _small_photos() -> dict[str, bytes]:
    img = cv2.resize(cv2.imread(str(SAMPLES / "facade.jpg")), (60, 40), interpolation=cv2.INTER_AREA)
    out = {}
    for ext, params in ((".jpg", [cv2.IMWRITE_JPEG_QUALITY, 80]), (".png", []), (".tif", [])):
        ok, buf = cv2.imencode(ext, img, params)
        assert ok
        out[ext] = buf.tobytes()
    ok, buf = cv2.imencode(".png", (img[:, :, 0].astype(np.uint16) * 257))
    out["16.png"] = buf.tobytes()
    return out


PHOTOS = _small_photos()


@settings(FUZZ, max_examples=80 * SCALE)
@given(st.sampled_from(sorted(PHOTOS)), st.data())
def test_photo_reader(kind, data):
    with tempfile.TemporaryDirectory() as tmp:
        path = write(tmp, "photo" + kind[-4:], data.draw(mutated_bytes(PHOTOS[kind])))
        survives(lambda: read_header(path), path)
        survives(lambda: read_photo(path), path)


@pytest.mark.parametrize("kind", sorted(PHOTOS))
def test_unmutated_photos_read(kind):
    with tempfile.TemporaryDirectory() as tmp:
        ph = read_photo(write(tmp, "photo" + kind[-4:], PHOTOS[kind]))
        assert (ph.width, ph.height) == (60, 40)
