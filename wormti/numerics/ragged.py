"""Rows of different lengths in one rectangular array (strings of different node counts, runs of different sample
counts side by side). NumPy only."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

ALIGNS = ("start", "end")
"""Where a short row's values sit: from column 0 (padding after), or ending in the last column (padding before)."""


def pad_ragged(arrays: Sequence[np.ndarray], width: int | None = None, fill: float = np.nan, dtype=None,
               align: str = "start") -> np.ndarray:
    """(R, width) array of the rows of `arrays`, in order: each array is one row (1-D) or a block of rows (2-D,
    rows along axis 0), R the rows of all; a row shorter than `width` is filled out with `fill` on the side `align`
    leaves free. `width`: the longest row's length by default. `dtype`: the arrays' common type, widened to float64
    where a row is padded with a `fill` it cannot hold (NaN in integer rows)."""
    if align not in ALIGNS:
        raise ValueError(f"align must be one of {', '.join(ALIGNS)}, got {align!r}")
    blocks = [np.atleast_2d(np.asarray(a)) for a in arrays]
    longest = max((b.shape[1] for b in blocks), default=0)
    width = longest if width is None else int(width)
    if longest > width:
        raise ValueError(f"a row of {longest} values does not fit in width {width}")
    padded = any(b.shape[1] < width for b in blocks)
    if dtype is None:
        dtype = np.result_type(*blocks) if blocks else np.float64
        if padded and not np.can_cast(np.min_scalar_type(fill), dtype):
            dtype = np.result_type(dtype, np.float64)
    shape = (sum(b.shape[0] for b in blocks), width)
    out = np.full(shape, fill, dtype=dtype) if padded else np.empty(shape, dtype=dtype)  # every cell written below
    r = 0
    for b in blocks:
        cols = slice(0, b.shape[1]) if align == "start" else slice(width - b.shape[1], width)
        out[r:r + b.shape[0], cols] = b
        r += b.shape[0]
    return out
