"""rectify.specs: survey specifications (parse, thresholds, statistics) and the verdict against them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rectify.errors import SettingsError
from rectify.points import ControlPoint, PointSet
from rectify.settings import SolveSettings
from rectify.solution import solve
from rectify.specs import (
    DIN18710_CLASSES,
    ECKSTEIN_STAGES,
    MIN_CHECK,
    SPEC_CHOICES,
    Spec,
    SpecFamily,
    Statistic,
    judge,
    statistic_value,
)
from rectify.synthetic import SyntheticShot, make_camera, make_points


# ---------------------------------------------------------------------------- parse and names
@pytest.mark.parametrize(
    "text, family, level, statistic",
    [
        ("egr", SpecFamily.EGR, None, Statistic.MAX),
        ("eckstein-III", SpecFamily.ECKSTEIN, "III", Statistic.MAX),
        ("Eckstein-3", SpecFamily.ECKSTEIN, "III", Statistic.MAX),
        ("eckstein-iv", SpecFamily.ECKSTEIN, "IV", Statistic.MAX),
        ("din18710-OGL3", SpecFamily.DIN18710, "OGL3", Statistic.SIGMA),
        ("ogl4", SpecFamily.DIN18710, "OGL4", Statistic.SIGMA),
        ("custom:15mm:rmse", SpecFamily.CUSTOM, None, Statistic.RMSE),
        ("custom:1.5cm:sigma", SpecFamily.CUSTOM, None, Statistic.SIGMA),
        ("custom:0.02:circ95", SpecFamily.CUSTOM, None, Statistic.CIRCULAR95),
        ("custom:8mm:max", SpecFamily.CUSTOM, None, Statistic.MAX),
    ],
)
def test_parse(text, family, level, statistic):
    spec = Spec.parse(text)
    assert (spec.family, spec.level, spec.statistic) == (family, level, statistic)
    assert Spec.parse(spec.name) == spec  # the name reads back


def test_every_preset_reads_back_and_has_a_title():
    assert len(SPEC_CHOICES) == 1 + len(ECKSTEIN_STAGES) + len(DIN18710_CLASSES)
    for name in SPEC_CHOICES:
        spec = Spec.parse(name)
        assert spec.name == name and spec.title


@given(mm=st.floats(0.01, 999.0), stat=st.sampled_from(list(Statistic)))
def test_custom_round_trip(mm, stat):
    spec = Spec.parse(f"custom:{mm!r}mm:{stat.value}")
    assert spec.threshold_m == pytest.approx(mm * 1e-3, rel=1e-12)
    back = Spec.parse(spec.name)  # the name rounds to 4 significant digits of a millimetre
    assert back.statistic is stat and back.threshold_m == pytest.approx(spec.threshold_m, rel=1e-3)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("foo", "unknown specification"),
        ("eckstein-V", "unknown specification"),
        ("din18710-OGL9", "unknown specification"),
        ("custom:15mm", "custom:LENGTH:STATISTIC"),
        ("custom:15mm:median", "unknown statistic"),
        ("custom:abc:rmse", "cannot read the length"),
        ("custom:0mm:rmse", "positive length"),
        ("custom:15:rmse", "implausible"),
    ],
)
def test_bad_specs_name_the_value(text, needle):
    with pytest.raises(SettingsError) as info:
        Spec.parse(text)
    msg = str(info.value)
    assert needle in msg and "--spec" in msg and "\n" not in msg


def test_a_spec_is_checked_when_made():
    with pytest.raises(SettingsError):
        Spec(SpecFamily.DIN18710, "OGL3")  # DIN classes compare sigma per coordinate, not the max
    with pytest.raises(SettingsError):
        Spec(SpecFamily.ECKSTEIN, "III", threshold_m=0.01)  # a stage states its own threshold
    with pytest.raises(SettingsError):
        Spec(SpecFamily.CUSTOM, statistic="rmse")  # a custom spec needs its threshold
    with pytest.raises(SettingsError):
        Spec(SpecFamily.CUSTOM, threshold_m=0.01, statistic="median")
    with pytest.raises(dataclasses.FrozenInstanceError):
        Spec().level = "I"  # type: ignore[misc]


# ---------------------------------------------------------------------------- thresholds
@pytest.mark.parametrize(
    "name, denominator, threshold",
    [
        ("eckstein-I", 100, 0.10),
        ("eckstein-I", 200, 0.10),
        ("eckstein-II", 50, 0.10),
        ("eckstein-II", 100, 0.10),
        ("eckstein-III", 50, 0.025),
        ("eckstein-IV", 25, 0.02),
        ("eckstein-IV", 20, 0.01),
        ("din18710-OGL3", None, 0.015),
        ("din18710-OGL4", 100, 0.005),
        ("din18710-OGL5", None, 0.0005),
        ("din18710-OGL0", None, 1.0),
        ("custom:12mm:rmse", None, 0.012),
    ],
)
def test_thresholds(name, denominator, threshold):
    assert Spec.parse(name).threshold_for(denominator) == pytest.approx(threshold)
    s = SolveSettings.from_values(scale=None if denominator is None else f"1:{denominator}", spec=name)
    assert s.tolerance_m() == pytest.approx(threshold)


def test_din_threshold_is_the_upper_bound_of_each_class():
    uppers = [hi for _, hi in DIN18710_CLASSES.values()]
    lowers = [lo for lo, _ in DIN18710_CLASSES.values()]
    assert uppers[1:] == lowers[:-1]  # the classes tile the axis: each lower bound is the next one's upper
    for name, (_, hi) in DIN18710_CLASSES.items():
        assert Spec.parse(f"din18710-{name}").threshold_for(None) == hi


@pytest.mark.parametrize(
    "name, scale, needle",
    [
        ("eckstein-IV", "1:100", "not at 1:100"),
        ("eckstein-III", "1:20", "not at 1:20"),
        ("eckstein-I", "1:50", "not at 1:50"),
        ("eckstein-III", None, "give the drawing scale"),
    ],
)
def test_eckstein_stage_contradicting_the_scale_is_refused(name, scale, needle):
    with pytest.raises(SettingsError) as info:
        SolveSettings.from_values(scale=scale, spec=name)
    msg = str(info.value)
    assert needle in msg and name in msg and "\n" not in msg


def test_named_spec_with_a_tolerance_rule_is_refused():
    with pytest.raises(SettingsError, match="--tolerance 12mm"):
        SolveSettings.from_values(scale="1:50", tolerance="12mm", spec="eckstein-III")
    assert SolveSettings.from_values(scale="1:50", tolerance="egr", spec="eckstein-III").tolerance_m() == 0.025
    assert SolveSettings.from_values(tolerance="12mm", spec="egr").tolerance_m() == pytest.approx(0.012)


def test_settings_take_the_text_and_keep_the_spec():
    s = SolveSettings(scale="1:50", spec="eckstein-III")  # type: ignore[arg-type]
    assert isinstance(s.spec, Spec) and s.spec.name == "eckstein-III"
    assert SolveSettings().spec == Spec() and SolveSettings().spec.is_default
    assert dataclasses.asdict(s)["spec"]["level"] == "III"  # the batch's state key sees it


# ---------------------------------------------------------------------------- statistics
def test_statistics_against_independent_formulas():
    rng = np.random.default_rng(3)
    v = rng.normal(0.0, [0.004, 0.002], size=(40, 2))
    r = np.linalg.norm(v, axis=1)
    assert statistic_value(Statistic.MAX, v) == pytest.approx(r.max())
    assert statistic_value(Statistic.RMSE, v) == pytest.approx(np.sqrt(np.mean(r**2)))
    assert statistic_value(Statistic.SIGMA, v) == pytest.approx(
        max(np.std(v[:, 0], mean=0.0), np.std(v[:, 1], mean=0.0))
    )
    assert statistic_value(Statistic.CIRCULAR95, v) == pytest.approx(1.7308 * np.sqrt(np.mean(r**2)))
    assert statistic_value(Statistic.RMSE, np.zeros((0, 2))) is None


def test_circular95_covers_about_95_percent_of_circular_errors():
    rng = np.random.default_rng(7)
    v = rng.normal(0.0, 0.003, size=(20000, 2))
    c95 = statistic_value(Statistic.CIRCULAR95, v)
    assert np.mean(np.linalg.norm(v, axis=1) <= c95) == pytest.approx(0.95, abs=0.01)


# ---------------------------------------------------------------------------- judge
def _v(n, size=0.004, seed=0):
    return np.random.default_rng(seed).normal(0.0, size / np.sqrt(2), size=(n, 2))


def test_named_spec_needs_three_check_points():
    spec = Spec.parse("din18710-OGL3")
    for n in range(MIN_CHECK):
        j = judge(spec, 0.015, control=_v(8), check=_v(n))
        assert j.verdict == "not verifiable" and j.n_check == n
        assert any("not verifiable" in w for w in j.warnings)
        assert j.points_used == ("check" if n else "control")
    j = judge(spec, 0.015, control=_v(8), check=_v(3))
    assert j.verdict == "pass" and any("only 3 check points" in w for w in j.warnings)
    j = judge(spec, 0.015, control=_v(8), check=_v(5))
    assert j.verdict == "pass" and not j.warnings


def test_named_spec_passes_and_fails_on_its_statistic_of_the_check_points():
    check = np.array([[0.0, 0.02], [0.0, -0.02], [0.001, 0.0], [0.0, 0.001], [0.001, 0.001]])
    control = np.full((8, 2), 0.5)  # huge: a named specification does not look at them
    rmse = statistic_value(Statistic.RMSE, check)
    assert rmse is not None
    assert judge(Spec.parse("custom:20mm:rmse"), 0.02, control=control, check=check).verdict == "pass"
    assert judge(Spec.parse("custom:12mm:rmse"), 0.012, control=control, check=check).verdict == "fail"
    assert judge(Spec.parse("custom:19mm:max"), 0.019, control=control, check=check).verdict == "fail"  # 20 mm point
    j = judge(Spec.parse("custom:20mm:rmse"), 0.02, control=control, check=check)
    assert j.value_m == pytest.approx(rmse) and j.points_used == "check"
    assert "radial RMSE of the check points" in j.text("custom") and "within 20 mm" in j.text("custom")


def test_default_spec_keeps_the_every_point_rule():
    spec = Spec()
    control, check = _v(8, 0.002), _v(2, 0.002)
    worst = max(np.linalg.norm(np.vstack([control, check]), axis=1))
    assert judge(spec, worst, control=control, check=check).verdict == "pass"
    assert judge(spec, worst * 0.999, control=control, check=check).verdict == "fail"
    assert judge(spec, worst, control=control, check=check, planar_m=[worst * 1.01]).verdict == "fail"
    j = judge(spec, 0.01, control=control, check=check)
    assert j.points_used == "all" and not j.warnings and j.notes  # two checks: said, not a new warning
    assert judge(spec, None, control=control, check=check).verdict == "none"


def test_planar_offset_fails_a_named_spec():
    j = judge(Spec.parse("eckstein-III"), 0.025, control=_v(8), check=_v(6), planar_m=[0.03])
    assert j.verdict == "fail" and any("off the facade plane" in n for n in j.notes)


def test_control_precision_warning_above_a_third_of_the_threshold():
    spec = Spec.parse("custom:9mm:rmse")
    stated = [("A", 0.002, True), ("B", 0.0031, True)]
    j = judge(spec, 0.009, control=_v(2), check=_v(6), control_sigma=stated)
    assert any("control point B's stated sigma of 3.1 mm" in w for w in j.warnings)
    j = judge(spec, 0.009, control=_v(2), check=_v(6), control_sigma=[("A", 0.003, True)])
    assert not any("control precision" in w for w in j.warnings)  # exactly a third is enough
    j = judge(Spec(), 0.006, control=_v(2), check=_v(6), control_sigma=[("A", 0.003, False)])
    assert any("the default control sigma" in w for w in j.warnings)  # the default spec too


# ---------------------------------------------------------------------------- through solve
def _scene(n_check: int, noise_px: float = 0.3, sigma_m=None):
    cam = make_camera(2000, 1500, 1800.0, cx=1000.0, cy=750.0)
    shot = SyntheticShot.look_at(cam, C=(5.0, 4.0, 14.0), target=(5.0, 4.0))
    XY = np.array([[x, y] for y in np.linspace(1, 7, 4) for x in np.linspace(1, 9, 4)])
    roles = ["check" if k < n_check else "control" for k in range(len(XY))]
    rows = make_points(shot, XY, roles, noise_px=noise_px, seed=2)
    pts = PointSet(
        [ControlPoint(r["id"], r["x_px"], r["y_px"], r["X"], r["Y"], role=r["role"], sigma_m=sigma_m) for r in rows]
    )
    return pts, cam


def test_solve_judges_by_the_settings_spec():
    pts, cam = _scene(6)
    sol = solve(pts, cam, (2000, 1500), SolveSettings.from_values(scale="1:50", spec="eckstein-III"))
    check = np.array([r.residual for r in sol.results_of("check")])
    assert sol.tolerance_m == 0.025 and sol.verdict == "pass"
    assert sol.judgement.value_m == pytest.approx(np.linalg.norm(check, axis=1).max())
    tight = solve(pts, cam, (2000, 1500), SolveSettings.from_values(spec="custom:0.01mm:rmse"))
    assert tight.verdict == "fail"
    assert all(r.verdict == "none" for r in tight.results)  # an RMSE says nothing of one point


def test_solve_with_two_check_points_is_not_verifiable():
    pts, cam = _scene(2)
    sol = solve(pts, cam, (2000, 1500), SolveSettings.from_values(scale="1:50", spec="din18710-OGL3"))
    assert sol.verdict == "not verifiable"
    default = solve(pts, cam, (2000, 1500), SolveSettings.from_values(scale="1:50"))
    norms = [r.residual_m for r in default.results if r.role != "dropped"]
    assert default.verdict == ("pass" if max(norms) <= 0.01 else "fail")  # today's rule, unchanged


def test_solve_warns_when_the_stated_control_sigma_is_too_large():
    pts, cam = _scene(6, sigma_m=0.004)
    sol = solve(pts, cam, (2000, 1500), SolveSettings.from_values(spec="din18710-OGL4"))  # 5 mm: a third 1.7 mm
    assert any("control precision" in w and "4 mm" in w for w in sol.judgement.warnings)
    ok = solve(pts, cam, (2000, 1500), SolveSettings.from_values(spec="din18710-OGL3"))  # 15 mm: a third 5 mm
    assert not any("control precision" in w for w in ok.judgement.warnings)
