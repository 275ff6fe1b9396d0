"""Ring targets on a glazed facade, photographed through a known camera, with exact centres
(part of :mod:`rectify.synthetic`).

Each target is a circular target of :func:`rectify.synthetic.targets.with_circles` (a disc of
radius r on a ring reaching 2 r, dark on light or light on dark) stuck on one of the
backgrounds of :data:`BACKGROUNDS`:

- ``masonry``: the plaster of :func:`~rectify.synthetic.texture.facade_texture`;
- ``dark glass``: a dark pane (a dark ring vanishes into it);
- ``reflective glass``: a pane with a strong gradient and a bright sky reflection crossing
  the target;
- ``half on frame``: the target's left half on a white window frame, the right half on
  dark glass (a white ring vanishes into the frame on one side, a dark one into the glass
  on the other);
- ``half on glass``: the left half on plaster, the right half on dark glass.

Distractors lie near the targets, inside the search windows a prediction from four seeds
opens: round lamps (a bright disc with a dark rim), dark discs of the target's size without
a ring, and the window corners of the panes themselves. Targets "expected but not visible"
can be added: listed in the coordinates but covered (a shutter), faded to low contrast, or
off the facade.

The photo: rendered by :meth:`~rectify.synthetic.shot.SyntheticShot.render` (pixel area
integrated), then a Gaussian blur (optics), grey noise and JPEG quantisation. The truth of
every target is ``shot.project(XY)``: the image of the circle's centre through the lens,
not the centre of the imaged ellipse.

Facade (X, Y) metres, Y up; photo pixels (u, v) with the centre of the top-left pixel at (0, 0).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import cv2
import numpy as np

from rectify.errors import SettingsError
from rectify.synthetic.shot import SyntheticShot, oblique_scene
from rectify.synthetic.targets import with_circles, with_markers
from rectify.synthetic.texture import TARGET_BLACK, TARGET_WHITE, FacadeTexture, facade_texture

BACKGROUNDS = ("masonry", "dark glass", "reflective glass", "half on frame", "half on glass")
#: BGR of the panes and the frames.
GLASS_BGR, FRAME_BGR = (48.0, 40.0, 34.0), (236.0, 238.0, 238.0)
#: What a listed target that cannot be measured looks like.
HIDDEN = ("occluded", "low contrast", "out of frame")


@dataclass(frozen=True, eq=False)
class GlazedScene:
    """A photo of ring targets on several backgrounds, and the answer.

    image : (h, w, 3) uint8 BGR photo (raw frame); shot : the camera and pose
    ids : target ids in list order; XY : (N, 2) metres; uv : (N, 2) true photo pixels
    background : id -> one of :data:`BACKGROUNDS` (or of :data:`HIDDEN` for a listed target
        that is not measurable); light_disc : id -> polarity of the target
    radius_m : the disc radius; distractors : (M, 2) metres of the lamps and dark discs
    """

    image: np.ndarray
    shot: SyntheticShot
    ids: list
    XY: np.ndarray
    uv: np.ndarray
    background: dict
    light_disc: dict
    radius_m: float
    distractors: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    def visible(self) -> list:
        """Ids of the targets painted whole and with full contrast."""
        return [i for i in self.ids if self.background[i] in BACKGROUNDS]


def _box(img: np.ndarray, ppm: float, height_m: float, x0: float, y0: float, x1: float, y1: float):
    """The view of ``img`` inside the rectangle [x0, x1] x [y0, y1] metres (pixel-rounded)."""
    c0, c1 = max(0, int(round(x0 * ppm))), max(0, int(round(x1 * ppm)))
    r0, r1 = max(0, int(round((height_m - y1) * ppm))), max(0, int(round((height_m - y0) * ppm)))
    return img[r0:r1, c0:c1]


def _pane(img, ppm, height_m, X, Y, kind: str, r: float, rng) -> None:
    """Paint the background ``kind`` around a target at (X, Y) (r: disc radius, metres)."""
    if kind == "masonry":
        return
    half_w, half_h = 4.0 * r, 5.0 * r
    frame = _box(img, ppm, height_m, X - half_w - 0.07, Y - half_h - 0.07, X + half_w + 0.07, Y + half_h + 0.07)
    frame[:] = FRAME_BGR
    glass = _box(img, ppm, height_m, X - half_w, Y - half_h, X + half_w, Y + half_h)
    h, w = glass.shape[:2]
    base = np.array(GLASS_BGR, np.float32)
    if kind == "reflective glass":
        # a gradient from dark to mid-grey across the pane and a bright sky band crossing the target
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        ramp = 0.8 + 2.6 * (xx / w) * (1.0 - 0.4 * yy / h)
        band = 2.2 * np.exp(-0.5 * ((xx - 0.9 * yy + 0.45 * h - 0.5 * w) / (0.18 * w)) ** 2)
        glass[:] = base * (ramp + band)[..., None]
    else:
        glass[:] = base
    glass += rng.normal(0.0, 1.5, glass.shape[:2] + (1,)).astype(np.float32)
    if kind == "half on frame":  # the target's left half on the frame's stile
        _box(img, ppm, height_m, X - half_w - 0.07, Y - half_h, X, Y + half_h)[:] = FRAME_BGR


def _half_on_glass(img, plaster, ppm, height_m, X, Y, r) -> None:
    """Restore the plaster left of the target's centre (the pane's edge through the centre)."""
    half_w, half_h = 4.0 * r, 5.0 * r
    sl = _box(img, ppm, height_m, X - half_w - 0.07, Y - half_h - 0.07, X, Y + half_h + 0.07)
    sl[:] = _box(plaster, ppm, height_m, X - half_w - 0.07, Y - half_h - 0.07, X, Y + half_h + 0.07)


def _lamp(img, ppm, height_m, X, Y, r, dark: bool) -> None:
    """A round lamp (bright disc with a dark rim, radius 1.1 r) or a dark disc of radius r."""
    rr = (1.1 if not dark else 1.0) * r * ppm
    cu, cv_ = X * ppm - 0.5, (height_m - Y) * ppm - 0.5
    c0, r0 = int(cu - 2 * rr) - 1, int(cv_ - 2 * rr) - 1
    sub = img[r0 : r0 + int(4 * rr) + 3, c0 : c0 + int(4 * rr) + 3]
    yy, xx = np.mgrid[0 : sub.shape[0], 0 : sub.shape[1]].astype(np.float32)
    d = np.hypot(xx + c0 - cu, yy + r0 - cv_)
    inside = np.clip(rr + 0.5 - d, 0.0, 1.0)[..., None]
    if dark:
        sub[:] = sub * (1 - inside) + 30.0 * inside
    else:
        rim = np.clip(rr + 0.25 * rr + 0.5 - d, 0.0, 1.0)[..., None] - inside
        sub[:] = sub * (1 - inside - rim) + 252.0 * inside + 70.0 * rim


def glazed_texture(
    targets: dict,
    radius_m: float,
    distractors=(),
    width_m: float = 12.0,
    height_m: float = 8.0,
    px_per_m: float = 150.0,
    seed: int = 1,
    ring_ratio: float = 2.0,
    markers: str | None = None,
) -> FacadeTexture:
    """The facade texture with every target on its background.

    targets : id -> (X, Y, background, light_disc); background one of :data:`BACKGROUNDS`,
        or "occluded" (a shutter painted over the target) or "low contrast" (a faded target);
        a target off the facade is left out of the texture (its coordinates still count)
    distractors : [(X, Y, "lamp" or "dark disc")]
    markers : a marker dictionary (e.g. "DICT_4X4_50"): coded markers of side 4 radius_m
        instead of the circles, marker k on the k-th target (in ``targets`` order)
    """
    base = facade_texture(width_m, height_m, px_per_m, seed=seed, targets={}, labels=False)
    ppm, H = base.px_per_m, base.height_m
    plaster = base.image.astype(np.float32)
    img = plaster.copy()
    rng = np.random.default_rng(seed + 100)
    on = {k: v for k, v in targets.items() if 0 < v[0] < base.width_m and 0 < v[1] < base.height_m}
    for X, Y, kind, _light in on.values():
        _pane(img, ppm, H, X, Y, kind if kind in BACKGROUNDS else "masonry", radius_m, rng)
        if kind == "half on glass":
            _half_on_glass(img, plaster, ppm, H, X, Y, radius_m)
    for X, Y, what in distractors:
        _lamp(img, ppm, H, X, Y, radius_m, what == "dark disc")
    tex = dataclasses.replace(base, image=np.clip(np.rint(img), 0, 255).astype(np.uint8))
    if markers:
        coded = {pid: (k, v[0], v[1]) for k, (pid, v) in enumerate(on.items()) if v[2] != "low contrast"}
        tex = with_markers(tex, coded, 4.0 * radius_m, markers)
    for light in (False, True) if not markers else ():
        for faded in (False, True):
            group = {
                k: (v[0], v[1]) for k, v in on.items() if bool(v[3]) == light and (v[2] == "low contrast") == faded
            }
            if group:
                lo, hi = (185.0, 200.0) if faded else (TARGET_BLACK, TARGET_WHITE)
                tex = with_circles(tex, group, radius_m, light_disc=light, black=lo, white=hi, ring_ratio=ring_ratio)
    img = tex.image.astype(np.float32)
    for X, Y, kind, _light in on.values():
        if kind == "occluded":  # a shutter slat pattern over the target
            sh = _box(img, ppm, H, X - 3.0 * radius_m, Y - 3.0 * radius_m, X + 3.0 * radius_m, Y + 3.0 * radius_m)
            sh[:] = (60.0, 70.0, 80.0)
            rows = np.arange(sh.shape[0])
            sh[(rows // max(2, int(0.05 * ppm))) % 2 == 0] = (150.0, 165.0, 175.0)
    return dataclasses.replace(tex, image=np.clip(np.rint(img), 0, 255).astype(np.uint8), targets={})


def photograph(
    shot: SyntheticShot, texture: FacadeTexture, blur_px: float = 0.7, noise: float = 2.0, jpeg: int = 90, seed: int = 0
) -> np.ndarray:
    """(h, w, 3) uint8 BGR: the rendered photo, blurred (Gaussian sigma ``blur_px``), with
    grey noise of ``noise`` levels (1 sigma) and JPEG quantisation at quality ``jpeg``
    (0: none)."""
    clean = shot.render(texture).astype(np.float32)
    if blur_px > 0:
        clean = np.asarray(cv2.GaussianBlur(clean, (0, 0), blur_px), np.float32)
    rng = np.random.default_rng(seed)
    img = np.clip(np.rint(clean + rng.normal(0.0, noise, clean.shape[:2] + (1,))), 0, 255).astype(np.uint8)
    if not jpeg:
        return img
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg)])
    if not ok:
        raise SettingsError("photograph: OpenCV could not encode the JPEG")
    return np.asarray(cv2.imdecode(buf, cv2.IMREAD_COLOR), np.uint8)


def glazed_layout(radius_m: float = 0.12, hidden: bool = True) -> tuple[dict, list]:
    """(targets, distractors) over a 12 x 8 m facade: a 6 x 4 grid of targets, the four
    corners on masonry (where the seeds go), the others cycling through
    :data:`BACKGROUNDS` and both polarities; a lamp or a dark disc 4.5 r beside every other
    target; with ``hidden``, three more listed targets that cannot be measured (occluded,
    faded, off the facade)."""
    xs, ys = np.linspace(0.9, 11.1, 6), np.linspace(7.2, 0.9, 4)
    targets, distractors, n = {}, [], 0
    for j, Y in enumerate(ys):
        for i, X in enumerate(xs):
            n += 1
            corner = i in (0, len(xs) - 1) and j in (0, len(ys) - 1)
            kind = "masonry" if corner else BACKGROUNDS[n % len(BACKGROUNDS)]
            targets[f"R{n:02d}"] = (float(X), float(Y), kind, bool((n // 2) % 2))
            if not corner and n % 2 == 0:
                side = 1.0 if i < 3 else -1.0
                distractors.append((float(X + side * 4.5 * radius_m), float(Y), "lamp" if n % 4 == 0 else "dark disc"))
    if hidden:
        targets["H1"] = (3.0, 4.6, "occluded", False)
        targets["H2"] = (9.0, 4.6, "low contrast", False)
        targets["H3"] = (-6.0, 4.0, "out of frame", False)
    return targets, distractors


def glazed_scene(
    radius_m: float = 0.12,
    yaw_deg: float = 30.0,
    image_size=(1600, 1200),
    distortion="moderate",
    blur_px: float = 0.7,
    noise: float = 2.0,
    jpeg: int = 90,
    seed: int = 0,
    hidden: bool = True,
    ring_ratio: float = 2.0,
    markers: str | None = None,
) -> GlazedScene:
    """The photo of :func:`glazed_layout`'s facade from ``yaw_deg`` to the left (pitch 5 deg);
    ``markers``: coded markers of that dictionary instead of the circles (:func:`glazed_texture`)."""
    targets, distractors = glazed_layout(radius_m, hidden)
    tex = glazed_texture(targets, radius_m, distractors, seed=seed + 1, ring_ratio=ring_ratio, markers=markers)
    _, shot = oblique_scene(yaw_deg=yaw_deg, image_size=image_size, distortion=distortion, texture=tex)
    img = photograph(shot, tex, blur_px, noise, jpeg, seed)
    ids = list(targets)
    XY = np.array([targets[k][:2] for k in ids], np.float64)
    uv, _ = shot.project(XY)
    return GlazedScene(
        img,
        shot,
        ids,
        XY,
        uv,
        {k: targets[k][2] for k in ids},
        {k: targets[k][3] for k in ids},
        float(radius_m),
        np.array([d[:2] for d in distractors], np.float64).reshape(-1, 2),
    )
