"""Loading a photo in its raw sensor frame, and the EXIF orientation of points.

A calibration belongs to the raw sensor frame, so the photo is decoded *without*
applying its EXIF orientation (plain ``cv2.imread`` would rotate it). A person marks
points on the photo as displayed, i.e. rotated. This module is the one place that converts
between the two frames: :func:`display_to_raw` / :func:`raw_to_display` for (N, 2) pixel
arrays, and on top of them :func:`pixels_to_raw` ((id, u, v) tuples), :func:`points_to_raw`
(a point set), :func:`lines_to_raw` (marked lines) and :func:`display_matrix` (the (2, 2)
signed permutation that takes raw pixel directions to displayed ones).

Pixel convention in both frames: u right, v down, the centre of the top-left pixel is
(0, 0) (OpenCV).

Decoding: ``cv2.imread(path, cv2.IMREAD_UNCHANGED)``. We choose UNCHANGED over
``IMREAD_COLOR | IMREAD_IGNORE_ORIENTATION | IMREAD_ANYDEPTH`` because it keeps a grey
photo single-band (a third of the memory, and the rectified raster stays grey), keeps
16 bit, never applies the EXIF orientation (OpenCV applies it only for flags other
than UNCHANGED), and exposes an alpha band instead of silently compositing it. A
4-band photo is split into BGR and :attr:`Photo.alpha`; a 2-band (grey + alpha) one
likewise. A TIFF whose band layout OpenCV decodes wrongly or not at all (5 bands and more,
2 or 4 bands of 16 bit ...) is read through GDAL instead: bands 1-3 as RGB, an alpha band
only as its ExtraSamples tag says (:mod:`rectify.formats.photo_tiff`).

Untrusted input (the app may run on a shared server): the header is read first with
Pillow, which is lazy, and an image with more than ``max_pixels`` pixels is refused
before any pixel is decoded.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import re
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rectify.errors import ImageError, InputFileError, PointsError, RectifyError
from rectify.formats.photo_tiff import TiffLayout, read_tiff_bands, tiff_layout

#: Largest photo (pixels) decoded by default: 250 MP is beyond any current camera
#: (a 150 MP medium-format sensor fits) yet far below a decompression bomb.
DEFAULT_MAX_PIXELS = 250e6

#: EXIF tag 0x0112.
EXIF_ORIENTATION_TAG = 0x0112

# 32-bit float is not: the PNG/JPEG view, the DXF underlay and the 3D textures have no
# display range for it (the GeoTIFF writer and the resampler could keep it)
_SUPPORTED_DTYPES = (np.uint8, np.uint16)
_PIL_LOCK = threading.Lock()
_STDERR_LOCK = threading.Lock()
#: What libjpeg says of data that decodes to garbage (grey or shifted blocks) rather than failing.
_CORRUPT_DATA = re.compile(r"Corrupt JPEG data|Premature end of JPEG|Invalid SOS|Bogus|Huffman", re.IGNORECASE)
#: What libjpeg says when the file ends before the image does (it then fills the rest grey).
_PREMATURE_END = re.compile(r"Premature end of JPEG file", re.IGNORECASE)


@dataclass(frozen=True, eq=False)
class Photo:
    """A decoded photo in the raw sensor frame.

    image : (h, w) grey or (h, w, 3) BGR ndarray, uint8 or uint16, the raw sensor frame
        (EXIF orientation NOT applied)
    path : str — the file it was read from
    width, height : int — raw frame size, pixels
    exif_orientation : int — EXIF orientation 1..8 (1 when absent or invalid)
    dtype : numpy dtype of ``image``
    alpha : (h, w) ndarray or None — the alpha band of a photo that has one
    notes : what was noticed while reading (a broken EXIF block), for the report
    """

    image: np.ndarray
    path: str
    width: int
    height: int
    exif_orientation: int = 1
    dtype: np.dtype = np.dtype(np.uint8)
    alpha: np.ndarray | None = None
    notes: tuple[str, ...] = ()
    scale: int = 1

    @property
    def bands(self) -> int:
        return 1 if self.image.ndim == 2 else int(self.image.shape[2])

    @property
    def display_size(self) -> tuple[int, int]:
        """(width, height) of the photo as a viewer shows it (EXIF orientation applied)."""
        return display_size(self.exif_orientation, self.width, self.height)


def read_photo(path, max_pixels: float = DEFAULT_MAX_PIXELS, scale: int = 1) -> Photo:
    """Decode ``path`` in its raw sensor frame.

    scale 2, 4 or 8: an 8-bit colour JPEG is decoded at 1/scale by libjpeg's DCT scaling
    (``cv2.IMREAD_REDUCED_COLOR_<scale>``, far less work than the full decode): ``image``
    is then ceil(w / scale) x ceil(h / scale), reduced pixel k covering raw pixels
    k scale .. (k + 1) scale - 1, while ``width``, ``height`` stay the raw size and
    ``Photo.scale`` says the factor (see :class:`rectify.resample.resampler.Resampler`). Any other
    photo (PNG, TIFF, grey JPEG) is decoded in full, ``Photo.scale`` 1.

    Raises InputFileError for a missing or unreadable file, ImageError for a file that
    is not an image, is larger than ``max_pixels`` (decompression bomb, checked on the
    header before decoding), stops early (a cut JPEG, PNG or TIFF), or has a pixel type
    other than 8/16-bit integer (floating point is refused). The file is never modified.
    """
    path = os.fspath(path)
    p = Path(path)
    if not p.exists():
        raise InputFileError(f"photo {path}: no such file")
    if not p.is_file():
        raise InputFileError(f"photo {path}: not a file")
    layout = _gdal_tiff(path, max_pixels)
    if layout is not None:
        return _read_tiff_through_gdal(path, layout)
    width, height, orientation, notes = _read_header(path, max_pixels, complete=True)
    scale = scale if scale in _REDUCED and is_colour_jpeg(path) else 1
    image, messages = _decode(path, _REDUCED.get(scale, cv2.IMREAD_UNCHANGED))
    if any(_PREMATURE_END.search(m) for m in messages) or (image is None and _jpeg_cut(path)):
        raise ImageError(
            f"photo {path}: the image data is incomplete (libjpeg: premature end of the JPEG "
            "file); the file was cut short (an interrupted copy or download?): copy the photo again"
        )
    corrupt = [m for m in messages if _CORRUPT_DATA.search(m)]
    if image is None or corrupt:
        said = f" ({ascii((corrupt or messages)[0][:80])[1:-1]})" if messages else ""
        raise ImageError(
            f"photo {path}: OpenCV cannot decode it{said}; use a JPEG, PNG or TIFF photo"
            if image is None
            else f"photo {path}: the image data is corrupt{said}; copy the photo again or re-save it"
        )
    notes += tuple(f"decoding: {m}" for m in messages)
    if image.dtype not in _SUPPORTED_DTYPES:
        raise ImageError(
            f"photo {path}: pixel type {image.dtype} is not supported; "
            "use 8 or 16 bit per channel (floating-point photos are not supported: "
            "convert them to 16 bit)"
        )
    alpha = None
    if image.ndim == 3 and image.shape[2] == 4:
        image, alpha = np.ascontiguousarray(image[:, :, :3]), np.ascontiguousarray(image[:, :, 3])
    elif image.ndim == 3 and image.shape[2] == 2:
        image, alpha = np.ascontiguousarray(image[:, :, 0]), np.ascontiguousarray(image[:, :, 1])
    elif image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    elif image.ndim == 3 and image.shape[2] != 3:
        raise ImageError(f"photo {path}: {image.shape[2]} bands; expected grey, BGR or BGRA")
    h, w = image.shape[:2]
    if (w, h) != (-(-width // scale), -(-height // scale)):
        # The header and the decoder disagree: a malformed or multi-image file.
        raise ImageError(
            f"photo {path}: header says {width}x{height} pixels but it decodes to "
            f"{w}x{h}{f' at 1/{scale}' if scale > 1 else ''}; re-save the photo as a plain JPEG/PNG/TIFF"
        )
    return Photo(
        image=image,
        path=path,
        width=width,
        height=height,
        exif_orientation=orientation,
        dtype=image.dtype,
        alpha=alpha,
        notes=notes,
        scale=scale,
    )


def _gdal_tiff(path: str, max_pixels: float) -> TiffLayout | None:
    """The layout of a TIFF whose bands OpenCV decodes wrongly (rectify.formats.photo_tiff),
    its size checked against ``max_pixels``; None for any other photo. ImageError for a
    floating-point or signed TIFF."""
    layout = tiff_layout(path)
    if layout is not None and layout.refusal:
        raise ImageError(f"photo {path}: {layout.refusal}")
    if layout is None or layout.opencv_decodes_it:
        return None
    check_image_size(path, layout.width, layout.height, max_pixels)
    return layout


def _read_tiff_through_gdal(path: str, layout: TiffLayout) -> Photo:
    """A TIFF of :func:`_gdal_tiff` (checked as any photo: :func:`read_tiff_bands`)."""
    with _native_stderr() as messages:
        image, alpha, notes = read_tiff_bands(path, layout)
    return Photo(
        image=image,
        path=path,
        width=layout.width,
        height=layout.height,
        exif_orientation=layout.orientation,
        dtype=image.dtype,
        alpha=alpha,
        notes=notes + tuple(f"decoding: {m}" for m in messages),
    )


#: Reduced JPEG decodes (raw frame: the EXIF orientation is not applied), by factor.
_REDUCED = {
    k: flag | cv2.IMREAD_IGNORE_ORIENTATION
    for k, flag in ((2, cv2.IMREAD_REDUCED_COLOR_2), (4, cv2.IMREAD_REDUCED_COLOR_4), (8, cv2.IMREAD_REDUCED_COLOR_8))
}


def is_colour_jpeg(path: str) -> bool:
    """True for a baseline/progressive JPEG of 3 components, 8 bit (from its SOF marker)."""
    try:
        with open(path, "rb") as fh:
            data = fh.read(1 << 16)
    except OSError:
        return False
    if data[:2] != b"\xff\xd8":
        return False
    i = 2
    while i + 9 < len(data) and data[i] == 0xFF:
        marker, length = data[i + 1], int.from_bytes(data[i + 2 : i + 4], "big")
        if marker in (0xC0, 0xC1, 0xC2):
            return data[i + 4] == 8 and data[i + 9] == 3
        i += 2 + length
    return False


def _decode(path: str, flags: int = cv2.IMREAD_UNCHANGED) -> tuple[np.ndarray | None, list[str]]:
    """(image or None, lines the C decoders printed): libjpeg, libpng and libtiff write
    warnings such as "Corrupt JPEG data" straight to file descriptor 2, so they are caught
    there and returned instead of reaching the user's terminal as stray lines."""
    with _native_stderr() as messages:
        image = cv2.imread(path, flags)
        if image is None:
            # cv2.imread cannot open some paths (non-ASCII on some platforms): decode the bytes.
            try:
                data = np.fromfile(path, dtype=np.uint8)
            except OSError as exc:
                raise InputFileError(f"photo {path}: cannot read it ({exc.strerror or exc})") from None
            image = cv2.imdecode(data, flags) if data.size else None
    return image, messages


