"""The app's relief section (rectify.app.ui.relief): map and sentence from a live report's
relief section, "pose unknown" without a calibrated camera."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("streamlit")

from rectify.app.ui.relief import relief_view  # noqa: E402
from rectify.homography import ProjectiveTransform  # noqa: E402
from rectify.spatial.pose import pose_from_homography  # noqa: E402
from rectify.spatial.relief import NO_POSE_NOTE, relief_section  # noqa: E402
from rectify.surface import PlaneSurface
from rectify.synthetic.relief import relief_scene, relief_shot  # noqa: E402
from rectify.writers.report_relief import allowance_image  # noqa: E402


def test_map_and_sentence_with_a_pose():
    scene, shot = relief_scene(), relief_shot("moderate")
    wall = [i for i in scene.targets if i.startswith("W")]
    Xw = scene.target_xyz(wall)
    H = ProjectiveTransform.from_estimate(shot.camera.undistort(shot.project(Xw)[0]), Xw[:, :2])
    section = relief_section(pose_from_homography(PlaneSurface(H), shot.camera, Xw[:, :2]), 0.01, (0.0, 0.0, 8.0, 6.0))
    view = relief_view({"relief": section})
    assert view["known"] and view["text"].lower().startswith(section["sentence"][:30].lower())
    assert np.array_equal(view["image"], allowance_image(section)[0]) and view["image"].shape == (360, 480, 3)
    assert "10 mm" in view["caption"] and view["failed"] == []


def test_pose_unknown_without_a_calibrated_camera():
    for report in ({"relief": relief_section(None, 0.01, (0, 0, 8, 6))}, {}):
        view = relief_view(report)
        assert not view["known"] and view["image"] is None
        assert view["text"] == "Pose unknown: " + NO_POSE_NOTE


@pytest.mark.parametrize("camera", [True, False])
def test_the_page_shows_the_section(camera):
    """app.py under AppTest with the sample facade: once the expander is open, the map and
    sentence with its calibrated camera, the "pose unknown" note without one."""
    import os
    import tempfile
    from pathlib import Path

    from streamlit.testing.v1 import AppTest

    from rectify.app import state as sup

    os.environ.setdefault("RECTIFY_APP_DATA", tempfile.mkdtemp(prefix="rectify-app-data-"))
    root = Path(__file__).resolve().parents[1]
    samples = root / "samples"
    p = sup.new_project("test")
    p["facades"]["sample"] = sup.facade_from_files(
        "sample", samples / "facade.jpg", samples / "facade_points.csv", samples / "camera.json" if camera else None
    )
    p["current"] = "sample"
    at = AppTest.from_file(str(root / "app.py"), default_timeout=120)
    at.session_state["rectify_project"] = p
    at.run()
    assert not at.exception
    (box,) = [e for e in at.expander if e.label.startswith("Relief allowance")]
    assert not box.children  # closed: nothing is made (every click changes the solve)
    at.session_state["relief_open"] = True  # the user opens it
    at.run()
    assert not at.exception
    (box,) = [e for e in at.expander if e.label.startswith("Relief allowance")]
    kinds = [type(c).__name__ for c in box.children.values()]
    texts = [str(c.value) for c in box.children.values() if type(c).__name__ != "Image"]
    if camera:
        assert kinds == ["Markdown", "Image"] and "within the tolerance of 10 mm" in texts[0]
    else:
        assert len(kinds) == 1 and "Image" not in kinds, kinds
        assert texts[0] == "Pose unknown: " + NO_POSE_NOTE
