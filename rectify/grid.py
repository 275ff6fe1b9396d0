"""The output raster grid of a rectified facade, and the automatic extent.

Conventions (docs/ARCHITECTURE.md, "Conventions"):

- Facade (X, Y) in metres, X to the right along the facade, Y up.
- The grid is one :class:`affine.Affine`, ``transform = Affine.translation(X_left, Y_top)
  @ Affine.scale(gsd, -gsd)``, mapping (col, row) of pixel *corners* to (X, Y). The
  centre of output pixel (col, row) is ``transform @ (col + 0.5, row + 0.5)``. World
  files hold the centre of the top-left pixel, half a pixel in from the corner.
- The same object defines the GeoTIFF transform, the world file, the DXF image
  placement and texture coordinates, so there is exactly one place that rounds.
"""

from __future__ import annotations

import math
import unicodedata
from dataclasses import dataclass

import numpy as np
from affine import Affine

from rectify.errors import SettingsError

#: Largest output (pixels) accepted without ``force``. 400 MP at 3 bytes is 1.2 GB of
#: pixels: bigger is almost always a GSD typed in the wrong unit (mm for m).
DEFAULT_MAX_PIXELS = 400e6
DEFAULT_MAX = DEFAULT_MAX_PIXELS

# An extent whose size is a whole number of pixels up to this (relative to one pixel)
# is taken as exact; anything else is enlarged to the next whole pixel.
_WHOLE_PIXEL_TOL = 1e-6


