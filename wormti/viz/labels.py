"""Names and display units of what figures show: swept keys, per-instance scalars, instances (legend labels),
and the data behind a figure in a unit system (`wormti.units.DISPLAY`: "si" kN, MPa, m; "field" klbf, psi, ft)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import analysis as an
from ..io.results import SCHEMA, Results
from ..units import KEY_SUFFIXES, display_unit, kind_of_key, unit_of_key

KEY_LABELS: dict[str, str] = {
    "tools.pressure_amplitude_pa": "pulse amplitude P0",
    "tools.frequency_hz": "frequency f",
    "fluid.drag_n_s_m2": "mud drag c",
    "tools.shaker_spacing_m": "shaker spacing",
    "fluid.pulse_speed_m_s": "pulse speed a",
    "friction.static": "static friction mu_s",
    "friction.dynamic": "dynamic friction mu_d",
    "tools.arrangement": "arrangement",
    "tools.shaker_positions_m": "shaker layout (measured depth)",
    "tools.shaker_above_bit_m": "shaker layout (above the bit)",
}
"""Axis names of swept keys; their units come from the key and the unit system."""

SHORT = {"tools.pressure_amplitude_pa": "P0", "tools.frequency_hz": "f", "fluid.drag_n_s_m2": "c",
         "tools.shaker_spacing_m": "spacing", "fluid.pulse_speed_m_s": "a", "friction.static": "mu_s",
         "friction.dynamic": "mu_d", "tools.arrangement": "arrangement", "tools.shaker_positions_m": "layout"}
"""Short names of swept keys in legend labels."""

SCALAR_NAMES = {"wob_mean_n": "mean WOB", "delta_wob_n": "WOB gain delta WOB", "wob_std_n": "WOB standard deviation",
                "max_tension_fluctuation_n": "max tension fluctuation"}
"""Axis names of the usual per-instance scalars (others take their dataset's long name)."""


def key_label(key: str, units: str = "si") -> tuple[str, str, float]:
    """(name, display unit, factor SI -> display) of a swept key in a unit system."""
    name = KEY_LABELS.get(key, key.split(".")[-1])
    unit = unit_of_key(key)
    if unit == "1" or key == "tools.arrangement":
        return name, "", 1.0
    return (name, *display_unit(unit, units, key))


def axis_text(name: str, unit: str) -> str:
    """"name (unit)", or the name alone for a dimensionless quantity."""
    return f"{name} ({unit})" if unit else name


def scalar_label(name: str, units: str = "si") -> tuple[str, float]:
    """Axis label and factor SI -> display of a per-instance dataset in a unit system."""
    unit, long = SCHEMA[name][1], SCHEMA[name][2]
    short = SCALAR_NAMES.get(name, long)
    if unit == "1":
        return short, 1.0
    shown, f = display_unit(unit, units, name)
    return axis_text(short, shown), f


def layout_text(values, unit: str, factor: float) -> str:
    """A shaker layout (m) as "[a, b, c] unit" in the display unit."""
    return "[" + ", ".join(f"{x * factor:.6g}" for x in values) + f"] {unit}"


def fmt(v: Any, key: str | None = None, units: str = "si") -> str:
    """A swept key's value as a tick or legend text, in the display unit of `key` when given."""
    if v is None:
        return "-"
    if isinstance(v, tuple):
        if key is not None and kind_of_key(key) is not None and all(isinstance(x, (int, float)) for x in v):
            _, unit, f = key_label(key, units)  # a layout in the display unit
            return layout_text(v, unit, f)
        return "[" + ", ".join(f"{x:g}" for x in v) + "]"
    if isinstance(v, str):
        return v
    if key is not None:
        _, unit, f = key_label(key, units)
        return f"{v * f:.6g}{(' ' + unit) if unit else ''}"
    return f"{v:g}"


def instance_label(res: Results, i: int, units: str = "si") -> str:
    """A legend label: the swept values (sweep stores) or the tools (single runs; positions are measured
    depths of the shaker centres)."""
    d = res.data
    if d["is_baseline"][i]:
        return f"#{i} tools off (baseline)"
    if res.columns:
        return f"#{i} " + ", ".join(_swept_parts(res, i, units))
    arr = res.strings.get("arrangement", ["?"] * res.n_instances)[i]
    if arr == "none":
        return f"#{i} no tools"
    pos = d["shaker_positions_m"][i]
    (lu, lf), (pu, pf) = display_unit("m", units), display_unit("Pa", units)
    # to the unit and four figures: a legend, not a table (the file holds the exact values)
    pos = ", ".join(f"{x * lf:.0f}" for x in pos[np.isfinite(pos)])
    return f"#{i} {arr} at MD [{pos}] {lu}, {d['pressure_amplitude_pa'][i] * pf:.4g} {pu}, {d['frequency_hz'][i]:g} Hz"


def _swept_parts(res: Results, i: int, units: str) -> list[str]:
    """"name=value" of each swept key of instance i (an arrangement with its shaker count)."""
    parts = []
    for k in an.swept_keys(res):
        if k == "tools.shaker_positions_m" and "tools.arrangement" in res.columns:
            continue
        if k == "tools.arrangement":
            parts.append(f"{res.strings['arrangement'][i]}-{int(res.data['n_shakers'][i])}")
            continue
        v = an.display_values(res, k)[i]
        if isinstance(v, tuple) and kind_of_key(k) is not None:  # a layout, in the display unit
            v = layout_text(v, *display_unit(unit_of_key(k), units))
        shown = fmt(v, k if not isinstance(v, (str, tuple)) else None, units)
        parts.append(f"{SHORT.get(k, k.split('.')[-1])}={shown}")
    return parts


def data_in_units(data: Mapping[str, np.ndarray], units: str = "si") -> dict[str, np.ndarray]:
    """The data behind a figure in a unit system: in "field", each column with a unit suffix converted and
    renamed for its display unit (`md_m` -> `md_ft`, `wob_n[3]` -> `wob_klbf[3]`); "si" returns it as it is."""
    if units == "si":
        return dict(data)
    out = {}
    for name, col in data.items():
        base, _, index = name.partition("[")
        kind = kind_of_key(base)
        col = np.asarray(col)
        if kind is None or col.dtype.kind not in "fiuO":
            out[name] = col
            continue
        unit, f = display_unit(kind.unit, units, base)
        suffix = next(s for s, k in KEY_SUFFIXES if k == kind.name and base.endswith(s))
        tag = unit.replace("/", "_per_").replace(" ", "_")
        # object columns: a swept key's values, numbers or layouts (JSON lists), or words (kept)
        out[f"{base[: -len(suffix)]}_{tag}" + (f"[{index}" if index else "")] = col * f if col.dtype.kind != "O" \
            else np.array([_scaled(v, f) for v in col], dtype=object)
    return out


def _scaled(v, f: float):
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
        return float(v) * f
    if isinstance(v, str) and v.startswith("["):
        try:
            return json.dumps([x * f for x in json.loads(v)])
        except (ValueError, TypeError):
            return v
    return v
