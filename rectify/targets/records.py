"""Records of automatic target measurement: one per target, from refinement to the CSV.

Pixels (u, v): raw photo frame, u right, v down, centre of the top-left pixel = (0, 0).
Facade (X, Y): metres, X right as seen from outside, Y up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Why a target was not measured (the words the CLI table and the CSV comments use).
#: Evidence each needs: "out of frame", the predicted centre lies outside the photo;
#: "partly outside the photo", the target's reach does; "too small" / "too oblique", the
#: predicted ellipse is; "low contrast", the grey span where the target must be (its
#: footprint, or the whole search window) is under the refiners' minimum contrast;
#: "occluded or missing", the prediction is sure to within half the target's radius and its footprint
#: has contrast but shows no target of the expected size and shape; "not found", anything
#: else (a search that found no candidate); "ambiguous", two candidates in the gate.
NOT_FOUND = "not found"
AMBIGUOUS = "ambiguous"
TOO_SMALL = "too small"
TOO_OBLIQUE = "too oblique"
OUTSIDE = "partly outside the photo"
OUT_OF_FRAME = "out of frame"
FOLD = "beyond the lens fold"
LOW_CONTRAST = "low contrast"
OCCLUDED = "occluded or missing"
REASONS = (NOT_FOUND, AMBIGUOUS, TOO_SMALL, TOO_OBLIQUE, OUTSIDE, OUT_OF_FRAME, FOLD, LOW_CONTRAST, OCCLUDED)

FOUND, SUSPECT, REJECTED = "found", "suspect", "rejected"
#: chi-square(2) quantile equivalent to 3 sigma in one dimension (99.73 %): the gate of a
#: measurement about its prediction.
GATE_CHI2 = 11.83
KINDS = ("quadrant", "circle", "coded")


@dataclass(frozen=True)
class Refinement:
    """What a refiner returns for one target.

    uv : (2,) float photo pixels, or None when nothing was found
    cov : (2, 2) px^2 covariance of uv from the refinement's own residuals, or None
    quality : 0..1, how clean the target looked (contrast and fit)
    reason : one of :data:`REASONS` when uv is None; a note otherwise
    """

    uv: np.ndarray | None
    cov: np.ndarray | None = None
    quality: float = 0.0
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.uv is not None

    @property
    def sigma_px(self) -> float | None:
        """RMS precision per coordinate, sqrt(trace(cov) / 2), pixels."""
        if self.cov is None:
            return None
        return float(np.sqrt(max(np.trace(self.cov), 0.0) / 2.0))

    @classmethod
    def failed(cls, reason: str) -> Refinement:
        return cls(None, None, 0.0, reason)


def closest_in_gate(found: list[Refinement], gate) -> Refinement:
    """The candidate closest to the prediction (``gate``: uv -> squared Mahalanobis distance);
    "ambiguous" when a second one also lies within the 3-sigma gate, "not found" for none."""
    if not found:
        return Refinement.failed(NOT_FOUND)
    found = sorted(found, key=lambda r: gate(r.uv))
    if len(found) > 1 and gate(found[1].uv) < GATE_CHI2:
        return Refinement.failed(AMBIGUOUS)
    return found[0]


@dataclass(frozen=True)
class TargetCoord:
    """One line of a coordinates file: a target's id, facade position and role.

    marker : the coded marker's id, or None for an uncoded target (or when a rule names it)
    sigma_m : survey precision of X, Y, metres, or None
    """

    id: str
    X: float
    Y: float
    role: str = "control"
    marker: int | None = None
    sigma_m: float | None = None
    line: int | None = None


@dataclass(frozen=True)
class TargetRecord:
    """The outcome for one target of the coordinates file.

    status : "found" (used), "suspect" (found too far from its prediction; not used) or
        "rejected" (not measured; ``reason`` says why)
    kind : "quadrant", "circle" or "coded"; source : "marker", "seed" or "predicted"
    u, v, sigma_px, quality : the measurement (None when rejected)
    predicted : (u, v) where the fit expected it, predicted_sigma_px its 1-sigma (major axis)
    window_px : half-size of the search window used, pixels
    """

    coord: TargetCoord
    status: str
    kind: str | None = None
    source: str = "predicted"
    u: float | None = None
    v: float | None = None
    sigma_px: float | None = None
    quality: float | None = None
    reason: str = ""
    predicted: tuple[float, float] | None = None
    predicted_sigma_px: float | None = None
    window_px: float | None = None

    @property
    def id(self) -> str:
        return self.coord.id

    @property
    def used(self) -> bool:
        return self.status == FOUND

    def row(self) -> dict:
        """Plain data for the report and the printed table."""
        return {
            "id": self.id,
            "status": self.status,
            "kind": self.kind,
            "source": self.source,
            "x_px": self.u,
            "y_px": self.v,
            "sigma_px": self.sigma_px,
            "quality": self.quality,
            "reason": self.reason,
            "marker": self.coord.marker,
            "predicted": None if self.predicted is None else list(self.predicted),
            "predicted_sigma_px": self.predicted_sigma_px,
        }
