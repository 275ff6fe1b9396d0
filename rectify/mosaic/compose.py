"""Multi-photo facade mosaics: several photos of one long facade in one photo-plane.

Each photo is solved on its own (its camera, its points) and resampled once onto one
common :class:`~rectify.grid.OutputGrid`: ``raster.extent`` when given, else the union of
each photo's automatic extent (:func:`rectify.actions.image.output_grid`: what it sees, clipped
to its control and check points plus the margin), widened outward to whole multiples of
the GSD so that rasters made at one GSD share pixel edges. Each output pixel scores

    score_i = cos(theta_i) / sigma_i * min(1, dist_i / FEATHER_PX)    per photo i that sees it

sigma_i : the predicted precision (metres) of a facade point located from photo i there:
    its fit's parameter covariance propagated to that point, plus one pixel's worth of its
    source GSD (worst direction, :mod:`rectify.gsd_map`) and the lens model's residual where
    known (:func:`rectify.mosaic.quality.precision_map`). A finer photo wins where both are
    solved alike; a poorly solved photo (few or noisy control points) loses its overlap.
theta_i : view ray against the facade normal, from H and K (:func:`view_cosine`): a
    milder preference for frontal views, as relief off the plane (reveals, cornices) is
    displaced by depth x tan(theta).
dist_i : output pixels to the edge of the photo's valid mask (cv2.distanceTransform), so
    seams keep clear of photo borders.

Before blending each photo is multiplied by its exposure gains (one per channel), fitted
on the overlaps in the facade frame with the largest-share photo as reference
(:func:`rectify.mosaic.quality.exposure_gains`), so a photo 1 EV darker than its
neighbour leaves no step. The report gives per photo its share, its sigma over the part
it gave (median and largest) and its gains.

Blend "feather" (default): winner-takes-all labels ``argmax score``, then per photo
``w_i = valid_i * ramp_i * (G * [label == i] + 1e-4)``, G a Gaussian of sigma SEAM_PX / 4
(the weights go 2 % -> 98 % over SEAM_PX = 32 output pixels), output = sum w_i data_i /
sum w_i. Beyond the seam band a pixel is its winning photo's own value, so it keeps that
photo's sharpness and geometry. Blend "multiband": Laplacian pyramids (5 bands) under the
hard label masks, each photo's nodata filled by push-pull first.

Measured on the scene of tests/test_mosaic.py (16 m x 6 m facade, two 900 x 600 photos,
mild and moderate distortion, 10 mm GSD) plus 13 targets placed on the seam; band =
+-16 px about the seam; gradient energy sum |grad|^2 relative to the true texture's:

    error (output px)   seam targets median/max   other targets median   band NCC   gradient
    feather             0.065 / 0.107             0.073                  0.9852     0.818
    multiband           0.089 / 0.246             0.073                  0.9845     0.820
    left photo alone    0.086 / 0.146             0.064                  0.9848     0.826
    right photo alone   0.100 / 0.134             0.078                  0.9838     0.810
    right photo 15 % darker with vignetting: feather 0.154 / 0.213, NCC 0.9686;
                                           multiband 0.247 / 0.379, NCC 0.9766

Away from seams both give the winning photo's targets; sharpness is alike (0.3 %). On the
seam, feathering averages two nearly equal images and locates targets better than either
photo alone, while multi-band cuts the fine bands through the target and splits its
saddle between two geometries (0.25 px, worse than either photo). Feathering is the
default because the product is metric; multi-band hides exposure differences better, for
pictures. Whole mosaic above: 0.32 s feather, 0.48 s multiband.

Memory, whatever the number of photos (besides the decoded photos the caller holds): the
label (int16) and photo count (uint8) of the grid; pass 1 adds the best score and one
photo's mask, distance and score (~17 bytes per output pixel); pass 2 the float32 sums
sum w_i data_i and sum w_i (4 C + 4 bytes) and one resampled photo with its weights
(C + 13 bytes). Peak about 5 C + 20 bytes per output pixel: 35 for RGB, 175 MB for a
5-megapixel mosaic. Multi-band keeps pyramids of the sums (4/3 of them).
"""

from __future__ import annotations

import dataclasses
import os
from typing import cast

import cv2
import numpy as np

