"""Lockup and reach of a sliding string (engineering.md §14), without and with the tools: the search over the
friction draws (`reach`, for a `search.ReachRequest`) and its result, which states its own summary.

Reach = the largest bit depth at which sliding with the target WOB still needs a hook load >= a minimum
(default 0 N: no push from surface), with no helical lockup and no pipe-body yield.

- Without tools (quasi-static): the sliding march (engineering.md §11: mu_d N and the drag C_p ROP uphole,
  the target WOB at the bit) gives the hook load H(D) at bit depth D; a scan of common depths (all friction
  draws in one march per depth) brackets each draw's reach, which is then refined by linear interpolation and a
  check at +-tol/2 to `tolerance_m` (default: the case's node spacing). `search.quasi_static_reach`.
- With the tools (dynamic): at each candidate depth the top force is held at H_min - block weight and the run
  starts in steady sliding at the WOB W0(D) that the sliding march gives at that top force (so with the tools
  off the WOB stays W0: only the tools change it). The reach is the largest depth whose window-mean WOB
  reaches the target, searched between the reach without tools and the depth D0 where the string cannot
  slide to bottom without tools. Each search step runs the candidates of every draw together in one engine
  launch (`simulate.simulate_many`), each candidate on its own grid (the case's node spacing, N = ceil(D / h) + 1,
  the grid of `wormti td`): the engine takes batches of different node counts in one launch. Their W0 come
  from one sliding march of all candidates (`march.Stacked.mixed`, each bit for bit its own grid's march).
  `search.dynamic_reach`.

The case at depth D is the well extended or tripped (`numerics.loadcases.trip`) to D, the tools kept at their
distances above the bit (`depth.case_at_depth`), its `[rotation]` kept (engineering.md §18).

With rotation in the dynamics (a turning case: `Rotation.active`, e.g. top-drive rocking) the dynamic runs turn:
the reach with tools is then that with tools and rotation, and a turning case without tools has a dynamic reach
too (with the rotation alone, labelled so). The march without tools (and the ceiling D0, and each candidate's W0)
does not turn: it is the sliding load case.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.case import Case
from ..model.rotation import Rotation
from ..units import display_unit
from .draws import Draws
from .rotating import check_rotating, rotating_reach
from .search import (
    ZERO_WOB_N,
    ProgressFn,
    ReachRequest,
    dynamic_reach,
    quasi_static_reach,
    scan_depths,
    scan_rows,
    search_range_m,
    tolerance_m,
)
from .turning import rotation_json, rotation_text

LIMITED_BY = ("hook_load", "helical_lockup", "yield", "search_range")
"""Why the reach ends there: the hook load reached the minimum (the WOB fell below the target, with tools), the
required push diverged (helical lockup), the pipe body yielded, or the search range ended (a lower bound)."""


@dataclass(frozen=True)
class ReachResult:
    """The reach of M friction draws (M = 1 without a Monte-Carlo); arrays (M,), depths in m. `summary`, `lines`
    and `to_json` state it (the JSON object, the text, the full record)."""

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
    request: ReachRequest | None = None     # what was searched for (None: not known, no summary)
    case_name: str = ""
    draws: str = "one"                      # how the draws were made (`draws.DRAW_KINDS`)
    tools_asked: bool = True                # False: the reach with tools was not asked for
    case_has_tools: bool = False
    rotating_reach_m: np.ndarray | None = None  # the rotating reach (engineering.md §14.6; None: not asked for)
    limited_by_rotating: tuple[str, ...] = ()   # `rotating.ROTATING_LIMITED_BY`
    rotating_surface_torque_n_m: np.ndarray | None = None  # the drilling march's surface torque at that reach
    rotation: Rotation = Rotation()             # the case's rotation in the dynamics (engineering.md §18)

    @property
    def gain_m(self) -> np.ndarray:
        return self.reach_with_tools_m - self.reach_without_tools_m

    @property
    def tools_searched(self) -> bool:
        """Whether the dynamic reach was searched: asked for, and the case has tools or turns (rotation.active)."""
        return self.tools_asked and (self.case_has_tools or self.rotation.active)

    @property
    def dynamic_label(self) -> str:
        """What the dynamic runs add to the sliding string: "with tools", or "with rocking" / "with rotation" for a
        turning case without tools."""
        if self.case_has_tools or not self.rotation.active:
            return "with tools"
        return "with rocking" if self.rotation.top == "rocking" else "with rotation"

    @property
    def rotating_asked(self) -> bool:
        return self.rotating_reach_m is not None

    def _pick(self, x: np.ndarray) -> float:
        """One number of per-draw values: the P50 of Monte-Carlo draws, else the first draw's."""
        return float(np.median(x)) if self.draws == "monte_carlo" else float(x[0])

    def percentiles(self, planned_td_m: float | None = None) -> dict:
        """P10 / P50 / P90 of both reaches, of the gain and (asked for) of the rotating reach (m); with
        `planned_td_m`, P(reach >= it)."""
        out: dict = {}
        series = [("without_tools", self.reach_without_tools_m), ("with_tools", self.reach_with_tools_m),
                  ("gain", self.gain_m)]
        if self.rotating_asked:
            series.append(("rotating", self.rotating_reach_m))
        for name, x in series:
            p10, p50, p90 = np.percentile(x, [10, 50, 90])
            out[name] = {"p10_m": float(p10), "p50_m": float(p50), "p90_m": float(p90)}
        if planned_td_m is not None:
            out["planned_td_m"] = float(planned_td_m)
            out["p_reach_planned_td_without_tools"] = float(np.mean(self.reach_without_tools_m >= planned_td_m))
            out["p_reach_planned_td_with_tools"] = float(np.mean(self.reach_with_tools_m >= planned_td_m))
            if self.rotating_asked:
                out["p_reach_planned_td_rotating"] = float(np.mean(self.rotating_reach_m >= planned_td_m))
        return out

    def limited_by(self) -> tuple[str, ...]:
        """Each draw's limit: with the tools where they were searched, else without."""
        return self.limited_by_with if self.tools_searched else self.limited_by_without

    def headline_m(self) -> tuple[float, float]:
        """(reach without, with tools) in m of one number each: the P50 of Monte-Carlo draws, else the first
        draw's; NaN with tools where they were not searched."""
        return (self._pick(self.reach_without_tools_m),
                self._pick(self.reach_with_tools_m) if self.tools_searched else math.nan)

    def summary(self) -> dict:
        """The result as one JSON-ready object (SI, the unit in each key; arrays for a list of frictions)."""
        if self.request is None:
            raise ValueError("a ReachResult without its request has no summary")
        req, tools = self.request, self.tools_searched
        r0, r1 = self.headline_m()
        out = {
            "case": self.case_name, "wob_target_n": req.wob_target_n, "min_hook_load_n": req.min_hook_load_n,
            "reach_without_tools_m": r0, "reach_with_tools_m": r1, "gain_m": r1 - r0 if tools else None,
            "limited_by": _most_common(self.limited_by()),
            "limited_by_without_tools": _most_common(self.limited_by_without), "capped": bool(self.capped.any()),
            "search_range_m": list(self.search_range_m), "tolerance_m": self.tolerance_m,
            "draws": len(self.reach_without_tools_m), "batches": self.batches, "instances": self.instances,
            "elapsed_s": self.elapsed_s,
        }
        if self.rotation.active:
            out["rotation"] = rotation_json(self.rotation)
            out["dynamic_runs"] = "tools and rotation" if self.case_has_tools else "rotation"
        if self.rotating_asked:
            out.update(rotating_reach_m=self._pick(self.rotating_reach_m),
                       rotating_limited_by=_most_common(self.limited_by_rotating),
                       rotating_surface_torque_n_m=self._pick(self.rotating_surface_torque_n_m))
        if self.draws != "one":
            out["draw"] = self.rows()
        if self.draws == "list":
            out.update({k: out["draw"][k] for k in ("reach_without_tools_m", "reach_with_tools_m", "gain_m")},
                       friction_dynamic=[float(mu) for mu in self.friction_dynamic], limited_by=list(self.limited_by()),
                       limited_by_without_tools=list(self.limited_by_without), capped=self.capped)
            if self.rotating_asked:
                out.update(rotating_reach_m=self.rotating_reach_m, rotating_limited_by=list(self.limited_by_rotating))
        elif self.draws == "monte_carlo":
            out["statistic"] = "P50 over the friction draws"
            out["percentiles"] = self._percentiles_searched()
        elif req.planned_td_m is not None:
            out["planned_td_m"] = req.planned_td_m
            out["reaches_planned_td_without_tools"] = bool(r0 >= req.planned_td_m)
            out["reaches_planned_td_with_tools"] = bool(r1 >= req.planned_td_m) if tools else None
            if self.rotating_asked:
                out["reaches_planned_td_rotating"] = bool(out["rotating_reach_m"] >= req.planned_td_m)
        return out

    def rows(self) -> dict:
        """Every draw (M,): frictions, both reaches, limits, capped, gain; the rotating reach where asked for."""
        out = {"friction_dynamic": self.friction_dynamic, "friction_static": self.friction_static,
               "reach_without_tools_m": self.reach_without_tools_m, "reach_with_tools_m": self.reach_with_tools_m,
               "limited_by_without_tools": list(self.limited_by_without),
               "limited_by_with_tools": list(self.limited_by_with), "capped": self.capped, "gain_m": self.gain_m}
        if self.rotating_asked:
            out.update(rotating_reach_m=self.rotating_reach_m, rotating_limited_by=list(self.limited_by_rotating),
                       rotating_surface_torque_n_m=self.rotating_surface_torque_n_m)
        return out

    def _percentiles_searched(self) -> dict:
        """`percentiles` at the planned TD, without the tools' entries where they were not searched."""
        p = self.percentiles(self.request.planned_td_m)
        if self.tools_searched:
            return p
        return {k: v for k, v in p.items() if k not in ("with_tools", "gain", "p_reach_planned_td_with_tools")}

    def to_json(self, **extra) -> str:
        """The full record as JSON text: `summary`, `extra` (e.g. figure=path) and every search step; NaN as
        null."""
        return json.dumps(_plain(dict(self.summary(), **extra, steps=list(self.steps))), allow_nan=False, indent=1)

    def lines(self, units: str = "si") -> list[str]:
        """The result as text, one line each, lengths and forces in `units` (`units.SYSTEMS`)."""
        fu, ff = display_unit("N", units)
        req = self.request
        mc = f", {len(self.reach_without_tools_m)} friction draws" if self.draws == "monte_carlo" else ""
        head = (f"case          {self.case_name}: sliding with WOB {req.wob_target_n * ff:.4g} {fu}, hook load >= "
                f"{req.min_hook_load_n * ff:.4g} {fu}{mc}")
        return [head, *self._rotation_lines(),
                *(self._table_lines(units) if self.draws == "list" else self._reach_lines(units))]

    def _rotation_lines(self) -> list[str]:
        """The rotation of the dynamic runs in one line (none where the case does not turn)."""
        if not self.rotation.active:
            return []
        where = ("in the dynamic runs (" + self.dynamic_label + ")" if self.tools_searched
                 else "not used (the dynamic reach was not searched: --no-tools)")
        return [f"rotation      {rotation_text(self.rotation)}: {where}; the march without tools does not turn"]

    def _table_lines(self, units: str) -> list[str]:
        """One row per friction of a list."""
        lu, lf = display_unit("m", units)
        rot = self.rotating_asked
        out = [f"   mu_d   {'without tools (' + lu + ')':>20}   {'with tools (' + lu + ')':>18}   "
               f"{'gain (' + lu + ')':>10}   limited by"
               + (f"   {'rotating (' + lu + ')':>16}   rotating limited by" if rot else "")]
        m = len(self.friction_dynamic)
        rr = self.rotating_reach_m if rot else np.full(m, np.nan)
        rl = self.limited_by_rotating if rot else ("",) * m
        for mu, a, b, lim, cap, c, clim in zip(self.friction_dynamic, self.reach_without_tools_m,
                                               self.reach_with_tools_m, self.limited_by(), self.capped, rr, rl):
            out.append(f"   {float(mu):<6g} {_depth(a, lf, 20)}   {_depth(b, lf, 18)}   {_depth(b - a, lf, 10)}   "
                       f"{lim}{' (capped)' if cap else ''}" + (f"   {_depth(c, lf, 16)}   {clim}" if rot else ""))
        out.append(f"search        {self.batches} batches, {self.instances} instances, {self.elapsed_s:.0f} s")
        return out

    def _reach_lines(self, units: str) -> list[str]:
        """The reach without and with tools and the gain (P50 of Monte-Carlo draws), the planned TD's odds."""
        lu, lf = display_unit("m", units)
        s, mc, tools, td = self.summary(), self.draws == "monte_carlo", self.tools_searched, self.request.planned_td_m
        r0, r1 = s["reach_without_tools_m"], s["reach_with_tools_m"]
        what = "P50 " if mc else ""
        out = [f"without tools {what}{_depth(r0, lf)} {lu}  (limited by {s['limited_by_without_tools']})"]
        if tools:
            cap = "; at the depth where the string cannot slide without tools: a lower bound" if s["capped"] else ""
            out += [f"{self.dynamic_label:<14}{what}{_depth(r1, lf)} {lu}  (limited by {s['limited_by']}{cap})",
                    f"gain          {what}{_depth(r1 - r0, lf)} {lu}  ({self.batches} batches, {self.instances} "
                    f"instances, {self.elapsed_s:.0f} s)"]
        else:
            out.append(f"with tools    not searched ({'the case has no tools' if self.tools_asked else '--no-tools'})")
        if not (math.isfinite(r0) and (math.isfinite(r1) or not tools)):
            out.append(f"note          'none': not even the search's first depth ({self.search_range_m[0] * lf:.0f} "
                       f"{lu}) is reached ({s['limited_by_without_tools']}); give a shallower --depths START, a lower "
                       "--wob-target or a negative --min-hook-load (push from surface)")
        if self.rotating_asked:
            tu, tf = display_unit("N m", units)
            q = s["rotating_surface_torque_n_m"]
            at = f"; surface torque {q * tf:.1f} {tu} there" if math.isfinite(q) else ""
            out.append(f"rotating      {what}{_depth(s['rotating_reach_m'], lf)} {lu}  (on bottom, limited by "
                       f"{s['rotating_limited_by']}{at})")
        if not mc and td is not None:
            yes = {True: "reached", False: "not reached", None: "not searched"}
            rot = f", {yes[s['reaches_planned_td_rotating']]} rotating" if self.rotating_asked else ""
            out.append(f"planned TD    {td * lf:.0f} {lu}: {yes[s['reaches_planned_td_without_tools']]} without "
                       f"tools, {yes[s['reaches_planned_td_with_tools']]} with{rot}")
        if mc:
            out += self._percentile_lines(s["percentiles"], lu, lf)
        return out

    def _percentile_lines(self, p: dict, lu: str, lf: float) -> list[str]:
        names = [("without_tools", "without tools"), ("with_tools", "with tools"), ("gain", "gain")]
        names = names[:3 if self.tools_searched else 1] + ([("rotating", "rotating")] if self.rotating_asked else [])
        out = [f"{label:<13} P10 / P50 / P90 {p[key]['p10_m'] * lf:.0f} / {p[key]['p50_m'] * lf:.0f} / "
               f"{p[key]['p90_m'] * lf:.0f} {lu}" for key, label in names]
        if self.request.planned_td_m is not None:
            with_ = f", {p['p_reach_planned_td_with_tools']:.2f} with" if self.tools_searched else ""
            rot = f", {p['p_reach_planned_td_rotating']:.2f} rotating" if self.rotating_asked else ""
            out.append(f"planned TD    {self.request.planned_td_m * lf:.0f} {lu}: P(reach) "
                       f"{p['p_reach_planned_td_without_tools']:.2f} without tools{with_}{rot}")
        return out


