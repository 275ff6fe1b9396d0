"""The cylinder and cone fits (rectify.spatial.developable) against surveyed points of known surfaces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rectify.errors import DegenerateError
from rectify.spatial.developable import MIN_POINTS, fit_revolution


def survey(rng, n=14, radius=3.0, slope=0.0, tilt_deg=0.0, noise=0.002, arc_deg=120.0, height=6.0):
    """(n, 3) E, N, H points on a surface of revolution about an axis through (100, 200, 50),
    tilted by ``tilt_deg`` towards east, over ``arc_deg`` and ``height``; noise in metres."""
    t = math.radians(tilt_deg)
    a = np.array([math.sin(t), 0.0, math.cos(t)])
    e1 = np.array([math.cos(t), 0.0, -math.sin(t)])
    e2 = np.cross(a, e1)
    th = rng.uniform(-math.radians(arc_deg) / 2, math.radians(arc_deg) / 2, n) - math.pi / 2
    h = rng.uniform(0.0, height, n)
    rho = radius + slope * h
    P = (
        np.array([100.0, 200.0, 50.0])
        + h[:, None] * a
        + rho[:, None] * (np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2)
    )
    return P + rng.normal(0.0, noise, P.shape), a


def test_cylinder_radius_axis_and_sigma0_from_noisy_points():
    rng = np.random.default_rng(1)
    P, _ = survey(rng, n=20)
    fit = fit_revolution(P, kind="cylinder")
    assert fit.axis_mode == "vertical"  # a vertical tower: the tilt is not significant
    assert abs(fit.r0 - 3.0) < 0.01
    assert np.hypot(*(fit.axis_point[:2] - [100.0, 200.0])) < 0.01
    # noise 2 mm in each of E, N, H: about 2 mm along the normal
    assert 0.001 < fit.sigma0_m < 0.0035
    assert fit.redundancy == 20 - 3
    assert fit.covariance.shape == (3, 3) and fit.sigma("r0") < 0.01
    assert np.allclose(fit.distances_m, fit.distance(P))
    d = fit.to_dict()
    assert d["type"] == "cylinder" and len(d["points"]) == 20 and d["rms_from_surface_m"] < 0.004


def test_radius_error_is_within_a_few_sigma():
    """The reported sigma of the radius says how far the radius is from the truth: with r = 7 the
    standardised errors follow Student's t with 7 degrees of freedom (RMS 1.18)."""
    errs, sig = [], []
    for seed in range(100):
        P, _ = survey(np.random.default_rng(seed), n=10, noise=0.003)
        fit = fit_revolution(P, kind="cylinder", axis="vertical")
        errs.append(fit.r0 - 3.0)
        sig.append(fit.sigma("r0"))
    z = np.array(errs) / np.array(sig)
    assert 0.8 < np.sqrt(np.mean(z**2)) < 1.6


def test_a_tilted_axis_is_fitted_when_significant():
    P, a = survey(np.random.default_rng(2), n=20, tilt_deg=3.0, noise=0.001)
    fit = fit_revolution(P, kind="cylinder")
    assert fit.axis_mode == "free" and "significant" in fit.notes[0]
    assert math.degrees(math.acos(min(1.0, fit.axis @ a))) < 0.2
    assert abs(fit.tilt_deg - 3.0) < 0.2
    assert abs(fit.r0 - 3.0) < 0.005
    vertical = fit_revolution(P, kind="cylinder", axis="vertical")
    assert vertical.sigma0_m > 5 * fit.sigma0_m  # the wrong axis does not fit


def test_cone_apex_and_half_angle():
    P, _ = survey(np.random.default_rng(3), n=16, radius=2.5, slope=-0.25, noise=0.001)
    fit = fit_revolution(P, kind="cone")
    assert abs(fit.half_angle_deg - math.degrees(math.atan(0.25))) < 0.2
    assert np.linalg.norm(fit.apex - [100.0, 200.0, 60.0]) < 0.05  # r = 0 at 10 m above the foot
    d = fit.to_dict()
    assert d["type"] == "cone" and d["apex_enh_m"] is not None and d["half_angle_deg"] > 0


@pytest.mark.parametrize("kind", ["cylinder", "cone"])
def test_too_few_points_name_them(kind):
    P, _ = survey(np.random.default_rng(4), n=MIN_POINTS[kind] - 1)
    ids = [f"P{i}" for i in range(len(P))]
    with pytest.raises(DegenerateError, match=f"a {kind} needs at least {MIN_POINTS[kind]}.*P0"):
        fit_revolution(P, ids, kind=kind, source="pts.csv")


def test_points_on_one_line_are_refused():
    P = np.array([[0.0, 0.0, z] for z in range(6)]) + [100.0, 200.0, 50.0]
    with pytest.raises(DegenerateError, match="lie on one line"):
        fit_revolution(P, [f"L{i}" for i in range(6)], kind="cylinder")


def test_points_on_a_plane_are_no_cylinder():
    rng = np.random.default_rng(5)
    P = np.column_stack([rng.uniform(0, 8, 12), np.full(12, 3.0) + rng.normal(0, 1e-4, 12), rng.uniform(0, 6, 12)])
    with pytest.raises(DegenerateError, match="plane"):
        fit_revolution(P, kind="cylinder", axis="vertical")
