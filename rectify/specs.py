"""Survey specifications: which statistic of the residuals is compared with which threshold.

A :class:`Spec` names a written specification a survey is delivered to; :func:`judge` compares
the residuals of a solve with it and says "pass", "fail", "not verifiable" (too few independent
check points) or "none" (no threshold known). The presets:

- ``egr`` (the default): the method's graphical error at the drawing scale, E_GR = 0.2 mm x SR
  (or the ``--tolerance`` rule); every control and check point's |v|, and every 3D point's
  distance off the facade plane, must be within it.
- ``eckstein-I`` .. ``eckstein-IV``: G. Eckstein, *Empfehlungen für Baudokumentationen*
  (Landesdenkmalamt Baden-Württemberg, Arbeitsheft 7, 1999): the drawing accuracy
  ("Darstellungsgenauigkeit") of each documentation stage at the scales the stage is drawn at;
  every check point's |v| must be within it. Stage I ("schematic") states no number: 10 cm,
  the bound of stage II, is taken (1 mm on paper at 1:100).
- ``din18710-OGL0`` .. ``din18710-OGL5``: the position accuracy classes of DIN 18710-1 as the
  Baufachliche Richtlinien Vermessung tabulate them, by the standard deviation of each
  coordinate; the class is met when sigma per coordinate is within the class's upper bound.
- ``custom:LENGTH:STATISTIC``: a length (``15mm``, ``1.5cm``, ``0.015`` metres) and the
  statistic it applies to (:class:`Statistic`).

A named specification is judged on the check points only (they took no part in the fit), and
needs at least :data:`MIN_CHECK` of them; below :data:`RELIABLE_CHECK` it warns.
"""

from __future__ import annotations

import enum
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from rectify.errors import SettingsError
from rectify.quality import NSSDA95_FACTOR

__all__ = [
    "Statistic",
    "SpecFamily",
    "Spec",
    "Judgement",
    "judge",
    "statistic_value",
    "ECKSTEIN_STAGES",
    "DIN18710_CLASSES",
    "MIN_CHECK",
    "RELIABLE_CHECK",
    "SPEC_CHOICES",
]

#: Independent check points a named specification needs for a verdict, and for a reliable one.
MIN_CHECK = 3
RELIABLE_CHECK = 5
#: The stated precision of the control must not exceed this share of the threshold.
CONTROL_SHARE = 1.0 / 3.0


class Statistic(enum.StrEnum):
    """What is compared with a specification's threshold (residuals v = fitted - surveyed, metres).

    MAX : every point's |v| (the largest of them); RMSE : the radial RMSE
    sqrt(mean vX^2 + mean vY^2); SIGMA : 1 sigma per coordinate, the larger of sqrt(mean vX^2)
    and sqrt(mean vY^2) (check residuals are true errors: divisor n); CIRCULAR95 : the 95 %
    circular error, 1.7308 x radial RMSE (NSSDA, circular normal errors).
    """

    MAX = "max"
    RMSE = "rmse"
    SIGMA = "sigma"
    CIRCULAR95 = "circ95"

    @property
    def text(self) -> str:
        return {
            "max": "largest |v|",
            "rmse": "radial RMSE",
            "sigma": "1 sigma per coordinate",
            "circ95": "95 % circular error",
        }[self.value]


class SpecFamily(enum.StrEnum):
    """Where a specification comes from."""

    EGR = "egr"
    ECKSTEIN = "eckstein"
    DIN18710 = "din18710"
    CUSTOM = "custom"


@dataclass(frozen=True)
class EcksteinStage:
    """One documentation stage: its name, and (denominator low, high, threshold metres) per scale range."""

    title: str
    scales: tuple[tuple[float, float, float], ...]
    scales_text: str

    def threshold_m(self, denominator: float) -> float | None:
        for lo, hi, t in self.scales:
            if lo <= denominator <= hi:
                return t
        return None


