"""PNG / JPEG views of a rectified facade, with world files for CAD programs.

The world file beside a view (its convention: :mod:`rectify.formats.world_file`) holds the
centre of the top-left pixel, so that ``read_world_file(p) == grid.transform``.

Images are encoded with ``cv2.imencode`` and written atomically. PNG uses OpenCV's
default flags, measured as the fastest (about 2 s for 40 MP RGB; an alpha channel
adds ~1 s, so a fully valid image is written without one); JPEG uses quality 95
(~0.25 s for 40 MP).
"""

from __future__ import annotations

import base64
import os

import cv2
import numpy as np

from rectify.atomic import atomic_path, write_text_atomic
from rectify.errors import OutputError
from rectify.formats.world_file import world_file_text, write_world_file

#: Longest side (pixels) of the previews embedded in the HTML report.
MAX_SIDE = 1600
#: JPEG quality of the view (OpenCV scale 0-100).
JPEG_QUALITY = 95


def _to_bgr_or_grey(data: np.ndarray) -> np.ndarray:
    if data.ndim == 2:
        return data
    if data.ndim == 3 and data.shape[2] in (1, 3):
        return data[:, :, 0] if data.shape[2] == 1 else data
    raise ValueError(f"view data must be (h, w) or (h, w, 3) BGR, got shape {data.shape}")


