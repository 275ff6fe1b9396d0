"""The project file loader: schema, strict validation, paths relative to the project file."""

from __future__ import annotations

import dataclasses
import os

import pytest
from helpers import assert_one_line_error, invoke

from rectify.batch.project import _PROJECT_KEYS, check_facade_id, load_project
from rectify.batch.project_file import SCHEMA_MARKDOWN, schema_markdown
from rectify.batch.state import facade_inputs
from rectify.cli import cli
from rectify.errors import InputFileError, RectifyError, SettingsError
from rectify.settings import SolveSettings

MINIMAL = """\
[project]
name = "Case study"
scale = "1:50"

[[camera]]
id = "dslr"
file = "cameras/pentax.xml"

[[facade]]
id = "south"

[[facade.photo]]
image = "photos/south_1.jpg"
camera = "dslr"
points = "points/south_1.csv"
"""


@pytest.fixture
def root(tmp_path):
    """A project folder with the files MINIMAL names (contents are not read by the loader)."""
    for rel in (
        "cameras/pentax.xml",
        "photos/south_1.jpg",
        "points/south_1.csv",
        "photos/east.jpg",
        "points/east.csv",
        "cam2.yml",
    ):
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"x")
    return tmp_path


def write(root, text, name="project.toml"):
    path = root / name
    path.write_text(text, encoding="utf-8")
    return path


def refused(root, text, exc=SettingsError):
    path = write(root, text)
    with pytest.raises(exc) as info:
        load_project(path)
    msg = str(info.value)
    assert "project.toml" in msg, msg  # every message names the file
    assert "\n" not in msg
    return msg


# ---------------------------------------------------------------------------- valid files
def test_minimal_issue_example(root, tmp_path_factory, monkeypatch):
    monkeypatch.chdir(tmp_path_factory.mktemp("elsewhere"))  # paths are relative to the file, not the cwd
    p = load_project(write(root, MINIMAL))
    assert p.settings.name == "Case study" and p.settings.solve.scale == "1:50"
    assert p.settings.solve.tolerance == "egr" and p.settings.solve.graphical_error_mm == 0.2
    assert p.settings.output == str(root / "rectified")
    assert p.path == str(root / "project.toml") and p.root == str(root)
    (cam,) = p.cameras
    assert cam.id == "dslr" and cam.file == str(root / "cameras" / "pentax.xml") and cam.spec == cam.file
    (f,) = p.facades
    assert f.id == "south" and not f.is_mosaic and f.extent is None and f.gsd_m is None and f.roof is False
    (ph,) = f.photos
    assert ph.image == str(root / "photos" / "south_1.jpg")
    assert ph.points == str(root / "points" / "south_1.csv")
    assert p.camera_spec(ph) == cam.file
    assert p.building is None and p.notes == ()


