"""Proposed lines stay inside the photo: `rectify lines` feeds `rectify image --lines`.

On a real 868 x 600 photo `rectify lines` wrote an end point at y = -0.989 px, which
`rectify image --lines` refused. The photos here have facade lines that run off the frame
at small angles, the case where LSD and the joined lines reach past the border.
"""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pytest
from helpers import invoke
from hypothesis import given, settings
from hypothesis import strategies as st

from rectify.camera import BrownCamera
from rectify.cli import cli
from rectify.formats.camera_files import write_camera
from rectify.geometric.detect import clip_to_photo, line_proposal

W, H = 868, 600


def grid_photo(seed: int, w: int = W, h: int = H) -> np.ndarray:
    """A grey photo of a perspective grid whose lines all cross the frame's border."""
    rng = np.random.default_rng(seed)
    img = np.full((h, w), 200, np.uint8)
    vp_h = np.array([w * rng.uniform(4, 8), h * rng.uniform(0.3, 0.6)])  # horizontals: far right
    vp_v = np.array([w * rng.uniform(0.4, 0.6), -h * rng.uniform(6, 10)])  # verticals: far above
    for y0 in np.linspace(-0.05 * h, 1.05 * h, 9) + rng.uniform(-5, 5, 9):
        p = np.array([-50.0, y0])
        q = p + (vp_h - p) / (vp_h - p)[0] * (w + 100)
        cv2.line(img, tuple(np.round(p * 16).astype(int)), tuple(np.round(q * 16).astype(int)), 40, 3, cv2.LINE_AA, 4)
    for x0 in np.linspace(-0.05 * w, 1.05 * w, 11) + rng.uniform(-5, 5, 11):
        p = np.array([x0, h + 50.0])
        q = p + (vp_v - p) / -(vp_v - p)[1] * (h + 100)
        cv2.line(img, tuple(np.round(p * 16).astype(int)), tuple(np.round(q * 16).astype(int)), 40, 3, cv2.LINE_AA, 4)
    return img


def camera(w: int = W, h: int = H) -> BrownCamera:
    return BrownCamera(
        fx=0.9 * w,
        fy=0.9 * w,
        cx=(w - 1) / 2 + 7,
        cy=(h - 1) / 2 - 5,
        k1=-0.08,
        k2=0.02,
        p1=3e-4,
        p2=-2e-4,
        width=w,
        height=h,
    )


def ends(lines) -> np.ndarray:
    return np.array([[ln.u1, ln.v1, ln.u2, ln.v2] for ln in lines])


def csv_ends(path) -> np.ndarray:
    """(N, 4) end points of a lines CSV id,x1_px,y1_px,x2_px,y2_px,direction."""
    with open(path, newline="") as fh:
        rows = csv.DictReader(line for line in fh if not line.startswith("#"))
        return np.array([[float(r[k]) for k in ("x1_px", "y1_px", "x2_px", "y2_px")] for r in rows])


def test_clip_known_answer_without_camera():
    seg = np.array(
        [
            [-10.0, 5.0, 20.0, 5.0],  # crosses both sides: cut at u = 0 and u = 9
            [2.0, 3.0, 7.0, 8.0],  # inside: unchanged
            [-5.0, -5.0, -1.0, -1.0],  # outside: NaN
            [4.0, -2.0, 4.0, 4.0],
        ]
    )  # crosses the top edge: cut at v = 0
    out = clip_to_photo(seg, 10, 10)
    np.testing.assert_allclose(out[0], [0, 5, 9, 5], atol=1e-9)
    assert (out[1] == seg[1]).all()
    assert np.isnan(out[2]).all()
    np.testing.assert_allclose(out[3], [4, 0, 4, 4], atol=1e-9)
    assert out[0, 0] >= 0 and out[0, 2] <= 9 and out[3, 1] >= 0  # the inside bracket is kept


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-200, 1100), min_size=4, max_size=4), st.booleans())
def test_clipped_ends_lie_in_the_photo(xy, distorted):
    """Property: every clipped end, distorted to photo px, lies in [0, w-1] x [0, h-1] and on
    the original undistorted line."""
    cam = camera() if distorted else None
    seg = np.array([xy])
    out = clip_to_photo(seg, W, H, cam)
    if np.isnan(out).any():
        return
    photo = out.reshape(-1, 2) if cam is None else cam.distort(out.reshape(-1, 2))
    assert (photo[:, 0] >= 0).all() and (photo[:, 0] <= W - 1).all()
    assert (photo[:, 1] >= 0).all() and (photo[:, 1] <= H - 1).all()
    p, q = seg[0, :2], seg[0, 2:]
    n = np.array([-(q - p)[1], (q - p)[0]])
    if np.linalg.norm(n) > 1e-6:
        off = (out.reshape(-1, 2) - p) @ n / np.linalg.norm(n)
        assert np.abs(off).max() < 1e-6 * max(1.0, float(np.abs(seg).max()))


