"""Blending the photos of a mosaic at their seams, once each photo is resampled onto the common grid.

Blend "feather" (default): winner-takes-all labels ``argmax score``, then per photo
``w_i = valid_i * ramp_i * (G * [label == i] + 1e-4)``, G a Gaussian of sigma SEAM_PX / 4
(the weights go 2 % -> 98 % over SEAM_PX = 32 output pixels), output = sum w_i data_i /
sum w_i. Beyond the seam band a pixel is its winning photo's own value, so it keeps that
photo's sharpness and geometry. Blend "multiband": Laplacian pyramids (5 bands) under the
hard label masks, each photo's nodata filled by push-pull first.

Measured on the scene of tests/test_mosaic.py (16 m x 6 m facade, two 900 x 600 photos,
mild and moderate distortion, 10 mm GSD) plus 13 targets placed on the seam; band =
+-16 px about the seam; gradient energy sum |grad|^2 relative to the true texture's:

    error (output px)   seam targets median/max   other targets median   band NCC   gradient
    feather             0.065 / 0.107             0.073                  0.9852     0.818
    multiband           0.089 / 0.246             0.073                  0.9845     0.820
    left photo alone    0.086 / 0.146             0.064                  0.9848     0.826
    right photo alone   0.100 / 0.134             0.078                  0.9838     0.810
    right photo 15 % darker with vignetting: feather 0.154 / 0.213, NCC 0.9686;
                                           multiband 0.247 / 0.379, NCC 0.9766

Away from seams both give the winning photo's targets; sharpness is alike (0.3 %). On the
seam, feathering averages two nearly equal images and locates targets better than either
photo alone, while multi-band cuts the fine bands through the target and splits its
saddle between two geometries (0.25 px, worse than either photo). Feathering is the
default because the product is metric; multi-band hides exposure differences better, for
pictures. Whole mosaic above: 0.32 s feather, 0.48 s multiband.
"""

from __future__ import annotations

import cv2
import numpy as np

from rectify.actions.image import decode_for_output, resample_photo
from rectify.mosaic.scoring import border_ramp
from rectify.settings import Blend

#: Width of the seam transition, output pixels (2 % -> 98 % of the weight).
SEAM_PX = 32
#: Bands of the multi-band blend: 2^5 = 32 px for the coarsest band, as the feather.
BANDS = 5
#: A photo keeps this weight beyond its label region, so every valid pixel has a source.
_EPS = 1e-4
#: Rows per block for the running sums (bounds the temporaries).
_BLOCK = 1024
BLENDS = tuple(Blend)


def _as_float(data: np.ndarray, channels: int) -> np.ndarray:
    f: np.ndarray = data.astype(np.float32)
    if f.ndim == 2 and channels == 3:
        f = cv2.cvtColor(f, cv2.COLOR_GRAY2BGR)
    return f.reshape(f.shape[:2] + (channels,))


def _gained(data: np.ndarray, channels: int, gain: np.ndarray) -> np.ndarray:
    """float32 (h, w, C) data times its per-channel exposure gain (C,) (a grey photo in a
    colour mosaic takes the gains' mean)."""
    f = _as_float(data, channels)
    if np.all(gain == 1.0):
        return f
    f *= gain if len(gain) == channels else np.float32(gain.mean())
    return f


