"""ONE resampling: output grid -> facade XY -> H^-1 -> Brown forward model -> photo -> remap.

For every output pixel centre (col, row) of an :class:`~rectify.grid.OutputGrid`:

    (X, Y) = grid.transform @ (col + 0.5, row + 0.5)              facade metres
    (u_u, v_u) = H^-1 (X, Y)                                      undistorted photo pixels
    (u, v) = camera.distort(u_u, v_u)                             photo pixels (raw frame)
    out[row, col] = photo interpolated at (u, v)                  cv2.remap

The photo is never undistorted to an intermediate image and warped again (two
interpolations blur, and cost twice the time).

Fast path (OpenCV 5): the whole chain for one tile is one call of
``cv2.initUndistortRectifyMap``. Its documented algorithm for a destination pixel (c, r):

    (x, y) = newK^-1 (c, r, 1);  (X, Y, W) = R^-1 (x, y, 1);  x' = X/W, y' = Y/W
    (x'', y'') = Brown(x', y');  map = K (x'', y'', 1)

With newK = I and R^-1 = K^-1 · H^-1 · G, where G (3x3) is the affine from tile
pixel (c, r) to facade (X, Y) of that pixel's centre, x' y' are exactly the normalised
undistorted coordinates of the chain above, so the map is output pixel -> photo pixel.
Exact maps are float32 (OpenCV computes in double): within about half a float32 ulp of
the float64 numpy chain, 3.5e-4 px at most over a 7296 x 5472 photo of the Huawei P20 Pro
(tests/test_resample.py checks < 1e-3 px); another tile offset may change one ulp.

Cameras OpenCV cannot hold (k4 = r^8, skew) take a numpy float64 path through
``camera.distort`` per tile.

Interpolated maps (the default): most tiles evaluate the exact map above (either path) only
on nodes every s output pixels and interpolate it bilinearly to every pixel
(:mod:`rectify.resample.source_maps`). s is the coarsest of NODE_SPACINGS whose error, measured on
that tile at every cell's edge midpoints and centre, doubled, plus float32 rounding, stays
under ``map_tolerance`` (MAP_TOLERANCE = 0.01 full-resolution photo pixels). Tiles whose
node region crosses the horizon or reaches the fold, tiles under 64 x 64 pixels, and tiles
where no spacing passes (e.g. an output many times coarser than the photo without
antialiasing) are exact: s = 1 (:attr:`Resampler.node_spacings`). On the bench (P20, 25
degrees oblique, 7191 x 5542 px out) s = 16 on 40 tiles of 1024^2 and 8 on 8, the map
within 3.2e-3 px of the float64 chain at every pixel, for 1.4-2.9 ms of CPU a tile instead
of 4.1-4.8 ms (both with the map buffers reused from tile to tile, which saves another ~5 ms);
tests/test_resample_maps.py checks every pixel of bench, near-fold, oblique, affine and
random-camera grids against :meth:`Resampler.source_points` within each tile's bound.

Nodata: an output pixel is valid only if (a) its facade point is in front of the
camera (W > 0: OpenCV divides by W whatever its sign, so points behind the horizon
would map into the photo mirrored), (b) its undistorted point lies inside the fold of
the lens model (``camera.valid_undistorted``; beyond it the polynomial folds back into
the photo), and (c) its source lies on the photo, u in [-0.5, w - 0.5], v in [-0.5,
h - 0.5]. Invalid pixels are 0 in ``data`` and False in ``valid``; they are never
stretched edge. We remap with BORDER_REPLICATE so that valid pixels within the outer
half pixel or the kernel radius of the photo edge are not darkened by a constant
border, and then zero the invalid ones from the explicit mask. The mask is that of
:meth:`Resampler.source_points` pixel for pixel, whatever the node spacing or the tiling:
pixels whose map lies within the map's error bound of the photo edge (0.01 px when
interpolated, four float32 ulp when exact) are decided by the float64 chain.

(a) and (b) together are {p : ||(x, y)|| <= rho * W} with (x, y, W) = K^-1 H^-1 G p,
a second-order cone in output pixels, hence convex: when the four corner pixels of a
tile satisfy it, the whole tile does, and no per-pixel test is needed. With tangential
terms the 2-D map can fold slightly inside rho; the cone test then uses the smaller
``rho_sure`` (sampled, with a 2 % margin) and the pixels between the two radii are decided
by ``camera.valid_undistorted``.

Antialiasing (:mod:`rectify.resample.sampling`): when an output pixel covers more than
ANTIALIAS_THRESHOLD photo pixels everywhere, the photo is first reduced by that factor with
INTER_AREA (box average) and the maps address the reduced level, u_level = (u + 0.5) * s - 0.5
(pixel-centre convention), which is folded into K. This is an area filter, not a second
resampling of the geometry.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np
from affine import Affine

from rectify.errors import ImageError, SettingsError
from rectify.resample.masks import cone_mask, cone_test, validity
from rectify.resample.sampling import (
    DECODED_CLOSE_ENOUGH,
    DEFAULT_INTERPOLATION,
    INTERPOLATIONS,
    check_decoded,
    choose_level,
)
from rectify.resample.source_maps import (
    MIN_NODE_PIXELS,
    NODE_SPACINGS,
    MapBuffers,
    fold_radius,
    interpolation_bound,
    node_grid,
    sure_radius,
    upsample_nodes,
)

#: Square output tiles (pixels). 1024 keeps the two float32 maps at 8 MB a tile.
DEFAULT_TILE = 1024

#: cv2.remap refuses sources (and destinations) of SHRT_MAX pixels or more per side.
_REMAP_MAX = 32767
#: Kernel half-width of the widest interpolation (Lanczos-4) plus one, for source crops.
_KERNEL_PAD = 5

#: Default bound (full-resolution photo pixels) on the error of the interpolated source maps
#: against the exact float64 chain; 0 builds every map pixel by pixel.
MAP_TOLERANCE = 0.01


def decode_scale(camera, surface, grid, photo_size: tuple[int, int], antialias="auto", kind=None) -> int:
    """The coarsest JPEG decode scale (1, 2, 4 or 8) that loses nothing the output needs: the
    largest s <= the antialias factor the resampler ``kind`` (default :class:`Resampler`) would
    choose for this geometry (1 when it would not antialias)."""
    w, h = (int(v) for v in photo_size)
    probe = (kind or Resampler)(np.zeros((h, w), np.uint8), camera, surface, grid, "nearest", antialias="off")
    factor = probe._choose_level(antialias)  # geometry only: the zeros are never read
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


class Resampler:
    """Everything that is fixed for one rectification: photo (or its reduced level),
    camera, surface and grid. Build maps and tiles from it.

    photo_image : (h, w) or (h, w, C) ndarray (uint8, uint16 or float32), raw frame
    camera : BrownCamera or None (None: undistorted pixels == photo pixels)
    surface : PlaneSurface (:mod:`rectify.surface`), facade metres -> undistorted photo pixels;
        the fused OpenCV maps need its 3 x 3 (``photo_homography``)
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
    map_tolerance : float — bound (full-resolution photo pixels) on the error of the source
        maps when they are interpolated from a coarse grid of nodes (MAP_TOLERANCE); 0: exact
        per-pixel maps everywhere. :attr:`node_spacings` records each tile's choice.
    """

    def __init__(
        self,
        photo_image,
        camera,
        surface,
        grid,
        interpolation: str = DEFAULT_INTERPOLATION,
        antialias="auto",
        decoded_scale: int = 1,
        photo_size: tuple[int, int] | None = None,
        map_tolerance: float = MAP_TOLERANCE,
    ):
        image = np.asarray(photo_image)
        if image.ndim not in (2, 3) or (image.ndim == 3 and not 1 <= image.shape[2] <= 4):
            raise ImageError(f"photo array of shape {image.shape}: expected (h, w) or (h, w, C) with C <= 4")
        if image.dtype not in (np.uint8, np.uint16, np.float32):
            raise ImageError(f"photo pixel type {image.dtype}: expected uint8, uint16 or float32")
        if interpolation not in INTERPOLATIONS:
            raise SettingsError(f"interpolation {interpolation!r}: choose one of {', '.join(INTERPOLATIONS)}")
        h, w = image.shape[:2]
        decoded_scale = check_decoded(decoded_scale, photo_size, (w, h))
        if decoded_scale > 1 and photo_size is not None:  # check_decoded refuses a reduced decode without it
            w, h = (int(v) for v in photo_size)
        if camera is not None and (camera.width, camera.height) != (w, h):
            raise ImageError(
                f"the photo is {w}x{h} pixels but the camera {getattr(camera, 'name', '')!r} is for "
                f"{camera.width}x{camera.height}; scale it with camera.fit_to_image(width, height)"
            )
        self.photo = image
        self.camera = camera
        self.surface = surface
        self.grid = grid
        self.interpolation = interpolation
        self.photo_size = (w, h)
        if not (isinstance(map_tolerance, (int, float)) and 0.0 <= map_tolerance < 1.0):
            raise SettingsError(f"map_tolerance {map_tolerance!r}: a number of photo pixels in [0, 1)")
        self.map_tolerance = float(map_tolerance)
        #: (row0, col0) -> node spacing of the tile's maps (1: exact per pixel), filled by :meth:`maps`
        self.node_spacings: dict[tuple[int, int], int] = {}
        self._public = MapBuffers(shared=True)  # for maps(): reused once the caller lets go
        self._public_lock = threading.Lock()

        # A plane's exact inverse H, oriented: facade -> (s u, s v, s), s > 0 in front (SurfaceResampler: none).
        self._Mi = surface.photo_homography(oriented=True) if hasattr(surface, "photo_homography") else None
        self.K = np.eye(3) if camera is None else np.asarray(camera.K, dtype=np.float64)
        self._Kinv = np.linalg.inv(self.K)
        self.rho = fold_radius(camera)
        self._rho_sure: float | None = None  # sure_radius, on first use
        self.opencv_model = camera is None or (camera.k4 == 0.0 and camera.skew == 0.0)
        self.dist = np.zeros(5) if camera is None else (camera.dist_opencv if self.opencv_model else None)

        self.decoded_scale = decoded_scale
        self.level_factor = self._choose_level(antialias)
        if antialias == "auto" and decoded_scale <= self.level_factor <= decoded_scale * DECODED_CLOSE_ENOUGH:
            # The reduced decode is within 10 % of the level: a box over at most 1.1 of its
            # pixels (weights <= 0.1 on the neighbours) is not worth its cost (0.03-0.06 s on 10 MP).
            self.level_factor = float(decoded_scale)
        hr, wr = image.shape[:2]  # the decoded image
        if self.level_factor < decoded_scale * (1 - 1e-9):
            raise SettingsError(
                f"the photo was decoded at 1/{decoded_scale} but the output needs 1/"
                f"{self.level_factor:.3g}: decode it at a finer scale (decode_scale)"
            )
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
        """The antialias factor for ``antialias`` on this geometry (:func:`choose_level`)."""
        return choose_level(antialias, self.footprint)

    # ------------------------------------------------------------------ maps
    def maps(self, row0: int, col0: int, height: int, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Source maps of one tile, addressing :attr:`source` (the photo or its reduced level).

        Returns (map_u, map_v) (height, width) float32 and valid (height, width) uint8
        (255 valid, 0 nodata). Their memory is reused by a later call only once no view of
        them is alive, so arrays the caller keeps are never overwritten.
        """
        with self._public_lock:  # one user of the shared buffers at a time
            map_u, map_v, valid = self._maps(row0, col0, height, width, self._public)
            if valid is None:
                valid = self._public.get("valid", (height, width), dtype=np.uint8)
                valid.fill(255)
            self._public.drop("near", "tmp")  # the validity's scratch: not kept
        return map_u, map_v, valid

    def _maps(self, row0: int, col0: int, height: int, width: int, buffers: MapBuffers | None = None):
        """As :meth:`maps`, but valid is None when the whole tile is valid; the maps and the
        mask are written into ``buffers`` when given (reused from tile to tile)."""
        buffers = buffers or MapBuffers(reuse=False)
        M = self.tile_matrix(row0, col0)
        N = self._Kinv @ M  # tile px -> (s x, s y, s), normalised
        s, nodes_u, nodes_v, _ = self._node_plan(M, N, height, width)
        self.node_spacings[(row0, col0)] = s
        if s > 1:
            # Inside the cone over the whole node region (checked by the plan): no cone mask.
            map_u = upsample_nodes(nodes_u, s, height, width, buffers.get("u", nodes_u.shape, s))
            map_v = upsample_nodes(nodes_v, s, height, width, buffers.get("v", nodes_v.shape, s))
            cone = None
            delta = self.map_tolerance * min(self._A[0, 0], self._A[1, 1])
        else:
            map_u, map_v, cone = self._exact_maps(M, N, height, width, buffers)
            delta = 4.0 * float(np.spacing(np.float32(max(self.source_size))))  # float32 rounding
        return (
            map_u,
            map_v,
            validity(map_u, map_v, cone, delta, buffers, self.source_size, lambda c, r: self._chain(M, c, r)),
        )

    def _exact_maps(self, M: np.ndarray, N: np.ndarray, height: int, width: int, buffers: MapBuffers | None = None):
        """(map_u, map_v, cone) per pixel; cone None when the whole grid is in the cone."""
        if self.opencv_model:
            size = (int(height), int(width))
            kw = {} if buffers is None else {"map1": buffers.get("u", size), "map2": buffers.get("v", size)}
            map_u, map_v = cv2.initUndistortRectifyMap(
                self._K_src, self.dist, np.linalg.inv(N), np.eye(3), size[::-1], cv2.CV_32FC1, **kw
            )
            return (
                map_u,
                map_v,
                cone_mask(N, height, width, self.rho_sure, self.rho, lambda c, r: self._chain(M, c, r)[2]),
            )
        map_u, map_v, cone = self._numpy_maps(M, height, width)
        return map_u, map_v, (None if cv2.countNonZero(cone) == cone.size else cone)

    def node_spacing(self, row0: int, col0: int, height: int, width: int) -> tuple[int, float]:
        """(s, bound) for one tile: its maps are interpolated from nodes every s output pixels
        with an error below ``bound`` full-resolution photo pixels; s = 1: exact per pixel."""
        M = self.tile_matrix(row0, col0)
        s, _, _, bound = self._node_plan(M, self._Kinv @ M, height, width)
        return s, bound

    def _node_plan(self, M: np.ndarray, N: np.ndarray, height: int, width: int):
        """(s, nodes_u, nodes_v, bound): the coarsest node spacing s of NODE_SPACINGS whose
        bilinear interpolation stays within ``map_tolerance`` (full-resolution photo pixels),
        measured on this tile (rectify.resample.source_maps). The node region (the tile and one node
        of margin) must lie inside the sure cone (corners: convexity), where the map is
        analytic and one-to-one; else, for small tiles, and where no spacing passes: s = 1.
        """
        sx_min = min(self._A[0, 0], self._A[1, 1])
        budget = self.map_tolerance * sx_min  # in level pixels
        if budget <= 0 or height * width < MIN_NODE_PIXELS:
            return 1, None, None, 0.0
        predicted = None
        for s in (s for s in NODE_SPACINGS if 2 * s <= min(height, width)):
            if predicted is not None and predicted[0] * (s / predicted[1]) ** 2 >= budget:
                continue  # error ~ s^2: fails without measuring
            S, fr, fc = node_grid(s, height, width)
            corners = np.array([0.0, fc - 1, 0, fc - 1]), np.array([0.0, 0, fr - 1, fr - 1])
            if not cone_test(N @ S, *corners, self.rho_sure).all():
                continue
            fine_u, fine_v, cone = self._exact_maps(M @ S, N @ S, fr, fc)
            if cone is not None:  # the numpy path's own fold test
                continue
            bound = interpolation_bound(fine_u, fine_v)
            if bound < budget:  # False for NaN
                return s, fine_u[::2, ::2].copy(), fine_v[::2, ::2].copy(), bound / sx_min
            predicted = (bound, s)
        return 1, None, None, 0.0

    @property
    def rho_sure(self) -> float:
        """Normalised radius inside which every point is valid (:func:`~rectify.resample.source_maps.sure_radius`)."""
        if self._rho_sure is None:
            self._rho_sure = sure_radius(self.camera, self.rho)
        return self._rho_sure

    def _chain(self, M: np.ndarray, c: np.ndarray, r: np.ndarray):
        """float64 chain for tile pixels (c, r) (1-D arrays): (u, v) in level pixels and
        ok (in front and inside the fold), through camera.distort as :meth:`source_points`."""
        q = np.stack([c, r, np.ones(c.size)], axis=1) @ M.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv_u = q[:, :2] / q[:, 2:3]
        ok = q[:, 2] > 0
        if self.camera is not None:
            ok &= np.asarray(self.camera.valid_undistorted(uv_u), dtype=bool)
            uv_u = np.asarray(self.camera.distort(uv_u), dtype=np.float64)
        uv = uv_u @ self._A[:2, :2].T + self._A[:2, 2]
        with np.errstate(invalid="ignore"):
            ok &= np.isfinite(uv).all(axis=1)
        return uv[:, 0], uv[:, 1], ok

    def _numpy_maps(self, M: np.ndarray, height: int, width: int, rows_per_chunk: int = 256):
        """float64 chain via camera.distort, for models OpenCV cannot hold (k4, skew)."""
        map_u = np.empty((height, width), np.float32)
        map_v = np.empty((height, width), np.float32)
        cone = np.empty((height, width), np.uint8)
        c = np.arange(width, dtype=np.float64)
        for r0 in range(0, height, rows_per_chunk):
            r1 = min(height, r0 + rows_per_chunk)
            C, R = np.meshgrid(c, np.arange(r0, r1, dtype=np.float64))
            u, v, ok = self._chain(M, C.ravel(), R.ravel())
            map_u[r0:r1] = u.reshape(r1 - r0, width)
            map_v[r0:r1] = v.reshape(r1 - r0, width)
            cone[r0:r1] = (ok.reshape(r1 - r0, width)).astype(np.uint8) * np.uint8(255)
        return map_u, map_v, cone

    # ------------------------------------------------------------------ pixels
    def tile(
        self,
        row0: int,
        col0: int,
        height: int,
        width: int,
        out: np.ndarray | None = None,
        out_valid: np.ndarray | None = None,
        maps=None,
    ) -> Tile:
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
        cv2.remap(src, map_u, map_v, INTERPOLATIONS[self.interpolation], dst=data, borderMode=cv2.BORDER_REPLICATE)
        if n_valid == height * width:
            valid[...] = True
        else:
            np.greater(valid8, 0, out=valid)
            # zero the nodata pixels; numpy's data[~valid] = 0 takes 27 ms on a 1024^2 RGB tile
            # (OpenCV takes the scalar 0 as src2; its stubs only list arrays)
            cv2.bitwise_and(data, 0, dst=data, mask=cv2.bitwise_not(valid8))  # type: ignore[call-overload]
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
                f"{_REMAP_MAX - 1}; use a smaller tile or a coarser GSD with antialiasing"
            )
        # Invalid pixels may hold wild values; park them inside the crop (they are zeroed later).
        map_u = np.where(sel, map_u - u0, 0).astype(np.float32)
        map_v = np.where(sel, map_v - v0, 0).astype(np.float32)
        return self.source[v0:v1, u0:u1], map_u, map_v

    def windows(self, tile: int = DEFAULT_TILE) -> list[tuple[int, int, int, int]]:
        """(row0, col0, height, width) of every tile, row-major."""
        tile = _check_tile(tile)
        g = self.grid
        return [
            (r, c, min(tile, g.height - r), min(tile, g.width - c))
            for r in range(0, g.height, tile)
            for c in range(0, g.width, tile)
        ]

    def tiles(
        self, tile: int = DEFAULT_TILE, out: np.ndarray | None = None, out_valid: np.ndarray | None = None
    ) -> Iterator[Tile]:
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
            # two sets of map buffers: tile i is remapped from one while tile i + 1's maps fill the other
            buffers = (MapBuffers(), MapBuffers())
            pending = pool.submit(self._maps, *windows[0], buffers[0])
            try:
                for i, (r, c, h, w) in enumerate(windows):
                    maps = pending.result()
                    if i + 1 < len(windows):
                        pending = pool.submit(self._maps, *windows[i + 1], buffers[(i + 1) % 2])
                    d = None if out is None else out[r : r + h, c : c + w]
                    m = None if out_valid is None else out_valid[r : r + h, c : c + w]
                    yield self.tile(r, c, h, w, out=d, out_valid=m, maps=maps)
            finally:
                pending.cancel()

    def empty_output(self) -> tuple[np.ndarray, np.ndarray]:
        """(data (H, W[, C]) source dtype, valid (H, W) bool): whole-grid arrays, not yet
        filled, for :meth:`fill`."""
        return (np.empty(self.grid.shape + self.source.shape[2:], self.source.dtype), np.empty(self.grid.shape, bool))

    def fill(
        self, data: np.ndarray, valid: np.ndarray, tile: int = DEFAULT_TILE, *, on_rows=None, progress=None
    ) -> None:
        """Rectify every tile into ``data`` / ``valid`` (:meth:`empty_output`); as each band
        of tile rows is complete, ``on_rows(r0, r1)`` and ``progress(done_rows, total_rows)``
        are called (both optional)."""
        for t in self.tiles(tile, out=data, out_valid=valid):
            if t.col0 + t.width == self.grid.width:  # the last tile of a band of rows
                if on_rows is not None:
                    on_rows(t.row0, t.row0 + t.height)
                if progress:
                    progress(t.row0 + t.height, self.grid.height)


