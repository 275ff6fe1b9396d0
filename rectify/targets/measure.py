"""Measure every target of a coordinate list on one photo, with no click or four.

The loop:

1. Coded markers (``dictionary``) are found and identified over the whole photo; seeds
   (hand-marked pixels) are refined onto the target under them. Together they must be at
   least four, and when more than four their fit must be sane (else the seeds do not
   belong to this photo).
2. The size of the uncoded targets (their disc radius in metres) is measured at the seeds
   unless given, and the kind (quadrant or circle) is told from the seeds' look.
3. Fit facade -> photo through everything found (:class:`~rectify.targets.predict.Predictor`),
   predict each remaining target and its sigma, and refine it: straight from the
   prediction when the prediction is good to a fraction of the target, else by a search in
   a window of 3 sigma + the target's size. Found targets join the fit; repeat until an
   iteration finds nothing new.
4. A target found more than ``gate`` sigma from its prediction is a suspect, not used;
   finally each used target is tested against the fit of all the others (leave one out),
   worst first, so a misidentified marker or a stray seed cannot hide.

Every target of the list ends as one :class:`~rectify.targets.records.TargetRecord`:
found (used), suspect, or rejected with a reason.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import CameraError, DegenerateError, ImageError, PointsError, SettingsError
from rectify.points import ControlPoint, PointSet
from rectify.targets import circle, quadrant
from rectify.targets.coded import detect_markers
from rectify.targets.coords import MarkerRule, marker_table
from rectify.targets.predict import Prediction, Predictor
from rectify.targets.records import (
    AMBIGUOUS,
    FOLD,
    FOUND,
    GATE_CHI2,
    LOW_CONTRAST,
    NOT_FOUND,
    OCCLUDED,
    OUT_OF_FRAME,
    OUTSIDE,
    REJECTED,
    SUSPECT,
    TOO_OBLIQUE,
    TOO_SMALL,
    Refinement,
    TargetCoord,
    TargetRecord,
)
from rectify.targets.sampling import footprint_span, to_gray


class TargetKind(enum.StrEnum):
    """Uncoded targets: "auto" (told apart per target), "quadrant" (checker) or "circle" (disc on a ring)."""

    AUTO = "auto"
    QUADRANT = "quadrant"
    CIRCLE = "circle"


#: Precision given to a seed that cannot be refined onto a target (a hand mark), pixels.
HAND_SIGMA_PX = 0.5


@dataclass(frozen=True)
class TargetSettings:
    """How targets are measured.

    kind : "auto" (told apart per target), "quadrant" or "circle" (uncoded targets)
    dictionary : coded marker dictionary name (e.g. "DICT_4X4_50"), or None for no markers
    marker_rule : marker id -> point id template, e.g. "T{id:02d}" (the ``marker`` column wins)
    target_radius_m : disc radius of the uncoded targets, metres; None: measured at the seeds
    min_radius_px : smallest target radius measured (pixels); min_axis_ratio : most oblique
        view accepted, as minor / major axis of the imaged disc
    max_window_px : largest search half-window, pixels
    """

    kind: str = "auto"
    dictionary: str | None = None
    marker_rule: str | None = None
    target_radius_m: float | None = None
    min_radius_px: float = 3.0
    min_axis_ratio: float = 0.3
    max_window_px: float = 150.0

    def __post_init__(self):
        if self.kind not in set(TargetKind):
            raise SettingsError(f"target kind {self.kind!r}: use one of {', '.join(TargetKind)}")
        if self.target_radius_m is not None and not (self.target_radius_m > 0 and math.isfinite(self.target_radius_m)):
            raise SettingsError(f"target size must be a positive length in metres, got {self.target_radius_m}")


@dataclass(frozen=True)
class TargetResult:
    """The outcome of :func:`measure_targets`.

    records : one per target of the coordinate list, in its order
    unmatched_markers : marker ids decoded on the photo that no point of the list names
    target_radius_m : the uncoded targets' radius used (None when only markers)
    rms_px : RMS residual of the final fit of the used targets, pixels
    """

    records: tuple[TargetRecord, ...]
    image_size: tuple[int, int]
    unmatched_markers: tuple[int, ...] = ()
    target_radius_m: float | None = None
    rms_px: float | None = None
    iterations: int = 0
    notes: tuple[str, ...] = ()

    def with_status(self, status: str) -> list[TargetRecord]:
        return [r for r in self.records if r.status == status]

    @property
    def counts(self) -> dict:
        c = {s: len(self.with_status(s)) for s in (FOUND, SUSPECT, REJECTED)}
        c["automatic"] = sum(r.status == FOUND and r.source != "seed" for r in self.records)
        return c

    def pointset(self, source: str = "") -> PointSet:
        """The used targets as control/check points (role from the coordinate list), with
        sigma_px from the refinement as their weight."""
        pts = [
            ControlPoint(
                r.id,
                cast(float, r.u),  # a found record holds its measurement (_Run.record sets u, v)
                cast(float, r.v),
                r.coord.X,
                r.coord.Y,
                role=r.coord.role,
                sigma_px=r.sigma_px,
                sigma_m=r.coord.sigma_m,
            )
            for r in self.records
            if r.status == FOUND
        ]
        return PointSet(tuple(pts), source=source)

    def missing(self) -> list[TargetRecord]:
        return [r for r in self.records if r.status != FOUND]


@dataclass
class _Found:
    uv: np.ndarray
    cov: np.ndarray
    quality: float | None
    kind: str
    source: str
    pred: Prediction | None = None
    window: float | None = None


def _found(
    ref: Refinement, kind: str | None, source: str, pred: Prediction | None = None, window: float | None = None
) -> _Found:
    """The _Found of a refinement that found its target (``ref.ok``): the refiners set cov
    whenever they set uv, and _refine_at / _search name the kind whenever uv is set."""
    return _Found(
        cast(np.ndarray, ref.uv), cast(np.ndarray, ref.cov), ref.quality, cast(str, kind), source, pred, window
    )


class _Run:
    """State of one measurement: the photo, the list, what is found and what failed."""

    def __init__(self, image, coords, camera, settings) -> None:
        self.gray = to_gray(image)
        h, w = self.gray.shape
        self.size = (w, h)
        self.camera = BrownCamera.uncalibrated(w, h) if camera is None else camera.fit_to_image(w, h)
        self.coords = list(coords)
        self.by_id = {c.id: c for c in self.coords}
        self.s = settings
        self.found: dict[str, _Found] = {}
        self.failed: dict[str, TargetRecord] = {}
        self.notes: list[str] = []
        self.radius_m = settings.target_radius_m
        self.kind = settings.kind
        self.unmatched: list[int] = []
        self.kind_hint: str | None = None
        self.refined_seeds = 0
        self.suspects: dict[str, tuple[_Found, str]] = {}

    def record(self, pid: str, status: str, f: _Found | None = None, **kw) -> TargetRecord:
        c = self.by_id[pid]
        if f is None:
            return TargetRecord(c, status, **kw)
        sig = float(np.sqrt(np.trace(f.cov) / 2.0))
        pred = None if f.pred is None else (float(f.pred.uv[0]), float(f.pred.uv[1]))
        return TargetRecord(
            c,
            status,
            f.kind,
            f.source,
            float(f.uv[0]),
            float(f.uv[1]),
            sig,
            None if f.quality is None else round(float(f.quality), 3),
            kw.get("reason", ""),
            pred,
            None if f.pred is None else f.pred.sigma_major,
            f.window,
        )

    def predictor(self, exclude: str | None = None) -> Predictor:
        ids = [k for k in self.found if k != exclude]
        XY = np.array([(self.by_id[k].X, self.by_id[k].Y) for k in ids])
        uv = np.array([self.found[k].uv for k in ids])
        sig = np.array([max(np.sqrt(np.trace(self.found[k].cov) / 2.0), 1e-3) for k in ids])
        return Predictor(XY, uv, sig, self.camera, ids=ids)


def measure_targets(
    image: np.ndarray,
    coords: list[TargetCoord],
    camera: BrownCamera | None = None,
    *,
    seeds=(),
    settings: TargetSettings = TargetSettings(),
    source: str = "photo",
) -> TargetResult:
    """Measure the targets of ``coords`` on ``image`` (raw frame, grey or BGR).

    seeds : [(id, u, v, sigma_px or None)] hand-marked raw pixels of some targets
    source : the photo's name, for messages
    Raises SettingsError (kind, dictionary, rule), PointsError (seeds not in the list, fewer
    than four seeds and markers, seeds that do not fit the photo), ImageError (no marker
    and no seed found any target).
    """
    if not coords:
        raise PointsError("the coordinates file lists no targets")
    run = _Run(image, coords, camera, settings)
    _markers(run, source)
    _seeds(run, list(seeds), source)
    if len(run.found) < 4:
        what = "markers of " + settings.dictionary if settings.dictionary else "seeds"
        raise PointsError(
            f"{source}: {len(run.found)} target(s) found from {what}; at least 4 are needed to "
            "predict the others: mark at least four targets by hand (--seed) or use coded markers"
        )
    _check_fit(run, source)
    if run.radius_m is None and any(c.id not in run.found for c in run.coords):
        run.notes.append(
            "the size of the uncoded targets is unknown (no seed on one of them to measure it "
            "at): they are not searched for; give seeds or their size (--target-size)"
        )
    iterations = _grow(run)
    _leave_one_out(run)
    result = _result(run, iterations)
    if not any(r.status != REJECTED and r.source != "seed" for r in result.records) and not run.refined_seeds:
        raise ImageError(
            f"{source}: no target was found on the photo (no seed lies on a target and none was "
            "found where the seeds predict them); check the photo, the seeds and --kind"
        )
    return result


def _markers(run: _Run, source: str) -> None:
    s = run.s
    if not s.dictionary:
        return
    rule = MarkerRule(s.marker_rule) if s.marker_rule else None
    table = marker_table(run.coords, rule)
    dets = detect_markers(run.gray, s.dictionary, run.camera, expected=set(table))
    if not dets and not table:
        return
    seen: dict[str, list] = {}
    for d in dets:
        pid = table.get(d.marker_id)
        if pid is None:
            run.unmatched.append(d.marker_id)
        else:
            seen.setdefault(pid, []).append(d)
    for pid, ds in seen.items():
        if len(ds) > 1:
            run.failed[pid] = run.record(pid, REJECTED, kind="coded", source="marker", reason=AMBIGUOUS)
        elif ds[0].centre is None:
            run.failed[pid] = run.record(
                pid, REJECTED, kind="coded", source="marker", reason=FOLD if "fold" in ds[0].reason else NOT_FOUND
            )
        else:
            d = ds[0]
            run.found[pid] = _Found(d.centre, d.cov, d.quality, "coded", "marker")
    if not dets:
        run.notes.append(f"no marker of {s.dictionary} was found on the photo")
    if run.unmatched:
        run.notes.append(
            f"marker(s) {', '.join(map(str, sorted(run.unmatched)))} are on the photo but no point "
            "of the coordinates names them (marker column or --marker-rule)"
        )


def _seeds(run: _Run, seeds: list, source: str) -> None:
    unknown = [s[0] for s in seeds if s[0] not in run.by_id]
    if unknown:
        raise PointsError(f"seed(s) {', '.join(unknown)} are not in the coordinates file; seeds name targets of it")
    pts = [(pid, np.array([u, v], float), (sig or HAND_SIGMA_PX)) for pid, u, v, sig in seeds if pid not in run.found]
    for pid, uv, _sig in pts:
        if not (-0.5 <= uv[0] <= run.size[0] - 0.5 and -0.5 <= uv[1] <= run.size[1] - 0.5):
            raise PointsError(
                f"{source}: seed {pid} at ({uv[0]:g}, {uv[1]:g}) lies outside the "
                f"{run.size[0]}x{run.size[1]} photo; the seeds do not belong to this photo"
            )
    if not pts or len(run.found) + len(pts) < 4:
        for pid, uv, sig in pts:
            run.found[pid] = _Found(uv, sig * sig * np.eye(2), None, "hand", "seed")
        return
    ids = [p for p, _, _ in pts] + list(run.found)
    try:
        fit = Predictor(
            np.array([(run.by_id[k].X, run.by_id[k].Y) for k in ids]),
            np.array([u for _, u, _ in pts] + [f.uv for f in run.found.values()]),
            np.array([s for _, _, s in pts] + [np.sqrt(np.trace(f.cov) / 2) for f in run.found.values()]),
            run.camera,
            ids=ids,
        )
    except (DegenerateError, CameraError) as err:
        raise PointsError(
            f"{source}: the seeds do not fit one facade plane on this photo ({err}); check that "
            "the seeds belong to this photo and name the right targets"
        ) from None
    preds = fit.predict(np.array([(run.by_id[p].X, run.by_id[p].Y) for p, _, _ in pts]))
    preds = [dataclasses.replace(p, uv=uv, cov=sig * sig * np.eye(2)) for p, (_, uv, sig) in zip(preds, pts)]
    if run.radius_m is None or run.kind == "auto":
        _size_and_kind(run, pts, preds)
    for (pid, uv, sig), pred in zip(pts, preds):
        ref, kind = Refinement.failed(NOT_FOUND), None
        if run.radius_m is not None:
            ref, kind = _refine_at(run, uv, pred, fit.horizon)
        if ref.ok and np.hypot(*(ref.uv - uv)) <= max(3.0 * sig, 2.0):
            run.found[pid] = _found(ref, kind, "seed")
            run.refined_seeds += 1
        else:
            run.found[pid] = _Found(uv, sig * sig * np.eye(2), None, "hand", "seed")
            run.notes.append(
                f"seed {pid} could not be refined onto a target; its hand position is used (sigma {sig:g} px)"
            )


def _size_and_kind(run: _Run, pts, preds: list[Prediction]) -> None:
    """Measure the targets' radius (metres) and kind at the seeds (median and majority)."""
    radii, kinds = [], []
    for (_pid, uv, _sig), pred in zip(pts, preds):
        scale = math.sqrt(abs(np.linalg.det(pred.affine)))  # px per metre
        if run.kind in ("auto", "quadrant"):
            ref = quadrant.refine_saddle(run.gray, uv, 6.0)
            r = quadrant.ring_radius(run.gray, ref.uv, 0.1 * max(run.size)) if ref.ok else None
            if r is not None:
                radii.append(r / scale)
                kinds.append("quadrant")
                continue
        if run.kind in ("auto", "circle"):
            r = circle.disc_radius(run.gray, uv, 0.1 * max(run.size))
            if r is not None:
                radii.append(r / scale)
                kinds.append("circle")
    if run.radius_m is None and radii:
        run.radius_m = float(np.median(radii))
    if run.kind == "auto" and kinds:
        run.kind_hint = max(set(kinds), key=kinds.count)