@dataclass(frozen=True)
class OutputGrid:
    """A north-up raster grid on the facade plane.

    transform : Affine — (col, row) of pixel corners -> facade (X, Y) metres.
    width, height : int — pixels.
    """

    transform: Affine
    width: int
    height: int

    def __post_init__(self):
        if not isinstance(self.transform, Affine):
            raise SettingsError(f"OutputGrid.transform must be an affine.Affine, got {type(self.transform).__name__}")
        if int(self.width) != self.width or int(self.height) != self.height or self.width < 1 or self.height < 1:
            raise SettingsError(
                f"output grid size {self.width}x{self.height}: width and height must be positive integers"
            )
        t = self.transform
        if not (t.b == 0 and t.d == 0 and t.a > 0 and t.e < 0 and abs(t.a + t.e) <= 1e-12 * t.a):
            raise SettingsError(f"output grid transform {tuple(self.transform)[:6]} is not north-up with square pixels")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    # ---- constructors ---------------------------------------------------------------
    @classmethod
    def from_extent(
        cls,
        x0: float,
        y0: float,
        x1: float,
        y1: float,
        gsd: float,
        max_pixels: float = DEFAULT_MAX_PIXELS,
        force: bool = False,
    ) -> OutputGrid:
        """Grid whose outer pixel edges lie on the bounds (X0 left edge, Y1 top edge).

        width = (x1 - x0) / gsd and height = (y1 - y0) / gsd pixels. When that is not a
        whole number (within 1e-6 of a pixel), the grid is enlarged to the next whole
        pixel by moving x1 to the right and y0 down, so X0 and Y1 stay exactly where
        they were given; :attr:`extent` reports the enlarged bounds.

        Raises SettingsError for a non-positive or non-finite GSD, an extent of zero or
        negative area, or more than ``max_pixels`` pixels unless ``force``.
        """
        values = (x0, y0, x1, y1, gsd)
        if not all(isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) for v in values):
            raise SettingsError(f"extent {x0},{y0},{x1},{y1} and GSD {gsd}: all must be finite numbers (metres)")
        if gsd <= 0:
            raise SettingsError(f"GSD {gsd} m: must be positive")
        if x1 <= x0 or y1 <= y0:
            raise SettingsError(
                f"extent X0,Y0,X1,Y1 = {x0:g},{y0:g},{x1:g},{y1:g}: has zero or negative area; "
                "give X0 < X1 and Y0 < Y1 in facade metres (Y up)"
            )
        wf, hf = (x1 - x0) / gsd, (y1 - y0) / gsd
        if not (math.isfinite(wf) and math.isfinite(hf)):  # no grid can have that many pixels, forced or not
            raise SettingsError(
                f"output of {pixel_count_text(wf)} x {pixel_count_text(hf)} px at GSD {gsd:g} m: too large for any "
                "raster; give a smaller extent or a larger GSD"
            )
        width = _whole_pixels(wf)
        height = _whole_pixels(hf)
        n = float(width) * float(height)
        if n > max_pixels and not force:
            raise SettingsError(
                f"output of {pixel_count_text(width)}x{pixel_count_text(height)} = {_megapixels(n)} at GSD {gsd:g} m "
                f"exceeds the limit of {max_pixels / 1e6:.0f} megapixels; pass --force or a larger GSD"
            )
        transform = Affine.translation(float(x0), float(y1)) @ Affine.scale(float(gsd), -float(gsd))
        return cls(transform, width, height)

    # ---- properties -------------------------------------------------------------------
    @property
    def gsd(self) -> float:
        """Ground sampling distance, metres per pixel."""
        return float(self.transform.a)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1): the outer pixel edges in facade metres."""
        t = self.transform
        x0, y1 = t.c, t.f
        x1 = t.c + t.a * self.width
        y0 = t.f + t.e * self.height
        return (float(x0), float(y0), float(x1), float(y1))

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), the numpy shape of one band."""
        return (self.height, self.width)

    @property
    def world_file_transform(self) -> Affine:
        """Affine of pixel *centres*: what a world file (.pgw/.jgw/.tfw) holds."""
        return self.transform @ Affine.translation(0.5, 0.5)

    def pixel_centres(self, rows: slice = slice(None), cols: slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """Facade coordinates of pixel centres.

        rows, cols : slices of the grid (step 1 or more).
        Returns (X, Y), each (nrows, ncols) float64 metres.
        """
        r = np.arange(self.height, dtype=np.float64)[rows]
        c = np.arange(self.width, dtype=np.float64)[cols]
        t = self.transform
        X = t.c + t.a * (c + 0.5)
        Y = t.f + t.e * (r + 0.5)
        return np.broadcast_to(X[None, :], (r.size, c.size)).copy(), np.broadcast_to(
            Y[:, None], (r.size, c.size)
        ).copy()

    def xy_to_colrow(self, XY: np.ndarray) -> np.ndarray:
        """Facade metres (N, 2) -> fractional (col, row) in the pixel-centre convention.

        The centre of the top-left pixel is (0, 0), as for photo pixels.
        """
        XY = np.asarray(XY, dtype=np.float64).reshape(-1, 2)
        t = self.transform
        return np.column_stack([(XY[:, 0] - t.c) / t.a - 0.5, (XY[:, 1] - t.f) / t.e - 0.5])

    def coarsened(self, factor: int) -> OutputGrid:
        """The grid at ``factor`` x the GSD over the same top-left corner, enlarged to whole
        pixels (its extent covers this one's; each coarse pixel holds factor^2 of these)."""
        if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
            raise SettingsError(f"grid coarsening factor {factor!r}: must be a whole number >= 1")
        k = int(factor)
        return OutputGrid(self.transform @ Affine.scale(k, k), -(-self.width // k), -(-self.height // k))

    def window(self, row0: int, col0: int, height: int, width: int) -> OutputGrid:
        """The sub-grid of a tile (same GSD), e.g. for writing or testing one tile."""
        return OutputGrid(self.transform @ Affine.translation(col0, row0), width, height)


def pixel_count_text(n: float) -> str:
    """A pixel count for messages: the whole number up to 1e9, else three digits ("5e+301")."""
    return f"{int(n)}" if math.isfinite(n) and abs(n) < 1e9 else f"{float(n):.3g}"


def _megapixels(n: float) -> str:
    """'400.0 megapixels', or '2.5e+15 px' for a count no megapixel figure makes readable."""
    return f"{n / 1e6:.1f} megapixels" if n < 1e12 else f"{n:.2g} px"


def _whole_pixels(n: float) -> int:
    rounded = round(n)
    if abs(n - rounded) <= _WHOLE_PIXEL_TOL and rounded >= 1:
        return int(rounded)
    return max(1, int(math.ceil(n)))


# ---- automatic extent -------------------------------------------------------------------


def _border_pixels(width: int, height: int, n_per_side: int) -> np.ndarray:
    """Points along the outer edge of the photo ([-0.5, w-0.5] x [-0.5, h-0.5]), in order."""
    t = np.linspace(0.0, 1.0, n_per_side, endpoint=False)
    left, top, right, bottom = -0.5, -0.5, width - 0.5, height - 0.5
    sides = [
        np.column_stack([left + t * (right - left), np.full_like(t, top)]),
        np.column_stack([np.full_like(t, right), top + t * (bottom - top)]),
        np.column_stack([right - t * (right - left), np.full_like(t, bottom)]),
        np.column_stack([np.full_like(t, left), bottom - t * (bottom - top)]),
    ]
    return np.vstack(sides)


def auto_extent(
    surface,
    camera,
    control_XY,
    margin: float = 0.05,
    *,
    margin_m: float | None = None,
    photo_size: tuple[int, int] | None = None,
    n_per_side: int = 256,
) -> tuple[float, float, float, float]:
    """The part of the facade the photo sees, clipped to the control points plus a margin.

    surface : Surface — facade metres <-> undistorted photo pixels (:mod:`rectify.surface`).
    camera : BrownCamera or None — None means undistorted pixels == photo pixels, and
        then ``photo_size`` (width, height) is required.
    control_XY : (N, 2) facade metres of the control points.
    margin : float — relative to the larger side of the control points' extent
        (0.05 = 5 %); ``margin_m`` (metres) overrides it when given.

    The photo border is sampled densely (``n_per_side`` per side), undistorted, mapped
    to the facade (``surface.footprint``). Border points behind the facade's horizon are
    dropped; where the border crosses the horizon the seen region is unbounded, and the
    far side of the box is the control extent plus the margin. Returns (x0, y0, x1, y1), metres.
    Raises SettingsError when the photo does not see the control area.
    """
    XY = np.asarray(control_XY, dtype=np.float64).reshape(-1, 2)
    if XY.shape[0] == 0 or not np.all(np.isfinite(XY)):
        raise SettingsError("automatic extent needs the control points' facade coordinates (finite X, Y)")
    cx0, cy0 = XY.min(axis=0)
    cx1, cy1 = XY.max(axis=0)
    span = max(cx1 - cx0, cy1 - cy0)
    pad = float(margin_m) if margin_m is not None else float(margin) * span
    if pad < 0:
        raise SettingsError(f"extent margin {pad:g} m: must not be negative")
    bx0, by0, bx1, by1 = cx0 - pad, cy0 - pad, cx1 + pad, cy1 + pad

    if camera is not None:
        width, height = camera.width, camera.height
    elif photo_size is not None:
        width, height = photo_size
    else:
        raise SettingsError("automatic extent without a camera needs the photo size")
    uv = _border_pixels(int(width), int(height), n_per_side)
    if camera is not None and getattr(camera, "has_distortion", False):
        ok = np.asarray(camera.valid_distorted(uv), dtype=bool)
        uv_u = np.full_like(uv, np.nan)
        if ok.any():
            uv_u[ok] = camera.undistort(uv[ok])
    else:
        uv_u = uv

    seen = surface.footprint(uv_u)
    if not len(seen):
        raise SettingsError("the photo border lies entirely behind the facade's horizon: give --extent X0,Y0,X1,Y1")
    sx0, sy0 = seen.min(axis=0)
    sx1, sy1 = seen.max(axis=0)
    x0, y0, x1, y1 = max(sx0, bx0), max(sy0, by0), min(sx1, bx1), min(sy1, by1)
    if not (x1 > x0 and y1 > y0):
        raise SettingsError(
            "the photo does not see the area of the control points (check the camera and the points): "
            "give --extent X0,Y0,X1,Y1"
        )
    return (float(x0), float(y0), float(x1), float(y1))


def _ascii_name(name: str) -> str:
    """A CRS name GeoTIFF can hold: ASCII, no quotes or brackets (they would break the WKT)."""
    s = unicodedata.normalize("NFKD", str(name)).encode("ascii", "ignore").decode("ascii")
    s = "".join(ch if ch.isprintable() and ch not in '"[]' else " " for ch in s).strip()
    return " ".join(s.split()) or "facade plane"


def local_crs_wkt(name: str) -> str:
    """WKT1 of the local engineering CRS of one facade (metres, X east = right, Y north = up)."""
    return (
        f'LOCAL_CS["{_ascii_name(name)}",LOCAL_DATUM["facade plane",0],UNIT["metre",1],AXIS["X",EAST],AXIS["Y",NORTH]]'
    )