def test_every_key(root):
    from rectify.settings import DEFAULT_FORMATS

    p = load_project(
        write(
            root,
            """
[project]
scale = 100
graphical_error_mm = 0.1
tolerance = 0.012
gsd = 0.004
interpolation = "lanczos"
antialias = "off"
formats = ["tif", "png", "tif"]
drop_outliers = true
alpha = 0.01
points_frame = "raw"
margin = 0
allow_large = true
output = "../out"
allow_outside = true

[[camera]]
id = "a"
preset = "Pentax-KX"
[[camera]]
id = "b"
file = "cam2.yml"

[[facade]]
id = "south.1"
extent = [0, -1, 12, 8.5]
gsd = 0.01
roof = true
blend = "multiband"
[[facade.photo]]
image = "photos/south_1.jpg"
points = "points/south_1.csv"
camera = "a"
[[facade.photo]]
image = "photos/east.jpg"
points = "points/east.csv"
points_frame = "display"

[[facade]]
id = "East-2"
[[facade.photo]]
image = "./photos/east.jpg"
points = "points/../points/east.csv"
camera = "b"
""",
        )
    )
    s = p.settings
    assert s.name == "project"  # default: the file's stem
    v, r = s.solve, s.raster
    assert (v.scale, v.graphical_error_mm, v.tolerance, r.gsd_m) == ("100", 0.1, "0.012", 0.004)
    assert (r.interpolation, r.antialias, s.formats, s.dxf) == ("lanczos", "off", ("tif", "png"), False)
    assert (v.drop_outliers, v.alpha, s.points_frame, r.margin, r.force) == (True, 0.01, "raw", 0.0, True)
    assert s.output == os.path.normpath(str(root / ".." / "out"))
    assert [c.spec for c in p.cameras] == ["preset:pentax-kx", str(root / "cam2.yml")]
    south, east = p.facades
    assert south.is_mosaic and south.extent == (0.0, -1.0, 12.0, 8.5) and south.roof
    assert south.blend == "multiband" and east.blend is None
    assert south.block and east.block  # several photos: a block by default
    assert [ph.camera for ph in south.photos] == ["a", None]
    assert south.photos[1].points_frame == "display" and south.photos[0].points_frame is None
    assert east.photos[0].image == str(root / "photos" / "east.jpg")
    assert east.photos[0].points == str(root / "points" / "east.csv")
    assert p.camera_spec(south.photos[1]) is None
    r = p.raster_settings(south)
    assert (r.gsd_m, r.extent, r.interpolation, r.antialias, r.formats, r.margin, r.force) == (
        0.01,
        south.extent,
        "lanczos",
        "off",
        ("tif", "png"),
        0.0,
        True,
    )
    assert p.raster_settings(east).gsd_m == 0.004 and p.raster_settings(east).extent is None
    assert p.settings.solve == SolveSettings(
        scale="100", graphical_error_mm=0.1, tolerance="0.012", drop_outliers=True, alpha=0.01
    )
    # Without formats the defaults of `rectify image` apply.
    q = load_project(write(root, MINIMAL, "q.toml"))
    assert q.raster_settings(q.facades[0]).formats == tuple(DEFAULT_FORMATS) and q.settings.dxf
    # "dxf" is batch's own output: not passed on to the raster.
    d = load_project(
        write(root, MINIMAL.replace('scale = "1:50"', 'scale = "1:50"\nformats = ["dxf", "png"]'), "d.toml")
    )
    assert d.settings.dxf and d.raster_settings(d.facades[0]).formats == ("png",)


def test_frozen(root):
    p = load_project(write(root, MINIMAL))
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.settings.solve = SolveSettings(scale="1:10")
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.facades[0].id = "x"


def test_facade_gsd_replaces_scale(root):
    text = MINIMAL.replace('scale = "1:50"\n', "").replace('id = "south"', 'id = "south"\ngsd = 0.01')
    assert load_project(write(root, text)).facades[0].gsd_m == 0.01
    msg = refused(root, MINIMAL.replace('scale = "1:50"\n', ""))
    assert "[[facade]] #1" in msg and "scale" in msg and "gsd" in msg


# ---------------------------------------------------------------------------- unknown keys
@pytest.mark.parametrize(
    "old, new, table, key, suggestion",
    [
        ('scale = "1:50"', 'scale = "1:50"\nscael = 3', "[project]", "scael", "scale"),
        (
            'file = "cameras/pentax.xml"',
            'file = "cameras/pentax.xml"\nfocal = 3',
            "[[camera]] #1 (id 'dslr')",
            "focal",
            None,
        ),
        ('id = "south"', 'id = "south"\nextnt = [0, 0, 1, 1]', "[[facade]] #1 (id 'south')", "extnt", "extent"),
        ('image = "photos/south_1.jpg"', 'imgae = "photos/south_1.jpg"', "[[facade.photo]] #1", "imgae", "image"),
        ("[project]", "[projcet]\nx = 1\n[project]", "the top level", "projcet", "project"),
    ],
)
def test_unknown_key_named_with_table(root, old, new, table, key, suggestion):
    msg = refused(root, MINIMAL.replace(old, new, 1))
    assert f"unknown key {key!r}" in msg and table in msg, msg
    if suggestion:
        assert f"did you mean {suggestion!r}" in msg


