"""Numbers as text in the reports, tables and drawings."""

from __future__ import annotations

import math

import numpy as np


def millimetres(value_m, digits: int = 1, *, missing: str = "-", unit: str = "", width: int = 0) -> str:
    """A length in metres written in millimetres with ``digits`` decimals and ``unit`` after
    it (e.g. " mm", "&nbsp;mm"), right-aligned to ``width``; ``missing`` for None, NaN or
    anything that is not a number."""
    if (
        isinstance(value_m, (bool, np.bool_))
        or not isinstance(value_m, (int, float, np.integer, np.floating))
        or not math.isfinite(value_m)
    ):
        text = missing
    else:
        text = f"{float(value_m) * 1e3:.{digits}f}{unit}"
    return text.rjust(width)
