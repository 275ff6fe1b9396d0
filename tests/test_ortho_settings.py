"""OrthoSettings (``rectify ortho``'s options) is checked when it is made: each bad value
raises SettingsError naming the option, before any file is read."""

from __future__ import annotations

import dataclasses

import pytest

from rectify.errors import SettingsError
from rectify.ortho.settings import (
    FILL_GAP_MEMORY_BYTES,
    MAX_FILL_GAP_PX,
    ORTHO_FORMATS,
    OrthoSettings,
    OrthoSource,
    PlaneMode,
)
from rectify.settings import PointsFrame, RasterSettings, SolveSettings

GSD = RasterSettings(gsd_m=0.01, formats=ORTHO_FORMATS)


@pytest.mark.parametrize(
    "kwargs,option",
    [
        (dict(mesh="m.ply", cloud="c.las", plane_fit=True, raster=GSD), "--mesh FILE or --cloud FILE"),
        (dict(plane_fit=True, raster=GSD), "--mesh FILE or --cloud FILE"),
        (dict(mesh="m.ply", raster=GSD), "--plane P1,P2,P3, --plane-from-points or --plane-fit"),
        (dict(mesh="m.ply", plane_fit=True, plane_from_points=True, raster=GSD), "--plane-from-points or --plane-fit"),
        (dict(mesh="m.ply", plane="A,B,C", plane_fit=True, raster=GSD), "--plane P1,P2,P3"),
        (dict(mesh="m.ply", plane_mode="fit", plane_from_points=True, raster=GSD), "--plane-fit"),
        (dict(mesh="m.ply", plane_mode=PlaneMode.PLANE, raster=GSD), "--plane P1,P2,P3"),
        (dict(mesh="m.ply", plane="A,B,C", raster=GSD), "--plane A,B,C (point ids) need --points"),
        (dict(mesh="m.ply", plane_from_points=True, raster=GSD), "--plane-from-points"),
        (dict(mesh="m.ply", plane_fit=True, photo="p.jpg", points="p.csv", raster=GSD), "--photo colours a mesh"),
        (dict(cloud="c.las", plane_fit=True, photo="p.jpg", camera="c.json", points="p.csv", raster=GSD), "--photo"),
        (dict(mesh="m.ply", plane_fit=True), "--gsd METRES or --scale 1:N"),
        (dict(mesh="m.ply", plane_fit=True, raster=GSD, solve=SolveSettings(scale="1:50")), "--gsd METRES or --scale"),
        (dict(mesh="m.ply", plane_fit=True, raster=GSD, fill_gap_px=-1), "--fill-gap -1"),
        (dict(mesh="m.ply", plane_fit=True, raster=GSD, fill_gap_px=1.5), "--fill-gap 1.5"),
        (dict(mesh="m.ply", plane_fit=True, raster=GSD, points_frame="upside-down"), "--points-frame"),
        (dict(mesh="m.ply", plane_mode="sideways", raster=GSD), "plane mode"),
    ],
)
def test_a_bad_option_raises_at_construction_naming_it(kwargs, option):
    with pytest.raises(SettingsError) as err:
        OrthoSettings(**kwargs)
    assert option in str(err.value)


@pytest.mark.parametrize(
    "make,option",
    [
        (lambda: RasterSettings(gsd_m=-0.01, formats=ORTHO_FORMATS), "--gsd -0.01"),
        (lambda: RasterSettings(gsd_m=0.01, extent=(0, 0, "x", 1)), "extent"),
        (lambda: SolveSettings(scale="big"), "drawing scale 'big'"),
    ],
)
def test_the_composed_settings_check_theirs(make, option):
    with pytest.raises(SettingsError, match=option.replace("(", r"\(")):
        make()


def test_values_become_members_and_the_plane_mode_is_what_was_asked():
    s = OrthoSettings(cloud="c.las", plane="A,B,C", points="p.csv", points_frame="raw", raster=GSD)
    assert s.points_frame is PointsFrame.RAW and s.plane_mode is PlaneMode.PLANE
    assert s.source_kind is OrthoSource.CLOUD and s.source == "c.las" and s.gsd() == 0.01
    assert OrthoSettings(mesh="m.ply", plane_from_points=True, points="p.csv", raster=GSD).plane_mode is (
        PlaneMode.FROM_POINTS
    )
    fit = OrthoSettings(mesh="m.ply", plane_fit=True, solve=SolveSettings(scale="1:100"))
    assert fit.plane_mode is PlaneMode.FIT and fit.source_kind is OrthoSource.MESH
    assert fit.gsd() == pytest.approx(0.01)  # the design GSD of 1:100
    assert fit.raster.formats == ORTHO_FORMATS and dataclasses.replace(fit, fill_gap_px=0).plane_mode is PlaneMode.FIT


def test_a_frame_given_by_the_caller_needs_no_plane_option():
    s = OrthoSettings(mesh="m.ply", plane_mode="given", points="p.csv", raster=GSD, require_cover=False)
    assert s.plane_mode is PlaneMode.GIVEN


def test_the_fill_gap_is_bounded_by_the_memory_of_its_structuring_element():
    # (2 g + 1)^2 bytes: 15810 is the largest g within 1 GB; 20000 took 1.7 GB, 1e8 asked for 35.5 PiB
    assert (2 * MAX_FILL_GAP_PX + 1) ** 2 <= FILL_GAP_MEMORY_BYTES < (2 * MAX_FILL_GAP_PX + 3) ** 2
    assert OrthoSettings(cloud="c.las", plane_fit=True, raster=GSD, fill_gap_px=MAX_FILL_GAP_PX).fill_gap_px == 15810
    for gap in (MAX_FILL_GAP_PX + 1, 20000, 100_000_000):
        with pytest.raises(
            SettingsError,
            match=rf"--fill-gap {gap}: .* above the budget of 1 GB; give at most "
            r"--fill-gap 15810",
        ):
            OrthoSettings(cloud="c.las", plane_fit=True, raster=GSD, fill_gap_px=gap)


@pytest.mark.parametrize(
    "extent", [(0, 0, 1e300, 1), (0, 0, float("inf"), 1), (float("nan"), 0, 1, 1), (-2e7, 0, 1, 1)]
)
def test_an_extent_beyond_the_bound_of_facade_coordinates_is_refused(extent):
    raster = RasterSettings(gsd_m=0.01, extent=extent, formats=ORTHO_FORMATS)
    with pytest.raises(SettingsError, match=r"--extent .*within ±1e\+07 m"):
        OrthoSettings(cloud="c.las", plane_fit=True, raster=raster)
