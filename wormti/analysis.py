"""Analysis of Results: steady state, stick-slip, shaker action distance, friction released, instance
selection, and the paper-agreement verdicts used by `wormti reproduce` (NumPy only, no plotting).

Units: SI throughout (s, m, N, N/m, m/s); fractions are dimensionless. Every function that takes a
Results works on one instance at a time unless it says otherwise; baselines are instances too.
"""

from __future__ import annotations

import json
import math
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .results import Results, open_results


class AnalysisError(ValueError):
    """A question the data cannot answer (no such instance, key or selection); the message says why."""


# ----------------------------------------------------------------------------- series measures


@dataclass(frozen=True)
class SteadyState:
    """When a series settles: `time_s` is the first time after which its running mean stays within
    `band` of `final_mean` (NaN if it never does); `reached` is True when that happens before the final
    window starts (so the series was steady for longer than the window used to define 'final')."""

    time_s: float
    reached: bool
    final_mean: float
    band: float
    final_window_s: tuple[float, float]


def running_mean(time_s: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """Trailing mean of `x` over (t - window_s, t] at every sample (fewer samples at the start)."""
    t = np.asarray(time_s, dtype=float)
    x = np.asarray(x, dtype=float)
    c = np.concatenate([[0.0], np.cumsum(x)])
    lo = np.searchsorted(t, t - window_s, side="right")
    hi = np.arange(1, t.size + 1)
    return (c[hi] - c[lo]) / (hi - lo)


def steady_state(time_s: np.ndarray, x: np.ndarray, final_window_s: float | None = None, rel_tol: float = 0.05,
                 abs_tol: float = 0.0, smooth_s: float | None = None) -> SteadyState:
    """Steady-state detection of a series x(t) (any unit; `abs_tol` in that unit).

    The final mean is the mean of x over the last `final_window_s` seconds (default: the last 20 % of the
    record). The band is `max(rel_tol * |final mean|, abs_tol)`. The running mean is a trailing mean
    over `smooth_s` seconds (default: the final window) that removes the oscillation of the excitation.
    """
    t = np.asarray(time_s, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1 or t.shape != x.shape or t.size < 2:
        raise AnalysisError("steady_state needs 1-D time and series of the same length (>= 2 samples)")
    span = t[-1] - t[0]
    w = 0.2 * span if final_window_s is None else float(final_window_s)
    if not 0 < w <= span:
        raise AnalysisError(f"final_window_s must lie in (0, {span:g}] s")
    t_fin = t[-1] - w
    fin = t >= t_fin
    m = float(np.mean(x[fin]))
    band = max(rel_tol * abs(m), abs_tol)
    rm = running_mean(t, x, w if smooth_s is None else float(smooth_s))
    out = np.abs(rm - m) > band
    if out[-1]:
        return SteadyState(float("nan"), False, m, band, (float(t_fin), float(t[-1])))
    k = int(np.flatnonzero(out)[-1]) + 1 if out.any() else 0
    ts = float(t[k])
    return SteadyState(ts, bool(ts <= t_fin), m, band, (float(t_fin), float(t[-1])))


def stick_slip_cycles(velocity_m_s: np.ndarray, tol_m_s: float = 1e-6) -> int:
    """Stick-slip cycles of a velocity series: transitions from stuck (|v| <= tol) to slipping."""
    moving = np.abs(np.asarray(velocity_m_s, dtype=float)) > tol_m_s
    return int(np.count_nonzero(moving[1:] & ~moving[:-1]))


def oscillation_cycles(x: np.ndarray, hysteresis: float) -> int:
    """Cycles of a series counted as rise-then-fall reversals larger than `hysteresis` (the series' unit).

    A zig-zag counter: the series must fall `hysteresis` below its last maximum to count a peak, and rise
    `hysteresis` above its last minimum to arm the next one, so noise smaller than that is ignored.
    """
    x = np.asarray(x, dtype=float)
    if x.size < 2 or not hysteresis > 0:
        return 0
    count = 0
    rising = None
    hi = lo = x[0]
    for v in x[1:]:
        if rising is not False:
            hi = max(hi, v)
            if v <= hi - hysteresis:
                if rising:
                    count += 1
                rising, lo = False, v
        if rising is not True:
            lo = min(lo, v)
            if v >= lo + hysteresis:
                rising, hi = True, v
    return count


def window_mask(time_s: np.ndarray, start_s: float, end_s: float | None = None) -> np.ndarray:
    t = np.asarray(time_s)
    return (t >= start_s) & (t <= (t[-1] if end_s is None else end_s))


def fluctuation(x: np.ndarray) -> float:
    """Relative fluctuation std/|mean| (dimensionless; NaN for a zero mean)."""
    x = np.asarray(x, dtype=float)
    m = float(np.mean(x)) if x.size else float("nan")
    return float(np.std(x) / abs(m)) if m != 0 and math.isfinite(m) else float("nan")


def stick_slip(res: Results, i: int, start_s: float | None = None, v_tol_m_s: float = 1e-6,
               wob_hysteresis_n: float | None = None) -> dict[str, float]:
    """Stick-slip measures of instance i over [start_s, end] (default: its evaluation window).

    stuck_fraction_mean (1): mean fraction of nodes stuck; stuck_fraction_max (1);
    top_stick_slip_cycles: stuck-to-slipping transitions of the top velocity; wob_cycles: WOB reversals
    larger than `wob_hysteresis_n` (default 2 % of the mean WOB, at least 1 N); wob_fluctuation (1):
    std/mean of the WOB; wob_cycles_per_s (1/s).
    """
    _check_instance(res, i)
    t0 = float(res.data["eval_start_s"][i]) if start_s is None else float(start_s)
    m = window_mask(res.time_s, t0)
    wob = res.data["wob_n"][i][m]
    sf = res.data["stuck_fraction"][i][m]
    mean = float(np.mean(wob)) if wob.size else float("nan")
    h = max(0.02 * abs(mean), 1.0) if wob_hysteresis_n is None else float(wob_hysteresis_n)
    dur = float(res.time_s[m][-1] - res.time_s[m][0]) if m.sum() > 1 else float("nan")
    cyc = oscillation_cycles(wob, h) if wob.size else 0
    return {
        "stuck_fraction_mean": float(np.mean(sf)) if sf.size else float("nan"),
        "stuck_fraction_max": float(np.max(sf)) if sf.size else float("nan"),
        "top_stick_slip_cycles": stick_slip_cycles(res.data["top_velocity_m_s"][i][m], v_tol_m_s),
        "wob_cycles": cyc,
        "wob_cycles_per_s": cyc / dur if dur > 0 else float("nan"),
        "wob_fluctuation": fluctuation(wob),
    }


def wob_steady_state(res: Results, i: int, **kw) -> SteadyState:
    """Steady state of instance i's WOB, searched from its generator start on."""
    _check_instance(res, i)
    m = res.time_s >= float(res.data["start_s"][i])
    if m.sum() < 2:
        m = np.ones_like(res.time_s, dtype=bool)
    return steady_state(res.time_s[m], res.data["wob_n"][i][m], **kw)


# ----------------------------------------------------------------------------- along the string


def md_of(res: Results, i: int) -> np.ndarray:
    """Measured depths (m) of instance i's nodes (a 2-D md_m is NaN-padded per instance)."""
    md = np.asarray(res.md_m)
    return md if md.ndim == 1 else md[i]


def cell_lengths(md_m: np.ndarray) -> np.ndarray:
    """Control-volume length (m) of every node: half cells at both ends; NaN nodes get 0."""
    md = np.asarray(md_m, dtype=float)
    ok = np.isfinite(md)
    s = md[ok]
    out = np.zeros(md.shape)
    if s.size < 2:
        return out
    mid = 0.5 * (s[1:] + s[:-1])
    edges = np.concatenate([[s[0]], mid, [s[-1]]])
    out[ok] = np.diff(edges)
    return out


def action_distances(md_m: np.ndarray, rms_velocity_m_s: np.ndarray, shaker_positions_m: Sequence[float],
                     rop_m_s: float) -> np.ndarray:
    """Effective action distance of each shaker: the contiguous depth range around it where the RMS
    velocity exceeds the ROP. Returns (S, 2) measured depths (upper, lower) in m; (NaN, NaN) for a shaker
    whose own node does not exceed the ROP or a NaN position. Overlapping shakers share one range."""
    md = np.asarray(md_m, dtype=float)
    v = np.asarray(rms_velocity_m_s, dtype=float)
    ok = np.isfinite(md)
    md, v = md[ok], v[ok]
    hot = v > rop_m_s
    out = np.full((len(shaker_positions_m), 2), np.nan)
    for k, x in enumerate(shaker_positions_m):
        if not np.isfinite(x) or md.size == 0:
            continue
        p = int(np.argmin(np.abs(md - x)))
        if not hot[p]:
            continue
        lo = p
        while lo > 0 and hot[lo - 1]:
            lo -= 1
        hi = p
        while hi < md.size - 1 and hot[hi + 1]:
            hi += 1
        out[k] = md[lo], md[hi]
    return out


def friction_released(md_m: np.ndarray, normal_force_n_per_m: np.ndarray, mu_s: float, mu_d: float,
                      sliding: np.ndarray | None = None) -> float:
    """Friction released (N) when the nodes in `sliding` (default: all) go from static to dynamic friction:
    sum over those nodes of (mu_s - mu_d) * contact force per length (N/m) * control-volume length (m)."""
    fn = np.nan_to_num(np.asarray(normal_force_n_per_m, dtype=float))
    cell = cell_lengths(md_m)
    mask = np.ones(fn.shape, bool) if sliding is None else np.asarray(sliding, bool)
    return float((mu_s - mu_d) * np.sum(np.abs(fn[mask]) * cell[mask]))


def rop_of(res: Results, i: int | None = None) -> float:
    """The ROP (m/s) of the case that made `res` (instance i's, where the sweep varies it)."""
    key = "drilling.rop_m_s"
    if i is not None and key in res.columns and np.isfinite(res.columns[key][i]):
        return float(res.columns[key][i])
    return float(case_raw(res)["drilling"]["rop_m_s"])


def case_raw(res: Results | Mapping[str, Any]) -> dict:
    """The resolved case (dict, defaults filled) stored with a results file (`case_toml`, or a sweep
    store's `base_case_toml`)."""
    from .casefile import CaseError, resolve

    attrs = res.attrs if isinstance(res, Results) else res
    text = attrs.get("case_toml") or attrs.get("base_case_toml")
    if not text:
        raise AnalysisError("this file stores no case (attribute case_toml / base_case_toml is missing)")
    try:
        return resolve(tomllib.loads(text))
    except (tomllib.TOMLDecodeError, CaseError) as exc:
        raise AnalysisError(f"the stored case does not load: {exc}") from None


def shaker_measures(res: Results, i: int, rop_m_s: float | None = None) -> dict[str, Any]:
    """Per instance: action distances (m, RMS velocity > ROP), friction released (N) by the sliding nodes
    (RMS v > ROP) and over the whole string, the fraction of the string that slides, and the range around
    each shaker where the RMS acceleration stays above half its value near the shaker (m)."""
    _check_instance(res, i)
    rop = rop_of(res, i) if rop_m_s is None else float(rop_m_s)
    md = md_of(res, i)
    rms = res.data["rms_velocity_m_s"][i]
    pos = res.data["shaker_positions_m"][i]
    pos = pos[np.isfinite(pos)]
    ranges = action_distances(md, rms, pos, rop)
    fn = res.data["static_normal_force_n_per_m"][i]
    mu_s, mu_d = float(res.data["friction_static"][i]), float(res.data["friction_dynamic"][i])
    slide = np.nan_to_num(rms) > rop
    cell = cell_lengths(md)
    length = float(cell.sum())
    acc = res.data["rms_acceleration_m_s2"][i] if "rms_acceleration_m_s2" in res.data else None
    half = np.full((pos.size, 2), np.nan)
    if acc is not None and pos.size:
        ok = np.isfinite(md)
        for k, x in enumerate(pos):
            p = int(np.argmin(np.abs(np.where(ok, md, np.inf) - x)))
            lo, hi = max(p - 2, 0), p + 3                  # the shaker's own element dips: take its neighbourhood
            half[k] = action_distances(md, acc, [x], 0.5 * float(np.nanmax(acc[lo:hi])))[0]
    return {
        "acceleration_half_ranges_m": half,
        "shaker_positions_m": pos,
        "action_ranges_m": ranges,
        "action_lengths_m": ranges[:, 1] - ranges[:, 0],
        "friction_released_n": friction_released(md, fn, mu_s, mu_d, slide),
        "friction_released_all_n": friction_released(md, fn, mu_s, mu_d),
        "sliding_fraction": float(cell[slide].sum() / length) if length > 0 else float("nan"),
        "rop_m_s": rop,
    }


def _check_instance(res: Results, i: int) -> None:
    if not 0 <= int(i) < res.n_instances:
        raise AnalysisError(f"instance {i} does not exist (the file holds 0..{res.n_instances - 1})")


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


TABLE_SCALARS = ("wob_mean_n", "delta_wob_n", "wob_std_n", "max_tension_fluctuation_n",
                 "max_acceleration_string_m_s2")
"""The per-instance scalars of `scalar_table` (SI: N, m/s2)."""


def scalar_table(res: Results, by: Sequence[str] = (), baselines: bool = False) -> tuple[list[str], list[list]]:
    """Per-instance scalars (`TABLE_SCALARS`, in SI) with the swept keys' values -> (header, rows).

    Without `by`: one row per instance (`instance`, every swept key, the scalars). With `by`: one row per
    distinct combination of those keys, the scalars averaged over its instances (NaN-aware), then `count`.
    Tools-off baselines are left out unless `baselines`. Layouts show as their positions ("750/1500/2250").
    """
    cols = dict(res.columns)
    keys = list(by) or list(cols)
    for k in keys:
        if k not in cols:
            raise ValueError(f"--by {k!r}: not a swept key of this store (swept: {', '.join(cols) or 'none'})")
    keep = np.ones(res.n_instances, bool) if baselines else res.data["is_baseline"] == 0
    values = {k: [("-" if v is None else "/".join(f"{x:g}" for x in v) if isinstance(v, tuple) else v)
                  for v in display_values(res, k)] for k in keys}
    groups: dict[tuple, list[int]] = {}
    for i in np.flatnonzero(keep):
        groups.setdefault(tuple(values[k][i] for k in keys) if by else (int(i),), []).append(int(i))
    head = (list(keys) if by else ["instance", *keys]) + list(TABLE_SCALARS) + (["count"] if by else [])
    rows = []
    for g, members in groups.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN group stays NaN
            nums = [float(np.nanmean(res.data[c][members])) for c in TABLE_SCALARS]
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
    """'sweep NAME (hash)' or 'case NAME (hash)' for figure titles."""
    if attrs.get("sweep_name"):
        return f"sweep {attrs['sweep_name']} ({str(attrs.get('sweep_hash', ''))[:10]})"
    return f"case {attrs.get('case_name', '?')} ({str(attrs.get('case_hash', ''))[:10]})"


# ----------------------------------------------------------------------------- paper agreement


AGREES, PARTLY, DISAGREES, UNTESTED = "agrees", "partly", "disagrees", "not tested"


@dataclass
class Claim:
    """One statement of the paper and what wormti finds about it."""

    figure: str
    quote: str
    verdict: str
    finding: str
    numbers: dict[str, Any] = field(default_factory=dict)


QUOTES = {
    "fig4": "single-point vibration drilling has the lowest weight on bit, which indicates that single-point "
            "vibration drilling has the worst friction reduction effect. The order of the remaining three tested "
            "manners from worst to best are three-point earthworm-like drilling, three-point vibration drilling "
            "and five-point earthworm-like drilling.",
    "fig4_stick": "However, the stick-slip is alleviated to a certain extent under vibrating conditions.",
    "fig5": "The five-point earthworm-like drilling (i.e., BHA-6) has the lowest maximum and average velocity, "
            "which means the motion of the drill-string in this manner is relatively gentle and homogeneous.",
    "fig6": "root mean square acceleration of all vibration manners is nearly the same and attains the maximum "
            "value at the position of the shakers.",
    "fig7a": "From Fig 7A, the mean value of weight on bit increases gradually with the increase in the amplitude "
             "of the pulse pressure, while the fluctuation of weight on bit and stick-slip decrease with the "
             "increase in the amplitude of the pulse pressure.",
    "fig7b": "From Fig 7B, WOB first increases and then decreases with the increase in frequency and reaches a "
             "maximum value when $f = 96$ Hz, which means 96 Hz is the optimum frequency for this case.",
    "fig8": "From Fig 8, the increase in WOB increases with the increase in the pulse pressure amplitude and "
            "frequency at low frequency.",
    "fig9": "From Fig 9A, the maximum and fluctuation amplitude of weight on bit increase as the distance between "
            "shakers decreases.",
    "fig9_action": "In addition, it can be observed from Fig 9C that each shaker has an effective action distance.",
    "fig10": "Based on the preceding analysis, we conclude that phase difference has little influence on "
             "drill-string friction reduction and load transfer.",
    "fig11": "From Fig 11, WOB increases about 30 KN after optimizing the positions of the shakers in the "
             "drill-string. The new positions of the shakers are 2684 m, 3300 m and 3921 m. Compared with their "
             "initial positions, the shakers move toward the bottom of the well.",
    "fig11_close": "In addition, the shakers move close to one another after position optimization because of the "
                   "influence of shaker position on weight on bit, as discussed in the section Influence factors.",
}

PAPER_ARRANGEMENT_ORDER = ("single-1", "earthworm-3", "multi-3", "earthworm-5")
"""The paper's Fig 4 order, worst to best: BHA-1, BHA-3, BHA-2, BHA-4."""
BHA = {"single-1": "BHA-1 single", "multi-3": "BHA-2 multi-point (3)", "earthworm-3": "BHA-3 earthworm (3)",
       "earthworm-5": "BHA-4 earthworm (5)"}
DRAG_KEY = "fluid.drag_n_s_m2"
DEFAULT_DRAG = 50.0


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


def _combine(statuses: Sequence[bool]) -> str:
    if not statuses:
        return UNTESTED
    if all(statuses):
        return AGREES
    return PARTLY if any(statuses) else DISAGREES


def _monotone(y: np.ndarray, sign: int, rel_tol: float = 0.01) -> bool:
    """y rises (sign=+1) or falls (-1) with its index, allowing dips of rel_tol * range."""
    y = np.asarray(y, float)
    if y.size < 2 or not np.all(np.isfinite(y)):
        return False
    tol = rel_tol * max(float(np.ptp(y)), 1e-12)
    return bool(np.all(sign * np.diff(y) >= -tol)) and sign * (y[-1] - y[0]) > 0


def _drag_groups(res: Results) -> dict[float | None, np.ndarray]:
    """Non-baseline instances per drag value (one group when drag is not swept)."""
    base = res.data["is_baseline"] == 0
    if DRAG_KEY not in res.columns:
        return {None: np.flatnonzero(base)}
    d = res.columns[DRAG_KEY]
    return {float(v): np.flatnonzero(base & np.isclose(d, v)) for v in np.unique(d[np.isfinite(d)])}


def _curve(res: Results, idx: np.ndarray, key: str, y: str) -> tuple[np.ndarray, np.ndarray]:
    x = res.columns[key][idx].astype(float)
    xs = np.unique(x)
    return xs, np.array([np.mean(res.data[y][idx][x == v]) for v in xs])


def _kn(v) -> Any:
    return np.round(np.asarray(v, float) * 1e-3, 2).tolist()


def verdict_arrangements(res: Results) -> list[Claim]:
    """Fig 4-6: order of the arrangements by mean WOB (per drag), velocity and acceleration along the string."""
    claims = []
    order_ok, per_drag = [], {}
    vel_ok, vel_nums = [], {}
    acc_ok, acc_nums = [], {}
    stick_ok, stick_nums = [], {}
    for drag, idx in _drag_groups(res).items():
        g = groups_by(res, ["arrangement"], idx)
        wob = {k[0]: float(np.mean(res.data["wob_mean_n"][v])) for k, v in g.items()}
        have = [a for a in PAPER_ARRANGEMENT_ORDER if a in wob]
        found = sorted(wob, key=wob.get)
        tag = _drag_tag(drag)
        per_drag[tag] = {"order_worst_to_best": [BHA.get(a, a) for a in found],
                         "mean_wob_kn": {BHA.get(a, a): _kn(wob[a]) for a in found}}
        if len(have) >= 2:
            order_ok.append([a for a in found if a in have] == have)
        if "earthworm-5" in wob:
            mv = {a: float(np.nanmean(res.data["max_velocity_m_s"][v])) for (a,), v in g.items()}
            rv = {a: float(np.nanmean(res.data["rms_velocity_m_s"][v])) for (a,), v in g.items()}
            vel_ok.append(min(mv, key=mv.get) == "earthworm-5" and min(rv, key=rv.get) == "earthworm-5")
            vel_nums[tag] = {"string_mean_max_velocity_m_s": {BHA.get(a, a): round(x, 5) for a, x in mv.items()},
                             "string_mean_rms_velocity_m_s": {BHA.get(a, a): round(x, 5) for a, x in rv.items()}}
        near, spread, peak = [], {}, {}
        for (a,), v in g.items():
            for i in v:
                rms = res.data["rms_acceleration_m_s2"][i]
                md = md_of(res, i)
                pos = res.data["shaker_positions_m"][i]
                pos = pos[np.isfinite(pos)]
                p = int(np.nanargmax(rms))
                near.append(bool(pos.size) and float(np.min(np.abs(pos - md[p]))) <= 2.5 * _spacing(md))
                peak.setdefault(BHA.get(a, a), []).append(round(float(md[p]), 1))
            spread[BHA.get(a, a)] = round(float(np.nanmean(res.data["rms_acceleration_m_s2"][v])), 4)
        if near:
            acc_ok += near
            acc_nums[tag] = {"peak_rms_acceleration_at_a_shaker": f"{sum(near)} of {len(near)} instances",
                             "peak_rms_acceleration_md_m": peak,
                             "string_mean_rms_acceleration_m_s2": spread}
        base = [i for i in np.flatnonzero(res.data["is_baseline"] == 1)
                if drag is None or np.isclose(res.data["drag_n_s_m2"][i], drag)]
        if base:
            b = stick_slip(res, base[0])["stuck_fraction_mean"]
            tools = {BHA.get(a, a): float(np.mean([stick_slip(res, i)["stuck_fraction_mean"] for i in v]))
                     for (a,), v in g.items()}
            stick_ok.append(all(x < b for x in tools.values()))
            stick_nums[tag] = {"stuck_fraction_tools_off": round(b, 4),
                               "stuck_fraction_with_tools": {k: round(x, 4) for k, x in tools.items()}}
    st = _combine(order_ok)
    found_txt = "; ".join(f"{tag}: " + " < ".join(f"{k} {v:.1f}" for k, v in d["mean_wob_kn"].items())
                          for tag, d in per_drag.items())
    claims.append(Claim("Fig 4", QUOTES["fig4"], st,
                        f"the paper's order (worst to best: {', '.join(BHA[a] for a in PAPER_ARRANGEMENT_ORDER)}) "
                        f"holds at {sum(order_ok)} of {len(order_ok)} drag values; mean WOB (kN) {found_txt}",
                        per_drag))
    claims.append(Claim("Fig 4", QUOTES["fig4_stick"], _combine(stick_ok),
                        f"the mean fraction of the string stuck is below the tools-off baseline's for every "
                        f"arrangement at {sum(stick_ok)} of {len(stick_ok)} drag values", stick_nums))
    low = "; ".join(
        f"{tag}: lowest max |v| {min(d['string_mean_max_velocity_m_s'], key=d['string_mean_max_velocity_m_s'].get)}, "
        f"lowest RMS v {min(d['string_mean_rms_velocity_m_s'], key=d['string_mean_rms_velocity_m_s'].get)}"
        for tag, d in vel_nums.items())
    claims.append(Claim("Fig 5", QUOTES["fig5"], _combine(vel_ok),
                        f"BHA-4 has the lowest string-mean max and RMS velocity at {sum(vel_ok)} of {len(vel_ok)} "
                        f"drag values ({low or 'no five-shaker layout in this store'})", vel_nums))
    claims.append(Claim("Fig 6", QUOTES["fig6"], _combine(acc_ok),
                        "the RMS acceleration peaks within 2.5 nodes of a shaker in "
                        + "; ".join(f"{k}: {v['peak_rms_acceleration_at_a_shaker']}" for k, v in acc_nums.items()),
                        acc_nums))
    return claims


def _spacing(md: np.ndarray) -> float:
    d = np.diff(np.asarray(md, float)[np.isfinite(md)])
    return float(np.median(d)) if d.size else 0.0


def _drag_tag(drag: float | None) -> str:
    """The key of a drag group in a verdict's numbers."""
    return "drag (n/a)" if drag is None else f"drag {drag:g} N s/m2"


def verdict_amplitude(res: Results, key: str = "tools.pressure_amplitude_pa") -> list[Claim]:
    """Fig 7A: mean WOB rises with the pulse amplitude; WOB fluctuation and stick-slip fall."""
    _need(res, key)
    up, down, nums = [], [], {}
    for drag, idx in _drag_groups(res).items():
        x, wob = _curve(res, idx, key, "wob_mean_n")
        ss = {i: stick_slip(res, i) for i in idx}
        fl = np.array([np.mean([ss[i]["wob_fluctuation"] for i in idx if res.columns[key][i] == v]) for v in x])
        sf = np.array([np.mean([ss[i]["stuck_fraction_mean"] for i in idx if res.columns[key][i] == v]) for v in x])
        up.append(_monotone(wob, +1))
        down.append(_monotone(fl, -1) and _monotone(sf, -1))
        tag = _drag_tag(drag)
        nums[tag] = {"amplitude_mpa": np.round(x * 1e-6, 3).tolist(), "mean_wob_kn": _kn(wob),
                     "wob_fluctuation_std_over_mean": np.round(fl, 4).tolist(),
                     "stuck_fraction_mean": np.round(sf, 4).tolist()}
    return [
        Claim("Fig 7A", QUOTES["fig7a"], _combine([all(up), all(down)]),
              f"mean WOB rises monotonically with amplitude at {sum(up)} of {len(up)} drag values ("
              + "; ".join(f"{t}: {d['mean_wob_kn'][0]:.1f} -> {d['mean_wob_kn'][-1]:.1f} kN over "
                          f"{d['amplitude_mpa'][0]:g}-{d['amplitude_mpa'][-1]:g} MPa" for t, d in nums.items())
              + f"); WOB fluctuation (std/mean) and the stuck fraction both fall at {sum(down)} of {len(down)} ("
              + "; ".join(f"{t}: fluctuation {d['wob_fluctuation_std_over_mean'][0]:.3f} -> "
                          f"{d['wob_fluctuation_std_over_mean'][-1]:.3f}, stuck {d['stuck_fraction_mean'][0]:.3f} -> "
                          f"{d['stuck_fraction_mean'][-1]:.3f}" for t, d in nums.items()) + ")", nums),
    ]


def verdict_frequency(res: Results, key: str = "tools.frequency_hz", paper_optimum_hz: float = 96.0) -> list[Claim]:
    """Fig 7B: an interior optimum in frequency (the paper: 96 Hz)."""
    _need(res, key)
    ok, nums = [], {}
    for drag, idx in _drag_groups(res).items():
        x, wob = _curve(res, idx, key, "wob_mean_n")
        k = int(np.argmax(wob))
        interior = 0 < k < x.size - 1
        ok.append(interior)
        tag = _drag_tag(drag)
        nums[tag] = {"frequency_hz": x.tolist(), "mean_wob_kn": _kn(wob), "optimum_hz": float(x[k]),
                     "interior": interior}
    opt = {k: v["optimum_hz"] for k, v in nums.items()}
    return [Claim("Fig 7B", QUOTES["fig7b"], _combine(ok),
                  f"interior optimum at {sum(ok)} of {len(ok)} drag values; optimum frequency "
                  + ", ".join(f"{f:g} Hz ({k})" for k, f in opt.items()) + f" (paper: {paper_optimum_hz:g} Hz)",
                  nums)]


def verdict_wriggle(res: Results, f_key: str = "tools.frequency_hz",
                    a_key: str = "tools.pressure_amplitude_pa") -> list[Claim]:
    """Fig 8: at low frequency the WOB gain rises with amplitude and with frequency."""
    _need(res, f_key)
    _need(res, a_key)
    amp_ok, freq_ok, nums = [], [], {}
    for drag, idx in _drag_groups(res).items():
        fs = np.unique(res.columns[f_key][idx])
        amps = np.unique(res.columns[a_key][idx])
        table = np.array([[np.mean(res.data["delta_wob_n"][idx][(res.columns[f_key][idx] == f)
                                                                 & (res.columns[a_key][idx] == a)])
                           for a in amps] for f in fs])
        amp_ok += [_monotone(row, +1) for row in table]
        freq_ok += [_monotone(col, +1) for col in table.T]
        tag = _drag_tag(drag)
        nums[tag] = {"frequency_hz": fs.tolist(), "amplitude_mpa": np.round(amps * 1e-6, 3).tolist(),
                     "delta_wob_kn[frequency][amplitude]": [_kn(r) for r in table]}
    st = _combine([_combine(amp_ok) == AGREES, _combine(freq_ok) == AGREES]) if amp_ok else UNTESTED
    if st == DISAGREES and (any(amp_ok) or any(freq_ok)):
        st = PARTLY
    return [Claim("Fig 8", QUOTES["fig8"], st,
                  f"delta WOB rises with amplitude in {sum(amp_ok)} of {len(amp_ok)} (frequency, drag) curves and "
                  f"with frequency in {sum(freq_ok)} of {len(freq_ok)} (amplitude, drag) curves", nums)]


def verdict_spacing(res: Results, key: str = "tools.shaker_spacing_m", rop_m_s: float | None = None) -> list[Claim]:
    """Fig 9: closer shakers give a higher maximum and a larger fluctuation of WOB; action distances."""
    _need(res, key)
    ok, nums, act = [], {}, {}
    rop = rop_of(res) if rop_m_s is None else rop_m_s
    for drag, idx in _drag_groups(res).items():
        x, wmax = _curve(res, idx, key, "wob_max_n")
        _, wstd = _curve(res, idx, key, "wob_std_n")
        _, wmean = _curve(res, idx, key, "wob_mean_n")
        ok.append(_monotone(wmax, -1) and _monotone(wstd, -1))
        tag = _drag_tag(drag)
        nums[tag] = {"spacing_m": x.tolist(), "max_wob_kn": _kn(wmax), "wob_std_kn": _kn(wstd),
                     "mean_wob_kn": _kn(wmean)}
        act[tag] = {}
        for v in x:
            i = int(idx[res.columns[key][idx] == v][0])
            m = shaker_measures(res, i, rop)
            act[tag][f"{v:g} m"] = {"action_ranges_m": np.round(m["action_ranges_m"], 1).tolist(),
                                    "rms_acceleration_half_ranges_m":
                                        np.round(m["acceleration_half_ranges_m"], 1).tolist(),
                                    "friction_released_kn": _kn(m["friction_released_n"]),
                                    "sliding_fraction": round(m["sliding_fraction"], 3)}
    length = float(cell_lengths(md_of(res, int(np.flatnonzero(res.data["is_baseline"] == 0)[0]))).sum())
    ranges = [np.asarray(r["action_ranges_m"], float) for t in act.values() for r in t.values()]
    bounded = [bool(np.all(np.isfinite(a)) and np.all(a[:, 1] - a[:, 0] < 0.99 * length)) for a in ranges]
    halves = [np.asarray(r["rms_acceleration_half_ranges_m"], float) for t in act.values() for r in t.values()]
    with warnings.catch_warnings():  # a layout whose ranges are all undefined gives an empty mean: NaN is right
        warnings.simplefilter("ignore", RuntimeWarning)
        mean_len = float(np.nanmean([np.nanmean(a[:, 1] - a[:, 0]) for a in ranges])) if ranges else float("nan")
        half_len = float(np.nanmean([np.nanmean(a[:, 1] - a[:, 0]) for a in halves])) if halves else float("nan")
    return [
        Claim("Fig 9", QUOTES["fig9"], _combine(ok),
              f"max WOB and WOB std both fall as the spacing grows at {sum(ok)} of {len(ok)} drag values ("
              + "; ".join(f"{t}: spacing {d['spacing_m']} m -> max WOB {d['max_wob_kn']} kN, std {d['wob_std_kn']} kN"
                          for t, d in nums.items()) + ")", nums),
        Claim("Fig 9", QUOTES["fig9_action"], _combine(bounded),
              f"the range around each shaker where the RMS velocity exceeds the ROP ({rop:g} m/s) is shorter than "
              f"the string in {sum(bounded)} of {len(bounded)} layouts (mean range {mean_len:.0f} m of "
              f"{length:.0f} m; a string that follows the bit moves at the ROP on average, so this measure "
              f"tends to cover it all); the RMS acceleration stays above half its value near a shaker over "
              f"{half_len:.0f} m on average", act),
    ]


def verdict_phase_lag(res: Results, key: str = "fluid.pulse_speed_m_s", rel_tol: float = 0.05) -> list[Claim]:
    """Fig 10: the phase lag between shakers has little effect (spread of mean WOB within rel_tol)."""
    _need(res, key)
    ok, nums = [], {}
    for drag, idx in _drag_groups(res).items():
        x, wob = _curve(res, idx, key, "wob_mean_n")
        _, wmax = _curve(res, idx, key, "wob_max_n")
        _, wmin = _curve(res, idx, key, "wob_min_n")
        m = float(np.mean(wob))
        spread = float(np.ptp(wob) / abs(m)) if m else float("inf")
        ok.append(spread <= rel_tol)
        tag = _drag_tag(drag)
        nums[tag] = {"pulse_speed_m_s": x.tolist(), "mean_wob_kn": _kn(wob), "max_wob_kn": _kn(wmax),
                     "min_wob_kn": _kn(wmin), "relative_spread_of_mean": round(spread, 4)}
    return [Claim("Fig 10", QUOTES["fig10"], _combine(ok),
                  f"the mean WOB varies by at most {100 * rel_tol:g} % across the phase lags at {sum(ok)} of "
                  f"{len(ok)} drag values (spread "
                  + ", ".join(f"{100 * d['relative_spread_of_mean']:.2f} % at {t}" for t, d in nums.items()) + ")",
                  nums)]


PAPER_OPTIMUM_M = (2684.0, 3300.0, 3921.0)
PAPER_START_M = (1740.0, 2945.0, 3700.0)


def verdict_optimization(tables: Mapping[str, np.ndarray], attrs: Mapping[str, Any],
                         runs: Results | None = None) -> list[Claim]:
    """Fig 11: the optimiser moves the shakers toward the bit and closer together, gaining WOB (~30 kN)."""
    search = np.asarray(tables["iterate_search"])
    pos = np.asarray(tables["iterate_positions_m"])[search == 0]
    dw = np.asarray(tables["iterate_delta_wob_n"])[search == 0]
    moves = int(np.sum(np.asarray(tables["iterate_step"])[search == 0] > 0))  # accepted steps, not rejected ones
    start, final = pos[0], pos[-1]
    gain = float(dw[-1] - dw[0])
    closer = bool(np.ptp(final) < np.ptp(start))
    nums = {"start_m": np.round(start, 1).tolist(), "final_m": np.round(final, 1).tolist(),
            "paper_final_m": list(PAPER_OPTIMUM_M), "iterations": moves,
            "delta_wob_start_kn": _kn(dw[0]), "delta_wob_final_kn": _kn(dw[-1]), "gain_kn": _kn(gain),
            "paper_gain_kn": 30.0}
    if runs is not None and runs.n_instances >= 2:
        nums["run_mean_wob_start_kn"] = _kn(runs.data["wob_mean_n"][0])
        nums["run_mean_wob_best_kn"] = _kn(runs.data["wob_mean_n"][1])  # run 1: the best layout of all searches
    if "summary" in attrs:
        try:
            s = json.loads(attrs["summary"])
            nums["reason"] = s.get("reason", "")
            nums["best_m"] = np.round(s.get("best_m", []), 1).tolist()
        except ValueError:
            pass
    # agreement needs a gain of the paper's order (at least half its 30 kN) and a real move toward the bit
    # (the mean position deeper by more than 10 m); any gain alone is only partial agreement
    moved = float(np.mean(final) - np.mean(start))
    toward_bit = moved > 10.0
    gain_st = AGREES if gain >= 15e3 and toward_bit else (PARTLY if gain > 0 else DISAGREES)
    return [
        Claim("Fig 11", QUOTES["fig11"], gain_st,
              f"WOB gain {gain * 1e-3:.1f} kN after {nums['iterations']} iterations (paper: about 30 kN); the "
              f"mean shaker position moved {moved:+.0f} m ({np.mean(start):.0f} -> {np.mean(final):.0f} m; "
              f"paper: {np.mean(PAPER_START_M):.0f} -> {np.mean(PAPER_OPTIMUM_M):.0f} m, toward the bit)", nums),
        Claim("Fig 11", QUOTES["fig11_close"], AGREES if closer else DISAGREES,
              f"the span of the layout went {np.ptp(start):.0f} -> {np.ptp(final):.0f} m", nums),
    ]


def _need(res: Results, key: str) -> None:
    if key not in res.columns:
        raise AnalysisError(f"this store does not sweep {key!r} (swept: {', '.join(res.columns) or 'none'})")


def steady_summary(res: Results, **kw) -> dict[str, Any]:
    """How many non-baseline instances reach a steady WOB, and the latest settling time (s)."""
    idx = np.flatnonzero(res.data["is_baseline"] == 0)
    st = [wob_steady_state(res, int(i), **kw) for i in idx]
    times = [s.time_s for s in st if s.reached]
    return {"instances": len(st), "steady": int(sum(s.reached for s in st)),
            "latest_settling_s": float(max(times)) if times else float("nan"),
            "duration_s": float(res.time_s[-1])}


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    raise TypeError(type(x))


def claims_json(claims: Sequence[Claim]) -> str:
    return json.dumps([c.__dict__ for c in claims], default=_jsonable, indent=1)
