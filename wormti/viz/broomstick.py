"""The broomstick chart (engineering.md §13, §17): hook load and surface torque against bit depth, depth downward
as engineers draw it."""

from __future__ import annotations

import numpy as np

from ..io.tdstore import TDStore
from ..numerics.loadcases import ROTATING
from ..units import display_unit
from .canvas import PlotError, pyplot

MODE_COLORS = {"pickup": "tab:red", "slackoff": "tab:blue", "rotating": "tab:green", "sliding": "tab:purple",
               "drilling": "tab:brown", "reaming": "tab:orange", "backreaming": "tab:olive"}
STYLES = ("-", "--", "-.", ":")


QUANTITIES = ("hook-load", "torque")
"""What a broomstick draws against bit depth: the hook load (engineering.md §13.3) or the surface torque (§17)."""


def broomstick_plot(store: TDStore, title: str | None = None, units: str = "si", quantity: str = "hook-load"):
    """One line per (mode, friction factor[, label]) of hook load or surface torque (`quantity`, QUANTITIES; "both":
    two panels side by side when a mode turns, else the hook load alone) against bit depth (increasing downward),
    in `units` (si: kN, kN m and m; field: klbf, kft lbf and ft); measured points as markers in their mode's colour
    (with residuals after a calibration); on the hook-load panel the surface weight to helical buckling, when the
    store holds it (`wormti td --helical-onset`), a black line per friction factor in that factor's line style.
    The torque panel draws the turning modes only (the others have none). Returns (figure, the data behind it,
    SI)."""
    plt = pyplot()
    d = store.data
    if np.unique(d["bit_depth_m"]).size < 2 and not store.has_measured:
        raise PlotError("a broomstick needs hook loads at several bit depths; rerun `wormti td` with --depths "
                        "START:STOP:STEP")
    if quantity not in (*QUANTITIES, "both"):
        raise PlotError(f"broomstick quantity {quantity!r}: choose one of {', '.join(QUANTITIES)}")
    turning = "surface_torque_n_m" in d and any(m in ROTATING for m in store.strings["mode"])
    if quantity == "torque" and not turning:
        raise PlotError("the store holds no torque of a turning mode; rerun `wormti td` with --mode rotating (or "
                        "drilling, reaming, backreaming)")
    panels = ("hook-load", "torque") if quantity == "both" and turning else \
        ("hook-load",) if quantity == "both" else (quantity,)
    fig, axes = plt.subplots(1, len(panels), figsize=(7 * len(panels), 7), squeeze=False)
    data: dict = {"mode": np.array(store.strings["mode"], dtype=object), "friction": d["friction"],
                  "label": np.array(store.strings.get("label", [""] * len(d["friction"])), dtype=object),
                  "bit_depth_m": d["bit_depth_m"]}
    for ax, q in zip(axes[0], panels):
        _panel(ax, store, q, units, data)
    name = store.attrs.get("case_name", "case")
    axes[0][0].set_title(title or f"broomstick — {name}", fontsize=10)
    fig.tight_layout()
    return fig, data


