"""The broomstick chart (engineering.md §13): hook load against bit depth, depth downward as engineers draw it."""

from __future__ import annotations

import numpy as np

from ..io.tdstore import TDStore
from ..units import display_unit
from .canvas import PlotError, pyplot

MODE_COLORS = {"pickup": "tab:red", "slackoff": "tab:blue", "rotating": "tab:green", "sliding": "tab:purple",
               "drilling": "tab:brown", "reaming": "tab:orange", "backreaming": "tab:olive"}
STYLES = ("-", "--", "-.", ":")


def broomstick_plot(store: TDStore, title: str | None = None, units: str = "si"):
    """One line per (mode, friction factor[, label]) of hook load against bit depth (increasing downward), in
    `units` (si: kN and m; field: klbf and ft); measured points as markers in their mode's colour (with
    residuals after a calibration); the surface weight to helical buckling, when the store holds it
    (`wormti td --helical-onset`), a black line per friction factor in that factor's line style. Returns
    (figure, the data behind it, SI)."""
    plt = pyplot()
    (fu, ff), (lu, lf) = display_unit("N", units), display_unit("m", units)
    d = store.data
    modes = store.strings["mode"]
    labels = store.strings.get("label", [""] * len(modes))
    fr = d["friction"]
    if np.unique(d["bit_depth_m"]).size < 2 and not store.has_measured:
        raise PlotError("a broomstick needs hook loads at several bit depths; rerun `wormti td` with --depths "
                        "START:STOP:STEP")
    fig, ax = plt.subplots(figsize=(7, 7))
    fr_values = sorted({float(f) for f in fr if not np.isnan(f)})
    lines = {}
    for i, (m, lab) in enumerate(zip(modes, labels)):
        # rotating off bottom takes no axial friction: one line whatever the friction factor
        f = "none" if m == "rotating" else "case" if np.isnan(fr[i]) else float(fr[i])
        lines.setdefault((m, f, lab), {}).setdefault(float(d["bit_depth_m"][i]), i)
    for (m, f, lab), idx in lines.items():
        idx = np.array(list(idx.values()))
        idx = idx[np.argsort(d["bit_depth_m"][idx])]
        style = "-" if isinstance(f, str) or lab else STYLES[fr_values.index(f) % len(STYLES)]
        what = {"case": "case friction", "none": "no axial friction"}[f] if isinstance(f, str) else f"mu = {f:g}"
        text = f"{m}, " + (lab if lab else what)
        ax.plot(d["hook_load_n"][idx] * ff, d["bit_depth_m"][idx] * lf, style, color=MODE_COLORS.get(m, "k"),
                lw=2.2 if lab else 1.3, marker="o" if idx.size == 1 else None, label=text)
    data = {"mode": np.array(modes, dtype=object), "friction": fr, "label": np.array(labels, dtype=object),
            "bit_depth_m": d["bit_depth_m"], "hook_load_n": d["hook_load_n"]}
    n_onset = _onset_lines(ax, d, fr_values, ff, lf, data) if "onset_bit_depth_m" in d and \
        np.size(d["onset_bit_depth_m"]) else 0
    if store.has_measured:
        _measured_points(ax, store, ff, lf, data)
    ax.invert_yaxis()
    ax.set_xlabel(f"hook load ({fu})")
    ax.set_ylabel(f"bit depth, measured ({lu})")
    ax.grid(alpha=0.3)
    ax.set_title(title or f"broomstick — {store.attrs.get('case_name', 'case')}", fontsize=10)
    n = len(lines) + n_onset + (len(set(store.strings.get("measured_mode", []))) if store.has_measured else 0)
    ax.legend(fontsize=7 if n > 6 else 8, loc="best")
    fig.tight_layout()
    return fig, data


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


def _measured_points(ax, store: TDStore, ff: float, lf: float, data: dict) -> None:
    """The measured points as markers in their mode's colour; adds their data (with residuals after a calibration)."""
    d = store.data
    mm = np.array(store.strings["measured_mode"])
    for m in dict.fromkeys(mm.tolist()):
        sel = mm == m
        ax.plot(d["measured_hook_load_n"][sel] * ff, d["measured_md_m"][sel] * lf, "x", ms=6,
                color=MODE_COLORS.get(m, "k"), label=f"{m}, measured")
    data.update({"measured_mode": mm.astype(object), "measured_md_m": d["measured_md_m"],
                 "measured_hook_load_n": d["measured_hook_load_n"]})
    if "measured_residual_n" in d:
        data["measured_residual_n"] = d["measured_residual_n"]
