"""The reach figure (engineering.md §14): distributions of the reach with and without the tools over friction
draws (empirical CDFs and histograms), the planned TD marked; one draw: the two reaches as bars."""

from __future__ import annotations

import numpy as np

from ..units import display_unit


def reach_figure(without_m: np.ndarray, with_m: np.ndarray, planned_td_m: float | None = None, units: str = "si",
                 title: str = ""):
    """(fig, axes) of the reach without (M,) and with (M,) tools in m (NaN with: not searched)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    lu, lf = display_unit("m", units)
    a = np.asarray(without_m, dtype=float) * lf
    b = np.asarray(with_m, dtype=float) * lf
    series = [("without tools", a, "tab:gray")] + ([("with tools", b, "tab:blue")] if np.isfinite(b).any() else [])
    fig, (ax_h, ax_c) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    finite = np.concatenate([x[np.isfinite(x)] for _, x, _ in series])
    lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    pad = max(0.02 * (hi - lo), 1.0)
    bins = np.linspace(lo - pad, hi + pad, max(8, min(30, int(np.sqrt(a.size)) + 5)))
    for label, x, color in series:
        x = x[np.isfinite(x)]
        if not x.size:
            continue
        p10, p50, p90 = np.percentile(x, [10, 50, 90])
        ax_h.hist(x, bins=bins, alpha=0.6, color=color, label=f"{label}: P50 {p50:.0f} {lu}")
        xs = np.sort(x)
        # the ECDF from 0 (a point before the first draw, so one draw still draws its step from 0 to 1)
        ax_c.step(np.concatenate([[xs[0] - pad], xs]), np.arange(xs.size + 1) / xs.size, where="post", color=color,
                  label=f"{label}: P10/P50/P90 {p10:.0f}/{p50:.0f}/{p90:.0f} {lu}")
    for ax in (ax_h, ax_c):
        if planned_td_m is not None:
            ax.axvline(planned_td_m * lf, color="tab:red", ls="--", label=f"planned TD {planned_td_m * lf:.0f} {lu}")
        ax.set_xlabel(f"reach (bit depth, {lu})")
        ax.grid(alpha=0.3)
    ax_h.set_ylabel("friction draws")
    ax_c.set_ylabel("fraction of draws with reach <= x")
    ax_c.set_ylim(0, 1.02)
    ax_h.legend(fontsize=8)
    ax_c.legend(fontsize=8, loc="lower right")
    fig.suptitle(title or f"reach over {a.size} friction draw(s)")
    return fig, (ax_h, ax_c)
