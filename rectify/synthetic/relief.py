"""A synthetic facade with relief (part of :mod:`rectify.synthetic`): balconies standing
proud of the wall, window reveals recessed into it, survey targets on the wall and on the
balcony fronts; its exact mesh, a sampled coloured point cloud, and photos of it rendered
by ray casting through a posed Brown camera.

Frame: the facade frame of :mod:`rectify.spatial.pose`: X right, Y up, Z off the wall plane
(Z = 0) towards the viewer. The scene is a set of axis-aligned rectangles, so every ray is
cut with every rectangle exactly (no mesh, no rasteriser: an independent reference for
:mod:`rectify.ortho`). Faces facing +Z (wall, window panes, balcony fronts) carry the
facade texture at their (X, Y), so a target at (X, Y) on a balcony front is painted at
(X, Y) and really stands at Z = the balcony's depth; side faces carry a darker copy.

:func:`facade_to_world` places the frame in a survey system (E, N, H) for tests with 3D
control, as a total station would measure it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import CameraError
from rectify.spatial.facade_plane import FacadePlane
from rectify.synthetic.shot import SyntheticShot, make_camera, undistort_grid
from rectify.synthetic.texture import FacadeTexture, facade_texture

__all__ = ["Rect", "ReliefScene", "relief_scene", "relief_shot", "facade_to_world", "world_plane", "relief_planes"]

BACKGROUND_BGR = (200, 190, 170)


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle: ``axis`` (0, 1, 2 = its normal is X, Y or Z) at coordinate
    ``c``; bounds ``lo``, ``hi`` on the other two axes in increasing axis order; ``sign`` of
    the outward normal."""

    axis: int
    c: float
    lo: tuple[float, float]
    hi: tuple[float, float]
    sign: int = 1

    @property
    def others(self) -> tuple[int, int]:
        a, b = (a for a in range(3) if a != self.axis)
        return a, b

    def corners(self) -> np.ndarray:
        """(4, 3) corners, counter-clockwise seen from the outward side."""
        a, b = self.others
        out = np.zeros((4, 3))
        out[:, self.axis] = self.c
        quad = [(0, 0), (1, 0), (1, 1), (0, 1)]
        for k, (i, j) in enumerate(quad):
            out[k, a] = (self.lo[0], self.hi[0])[i]
            out[k, b] = (self.lo[1], self.hi[1])[j]
        n = np.zeros(3)
        n[self.axis] = self.sign
        e1, e2 = out[1] - out[0], out[3] - out[0]
        if np.cross(e1, e2) @ n < 0:
            out = out[::-1].copy()
        return out

    @property
    def area(self) -> float:
        return (self.hi[0] - self.lo[0]) * (self.hi[1] - self.lo[1])


def _box_faces(x0, y0, x1, y1, z0, z1, outward: bool) -> list[Rect]:
    """The faces of a box seen from outside (``outward``: a balcony) or the inside of a
    recess open towards +Z (a window reveal: pane at z0, jambs, sill, head)."""
    s = 1 if outward else -1
    faces = [
        Rect(0, x0, (y0, z0), (y1, z1), -s),
        Rect(0, x1, (y0, z0), (y1, z1), s),
        Rect(1, y0, (x0, z0), (x1, z1), -s),
        Rect(1, y1, (x0, z0), (x1, z1), s),
    ]
    faces.append(Rect(2, z1, (x0, y0), (x1, y1), 1) if outward else Rect(2, z0, (x0, y0), (x1, y1), 1))
    return faces


