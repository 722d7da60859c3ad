"""The two contact-force readings on well_4200's build (docs/td/contact-force-sign.md): contact force per length
along the string in pick-up and slack-off at friction 0.35, and the hook loads at 0.2 and 0.35.

Run from the repository root: .venv/bin/python scripts/td-sign-figure.py  (writes docs/td/contact-force-sign.png)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from wormti.model.casefile import load_case
from wormti.numerics.discretise import discretise
from wormti.numerics.loadcases import load_cases
from wormti.viz.canvas import pyplot as _pyplot
from wormti.viz.canvas import save_figure

case, _ = load_case("wormti_paper/data/cases/well_4200.toml")
grid = discretise(case)
plt = _pyplot()
fig, ax = plt.subplots(figsize=(8, 4.5))
for sign, style in (("physical", "-"), ("seed", "--")):
    c = dataclasses.replace(case, friction=dataclasses.replace(case.friction, normal_force_sign=sign))
    for mu in (0.2, 0.35):
        lc = load_cases(c, grid, ("pickup", "slackoff"), np.full(grid.n_nodes, mu))
        print(f"{sign:9s} mu {mu:4.2f}: pick-up {lc.hook_load_n[0] / 1e3:6.1f} kN, slack-off "
              f"{lc.hook_load_n[1] / 1e3:6.1f} kN")
        if mu == 0.35:
            for i, (mode, color) in enumerate((("pickup", "tab:red"), ("slackoff", "tab:blue"))):
                ax.plot(grid.s_m, lc.normal_force_n[i] / grid.cell_m, style, color=color, lw=1.3,
                        label=f"{mode}, {sign}")
ax.axvspan(1290, 1290 + 90 / 3 * 30, color="0.9", zorder=0, label="build (3 deg/30 m)")
ax.set_xlabel("measured depth (m)")
ax.set_ylabel("contact force (N/m)")
ax.set_xlim(1000, 3000)
ax.grid(alpha=0.3)
ax.legend(fontsize=8)
ax.set_title("well_4200 at friction 0.35: the two contact-force readings", fontsize=10)
fig.tight_layout()
save_figure(fig, "docs/td/contact-force-sign.png")
