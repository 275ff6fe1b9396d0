"""TIFF photos whose band layout OpenCV decodes wrongly or not at all, read through GDAL.

OpenCV's TIFF decoder handles 1 band, 3 bands of 8 bit, 4 bands of 8-bit RGB(A) and
16-bit RGB(A) stored pixel by pixel. Other layouts it refuses (5 bands and more) or,
worse, decodes without a word into something else: 2 bands of 16 bit become 8 bit, 3 or 4
bands of 16-bit "minisblack" become one band, band-interleaved 16-bit RGB comes out
scrambled, 8-bit RGB with an unassociated alpha comes out premultiplied by it. Those photos are read here with rasterio (GDAL), band by band:

- 2 bands: grey, and the second band as alpha when the TIFF's ExtraSamples tag says it is
  one (else it is not used);
- 3 bands or more: bands 1-3 as red, green, blue; a band the ExtraSamples tag marks as
  alpha is the alpha; the other bands are not used (a note says so).

Only 8- and 16-bit unsigned integer samples are read here; every other layout (a
floating-point TIFF, 1-bit, a palette) stays with OpenCV and its messages. The first
image directory is parsed here from the file's bytes (:func:`tiff_layout`), so that a
layout Pillow cannot identify still gets its size checked before any pixel is decoded.
"""

from __future__ import annotations

import logging
import os
import struct
import warnings
from dataclasses import dataclass

import numpy as np

from rectify.errors import ImageError

_TYPE_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 6: 1, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8, 13: 4, 16: 8, 17: 8, 18: 8}
_TYPE_CODES = {1: "B", 3: "H", 4: "I", 6: "b", 8: "h", 9: "i", 13: "I", 16: "Q", 17: "q", 18: "Q"}
_WANTED = {256, 257, 258, 262, 273, 274, 277, 279, 284, 324, 325, 338, 339}
#: Photometric interpretation RGB (TIFF tag 262).
_RGB = 2


@dataclass(frozen=True)
class TiffLayout:
    """The first image of a TIFF as its tags describe it.

    width, height : pixels; bands : samples per pixel; bits : bits per sample (one per
    band); unsigned : every sample an unsigned integer; photometric : tag 262; planar :
    tag 284 (1 pixel by pixel, 2 band by band); sample_format : tag 339 of band 1 (1
    unsigned, 2 signed integer, 3 floating point); extra : the ExtraSamples tag (0
    unspecified, 1 associated alpha, 2 unassociated alpha); orientation : tag 274 (the
    EXIF orientation), 1 when absent; data_end : the byte just after the last strip or
    tile (0 when unknown).
    """

    width: int
    height: int
    bands: int
    bits: tuple[int, ...]
    unsigned: bool
    photometric: int
    planar: int
    sample_format: int
    extra: tuple[int, ...]
    orientation: int
    data_end: int

    @property
    def refusal(self) -> str:
        """Why rectify does not read this layout ('' when it may): floating-point or signed
        integer samples (other depths are left to OpenCV and its messages)."""
        if self.unsigned:
            return ""
        kind = "floating-point" if self.sample_format == 3 else "signed-integer"
        return (
            f"a TIFF of {self.bands} band{'s' if self.bands > 1 else ''} of {self.bits[0]}-bit {kind} samples; "
            "floating-point photos are not supported: convert them to 8 or 16 bit per channel"
            if self.sample_format == 3
            else f"a TIFF of {self.bands} band{'s' if self.bands > 1 else ''} of {self.bits[0]}-bit {kind} "
            "samples; rectify reads unsigned 8 or 16 bit per channel: convert the photo"
        )

    @property
    def opencv_decodes_it(self) -> bool:
        """Whether OpenCV's decode of this layout is right (see the module's text)."""
        bits = set(self.bits)
        if self.bands == 1 or not self.unsigned or not bits <= {8, 16} or len(bits) != 1:
            return True  # not a layout read here: OpenCV, and its messages, as for any photo
        if bits == {8} and self.bands == 3:
            return True
        if bits == {8} and self.bands == 4:
            # libtiff's RGBA reader premultiplies an unassociated alpha (ExtraSamples 2) into the colours
            return self.photometric == _RGB and self.planar == 1 and self.extra != (2,)
        return self.bands in (3, 4) and self.photometric == _RGB and self.planar == 1

    @property
    def alpha_band(self) -> int | None:
        """The 0-based band the ExtraSamples tag marks as alpha, None if none does."""
        colour = 1 if self.bands == 2 else 3  # the bands read as grey or as red, green, blue
        for k, kind in enumerate(self.extra):
            band = self.bands - len(self.extra) + k
            if kind in (1, 2) and band >= colour:
                return band
        return None


