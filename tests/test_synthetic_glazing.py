"""The glazed facade of rectify.synthetic.glazing: its truth is the projected circle centre,
its backgrounds are where stated, its hidden targets are hidden."""

from __future__ import annotations

import numpy as np
import pytest

from rectify.errors import SettingsError
from rectify.synthetic import facade_texture
from rectify.synthetic.glazing import BACKGROUNDS, GLASS_BGR, glazed_scene, glazed_texture, photograph
from rectify.synthetic.targets import with_circles
from rectify.targets.circle import centre_image, fit_conic


@pytest.fixture(scope="module")
def scene():
    return glazed_scene(seed=0, radius_m=0.12, image_size=(800, 600))


def test_truth_is_the_projected_centre_not_the_ellipse_centre(scene):
    """The imaged rim of an oblique target: its ellipse centre is off the truth, the pole of
    the facade's horizon is on it (so the truth is the image of the circle's centre)."""
    sh = scene.shot
    k = scene.ids.index("R05")  # a target at the far side of the oblique view
    a = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    rim = scene.XY[k] + scene.radius_m * np.stack([np.cos(a), np.sin(a)], 1)
    uu, _ = sh.project_undistorted(rim)
    C = fit_conic(uu)
    horizon = np.linalg.inv(sh.homography_m_to_px()).T @ [0.0, 0.0, 1.0]
    truth_u, _ = sh.project_undistorted(scene.XY[k : k + 1])
    assert np.hypot(*(centre_image(C, horizon) - truth_u[0])) < 1e-6
    assert np.hypot(*(centre_image(C, None) - truth_u[0])) > 0.005
    assert np.allclose(sh.camera.distort(truth_u), scene.uv[k : k + 1], atol=1e-9)


def test_backgrounds_hidden_targets_and_photo(scene):
    assert {scene.background[i] for i in scene.visible()} == set(BACKGROUNDS)
    assert [i for i in scene.ids if i not in scene.visible()] == ["H1", "H2", "H3"]
    w, h = scene.shot.camera.width, scene.shot.camera.height
    u, v = scene.uv[scene.ids.index("H3")]
    assert not (0 <= u < w and 0 <= v < h)  # out of frame
    for i in scene.visible():
        u, v = scene.uv[scene.ids.index(i)]
        assert 20 < u < w - 20 and 20 < v < h - 20, i
    assert scene.image.shape == (h, w, 3) and scene.image.dtype == np.uint8
    assert len(scene.distractors) >= 6


def test_dark_glass_around_the_target():
    r = 0.12
    tex = glazed_texture({"A": (3.0, 4.0, "dark glass", True), "B": (4.98, 4.2, "half on glass", False)}, r)
    X, Y = 3.0 + 3.0 * r, 4.0  # on the pane, beyond the ring
    c, row = tex.xy_to_px([[X, Y]])[0].round().astype(int)
    assert np.abs(tex.image[row, c].astype(float) - GLASS_BGR).max() < 10
    # half on glass (between two of the facade's windows): plaster left of the centre, glass right
    left = tex.image[tuple(tex.xy_to_px([[4.98 - 3.0 * r, 4.2]])[0].round().astype(int)[::-1])].astype(float)
    right = tex.image[tuple(tex.xy_to_px([[4.98 + 3.0 * r, 4.2]])[0].round().astype(int)[::-1])].astype(float)
    assert left.mean() > 120 and right.mean() < 60


def test_photograph_blurs_adds_noise_and_quantises(scene):
    tex = facade_texture(12.0, 8.0, 60.0, targets={}, labels=False)
    clean = photograph(scene.shot, tex, blur_px=0.0, noise=0.0, jpeg=0)
    rough = photograph(scene.shot, tex, blur_px=1.0, noise=2.0, jpeg=80, seed=1)
    diff = rough.astype(float) - clean
    assert 1.0 < diff.std() < 15.0
    assert np.array_equal(clean, scene.shot.render(tex))


def test_thin_ring_must_reach_beyond_the_disc():
    with pytest.raises(SettingsError, match="ring_ratio"):
        with_circles(facade_texture(4.0, 3.0, 50.0, targets={}), {"A": (2.0, 1.5)}, 0.1, ring_ratio=1.0)
