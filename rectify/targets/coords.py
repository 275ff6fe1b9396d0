"""How marker ids join the coordinate list of the targets.

The list itself (and the seed pixels) is read by :mod:`rectify.formats.target_coords`.
Marker ids join it through its ``marker`` column, or a rule that turns a marker id into a
point id: a text with one ``{id}`` field and an optional integer format, e.g. ``T{id:02d}``
(marker 7 is point T07) or ``{id}``. The column wins over the rule.
"""

from __future__ import annotations

import re
import string

from rectify.errors import SettingsError
from rectify.targets.records import TargetCoord

_SPEC = re.compile(r"0?\d{0,3}d?")


class MarkerRule:
    """Marker id -> point id by a template with one ``{id}`` field, e.g. ``T{id:02d}``.

    Only ``{id}`` with an optional integer format (``{id:03d}``) is allowed; nothing of the
    template is evaluated.
    """

    def __init__(self, template: str):
        fields = [f for f in string.Formatter().parse(template) if f[1] is not None]
        if len(fields) != 1 or fields[0][1] != "id" or fields[0][3] or not _SPEC.fullmatch(fields[0][2] or ""):
            raise SettingsError(
                f"marker rule {template!r}: give a text with one {{id}} field and an optional "
                "integer format, e.g. T{id:02d} or M{id}"
            )
        self.template = template

    def __call__(self, marker_id: int) -> str:
        return self.template.format(id=int(marker_id))


def marker_table(coords: list[TargetCoord], rule: MarkerRule | None) -> dict[int, str]:
    """marker id -> point id: the ``marker`` column first; the rule for the other points."""
    table = {c.marker: c.id for c in coords if c.marker is not None}
    if rule is not None:
        by_id = {c.id for c in coords if c.marker is None}
        for m in range(0, 1024):  # the largest predefined dictionaries hold 1000 ids
            pid = rule(m)
            if pid in by_id and m not in table:
                table[m] = pid
    return table
