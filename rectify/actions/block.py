"""``rectify image P1 P2 ... --points P1.csv --points P2.csv ...``: a block of overlapping photos
of one facade adjusted together (:mod:`rectify.block`), then one mosaic on the facade grid.

Each photo's surface is its adjusted transform (with its covariance from the block), so the
mosaic family's scores, seams, exposure compensation and blend (:func:`rectify.mosaic.compose.compose_parts`)
work on it unchanged and each photo is resampled once. The report is the single-photo report of
the lead photo (the largest share with a control point) with the block's points, statistics and
verdict (:func:`rectify.report.block_summary`), the ``block`` and ``tie_points`` sections
(:mod:`rectify.block.report`) and the ``mosaic`` section of the composition.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from rectify.actions.inputs import PhotoInputs, load_inputs
from rectify.actions.solve import raster_solve_settings
from rectify.atomic import write_bytes_atomic
from rectify.block.photos import BlockPhoto
from rectify.block.picture import block_png, block_section_html
from rectify.block.report import block_section, check_results, control_results, tie_points_section
from rectify.block.solve import BlockSolution, solve_block
from rectify.block.sources import PhotoSource
from rectify.camera import BrownCamera
from rectify.errors import PointsError, SettingsError
from rectify.formats import read_points
from rectify.formats.mask import read_mask
from rectify.formats.photo import points_to_raw
from rectify.formats.points_csv import points_from_table, read_points_table
from rectify.grid import OutputGrid, auto_extent
from rectify.mosaic.blending import SEAM_PX
from rectify.mosaic.compose import compose_parts
from rectify.mosaic.parts import MosaicPart, common_format, photo_names
from rectify.mosaic.pictures import PALETTE
from rectify.mosaic.reporting import add_precision
from rectify.points import PointSet
from rectify.quality import Adjustment
from rectify.report import block_summary, raster_report, with_products
from rectify.settings import Blend, RasterSettings, SolveSettings
from rectify.solution import Solution


def points_by_photo(path, photos) -> list[PointSet]:
    """The points of one CSV with a ``photo`` column, split by photo: one PointSet per photo of
    ``photos`` (paths; a row names its photo by file name or stem), empty for a photo without rows.
    PointsError naming the file and line of a row whose photo is not among them."""
    table = read_points_table(path)
    if "photo" not in table.columns:
        raise SettingsError(
            f"{path}: one points file for {len(photos)} photos needs a `photo` column naming each row's photo; "
            "or give one --points per photo, in order"
        )
    keys: dict[str, int] = {}
    for j, p in enumerate(photos):
        base = os.path.basename(str(p))
        keys.setdefault(base, j)
        keys.setdefault(os.path.splitext(base)[0], j)
    rows: list[list] = [[] for _ in photos]
    for row in table.rows:
        name = row[1]["photo"].strip()
        if name not in keys:
            raise PointsError(
                f"{table.name}, line {row[0]}: photo {name!r} is not among the photos given "
                f"({', '.join(os.path.basename(str(p)) for p in photos)}); name one of them (file name or stem)"
            )
        rows[keys[name]].append(row)
    return [
        points_from_table(
            dataclasses.replace(table, rows=r, name=f"{table.name} (photo {os.path.basename(str(p))})"), min_control=0
        )
        if r
        else PointSet((), source=f"{table.name} (photo {os.path.basename(str(p))})")
        for p, r in zip(photos, rows)
    ]


def load_block_inputs(photos, points_paths, camera_spec=None, *, points_frame: str = "display") -> list[PhotoInputs]:
    """The photos' headers and their points (any number of control points each), raw frame; the
    photos are decoded when the block needs them (:func:`rectify_block`), one at a time.

    photos : paths, in order; points_paths : one points file per photo, paired in order, or
    one points file with a ``photo`` column (:func:`points_by_photo`).
    Raises SettingsError when the counts differ or a photo is given twice.
    """
    photos, points_paths = list(photos), list(points_paths)
    _check_distinct(photos)
    if len(points_paths) == 1 and len(photos) > 1:
        sets = points_by_photo(points_paths[0], photos)
        return [photo_inputs(photo, camera_spec, pts, points_frame) for photo, pts in zip(photos, sets)]
    if len(photos) != len(points_paths):
        raise SettingsError(
            f"{len(photos)} photos and {len(points_paths)} points files: give one --points per photo, "
            "in the order of the photos"
        )
    return [
        load_block_photo(pts, camera_spec, photo, points_frame=points_frame) for photo, pts in zip(photos, points_paths)
    ]


def _check_distinct(photos) -> None:
    seen: dict = {}
    for p in photos:
        key = os.path.realpath(str(p))
        if key in seen:
            raise SettingsError(f"photo {p} is given twice; give each photo of the block once")
        seen[key] = True


def load_block_photo(
    points_path, camera_spec, image_path, *, points_frame: str = "display", plane_ids=None
) -> PhotoInputs:
    """One photo of a block (its header: the block decodes it when a step needs it) with its
    points, which may hold any number of control points (:func:`rectify.actions.inputs.load_inputs`
    asks for 4), in the raw frame."""
    points = read_points(points_path, min_control=0, plane_ids=plane_ids)
    return photo_inputs(image_path, camera_spec, points, points_frame)


def photo_inputs(image_path, camera_spec, points: PointSet, points_frame: str = "display") -> PhotoInputs:
    """The photo's header with ``points`` (in ``points_frame``) turned into the raw frame."""
    inputs = load_inputs(None, camera_spec, image_path=image_path, points_frame=points_frame, decode_image=False)
    w, h = inputs.image_size
    orientation = inputs.image_info.get("exif_orientation", 1)
    if inputs.image_info.get("points_frame") == "display" and orientation != 1:
        points = points_to_raw(points, orientation, w, h)
    return dataclasses.replace(inputs, points=points)


