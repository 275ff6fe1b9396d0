"""Line proposals from detected segments (rectify.geometric.detect), on a rendered synthetic facade."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import invoke

from rectify.errors import ImageError, SettingsError
from rectify.formats.camera_files import write_camera
from rectify.formats.lines_csv import lines_csv_text, read_lines, write_lines_csv
from rectify.geometric import KnownDistance, solve_from_lines
from rectify.geometric.detect import line_proposal, merge_collinear, propose_lines
from rectify.synthetic import oblique_scene

SIZE = (1200, 900)


@pytest.fixture(scope="module")
def rendered():
    texture, shot = oblique_scene(yaw_deg=35.0, pitch_deg=5.0, image_size=SIZE, distortion="moderate")
    return texture, shot, shot.render(texture, supersample=2)


@pytest.fixture(scope="module")
def proposal(rendered):
    _, shot, image = rendered
    return line_proposal(image, shot.camera)


def facade_angles(shot, lines):
    """(N,) degrees between each line, mapped to the facade, and its labelled facade axis."""
    Hp = shot.homography_px_to_m()
    out = []
    for ln in lines:
        uu = shot.camera.undistort(np.array([[ln.u1, ln.v1], [ln.u2, ln.v2]]))
        q = np.c_[uu, np.ones(2)] @ Hp.T
        d = q[1, :2] / q[1, 2] - q[0, :2] / q[0, 2]
        a = np.degrees(np.arctan2(abs(d[1]), abs(d[0])))
        out.append(a if ln.direction == "h" else 90.0 - a)
    return np.array(out)


def test_proposed_lines_are_facade_axes(rendered, proposal):
    _, shot, _ = rendered
    lines = proposal.lines
    n_h = sum(ln.direction == "h" for ln in lines)
    n_v = len(lines) - n_h
    assert n_h >= 2 and n_v >= 2 and len(lines) <= 40
    # measured: every line within 0.07 deg of its facade axis
    assert facade_angles(shot, lines).max() < 1.0
    assert all(r.max() <= 1.5 for r in proposal.residual_px.values())
    assert len({ln.id for ln in lines}) == len(lines)


def test_proposed_lines_rectify_within_one_percent(rendered, proposal):
    texture, shot, _ = rendered
    ids = list(texture.targets)
    XY = texture.target_xy(ids)
    uv = shot.project(XY)[0]
    a, b = ids.index("T19"), ids.index("T24")
    scale = KnownDistance(tuple(uv[a]), tuple(uv[b]), float(np.hypot(*(XY[b] - XY[a]))))
    rect = solve_from_lines(proposal.lines, shot.camera, SIZE, scale, n_samples=0)
    got = rect.transform(shot.camera.undistort(uv))
    err = np.hypot(*(got - (XY - XY[a])).T)
    assert err.max() < 0.01 * texture.width_m


def test_min_length_and_max_lines(rendered):
    _, shot, image = rendered
    few = propose_lines(image, shot.camera, max_lines=6)
    assert len(few) <= 6 and sum(ln.direction == "v" for ln in few) >= 2
    long = propose_lines(image, shot.camera, min_length_px=300)
    assert all(np.hypot(ln.u2 - ln.u1, ln.v2 - ln.v1) >= 290 for ln in long)
    with pytest.raises(SettingsError):
        propose_lines(image, shot.camera, max_lines=3)


def test_blank_image_raises():
    with pytest.raises(ImageError, match="by hand"):
        propose_lines(np.full((300, 400, 3), 128, np.uint8), None)
    noise = np.random.default_rng(0).integers(0, 255, (300, 400), dtype=np.uint8)
    with pytest.raises(ImageError, match="by hand"):
        propose_lines(noise, None)


def test_merge_collinear_joins_fragments():
    seg = np.array([[0, 0, 100, 0.2], [110, 0.25, 200, 0.4], [0, 50, 100, 50]], float)
    out = merge_collinear(seg, max_gap_px=20)
    assert len(out) == 2
    assert np.isclose(np.hypot(out[0, 2] - out[0, 0], out[0, 3] - out[0, 1]), 200, atol=0.5)
    assert len(merge_collinear(seg, max_gap_px=5)) == 3


def test_csv_round_trip(tmp_path, proposal):
    path = write_lines_csv(tmp_path / "lines.csv", proposal.lines, decimals=6)
    back = read_lines(path)
    assert [(ln.id, ln.direction) for ln in back] == [(ln.id, ln.direction) for ln in proposal.lines]
    np.testing.assert_allclose(
        [[ln.u1, ln.v1, ln.u2, ln.v2] for ln in back],
        [[ln.u1, ln.v1, ln.u2, ln.v2] for ln in proposal.lines],
        atol=1e-6,
    )
    assert lines_csv_text([]).count("\n") == 2


def test_cli_lines(tmp_path, rendered):
    import cv2

    from rectify.cli.lines import command

    _, shot, image = rendered
    cv2.imwrite(str(tmp_path / "wall.png"), image)
    write_camera(shot.camera, tmp_path / "cam.json", "json")
    r = invoke(
        command,
        tmp_path / "wall.png",
        "--camera",
        tmp_path / "cam.json",
        "-o",
        tmp_path / "lines.csv",
        "--preview",
        tmp_path / "prev.png",
        "--max-lines",
        12,
    )
    assert r.exit_code == 0, r.output
    assert "horizontal" in r.output and "raw photo pixels" in r.output
    lines = read_lines(tmp_path / "lines.csv")
    assert 4 <= len(lines) <= 12
    assert cv2.imread(str(tmp_path / "prev.png")).shape[:2] == image.shape[:2]
    cv2.imwrite(str(tmp_path / "blank.png"), np.zeros((200, 300), np.uint8))
    r = invoke(command, tmp_path / "blank.png")
    assert r.exit_code != 0 and "by hand" in str(r.exception) + r.output


def test_hough_fallback_without_lsd(rendered, monkeypatch):
    import cv2

    def missing(*args):
        raise AttributeError("no LSD in this build")

    _, shot, image = rendered
    monkeypatch.setattr(cv2, "createLineSegmentDetector", missing)
    result = line_proposal(image, shot.camera, max_lines=16)
    assert result.detector == "hough"
    assert min(result.n_candidates.values()) >= 2
    assert facade_angles(shot, result.lines).max() < 1.0
