"""Matplotlib figures from Results (headless; no computation beyond unit conversion for labels)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .results import Results
from .units import N_TO_KN


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _label(results: Results, i: int) -> str:
    arr = results.strings.get("arrangement", ["?"] * results.n_instances)[i]
    if results.data["is_baseline"][i]:
        return f"#{i} tools off (baseline)"
    pos = results.data["shaker_positions_m"][i]
    pos = ", ".join(f"{x:g}" for x in pos[np.isfinite(pos)])
    amp = results.data["pressure_amplitude_pa"][i] * 1e-6
    f = results.data["frequency_hz"][i]
    return f"#{i} {arr} [{pos}] m, {amp:g} MPa, {f:g} Hz"


def wob_figure(results: Results, instances: list[int] | None = None, title: str | None = None):
    """WOB (kN) against time (s); baselines dashed, the evaluation window shaded. Returns the Figure."""
    plt = _pyplot()
    if instances is None:
        instances = list(range(results.n_instances))
    fig, ax = plt.subplots(figsize=(9, 4.8), layout="constrained")
    t = results.time_s
    for i in instances:
        base = bool(results.data["is_baseline"][i])
        ax.plot(t, results.data["wob_n"][i] * N_TO_KN, ls="--" if base else "-", lw=1.0 if base else 0.8,
                label=_label(results, i))
    t0 = float(np.nanmin(results.data["eval_start_s"][instances]))
    ax.axvspan(t0, t[-1], color="0.9", zorder=0, label="evaluation window")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("weight on bit (kN)")
    ax.set_xlim(t[0], t[-1])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    name = results.attrs.get("case_name", "")
    ax.set_title(title or f"WOB — case {name} ({results.attrs.get('case_hash', '')[:10]})", fontsize=10)
    return fig


def save_figure(fig, path: str | Path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=120)
    _pyplot().close(fig)
    return path
