"""Security: no file outside the project is read or written unless the user
says so, uploaded projects are confined, error messages quote no more than a short escaped
excerpt of a file that was not what it was meant to be, and the batch neither runs code
from the current folder nor deletes through a symbolic link (those two: test_interrupt.py
and below)."""

from __future__ import annotations

import io
import os
import zipfile

import pytest
from helpers import invoke

from rectify.app import project_zip as pz
from rectify.batch.project import load_project
from rectify.cli import cli
from rectify.errors import InputFileError, RectifyError, SettingsError

DATA = os.path.join(os.path.dirname(__file__), "data")
SECRET = "TOPSECRET-" + "q" * 200  # what a system file the project must not reach holds

PROJECT = """\
[project]
scale = "1:50"
{extra}

[[camera]]
id = "c"
{camera}

[[facade]]
id = "south"

[[facade.photo]]
image = {image}
points = {points}
camera = "c"
"""


def project_text(extra="", camera='file = "cam.yml"', image='"photo.jpg"', points='"points.csv"') -> str:
    return PROJECT.format(extra=extra, camera=camera, image=image, points=points)


@pytest.fixture
def tree(tmp_path):
    """tmp/proj/{project files} and tmp/secret.csv outside the project folder."""
    root = tmp_path / "proj"
    root.mkdir()
    for name in ("cam.yml", "photo.jpg", "points.csv"):
        (root / name).write_bytes(b"x")
    (tmp_path / "secret.csv").write_text(SECRET + "\n")
    return root


def write(root, text):
    (root / "project.toml").write_text(text)
    return root / "project.toml"


# ---------------------------------------------------------------------------- S4 (library)
@pytest.mark.parametrize(
    "key, value, why",
    [
        ("points", "'../secret.csv'", "climbs out"),
        ("points", "'{abs}'", "absolute path"),
        ("image", "'~/photo.jpg'", "'~'"),
        ("file", "'../secret.csv'", "climbs out"),
        ("output", "'../../x'", "climbs out"),
    ],
)
def test_paths_outside_the_project_refused(tree, key, value, why):
    value = value.format(abs=(tree.parent / "secret.csv").as_posix())
    kw = {
        "points": {"points": value},
        "image": {"image": value},
        "file": {"camera": f"file = {value}"},
        "output": {"extra": f"output = {value}"},
    }[key]
    with pytest.raises(InputFileError) as e:
        load_project(write(tree, project_text(**kw)))
    msg = str(e.value)
    assert f"key {key!r}" in msg and why in msg and "allow_outside = true" in msg and "--allow-outside" in msg
    assert "\n" not in msg and "TOPSECRET" not in msg
    assert not (tree.parent.parent / "x").exists()


def test_symlink_out_of_the_project_refused(tree):
    (tree / "link.csv").symlink_to(tree.parent / "secret.csv")
    with pytest.raises(InputFileError, match="symbolic link"):
        load_project(write(tree, project_text(points="'link.csv'")))
    (tree / "sub").symlink_to(tree.parent, target_is_directory=True)
    with pytest.raises(InputFileError, match="symbolic link"):
        load_project(write(tree, project_text(points="'sub/secret.csv'")))


def test_allowed_outside_by_the_user_or_the_project(tree):
    text = project_text(points="'../secret.csv'", extra="output = '../out'")
    p = load_project(write(tree, text), allow_outside=True)
    assert p.facades[0].photos[0].points == str(tree.parent / "secret.csv")
    assert p.settings.output == str(tree.parent / "out")
    p = load_project(write(tree, text.replace("output = '../out'", "output = '../out'\nallow_outside = true")))
    assert p.settings.output == str(tree.parent / "out")
    with pytest.raises(SettingsError, match="allow_outside"):
        load_project(write(tree, project_text(extra="allow_outside = 1")))


def test_paths_inside_still_fine(tree):
    (tree / "sub").mkdir()
    (tree / "sub" / "p.csv").write_bytes(b"x")
    p = load_project(write(tree, project_text(points="'sub/../sub/p.csv'", extra="output = 'out/x'")))
    assert p.facades[0].photos[0].points == str(tree / "sub" / "p.csv")
    assert p.settings.output == str(tree / "out" / "x")


