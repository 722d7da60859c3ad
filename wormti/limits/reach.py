"""Lockup and reach of a sliding string (engineering.md §14), without and with the tools.

Reach = the largest bit depth at which sliding with the target WOB still needs a hook load >= a minimum
(default 0 N: no push from surface), with no helical lockup and no pipe-body yield.

- Without tools (quasi-static): the sliding march (engineering.md §11: mu_d N and the drag C_p ROP uphole,
  the target WOB at the bit) gives the hook load H(D) at bit depth D; a scan of common depths (all friction
  draws in one march per depth) brackets each draw's reach, which is then refined by linear interpolation and a
  check at +-tol/2 to `tolerance_m` (default: the case's node spacing).
- With the tools (dynamic): at each candidate depth the top force is held at H_min - block weight and the run
  starts in steady sliding at the WOB W0(D) that the sliding march gives at that top force (so with the tools
  off the WOB stays W0: only the tools change it). The reach is the largest depth whose window-mean WOB
  reaches the target, searched between the reach without tools and the depth D0 where the string cannot
  slide to bottom without tools. Each search step runs the candidates of every draw together in one engine
  launch (`simulate.simulate_many`), each candidate on its own grid (the case's node spacing, N = ceil(D / h) + 1,
  the grid of `wormti td`): the engine takes batches of different node counts in one launch. Their W0 come
  from one sliding march of all candidates (`Stacked.mixed`, each bit for bit its own grid's march).

The case at depth D is the well extended (the top string section longer, the last hole section deeper) or
tripped (`numerics.loadcases.trip`) to D, the tools kept at their distances above the bit.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.case import Case
from ..model.drillstring import DrillString
from ..model.tools import Tools
from ..numerics.discretise import Grid, discretise, node_friction, yield_force_per_node_n
from ..numerics.loadcases import trip
from ..numerics.statics import HelicalContact, StackedGrid, helical_contact, locked_up, march

LIMITED_BY = ("hook_load", "helical_lockup", "yield", "search_range")
"""Why the reach ends there: the hook load reached the minimum (the WOB fell below the target, with tools), the
required push diverged (helical lockup), the pipe body yielded, or the search range ended (a lower bound)."""
QS_SPACING_RATIO = 0.9
"""With several friction draws, the refining marches of the reach without tools group the draws' depths by node
count with every spacing in [0.9 h, h] (one march per group); one draw: its own grid, as `wormti td`."""

ZERO_WOB_N = 1.0
"""The 'vanishing' WOB of the search's ceiling: the reach without tools at 1 N on the bit."""

ProgressFn = Callable[[int, int, str], None]
"""progress(done, total, note): search steps (batches) done of the most planned."""


# ----------------------------------------------------------------------------- the request and the result


@dataclass(frozen=True)
class ReachRequest:
    """What to search for. Depths in m, forces in N."""

    wob_target_n: float
    min_hook_load_n: float = 0.0
    start_m: float | None = None        # search range (None: half the case's TD)
    stop_m: float | None = None         # None: 3 TD (a profile well), the last station (a survey)
    tolerance_m: float | None = None    # None: the case's node spacing
    candidates: int = 4                 # K candidate depths per draw in the first search step
    refine_candidates: int = 3          # per draw in the later steps (around the secant root, +-tol apart)
    max_steps: int = 6                  # search steps (batches) with tools at most
    span_m: float | None = None         # first step's candidates: [qs reach, + span] (None: 25 % of it)

    def __post_init__(self) -> None:
        if not (self.wob_target_n > 0 and math.isfinite(self.wob_target_n)):
            raise InputError(f"--wob-target must be a finite WOB > 0 N (got {self.wob_target_n:g})")
        if not math.isfinite(self.min_hook_load_n):
            raise InputError("--min-hook-load must be finite")
        if self.candidates < 2 or self.refine_candidates < 2:
            raise InputError(f"candidates per search step must be >= 2 (got {self.candidates}, "
                             f"{self.refine_candidates})")
        if self.max_steps < 1:
            raise InputError(f"search steps must be >= 1 (got {self.max_steps})")
        if self.tolerance_m is not None and not self.tolerance_m > 0:
            raise InputError(f"the reach tolerance must be > 0 m (got {self.tolerance_m:g})")