def _push_pull(img: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """img (H, W, C) float32 with the pixels outside ``valid`` replaced by a smooth
    extrapolation of the valid ones (pull: mask-weighted pyramid; push: upsample into holes)."""
    m = valid.astype(np.float32)
    stack: list[tuple[np.ndarray, np.ndarray]] = [(img * m[..., None], m)]
    while min(stack[-1][1].shape) > 4:
        a, w = stack[-1]
        stack.append((_pyr(cv2.pyrDown, a), cv2.pyrDown(w)))
    a, w = stack[-1]
    fill = a / np.maximum(w, 1e-6)[..., None]
    for a, w in reversed(stack[:-1]):
        up = _pyr(cv2.pyrUp, fill, w.shape)
        # where the level is partly valid, its normalised mean; the coarser fill elsewhere
        wc = np.clip(w, 0, 1)[..., None]
        fill = a / np.maximum(w, 1e-6)[..., None] * wc + up * (1 - wc)
    return np.where(valid[..., None], img, fill).astype(np.float32)


def _pyr(fn, a: np.ndarray, size=None) -> np.ndarray:
    """cv2.pyrDown / pyrUp keeping a trailing channel axis of 1 (OpenCV drops it)."""
    kw = {} if size is None else {"dstsize": (size[1], size[0])}
    out = fn(a, **kw)
    return out.reshape(out.shape[:2] + a.shape[2:])


class _MultiBand:
    """Running Laplacian-pyramid sums: sum_i L_l(img_i) G_l(mask_i) and sum_i G_l(mask_i)."""

    def __init__(self, shape, channels: int, bands: int = BANDS):
        self.sizes = [shape]
        for _ in range(bands):
            h, w = self.sizes[-1]
            self.sizes.append(((h + 1) // 2, (w + 1) // 2))
        self.acc = [np.zeros(s + (channels,), np.float32) for s in self.sizes]
        self.wsum = [np.zeros(s, np.float32) for s in self.sizes]

    def add(self, img: np.ndarray, mask: np.ndarray) -> None:
        g, m = img, mask.astype(np.float32)
        last = len(self.sizes) - 1
        for lev in range(last):
            g_next = _pyr(cv2.pyrDown, g, self.sizes[lev + 1])
            lap = g - _pyr(cv2.pyrUp, g_next, self.sizes[lev])
            self.acc[lev] += lap * m[..., None]
            self.wsum[lev] += m
            g, m = g_next, _pyr(cv2.pyrDown, m, self.sizes[lev + 1])
        self.acc[last] += g * m[..., None]  # the coarsest level keeps the Gaussian itself
        self.wsum[last] += m

    def result(self) -> np.ndarray:
        def band(lev: int) -> np.ndarray:
            return self.acc[lev] / np.maximum(self.wsum[lev], 1e-12)[..., None]

        out = band(len(self.sizes) - 1)
        for lev in reversed(range(len(self.sizes) - 1)):
            out = _pyr(cv2.pyrUp, out, self.sizes[lev]) + band(lev)
        return out


def blend_parts(parts, grid, raster, label, channels, blend, progress):
    """Resample each photo once and blend; returns (sum (H, W, C) float32, valid (H, W))."""
    H = grid.height
    total = H * len(parts)
    union = np.zeros(grid.shape, bool)
    if blend == "multiband":
        mb = _MultiBand(grid.shape, channels)
    else:
        acc = np.zeros(grid.shape + (channels,), np.float32)
        wsum = np.zeros(grid.shape, np.float32)
    sigma = SEAM_PX / 4.0
    for i, part in enumerate(parts):
        prog = None if progress is None else (lambda done, _t, k=i: progress(k * H + done, total))
        inputs = part.inputs
        if inputs.photo is None:  # decoded now, at the level the output needs, and dropped below
            inputs = decode_for_output(inputs, part.solution, grid, raster)
        data, valid, resampler = resample_photo(inputs, part.solution, grid, raster, prog)
        part.data_info = {"reduced_by": float(resampler.level_factor), "camera": resampler.camera}
        del inputs, resampler
        union |= valid
        mine = label == i
        gain = np.ones(channels, np.float32) if part.gain is None else part.gain.astype(np.float32)
        if blend == "multiband":
            mb.add(_push_pull(_gained(data, channels, gain), valid), mine)
            continue
        w = cv2.GaussianBlur(mine.astype(np.float32), (0, 0), sigma)
        w += _EPS
        w *= border_ramp(valid.view(np.uint8) * np.uint8(255))
        for r0 in range(0, H, _BLOCK):
            r1 = min(H, r0 + _BLOCK)
            acc[r0:r1] += w[r0:r1, :, None] * _gained(data[r0:r1], channels, gain)
            wsum[r0:r1] += w[r0:r1]
        del data, valid, w
    if blend == "multiband":
        return mb.result(), union
    acc /= np.maximum(wsum, 1e-20)[..., None]
    return acc, union


def to_dtype(blended: np.ndarray, valid: np.ndarray, dtype, channels: int) -> np.ndarray:
    """The blend (H, W, C) float32 in the photos' dtype (rounded and clipped for integers), 0 outside
    ``valid`` (H, W); (H, W) for one channel."""
    if np.issubdtype(dtype, np.integer):
        hi = np.iinfo(dtype).max
        out = np.clip(np.rint(blended), 0, hi).astype(dtype)
    else:
        out = blended.astype(dtype)
    out[~valid] = 0
    return out[..., 0] if channels == 1 else out