# ---------------------------------------------------------------------------- wrong types and values
@pytest.mark.parametrize(
    "old, new, needles",
    [
        ('scale = "1:50"', "scale = true", ["[project]", "'scale'", "string or a number"]),
        ('scale = "1:50"', 'scale = "1:0"', ["'scale'", "at least 1"]),
        ('scale = "1:50"', 'scale = "fifty"', ["'scale'", "1:50"]),
        ('scale = "1:50"', 'scale = "1:50"\ngraphical_error_mm = "0.2"', ["'graphical_error_mm'", "number"]),
        ('scale = "1:50"', 'scale = "1:50"\ngraphical_error_mm = 2', ["'graphical_error_mm'", "0.05-0.5"]),
        ('scale = "1:50"', 'scale = "1:50"\ntolerance = "lots"', ["'tolerance'", "2.5gsd"]),
        ('scale = "1:50"', 'scale = "1:50"\ntolerance = 12', ["'tolerance'", "12mm"]),
        ('scale = "1:50"', 'scale = "1:50"\ngsd = -0.01', ["'gsd'", "positive"]),
        ('scale = "1:50"', 'scale = "1:50"\ngsd = "5mm"', ["'gsd'", "number"]),
        ('scale = "1:50"', 'scale = "1:50"\nformats = "tif"', ["'formats'", "array of strings"]),
        ('scale = "1:50"', 'scale = "1:50"\nformats = ["tiff"]', ["'formats'", "tiff", "tif, png, jpg"]),
        ('scale = "1:50"', 'scale = "1:50"\nformats = []', ["'formats'"]),
        ('scale = "1:50"', 'scale = "1:50"\nformats = ["dxf"]', ["'formats'", "raster format"]),
        ('scale = "1:50"', 'scale = "1:50"\ndrop_outliers = "yes"', ["'drop_outliers'", "true or false"]),
        ('scale = "1:50"', 'scale = "1:50"\ninterpolation = "bicubic"', ["'interpolation'", "cubic"]),
        ('scale = "1:50"', 'scale = "1:50"\nantialias = true', ["'antialias'", "string"]),
        ('scale = "1:50"', 'scale = "1:50"\npoints_frame = "rotated"', ["'points_frame'", "display, raw"]),
        ('scale = "1:50"', 'scale = "1:50"\nalpha = 0.7', ["'alpha'", "0.5"]),
        ('scale = "1:50"', 'scale = "1:50"\nmargin = -0.1', ["'margin'", "negative"]),
        ('name = "Case study"', "name = 5", ["'name'", "string"]),
        ('name = "Case study"', 'name = ""', ["'name'", "non-empty"]),
        ('id = "dslr"', "id = 3", ["[[camera]] #1", "'id'", "string"]),
        ('id = "south"', "id = 5", ["[[facade]] #1", "'id'"]),
        ('id = "south"', 'id = "south"\nextent = [0, 0, 1]', ["'extent'", "four numbers"]),
        ('id = "south"', 'id = "south"\nextent = [0, 0, "a", 1]', ["'extent'", "four numbers"]),
        ('id = "south"', 'id = "south"\nextent = [2, 0, 1, 1]', ["'extent'", "x1 > x0"]),
        ('id = "south"', 'id = "south"\nroof = 1', ["'roof'", "true or false"]),
        ('id = "south"', 'id = "south"\ngsd = 0', ["'gsd'", "positive"]),
        ('id = "south"', 'id = "south"\nblend = "average"', ["'blend'", "feather, multiband"]),
        ('id = "south"', 'id = "south"\nblend = "feather"', ["'blend'", "mosaic"]),
        ('id = "south"', 'id = "south"\nblock = false', ["'block'", "several [[facade.photo]]"]),
        ('id = "south"', 'id = "south"\nblock = "yes"', ["'block'", "true or false"]),
        ('image = "photos/south_1.jpg"', "image = 5", ["[[facade.photo]] #1", "'image'", "string"]),
        ('camera = "dslr"', "camera = 1", ["'camera'", "string"]),
        ('camera = "dslr"', 'camera = "dslr"\npoints_frame = "up"', ["'points_frame'"]),
        ("[[camera]]", "[camera]", ["'camera'", "[[camera]]"]),
        ("[[facade.photo]]", "[facade.photo]", ["'photo'", "[[facade.photo]]"]),
        ("[project]", 'project = "x"\n[projectx]', ["unknown key 'projectx'"]),
    ],
)
def test_wrong_types_and_values(root, old, new, needles):
    msg = refused(root, MINIMAL.replace(old, new, 1))
    for n in needles:
        assert n in msg, (n, msg)