def photo_source(inputs: PhotoInputs, mask, label: str) -> PhotoSource:
    """The :class:`PhotoSource` of one photo: its decoded image, or its file; ``mask`` the path of
    its tie mask (nonzero where tie points may be) or None, read when its features are."""
    if inputs.photo is not None:
        image = inputs.photo.image
        return PhotoSource.of(image, None if mask is None else read_mask(mask, inputs.image_size, label), label)
    return PhotoSource(inputs.image_size, path=inputs.image_info["path"], mask=mask, label=label)


def block_photo(inputs: PhotoInputs, name: str) -> BlockPhoto:
    """The :class:`BlockPhoto` of one loaded photo (its camera fitted to the photo's size)."""
    w, h = inputs.image_size
    path = str(inputs.image_info.get("path") or name)
    camera = BrownCamera.uncalibrated(w, h) if inputs.camera is None else inputs.camera.fit_to_image(w, h, photo=path)
    if inputs.points is None:
        raise SettingsError(f"photo {name}: a block photo needs its points file (--points)")
    inputs.points.check_inside(w, h)
    return BlockPhoto(name, camera, (w, h), inputs.points)


def photo_solution(sol: BlockSolution, j: int, inputs: PhotoInputs, settings: SolveSettings, tol) -> Solution:
    """Photo j as a :class:`~rectify.solution.Solution` of the spine: its adjusted transform (with
    its covariance from the block) as the photo-plane, its control observations' residuals."""
    p, fit = sol.photos[j], sol.fit
    t = fit.transforms[j]
    uu = p.control_uu
    XY = p.points.XY("control") if p.control else np.zeros((0, 2))
    v = t(uu) - XY if len(uu) else np.zeros((0, 2))
    rows = np.flatnonzero((fit.obs.photo == j) & (fit.obs.kind == "control"))
    rn = fit.redundancy_px[rows]
    adj = Adjustment(
        transform=t,
        ids=tuple(p.control_ids),
        src_px=uu,
        dst_m=XY,
        weights=np.ones((len(uu), 2)),
        residuals=v,
        residual_norm=np.hypot(v[:, 0], v[:, 1]),
        sigma0_m=None,
        redundancy=int(round(float(rn.sum()))),
        covariance=t.covariance,
        redundancy_numbers=rn,
        loo_residuals=None,
        snooping=None,
        notes=("adjusted in a block with the other photos: see the report's block section",),
    )
    k_uu = p.check_uu
    k_res = t(k_uu) - p.points.XY("check") if len(k_uu) else np.zeros((0, 2))
    return Solution(
        points=p.points,
        camera=p.camera,
        image_size=p.size,
        settings=settings,
        adjustment=adj,
        check_ids=tuple(c.id for c in p.check),
        check_residuals=k_res,
        tolerance_m=tol,
        image_info=dict(inputs.image_info),
    )