ECKSTEIN_STAGES = {
    "I": EcksteinStage("schematic survey", ((100.0, math.inf, 0.10),), "1:100 or smaller (±10 cm)"),
    "II": EcksteinStage(
        "approximately true survey", ((50.0, 50.0, 0.10), (100.0, 100.0, 0.10)), "1:50 or 1:100 (±10 cm)"
    ),
    "III": EcksteinStage("deformation-true survey", ((50.0, 50.0, 0.025),), "1:50 (±2.5 cm)"),
    "IV": EcksteinStage(
        "deformation-true survey in detail",
        ((25.0, 25.0, 0.02), (20.0, 20.0, 0.01)),
        "1:25 (±2 cm) or 1:20 (±1 cm)",
    ),
}
_ROMAN = {"1": "I", "2": "II", "3": "III", "4": "IV"}

#: DIN 18710-1 position classes: (lower, upper] bound of sigma per coordinate, metres.
DIN18710_CLASSES = {
    "OGL0": (0.150, 1.000),
    "OGL1": (0.050, 0.150),
    "OGL2": (0.015, 0.050),
    "OGL3": (0.005, 0.015),
    "OGL4": (0.0005, 0.005),
    "OGL5": (0.0, 0.0005),
}

#: The presets, as the CLI and the app offer them (custom:LENGTH:STATISTIC besides).
SPEC_CHOICES = (
    "egr",
    *(f"eckstein-{s}" for s in ECKSTEIN_STAGES),
    *(f"din18710-{c}" for c in DIN18710_CLASSES),
)

_HELP = (
    "use egr, eckstein-I..eckstein-IV, din18710-OGL0..din18710-OGL5, or custom:LENGTH:STATISTIC "
    "(e.g. custom:15mm:rmse; statistics max, rmse, sigma, circ95)"
)
_LENGTH_RE = re.compile(r"^\s*(?P<num>(?:\d+(?:\.\d*)?|\.\d+)(?:e[-+]?\d+)?)\s*(?P<unit>mm|cm|m)?\s*$", re.I)
_UNIT_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "": 1.0}


def _length_m(text: str, spec: str) -> float:
    m = _LENGTH_RE.match(text)
    if not m:
        raise SettingsError(f"--spec {spec!r}: cannot read the length {text!r}; write e.g. 15mm, 1.5cm or 0.015")
    value = float(m.group("num")) * _UNIT_M[(m.group("unit") or "").lower()]
    if not m.group("unit") and value >= 1.0:
        raise SettingsError(
            f"--spec {spec!r}: {text} m is implausible for a facade; a bare number is in metres: write {text}mm"
        )
    if not (math.isfinite(value) and value > 0):
        raise SettingsError(f"--spec {spec!r}: the threshold must be a positive length, e.g. custom:15mm:rmse")
    return value