def test_required_keys(root):
    assert "'id' is required" in refused(root, MINIMAL.replace('id = "south"\n', ""))
    assert "'points' is required" in refused(root, MINIMAL.replace('points = "points/south_1.csv"\n', ""))
    assert "'image' is required" in refused(root, MINIMAL.replace('image = "photos/south_1.jpg"\n', ""))
    assert "'id' is required" in refused(root, MINIMAL.replace('id = "dslr"\n', ""))
    msg = refused(root, MINIMAL[: MINIMAL.index("[[facade]]")])
    assert "no [[facade]]" in msg
    msg = refused(root, MINIMAL[: MINIMAL.index("[[facade.photo]]")])
    assert "no [[facade.photo]]" in msg and "'south'" in msg


# ---------------------------------------------------------------------------- files and references
@pytest.mark.parametrize(
    "old, new, key",
    [
        ('image = "photos/south_1.jpg"', 'image = "photos/nothere.jpg"', "image"),
        ('points = "points/south_1.csv"', 'points = "points/nothere.csv"', "points"),
        ('file = "cameras/pentax.xml"', 'file = "cameras/nothere.xml"', "file"),
        ('image = "photos/south_1.jpg"', 'image = "photos"', "image"),
    ],
)
def test_missing_files(root, old, new, key):
    msg = refused(root, MINIMAL.replace(old, new), InputFileError)
    assert f"key {key!r}" in msg
    target = new.split('"')[1]
    assert repr(target) in msg and str(root / target) in msg
    assert "relative to the project file" in msg


def test_missing_or_broken_project_file(root):
    with pytest.raises(InputFileError, match="nothere.toml"):
        load_project(root / "nothere.toml")
    with pytest.raises(InputFileError, match="folder"):
        load_project(root)
    msg = refused(root, MINIMAL.replace('name = "Case study"', 'name = "Case study'))
    assert "not valid TOML" in msg and "line 2" in msg
    path = root / "project.toml"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(SettingsError, match="UTF-8"):
        load_project(path)


def test_dangling_camera(root):
    msg = refused(root, MINIMAL.replace('camera = "dslr"', 'camera = "phone"'))
    assert "'phone'" in msg and "dslr" in msg and "[[facade.photo]] #1" in msg and "'south'" in msg


def test_camera_file_or_preset(root):
    both = MINIMAL.replace('file = "cameras/pentax.xml"', 'file = "cameras/pentax.xml"\npreset = "pentax-kx"')
    assert "exactly one" in refused(root, both)
    assert "exactly one" in refused(root, MINIMAL.replace('file = "cameras/pentax.xml"\n', ""))
    msg = refused(root, MINIMAL.replace('file = "cameras/pentax.xml"', 'preset = "nikon"'))
    assert "'nikon'" in msg and "pentax-kx" in msg
    p = load_project(write(root, MINIMAL.replace('file = "cameras/pentax.xml"', 'preset = "preset:canon-eos-100d"')))
    assert p.cameras[0].spec == "preset:canon-eos-100d"
    dup = MINIMAL.replace("[[facade]]", '[[camera]]\nid = "dslr"\npreset = "pentax-kx"\n\n[[facade]]')
    assert "defined twice" in refused(root, dup)


def test_duplicate_facade_ids(root):
    photo = MINIMAL[MINIMAL.index("[[facade]]") :]
    msg = refused(root, MINIMAL + "\n" + photo)
    assert "[[facade]] #2" in msg and "same id" in msg
    msg = refused(root, MINIMAL + "\n" + photo.replace('"south"', '"South"'))
    assert "differ only in case" in msg and "'south'" in msg


