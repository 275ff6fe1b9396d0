"""Coded markers and circular targets painted onto a synthetic facade, with exact centres
(part of :mod:`rectify.synthetic`; the quadrant targets are drawn by
:func:`rectify.synthetic.texture.facade_texture`).

Conventions as in :mod:`rectify.synthetic.texture`: facade (X, Y) metres, Y up; texture
pixel (c, r) has its centre at facade ``((c + 0.5) / ppm, height_m - (r + 0.5) / ppm)``.

- A **coded marker** (ArUco / AprilTag, cells from ``cv2.aruco.generateImageMarker``) is a
  square of side ``size_m`` (black border included) centred on its point, on a white quiet
  zone one cell wide. Its cells are axis-aligned rectangles, so each texture pixel gets its
  exact area coverage (no sub-sampling, hence no bias of the centre).
- A **circular target** is a disc of radius ``radius_m`` on a ring of outer radius
  ``ring_ratio radius_m`` (2 by default): dark on light (the usual one) or light on dark (``light_disc=True``).
  Rim pixels are sub-sampled 16 x 16, symmetrically, so the centre is unbiased.

The truth of every target is its centre in metres; its photo pixel is
``shot.project(XY)`` (the image of the centre, which for a circle is *not* the centre of
the imaged ellipse).
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from rectify.errors import SettingsError
from rectify.synthetic.texture import TARGET_BLACK, TARGET_WHITE, FacadeTexture
from rectify.targets.coded import marker_dictionary

__all__ = ["marker_cells", "with_markers", "with_circles"]

_RIM_SUB = 16


def marker_cells(dictionary: str, marker_id: int) -> np.ndarray:
    """(n, n) float in {0, 1} — the marker's cells, 1 = white, black border included."""
    d = marker_dictionary(dictionary)
    n = d.markerSize + 2
    img = cv2.aruco.generateImageMarker(d, int(marker_id), n, borderBits=1)
    return (img.astype(np.float64) / 255.0).reshape(n, n)


def _overlap(lo: np.ndarray, hi: np.ndarray, a: float, b: float) -> np.ndarray:
    """Length of [lo, hi] & [a, b] (per texture pixel), clipped to [0, 1]."""
    return np.clip(np.minimum(hi, b) - np.maximum(lo, a), 0.0, 1.0)


def _patch_bounds(texture: FacadeTexture, X: float, Y: float, half_px: float, what: str):
    ppm, (H, W) = texture.px_per_m, texture.image.shape[:2]
    cu, cv_ = X * ppm, (texture.height_m - Y) * ppm  # corner-based texture coordinates
    c0, c1 = int(math.floor(cu - half_px)) - 1, int(math.ceil(cu + half_px)) + 1
    r0, r1 = int(math.floor(cv_ - half_px)) - 1, int(math.ceil(cv_ + half_px)) + 1
    if c0 < 0 or r0 < 0 or c1 > W or r1 > H:
        raise SettingsError(f"{what} at ({X}, {Y}) m does not fit on the facade")
    return cu, cv_, c0, c1, r0, r1


