"""rectify/model/preview.py: the oblique preview shows the textures where the walls are."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rectify.model.assemble import build_model
from rectify.model.preview import VIEWS, export_preview, render_preview, render_view, view_axes
from rectify.model.raster import GREY_BGR


@pytest.fixture(scope="module")
def model(box_model):
    return box_model[-1]


def _to_px(model, P, az, size, scale):
    """The renderer's projection, restated: orthographic, centred on the model's bounds."""
    W, H = size
    c, right, up = view_axes(az, 30.0)
    v = np.vstack([s.vertices for s in model.surfaces])
    p = np.column_stack([v @ right, v @ up])
    centre = (p.min(axis=0) + p.max(axis=0)) / 2
    P = np.asarray(P, float)
    return np.array([(P @ right - centre[0]) * scale + W / 2, (centre[1] - P @ up) * scale + H / 2 + 0.03 * H])


def test_views_show_walls_facing_them(model):
    size, scale = (800, 600), 40.0
    sw = render_view(model, VIEWS[0][1], size, scale=scale)
    ne = render_view(model, VIEWS[1][1], size, scale=scale)
    assert sw.shape == (600, 800, 3)
    # south wall centre (6, 0, 3) is textured (brick/plaster, not flat grey or white) from the SW
    for img, P, textured in (
        (sw, [6, 0, 1.5], True),
        (sw, [0, 4, 1.5], True),
        (ne, [12, 0.5, 3], False),
        (ne, [6, 8, 1.5], True),
    ):
        x, y = _to_px(model, P, VIEWS[0][1] if img is sw else VIEWS[1][1], size, scale)
        patch = img[int(y) - 4 : int(y) + 5, int(x) - 4 : int(x) + 5].reshape(-1, 3).astype(float)
        spread = patch.std(axis=0).max() + np.abs(patch.mean(axis=0)[2] - patch.mean(axis=0)[0])
        if textured:
            assert spread > 8, P  # brick or plaster: colour and texture
        else:  # the east wall's grey strip (X 0..1 m of the wall)
            g = np.array(GREY_BGR, float)
            assert np.abs(patch.mean(axis=0) / g - patch.mean(axis=0)[0] / g[0]).max() < 0.02, P
            assert patch.std(axis=0).max() < 2, P
    # the sky above the roof is white
    assert (sw[:10] == 255).all()


def test_preview_png(model, tmp_path):
    img = render_preview(model, width=1200)
    assert img.shape[1] == 1200 and 240 <= img.shape[0] <= 1200
    path = tmp_path / "model.preview.png"
    assert export_preview(model, path, width=1200) == [str(path)]
    back = cv2.imread(str(path))
    np.testing.assert_array_equal(back, img)  # PNG is lossless; rendering deterministic
    # both panels have content
    left, right = img[:, :600], img[:, 600:]
    assert (left < 250).any(axis=2).mean() > 0.2 and (right < 250).any(axis=2).mean() > 0.2


def test_depth_buffer_shows_a_gable_above_the_roof():
    """From the north-east a gable rising above the flat roof hides the roof behind it
    (a painter's sort by centroid would paint the roof over it)."""
    from rectify.model.building import Building

    gable = [[0, 0], [8, 0], [8, 6], [4, 9], [0, 6]]
    t = {"footprint": [[0, 0], [12, 0], [12, 8], [0, 8]], "height": 6.0, "wall": [{"edge": [1, 2], "outline": gable}]}
    m = build_model(Building.from_table(t, set(), "g.toml"), {})
    size, scale = (800, 600), 40.0
    img = render_view(m, VIEWS[1][1], size, scale=scale)
    x, y = _to_px(m, [12, 4, 8], VIEWS[1][1], size, scale)  # inside the gable triangle
    wall = np.array(GREY_BGR) * 0.78  # the east wall faces away from the light
    assert np.abs(img[int(round(y)), int(round(x))] - wall).max() <= 2
    x, y = _to_px(m, [6, 4, 6], VIEWS[1][1], size, scale)  # the roof, in front of nothing
    assert img[int(round(y)), int(round(x))][0] > wall[0] + 10
