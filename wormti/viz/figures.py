"""Matplotlib figures from Results (headless, Agg). Each `*_plot` function returns (Figure, data): `data` maps
column names to 1-D arrays in SI units (the numbers behind the figure, for `--csv`); axes are in display
units of the unit system `units` ("si": kN, MPa, m; "field": klbf, psi, ft; `wormti.units.DISPLAY`). Tests
inspect the Figure objects (lines, markers), not pixels.

`reproduce_report` draws the paper's figures 4-11 from the study stores and writes report.md / report.html.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import analysis as an
from ..errors import FileError, InputError
from ..io.results import SCHEMA, Results
from ..units import display_unit, kind_of_key, unit_of_key

FIG_SUFFIXES = (".png", ".svg", ".pdf")
SWEEP_Y = ("wob_mean_n", "delta_wob_n", "wob_std_n", "max_tension_fluctuation_n")


class PlotError(InputError):
    """A figure that cannot be drawn from this file; the message says why and what to do."""


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


pyplot = _pyplot
"""matplotlib.pyplot on the Agg backend, for figures drawn on top of wormti.viz (the paper's): matplotlib stays
in this layer."""


# ----------------------------------------------------------------------------- labels and units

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


def key_label(key: str, units: str = "si") -> tuple[str, str, float]:
    """(name, display unit, factor SI -> display) of a swept key in a unit system."""
    name = KEY_LABELS.get(key, key.split(".")[-1])
    unit = unit_of_key(key)
    if unit == "1" or key == "tools.arrangement":
        return name, "", 1.0
    return (name, *display_unit(unit, units, key))


def _u(si_unit: str, units: str) -> tuple[str, float]:
    return display_unit(si_unit, units)


def _axis_text(name: str, unit: str) -> str:
    return f"{name} ({unit})" if unit else name


def scalar_label(name: str, units: str = "si") -> tuple[str, float]:
    """Axis label and factor SI -> display of a per-instance dataset in a unit system."""
    unit, long = SCHEMA[name][1], SCHEMA[name][2]
    short = {"wob_mean_n": "mean WOB", "delta_wob_n": "WOB gain delta WOB", "wob_std_n": "WOB standard deviation",
             "max_tension_fluctuation_n": "max tension fluctuation"}.get(name, long)
    if unit == "1":
        return short, 1.0
    shown, f = display_unit(unit, units, name)
    return _axis_text(short, shown), f


def _fmt(v: Any, key: str | None = None, units: str = "si") -> str:
    if v is None:
        return "-"
    if isinstance(v, tuple):
        if key is not None and kind_of_key(key) is not None and all(isinstance(x, (int, float)) for x in v):
            _, unit, f = key_label(key, units)  # a layout in the display unit
            return "[" + ", ".join(f"{x * f:.6g}" for x in v) + f"] {unit}"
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
        parts = []
        for k in an.swept_keys(res):
            if k == "tools.shaker_positions_m" and "tools.arrangement" in res.columns:
                continue
            if k == "tools.arrangement":
                parts.append(f"{res.strings['arrangement'][i]}-{int(d['n_shakers'][i])}")
                continue
            v = an.display_values(res, k)[i]
            if isinstance(v, tuple) and kind_of_key(k) is not None:  # a layout, in the display unit
                lu, lf = _u(unit_of_key(k), units)
                v = "[" + ", ".join(f"{x * lf:.6g}" for x in v) + f"] {lu}"
            parts.append(f"{SHORT.get(k, k.split('.')[-1])}="
                         f"{_fmt(v, k if not isinstance(v, (str, tuple)) else None, units)}")
        return f"#{i} " + ", ".join(parts)
    arr = res.strings.get("arrangement", ["?"] * res.n_instances)[i]
    pos = d["shaker_positions_m"][i]
    (lu, lf), (pu, pf) = _u("m", units), _u("Pa", units)
    pos = ", ".join(f"{x * lf:.6g}" for x in pos[np.isfinite(pos)])
    return f"#{i} {arr} at MD [{pos}] {lu}, {d['pressure_amplitude_pa'][i] * pf:.6g} {pu}, {d['frequency_hz'][i]:g} Hz"


def _instances(res: Results, instances) -> list[int]:
    if instances is None:
        return list(range(res.n_instances))
    out = [int(i) for i in instances]
    for i in out:
        if not 0 <= i < res.n_instances:
            raise PlotError(f"instance {i} does not exist (the file holds 0..{res.n_instances - 1})")
    if not out:
        raise PlotError("no instance to plot")
    return out


def _title(ax_or_fig, what: str, attrs: Mapping[str, Any], title: str | None, fig: bool = False) -> None:
    text = title or f"{what} — {an.source_title(attrs)}"
    if fig:
        ax_or_fig.suptitle(text, fontsize=10)
    else:
        ax_or_fig.set_title(text, fontsize=10)


def _legend(ax, n: int) -> None:
    if n <= 16:
        ax.legend(fontsize=7 if n > 6 else 8, loc="best")
    else:
        ax.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.01, 0.5), ncol=max(1, n // 24))


# ----------------------------------------------------------------------------- WOB against time


def wob_plot(res: Results, instances: Sequence[int] | None = None, title: str | None = None,
             labels: Sequence[str] | None = None, units: str = "si"):
    """WOB (kN or klbf) against time (s), one line per instance; baselines dashed, the evaluation window shaded."""
    plt = _pyplot()
    fu, ff = _u("N", units)
    inst = _instances(res, instances)
    fig, ax = plt.subplots(figsize=(9, 4.8), layout="constrained")
    t = res.time_s
    data: dict[str, np.ndarray] = {"time_s": t}
    for k, i in enumerate(inst):
        base = bool(res.data["is_baseline"][i])
        ax.plot(t, res.data["wob_n"][i] * ff, ls="--" if base else "-", lw=1.0 if base else 0.8,
                label=labels[k] if labels is not None else instance_label(res, i, units))
        data[f"wob_n[{i}]"] = res.data["wob_n"][i]
    t0 = float(np.nanmin(res.data["eval_start_s"][inst]))
    ax.axvspan(t0, t[-1], color="0.9", zorder=0, label="evaluation window")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"weight on bit ({fu})")
    ax.set_xlim(t[0], t[-1])
    ax.grid(alpha=0.3)
    _legend(ax, len(inst) + 1)
    _title(ax, "WOB", res.attrs, title)
    return fig, data


def wob_figure(results: Results, instances: list[int] | None = None, title: str | None = None,
               units: str = "si"):
    """WOB against time (s); baselines dashed, the evaluation window shaded. Returns the Figure."""
    return wob_plot(results, instances, title, units=units)[0]


# ----------------------------------------------------------------------------- along the string

PROFILE = {"velocity": (("max_velocity_eval_m_s", "rms_velocity_eval_m_s"), "velocity", "m/s"),
           "acceleration": (("max_acceleration_eval_m_s2", "rms_acceleration_eval_m_s2"), "acceleration", "m/s2"),
           "friction": (("effective_friction",), "effective friction", "1")}
"""quantity -> (datasets over the evaluation window, one panel each; word; unit). `window=False` takes the
whole-run [t_on, t_end] ones (the name without `_eval`; they include the first slip transient, which does not
converge with the grid: engineering.md §15)."""


def profile_plot(res: Results, instances: Sequence[int] | None = None, quantity: str = "velocity",
                 title: str | None = None, labels: Sequence[str] | None = None, window: bool = True,
                 units: str = "si"):
    """Along measured depth, over the evaluation window (default) or [t_on, t_end]: max and RMS velocity or
    acceleration (two panels), or the effective friction (engineering.md §12; the dynamic coefficient dotted);
    shaker positions marked (one marker line per instance and panel); baselines dashed."""
    if quantity not in PROFILE:
        raise PlotError(f"--quantity {quantity!r}: choose {', '.join(PROFILE)}")
    plt = _pyplot()
    inst = _instances(res, instances)
    names, word, unit = PROFILE[quantity]
    unit, yf = _u(unit, units)
    lu, lf = _u("m", units)
    if not window and quantity != "friction":
        names = tuple(n.replace("_eval", "") for n in names)
    if np.all(np.isnan(res.data[names[0]][inst])):
        raise PlotError(f"{names[0]} is not in this file (written before wormti recorded it); rerun the case")
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 3.2 * len(names) + 0.8), sharex=True, layout="constrained",
                             squeeze=False)
    axes = axes[:, 0]
    data: dict[str, np.ndarray] = {}
    shared = np.ndim(res.md_m) == 1
    if shared:
        data["md_m"] = np.asarray(res.md_m)
    for k, i in enumerate(inst):
        md = an.md_of(res, i)
        if not shared:
            data[f"md_m[{i}]"] = md
        base = bool(res.data["is_baseline"][i])
        pos = res.data["shaker_positions_m"][i]
        pos = pos[np.isfinite(pos)]
        lab = labels[k] if labels is not None else instance_label(res, i, units)
        for ax, name in zip(axes, names):
            y = res.data[name][i]
            (ln,) = ax.plot(md * lf, y * yf, ls="--" if base else "-", lw=0.9, label=lab)
            if pos.size:
                ok = np.isfinite(md)
                ax.plot(pos * lf, np.interp(pos, md[ok], y[ok]) * yf, ls="none", marker="v", ms=6,
                        color=ln.get_color(), markeredgecolor="k", markeredgewidth=0.5)
            data[f"{name}[{i}]"] = y
        if pos.size:
            data[f"shaker_positions_m[{i}]"] = pos
        if quantity == "friction":
            axes[0].axhline(float(res.data["friction_dynamic"][i]), ls=":", lw=0.8, color="k")
    over = "evaluation window" if window else "t_on to t_end"
    if quantity == "friction":
        axes[0].set_ylabel("friction / contact force (1)")
    else:
        sym = "v" if quantity == "velocity" else "a"
        axes[0].set_ylabel(f"max |{sym}| ({unit})")
        axes[1].set_ylabel(f"RMS {sym} ({unit})")
    axes[-1].set_xlabel(f"measured depth ({lu})")
    for ax in axes:
        ax.grid(alpha=0.3)
    _legend(axes[0], len(inst))
    axes[0].set_title(f"over the {over}; triangles: shaker positions (measured depth)", fontsize=8, loc="right")
    _title(fig, f"{word[0].upper() + word[1:]} along the string", res.attrs, title, fig=True)
    return fig, data


# ----------------------------------------------------------------------------- sweep scalars


def _numeric(res: Results, group: Sequence[str]) -> bool:
    return len(group) == 1 and res.columns[group[0]].dtype != object and group[0] not in an.column_values(res)


def _determined(vals: dict, by: Sequence[tuple], g: tuple, idx) -> bool:
    """Group g takes one value for each combination of the groups `by` over the instances idx."""
    seen: dict[tuple, Any] = {}
    for i in idx:
        c = tuple(vals[b][i] for b in by)
        if seen.setdefault(c, vals[g][i]) != vals[g][i]:
            return False
    return True


def _group_label(group: Sequence[str], units: str = "si") -> tuple[str, str, float]:
    if len(group) == 1:
        return key_label(group[0], units)
    return " / ".join(key_label(k, units)[0] for k in group), "", 1.0


def _cat_key(v):
    return (0, float(v)) if isinstance(v, (int, float)) else (1, str(v))


def sweep_plot(res: Results, y: str = "wob_mean_n", x: str | None = None, hue: str | None = None,
               heatmap: bool = False, instances: Sequence[int] | None = None, title: str | None = None,
               units: str = "si"):
    """A per-instance scalar against a swept key (one line per value of `hue`), or a heatmap over two
    keys; Monte-Carlo stores (x not given): histogram of the scalar and a scatter against each sampled key.
    Baselines are left out; other varying keys are averaged (the title says which)."""
    idx = _sweep_instances(res, y, x, hue, instances)
    mc = an.monte_carlo_keys(res)
    if x is None and mc and not heatmap:
        return _monte_carlo_plot(res, y, mc, idx, title, units)
    gx, gh, averaged = _sweep_groups(res, x, hue, heatmap, idx, mc)
    rows, data = _sweep_rows(res, y, gx, gh, idx)
    ylab, yf = scalar_label(y, units)
    plt = _pyplot()
    xs = sorted({r[0] for r in rows}, key=_cat_key)
    hs = sorted({r[1] for r in rows}, key=lambda v: _cat_key(v) if v is not None else (2, ""))
    numeric_x = all(isinstance(v, (int, float)) for v in xs) and _numeric(res, gx)
    numeric_h = gh is not None and _numeric(res, gh)
    xname, xunit, xf = _group_label(gx, units)
    x_key, hue_key = gx[0], (gh[0] if gh else None)
    if heatmap:
        fig, ax = plt.subplots(figsize=(8, 5.5), layout="constrained")
        grid = np.full((len(hs), len(xs)), np.nan)
        for xval, hval, val, _ in rows:
            grid[hs.index(hval), xs.index(xval)] = val * yf
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xs)), [_fmt(v, x_key, units) for v in xs], rotation=30, fontsize=8)
        ax.set_yticks(range(len(hs)), [_fmt(v, hue_key, units) for v in hs], fontsize=8)
        for (r, c), val in np.ndenumerate(grid):
            if np.isfinite(val):
                ax.text(c, r, f"{val:.3g}", ha="center", va="center", fontsize=7, color="w")
        fig.colorbar(im, ax=ax, label=ylab)
        ax.set_xlabel(_axis_text(xname, xunit if numeric_x else ""))
        hname, hunit, _ = _group_label(gh, units)
        ax.set_ylabel(_axis_text(hname, hunit if numeric_h else ""))
    else:
        fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
        for hval in hs:
            pts = [(xs.index(r[0]) if not numeric_x else r[0], r[2]) for r in rows if r[1] == hval]
            px = np.array([p[0] for p in pts], float) * (xf if numeric_x else 1.0)
            py = np.array([p[1] for p in pts]) * yf
            lab = None
            if gh is not None:
                lab = f"{_group_label(gh, units)[0]} = {_fmt(hval, hue_key, units)}"
            ax.plot(px, py, marker="o", ms=4, label=lab)
        if not numeric_x:
            ax.set_xticks(range(len(xs)), [_fmt(v, x_key, units) for v in xs], rotation=20, fontsize=8)
        ax.set_xlabel(_axis_text(xname, xunit if numeric_x else ""))
        ax.set_ylabel(ylab)
        ax.grid(alpha=0.3)
        if hue_key:
            _legend(ax, len(hs))
    note = f"\n(mean over {', '.join(_group_label(g, units)[0] for g in averaged)})" if averaged else ""
    ax.set_title(title or f"{ylab.split(' (')[0]} against {xname} — {an.source_title(res.attrs)}{note}", fontsize=10)
    return fig, data


def _sweep_instances(res: Results, y: str, x: str | None, hue: str | None, instances) -> np.ndarray:
    """The tools-on instances a sweep plot draws, after checking the store, --y, --x and --hue."""
    if not res.columns:
        raise PlotError("this is a single-run file, not a sweep store: `wormti plot sweep` needs the output of "
                        "`wormti sweep`")
    if y not in res.data or SCHEMA[y][0] != ("instance",):
        raise PlotError(f"--y {y!r}: choose a per-instance scalar such as {', '.join(SWEEP_Y)}")
    idx = np.flatnonzero(res.data["is_baseline"] == 0)
    if instances is not None:
        idx = np.intersect1d(idx, np.asarray(instances, int))
    if idx.size == 0:
        raise PlotError("the selection holds only tools-off baselines; a sweep plot needs tools-on instances")
    keys = an.swept_keys(res)
    for name, k in (("--x", x), ("--hue", hue)):
        if k is not None and k not in res.columns:
            raise PlotError(f"{name} {k!r}: not a swept key of this store (swept: {', '.join(keys)})")
    return idx


def _sweep_groups(res: Results, x: str | None, hue: str | None, heatmap: bool, idx: np.ndarray, mc: Sequence[str]):
    """(x key group, hue key group or None, the varying groups averaged over): --x or the first numeric
    varying key, --hue or the first other key not determined by x."""
    groups = an.key_groups(res)
    vals = {g: an.group_values(res, g) for g in groups}
    varying = [g for g in groups if len({vals[g][i] for i in idx}) > 1]
    if x is None:
        cand = [g for g in varying if not set(g) & set(mc)]
        if not cand:
            raise PlotError("no swept key varies over the selected instances; drop a --select or give --x")
        gx = next((g for g in cand if _numeric(res, g)), cand[0])
    else:
        gx = an.group_of(res, x)
    gh = an.group_of(res, hue) if hue else None
    if gh == gx:
        raise PlotError(f"--hue {hue!r} varies together with --x (one [[grid]] table); choose another key")
    free = [g for g in varying if g != gx and not _determined(vals, [gx], g, idx)]
    if gh is None and free:
        gh = free[0]
    if heatmap and gh is None:
        raise PlotError("--heatmap needs two varying keys: give --x and --hue")
    by = [gx] + ([gh] if gh else [])
    return gx, gh, [g for g in varying if g not in by and not _determined(vals, by, g, idx)]


def _sweep_rows(res: Results, y: str, gx, gh, idx: np.ndarray) -> tuple[list[tuple], dict[str, np.ndarray]]:
    """The mean of y in each (x, hue) cell: rows (x, hue, mean, count) and the figure's data for --csv."""
    xv = an.group_values(res, gx)
    hv = an.group_values(res, gh) if gh else [None] * res.n_instances
    cells: dict[tuple, list[int]] = {}
    for i in idx:
        cells.setdefault((xv[i], hv[i]), []).append(int(i))
    xs = sorted({c[0] for c in cells}, key=_cat_key)
    hs = sorted({c[1] for c in cells}, key=lambda v: _cat_key(v) if v is not None else (2, ""))
    rows = [(xval, hval, float(np.mean(res.data[y][m])), len(m))
            for hval in hs for xval in xs if (m := cells.get((xval, hval)))]
    data = {"+".join(gx): np.array([_csv_value(r[0]) for r in rows], dtype=object)}
    if gh:
        data["+".join(gh)] = np.array([_csv_value(r[1]) for r in rows], dtype=object)
    data[y] = np.array([r[2] for r in rows])
    data["count"] = np.array([r[3] for r in rows])
    return rows, data


def _csv_value(v):
    if isinstance(v, tuple):
        return json.dumps(list(v))
    return v


def _monte_carlo_plot(res: Results, y: str, keys: Sequence[str], idx: np.ndarray, title: str | None,
                      units: str = "si"):
    plt = _pyplot()
    ylab, yf = scalar_label(y, units)
    n = 1 + len(keys)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.2), layout="constrained", squeeze=False)
    axes = axes[0]
    vals = res.data[y][idx]
    axes[0].hist(vals * yf, bins=max(5, min(30, int(np.sqrt(idx.size)) + 3)), color="C0", alpha=0.8)
    axes[0].set_xlabel(ylab)
    axes[0].set_ylabel("instances")
    axes[0].set_title(f"n = {idx.size}, mean {np.mean(vals) * yf:.4g}, std {np.std(vals) * yf:.3g}", fontsize=8)
    data: dict[str, np.ndarray] = {"instance": idx, y: vals}
    for ax, k in zip(axes[1:], keys):
        name, unit, f = key_label(k, units)
        kv = res.columns[k][idx].astype(float)
        ax.scatter(kv * f, vals * yf, s=12)
        ax.set_xlabel(_axis_text(name, unit))
        ax.set_ylabel(ylab)
        data[k] = kv
    for ax in axes:
        ax.grid(alpha=0.3)
    _title(fig, f"Monte-Carlo: {ylab.split(' (')[0]}", res.attrs, title, fig=True)
    return fig, data


