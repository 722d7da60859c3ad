"""The data behind a figure as CSV (`wormti plot --csv`): one column per entry, SI or display units as given."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import TextIO

import numpy as np

from .files import atomic_path


def write_csv(data: Mapping[str, np.ndarray], out: str | Path | TextIO) -> None:
    """Write columns name -> 1-D array as CSV, one column per entry (shorter columns padded with empty cells);
    `out` is a path or a text stream. Floats in full precision (repr), NaN as an empty cell."""
    cols = {k: np.asarray(v).reshape(-1) for k, v in data.items()}
    n = max((c.size for c in cols.values()), default=0)

    def emit(fh) -> None:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(list(cols))
        for r in range(n):
            w.writerow([_cell(c, r) for c in cols.values()])

    if isinstance(out, (str, Path)):
        with atomic_path(out) as tmp, open(tmp, "w", newline="") as fh:
            emit(fh)
    else:
        emit(out)


def _cell(col: np.ndarray, r: int) -> str:
    if r >= col.size:
        return ""
    v = col[r]
    if isinstance(v, (float, np.floating)):
        return "" if np.isnan(v) else repr(float(v))
    if isinstance(v, np.integer):
        return str(int(v))
    return str(v)
