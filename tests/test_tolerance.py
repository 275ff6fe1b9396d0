"""Tests for rectify.tolerance: the paper's numbers (eqs. 12-14, case studies), the look
angle GSD of reference 001, parsing, and the verdict rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rectify.errors import PointsError, SettingsError
from rectify.tolerance import (
    ToleranceRule,
    design_gsd_m,
    focal_px,
    graphical_error_m,
    gsd_from_extent_m,
    gsd_look_angle_m,
    gsd_m,
    max_distance_m,
    max_range_look_angle_m,
    parse_scale,
    parse_tolerance,
    plan,
    verdict,
)


@pytest.mark.parametrize("text", ["1:50", "1/50", "50", " 1 : 50 ", "1:50.0", 50, 50.0])
def test_parse_scale(text):
    assert parse_scale(text) == 50.0


@pytest.mark.parametrize("text", ["2:100", "1:0", "0", "-50", "fifty", "", "1:", "1:50:2", "0.5", True])
def test_parse_scale_refuses(text):
    with pytest.raises(SettingsError, match="scale"):
        parse_scale(text)


def test_parse_scale_upper_bound():
    """The same bound for --scale and a report's scale.denominator: 1:1,000,000 and no further."""
    assert parse_scale("1:1000000") == 1e6
    for text in ("1:1000001", 1e9, 1e300, "1:" + "9" * 400, "1:" + "9" * 5000, 10**5000):
        with pytest.raises(SettingsError, match=r"beyond 1:1,000,000") as err:
            parse_scale(text)
        assert len(str(err.value)) < 200  # a 5000-digit value is shown by its start


def test_paper_case_1_scale_rules():
    # 1:50 -> E_GR = 0.2 mm x 50 = 10 mm, design GSD 5 mm, tolerance 2.5 x GSD = 12.5 mm
    assert graphical_error_m("1:50") == pytest.approx(0.010)
    assert design_gsd_m("1:50") == pytest.approx(0.005)
    rule = parse_tolerance("2.5gsd")
    assert rule.tolerance_m(gsd_m=design_gsd_m(50)) == pytest.approx(0.0125)
    assert rule.describe(gsd_m=0.005) == "2.5 x GSD = 12.5 mm"
    # Pentax K-x of Table 1, f = 2860 px: eq. 14 gives the farthest station
    assert max_distance_m(0.005, 2860) == pytest.approx(14.3)
    assert graphical_error_m(50, 0.1) == pytest.approx(0.005)


def test_paper_case_2_extent_check():
    # 1:100 -> E_GR 20 mm; the 27 m facade over the P20 Pro's 7296 px -> 3.7 mm GSD
    assert graphical_error_m("1:100") == pytest.approx(0.020)
    g = gsd_from_extent_m(27.0, 7296)
    assert g == pytest.approx(0.0037, abs=0.00005)
    assert g < design_gsd_m("1:100")


def test_graphical_error_range():
    for bad in (0.01, 0.6, -0.2, float("nan")):
        with pytest.raises(SettingsError, match="graphical error"):
            graphical_error_m(50, bad)
    assert graphical_error_m(50, 0.05) == pytest.approx(0.0025)


@pytest.mark.parametrize(
    "text, kind, factor, value",
    [
        ("2.5gsd", "gsd", 2.5, None),
        ("2.5 x GSD", "gsd", 2.5, None),
        ("2.5*gsd", "gsd", 2.5, None),
        ("gsd", "gsd", 1.0, None),
        ("egr", "egr", 1.0, None),
        ("E_GR", "egr", 1.0, None),
        ("1.5egr", "egr", 1.5, None),
        ("0.012", "length", 1.0, 0.012),
        ("12mm", "length", 1.0, 0.012),
        ("1.2cm", "length", 1.0, 0.012),
        ("0.012m", "length", 1.0, 0.012),
        ("12 mm", "length", 1.0, 0.012),
    ],
)
def test_tolerance_rule_parse(text, kind, factor, value):
    r = ToleranceRule.parse(text)
    assert r.kind == kind and r.factor == pytest.approx(factor)
    if value is not None:
        assert r.value_m == pytest.approx(value)
        assert r.tolerance_m() == pytest.approx(value)


@pytest.mark.parametrize("text", ["", "mm", "abc", "2.5 px", "-3mm", "12", "0gsd", "2.5gsdx"])
def test_tolerance_rule_refuses(text):
    with pytest.raises(SettingsError):
        ToleranceRule.parse(text)