@pytest.mark.parametrize("with_camera", [False, True])
def test_proposals_lie_in_the_photo(with_camera):
    for seed in range(6):
        result = line_proposal(grid_photo(seed), camera() if with_camera else None)
        e = ends(result.lines)
        assert e[:, [0, 2]].min() >= 0 and e[:, [0, 2]].max() <= W - 1, seed
        assert e[:, [1, 3]].min() >= 0 and e[:, [1, 3]].max() <= H - 1, seed


@pytest.mark.parametrize("seed", [1, 2, 5])
def test_lines_output_feeds_image_lines(tmp_path, seed):
    """Seeds 1, 2 and 5 gave end points outside the photo before the fix."""
    photo = tmp_path / "wall.png"
    cv2.imwrite(str(photo), grid_photo(seed))
    r = invoke(cli, *["lines", str(photo), "-o", str(tmp_path / "lines.csv")])
    assert r.exit_code == 0, r.output
    e = csv_ends(tmp_path / "lines.csv")
    assert e[:, [0, 2]].min() >= 0 and e[:, [0, 2]].max() <= W - 1
    assert e[:, [1, 3]].min() >= 0 and e[:, [1, 3]].max() <= H - 1
    (tmp_path / "marks.csv").write_text("id,x_px,y_px\nA,300,300\nB,500,300\nC,300,450\n")
    r = invoke(
        cli,
        *[
            "image",
            str(photo),
            "--lines",
            str(tmp_path / "lines.csv"),
            "--pixels",
            str(tmp_path / "marks.csv"),
            "--distance",
            "A,B,2.0",
            "--distance",
            "A,C,1.5",
            "--gsd",
            "0.01",
            "--format",
            "png",
            "--no-dxf",
            "-o",
            str(tmp_path / "out"),
        ],
    )
    assert r.exit_code == 0, r.output
    assert (tmp_path / "out" / "wall.png").exists()


def test_lines_cli_with_camera_feeds_image_lines(tmp_path):
    photo = tmp_path / "wall.png"
    cv2.imwrite(str(photo), grid_photo(2))
    write_camera(camera(), tmp_path / "cam.json", "json")
    r = invoke(cli, *["lines", str(photo), "--camera", str(tmp_path / "cam.json"), "-o", str(tmp_path / "lines.csv")])
    assert r.exit_code == 0, r.output
    (tmp_path / "marks.csv").write_text("id,x_px,y_px\nA,300,300\nB,500,300\nC,300,450\n")
    r = invoke(
        cli,
        *[
            "image",
            str(photo),
            "--camera",
            str(tmp_path / "cam.json"),
            "--lines",
            str(tmp_path / "lines.csv"),
            "--pixels",
            str(tmp_path / "marks.csv"),
            "--distance",
            "A,B,2.0",
            "--gsd",
            "0.01",
            "--format",
            "png",
            "--no-dxf",
            "-o",
            str(tmp_path / "out"),
        ],
    )
    assert r.exit_code == 0, r.output