@dataclass(frozen=True, eq=False)
class ReliefScene:
    """The facade with relief.

    width_m, height_m : wall extent [0, W] x [0, H] at Z = 0
    windows : list of (x0, y0, x1, y1, depth) recesses (depth > 0 metres into the wall)
    balconies : list of (x0, y0, x1, y1, depth) boxes (depth > 0 metres proud)
    targets : dict id -> (X, Y, Z) metres, target centres (Z = 0 wall, Z = depth on a front)
    texture : FacadeTexture over [0, W] x [0, H]
    """

    width_m: float
    height_m: float
    windows: tuple
    balconies: tuple
    targets: dict
    texture: FacadeTexture
    rects: tuple = field(default=())

    def __post_init__(self):
        rects = [Rect(*r) if not isinstance(r, Rect) else r for r in self.rects]
        if not rects:
            for x0, y0, x1, y1, d in self.windows:
                rects += _box_faces(x0, y0, x1, y1, -d, 0.0, outward=False)
            for x0, y0, x1, y1, d in self.balconies:
                rects += _box_faces(x0, y0, x1, y1, 0.0, d, outward=True)
            rects += self._wall_cells()
        object.__setattr__(self, "rects", tuple(rects))

    def _holes(self):
        return [(x0, y0, x1, y1) for x0, y0, x1, y1, _ in tuple(self.windows) + tuple(self.balconies)]

    def _wall_cells(self) -> list[Rect]:
        xs = sorted({0.0, self.width_m, *[v for h in self._holes() for v in (h[0], h[2])]})
        ys = sorted({0.0, self.height_m, *[v for h in self._holes() for v in (h[1], h[3])]})
        cells = []
        for xa, xb in zip(xs[:-1], xs[1:]):
            for ya, yb in zip(ys[:-1], ys[1:]):
                cx, cy = 0.5 * (xa + xb), 0.5 * (ya + yb)
                if not any(h[0] < cx < h[2] and h[1] < cy < h[3] for h in self._holes()):
                    cells.append(Rect(2, 0.0, (xa, ya), (xb, yb), 1))
        return cells

    # ------------------------------------------------------------------ truth
    def target_xyz(self, ids=None) -> np.ndarray:
        ids = list(self.targets) if ids is None else list(ids)
        return np.array([self.targets[i] for i in ids], np.float64).reshape(-1, 3)

    def surface_z(self, XY) -> np.ndarray:
        """(N,) Z of the surface seen orthogonally (from +Z) at facade XY; NaN off the facade."""
        XY = np.asarray(XY, np.float64).reshape(-1, 2)
        Z = np.where(
            (XY[:, 0] >= 0) & (XY[:, 0] <= self.width_m) & (XY[:, 1] >= 0) & (XY[:, 1] <= self.height_m), 0.0, np.nan
        )
        for x0, y0, x1, y1, d in self.windows:
            Z[(XY[:, 0] > x0) & (XY[:, 0] < x1) & (XY[:, 1] > y0) & (XY[:, 1] < y1)] = -d
        for x0, y0, x1, y1, d in self.balconies:
            inside = (XY[:, 0] >= x0) & (XY[:, 0] <= x1) & (XY[:, 1] >= y0) & (XY[:, 1] <= y1)
            Z[inside] = d
        return Z

    def mesh(self, cell_m: float | None = None):
        """trimesh.Trimesh of all faces, facade frame: two triangles per rectangle, or with
        ``cell_m`` each rectangle cut into a grid of cells of at most that size (a dense mesh
        like a photogrammetric one, e.g. 5 M faces at 7 mm)."""
        import trimesh  # heavy optional import, only where a mesh is built

        if cell_m is None:
            V = np.concatenate([r.corners() for r in self.rects])
            base = 4 * np.arange(len(self.rects))[:, None]
            F = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]])
            return trimesh.Trimesh(vertices=V, faces=F, process=False)
        Vs, Fs, n0 = [], [], 0
        for r in self.rects:
            c = r.corners()
            na = max(1, int(np.ceil(np.linalg.norm(c[1] - c[0]) / cell_m)))
            nb = max(1, int(np.ceil(np.linalg.norm(c[3] - c[0]) / cell_m)))
            a, b = np.meshgrid(np.linspace(0, 1, na + 1), np.linspace(0, 1, nb + 1), indexing="ij")
            V = c[0] + a.reshape(-1, 1) * (c[1] - c[0]) + b.reshape(-1, 1) * (c[3] - c[0])
            i, j = np.meshgrid(np.arange(na), np.arange(nb), indexing="ij")
            q = (i * (nb + 1) + j).ravel()
            F = np.concatenate([np.stack([q, q + nb + 1, q + nb + 2], 1), np.stack([q, q + nb + 2, q + 1], 1)])
            Vs.append(V)
            Fs.append(F + n0)
            n0 += len(V)
        return trimesh.Trimesh(vertices=np.concatenate(Vs), faces=np.concatenate(Fs), process=False)

    # ------------------------------------------------------------------ colour
    def shade(self, P: np.ndarray, axis: np.ndarray) -> np.ndarray:
        """(N, 3) float32 BGR of surface points P (N, 3) on faces with normal ``axis`` (N,)."""
        X, Y, Z = P[:, 0].copy(), P[:, 1].copy(), P[:, 2]
        X[axis == 0] += Z[axis == 0]
        Y[axis == 1] += Z[axis == 1]
        t = self.texture
        cr = t.xy_to_px(np.stack([X, Y], axis=1)).astype(np.float32)
        n, width = len(cr), 4096  # cv2.remap wants fewer than 32767 rows
        pad = np.zeros(((-n) % width, 2), np.float32)
        m = np.concatenate([cr, pad]).reshape(-1, width, 2)
        out = (
            cv2.remap(t.image, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            .reshape(-1, 3)[:n]
            .astype(np.float32)
        )
        out[axis == 0] *= 0.6
        out[axis == 1] *= 0.8
        return out

    # ------------------------------------------------------------------ rays
    def cast(
        self, C: np.ndarray, d: np.ndarray, uu: np.ndarray | None = None, boxes: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rays from C (3,) along d (N, 3) -> (t (N,) inf for a miss, hit point (N, 3), axis (N,)).

        uu, boxes : optional undistorted pixels (N, 2) of the rays and each rectangle's
        (u0, v0, u1, v1) bounding box in them: rays outside a box skip that rectangle."""
        n = len(d)
        best = np.full(n, np.inf)
        axis = np.full(n, -1, np.int8)
        if uu is not None:
            vmin, vmax = float(uu[:, 1].min()), float(uu[:, 1].max())
        with np.errstate(divide="ignore", invalid="ignore"):
            for k, r in enumerate(self.rects):
                idx: slice | np.ndarray = slice(None)
                if boxes is not None and uu is not None:  # culling needs both; it only saves time
                    u0, v0, u1, v1 = boxes[k]
                    if v1 < vmin or v0 > vmax:
                        continue
                    idx = np.flatnonzero((uu[:, 0] >= u0) & (uu[:, 0] <= u1) & (uu[:, 1] >= v0) & (uu[:, 1] <= v1))
                    if not len(idx):
                        continue
                a, b = r.others
                dd = d[idx]
                t = (r.c - C[r.axis]) / dd[:, r.axis]
                pa = C[a] + t * dd[:, a]
                pb = C[b] + t * dd[:, b]
                hit = (
                    (t > 1e-9) & (t < best[idx]) & (pa >= r.lo[0]) & (pa <= r.hi[0]) & (pb >= r.lo[1]) & (pb <= r.hi[1])
                )
                sel = np.arange(n)[idx][hit]
                best[sel] = t[hit]
                axis[sel] = r.axis
        P = C + np.where(np.isfinite(best), best, 0.0)[:, None] * d
        return best, P, axis

    def _boxes(self, shot: SyntheticShot) -> np.ndarray | None:
        """(R, 4) undistorted-pixel bounding boxes of the rectangles (2 px margin), or None
        when a corner is behind the camera (then nothing is culled)."""
        corners = np.concatenate([r.corners() for r in self.rects])
        uu, front = shot.project_undistorted(corners)
        if not front.all():
            return None
        uu = uu.reshape(-1, 4, 2)
        return np.concatenate([uu.min(axis=1) - 2.0, uu.max(axis=1) + 2.0], axis=1)

    def render(self, shot: SyntheticShot, supersample: int = 2, max_rays: int = 1 << 16) -> np.ndarray:
        """(h, w, 3) uint8 BGR photo of the scene through ``shot`` (its camera with distortion);
        each pixel averages supersample² rays; rays that miss see a uniform background."""
        cam = shot.camera
        if not isinstance(cam, BrownCamera):  # the rays need its skew, lens validity and has_distortion
            raise CameraError(f"a relief scene renders through a BrownCamera, got {type(cam).__name__}")
        s = int(supersample)
        w, h = int(cam.width), int(cam.height)
        offs = (np.arange(s) + 0.5) / s - 0.5
        us = (np.arange(w)[:, None] + offs[None, :]).ravel()
        rows_per = max(1, max_rays // (w * s * s))
        out = np.empty((h, w, 3), np.uint8)
        bg = np.array(BACKGROUND_BGR, np.float32)
        boxes = self._boxes(shot)
        undistort = _undistortion_spline(cam, us, (np.arange(h)[:, None] + offs[None, :]).ravel())
        R = shot.R
        for r0 in range(0, h, rows_per):
            r1 = min(h, r0 + rows_per)
            vs = (np.arange(r0, r1)[:, None] + offs[None, :]).ravel()
            uu, ok = undistort(vs)
            y = (uu[:, 1] - cam.cy) / cam.fy
            x = (uu[:, 0] - cam.cx - cam.skew * y) / cam.fx
            d = np.stack([x * R[0, i] + y * R[1, i] + R[2, i] for i in range(3)], axis=1)
            t, P, axis = self.cast(shot.C, d, np.where(ok[:, None], uu, -1e9), boxes)
            col = np.broadcast_to(bg, (len(t), 3)).copy()
            hit = np.isfinite(t) & ok
            if hit.any():
                col[hit] = self.shade(P[hit], axis[hit])
            blk = col.reshape(r1 - r0, s, w, s, 3).mean(axis=(1, 3))
            out[r0:r1] = np.clip(np.rint(blk), 0, 255).astype(np.uint8)
        return out

    # ------------------------------------------------------------------ point cloud
    def sample_cloud(self, n: int, seed: int = 0, visible_from_front: bool = True):
        """(XYZ (n, 3) float64, rgb (n, 3) uint8) sampled uniformly by area over the faces (a
        scan from the street: faces whose outward normal points to -Z are left out)."""
        rng = np.random.default_rng(seed)
        rects = [r for r in self.rects if not (visible_from_front and r.axis == 2 and r.sign < 0)]
        area = np.array([r.area for r in rects])
        k = rng.choice(len(rects), size=n, p=area / area.sum())
        P = np.empty((n, 3))
        ax = np.empty(n, np.int8)
        for i, r in enumerate(rects):
            m = k == i
            cnt = int(m.sum())
            if not cnt:
                continue
            a, b = r.others
            P[m, r.axis] = r.c
            P[m, a] = rng.uniform(r.lo[0], r.hi[0], cnt)
            P[m, b] = rng.uniform(r.lo[1], r.hi[1], cnt)
            ax[m] = r.axis
        bgr = self.shade(P, ax)
        rgb = np.clip(np.rint(bgr[:, ::-1]), 0, 255).astype(np.uint8)
        return P, rgb


def _undistortion_spline(cam: BrownCamera, us: np.ndarray, vs_all: np.ndarray, step: int = 8):
    """A function vs -> (undistorted pixels of the grid us x vs (N, 2), ok (N,)): the verified
    undistortion on every ``step``-th node of the full sample grid, a bicubic spline of the
    correction in between (within ~1e-6 px, see :func:`rectify.synthetic.shot.undistort_grid`)."""
    from scipy.interpolate import RectBivariateSpline  # scipy: only for rendering

    if not cam.has_distortion:

        def identity(vs):
            uu, vv = np.meshgrid(us, vs)
            return np.stack([uu.ravel(), vv.ravel()], axis=1), np.ones(uu.size, bool)

        return identity
    iu = np.unique(np.r_[np.arange(0, len(us), step), len(us) - 1])
    iv = np.unique(np.r_[np.arange(0, len(vs_all), step), len(vs_all) - 1])
    nodes, ok = undistort_grid(cam, us[iu], vs_all[iv], step=1)
    cu, cv_ = np.meshgrid(us[iu], vs_all[iv])
    corr = np.where(ok[:, None], nodes - np.stack([cu.ravel(), cv_.ravel()], axis=1), np.nan)
    corr = corr.reshape(len(iv), len(iu), 2)
    bad = ~np.isfinite(corr).all(axis=2)
    splines = [RectBivariateSpline(vs_all[iv], us[iu], np.nan_to_num(corr[..., k])) for k in range(2)]
    bad_spline = RectBivariateSpline(vs_all[iv], us[iu], bad.astype(float), kx=1, ky=1)

    def undistort(vs):
        uu, vv = np.meshgrid(us, vs)
        out = np.stack([uu.ravel() + splines[0](vs, us).ravel(), vv.ravel() + splines[1](vs, us).ravel()], axis=1)
        good = bad_spline(vs, us).ravel() == 0
        return out, good & cam.valid_undistorted(out)

    return undistort


def relief_scene(
    width_m: float = 8.0, height_m: float = 6.0, px_per_m: float = 200.0, seed: int = 0, target_radius_m: float = 0.08
) -> ReliefScene:
    """The standard test facade: 8 x 6 m, four windows with 0.2-0.3 m reveals, two balconies
    0.5 and 1.0 m proud, 10 wall targets and 2 targets on each balcony front."""
    windows = (
        (1.0, 3.6, 2.2, 5.2, 0.25),
        (5.8, 3.6, 7.0, 5.2, 0.3),
        (1.0, 0.9, 2.2, 2.3, 0.2),
        (5.8, 0.9, 7.0, 2.3, 0.25),
    )
    balconies = ((2.9, 3.2, 5.1, 4.4, 0.5), (2.9, 0.6, 5.1, 1.8, 1.0))
    targets = {
        "W1": (0.4, 0.4, 0.0),
        "W2": (4.0, 0.3, 0.0),
        "W3": (7.6, 0.4, 0.0),
        "W4": (0.4, 3.0, 0.0),
        "W5": (7.6, 3.0, 0.0),
        "W6": (0.4, 5.6, 0.0),
        "W7": (4.0, 5.6, 0.0),
        "W8": (7.6, 5.6, 0.0),
        "W9": (4.0, 2.5, 0.0),
        "W10": (2.6, 2.9, 0.0),
        "B1": (3.4, 3.8, 0.5),
        "B2": (4.6, 3.8, 0.5),
        "B3": (3.4, 1.2, 1.0),
        "B4": (4.6, 1.2, 1.0),
    }
    tex = facade_texture(
        width_m,
        height_m,
        px_per_m=px_per_m,
        seed=seed,
        targets={k: v[:2] for k, v in targets.items()},
        target_radius_m=target_radius_m,
        labels=False,
    )
    return ReliefScene(width_m, height_m, windows, balconies, targets, tex)


def world_plane(azimuth_deg: float = 30.0, origin=(1000.0, 2000.0, 50.0)) -> FacadePlane:
    """A vertical facade plane in a survey system: X runs at ``azimuth_deg`` from East towards
    North, Y is up, the normal (Z) is horizontal, towards the street."""
    a = np.radians(azimuth_deg)
    x = np.array([np.cos(a), np.sin(a), 0.0])
    y = np.array([0.0, 0.0, 1.0])
    return FacadePlane(np.asarray(origin, float), x, y, np.cross(x, y))


def facade_to_world(XYZ, plane: FacadePlane) -> np.ndarray:
    """(N, 3) facade frame metres -> (N, 3) E, N, H of the plane's survey system."""
    P = np.asarray(XYZ, np.float64).reshape(-1, 3)
    return plane.to_world(P[:, :2], P[:, 2])


def relief_shot(
    distortion: str = "moderate", C=(2.0, 1.7, 10.0), target=(4.0, 3.0), size=(1600, 1200), f_px: float = 1500.0
) -> SyntheticShot:
    """The standard camera for :func:`relief_scene`: 1600 x 1200 px, f = 1500 px, 10 m in front
    of the wall, left of and below the centre, looking at the facade's middle (about 16 deg
    off square), Brown distortion ``distortion`` (a key of ``DISTORTIONS``)."""
    cam = make_camera(size[0], size[1], f_px, distortion=distortion, name=f"synthetic-{distortion}")
    return SyntheticShot.look_at(cam, C, target)


def relief_planes(scene: ReliefScene, origin=(0.0, 0.0)) -> dict:
    """The scene's stepped parts as a GeoJSON FeatureCollection (``--planes``): each balcony
    front (depth > 0) and window pane (depth < 0) a rectangle with its ``depth_m``, in the
    frame whose origin is the scene's (X, Y) ``origin`` (a facade frame fitted to E, N, H has
    its origin at the leftmost and lowest wall point)."""
    feats = []
    ox, oy = (float(v) for v in origin)
    for kind, boxes, sign in (("B", scene.balconies, 1.0), ("R", scene.windows, -1.0)):
        for k, (x0, y0, x1, y1, d) in enumerate(boxes, 1):
            x0, x1, y0, y1 = x0 - ox, x1 - ox, y0 - oy, y1 - oy
            ring = [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]
            feats.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Polygon", "coordinates": [ring]},
                    "properties": {"id": f"{kind}{k}", "depth_m": sign * d},
                }
            )
    return {"type": "FeatureCollection", "features": feats}