@contextlib.contextmanager
def _native_stderr() -> Iterator[list[str]]:
    """Collect what native code writes on fd 2 inside the block (a list, filled on exit).

    One block at a time (a lock): fd 2 belongs to the whole process, so a line another
    thread writes meanwhile lands in the list too."""
    messages: list[str] = []
    with _STDERR_LOCK, tempfile.TemporaryFile() as sink:
        try:
            saved = os.dup(2)
        except OSError:  # no fd 2 at all (a detached service): nothing to catch
            yield messages
            return
        sys.stderr.flush()
        os.dup2(sink.fileno(), 2)
        try:
            yield messages
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read(64_000).decode("utf-8", "replace")
            messages.extend(line.strip() for line in text.splitlines() if line.strip())


def _read_header(path: str, max_pixels: float, complete: bool = False) -> tuple[int, int, int, tuple[str, ...]]:
    """(width, height, exif_orientation, notes) from the header, with the size cap.

    The declared size is checked before anything decodes: Pillow's ``getexif()`` loads
    a PNG's pixels, so the orientation is read only after the cap, and for a PNG from
    the chunks already read. ``complete``: also refuse a file whose image data stops
    early (:func:`_check_complete`). Warnings Pillow raises on a broken EXIF block
    become ``notes``, never lines on stderr.
    """
    from PIL import Image, UnidentifiedImageError  # Pillow loads only when a header is read (start-up time)

    pil_log = logging.getLogger("PIL")
    with _PIL_LOCK:
        saved, saved_level = Image.MAX_IMAGE_PIXELS, pil_log.level
        # Pillow's own bomb check (raises above 2 x MAX_IMAGE_PIXELS) would fire on
        # legitimate large photos and with its own message: we check ourselves below.
        Image.MAX_IMAGE_PIXELS = None
        # Its TIFF plugin logs what it cannot decode (on stderr, without logging set up);
        # the exception that follows says it in one line.
        pil_log.setLevel(logging.CRITICAL)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                with Image.open(path) as im:  # lazy: reads the header, not the pixels
                    width, height = im.size
                    check_image_size(path, width, height, max_pixels)
                    orientation = _exif_orientation(im)
                    if complete:
                        _check_complete(path, im)
        except RectifyError:
            raise
        except UnidentifiedImageError:
            raise ImageError(f"photo {path}: {_unidentified(path)}") from None
        except OSError as exc:
            raise InputFileError(f"photo {path}: cannot read it ({exc})") from None
        except Exception as exc:  # malformed headers raise all kinds of things in Pillow
            raise ImageError(f"photo {path}: the image header is corrupt ({type(exc).__name__}: {exc})") from None
        finally:
            Image.MAX_IMAGE_PIXELS = saved
            pil_log.setLevel(saved_level)
    notes = tuple(
        dict.fromkeys(
            f"reading the header: {w.message}"
            for w in caught
            if not issubclass(w.category, Image.DecompressionBombWarning)
        )
    )
    if orientation not in range(1, 9):
        orientation = 1
    return int(width), int(height), orientation, notes