def _check_fit(run: _Run, source: str) -> None:
    try:
        fit = run.predictor()
    except (DegenerateError, CameraError) as err:
        raise PointsError(
            f"{source}: the seeds/markers do not fit one facade plane on this photo ({err}); check "
            "that the seeds belong to this photo and name the right targets"
        ) from None
    if fit.redundancy <= 0:
        return
    worst = int(np.argmax(fit.normalised_residuals()))
    limit = max(5.0, 10.0 * float(np.median(fit.sigma)))
    if fit.rms_px > limit:
        raise PointsError(
            f"{source}: the seeds/markers do not fit one facade plane on this photo (RMS "
            f"{fit.rms_px:.1f} px, worst {fit.ids[worst]} {np.hypot(*fit.residuals[worst]):.1f} px); "
            "check that the seeds belong to this photo and name the right targets"
        )


def _limits(run: _Run, pred: Prediction, kind: str | None) -> str | None:
    """The reason a predicted target cannot be measured, or None."""
    if not pred.valid:
        return FOLD
    w, h = run.size
    u, v = pred.uv
    if not (-0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5):
        return OUT_OF_FRAME
    if run.radius_m is None:
        return NOT_FOUND
    major, minor = pred.axes_px(run.radius_m)
    reach = quadrant.margin_px(minor) if kind == "quadrant" else 2.2 * major + 3
    if not (reach - 0.5 <= u <= w - 0.5 - reach and reach - 0.5 <= v <= h - 0.5 - reach):
        return OUTSIDE
    if minor < run.s.min_radius_px:
        return TOO_SMALL
    if minor < run.s.min_axis_ratio * major:
        return TOO_OBLIQUE
    return None


