"""Measured hook loads (engineering.md §13): a CSV of bit depth, hook load and load case, units in the headers.

Columns: `md_m` | `md_ft`; `hook_load_n` | `hook_load_kn` | `hook_load_klbf`; `mode` (a load case,
`loadcases.MODES`); optionally `surface_torque_n_m` | `surface_torque_knm` | `surface_torque_kft_lbf` (in the
rotating modes; a blank cell: no torque measured in that row) and `rpm` (per row; blank or no column: the
case's `drilling.rpm`), for the calibration from torque (engineering.md §17.6).
Headers are matched loosely: case, spaces, brackets and separators do not matter, so `MD (ft)`,
`Hook load [kN]`, `hook load klbf` all read. Separator: comma, tab or semicolon (detected). Lines starting
with `#` are comments.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..numerics.loadcases import MODES, ROTATING
from ..units import TO_SI, Conversion, split_rows

EXPECTED = "md_m or md_ft, hook_load_n, hook_load_kn or hook_load_klbf, and mode"
_MODE_SPELLINGS = {"pickup": "pickup", "puoh": "pickup", "po": "pickup", "pu": "pickup", "slackoff": "slackoff",
                   "so": "slackoff", "rih": "slackoff", "rotating": "rotating", "rot": "rotating",
                   "rotatingoffbottom": "rotating", "rob": "rotating", "sliding": "sliding", "drilling": "drilling",
                   "rotarydrilling": "drilling", "reaming": "reaming", "ream": "reaming",
                   "backreaming": "backreaming", "backream": "backreaming"}
_MD = {f"{name}{spelling}": TO_SI[unit] for name in ("md", "measureddepth", "bitdepth", "depth")
       for spelling, unit in (("m", "m"), ("ft", "ft"))}
_HOOK = {f"{name}{spelling}": TO_SI[unit] for name in ("hookload", "hkld", "hkl", "hl")
         for spelling, unit in (("n", "N"), ("kn", "kN"), ("klbf", "klbf"), ("klb", "klbf"), ("kips", "klbf"))}
_TORQUE = {f"{name}{spelling}": TO_SI[unit] for name in ("surfacetorque", "torque")
           for spelling, unit in (("nm", "N m"), ("knm", "kN m"), ("kftlbf", "kft lbf"))}
_RPM = ("rpm", "rotaryspeed", "rotaryspeedrpm", "surfacerpm")
"""Header (lower case, letters and digits only) -> its unit's conversion to SI (`units.TO_SI`): `MD (ft)` -> mdft
-> ft."""


@dataclass(frozen=True)
class Measured:
    """Measured points, shapes (P,): bit depth (m), hook load (N, positive = tension), load case; the surface
    torque (N m, NaN: none measured) and rotary speed (rev/min, NaN: the case's), None without their column."""

    md_m: np.ndarray
    hook_load_n: np.ndarray
    mode: tuple[str, ...]
    source: str = ""
    surface_torque_n_m: np.ndarray | None = None
    rpm: np.ndarray | None = None

    @property
    def torque_points(self) -> np.ndarray:
        """Indices of the points with a measured torque."""
        if self.surface_torque_n_m is None:
            return np.zeros(0, dtype=int)
        return np.flatnonzero(~np.isnan(self.surface_torque_n_m))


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
        elif k in _TORQUE and "torque" not in cols:
            cols["torque"] = (i, _TORQUE[k])
        elif k in _RPM and "rpm" not in cols:
            cols["rpm"] = (i, None)
    missing = [name for name, c in (("a depth column", "md"), ("a hook-load column", "hook"), ("mode", "mode"))
               if c not in cols]
    if missing:
        raise InputError(f"measured CSV {str(path)!r}: no {' or '.join(missing)} in the header "
                         f"{', '.join(rows[0])!s}; expected {EXPECTED} (e.g. md_ft,hook_load_klbf,mode)")
    md, hook, mode, torque, rpm = [], [], [], [], []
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
                             f"{', '.join(MODES)}")
        mode.append(m)
        where = f"measured CSV {str(path)!r} row {lineno}"
        q = _optional(row, cols.get("torque"), where, "torque")
        r = _optional(row, cols.get("rpm"), where, "rpm")
        if not np.isnan(q) and m not in ROTATING:
            raise InputError(f"{where}: a torque in mode {m} (no rotation); give torques only in rows of "
                             f"{', '.join(ROTATING)}, or leave the torque cell blank")
        if not np.isnan(q) and not (np.isnan(r) or r > 0):
            raise InputError(f"{where}: a torque with rpm {r:g} (no rotation); give the rotary speed (> 0) or "
                             "leave the torque cell blank")
        torque.append(cols["torque"][1].to_si(q) if "torque" in cols else q)
        rpm.append(r)
    return Measured(np.array(md), np.array(hook), tuple(mode), str(path),
                    np.array(torque) if "torque" in cols else None, np.array(rpm) if "rpm" in cols else None)


def _optional(row: list[str], col: tuple[int, Conversion | None] | None, where: str, what: str) -> float:
    """The number in an optional column of `row` (NaN: no column or a blank cell)."""
    if col is None or col[0] >= len(row) or not row[col[0]].strip():
        return math.nan
    try:
        v = float(row[col[0]])
    except ValueError:
        raise InputError(f"{where}: expected a number or a blank for the {what}, got {row[col[0]]!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{where}: the {what} {row[col[0]]!r} is not finite; give a number or leave it blank")
    return v