def _most_common(labels: Sequence[str]) -> str:
    """The most common label, the first in draw order among equals."""
    return max(labels, key=list(labels).count)


def _depth(x_m: float, factor: float, width: int = 0) -> str:
    """A depth as shown: whole display units; NaN (not even the search's first depth reached) as 'none'."""
    return f"{x_m * factor:{width}.0f}" if math.isfinite(x_m) else f"{'none':>{width}}"


def _plain(x):
    """`x` as plain JSON values: arrays as lists, NumPy scalars as numbers, NaN and inf as None."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _cases_of(cases: Case | Sequence[Case] | Draws) -> Draws:
    if isinstance(cases, Draws):
        return cases
    cases = (cases,) if isinstance(cases, Case) else tuple(cases)
    return Draws(cases, "monte_carlo" if len(cases) > 1 else "one")


def reach(cases: Case | Sequence[Case] | Draws, request: ReachRequest, tools: bool = True, engine: str = "taichi",
          arch: str = "cpu", threads: int | None = None, progress: ProgressFn | None = None,
          rotating: bool = False) -> ReachResult:
    """The reach of `cases` (one, one per friction draw, or `draws.Draws`) without the tools and, with `tools` and
    a case that has them, with them; with `rotating`, also the rotating reach (engineering.md §14.6)."""
    draws = _cases_of(cases)
    cases = list(draws.cases)
    if not cases:
        raise InputError("no case to search")
    t0 = time.perf_counter()
    rot = rotating_reach(cases, request) if rotating else (None, (), None)  # cheap, and refuses rpm 0 first
    c0 = cases[0]
    searched = tools and dynamic_asked(c0)
    rng = search_range_m(c0, request, searched)
    m = len(cases)
    if searched:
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
        capped=capped, search_range_m=rng, tolerance_m=tolerance_m(c0, request),
        batches=sum(len(s["batches"]) for s in steps), instances=sum(s["instances"] for s in steps),
        elapsed_s=time.perf_counter() - t0, steps=tuple(steps), request=request, case_name=c0.name,
        draws=draws.kind, tools_asked=tools, case_has_tools=c0.tools.active, rotating_reach_m=rot[0],
        limited_by_rotating=rot[1], rotating_surface_torque_n_m=rot[2], rotation=c0.rotation)


def dynamic_asked(case: Case) -> bool:
    """Whether `case` has a dynamic reach to search: it has tools, or it turns (engineering.md §18: rocking, a
    turning top, a motor), so that dynamic runs differ from the sliding march."""
    return case.tools.active or case.rotation.active


def plan_text(cases: Sequence[Case] | Draws, request: ReachRequest,
              length: Callable[[float], str] = lambda m: f"{m:g} m", tools: bool = True,
              rotating: bool = False) -> list[str]:
    """The planned search, one line each (for --dry-run): range, tolerance, steps and instances per step.
    `length(m)`: a length as shown (the CLI's display units); `tools` False: the reach with tools not asked for;
    `rotating`: the rotating reach's search too."""
    cases = list(_cases_of(cases).cases)
    c0 = cases[0]
    if rotating:
        check_rotating(c0)
    searched = tools and dynamic_asked(c0)
    start, stop = search_range_m(c0, request, searched)
    tol = tolerance_m(c0, request)
    n = c0.numerics
    lines = [f"search     {length(start)} .. {length(stop)}, tolerance {length(tol)}, {len(cases)} friction draw(s)",
             f"no tools   a scan of {scan_depths(scan_rows(len(cases), searched))} depths (one march of all draws "
             "each), then per draw the interpolated root checked at +-tol/2 (marches of one node count)"]
    if searched:
        lines.append(f"tools      up to {request.max_steps} search steps: the first one batch of {request.candidates} "
                     f"candidates x {len(cases)} draws = {request.candidates * len(cases)} instances, the later "
                     f"ones {request.refine_candidates} x the draws not yet within the tolerance (each candidate on "
                     f"its own grid, one engine launch per step), {n.n_steps} time steps of {n.time_step_s:g} s")
    elif c0.tools.active or c0.rotation.active:
        lines.append(f"tools      --no-tools: the reach {'with tools' if c0.tools.active else 'with rotation'} is not "
                     "searched")
    else:
        lines.append("tools      none in the case: the reach with tools is not searched")
    if c0.rotation.active:
        lines.append(_rotation_plan(c0, searched))
    if rotating:
        lines.append(_rotating_plan(c0, len(cases)))
    return lines


def _rotation_plan(case: Case, searched: bool) -> str:
    """The rotation in the dynamics (engineering.md §18) in one line: what turns, and where it applies."""
    what = (f"in every dynamic run ({'with the tools' if case.tools.active else 'no tools: the rotation alone'})"
            if searched else "unused (--no-tools)")
    return (f"rotation   {rotation_text(case.rotation)}: {what}; the marches without tools (the reach without tools, "
            "the ceiling D0, each candidate's W0) do not turn")


def _rotating_plan(case: Case, draws: int) -> str:
    """The rotating reach's plan in one line: the march, the scan and the limits that apply."""
    dr = case.drilling
    limits = [f"top drive {dr.top_drive_torque_limit_n_m:g} N m"] if dr.top_drive_torque_limit_n_m else []
    if any(s.make_up_torque_n_m is not None for s in case.string.sections):
        limits.append("make-up torque")
    limits += ["combined yield", "helical lockup", "hook load"]
    return (f"rotating   the drilling march (the WOB target on bottom, {dr.torque_on_bit_n_m:g} N m on the bit, "
            f"{dr.rpm:g} rpm): a scan of {scan_depths(draws)} depths (one march of all draws each), then per draw "
            f"the interpolated root of the binding limit checked at +-tol/2 (no engine); limits: {', '.join(limits)}")
