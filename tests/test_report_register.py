"""The HTML sections of a registration and a comparison (rectify.writers.report_register)."""

from __future__ import annotations

import numpy as np
from affine import Affine

from rectify.grid import OutputGrid
from rectify.register.change import detect_changes
from rectify.writers.report_register import change_html, side_by_side_html, swipe_html


class _Plan:
    grid = OutputGrid(Affine.translation(0.0, 1.0) @ Affine.scale(0.01, -0.01), 120, 100)
    rng = np.random.default_rng(0)
    image = rng.integers(90, 160, (100, 120, 3)).astype(np.uint8)
    valid = np.ones((100, 120), bool)


def test_swipe_and_blink_hold_both_pictures():
    a, b = np.zeros((20, 30, 3), np.uint8), np.full((20, 30, 3), 255, np.uint8)
    html = swipe_html(a, b, "k")
    assert html.count("data:image/jpeg;base64,") == 4  # two in the swipe, two in the blink
    assert 'id="k"' in html and "clipPath" in html and "rgblink" not in html  # the animation is in the CSS
    assert side_by_side_html(a, b, ("then", "now")).count("<figure>") == 2


def test_change_section_lists_the_polygons():
    plan = _Plan()
    later = plan.image.copy()
    later[30:60, 40:80] = (20, 20, 230)
    change = detect_changes(plan.image, plan.valid, later, plan.valid, plan.grid)
    report = {
        "compared": {"plan": "a.report.json", "later": "b.report.json"},
        "change": {
            "n": len(change.polygons),
            "polygons": [dict(p, centroid=list(p["centroid"])) for p in change.polygons],
            "threshold": change.threshold,
        },
    }
    anchor, title, html = change_html(report, plan, later, plan.valid, change)
    assert anchor == "change" and html.startswith('<section id="change">')
    assert "<polygon" in html and "C1" in html and "a.report.json" in html
    empty = detect_changes(plan.image, plan.valid, plan.image, plan.valid, plan.grid)
    _, _, html = change_html({"change": {"n": 0, "polygons": []}}, plan, plan.image, plan.valid, empty)
    assert "No change found" in html