def check_image_size(path: str, width: int, height: int, max_pixels: float = DEFAULT_MAX_PIXELS) -> None:
    """ImageError for an image whose header declares no pixels or more than ``max_pixels``
    (a decompression bomb): the one cap every image reader applies before it decodes
    (:func:`read_photo`, :func:`read_header`, and the readers of rasters, which read their
    header with another library)."""
    if width <= 0 or height <= 0:
        raise ImageError(f"photo {path}: the header gives an empty image ({width}x{height})")
    if float(width) * float(height) > max_pixels:
        raise ImageError(
            f"photo {path} is {width}x{height} = {width * height / 1e6:.0f} megapixels, above the limit of "
            f"{max_pixels / 1e6:.0f} megapixels (a safeguard against decompression bombs); "
            "reduce the photo or raise the limit"
        )


def _exif_orientation(im) -> int:
    """EXIF orientation of an opened Pillow image without decoding its pixels (1 if none)."""
    from PIL import Image  # Pillow loads only when a header is read (start-up time)

    try:
        if im.format == "PNG":  # PngImageFile.getexif() decodes the image to find a late eXIf chunk
            raw = im.info.get("exif")
            if not raw:
                return 1
            exif = Image.Exif()
            exif.load(raw)
        else:
            exif = im.getexif()
        return int(exif.get(EXIF_ORIENTATION_TAG, 1))
    except Exception:  # a broken EXIF block must not stop the photo
        return 1


