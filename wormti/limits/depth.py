"""The case at a bit depth (engineering.md §14): the well extended or the string tripped to the depth, the tools
kept at their distances above the bit, and the grid of each depth.

Shallower than the TD the string is tripped (`numerics.loadcases.trip`, as `wormti td`); deeper, the top string
section grows and the last hole section reaches the new TD (a survey well cannot be extended beyond its last
station).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..model.case import Case
from ..model.drillstring import DrillString
from ..model.tools import Tools
from ..numerics.discretise import Grid, discretise
from ..numerics.loadcases import trip


def max_depth_m(case: Case) -> float:
    """The deepest bit depth the well can take: a survey's last station, else unbounded."""
    return float(case.well.survey.md_m[-1]) if case.well.profile == "survey" else math.inf


def above_bit_m(case: Case) -> tuple[float, ...]:
    """The shakers' distances above the bit (m), in the order of `tools.shaker_positions_m`."""
    return tuple(case.length_m - x for x in case.tools.shaker_positions_m) if case.tools.active else ()


def extend(case: Case, depth_m: float) -> Case:
    """`case` with the bit at `depth_m` >= its TD: the top string section and the last hole section longer, the
    tools taken off (as `trip` does)."""
    secs = list(case.string.sections)
    if secs[0].length_m is not None:
        secs[0] = dataclasses.replace(secs[0], length_m=float(secs[0].length_m) + depth_m - case.length_m)
    well = case.well
    hole = list(well.hole)
    if hole and hole[-1].bottom_md_m is not None:
        hole[-1] = dataclasses.replace(hole[-1], bottom_md_m=None)
    return dataclasses.replace(case, well=dataclasses.replace(well, td_m=depth_m, hole=tuple(hole)),
                               string=DrillString(tuple(secs)), tools=Tools())


def case_at_depth(case: Case, depth_m: float, tools: bool = True) -> Case:
    """`case` with the bit at `depth_m`: tripped (`trip`) or extended (`extend`); the tools at their distances
    above the bit (`tools=False`: off)."""
    depth_m = float(depth_m)
    if depth_m > max_depth_m(case) + 1e-9:
        raise InputError(f"bit depth {depth_m:g} m is beyond the survey's last station ({max_depth_m(case):g} m): "
                         "a survey well cannot be extended; give depths up to it (--depths) or extend the survey")
    out = trip(case, depth_m) if depth_m <= case.length_m + 1e-9 else extend(case, depth_m)
    if not (tools and case.tools.active):
        return dataclasses.replace(out, tools=Tools(arrangement="none", start_s=case.tools.start_s))
    pos = tuple(depth_m - a for a in above_bit_m(case))
    half = case.tools.shaker_length_m / 2
    if min(pos) - half < 0:
        raise InputError(f"bit depth {depth_m:g} m is too shallow for the tool layout (a shaker "
                         f"{max(above_bit_m(case)):g} m above the bit); start the search deeper (--depths)")
    return dataclasses.replace(out, tools=dataclasses.replace(case.tools, shaker_positions_m=pos))


def with_friction(case: Case, dynamic: float, static: float | None = None) -> Case:
    """`case` with [friction]'s coefficients (None static: the case's static/dynamic ratio kept)."""
    f = case.friction
    if static is None:
        static = dynamic * (f.static / f.dynamic) if f.dynamic > 0 else max(f.static, dynamic)
    return dataclasses.replace(case, friction=dataclasses.replace(f, dynamic=float(dynamic),
                                                                  static=float(max(static, dynamic))))


def nodes_for(depth_m: float, spacing_m: float) -> int:
    """The node count of a grid of `depth_m` at spacing <= `spacing_m` (the case's own: ceil(D / h) + 1)."""
    return max(2, math.ceil(depth_m / spacing_m - 1e-9) + 1)


def grids_at(cases: Sequence[Case], depths_m: Sequence[float], n_nodes: int | None, tools: bool
             ) -> tuple[list[Case], list[Grid]]:
    """Each case at its depth with node count `n_nodes` (spacing D / (N - 1); None: the case's own spacing) ->
    (cases, grids). Without tools (a march, no time steps) the time step is not checked against the spacing."""
    cs, gs = [], []
    for c, d in zip(cases, depths_m):
        cd = case_at_depth(c, d, tools)
        num = cd.numerics
        if n_nodes is not None:
            num = dataclasses.replace(num, node_spacing_m=d / (n_nodes - 1))
        if not tools:
            c_max = max(s.bar_wave_speed_m_s for s in cd.string.sections)
            num = dataclasses.replace(num, time_step_s=min(num.time_step_s, 0.5 * num.node_spacing_m / c_max))
        cd = dataclasses.replace(cd, numerics=num)
        cs.append(cd)
        gs.append(discretise(cd))
    return cs, gs


def group_candidates(depths_m: np.ndarray, case: Case, ratio: float) -> list[tuple[int, np.ndarray]]:
    """Split depths (flat) into groups of one node count: [(N, indices)], deepest first; in a group every
    spacing D / (N - 1) lies in [ratio h, h] (h the case's spacing)."""
    depths_m = np.asarray(depths_m, dtype=float)
    h = case.numerics.node_spacing_m
    order = np.argsort(-depths_m, kind="stable")
    out: list[tuple[int, list]] = []
    for i in order:
        d = depths_m[i]
        if out and d / (out[-1][0] - 1) >= ratio * h:
            out[-1][1].append(i)
        else:
            out.append((nodes_for(d, h), [i]))
    return [(n, np.array(ix)) for n, ix in out]
