"""A synthetic round tower or spire (part of :mod:`rectify.synthetic`): a vertical cylinder
(or cone) in a survey system (E, N, H), painted with a facade texture in *developed*
coordinates, survey targets on it, and photos of it rendered by ray casting through a
posed Brown camera.

Ground truth, independent of :mod:`rectify.surface`: each ray is cut with the surface in
closed form (the quadratic of a cone about a vertical axis; a cylinder is the cone with
slope 0), the hit point's angle about the axis and height give its developed position
(X = r theta on a cylinder, the sector of a cone's development), and the texture is read
there. Angles count counter-clockwise seen from above from the zero azimuth
(``zero_azimuth_deg``, clockwise from north as a surveyor's), so X runs to the right as
seen from outside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rectify.camera import BrownCamera
from rectify.synthetic.shot import _axes_from_direction, make_camera, undistort_grid
from rectify.synthetic.texture import FacadeTexture, facade_texture

__all__ = ["TowerScene", "tower_scene", "tower_camera"]

BACKGROUND_BGR = (205, 195, 180)


@dataclass(frozen=True, eq=False)
class TowerScene:
    """A textured cylinder or cone about a vertical axis.

    centre : (E, N) of the axis, metres; base_h : H of the texture's bottom edge (Y = 0)
    radius : at H = base_h, metres; slope : d(radius)/dH (0: a cylinder; < 0: a spire)
    zero_azimuth_deg : azimuth (clockwise from north) of theta = 0
    texture : FacadeTexture in developed metres, placed at X = x0 + its X
    x0 : developed X of the texture's left edge, metres
    """

    centre: tuple[float, float]
    base_h: float
    radius: float
    slope: float
    zero_azimuth_deg: float
    texture: FacadeTexture
    x0: float

    # ------------------------------------------------------------------ geometry
    def _zero(self) -> tuple[np.ndarray, np.ndarray]:
        A = math.radians(self.zero_azimuth_deg)
        z0 = np.array([math.sin(A), math.cos(A), 0.0])
        return z0, np.cross([0.0, 0.0, 1.0], z0)

    def developed_of(self, theta, h) -> np.ndarray:
        """(N, 2) developed metres of angles theta (radians) and heights h above base_h."""
        theta, h = np.asarray(theta, float), np.asarray(h, float)
        k = self.slope
        if k == 0.0:
            return np.column_stack([self.radius * theta, h])
        cphi, sphi = 1.0 / math.hypot(1.0, k), abs(k) / math.hypot(1.0, k)
        h_apex = -self.radius / k
        slant = (h - h_apex) / cphi
        psi = theta * sphi
        return np.column_stack([np.abs(slant) * np.sin(psi), h_apex + slant * np.cos(psi)])

    def world_of(self, XY) -> np.ndarray:
        """(N, 3) E, N, H of (N, 2) developed metres (inverse of :meth:`developed_of`)."""
        XY = np.asarray(XY, float).reshape(-1, 2)
        k = self.slope
        if k == 0.0:
            theta, h = XY[:, 0] / self.radius, XY[:, 1]
        else:
            cphi, sphi = 1.0 / math.hypot(1.0, k), abs(k) / math.hypot(1.0, k)
            h_apex = -self.radius / k
            sign = 1.0 if k > 0 else -1.0
            dx, dy = XY[:, 0], XY[:, 1] - h_apex
            theta = np.arctan2(dx, sign * dy) / sphi
            h = h_apex + sign * np.hypot(dx, dy) * cphi
        rho = self.radius + k * h
        z0, b0 = self._zero()
        radial = np.cos(theta)[:, None] * z0 + np.sin(theta)[:, None] * b0
        return np.array([*self.centre, self.base_h]) + rho[:, None] * radial + h[:, None] * np.array([0, 0, 1.0])

    def target_developed(self) -> dict[str, tuple[float, float]]:
        """Target id -> developed (X, Y) metres."""
        return {i: (self.x0 + x, y) for i, (x, y) in self.texture.targets.items()}

    def target_enh(self) -> dict[str, np.ndarray]:
        """Target id -> (3,) E, N, H metres of its centre on the surface."""
        dev = self.target_developed()
        P = self.world_of(np.array(list(dev.values())))
        return dict(zip(dev, P))

    def cast(self, C: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rays from C (3,) along d (N, 3): (developed XY (N, 2), hit (N,) bool); the first hit."""
        k, r0 = self.slope, self.radius
        w0 = np.asarray(C, float) - np.array([*self.centre, self.base_h])
        h0 = w0[2]
        rho0 = r0 + k * h0
        A = d[:, 0] ** 2 + d[:, 1] ** 2 - (k * d[:, 2]) ** 2
        B = 2 * (w0[0] * d[:, 0] + w0[1] * d[:, 1] - k * d[:, 2] * rho0)
        Cc = w0[0] ** 2 + w0[1] ** 2 - rho0**2
        with np.errstate(invalid="ignore", divide="ignore"):
            q = np.sqrt(B * B - 4 * A * Cc)
            t = np.stack([(-B - q) / (2 * A), (-B + q) / (2 * A)], axis=1)
            t[~((t > 0) & (rho0 + k * d[:, 2:3] * t >= 0))] = np.inf
        tt = t.min(axis=1)
        hit = np.isfinite(tt)
        P = w0 + np.where(hit, tt, 0.0)[:, None] * d
        z0, b0 = self._zero()
        theta = np.arctan2(P @ b0, P @ z0)
        return self.developed_of(theta, P[:, 2]), hit

    def render(self, camera: BrownCamera, R, C, supersample: int = 2, rows: int = 64) -> np.ndarray:
        """(h, w, 3) uint8 BGR photo through ``camera`` at world->camera rotation R (3, 3) and
        centre C (3,) E, N, H; each pixel averages supersample^2 rays."""
        s = int(supersample)
        w, h = camera.width, camera.height
        offs = (np.arange(s) + 0.5) / s - 0.5
        us = (np.arange(w)[:, None] + offs[None, :]).ravel()
        out = np.empty((h, w, 3), np.uint8)
        tex = self.texture
        R = np.asarray(R, float)
        for r0 in range(0, h, rows):
            r1 = min(h, r0 + rows)
            vs = (np.arange(r0, r1)[:, None] + offs[None, :]).ravel()
            uu, ok = undistort_grid(camera, us, vs)
            y = (uu[:, 1] - camera.cy) / camera.fy
            x = (uu[:, 0] - camera.cx - camera.skew * y) / camera.fx
            d = np.stack([x, y, np.ones_like(x)], axis=1) @ R
            XY, hit = self.cast(C, d)
            px = tex.xy_to_px(XY - [self.x0, 0.0])
            inside = hit & ok & (px[:, 0] >= 0) & (px[:, 0] <= tex.image.shape[1] - 1)
            inside &= (px[:, 1] >= 0) & (px[:, 1] <= tex.image.shape[0] - 1)
            col = np.broadcast_to(np.array(BACKGROUND_BGR, np.float32), (len(d), 3)).copy()
            if inside.any():
                col[inside] = _bilinear(tex.image, px[inside])
            blk = col.reshape(r1 - r0, s, w, s, 3).mean(axis=(1, 3))
            out[r0:r1] = np.clip(np.rint(blk), 0, 255).astype(np.uint8)
        return out


