"""The depth searches of the reach (engineering.md §14): without tools on the sliding march, with the tools on
dynamic runs of candidate depths, one engine launch per search step.

- Without tools (quasi-static): a scan of common depths (all rows in one march per depth) brackets each row's
  reach, refined by linear interpolation of the hook load and a check at +-tol/2 to the tolerance.
- With the tools (dynamic): at each candidate depth the top force is held at H_min - block weight and the run
  starts in steady sliding at the WOB W0(D) of the sliding march at that top force; the reach is the largest
  depth whose window-mean WOB reaches the target, searched between the reach without tools and the depth D0
  where the string cannot slide to bottom without tools.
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
from ..numerics.discretise import yield_force_per_node_n
from .depth import above_bit_m, case_at_depth, grids_at, max_depth_m, nodes_for
from .march import Stacked, sliding_hook_load_n, tools_off_wob_n

QS_SPACING_RATIO = 0.9
"""With several rows, the refining marches of the reach without tools group the rows' depths by node count with
every spacing in [0.9 h, h] (one march per group); few rows (`FEW_ROWS`): each on its own grid, as `wormti td`."""

FEW_ROWS = 2
"""Rows of the search without tools (one per friction draw; with tools twice: the target and the ceiling) up to
which it bisects from a coarse scan on each row's own grid: one draw and its ceiling."""

SCAN_DEPTHS = {True: 5, False: 33}
"""Common depths of the scan without tools: few rows (`FEW_ROWS`) / more rows, whose reaches spread wider."""

ZERO_WOB_N = 1.0
"""The 'vanishing' WOB of the search's ceiling: the reach without tools at 1 N on the bit."""

ProgressFn = Callable[[int, int, str], None]
"""progress(done, total, note): search steps (batches) done of the most planned."""

Point = tuple[float, float, str]
"""A candidate run with tools: (depth m, window-mean WOB - target N (-inf: not reached), limit)."""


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
    planned_td_m: float | None = None   # the summary's planned TD: reached or not, P(reach >= it)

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


def scan_rows(draws: int, tools: bool) -> int:
    """The rows `reach` searches without tools: each draw at the target WOB and, with `tools`, also at a vanishing
    WOB (the ceiling of the search with tools), in the same marches."""
    return 2 * draws if tools else draws


def scan_depths(rows: int) -> int:
    """The common depths of the scan of `quasi_static_reach` over `rows` rows (`SCAN_DEPTHS`)."""
    return SCAN_DEPTHS[rows <= FEW_ROWS]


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


def tolerance_m(case: Case, request: ReachRequest) -> float:
    """The search's depth tolerance: the request's, else the case's node spacing."""
    return request.tolerance_m or case.numerics.node_spacing_m


# ----------------------------------------------------------------------------- without tools


def _limit(locked: bool, yld: bool) -> str:
    return "helical_lockup" if locked else "yield" if yld else "hook_load"


def _qs_bracket(pts: dict[float, tuple]) -> tuple[float | None, float | None]:
    """(deepest passing depth above the shallowest failing one, that failing depth); None where there is none."""
    ds = sorted(pts)
    bad = [d for d in ds if not pts[d][0]]
    hi = bad[0] if bad else None
    good = [d for d in ds if pts[d][0] and (hi is None or d < hi)]
    return (good[-1] if good else None), hi


def _hook_root(pts: dict[float, tuple], lo: float, hi: float, hmin: float) -> float | None:
    """The depth in [lo, hi] where the hook load, linear between them, reaches `hmin`; None where `hi` fails by
    another limit or the hook load does not fall."""
    h_lo, h_hi = pts[lo][1], pts[hi][1]
    if pts[hi][2] == "hook_load" and h_lo > h_hi:
        return lo + (h_lo - hmin) / (h_lo - h_hi) * (hi - lo)
    return None


def _qs_probes(pts: dict[float, tuple], tol: float, hmin: float) -> list[float]:
    """The next depths of one row of the reach without tools (`bracket_probes` on the hook load's root)."""
    return bracket_probes(pts, tol, lambda lo, hi: _hook_root(pts, lo, hi, hmin))


def bracket_probes(pts: dict[float, tuple], tol: float, root) -> list[float]:
    """The next depths of one row: +-tol/2 around `root(lo, hi)`, the interpolated root in the bracket (bisection
    where it misses or is None), or the bracket's middle once it is within 2 tol; none once within the tolerance."""
    lo, hi = _qs_bracket(pts)
    if lo is None or hi is None or hi - lo <= tol:
        return []
    est = root(lo, hi)
    if est is None or not (lo < est < hi):
        est = 0.5 * (lo + hi)
    return [d for d in ((est - tol / 2, est + tol / 2) if hi - lo > 2 * tol else (0.5 * (lo + hi),)) if lo < d < hi]


