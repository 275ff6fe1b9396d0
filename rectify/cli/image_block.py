"""``rectify image P1 P2 ... --points P1.csv --points P2.csv ...``: several photos of one facade
adjusted as one block (:func:`rectify.actions.block.rectify_block`); the options of one photo
that a block does not take are refused by name."""

from __future__ import annotations

import os

import click

from rectify.actions.block import load_block_inputs, rectify_block
from rectify.cli.output import progress_bar
from rectify.errors import SettingsError
from rectify.writers import staging

#: Options of one photo a block does not take: (parameter, option as typed).
SINGLE_PHOTO_ONLY = (
    ("lines_path", "--lines"),
    ("distances_path", "--distances"),
    ("pixels_path", "--pixels"),
    ("distances", "--distance"),
    ("rectangle", "--rectangle"),
    ("check_path", "--check"),
    ("coords_path", "--coords"),
    ("auto_targets", "--auto-targets"),
    ("seed_path", "--seed"),
    ("plane_text", "--plane"),
    ("elements_path", "--elements"),
)


def block_stem(photos) -> str:
    """The output files' stem: the first photo's stem and ``_block``."""
    return os.path.splitext(os.path.basename(str(photos[0])))[0] + "_block"


def run_block(photos, out_dir: str, raster, settings, params: dict) -> dict:
    """Check the options, read the photos and points, adjust and write the block into
    ``out_dir`` (staged, installed as one set); return the report."""
    given = [opt for name, opt in SINGLE_PHOTO_ONLY if params.get(name)]
    if given:
        raise SettingsError(
            f"{', '.join(given)} applies to one photo; with several photos give --points for each photo "
            "(paired in order)"
        )
    if not params.get("points_path"):
        raise SettingsError("several photos: give --points for each photo, in the order of the photos")
    masks = block_masks(photos, params.get("mask_paths") or ())
    inputs = load_block_inputs(
        photos, params["points_path"], params.get("camera"), points_frame=params.get("points_frame") or "display"
    )
    stem = block_stem(photos)
    with progress_bar(total=None, unit="rows", desc="rectifying block", leave=False) as bar:

        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)

        with staging.staged_outputs(out_dir, stem) as stage:
            return rectify_block(inputs, stage, raster, settings, stem=stem, progress=progress, masks=masks)


def block_masks(photos, given) -> list[str | None] | None:
    """The tie-point masks paired with the photos in order ("-" for a photo without one); None
    when none are given. SettingsError when their count is not the photos'."""
    if not given:
        return None
    if len(given) != len(photos):
        raise SettingsError(
            f"{len(given)} --mask for {len(photos)} photos: give one --mask per photo, in the order of the "
            "photos (- for a photo without one)"
        )
    return [None if m == "-" else m for m in given]


def print_block(report: dict) -> None:
    """The block's adjustment and ties in a few lines."""
    b, t = report["block"], report["tie_points"]
    s0 = "-" if b["sigma0"] is None else f"{b['sigma0']:.2f}"
    click.echo(
        f"block   {b['n_photos']} photos, {t['count']} tie points ({t['observations']} observations), "
        f"sigma0 {s0}, redundancy {b['redundancy']}"
    )
    rms = "-" if t["rms_px"] is None else f"{t['rms_px']:.2f} px"
    click.echo(f"ties    RMS {rms} per coordinate; tie sigma {t['sigma_px']:.2f} px")
    for p in t["pairs"]:
        r = "-" if p["rms_px"] is None else f"{p['rms_px']:.2f} px"
        click.echo(f"        {p['photos'][0]} - {p['photos'][1]}: {p['ties']} ties, RMS {r}")
    for r in t["rejected_pairs"]:
        click.echo(f"        {r['photos'][0]} - {r['photos'][1]} rejected: {r['reason']}")
