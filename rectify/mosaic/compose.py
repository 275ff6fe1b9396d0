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
theta_i : view ray against the facade normal, from H and K (:func:`rectify.mosaic.scoring.view_cosine`): a
    milder preference for frontal views, as relief off the plane (reveals, cornices) is
    displaced by depth x tan(theta).
dist_i : output pixels to the edge of the photo's valid mask (cv2.distanceTransform), so
    seams keep clear of photo borders.

Before blending each photo is multiplied by its exposure gains (one per channel), fitted
on the overlaps in the facade frame with the largest-share photo as reference
(:func:`rectify.mosaic.quality.exposure_gains`), so a photo 1 EV darker than its
neighbour leaves no step. The report gives per photo its share, its sigma over the part
it gave (median and largest) and its gains.

The seams are feathered (default) or blended by bands: :mod:`rectify.mosaic.blending`, which
also compares the two on the scene of tests/test_mosaic.py.

Memory, whatever the number of photos (besides the decoded photos the caller holds; a part
whose inputs hold only the photo's header, a block's, is decoded when the exposure and the
resampling need it and dropped after, :meth:`rectify.mosaic.parts.MosaicPart.decoded`): the
label (int16) and photo count (uint8) of the grid; pass 1 adds the best score and one
photo's mask, distance and score (~17 bytes per output pixel); pass 2 the float32 sums
sum w_i data_i and sum w_i (4 C + 4 bytes) and one resampled photo with its weights
(C + 13 bytes). Peak about 5 C + 20 bytes per output pixel: 35 for RGB, 175 MB for a
5-megapixel mosaic. Multi-band keeps pyramids of the sums (4/3 of them).
"""

from __future__ import annotations

import os

import numpy as np

from rectify.actions.image import output_grid
from rectify.actions.inputs import PhotoInputs
from rectify.actions.solve import raster_solve_settings
from rectify.atomic import write_bytes_atomic
from rectify.errors import SettingsError
from rectify.grid import OutputGrid
from rectify.mosaic.blending import blend_parts, to_dtype
from rectify.mosaic.parts import MosaicPart, common_format, photo_names, solve_photo
from rectify.mosaic.pictures import PALETTE, contribution_png, contribution_section_html
from rectify.mosaic.quality import exposure_gains
from rectify.mosaic.reporting import add_precision, mosaic_gsd_map, mosaic_report
from rectify.mosaic.scoring import label_map, score_inputs
from rectify.report import with_products
from rectify.settings import Blend, RasterSettings, SolveSettings, choice
from rectify.writers.products import product_warnings, write_products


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
    :func:`rectify.mosaic.reporting.shared_points`), shared_rms_m, shared_tolerance_m.
    """
    if not photos:
        raise SettingsError("a mosaic needs at least one photo")
    blend = choice(Blend, blend, "blend")
    names = photo_names(photos)
    for name, p in zip(names, photos):
        if p.photo is None:
            raise SettingsError(f"mosaic photo {name}: needs the decoded photo (load_inputs(..., decode_image=True))")
    common_format(photos, names)  # one bit depth, before any solve
    settings, gsd = raster_solve_settings(raster, solve_settings)
    parts = [
        MosaicPart(p, solve_photo(p, settings, n), n, PALETTE[k % len(PALETTE)])
        for k, (p, n) in enumerate(zip(photos, names))
    ]
    grid = mosaic_grid([p.solution for p in parts], raster, gsd, names)

    return compose_parts(
        parts,
        grid,
        out_dir,
        raster,
        gsd,
        stem=stem,
        elements=elements,
        progress=progress,
        blend=blend,
        lens_rms_px=lens_rms_px,
    )


def _mosaic_report(parts, shares, lead, grid, raster, stem, gmap, gsd, blend, png_name, label, overlaps) -> dict:
    """The mosaic's report of photos solved one by one (:func:`rectify.mosaic.reporting.mosaic_report`)."""
    report = mosaic_report(parts, shares, lead, grid, raster, stem, gmap, gsd, blend, png_name)
    add_precision(report["mosaic"], parts, label, overlaps, lead.name)
    return report


def compose_parts(
    parts: list[MosaicPart],
    grid: OutputGrid,
    out_dir,
    raster: RasterSettings,
    gsd: float,
    *,
    stem: str,
    elements=None,
    progress=None,
    blend: Blend | str = Blend.FEATHER,
    lens_rms_px=None,
    build_report=_mosaic_report,
    extra_sections=(),
) -> dict:
    """Score, label, balance the exposure of, resample once each, blend and write the solved
    ``parts`` on ``grid`` (the module docstring); return the report.

    build_report(parts, shares, lead, grid, raster, stem, gmap, gsd, blend, png_name, label,
    overlaps) -> the report before its products (default: the mosaic's of photos solved
    alone; a block gives its own, :mod:`rectify.actions.block`); extra_sections : callables
    (report, label, seen_by) -> (id, title, html) of more HTML report sections.
    """
    blend = choice(Blend, blend, "blend")
    dtype, channels = common_format([p.inputs for p in parts], [p.name for p in parts])
    lens = list(lens_rms_px) if lens_rms_px is not None else [None] * len(parts)
    if len(lens) != len(parts):
        raise SettingsError(f"lens_rms_px has {len(lens)} values for {len(parts)} photos: give one per photo")
    for part, lens_px in zip(parts, lens):
        score_inputs(part, grid, lens_px)
    label, seen_by = label_map(parts, grid)
    n_seen = max(int(np.count_nonzero(label >= 0)), 1)
    shares = [float(np.count_nonzero(label == i)) / n_seen for i in range(len(parts))]
    gains, overlaps = exposure_gains(
        (p.decoded().image for p in parts), [p.solution for p in parts], grid, reference=int(np.argmax(shares))
    )
    for part, g in zip(parts, gains):
        part.gain = g
    blended, valid = blend_parts(parts, grid, raster, label, channels, blend, progress)
    data = to_dtype(blended, valid, dtype, channels)
    del blended

    lead = parts[int(np.argmax(shares))]
    gmap = mosaic_gsd_map(parts, label, grid)
    png_name = f"{stem}.mosaic.png"
    report = build_report(parts, shares, lead, grid, raster, stem, gmap, gsd, blend, png_name, label, overlaps)
    picture = contribution_png(label, seen_by, [p.colour for p in parts])
    os.makedirs(out_dir, exist_ok=True)
    write_bytes_atomic(os.path.join(out_dir, png_name), picture)
    sections = [("mosaic", "Mosaic", contribution_section_html(report, picture))]
    sections += [make(report, label, seen_by) for make in extra_sections]
    files = write_products(
        out_dir,
        stem,
        data,
        valid,
        grid,
        report,
        raster,
        elements=elements,
        photo=lead.preview(),
        camera=lead.data_info["camera"],
        gsd=gmap,
        extra_sections=sections,
    )
    return with_products(report, files[len(report["raster"]["files"]) :], product_warnings(valid, raster))