def quasi_static_reach(cases: Sequence[Case], request: ReachRequest, wob_n: Sequence[float] | None = None
                       ) -> tuple[np.ndarray, tuple[str, ...]]:
    """The reach without tools of each case (one row per friction draw) -> (reach (M,) m, limited_by (M,)).
    `wob_n` (M,): each case's WOB (None: the request's target).

    A scan of `scan_depths(M)` common depths (every row in one march per depth) brackets each row's reach; then
    per row the linear interpolation of the hook load in the bracket and a check at +-tol/2 around it, until the
    bracket is within the tolerance (bisection where the interpolation misses). Each hook load is on the case's
    own grid at that depth (that of `wormti td`; more than `FEW_ROWS` rows: grouped, `QS_SPACING_RATIO`). The
    hook-load limit is interpolated in the final bracket; NaN where even the start fails, the stop where it does
    not fail."""
    c0 = cases[0]
    start, stop = search_range_m(c0, request, tools=False)
    tol = tolerance_m(c0, request)
    hmin = request.min_hook_load_n
    m = len(cases)
    w = np.full(m, request.wob_target_n) if wob_n is None else np.asarray(wob_n, dtype=float)
    pts: list[dict[float, tuple]] = [{} for _ in range(m)]  # depth -> (ok, hook, limit)

    def evaluate(rows: list[int], depths: list[float], ratio: float | None = None) -> None:
        hook, lock, yld = sliding_hook_load_n([cases[i] for i in rows], depths, w[rows], ratio)
        for i, d, hk, lk, yl in zip(rows, depths, hook, lock, yld):
            pts[i][float(d)] = (bool(hk >= hmin and not lk and not yl), float(hk), _limit(lk, yl))

    for d in np.linspace(start, stop, scan_depths(m)):
        evaluate(list(range(m)), [float(d)] * m)
    for _ in range(60):
        probes = [(i, d) for i in range(m) for d in _qs_probes(pts[i], tol, hmin)]
        if not probes:
            break
        evaluate([i for i, _ in probes], [d for _, d in probes], None if m <= FEW_ROWS else QS_SPACING_RATIO)
    reach, limit = np.full(m, np.nan), ["hook_load"] * m
    for i in range(m):
        lo, hi = _qs_bracket(pts[i])
        if lo is None:
            limit[i] = pts[i][hi][2]
        elif hi is None:
            reach[i], limit[i] = stop, "search_range"
        else:
            limit[i] = pts[i][hi][2]
            x = _hook_root(pts[i], lo, hi, hmin)
            reach[i] = lo if x is None else x
    return reach, tuple(limit)


# ----------------------------------------------------------------------------- with tools


def run_candidates(cases: Sequence[Case], depths_m: np.ndarray, request: ReachRequest, engine: str, arch: str,
                   threads: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list]:
    """Dynamic runs of `cases[i]` at `depths_m[i]` (flat, B), each on its own grid (the case's node spacing, as
    `wormti td`), top force H_min - block weight, starting in steady sliding at W0, all in one engine launch
    (`simulate.simulate_many`: one batch per node count, the batches in one launch) -> (window-mean WOB (B,),
    limit-hit codes (B,) str or '', W0 (B,), steady (B,), the launch's record)."""
    b = len(cases)
    wob = np.full(b, np.nan)
    steady = np.ones(b, dtype=bool)
    why = [""] * b
    cs, gs = [], []
    for c, d in zip(cases, depths_m):
        c1, g1 = grids_at([c], [d], None, tools=True)
        cs.append(c1[0])
        gs.append(g1[0])
    top = np.array([request.min_hook_load_n - c.drilling.block_weight_n for c in cs])
    w0, lock = tools_off_wob_n(Stacked.mixed(cs, gs), top, np.full(b, request.wob_target_n))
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
        t0 = time.perf_counter()
        results = _launch([[_sliding_start(cs[j], w0[j], top[j]) for j in ix] for ix in groups.values()],
                          engine, arch, threads)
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
    return wob, np.array(why, dtype=object), w0, steady, records


def _sliding_start(case: Case, w0_n: float, top_force_n: float) -> Case:
    """`case` starting in steady sliding at WOB `w0_n` with its top force held at `top_force_n`."""
    return dataclasses.replace(case, drilling=dataclasses.replace(
        case.drilling, initial_state="sliding", initial_wob_n=float(w0_n), top_force_n=float(top_force_n)))


def _launch(batches: list[list[Case]], engine: str, arch: str, threads: int | None) -> list:
    from ..simulate import simulate_many

    return simulate_many(batches, engine=engine, arch=arch, threads=threads, baselines=False)


