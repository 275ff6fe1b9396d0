"""rectify.formats.photo against hostile photos (issue 16, F8-F11): a cut JPEG/PNG/TIFF, a PNG bomb
that declares 30000 x 30000 pixels, floating-point TIFFs, a corrupt EXIF block."""

from __future__ import annotations

import struct
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from refusal import assert_clean, assert_refused, run_cli

from rectify.errors import ImageError
from rectify.formats.photo import read_header, read_photo

SAMPLES = Path(__file__).resolve().parent.parent / "samples"
PHOTO = SAMPLES / "facade.jpg"


def image_args(photo, out):
    return [
        "image",
        photo,
        "--points",
        SAMPLES / "facade_points.csv",
        "--camera",
        SAMPLES / "camera.json",
        "--scale",
        "1:50",
        "--gsd",
        "0.02",
        "-o",
        out,
    ]


@pytest.mark.parametrize("cut", [1000, 5000, 300_000])
def test_f8_truncated_jpeg_refused(tmp_path, cut):
    photo = tmp_path / f"cut{cut}.jpg"
    photo.write_bytes(PHOTO.read_bytes()[:cut])
    with pytest.raises(ImageError, match="image data is incomplete"):
        read_photo(photo)
    out = tmp_path / "out"
    assert_refused(image_args(photo, out), photo, "incomplete", "cut short")
    assert not out.exists()


@pytest.mark.parametrize(
    "ext, writer, fragment",
    [
        ("png", "cv2", "no IEND chunk"),
        ("tif", "pillow", "image data up to byte"),  # Pillow writes the directory before the strips
        ("tif", "cv2", "cut short"),  # OpenCV writes it after them: the header is gone
    ],
)
def test_f8_truncated_png_and_tiff_refused(tmp_path, ext, writer, fragment):
    from PIL import Image

    img = cv2.imread(str(PHOTO))[:400, :600]
    full = tmp_path / f"full.{ext}"
    if writer == "cv2":
        cv2.imwrite(str(full), img, [cv2.IMWRITE_TIFF_COMPRESSION, 1] if ext == "tif" else [])
    else:
        Image.fromarray(img[:, :, ::-1]).save(full)
    cut = tmp_path / f"cut.{ext}"
    data = full.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageError, match=fragment) as err:
        read_photo(cut)
    assert cut.name in str(err.value)
    assert read_photo(full).image.shape == img.shape


def test_complete_photo_still_reads():
    ph = read_photo(PHOTO)
    assert (ph.width, ph.height) == (2400, 1600) and ph.notes == ()


def _bomb_png(path: Path, side: int = 30000) -> None:
    """A PNG of zeros declaring side x side grey pixels: about 875 KB on disk."""

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    comp, row = zlib.compressobj(9), b"\x00" * (side + 1)
    idat = b"".join(comp.compress(row) for _ in range(side)) + comp.flush()
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", side, side, 8, 0, 0, 0, 0))
        + chunk(b"IDAT", idat)
        + chunk(b"IEND", b"")
    )


def test_f9_bomb_refused_from_the_header_without_decoding(tmp_path):
    bomb = tmp_path / "bomb.png"
    _bomb_png(bomb)
    assert bomb.stat().st_size < 1_000_000
    # peak memory of a fresh process that only reads the photo: decoding would take 900 MB.
    # VmHWM, not ru_maxrss: Linux carries the parent's peak into ru_maxrss across exec, so after
    # a heavy test on the same xdist worker ru_maxrss says 1.4 GB for a process that used 70 MB.
    code = (
        "import resource, sys\nfrom rectify.formats.photo import read_photo\nfrom rectify.errors import ImageError\n"
        "try:\n    read_photo(sys.argv[1])\nexcept ImageError as e:\n    print(e)\n"
        "try:\n    print(next(int(ln.split()[1]) for ln in open('/proc/self/status') if ln.startswith('VmHWM:')))\n"
        "except OSError:\n"
        "    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // (1024 if sys.platform == 'darwin' else 1))\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(bomb)], capture_output=True, text=True, timeout=120)
    message, peak_kb = out.stdout.strip().splitlines()
    assert "30000x30000 = 900 megapixels, above the limit" in message
    assert int(peak_kb) < 300_000, peak_kb
    assert out.stderr == ""
    with pytest.raises(ImageError, match="megapixels"):
        read_header(bomb)


def test_f10_float_tiff_said_plainly(tmp_path):
    img = cv2.imread(str(PHOTO))[:200, :300].astype(np.float32) / 255
    one, three = tmp_path / "grey_float.tif", tmp_path / "rgb_float.tif"
    cv2.imwrite(str(one), img[:, :, 0])
    cv2.imwrite(str(three), img)
    for photo in (one, three):
        with pytest.raises(ImageError, match="floating-point photos are not supported"):
            read_photo(photo)
    assert_refused(image_args(one, tmp_path / "o"), one, "floating-point photos are not supported")


def test_f11_corrupt_exif_gives_a_note_not_a_warning(tmp_path):
    data = PHOTO.read_bytes()
    exif = b"Exif\x00\x00MM\x00\x2a\x00\x00\x00\x08\x00\x05\x01\x12\x00\x03\xff\xff\xff\xff" + b"\xff" * 40
    photo = tmp_path / "bad_exif.jpg"
    photo.write_bytes(data[:2] + b"\xff\xe1" + (len(exif) + 2).to_bytes(2, "big") + exif + data[2:])
    ph = read_photo(photo)
    assert ph.exif_orientation == 1
    assert any("Skipping tag 274" in n for n in ph.notes)
    result, caught = run_cli(*image_args(photo, tmp_path / "out"))
    assert_clean(result, caught, codes=(0,))


def test_corrupt_jpeg_data_refused_and_libjpeg_kept_off_stderr(tmp_path, capfd):
    """Bytes flipped inside the scan: libjpeg decodes grey blocks and prints "Corrupt JPEG
    data" on fd 2; the photo is refused naming the file and nothing reaches stderr."""
    img = cv2.resize(cv2.imread(str(PHOTO)), (600, 400), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    data = bytearray(buf.tobytes())
    sos = data.find(b"\xff\xda")
    for k in range(sos + 400, sos + 4000, 97):
        data[k] ^= 0x5A
    photo = tmp_path / "corrupt.jpg"
    photo.write_bytes(bytes(data))
    capfd.readouterr()
    with pytest.raises(ImageError, match=r"corrupt.jpg: the image data is corrupt \(Corrupt JPEG data"):
        read_photo(photo)
    assert capfd.readouterr().err == ""
