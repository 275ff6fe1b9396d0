"""The app's tables that a click redraws: static tables, formatted and flagged.

A click in the loupe changes the residuals and the points, so their tables are redrawn on
every click. They are ``st.table``s, not ``st.dataframe``s: the interactive grid shows new
data about 0.2 s after it arrived, and is mounted anew whenever its data change (measured
with ``bench/bench_app.py``); a static table shows in the same frame as the marks. These
tables have a few dozen rows; they need reading, not sorting. Their cells
are formatted here, as text (a pandas ``Styler`` costs more than the solve it shows), and
``st.table`` renders them as Markdown: a flagged value is red, and any other text is escaped
so that a point id shows as typed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping

import pandas as pd
import streamlit as st

__all__ = ["ROW_PX", "cell_text", "static_table"]

#: About one row of ``st.table`` in CSS pixels: a longer table scrolls under its header.
ROW_PX = 36
#: What Markdown could read as formatting inside a cell: these characters anywhere, an
#: underscore at the edge of a word (``x_px`` is plain text) and a leading ``#``.
_MARKUP = re.compile(r"([\\`*\[\]<>~$:])|((?<!\w)_|_(?!\w))|(^#)")


def cell_text(value, digits: int | None = None, flagged: bool = False) -> str:
    """The Markdown of one cell: ``value`` with ``digits`` decimals when it is a number (a
    missing one is "—"), as typed otherwise; red and bold when ``flagged``."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if digits is not None and isinstance(value, int | float) and not isinstance(value, bool):
        text = f"{value:.{digits}f}"
    else:
        text = _MARKUP.sub(lambda m: "\\" + m.group(0), str(value))
    return f":red[**{text}**]" if flagged else text


def static_table(
    rows: list[dict],
    decimals: Mapping[str, int],
    flags: Iterable[str] = (),
    max_rows: int = 14,
) -> None:
    """Draw ``rows`` (one dict per row, the keys as headers) as a static table.

    decimals : {column: digits} of the numeric columns.
    flags : the values shown in red wherever they appear (e.g. "FAIL", "yes").
    max_rows : the rows in view; a longer table scrolls with its header kept.
    """
    marked = set(flags)
    frame = pd.DataFrame(
        [{k: cell_text(v, decimals.get(k), isinstance(v, str) and v in marked) for k, v in r.items()} for r in rows]
    )
    frame.columns = [cell_text(c) for c in frame.columns]
    if len(frame) > max_rows:
        st.table(frame, hide_index=True, height=ROW_PX * (max_rows + 1))
    else:
        st.table(frame, hide_index=True)
