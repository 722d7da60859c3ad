"""Questions over a results file or sweep store: swept keys, their values, groups, tables, instance selection."""

from __future__ import annotations

import json
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..io.results import ROTATION_SUMMARY, Results, open_results
from .measures import AnalysisError

# ----------------------------------------------------------------------------- swept keys and selection


def open_store(path: str | Path) -> Results:
    """open_results (kept as the analysis layer's entry point; list values come with the Results)."""
    return open_results(path)


def column_values(res: Results) -> dict[str, list]:
    """The lists behind list-valued swept keys (key -> list)."""
    return res.column_values


def swept_keys(res: Results) -> list[str]:
    """Swept keys of a sweep store, in sweep-file order."""
    try:
        keys = json.loads(res.attrs.get("swept_keys", "[]"))
    except ValueError:
        keys = []
    return [k for k in keys if k in res.columns] + [k for k in res.columns if k not in keys]


def display_values(res: Results, key: str) -> list:
    """Per-instance values of a swept key for labels and grouping: floats, strings, or (for list-valued
    keys) tuples when the list is known, else the index; None for baselines."""
    col = res.columns[key]
    lists = column_values(res).get(key)
    out = []
    for x in col:
        if isinstance(x, str):
            out.append(x or None)
        elif lists is not None:
            out.append(None if int(x) < 0 else tuple(lists[int(x)]) if isinstance(lists[int(x)], list)
                       else lists[int(x)])
        elif np.issubdtype(type(x), np.integer):
            out.append(None if int(x) < 0 else int(x))
        else:
            out.append(None if not np.isfinite(x) else float(x))
    return out


TABLE_SCALARS = ("wob_mean_n", "delta_wob_n", "wob_std_n", "hook_load_n", "max_tension_fluctuation_n",
                 "max_acceleration_string_m_s2")
"""The per-instance scalars of `scalar_table` (SI: N, m/s2)."""
ROTATION_TABLE_SCALARS = ROTATION_SUMMARY
"""The scalars `scalar_table` adds when an instance of the store turns (engineering.md §18: mean and peak surface
torque in N m, toolface excursion in deg)."""


def table_scalars(res: Results) -> tuple[str, ...]:
    """The scalars of `scalar_table` for `res`: `TABLE_SCALARS`, then `ROTATION_TABLE_SCALARS` where an instance
    turns."""
    turning = any(res.turns(i) for i in range(res.n_instances))
    return TABLE_SCALARS + (ROTATION_TABLE_SCALARS if turning else ())


def scalar_table(res: Results, by: Sequence[str] = (), baselines: bool = False) -> tuple[list[str], list[list]]:
    """Per-instance scalars (`table_scalars`, in SI) with the swept keys' values -> (header, rows).

    Without `by`: one row per instance (`instance`, every swept key, the scalars). With `by`: one row per
    distinct combination of those keys, the scalars averaged over its instances (NaN-aware), then `count`.
    Tools-off baselines are left out unless `baselines`. Layouts show as their positions ("750/1500/2250").
    """
    cols = dict(res.columns)
    keys = list(by) or list(cols)
    for k in keys:
        if k not in cols:
            raise AnalysisError(f"--by {k!r}: not a swept key of this store (swept: {', '.join(cols) or 'none'})")
    keep = np.ones(res.n_instances, bool) if baselines else res.data["is_baseline"] == 0
    values = {k: [("-" if v is None else "/".join(f"{x:g}" for x in v) if isinstance(v, tuple) else v)
                  for v in display_values(res, k)] for k in keys}
    groups: dict[tuple, list[int]] = {}
    for i in np.flatnonzero(keep):
        groups.setdefault(tuple(values[k][i] for k in keys) if by else (int(i),), []).append(int(i))
    scalars = table_scalars(res)
    head = (list(keys) if by else ["instance", *keys]) + list(scalars) + (["count"] if by else [])
    rows = []
    for g, members in groups.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN group stays NaN
            nums = [float(np.nanmean(res.data[c][members])) for c in scalars]
        label = list(g) if by else [g[0], *[values[k][g[0]] for k in keys]]
        rows.append([*label, *nums] + ([len(members)] if by else []))
    return head, rows


def key_groups(res: Results) -> list[tuple[str, ...]]:
    """Swept keys grouped as they vary: keys zipped in one [[grid]] table form one group (e.g.
    tools.arrangement with tools.shaker_positions_m); every other swept key is a group of its own."""
    groups: list[tuple[str, ...]] = []
    text = res.attrs.get("sweep_toml", "")
    try:
        grid = tomllib.loads(text).get("grid", []) if text else []
    except tomllib.TOMLDecodeError:
        grid = []
    for g in grid:
        keys = tuple(k for k in g.get("keys", []) if k in res.columns)
        if len(keys) > 1:
            groups.append(keys)
    seen = {k for g in groups for k in g}
    return groups + [(k,) for k in swept_keys(res) if k not in seen]


def group_of(res: Results, key: str) -> tuple[str, ...]:
    return next((g for g in key_groups(res) if key in g), (key,))