def encode_view(data: np.ndarray, valid: np.ndarray | None, fmt: str = "png") -> np.ndarray:
    """Encode the view image; returns the encoded bytes (a 1-D uint8 array).

    PNG: 8 or 16 bit as given; an alpha channel from ``valid`` (0 outside) unless
    everything is valid. JPEG: nodata pixels filled with white; 16-bit data converted
    to 8 bit by ``round(v / 257)`` (65535 -> 255) -- the GeoTIFF keeps the full depth.
    """
    fmt = fmt.lower().lstrip(".")
    fmt = {"jpeg": "jpg"}.get(fmt, fmt)
    if fmt not in ("png", "jpg"):
        raise ValueError(f"view format must be 'png' or 'jpg', got {fmt!r}")
    data = _to_bgr_or_grey(np.asarray(data))
    if data.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"view data must be uint8 or uint16, got {data.dtype}")
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != data.shape[:2]:
            raise ValueError(f"valid mask has shape {valid.shape}, data {data.shape[:2]}")
        if valid.all():
            valid = None
    if fmt == "png":
        if valid is not None:
            opaque = np.iinfo(data.dtype).max
            alpha = np.multiply(valid, opaque, dtype=data.dtype)
            code = cv2.COLOR_GRAY2BGRA if data.ndim == 2 else cv2.COLOR_BGR2BGRA
            img = cv2.cvtColor(data, code)
            img[:, :, 3] = alpha
            img[~valid, :3] = 0  # no stray colour under transparent pixels (compresses better)
        else:
            img = data
        ok, buf = cv2.imencode(".png", img)
    else:
        if data.dtype == np.uint16:
            # round(v / 257) exactly maps 0..65535 onto 0..255 (65535 = 255 * 257)
            data = ((data.astype(np.uint32) + 128) // 257).astype(np.uint8)
        if valid is not None:
            # A masked OpenCV op on a copy: ~10x faster than building a white image (measured
            # 0.06 s vs 0.76 s on 40 MP) and one temporary instead of three.
            data = data.copy()
            # OpenCV takes a scalar for src2; its stubs type src2 as an array only
            cv2.bitwise_or(  # type: ignore[call-overload]
                data, (255, 255, 255, 0), dst=data, mask=np.logical_not(valid).view(np.uint8)
            )
        ok, buf = cv2.imencode(".jpg", data, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise OutputError(f"OpenCV could not encode a {data.shape} {data.dtype} image as {fmt}")
    return buf


def write_view(
    path: str | os.PathLike,
    data: np.ndarray,
    valid: np.ndarray | None,
    grid,
    fmt: str | None = None,
    *,
    tfw: bool = False,
) -> list[str]:
    """Write a PNG or JPEG view of the rectified raster and its world file.

    Parameters
    ----------
    path : the image file; its world file goes beside it (``.pgw`` / ``.jgw``).
    data : (h, w) or (h, w, 3) uint8 or uint16, BGR (OpenCV order), h, w = grid.height, grid.width.
    valid : (h, w) bool or None -- False where the output sees no photo.
    grid : OutputGrid -- uses ``grid.transform`` (pixel corners -> facade metres).
    fmt : "png" | "jpg" | None (from the extension; PNG if it is neither).
    tfw : also write a ``.tfw`` beside ``path`` (some CAD programs look only for it).

    PNG keeps the bit depth (16-bit input -> 16-bit PNG) and gets an alpha channel
    (transparent outside ``valid``) unless all pixels are valid. JPEG has no
    transparency: **nodata is filled with white**, and 16-bit input is converted to 8
    bit (``round(v / 257)``).

    Returns the written paths: [image, world file(, tfw)].
    """
    path = os.fspath(path)
    if fmt is None:
        ext = os.path.splitext(path)[1].lower()
        fmt = "jpg" if ext in (".jpg", ".jpeg") else "png"
    data = np.asarray(data)
    if data.shape[:2] != (int(grid.height), int(grid.width)):
        raise ValueError(f"data has shape {data.shape[:2]}, the grid is {(grid.height, grid.width)}")
    buf = encode_view(data, valid, fmt)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(buf.data)  # the array's own memoryview: no copy of the encoded bytes
    files = [path, write_world_file(path, grid.transform)]
    if tfw:
        stem = os.path.splitext(path)[0]
        files.append(write_text_atomic(stem + ".tfw", world_file_text(grid.transform)))
    return files


# ---------------------------------------------------------------- previews (HTML report, app)
def downsample(img: np.ndarray, max_side: int = MAX_SIDE, mask: bool = False) -> np.ndarray:
    """Reduce an image so its longest side is at most ``max_side`` (aspect kept).

    Point sampling to twice the target size first -- a strided view, done by
    ``cv2.resize(INTER_NEAREST)`` because OpenCV does it in parallel (15 ms on 40 MP
    against 110 ms for copying a numpy ``[::2, ::2]`` view) -- then ``INTER_AREA``, which
    averages 2 x 2 samples and so still anti-aliases. ``mask=True``: nearest only.
    """
    h, w = img.shape[:2]
    f = max(h, w) / float(max_side)
    if f <= 1.0:
        return img
    size = (max(1, round(w / f)), max(1, round(h / f)))
    if mask:
        return cv2.resize(img, size, interpolation=cv2.INTER_NEAREST)
    if f > 2.0:
        img = cv2.resize(img, (2 * size[0], 2 * size[1]), interpolation=cv2.INTER_NEAREST)
    return cv2.resize(img, size, interpolation=cv2.INTER_AREA)


def to_uint8(img: np.ndarray) -> np.ndarray:
    """8-bit copy for display: uint16 keeps its high byte, floats are clipped to 0..255."""
    if img.dtype == np.uint8:
        return img
    if img.dtype == np.uint16:
        return (img >> 8).astype(np.uint8)
    return np.clip(np.nan_to_num(img.astype(np.float32)), 0, 255).astype(np.uint8)


def data_uri(img: np.ndarray, fmt: str = "jpg", quality: int = 85) -> str:
    """``data:image/...;base64,...`` of an 8-bit image encoded as "jpg" or "png"."""
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if fmt == "jpg" else []
    ok, buf = cv2.imencode("." + fmt, img, params)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 1/3/4-channel image
        raise ValueError(f"cannot encode a {img.shape} image as {fmt}")
    mime = "jpeg" if fmt == "jpg" else "png"
    return f"data:image/{mime};base64," + base64.b64encode(buf.tobytes()).decode("ascii")