def test_tolerance_rule_needs_its_quantity():
    with pytest.raises(SettingsError, match="needs the GSD"):
        parse_tolerance("2.5gsd").tolerance_m(egr_m=0.01)
    with pytest.raises(SettingsError, match="needs the E_GR"):
        parse_tolerance("egr").tolerance_m(gsd_m=0.005)
    assert parse_tolerance("egr").tolerance_m(egr_m=0.01) == pytest.approx(0.01)
    assert parse_tolerance("egr").describe(egr_m=0.01) == "E_GR = 10.0 mm"
    assert parse_tolerance("2.5gsd").describe() == "2.5 x GSD"
    assert parse_tolerance("12mm").describe() == "12.0 mm"


def test_verdict_rule():
    v = verdict([0.004, 0.0125, 0.0126], 0.0125, ids=["A", "B", "C"], roles=["control", "control", "check"])
    assert list(v.passed) == [True, True, False]  # equal to the tolerance passes
    assert v.overall == "fail" and v.failed_ids == ("C",)
    assert v.worst == ("C", pytest.approx(0.0126))
    assert "C (check, 12.6 mm)" in v.describe()
    ok = verdict(np.array([0.001, 0.002]), 0.01)
    assert ok.overall == "pass" and ok.describe().startswith("pass: all 2 points within 10.0 mm")
    with pytest.raises(PointsError, match="no residuals"):
        verdict([], 0.01)
    with pytest.raises(PointsError, match="B"):
        verdict([0.001, float("nan")], 0.01, ids=["A", "B"])
    with pytest.raises(SettingsError, match="tolerance"):
        verdict([0.001], 0.0)


def test_gsd_and_distance_are_inverse():
    assert gsd_m(14.3, 2860) == pytest.approx(0.005)
    # focal length from mm: 18 mm / 0.00549 mm (Pentax K-x nominal) = 3279 px
    assert focal_px(focal_mm=18, pixel_size_mm=0.00549) == pytest.approx(3278.69, rel=1e-5)
    assert gsd_m(10, focal_mm=18, pixel_size_mm=0.00549) == pytest.approx(10 * 0.00549 / 18)
    assert max_distance_m(0.005, focal_mm=3.95, pixel_size_mm=0.001) == pytest.approx(19.75)
    with pytest.raises(SettingsError, match="disagrees"):
        focal_px(2860, focal_mm=18, pixel_size_mm=0.00549)
    with pytest.raises(SettingsError, match="both"):
        focal_px(focal_mm=18)
    with pytest.raises(SettingsError, match="focal length is needed"):
        gsd_m(10)


@given(d=st.floats(0.5, 500), f=st.floats(100, 20000), theta=st.floats(-80, 80))
def test_planning_round_trips(d, f, theta):
    g = gsd_look_angle_m(d, f, theta)
    assert g == pytest.approx(d / (f * math.cos(math.radians(theta))))
    assert max_range_look_angle_m(g, f, theta) == pytest.approx(d)
    assert max_distance_m(gsd_m(d, f), f) == pytest.approx(d)


def test_look_angle_gsd_matches_a_projected_pixel():
    """Reference 001 eq. 3 against geometry: a pixel at the image centre of a camera at
    range R whose axis makes angle theta with the facade normal covers R / (f cos theta)."""
    f, R, theta = 3000.0, 20.0, 35.0
    t = math.radians(theta)
    # camera on the normal plane, looking at the facade origin; facade is the line z = 0
    C = np.array([R * math.sin(t), R * math.cos(t)])  # (x along facade, z out of facade)
    axis = -C / R
    right = np.array([axis[1], -axis[0]])  # perpendicular image direction

    def hit(px):  # ray through image offset px
        d = axis + (px / f) * right
        s = -C[1] / d[1]
        return C[0] + s * d[0]

    footprint = abs(hit(0.5) - hit(-0.5))
    assert footprint == pytest.approx(gsd_look_angle_m(R, f, theta), rel=1e-6)
    with pytest.raises(SettingsError, match="look angle"):
        gsd_look_angle_m(R, f, 90)


def test_plan():
    p = plan(2860, "1:50")
    assert p["graphical_error_m"] == pytest.approx(0.010)
    assert p["design_gsd_m"] == pytest.approx(0.005)
    assert p["max_distance_m"] == pytest.approx(14.3)
    assert "max_range_m" not in p
    q = plan(None, 50, 0.2, look_angle_deg=30, focal_mm=18, pixel_size_mm=0.00549)
    f = 18 / 0.00549
    assert q["f_px"] == pytest.approx(f)
    assert q["max_range_m"] == pytest.approx(f * 0.005 * math.cos(math.radians(30)))
    assert q["max_standoff_m"] == pytest.approx(q["max_range_m"] * math.cos(math.radians(30)))
    # at that range and look angle the GSD is exactly the design GSD
    assert gsd_look_angle_m(q["max_range_m"], f, 30) == pytest.approx(q["design_gsd_m"])