def group_values(res: Results, group: Sequence[str]) -> list:
    """Per-instance values of a key group: the key's display values for a single key, else a label
    joining the keys' values (e.g. 'earthworm [2250, 1500, 750]'); None for baselines."""
    if len(group) == 1:
        return display_values(res, group[0])
    cols = [display_values(res, k) for k in group]
    out = []
    for vals in zip(*cols):
        if all(v is None for v in vals):
            out.append(None)
            continue
        out.append(" ".join("[" + ", ".join(f"{x:g}" for x in v) + "]" if isinstance(v, tuple) else
                            (v if isinstance(v, str) else f"{v:g}") for v in vals))
    return out


def monte_carlo_keys(res: Results) -> list[str]:
    """Keys sampled by a Monte-Carlo sweep (from the stored sweep file), else []."""
    text = res.attrs.get("sweep_toml", "")
    if not text:
        return []
    try:
        mc = tomllib.loads(text).get("monte_carlo", {})
    except tomllib.TOMLDecodeError:
        return []
    return [k for k in mc.get("params", {}) if k in res.columns]


SELECT_SPECIAL = ("instance", "arrangement", "is_baseline", "case_name")


def parse_selection(items: Sequence[str]) -> dict[str, list[str]]:
    """['key=value', ...] -> {key: [values]} (a key given twice matches either value)."""
    out: dict[str, list[str]] = {}
    for s in items:
        if "=" not in s:
            raise AnalysisError(f"--select {s!r}: write key=value, e.g. instance=0 or fluid.drag_n_s_m2=50")
        k, v = s.split("=", 1)
        out.setdefault(k.strip(), []).append(v.strip())
    return out


def _matches(stored: Any, wanted: str) -> bool:
    if stored is None:
        return False
    if isinstance(stored, str):
        return stored == wanted
    try:
        w = json.loads(wanted)
    except ValueError:
        w = wanted
    if isinstance(stored, tuple):
        if isinstance(w, list):
            return len(w) == len(stored) and np.allclose(np.asarray(w, float), np.asarray(stored, float))
        return False
    if isinstance(w, bool):
        w = int(w)
    if isinstance(w, str):
        low = w.lower()
        if low in ("true", "yes"):
            w = 1
        elif low in ("false", "no"):
            w = 0
        else:
            return False
    if isinstance(w, (int, float)):
        return bool(np.isclose(float(stored), float(w), rtol=1e-9, atol=1e-12))
    return False


def select_instances(res: Results, selection: Mapping[str, Sequence[str]] | Sequence[str],
                     include_baselines: bool = True) -> np.ndarray:
    """Indices of the instances matching every key of `selection` (key=value strings or a parsed dict).

    Keys: 'instance', 'arrangement', 'is_baseline', 'case_name', a swept key of the store (e.g.
    'tools.pressure_amplitude_pa', a list-valued key by its index or its JSON list), or a per-instance
    scalar dataset (e.g. 'frequency_hz'). A selection matching nothing raises AnalysisError.
    """
    sel = parse_selection(selection) if not isinstance(selection, Mapping) else dict(selection)
    keep = np.ones(res.n_instances, bool) if include_baselines else res.data["is_baseline"] == 0
    lists = column_values(res)
    for key, wanted in sel.items():
        index = None
        if key == "instance":
            vals: list = list(range(res.n_instances))
        elif key in ("arrangement", "case_name"):
            vals = list(res.strings.get(key, [""] * res.n_instances))
        elif key in res.columns:
            vals = display_values(res, key)
            if key in lists:   # list-valued: its index matches too
                index = [int(x) if int(x) >= 0 else None for x in res.columns[key]]
        elif key in res.data and np.ndim(res.data[key]) == 1:
            vals = [float(x) for x in res.data[key]]
        else:
            avail = ", ".join([*SELECT_SPECIAL, *res.columns])
            raise AnalysisError(f"--select {key}: no such key in this file (try {avail}, "
                                "or a per-instance dataset such as frequency_hz)")
        hit = np.array([any(_matches(v, w) or (index is not None and _matches(index[i], w)) for w in wanted)
                        for i, v in enumerate(vals)])
        keep &= hit
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        desc = " and ".join(f"{k}={'|'.join(v)}" for k, v in sel.items()) or "(none)"
        raise AnalysisError(f"the selection {desc} matches no instance of this file")
    return idx


def source_title(attrs: Mapping[str, Any]) -> str:
    """'sweep NAME' or 'case NAME' for figure titles (the hash stays in the file's metadata: `wormti info`)."""
    if attrs.get("sweep_name"):
        return f"sweep {attrs['sweep_name']}"
    return f"case {attrs.get('case_name', '?')}"


def arrangement_label(res: Results, i: int) -> str:
    return f"{res.strings['arrangement'][i]}-{int(res.data['n_shakers'][i])}"


def groups_by(res: Results, keys: Sequence[str], instances: Sequence[int] | None = None) -> dict[tuple, list[int]]:
    """Non-baseline instances grouped by the display values of `keys` (insertion order)."""
    idx = np.flatnonzero(res.data["is_baseline"] == 0) if instances is None else np.asarray(instances)
    vals = {k: display_values(res, k) if k in res.columns else [arrangement_label(res, i)
                                                                 for i in range(res.n_instances)]
            for k in keys}
    out: dict[tuple, list[int]] = {}
    for i in idx:
        out.setdefault(tuple(vals[k][i] for k in keys), []).append(int(i))
    return out
