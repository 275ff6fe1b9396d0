"""Tests for rectify.formats.text: the one capped, line-numbered reader of text inputs."""

from __future__ import annotations

import os

import pytest

from rectify.errors import InputFileError, PointsError, RectifyError
from rectify.formats.text import (
    MAX_TEXT_BYTES,
    decode_text,
    numbered_lines,
    read_capped_bytes,
    read_numbered_lines,
    read_text,
)


def test_cap_is_checked_before_reading_and_names_the_file(tmp_path):
    p = tmp_path / "big.csv"
    with open(p, "wb") as fh:  # a sparse file: large on stat, nothing to read
        fh.truncate(MAX_TEXT_BYTES + 1)
    with pytest.raises(InputFileError, match=r"big\.csv: 20 MB is too large for a points file \(limit 20 MB\)"):
        read_text(p, "points")
    with pytest.raises(PointsError, match="too large"):
        read_text(p, "points", content_error=PointsError)
    small = tmp_path / "small.txt"
    small.write_bytes(b"x" * 101)
    with pytest.raises(InputFileError, match=r"small\.txt: 101 bytes is too large .*limit 100 bytes"):
        read_capped_bytes(small, "camera calibration", max_bytes=100)
    assert read_capped_bytes(small, "camera calibration", max_bytes=101) == b"x" * 101


def test_cap_holds_for_a_stream_without_a_size(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    pid = os.fork()
    if pid == 0:  # the writer: more than the cap, then exit
        with open(fifo, "wb") as fh:
            try:
                fh.write(b"y" * 1000)
            except BrokenPipeError:
                pass
        os._exit(0)
    try:
        with pytest.raises(InputFileError, match=r"pipe: more than 100 bytes"):
            read_capped_bytes(fifo, "points", max_bytes=100)
    finally:
        os.waitpid(pid, 0)


def test_bom_is_removed_and_utf8_kept(tmp_path):
    p = tmp_path / "bom.csv"
    p.write_bytes("\ufeffid,x\r\nFenster-ä,1\n".encode("utf-8"))
    assert read_text(p, "points") == "id,x\r\nFenster-ä,1\n"


def test_binary_and_undecodable_files_are_refused(tmp_path):
    png = tmp_path / "photo.csv"
    png.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    with pytest.raises(InputFileError, match=r"photo\.csv: is a binary file, not a text points file; give a CSV"):
        read_text(png, "points", hint="give a CSV")
    with pytest.raises(PointsError, match="binary"):
        read_text(png, "points", content_error=PointsError)
    latin = tmp_path / "latin.csv"
    latin.write_bytes("id\nFenster-ä\n".encode("latin-1"))
    with pytest.raises(InputFileError, match=r"latin\.csv: is not UTF-8 text \(byte 11\).*save it as UTF-8"):
        read_text(latin, "points")
    assert read_text(latin, "points", latin1_fallback=True) == "id\nFenster-ä\n"
    with pytest.raises(InputFileError, match="binary"):  # the fallback never reads binary as text
        read_text(png, "points", latin1_fallback=True)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(InputFileError, match=r"nope\.csv: lines file not found \(no such file\); check the path"):
        read_text(tmp_path / "nope.csv", "lines")
    with pytest.raises(InputFileError, match="not found.*; for a preset write preset:NAME"):
        read_text(tmp_path / "nope.yml", "calibration", hint="for a preset write preset:NAME")
    with pytest.raises(InputFileError, match="is a folder, not a lines file; give the file itself"):
        read_text(tmp_path, "lines")
    err = pytest.raises(InputFileError, read_text, tmp_path, "lines", content_error=PointsError).value
    assert isinstance(err, RectifyError) and isinstance(err, OSError)  # a folder is not bad content


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files without read permission")
def test_unreadable_file(tmp_path):
    p = tmp_path / "secret.csv"
    p.write_text("id\n")
    p.chmod(0)
    with pytest.raises(InputFileError, match=r"secret\.csv: no permission to read the points file"):
        read_text(p, "points")


def test_line_numbers_count_every_line_break_and_skip_blanks_and_comments(tmp_path):
    text = "# comment\r\nid,x\r\n\r\n  \nA,1\rB,2\n  # indented comment\nC,3"
    assert numbered_lines(text) == [(2, "id,x"), (5, "A,1"), (6, "B,2"), (8, "C,3")]
    assert numbered_lines(text, comment=None)[0] == (1, "# comment")
    p = tmp_path / "l.csv"
    p.write_bytes(("\ufeff" + text).encode("utf-8"))
    name, whole, lines = read_numbered_lines(p, "lines")
    assert name == str(p) and whole == text and lines == numbered_lines(text)


def test_decode_text_names_the_file():
    with pytest.raises(InputFileError, match=r"^mem\.json: is not UTF-8 text"):
        decode_text(b"\xff\xfe{", "mem.json", "GeoJSON elements")
    assert decode_text(b"\xef\xbb\xbf{}", "mem.json", "GeoJSON elements") == "{}"