def _panel(ax, store: TDStore, quantity: str, units: str, data: dict) -> None:
    """One panel: `quantity` (QUANTITIES) of every (mode, friction, label) line against bit depth; adds its data."""
    key, si_unit, what_axis = {"hook-load": ("hook_load_n", "N", "hook load"),
                               "torque": ("surface_torque_n_m", "N m", "surface torque")}[quantity]
    (vu, vf), (lu, lf) = display_unit(si_unit, units), display_unit("m", units)
    d = store.data
    modes = store.strings["mode"]
    labels = store.strings.get("label", [""] * len(modes))
    fr = d["friction"]
    fr_values = sorted({float(f) for f in fr if not np.isnan(f)})
    lines: dict = {}
    for i, (m, lab) in enumerate(zip(modes, labels)):
        if quantity == "torque" and m not in ROTATING:
            continue  # no rotation, no torque
        # rotating off bottom takes no axial friction: one hook-load line whatever the friction factor
        f = "none" if m == "rotating" and quantity == "hook-load" else "case" if np.isnan(fr[i]) else float(fr[i])
        lines.setdefault((m, f, lab), {}).setdefault(float(d["bit_depth_m"][i]), i)
    for (m, f, lab), idx in lines.items():
        idx = np.array(list(idx.values()))
        idx = idx[np.argsort(d["bit_depth_m"][idx])]
        style = "-" if isinstance(f, str) or lab else STYLES[fr_values.index(f) % len(STYLES)]
        what = {"case": "case friction", "none": "no axial friction"}[f] if isinstance(f, str) else f"mu = {f:g}"
        ax.plot(d[key][idx] * vf, d["bit_depth_m"][idx] * lf, style, color=MODE_COLORS.get(m, "k"),
                lw=2.2 if lab else 1.3, marker="o" if idx.size == 1 else None, label=f"{m}, " + (lab or what))
    data[key] = d[key]
    n_onset = 0
    if quantity == "hook-load" and "onset_bit_depth_m" in d and np.size(d["onset_bit_depth_m"]):
        n_onset = _onset_lines(ax, d, fr_values, vf, lf, data)
    n_meas = _measured_points(ax, store, key, vf, lf, data) if store.has_measured else 0
    ax.invert_yaxis()
    ax.set_xlabel(f"{what_axis} ({vu})")
    ax.set_ylabel(f"bit depth, measured ({lu})")
    ax.grid(alpha=0.3)
    n = len(lines) + n_onset + n_meas
    ax.legend(fontsize=7 if n > 6 else 8, loc="best")


def _onset_lines(ax, d: dict, fr_values: list[float], ff: float, lf: float, data: dict) -> int:
    """The surface weight to helical buckling (slacking off on bottom, the hook load at which F first reaches F_h),
    one black line per friction factor in that factor's line style; adds its data; returns the line count."""
    ofr = d["onset_friction"]
    n = 0
    for f in dict.fromkeys("case" if np.isnan(x) else float(x) for x in ofr):
        sel = np.isnan(ofr) if f == "case" else ofr == f
        idx = np.flatnonzero(sel)
        idx = idx[np.argsort(d["onset_bit_depth_m"][idx])]
        what = "case friction" if f == "case" else f"mu = {f:g}"
        style = ":" if f == "case" or f not in fr_values else STYLES[fr_values.index(f) % len(STYLES)]
        ax.plot(d["onset_hook_load_n"][idx] * ff, d["onset_bit_depth_m"][idx] * lf, style, color="k", lw=1.6,
                marker="o" if idx.size == 1 else None, label=f"surface weight to helical buckling, {what}")
        n += 1
    data.update({"onset_friction": ofr, "onset_bit_depth_m": d["onset_bit_depth_m"],
                 "onset_hook_load_n": d["onset_hook_load_n"], "onset_wob_n": d["onset_wob_n"]})
    return n


def _measured_points(ax, store: TDStore, key: str, ff: float, lf: float, data: dict) -> int:
    """The measured points of `key` (hook_load_n, surface_torque_n_m: the store's `measured_<key>`, skipped when
    absent) as markers in their mode's colour; adds their data (with residuals after a calibration); returns the
    number of modes drawn."""
    d = store.data
    if f"measured_{key}" not in d:
        return 0
    mm = np.array(store.strings["measured_mode"])
    vals = np.asarray(d[f"measured_{key}"], dtype=float)
    drawn = 0
    for m in dict.fromkeys(mm.tolist()):
        sel = (mm == m) & np.isfinite(vals)
        if sel.any():
            ax.plot(vals[sel] * ff, d["measured_md_m"][sel] * lf, "x", ms=6, color=MODE_COLORS.get(m, "k"),
                    label=f"{m}, measured")
            drawn += 1
    data.update({"measured_mode": mm.astype(object), "measured_md_m": d["measured_md_m"], f"measured_{key}": vals})
    if key == "hook_load_n" and "measured_residual_n" in d:
        data["measured_residual_n"] = d["measured_residual_n"]
    return drawn
