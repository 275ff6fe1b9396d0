"""The library action behind ``rectify targets``: read the inputs, measure, convert frames.

Seeds and the written points may be in the frame a viewer shows ("display", EXIF
orientation applied; the default everywhere in rectify, since that is what a person
marking points sees) or the stored pixel grid ("raw"). Measurement itself happens in the
raw frame, where the calibration is defined.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass

import numpy as np

from rectify.errors import SettingsError
from rectify.formats.camera_files import read_camera
from rectify.formats.photo import Photo, display_to_raw, raw_to_display, read_photo
from rectify.formats.target_coords import read_coordinates, read_seeds
from rectify.targets.coded import parse_targets_spec
from rectify.targets.measure import TargetResult, TargetSettings, measure_targets
from rectify.targets.records import TargetRecord

FRAMES = ("display", "raw")


def measure_photo(
    photo: str | os.PathLike | Photo,
    coords_path,
    *,
    camera=None,
    seed_path=None,
    settings: TargetSettings = TargetSettings(),
    frame: str = "display",
) -> tuple[Photo, TargetResult]:
    """Read the photo, coordinates, camera and seeds; measure the targets.

    camera : a calibration spec (file or ``preset:NAME``), a BrownCamera, or None
    frame : "display" or "raw", the frame of the seed pixels
    returns (photo, result) with the result in raw pixels (:func:`result_in_frame` converts).
    """
    if frame not in FRAMES:
        raise SettingsError(f"points frame {frame!r}: use one of {', '.join(FRAMES)}")
    coords = read_coordinates(coords_path)
    seeds = read_seeds(seed_path, listed_in=(os.fspath(coords_path), {c.id for c in coords})) if seed_path else []
    ph = photo if isinstance(photo, Photo) else read_photo(photo)
    if seeds and frame == "display" and ph.exif_orientation != 1:
        raw = display_to_raw(np.array([[u, v] for _, u, v, _ in seeds]), ph.exif_orientation, ph.width, ph.height)
        seeds = [(pid, float(a), float(b), s) for (pid, _, _, s), (a, b) in zip(seeds, raw)]
    cam = camera
    if isinstance(camera, (str, os.PathLike)):
        cam = read_camera(camera, image_size=(ph.width, ph.height))
    result = measure_targets(ph.image, coords, cam, seeds=seeds, settings=settings, source=ph.path)
    return ph, result


def result_in_frame(result: TargetResult, photo: Photo, frame: str) -> TargetResult:
    """The result with every pixel (found, predicted) in ``frame`` ("display" or "raw")."""
    if frame == "raw" or photo.exif_orientation == 1:
        return result
    o, w, h = photo.exif_orientation, photo.width, photo.height

    def conv(r: TargetRecord) -> TargetRecord:
        u, v, predicted = r.u, r.v, r.predicted
        if r.u is not None:
            ((du, dv),) = raw_to_display(np.array([[r.u, r.v]]), o, w, h)
            u, v = float(du), float(dv)
        if r.predicted is not None:
            ((a, b),) = raw_to_display(np.array([r.predicted]), o, w, h)
            predicted = (float(a), float(b))
        return dataclasses.replace(r, u=u, v=v, predicted=predicted)

    return dataclasses.replace(result, records=tuple(conv(r) for r in result.records))


@dataclass(frozen=True)
class AutoTargets:
    """Where a photo's control points come from when they are measured automatically.

    coords : the coordinates file (id, X, Y[, role][, marker])
    targets : coded markers, ``"aruco:DICT_4X4_50"`` (or a bare dictionary name), or None
    seed : a seed file (id, x_px, y_px) for uncoded targets, or None
    kind : "auto", "quadrant" or "circle"; marker_rule : e.g. "T{id:02d}"
    target_size_m : the uncoded targets' disc radius, metres (None: measured at the seeds)
    """

    coords: str
    targets: str | None = None
    seed: str | None = None
    kind: str = "auto"
    marker_rule: str | None = None
    target_size_m: float | None = None

    def __post_init__(self):
        if self.target_size_m is not None and not (self.target_size_m > 0 and math.isfinite(self.target_size_m)):
            raise SettingsError(
                f"target size {self.target_size_m:g}: give the targets' disc radius as a positive length in metres"
            )
        if not self.targets and not self.seed:
            raise SettingsError(
                f"coordinates {self.coords}: say how to find the targets: coded markers "
                '(--auto-targets DICT / targets = "aruco:DICT") or at least four seeds (--seed)'
            )

    def settings(self) -> TargetSettings:
        return TargetSettings(
            kind=self.kind,
            dictionary=parse_targets_spec(self.targets) if self.targets else None,
            marker_rule=self.marker_rule,
            target_radius_m=self.target_size_m,
        )


def points_from_targets(photo: Photo, auto: AutoTargets, camera=None, frame: str = "display") -> tuple:
    """(PointSet in raw pixels, summary dict for the report) of the targets measured on ``photo``.

    The summary: counts (found, automatic, suspect, rejected), the ids not used with their
    reasons, ``records``: one row per target (id, status, kind, sigma_px, reason), the notes. Raises what :func:`measure_photo` raises.
    """
    _, result = measure_photo(
        photo, auto.coords, camera=camera, seed_path=auto.seed, settings=auto.settings(), frame=frame
    )
    summary = {
        "coords": str(auto.coords),
        "targets": auto.targets,
        "seed": auto.seed,
        **result.counts,
        "not_used": [{"id": r.id, "status": r.status, "reason": r.reason} for r in result.missing()],
        "records": [
            {"id": r.id, "status": r.status, "kind": r.kind, "sigma_px": r.sigma_px, "reason": r.reason}
            for r in result.records
        ],
        "notes": list(result.notes),
    }
    return result.pointset(source=str(auto.coords)), summary
