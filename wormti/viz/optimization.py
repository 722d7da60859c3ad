"""The optimisation record (the paper's Fig 11): WOB before and after, shaker positions and the objective
against iteration."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..io.results import Results
from ..units import display_unit
from .canvas import PlotError, pyplot, set_title

TABLES = ("iterate_search", "iterate_positions_m", "iterate_delta_wob_n")
"""The record's tables the figure reads."""
RUN_NAMES = {0: "start layout", 1: "best layout", 2: "tools off (baseline)"}


def optimization_plot(tables: Mapping[str, np.ndarray], attrs: Mapping[str, Any], runs: Results | None = None,
                      title: str | None = None, paper_positions_m: Sequence[float] | None = None, units: str = "si"):
    """The paper's Fig 11: (A) WOB against time of the start layout, the best layout of all searches and the
    tools-off baseline (runs 0, 1, 2), (B) shaker positions against iteration, (C) objective delta WOB
    against iteration. Returns (Figure, data), SI."""
    for k in TABLES:
        if k not in tables:
            raise PlotError(f"the optimisation record has no {k} table; rerun `wormti optimize`")
    plt = pyplot()
    (fu, ff), (lu, lf) = display_unit("N", units), display_unit("m", units)
    n_panels = 3 if runs is not None else 2
    fig, axes = plt.subplots(1, n_panels, figsize=(5 * n_panels, 4.4), layout="constrained")
    search = np.asarray(tables["iterate_search"])
    pos = np.asarray(tables["iterate_positions_m"])
    dw = np.asarray(tables["iterate_delta_wob_n"])
    it = np.concatenate([np.arange(np.sum(search == s)) for s in np.unique(search)]) if search.size else search
    data: dict[str, np.ndarray] = {"iterate_search": search, "iteration": it}
    k = 0
    if runs is not None:
        data.update(_runs_panel(axes[0], runs, ff, fu, lf, lu))
        k = 1
    data.update(_positions_panel(axes[k], search, pos, paper_positions_m, lf, lu))
    data.update(_objective_panel(axes[k + 1], search, dw, ff, fu))
    for a in axes:
        a.grid(alpha=0.3)
    set_title(fig, "Shaker placement", attrs, title, fig=True)
    return fig, data


def _runs_panel(ax, runs: Results, ff: float, fu: str, lf: float, lu: str) -> dict[str, np.ndarray]:
    """(A): WOB against time of the record's runs, the evaluation window shaded."""
    data: dict[str, np.ndarray] = {"time_s": runs.time_s}
    for i in range(runs.n_instances):
        base = bool(runs.data["is_baseline"][i])
        p = runs.data["shaker_positions_m"][i]
        p = p[np.isfinite(p)]
        lab = RUN_NAMES.get(i, f"#{i}") + ("" if base else f" at MD [{', '.join(f'{v * lf:.0f}' for v in p)}] {lu}")
        ax.plot(runs.time_s, runs.data["wob_n"][i] * ff, ls="--" if base else "-", lw=0.9, label=lab)
        data[f"wob_n[{i}]"] = runs.data["wob_n"][i]
    t0 = float(np.nanmin(runs.data["eval_start_s"]))
    ax.axvspan(t0, runs.time_s[-1], color="0.9", zorder=0, label="evaluation window")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"weight on bit ({fu})")
    ax.set_title("(A) WOB before and after", fontsize=9)
    ax.legend(fontsize=7)
    return data


def _positions_panel(ax, search: np.ndarray, pos: np.ndarray, paper_positions_m: Sequence[float] | None,
                     lf: float, lu: str) -> dict[str, np.ndarray]:
    """(B): each shaker's position against iteration, one line style per search; the paper's optimum dashed."""
    for s in np.unique(search):
        m = search == s
        for j in range(pos.shape[1]):
            ax.plot(np.arange(m.sum()), pos[m, j] * lf, marker="o", ms=3, ls="-" if s == 0 else ":",
                    color=f"C{j}", label=f"shaker {j + 1}" + ("" if s == 0 else f" (search {s})"))
    if paper_positions_m is not None:
        for j, v in enumerate(paper_positions_m):
            ax.axhline(v * lf, color=f"C{j}", ls="--", lw=0.7, alpha=0.6, label="paper's optimum" if j == 0 else None)
    ax.set_xlabel("iteration")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel(f"shaker position, measured depth ({lu})")
    ax.set_title("(B) shaker positions", fontsize=9)
    ax.legend(fontsize=7)
    return {f"iterate_positions_m[{j}]": pos[:, j] for j in range(pos.shape[1])}


def _objective_panel(ax, search: np.ndarray, dw: np.ndarray, ff: float, fu: str) -> dict[str, np.ndarray]:
    """(C): the objective delta WOB against iteration, one line per search."""
    for s in np.unique(search):
        m = search == s
        ax.plot(np.arange(m.sum()), dw[m] * ff, marker="o", ms=3, ls="-" if s == 0 else ":",
                label="local search" if s == 0 else f"search {s}")
    ax.set_xlabel("iteration")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel(f"objective delta WOB ({fu})")
    ax.set_title("(C) objective", fontsize=9)
    ax.legend(fontsize=7)
    return {"iterate_delta_wob_n": dw}