def _bilinear(image: np.ndarray, px: np.ndarray) -> np.ndarray:
    """(N, 3) float colours of ``image`` (H, W, 3) at (N, 2) pixel-centre positions inside it."""
    c0 = np.clip(np.floor(px[:, 0]).astype(int), 0, image.shape[1] - 2)
    r0 = np.clip(np.floor(px[:, 1]).astype(int), 0, image.shape[0] - 2)
    fc, fr = (px[:, 0] - c0)[:, None], (px[:, 1] - r0)[:, None]
    img = image
    top = img[r0, c0] * (1 - fc) + img[r0, c0 + 1] * fc
    bottom = img[r0 + 1, c0] * (1 - fc) + img[r0 + 1, c0 + 1] * fc
    return top * (1 - fr) + bottom * fr


def tower_scene(
    radius: float = 3.0,
    height: float = 6.0,
    slope: float = 0.0,
    arc_deg: float = 180.0,
    centre=(500.0, 800.0),
    base_h: float = 20.0,
    zero_azimuth_deg: float = 180.0,
    px_per_m: float = 150.0,
    targets: dict | None = None,
    seed: int = 3,
) -> TowerScene:
    """A tower of ``radius`` (at its foot) and ``height``, textured over ``arc_deg`` centred on
    the zero azimuth (default south, so the camera stands south), with a grid of targets over
    the middle half of the arc (``targets``: developed (X, Y) relative to the texture's left edge)."""
    width = math.radians(arc_deg) * radius
    if targets is None:
        xs = np.linspace(width / 4, 3 * width / 4, 5)
        ys = np.linspace(0.5, height - 0.5, 4)
        targets = {f"T{i}{j}": (float(x), float(y)) for i, x in enumerate(xs) for j, y in enumerate(ys)}
    tex = facade_texture(width, height, px_per_m=px_per_m, seed=seed, targets=targets, target_radius_m=0.08)
    return TowerScene(
        (float(centre[0]), float(centre[1])),
        float(base_h),
        float(radius),
        float(slope),
        float(zero_azimuth_deg),
        tex,
        -tex.width_m / 2,
    )


