"""Synthetic photos of a synthetic facade (part of :mod:`rectify.synthetic`): a posed
pinhole + Brown camera, the rendered photo, the exact homography, the exact ground
sample distance, control-point files and ready-made scenes.

Conventions (docs/ARCHITECTURE.md):

- facade (X, Y): metres, X right as seen from outside, Y up; the facade is the plane
  Z = 0 and the camera stands outside it, at Z > 0 (+Z points toward the camera).
- photo pixels (u, v): OpenCV, centre of the top-left pixel = (0, 0), distorted (raw
  sensor). Undistorted pixels: the same K without distortion.
- camera frame: OpenCV (x right, y down, z forward). ``R`` rotates facade -> camera,
  ``x_cam = R (X - C)``; ``rvec``/``tvec`` are the same pose for ``cv2.projectPoints``.

A rendered photo is sampled, not drawn: every photo pixel is integrated over a
``supersample x supersample`` grid of sub-pixel positions; each position is undistorted
(to round-off), turned into a ray, intersected with the facade and looked up in a
mip-mapped texture (:func:`rectify.synthetic.texture.facade_texture`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import cv2
import numpy as np

from rectify.atomic import write_text_atomic
from rectify.camera import BrownCamera
from rectify.errors import CameraError, PointsError, SettingsError
from rectify.formats.points_csv import points_csv_text as csv_text
from rectify.synthetic.texture import FacadeTexture, facade_texture

SKY_BGR = (235, 205, 160)
GROUND_BGR = (95, 105, 110)
#: Distortion presets for the scene builders (normalised Brown coefficients).
DISTORTIONS = {
    "none": {},
    "mild": {"k1": -0.06, "k2": 0.015, "p1": 2e-4, "p2": -1e-4},
    "moderate": {"k1": -0.2, "k2": 0.06, "p1": 5e-4, "p2": -3e-4},
    "strong": {"k1": -0.35, "k2": 0.15, "k3": -0.02, "p1": 1e-3, "p2": -8e-4},
}


# ====================================================================== camera and pose
def make_camera(
    width: int,
    height: int,
    fx: float,
    fy: float | None = None,
    cx: float | None = None,
    cy: float | None = None,
    distortion: str | dict = "none",
    name: str = "synthetic",
) -> BrownCamera:
    """A BrownCamera; ``distortion`` is a key of :data:`DISTORTIONS` or a dict of coefficients.
    The principal point defaults to the frame centre ((w-1)/2, (h-1)/2)."""
    coeffs = dict(DISTORTIONS[distortion]) if isinstance(distortion, str) else dict(distortion)
    return BrownCamera(
        width=int(width),
        height=int(height),
        fx=float(fx),
        fy=float(fy if fy is not None else fx),
        cx=float((width - 1) / 2 if cx is None else cx),
        cy=float((height - 1) / 2 if cy is None else cy),
        name=name,
        **coeffs,
    )


def _axes_from_direction(d, up=(0.0, 1.0, 0.0), roll_deg: float = 0.0) -> np.ndarray:
    """(3, 3) facade->camera rotation whose rows are the camera x (right), y (down), z (view)
    axes in facade coordinates; ``roll_deg`` turns x, y about z (x toward y)."""
    z = np.asarray(d, np.float64)
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise SettingsError("viewing direction is parallel to the up vector; give another up vector")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    a = math.radians(roll_deg)
    x, y = math.cos(a) * x + math.sin(a) * y, -math.sin(a) * x + math.cos(a) * y
    return np.stack([x, y, z])


def distortion_jacobian(cam, uv_u: np.ndarray, parts: bool = False):
    """(N, 2, 2) d(photo px)/d(undistorted px) of the Brown model (with k4 and skew);
    with ``parts`` the four (N,) entries j11, j12, j21, j22 instead."""
    g = lambda k: float(getattr(cam, k, 0.0) or 0.0)  # noqa: E731  duck-typed cameras
    fx, fy, cx, cy, sk = g("fx"), g("fy"), g("cx"), g("cy"), g("skew")
    k1, k2, k3, k4, p1, p2 = g("k1"), g("k2"), g("k3"), g("k4"), g("p1"), g("p2")
    y = (uv_u[:, 1] - cy) / fy
    x = (uv_u[:, 0] - cx - sk * y) / fx
    s = x * x + y * y
    R = 1 + s * (k1 + s * (k2 + s * (k3 + s * k4)))
    dR = k1 + s * (2 * k2 + s * (3 * k3 + s * 4 * k4))
    a = R + 2 * x * x * dR + 2 * p1 * y + 6 * p2 * x  # d x_d / d x
    b = 2 * x * y * dR + 2 * p1 * x + 2 * p2 * y  # d x_d / d y = d y_d / d x
    d = R + 2 * y * y * dR + 6 * p1 * y + 2 * p2 * x  # d y_d / d y
    # pixels: A Jn A^-1 with A = [[fx, sk], [0, fy]]
    j11 = a + sk * b / fx
    j12 = (fx * b + sk * d) / fy - (a + sk * b / fx) * sk / fy
    j21 = fy * b / fx
    j22 = d - fy * b / fx * sk / fy
    if parts:
        return j11, j12, j21, j22
    return np.stack([np.stack([j11, j12], -1), np.stack([j21, j22], -1)], -2)


def _newton_step(cam, x: np.ndarray, e: np.ndarray) -> np.ndarray:
    """(N, 2) Newton update J^-1 e for the residual e = distort(x) - uv."""
    j11, j12, j21, j22 = distortion_jacobian(cam, x, parts=True)
    det = j11 * j22 - j12 * j21
    return np.stack([(j22 * e[:, 0] - j12 * e[:, 1]) / det, (j11 * e[:, 1] - j21 * e[:, 0]) / det], axis=1)


def _undistort_all(cam, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Photo px (N, 2) -> (undistorted px (N, 2), ok (N,)). Uses the camera's own verified
    ``undistort``; where it refuses (beyond the fold) those pixels are masked, not fatal.
    A duck-typed camera without ``undistort`` gets Newton with its ``distort`` residual."""
    if hasattr(cam, "undistort"):
        try:
            return cam.undistort(uv), np.ones(len(uv), bool)
        except CameraError:
            ok = cam.valid_distorted(uv)
            out = np.full_like(uv, np.nan)
            if ok.any():
                out[ok] = cam.undistort(uv[ok])
            return out, ok
    x = uv.copy()
    for _ in range(50):
        step = _newton_step(cam, x, cam.distort(x) - uv)
        x -= step
        if np.abs(step).max() < 1e-10:
            break
    ok = np.hypot(*(cam.distort(x) - uv).T) < 1e-6
    return x, ok