def _kinds(run: _Run) -> tuple[str, ...]:
    if run.kind != "auto":
        return (run.kind,)
    hint = run.kind_hint or "quadrant"
    return (hint, "circle" if hint == "quadrant" else "quadrant")


def _refine_at(run: _Run, start, pred: Prediction, horizon=None) -> tuple[Refinement, str | None]:
    """Refine from ``start`` with each candidate kind; the first that finds a target wins."""
    last = Refinement.failed(NOT_FOUND)
    major, minor = pred.axes_px(run.radius_m)
    for kind in _kinds(run):
        if kind == "quadrant":
            ref = quadrant.refine_saddle(run.gray, start, minor)
        else:
            ref = circle.refine_circle(run.gray, start, pred.shape(run.radius_m), run.camera, horizon)
        if ref.ok:
            return ref, kind
        last = ref
    return last, None


def _search(run: _Run, pred: Prediction, half: int, gate, horizon) -> tuple[Refinement, str | None]:
    last = Refinement.failed(NOT_FOUND)
    major, minor = pred.axes_px(run.radius_m)
    for kind in _kinds(run):
        if kind == "quadrant":
            ref = quadrant.search_saddle(run.gray, pred.uv, half, minor, gate)
        else:
            ref = circle.search_circle(run.gray, pred.uv, half, pred.shape(run.radius_m), gate, run.camera, horizon)
        if ref.ok or ref.reason == AMBIGUOUS:
            return ref, kind if ref.ok else None
        last = ref
    return last, None


