"""rectify.atomic: outputs appear complete or not at all."""

from __future__ import annotations

import os

import pytest

from rectify.atomic import atomic_path, write_bytes_atomic, write_text_atomic
from rectify.errors import InputFileError, OutputError, RectifyError


def _listing(folder) -> list[str]:
    return sorted(os.listdir(folder))


def test_success_renames_into_place(tmp_path):
    target = tmp_path / "out.tif"
    with atomic_path(target) as tmp:
        assert os.path.dirname(tmp) == str(tmp_path)  # same folder: rename is atomic
        assert tmp.endswith(".tif") and os.path.basename(tmp).startswith(".")
        assert os.path.exists(tmp) and not target.exists()
        with open(tmp, "wb") as fh:
            fh.write(b"complete")
    assert target.read_bytes() == b"complete"
    assert _listing(tmp_path) == ["out.tif"]


def test_permissions_follow_umask(tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    path = write_text_atomic(tmp_path / "a.txt", "x")
    assert os.stat(path).st_mode & 0o777 == 0o666 & ~umask


def test_exception_leaves_existing_file_and_no_temp(tmp_path):
    target = tmp_path / "report.json"
    target.write_text("old")
    with pytest.raises(ZeroDivisionError):
        with atomic_path(target) as tmp:
            with open(tmp, "w") as fh:
                fh.write("half")
            1 / 0
    assert target.read_text() == "old"
    assert _listing(tmp_path) == ["report.json"]


def test_keyboard_interrupt_cleans_up(tmp_path):
    target = tmp_path / "big.png"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            open(tmp, "wb").write(b"partial")
            raise KeyboardInterrupt
    assert _listing(tmp_path) == []


def test_overwrites_existing(tmp_path):
    target = tmp_path / "a.bin"
    target.write_bytes(b"1")
    write_bytes_atomic(target, b"22")
    assert target.read_bytes() == b"22"


def test_missing_folder_is_a_clear_output_error(tmp_path):
    with pytest.raises(OutputError, match="does not exist"):
        with atomic_path(tmp_path / "nope" / "a.tif"):
            pass


def test_plain_oserror_inside_becomes_output_error(tmp_path):
    with pytest.raises(OutputError, match="a.tif"):
        with atomic_path(tmp_path / "a.tif"):
            raise OSError(28, "No space left on device")
    assert _listing(tmp_path) == []


def test_rectify_errors_pass_through_unchanged(tmp_path):
    with pytest.raises(InputFileError):
        with atomic_path(tmp_path / "a.tif"):
            raise InputFileError("photo unreadable")
    with pytest.raises(RectifyError):
        with atomic_path(tmp_path / "b.tif"):
            raise OutputError("x")


def test_gdal_sidecar_follows_the_file(tmp_path):
    target = tmp_path / "a.tif"
    with atomic_path(target) as tmp:
        open(tmp, "wb").write(b"tif")
        open(tmp + ".aux.xml", "w").write("<PAMDataset/>")
    assert _listing(tmp_path) == ["a.tif", "a.tif.aux.xml"]
    # a new version without a sidecar removes the stale one
    write_bytes_atomic(target, b"tif2")
    assert _listing(tmp_path) == ["a.tif"]
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            open(tmp + ".aux.xml", "w").write("x")
            raise RuntimeError
    assert _listing(tmp_path) == ["a.tif"]


def test_writer_that_deletes_its_temp_is_reported(tmp_path):
    with pytest.raises(OutputError, match="removed its temporary file"):
        with atomic_path(tmp_path / "a.txt") as tmp:
            os.remove(tmp)
    assert _listing(tmp_path) == []


def test_concurrent_temp_names_differ(tmp_path):
    with atomic_path(tmp_path / "a.txt") as t1, atomic_path(tmp_path / "a.txt") as t2:
        assert t1 != t2
        open(t1, "w").write("1")
        open(t2, "w").write("2")
    assert (tmp_path / "a.txt").read_text() == "1"  # t1's exit ran last
    assert _listing(tmp_path) == ["a.txt"]
