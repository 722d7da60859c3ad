"""The two protocol studies' figures in docs/paper-studies.md (the top-force sensitivity on horizontal_3000 and
well_4200, the grid-converged frequency study), drawn from the stores its `wormti sweep` commands write.

Run from the folder holding those stores (top_force_static_limit.h5, top_force_sliding.h5, tfw_static_limit.h5,
tfw_sliding.h5, fc_h5.h5, fc_h2.5.h5, fc_h1.25.h5):
    python PATH/TO/scripts/protocol-figures.py [OUTDIR]   (default OUTDIR: docs/reproduce of this repository)
`wormti reproduce` then shows them in its report's last section when they are in its folder.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from wormti.analysis import open_store
from wormti.viz.canvas import pyplot, save_figure

STYLE = {"static_limit": dict(color="C3", marker="o"), "sliding": dict(color="C0", marker="s")}


def protocol_rows(res, protocol=None):
    """(tools-on instances, their baselines) of a store, of one starting protocol if given."""
    on = res.data["is_baseline"] == 0
    if protocol is not None:
        on &= np.array([s == protocol for s in res.strings["initial_state"]])
    idx = np.flatnonzero(on)
    return idx, res.data["baseline_index"][idx].astype(int)


def top_force_sensitivity(stores, path: Path) -> None:
    """delta_wob and the mean WOB (tools off and on) against the top force's offset from each protocol's own hook
    load (kN, negative = more push), one line per protocol; `stores`: protocol -> store over drilling.top_force_n."""
    fig, (a1, a2) = pyplot().subplots(1, 2, figsize=(11, 4.2), sharex=True)
    for protocol, res in stores.items():
        idx, base = protocol_rows(res)
        d = res.data
        off = (d["top_force_n"][idx] - d["hook_load_n"][idx]) * 1e-3
        o = np.argsort(off)
        st = STYLE.get(protocol, {})
        a1.plot(off[o], d["delta_wob_n"][idx][o] * 1e-3, label=protocol, ms=4, **st)
        a2.plot(off[o], d["wob_mean_n"][base][o] * 1e-3, label=f"{protocol}, tools off", ms=4, ls="--", **st)
        a2.plot(off[o], d["wob_mean_n"][idx][o] * 1e-3, label=f"{protocol}, tools on", ms=3, ls="-", **st)
    for a, yl in ((a1, "delta_wob (kN)"), (a2, "mean WOB (kN)")):
        a.axvline(0.0, ls=":", color="0.3")
        a.set_xlabel("top force - the protocol's hook load (kN; negative = more slack-off)")
        a.set_ylabel(yl)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    a1.set_title("The tools' gain against the top force")
    a2.set_title("Mean WOB, tools off (dashed) and on")
    fig.tight_layout()
    save_figure(fig, path)


def frequency_convergence(stores, path: Path, paper_optimum_hz: float = 96.0) -> None:
    """delta_wob against frequency, one panel per protocol, one line per grid; `stores`: grid label -> a store
    sweeping tools.frequency_hz and drilling.initial_state."""
    protocols = list(dict.fromkeys(s for r in stores.values() for s in r.strings["initial_state"]))
    fig, axes = pyplot().subplots(1, len(protocols), figsize=(5.5 * len(protocols), 4.2), squeeze=False)
    for ax, protocol in zip(axes[0], protocols):
        for k, (grid, res) in enumerate(stores.items()):
            idx, _ = protocol_rows(res, protocol)
            if not idx.size:
                continue
            f = res.data["frequency_hz"][idx]
            o = np.argsort(f)
            ax.plot(f[o], res.data["delta_wob_n"][idx][o] * 1e-3, marker="os^"[k % 3], ms=4, label=grid)
        ax.axvline(paper_optimum_hz, ls=":", color="0.3", label=f"the paper's optimum ({paper_optimum_hz:g} Hz)")
        ax.set_title(protocol)
        ax.set_xlabel("pulse frequency (Hz)")
        ax.set_ylabel("delta_wob (kN)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent / "docs" / "reproduce"
    for prefix, name in (("top_force_", "protocols_top_force.png"), ("tfw_", "protocols_top_force_well_4200.png")):
        top_force_sensitivity({p: open_store(f"{prefix}{p}.h5") for p in ("static_limit", "sliding")}, out / name)
    frequency_convergence({f"h = {h} m": open_store(f"fc_h{h}.h5") for h in ("5", "2.5", "1.25")},
                          out / "protocols_frequency_converged.png")
    print(f"wrote the three protocol figures to {out}")