def tiff_layout(path: str) -> TiffLayout | None:
    """The :class:`TiffLayout` of the TIFF (or BigTIFF) ``path``; None for a file that is not
    a TIFF or whose first directory cannot be parsed (OpenCV and Pillow then say why)."""
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            tags = _first_ifd(fh, size)
    except (OSError, ValueError, struct.error):
        return None
    if tags is None or not all(tags.get(t) for t in (256, 257, 258, 262, 274, 277, 284, 339) if t in tags):
        return None  # a tag without a value: not a directory to trust
    if not {256, 257}.issubset(tags):
        return None
    bands = int(tags.get(277, (1,))[0])
    bits = tuple(int(b) for b in tags.get(258, (1,)))
    bits = bits * bands if len(bits) == 1 else bits
    if bands < 1 or len(bits) != bands:
        return None
    offsets, counts = tags.get(273) or tags.get(324) or (), tags.get(279) or tags.get(325) or ()
    ends = [int(o) + int(c) for o, c in zip(offsets, counts)]
    orientation = int(tags.get(274, (1,))[0])
    return TiffLayout(
        width=int(tags[256][0]),
        height=int(tags[257][0]),
        bands=bands,
        bits=bits,
        unsigned=all(int(f) == 1 for f in tags.get(339, (1,))),
        photometric=int(tags.get(262, (1,))[0]),
        planar=int(tags.get(284, (1,))[0]),
        sample_format=int(tags.get(339, (1,))[0]),
        extra=tuple(int(e) for e in tags.get(338, ())),
        orientation=orientation if orientation in range(1, 9) else 1,
        data_end=max(ends, default=0),
    )


def _first_ifd(fh, size: int) -> dict[int, tuple] | None:
    """{tag: values} of the wanted tags of the first image directory; None if not a TIFF."""
    head = fh.read(16)
    order = {b"II": "<", b"MM": ">"}.get(head[:2])
    if order is None:
        return None
    magic = struct.unpack(order + "H", head[2:4])[0]
    if magic == 42:
        ifd, count_fmt, entry, value_size = struct.unpack(order + "I", head[4:8])[0], "H", 12, 4
    elif magic == 43:
        ifd, count_fmt, entry, value_size = struct.unpack(order + "Q", head[8:16])[0], "Q", 20, 8
    else:
        return None
    fh.seek(ifd)
    n = struct.unpack(order + count_fmt, fh.read(struct.calcsize(count_fmt)))[0]
    if ifd + n * entry > size:
        raise ValueError("the directory lies beyond the end of the file")
    raw = fh.read(n * entry)
    tags: dict[int, tuple] = {}
    count_code = "I" if entry == 12 else "Q"
    for k in range(n):
        e = raw[k * entry : (k + 1) * entry]
        tag, kind = struct.unpack(order + "HH", e[:4])
        count = struct.unpack(order + count_code, e[4 : 4 + value_size])[0]
        if tag not in _WANTED or kind not in _TYPE_CODES:
            continue
        nbytes = count * _TYPE_SIZES[kind]
        data = e[4 + value_size :]
        if nbytes > value_size:
            offset = struct.unpack(order + count_code, data)[0]
            if offset + nbytes > size:
                raise ValueError("a tag's values lie beyond the end of the file")
            fh.seek(offset)
            data = fh.read(nbytes)
        dtype = np.dtype(order + _TYPE_CODES[kind])
        tags[tag] = tuple(int(v) for v in np.frombuffer(data[:nbytes], dtype=dtype))
    return tags