@dataclass(frozen=True)
class Spec:
    """A survey specification: its family, level (stage or class) and, for ``custom``, its
    threshold and statistic. Make it from text with :meth:`parse`; checked when made.

    family : :class:`SpecFamily`; level : "I".."IV" (Eckstein) or "OGL0".."OGL5" (DIN 18710-1),
    else None; threshold_m : metres, ``custom`` only; statistic : :class:`Statistic` (set by
    the family for the presets: MAX for egr and Eckstein, SIGMA for DIN 18710-1).
    """

    family: SpecFamily = SpecFamily.EGR
    level: str | None = None
    threshold_m: float | None = None
    statistic: Statistic = Statistic.MAX

    def __post_init__(self):
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731  (frozen)
        put("family", _choice(SpecFamily, self.family, "specification family"))
        put("statistic", _choice(Statistic, self.statistic, "statistic"))
        fam = self.family
        levels = ECKSTEIN_STAGES if fam is SpecFamily.ECKSTEIN else DIN18710_CLASSES
        if fam in (SpecFamily.ECKSTEIN, SpecFamily.DIN18710) and self.level not in levels:
            raise SettingsError(f"--spec {fam.value}-{self.level}: unknown level; use one of {', '.join(levels)}")
        if fam in (SpecFamily.EGR, SpecFamily.CUSTOM) and self.level is not None:
            raise SettingsError(f"--spec {fam.value} has no level, got {self.level!r}")
        if fam is SpecFamily.CUSTOM:
            t = self.threshold_m
            if isinstance(t, bool) or not isinstance(t, (int, float)) or not (math.isfinite(t) and t > 0):
                raise SettingsError(f"--spec custom: the threshold must be a positive length in metres, got {t!r}")
        elif self.threshold_m is not None:
            raise SettingsError(f"--spec {self.name} states its own threshold; give custom:LENGTH:STATISTIC instead")
        fixed = {
            SpecFamily.EGR: Statistic.MAX,
            SpecFamily.ECKSTEIN: Statistic.MAX,
            SpecFamily.DIN18710: Statistic.SIGMA,
        }
        if fam in fixed and self.statistic is not fixed[fam]:
            raise SettingsError(f"--spec {self.name} compares the {fixed[fam].text}; use custom:LENGTH:STATISTIC")

    @classmethod
    def parse(cls, text) -> Spec:
        """A Spec from ``egr``, ``eckstein-III`` (or ``eckstein-3``), ``din18710-OGL3`` (or
        ``OGL3``), ``custom:15mm:rmse`` (case does not matter); SettingsError naming the value."""
        if isinstance(text, Spec):
            return text
        raw = str(text).strip()
        low = raw.lower().replace("_", "-")
        if low in ("egr", "e-gr", "graphical"):
            return cls()
        m = re.fullmatch(r"eckstein[-: ]?(i{1,3}|iv|[1-4])", low)
        if m:
            level = m.group(1).upper()
            return cls(SpecFamily.ECKSTEIN, _ROMAN.get(level, level))
        m = re.fullmatch(r"(?:din[- ]?18710(?:-1)?[-: ]?)?(ogl[0-5])", low)
        if m:
            return cls(SpecFamily.DIN18710, m.group(1).upper(), statistic=Statistic.SIGMA)
        if low.startswith("custom:"):
            parts = raw.split(":")
            if len(parts) != 3:
                raise SettingsError(f"--spec {raw!r}: write custom:LENGTH:STATISTIC, e.g. custom:15mm:rmse")
            stat = parts[2].strip().lower()
            stat = {"95": "circ95", "1sigma": "sigma"}.get(stat, stat)
            if stat not in {s.value for s in Statistic}:
                raise SettingsError(
                    f"--spec {raw!r}: unknown statistic {parts[2]!r}; use max, rmse, sigma (per coordinate) or circ95"
                )
            return cls(SpecFamily.CUSTOM, threshold_m=_length_m(parts[1], raw), statistic=Statistic(stat))
        shown = raw if len(raw) <= 40 else raw[:36] + "..."
        raise SettingsError(f"--spec {shown!r}: unknown specification; {_HELP}")

    @property
    def is_default(self) -> bool:
        return self.family is SpecFamily.EGR

    @property
    def name(self) -> str:
        """The text :meth:`parse` reads back: "egr", "eckstein-III", "din18710-OGL3", "custom:15mm:rmse"."""
        if self.family is SpecFamily.CUSTOM:
            return f"custom:{_mm(self.threshold_m)}mm:{self.statistic.value}"
        return self.family.value if self.level is None else f"{self.family.value}-{self.level}"

    @property
    def title(self) -> str:
        """The specification in words, e.g. "Eckstein stage III (deformation-true survey)"."""
        if self.family is SpecFamily.ECKSTEIN:
            return f"Eckstein stage {self.level} ({ECKSTEIN_STAGES[str(self.level)].title})"
        if self.family is SpecFamily.DIN18710:
            lo, hi = DIN18710_CLASSES[str(self.level)]
            bounds = f"{_mm(lo)}-{_mm(hi)} mm" if lo > 0 else f"up to {_mm(hi)} mm"
            return f"DIN 18710-1 class {self.level} (sigma per coordinate {bounds})"
        if self.family is SpecFamily.CUSTOM:
            return f"custom: {self.statistic.text} within {_mm(self.threshold_m)} mm"
        return "graphical error at the drawing scale (E_GR)"

    @property
    def points_used(self) -> str:
        """ "all" (control and check points: the graphical-error rule) or "check"."""
        return "all" if self.is_default else "check"

    def threshold_for(self, denominator: float | None) -> float:
        """The threshold in metres of a named specification at the drawing scale 1:``denominator``.

        Raises SettingsError when an Eckstein stage is not defined at that scale (or no scale
        is given); the default's threshold is the tolerance rule's (SolveSettings.tolerance_m).
        """
        if self.family is SpecFamily.ECKSTEIN:
            stage = ECKSTEIN_STAGES[str(self.level)]
            if denominator is None:
                raise SettingsError(
                    f"--spec {self.name} is defined for drawings at {stage.scales_text}: give the drawing scale "
                    "(--scale 1:N, or the project's scale)"
                )
            t = stage.threshold_m(denominator)
            if t is None:
                raise SettingsError(
                    f"--spec {self.name} is defined at {stage.scales_text}, not at 1:{denominator:g}: "
                    f"give --scale at one of those, or a specification for 1:{denominator:g} "
                    "(another Eckstein stage, din18710-OGLn or custom:LENGTH:STATISTIC)"
                )
            return t
        if self.family is SpecFamily.DIN18710:
            return DIN18710_CLASSES[str(self.level)][1]
        if self.family is SpecFamily.CUSTOM:
            return float(cast(float, self.threshold_m))  # __post_init__ refuses a custom spec without one
        raise SettingsError("the graphical-error specification takes its threshold from the tolerance rule")

    def label(self, denominator: float | None = None) -> str:
        """A short name for sentences: "Eckstein stage III at 1:50", "DIN 18710-1 OGL3", "custom", "E_GR"."""
        if self.family is SpecFamily.ECKSTEIN:
            return f"Eckstein stage {self.level}" + (f" at 1:{denominator:g}" if denominator else "")
        if self.family is SpecFamily.DIN18710:
            return f"DIN 18710-1 {self.level}"
        return "custom" if self.family is SpecFamily.CUSTOM else "E_GR"

    def describe(self, threshold_m: float | None, denominator: float | None = None) -> str:
        """e.g. "Eckstein stage III at 1:50: largest |v| of the check points within 25 mm"."""
        limit = "" if threshold_m is None else f" within {_mm(threshold_m)} mm"
        return f"{self.label(denominator)}: {self.statistic.text} of the check points{limit}"