# ---------------------------------------------------------------------------- S4 (CLI)
def test_cli_batch_refuses_outside_in_one_line(tree, tmp_path):
    r = invoke(cli, "batch", write(tree, project_text(points="'../secret.csv'")), "--jobs", "1")
    assert r.exit_code == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "'points'" in lines[0] and "--allow-outside" in lines[0]
    assert "TOPSECRET" not in r.stderr and not (tree / "rectified").exists()


def test_error_quotes_a_short_escaped_excerpt_only(tree):
    """--allow-outside lets the batch read the file; what it prints of it stays short."""
    (tree.parent / "secret.csv").write_text(SECRET + "\x1b[31m,b\n")
    (tree / "photo.jpg").write_bytes(open(os.path.join(DATA, "building.jpg"), "rb").read())
    r = invoke(
        cli,
        "batch",
        write(tree, project_text(points="'../secret.csv'", camera='preset = "pentax-kx"')),
        "--jobs",
        "1",
        "--allow-outside",
        "-o",
        tree / "out",
    )
    assert r.exit_code == 2 and "Traceback" not in r.stderr
    assert "TOPSECRET-q" in r.stderr  # a short excerpt names what was found...
    assert "q" * 20 not in r.stderr and "\x1b" not in r.stderr  # ...never more, never raw


# ---------------------------------------------------------------------------- S1 (the app)
def _zip(members: dict) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


@pytest.mark.parametrize(
    "camera, points",
    [
        ('file = "/etc/hostname"', '"points.csv"'),
        ('file = "../x"', '"points.csv"'),
        ('preset = "pentax-kx"', '"../x"'),
        ('preset = "pentax-kx"', '"/etc/hostname"'),
    ],
)
def test_uploaded_project_confined(tmp_path, camera, points):
    (tmp_path / "x").write_text(SECRET)
    dest = tmp_path / "unpacked"
    data = _zip(
        {
            "project.toml": project_text(camera=camera, points=points),
            "photo.jpg": open(os.path.join(DATA, "building.jpg"), "rb").read(),
            "points.csv": "x",
        }
    )
    with pytest.raises(InputFileError, match="uploaded project may only name its own files"):
        pz.load_project_zip(data, dest)
    # ...and a project that allows itself more is refused too
    data = _zip(
        {
            "project.toml": project_text(extra="allow_outside = true", camera=camera, points=points),
            "photo.jpg": b"x",
            "points.csv": b"x",
        }
    )
    with pytest.raises(RectifyError, match="uploaded project"):
        pz.load_project_zip(data, tmp_path / "again")


def test_uploaded_project_symlink_escape(tmp_path):
    """An unpacked folder reached through a symbolic link (made by someone else on the
    server) cannot be used to read beside it."""
    dest = tmp_path / "unpacked"
    dest.mkdir()
    (dest / "cams").symlink_to(tmp_path, target_is_directory=True)
    (tmp_path / "x").write_text(SECRET)
    data = _zip({"project.toml": project_text(camera='file = "cams/x"'), "photo.jpg": b"x", "points.csv": b"x"})
    with pytest.raises(InputFileError, match="symbolic link"):
        pz.load_project_zip(data, dest)


# ---------------------------------------------------------------------------- S3 (the batch)
@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    """A one-facade project (synthetic photo, a few seconds at 1:50)."""
    from helpers import every_other, write_facade_photo

    root = tmp_path_factory.mktemp("s3")
    write_facade_photo(root, "f", yaw_deg=20, seed=1, roles=every_other(), points_seed=2)
    (root / "project.toml").write_text(
        '[project]\nscale = "1:50"\nformats = ["tif", "jpg"]\n'
        '[[camera]]\nid = "c"\nfile = "camera.json"\n'
        '[[facade]]\nid = "south"\n[[facade.photo]]\nimage = "f.png"\n'
        'points = "f.csv"\ncamera = "c"\n'
    )
    return load_project(root / "project.toml")


