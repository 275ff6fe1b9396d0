"""Synthetic facade textures with survey targets at known metres, and the target finder
(part of :mod:`rectify.synthetic`).

Conventions (docs/ARCHITECTURE.md):

- facade (X, Y): metres, X right as seen from outside, Y up; the facade is the plane
  Z = 0 and the camera stands outside it, at Z > 0 (+Z points toward the camera).
- texture raster: ``transform = Affine.translation(0, height_m) @ Affine.scale(1/ppm, -1/ppm)``
  maps (col, row) of pixel *corners* to (X, Y); the centre of texture pixel (c, r) is
  ``transform @ (c + 0.5, r + 0.5)``.

Targets are 4-quadrant circles: their centre is a saddle point, which a projective map
and a smooth lens keep a saddle point, so :func:`find_targets` measures the projected
centre without the perspective bias of a blob centroid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from affine import Affine

from rectify.errors import ImageError, PointsError, SettingsError

#: Grey levels of the targets: not 0/255, so nothing clips when a renderer rings.
TARGET_BLACK, TARGET_WHITE = 20.0, 245.0
#: Per-pixel grain of the texture (grey levels, 1 sigma): detail at the finest scale.
GRAIN = 4.0


# ====================================================================== texture
@dataclass(frozen=True, eq=False)
class FacadeTexture:
    """A facade as an image in metres.

    image : (H, W, 3) uint8 BGR, facade-up (row 0 at Y = height_m)
    transform : affine.Affine, texture pixel corners -> facade metres
    targets : dict id -> (X, Y) metres, centres of the 4-quadrant targets
    width_m, height_m : float, extent [0, width_m] x [0, height_m]
    px_per_m : float; target_radius_m : float
    """

    image: np.ndarray
    transform: Affine
    targets: dict
    width_m: float
    height_m: float
    px_per_m: float = 200.0
    target_radius_m: float = 0.1

    def xy_to_px(self, XY) -> np.ndarray:
        """(N, 2) metres -> (N, 2) texture pixel-centre coordinates (col, row), OpenCV style."""
        XY = np.asarray(XY, dtype=np.float64).reshape(-1, 2)
        inv = ~self.transform
        c = inv.a * XY[:, 0] + inv.b * XY[:, 1] + inv.c - 0.5
        r = inv.d * XY[:, 0] + inv.e * XY[:, 1] + inv.f - 0.5
        return np.stack([c, r], axis=1)

    def target_xy(self, ids=None) -> np.ndarray:
        """(N, 2) metres of the targets ``ids`` (default: all, in dict order)."""
        ids = list(self.targets) if ids is None else list(ids)
        missing = [i for i in ids if i not in self.targets]
        if missing:
            raise PointsError(f"unknown target id(s) {missing}; the texture has {sorted(self.targets)}")
        return np.array([self.targets[i] for i in ids], dtype=np.float64).reshape(-1, 2)


def _noise(rng, h: int, w: int, cell: float) -> np.ndarray:
    """(h, w) float32 smooth noise of unit-ish amplitude with features of ``cell`` pixels."""
    gh, gw = max(2, int(h / cell) + 2), max(2, int(w / cell) + 2)
    g = rng.standard_normal((gh, gw)).astype(np.float32)
    return cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)


def default_target_layout(width_m: float, height_m: float, inset_m: float = 0.3) -> dict:
    """Targets on the wall between the windows of :func:`facade_texture`: columns at the
    facade edges (``inset_m`` in) and midway between window columns, rows at the bottom,
    between storeys and at the top. Ids "T01".. in reading order (top-left first)."""
    cols, floors = window_grid(width_m, height_m)
    xs = [inset_m] + [0.5 * (a + b) for a, b in zip(cols[:-1], cols[1:])] + [width_m - inset_m]
    fh = height_m / floors
    ys = [height_m - inset_m] + [height_m - k * fh for k in range(1, floors)] + [inset_m]
    out, n = {}, 0
    for y in ys:
        for x in xs:
            n += 1
            out[f"T{n:02d}"] = (float(x), float(y))
    return out


def window_grid(width_m: float, height_m: float) -> tuple[list, int]:
    """Window columns (X of each column centre, metres) and the number of floors of a
    facade: columns about 2.4 m apart, floors about 2.9 m high."""
    floors = max(1, int(round(height_m / 2.9)))
    ncol = max(1, int(round(width_m / 2.4)))
    pitch = width_m / ncol
    return [pitch * (i + 0.5) for i in range(ncol)], floors


def facade_texture(
    width_m: float = 12.0,
    height_m: float = 8.0,
    px_per_m: float = 200.0,
    seed: int = 0,
    targets: dict | None = None,
    target_radius_m: float = 0.1,
    labels: bool = True,
) -> FacadeTexture:
    """Draw a facade: plaster with noise, a brick ground storey, a stone plinth, quoins,
    string courses, framed windows, per-pixel grain, and 4-quadrant survey targets.

    width_m, height_m : float, metres; px_per_m : texture resolution
    targets : dict id -> (X, Y) metres, or None for :func:`default_target_layout`, {} for none
    target_radius_m : radius of the quadrant disc; it sits on a white square pad of side 2.7 r
    labels : print each target id under its pad (for people; outside the pad, so it never
        disturbs :func:`find_targets`)
    Deterministic for a given ``seed``.
    """
    if not (width_m > 0 and height_m > 0 and px_per_m > 0):
        raise SettingsError(
            f"facade_texture: width_m, height_m, px_per_m must be positive, got {width_m}, {height_m}, {px_per_m}"
        )
    ppm = float(px_per_m)
    W, H = int(round(width_m * ppm)), int(round(height_m * ppm))
    if max(W, H) >= 32000:  # cv2.remap refuses sources beyond SHRT_MAX
        raise SettingsError(f"facade_texture: {W}x{H} px is too large for cv2.remap; lower px_per_m")
    width_m, height_m = W / ppm, H / ppm  # the raster defines the extent exactly
    rng = np.random.default_rng(seed)
    # plaster: warm ochre with large stains, medium mottling and fine grain
    shade = (
        0.06 * _noise(rng, H, W, 1.5 * ppm)
        + 0.035 * _noise(rng, H, W, 0.2 * ppm)
        + 0.03 * _noise(rng, H, W, 0.03 * ppm)
    )
    img = np.empty((H, W, 3), np.float32)
    img[:] = (168.0, 196.0, 220.0)
    cols, floors = window_grid(width_m, height_m)
    fh = height_m / floors
    _paint_brick_storey(img, rng, ppm, height_m, fh)
    rect = _rect_painter(img, ppm, height_m)
    _paint_stonework(rect, width_m, height_m, floors, fh)
    _paint_windows(rect, cols, floors, fh, width_m)
    img *= (1.0 + shade)[..., None]
    img += rng.normal(0.0, GRAIN, size=(H, W, 1)).astype(np.float32)  # pixel grain
    # targets last, on top of everything
    if targets is None:
        targets = default_target_layout(width_m, height_m)
    targets = {str(k): (float(v[0]), float(v[1])) for k, v in dict(targets).items()}
    texts = _draw_targets(img, targets, ppm, height_m, target_radius_m)
    image = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    for text, org, scale in texts if labels else []:
        cv2.putText(
            image, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (30, 30, 30), max(1, int(round(scale * 2))), cv2.LINE_AA
        )
    transform = Affine.translation(0.0, height_m) @ Affine.scale(1.0 / ppm, -1.0 / ppm)
    return FacadeTexture(
        image=image,
        transform=transform,
        targets=targets,
        width_m=width_m,
        height_m=height_m,
        px_per_m=ppm,
        target_radius_m=float(target_radius_m),
    )


def _rect_painter(img: np.ndarray, ppm: float, height_m: float):
    """rect(x0, y0, x1, y1, bgr): fill a rectangle given in facade metres into ``img`` and
    return that view of it."""

    def rect(x0, y0, x1, y1, bgr):
        c0, c1 = max(0, int(round(x0 * ppm))), max(0, int(round(x1 * ppm)))
        r0, r1 = max(0, int(round((height_m - y1) * ppm))), max(0, int(round((height_m - y0) * ppm)))
        img[r0:r1, c0:c1] = bgr
        return img[r0:r1, c0:c1]

    return rect


def _paint_brick_storey(img: np.ndarray, rng, ppm: float, height_m: float, fh: float) -> None:
    """The ground storey (height fh) in brick: running bond 0.25 x 0.075 m, 10 mm joints,
    a tint per brick (from ``rng``)."""
    H, W = img.shape[:2]
    Y = height_m - (np.arange(H) + 0.5) / ppm
    X = (np.arange(W) + 0.5) / ppm
    course = np.floor(Y / 0.075).astype(np.int64)[:, None]
    shifted = X[None, :] + (course % 2) * 0.125
    tint = rng.uniform(0.8, 1.15, size=4096).astype(np.float32)[
        (course * 131 + np.floor(shifted / 0.25).astype(np.int64) * 7919) % 4096
    ]
    brick = (Y < fh)[:, None] & np.ones((1, W), bool)
    joint = brick & (((Y % 0.075)[:, None] < 0.010) | ((shifted % 0.25) < 0.010))
    img[brick] = (np.array([58.0, 78.0, 150.0], np.float32) * tint[..., None])[brick]
    img[joint] = (180.0, 188.0, 192.0)


def _paint_stonework(rect, width_m: float, height_m: float, floors: int, fh: float) -> None:
    """Stone plinth in 0.9 m blocks, string courses with a shadow line, quoins on the upper storeys."""
    rect(0, 0, width_m, 0.45, (150.0, 158.0, 162.0))  # stone plinth, 0.9 m blocks
    rect(0, 0.435, width_m, 0.45, (100.0, 105.0, 110.0))
    for x in np.arange(0.9, width_m, 0.9):
        rect(x, 0, x + 0.012, 0.45, (95.0, 100.0, 104.0))
    for k in range(1, floors):  # string courses with a shadow line below
        rect(0, k * fh - 0.06, width_m, k * fh + 0.06, (200.0, 215.0, 228.0))
        rect(0, k * fh - 0.09, width_m, k * fh - 0.06, (110.0, 125.0, 140.0))
    for q, y in enumerate(np.arange(fh, height_m, 0.3)):  # quoins on the upper storeys
        wq = 0.45 if q % 2 == 0 else 0.3
        for x0, x1 in ((0, wq), (width_m - wq, width_m)):
            rect(x0, y, x1, y + 0.3, (190.0, 205.0, 215.0))
            rect(x0, y, x1, y + 0.01, (120.0, 130.0, 140.0))


def _paint_windows(rect, cols, floors: int, fh: float, width_m: float) -> None:
    """Windows: white frame, glass with a sky reflection, mullion and transom, sill, lintel shadow."""
    ww, wh, fr = min(1.1, 0.45 * width_m / len(cols)), min(1.45, 0.55 * fh), 0.07
    for k in range(floors):
        y0 = k * fh + 0.33 * fh
        for x in cols:
            x0, x1 = x - ww / 2, x + ww / 2
            rect(x0 - 0.06, y0 - 0.08, x1 + 0.06, y0, (205.0, 210.0, 212.0))
            rect(x0, y0 + wh, x1, y0 + wh + 0.03, (120.0, 135.0, 150.0))
            rect(x0, y0, x1, y0 + wh, (238.0, 240.0, 240.0))
            g = rect(x0 + fr, y0 + fr, x1 - fr, y0 + wh - fr, 0.0)
            sky = np.linspace(1.3, 0.7, len(g), dtype=np.float32)[:, None, None]  # reflection
            g[:] = np.array([95.0, 78.0, 62.0], np.float32) * sky
            rect(x - fr / 2, y0, x + fr / 2, y0 + wh, (238.0, 240.0, 240.0))
            rect(x0, y0 + 0.67 * wh - fr / 2, x1, y0 + 0.67 * wh + fr / 2, (238.0, 240.0, 240.0))


def _draw_targets(img, targets, ppm, height_m, radius_m, sub=8) -> list:
    """Paint anti-aliased quadrant targets into ``img`` (float32, in place); return the
    (text, origin, scale) of each id label for cv2.putText (which needs uint8).

    The quadrant edges and the pad are axis-aligned, so their pixel coverage is computed
    exactly (a sub-sampled coverage would quantise an axis-aligned edge to 1/sub px and
    bias the centre by up to 0.06 px); only pixels on the disc rim are sub-sampled."""
    H, W = img.shape[:2]
    r = radius_m * ppm
    half = 1.35 * r
    offs = (np.arange(sub) + 0.5) / sub - 0.5
    texts = []

    def overlap(lo, hi, a, b):  # length of [lo, hi] & [a, b], per pixel
        return np.clip(np.minimum(hi, b) - np.maximum(lo, a), 0.0, 1.0)

    for tid, (X, Y) in targets.items():
        cu, cv_ = X * ppm - 0.5, (height_m - Y) * ppm - 0.5  # pixel-centre coordinates
        c0, c1 = max(0, int(math.floor(cu - half - 1))), min(W, int(math.ceil(cu + half + 2)))
        r0, r1 = max(0, int(math.floor(cv_ - half - 1))), min(H, int(math.ceil(cv_ + half + 2)))
        if c0 >= c1 or r0 >= r1 or not (0 <= X * ppm <= W and 0 <= (height_m - Y) * ppm <= H):
            raise SettingsError(f"target {tid} at ({X}, {Y}) m lies outside the facade")
        ju = np.arange(c0, c1) - cu  # pixel centres relative to the target centre
        jv = np.arange(r0, r1) - cv_
        au = overlap(ju - 0.5, ju + 0.5, -np.inf, 0.0)  # fraction of the pixel left of centre
        av = overlap(jv - 0.5, jv + 0.5, -np.inf, 0.0)  # ... above centre
        quad_black = np.outer(av, au) + np.outer(1 - av, 1 - au)
        cover = np.outer(overlap(jv - 0.5, jv + 0.5, -half, half), overlap(ju - 0.5, ju + 0.5, -half, half))
        uu = ju[None, :, None, None] + offs[None, None, None, :]
        vv = jv[:, None, None, None] + offs[None, None, :, None]
        disc_sub = uu * uu + vv * vv <= r * r
        disc = disc_sub.mean(axis=(2, 3))
        rim = (disc > 0) & (disc < 1)
        black = np.where(disc >= 1, quad_black, 0.0)
        if rim.any():  # sub-sampled black share on the rim
            bsub = disc_sub & ((uu < 0) == (vv < 0))
            black[rim] = bsub.mean(axis=(2, 3))[rim]
        level = TARGET_WHITE + (TARGET_BLACK - TARGET_WHITE) * black
        patch = img[r0:r1, c0:c1]
        patch[:] = patch * (1 - cover[..., None]) + (level * cover)[..., None]
        if r >= 6:
            texts.append((tid, (int(round(cu - half)), int(round(cv_ + half + 0.9 * r))), 0.9 * r / 22.0))
    return texts


def find_targets(
    image, approx_px, radius_px, strict: bool = True, blur: float = 0.12, window: float = 0.75
) -> np.ndarray:
    """Sub-pixel centres of quadrant targets near ``approx_px``.

    image : (H, W) or (H, W, 3) uint8/float photo or raster
    approx_px : (N, 2) float, (u, v) pixel-centre coordinates within ~radius/3 of the centre
    radius_px : float or (N,) floats, approximate target radius in this image, pixels
        (it sizes the blur and the weight window, which must stay inside the disc)
    strict : raise ImageError for a target that is not found; else its row is NaN
    blur, window : Gaussian sigma (at least 1 px) and weight radius, as fractions of the radius
    returns (N, 2) float64 refined (u, v).

    The centre is the point q where the image gradients g around it are orthogonal to
    (p - q) (Foerstner; the equation of ``cv2.cornerSubPix``), solved as
    q = (sum w g g^T)^-1 sum w g g^T p over *integer* pixels p of a Gaussian-blurred image
    with weights w centred on q (biweight, radius 0.75 r). cornerSubPix instead resamples the window
    bilinearly around q, which biases sharp saddles by up to 0.1 px; summing on the pixel
    lattice a smooth integrand needs no interpolation. A ring of samples at 0.6 r must
    then show the two-cycle black/white pattern of a quadrant target with real contrast.
    """
    gray: np.ndarray = np.asarray(image).astype(np.float32)
    if gray.ndim == 3:
        gray = cv2.cvtColor(gray, cv2.COLOR_BGR2GRAY)
    approx = np.asarray(approx_px, dtype=np.float64).reshape(-1, 2)
    out = np.full_like(approx, np.nan)
    if len(approx) == 0:
        return out
    radius = np.broadcast_to(np.asarray(radius_px, np.float64), (len(approx),))
    ok = np.zeros(len(approx), bool)
    grads = {}
    for i, q in enumerate(approx):
        if not (np.isfinite(q).all() and radius[i] > 0):
            continue
        sigma = round(float(np.clip(blur * radius[i], 1.0, 3.0)), 1)
        if sigma not in grads:  # one blurred gradient field per distinct blur
            sm = cv2.GaussianBlur(gray, (0, 0), sigma)
            grads[sigma] = (
                cv2.Sobel(sm, cv2.CV_32F, 1, 0, ksize=1, scale=0.5).astype(np.float64),
                cv2.Sobel(sm, cv2.CV_32F, 0, 1, ksize=1, scale=0.5).astype(np.float64),
            )
        out[i], step = _saddle_point(q, *grads[sigma], max(3.0, window * radius[i]))
        ok[i] = step < 1e-4
    ok &= np.hypot(*(out - approx).T) <= np.maximum(2.0, 0.5 * radius)
    ok &= _looks_like_target(gray, out, radius, ok)
    if strict and not ok.all():
        bad = np.flatnonzero(~ok)
        where = ", ".join(f"#{i} near ({approx[i, 0]:.1f}, {approx[i, 1]:.1f})" for i in bad[:8])
        raise ImageError(
            f"no quadrant target found at {len(bad)} position(s): {where}; check the approximate "
            f"positions (within a third of the radius) and radius_px"
        )
    out[~ok] = np.nan
    return out


def _saddle_point(q: np.ndarray, gx: np.ndarray, gy: np.ndarray, rho: float) -> tuple[np.ndarray, float]:
    """(refined q (2,), last step px) of the Foerstner fixed point from ``q``, with the
    blurred gradients gx, gy and biweight radius rho (see :func:`find_targets`); the
    step stays inf when the window leaves the image or the normal matrix is singular."""
    h, w = gx.shape
    # biweight (1 - d^2/rho^2)^2: compact and smooth, so moving the integer window
    # with q changes nothing and the fixed-point iteration converges
    R = int(math.ceil(rho)) + 1
    step = np.inf
    for _ in range(100):
        c0, r0 = int(round(q[0])) - R, int(round(q[1])) - R
        if c0 < 1 or r0 < 1 or c0 + 2 * R + 1 > w - 1 or r0 + 2 * R + 1 > h - 1:
            break
        px_, py_ = np.meshgrid(np.arange(c0, c0 + 2 * R + 1), np.arange(r0, r0 + 2 * R + 1))
        wt = np.maximum(0.0, 1.0 - ((px_ - q[0]) ** 2 + (py_ - q[1]) ** 2) / (rho * rho)) ** 2
        a, b = gx[r0 : r0 + 2 * R + 1, c0 : c0 + 2 * R + 1], gy[r0 : r0 + 2 * R + 1, c0 : c0 + 2 * R + 1]
        axx, axy, ayy = (wt * a * a).sum(), (wt * a * b).sum(), (wt * b * b).sum()
        bx = (wt * (a * a * px_ + a * b * py_)).sum()
        by = (wt * (a * b * px_ + b * b * py_)).sum()
        det = axx * ayy - axy * axy
        if not det > 1e-12 * (axx + ayy) ** 2:
            break
        qn = np.array([(ayy * bx - axy * by) / det, (axx * by - axy * bx) / det])
        step = np.hypot(*(qn - q))
        q = qn
        if step < 1e-7:
            break
    return q, step


def _looks_like_target(gray: np.ndarray, out: np.ndarray, radius: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """(N,) bool: which found centres ``out`` (where ``ok``) show a quadrant target, a strong
    second angular harmonic with real contrast on a ring of 0.6 r around them."""
    ok = ok.copy()
    ang = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    for i in np.flatnonzero(ok):
        ring_r = max(1.5, 0.6 * radius[i])
        mx = (out[i, 0] + ring_r * np.cos(ang)).astype(np.float32)[None]
        my = (out[i, 1] + ring_r * np.sin(ang)).astype(np.float32)[None]
        ring = cv2.remap(gray, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()
        span = float(ring.max() - ring.min())
        a2 = abs(np.mean(ring * np.exp(2j * ang)))
        ok[i] = span > 40.0 and a2 > 0.25 * span
    return ok
