"""Sweep scalars: a per-instance scalar against a swept key (one line per value of another), a heatmap over two
keys, or for a Monte-Carlo store a histogram and a scatter against each sampled key."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import analysis as an
from ..io.results import SCHEMA, Results
from .canvas import PlotError, legend, pyplot, set_title
from .labels import axis_text, fmt, key_label, scalar_label

SWEEP_Y = ("wob_mean_n", "delta_wob_n", "wob_std_n", "max_tension_fluctuation_n")
"""The per-instance scalars `--y` suggests."""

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
    Baselines are left out; other varying keys are averaged (the title says which). Returns (Figure, data):
    data the cells drawn (the keys' values, the mean of y, the count), SI."""
    idx = _sweep_instances(res, y, x, hue, instances)
    mc = an.monte_carlo_keys(res)
    if x is None and mc and not heatmap:
        return _monte_carlo_plot(res, y, mc, idx, title, units)
    gx, gh, averaged = _sweep_groups(res, x, hue, heatmap, idx, mc)
    rows, data = _sweep_rows(res, y, gx, gh, idx)
    ylab, yf = scalar_label(y, units)
    xs = sorted({r[0] for r in rows}, key=_cat_key)
    hs = sorted({r[1] for r in rows}, key=lambda v: _cat_key(v) if v is not None else (2, ""))
    cells = _Cells(rows, xs, hs, gx, gh, all(isinstance(v, (int, float)) for v in xs) and _numeric(res, gx),
                   gh is not None and _numeric(res, gh), units)
    fig, ax = (_heatmap if heatmap else _lines)(pyplot(), cells, ylab, yf)
    xname = _group_label(gx, units)[0]
    note = f"\n(mean over {', '.join(_group_label(g, units)[0] for g in averaged)})" if averaged else ""
    ax.set_title(title or f"{ylab.split(' (')[0]} against {xname} — {an.source_title(res.attrs)}{note}", fontsize=10)
    return fig, data


@dataclass(frozen=True)
class _Cells:
    """The (x, hue, mean, count) rows of a sweep plot, the sorted x and hue values, their key groups and whether
    each axis is numeric (else categorical, one tick per value)."""

    rows: list[tuple]
    xs: list
    hs: list
    gx: tuple
    gh: tuple | None
    numeric_x: bool
    numeric_h: bool
    units: str

    def x_ticks(self) -> list[str]:
        return [fmt(v, self.gx[0], self.units) for v in self.xs]

    def x_label(self) -> str:
        name, unit, _ = _group_label(self.gx, self.units)
        return axis_text(name, unit if self.numeric_x else "")


def _heatmap(plt, c: _Cells, ylab: str, yf: float):
    """(fig, ax): the mean of y over the x and hue values, each cell written on it."""
    fig, ax = plt.subplots(figsize=(8, 5.5), layout="constrained")
    grid = np.full((len(c.hs), len(c.xs)), np.nan)
    for xval, hval, val, _ in c.rows:
        grid[c.hs.index(hval), c.xs.index(xval)] = val * yf
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(c.xs)), c.x_ticks(), rotation=30, fontsize=8)
    ax.set_yticks(range(len(c.hs)), [fmt(v, c.gh[0], c.units) for v in c.hs], fontsize=8)
    for (r, col), val in np.ndenumerate(grid):
        if np.isfinite(val):
            ax.text(col, r, f"{val:.3g}", ha="center", va="center", fontsize=7, color="w")
    fig.colorbar(im, ax=ax, label=ylab)
    ax.set_xlabel(c.x_label())
    hname, hunit, _ = _group_label(c.gh, c.units)
    ax.set_ylabel(axis_text(hname, hunit if c.numeric_h else ""))
    return fig, ax


def _lines(plt, c: _Cells, ylab: str, yf: float):
    """(fig, ax): the mean of y against x, one line per hue value."""
    fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
    xf = _group_label(c.gx, c.units)[2]
    hue_key = c.gh[0] if c.gh else None
    for hval in c.hs:
        pts = [(c.xs.index(r[0]) if not c.numeric_x else r[0], r[2]) for r in c.rows if r[1] == hval]
        px = np.array([p[0] for p in pts], float) * (xf if c.numeric_x else 1.0)
        py = np.array([p[1] for p in pts]) * yf
        lab = None
        if c.gh is not None:
            lab = f"{_group_label(c.gh, c.units)[0]} = {fmt(hval, hue_key, c.units)}"
        ax.plot(px, py, marker="o", ms=4, label=lab)
    if not c.numeric_x:
        ax.set_xticks(range(len(c.xs)), c.x_ticks(), rotation=20, fontsize=8)
    ax.set_xlabel(c.x_label())
    ax.set_ylabel(ylab)
    ax.grid(alpha=0.3)
    if hue_key:
        legend(ax, len(c.hs))
    return fig, ax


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
    plt = pyplot()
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
        ax.set_xlabel(axis_text(name, unit))
        ax.set_ylabel(ylab)
        data[k] = kv
    for ax in axes:
        ax.grid(alpha=0.3)
    set_title(fig, f"Monte-Carlo: {ylab.split(' (')[0]}", res.attrs, title, fig=True)
    return fig, data