def _check_complete(path: str, im) -> None:
    """ImageError when the image data of a JPEG, PNG or TIFF stops before its end.

    JPEG: nothing here, no second decode (a strict 1/8 decode cost 0.3-0.4 s on a 40 MP
    photo): libjpeg fills the missing rows with grey and prints "Premature end of JPEG
    file", which :func:`read_photo` catches on fd 2 during its one decode (and
    :func:`_jpeg_cut` when the decoder gives up altogether). PNG: the chunks up to IEND.
    TIFF: every strip or tile inside the file.
    """
    size = os.path.getsize(path)
    if im.format == "PNG":
        reason = _png_incomplete(path, size)
    elif im.format == "TIFF":
        reason = _tiff_incomplete(im, size)
    else:
        return
    if reason:
        raise ImageError(
            f"photo {path}: the image data is incomplete ({reason}); the file was cut short "
            "(an interrupted copy or download?): copy the photo again"
        )


def _jpeg_cut(path: str) -> bool:
    """True for a JPEG (FFD8 first) that does not end with the end-of-image marker FFD9
    once trailing padding (00/FF bytes) is stripped. Only asked when the decoder failed: a
    camera's trailer after the EOI (a motion photo's video) makes it True for a whole file."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(2)
            fh.seek(max(0, os.path.getsize(path) - 4096))
            tail = fh.read().rstrip(b"\x00").rstrip(b"\xff")
    except OSError:
        return False
    return head == b"\xff\xd8" and not tail.endswith(b"\xff\xd9")


def _png_incomplete(path: str, size: int) -> str:
    """'' if the chunk chain reaches IEND within the file, else why not."""
    with open(path, "rb") as fh:
        pos = 8
        while pos + 8 <= size:
            fh.seek(pos)
            head = fh.read(8)
            length, kind = int.from_bytes(head[:4], "big"), head[4:]
            if kind == b"IEND":
                return ""
            pos += 12 + length
        return f"{size} bytes, no IEND chunk"


def _tiff_incomplete(im, size: int) -> str:
    """'' if every strip or tile of the first image lies inside the file, else why not."""
    tags = im.tag_v2
    offsets = tags.get(273) or tags.get(324) or ()
    counts = tags.get(279) or tags.get(325) or ()
    offsets = (offsets,) if isinstance(offsets, int) else offsets
    counts = (counts,) if isinstance(counts, int) else counts
    ends = [int(o) + int(c) for o, c in zip(offsets, counts)]
    if ends and max(ends) > size:
        return f"image data up to byte {max(ends)} in a file of {size} bytes"
    return ""


def _unidentified(path: str) -> str:
    """Why Pillow could not identify the file: a floating-point TIFF gets its own answer."""
    with open(path, "rb") as fh:
        head = fh.read(4)
    if head in (b"II*\x00", b"MM\x00*"):
        return (
            "a TIFF that cannot be read: cut short, corrupt, or of a kind Pillow does not know such as "
            "32-bit floating-point RGB (floating-point photos are not supported: convert them to 8 or 16 "
            "bit per channel)"
        )
    return "not an image file that can be read (unknown format or corrupt); use a JPEG, PNG or TIFF photo"


# ---- EXIF orientation of point coordinates ------------------------------------------------


def display_size(orientation: int, raw_width: int, raw_height: int) -> tuple[int, int]:
    """(width, height) of the displayed photo: swapped for orientations 5..8."""
    _check_orientation(orientation)
    return (raw_height, raw_width) if orientation >= 5 else (raw_width, raw_height)


def _check_orientation(orientation) -> None:
    if orientation not in range(1, 9):
        raise ImageError(f"EXIF orientation {orientation!r}: must be 1..8")


def raw_to_display(uv, orientation: int, raw_width: int, raw_height: int) -> np.ndarray:
    """Raw sensor pixels (N, 2) -> pixels of the photo as displayed (EXIF applied).

    With W, H the raw size and pixel centres at integers (the last column is W - 1),
    the EXIF orientations map raw (u, v) to display (u', v') as (TIFF/EXIF 2.3):

    ====  ===========================  =====================
    tag   how the viewer shows raw     (u', v')
    ====  ===========================  =====================
    1     as is                        (u, v)
    2     mirrored left-right          (W-1-u, v)
    3     rotated 180                  (W-1-u, H-1-v)
    4     mirrored top-bottom          (u, H-1-v)
    5     transposed                   (v, u)
    6     rotated 90 clockwise         (H-1-v, u)
    7     transversed                  (H-1-v, W-1-u)
    8     rotated 90 anticlockwise     (v, W-1-u)
    ====  ===========================  =====================
    """
    _check_orientation(orientation)
    pts = _points(uv)
    if orientation == 1:  # needs no size: the app calls this before a photo is loaded
        return pts.copy()
    u, v = pts[:, 0], pts[:, 1]
    W1, H1 = raw_width - 1.0, raw_height - 1.0
    table = {
        1: (u, v),
        2: (W1 - u, v),
        3: (W1 - u, H1 - v),
        4: (u, H1 - v),
        5: (v, u),
        6: (H1 - v, u),
        7: (H1 - v, W1 - u),
        8: (v, W1 - u),
    }
    return np.column_stack(table[orientation])


def display_to_raw(uv, orientation: int, raw_width: int, raw_height: int) -> np.ndarray:
    """Pixels of the displayed photo (N, 2) -> raw sensor pixels: the inverse of
    :func:`raw_to_display` (orientations 6 and 8 are each other's inverse, the others
    their own)."""
    _check_orientation(orientation)
    pts = _points(uv)
    if orientation == 1:
        return pts.copy()
    a, b = pts[:, 0], pts[:, 1]  # display (u', v')
    W1, H1 = raw_width - 1.0, raw_height - 1.0
    table = {
        1: (a, b),
        2: (W1 - a, b),
        3: (W1 - a, H1 - b),
        4: (a, H1 - b),
        5: (b, a),
        6: (b, H1 - a),
        7: (W1 - b, H1 - a),
        8: (W1 - b, a),
    }
    return np.column_stack(table[orientation])


def display_matrix(orientation: int) -> np.ndarray:
    """(2, 2) signed permutation taking raw pixel directions (du, dv) to displayed ones
    (the linear part of :func:`raw_to_display`; it does not depend on the photo's size)."""
    p = raw_to_display(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), orientation, 1, 1)
    return np.column_stack([p[1] - p[0], p[2] - p[0]])