def reserve_engine(n_instances: int, n_nodes: int, n_shakers: int, arch: str, threads: int | None) -> None:
    """Build the Taichi engine for the largest batch up front: the engine runtime reuses an engine whose fields
    fit a batch, so the search's batches (of varying size and node count) compile the kernels once."""
    from ..engine import backend

    backend.init(arch, threads)
    from ..engine.engine import engine_for

    engine_for(n_instances, n_nodes, max(n_shakers, 1))


def _bracket(seen: list[Point]) -> tuple[Point | None, Point | None]:
    """(deepest reached point above the shallowest not reached one, that one); None where there is none."""
    pts = sorted(seen)
    bad = [p for p in pts if not p[1] >= 0]
    hi = bad[0] if bad else None
    good = [p for p in pts if p[1] >= 0 and (hi is None or p[0] < hi[0])]
    return (good[-1] if good else None), hi


def _root(seen: list[Point], lo: Point, hi: Point) -> float | None:
    """Secant root of WOB - target: through lo and hi if both ran, else the two deepest reached depths; None where
    the tools' WOB is still above the target at the ceiling (look just below it)."""
    a, b = lo, hi
    if not np.isfinite(hi[1]):
        good = [p for p in sorted(seen) if p[1] >= 0 and p[0] <= lo[0]]
        if len(good) < 2:
            return 0.5 * (lo[0] + hi[0])
        a, b = good[-2], good[-1]
    if a[1] == b[1]:
        return 0.5 * (lo[0] + hi[0])
    x = a[0] + a[1] / (a[1] - b[1]) * (b[0] - a[0])
    if x >= hi[0] and not np.isfinite(hi[1]):
        return None
    return x if lo[0] < x < hi[0] else 0.5 * (lo[0] + hi[0])


def _step_depths(seen: list[Point], step: int, base: float, ceiling: float, request: ReachRequest,
                 tol: float) -> np.ndarray:
    """One draw's candidate depths of search step `step` (0-based), before clipping to the range: step 0 spread
    over [base, ceiling); later around the secant root of the bracket, or beyond the reached / not reached ones."""
    k = request.candidates
    lo, hi = _bracket(seen)
    if step == 0:
        top = ceiling if ceiling > base else base + (request.span_m or 0.25 * base)
        return base + (top - base) * np.arange(k) / k
    if lo is None:      # nothing reached: go shallower
        low = min(p[0] for p in seen)
        return low - (request.span_m or 0.25 * low) * np.linspace(1.0 / k, 1.0, k) * 2.0 ** (step - 1)
    if hi is None:      # everything reached (no ceiling in the range): go deeper
        return lo[0] + (request.span_m or 0.25 * lo[0]) * np.linspace(1.0 / k, 1.0, k) * 2.0 ** (step - 1)
    est = _root(seen, lo, hi)
    if est is None:
        d = hi[0] - 0.5 * tol * np.arange(1, 3) / 2
    else:
        kr = request.refine_candidates
        delta = max(0.99 * tol, (hi[0] - lo[0]) / (8 * kr))  # a root within +-tol closes the bracket
        d = est + delta * (np.arange(kr) - (kr - 1) / 2)
    return np.clip(d, lo[0] + 0.1 * tol, hi[0] - 0.1 * tol)


def _new_depths(seen: list[Point], d: np.ndarray, start: float, stop: float) -> np.ndarray:
    """`d` clipped to the search range, without repeats and without depths already run."""
    d = np.unique(np.clip(d, start, stop))
    return d[[all(abs(x - p[0]) > 1e-6 for p in seen) for x in d]]


def _after_step(seen: list[Point], start: float, stop: float, tol: float) -> tuple[bool | None, float, str | None]:
    """(done, reach, limit) of one draw after a step: done at the range's ends or once its bracket is within the
    tolerance; None where it stays as it was."""
    lo, hi = _bracket(seen)
    if hi is None and max(p[0] for p in seen) >= stop - 1e-9:
        return True, stop, "search_range"
    if lo is None and min(p[0] for p in seen) <= start + 1e-9:
        return True, math.nan, hi[2]
    if lo is not None and hi is not None:
        return hi[0] - lo[0] <= tol, math.nan, hi[2]
    return None, math.nan, None


def _final(seen: list[Point], ceiling: float) -> tuple[float, str, bool]:
    """(reach, limit, capped) of one draw from its final bracket (one with a reached depth)."""
    lo, hi = _bracket(seen)
    limit = hi[2] if hi is not None else "search_range"
    x = None if hi is None or not np.isfinite(hi[1]) else _root(seen, lo, hi)
    capped = hi is not None and abs(hi[0] - ceiling) < 1e-6 and not np.isfinite(hi[1])
    return (lo[0] if x is None else x), limit, capped