class ShotCamera(Protocol):
    """What a :class:`SyntheticShot` needs of its camera: the frame size, the pinhole and the
    lens. :class:`rectify.camera.BrownCamera` is one; a duck-typed camera may add ``skew``,
    ``k1``.. ``p2``, ``has_distortion``, ``undistort``, ``valid_distorted`` and
    ``valid_undistorted`` (each looked up with a default where it is used)."""

    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def fx(self) -> float: ...
    @property
    def fy(self) -> float: ...
    @property
    def cx(self) -> float: ...
    @property
    def cy(self) -> float: ...
    def distort(self, uv_u: np.ndarray) -> np.ndarray:
        """(N, 2) undistorted px -> (N, 2) photo px."""
        ...


@dataclass(frozen=True, eq=False)
class SyntheticShot:
    """A camera at a pose in front of the facade plane Z = 0.

    camera : BrownCamera (or any :class:`ShotCamera`: width, height, fx, fy, cx, cy, distort)
    R : (3, 3) facade -> camera rotation (rows = camera x right, y down, z forward)
    C : (3,) camera centre, facade metres (Z > 0: outside the facade)
    """

    camera: ShotCamera
    R: np.ndarray
    C: np.ndarray
    sky_bgr: tuple = SKY_BGR
    ground_bgr: tuple = GROUND_BGR
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        R = np.asarray(self.R, np.float64).reshape(3, 3)
        C = np.asarray(self.C, np.float64).reshape(3)
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise SettingsError("SyntheticShot: R must be a rotation matrix")
        if not C[2] > 0:
            raise SettingsError(f"SyntheticShot: the camera must stand in front of the facade (Z > 0), C = {C}")
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "C", C)

    # ---------------------------------------------------------------- constructors
    @classmethod
    def look_at(cls, camera, C, target, up=(0.0, 1.0, 0.0), roll_deg: float = 0.0, **kw) -> SyntheticShot:
        """Camera at ``C`` (3,) metres looking at ``target`` ((X, Y) on the facade or (X, Y, Z))."""
        t = np.zeros(3)
        t[: len(target)] = target
        return cls(camera, _axes_from_direction(t - np.asarray(C, float), up, roll_deg), C, **kw)

    @classmethod
    def from_angles(
        cls, camera, C, yaw_deg: float = 0.0, pitch_deg: float = 0.0, roll_deg: float = 0.0, **kw
    ) -> SyntheticShot:
        """Yaw turns the view toward +X (right), pitch up, roll about the optical axis;
        (0, 0, 0) looks straight at the facade (-Z) with image up = facade up."""
        a, b = math.radians(yaw_deg), math.radians(pitch_deg)
        d = (math.sin(a) * math.cos(b), math.sin(b), -math.cos(a) * math.cos(b))
        return cls(camera, _axes_from_direction(d, (0.0, 1.0, 0.0), roll_deg), C, **kw)

    # ---------------------------------------------------------------- OpenCV view
    @property
    def K(self) -> np.ndarray:
        c = self.camera
        return np.array([[c.fx, getattr(c, "skew", 0.0), c.cx], [0.0, c.fy, c.cy], [0.0, 0.0, 1.0]])

    @property
    def rvec(self) -> np.ndarray:
        return cv2.Rodrigues(self.R)[0].ravel()

    @property
    def tvec(self) -> np.ndarray:
        return -self.R @ self.C

    # ---------------------------------------------------------------- geometry
    def _xyz(self, XY) -> np.ndarray:
        P = np.asarray(XY, np.float64)
        P = P.reshape(-1, P.shape[-1]) if P.ndim else P.reshape(1, -1)
        if P.shape[1] == 2:
            P = np.hstack([P, np.zeros((len(P), 1))])
        if P.shape[1] != 3:
            raise PointsError(f"expected (N, 2) facade XY or (N, 3) XYZ metres, got shape {np.shape(XY)}")
        return P

    def project_undistorted(self, XY) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) XY (or (N, 3) XYZ) metres -> (undistorted px (N, 2), in_front (N,) bool)."""
        Pc = (self._xyz(XY) - self.C) @ self.R.T
        z = Pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uvw = Pc @ self.K.T
            uv = uvw[:, :2] / uvw[:, 2:]
        return uv, z > 0

    def project(self, XY) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) XY (or (N, 3) XYZ) metres -> (photo px (N, 2) distorted, in_front (N,) bool).
        Points behind the camera get numbers too: mask them with ``in_front``."""
        uv_u, front = self.project_undistorted(XY)
        return np.asarray(self.camera.distort(uv_u), np.float64), front

    def homography_m_to_px(self) -> np.ndarray:
        """(3, 3) exact facade metres -> undistorted pixels, H[2, 2] = 1: K [r1 r2 t]."""
        Hm = self.K @ np.column_stack([self.R[:, 0], self.R[:, 1], self.tvec])
        return Hm / Hm[2, 2]

    def homography_px_to_m(self) -> np.ndarray:
        """(3, 3) exact undistorted pixels -> facade metres, H[2, 2] = 1."""
        Hp = np.linalg.inv(self.homography_m_to_px())
        return Hp / Hp[2, 2]

    def photo_to_facade(self, uv) -> tuple[np.ndarray, np.ndarray]:
        """Photo px (N, 2) -> (facade XY (N, 2) metres, hit (N,) bool: the ray meets Z = 0 in
        front of the camera and the pixel can be undistorted)."""
        XY, hit, _ = self._trace(uv)
        return XY, hit

    def _trace(self, uv, uv_u=None, ok=None):
        """photo px -> (XY, hit, ray direction (N, 3) in facade coordinates)."""
        if uv_u is None:
            uv_u, ok = _undistort_all(self.camera, np.asarray(uv, np.float64).reshape(-1, 2))
        c = self.camera
        y = (uv_u[:, 1] - c.cy) / c.fy
        x = (uv_u[:, 0] - c.cx - getattr(c, "skew", 0.0) * y) / c.fx
        R = self.R  # ray R^T (x, y, 1), written out: (N, 3) @ (3, 3) is slow in BLAS
        d = np.stack([x * R[0, i] + y * R[1, i] + R[2, i] for i in range(3)], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -self.C[2] / d[:, 2]
        hit = ok & (t > 0) & np.isfinite(t)
        XY = self.C[:2] + t[:, None] * d[:, :2]
        return XY, hit, d

    def gsd(self, XY) -> np.ndarray:
        """(N,) metres per photo pixel at XY in the worst direction (see :func:`gsd_truth`)."""
        return gsd_truth(self, XY)

    def distance(self, XY) -> np.ndarray:
        """(N,) metres from the camera centre to the facade points."""
        return np.linalg.norm(self._xyz(XY) - self.C, axis=1)

    # ---------------------------------------------------------------- rendering
    def render(self, texture: FacadeTexture, supersample: int = 3, max_samples: int = 1 << 21) -> np.ndarray:
        """Photograph ``texture``: (h, w, 3) uint8 BGR of the camera's size.

        Each photo pixel averages supersample² sub-pixel positions at offsets
        ((i + 0.5)/s - 0.5) -- a sensor integrates over its pixel. Each position is
        undistorted (to < 1e-9 px), cast as a ray, intersected with Z = 0 and read from the
        texture: bilinearly from the mip level whose pixel matches the sample spacing
        there (trilinear blend between levels), so a texture finer than the samples does
        not alias and edges are not quantised to the sample grid. Rays beside or above the
        facade see sky if they point up, ground if down (a horizon at eye level). Runs in
        row chunks of at most ``max_samples`` samples, so memory stays bounded.
        """
        s = int(supersample)
        if s < 1:
            raise SettingsError(f"supersample must be >= 1, got {supersample}")
        w, h = int(self.camera.width), int(self.camera.height)
        offs = (np.arange(s) + 0.5) / s - 0.5
        us = (np.arange(w)[:, None] + offs[None, :]).ravel()
        rows_per = max(2, max_samples // (w * s * s))
        levels = _mip_levels(texture)
        th, tw = texture.image.shape[:2]
        inv = ~texture.transform
        sky, ground = np.array(self.sky_bgr, np.float32), np.array(self.ground_bgr, np.float32)
        out = np.empty((h, w, 3), np.uint8)
        for r0 in range(0, h, rows_per):
            r1 = min(h, r0 + rows_per)
            vs = (np.arange(r0, r1)[:, None] + offs[None, :]).ravel()
            shape = (len(vs), len(us))
            uv_u, ok = undistort_grid(self.camera, us, vs)
            XY, hit, d = self._trace(None, uv_u, ok)
            col = (inv.a * XY[:, 0] + inv.b * XY[:, 1] + inv.c).reshape(shape)
            row = (inv.d * XY[:, 0] + inv.e * XY[:, 1] + inv.f).reshape(shape)
            on = hit.reshape(shape) & (col >= 0) & (col <= tw) & (row >= 0) & (row <= th)
            col, row = np.where(on, col, -10.0), np.where(on, row, -10.0)
            # sample spacing in texture pixels (worst direction, exact) -> mip level
            # (one sample per photo pixel is enough for a blend weight, and keeps chunks identical)
            first = uv_u.reshape(r1 - r0, s, w, s, 2)[:, 0, :, 0].reshape(-1, 2)
            with np.errstate(invalid="ignore", divide="ignore"):
                lam = np.log2(np.maximum(_gsd_at(self, first) * texture.px_per_m / s, 1.0))
            lam = np.repeat(np.repeat(lam.reshape(r1 - r0, w), s, axis=0), s, axis=1)
            lam = np.where(on & np.isfinite(lam), np.minimum(lam, len(levels) - 1), 0.0)
            samp = np.zeros(shape + (3,), np.float32)
            for k in range(int(lam.min()), int(np.ceil(lam.max())) + 1):
                wk = np.maximum(0.0, 1.0 - np.abs(lam - k)).astype(np.float32)
                if not wk.any():
                    continue
                f = 2.0**-k
                mx, my = (col * f - 0.5).astype(np.float32), (row * f - 0.5).astype(np.float32)
                samp += wk[..., None] * cv2.remap(levels[k], mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            samp = samp.reshape(-1, 3)
            below = d[:, 1] < 0  # off the facade: rays pointing down see the ground plane
            off = ~on.ravel()
            samp[off] = np.where(below[off, None], ground, sky)
            blk = samp.reshape(r1 - r0, s, w, s, 3).mean(axis=(1, 3))
            out[r0:r1] = np.clip(np.rint(blk), 0, 255).astype(np.uint8)
        return out


def _mip_levels(texture: FacadeTexture) -> list[np.ndarray]:
    """[level 0 = texture, level k = 2^k x 2^k box average], float32, cached on the texture.
    Odd sizes are padded by one replicated row/column so every level keeps the corner
    origin: level-k pixel (c, r) covers level-0 corners [c 2^k, (c + 1) 2^k)."""
    cached = texture.__dict__.get("_mips")
    if cached is not None:
        return cached
    levels: list[np.ndarray] = [texture.image.astype(np.float32)]
    while min(levels[-1].shape[:2]) > 8:
        im = levels[-1]
        im = cv2.copyMakeBorder(im, 0, im.shape[0] % 2, 0, im.shape[1] % 2, cv2.BORDER_REPLICATE)
        levels.append(cv2.resize(im, (im.shape[1] // 2, im.shape[0] // 2), interpolation=cv2.INTER_AREA))
    object.__setattr__(texture, "_mips", levels)
    return levels


def undistort_grid(cam, us: np.ndarray, vs: np.ndarray, step: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Undistort the grid of photo positions us (nc,) x vs (nr,) -> ((nr*nc, 2), ok (nr*nc,)).

    Exact (verified) undistortion on every ``step``-th grid node, a cubic spline of the
    correction in between as the start, then Newton steps on the forward model to a
    residual below 1e-9 px: as exact as undistorting every point, at a fraction of the cost.
    Points that do not converge (near a fold) fall back to the camera's own solver."""
    uu, vv = np.meshgrid(us, vs)
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    if not getattr(cam, "has_distortion", True):
        return uv, np.ones(len(uv), bool)
    nr, nc = len(vs), len(us)
    iu = np.unique(np.r_[np.arange(0, nc, step), nc - 1])
    iv = np.unique(np.r_[np.arange(0, nr, step), nr - 1])
    cu, cv_ = np.meshgrid(us[iu], vs[iv])
    cpts = np.stack([cu.ravel(), cv_.ravel()], axis=1)
    cuv, cok = _undistort_all(cam, cpts)
    corr = np.where(cok[:, None], cuv - cpts, np.nan).reshape(len(iv), len(iu), 2)
    # cubic spline on the node grid: the start is then within ~1e-6 px, so one Newton step
    # reaches round-off (cv2.remap's cubic quantises positions to 1/32 and is far worse)
    kv, ku = min(3, len(iv) - 1), min(3, len(iu) - 1)
    if kv < 1 or ku < 1 or not cok.all():
        x = uv + np.nan
    else:
        from scipy.interpolate import RectBivariateSpline  # scipy is slow to import; only distorted renders need it

        x = uv + np.stack(
            [RectBivariateSpline(vs[iv], us[iu], corr[..., k], kx=kv, ky=ku)(vs, us).ravel() for k in range(2)], axis=1
        )
    good = np.isfinite(x).all(axis=1)
    x[~good] = uv[~good]
    res = np.full(len(uv), np.inf)
    for _ in range(4):
        e = cam.distort(x) - uv
        res = np.abs(e).max(axis=1)
        todo = good & (res > 1e-9)
        if not todo.any():
            break
        x[todo] -= _newton_step(cam, x[todo], e[todo])
    ok = good & (res <= 1e-9)
    if hasattr(cam, "valid_undistorted"):
        ok &= cam.valid_undistorted(x)
    if not ok.all():  # near a fold or where the start was poor: the camera's own solver
        redo = np.flatnonzero(~ok)
        x[redo], ok[redo] = _undistort_all(cam, uv[redo])
    return x, ok


# ====================================================================== ground truth
def gsd_truth(shot: SyntheticShot, XY, include_distortion: bool = True) -> np.ndarray:
    """Exact ground sample distance at facade points: (N,) metres per photo pixel along the
    worst image direction, i.e. the largest singular value of d(X, Y)/d(u, v); NaN behind
    the camera. With ``include_distortion`` (u, v) are photo pixels, else undistorted ones.
    """
    uv_u, front = shot.project_undistorted(np.asarray(XY, np.float64).reshape(-1, 2))
    return np.where(front, _gsd_at(shot, uv_u, include_distortion), np.nan)


def _gsd_at(shot: SyntheticShot, uv_u: np.ndarray, include_distortion: bool = True) -> np.ndarray:
    """(N,) largest singular value of d(X, Y)/d(u, v) at undistorted pixels uv_u (N, 2).

    d(X, Y)/d(u_u, v_u) is the Jacobian of the exact homography; the photo pixel adds
    d(u_u, v_u)/d(u, v) = (d(u, v)/d(u_u, v_u))^-1 of the lens."""
    H = shot.homography_px_to_m()
    u, v = uv_u[:, 0], uv_u[:, 1]
    den = H[2, 0] * u + H[2, 1] * v + H[2, 2]
    X = (H[0, 0] * u + H[0, 1] * v + H[0, 2]) / den
    Y = (H[1, 0] * u + H[1, 1] * v + H[1, 2]) / den
    a, b = (H[0, 0] - X * H[2, 0]) / den, (H[0, 1] - X * H[2, 1]) / den
    c, d = (H[1, 0] - Y * H[2, 0]) / den, (H[1, 1] - Y * H[2, 1]) / den
    if include_distortion and getattr(shot.camera, "has_distortion", True):
        j11, j12, j21, j22 = distortion_jacobian(shot.camera, uv_u, parts=True)
        det = j11 * j22 - j12 * j21
        i11, i12, i21, i22 = j22 / det, -j12 / det, -j21 / det, j11 / det
        a, b, c, d = a * i11 + b * i21, a * i12 + b * i22, c * i11 + d * i21, c * i12 + d * i22
    # largest singular value of [[a, b], [c, d]] in closed form
    t = a * a + b * b + c * c + d * d
    det = a * d - b * c
    return np.sqrt(0.5 * (t + np.sqrt(np.maximum(t * t - 4 * det * det, 0.0))))


def make_points(
    shot: SyntheticShot,
    points,
    roles="control",
    noise_px: float = 0.0,
    noise_m: float = 0.0,
    seed: int = 0,
    texture: FacadeTexture | None = None,
    uv=None,
    ids=None,
    require_inside: bool = True,
) -> list[dict]:
    """Control/check point rows as in a rectify points CSV.

    points : (N, 2) XY metres, a dict id -> (X, Y), or a sequence of target ids of ``texture``
    roles : one role for all ("control" | "check" | "off") or a sequence of N roles
    noise_px, noise_m : standard deviations of Gaussian noise added to the photo
        coordinates (marking error) and to X, Y (survey error); reproducible with ``seed``
    uv : (N, 2) measured photo pixels to use instead of the exact projection
    ids : N labels for an array of XY (default "P1", "P2", ...)
    returns list of dict(id, x_px, y_px, X, Y, role) plus the truth u_true, v_true, X_true, Y_true.
    Raises PointsError for a point behind the camera or (``require_inside``) outside the photo.
    """
    if isinstance(points, dict):
        ids, XY = list(points), np.array(list(points.values()), np.float64).reshape(-1, 2)
    elif len(points) and isinstance(points[0], str):
        if texture is None:
            raise PointsError("make_points: target ids need the texture that defines them")
        ids, XY = list(points), texture.target_xy(points)
    else:
        XY = np.asarray(points, np.float64).reshape(-1, 2)
        ids = [f"P{i + 1}" for i in range(len(XY))] if ids is None else [str(i) for i in ids]
    n = len(XY)
    roles = [roles] * n if isinstance(roles, str) else list(roles)
    if len(roles) != n or len(ids) != n:
        raise PointsError(f"make_points: {n} points but {len(roles)} roles and {len(ids)} ids")
    true_uv, front = shot.project(XY)
    meas = true_uv if uv is None else np.asarray(uv, np.float64).reshape(n, 2)
    w, h = shot.camera.width, shot.camera.height
    for i in range(n):
        u, v = meas[i]
        if not front[i] or not np.isfinite([u, v]).all():
            raise PointsError(f"point {ids[i]} at ({XY[i, 0]:.3f}, {XY[i, 1]:.3f}) m is not in front of the camera")
        if require_inside and not (-0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5):
            raise PointsError(f"point {ids[i]} projects to ({u:.1f}, {v:.1f}), outside the {w}x{h} photo")
    rng = np.random.default_rng(seed)
    d_px = rng.normal(0.0, noise_px, (n, 2)) if noise_px > 0 else np.zeros((n, 2))
    d_m = rng.normal(0.0, noise_m, (n, 2)) if noise_m > 0 else np.zeros((n, 2))
    return [
        {
            "id": ids[i],
            "x_px": float(meas[i, 0] + d_px[i, 0]),
            "y_px": float(meas[i, 1] + d_px[i, 1]),
            "X": float(XY[i, 0] + d_m[i, 0]),
            "Y": float(XY[i, 1] + d_m[i, 1]),
            "role": roles[i],
            "u_true": float(true_uv[i, 0]),
            "v_true": float(true_uv[i, 1]),
            "X_true": float(XY[i, 0]),
            "Y_true": float(XY[i, 1]),
        }
        for i in range(n)
    ]


def points_csv_text(rows, decimals_px: int | None = None, decimals_m: int | None = None) -> str:
    """CSV text ``id,x_px,y_px,X,Y,role`` (the rectify.points format, no comment line) of
    :func:`make_points` rows (role "control" when a row has none). Numbers are written
    exactly (shortest round-trip repr) unless a number of decimals is given."""
    return csv_text(
        ({**r, "role": r.get("role", "control")} for r in rows),
        ("id", "x_px", "y_px", "X", "Y", "role"),
        comments=(),
        decimals={"x_px": decimals_px, "y_px": decimals_px, "X": decimals_m, "Y": decimals_m},
        minimal_quoting=True,
    )


def write_points_csv(path, rows, decimals_px: int | None = None, decimals_m: int | None = None) -> str:
    """Write :func:`make_points` rows as a points CSV (atomically); return the path."""
    return write_text_atomic(path, points_csv_text(rows, decimals_px, decimals_m))


# ====================================================================== scenes
def oblique_scene(
    yaw_deg: float = 35.0,
    pitch_deg: float = 5.0,
    roll_deg: float = 0.0,
    width_m: float = 12.0,
    height_m: float = 8.0,
    image_size=(1600, 1200),
    distortion="moderate",
    focal: float = 1.0,
    fill: float = 0.85,
    px_per_m: float | None = None,
    seed: int = 0,
    targets=None,
    target_radius_m: float = 0.1,
    texture: FacadeTexture | None = None,
):
    """(texture, shot): a camera looking at the facade centre from ``yaw_deg`` to the left
    (it turns right toward +X) and ``pitch_deg`` below, backed off until the facade's
    distorted image spans ``fill`` of the frame. fx = fy = focal * image width, principal
    point slightly off-centre (so a code that assumes the centre is caught).
    px_per_m defaults to twice the photo's resolution at the facade centre."""
    w, h = int(image_size[0]), int(image_size[1])
    cam = make_camera(w, h, focal * w, cx=(w - 1) / 2 + 0.013 * w, cy=(h - 1) / 2 - 0.011 * h, distortion=distortion)
    centre = np.array([width_m / 2, height_m / 2, 0.0])
    a, b = math.radians(yaw_deg), math.radians(pitch_deg)
    view = np.array([math.sin(a) * math.cos(b), math.sin(b), -math.cos(a) * math.cos(b)])
    corners = np.array([[0, 0], [width_m, 0], [width_m, height_m], [0, height_m]], float)
    dist = 1.5 * max(width_m, height_m)
    for _ in range(30):  # the image size scales roughly as 1/distance
        shot = SyntheticShot.look_at(cam, centre - dist * view, centre, roll_deg=roll_deg)
        uv, front = shot.project(corners)
        ext = max(np.abs(uv[:, 0] - cam.cx).max() / (w / 2), np.abs(uv[:, 1] - cam.cy).max() / (h / 2))
        if not front.all():
            ext = 10.0
        if abs(ext / fill - 1) < 1e-6:
            break
        dist *= ext / fill
    if texture is None:
        ppm = px_per_m or max(20.0, round(2.0 * cam.fx / np.linalg.norm(shot.C - centre)))
        texture = facade_texture(width_m, height_m, ppm, seed, targets, target_radius_m)
    shot.meta.update(yaw_deg=yaw_deg, pitch_deg=pitch_deg, roll_deg=roll_deg, distance_m=float(dist))
    return texture, shot


def frontal_scene(width_m: float = 12.0, height_m: float = 8.0, image_size=(1600, 1200), distortion="moderate", **kw):
    """(texture, shot): as :func:`oblique_scene` with the camera square on to the facade centre."""
    return oblique_scene(0.0, 0.0, 0.0, width_m, height_m, image_size, distortion, **kw)
