"""WOB against time: one line per instance, baselines dashed, the evaluation window shaded."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..io.results import Results
from ..units import display_unit
from .canvas import instances_of, legend, pyplot, set_title
from .labels import instance_label


def wob_plot(res: Results, instances: Sequence[int] | None = None, title: str | None = None,
             labels: Sequence[str] | None = None, units: str = "si"):
    """(Figure, data) of WOB (kN or klbf) against time (s), one line per instance; baselines dashed, the evaluation
    window shaded. `data`: time_s (S,) and wob_n[i] (S,) per instance, SI."""
    plt = pyplot()
    fu, ff = display_unit("N", units)
    inst = instances_of(res, instances)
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
    legend(ax, len(inst) + 1)
    set_title(ax, "WOB", res.attrs, title)
    return fig, data


def wob_figure(results: Results, instances: list[int] | None = None, title: str | None = None,
               units: str = "si"):
    """WOB against time (s); baselines dashed, the evaluation window shaded. Returns the Figure."""
    return wob_plot(results, instances, title, units=units)[0]