from rectify.actions.image import TILE, output_grid, resample_photo
from rectify.actions.inputs import PhotoInputs
from rectify.actions.solve import raster_solve_settings
from rectify.atomic import write_bytes_atomic
from rectify.errors import ImageError, RectifyError, SettingsError
from rectify.formats.photo import Photo
from rectify.grid import OutputGrid
from rectify.gsd_map import GsdMap, gsd_map
from rectify.mosaic.pictures import PALETTE, contribution_png, contribution_section_html
from rectify.mosaic.quality import exposure_gains, precision_map
from rectify.nodata import fill_nan
from rectify.report import combined_report, mosaic_section, raster_report, with_products
from rectify.resample.resampler import Resampler
from rectify.settings import Blend, RasterSettings, SolveSettings, choice
from rectify.solution import solve
from rectify.writers.products import product_warnings, write_products

#: Width of the seam transition, output pixels (2 % -> 98 % of the weight).
SEAM_PX = 32
#: Distance from a photo's valid edge over which its weight ramps from 0 to 1, output pixels.
FEATHER_PX = 32
#: Bands of the multi-band blend: 2^5 = 32 px for the coarsest band, as the feather.
BANDS = 5
#: Coarse cell of the GSD / obliquity maps, output pixels (both are smooth).
SCORE_STEP = 16
#: A photo keeps this weight beyond its label region, so every valid pixel has a source.
_EPS = 1e-4
#: Rows per block for the running sums (bounds the temporaries).
_BLOCK = 1024
BLENDS = tuple(Blend)


# ---------------------------------------------------------------------------- geometry
def view_cosine(camera, surface, XY) -> np.ndarray:
    """(N,) cos of the angle between the view ray and the facade normal at XY (N, 2) metres
    (``surface.view_cosine`` with the camera matrix). Exact for a calibrated camera; with a
    nominal K (no camera given) an approximation, which is all a preference needs.
    """
    return surface.view_cosine(np.asarray(camera.K, dtype=np.float64), XY)


def mosaic_grid(solutions, raster: RasterSettings, gsd_m: float, names=None):
    """The common grid: ``raster.extent``, or the union of the photos' automatic extents
    widened to whole multiples of ``gsd_m`` (outer pixel edges, metres)."""
    if raster.extent is not None:
        return OutputGrid.from_extent(*raster.extent, gsd=gsd_m, force=raster.force)
    ext = []
    for k, sol in enumerate(solutions):
        try:
            ext.append(output_grid(sol, raster, gsd_m).extent)
        except SettingsError as exc:
            raise SettingsError(f"mosaic photo {names[k] if names else k + 1}: {exc}") from exc
    E = np.array(ext)
    lo = np.floor(E[:, :2].min(axis=0) / gsd_m + 1e-9) * gsd_m
    hi = np.ceil(E[:, 2:].max(axis=0) / gsd_m - 1e-9) * gsd_m
    return OutputGrid.from_extent(lo[0], lo[1], hi[0], hi[1], gsd=gsd_m, force=raster.force)


def _upsample(coarse: np.ndarray, step: int, shape) -> np.ndarray:
    """Bilinear (H, W) float32 from cell values sampled at the cell centres: cv2.resize maps
    output pixel x to cell coordinate (x + 0.5) / step - 0.5, which is that sampling."""
    nh, nw = coarse.shape
    up = cv2.resize(coarse, (nw * step, nh * step), interpolation=cv2.INTER_LINEAR)
    return np.ascontiguousarray(up[: shape[0], : shape[1]])


def _valid_mask(part, grid) -> np.ndarray:
    """(H, W) uint8 255 where the photo sees the output pixel, from the resampler's maps
    (no interpolation of pixels: the mask does not depend on the source level)."""
    sol = part.solution
    camera = sol.camera if sol.camera.calibrated else None
    rs = Resampler(part.image, camera, sol.surface, grid, "nearest", antialias="off")
    out = np.empty(grid.shape, np.uint8)
    for r0 in range(0, grid.height, TILE):
        for c0 in range(0, grid.width, TILE):
            th, tw = min(TILE, grid.height - r0), min(TILE, grid.width - c0)
            out[r0 : r0 + th, c0 : c0 + tw] = rs.maps(r0, c0, th, tw)[2]
    return out


def _ramp(valid8: np.ndarray) -> np.ndarray:
    """min(1, distance to the nearest invalid pixel / FEATHER_PX), float32; 0 outside.
    The grid edge is not a photo edge: distanceTransform measures to zero pixels only."""
    dist = cv2.distanceTransform(valid8, cv2.DIST_L2, 5)
    return np.minimum(dist * (1.0 / FEATHER_PX), 1.0, out=dist)


