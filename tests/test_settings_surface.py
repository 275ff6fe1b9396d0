"""rectify.settings.SurfaceSettings: the choices of a facade that is not one plane."""

from __future__ import annotations

import pytest

from rectify.errors import SettingsError
from rectify.settings import AxisMode, SurfaceKind, SurfaceSettings


def test_defaults_and_text_values():
    s = SurfaceSettings()
    assert s.kind is SurfaceKind.PLANE and s.axis is AxisMode.AUTO and not s.developable
    c = SurfaceSettings(kind="cone", axis="vertical", zero="T1", max_incidence_deg=60)
    assert c.kind is SurfaceKind.CONE and c.developable and c.max_incidence_deg == 60.0


def test_zero_is_a_point_or_an_azimuth():
    assert SurfaceSettings(kind="cylinder").zero_azimuth_deg(["A"]) == 0.0
    assert SurfaceSettings(kind="cylinder", zero="A").zero_azimuth_deg(["A"]) is None
    assert SurfaceSettings(kind="cylinder", zero="-45").zero_azimuth_deg(["A"]) == -45.0
    assert SurfaceSettings(kind="cylinder", zero=90).zero_azimuth_deg(["A"]) == 90.0
    with pytest.raises(SettingsError, match="--zero 'B'.*not a control point id"):
        SurfaceSettings(kind="cylinder", zero="B").zero_azimuth_deg(["A"])


@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"kind": "sphere"}, "--surface 'sphere'"),
        ({"axis": "tilted"}, "--axis 'tilted'"),
        ({"max_incidence_deg": 90.0}, "--max-incidence 90.0"),
        ({"max_incidence_deg": True}, "--max-incidence True"),
        ({"zero": True}, "--zero True"),
    ],
)
def test_bad_values_name_the_option(kw, needle):
    with pytest.raises(SettingsError) as exc:
        SurfaceSettings(**kw)
    assert needle in str(exc.value)
