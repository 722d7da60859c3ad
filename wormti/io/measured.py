"""Measured hook loads (engineering.md §13): a CSV of bit depth, hook load and load case, units in the headers.

Columns: `md_m` | `md_ft`; `hook_load_n` | `hook_load_kn` | `hook_load_klbf`; `mode` (pickup, slackoff or
rotating). Headers are matched loosely: case, spaces, brackets and separators do not matter, so `MD (ft)`,
`Hook load [kN]`, `hook load klbf` all read. Separator: comma, tab or semicolon (detected). Lines starting
with `#` are comments.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..units import TO_SI, Conversion, split_rows

MEASURED_MODES = ("pickup", "slackoff", "rotating", "sliding")
EXPECTED = "md_m or md_ft, hook_load_n, hook_load_kn or hook_load_klbf, and mode"
_MODE_SPELLINGS = {"pickup": "pickup", "puoh": "pickup", "po": "pickup", "pu": "pickup", "slackoff": "slackoff",
                   "so": "slackoff", "rih": "slackoff", "rotating": "rotating", "rot": "rotating",
                   "rotatingoffbottom": "rotating", "rob": "rotating", "sliding": "sliding"}
_MD = {f"{name}{spelling}": TO_SI[unit] for name in ("md", "measureddepth", "bitdepth", "depth")
       for spelling, unit in (("m", "m"), ("ft", "ft"))}
_HOOK = {f"{name}{spelling}": TO_SI[unit] for name in ("hookload", "hkld", "hkl", "hl")
         for spelling, unit in (("n", "N"), ("kn", "kN"), ("klbf", "klbf"), ("klb", "klbf"), ("kips", "klbf"))}
"""Header (lower case, letters and digits only) -> its unit's conversion to SI (`units.TO_SI`): `MD (ft)` -> mdft
-> ft."""


@dataclass(frozen=True)
class Measured:
    """Measured points, shapes (P,): bit depth (m), hook load (N, positive = tension), load case."""

    md_m: np.ndarray
    hook_load_n: np.ndarray
    mode: tuple[str, ...]
    source: str = ""


def _key(header: str) -> str:
    return re.sub(r"[^a-z0-9]", "", header.lower())


def read_measured_csv(path: str | Path) -> Measured:
    """Read a measured hook-load CSV; InputError in one line naming what was expected when it cannot."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"measured CSV {str(path)!r}: cannot read it ({exc.strerror}); check the path") from None
    except UnicodeDecodeError:
        raise InputError(f"measured CSV {str(path)!r} is not a text file; give a CSV with columns {EXPECTED}") from None
    rows = split_rows(text)  # the survey reader's: separator detected, decimal commas with semicolons
    if len(rows) < 2:
        raise InputError(f"measured CSV {str(path)!r} has no data rows; it needs a header ({EXPECTED}) and rows")
    keys = [_key(h) for h in rows[0]]
    cols: dict[str, tuple[int, Conversion | None]] = {}
    for i, k in enumerate(keys):
        if k in _MD and "md" not in cols:
            cols["md"] = (i, _MD[k])
        elif k in _HOOK and "hook" not in cols:
            cols["hook"] = (i, _HOOK[k])
        elif k in ("mode", "loadcase", "operation", "activity") and "mode" not in cols:
            cols["mode"] = (i, None)
    missing = [name for name, c in (("a depth column", "md"), ("a hook-load column", "hook"), ("mode", "mode"))
               if c not in cols]
    if missing:
        raise InputError(f"measured CSV {str(path)!r}: no {' or '.join(missing)} in the header "
                         f"{', '.join(rows[0])!s}; expected {EXPECTED} (e.g. md_ft,hook_load_klbf,mode)")
    md, hook, mode = [], [], []
    for lineno, row in enumerate(rows[1:], start=2):
        try:
            md.append(cols["md"][1].to_si(float(row[cols["md"][0]])))
            hook.append(cols["hook"][1].to_si(float(row[cols["hook"][0]])))
            raw_mode = row[cols["mode"][0]]
        except (IndexError, ValueError):
            raise InputError(f"measured CSV {str(path)!r} row {lineno}: expected numbers for depth and hook load and "
                             f"a mode, got {','.join(row)!r}") from None
        m = _MODE_SPELLINGS.get(_key(raw_mode))
        if m is None:
            raise InputError(f"measured CSV {str(path)!r} row {lineno}: mode {raw_mode!r} is not one of "
                             f"{', '.join(MEASURED_MODES)}")
        mode.append(m)
    return Measured(np.array(md), np.array(hook), tuple(mode), str(path))