def _check_tile(tile) -> int:
    if isinstance(tile, bool) or not isinstance(tile, (int, np.integer)) or tile < 16 or tile >= _REMAP_MAX:
        raise SettingsError(f"tile size {tile!r}: must be a whole number of pixels in 16..{_REMAP_MAX - 1}")
    return int(tile)


def rectify_tiles(
    photo_image,
    camera,
    surface,
    grid,
    interpolation: str = DEFAULT_INTERPOLATION,
    tile: int = DEFAULT_TILE,
    antialias="auto",
    map_tolerance: float = MAP_TOLERANCE,
) -> Iterator[Tile]:
    """Rectify tile by tile: an iterator of :class:`Tile` in row-major order.

    photo_image : (h, w) or (h, w, C) uint8/uint16/float32 — raw sensor frame
    camera : BrownCamera of the photo's size, or None (no distortion)
    surface : PlaneSurface — facade metres -> undistorted photo pixels
    grid : OutputGrid — the output raster
    map_tolerance : photo pixels, see :class:`Resampler`
    Memory: the photo (plus a reduced level when antialiasing) and one tile.
    """
    _check_tile(tile)
    return Resampler(photo_image, camera, surface, grid, interpolation, antialias, map_tolerance=map_tolerance).tiles(
        tile
    )


def rectify_array(
    photo_image,
    camera,
    surface,
    grid,
    interpolation: str = DEFAULT_INTERPOLATION,
    tile: int = DEFAULT_TILE,
    antialias="auto",
    map_tolerance: float = MAP_TOLERANCE,
) -> tuple[np.ndarray, np.ndarray]:
    """Rectify the whole grid: (data (H, W[, C]) photo dtype, valid (H, W) bool).

    The output is allocated once and filled tile by tile (remap writes into it).
    """
    tile = _check_tile(tile)
    rs = Resampler(photo_image, camera, surface, grid, interpolation, antialias, map_tolerance=map_tolerance)
    data, valid = rs.empty_output()
    rs.fill(data, valid, tile)
    return data, valid
