"""ONE resampling: output grid -> facade XY -> H^-1 -> Brown forward model -> photo -> remap.

For every output pixel centre (col, row) of an :class:`~rectify.grid.OutputGrid`:

    (X, Y) = grid.transform @ (col + 0.5, row + 0.5)              facade metres
    (u_u, v_u) = H^-1 (X, Y)                                      undistorted photo pixels
    (u, v) = camera.distort(u_u, v_u)                             photo pixels (raw frame)
    out[row, col] = photo interpolated at (u, v)                  cv2.remap

The photo is never undistorted to an intermediate image and warped again (two
interpolations blur, and cost twice the time).

Fast path (DESIGN.md, "OpenCV 5"): the whole chain for one tile is one call of
``cv2.initUndistortRectifyMap``. Its documented algorithm for a destination pixel (c, r):

    (x, y) = newK^-1 (c, r, 1);  (X, Y, W) = R^-1 (x, y, 1);  x' = X/W, y' = Y/W
    (x'', y'') = Brown(x', y');  map = K (x'', y'', 1)

With newK = I and R^-1 = K^-1 · H^-1 · G, where G (3x3) is the affine from tile
pixel (c, r) to facade (X, Y) of that pixel's centre, x' y' are exactly the normalised
undistorted coordinates of the chain above, so the map is output pixel -> photo pixel.
The maps are float32 (OpenCV computes in double): agreement with the float64 numpy
chain is about half a float32 ulp: 3.5e-4 px at most over a 7296 x 5472 photo of the
Huawei P20 Pro (tests/test_resample.py checks < 1e-3 px).
A tile computed with a different tile offset may differ by one float32 ulp in the map.

Cameras OpenCV cannot hold (k4 = r^8, skew) take a numpy float64 path through
``camera.distort`` per tile.

Nodata: an output pixel is valid only if (a) its facade point is in front of the
camera (W > 0: OpenCV divides by W whatever its sign, so points behind the horizon
would map into the photo mirrored), (b) its undistorted point lies inside the fold of
the lens model (``camera.valid_undistorted``; beyond it the polynomial folds back into
the photo), and (c) its source lies on the photo, u in [-0.5, w - 0.5], v in [-0.5,
h - 0.5]. Invalid pixels are 0 in ``data`` and False in ``valid``; they are never
stretched edge. We remap with BORDER_REPLICATE so that valid pixels within the outer
half pixel or the kernel radius of the photo edge are not darkened by a constant
border, and then zero the invalid ones from the explicit mask.

(a) and (b) together are {p : ||(x, y)|| <= rho * W} with (x, y, W) = K^-1 H^-1 G p,
a second-order cone in output pixels, hence convex: when the four corner pixels of a
tile satisfy it, the whole tile does, and no per-pixel test is needed.

Antialiasing: when an output pixel covers more than ANTIALIAS_THRESHOLD photo pixels
everywhere, the photo is first reduced by that factor with INTER_AREA (box average)
and the maps address the reduced level, u_level = (u + 0.5) * s - 0.5 (pixel-centre
convention), which is folded into K. This is an area filter, not a second resampling
of the geometry.
"""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Iterator

import cv2
import numpy as np
from affine import Affine

from rectify.camera import FOLD_MARGIN
from rectify.errors import ImageError, SettingsError

INTERPOLATIONS = {
    "nearest": cv2.INTER_NEAREST,
    "linear": cv2.INTER_LINEAR,
    "cubic": cv2.INTER_CUBIC,
    "lanczos": cv2.INTER_LANCZOS4,
}

