"""Tests for rectify.ids: the one unique-id check."""

from __future__ import annotations

import pytest

from rectify.errors import ElementsError, PointsError
from rectify.ids import check_new_id, first_repeat


def test_first_repeat_names_the_first_use_and_the_first_repeat():
    assert first_repeat([]) is None
    assert first_repeat(["a", "b", "c"]) is None
    assert first_repeat(["a", "b", "c", "b", "a"]) == (1, 3)
    assert first_repeat(iter(["x", "x", "x"])) == (0, 1)


def test_check_new_id_records_and_refuses():
    seen: dict = {}
    assert check_new_id("P1", seen, 2, "f.csv, line 2", "point") == "P1"
    assert seen == {"P1": 2}
    with pytest.raises(PointsError, match=r"^f\.csv, line 5: id 'P1' was already used on line 2; ids must be unique$"):
        check_new_id("P1", seen, 5, "f.csv, line 5", "point")
    with pytest.raises(PointsError, match=r"^f\.csv, line 6: the id is empty; give every point a name$"):
        check_new_id("", seen, 6, "f.csv, line 6", "point")
    with pytest.raises(ElementsError, match="lines table, row 3: id 'P1' is already used in row 2"):
        check_new_id("P1", seen, 3, "lines table, row 3", "line", earlier="is already used in row", error=ElementsError)
    assert seen == {"P1": 2}
