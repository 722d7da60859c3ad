"""The rotating reach (engineering.md §14.6): the deepest bit depth to which the string can be rotated on bottom
(the `drilling` load case of `numerics.loadcases`, the request's WOB target at the bit, `drilling.torque_on_bit_n_m`
on it, turning at `drilling.rpm`) within the top-drive torque limit, each section's make-up torque, combined
(von Mises) yield, helical lockup and the minimum hook load. Quasi-static, NumPy only, no engine.

The search is that of the reach without tools (`search.quasi_static_reach`): a scan of common depths (every
friction draw in one march per depth: the draws share the grid and differ in the friction factors only), then per
draw the root of the binding limit's margin, linear in the bracket, checked at +-tol/2 until the bracket is within
the tolerance. The reach is the deepest depth checked that passes (so the torque there is within the limits).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..model.case import Case
from ..numerics.discretise import discretise
from ..numerics.loadcases import case_friction, load_cases
from ..numerics.torsion import torsion_limits, von_mises_ratio
from .depth import case_at_depth
from .search import ReachRequest, _qs_bracket, bracket_probes, scan_depths, search_range_m, tolerance_m

ROTATING_LIMITED_BY = ("top_drive_torque", "make_up_torque", "combined_yield", "helical_lockup", "hook_load",
                       "search_range")
"""Why the rotating reach ends there: the surface torque reached `drilling.top_drive_torque_limit_n_m`, a node's
torque its section's `make_up_torque_n_m`, the von Mises stress of a node the yield strength, the march locked up
(helical contact), the hook load fell below the minimum, or the search range ended (a lower bound)."""


def rotating_margins(cases: Sequence[Case], depth_m: float, wob_n: float, min_hook_load_n: float
                     ) -> list[tuple[dict[str, float], float]]:
    """Rotating on bottom at bit depth `depth_m` (one grid, the first case's; each case its own friction): per
    case ({limit: margin}, surface torque N m). A margin is > = 0 where the limit holds: 1 - ratio for the torque
    and yield limits (dimensionless), (H - H_min) / WOB for the hook load, -inf where the march locks up."""
    c0 = case_at_depth(cases[0], depth_m, tools=False)
    c0 = dataclasses.replace(c0, drilling=dataclasses.replace(c0.drilling, initial_wob_n=float(wob_n)))
    grid = discretise(c0)
    # the turning modes' own friction: `friction.rotating` (calibrated from torque, §17.6) where the case sets it
    mu = np.stack([case_friction(dataclasses.replace(c0, friction=c.friction), grid, ["drilling"])[0]
                   for c in cases])
    with np.errstate(invalid="ignore", over="ignore"):
        lc = load_cases(c0, grid, ["drilling"] * len(cases), mu)
        lim = torsion_limits(c0, grid)  # per node, the weaker section's at a boundary
        yld = np.max(von_mises_ratio(lc.tension_n, lc.torque_n_m, lim), axis=1)
        mut = np.max(np.abs(lc.torque_n_m) / lim.make_up_torque_n_m, axis=1)
    limit = c0.drilling.top_drive_torque_limit_n_m
    out = []
    for i in range(len(cases)):
        q = float(lc.surface_torque_n_m[i])
        if lc.locked_up[i] or not math.isfinite(q):
            out.append(({"helical_lockup": -math.inf}, math.nan))
            continue
        m = {"combined_yield": 1.0 - yld[i], "hook_load": (float(lc.hook_load_n[i]) - min_hook_load_n) / wob_n}
        if limit is not None:
            m["top_drive_torque"] = 1.0 - q / limit
        if any(s.make_up_torque_n_m is not None for s in c0.string.sections):
            m["make_up_torque"] = 1.0 - mut[i]
        out.append((m, q))
    return out


def _binding(margins: dict[str, float]) -> str:
    """The limit with the least margin (the first of `ROTATING_LIMITED_BY` among equals)."""
    return min(sorted(margins, key=ROTATING_LIMITED_BY.index), key=lambda k: margins[k])


def _rot_root(pts: dict[float, tuple], lo: float, hi: float) -> float | None:
    """The depth in (lo, hi) where the margin of the limit binding at `hi`, linear between them, is 0; None where
    it is not finite at both (lockup) or does not fall."""
    key = pts[hi][2]
    a, b = pts[lo][1].get(key), pts[hi][1].get(key)
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or not a > b:
        return None
    return lo + a / (a - b) * (hi - lo)


def _rot_probes(pts: dict[float, tuple], tol: float) -> list[float]:
    """The next depths of one draw (`search.bracket_probes` on the binding limit's root)."""
    return bracket_probes(pts, tol, lambda lo, hi: _rot_root(pts, lo, hi))


def check_rotating(case: Case) -> None:
    """InputError unless the case turns: the rotating reach needs `drilling.rpm` > 0."""
    if not case.drilling.rpm > 0:
        raise InputError(f"--rotating: drilling.rpm is {case.drilling.rpm:g}; the rotating reach needs a rotary "
                         "speed > 0 (set drilling.rpm, e.g. --set drilling.rpm=60)")


def rotating_reach(cases: Sequence[Case], request: ReachRequest
                   ) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """The rotating reach of each case (one per friction draw) -> (reach (M,) m, limited_by (M,)
    (`ROTATING_LIMITED_BY`), surface torque at the reach (M,) N m). NaN where even the start fails, the stop
    where it does not fail. Each depth on the case's own grid (that of `wormti td`)."""
    c0 = cases[0]
    check_rotating(c0)
    start, stop = search_range_m(c0, request, tools=False)
    tol = tolerance_m(c0, request)
    m = len(cases)
    pts: list[dict[float, tuple]] = [{} for _ in range(m)]  # depth -> (ok, margins, limit, surface torque)

    def evaluate(rows: list[int], depth: float) -> None:
        res = rotating_margins([cases[i] for i in rows], depth, request.wob_target_n, request.min_hook_load_n)
        for i, (mg, q) in zip(rows, res):
            pts[i][depth] = (bool(min(mg.values()) >= 0), mg, _binding(mg), q)

    for d in np.linspace(start, stop, scan_depths(m)):
        evaluate(list(range(m)), float(d))
    for _ in range(60):
        probes: dict[float, list[int]] = {}
        for i in range(m):
            for d in _rot_probes(pts[i], tol):
                probes.setdefault(float(d), []).append(i)
        if not probes:
            break
        for d, rows in probes.items():
            evaluate(rows, d)
    reach, limit, torque = np.full(m, np.nan), ["search_range"] * m, np.full(m, np.nan)
    for i in range(m):
        lo, hi = _qs_bracket(pts[i])
        if hi is not None:
            limit[i] = pts[i][hi][2]
        if lo is not None:
            reach[i], torque[i] = lo, pts[i][lo][3]
    return reach, tuple(limit), torque
