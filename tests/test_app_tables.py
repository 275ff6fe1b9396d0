"""The residual tables of the app (rectify.app.ui.tables): cell text and the drawn table."""

import math

import pytest

pytest.importorskip("streamlit")
from hypothesis import given  # noqa: E402
from hypothesis import strategies as hs  # noqa: E402

from rectify.app.ui.tables import cell_text  # noqa: E402


def test_numbers_take_their_decimals_and_a_missing_value_is_a_dash():
    assert cell_text(1.25, 1) == "1.2" and cell_text(-0.04, 1) == "-0.0" and cell_text(3, 2) == "3.00"
    assert cell_text(None, 1) == "—" and cell_text(math.nan, 1) == "—"
    assert cell_text(True, 1) == "True"  # a flag is not a number


def test_flagged_values_are_red_and_markup_in_an_id_is_escaped():
    assert cell_text("FAIL", flagged=True) == ":red[**FAIL**]"
    assert (
        cell_text("*T1*") == r"\*T1\*"
        and cell_text("W1_BL") == "W1_BL"
        and cell_text("_a") == r"\_a"
        and cell_text("a:b") == r"a\:b"
    )
    assert cell_text("— (check point)") == "— (check point)"


_MARKDOWN_UNESCAPE = __import__("re").compile(r"\\(.)")


@given(hs.text(max_size=20))
def test_escaping_keeps_the_text(text):
    """What Markdown shows of an escaped cell (every backslash pair read as its character) is
    the text as typed."""
    shown = _MARKDOWN_UNESCAPE.sub(r"\1", cell_text(text))
    assert shown == text


def test_the_page_draws_a_static_residual_table(tmp_path, monkeypatch):
    """The sample facade under AppTest: the residuals are an st.table (drawn with the marks),
    numbers with one decimal, a row per point."""
    from pathlib import Path

    from streamlit.testing.v1 import AppTest

    from rectify.app import state as sup

    monkeypatch.setenv("RECTIFY_APP_DATA", str(tmp_path))
    root = Path(__file__).resolve().parents[1]
    samples = root / "samples"
    p = sup.new_project("test")
    p["facades"]["sample"] = sup.facade_from_files(
        "sample", samples / "facade.jpg", samples / "facade_points.csv", samples / "camera.json"
    )
    p["current"] = "sample"
    at = AppTest.from_file(str(root / "app.py"), default_timeout=120)
    at.session_state["rectify_project"] = p
    at.run()
    assert not at.exception
    (table,) = [t.value for t in at.table if "vX (mm)" in t.value.columns]
    assert len(table) == 14 and set(table["role"]) == {"control", "check"}
    assert all(len(v.split(".")[1]) == 1 for v in table["vX (mm)"])
    assert not any("vX (mm)" in d.value.columns for d in at.dataframe)
    assert not any("x_px" in d.value.columns for d in at.dataframe)  # the points: a view, no grid


def test_the_points_are_a_view_until_the_table_is_edited(tmp_path, monkeypatch):
    """Section 3 shows the points as a static table (every point, X and Y to 0.1 mm, a pixel not
    yet marked as "—"); "Edit the table" puts the editable grid in its place, and switching back
    shows the same points."""
    from pathlib import Path

    from streamlit.testing.v1 import AppTest

    from rectify.app import state as sup

    monkeypatch.setenv("RECTIFY_APP_DATA", str(tmp_path))
    root = Path(__file__).resolve().parents[1]
    samples = root / "samples"
    p = sup.new_project("test")
    f = sup.facade_from_files("sample", samples / "facade.jpg", samples / "facade_points.csv", None)
    f["rows"].append({"id": "N1", "X": 1.23456, "Y": 2.0, "role": "check", "x_px": None, "y_px": None})
    p["facades"]["sample"], p["current"] = f, "sample"
    at = AppTest.from_file(str(root / "app.py"), default_timeout=120)
    at.session_state["rectify_project"] = p
    at.run()
    assert not at.exception

    def points_view():
        return [t.value for t in at.table if "x_px" in t.value.columns]

    (view,) = points_view()
    assert list(view["id"]) == [r["id"] for r in f["rows"]]
    last = view.iloc[-1]
    assert (last["X (m)"], last["x_px"], last["role"]) == ("1.2346", "—", "check")
    at.toggle(key="points_edit_sample").set_value(True).run()
    assert not at.exception and not points_view()
    assert any("x_px" in d.value.columns for d in at.dataframe)  # the grid (a data editor)
    at.toggle(key="points_edit_sample").set_value(False).run()
    assert not at.exception
    (again,) = points_view()
    assert again.equals(view)
