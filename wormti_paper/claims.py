"""The paper's claims, quoted, and wormti's verdict on each from the study stores (NumPy only).

Each `verdict_*` takes the store of one study and returns `Claim`s: the quote, agrees / partly /
disagrees / not tested, and the numbers behind it.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wormti.analysis.measures import AnalysisError, cell_lengths, md_of, rop_of, shaker_measures, stick_slip
from wormti.analysis.queries import groups_by
from wormti.io.results import Results

AGREES, PARTLY, DISAGREES, UNTESTED = "agrees", "partly", "disagrees", "not tested"


@dataclass
class Claim:
    """One statement of the paper and what wormti finds about it."""

    figure: str
    quote: str
    verdict: str
    finding: str
    numbers: dict[str, Any] = field(default_factory=dict)
    protocol: str = ""
    """The starting protocol of the store it was judged on (engineering.md §11)."""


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


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    raise TypeError(type(x))


def claims_json(claims: Sequence[Claim]) -> str:
    return json.dumps([c.__dict__ for c in claims], default=_jsonable, indent=1)