def _measure_one(run: _Run, fit: Predictor, pred: Prediction, horizon) -> tuple[str, _Found | None, str]:
    """(status, found, reason) for one predicted target."""
    major, minor = pred.axes_px(run.radius_m)
    sig = pred.sigma_major

    def gate(uv, cov_m=np.zeros((2, 2))):
        d = np.asarray(uv) - pred.uv
        return float(d @ np.linalg.solve(fit.gate_cov(pred, cov_m), d))

    if 3.0 * sig <= 0.3 * minor:
        ref, kind = _refine_at(run, pred.uv, pred, horizon)
        window = 3.0 * sig
    else:
        window = min(run.s.max_window_px, 3.0 * sig + major)
        ref, kind = _search(run, pred, int(math.ceil(window)), gate, horizon)
    if not ref.ok:
        reason = ref.reason or NOT_FOUND
        return REJECTED, None, _why_not(run, pred, window) if reason == NOT_FOUND else reason
    f = _found(ref, kind, "predicted", pred, float(window))
    if gate(f.uv, f.cov) > GATE_CHI2:
        d = float(np.hypot(*(f.uv - pred.uv)))
        spread = math.sqrt(np.linalg.eigvalsh(fit.gate_cov(pred, f.cov)).max())
        return SUSPECT, f, f"{d:.2f} px from its prediction (sigma {spread:.2f} px)"
    return FOUND, f, ""