def _plant_state(folder, files):
    import json

    (folder / ".rectify-state.json").write_text(json.dumps({"key": "planted", "files": files}))


def test_batch_never_deletes_through_a_symlinked_facade_folder(survey, tmp_path):
    from rectify.batch.runner import run_project

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "precious.txt").write_text("keep me")
    (elsewhere / "south.tif").write_text("not ours either")
    _plant_state(elsewhere, {"precious.txt": 7, "south.tif": 15})
    before = sorted(p.name for p in elsewhere.iterdir())
    out = tmp_path / "out"
    out.mkdir()
    (out / "south").symlink_to(elsewhere, target_is_directory=True)
    run = run_project(survey, out, jobs=1)
    assert run.results[0].status == "failed" and "symbolic link" in run.results[0].error
    assert sorted(p.name for p in elsewhere.iterdir()) == before  # nothing written or deleted there
    assert (elsewhere / "precious.txt").read_text() == "keep me"
    assert (elsewhere / "south.tif").read_text() == "not ours either"


def test_batch_deletes_only_its_own_files(survey, tmp_path):
    """A planted state file in the real facade folder lists other files, names climbing
    out and a link to a file outside: the batch deletes none of them."""
    from rectify.batch.runner import run_project

    out = tmp_path / "out"
    (out / "south").mkdir(parents=True)
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me")
    (out / "south" / "precious.txt").write_text("keep me")
    (out / "south" / "south_link.txt").symlink_to(outside)
    (out / "south" / "south.old.txt").write_text("x")  # named like an output of ours: may go
    _plant_state(
        out / "south",
        {"precious.txt": 7, "../outside.txt": 7, "south_link.txt": 7, str(outside): 7, "south.old.txt": 1},
    )
    run = run_project(survey, out, jobs=1)
    assert run.results[0].status == "ok", run.results[0].error
    assert (out / "south" / "precious.txt").read_text() == "keep me"
    assert outside.read_text() == "keep me" and (out / "south" / "south_link.txt").is_symlink()
    assert not (out / "south" / "south.old.txt").exists()
    assert (out / "south" / "south.tif").is_file()


def test_batch_refuses_a_symlinked_model_folder(tmp_path):
    from rectify.errors import OutputError
    from rectify.writers.staging import real_subfolder

    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "model").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    with pytest.raises(OutputError, match="symbolic link"):
        real_subfolder(str(tmp_path / "out"), "model")
    assert real_subfolder(str(tmp_path / "out"), "new") == str(tmp_path / "out" / "new")


def test_lock_is_exclusive_and_names_the_holder(tmp_path):
    from rectify.writers.staging import OutputBusyError, OutputLock

    with OutputLock(str(tmp_path)):
        with pytest.raises(OutputBusyError) as e:
            with OutputLock(str(tmp_path)):
                pass
        assert str(e.value) == (
            f"another rectify batch is writing to {tmp_path} (pid {os.getpid()}); wait for it or pass --wait"
        )
    with OutputLock(str(tmp_path)):  # released
        pass


@pytest.mark.parametrize(
    "text, reader",
    [
        ("id,x_px,y_px,X,Y\np1,{s},2,3,4\n", "points"),
        ("id,x_px,y_px,X,Y,role\np1,1,2,3,4,{s}\n", "points"),
        ("mapX,mapY,sourceX,sourceY,enable\n1,2,3,-4,{s}\n", "qgis"),
        ("id,x1_px,y1_px,x2_px,y2_px,direction\nl1,{s},2,3,4,h\n", "lines"),
    ],
)
def test_reader_messages_quote_a_short_excerpt(tmp_path, text, reader):
    from rectify.formats import read_points
    from rectify.formats.lines_csv import read_lines

    path = tmp_path / ("p.points" if reader == "qgis" else "p.csv")
    path.write_text(text.format(s=SECRET + "\x1b[2J"))
    with pytest.raises(RectifyError) as e:
        read_lines(path) if reader == "lines" else read_points(path)
    msg = str(e.value)
    assert "TOPSECRET" in msg and "q" * 40 not in msg and "\x1b" not in msg and "\n" not in msg