def _ceiling_points(zero: np.ndarray, zero_lim: Sequence[str], base: np.ndarray) -> tuple[np.ndarray, list]:
    """The ceiling D0 of each draw (its reach without tools at a vanishing WOB; the base where none) and the
    points known before any run: the ceiling, not reached."""
    ceiling = np.where(np.isfinite(zero), zero, base)
    seen: list[list[Point]] = [[] for _ in range(len(base))]
    for i in range(len(base)):
        if zero_lim[i] != "search_range" and ceiling[i] > base[i]:
            seen[i].append((float(ceiling[i]), -math.inf, zero_lim[i]))
    return ceiling, seen


def dynamic_reach(cases: Sequence[Case], request: ReachRequest, reach0_m: np.ndarray, engine: str = "taichi",
                  arch: str = "cpu", threads: int | None = None, progress: ProgressFn | None = None,
                  zero: tuple[np.ndarray, tuple[str, ...]] | None = None
                  ) -> tuple[np.ndarray, tuple[str, ...], np.ndarray, list]:
    """The reach with the tools of each case, searched from its reach without tools `reach0_m` (M,).

    The bracket starts at [reach0, D0], D0 the depth where even W0 = 0 needs more push than the minimum hook
    load gives (the reach without tools of a vanishing WOB, `zero` if given: beyond it the string cannot slide to
    bottom without tools, so it counts as not reached). Step 1 runs K candidates spread over the bracket; later
    steps candidates around the secant root of WOB - target (through the bracket's ends, or the two deepest
    reached depths), until the bracket is within the tolerance. The reach is that root in the final bracket.
    -> (reach (M,), limited_by (M,), capped (M,): the reach is D0 with the tools' WOB still above the target
    there (a lower bound), step records)."""
    c0 = cases[0]
    start, stop = search_range_m(c0, request)
    tol = tolerance_m(c0, request)
    m = len(cases)
    zero, zero_lim = zero or quasi_static_reach(cases, request, np.full(m, ZERO_WOB_N))
    base = np.where(np.isfinite(reach0_m), reach0_m, start)
    ceiling, seen = _ceiling_points(zero, zero_lim, base)
    done = np.zeros(m, dtype=bool)
    reach = np.full(m, np.nan)
    limit = ["hook_load"] * m
    steps = []
    if engine == "taichi":  # one engine (compiled once) that every batch of the search fits
        reserve_engine(m * max(request.candidates, request.refine_candidates),
                       nodes_for(stop, c0.numerics.node_spacing_m),
                       max(len(c.tools.shaker_positions_m) for c in cases), arch, threads)
    for step in range(request.max_steps):
        cand: list[np.ndarray | None] = []
        for i in range(m):
            d = None if done[i] else _new_depths(seen[i], _step_depths(seen[i], step, base[i], ceiling[i], request,
                                                                       tol), start, stop)
            cand.append(d if d is not None and d.size else None)
            done[i] = done[i] or not d.size
        idx = [i for i in range(m) if cand[i] is not None]
        if not idx:
            break
        steps.append(_run_step(step, cases, idx, cand, request, engine, arch, threads, seen))
        for i in idx:
            done_i, r, lim = _after_step(seen[i], start, stop, tol)
            if done_i is not None:
                done[i], reach[i], limit[i] = done_i, r, lim
        if progress is not None:
            progress(step + 1, request.max_steps, f"{int(done.sum())}/{m} draws within {tol:g} m")
        if done.all():
            break
    capped = np.zeros(m, dtype=bool)
    for i in range(m):
        if limit[i] != "search_range" and _bracket(seen[i])[0] is not None:
            reach[i], limit[i], capped[i] = _final(seen[i], ceiling[i])
    return reach, tuple(limit), capped, steps


def _run_step(step: int, cases: Sequence[Case], idx: list[int], cand: list, request: ReachRequest, engine: str,
              arch: str, threads: int | None, seen: list[list[Point]]) -> dict:
    """Run the candidates `cand[i]` of the draws `idx` in one launch, add them to `seen` -> the step's record."""
    flat_case = [cases[i] for i in idx for _ in cand[i]]
    flat_depth = np.concatenate([cand[i] for i in idx])
    owner = np.concatenate([[i] * len(cand[i]) for i in idx])
    t0 = time.perf_counter()
    wob, why, w0, steady, records = run_candidates(flat_case, flat_depth, request, engine, arch, threads)
    record = {"step": step + 1, "instances": int(sum(r["instances"] for r in records)), "batches": records,
              "seconds": time.perf_counter() - t0, "draw": owner.tolist(), "depth_m": flat_depth.tolist(),
              "wob_mean_n": wob.tolist(), "tools_off_wob_n": w0.tolist(), "steady": steady.tolist()}
    for i, d, w, y in zip(owner, flat_depth, wob, why):
        g = (w - request.wob_target_n) if not y else -math.inf
        seen[i].append((float(d), float(g), y or "hook_load"))
    return record