@pytest.mark.parametrize(
    "fid",
    [
        "../up",
        "a/b",
        "a\\\\b",
        "a b",
        ".hidden",
        "-x",
        "x.",
        "con",
        "NUL.txt",
        "model",
        "project.report.json",
        "",
        "x" * 65,
        "façade",
    ],
)
def test_unsafe_facade_ids(root, fid):
    msg = refused(root, MINIMAL.replace('id = "south"', f'id = "{fid}"'))
    assert "[[facade]] #1" in msg and "'id'" in msg


def test_safe_facade_ids():
    for fid in ("south", "S1", "north_wall-2", "a.b", "9"):
        assert check_facade_id(fid) is None


# ---------------------------------------------------------------------------- [building]
BUILDING = """
[building]
footprint = [[0, 0], [12, 0], [12, 8], [0, 8]]
height = 9.0

[[building.wall]]
facade = "south"
edge = [0, 1]
"""


def test_building_validated_by_model(root):
    pytest.importorskip("rectify.model.building")
    p = load_project(write(root, MINIMAL + BUILDING))
    assert p.building is not None and not isinstance(p.building, dict) and p.notes == ()
    with pytest.raises(RectifyError) as info:
        load_project(write(root, MINIMAL + BUILDING.replace('facade = "south"', 'facade = "north"')))
    assert "project.toml" in str(info.value) and "north" in str(info.value)
    assert "height" in refused(root, MINIMAL + BUILDING.replace("height = 9.0", "height = -1"))


def test_building_must_be_a_table(root):
    assert "[building] must be a table" in refused(root, "building = 3\n" + MINIMAL)


# ---------------------------------------------------------------------------- documentation
def test_schema_documents_every_key():
    from rectify.batch import project

    doc = schema_markdown()
    assert doc == SCHEMA_MARKDOWN and doc.startswith("### Project file")
    for key in _PROJECT_KEYS + (
        "id",
        "file",
        "preset",
        "extent",
        "roof",
        "blend",
        "block",
        "image",
        "points",
        "camera",
    ):
        assert f"`{key}`" in doc, key
    for choice in project.INTERPOLATIONS + project.ANTIALIAS + project.FORMATS + project.POINT_FRAMES + project.BLENDS:
        assert choice in doc