#: Default interpolation, chosen by measurement (bench/bench_interpolation.py, table in
#: bench/README.md): synthetic facades photographed through a distorted camera, output GSD
#: 0.4x-1.3x the photo's, compared with the exact box-averaged texture. Cubic beats linear
#: in all six cases (NCC +0.002..0.007, RMSE -11..-24 %; oblique 35 deg at 0.8x: NCC
#: 0.9897 vs 0.9844, RMSE 8.07 vs 10.10 grey levels) and the two-pass pipeline by more
#: (0.9751, 12.73). Lanczos adds at most +0.002 NCC (0.9909 there) for 4-9x the remap time
#: of linear where cubic costs 2x (one 40 MP remap, quiet machine: linear 0.11-0.21 s,
#: cubic 0.24-0.5 s, lanczos 1.1 s). Target centres: within 0.017-0.11 output px for
#: linear, cubic and lanczos alike (nearest 0.15-0.47 px).
DEFAULT_INTERPOLATION = "cubic"

#: Square output tiles (pixels). 1024 keeps the two float32 maps at 8 MB a tile.
DEFAULT_TILE = 1024

#: "auto" antialiasing reduces the photo when every output pixel covers more than this
#: many photo pixels (linear scale, sqrt of the area ratio).
ANTIALIAS_THRESHOLD = 1.5

#: cv2.remap refuses sources (and destinations) of SHRT_MAX pixels or more per side.
_REMAP_MAX = 32767
#: Kernel half-width of the widest interpolation (Lanczos-4) plus one, for source crops.
_KERNEL_PAD = 5


#: Reduced JPEG decodes (libjpeg DCT scaling) by factor, colour and grey.
REDUCED_COLOR = {2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4, 8: cv2.IMREAD_REDUCED_COLOR_8}
REDUCED_GRAYSCALE = {2: cv2.IMREAD_REDUCED_GRAYSCALE_2, 4: cv2.IMREAD_REDUCED_GRAYSCALE_4,
                     8: cv2.IMREAD_REDUCED_GRAYSCALE_8}


