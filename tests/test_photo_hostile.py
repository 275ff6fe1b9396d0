"""rectify.formats.photo against hostile photos (F8-F11): a cut JPEG/PNG/TIFF, a PNG bomb
that declares 30000 x 30000 pixels, floating-point TIFFs, a corrupt EXIF block."""

from __future__ import annotations

import struct
import subprocess
import sys
import warnings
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


def _rasterio_tiff(path, bands_first, **kw):
    import rasterio
    from rasterio.errors import NotGeoreferencedWarning

    count, h, w = bands_first.shape
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        _write_gtiff(rasterio, path, bands_first, count, h, w, kw)


def _write_gtiff(rasterio, path, bands_first, count, h, w, kw):
    with rasterio.open(path, "w", driver="GTiff", width=w, height=h, count=count, dtype=bands_first.dtype, **kw) as ds:
        ds.write(bands_first)


@pytest.mark.parametrize("count", [2, 3, 4, 5, 7])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("interleave", ["pixel", "band"])
def test_multiband_tiffs_read_as_their_first_three_bands(tmp_path, count, dtype, interleave):
    """TIFFs written by GDAL of 2 to 7 bands, 8 or 16 bit, pixel- or band-interleaved: bands
    1-3 are the colours (band 1 the grey of a 2-band one), exactly, in the stored depth;
    an alpha only where the ExtraSamples tag says so; the bands left out are named in a note."""
    rng = np.random.default_rng(count)
    bands = rng.integers(0, 60000 if dtype == np.uint16 else 250, (count, 30, 50)).astype(dtype)
    path = tmp_path / "multi.tif"
    _rasterio_tiff(path, bands, interleave=interleave)
    photo = read_photo(path)
    assert photo.image.dtype == dtype and (photo.width, photo.height) == (50, 30)
    if count == 2:
        assert np.array_equal(photo.image, bands[0])
    else:
        assert np.array_equal(photo.image, np.moveaxis(bands[2::-1], 0, -1))  # BGR, as OpenCV gives
    if photo.alpha is not None:
        assert np.array_equal(photo.alpha, bands[3])
    else:
        assert count <= 3 or any("not used" in n for n in photo.notes), photo.notes


def test_rgba_tiffs_keep_their_alpha(tmp_path):
    """8-bit RGB with an unassociated alpha (GDAL's 4 bands; libtiff would premultiply it)
    and 16-bit BGRA written by OpenCV: colours exact, alpha kept."""
    rng = np.random.default_rng(1)
    rgba = rng.integers(0, 250, (4, 30, 50)).astype(np.uint8)
    _rasterio_tiff(tmp_path / "gdal.tif", rgba, photometric="RGB", alpha="unassociated")
    photo = read_photo(tmp_path / "gdal.tif")
    assert np.array_equal(photo.image, np.moveaxis(rgba[2::-1], 0, -1)) and np.array_equal(photo.alpha, rgba[3])
    bgra = rng.integers(0, 65000, (30, 50, 4)).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "cv.tif"), bgra)
    photo = read_photo(tmp_path / "cv.tif")
    assert np.array_equal(photo.image, bgra[:, :, :3]) and np.array_equal(photo.alpha, bgra[:, :, 3])


def test_five_band_tiff_rectified_as_its_rgb(tmp_path):
    """`rectify image` on a 5-band TIFF (a multispectral camera's) gives exactly the raster
    of the same photo as a 3-band TIFF."""
    import rasterio

    bgr = cv2.imread(str(PHOTO))
    rgb = np.moveaxis(bgr[:, :, ::-1], -1, 0)
    extra = np.zeros((2, *rgb.shape[1:]), np.uint8)
    _rasterio_tiff(tmp_path / "five.tif", np.concatenate([rgb, extra]))
    _rasterio_tiff(tmp_path / "three.tif", rgb, photometric="RGB")
    rasters = []
    for name in ("five", "three"):
        result, caught = run_cli(*image_args(tmp_path / f"{name}.tif", tmp_path / name))
        assert_clean(result, caught, codes=(0,))
        with rasterio.open(tmp_path / name / f"{name}.tif") as ds:
            rasters.append(ds.read())
    assert np.array_equal(*rasters)


def test_cut_multiband_tiff_refused(tmp_path):
    bands = np.random.default_rng(2).integers(0, 250, (5, 200, 300)).astype(np.uint8)
    _rasterio_tiff(tmp_path / "full.tif", bands)
    data = (tmp_path / "full.tif").read_bytes()
    (tmp_path / "cut.tif").write_bytes(data[: len(data) // 2])
    out = tmp_path / "out"
    assert_refused(image_args(tmp_path / "cut.tif", out), tmp_path / "cut.tif", "cut short")
    assert not out.exists()


def test_float_and_signed_tiffs_say_their_layout(tmp_path):
    three, signed = tmp_path / "rgb_float.tif", tmp_path / "signed.tif"
    cv2.imwrite(str(three), np.zeros((20, 30, 3), np.float32))
    cv2.imwrite(str(signed), np.zeros((20, 30, 3), np.int16))
    assert_refused(image_args(three, tmp_path / "o"), three, "3 bands of 32-bit floating-point samples")
    assert_refused(image_args(signed, tmp_path / "o"), signed, "16-bit signed-integer", "unsigned 8 or 16 bit")
    assert not (tmp_path / "o").exists()


def test_header_of_a_multiband_tiff(tmp_path):
    """The header alone (rectify solve --image, the batch's schedule) of a 5-band TIFF: its
    size and orientation; the size cap applies before anything is decoded."""
    _rasterio_tiff(tmp_path / "five.tif", np.zeros((5, 30, 50), np.uint16))
    assert read_header(tmp_path / "five.tif") == (50, 30, 1)
    with pytest.raises(ImageError, match="megapixels"):
        read_header(tmp_path / "five.tif", max_pixels=1000)
    with pytest.raises(ImageError, match="megapixels"):
        read_photo(tmp_path / "five.tif", max_pixels=1000)