def _why_not(run: _Run, pred: Prediction, window: float) -> str:
    """Why a target the refiners did not find is not there (the evidence of each reason is
    listed in :mod:`rectify.targets.records`): low contrast, occluded, or not found."""
    major, minor = pred.axes_px(run.radius_m)
    sure = 3.0 * pred.sigma_major <= 0.5 * minor
    # where the target must be: its footprint (disc and a thin ring) when the prediction is
    # sure, else the whole search window
    shape = pred.shape(run.radius_m) * 1.3 if sure else (window + major) * np.eye(2)
    if footprint_span(run.gray, pred.uv, shape) < circle.MIN_CONTRAST:
        return LOW_CONTRAST
    return OCCLUDED if sure else NOT_FOUND


def _grow(run: _Run) -> int:
    """Predict, search and refine until an iteration finds nothing new; returns iterations."""
    iterations = 0
    suspects: dict[str, tuple[_Found, str]] = {}
    while True:
        iterations += 1
        todo = [c for c in run.coords if c.id not in run.found and c.id not in run.failed and c.id not in suspects]
        if not todo:
            break
        fit = run.predictor()
        preds = fit.predict(np.array([(c.X, c.Y) for c in todo]), [c.sigma_m or 0.0 for c in todo])
        horizon = fit.horizon
        # nearest-sure first: a target predicted to within a window is measured now, the
        # others wait for the fit the new targets give
        order = sorted(range(len(todo)), key=lambda k: preds[k].sigma_major)
        new = 0
        for k in order:
            c, pred = todo[k], preds[k]
            why = _limits(run, pred, run.kind_hint or run.kind)
            if why is not None:
                run.failed[c.id] = run.record(
                    c.id, REJECTED, reason=why, predicted=(float(pred.uv[0]), float(pred.uv[1]))
                )
                continue
            if 3.0 * pred.sigma_major > run.s.max_window_px and new:
                continue
            status, f, reason = _measure_one(run, fit, pred, horizon)
            if status == FOUND and f is not None:  # found and suspect targets come with their measurement
                run.found[c.id] = f
                new += 1
            elif status == SUSPECT and f is not None:
                suspects[c.id] = (f, reason)
            else:
                run.failed[c.id] = run.record(
                    c.id,
                    REJECTED,
                    reason=reason,
                    predicted=(float(pred.uv[0]), float(pred.uv[1])),
                    predicted_sigma_px=pred.sigma_major,
                )
        if not new:
            break
    run.suspects = suspects
    return iterations