# ----------------------------------------------------------------------------- optimisation


def optimization_plot(tables: Mapping[str, np.ndarray], attrs: Mapping[str, Any], runs: Results | None = None,
                      title: str | None = None, paper_positions_m: Sequence[float] | None = None, units: str = "si"):
    """The paper's Fig 11: (A) WOB against time of the start layout, the best layout of all searches and the
    tools-off baseline (runs 0, 1, 2), (B) shaker positions against iteration, (C) objective delta WOB
    against iteration."""
    for k in ("iterate_search", "iterate_positions_m", "iterate_delta_wob_n"):
        if k not in tables:
            raise PlotError(f"the optimisation record has no {k} table; rerun `wormti optimize`")
    plt = _pyplot()
    (fu, ff), (lu, lf) = _u("N", units), _u("m", units)
    n_panels = 3 if runs is not None else 2
    fig, axes = plt.subplots(1, n_panels, figsize=(5 * n_panels, 4.4), layout="constrained")
    search = np.asarray(tables["iterate_search"])
    pos = np.asarray(tables["iterate_positions_m"])
    dw = np.asarray(tables["iterate_delta_wob_n"])
    it = np.concatenate([np.arange(np.sum(search == s)) for s in np.unique(search)]) if search.size else search
    data: dict[str, np.ndarray] = {"iterate_search": search, "iteration": it}
    k = 0
    if runs is not None:
        ax = axes[0]
        names = {0: "start layout", 1: "best layout", 2: "tools off (baseline)"}
        data["time_s"] = runs.time_s
        for i in range(runs.n_instances):
            base = bool(runs.data["is_baseline"][i])
            p = runs.data["shaker_positions_m"][i]
            p = p[np.isfinite(p)]
            lab = names.get(i, f"#{i}") + ("" if base else f" at MD [{', '.join(f'{v * lf:.0f}' for v in p)}] {lu}")
            ax.plot(runs.time_s, runs.data["wob_n"][i] * ff, ls="--" if base else "-", lw=0.9, label=lab)
            data[f"wob_n[{i}]"] = runs.data["wob_n"][i]
        t0 = float(np.nanmin(runs.data["eval_start_s"]))
        ax.axvspan(t0, runs.time_s[-1], color="0.9", zorder=0, label="evaluation window")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"weight on bit ({fu})")
        ax.set_title("(A) WOB before and after", fontsize=9)
        ax.legend(fontsize=7)
        k = 1
    ax = axes[k]
    for s in np.unique(search):
        m = search == s
        for j in range(pos.shape[1]):
            ax.plot(np.arange(m.sum()), pos[m, j] * lf, marker="o", ms=3, ls="-" if s == 0 else ":",
                    color=f"C{j}", label=f"shaker {j + 1}" + ("" if s == 0 else f" (search {s})"))
    if paper_positions_m is not None:
        for j, v in enumerate(paper_positions_m):
            ax.axhline(v * lf, color=f"C{j}", ls="--", lw=0.7, alpha=0.6, label="paper's optimum" if j == 0 else None)
    for j in range(pos.shape[1]):
        data[f"iterate_positions_m[{j}]"] = pos[:, j]
    ax.set_xlabel("iteration")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel(f"shaker position, measured depth ({lu})")
    ax.set_title("(B) shaker positions", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[k + 1]
    for s in np.unique(search):
        m = search == s
        ax.plot(np.arange(m.sum()), dw[m] * ff, marker="o", ms=3, ls="-" if s == 0 else ":",
                label="local search" if s == 0 else f"search {s}")
    data["iterate_delta_wob_n"] = dw
    ax.set_xlabel("iteration")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel(f"objective delta WOB ({fu})")
    ax.set_title("(C) objective", fontsize=9)
    ax.legend(fontsize=7)
    for a in axes:
        a.grid(alpha=0.3)
    _title(fig, "Shaker placement", attrs, title, fig=True)
    return fig, data


# ----------------------------------------------------------------------------- the well


def case_of(res: Results):
    """The Case stored with a results file (a sweep store: its base case)."""
    from ..model.casefile import CaseError, build_case

    raw = an.case_raw(res)
    try:
        return build_case(raw)
    except CaseError as exc:
        raise PlotError(f"the stored case cannot be rebuilt ({exc})") from None


def _has(res: Results, name: str, i: int) -> bool:
    return name in res.data and np.any(np.isfinite(np.asarray(res.data[name][i], dtype=float)))


def _buckling_limits_on(ax, res: Results, i: int, md: np.ndarray, color, ff: float, lf: float,
                        shade: bool) -> dict[str, np.ndarray]:
    """Draw instance i's -F_s, -F_h (and the window's minimum tension) on the tension axes, shading the
    stretches buckled at the window's minimum tension (when `shade`); returns the data drawn (SI)."""
    out: dict[str, np.ndarray] = {}
    if not _has(res, "helical_critical_n", i):
        return out
    fs, fh = res.data["sinusoidal_critical_n"][i], res.data["helical_critical_n"][i]
    ax.plot(md * lf, -fs * ff, "--", color=color, lw=0.8, label=f"-F_s sinusoidal #{i}")
    ax.plot(md * lf, -fh * ff, "-.", color=color, lw=0.8, label=f"-F_h helical #{i}")
    out.update({f"sinusoidal_critical_n[{i}]": fs, f"helical_critical_n[{i}]": fh})
    if _has(res, "min_tension_eval_n", i):
        tmin = res.data["min_tension_eval_n"][i]
        ax.plot(md * lf, tmin * ff, ":", color=color, lw=1.0, label=f"window min tension #{i}")
        out[f"min_tension_eval_n[{i}]"] = tmin
    if shade and "buckling_state" in res.data:
        st = np.asarray(res.data["buckling_state"][i], dtype=float)
        for state, alpha, name in ((1, 0.12, "sinusoidal"), (2, 0.3, "helical")):
            on = st == state
            edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
            for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
                ax.axvspan(md[a] * lf, md[b - 1] * lf, color="tab:red", alpha=alpha, lw=0,
                           label=f"{name} (window)" if k == 0 else None)
        out[f"buckling_state[{i}]"] = st
    return out


def _yield_lines(ax, res: Results, inst: Sequence[int], ff: float, fu: str) -> None:
    """+-pipe-body yield on the tension axes: drawn where it is on the scale of the loads, else named in a
    note (the smallest yield force of the instances)."""
    ys = [np.nanmin(res.data["yield_force_n"][i]) for i in inst if _has(res, "yield_force_n", i)]
    if not ys:
        return
    y = float(min(ys))
    lo, hi = ax.get_ylim()
    if y * ff <= 1.5 * max(abs(lo), abs(hi)):
        for sgn in (1, -1):
            ax.axhline(sgn * y * ff, color="k", lw=1.0, ls=(0, (1, 1)), label="+-pipe-body yield" if sgn > 0 else None)
    else:
        ax.text(0.99, 0.02, f"pipe-body yield +-{y * ff:.4g} {fu} (off scale)", transform=ax.transAxes, ha="right",
                va="bottom", fontsize=7)


def well_plot(res: Results, instances: Sequence[int] | None = None, title: str | None = None, units: str = "si"):
    """Trajectory (vertical section, plan view) with the static tension and contact force along depth;
    shakers marked (one marker line per instance and panel). The tension panel also draws the buckling limits
    -F_s, -F_h, the window's minimum tension, +-pipe-body yield, and shades (one instance) the stretches buckled
    at the window's minimum tension (engineering.md §14). Default instance: the first with tools."""
    plt = _pyplot()
    if instances is None:
        tools = np.flatnonzero(res.data["is_baseline"] == 0)
        instances = [int(tools[0]) if tools.size else 0]
    inst = _instances(res, instances)
    case = case_of(res)
    md_all = np.linspace(0.0, case.well.td_m, max(200, int(case.well.td_m / 5) + 1))
    xyz = case.well.position(md_all)
    north, east, tvd = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    az = float(np.arctan2(east[-1], north[-1])) if np.hypot(east[-1], north[-1]) > 1e-6 else case.well.azimuth_rad
    vs = north * np.cos(az) + east * np.sin(az)
    (lu, lf), (fu, ff), (cu, cf) = _u("m", units), _u("N", units), _u("N/m", units)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), layout="constrained")
    (a_vs, a_plan), (a_t, a_f) = axes
    a_vs.plot(vs * lf, tvd * lf, color="k", lw=1.2, label="well")
    a_plan.plot(east * lf, north * lf, color="k", lw=1.2, label="well")
    data: dict[str, np.ndarray] = {"trajectory_md_m": md_all, "north_m": north, "east_m": east, "tvd_m": tvd,
                                   "vertical_section_m": vs}
    shared = np.ndim(res.md_m) == 1
    if shared:
        data["md_m"] = np.asarray(res.md_m)
    for i in inst:
        md = an.md_of(res, i)
        lab = instance_label(res, i, units)
        (ln,) = a_t.plot(md * lf, res.data["static_tension_n"][i] * ff, lw=1.0, label=lab)
        a_f.plot(md * lf, res.data["static_normal_force_n_per_m"][i] * cf, lw=1.0, color=ln.get_color(), label=lab)
        if not shared:
            data[f"md_m[{i}]"] = md
        data[f"static_tension_n[{i}]"] = res.data["static_tension_n"][i]
        data.update(_buckling_limits_on(a_t, res, i, md, ln.get_color(), ff, lf, len(inst) == 1))
        data[f"static_normal_force_n_per_m[{i}]"] = res.data["static_normal_force_n_per_m"][i]
        pos = res.data["shaker_positions_m"][i]
        pos = pos[np.isfinite(pos)]
        if pos.size:
            p = case.well.position(pos)
            pvs = p[..., 0] * np.cos(az) + p[..., 1] * np.sin(az)
            ok = np.isfinite(md)
            mk = dict(ls="none", marker="v", ms=7, color=ln.get_color(), markeredgecolor="k", markeredgewidth=0.5)
            a_vs.plot(pvs * lf, p[..., 2] * lf, **mk, label=f"shakers #{i}")
            a_plan.plot(p[..., 1] * lf, p[..., 0] * lf, **mk, label=f"shakers #{i}")
            a_t.plot(pos * lf, np.interp(pos, md[ok], res.data["static_tension_n"][i][ok]) * ff, **mk)
            a_f.plot(pos * lf, np.interp(pos, md[ok], res.data["static_normal_force_n_per_m"][i][ok]) * cf, **mk)
            data[f"shaker_positions_m[{i}]"] = pos
    a_vs.invert_yaxis()
    a_vs.set_xlabel(f"vertical section along {np.degrees(az) % 360:.0f} deg azimuth ({lu})")
    a_vs.set_ylabel(f"true vertical depth ({lu})")
    a_vs.set_title("vertical section", fontsize=9)
    a_plan.set_xlabel(f"east ({lu})")
    a_plan.set_ylabel(f"north ({lu})")
    a_plan.set_title("plan view", fontsize=9)
    if np.ptp(east) < 1e-6 and np.ptp(north) < 1e-6:
        a_plan.text(0.5, 0.5, "vertical well: no horizontal departure", transform=a_plan.transAxes, ha="center")
    for a in (a_vs, a_plan):
        a.set_aspect("equal", adjustable="datalim")
        a.legend(fontsize=7)
    a_t.set_xlabel(f"measured depth ({lu})")
    a_t.set_ylabel(f"static tension ({fu})")
    a_t.axhline(0, color="0.5", lw=0.6)
    _yield_lines(a_t, res, inst, ff, fu)
    a_t.set_title("initial static tension (negative = compression), buckling limits -F_s, -F_h;\n"
                  "shaded: sinusoidal / helical at the evaluation window's minimum tension", fontsize=8)
    a_f.set_xlabel(f"measured depth ({lu})")
    a_f.set_ylabel(f"static contact force ({cu})")
    a_f.set_title("initial contact force per length", fontsize=9)
    if len(inst) <= 8:
        a_t.legend(fontsize=7)
    for a in axes.flat:
        a.grid(alpha=0.3)
    note = " — trajectory of the base case" if res.columns else ""
    _title(fig, f"Well {case.name}{note}", res.attrs, title, fig=True)
    return fig, data


