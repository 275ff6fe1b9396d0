"""Drawing-scale rules, tolerance verdicts and survey planning (method paper eqs. 12-14).

Scale and tolerance:

- graphical error  E_GR = e x SR, with e the drawing's graphical error (0.1-0.2 mm,
  usually 0.2 mm) and SR the scale denominator (eq. 12): 1:50 -> 10 mm.
- design GSD: about E_GR / 2 (the paper shoots at half the tolerable error): 1:50 -> 5 mm.
- tolerance for residuals: E_GR, k x GSD (the paper used 2.5 x GSD: 12.5 mm at 1:50),
  or a fixed length.

Planning (eqs. 13-14, with the focal length in pixels f_px = c / pixel size):

- GSD = d / f_px  and  d_max = f_px x GSD, for a view normal to the facade;
- with a look angle theta between the facade normal and the line of sight (reference
  001, eq. 3): GSD = p R / (f cos theta) = R / (f_px cos theta), with R the range along
  the line of sight. This is the GSD in the direction of the tilt at the image centre;
  across the tilt it stays R / f_px.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from rectify.errors import PointsError, SettingsError

__all__ = [
    "parse_scale",
    "graphical_error_m",
    "design_gsd_m",
    "ToleranceRule",
    "parse_tolerance",
    "Verdict",
    "verdict",
    "focal_px",
    "gsd_m",
    "max_distance_m",
    "gsd_look_angle_m",
    "max_range_look_angle_m",
    "gsd_from_extent_m",
    "plan",
]

#: Accepted range of the drawing's graphical error in millimetres on paper. The usual
#: values are 0.1-0.2 mm; outside 0.05-0.5 mm the number is almost surely a typo
#: (metres or the scale typed into the wrong field).
GRAPHICAL_ERROR_RANGE_MM = (0.05, 0.5)

#: Largest drawing scale denominator: at 1:1,000,000 one millimetre on paper is a kilometre
#: (E_GR 200 m); beyond it the number is a typo or a corrupt value, not a facade drawing.
MAX_SCALE_DENOMINATOR = 1e6

_SCALE_RE = re.compile(r"^\s*(?:1\s*[:/]\s*)?(?P<den>\d+(?:[.,]\d*)?|[.,]\d+)\s*$")


def _shown(value) -> str:
    """The value for a message, cut short: a 5000-digit text by its start, a huge integer by its size."""
    if isinstance(value, int) and abs(value) >= 10**40:
        return "an integer of more than 40 digits"
    text = repr(value)
    return text if len(text) <= 40 else text[:36] + "..."


def parse_scale(text) -> float:
    """Scale denominator from "1:50", "1/50" or "50" (also a number) -> 50.0.

    Raises SettingsError for anything else (other numerators, zero, negative, text) and
    for a denominator beyond :data:`MAX_SCALE_DENOMINATOR`.
    """
    shown = _shown(text)
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        try:
            den = float(text)
        except OverflowError:  # an int beyond the range of a float
            den = math.inf
    else:
        m = _SCALE_RE.match(str(text))
        if not m:
            raise SettingsError(f"cannot read the drawing scale {shown}: write it as 1:50, 1/50 or 50")
        den = float(m.group("den").replace(",", "."))
    if math.isnan(den) or den < 1:
        raise SettingsError(f"the drawing scale denominator must be at least 1 (1:1), got {shown}; write e.g. 1:50")
    if den > MAX_SCALE_DENOMINATOR:
        given = f"1:{den:g}" if math.isfinite(den) else shown
        raise SettingsError(
            f"the drawing scale {given} is beyond 1:{MAX_SCALE_DENOMINATOR:,.0f}, the largest denominator "
            "accepted; write the denominator of the drawing's scale, e.g. 1:50"
        )
    return den


def _check_graphical_error(graphical_error_mm: float) -> float:
    e = float(graphical_error_mm)
    lo, hi = GRAPHICAL_ERROR_RANGE_MM
    if not (math.isfinite(e) and lo <= e <= hi):
        raise SettingsError(
            f"graphical error {graphical_error_mm} mm is outside {lo}-{hi} mm; the usual value is "
            "0.2 mm on paper (0.1 mm for demanding drawings), given in millimetres"
        )
    return e


def graphical_error_m(denominator: float, graphical_error_mm: float = 0.2) -> float:
    """E_GR in metres on the facade: graphical_error_mm x denominator (eq. 12).

    1:50 with 0.2 mm -> 0.010 m.
    """
    den = parse_scale(denominator)
    return _check_graphical_error(graphical_error_mm) * 1e-3 * den


def design_gsd_m(denominator: float, graphical_error_mm: float = 0.2) -> float:
    """Design GSD in metres: E_GR / 2 (1:50 -> 0.005 m)."""
    return graphical_error_m(denominator, graphical_error_mm) / 2.0


# ------------------------------------------------------------------ tolerance rules
_RULE_RE = re.compile(
    r"^\s*(?P<num>(?:\d+(?:\.\d*)?|\.\d+)(?:e[-+]?\d+)?)?\s*(?:[x*\u00d7]\s*)?"
    r"(?P<unit>gsd|e_?gr|mm|cm|m)?\s*$",
    re.IGNORECASE,
)
_UNIT_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


@dataclass(frozen=True)
class ToleranceRule:
    """How the tolerance for residuals is set.

    kind : "gsd" (factor x GSD), "egr" (factor x E_GR) or "length" (value_m metres).
    Parse with :meth:`parse` from "2.5gsd", "2.5 x GSD", "egr", "1.5egr", "0.012"
    (metres), "12mm", "1.2cm", "0.012m".
    """

    kind: str
    factor: float = 1.0
    value_m: float | None = None

    def __post_init__(self):
        if self.kind not in ("gsd", "egr", "length"):
            raise SettingsError(f"unknown tolerance kind {self.kind!r}: use gsd, egr or length")
        if self.kind == "length":
            if self.value_m is None or not (math.isfinite(self.value_m) and self.value_m > 0):
                raise SettingsError(f"a tolerance length must be positive, got {self.value_m!r}")
        elif not (math.isfinite(self.factor) and self.factor > 0):
            raise SettingsError(f"a tolerance factor must be positive, got {self.factor!r}")

    @classmethod
    def parse(cls, text: str) -> ToleranceRule:
        m = _RULE_RE.match(str(text))
        if not m or (m.group("num") is None and m.group("unit") is None):
            raise SettingsError(
                f"cannot read the tolerance {text!r}: write e.g. 2.5gsd, egr, 12mm, 1.2cm or 0.012 (metres)"
            )
        num = None if m.group("num") is None else float(m.group("num"))
        unit = (m.group("unit") or "").lower().replace("_", "")
        if unit in ("gsd", "egr"):
            return cls(kind=unit, factor=1.0 if num is None else num)
        if num is None:
            raise SettingsError(f"the tolerance {text!r} has a unit but no number: write e.g. 12mm")
        if not unit and num >= 1.0:
            raise SettingsError(
                f"a tolerance of {num:g} m is implausible for a facade; a bare number is in metres, "
                f"so write {num:g}mm or {num:g}cm if that is what you meant"
            )
        return cls(kind="length", value_m=num * _UNIT_M.get(unit, 1.0))

    def tolerance_m(self, egr_m: float | None = None, gsd_m: float | None = None) -> float:
        """The tolerance in metres; needs gsd_m for "gsd" rules and egr_m for "egr" rules."""
        if self.kind == "length":
            return float(cast(float, self.value_m))  # __post_init__ refuses a length rule without value_m
        need, val = ("GSD", gsd_m) if self.kind == "gsd" else ("E_GR", egr_m)
        if val is None:
            hint = (
                "give the output GSD (--gsd) or the drawing scale"
                if self.kind == "gsd"
                else "give the drawing scale (e.g. --scale 1:50)"
            )
            raise SettingsError(f"the tolerance {self.describe()} needs the {need}: {hint}")
        if not (math.isfinite(val) and val > 0):
            raise SettingsError(f"{need} must be a positive length in metres, got {val!r}")
        return self.factor * float(val)

    def describe(self, egr_m: float | None = None, gsd_m: float | None = None) -> str:
        """Text for reports, e.g. "2.5 x GSD = 12.5 mm" (the value only if it is known)."""
        if self.kind == "length":
            return f"{cast(float, self.value_m) * 1e3:.1f} mm"  # set: __post_init__ checks it
        name = "GSD" if self.kind == "gsd" else "E_GR"
        head = name if self.factor == 1.0 else f"{self.factor:g} x {name}"
        val = gsd_m if self.kind == "gsd" else egr_m
        return head if val is None else f"{head} = {self.tolerance_m(egr_m, gsd_m) * 1e3:.1f} mm"


def parse_tolerance(text: str) -> ToleranceRule:
    """Same as :meth:`ToleranceRule.parse`."""
    return ToleranceRule.parse(text)


# ------------------------------------------------------------------ verdict
@dataclass(frozen=True)
class Verdict:
    """Pass/fail of residuals against a tolerance.

    The rule: a point passes when |v| <= tolerance; the facade passes ("pass") only when
    every point given (control and check points alike) passes, else "fail". A single
    point over tolerance fails the facade, because a drawing is only as good as its worst
    measured point.
    """

    tolerance_m: float
    ids: tuple[str, ...]
    roles: tuple[str, ...]
    residual_m: np.ndarray  # (N,) |v| in metres
    passed: np.ndarray  # (N,) bool

    @property
    def overall(self) -> str:
        return "pass" if bool(self.passed.all()) else "fail"

    @property
    def failed_ids(self) -> tuple[str, ...]:
        return tuple(i for i, p in zip(self.ids, self.passed) if not p)

    @property
    def worst(self) -> tuple[str, float]:
        k = int(np.argmax(self.residual_m))
        return self.ids[k], float(self.residual_m[k])

    def describe(self) -> str:
        wid, wr = self.worst
        tol = self.tolerance_m * 1e3
        if self.overall == "pass":
            return f"pass: all {len(self.ids)} points within {tol:.1f} mm (worst {wid}: {wr * 1e3:.1f} mm)"
        bad = ", ".join(
            f"{i} ({self.roles[k]}, {self.residual_m[k] * 1e3:.1f} mm)"
            for k, i in enumerate(self.ids)
            if not self.passed[k]
        )
        return f"fail: {len(self.failed_ids)} of {len(self.ids)} points exceed {tol:.1f} mm: {bad}"


def verdict(
    residual_norms, tolerance_m: float, ids: Sequence[str] | None = None, roles: Sequence[str] | None = None
) -> Verdict:
    """Judge (N,) residual lengths |v| in metres against ``tolerance_m``.

    ids / roles : optional point ids and roles ("control", "check") for the report.
    """
    r = np.asarray(residual_norms, dtype=float).reshape(-1)
    if r.size == 0:
        raise PointsError("no residuals to judge: give control or check points")
    n = r.size
    ids = tuple(str(i) for i in ids) if ids is not None else tuple(f"#{i + 1}" for i in range(n))
    roles = tuple(roles) if roles is not None else ("point",) * n
    if len(ids) != n or len(roles) != n:
        raise PointsError(f"{n} residuals but {len(ids)} ids and {len(roles)} roles")
    if not np.isfinite(r).all():
        bad = ", ".join(ids[k] for k in np.flatnonzero(~np.isfinite(r)))
        raise PointsError(f"points {bad} have no finite residual; they cannot be judged")
    tol = float(tolerance_m)
    if not (math.isfinite(tol) and tol > 0):
        raise SettingsError(f"the tolerance must be a positive length in metres, got {tolerance_m!r}")
    passed = r <= tol
    r = r.copy()
    r.flags.writeable = False
    passed.flags.writeable = False
    return Verdict(tolerance_m=tol, ids=ids, roles=roles, residual_m=r, passed=passed)


# ------------------------------------------------------------------ planning
def focal_px(f_px: float | None = None, focal_mm: float | None = None, pixel_size_mm: float | None = None) -> float:
    """Focal length in pixels: f_px, or focal_mm / pixel_size_mm (c / CCD pixel size).

    If both are given they must agree within 2 %.
    """
    from_mm = None
    if focal_mm is not None or pixel_size_mm is not None:
        if focal_mm is None or pixel_size_mm is None:
            raise SettingsError("give both the focal length and the pixel size in mm, or the focal length in pixels")
        if not (focal_mm > 0 and pixel_size_mm > 0):
            raise SettingsError(
                f"focal length and pixel size must be positive, got {focal_mm} mm and {pixel_size_mm} mm"
            )
        from_mm = float(focal_mm) / float(pixel_size_mm)
    if f_px is None:
        if from_mm is None:
            raise SettingsError("the focal length is needed: in pixels, or in mm with the pixel size in mm")
        return from_mm
    f = float(f_px)
    if not (math.isfinite(f) and f > 0):
        raise SettingsError(f"the focal length in pixels must be positive, got {f_px!r}")
    if from_mm is not None and abs(from_mm - f) > 0.02 * f:
        raise SettingsError(
            f"focal length {f:.0f} px disagrees with {focal_mm} mm / {pixel_size_mm} mm = {from_mm:.0f} px; "
            "give one of them"
        )
    return f


def _positive(x, what: str) -> float:
    x = float(x)
    if not (math.isfinite(x) and x > 0):
        raise SettingsError(f"{what} must be positive, got {x!r}")
    return x


def _cos_look(theta_deg: float) -> float:
    t = float(theta_deg)
    if not (math.isfinite(t) and abs(t) < 85.0):
        raise SettingsError(f"look angle {theta_deg} deg must be between -85 and 85 deg from the facade normal")
    return math.cos(math.radians(t))


def gsd_m(
    distance_m: float, f_px: float | None = None, *, focal_mm: float | None = None, pixel_size_mm: float | None = None
) -> float:
    """GSD in metres at a distance for a view normal to the facade: d / f_px (eq. 13)."""
    return _positive(distance_m, "the distance") / focal_px(f_px, focal_mm, pixel_size_mm)


def max_distance_m(
    gsd_m: float, f_px: float | None = None, *, focal_mm: float | None = None, pixel_size_mm: float | None = None
) -> float:
    """Largest distance in metres giving at most ``gsd_m``, normal view: f_px x GSD (eq. 14)."""
    return _positive(gsd_m, "the GSD") * focal_px(f_px, focal_mm, pixel_size_mm)


def gsd_look_angle_m(
    distance_m: float,
    f_px: float | None = None,
    theta_deg: float = 0.0,
    *,
    focal_mm: float | None = None,
    pixel_size_mm: float | None = None,
) -> float:
    """GSD in metres with a look angle: R / (f_px cos theta) (ref. 001 eq. 3).

    distance_m is the range R along the line of sight; theta_deg the angle between the
    line of sight and the facade normal.
    """
    return gsd_m(distance_m, f_px, focal_mm=focal_mm, pixel_size_mm=pixel_size_mm) / _cos_look(theta_deg)


def max_range_look_angle_m(
    gsd_m: float,
    f_px: float | None = None,
    theta_deg: float = 0.0,
    *,
    focal_mm: float | None = None,
    pixel_size_mm: float | None = None,
) -> float:
    """Largest range R (along the line of sight) with GSD <= gsd_m at look angle theta:
    f_px x GSD x cos theta."""
    return max_distance_m(gsd_m, f_px, focal_mm=focal_mm, pixel_size_mm=pixel_size_mm) * _cos_look(theta_deg)


def gsd_from_extent_m(extent_m: float, pixels: int) -> float:
    """GSD in metres when ``extent_m`` of facade fills ``pixels`` of the photo (27 m over
    7296 px -> 3.7 mm, the paper's check of its longest facade)."""
    return _positive(extent_m, "the facade length") / _positive(pixels, "the number of pixels")


def plan(
    camera_f_px: float | None,
    denominator,
    graphical_error_mm: float = 0.2,
    look_angle_deg: float = 0.0,
    focal_mm: float | None = None,
    pixel_size_mm: float | None = None,
) -> dict:
    """Survey plan for a drawing scale (all lengths in metres).

    Returns a dict with ``denominator``, ``graphical_error_mm``, ``graphical_error_m``
    (E_GR, eq. 12), ``design_gsd_m`` (E_GR / 2), ``f_px``, ``max_distance_m`` (f_px x GSD,
    eq. 14, view normal to the facade) and ``look_angle_deg``; with a non-zero look angle
    also ``max_range_m`` (along the line of sight, f_px x GSD x cos theta) and
    ``max_standoff_m`` (perpendicular to the facade, max_range_m x cos theta), the
    farthest position where the GSD at that look angle still meets the design GSD.
    """
    f = focal_px(camera_f_px, focal_mm, pixel_size_mm)
    den = parse_scale(denominator)
    egr = graphical_error_m(den, graphical_error_mm)
    gsd = egr / 2.0
    out = {
        "denominator": den,
        "graphical_error_mm": float(graphical_error_mm),
        "graphical_error_m": egr,
        "design_gsd_m": gsd,
        "f_px": f,
        "max_distance_m": f * gsd,
        "look_angle_deg": float(look_angle_deg),
    }
    c = _cos_look(look_angle_deg)
    if look_angle_deg != 0:
        out["max_range_m"] = f * gsd * c
        out["max_standoff_m"] = f * gsd * c * c
    return out
