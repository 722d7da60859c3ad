"""Along the string: max and RMS velocity, acceleration or angular velocity, or the effective friction, against
measured depth."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .. import analysis as an
from ..io.results import Results
from ..units import display_unit
from .canvas import PlotError, instances_of, legend, pyplot, set_title
from .labels import instance_label

PROFILE = {"velocity": (("max_velocity_eval_m_s", "rms_velocity_eval_m_s"), "velocity", "m/s"),
           "acceleration": (("max_acceleration_eval_m_s2", "rms_acceleration_eval_m_s2"), "acceleration", "m/s2"),
           "friction": (("effective_friction",), "effective friction", "1"),
           "rotation": (("max_omega_rad_s", "rms_omega_rad_s"), "angular velocity", "rad/s")}
"""quantity -> (datasets over the evaluation window, one panel each; word; unit). `window=False` takes the
whole-run [t_on, t_end] ones (the name without `_eval`; they include the first slip transient, which does not
converge with the grid: engineering.md §15). "rotation" (a turning run, engineering.md §18): where the top's rocking
or rotation reaches along the string, over the window only; "friction" is the axial component's."""


def profile_plot(res: Results, instances: Sequence[int] | None = None, quantity: str = "velocity",
                 title: str | None = None, labels: Sequence[str] | None = None, window: bool = True,
                 units: str = "si"):
    """Along measured depth, over the evaluation window (default) or [t_on, t_end]: max and RMS velocity or
    acceleration (two panels), or the effective friction (engineering.md §12; the dynamic coefficient dotted);
    shaker positions marked (one marker line per instance and panel); baselines dashed. Returns (Figure, data):
    md_m (N,) (md_m[i] per instance on different grids), each dataset drawn [i] (N,), shaker_positions_m[i]."""
    if quantity not in PROFILE:
        raise PlotError(f"--quantity {quantity!r}: choose {', '.join(PROFILE)}")
    plt = pyplot()
    inst = instances_of(res, instances)
    names, word, unit = PROFILE[quantity]
    unit, yf = display_unit(unit, units)
    lu, lf = display_unit("m", units)
    if not window and quantity == "rotation":
        raise PlotError("--whole-run: the angular velocity is recorded over the evaluation window only; drop "
                        "--whole-run")
    if not window and quantity in ("velocity", "acceleration"):
        names = tuple(n.replace("_eval", "") for n in names)
    if np.all(np.isnan(res.data[names[0]][inst])):
        if quantity == "rotation":
            raise PlotError("--quantity rotation: these instances do not turn (rotation.top = \"fixed\"); run a case "
                            "with rotation.top = \"rocking\" or \"constant\"")
        raise PlotError(f"{names[0]} is not in this file (written before wormti recorded it); rerun the case")
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 3.2 * len(names) + 0.8), sharex=True, layout="constrained",
                             squeeze=False)
    axes = axes[:, 0]
    data: dict[str, np.ndarray] = {}
    shared = np.ndim(res.md_m) == 1
    if shared:
        data["md_m"] = np.asarray(res.md_m)
    for k, i in enumerate(inst):
        lab = labels[k] if labels is not None else instance_label(res, i, units)
        data.update(_instance_on(axes, res, i, names, lab, lf, yf, shared))
        if quantity == "friction":
            axes[0].axhline(float(res.data["friction_dynamic"][i]), ls=":", lw=0.8, color="k")
    over = "evaluation window" if window else "t_on to t_end"
    if quantity == "friction":
        axes[0].set_ylabel("friction / contact force (1)")
    else:
        sym = {"velocity": "v", "acceleration": "a", "rotation": "omega"}[quantity]
        axes[0].set_ylabel(f"max |{sym}| ({unit})")
        axes[1].set_ylabel(f"RMS {sym} ({unit})")
    axes[-1].set_xlabel(f"measured depth ({lu})")
    for ax in axes:
        ax.grid(alpha=0.3)
    legend(axes[0], len(inst))
    axes[0].set_title(f"over the {over}; triangles: shaker positions (measured depth)", fontsize=8, loc="right")
    set_title(fig, f"{word[0].upper() + word[1:]} along the string", res.attrs, title, fig=True)
    return fig, data


def _instance_on(axes, res: Results, i: int, names: Sequence[str], label: str, lf: float, yf: float,
                 shared: bool) -> dict[str, np.ndarray]:
    """Draw instance i's datasets `names`, one per panel, its shakers marked; returns the data drawn (SI)."""
    md = an.md_of(res, i)
    data: dict[str, np.ndarray] = {} if shared else {f"md_m[{i}]": md}
    base = bool(res.data["is_baseline"][i])
    pos = res.data["shaker_positions_m"][i]
    pos = pos[np.isfinite(pos)]
    for ax, name in zip(axes, names):
        y = res.data[name][i]
        (ln,) = ax.plot(md * lf, y * yf, ls="--" if base else "-", lw=0.9, label=label)
        if pos.size:
            ok = np.isfinite(md)
            ax.plot(pos * lf, np.interp(pos, md[ok], y[ok]) * yf, ls="none", marker="v", ms=6,
                    color=ln.get_color(), markeredgecolor="k", markeredgewidth=0.5)
        data[f"{name}[{i}]"] = y
    if pos.size:
        data[f"shaker_positions_m[{i}]"] = pos
    return data
