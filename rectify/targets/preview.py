"""The preview picture of an automatic target measurement.

Each target is drawn where it was looked for and where it was found: the search window
(grey square), the found centre (green cross: used; orange: suspect), a red X at the
prediction of a target not found, and its id. A large photo is shrunk to at most
:data:`MAX_SIDE` pixels on its long side first, so the picture stays quick to write.
"""

from __future__ import annotations

import cv2
import numpy as np

from rectify.atomic import write_bytes_atomic
from rectify.errors import OutputError
from rectify.targets.measure import TargetResult
from rectify.targets.records import FOUND, SUSPECT

MAX_SIDE = 2400
_COLOURS = {FOUND: (60, 200, 60), SUSPECT: (0, 150, 255), "rejected": (40, 40, 230)}


def draw_preview(image: np.ndarray, result: TargetResult) -> np.ndarray:
    """(h, w, 3) uint8 BGR picture of ``result`` over ``image`` (raw frame, any depth)."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0))
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    img = np.ascontiguousarray(img[:, :, :3])
    f = min(1.0, MAX_SIDE / max(img.shape[:2]))
    if f < 1.0:
        dsize = (int(round(img.shape[1] * f)), int(round(img.shape[0] * f)))
        img = cv2.resize(img, dsize, interpolation=cv2.INTER_AREA)
    size = max(6, int(round(max(img.shape[:2]) / 150)))
    thick = max(1, size // 6)

    def px(u, v):  # photo pixel -> preview pixel (centre convention kept)
        return int(round((u + 0.5) * f - 0.5)), int(round((v + 0.5) * f - 0.5))

    for r in result.records:
        colour = _COLOURS.get(r.status, _COLOURS["rejected"])
        if r.predicted is not None and r.window_px:
            a, b = px(r.predicted[0] - r.window_px, r.predicted[1] - r.window_px)
            c, d = px(r.predicted[0] + r.window_px, r.predicted[1] + r.window_px)
            cv2.rectangle(img, (a, b), (c, d), (170, 170, 170), thick)
        if r.u is not None:
            x, y = px(r.u, r.v)
            cv2.drawMarker(img, (x, y), colour, cv2.MARKER_CROSS, 2 * size, thick + 1)
        elif r.predicted is not None:
            x, y = px(*r.predicted)
            cv2.drawMarker(img, (x, y), colour, cv2.MARKER_TILTED_CROSS, 2 * size, thick + 1)
        else:
            continue
        cv2.putText(
            img, r.id, (x + size, y - size), cv2.FONT_HERSHEY_SIMPLEX, size / 14.0, colour, thick + 1, cv2.LINE_AA
        )
    return img


def write_preview(path, image: np.ndarray, result: TargetResult) -> str:
    """Write :func:`draw_preview` as PNG (or JPEG by the extension), atomically."""
    ext = str(path).lower().rsplit(".", 1)[-1]
    if ext not in ("png", "jpg", "jpeg"):
        raise OutputError(f"{path}: the preview is written as .png or .jpg; give one of those extensions")
    ok, buf = cv2.imencode("." + ext, draw_preview(image, result))
    if not ok:
        raise OutputError(f"{path}: OpenCV could not encode the preview")
    return write_bytes_atomic(path, buf.tobytes())