def _check_decoded(scale, photo_size, decoded_wh) -> int:
    if scale not in (1, 2, 4, 8):
        raise SettingsError(f"decoded_scale {scale!r}: must be 1, 2, 4 or 8")
    if scale == 1:
        return 1
    if photo_size is None:
        raise SettingsError("a photo decoded at a reduced scale needs photo_size, the raw (width, height)")
    w, h = (int(v) for v in photo_size)
    if tuple(decoded_wh) != (-(-w // scale), -(-h // scale)):
        raise ImageError(f"a {w}x{h} photo decoded at 1/{scale} is {-(-w // scale)}x{-(-h // scale)} pixels, "
                         f"not {decoded_wh[0]}x{decoded_wh[1]}")
    return scale


def decode_scale(camera, transform, grid, photo_size: tuple[int, int], antialias="auto") -> int:
    """The coarsest JPEG decode scale (1, 2, 4 or 8) that loses nothing the output needs: the
    largest s <= the antialias factor :class:`Resampler` would choose for this geometry
    (1 when it would not antialias)."""
    w, h = (int(v) for v in photo_size)
    probe = Resampler(np.zeros((h, w), np.uint8), camera, transform, grid, "nearest", antialias="off")
    factor = probe._choose_level(antialias)              # geometry only: the zeros are never read
    return max([s for s in (1, 2, 4, 8) if s <= factor * (1 + 1e-9)])


@dataclass(frozen=True, eq=False)
class Tile:
    """One tile of a rectified raster.

    row0, col0 : int — position of the tile's top-left pixel in the output grid
    data : (h, w) or (h, w, C) ndarray, the photo's dtype; 0 where not valid
    valid : (h, w) bool — True where the output pixel has a source on the photo
    """

    row0: int
    col0: int
    data: np.ndarray
    valid: np.ndarray

    @property
    def height(self) -> int:
        return int(self.valid.shape[0])

    @property
    def width(self) -> int:
        return int(self.valid.shape[1])

    @property
    def window(self) -> tuple[slice, slice]:
        """(rows, cols) slices of this tile in the whole raster."""
        return (slice(self.row0, self.row0 + self.height), slice(self.col0, self.col0 + self.width))


def _affine_matrix(t: Affine) -> np.ndarray:
    return np.array([[t.a, t.b, t.c], [t.d, t.e, t.f], [0.0, 0.0, 1.0]])


def _fold_radius(camera) -> float:
    """rho: normalised undistorted radius below which the lens model is one-to-one."""
    if camera is None:
        return math.inf
    r = float(getattr(camera, "invertible_radius", math.inf))
    if math.isinf(r):
        return math.inf
    return FOLD_MARGIN * r


class Resampler:
    """Everything that is fixed for one rectification: photo (or its reduced level),
    camera, transform and grid. Build maps and tiles from it.

    photo_image : (h, w) or (h, w, C) ndarray (uint8, uint16 or float32), raw frame
    camera : BrownCamera or None (None: undistorted pixels == photo pixels)
    transform : ProjectiveTransform, undistorted photo pixels -> facade metres
    grid : OutputGrid
    interpolation : "nearest" | "linear" | "cubic" | "lanczos"
    antialias : "auto" | "off" | False | True | float — "auto" reduces the photo when the
        output is coarser than ANTIALIAS_THRESHOLD photo pixels everywhere; True always
        when coarser than 1; a float >= 1 is an explicit reduction factor.
    decoded_scale, photo_size : ``photo_image`` is the photo decoded at 1/decoded_scale
        (libjpeg's DCT scaling, :func:`decode_scale`; 1, 2, 4 or 8) of a photo of
        ``photo_size`` (w, h) raw pixels: ceil(w / s) x ceil(h / s) pixels, reduced pixel k
        covering raw pixels k s .. (k + 1) s - 1, so raw pixel centre u is at
        (u + 0.5) / s - 0.5. The rest of the antialias factor (level_factor / s) is then
        an INTER_AREA box on the reduced image; level_factor must be at least s.
    """

    def __init__(self, photo_image, camera, transform, grid, interpolation: str = DEFAULT_INTERPOLATION,
                 antialias="auto", decoded_scale: int = 1, photo_size: tuple[int, int] | None = None):
        image = np.asarray(photo_image)
        if image.ndim not in (2, 3) or (image.ndim == 3 and not 1 <= image.shape[2] <= 4):
            raise ImageError(f"photo array of shape {image.shape}: expected (h, w) or (h, w, C) with C <= 4")
        if image.dtype not in (np.uint8, np.uint16, np.float32):
            raise ImageError(f"photo pixel type {image.dtype}: expected uint8, uint16 or float32")
        if interpolation not in INTERPOLATIONS:
            raise SettingsError(f"interpolation {interpolation!r}: choose one of {', '.join(INTERPOLATIONS)}")
        h, w = image.shape[:2]
        decoded_scale = _check_decoded(decoded_scale, photo_size, (w, h))
        if decoded_scale > 1:
            w, h = (int(v) for v in photo_size)
        if camera is not None and (camera.width, camera.height) != (w, h):
            raise ImageError(
                f"the photo is {w}x{h} pixels but the camera {getattr(camera, 'name', '')!r} is for "
                f"{camera.width}x{camera.height}; scale it with camera.fit_to_image(width, height)")
        self.photo = image
        self.camera = camera
        self.transform = transform
        self.grid = grid
        self.interpolation = interpolation
        self.photo_size = (w, h)

        H = np.asarray(transform.params, dtype=np.float64)
        # Hinv as the exact matrix inverse: then Hinv [X, Y, 1] = [u, v, 1] / s with s the
        # denominator of H, whose sign on the photographed side is transform.front_sign.
        sign = float(getattr(transform, "front_sign", 1.0))
        self._Mi = sign * np.linalg.inv(H)                    # facade -> (s u, s v, s), s > 0 in front
        self.K = np.eye(3) if camera is None else np.asarray(camera.K, dtype=np.float64)
        self._Kinv = np.linalg.inv(self.K)
        self.rho = _fold_radius(camera)
        self.opencv_model = camera is None or (camera.k4 == 0.0 and camera.skew == 0.0)
        self.dist = np.zeros(5) if camera is None else (camera.dist_opencv if self.opencv_model else None)

        self.decoded_scale = decoded_scale
        self.level_factor = self._choose_level(antialias)
        hr, wr = image.shape[:2]                              # the decoded image
        if self.level_factor < decoded_scale * (1 - 1e-9):
            raise SettingsError(f"the photo was decoded at 1/{decoded_scale} but the output needs 1/"
                                f"{self.level_factor:.3g}: decode it at a finer scale (decode_scale)")
        if self.level_factor > decoded_scale * (1 + 1e-9):
            wl, hl = max(1, round(w / self.level_factor)), max(1, round(h / self.level_factor))
            self.source = cv2.resize(image, (wl, hl), interpolation=cv2.INTER_AREA)
        else:
            wl, hl = wr, hr
            self.source = image
        # raw u -> decoded (u + 0.5) / s - 0.5 -> level (u_d + 0.5) wl / wr - 0.5, so
        # u_level = (u + 0.5) sx - 0.5 with sx = wl / (wr s), folded into the camera matrix.
        sx, sy = wl / (wr * decoded_scale), hl / (hr * decoded_scale)
        self._A = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
        self._K_src = self._A @ self.K
        self.source_size = (wl, hl)
        self._crop = max(wl, hl) >= _REMAP_MAX

    # ------------------------------------------------------------------ geometry
    def tile_matrix(self, row0: int, col0: int) -> np.ndarray:
        """(3, 3): tile pixel (c, r, 1) -> homogeneous undistorted photo pixel (s u, s v, s),
        s > 0 in front of the camera."""
        G = _affine_matrix(self.grid.transform @ Affine.translation(col0 + 0.5, row0 + 0.5))
        return self._Mi @ G

    def footprint(self, n: int = 24) -> np.ndarray:
        """Photo pixels covered by one output pixel (sqrt of the area ratio) at up to n x n
        sample output pixels that are valid; (M,) float64, empty if none is valid."""
        g = self.grid
        cols = np.unique(np.linspace(0, g.width - 1, min(n, g.width)).round())
        rows = np.unique(np.linspace(0, g.height - 1, min(n, g.height)).round())
        C, R = np.meshgrid(cols, rows)
        p = np.column_stack([C.ravel(), R.ravel()])
        uv0, ok0 = self.source_points(p)
        uv1, ok1 = self.source_points(p + [1.0, 0.0])
        uv2, ok2 = self.source_points(p + [0.0, 1.0])
        ok = ok0 & ok1 & ok2
        J1, J2 = uv1 - uv0, uv2 - uv0
        det = np.abs(J1[:, 0] * J2[:, 1] - J1[:, 1] * J2[:, 0])
        return np.sqrt(det[ok])

    def source_points(self, colrow) -> tuple[np.ndarray, np.ndarray]:
        """Exact float64 chain for (N, 2) output pixels (col, row) of the whole grid.

        Returns (uv (N, 2) photo pixels of the *full-resolution* photo, valid (N,) bool).
        This is the reference the fast maps are tested against.
        """
        p = np.asarray(colrow, dtype=np.float64).reshape(-1, 2)
        q = np.column_stack([p, np.ones(len(p))]) @ self.tile_matrix(0, 0).T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv_u = q[:, :2] / q[:, 2:3]
        front = q[:, 2] > 0
        if self.camera is not None:
            uv = np.asarray(self.camera.distort(uv_u), dtype=np.float64)
            front &= np.asarray(self.camera.valid_undistorted(uv_u), dtype=bool)
        else:
            uv = uv_u
        w, h = self.photo_size
        on = (uv[:, 0] >= -0.5) & (uv[:, 0] <= w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= h - 0.5)
        return uv, front & on & np.isfinite(uv).all(axis=1)

    def _choose_level(self, antialias) -> float:
        if antialias in (False, None, "off", "none", 0):
            return 1.0
        if isinstance(antialias, (int, float)) and not isinstance(antialias, bool):
            if not (math.isfinite(antialias) and antialias >= 1.0):
                raise SettingsError(f"antialias factor {antialias!r}: must be a number >= 1 (photo pixels per output pixel)")
            return float(antialias)
        if antialias not in ("auto", True, "on"):
            raise SettingsError(f"antialias {antialias!r}: use 'auto', 'off' or a reduction factor >= 1")
        fp = self.footprint()
        if fp.size == 0:
            return 1.0
        smallest = float(fp.min())   # reduce no part of the facade below its output resolution
        threshold = 1.0 if antialias is True or antialias == "on" else ANTIALIAS_THRESHOLD
        return smallest if smallest > threshold else 1.0

    # ------------------------------------------------------------------ maps
    def maps(self, row0: int, col0: int, height: int, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Source maps of one tile, addressing :attr:`source` (the photo or its reduced level).

        Returns (map_u, map_v) (height, width) float32 and valid (height, width) uint8
        (255 valid, 0 nodata).
        """
        map_u, map_v, valid = self._maps(row0, col0, height, width)
        if valid is None:
            valid = np.full((height, width), 255, np.uint8)
        return map_u, map_v, valid

    def _maps(self, row0: int, col0: int, height: int, width: int):
        """As :meth:`maps`, but valid is None when the whole tile is valid."""
        M = self.tile_matrix(row0, col0)
        N = self._Kinv @ M                                   # tile px -> (s x, s y, s), normalised
        if self.opencv_model:
            R = np.linalg.inv(N)
            map_u, map_v = cv2.initUndistortRectifyMap(self._K_src, self.dist, R, np.eye(3),
                                                       (int(width), int(height)), cv2.CV_32FC1)
            cone = self._cone_mask(N, height, width)
        else:
            map_u, map_v, cone = self._numpy_maps(M, height, width)
            if cv2.countNonZero(cone) == cone.size:
                cone = None
        wl, hl = self.source_size
        if cone is None and self._border_inside(map_u, map_v):
            # Inside the fold the map is one-to-one and continuous, so the tile's image is the
            # region its border encloses: border inside the (convex) photo => all inside.
            return map_u, map_v, None
        valid = cv2.inRange(map_u, -0.5, wl - 0.5)
        cv2.bitwise_and(valid, cv2.inRange(map_v, -0.5, hl - 0.5), dst=valid)
        if cone is not None:
            cv2.bitwise_and(valid, cone, dst=valid)
        return map_u, map_v, valid

    def _border_inside(self, map_u: np.ndarray, map_v: np.ndarray) -> bool:
        wl, hl = self.source_size
        for m, hi in ((map_u, wl - 0.5), (map_v, hl - 0.5)):
            for edge in (m[0], m[-1], m[:, 0], m[:, -1]):
                if not (edge.min() >= -0.5 and edge.max() <= hi):   # False for NaN as well
                    return False
        return True

    def _cone_test(self, N: np.ndarray, c: np.ndarray, r: np.ndarray) -> np.ndarray:
        x = N[0, 0] * c + N[0, 1] * r + N[0, 2]
        y = N[1, 0] * c + N[1, 1] * r + N[1, 2]
        W = N[2, 0] * c + N[2, 1] * r + N[2, 2]
        if math.isinf(self.rho):
            return W > 0
        return (W > 0) & (x * x + y * y < (self.rho * W) ** 2)

    def _cone_mask(self, N: np.ndarray, height: int, width: int) -> np.ndarray | None:
        """None when the whole tile is in front and inside the fold (convexity: test the
        corners), else a (height, width) uint8 mask."""
        cc = np.array([0.0, width - 1.0, 0.0, width - 1.0])
        rr = np.array([0.0, 0.0, height - 1.0, height - 1.0])
        if self._cone_test(N, cc, rr).all():
            return None
        c = np.arange(width, dtype=np.float64)[None, :]
        r = np.arange(height, dtype=np.float64)[:, None]
        return self._cone_test(N, c, r).astype(np.uint8) * np.uint8(255)

    def _numpy_maps(self, M: np.ndarray, height: int, width: int, rows_per_chunk: int = 256):
        """float64 chain via camera.distort, for models OpenCV cannot hold (k4, skew)."""
        map_u = np.empty((height, width), np.float32)
        map_v = np.empty((height, width), np.float32)
        cone = np.empty((height, width), np.uint8)
        c = np.arange(width, dtype=np.float64)
        for r0 in range(0, height, rows_per_chunk):
            r1 = min(height, r0 + rows_per_chunk)
            C, R = np.meshgrid(c, np.arange(r0, r1, dtype=np.float64))
            q = np.stack([C.ravel(), R.ravel(), np.ones(C.size)], axis=1) @ M.T
            with np.errstate(divide="ignore", invalid="ignore"):
                uv_u = q[:, :2] / q[:, 2:3]
            ok = (q[:, 2] > 0) & np.asarray(self.camera.valid_undistorted(uv_u), dtype=bool)
            uv = np.asarray(self.camera.distort(uv_u), dtype=np.float64)
            uv = uv @ self._A[:2, :2].T + self._A[:2, 2]
            map_u[r0:r1] = uv[:, 0].reshape(r1 - r0, width)
            map_v[r0:r1] = uv[:, 1].reshape(r1 - r0, width)
            cone[r0:r1] = (ok.reshape(r1 - r0, width)).astype(np.uint8) * np.uint8(255)
        return map_u, map_v, cone

    # ------------------------------------------------------------------ pixels
    def tile(self, row0: int, col0: int, height: int, width: int, out: np.ndarray | None = None,
             out_valid: np.ndarray | None = None, maps=None) -> Tile:
        """Rectify one tile; write into ``out``/``out_valid`` views when given.

        maps : the tile's ``_maps`` result when computed ahead (see :meth:`tiles`).
        """
        map_u, map_v, valid8 = maps if maps is not None else self._maps(row0, col0, height, width)
        shape = (height, width) + self.source.shape[2:]
        data = out if out is not None else np.empty(shape, self.source.dtype)
        valid = out_valid if out_valid is not None else np.empty((height, width), bool)
        if valid8 is None:
            n_valid = height * width
            valid8 = np.full((height, width), 255, np.uint8) if self._crop else None
        else:
            n_valid = cv2.countNonZero(valid8)
        if n_valid == 0:
            data[...] = 0
            valid[...] = False
            return Tile(row0, col0, data, valid)
        src, map_u, map_v = self._source_for(map_u, map_v, valid8)
        cv2.remap(src, map_u, map_v, INTERPOLATIONS[self.interpolation], dst=data,
                  borderMode=cv2.BORDER_REPLICATE)
        if n_valid == height * width:
            valid[...] = True
        else:
            np.greater(valid8, 0, out=valid)
            data[~valid] = 0
        return Tile(row0, col0, data, valid)

    def _source_for(self, map_u, map_v, valid8):
        """The source and maps for remap; a crop around the tile's footprint when the
        source is too large for cv2.remap (SHRT_MAX per side)."""
        if not self._crop:
            return self.source, map_u, map_v
        sel = valid8 > 0
        u, v = map_u[sel], map_v[sel]
        wl, hl = self.source_size
        u0 = max(0, int(math.floor(u.min())) - _KERNEL_PAD)
        v0 = max(0, int(math.floor(v.min())) - _KERNEL_PAD)
        u1 = min(wl, int(math.ceil(u.max())) + _KERNEL_PAD + 1)
        v1 = min(hl, int(math.ceil(v.max())) + _KERNEL_PAD + 1)
        if u1 - u0 >= _REMAP_MAX or v1 - v0 >= _REMAP_MAX:
            raise ImageError(
                f"one output tile reads {u1 - u0}x{v1 - v0} photo pixels, beyond OpenCV's limit of "
                f"{_REMAP_MAX - 1}; use a smaller tile or a coarser GSD with antialiasing")
        # Invalid pixels may hold wild values; park them inside the crop (they are zeroed later).
        map_u = np.where(sel, map_u - u0, 0).astype(np.float32)
        map_v = np.where(sel, map_v - v0, 0).astype(np.float32)
        return self.source[v0:v1, u0:u1], map_u, map_v

    def windows(self, tile: int = DEFAULT_TILE) -> list[tuple[int, int, int, int]]:
        """(row0, col0, height, width) of every tile, row-major."""
        tile = _check_tile(tile)
        g = self.grid
        return [(r, c, min(tile, g.height - r), min(tile, g.width - c))
                for r in range(0, g.height, tile) for c in range(0, g.width, tile)]

    def tiles(self, tile: int = DEFAULT_TILE, out: np.ndarray | None = None,
              out_valid: np.ndarray | None = None) -> Iterator[Tile]:
        """All tiles of the grid in row-major order.

        out, out_valid : optional whole-grid arrays ((H, W[, C]) source dtype, (H, W) bool);
            when given each Tile's data/valid are views into them, filled in place.
        The maps of the next tile are built in a helper thread while the current tile is
        remapped (both release the GIL), which hides part of the map cost (~10 %).
        """
        windows = self.windows(tile)
        if out is not None and (out.shape[:2] != self.grid.shape or out.dtype != self.source.dtype):
            raise SettingsError(f"out array {out.shape} {out.dtype}: expected {self.grid.shape} {self.source.dtype}")
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="rectify-maps") as pool:
            pending = pool.submit(self._maps, *windows[0])
            try:
                for i, (r, c, h, w) in enumerate(windows):
                    maps = pending.result()
                    if i + 1 < len(windows):
                        pending = pool.submit(self._maps, *windows[i + 1])
                    d = None if out is None else out[r:r + h, c:c + w]
                    m = None if out_valid is None else out_valid[r:r + h, c:c + w]
                    yield self.tile(r, c, h, w, out=d, out_valid=m, maps=maps)
            finally:
                pending.cancel()


def _check_tile(tile) -> int:
    if isinstance(tile, bool) or not isinstance(tile, (int, np.integer)) or tile < 16 or tile >= _REMAP_MAX:
        raise SettingsError(f"tile size {tile!r}: must be a whole number of pixels in 16..{_REMAP_MAX - 1}")
    return int(tile)


def rectify_tiles(photo_image, camera, transform, grid, interpolation: str = DEFAULT_INTERPOLATION,
                  tile: int = DEFAULT_TILE, antialias="auto") -> Iterator[Tile]:
    """Rectify tile by tile: an iterator of :class:`Tile` in row-major order.

    photo_image : (h, w) or (h, w, C) uint8/uint16/float32 — raw sensor frame
    camera : BrownCamera of the photo's size, or None (no distortion)
    transform : ProjectiveTransform — undistorted photo pixels -> facade metres
    grid : OutputGrid — the output raster
    Memory: the photo (plus a reduced level when antialiasing) and one tile.
    """
    _check_tile(tile)
    return Resampler(photo_image, camera, transform, grid, interpolation, antialias).tiles(tile)


def rectify_array(photo_image, camera, transform, grid, interpolation: str = DEFAULT_INTERPOLATION,
                  tile: int = DEFAULT_TILE, antialias="auto") -> tuple[np.ndarray, np.ndarray]:
    """Rectify the whole grid: (data (H, W[, C]) photo dtype, valid (H, W) bool).

    The output is allocated once and filled tile by tile (remap writes into it).
    """
    tile = _check_tile(tile)
    rs = Resampler(photo_image, camera, transform, grid, interpolation, antialias)
    data = np.empty(grid.shape + rs.source.shape[2:], rs.source.dtype)
    valid = np.empty(grid.shape, bool)
    for _ in rs.tiles(tile, out=data, out_valid=valid):
        pass
    return data, valid