def _choice(enum_cls, value, what: str):
    try:
        return enum_cls(value)
    except ValueError:
        raise SettingsError(f"{what} {value!r}: use one of {', '.join(m.value for m in enum_cls)}") from None


def _mm(metres) -> str:
    """Metres as millimetres, without trailing zeros: 0.015 -> "15", 0.0005 -> "0.5"."""
    return f"{float(metres) * 1e3:.4g}"


def statistic_value(statistic: Statistic, residuals) -> float | None:
    """The statistic of (N, 2) residuals in metres (None for no residuals)."""
    v = np.asarray(residuals, float).reshape(-1, 2)
    if not len(v):
        return None
    if statistic is Statistic.MAX:
        return float(np.hypot(v[:, 0], v[:, 1]).max())
    rx, ry = (float(np.sqrt(np.mean(v[:, k] ** 2))) for k in (0, 1))
    if statistic is Statistic.SIGMA:
        return max(rx, ry)
    rmse = float(np.hypot(rx, ry))
    return rmse if statistic is Statistic.RMSE else NSSDA95_FACTOR * rmse


@dataclass(frozen=True)
class Judgement:
    """A solve judged against a :class:`Spec`.

    threshold_m, value_m : metres (None: unknown); points_used : "all", "check" or "control"
    (the points ``value_m`` comes from); verdict : "pass", "fail", "not verifiable" or "none";
    notes : how the verdict came about; warnings : what the user must know (check points too
    few, control too imprecise for the threshold).
    """

    spec: Spec
    threshold_m: float | None
    value_m: float | None
    points_used: str
    n_check: int
    verdict: str
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    def section(self, label: str) -> dict:
        """The report's ``specification`` section; ``label`` names the threshold in its sentence
        (the default: "tolerance E_GR = 10.0 mm"; else :meth:`Spec.label`)."""
        s = self.spec
        return {
            "name": s.name,
            "title": s.title,
            "statistic": s.statistic.value,
            "statistic_text": s.statistic.text,
            "threshold_m": self.threshold_m,
            "value_m": self.value_m,
            "points_used": self.points_used,
            "n_check": self.n_check,
            "min_check": 0 if s.is_default else MIN_CHECK,
            "verdict": self.verdict,
            "text": self.text(label),
            "notes": list(self.notes),
        }

    def text(self, label: str) -> str:
        """Which statistic was compared with which threshold, e.g. "Eckstein stage III at 1:50:
        largest |v| of the check points 5.5 mm, within 25 mm" (the verdict is said beside it)."""
        if self.threshold_m is None:
            return f"{label}: no threshold (give the drawing scale)"
        where = {"all": "of all points", "check": "of the check points", "control": "of the control points"}
        value = "-" if self.value_m is None else f"{self.value_m * 1e3:.1f} mm"
        head = f"{label}: {self.spec.statistic.text} {where[self.points_used]} {value}"
        if self.verdict == "not verifiable":
            return f"{head}; {self.n_check} check point(s), at least {MIN_CHECK} needed"
        if self.spec.is_default:
            return head
        within = self.value_m is not None and self.value_m <= self.threshold_m
        return f"{head}, {'within' if within else 'over'} {_mm(self.threshold_m)} mm"


