"""Unique ids: the one check used by the points, lines and elements models and their readers.

Two shapes of the same rule: :func:`first_repeat` looks at a finished collection,
:func:`check_new_id` at one row of a file or table as it is read (so the message names the
line of the repeat and of the first use).
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable
from typing import Any

from rectify.errors import PointsError, RectifyError


def first_repeat(ids: Iterable[Hashable]) -> tuple[int, int] | None:
    """(i, j), i < j: the positions of the first id that repeats an earlier one, or None.

    ``i`` is where that id was first used, ``j`` the first position that uses it again.
    """
    seen: dict[Hashable, int] = {}
    for j, key in enumerate(ids):
        if key in seen:
            return seen[key], j
        seen[key] = j
    return None


def check_new_id(
    value: str,
    seen: dict[str, Any],
    here: Any,
    where: str,
    thing: str,
    earlier: str = "was already used on line",
    error: type[RectifyError] = PointsError,
) -> str:
    """Refuse an empty id or one used before; record it in ``seen`` (id -> ``here``); return it.

    where : "file, line N" or "table, row N", how the message names this one;
    thing : what the id names ("point", "line"); earlier : how the message names the first
    use, followed by ``seen[value]`` ("was already used on line" for a file, "is already
    used in row" for a table being edited).
    """
    if not value:
        raise error(f"{where}: the id is empty; give every {thing} a name")
    if value in seen:
        raise error(f"{where}: id {value!r} {earlier} {seen[value]}; ids must be unique")
    seen[value] = here
    return value
