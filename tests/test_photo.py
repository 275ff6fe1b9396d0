"""rectify.formats.photo: raw-frame decoding, EXIF orientation of points, decompression bombs."""

from __future__ import annotations

import hashlib
import struct
import zlib

import cv2
import numpy as np
import pytest
from PIL import Image

from rectify.errors import ImageError, InputFileError, RectifyError
from rectify.formats.photo import (
    apply_orientation,
    check_image_size,
    display_size,
    display_to_raw,
    raw_to_display,
    read_photo,
)

W, H = 50, 30


def _raw_image(seed=0):
    rng = np.random.default_rng(seed)
    return (rng.random((H, W, 3)) * 255).astype(np.uint8)


def _write_jpeg_with_orientation(path, bgr, orientation):
    exif = Image.Exif()
    exif[0x0112] = orientation
    Image.fromarray(bgr[:, :, ::-1]).save(path, exif=exif.tobytes(), quality=95)


@pytest.mark.parametrize("orientation", range(1, 9))
def test_raw_frame_and_points_against_opencv(tmp_path, orientation):
    path = tmp_path / f"o{orientation}.jpg"
    _write_jpeg_with_orientation(path, _raw_image(), orientation)
    photo = read_photo(path)
    raw = cv2.imread(str(path), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    shown = cv2.imread(str(path))  # OpenCV applies the EXIF orientation by default
    assert photo.exif_orientation == orientation
    assert (photo.width, photo.height) == (W, H)
    assert np.array_equal(photo.image, raw), "read_photo must return the raw sensor frame"
    assert shown.shape[1::-1] == display_size(orientation, W, H) == photo.display_size
    assert np.array_equal(apply_orientation(raw, orientation), shown)

    rng = np.random.default_rng(orientation)
    uv = np.column_stack([rng.integers(0, W, 40), rng.integers(0, H, 40)]).astype(float)
    disp = raw_to_display(uv, orientation, W, H)
    d = disp.round().astype(int)
    # The pixel a person sees at the display coordinates is the raw pixel.
    assert np.array_equal(shown[d[:, 1], d[:, 0]], raw[uv[:, 1].astype(int), uv[:, 0].astype(int)])
    back = display_to_raw(disp, orientation, W, H)
    np.testing.assert_allclose(back, uv, atol=1e-12)


@pytest.mark.parametrize("orientation", range(1, 9))
def test_orientation_round_trip_subpixel(orientation):
    rng = np.random.default_rng(10 + orientation)
    uv = rng.uniform(-0.5, [W - 0.5, H - 0.5], size=(100, 2))
    disp = raw_to_display(uv, orientation, W, H)
    dw, dh = display_size(orientation, W, H)
    # Pixel-centre convention: the photo's outer edge maps onto the display's outer edge.
    assert disp[:, 0].min() >= -0.5 and disp[:, 0].max() <= dw - 0.5
    assert disp[:, 1].min() >= -0.5 and disp[:, 1].max() <= dh - 0.5
    np.testing.assert_allclose(display_to_raw(disp, orientation, W, H), uv, atol=1e-12)
    p = rng.uniform(-0.5, [dw - 0.5, dh - 0.5], size=(100, 2))  # points a person marks on the display
    np.testing.assert_allclose(raw_to_display(display_to_raw(p, orientation, W, H), orientation, W, H), p, atol=1e-12)


def test_bad_orientation_refused():
    with pytest.raises(ImageError, match="1..8"):
        raw_to_display([[0, 0]], 9, W, H)


def test_no_exif_is_orientation_1_and_file_untouched(tmp_path):
    path = tmp_path / "plain.png"
    cv2.imwrite(str(path), _raw_image())
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    photo = read_photo(path)
    assert photo.exif_orientation == 1 and photo.dtype == np.uint8 and photo.image.shape == (H, W, 3)
    assert photo.path == str(path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == digest


def test_16_bit_grey_and_alpha(tmp_path):
    grey16 = np.arange(H * W, dtype=np.uint16).reshape(H, W) * 40
    cv2.imwrite(str(tmp_path / "g16.png"), grey16)
    photo = read_photo(tmp_path / "g16.png")
    assert photo.dtype == np.uint16 and photo.image.shape == (H, W) and photo.bands == 1
    assert np.array_equal(photo.image, grey16)

    bgra = np.dstack([_raw_image(), np.full((H, W), 7, np.uint8)])
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    photo = read_photo(tmp_path / "a.png")
    assert photo.image.shape == (H, W, 3) and np.array_equal(photo.image, bgra[:, :, :3])
    assert photo.alpha is not None and np.all(photo.alpha == 7)


def test_missing_and_undecodable(tmp_path):
    with pytest.raises(InputFileError, match="nope.jpg"):
        read_photo(tmp_path / "nope.jpg")
    junk = tmp_path / "junk.jpg"
    junk.write_bytes(b"this is not an image at all" * 10)
    with pytest.raises(ImageError, match="junk.jpg"):
        read_photo(junk)
    with pytest.raises(InputFileError):
        read_photo(tmp_path)  # a folder
    # both are RectifyErrors (one-line CLI message)
    assert issubclass(ImageError, RectifyError) and issubclass(InputFileError, RectifyError)


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def test_decompression_bomb_refused_before_decoding(tmp_path, monkeypatch):
    # A 100 000 x 100 000 PNG header with a few bytes of data: decoding it would need 30 GB.
    ihdr = struct.pack(">IIBBBBB", 100_000, 100_000, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 1000)
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(
        b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", idat) + _png_chunk(b"IEND", b"")
    )

    def no_decode(*a, **k):
        raise AssertionError("the bomb was decoded")

    monkeypatch.setattr(cv2, "imread", no_decode)
    monkeypatch.setattr(cv2, "imdecode", no_decode)
    with pytest.raises(ImageError) as err:
        read_photo(bomb)
    msg = str(err.value)
    assert "bomb.png" in msg and "100000x100000" in msg and "250 megapixels" in msg


def test_check_image_size_is_the_one_cap():
    """The cap readers of other libraries (rasterio) apply to the header they read."""
    check_image_size("x.tif", 20_000, 12_500)  # 250 MP: at the cap
    with pytest.raises(ImageError) as err:
        check_image_size("x.tif", 30_000, 30_000)
    assert str(err.value).startswith("photo x.tif is 30000x30000 = 900 megapixels, above the limit of 250")
    with pytest.raises(ImageError, match="empty image"):
        check_image_size("x.tif", 0, 10)


def test_size_limit_is_a_parameter(tmp_path):
    path = tmp_path / "big.png"
    cv2.imwrite(str(path), np.zeros((300, 400), np.uint8))
    with pytest.raises(ImageError, match="400x300"):
        read_photo(path, max_pixels=100_000)
    assert read_photo(path, max_pixels=120_000).image.shape == (300, 400)
    # Pillow's global cap is restored after reading.
    assert Image.MAX_IMAGE_PIXELS is not None
