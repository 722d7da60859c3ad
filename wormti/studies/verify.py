"""Grid verification (engineering.md §15): the case at h, h/r, h/r^2 (tau scaled with h, the same CFL number)
and Roache's grid convergence index of each scalar.

Roache, P. J. (1998), *Verification and Validation in Computational Science and Engineering*, Hermosa, ch. 5;
the formulas as in Celik et al. (2008), "Procedure for estimation and reporting of uncertainty due to
discretization in CFD applications", J. Fluids Eng. 130(7), 078001 (Fs = 1.25 for three grids).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import InputError
from ..model.case import Case, check_stability, n_elements
from ..simulate import simulate

SAFETY_FACTOR = 1.25
"""Roache's factor of safety for a three-grid study."""
ORDER_RANGE = (0.5, 4.0)
"""An observed order outside this range is not trusted (engineering.md §15)."""
ASYMPTOTIC_TOL = 0.1
"""|asymptotic ratio - 1| beyond this: the grids are not in the asymptotic range."""
SCALARS = ("wob_mean_n", "wob_std_n", "delta_wob_n", "effective_friction_string", "max_tension_string_eval_n",
           "max_tension_fluctuation_n", "max_acceleration_string_eval_m_s2")
"""The per-instance scalars verified (of the case, not its baseline)."""


def gci(f1: float, f2: float, f3: float, ratio: float) -> dict[str, Any]:
    """Roache's GCI of one scalar from the finest (f1), middle (f2) and coarsest (f3) grid, refined by `ratio`.

    observed order p = ln(|f3 - f2| / |f2 - f1|) / ln r; GCI_fine = Fs |f2 - f1| / (|f1| (r^p - 1));
    asymptotic ratio GCI_23 / (r^p GCI_12) (near 1 in the asymptotic range). `converged` is False, with the
    reason, for oscillatory convergence (the differences change sign), p outside ORDER_RANGE, or an asymptotic
    ratio off 1 by more than ASYMPTOTIC_TOL."""
    e21, e32 = f2 - f1, f3 - f2
    out: dict[str, Any] = {"values": [f1, f2, f3], "observed_order": math.nan, "gci_fine": math.nan,
                           "asymptotic_ratio": math.nan, "converged": False, "reason": ""}
    if not all(math.isfinite(x) for x in (f1, f2, f3)):
        out["reason"] = "not finite on every grid"
        return out
    if e21 == 0 and e32 == 0:
        out.update(gci_fine=0.0, converged=True, reason="equal on all three grids")
        return out
    if e21 == 0 or e32 == 0:
        out["reason"] = "two grids agree exactly and the third does not: no order can be observed"
        return out
    p = math.log(abs(e32) / abs(e21)) / math.log(ratio)
    rp = ratio**p
    out["observed_order"] = p
    if f1 != 0 and f2 != 0 and rp != 1:
        g12 = SAFETY_FACTOR * abs(e21) / (abs(f1) * (rp - 1))
        g23 = SAFETY_FACTOR * abs(e32) / (abs(f2) * (rp - 1))
        out["gci_fine"] = g12
        out["asymptotic_ratio"] = g23 / (rp * g12)
    reasons = []
    if (e21 > 0) != (e32 > 0):
        reasons.append("oscillatory convergence (the differences change sign)")
    if not ORDER_RANGE[0] < p < ORDER_RANGE[1]:
        reasons.append(f"observed order {p:.3g} outside {ORDER_RANGE[0]:g}..{ORDER_RANGE[1]:g}")
    if not math.isfinite(out["gci_fine"]):
        reasons.append("no relative GCI (a zero value)")
    elif abs(out["asymptotic_ratio"] - 1) > ASYMPTOTIC_TOL:
        reasons.append(f"asymptotic ratio {out['asymptotic_ratio']:.3g}, not near 1")
    out["converged"] = not reasons
    out["reason"] = "; ".join(reasons)
    return out