@dataclass(frozen=True)
class ReachResult:
    """The reach of M friction draws (M = 1 without a Monte-Carlo); arrays (M,), depths in m."""

    friction_dynamic: np.ndarray
    friction_static: np.ndarray
    reach_without_tools_m: np.ndarray
    reach_with_tools_m: np.ndarray          # NaN where the tools were not searched (tools off)
    limited_by_without: tuple[str, ...]
    limited_by_with: tuple[str, ...]
    capped: np.ndarray                      # bool: the reach with tools sits at D0 (see `dynamic_reach`)
    search_range_m: tuple[float, float]
    tolerance_m: float
    batches: int                            # engine launches
    instances: int                          # engine instances over all batches
    elapsed_s: float
    steps: tuple[dict, ...] = ()            # per search step: its launch (node counts, instances, seconds)

    @property
    def gain_m(self) -> np.ndarray:
        return self.reach_with_tools_m - self.reach_without_tools_m

    def percentiles(self, planned_td_m: float | None = None) -> dict:
        """P10 / P50 / P90 of both reaches and of the gain (m); with `planned_td_m`, P(reach >= it)."""
        out: dict = {}
        for name, x in (("without_tools", self.reach_without_tools_m), ("with_tools", self.reach_with_tools_m),
                        ("gain", self.gain_m)):
            p10, p50, p90 = np.percentile(x, [10, 50, 90])
            out[name] = {"p10_m": float(p10), "p50_m": float(p50), "p90_m": float(p90)}
        if planned_td_m is not None:
            out["planned_td_m"] = float(planned_td_m)
            out["p_reach_planned_td_without_tools"] = float(np.mean(self.reach_without_tools_m >= planned_td_m))
            out["p_reach_planned_td_with_tools"] = float(np.mean(self.reach_with_tools_m >= planned_td_m))
        return out


# ----------------------------------------------------------------------------- the case at a bit depth


def max_depth_m(case: Case) -> float:
    """The deepest bit depth the well can take: a survey's last station, else unbounded."""
    return float(case.well.survey.md_m[-1]) if case.well.profile == "survey" else math.inf


def above_bit_m(case: Case) -> tuple[float, ...]:
    """The shakers' distances above the bit (m), in the order of `tools.shaker_positions_m`."""
    return tuple(case.length_m - x for x in case.tools.shaker_positions_m) if case.tools.active else ()


def case_at_depth(case: Case, depth_m: float, tools: bool = True) -> Case:
    """`case` with the bit at `depth_m`: tripped (`trip`) or extended (the top string section and the last hole
    section longer); the tools at their distances above the bit (`tools=False`: off)."""
    depth_m = float(depth_m)
    if depth_m > max_depth_m(case) + 1e-9:
        raise InputError(f"bit depth {depth_m:g} m is beyond the survey's last station ({max_depth_m(case):g} m): "
                         "a survey well cannot be extended; give depths up to it (--depths) or extend the survey")
    td = case.length_m
    if depth_m <= td + 1e-9:
        out = trip(case, depth_m)
    else:
        secs = list(case.string.sections)
        if secs[0].length_m is not None:
            secs[0] = dataclasses.replace(secs[0], length_m=float(secs[0].length_m) + depth_m - td)
        well = case.well
        hole = list(well.hole)
        if hole and hole[-1].bottom_md_m is not None:
            hole[-1] = dataclasses.replace(hole[-1], bottom_md_m=None)
        out = dataclasses.replace(case, well=dataclasses.replace(well, td_m=depth_m, hole=tuple(hole)),
                                  string=DrillString(tuple(secs)), tools=Tools())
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


# ----------------------------------------------------------------------------- the sliding march, stacked