def tower_camera(
    scene: TowerScene,
    distance: float = 12.0,
    height: float = 1.6,
    size=(1600, 1200),
    f_px: float = 1400.0,
    distortion: str = "moderate",
    azimuth_offset_deg: float = 10.0,
) -> tuple[BrownCamera, np.ndarray, np.ndarray]:
    """(camera, R world->camera (3, 3), C (3,) E, N, H): a camera ``distance`` m from the axis
    in the zero azimuth turned by ``azimuth_offset_deg``, ``height`` m above the base, looking
    at the middle of the tower."""
    A = math.radians(scene.zero_azimuth_deg + azimuth_offset_deg)
    ctr = np.array([*scene.centre, scene.base_h])
    C = ctr + np.array([distance * math.sin(A), distance * math.cos(A), height])
    look = ctr + np.array([0.0, 0.0, scene.texture.height_m / 2]) - C
    cam = make_camera(size[0], size[1], f_px, distortion=distortion, name=f"synthetic-{distortion}")
    return cam, _axes_from_direction(look, up=(0.0, 0.0, 1.0)), C


def tower_points_csv(
    scene: TowerScene,
    camera: BrownCamera,
    R,
    C,
    *,
    noise_px: float = 0.2,
    noise_m: float = 0.002,
    check_every: int = 4,
    seed: int = 0,
    ids=None,
) -> str:
    """CSV text ``id,x_px,y_px,E,N,H,role`` of the targets ``ids`` (default all) that face the
    camera (within 80 deg): true photo pixels (Brown model) and E, N, H plus Gaussian noise;
    every ``check_every``-th point (from the second) is a check point."""
    rng = np.random.default_rng(seed)
    enh = scene.target_enh()
    ids = list(enh) if ids is None else list(ids)
    P = np.array([enh[i] for i in ids])
    # a surveyor marks only what the photo shows: targets facing the camera within 80 deg
    w = P - np.array([*scene.centre, scene.base_h])
    radial = np.column_stack([w[:, :2], np.zeros(len(w))])
    normal = radial / np.linalg.norm(radial, axis=1)[:, None] - [0.0, 0.0, scene.slope]
    view = np.asarray(C, float) - P
    cos = np.einsum("ij,ij->i", normal, view) / (np.linalg.norm(normal, axis=1) * np.linalg.norm(view, axis=1))
    keep = cos > math.cos(math.radians(80.0))
    ids, P = [i for i, k in zip(ids, keep) if k], P[keep]
    Pc = (P - np.asarray(C, float)) @ np.asarray(R, float).T
    uu = np.column_stack([camera.fx * Pc[:, 0] / Pc[:, 2] + camera.cx, camera.fy * Pc[:, 1] / Pc[:, 2] + camera.cy])
    uv = camera.distort(uu) + rng.normal(0.0, noise_px, uu.shape)
    P = P + rng.normal(0.0, noise_m, P.shape)
    lines = ["id,x_px,y_px,E,N,H,role"]
    for k, i in enumerate(ids):
        role = "check" if check_every and k % check_every == 1 else "control"
        lines.append(f"{i},{uv[k, 0]:.4f},{uv[k, 1]:.4f},{P[k, 0]:.5f},{P[k, 1]:.5f},{P[k, 2]:.5f},{role}")
    return "\n".join(lines) + "\n"
