"""The app's residual tables: static tables, formatted and flagged.

A click in the loupe changes the residuals, so their table is redrawn on every click. It is
an ``st.table``, not an ``st.dataframe``: the interactive grid shows new data about 0.2 s
after it arrived (measured with ``bench/bench_app.py``), a static table in the same frame as
the marks. A residual table has a few dozen rows; it needs reading, not sorting. Its cells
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

__all__ = ["ROW_PX", "cell_text", "residual_table"]

#: About one row of ``st.table`` in CSS pixels: a longer table scrolls under its header.
ROW_PX = 36
#: Characters that Markdown could read as formatting inside a cell.
_MARKUP = re.compile(r"([\\`*_\[\]<>~|$:#])")


def cell_text(value, digits: int | None = None, flagged: bool = False) -> str:
    """The Markdown of one cell: ``value`` with ``digits`` decimals when it is a number (a
    missing one is "—"), as typed otherwise; red and bold when ``flagged``."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if digits is not None and isinstance(value, int | float) and not isinstance(value, bool):
        text = f"{value:.{digits}f}"
    else:
        text = _MARKUP.sub(r"\\\1", str(value))
    return f":red[**{text}**]" if flagged else text


def residual_table(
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
    height = ROW_PX * (max_rows + 1) if len(frame) > max_rows else "content"
    st.table(frame, hide_index=True, height=height)
