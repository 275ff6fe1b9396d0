"""rectify.resample.general: the resampling of surfaces without a 3 x 3 asks the surface per
pixel; on a plane (seen through the protocol only) it agrees with the plane's fused maps."""

from __future__ import annotations

import numpy as np
import pytest

from rectify import synthetic
from rectify.grid import OutputGrid
from rectify.homography import ProjectiveTransform
from rectify.resample.general import SurfaceResampler, resampler_for
from rectify.resample.resampler import Resampler
from rectify.surface import PlaneSurface


class ProtocolOnly:
    """A plane seen only through the Surface protocol (no ``photo_homography``)."""

    kind = "plane-protocol"

    def __init__(self, plane: PlaneSurface):
        self.plane = plane

    def to_photo(self, XY):
        return self.plane.to_photo(XY)

    def visible(self, XY):
        return self.plane.visible(XY)


@pytest.fixture(scope="module")
def scene():
    tex, shot = synthetic.oblique_scene(yaw_deg=30, width_m=4, height_m=3, image_size=(640, 480), distortion="strong")
    photo = shot.render(tex, supersample=1)
    plane = PlaneSurface(ProjectiveTransform(shot.homography_px_to_m()))
    grid = OutputGrid.from_extent(-0.5, -0.5, 4.5, 3.5, 2 / tex.px_per_m)
    return photo, shot.camera, plane, grid


def test_resampler_for_picks_the_path():
    tex, shot = synthetic.oblique_scene(yaw_deg=10, width_m=2, height_m=2, image_size=(160, 120))
    photo = np.zeros((120, 160), np.uint8)
    plane = PlaneSurface(ProjectiveTransform(shot.homography_px_to_m()))
    grid = OutputGrid.from_extent(0, 0, 2, 2, 0.05)
    assert type(resampler_for(photo, shot.camera, plane, grid)) is Resampler
    assert type(resampler_for(photo, shot.camera, ProtocolOnly(plane), grid)) is SurfaceResampler


def test_same_maps_mask_and_pixels_as_the_plane(scene):
    photo, cam, plane, grid = scene
    fast = Resampler(photo, cam, plane, grid, "linear", antialias="off", map_tolerance=0.0)
    general = SurfaceResampler(photo, cam, ProtocolOnly(plane), grid, "linear", antialias="off")
    colrow = np.column_stack([np.arange(grid.width) % grid.width, np.arange(grid.width) % grid.height]).astype(float)
    uv_f, ok_f = fast.source_points(colrow)
    uv_g, ok_g = general.source_points(colrow)
    assert (ok_f == ok_g).all() and np.allclose(uv_f[ok_f], uv_g[ok_g], atol=1e-9)
    a, va = fast.empty_output()
    fast.fill(a, va, 128)
    b, vb = general.empty_output()
    general.fill(b, vb, 128)
    assert (va != vb).mean() < 1e-3  # the photo edge decided within float32 rounding
    both = va & vb
    assert np.abs(a[both].astype(int) - b[both].astype(int)).max() <= 1
    assert general.node_spacing(0, 0, 128, 128) == (1, 0.0)