@dataclass(frozen=True)
class Stacked:
    """B cases on grids of one node count N, for one sliding march of `statics.march` (a `StackedGrid`)."""

    grid: StackedGrid
    drag_n: np.ndarray     # (B, N) C_p ROP per node
    mu: np.ndarray         # (B, N) dynamic friction per node
    sign: np.ndarray       # (B,)
    helical: HelicalContact | None  # per node (B, N), zero where a case has no helical contact; None: none has
    top: np.ndarray | None = None  # (B,) each case's top node: grids of different node counts (`mixed`); None: 0

    @classmethod
    def mixed(cls, cases: Sequence[Case], grids: Sequence[Grid]) -> Stacked:
        """B cases on grids of any node counts, each at the bottom of N = the largest (its bit at N - 1), zeros
        above its top node N - N_i (`statics.march`'s `top_node`): one march for all, each case's values those of
        its own march bit for bit."""
        n = max(g.n_nodes for g in grids)
        one = cls.of(cases, grids) if len({g.n_nodes for g in grids}) == 1 else None
        if one is not None:
            return one

        def pad(rows):
            out = np.zeros((len(rows), n))
            for i, r in enumerate(rows):
                out[i, n - r.size:] = r
            return out

        parts = [cls.of([c], [g]) for c, g in zip(cases, grids)]
        helical = None
        if any(p.helical is not None for p in parts):
            helical = HelicalContact(
                critical_n=pad([np.zeros(g.n_nodes) if p.helical is None else p.helical.critical_n[0]
                                for p, g in zip(parts, grids)]),
                per_n2=pad([np.zeros(g.n_nodes) if p.helical is None else p.helical.per_n2[0]
                            for p, g in zip(parts, grids)]))
        grid = StackedGrid(*(pad([getattr(p.grid, k)[0] for p in parts])
                             for k in ("gravity_n", "ka_cell", "kp_cell", "lateral_weight_n")))
        return cls(grid=grid, drag_n=pad([p.drag_n[0] for p in parts]), mu=pad([p.mu[0] for p in parts]),
                   sign=np.array([c.friction.sign for c in cases]), helical=helical,
                   top=np.array([n - g.n_nodes for g in grids]))

    @classmethod
    def of(cls, cases: Sequence[Case], grids: Sequence[Grid]) -> Stacked:
        hel = [helical_contact(c, g) for c, g in zip(cases, grids)]
        helical = None
        if any(h is not None for h in hel):
            zero = [np.zeros(g.n_nodes) for g in grids]
            helical = HelicalContact(
                critical_n=np.stack([z if h is None else h.critical_n for h, z in zip(hel, zero)]),
                per_n2=np.stack([z if h is None else h.per_n2 for h, z in zip(hel, zero)]))
        return cls(grid=StackedGrid.of(grids),
                   drag_n=np.stack([c.fluid.drag_n_s_m2 * g.cell_m * c.drilling.rop_m_s for c, g in zip(cases, grids)]),
                   mu=np.stack([node_friction(c, g).mu_d for c, g in zip(cases, grids)]),
                   sign=np.array([c.friction.sign for c in cases]), helical=helical)

    def march(self, wob_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sliding march (mu_d N and the drag uphole, `wob_n` (B,) at the bit) of the B cases at once ->
        element tensions (N-1, B; a case of fewer nodes in its last rows, zeros above) and the top force (B,;
        -inf where it locks up)."""
        wob = np.broadcast_to(np.asarray(wob_n, dtype=float), self.sign.shape)
        te, top = march(self.grid, self.mu, wob, self.sign, self.drag_n, self.helical, self.top)
        if self.top is not None:  # the columns above a case's top node are not its own: zero
            te[np.arange(te.shape[1])[None, :] < self.top[:, None]] = 0.0
        return te.T, top


def march_locked(te: np.ndarray, top: np.ndarray) -> np.ndarray:
    """(B,) True where the march locked up in helical buckling (`statics.locked_up`: its top force is -inf).
    `te` (N-1, B), `top` (B,)."""
    return locked_up(top) | ~np.all(np.isfinite(te), axis=0)


def yielded(te: np.ndarray, cases: Sequence[Case], grids: Sequence[Grid]) -> np.ndarray:
    """(B,) True where |T| of an element (N-1, B) exceeds the pipe-body yield of its upper node's section."""
    out = np.zeros(len(cases), dtype=bool)
    for i, (c, g) in enumerate(zip(cases, grids)):
        y = yield_force_per_node_n(c, g)
        out[i] = bool(np.any(np.abs(te[:, i]) > np.minimum(y[:-1], y[1:])))
    return out


def grids_at(cases: Sequence[Case], depths_m: Sequence[float], n_nodes: int | None, tools: bool
             ) -> tuple[list, list]:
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


def nodes_for(depth_m: float, spacing_m: float) -> int:
    """The node count of a grid of `depth_m` at spacing <= `spacing_m` (the case's own: ceil(D / h) + 1)."""
    return max(2, math.ceil(depth_m / spacing_m - 1e-9) + 1)


def sliding_hook_load_n(cases: Sequence[Case], depths_m: Sequence[float], wob_n: float | Sequence[float],
                        spacing_ratio: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hook load (B,) of sliding with `wob_n` at the bit (the sliding march: mu_d N and the drag C_p ROP
    uphole), each case at its depth, and where it locks up (B,) and yields (B,). `spacing_ratio` None: each on
    its own grid (the case's node spacing, the grid of `wormti td`), cases at one depth or of one node count in
    one march; a ratio r: one march per group of one node count, every spacing in [r h, h] (`group_candidates`)."""
    depths_m = np.asarray(depths_m, dtype=float)
    b = depths_m.size
    wob_all = np.broadcast_to(np.asarray(wob_n, dtype=float), (b,))
    hook, lock, yld = np.zeros(b), np.zeros(b, dtype=bool), np.zeros(b, dtype=bool)
    groups: dict[int, list[int]] = {}
    if spacing_ratio is None:
        for i, d in enumerate(depths_m):
            groups.setdefault(nodes_for(d, cases[i].numerics.node_spacing_m), []).append(i)
    else:
        groups = {n: list(ix) for n, ix in group_candidates(depths_m, cases[0], spacing_ratio, cfl=False)}
    for n_nodes, ix in groups.items():
        cs, gs = [], []
        grid_of: dict[float, tuple] = {}
        for i in ix:  # one grid per depth (the draws differ in friction only)
            d = float(depths_m[i])
            if d not in grid_of:
                grid_of[d] = grids_at([cases[i]], [d], None if spacing_ratio is None else n_nodes, tools=False)
            c1, g1 = grid_of[d]
            cs.append(dataclasses.replace(c1[0], friction=cases[i].friction))
            gs.append(g1[0])
        st = Stacked.of(cs, gs)
        wob = wob_all[ix]
        with np.errstate(over="ignore", invalid="ignore"):
            te, top = st.march(wob)
        hook[ix] = top + np.array([c.drilling.block_weight_n for c in cs])
        lock[ix] = march_locked(te, top)
        yld[ix] = yielded(te, cs, gs)
    return hook, lock, yld


# ----------------------------------------------------------------------------- without tools


def search_range_m(case: Case, request: ReachRequest, tools: bool = True) -> tuple[float, float]:
    """(start, stop) of the depth search; InputError where it does not fit the well or (`tools`) the tools.
    The default start: half the TD, or deeper where the tool layout needs it."""
    td = case.length_m
    tools_top = max(above_bit_m(case), default=0.0) + case.tools.shaker_length_m / 2
    start = max(0.5 * td, tools_top + 2 * case.numerics.node_spacing_m) if request.start_m is None \
        else float(request.start_m)
    stop = min(3.0 * td, max_depth_m(case)) if request.stop_m is None else float(request.stop_m)
    if not (case.numerics.node_spacing_m * 2 <= start < stop):
        raise InputError(f"--depths {start:g}:{stop:g}: give START < STOP, START >= two node spacings "
                         f"({2 * case.numerics.node_spacing_m:g} m)")
    if stop > max_depth_m(case) + 1e-9:
        case_at_depth(case, stop)  # the one-line error for a survey well
    if tools and case.tools.active and start < tools_top:
        raise InputError(f"--depths START {start:g} m is shallower than the tool layout reaches ({tools_top:g} m "
                         "above the bit); start deeper")
    return start, stop


def _limit(locked: bool, yld: bool) -> str:
    return "helical_lockup" if locked else "yield" if yld else "hook_load"


def quasi_static_reach(cases: Sequence[Case], request: ReachRequest, wob_n: Sequence[float] | None = None
                       ) -> tuple[np.ndarray, tuple[str, ...]]:
    """The reach without tools of each case (one per friction draw) -> (reach (M,) m, limited_by (M,)).
    `wob_n` (M,): each case's WOB (None: the request's target).

    A scan of common depths (every draw in one march per depth) brackets each draw's reach; then per draw the
    linear interpolation of the hook load in the bracket and a check at +-tol/2 around it, until the bracket is
    within the tolerance (bisection where the interpolation misses). Each hook load is on the case's own grid
    at that depth (that of `wormti td`). The hook-load limit is interpolated in the final bracket; NaN where even
    the start fails, the stop where it does not fail."""
    c0 = cases[0]
    start, stop = search_range_m(c0, request, tools=False)
    tol = request.tolerance_m or c0.numerics.node_spacing_m
    hmin = request.min_hook_load_n
    m = len(cases)
    w = np.full(m, request.wob_target_n) if wob_n is None else np.asarray(wob_n, dtype=float)
    pts: list[dict[float, tuple]] = [{} for _ in range(m)]  # depth -> (ok, hook, limit)

    def evaluate(rows: list[int], depths: list[float], ratio: float | None = None) -> None:
        if not rows:
            return
        hook, lock, yld = sliding_hook_load_n([cases[i] for i in rows], depths, w[rows], ratio)
        for i, d, hk, lk, yl in zip(rows, depths, hook, lock, yld):
            pts[i][float(d)] = (bool(hk >= hmin and not lk and not yl), float(hk), _limit(lk, yl))

    n_scan = 5 if m <= 2 else 33  # one draw (and its ceiling): bisect from few points
    for d in np.linspace(start, stop, n_scan):
        evaluate(list(range(m)), [float(d)] * m)

    def bracket(i):
        ds = sorted(pts[i])
        bad = [d for d in ds if not pts[i][d][0]]
        hi = bad[0] if bad else None
        good = [d for d in ds if pts[i][d][0] and (hi is None or d < hi)]
        return (good[-1] if good else None), hi

    for _ in range(60):
        rows, depths = [], []
        for i in range(m):
            lo, hi = bracket(i)
            if lo is None or hi is None or hi - lo <= tol:
                continue
            h_lo, h_hi = pts[i][lo][1], pts[i][hi][1]
            est = lo + (h_lo - hmin) / (h_lo - h_hi) * (hi - lo) if pts[i][hi][2] == "hook_load" and h_lo > h_hi \
                else 0.5 * (lo + hi)
            if hi - lo <= 4 * tol or not (lo < est < hi):
                est = 0.5 * (lo + hi) if not (lo < est < hi) else est
            for d in (est - tol / 2, est + tol / 2) if hi - lo > 2 * tol else (0.5 * (lo + hi),):
                if lo < d < hi:
                    rows.append(i)
                    depths.append(float(d))
        if not rows:
            break
        evaluate(rows, depths, None if m <= 2 else QS_SPACING_RATIO)
    reach, limit = np.full(m, np.nan), ["hook_load"] * m
    for i in range(m):
        lo, hi = bracket(i)
        if lo is None:
            limit[i] = pts[i][hi][2]
        elif hi is None:
            reach[i], limit[i] = stop, "search_range"
        else:
            limit[i] = pts[i][hi][2]
            h_lo, h_hi = pts[i][lo][1], pts[i][hi][1]
            reach[i] = lo + (h_lo - hmin) / (h_lo - h_hi) * (hi - lo) if limit[i] == "hook_load" and h_lo > h_hi \
                else lo
    return reach, tuple(limit)


# ----------------------------------------------------------------------------- with tools


def tools_off_wob_n(stacked: Stacked, top_force_n: np.ndarray, guess_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bit force W0 (B,) >= 0 at which the sliding march's top force is `top_force_n` (B,) (secant on the
    nearly linear top(W), to 1 mN of top force), and where that march locks up (B,). Where even W0 = 0 needs
    more push than `top_force_n` gives, W0 = 0."""
    f = np.asarray(top_force_n, dtype=float)
    w_a = np.maximum(np.asarray(guess_n, dtype=float), 0.0)
    w_b = w_a + 1e4
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        _, t_a = stacked.march(w_a)
        te, t_b = stacked.march(w_b)
        slope = np.full(f.size, -1.0)
        for _ in range(12):
            dw = w_b - w_a
            new = (dw != 0) & np.isfinite(t_b - t_a)
            slope = np.where(new, (t_b - t_a) / np.where(new, dw, 1.0), slope)
            slope = np.where(np.isfinite(slope) & (slope < 0), slope, -1.0)
            w_c = np.maximum(w_b + (f - t_b) / slope, 0.0)
            w_c = np.where(np.isfinite(w_c), w_c, 0.0)
            if np.all((np.abs(t_b - f) <= 1e-3) | ((w_b == 0) & (t_b <= f)) | ~np.isfinite(t_b)):
                break
            w_a, t_a, w_b = w_b, t_b, w_c
            te, t_b = stacked.march(w_b)
        lock = march_locked(te, t_b)
    return w_b, lock


def group_candidates(depths_m: np.ndarray, case: Case, ratio: float, cfl: bool = True
                     ) -> list[tuple[int, np.ndarray]]:
    """Split candidate depths (flat) into batches of one node count: [(N, indices)], deepest first. In a batch
    every spacing D / (N - 1) lies in [max(ratio h, c tau), h] (h the case's spacing; c tau the CFL limit,
    unless `cfl` is False)."""
    depths_m = np.asarray(depths_m, dtype=float)
    h = case.numerics.node_spacing_m
    h_cfl = max(s.bar_wave_speed_m_s for s in case.string.sections) * case.numerics.time_step_s if cfl else 0.0
    h_min = max(ratio * h, h_cfl * (1 + 1e-9))
    order = np.argsort(-depths_m, kind="stable")
    out: list[tuple[int, list]] = []
    for i in order:
        d = depths_m[i]
        if out and d / (out[-1][0] - 1) >= h_min:
            out[-1][1].append(i)
        else:
            out.append((nodes_for(d, h), [i]))
    return [(n, np.array(ix)) for n, ix in out]


def run_candidates(cases: Sequence[Case], depths_m: np.ndarray, request: ReachRequest, engine: str, arch: str,
                   threads: int | None, on_batch=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list]:
    """Dynamic runs of `cases[i]` at `depths_m[i]` (flat, B), each on its own grid (the case's node spacing, as
    `wormti td`), top force H_min - block weight, starting in steady sliding at W0, all in one engine launch
    (`simulate.simulate_many`: one batch per node count, the batches in one launch) -> (window-mean WOB (B,),
    limit-hit codes (B,) str or '', W0 (B,), steady (B,), the launch's record)."""
    from ..simulate import simulate_many

    b = len(cases)
    wob = np.full(b, np.nan)
    steady = np.ones(b, dtype=bool)
    why = [""] * b
    cs, gs = [], []
    for c, d in zip(cases, depths_m):
        c1, g1 = grids_at([c], [d], None, tools=True)
        cs.append(c1[0])
        gs.append(g1[0])
    st = Stacked.mixed(cs, gs)  # W0 of every candidate in one march (each on its own grid)
    top = np.array([request.min_hook_load_n - c.drilling.block_weight_n for c in cs])
    w0, lock = tools_off_wob_n(st, top, np.full(b, request.wob_target_n))
    # where even W0 = 0 needs more push than the minimum hook load gives, the string cannot slide to bottom
    # without the tools: the sliding protocol has no steady start there and the depth counts as not reached
    live = [j for j in range(b) if w0[j] > 0 and not lock[j]]
    for j in range(b):
        if j not in live:
            wob[j], why[j] = 0.0, "helical_lockup" if lock[j] else "hook_load"
    groups: dict[int, list[int]] = {}
    for j in live:
        groups.setdefault(gs[j].n_nodes, []).append(j)
    sec = 0.0
    if live:
        run = {j: dataclasses.replace(cs[j], drilling=dataclasses.replace(
            cs[j].drilling, initial_state="sliding", initial_wob_n=float(w0[j]), top_force_n=float(top[j])))
            for j in live}
        t0 = time.perf_counter()
        results = simulate_many([[run[j] for j in ix] for ix in groups.values()], engine=engine, arch=arch,
                                threads=threads, baselines=False)
        sec = time.perf_counter() - t0
        for ix, res in zip(groups.values(), results):
            mean = np.asarray(res.data["wob_mean_n"], dtype=float)
            load = np.maximum(np.asarray(res.data["max_tension_n"]), -np.asarray(res.data["min_tension_n"]))
            for r, j in enumerate(ix):
                wob[j] = mean[r]
                steady[j] = bool(res.data["steady"][r] == 1)
                why[j] = "yield" if np.any(load[r] > yield_force_per_node_n(cs[j], gs[j])) else ""
    nodes = sorted(groups)
    spacing = [float(depths_m[j] / (gs[j].n_nodes - 1)) for j in live]
    records = [{"nodes": [nodes[0], nodes[-1]] if nodes else [], "node_counts": len(nodes),
                "instances": len(live), "skipped": b - len(live), "seconds": sec,
                "spacing_m": [min(spacing), max(spacing)] if spacing else []}]
    if on_batch is not None:
        on_batch()
    return wob, np.array(why, dtype=object), w0, steady, records


def reserve_engine(n_instances: int, n_nodes: int, n_shakers: int, arch: str, threads: int | None) -> None:
    """Build the Taichi engine for the largest batch up front: the engine runtime reuses an engine whose fields
    fit a batch, so the search's batches (of varying size and node count) compile the kernels once."""
    from ..engine import backend

    backend.init(arch, threads)
    from ..engine.engine import engine_for

    engine_for(n_instances, n_nodes, max(n_shakers, 1))


def dynamic_reach(cases: Sequence[Case], request: ReachRequest, reach0_m: np.ndarray, engine: str = "taichi",
                  arch: str = "cpu", threads: int | None = None, progress: ProgressFn | None = None,
                  zero: tuple[np.ndarray, tuple[str, ...]] | None = None
                  ) -> tuple[np.ndarray, tuple[str, ...], np.ndarray, list]:
    """The reach with the tools of each case, searched from its reach without tools `reach0_m` (M,).

    The bracket starts at [reach0, D0], D0 the depth where even W0 = 0 needs more push than the minimum hook
    load gives (the reach without tools of a vanishing WOB: beyond it the string cannot slide to bottom without
    tools, so it counts as not reached). Step 1 runs K candidates spread over the bracket; later steps
    candidates around the secant root of WOB - target (through the bracket's ends, or the two deepest reached
    depths), until the bracket is within the tolerance. The reach is that root in the final bracket.
    -> (reach (M,), limited_by (M,), capped (M,): the reach is D0 with the tools' WOB still above the target
    there (a lower bound), step records)."""
    c0 = cases[0]
    start, stop = search_range_m(c0, request)
    tol = request.tolerance_m or c0.numerics.node_spacing_m
    k = request.candidates
    m = len(cases)
    zero, zero_lim = zero or quasi_static_reach(cases, request, np.full(m, ZERO_WOB_N))
    base = np.where(np.isfinite(reach0_m), reach0_m, start)
    ceiling = np.where(np.isfinite(zero), zero, base)
    # (depth, wob - target, limit) per draw; the ceiling is known not reached (not run)
    seen: list[list[tuple[float, float, str]]] = [[] for _ in range(m)]
    for i in range(m):
        if zero_lim[i] != "search_range" and ceiling[i] > base[i]:
            seen[i].append((float(ceiling[i]), -math.inf, zero_lim[i]))
    done = np.zeros(m, dtype=bool)
    reach = np.full(m, np.nan)
    limit = ["hook_load"] * m
    steps = []

    def bracket(i):
        pts = sorted(seen[i])
        bad = [p for p in pts if not p[1] >= 0]
        hi = bad[0] if bad else None
        good = [p for p in pts if p[1] >= 0 and (hi is None or p[0] < hi[0])]
        return (good[-1] if good else None), hi

    def root(i, lo, hi):
        """Secant root of WOB - target: through lo and hi if both ran, else the two deepest reached depths."""
        a, b = lo, hi
        if not np.isfinite(hi[1]):
            good = [p for p in sorted(seen[i]) if p[1] >= 0 and p[0] <= lo[0]]
            if len(good) < 2:
                return 0.5 * (lo[0] + hi[0])
            a, b = good[-2], good[-1]
        if a[1] == b[1]:
            return 0.5 * (lo[0] + hi[0])
        x = a[0] + a[1] / (a[1] - b[1]) * (b[0] - a[0])
        if x >= hi[0] and not np.isfinite(hi[1]):
            return None  # the tools' WOB still above the target at the ceiling: look just below it
        return x if lo[0] < x < hi[0] else 0.5 * (lo[0] + hi[0])

    if engine == "taichi":  # one engine (compiled once) that every batch of the search fits
        reserve_engine(m * max(k, request.refine_candidates), nodes_for(stop, c0.numerics.node_spacing_m),
                       max(len(c.tools.shaker_positions_m) for c in cases), arch, threads)
    for step in range(request.max_steps):
        cand = []
        for i in range(m):
            if done[i]:
                cand.append(None)
                continue
            lo, hi = bracket(i)
            if step == 0:
                top = ceiling[i] if ceiling[i] > base[i] else base[i] + (request.span_m or 0.25 * base[i])
                d = base[i] + (top - base[i]) * np.arange(k) / k
            elif lo is None:      # nothing reached: go shallower
                low = min(p[0] for p in seen[i])
                d = low - (request.span_m or 0.25 * low) * np.linspace(1.0 / k, 1.0, k) * 2.0 ** (step - 1)
            elif hi is None:      # everything reached (no ceiling in the range): go deeper
                d = lo[0] + (request.span_m or 0.25 * lo[0]) * np.linspace(1.0 / k, 1.0, k) * 2.0 ** (step - 1)
            else:
                est = root(i, lo, hi)
                if est is None:
                    d = hi[0] - 0.5 * tol * np.arange(1, 3) / 2
                else:
                    kr = request.refine_candidates
                    delta = max(0.99 * tol, (hi[0] - lo[0]) / (8 * kr))  # a root within +-tol closes the bracket
                    d = est + delta * (np.arange(kr) - (kr - 1) / 2)
                d = np.clip(d, lo[0] + 0.1 * tol, hi[0] - 0.1 * tol)
            d = np.unique(np.clip(d, start, stop))
            d = d[[all(abs(x - p[0]) > 1e-6 for p in seen[i]) for x in d]]
            cand.append(d if d.size else None)
            if not d.size:
                done[i] = True
        idx = [i for i in range(m) if cand[i] is not None]
        if not idx:
            break
        flat_case = [cases[i] for i in idx for _ in cand[i]]
        flat_depth = np.concatenate([cand[i] for i in idx])
        owner = np.concatenate([[i] * len(cand[i]) for i in idx])
        t0 = time.perf_counter()
        wob, why, w0, steady, records = run_candidates(flat_case, flat_depth, request, engine, arch, threads)
        steps.append({"step": step + 1, "instances": int(sum(r["instances"] for r in records)),
                      "batches": records, "seconds": time.perf_counter() - t0, "draw": owner.tolist(),
                      "depth_m": flat_depth.tolist(), "wob_mean_n": wob.tolist(), "tools_off_wob_n": w0.tolist(),
                      "steady": steady.tolist()})
        for i, d, w, y in zip(owner, flat_depth, wob, why):
            g = (w - request.wob_target_n) if not y else -math.inf
            seen[i].append((float(d), float(g), y or "hook_load"))
        for i in idx:
            lo, hi = bracket(i)
            if hi is None and max(p[0] for p in seen[i]) >= stop - 1e-9:
                done[i], reach[i], limit[i] = True, stop, "search_range"
            elif lo is None and min(p[0] for p in seen[i]) <= start + 1e-9:
                done[i], reach[i], limit[i] = True, math.nan, hi[2]
            elif lo is not None and hi is not None:
                limit[i] = hi[2]
                done[i] = hi[0] - lo[0] <= tol
        if progress is not None:
            progress(step + 1, request.max_steps, f"{int(done.sum())}/{m} draws within {tol:g} m")
        if done.all():
            break
    capped = np.zeros(m, dtype=bool)
    for i in range(m):
        lo, hi = bracket(i)
        if limit[i] == "search_range" or lo is None:
            continue
        limit[i] = hi[2] if hi is not None else "search_range"
        x = None if hi is None or not np.isfinite(hi[1]) else root(i, lo, hi)
        reach[i] = lo[0] if x is None else x
        capped[i] = hi is not None and abs(hi[0] - ceiling[i]) < 1e-6 and not np.isfinite(hi[1])
    return reach, tuple(limit), capped, steps


# ----------------------------------------------------------------------------- friction draws and the whole search


def friction_draws(case: Case, n: int, mean: float, std: float, seed: int = 0, sampling: str = "random") -> list[Case]:
    """`n` copies of `case` with mu_d ~ normal(mean, std) truncated at >= 0.01 (the sweep's Monte-Carlo, same seed
    -> same draws) and mu_s keeping the case's mu_s / mu_d."""
    from ..studies.sweepfile import Distribution, MonteCarlo

    if n < 1 or not (std > 0) or not (mean > 0):
        raise InputError(f"--friction-mc {n}:{mean:g}:{std:g}: give N >= 1, mean > 0 and std > 0")
    mc = MonteCarlo(n=n, seed=seed, sampling=sampling,
                    params=(("friction.dynamic", Distribution("normal", {"mean": mean, "std": std, "low": 0.01})),))
    return monte_carlo_cases(case, mc)


def monte_carlo_cases(case: Case, mc) -> list[Case]:
    """The cases of a sweep's `[monte_carlo]` block (`studies.sweepfile.MonteCarlo`) over friction.dynamic and/or
    friction.static (a dynamic draw alone keeps the case's mu_s / mu_d)."""
    from ..studies.sweepfile import monte_carlo_samples

    keys = [k for k, _ in mc.params]
    for k in keys:
        if k not in ("friction.dynamic", "friction.static"):
            raise InputError(f"monte_carlo.params.{k!r}: the reach draws friction only (friction.dynamic, "
                             "friction.static)")
    x = monte_carlo_samples(mc)
    out = []
    for row in x:
        v = dict(zip(keys, (float(a) for a in row)))
        dyn = v.get("friction.dynamic", case.friction.dynamic)
        stat = v.get("friction.static")
        if stat is not None and dyn > stat:
            dyn = stat
        out.append(with_friction(case, dyn, stat))
    return out


def reach(cases: Case | Sequence[Case], request: ReachRequest, tools: bool = True, engine: str = "taichi",
          arch: str = "cpu", threads: int | None = None, progress: ProgressFn | None = None) -> ReachResult:
    """The reach of `cases` (one, or one per friction draw) without the tools and, with `tools` and a case that
    has them, with them."""
    cases = [cases] if isinstance(cases, Case) else list(cases)
    if not cases:
        raise InputError("no case to search")
    t0 = time.perf_counter()
    c0 = cases[0]
    rng = search_range_m(c0, request, tools and c0.tools.active)
    tol = request.tolerance_m or c0.numerics.node_spacing_m
    m = len(cases)
    if tools and c0.tools.active:
        # the reach at the target and at a vanishing WOB (the search's ceiling) in the same marches
        both, lim = quasi_static_reach(cases + cases, request, [request.wob_target_n] * m + [ZERO_WOB_N] * m)
        r0, lim0 = both[:m], lim[:m]
        r1, lim1, capped, steps = dynamic_reach(cases, request, r0, engine, arch, threads, progress,
                                                zero=(both[m:], lim[m:]))
    else:
        r0, lim0 = quasi_static_reach(cases, request)
        r1, lim1, capped, steps = np.full(m, np.nan), ("",) * m, np.zeros(m, dtype=bool), []
    return ReachResult(
        friction_dynamic=np.array([c.friction.dynamic for c in cases]),
        friction_static=np.array([c.friction.static for c in cases]),
        reach_without_tools_m=r0, reach_with_tools_m=r1, limited_by_without=lim0, limited_by_with=lim1,
        capped=capped,
        search_range_m=rng, tolerance_m=tol, batches=sum(len(s["batches"]) for s in steps),
        instances=sum(s["instances"] for s in steps), elapsed_s=time.perf_counter() - t0, steps=tuple(steps))


def plan_text(cases: Sequence[Case], request: ReachRequest, length=lambda m: f"{m:g} m") -> list[str]:
    """The planned search, one line each (for --dry-run): range, tolerance, steps and instances per step.
    `length(m)`: a length as shown (the CLI's display units)."""
    c0 = cases[0]
    start, stop = search_range_m(c0, request)
    tol = request.tolerance_m or c0.numerics.node_spacing_m
    n = c0.numerics
    lines = [f"search     {length(start)} .. {length(stop)}, tolerance {length(tol)}, {len(cases)} friction draw(s)",
             f"no tools   a scan of {5 if len(cases) == 1 else 33} depths (one march of all draws each), then "
             "per draw the interpolated root checked at +-tol/2 (marches of one node count)"]
    if c0.tools.active:
        lines.append(f"tools      up to {request.max_steps} search steps: the first one batch of {request.candidates} "
                     f"candidates x {len(cases)} draws = {request.candidates * len(cases)} instances, the later "
                     f"ones {request.refine_candidates} x the draws not yet within the tolerance (each candidate on "
                     f"its own grid, one engine launch per step), {n.n_steps} time steps of {n.time_step_s:g} s")
    else:
        lines.append("tools      none in the case: the reach with tools is not searched")
    return lines


__all__ = ["LIMITED_BY", "ReachRequest", "ReachResult", "case_at_depth", "dynamic_reach", "friction_draws",
           "monte_carlo_cases", "quasi_static_reach", "reach", "sliding_hook_load_n", "with_friction",
           "march_locked"]
