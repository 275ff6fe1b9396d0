"""A preview picture of the model for the project report: two oblique views.

A small software renderer with OpenCV, no GPU: orthographic axonometric views from the
south-west and the north-east (so every wall of a box is seen once), 30 degrees above the
horizon.

- Each surface is planar and the view is orthographic, so the map from texture pixels to
  picture pixels is affine: it is fitted exactly from the surface's vertices (their uv and
  their projection) and applied with ``cv2.warpAffine`` (after an area-average reduction
  of the texture to about the picture's scale, so nothing aliases).
- Back faces are culled (``normal . view <= 0``); hidden surfaces are removed with a
  depth buffer (for a plane in an orthographic view, depth is affine in picture
  coordinates), and outline edges are depth-tested too, so concave footprints and
  gables above a flat roof come out right.
- Mild Lambert shading so walls at different angles stay apart; wall outlines and the
  facade id at each wall's centre; everything rendered at 2x and reduced (anti-aliasing).

Picture coordinates only: this module writes a PNG, it measures nothing.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from rectify.atomic import write_bytes_atomic

UP = np.array([0.0, 0.0, 1.0])
#: (label, azimuth of the camera seen from the building, degrees from north clockwise)
VIEWS = (("view from the south-west", 225.0), ("view from the north-east", 45.0))
ELEVATION_DEG = 30.0
_LIGHT = np.array([-0.4, -0.7, 0.6]) / np.linalg.norm([-0.4, -0.7, 0.6])


def view_axes(azimuth_deg: float, elevation_deg: float):
    """(to_camera, right, screen_up) unit vectors in site (E, N, Z)."""
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    c = np.array([math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)])
    right = np.cross(-c, UP)
    right /= np.linalg.norm(right)
    return c, right, np.cross(right, -c)


def _edges(surfaces) -> list[np.ndarray]:
    """Outline edges of a group of surfaces: edges used by exactly one triangle."""
    count: dict = {}
    for s in surfaces:
        for t in s.triangles:
            v = s.vertices[t]
            for m in range(3):
                a, b = tuple(np.round(v[m], 6)), tuple(np.round(v[(m + 1) % 3], 6))
                k = (a, b) if a < b else (b, a)
                count[k] = count.get(k, 0) + 1
    return [np.array(k) for k, n in count.items() if n == 1]


def render_view(
    model,
    azimuth_deg: float,
    size: tuple[int, int],
    elevation_deg: float = ELEVATION_DEG,
    scale: float | None = None,
    label: str = "",
) -> np.ndarray:
    """One axonometric view, (h, w, 3) uint8 BGR on white.

    size : (width, height) pixels; scale : pixels per metre (default: fit the model).
    """
    W, H = size
    ss = 2  # supersampling
    c, right, sup = view_axes(azimuth_deg, elevation_deg)
    allv = np.vstack([s.vertices for s in model.surfaces]) - model.origin
    proj = np.column_stack([allv @ right, allv @ sup])
    lo, hi = proj.min(axis=0), proj.max(axis=0)
    margin = 0.08
    if scale is None:
        scale = min(
            W * (1 - 2 * margin) / max(hi[0] - lo[0], 1e-9), H * (1 - 2 * margin - 0.06) / max(hi[1] - lo[1], 1e-9)
        )
    centre = (lo + hi) / 2
    s2 = scale * ss

    def to_px(P):
        P = np.asarray(P, float).reshape(-1, 3) - model.origin
        x, y = P @ right, P @ sup
        return np.column_stack([(x - centre[0]) * s2 + W * ss / 2, (centre[1] - y) * s2 + H * ss / 2 + 0.03 * H * ss])

    canvas = np.full((H * ss, W * ss, 3), 255, np.uint8)
    zbuf = np.full((H * ss, W * ss), -np.inf, np.float32)  # depth towards the camera, metres
    visible = [s for s in model.surfaces if float(s.normal @ c) > 1e-6]
    for s in visible:
        _paint_surface(canvas, zbuf, s, to_px(s.vertices), c, model)
    groups: dict = {}
    for s in visible:
        groups.setdefault(s.group, []).append(s)
    _draw_edges(canvas, zbuf, groups, to_px, c, model.origin, 4.0 / s2, ss)
    for group, surfaces in groups.items():
        if surfaces[0].kind == "roof":
            continue
        area = sum(s.area_m2 for s in surfaces)
        cen = sum(s.vertices.mean(axis=0) * s.area_m2 for s in surfaces) / max(area, 1e-12)
        _text(canvas, str(group), to_px(cen)[0], 0.6 * ss)
    if label:
        _text(canvas, label, (W * ss / 2, 0.05 * H * ss), 0.7 * ss)
    return cv2.resize(canvas, (W, H), interpolation=cv2.INTER_AREA)


def _paint_surface(canvas: np.ndarray, zbuf: np.ndarray, s, px: np.ndarray, c: np.ndarray, model) -> None:
    """Fill surface ``s`` (picture vertices px (N, 2), supersampled) into ``canvas`` where it
    is nearer than ``zbuf`` (updated): its texture warped affinely, or the model's grey, shaded."""
    H2, W2 = canvas.shape[:2]
    shade = 0.78 + 0.22 * max(0.0, float(s.normal @ _LIGHT))
    mask = np.zeros(canvas.shape[:2], np.uint8)
    cv2.fillPoly(mask, [np.round(px[t] * 16).astype(np.int32) for t in s.triangles], 255, lineType=cv2.LINE_8, shift=4)
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return
    # orthographic view of a plane: depth is affine in picture coordinates
    coef = np.linalg.lstsq(np.column_stack([px, np.ones(len(px))]), (s.vertices - model.origin) @ c, rcond=None)[0]
    depth = (coef[0] * xs + coef[1] * ys + coef[2]).astype(np.float32)
    near = depth > zbuf[ys, xs]
    ys, xs = ys[near], xs[near]
    zbuf[ys, xs] = depth[near]
    if s.texture is not None:
        img = s.texture.image
        w, h = s.texture.size
        src = np.column_stack([s.uv * [w, h], np.ones(len(px))])  # texel corners
        A = np.linalg.lstsq(src, px, rcond=None)[0].T  # (2, 3): texels -> picture
        k = float(np.linalg.svd(A[:, :2], compute_uv=False).max())  # picture px per texel
        if k < 0.5:  # reduce the texture first: warpAffine would alias
            f = max(k * 1.5, 1.0 / max(w, h))
            nw, nh = max(1, int(round(w * f))), max(1, int(round(h * f)))
            img = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)
            A = A @ np.diag([w / nw, h / nh, 1.0])
        # warpAffine maps pixel centres: picture = A (texel centre + 0.5) -> shift by 0.5 px
        M = A.copy()
        M[:, 2] += A[:, :2] @ [0.5, 0.5] - 0.5
        warped = cv2.warpAffine(img, M, (W2, H2), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        canvas[ys, xs] = (warped[ys, xs].astype(np.float32) * shade).astype(np.uint8)
    else:
        canvas[ys, xs] = (np.array(model.grey_bgr, np.float32) * shade).astype(np.uint8)


def _draw_edges(
    canvas: np.ndarray, zbuf: np.ndarray, groups: dict, to_px, c: np.ndarray, origin: np.ndarray, tol: float, ss: int
) -> None:
    """The outline edges of each wall group, only where visible: ``tol`` metres of depth
    keep edges shared with a nearer surface visible; ss = supersampling (line width)."""
    H2, W2 = canvas.shape[:2]
    for _group, surfaces in groups.items():
        for e in _edges(surfaces):
            a, b = to_px(e)
            n = max(2, int(np.hypot(*(b - a))) + 1)
            t = np.linspace(0.0, 1.0, n)[:, None]
            pts = a + t * (b - a)
            d = ((e[0] - origin) @ c) * (1 - t[:, 0]) + ((e[1] - origin) @ c) * t[:, 0]
            ix = np.clip(np.round(pts).astype(int), 0, [W2 - 1, H2 - 1])
            seen = d >= zbuf[ix[:, 1], ix[:, 0]] - tol
            # draw the visible runs only (hidden edges stay hidden)
            edges = np.flatnonzero(np.diff(np.r_[0, seen.astype(np.int8), 0]))
            for r0, r1 in zip(edges[::2], edges[1::2]):
                run = np.round(pts[r0 : max(r1, r0 + 2)] * 16).astype(np.int32)
                cv2.polylines(canvas, [run], False, (60, 60, 60), ss, cv2.LINE_AA, shift=4)


def _text(img, text, centre, scale):
    font = cv2.FONT_HERSHEY_SIMPLEX
    th = max(1, int(round(scale * 2)))
    (tw, tht), _ = cv2.getTextSize(text, font, scale, th)
    org = (int(centre[0] - tw / 2), int(centre[1] + tht / 2))
    cv2.putText(img, text, org, font, scale, (255, 255, 255), th + 3 * int(scale), cv2.LINE_AA)
    cv2.putText(img, text, org, font, scale, (20, 20, 20), th, cv2.LINE_AA)


def render_preview(model, width: int = 1600) -> np.ndarray:
    """Two oblique views side by side (south-west, north-east), same scale: (h, width, 3) BGR."""
    half = width // 2
    # a common scale: fit the larger of the two views into its panel
    spans = []
    for _, az in VIEWS:
        c, right, sup = view_axes(az, ELEVATION_DEG)
        v = np.vstack([s.vertices for s in model.surfaces]) - model.origin
        p = np.column_stack([v @ right, v @ sup])
        spans.append(p.max(axis=0) - p.min(axis=0))
    span = np.max(spans, axis=0)
    height = int(min(max(240, round(half * span[1] / max(span[0], 1e-9) * 1.2)), 2 * half))
    scale = min(half * 0.84 / max(span[0], 1e-9), height * 0.78 / max(span[1], 1e-9))
    panels = [render_view(model, az, (half, height), scale=scale, label=label) for label, az in VIEWS]
    return np.hstack(panels)


def export_preview(model, path, width: int = 1600) -> list[str]:
    """Write the preview PNG at ``path`` (atomically); return [path]."""
    ok, buf = cv2.imencode(".png", render_preview(model, width))
    if not ok:
        raise RuntimeError("cv2.imencode failed for the preview")
    return [write_bytes_atomic(path, buf.tobytes())]