def _control_warning(threshold_m: float, control_sigma: Sequence[tuple[str, float, bool]]) -> str | None:
    """The warning when the control's stated precision exceeds a third of the threshold."""
    if not control_sigma:
        return None
    pid, sigma, stated = max(control_sigma, key=lambda t: t[1])
    if sigma <= CONTROL_SHARE * threshold_m * (1 + 1e-9):  # exactly a third (9 mm / 3) is enough
        return None
    whose = f"control point {pid}'s stated sigma" if stated else "the default control sigma (no sigma_m stated)"
    return (
        f"control precision: {whose} of {_mm(sigma)} mm is more than a third of the {_mm(threshold_m)} mm "
        "threshold; survey the control more precisely (and state sigma_m) or choose a coarser specification"
    )


def judge(
    spec: Spec,
    threshold_m: float | None,
    *,
    control,
    check,
    planar_m: Sequence[float] = (),
    control_sigma: Sequence[tuple[str, float, bool]] = (),
) -> Judgement:
    """Judge a solve's residuals against ``spec``.

    threshold_m : the spec's threshold in metres (None: unknown, verdict "none")
    control, check : (N, 2) and (M, 2) residuals in metres of the control (in the fit) and
        check points; planar_m : |distance off the facade plane| of 3D points, metres (a point
        beyond the threshold fails every specification: a 2D photo-plane cannot hold it)
    control_sigma : (id, sigma_m, stated) of each control point (stated False: the default)
    """
    ctl = np.asarray(control, float).reshape(-1, 2)
    chk = np.asarray(check, float).reshape(-1, 2)
    n_check = len(chk)
    if threshold_m is None:
        return Judgement(spec, None, None, spec.points_used, n_check, "none")
    notes: list[str] = []
    warnings = [w for w in (_control_warning(threshold_m, control_sigma),) if w]
    off_plane = max(planar_m, default=0.0) > threshold_m
    if spec.is_default:
        value = statistic_value(Statistic.MAX, np.vstack([ctl, chk]))
        worst = max([value or 0.0, *planar_m])
        verdict = "pass" if worst <= threshold_m else "fail"
        if n_check < MIN_CHECK:
            notes.append(
                f"{n_check} check point(s): the verdict rests on the control points, which took part in the fit; "
                f"a named specification needs at least {MIN_CHECK} check points"
            )
        return Judgement(spec, threshold_m, worst, "all", n_check, verdict, tuple(notes), tuple(warnings))
    used = "check" if n_check else "control"
    value = statistic_value(spec.statistic, chk if n_check else ctl)
    if n_check < MIN_CHECK:
        verdict = "fail" if off_plane else "not verifiable"
        notes.append(
            f"{n_check} independent check point(s); {spec.name} needs at least {MIN_CHECK} "
            f"(and {RELIABLE_CHECK} for a reliable figure)"
            + ("; the figure shown is of the control points, which took part in the fit" if not n_check else "")
        )
        warnings.append(
            f"specification {spec.name} not verifiable: {n_check} check point(s), at least {MIN_CHECK} needed; "
            "give more points the role check"
        )
    else:
        verdict = "pass" if value is not None and value <= threshold_m and not off_plane else "fail"
        if n_check < RELIABLE_CHECK:
            warnings.append(
                f"only {n_check} check points: the {spec.statistic.text} is a rough figure; "
                f"{RELIABLE_CHECK} or more are needed for a reliable statement of {spec.name}"
            )
    if off_plane:
        notes.append(f"a point lies more than {_mm(threshold_m)} mm off the facade plane: fails every specification")
    return Judgement(spec, threshold_m, value, used, n_check, verdict, tuple(notes), tuple(warnings))
