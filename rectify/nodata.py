"""Nodata in coarse maps: cells where the facade is not seen (NaN) filled from their neighbours.

The GSD map and the mosaic's quality map are sampled on a coarse grid and NaN where no
photo sees the facade; drawing or upsampling them needs a value in every cell.
"""

from __future__ import annotations

import cv2
import numpy as np


def fill_nan(values: np.ndarray, rounds: int | None = None) -> np.ndarray:
    """float32 copy of ``values`` (H, W) with NaN cells filled by the mean of their filled
    3 x 3 neighbours, grown ring by ring: until every cell is filled (``rounds`` None) or
    for ``rounds`` rings, the cells still empty then taking the median of the filled ones.
    All NaN gives zeros."""
    v = np.where(np.isfinite(values), values, 0.0).astype(np.float32)
    m = np.isfinite(values).astype(np.float32)
    if not m.any():
        return np.zeros_like(v)
    done = 0
    while not m.all() and (rounds is None or done < rounds):
        num, den = cv2.blur(v * m, (3, 3)), cv2.blur(m, (3, 3))
        grow = (m == 0) & (den > 0)
        v[grow] = num[grow] / den[grow]
        m[grow] = 1.0
        done += 1
    if not m.all():
        v[m == 0] = float(np.median(v[m > 0]))
    return v