def pixels_to_raw(pixels, orientation: int, raw_width: int, raw_height: int) -> list[tuple[str, float, float]]:
    """[(id, u, v)] pixels of the displayed photo -> the same ids in raw sensor pixels."""
    pixels = list(pixels)
    if not pixels:
        return []
    uv = display_to_raw(np.array([[u, v] for _, u, v in pixels], dtype=np.float64), orientation, raw_width, raw_height)
    return [(pid, float(a), float(b)) for (pid, _, _), (a, b) in zip(pixels, uv)]


def points_to_raw(points, orientation: int, raw_width: int, raw_height: int):
    """A :class:`rectify.points.PointSet` marked on the displayed photo -> the same set
    with raw sensor pixels (u, v); everything else is kept."""
    raw = pixels_to_raw([(p.id, p.u, p.v) for p in points], orientation, raw_width, raw_height)
    moved = tuple(dataclasses.replace(p, u=u, v=v) for p, (_, u, v) in zip(points, raw))
    return dataclasses.replace(points, points=moved)


def lines_to_raw(lines, orientation: int, raw_width: int, raw_height: int) -> list:
    """Lines (:class:`rectify.geometric.FacadeLine`: ends u1, v1, u2, v2) marked on the
    displayed photo -> the same lines in raw sensor pixels."""
    if orientation == 1 or not lines:
        return list(lines)
    ends = display_to_raw(
        np.array([[ln.u1, ln.v1, ln.u2, ln.v2] for ln in lines]).reshape(-1, 2), orientation, raw_width, raw_height
    ).reshape(-1, 4)
    return [dataclasses.replace(ln, u1=e[0], v1=e[1], u2=e[2], v2=e[3]) for ln, e in zip(lines, ends)]