def score_map(quality: np.ndarray, valid8: np.ndarray) -> np.ndarray:
    """(H, W) float32 score of one photo: quality (H, W) (cos(theta) / gsd, per metre) times
    the border ramp; -1 where the photo does not see the pixel (valid8 (H, W) uint8 0/255).
    A photo twice as good as its neighbour thus hands over FEATHER_PX / 2 inside its border."""
    score = quality.astype(np.float32, copy=True)
    score *= _ramp(valid8)
    score[valid8 == 0] = -1.0
    return score


@dataclasses.dataclass
class _Part:
    """One photo of the mosaic while it is being made."""

    inputs: PhotoInputs
    solution: object
    name: str
    colour: tuple
    gmap: object = None
    quality: np.ndarray | None = None  # coarse cos(theta) / sigma, NaN where unseen
    sigma: np.ndarray | None = None  # coarse predicted sigma (metres), NaN where unseen
    gain: np.ndarray | None = None  # exposure gain per channel (the photo's order)
    data_info: dict = dataclasses.field(default_factory=dict)

    @property
    def image(self) -> np.ndarray:
        """The decoded photo; :func:`rectify_mosaic` refuses a photo without one (load_inputs reads a Photo)."""
        return cast(Photo, self.inputs.photo).image


def _labels(parts, grid) -> tuple[np.ndarray, np.ndarray]:
    """(label (H, W) int16: index of the best-scored photo, -1 where no photo sees the
    facade; seen_by (H, W) uint8: how many photos see each output pixel, saturating)."""
    best = np.full(grid.shape, -1.0, np.float32)
    label = np.full(grid.shape, -1, np.int16)
    seen_by = np.zeros(grid.shape, np.uint8)
    for i, part in enumerate(parts):
        valid8 = _valid_mask(part, grid)
        cv2.add(seen_by, valid8 // 255, dst=seen_by)
        score = score_map(_upsample(fill_nan(part.quality), part.gmap.step_px, grid.shape), valid8)
        better = score > best
        best[better] = score[better]
        label[better] = i
    return label, seen_by


# ---------------------------------------------------------------------------- blending
def _as_float(data: np.ndarray, channels: int) -> np.ndarray:
    f: np.ndarray = data.astype(np.float32)
    if f.ndim == 2 and channels == 3:
        f = cv2.cvtColor(f, cv2.COLOR_GRAY2BGR)
    return f.reshape(f.shape[:2] + (channels,))


def _gained(data: np.ndarray, channels: int, gain: np.ndarray) -> np.ndarray:
    """float32 (h, w, C) data times its per-channel exposure gain (C,) (a grey photo in a
    colour mosaic takes the gains' mean)."""
    f = _as_float(data, channels)
    if np.all(gain == 1.0):
        return f
    f *= gain if len(gain) == channels else np.float32(gain.mean())
    return f


def _push_pull(img: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """img (H, W, C) float32 with the pixels outside ``valid`` replaced by a smooth
    extrapolation of the valid ones (pull: mask-weighted pyramid; push: upsample into holes)."""
    m = valid.astype(np.float32)
    stack: list[tuple[np.ndarray, np.ndarray]] = [(img * m[..., None], m)]
    while min(stack[-1][1].shape) > 4:
        a, w = stack[-1]
        stack.append((_pyr(cv2.pyrDown, a), cv2.pyrDown(w)))
    a, w = stack[-1]
    fill = a / np.maximum(w, 1e-6)[..., None]
    for a, w in reversed(stack[:-1]):
        up = _pyr(cv2.pyrUp, fill, w.shape)
        # where the level is partly valid, its normalised mean; the coarser fill elsewhere
        wc = np.clip(w, 0, 1)[..., None]
        fill = a / np.maximum(w, 1e-6)[..., None] * wc + up * (1 - wc)
    return np.where(valid[..., None], img, fill).astype(np.float32)


def _pyr(fn, a: np.ndarray, size=None) -> np.ndarray:
    """cv2.pyrDown / pyrUp keeping a trailing channel axis of 1 (OpenCV drops it)."""
    kw = {} if size is None else {"dstsize": (size[1], size[0])}
    out = fn(a, **kw)
    return out.reshape(out.shape[:2] + a.shape[2:])


class _MultiBand:
    """Running Laplacian-pyramid sums: sum_i L_l(img_i) G_l(mask_i) and sum_i G_l(mask_i)."""

    def __init__(self, shape, channels: int, bands: int = BANDS):
        self.sizes = [shape]
        for _ in range(bands):
            h, w = self.sizes[-1]
            self.sizes.append(((h + 1) // 2, (w + 1) // 2))
        self.acc = [np.zeros(s + (channels,), np.float32) for s in self.sizes]
        self.wsum = [np.zeros(s, np.float32) for s in self.sizes]

    def add(self, img: np.ndarray, mask: np.ndarray) -> None:
        g, m = img, mask.astype(np.float32)
        last = len(self.sizes) - 1
        for lev in range(last):
            g_next = _pyr(cv2.pyrDown, g, self.sizes[lev + 1])
            lap = g - _pyr(cv2.pyrUp, g_next, self.sizes[lev])
            self.acc[lev] += lap * m[..., None]
            self.wsum[lev] += m
            g, m = g_next, _pyr(cv2.pyrDown, m, self.sizes[lev + 1])
        self.acc[last] += g * m[..., None]  # the coarsest level keeps the Gaussian itself
        self.wsum[last] += m

    def result(self) -> np.ndarray:
        def band(lev: int) -> np.ndarray:
            return self.acc[lev] / np.maximum(self.wsum[lev], 1e-12)[..., None]

        out = band(len(self.sizes) - 1)
        for lev in reversed(range(len(self.sizes) - 1)):
            out = _pyr(cv2.pyrUp, out, self.sizes[lev]) + band(lev)
        return out


def _blend(parts, grid, raster, label, channels, blend, progress):
    """Resample each photo once and blend; returns (sum (H, W, C) float32, valid (H, W))."""
    H = grid.height
    total = H * len(parts)
    union = np.zeros(grid.shape, bool)
    if blend == "multiband":
        mb = _MultiBand(grid.shape, channels)
    else:
        acc = np.zeros(grid.shape + (channels,), np.float32)
        wsum = np.zeros(grid.shape, np.float32)
    sigma = SEAM_PX / 4.0
    for i, part in enumerate(parts):
        prog = None if progress is None else (lambda done, _t, k=i: progress(k * H + done, total))
        data, valid, resampler = resample_photo(part.inputs, part.solution, grid, raster, prog)
        part.data_info = {"reduced_by": float(resampler.level_factor), "camera": resampler.camera}
        union |= valid
        mine = label == i
        gain = np.ones(channels, np.float32) if part.gain is None else part.gain.astype(np.float32)
        if blend == "multiband":
            mb.add(_push_pull(_gained(data, channels, gain), valid), mine)
            continue
        w = cv2.GaussianBlur(mine.astype(np.float32), (0, 0), sigma)
        w += _EPS
        w *= _ramp(valid.view(np.uint8) * np.uint8(255))
        for r0 in range(0, H, _BLOCK):
            r1 = min(H, r0 + _BLOCK)
            acc[r0:r1] += w[r0:r1, :, None] * _gained(data[r0:r1], channels, gain)
            wsum[r0:r1] += w[r0:r1]
        del data, valid, w
    if blend == "multiband":
        return mb.result(), union
    acc /= np.maximum(wsum, 1e-20)[..., None]
    return acc, union


def _to_dtype(blended: np.ndarray, valid: np.ndarray, dtype, channels: int) -> np.ndarray:
    if np.issubdtype(dtype, np.integer):
        hi = np.iinfo(dtype).max
        out = np.clip(np.rint(blended), 0, hi).astype(dtype)
    else:
        out = blended.astype(dtype)
    out[~valid] = 0
    return out[..., 0] if channels == 1 else out


# ---------------------------------------------------------------------------- shared points
def shared_points(parts, tolerance_m: float) -> tuple[list[dict], list[str]]:
    """Points with the same id (and the same X, Y) in two photos, each mapped through its
    own photo's solved transform: their facade positions should agree.

    Returns (entries, warnings). Entry: id, photos [a, b], X, Y (given), X_a, Y_a, X_b,
    Y_b (mapped), dX_m, dY_m, d_m = |(X_a, Y_a) - (X_b, Y_b)|, exceeds (d_m > tolerance_m).
    Points switched "off" are left out.
    """
    out, warn = [], []
    mapped = []
    for part in parts:
        pts = [p for p in part.solution.points if p.role != "off"]
        sol = part.solution
        uu = sol.camera.undistort(np.array([[p.u, p.v] for p in pts]).reshape(-1, 2), ids=[p.id for p in pts])
        XY = sol.transform(uu) if len(pts) else np.zeros((0, 2))
        mapped.append({p.id: (p, xy) for p, xy in zip(pts, XY)})
    for a in range(len(parts)):
        for b in range(a + 1, len(parts)):
            for pid in [k for k in mapped[a] if k in mapped[b]]:
                (pa, xa), (pb, xb) = mapped[a][pid], mapped[b][pid]
                if abs(pa.X - pb.X) > 1e-6 or abs(pa.Y - pb.Y) > 1e-6:
                    warn.append(
                        f"point {pid} has X, Y = {pa.X:.4f}, {pa.Y:.4f} in {parts[a].name} and "
                        f"{pb.X:.4f}, {pb.Y:.4f} in {parts[b].name}: not compared as a shared point; "
                        "rename one if they are different points, else correct the coordinates"
                    )
                    continue
                d = xa - xb
                out.append(
                    {
                        "id": pid,
                        "photos": [parts[a].name, parts[b].name],
                        "X": pa.X,
                        "Y": pa.Y,
                        "X_a": float(xa[0]),
                        "Y_a": float(xa[1]),
                        "X_b": float(xb[0]),
                        "Y_b": float(xb[1]),
                        "dX_m": float(d[0]),
                        "dY_m": float(d[1]),
                        "d_m": float(np.hypot(*d)),
                        "exceeds": bool(np.hypot(*d) > tolerance_m),
                    }
                )
    bad = [e for e in out if e["exceeds"]]
    if bad:
        warn.append(
            f"shared points disagree between photos by more than {tolerance_m * 1e3:.1f} mm: "
            + ", ".join(f"{e['id']} ({' / '.join(e['photos'])}: {e['d_m'] * 1e3:.1f} mm)" for e in bad)
            + "; check their marking in both photos"
        )
    return out, warn


def _names(photos) -> list[str]:
    names = []
    for k, p in enumerate(photos):
        path = p.image_info.get("path") or getattr(p.photo, "path", None) or f"photo{k + 1}"
        name = os.path.splitext(os.path.basename(str(path)))[0] or f"photo{k + 1}"
        names.append(name if name not in names else f"{name}#{k + 1}")
    return names


def _solve_one(inputs: PhotoInputs, settings, name: str):
    if inputs.points is None:
        raise SettingsError(f"mosaic photo {name}: needs control points (a points file)")
    try:
        return solve(
            inputs.points,
            inputs.camera,
            inputs.image_size,
            settings,
            image_info=inputs.image_info,
            locate=inputs.locate,
        )
    except RectifyError as exc:
        raise type(exc)(f"mosaic photo {name}: {exc}") from exc


def _common_format(photos, names) -> tuple[np.dtype, int]:
    dtypes = {np.dtype(p.photo.image.dtype) for p in photos}
    if len(dtypes) > 1:
        raise ImageError(
            "the photos of a mosaic must have the same bit depth: "
            + ", ".join(f"{n} is {p.photo.image.dtype}" for n, p in zip(names, photos))
            + "; convert them to one depth first"
        )
    channels = 3 if any(p.photo.image.ndim == 3 for p in photos) else 1
    return dtypes.pop(), channels


def rectify_mosaic(
    photos: list[PhotoInputs],
    out_dir,
    raster: RasterSettings = RasterSettings(),
    solve_settings: SolveSettings = SolveSettings(),
    *,
    stem: str,
    elements=None,
    progress=None,
    blend: Blend | str = Blend.FEATHER,
    lens_rms_px=None,
) -> dict:
    """Rectify several photos of one facade into one photo-plane; return the report.

    photos : decoded :class:`PhotoInputs` of the facade (their points share the facade's
        X, Y system; each photo has its own camera and points).
    out_dir, stem : the products of :func:`rectify.actions.image.rectify_photo` named ``stem``
        (``<stem>.tif``, ``.png``/``.jpg`` + world file, ``.report.json``, ``.report.html``)
        plus ``<stem>.mosaic.png``, the contribution map.
    raster : grid and format settings; without an extent the grid is the union of the
        photos' automatic extents (see the module docstring).
    progress : optional callable(done_rows, total_rows) over all photos' resampling.
    blend : :class:`~rectify.settings.Blend`, "feather" (default) or "multiband".
    solve_settings : the same for all photos; elements : drawn into the DXF (as
        :func:`rectify.actions.image.rectify_photo`).
    lens_rms_px : optional, per photo, the lens model's residual (a calibration's
        reprojection RMS, pixels; None where unknown), added to each photo's precision.

    Report: the keys of the single-photo report, over all photos: ``control``, ``check``,
    ``dropped``, ``located`` combine every photo's entries, each with ``photo`` (the
    photo's stem; ids are kept as given, so a shared point appears once per photo);
    statistics, RMSE, CE90, NSSDA over the combined residuals; ``n_*`` and ``redundancy``
    summed; ``sigma0_m`` pooled; ``verdict`` "fail" if any photo fails; ``warnings``
    prefixed by the photo. ``homography``, ``camera``, ``image``, ``points_file`` and
    ``plane`` are those of the photo with the largest share (``mosaic.primary``).
    ``gsd_map`` summarises the source GSD of the contributing photo. ``mosaic`` holds:
    photos [{name, image, points_file, colour, share, n_control, n_check, rmse_control_m,
    rmse_check_m, verdict, reduced_by, sigma_m, sigma_max_m (predicted radial sigma of a
    located point, median and largest over the part the photo gave; None where it has no
    redundancy), gain (exposure gain per channel, RGB), report (its own solve report)}],
    exposure {reference, overlaps [{photos, pixels, ratio}]}, primary,
    blend, seam_px, contribution_png (file name), shared_points (see
    :func:`shared_points`), shared_rms_m, shared_tolerance_m.
    """
    if not photos:
        raise SettingsError("a mosaic needs at least one photo")
    blend = choice(Blend, blend, "blend")
    names = _names(photos)
    for name, p in zip(names, photos):
        if p.photo is None:
            raise SettingsError(f"mosaic photo {name}: needs the decoded photo (load_inputs(..., decode_image=True))")
    dtype, channels = _common_format(photos, names)
    settings, gsd = raster_solve_settings(raster, solve_settings)
    parts = [
        _Part(p, _solve_one(p, settings, n), n, PALETTE[k % len(PALETTE)])
        for k, (p, n) in enumerate(zip(photos, names))
    ]
    grid = mosaic_grid([p.solution for p in parts], raster, gsd, names)

    lens = list(lens_rms_px) if lens_rms_px is not None else [None] * len(parts)
    if len(lens) != len(parts):
        raise SettingsError(f"lens_rms_px has {len(lens)} values for {len(parts)} photos: give one per photo")
    for part, lens_px in zip(parts, lens):
        _score_inputs(part, grid, lens_px)
    label, seen_by = _labels(parts, grid)
    n_seen = max(int(np.count_nonzero(label >= 0)), 1)
    shares = [float(np.count_nonzero(label == i)) / n_seen for i in range(len(parts))]
    gains, overlaps = exposure_gains(
        [p.image for p in parts], [p.solution for p in parts], grid, reference=int(np.argmax(shares))
    )
    for part, g in zip(parts, gains):
        part.gain = g
    blended, valid = _blend(parts, grid, raster, label, channels, blend, progress)
    data = _to_dtype(blended, valid, dtype, channels)
    del blended

    lead = parts[int(np.argmax(shares))]
    gmap = _mosaic_gsd_map(parts, label, grid)
    png_name = f"{stem}.mosaic.png"
    report = _mosaic_report(parts, shares, lead, grid, raster, stem, gmap, gsd, blend, png_name)
    _precision_report(report["mosaic"], parts, label, overlaps, lead.name)
    picture = contribution_png(label, seen_by, [p.colour for p in parts])
    os.makedirs(out_dir, exist_ok=True)
    write_bytes_atomic(os.path.join(out_dir, png_name), picture)
    section = ("mosaic", "Mosaic", contribution_section_html(report, picture))
    files = write_products(
        out_dir,
        stem,
        data,
        valid,
        grid,
        report,
        raster,
        elements=elements,
        photo=lead.image,
        camera=lead.data_info["camera"],
        gsd=gmap,
        extra_sections=[section],
    )
    return with_products(report, files[len(report["raster"]["files"]) :], product_warnings(valid, raster))


def _score_inputs(part, grid, lens_px) -> None:
    """The photo's coarse GSD map, predicted sigma and score quality cos(theta) / sigma."""
    sol = part.solution
    part.gmap = gsd_map(sol.camera, sol.surface, grid, SCORE_STEP)
    nh, nw = part.gmap.shape
    t = part.gmap.transform
    X, Y = np.meshgrid(t.c + t.a * (np.arange(nw) + 0.5), t.f + t.e * (np.arange(nh) + 0.5))
    XY = np.column_stack([X.ravel(), Y.ravel()])
    cos = view_cosine(sol.camera, sol.surface, XY)
    part.sigma = precision_map(sol, part.gmap.values, XY, lens_px).reshape(nh, nw)
    part.quality = cos.reshape(nh, nw) / part.sigma


def _precision_report(mos: dict, parts, label, overlaps, reference: str) -> None:
    """Per photo sigma over the part it gave and its gains; the overlaps the gains came from."""
    step = parts[0].gmap.step_px
    rows = np.minimum(((np.arange(parts[0].gmap.shape[0]) + 0.5) * step).astype(int), label.shape[0] - 1)
    cols = np.minimum(((np.arange(parts[0].gmap.shape[1]) + 0.5) * step).astype(int), label.shape[1] - 1)
    cell_label = label[np.ix_(rows, cols)]
    for i, (part, entry) in enumerate(zip(parts, mos["photos"])):
        s = part.sigma[(cell_label == i) & np.isfinite(part.sigma)]
        entry["sigma_m"] = float(np.median(s)) if s.size else None
        entry["sigma_max_m"] = float(s.max()) if s.size else None
        entry["gain"] = [float(g) for g in (part.gain[::-1] if len(part.gain) == 3 else part.gain)]
    mos["exposure"] = {
        "reference": reference,
        "method": "per-photo, per-channel gains on the overlaps' means",
        "overlaps": [
            {
                "photos": [parts[o["a"]].name, parts[o["b"]].name],
                "pixels": o["pixels"],
                "ratio": o["ratio"][::-1] if len(o["ratio"]) == 3 else o["ratio"],
            }
            for o in overlaps
        ],
    }


def _mosaic_report(parts, shares, lead, grid, raster, stem: str, gmap, gsd: float, blend, png_name: str) -> dict:
    """The mosaic's report before its products are written (files: the contribution map)."""
    base = raster_report(lead.solution, grid, raster, stem, gmap, reduced_by=lead.data_info["reduced_by"])
    report, reports = combined_report(base, [p.name for p in parts], [p.solution for p in parts])
    report["homography_note"] += (
        f"; the transform of photo {lead.name}, the one with the largest share of the "
        "mosaic (each photo's own is in mosaic.photos[i].report.homography)"
    )
    tol, tol_rule = lead.solution.tolerance_m, "the facade's tolerance"
    if tol is None:
        tol, tol_rule = 2.5 * gsd, "2.5 x the output GSD (no tolerance without a drawing scale)"
    shared, shared_warn = shared_points(parts, tol)
    report["warnings"] += shared_warn + [
        f"{p.name} contributes nothing to the mosaic: the other photos see its part of the facade better"
        for p, sh in zip(parts, shares)
        if sh == 0
    ]
    photos = [
        {
            "name": p.name,
            "image": p.inputs.image_info.get("path"),
            "colour": "#%02x%02x%02x" % p.colour,
            "share": sh,
            "reduced_by": p.data_info["reduced_by"],
        }
        for p, sh in zip(parts, shares)
    ]
    report["mosaic"] = mosaic_section(
        photos,
        reports,
        primary=lead.name,
        blend=blend,
        seam_px=SEAM_PX,
        contribution_png=png_name,
        shared=shared,
        tolerance_m=tol,
        tolerance_rule=tol_rule,
    )
    return with_products(report, [png_name])


def _mosaic_gsd_map(parts, label, grid):
    """GsdMap of the mosaic: per coarse cell, the GSD of the photo whose label holds its centre."""
    g0 = parts[0].gmap
    rows = np.minimum(((np.arange(g0.shape[0]) + 0.5) * g0.step_px).astype(int), grid.height - 1)
    cols = np.minimum(((np.arange(g0.shape[1]) + 0.5) * g0.step_px).astype(int), grid.width - 1)
    cell_label = label[np.ix_(rows, cols)]
    values = np.full(g0.shape, np.nan)
    for i, part in enumerate(parts):
        values[cell_label == i] = part.gmap.values[cell_label == i]
    return GsdMap(values=values, transform=g0.transform, step_px=g0.step_px, cell_fraction=g0.cell_fraction)
