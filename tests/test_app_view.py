"""rectify.app.view: the overview's zoom and pan, its window and the click mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rectify.app import view as vw

SIZE = (7728, 5152)  # a 40 MP photo


def test_zoom_one_is_the_whole_photo_and_junk_is_too():
    assert vw.window(None, SIZE) == (0, 0, *SIZE)
    assert vw.window({"zoom": 1, "cx": 10, "cy": 10}, SIZE) == (0, 0, *SIZE)
    for junk in ({"zoom": 3, "cx": 1, "cy": 1}, {"zoom": 4, "cx": float("nan"), "cy": 1}, {"zoom": 4}, "x", 7):
        assert vw.checked_view(junk, SIZE) == vw.full_view(SIZE), junk


@given(
    zoom=st.sampled_from(vw.ZOOMS),
    cx=st.floats(-1e4, 2e4, allow_nan=False),
    cy=st.floats(-1e4, 2e4, allow_nan=False),
    w=st.integers(1, 9000),
    h=st.integers(1, 9000),
)
@settings(max_examples=300, deadline=None)
def test_the_window_has_its_size_stays_inside_and_holds_its_centre(zoom, cx, cy, w, h):
    x0, y0, ww, hh = vw.window({"zoom": zoom, "cx": cx, "cy": cy}, (w, h))
    assert (ww, hh) == (max(1, math.ceil(w / zoom)), max(1, math.ceil(h / zoom)))
    assert 0 <= x0 and x0 + ww <= w and 0 <= y0 and y0 + hh <= h
    c = vw.checked_view({"zoom": zoom, "cx": cx, "cy": cy}, (w, h))
    assert x0 - 0.5 <= c["cx"] <= x0 + ww - 0.5 and y0 - 0.5 <= c["cy"] <= y0 + hh - 0.5  # in view


@given(
    zoom=st.sampled_from(vw.ZOOMS),
    u=st.floats(0, SIZE[0] - 1),
    v=st.floats(0, SIZE[1] - 1),
    shown_w=st.integers(300, 900),
)
@settings(max_examples=300, deadline=None)
def test_a_click_on_the_css_pixel_over_a_photo_pixel_maps_back_to_it_within_half_a_shown_pixel(zoom, u, v, shown_w):
    view = vw.zoomed(None, zoom, SIZE, (u, v))
    win = vw.window(view, SIZE)
    shown = (shown_w, shown_w * win[3] / win[2])
    d = vw.photo_to_view([u, v], shown, win)[0]
    assert np.allclose(vw.view_to_photo(d, shown, win)[0], (u, v), atol=1e-6)  # exact inverse
    clicked = np.floor(d + 0.5)  # the CSS pixel a person clicks
    back = vw.view_to_photo(clicked, shown, win)[0]
    scale = np.array([win[2] / shown[0], win[3] / shown[1]])  # photo px per CSS px
    assert np.all(np.abs(back - (u, v)) <= 0.5 * scale + 1e-9)


def test_follow_keeps_a_box_in_view_and_leaves_a_view_that_holds_it():
    view = vw.zoomed(None, 8, SIZE, (1000, 1000))
    x0, y0, w, h = vw.window(view, SIZE)
    inside = (x0 + 10, y0 + 10, x0 + 50, y0 + 50)
    assert vw.follow(view, inside, SIZE) == view
    far = (6000, 4000, 6040, 4040)
    moved = vw.window(vw.follow(view, far, SIZE), SIZE)
    assert moved[0] <= far[0] and far[2] <= moved[0] + moved[2] and moved[1] <= far[1] and far[3] <= moved[1] + moved[3]


def test_view_image_is_the_exact_crop_of_the_window():
    rng = np.random.default_rng(3)
    display = rng.integers(0, 255, (400, 600, 3), dtype=np.uint8)
    overview = display[::2, ::2, ::-1].copy()
    win = vw.window(vw.zoomed(None, 4, (600, 400), (300, 200)), (600, 400))
    assert win == (225, 150, 150, 100)
    out = vw.view_image(display, overview, win, (600, 400), 150, lambda a: a[..., ::-1])
    assert np.array_equal(out, display[150:250, 225:375, ::-1])  # pixel for pixel, in RGB
    whole = vw.view_image(display, overview, (0, 0, 600, 400), (600, 400), 300, lambda a: a[..., ::-1])
    assert np.array_equal(whole, overview)  # the whole photo: its overview
    big = vw.view_image(display, overview, win, (600, 400), 300, lambda a: a[..., ::-1])
    assert big.shape == (200, 300, 3) and np.array_equal(big[::2, ::2], display[150:250, 225:375, ::-1])


@pytest.mark.parametrize("zoom", [2, 16])
def test_zoomed_keeps_the_centre_or_takes_a_new_one(zoom):
    v = vw.zoomed(None, zoom, SIZE, (100.0, 200.0))
    assert v == {"zoom": zoom, "cx": 100.0, "cy": 200.0}
    assert vw.zoomed(v, 1, SIZE)["zoom"] == 1 and vw.zoomed(v, 5, SIZE)["zoom"] == 1  # an unknown level: whole