def _leave_one_out(run: _Run) -> None:
    """Test each used target against the fit of all the others; the worst beyond the gate
    becomes a suspect, then the rest are tested again."""
    while len(run.found) >= 6:
        fit = run.predictor()
        stat, dist = fit.leave_one_out()
        k = int(np.argmax(stat))
        if not stat[k] > GATE_CHI2:
            break
        pid = fit.ids[k]
        f = run.found.pop(pid)
        run.suspects[pid] = (
            f,
            f"{dist[k]:.2f} px from the fit of the others (test {stat[k]:.1f} > {GATE_CHI2:.1f}, 3 sigma)",
        )


def _result(run: _Run, iterations: int) -> TargetResult:
    records = []
    for c in run.coords:
        if c.id in run.found:
            records.append(run.record(c.id, FOUND, run.found[c.id]))
        elif c.id in run.suspects:
            f, reason = run.suspects[c.id]
            records.append(run.record(c.id, SUSPECT, f, reason=reason))
        elif c.id in run.failed:
            records.append(run.failed[c.id])
        else:
            records.append(run.record(c.id, REJECTED, reason=NOT_FOUND))
    rms = run.predictor().rms_px if len(run.found) >= 4 else None
    return TargetResult(
        tuple(records), run.size, tuple(sorted(set(run.unmatched))), run.radius_m, rms, iterations, tuple(run.notes)
    )