def levels(case: Case, ratio: float = 2.0) -> list[Case]:
    """The case at h, h/r, h/r^2 with tau scaled alike (same CFL number), finest first."""
    if not ratio > 1:
        raise InputError(f"--ratio {ratio:g}: the refinement ratio must exceed 1 (e.g. 2)")
    num = case.numerics
    out = []
    for k in (2, 1, 0):
        f = ratio**k
        c = replace(case, numerics=replace(num, node_spacing_m=num.node_spacing_m / f,
                                           time_step_s=num.time_step_s / f))
        check_stability(c)
        out.append(c)
    return out


def cost(cases: Sequence[Case]) -> list[int]:
    """Node-updates of each level (the case and its tools-off baseline): nodes x steps x 2."""
    return [2 * (n_elements(c) + 1) * c.numerics.n_steps for c in cases]


@dataclass(frozen=True)
class GridPlan:
    """The three grids of a verification (`grid_plan`) and what each costs, nothing run."""

    ratio: float
    cases: tuple[Case, ...]     # finest first
    node_updates: tuple[int, ...]

    def to_json(self) -> dict[str, Any]:
        """The JSON object of `wormti verify --dry-run --json`."""
        w = self.node_updates
        return {"ratio": self.ratio, "levels": [{"node_spacing_m": c.numerics.node_spacing_m,
                                                 "time_step_s": c.numerics.time_step_s, "node_updates": n}
                                                for c, n in zip(self.cases, w)],
                "node_updates": sum(w), "finest_over_coarsest": w[0] / w[-1]}

    def lines(self) -> list[str]:
        """One line per grid (h, tau, node-updates), then the total and the finest's cost over the coarsest's."""
        p = self.to_json()
        return [f"h = {lv['node_spacing_m']:8.4g} m   tau = {lv['time_step_s']:.4g} s   "
                f"{lv['node_updates']:.3e} node-updates" for lv in p["levels"]] + [
            f"total {p['node_updates']:.3e} node-updates; the finest grid costs {p['finest_over_coarsest']:.3g}x "
            "the coarsest (nodes x steps)"]


def grid_plan(case: Case, ratio: float = 2.0) -> GridPlan:
    """The grids `levels(case, ratio)` and their cost."""
    cases = levels(case, ratio)
    return GridPlan(ratio, tuple(cases), tuple(cost(cases)))


def grids_line(out: dict[str, Any]) -> tuple[str, str]:
    """The (label, text) line naming the grids of a verification's result (`verify`), finest first."""
    hs = " / ".join(f"{lv['node_spacing_m']:g}" for lv in out["levels"])
    return ("grids", f"h = {hs} m (finest first), r = {out['ratio']:g}")


def verify(case: Case, ratio: float = 2.0, scalars: Sequence[str] = SCALARS, arch: str = "cpu",
           threads: int | None = None, progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Run the three levels (one batch each: their node counts differ) and the GCI of every scalar.

    Returns {"ratio", "levels": [{"node_spacing_m", "time_step_s"}, finest first], "scalars": {name: gci(...)}}.
    `progress(done, total)` counts node-updates."""
    cases = levels(case, ratio)
    work = cost(cases)
    total, done = sum(work), 0
    values: list[dict[str, float]] = []
    for c, w in zip(cases[::-1], work[::-1]):  # coarsest first: its result comes soonest
        def cb(k, n, done=done, w=w):
            if progress is not None:
                progress(done + int(w * k / max(n, 1)), total)

        res = simulate(c, arch=arch, threads=threads, progress=cb)
        values.append({s: float(np.asarray(res.data[s])[0]) for s in scalars})
        done += w
    f3, f2, f1 = values
    return {"ratio": ratio,
            "levels": [{"node_spacing_m": c.numerics.node_spacing_m, "time_step_s": c.numerics.time_step_s}
                       for c in cases],
            "scalars": {s: gci(f1[s], f2[s], f3[s], ratio) for s in scalars}}
