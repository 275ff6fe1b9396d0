"""The order in which a batch runs its facades: longest first, by a cost read cheaply.

A batch on N workers ends when its last facade does. Taken in project order, a long
facade (a mosaic, a large output) that comes late runs alone at the end while the other
workers are idle; started first, it runs beside the short ones (the "longest processing
time first" rule). :func:`longest_first` sorts the tasks by :func:`facade_work`, an estimate
made without decoding anything: the photos' sizes from their headers, the output's size
from its extent and GSD (given, or the points' extent as the automatic extent is).

The weights are measured (``bench/bench_batch.py``, 20 MP photos, default outputs, one
process): a facade costs about 0.047 s per megapixel of photo (decode, fit, fixed work),
0.08 s per megapixel of output for each photo resampled onto it (maps, remap, writing the
products) and, for a mosaic, about 0.25 s more per megapixel of output (scores, seams,
exposure, blending). In units of a photo pixel: :data:`OUTPUT_WEIGHT` and
:data:`MOSAIC_WEIGHT`. Only the order matters, so the estimate needs to be right within a
factor, not exactly; a true orthophoto (``mesh``, ``cloud``) is not counted.
"""

from __future__ import annotations

import math

from rectify.errors import RectifyError
from rectify.formats import read_points
from rectify.formats.photo import read_header

#: Cost of one output pixel for each photo resampled onto it, in photo pixels (decoded).
OUTPUT_WEIGHT = 1.7
#: Extra cost of one output pixel of a mosaic (scores, seams, exposure, blend), in photo pixels.
MOSAIC_WEIGHT = 5.3


def photo_pixels(path: str) -> int:
    """Width x height from the photo's header (0 when it cannot be read: its worker says why)."""
    try:
        width, height, _ = read_header(path)
    except (RectifyError, OSError, ValueError):
        return 0
    return width * height


def _points_box(photos, margin: float):
    """(x0, y0, x1, y1) of the control and check points of all ``photos`` plus ``margin`` x
    the larger side, as the automatic extent at most is; None when a photo's points cannot
    be read here (auto targets, a bad file: the worker reads them and says why)."""
    xs, ys = [], []
    for p in photos:
        if not p.points:
            return None
        try:
            pts = read_points(p.points, min_control=0).points
        except (RectifyError, OSError, ValueError):
            return None
        xs += [q.X for q in pts if q.role != "off"]
        ys += [q.Y for q in pts if q.role != "off"]
    if len(xs) < 2:
        return None
    pad = margin * max(max(xs) - min(xs), max(ys) - min(ys))
    return min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad


def output_pixels(task, photo_px: list[int]) -> float:
    """The facade's output pixels: its extent (given, or from its points) over its GSD
    (given, or the design GSD of the scale); without either, about one photo's pixels."""
    gsd = task.raster.gsd_m if task.raster.gsd_m is not None else task.solve.design_gsd_m()
    box = task.raster.extent or _points_box(task.facade.photos, task.raster.margin)
    if gsd and box:
        area = (box[2] - box[0]) * (box[3] - box[1])
        if math.isfinite(area) and area > 0:
            return area / gsd**2
    return float(max(photo_px, default=0))


def facade_work(task) -> float:
    """Expected work of a facade task, in decoded photo pixels (see the module docstring)."""
    photo_px = [photo_pixels(p.image) for p in task.facade.photos]
    out = output_pixels(task, photo_px)
    n = len(photo_px)
    return sum(photo_px) + OUTPUT_WEIGHT * out * n + (MOSAIC_WEIGHT * out if n > 1 else 0.0)


def longest_first(tasks: list) -> list:
    """The tasks by decreasing :func:`facade_work`, ties in their given (project) order."""
    work = {id(t): facade_work(t) for t in tasks}
    return sorted(tasks, key=lambda t: work[id(t)], reverse=True)  # sorted is stable
