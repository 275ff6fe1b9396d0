"""The camera model: Brown distortion in OpenCV form, plus an r^8 term and skew.

Pixel conventions (see docs/ARCHITECTURE.md):

- **photo pixels** ``(u, v)``: the raw sensor frame, u to the right, v down, the centre
  of the top-left pixel is (0, 0) (OpenCV).
- **undistorted pixels** ``(u_u, v_u)``: the same frame seen by an ideal pinhole camera
  with the same K, ``u_u = fx*x + skew*y + cx``, ``v_u = fy*y + cy``, where (x, y) are
  the undistorted normalised coordinates X/Z, Y/Z.

Forward model (OpenCV's ``projectPoints`` with k4 = r^8 radial and skew added)::

    r² = x² + y²,  R = 1 + k1 r² + k2 r⁴ + k3 r⁶ + k4 r⁸
    x_d = x R + 2 p1 x y + p2 (r² + 2x²)
    y_d = y R + p1 (r² + 2y²) + 2 p2 x y
    u = fx x_d + skew y_d + cx,   v = fy y_d + cy

The inverse has no closed form. :meth:`BrownCamera.undistort` runs Newton's method on
the 2x2 Jacobian to convergence and then verifies every point by distorting it back.

Real calibrations *fold*: the radial map g(r) = r R(r²) is a polynomial fitted inside
the calibrated field and may stop increasing before the frame corner (the Pentax K-x
of the method paper folds at r = 0.94, g = 0.79, while its corners lie at distorted
radius 0.98). Beyond the fold a photo point has no undistorted preimage on the valid
branch; such points are refused, and rasters mask them (:meth:`valid_undistorted`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from functools import cached_property
from numbers import Integral, Real

import numpy as np

from rectify.bounds import MAX_DISTORTION, MAX_FOCAL_PX, MAX_IMAGE_SIDE_PX, MAX_PIXEL, check_bounded
from rectify.errors import CameraError, PointsError

#: Round-trip tolerance of :meth:`BrownCamera.undistort`, photo pixels.
ROUND_TRIP_TOL_PX = 1e-3
#: Newton stops when the update is below this, normalised units (~3e-9 px at f = 3000 px).
NEWTON_TOL = 1e-12
NEWTON_MAX_ITER = 100
#: Safety margin inside the fold: tangential terms move the true 2-D fold slightly.
FOLD_MARGIN = 0.999

_S_MAX = 1e4  # largest r² searched for a fold
_FLOAT_FIELDS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "skew")
# (bound, unit) of each field (rectify.bounds); the distortion terms take MAX_DISTORTION
_FIELD_BOUNDS = {
    **dict.fromkeys(("fx", "fy"), (MAX_FOCAL_PX, "px")),
    **dict.fromkeys(("cx", "cy", "skew"), (MAX_PIXEL, "px")),
}
MAX_OPTICS_MM = 1e4  # bound of pixel_size_mm and focal_mm (a 10 m lens)
MIN_OPTICS_MM = 1e-5, 0.1  # smallest pixel_size_mm, focal_mm (phones: 6e-4 mm pixels, a 2 mm lens)
#: A focal length is at least 1 px and 1/100 of the longer image side: less is a field of view
#: over 177 degrees (a focal length in mm, a corrupted value) and overflows normalised coordinates.
MIN_FOCAL_PX, MIN_FOCAL_FRACTION = 1.0, 0.01
#: The principal point lies at most this many image sides outside the frame (a shift lens
#: moves it by a third of the frame; farther is an offset read as an absolute position).
PRINCIPAL_MARGIN = 1.0
_OPTIONAL_FLOAT_FIELDS = ("pixel_size_mm", "focal_mm")
JSON_FORMAT = "rectify-camera"
JSON_VERSION = 1


def _describe_points(idx: np.ndarray, uv: np.ndarray, ids, limit: int = 8) -> str:
    """'P3 (4210.0, 12.5), P7 (...) and 5 more' for an error message."""
    parts = []
    for i in idx[:limit]:
        label = repr(str(ids[i])) if ids is not None else f"#{int(i)}"
        parts.append(f"{label} at ({uv[i, 0]:.1f}, {uv[i, 1]:.1f})")
    more = f" and {len(idx) - limit} more" if len(idx) > limit else ""
    return ", ".join(parts) + more


def check_focal(value: float, width: int, height: int, what: str) -> None:
    """CameraError naming ``what`` (file and key) unless ``value`` is a focal length in pixels
    that a ``width`` x ``height`` frame camera can have (at least MIN_FOCAL_PX, MIN_FOCAL_FRACTION)."""
    lo = max(MIN_FOCAL_PX, MIN_FOCAL_FRACTION * max(width, height))
    if not value >= lo:
        raise CameraError(
            f"{what} is {value!r} px, but a focal length of a {width}x{height} px camera is at least "
            f"{lo:g} px (1 px and 1/100 of the longer side: less is a field of view over 177 degrees); "
            "fix the calibration file (a focal length in mm instead of pixels, or a corrupted value?)"
        )


def check_principal(value: float, side: int, what: str) -> None:
    """CameraError naming ``what`` unless the principal point coordinate ``value`` (OpenCV
    pixels) lies within PRINCIPAL_MARGIN image sides of a frame ``side`` pixels long."""
    margin = PRINCIPAL_MARGIN * side
    if not -margin <= value <= side + margin:
        raise CameraError(
            f"{what} is {value!r} px, more than {margin:g} px (one image side) outside the {side} px "
            "frame; a principal point lies near the image centre: fix the calibration file (an "
            "offset from the centre read as a position, or a corrupted value?)"
        )


def _as_points(uv, what: str) -> tuple[np.ndarray, tuple[int, ...]]:
    """(…, 2) array-like -> ((N, 2) float64, original leading shape)."""
    arr = np.asarray(uv, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 2:
        raise PointsError(f"{what}: expected an array of shape (N, 2) pixel coordinates (u, v), got shape {arr.shape}")
    return arr.reshape(-1, 2), arr.shape[:-1]


@dataclass(frozen=True)
class BrownCamera:
    """A calibrated (or nominal) frame camera of a given image size.

    Attributes
    ----------
    width, height : int — image size in pixels the calibration belongs to (raw sensor frame)
    fx, fy : float — focal lengths, pixels
    cx, cy : float — principal point, photo pixels (centre of the top-left pixel = (0, 0))
    k1, k2, k3, k4 : float — radial coefficients of r², r⁴, r⁶, r⁸ (normalised r)
    p1, p2 : float — tangential coefficients, OpenCV convention
    skew : float — pixels, ``u = fx*x_d + skew*y_d + cx`` (Metashape b2)
    name : str — where the calibration came from ("preset:pentax-kx", a file path, "none")
    calibrated : bool — False for :meth:`uncalibrated` (nominal focal length, no distortion)
    pixel_size_mm, focal_mm : float | None — sensor pixel pitch and focal length, mm (planning only)
    source : str — the file it was read from, for messages (not compared, not in :meth:`to_dict`)
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0
    k4: float = 0.0
    skew: float = 0.0
    name: str = ""
    calibrated: bool = True
    pixel_size_mm: float | None = None
    focal_mm: float | None = None
    source: str = field(default="", compare=False)

    def __post_init__(self):
        label = f"camera {self.name!r}" if self.name else "camera"
        for key in ("width", "height"):
            val = getattr(self, key)
            if isinstance(val, bool) or not isinstance(val, Integral) or val <= 0:
                raise CameraError(f"{label}: {key} must be a positive whole number of pixels, got {val!r}")
            check_bounded(val, MAX_IMAGE_SIDE_PX, f"{label}: {key}", CameraError, unit="px")
            object.__setattr__(self, key, int(val))
        for key in _FLOAT_FIELDS:
            val = getattr(self, key)
            if isinstance(val, bool) or not isinstance(val, Real) or not math.isfinite(val):
                raise CameraError(f"{label}: {key} must be a finite number, got {val!r}")
            limit, unit = _FIELD_BOUNDS.get(key, (MAX_DISTORTION, ""))
            object.__setattr__(self, key, check_bounded(val, limit, f"{label}: {key}", CameraError, unit=unit))
        for key in ("fx", "fy"):
            if getattr(self, key) <= 0:
                raise CameraError(f"{label}: {key} must be positive (pixels), got {getattr(self, key)!r}")
            check_focal(getattr(self, key), self.width, self.height, f"{label}: {key}")
        check_principal(self.cx, self.width, f"{label}: cx")
        check_principal(self.cy, self.height, f"{label}: cy")
        for key, lo in zip(_OPTIONAL_FLOAT_FIELDS, MIN_OPTICS_MM):
            val = getattr(self, key)
            if val is None:
                continue
            if isinstance(val, bool) or not isinstance(val, Real) or not math.isfinite(val) or val <= 0:
                raise CameraError(f"{label}: {key} must be a positive number or absent, got {val!r}")
            val = check_bounded(val, MAX_OPTICS_MM, f"{label}: {key}", CameraError, unit="mm")
            if val < lo:
                raise CameraError(f"{label}: {key} is {val!r} mm, below {lo:g} mm; give it in mm or leave it out")
            object.__setattr__(self, key, val)
        if not isinstance(self.name, str):
            raise CameraError(f"camera name must be text, got {self.name!r}")
        if not isinstance(self.calibrated, bool):
            raise CameraError(f"{label}: calibrated must be true or false, got {self.calibrated!r}")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def uncalibrated(cls, width: int, height: int) -> BrownCamera:
        """A nominal pinhole camera for a photo without calibration: no distortion,
        fx = fy = max(width, height) (a normal lens; only its ratio to the photo matters
        for a plane-to-plane homography), principal point at the frame centre."""
        return cls(
            width=width,
            height=height,
            fx=float(max(width, height)),
            fy=float(max(width, height)),
            cx=(width - 1) / 2.0,
            cy=(height - 1) / 2.0,
            name="none",
            calibrated=False,
        )

    @property
    def described(self) -> str:
        """The calibration for messages: its name, and the file it was read from when that differs."""
        if self.source and self.source != self.name:
            return f"{self.name!r} (read from {self.source})"
        return repr(self.name)

    def fit_to_image(self, width: int, height: int, photo: str = "") -> BrownCamera:
        """The calibration for a photo of ``width`` x ``height`` pixels.

        Returns ``self`` when the size matches. A photo with the same aspect ratio is taken
        to be a resize of the full frame (each side may be rounded by up to one pixel): the
        model is scaled per axis about pixel *corners*, ``u' = (u + 0.5) * sx - 0.5``
        (the mapping of ``cv2.resize``); distortion coefficients are normalised and stay.
        Any other size (a crop, a rotated photo) raises :class:`CameraError` naming the photo
        (``photo``, its file, when given) and the calibration with its file.
        """
        W, H = self.width, self.height
        if (width, height) == (W, H):
            return self
        if width <= 0 or height <= 0:
            raise CameraError(f"photo size {width}x{height} is not valid")
        if abs(H * width / W - height) <= 1.0 and abs(W * height / H - width) <= 1.0:
            sx, sy = width / W, height / H
            pix = None if self.pixel_size_mm is None else self.pixel_size_mm * 2.0 / (sx + sy)
            return BrownCamera(
                width=width,
                height=height,
                fx=self.fx * sx,
                fy=self.fy * sy,
                cx=(self.cx + 0.5) * sx - 0.5,
                cy=(self.cy + 0.5) * sy - 0.5,
                k1=self.k1,
                k2=self.k2,
                p1=self.p1,
                p2=self.p2,
                k3=self.k3,
                k4=self.k4,
                skew=self.skew * sx,
                name=f"{self.name} (scaled to {width}x{height})",
                calibrated=self.calibrated,
                pixel_size_mm=pix,
                focal_mm=self.focal_mm,
                source=self.source,
            )
        hint = ""
        if abs(W * width / H - height) <= 1.0 or (width, height) == (H, W):
            hint = (
                " The photo looks rotated by 90 degrees: load its raw sensor frame (ignore the EXIF "
                "orientation) so it matches the calibration."
            )
        raise CameraError(
            f"the photo {photo + ' ' if photo else ''}is {width}x{height} pixels but the calibration "
            f"{self.described} is for {W}x{H} "
            f"with a different aspect ratio (a cropped photo cannot reuse it).{hint} Use the uncropped "
            f"photo or a calibration made for this size."
        )

    # ------------------------------------------------------------------ OpenCV view
    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 camera matrix [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist_opencv(self) -> np.ndarray:
        """(5,) float64 [k1, k2, p1, p2, k3] for OpenCV functions.

        Raises CameraError when k4 or skew is non-zero: OpenCV's 8-term model uses k4 for a
        rational *denominator*, not r^8, and its undistortion ignores K[0, 1]; handing them
        to OpenCV would silently change the model. Use :meth:`distort`/:meth:`undistort`.
        """
        if self.k4 != 0.0 or self.skew != 0.0:
            raise CameraError(
                f"camera {self.name!r} has k4 = {self.k4!r} (r^8) or skew = {self.skew!r}, which OpenCV's "
                f"distortion model cannot hold; use rectify's own distort/undistort for this camera"
            )
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    @property
    def has_distortion(self) -> bool:
        """True when any radial or tangential coefficient is non-zero (skew is part of K)."""
        return any(getattr(self, k) != 0.0 for k in ("k1", "k2", "k3", "k4", "p1", "p2"))

    # ------------------------------------------------------------------ normalisation
    def _to_normalised(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y = (pts[:, 1] - self.cy) / self.fy
        x = (pts[:, 0] - self.cx - self.skew * y) / self.fx
        return x, y

    def _to_pixels(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.stack([self.fx * x + self.skew * y + self.cx, self.fy * y + self.cy], axis=-1)

    def _forward(self, x: np.ndarray, y: np.ndarray, jacobian: bool = False):
        """Normalised undistorted -> normalised distorted; optionally the 2x2 Jacobian."""
        k1, k2, k3, k4, p1, p2 = self.k1, self.k2, self.k3, self.k4, self.p1, self.p2
        s = x * x + y * y
        radial = 1.0 + s * (k1 + s * (k2 + s * (k3 + s * k4)))
        xy = x * y
        xd = x * radial + 2.0 * p1 * xy + p2 * (s + 2.0 * x * x)
        yd = y * radial + p1 * (s + 2.0 * y * y) + 2.0 * p2 * xy
        if not jacobian:
            return xd, yd
        # dR/dx = 2x R'(s), dR/dy = 2y R'(s)
        dradial = k1 + s * (2.0 * k2 + s * (3.0 * k3 + s * 4.0 * k4))
        j11 = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        j12 = 2.0 * xy * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        j22 = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        return xd, yd, j11, j12, j12, j22

    # ------------------------------------------------------------------ forward model
    def distort(self, uv_u) -> np.ndarray:
        """Undistorted pixels -> photo pixels with the exact forward model.

        uv_u : (N, 2) (or (..., 2)) float — undistorted pixels (u_u, v_u)
        returns : same shape float64 — photo pixels (u, v). Non-finite input stays non-finite.
        Points beyond :attr:`invertible_radius` are computed too (the polynomial is
        defined everywhere) but lie on the folded branch: mask them with :meth:`valid_undistorted`.
        """
        pts, lead = _as_points(uv_u, "distort")
        if not self.has_distortion:  # exact identity, no round-off from normalising
            return pts.copy().reshape(*lead, 2)
        x, y = self._to_normalised(pts)
        xd, yd = self._forward(x, y)
        return self._to_pixels(xd, yd).reshape(*lead, 2)

    # ------------------------------------------------------------------ fold
    @cached_property
    def invertible_radius(self) -> float:
        """Undistorted normalised radius where the radial map g(r) = r(1 + k1 r² + ... + k4 r⁸)
        stops increasing: the first positive root of g'(r) = 1 + 3k1 r² + 5k2 r⁴ + 7k3 r⁶ + 9k4 r⁸.
        ``inf`` when g is monotonic for all r."""
        coeffs = [9.0 * self.k4, 7.0 * self.k3, 5.0 * self.k2, 3.0 * self.k1, 1.0]  # polynomial in s = r²
        # Only r <= 100 (89.4 deg off axis) matters; a term below 1e-15 there cannot fold the
        # map, and dropping it keeps np.roots away from subnormal leading coefficients.
        while len(coeffs) > 1 and abs(coeffs[0]) * _S_MAX ** (len(coeffs) - 1) < 1e-15:
            coeffs.pop(0)
        if len(coeffs) < 2:
            return math.inf
        candidates = []
        for root in np.roots(coeffs):
            # a double (touching) root comes back as a pair with imag ~ sqrt(eps): keep it
            if 0 < root.real <= _S_MAX and abs(root.imag) <= 1e-6 * abs(root):
                candidates.append(root.real)
        if not candidates:
            return math.inf
        s = min(candidates)
        dpoly = np.polyder(coeffs)
        for _ in range(3):  # polish the root of np.roots (companion-matrix accuracy)
            d = np.polyval(dpoly, s)
            if d == 0.0:
                break
            s_new = s - np.polyval(coeffs, s) / d
            if not s_new > 0:
                break
            s = s_new
        return float(math.sqrt(s))

    @cached_property
    def distorted_limit(self) -> float:
        """g(invertible_radius): largest distorted normalised radius with a preimage (inf if none)."""
        r = self.invertible_radius
        if math.isinf(r):
            return math.inf
        s = r * r
        return float(r * (1.0 + s * (self.k1 + s * (self.k2 + s * (self.k3 + s * self.k4)))))

    def valid_undistorted(self, uv_u) -> np.ndarray:
        """(N,) bool: undistorted pixels where :meth:`distort` is one-to-one: normalised
        radius ``< FOLD_MARGIN * invertible_radius`` and a positive Jacobian determinant.
        Use it to mask output pixels whose photo position would lie on the folded branch."""
        pts, lead = _as_points(uv_u, "valid_undistorted")
        x, y = self._to_normalised(pts)
        ok = np.isfinite(x) & np.isfinite(y)
        if not math.isinf(self.invertible_radius):
            ok &= np.hypot(x, y) < FOLD_MARGIN * self.invertible_radius
        ok &= self._jacobian_det(x, y) > 0  # tangential terms can fold the 2-D map a little earlier
        return ok.reshape(lead)

    def _jacobian_det(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        _, _, j11, j12, j21, j22 = self._forward(x, y, jacobian=True)
        with np.errstate(invalid="ignore", over="ignore"):
            return j11 * j22 - j12 * j21

    def valid_distorted(self, uv) -> np.ndarray:
        """(N,) bool: photo pixels that :meth:`undistort` accepts: Newton converged to a
        preimage that is :meth:`valid_undistorted` (inside the fold, Jacobian positive) and
        distorts back within ROUND_TRIP_TOL_PX. Roughly, distorted radius < distorted_limit;
        the test is on the preimage because the tangential terms shift the fold by more
        than any fixed margin on the distorted radius (Pentax K-x: ~0.002 normalised)."""
        pts, lead = _as_points(uv, "valid_distorted")
        _, ok, _ = self._solve(pts)
        return ok.reshape(lead)

    # ------------------------------------------------------------------ inverse model
    def _solve(self, pts: np.ndarray):
        """Newton on F(x, y) = (x_d, y_d). Returns (uv_u (N,2), ok (N,), reason (N,) str codes)."""
        n = len(pts)
        reason = np.full(n, "", dtype=object)
        finite = np.isfinite(pts).all(axis=1)
        reason[~finite] = "not a finite number"
        if not self.has_distortion:
            return np.where(finite[:, None], pts, np.nan), finite, reason
        xd, yd = self._to_normalised(np.where(finite[:, None], pts, 0.0))
        r_lim = self.invertible_radius
        folds = not math.isinf(r_lim)
        x, y = xd.copy(), yd.copy()
        if folds:  # start inside the monotonic branch so Newton finds the valid preimage
            r0 = np.hypot(x, y)
            with np.errstate(over="ignore", divide="ignore"):
                scale = np.where(r0 > 0.9 * r_lim, 0.9 * r_lim / np.maximum(r0, 1e-300), 1.0)
            x, y = x * scale, y * scale
        active = finite & (reason == "")
        for _ in range(NEWTON_MAX_ITER):
            if not active.any():
                break
            ia = np.flatnonzero(active)
            xa, ya = x[ia], y[ia]
            fx_, fy_, j11, j12, j21, j22 = self._forward(xa, ya, jacobian=True)
            ex, ey = fx_ - xd[ia], fy_ - yd[ia]
            det = j11 * j22 - j12 * j21
            with np.errstate(divide="ignore", invalid="ignore"):
                dx = (j22 * ex - j12 * ey) / det
                dy = (j11 * ey - j21 * ex) / det
            bad = ~(np.isfinite(dx) & np.isfinite(dy)) | (det <= 0)
            dx[bad], dy[bad] = 0.0, 0.0
            xn, yn = xa - dx, ya - dy
            if folds:  # never step across the fold: go halfway to it instead
                rn = np.hypot(xn, yn)
                over = rn >= r_lim
                if over.any():
                    target = 0.5 * (np.hypot(xa[over], ya[over]) + r_lim)
                    xn[over] *= target / rn[over]
                    yn[over] *= target / rn[over]
            x[ia], y[ia] = xn, yn
            step = np.hypot(xn - xa, yn - ya)
            done = (step < NEWTON_TOL) | bad
            active[ia[done]] = False
        uv_u = self._to_pixels(x, y)
        # verification: distort back and compare in photo pixels
        back = self._to_pixels(*self._forward(x, y))
        err = np.hypot(back[:, 0] - pts[:, 0], back[:, 1] - pts[:, 1])
        ok = finite & (reason == "")
        failed = ok & ~(err < ROUND_TRIP_TOL_PX)
        reason[failed] = "did not converge"
        outside = ok & ~failed & ~(self._jacobian_det(x, y) > 0)
        if folds:
            outside |= ok & ~failed & (np.hypot(x, y) >= FOLD_MARGIN * r_lim)
        reason[outside] = "beyond the fold"
        ok = reason == ""
        return uv_u, ok, reason

    def undistort(self, uv, ids=None) -> np.ndarray:
        """Photo pixels -> undistorted pixels, iterated to convergence and verified.

        uv : (N, 2) (or (..., 2)) float — photo pixels (u, v)
        ids : sequence of N labels used in error messages (default: indices "#i")
        returns : same shape float64 — undistorted pixels (u_u, v_u), each verified to
            distort back onto its input within ROUND_TRIP_TOL_PX.

        Newton's method on the 2x2 Jacobian (quadratic convergence, where OpenCV's fixed
        5 iterations leave tenths of a pixel at the corners of strong lenses) until the
        update is below NEWTON_TOL, at most NEWTON_MAX_ITER steps, never crossing the fold.
        Raises PointsError for non-finite input and CameraError naming every point beyond
        the region where the calibration can be inverted.
        """
        pts, lead = _as_points(uv, "undistort")
        if ids is not None:
            ids = list(ids)
            if len(ids) != len(pts):
                raise PointsError(f"undistort: {len(ids)} ids given for {len(pts)} points")
        uv_u, ok, reason = self._solve(pts)
        if not ok.all():
            nan = np.flatnonzero(reason == "not a finite number")
            if len(nan):
                raise PointsError(
                    f"photo coordinates of point(s) {_describe_points(nan, pts, ids)} are not "
                    f"finite numbers; fix them in the points file"
                )
            bad = np.flatnonzero(~ok)
            lim = ""
            if not math.isinf(self.distorted_limit):
                lim = (
                    f" (the calibration folds at about {self.distorted_limit * self.fx:.0f} px from the "
                    f"principal point ({self.cx:.1f}, {self.cy:.1f}))"
                )
            raise CameraError(
                f"point(s) {_describe_points(bad, pts, ids)} cannot be undistorted with the calibration "
                f"{self.described}: they lie beyond where the calibration is valid{lim}. Remove these points, "
                f"or use a calibration that covers the frame corners"
            )
        return uv_u.reshape(*lead, 2)

    # ------------------------------------------------------------------ reporting
    def coverage_warning(self) -> str | None:
        """A sentence for the report when part of the frame cannot be undistorted, else None.

        The fraction is measured on a grid of about 200 x 150 photo pixels over the frame.
        """
        if math.isinf(self.invertible_radius):
            return None
        nu = 201
        nv = max(3, int(round(nu * self.height / self.width)))
        uu, vv = np.meshgrid(np.linspace(0, self.width - 1, nu), np.linspace(0, self.height - 1, nv))
        ok = self.valid_distorted(np.stack([uu.ravel(), vv.ravel()], axis=1))
        frac = 1.0 - ok.mean()
        if frac == 0.0:
            return None
        pct = f"{100 * frac:.1f}" if frac >= 0.001 else "less than 0.1"
        return (
            f"calibration {self.name or 'camera'} folds at radius {self.distorted_limit * self.fx:.0f} px "
            f"(photo pixels from the principal point; undistorted radius "
            f"{self.invertible_radius * self.fx:.0f} px); {pct} % of the frame cannot be undistorted "
            f"and will be masked"
        )

    def radial_curve(self, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
        """Radial distortion curve as Agisoft reports plot it.

        returns (r_px (n,), dr_px (n,)): undistorted radius from the principal point and
        radial displacement ``r (k1 r² + k2 r⁴ + k3 r⁶ + k4 r⁸)``, both in pixels (scaled
        by fx; tangential terms excluded). The radius runs from 0 to the undistorted
        radius of the farthest frame corner, or, when that corner lies beyond the fold,
        to the larger of its distorted radius and the fold radius (so the fold shows).
        """
        corners = np.array(
            [[0, 0], [self.width - 1, 0], [0, self.height - 1], [self.width - 1, self.height - 1]], dtype=float
        )
        xc, yc = self._to_normalised(corners)
        rd = float(np.hypot(xc, yc).max())
        if math.isinf(self.distorted_limit) or rd < FOLD_MARGIN * self.distorted_limit:
            hi = min(self.invertible_radius, 10.0 * max(rd, 1e-9))
            lo = 0.0  # bisection on the monotonic branch: g(r) = rd
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                s = mid * mid
                if mid * (1 + s * (self.k1 + s * (self.k2 + s * (self.k3 + s * self.k4)))) < rd:
                    lo = mid
                else:
                    hi = mid
            r_end = 0.5 * (lo + hi)
        else:
            r_end = max(rd, self.invertible_radius)
        r = np.linspace(0.0, r_end, n)
        r2 = r * r
        dr = r * r2 * (self.k1 + r2 * (self.k2 + r2 * (self.k3 + r2 * self.k4)))
        return r * self.fx, dr * self.fx

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        """Our JSON form: {"format": "rectify-camera", "version": 1, <every field>}."""
        d = {"format": JSON_FORMAT, "version": JSON_VERSION}
        d.update({f.name: getattr(self, f.name) for f in fields(self) if f.name != "source"})
        return d

    @classmethod
    def from_dict(cls, d: dict, source: str = "") -> BrownCamera:
        """Inverse of :meth:`to_dict`. Rejects unknown keys, missing required keys and wrong
        types with CameraError naming the key (and ``source``, the file, when given)."""
        where = f"{source}: " if source else ""
        if not isinstance(d, dict):
            raise CameraError(f"{where}a camera must be a JSON object, got {type(d).__name__}")
        if d.get("format") != JSON_FORMAT:
            raise CameraError(f"{where}key 'format' must be {JSON_FORMAT!r}, got {d.get('format')!r}")
        if d.get("version") != JSON_VERSION or isinstance(d.get("version"), bool):
            raise CameraError(
                f"{where}key 'version' must be {JSON_VERSION}, got {d.get('version')!r}; "
                f"this file was written by a different version of rectify"
            )
        known = {f.name for f in fields(cls)} - {"source"}
        unknown = sorted(set(d) - known - {"format", "version"})
        if unknown:
            raise CameraError(
                f"{where}unknown key(s) {', '.join(map(repr, unknown))}; known keys: {', '.join(sorted(known))}"
            )
        missing = [k for k in ("width", "height", "fx", "fy", "cx", "cy") if k not in d]
        if missing:
            raise CameraError(f"{where}missing required key(s) {', '.join(map(repr, missing))}")
        kwargs = {}
        for key in known & set(d):
            val = d[key]
            if key in ("width", "height"):
                ok = isinstance(val, int) and not isinstance(val, bool)
                kind = "a whole number"
            elif key in _FLOAT_FIELDS:
                ok = isinstance(val, (int, float)) and not isinstance(val, bool)
                kind = "a number"
            elif key in _OPTIONAL_FLOAT_FIELDS:
                ok = val is None or (isinstance(val, (int, float)) and not isinstance(val, bool))
                kind = "a number or null"
            elif key == "name":
                ok, kind = isinstance(val, str), "text"
            else:
                ok, kind = isinstance(val, bool), "true or false"
            if not ok:
                raise CameraError(f"{where}key {key!r} must be {kind}, got {val!r}")
            kwargs[key] = val
        try:
            return cls(**kwargs)
        except CameraError as err:
            raise CameraError(f"{where}{err}") from None