# ----------------------------------------------------------------------------- output


def save_figure(fig, path: str | Path) -> Path:
    """Save `fig` at `path` (format from its suffix) via a temporary name, so no half-written image is
    left; closes the figure. FileError with the fix when the path cannot be written."""
    import os

    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    except OSError as exc:
        raise FileError(f"cannot write the figure {str(path)!r} ({exc.strerror or exc}); choose another path"
                         ) from None
    finally:
        _pyplot().close(fig)
        if tmp.exists():
            tmp.unlink()
    return path


def close(fig) -> None:
    _pyplot().close(fig)


def data_in_units(data: Mapping[str, np.ndarray], units: str = "si") -> dict[str, np.ndarray]:
    """The data behind a figure in a unit system: in "field", each column with a unit suffix converted and
    renamed for its display unit (`md_m` -> `md_ft`, `wob_n[3]` -> `wob_klbf[3]`); "si" returns it as it is."""
    if units == "si":
        return dict(data)
    from ..units import KEY_SUFFIXES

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


def write_csv(data: Mapping[str, np.ndarray], out) -> None:
    """The data behind a figure as CSV: one column per entry (shorter columns padded with empty cells);
    `out` is a path or a text stream. Floats in full precision (repr)."""
    cols = {k: np.asarray(v).reshape(-1) for k, v in data.items()}
    n = max((c.size for c in cols.values()), default=0)

    def cell(c, r):
        if r >= c.size:
            return ""
        v = c[r]
        if isinstance(v, (float, np.floating)):
            return "" if np.isnan(v) else repr(float(v))
        if isinstance(v, (np.integer,)):
            return str(int(v))
        return str(v)

    def emit(fh):
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(list(cols))
        for r in range(n):
            w.writerow([cell(c, r) for c in cols.values()])

    if isinstance(out, (str, Path)):
        with open(out, "w", newline="") as fh:
            emit(fh)
    else:
        emit(out)


def read_csv(path_or_text: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV written by `write_csv` back into float columns (empty cells -> NaN, text kept as str)."""
    p = Path(path_or_text) if not str(path_or_text).count("\n") else None
    text = p.read_text() if p is not None else str(path_or_text)
    rows = list(csv.reader(io.StringIO(text)))
    head, body = rows[0], rows[1:]
    out = {}
    for j, h in enumerate(head):
        vals = [r[j] if j < len(r) else "" for r in body]
        try:
            out[h] = np.array([float(v) if v != "" else np.nan for v in vals])
        except ValueError:
            out[h] = np.array(vals, dtype=object)
    return out