def block_grid(solutions: list[Solution], photos: list[BlockPhoto], raster: RasterSettings, gsd: float) -> OutputGrid:
    """``raster.extent``, or the union of what each photo sees clipped to all the block's control
    and check points plus the margin, widened to whole multiples of the GSD."""
    if raster.extent is not None:
        return OutputGrid.from_extent(*raster.extent, gsd=gsd, force=raster.force)
    measured = np.vstack([np.vstack([p.points.XY("control"), p.points.XY("check")]) for p in photos])
    ext = []
    for sol in solutions:
        try:
            ext.append(auto_extent(sol.surface, sol.camera, measured, margin=raster.margin))
        except SettingsError:
            continue  # a photo that sees none of the measured area adds nothing to the extent
    E = np.array(ext)
    lo = np.floor(E[:, :2].min(axis=0) / gsd + 1e-9) * gsd
    hi = np.ceil(E[:, 2:].max(axis=0) / gsd - 1e-9) * gsd
    return OutputGrid.from_extent(lo[0], lo[1], hi[0], hi[1], gsd=gsd, force=raster.force)


def _sigma0_m(sol: BlockSolution) -> float | None:
    """sigma0 in metres: the a-posteriori sigma of a control observation of average stated precision
    (sigma0 times the RMS of sqrt(sigma_m^2 + (local GSD x sigma_px)^2) over the control observations)."""
    fit = sol.fit
    if fit.sigma0 is None:
        return None
    s = []
    for j, p in enumerate(sol.photos):
        if not p.control:
            continue
        J = fit.transforms[j].jacobian_points(p.control_uu)
        g = np.sqrt(np.abs(np.linalg.det(J)))
        s_px, s_m = p.control_sigmas()
        s += list(s_m**2 + (g * s_px) ** 2)
    return float(fit.sigma0 * np.sqrt(np.mean(s))) if s else None


def _warnings(sol: BlockSolution, names) -> list[str]:
    fit = sol.fit
    out = [f"pair {r['photos'][0]}-{r['photos'][1]} rejected: {r['reason']}" for r in sol.rejected]
    flagged = fit.flagged_rows() & (fit.obs.kind == "control")
    if flagged.any():
        pts = sorted(
            {f"{fit.obs.point_ids[fit.obs.point[i]]} in {names[fit.obs.photo[i]]}" for i in np.flatnonzero(flagged)}
        )
        out.append(f"data snooping flags the control observations {', '.join(pts)} as probable blunders")
    n_tie = int(np.count_nonzero(fit.flagged_rows() & (fit.obs.kind == "tie")))
    if n_tie:
        out.append(
            f"data snooping flags {n_tie} tie observations (tie_points.flagged); the robust loss kept them from the block"
        )
    if not sol.checks:
        out.append(
            "no check points: accuracy figures come from the control points, which took part in the fit "
            "and look better than the truth"
        )
    return out


def _block_report(sol: BlockSolution, solutions, settings, tol, out_dir, shown: dict):
    """The ``build_report`` of :func:`rectify.mosaic.compose.compose_parts` for a block; it also
    writes ``<stem>.block.png`` into ``out_dir`` and leaves its HTML section in ``shown``."""

    def build(parts, shares, lead, grid, raster, stem, gmap, gsd, blend, png_name, label, overlaps) -> dict:
        with_control = [i for i in np.argsort(shares)[::-1] if sol.photos[i].control]
        lead_i = int(with_control[0])
        lead_part = parts[lead_i]
        base = raster_report(solutions[lead_i], grid, raster, stem, gmap, reduced_by=lead_part.data_info["reduced_by"])
        verdict = solutions[lead_i].point_verdict
        control = [r for j in range(len(parts)) for r in control_results(sol, j, verdict)]
        report = block_summary(
            base,
            control,
            check_results(sol, verdict),
            n_control=int(np.count_nonzero(sol.fit.obs.is_control)),
            redundancy=sol.fit.redundancy,
            sigma0_m=_sigma0_m(sol),
            tolerance_m=tol,
            warnings=_warnings(sol, [p.name for p in parts]),
            notes=[f"{p.name}: {n}" for p, s in zip(parts, solutions) for n in s.image_info.get("notes", ())],
        )
        report["homography_note"] += (
            f"; the adjusted transform of photo {lead_part.name} (each photo's is block.photos[i].homography)"
        )
        report["block"] = block_section(sol)
        for entry, s in zip(report["block"]["photos"], solutions):
            entry["homography"] = s.transform.as_list()
        report["tie_points"] = tie_points_section(sol)
        report["mosaic"] = _mosaic_section(parts, shares, control, report, lead_part.name, blend, png_name, tol)
        add_precision(report["mosaic"], parts, label, overlaps, lead_part.name)
        picture, summary = block_png(sol, parts, label, grid, tol)
        report["block"]["picture"] = dict(summary, file=f"{stem}.block.png")
        os.makedirs(out_dir, exist_ok=True)
        write_bytes_atomic(os.path.join(out_dir, f"{stem}.block.png"), picture)
        shown["html"] = block_section_html(report, picture)
        return with_products(report, [png_name, f"{stem}.block.png"])

    return build