def with_markers(
    texture: FacadeTexture,
    markers: dict,
    size_m: float,
    dictionary: str = "DICT_4X4_50",
    black: float = TARGET_BLACK,
    white: float = TARGET_WHITE,
) -> FacadeTexture:
    """A copy of ``texture`` with coded markers painted on.

    markers : dict point id -> (marker id, X, Y) — the marker centred at (X, Y) metres
    size_m : side of the marker square including its black border, metres
    returns a FacadeTexture whose ``targets`` holds (X, Y) for every marker's point id.
    """
    img = texture.image.astype(np.float64)
    ppm = texture.px_per_m
    targets = dict(texture.targets)
    for pid, (mid, X, Y) in markers.items():
        cells = marker_cells(dictionary, mid)
        n = len(cells)
        cell = size_m * ppm / n  # texture pixels per cell
        cu, cv_, c0, c1, r0, r1 = _patch_bounds(texture, X, Y, (n / 2 + 1) * cell, f"marker {pid}")
        cols, rows = np.arange(c0, c1, dtype=float), np.arange(r0, r1, dtype=float)
        edges_u = cu + (np.arange(n + 1) - n / 2) * cell
        edges_v = cv_ + (np.arange(n + 1) - n / 2) * cell
        ox = np.stack([_overlap(cols, cols + 1, a, b) for a, b in zip(edges_u[:-1], edges_u[1:])])
        oy = np.stack([_overlap(rows, rows + 1, a, b) for a, b in zip(edges_v[:-1], edges_v[1:])])
        inside = np.outer(oy.sum(0), ox.sum(0))  # share of each pixel in the marker
        level = black * inside + (white - black) * (oy.T @ cells @ ox)
        qz = (n / 2 + 1) * cell  # white quiet zone, one cell wide
        quiet = np.outer(_overlap(rows, rows + 1, cv_ - qz, cv_ + qz), _overlap(cols, cols + 1, cu - qz, cu + qz))
        patch = img[r0:r1, c0:c1]
        value = level + white * (quiet - inside)  # quiet zone where not marker
        patch[:] = patch * (1 - quiet[..., None]) + value[..., None]
        targets[str(pid)] = (float(X), float(Y))
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return dataclasses.replace(texture, image=out, targets=targets)


def _disc_coverage(ju: np.ndarray, jv: np.ndarray, radius: float) -> np.ndarray:
    """(len(jv), len(ju)) share of each pixel (centres ju, jv relative to the centre) inside a disc."""
    du, dv = np.meshgrid(ju, jv)
    d = np.hypot(du, dv)
    cover = (d <= radius).astype(np.float64)
    rim = np.abs(d - radius) < 0.75
    if rim.any():
        offs = (np.arange(_RIM_SUB) + 0.5) / _RIM_SUB - 0.5
        su = du[rim][:, None, None] + offs[None, None, :]
        sv = dv[rim][:, None, None] + offs[None, :, None]
        cover[rim] = (su * su + sv * sv <= radius * radius).mean(axis=(1, 2))
    return cover


def with_circles(
    texture: FacadeTexture,
    circles: dict,
    radius_m: float,
    light_disc: bool = False,
    black: float = TARGET_BLACK,
    white: float = TARGET_WHITE,
    ring_ratio: float = 2.0,
) -> FacadeTexture:
    """A copy of ``texture`` with circular targets painted on.

    circles : dict point id -> (X, Y) metres, the circle centres
    radius_m : disc radius; the ring around it reaches ``ring_ratio`` radius_m (2: a ring as
        wide as the disc's radius; 1.4: a thin ring, its outer edge close to the disc's)
    light_disc : False: dark disc on a light ring; True: light disc on a dark ring
    """
    if not ring_ratio > 1.0:
        raise SettingsError(f"with_circles: the ring must reach beyond the disc (ring_ratio > 1), got {ring_ratio}")
    img = texture.image.astype(np.float64)
    ppm = texture.px_per_m
    r = radius_m * ppm
    disc_level, ring_level = (white, black) if light_disc else (black, white)
    targets = dict(texture.targets)
    for pid, (X, Y) in circles.items():
        cu, cv_, c0, c1, r0, r1 = _patch_bounds(texture, X, Y, ring_ratio * r + 1, f"circle {pid}")
        ju = np.arange(c0, c1) + 0.5 - cu
        jv = np.arange(r0, r1) + 0.5 - cv_
        outer, inner = _disc_coverage(ju, jv, ring_ratio * r), _disc_coverage(ju, jv, r)
        patch = img[r0:r1, c0:c1]
        value = ring_level * (outer - inner) + disc_level * inner
        patch[:] = patch * (1 - outer[..., None]) + value[..., None]
        targets[str(pid)] = (float(X), float(Y))
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return dataclasses.replace(texture, image=out, targets=targets)
