"""Measures of Results: steady state, stick-slip, fluctuation, shaker action distance, friction released.

NumPy only, no plotting. Units: SI throughout (s, m, N, N/m, m/s); fractions are dimensionless. Every function
that takes a Results works on one instance at a time unless it says otherwise; baselines are instances too.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..io.results import Results, stored_case_toml


class AnalysisError(InputError):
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
    from ..model.casefile import CaseError, resolve

    attrs = res.attrs if isinstance(res, Results) else res
    text = stored_case_toml(attrs)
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


def steady_summary(res: Results, **kw) -> dict[str, Any]:
    """How many non-baseline instances reach a steady WOB, and the latest settling time (s)."""
    idx = np.flatnonzero(res.data["is_baseline"] == 0)
    st = [wob_steady_state(res, int(i), **kw) for i in idx]
    times = [s.time_s for s in st if s.reached]
    return {"instances": len(st), "steady": int(sum(s.reached for s in st)),
            "latest_settling_s": float(max(times)) if times else float("nan"),
            "duration_s": float(res.time_s[-1])}
