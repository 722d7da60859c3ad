"""WOB against time: one line per instance, baselines dashed, the evaluation window shaded; for a turning string
(engineering.md §18) also the surface torque and the toolface (the bit's rotation) below it."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..io.results import Results
from ..units import RAD_TO_DEG, display_unit
from .canvas import instances_of, legend, pyplot, set_title
from .labels import instance_label


def wob_plot(res: Results, instances: Sequence[int] | None = None, title: str | None = None,
             labels: Sequence[str] | None = None, units: str = "si"):
    """(Figure, data) of WOB (kN or klbf) against time (s), one line per instance; baselines dashed, the evaluation
    window shaded. Where some of the instances turn, two panels below: the surface torque (kN m or kft lbf) and the
    toolface, the bit's rotation (deg) since the window start, with the top drive's rotation since t = 0 (dotted:
    rocked, the angle it is rocked to, +-A; turning, its turns) on its own right-hand axis. `data`: time_s (S,) and
    wob_n[i] (S,) per instance, SI; for a turning instance also surface_torque_n_m[i], bit_rotation_rel_rad[i] (since
    the window start) and top_rotation_rad[i]."""
    plt = pyplot()
    fu, ff = display_unit("N", units)
    inst = instances_of(res, instances)
    turning = [i for i in inst if res.turns(i)]
    if turning:
        fig, axes = plt.subplots(3, 1, figsize=(9, 9), layout="constrained", sharex=True,
                                 gridspec_kw={"height_ratios": (2, 1, 1)})
        ax = axes[0]
    else:
        fig, ax = plt.subplots(figsize=(9, 4.8), layout="constrained")
        axes = [ax]
    t = res.time_s
    data: dict[str, np.ndarray] = {"time_s": t}
    colours = {}
    for k, i in enumerate(inst):
        base = bool(res.data["is_baseline"][i])
        (line,) = ax.plot(t, res.data["wob_n"][i] * ff, ls="--" if base else "-", lw=1.0 if base else 0.8,
                          label=labels[k] if labels is not None else instance_label(res, i, units))
        colours[i] = line.get_color()
        data[f"wob_n[{i}]"] = res.data["wob_n"][i]
    t0 = float(np.nanmin(res.data["eval_start_s"][inst]))
    ax.axvspan(t0, t[-1], color="0.9", zorder=0, label="evaluation window")
    ax.set_ylabel(f"weight on bit ({fu})")
    ax.set_xlim(t[0], t[-1])
    legend(ax, len(inst) + 1)
    set_title(ax, "WOB", res.attrs, title)
    if turning:
        data.update(_rotation_panels(res, turning, colours, axes[1], axes[2], units))
    for a in axes:
        a.grid(alpha=0.3)
        if a is not ax:
            a.axvspan(t0, t[-1], color="0.9", zorder=0)
    axes[-1].set_xlabel("time (s)")
    return fig, data


def _rotation_panels(res: Results, turning: Sequence[int], colours: dict, tax, fax, units: str) -> dict:
    """Draw the surface torque on `tax` and the toolface on `fax` for the turning instances; their data (SI)."""
    qu, qf = display_unit("N m", units)
    t, d = res.time_s, res.data
    data: dict[str, np.ndarray] = {}
    top_ax = fax.twinx()  # the top's own scale: its hundreds of degrees would flatten the bit's few
    for i in turning:
        ls = "--" if d["is_baseline"][i] else "-"
        tax.plot(t, d["surface_torque_n_m"][i] * qf, ls=ls, lw=0.8, color=colours[i])
        t_eval = float(d["eval_start_s"][i])
        bit = d["bit_rotation_rad"][i] - np.interp(t_eval, t, d["bit_rotation_rad"][i])
        top = d["top_rotation_rad"][i]  # since t = 0: rocked, the angle the driller sets (+-A about 0)
        fax.plot(t, bit * RAD_TO_DEG, ls=ls, lw=0.9, color=colours[i])
        top_ax.plot(t, top * RAD_TO_DEG, ls=":", lw=0.7, color=colours[i])
        data[f"surface_torque_n_m[{i}]"] = d["surface_torque_n_m"][i]
        data[f"bit_rotation_rel_rad[{i}]"] = bit
        data[f"top_rotation_rad[{i}]"] = top
    tax.set_ylabel(f"surface torque ({qu})")
    fax.set_ylabel("bit (toolface) since\nwindow start (deg)")
    top_ax.set_ylabel("top drive since t = 0 (deg)")
    fax.plot([], [], ls="-", color="0.3", label="bit (toolface), left axis")
    fax.plot([], [], ls=":", color="0.3", label="top drive, right axis")
    fax.legend(fontsize=8, loc="best")
    return data


def wob_figure(results: Results, instances: list[int] | None = None, title: str | None = None,
               units: str = "si"):
    """WOB against time (s); baselines dashed, the evaluation window shaded, and for a turning string the surface
    torque and the toolface below. Returns the Figure."""
    return wob_plot(results, instances, title, units=units)[0]