def _mosaic_section(parts, shares, control, report, primary: str, blend, png_name: str, tol) -> dict:
    """The ``mosaic`` key of a block: per photo its share and points (no solve of its own)."""
    checks = {c["id"]: c for c in report["check"]}
    photos = []
    for part, share in zip(parts, shares):
        mine = [r for r in control if r.photo == part.name]
        k = [checks[c.id]["residual_m"] for c in part.solution.points.check if c.id in checks]
        photos.append(
            {
                "name": part.name,
                "image": part.inputs.image_info.get("path"),
                "points_file": part.solution.points.source,
                "colour": "#%02x%02x%02x" % part.colour,
                "share": share,
                "n_control": len(mine),
                "n_check": len(k),
                "rmse_control_m": float(np.sqrt(np.mean([r.residual_m**2 for r in mine]))) if mine else None,
                "rmse_check_m": float(np.sqrt(np.mean(np.square(k)))) if k else None,
                "verdict": report["verdict"],
                "reduced_by": part.data_info["reduced_by"],
            }
        )
    return {
        "photos": photos,
        "primary": primary,
        "blend": str(blend),
        "seam_px": SEAM_PX,
        "contribution_png": png_name,
        "shared_points": [],
        "shared_rms_m": None,
        "shared_tolerance_m": float(tol) if tol is not None else float(report["raster"]["gsd_m"]) * 2.5,
        "shared_tolerance_rule": "the block adjusts every photo together: shared points are one unknown",
        "adjusted_as_block": True,
    }


def rectify_block(
    photos: list[PhotoInputs],
    out_dir,
    raster: RasterSettings = RasterSettings(),
    solve_settings: SolveSettings = SolveSettings(),
    *,
    stem: str,
    elements=None,
    progress=None,
    blend: Blend | str = Blend.FEATHER,
    masks: list[str | None] | None = None,
    solved=None,
) -> dict:
    """Adjust the photos as one block, compose one mosaic of them and write its products;
    return the report (module docstring). photos : :class:`PhotoInputs` with their points, each
    holding its decoded photo or only its header and path (then decoded when a step needs it and
    dropped after: the features, the refinement of the ties, the exposure and the resampling
    each hold one photo at a time); masks : per photo, a mask image of its size (nonzero where
    tie points may be) or None;
    solved : None or a callable given the :class:`BlockSolution` once the block is adjusted
    (before the mosaic: the app draws each photo's ties from its tracks and residuals)."""
    if len(photos) < 2:
        raise SettingsError("a block needs at least two photos")
    names = photo_names(photos)
    for name, p in zip(names, photos):
        if p.photo is None and not p.image_info.get("path"):
            raise SettingsError(f"block photo {name}: needs the photo (load_inputs(..., image_path=...))")
    common_format(photos, names)
    settings, gsd = raster_solve_settings(raster, solve_settings)
    tol = settings.tolerance_m()
    bphotos = [block_photo(p, n) for p, n in zip(photos, names)]
    sources = [photo_source(p, m, f"photo {n}") for p, m, n in zip(photos, masks or [None] * len(photos), names)]
    sol = solve_block(bphotos, sources, alpha=settings.alpha)
    if solved is not None:
        solved(sol)
    solutions = [photo_solution(sol, j, p, settings, tol) for j, p in enumerate(photos)]
    parts = [
        MosaicPart(p, s, n, PALETTE[k % len(PALETTE)]) for k, (p, s, n) in enumerate(zip(photos, solutions, names))
    ]
    grid = block_grid(solutions, bphotos, raster, gsd)
    shown: dict = {}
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
        build_report=_block_report(sol, solutions, settings, tol, out_dir, shown),
        extra_sections=[lambda report, label, seen_by: ("block", "Block", shown["html"])],
    )