def read_tiff_bands(path: str, layout: TiffLayout) -> tuple[np.ndarray, np.ndarray | None, tuple[str, ...]]:
    """(image, alpha, notes) of a TIFF whose layout OpenCV does not decode (see the module).

    image : (h, w) grey or (h, w, 3) BGR, uint8 or uint16 as stored; alpha : (h, w) or None.
    Raises ImageError, naming the file, for image data beyond the file's end (cut short),
    data GDAL cannot decode, or a decoded size other than the tags'."""
    size = os.path.getsize(path)
    if layout.data_end > size:
        raise ImageError(
            f"photo {path}: the image data is incomplete (image data up to byte {layout.data_end} in a file of "
            f"{size} bytes); the file was cut short (an interrupted copy or download?): copy the photo again"
        )
    try:
        image, alpha, notes = _read_bands(path, layout)
    except (OSError, RuntimeError, ValueError) as err:  # rasterio's errors derive from these
        raise ImageError(
            f"photo {path}: a TIFF of {layout.bands} bands of {layout.bits[0]} bit that cannot be decoded "
            f"({ascii(str(err)[:120])[1:-1]}); re-save it as an 8- or 16-bit RGB TIFF"
        ) from None
    if image.shape[:2] != (layout.height, layout.width):
        raise ImageError(
            f"photo {path}: header says {layout.width}x{layout.height} pixels but it decodes to "
            f"{image.shape[1]}x{image.shape[0]}; re-save the photo as a plain JPEG/PNG/TIFF"
        )
    return image, alpha, notes


def _read_bands(path: str, layout: TiffLayout) -> tuple[np.ndarray, np.ndarray | None, tuple[str, ...]]:
    import rasterio  # GDAL: loaded only for these photos (start-up time)
    from rasterio.errors import NotGeoreferencedWarning

    alpha_band = layout.alpha_band
    colour = [1] if layout.bands == 2 else [3, 2, 1]  # 1-based; BGR order, as OpenCV gives
    indexes = colour + ([alpha_band + 1] if alpha_band is not None else [])
    unused = [b for b in range(1, layout.bands + 1) if b not in indexes]
    with _QuietRasterio() as said, warnings.catch_warnings():
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        with rasterio.open(path) as ds:
            data = ds.read(indexes)
    notes = tuple(f"decoding: {m}" for m in said)
    if unused:
        names = ", ".join(str(b) for b in unused)
        notes += (
            f"band{'s' if len(unused) > 1 else ''} {names} of {layout.bands} not used: the photo is read "
            + ("as grey from band 1" if layout.bands == 2 else "as red, green, blue from bands 1-3")
            + (" with the alpha of its ExtraSamples tag" if alpha_band is not None else ""),
        )
    image = data[0] if len(colour) == 1 else np.ascontiguousarray(np.moveaxis(data[:3], 0, -1))
    alpha = np.ascontiguousarray(data[-1]) if alpha_band is not None else None
    return image, alpha, notes


class _QuietRasterio:
    """Collect what GDAL logs through rasterio's logger (it would reach stderr through
    logging's last-resort handler) instead of letting it through; the messages as a list."""

    def __enter__(self) -> list[str]:
        self.logger = logging.getLogger("rasterio")
        self.said: list[str] = []
        self.handler = _ListHandler(self.said)
        self.propagate = self.logger.propagate
        self.logger.addHandler(self.handler)
        self.logger.propagate = False
        return self.said

    def __exit__(self, *exc) -> None:
        self.logger.removeHandler(self.handler)
        self.logger.propagate = self.propagate


class _ListHandler(logging.Handler):
    def __init__(self, out: list[str]) -> None:
        super().__init__(logging.WARNING)
        self.out = out

    def emit(self, record: logging.LogRecord) -> None:
        self.out.append(record.getMessage()[:200])
