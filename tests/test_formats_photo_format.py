"""A photo's pixel format without keeping its pixels (rectify.formats.photo_format): a colour
JPEG from its frame header alone, any other photo from one decode."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rectify.errors import ImageError
from rectify.formats import photo as photo_io
from rectify.formats.photo_format import pixel_format


def test_a_colour_jpeg_is_read_from_its_header(tmp_path, monkeypatch):
    path = str(tmp_path / "c.jpg")
    cv2.imwrite(path, np.full((40, 60, 3), 120, np.uint8))

    def refuse(*a, **k):
        raise AssertionError("decoded")

    monkeypatch.setattr(photo_io, "read_photo", refuse)
    assert pixel_format(path) == (np.dtype(np.uint8), 3)


@pytest.mark.parametrize(
    "name, image, expected",
    [
        ("g.jpg", np.full((40, 60), 90, np.uint8), (np.uint8, 1)),
        ("g16.png", np.full((40, 60), 900, np.uint16), (np.uint16, 1)),
        ("c16.png", np.full((40, 60, 3), 900, np.uint16), (np.uint16, 3)),
        ("ca.png", np.full((40, 60, 4), 200, np.uint8), (np.uint8, 3)),  # the alpha is not a colour
    ],
)
def test_other_photos_as_read_photo_decodes_them(tmp_path, name, image, expected):
    path = str(tmp_path / name)
    cv2.imwrite(path, image)
    decoded = photo_io.read_photo(path).image
    assert pixel_format(path) == (np.dtype(expected[0]), expected[1])
    assert decoded.dtype == expected[0] and (1 if decoded.ndim == 2 else 3) == expected[1]


def test_a_file_that_is_no_photo_is_the_readers_refusal(tmp_path):
    path = tmp_path / "x.png"
    path.write_bytes(b"not a png")
    with pytest.raises(ImageError):
        pixel_format(path)