def test_schema_example_loads(tmp_path):
    example = SCHEMA_MARKDOWN.split("```toml\n")[1].split("```")[0]
    for rel in ("cameras/pentax.xml", "photos/south_1.jpg", "points/south_1.csv"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(b"x")
    p = load_project(write(tmp_path, example))
    assert p.settings.name == "Case study" and p.facade_ids == ("south",)
    assert p.cameras[0].file == str(tmp_path / "cameras" / "pentax.xml")


# ---------------------------------------------------------------------------- paths that are not files
@pytest.mark.parametrize(
    "make, fragment",
    [
        (lambda p: os.symlink(p.name, p), "symbolic link that loops"),
        (lambda p: os.mkfifo(p), "FIFO"),
        (lambda p: os.symlink("/dev/zero", p), "a device"),
        (lambda p: os.symlink("nothere.csv", p), "symbolic link to 'nothere.csv', which does not exist"),
    ],
)
def test_key_path_that_is_not_a_file_says_what_it_is(root, make, fragment):
    make(root / "points" / "odd.csv")
    path = write(root, MINIMAL.replace("points/south_1.csv", "points/odd.csv"))
    with pytest.raises(InputFileError) as info:
        load_project(path, allow_outside=True)
    msg = str(info.value)
    assert "project.toml" in msg and "key 'points'" in msg and fragment in msg and "\n" not in msg
    assert "'points/odd.csv' does not exist" not in msg


@pytest.mark.parametrize(
    "make, fragment",
    [
        (lambda p: os.symlink(p.name, p), "symbolic link that loops"),
        (lambda p: os.mkfifo(p), "FIFO"),
        (lambda p: os.symlink("/dev/zero", p), "a device"),
    ],
)
def test_cli_batch_project_file_that_is_not_a_file(tmp_path, make, fragment):
    """Through the real CLI: one line, exit 2, no hang on the FIFO, no output folder."""
    from refusal import assert_refused

    project = tmp_path / "odd.toml"
    make(project)
    assert_refused(["batch", project, "-o", tmp_path / "out"], project, fragment, "project file")
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------- the wall plane
def test_plane_key_on_facade_and_photo(root):
    p = load_project(write(root, MINIMAL.replace('id = "south"\n', 'id = "south"\nplane = ["W1", "W3", "W6"]\n')))
    assert p.facades[0].photos[0].plane == ("W1", "W3", "W6")
    own = (
        MINIMAL.replace('id = "south"\n', 'id = "south"\nplane = ["W1", "W3", "W6"]\n')
        + 'plane = ["A", "B", "C", "D"]\n'
    )
    assert load_project(write(root, own)).facades[0].photos[0].plane == ("A", "B", "C", "D")
    assert load_project(write(root, MINIMAL)).facades[0].photos[0].plane is None  # the robust fit decides


@pytest.mark.parametrize(
    "value, fragment",
    [('"W1,W3,W6"', "list of point ids"), ('["W1", "W3", "W1"]', "'W1' twice"), ('["W1", "W3"]', "at least 3")],
)
def test_bad_plane_key_is_refused_at_load(root, value, fragment):
    msg = refused(root, MINIMAL + f"plane = {value}\n")
    assert "plane" in msg and fragment in msg, msg


# ---------------------------------------------------------------------------- survey specification
def test_spec_key_on_project_and_facade(root):
    p = load_project(write(root, MINIMAL.replace('scale = "1:50"\n', 'scale = "1:50"\nspec = "eckstein-III"\n')))
    assert p.settings.solve.spec.name == "eckstein-III" and p.facades[0].spec is None
    assert p.solve_settings(p.facades[0]).tolerance_m() == 0.025
    own = MINIMAL.replace('id = "south"\n', 'id = "south"\nspec = "din18710-OGL3"\n')
    q = load_project(write(root, own))
    assert q.settings.solve.spec.is_default and q.facades[0].spec.name == "din18710-OGL3"
    assert q.solve_settings(q.facades[0]).spec.name == "din18710-OGL3"
    base = load_project(write(root, MINIMAL))
    key = facade_inputs(base, base.facades[0])["solve"]
    assert facade_inputs(q, q.facades[0])["solve"] != key  # another spec redoes the facade
    r = base.with_spec("custom:12mm:rmse")
    assert r.solve_settings(r.facades[0]).tolerance_m() == pytest.approx(0.012)


@pytest.mark.parametrize(
    "text, where, fragments",
    [
        ('spec = "nope"\n', "project", ("[project] key 'spec'", "unknown specification")),
        ('spec = "eckstein-IV"\n', "project", ("[project] key 'spec'", "not at 1:50")),
        ("spec = 3\n", "project", ("[project] key 'spec'", "non-empty string")),
        ('tolerance = "12mm"\nspec = "eckstein-III"\n', "project", ("key 'spec'", "--tolerance 12mm")),
        ('spec = "eckstein-IV"\n', "facade", ("[[facade]] #1 (id 'south') key 'spec'", "not at 1:50")),
    ],
)
def test_bad_spec_key_is_refused_at_load(root, text, where, fragments):
    if where == "project":
        body = MINIMAL.replace('scale = "1:50"\n', 'scale = "1:50"\n' + text)
    else:
        body = MINIMAL.replace('id = "south"\n', 'id = "south"\n' + text)
    msg = refused(root, body)
    for f in fragments:
        assert f in msg, msg


def test_batch_spec_option_contradicting_the_scale_is_one_line(root):
    path = write(root, MINIMAL)
    r = invoke(cli, "batch", str(path), "--spec", "eckstein-IV", "-o", str(root / "out"))
    assert_one_line_error(r, "eckstein-IV", "not at 1:50")
    assert not (root / "out").exists()


def test_block_false_keeps_the_montage(root):
    text = MINIMAL.replace('id = "south"', 'id = "south"\nblock = false', 1) + (
        '\n[[facade.photo]]\nimage = "photos/east.jpg"\npoints = "points/east.csv"\n'
    )
    (south,) = load_project(write(root, text)).facades
    assert south.is_mosaic and south.block is False