def apply_orientation(image: np.ndarray, orientation: int) -> np.ndarray:
    """The raw image as a viewer displays it (for previews and the HTML report)."""
    _check_orientation(orientation)
    ops = {
        1: lambda a: a,
        2: lambda a: cv2.flip(a, 1),
        3: lambda a: cv2.rotate(a, cv2.ROTATE_180),
        4: lambda a: cv2.flip(a, 0),
        5: lambda a: cv2.transpose(a),
        6: lambda a: cv2.rotate(a, cv2.ROTATE_90_CLOCKWISE),
        7: lambda a: cv2.rotate(cv2.transpose(a), cv2.ROTATE_180),
        8: lambda a: cv2.rotate(a, cv2.ROTATE_90_COUNTERCLOCKWISE),
    }
    return ops[orientation](image)


def _points(uv) -> np.ndarray:
    arr = np.asarray(uv, dtype=np.float64)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise PointsError(f"expected (N, 2) pixel coordinates (u, v), got shape {arr.shape}")
    return arr


def read_header(path, max_pixels: float = DEFAULT_MAX_PIXELS) -> tuple[int, int, int]:
    """(width, height, exif_orientation) of a photo from its header, without decoding it.

    Same checks and errors as :func:`read_photo` for a missing file or an oversized image.
    """
    return read_header_notes(path, max_pixels)[:3]


def read_header_notes(path, max_pixels: float = DEFAULT_MAX_PIXELS) -> tuple[int, int, int, tuple[str, ...]]:
    """(width, height, exif_orientation, notes) as :func:`read_header`, with what reading the
    header noticed (a broken EXIF block) as ``notes`` for the report, as ``Photo.notes``."""
    path = os.fspath(path)
    if not Path(path).is_file():
        raise InputFileError(f"photo {path}: no such file")
    layout = _gdal_tiff(path, max_pixels)
    if layout is not None:  # a layout Pillow may not know: the size from its tags
        return layout.width, layout.height, layout.orientation, ()
    return _read_header(path, max_pixels)
