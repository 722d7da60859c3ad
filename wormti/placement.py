"""Shaker placement as an optimisation problem over a Case (spec §9): maximise delta_wob subject to the
string's limits, solved by `wormti.optimize.solve` with every batch of points run as one engine batch.

Variables: the shaker centres x (m, ascending). Constraints (all as `>= 0`):
  linear      x_1 - d/2 - lo_1 >= 0, hi_n - d/2 - x_n >= 0 (inside the string / user bounds), user bounds
              per shaker, x_{i+1} - x_i - D_min >= 0 (spacing);
  nonlinear   T_max - max T(x) >= 0, T_fat_max - max fluctuation(x) >= 0 (linearised by finite differences).
"""

from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import units
from .batch import tools_off
from .case import Case
from .casefile import (
    CaseError,
    absolute_paths,
    build_case,
    default_raw,
    read_case_file,
    read_toml_text,
    resolve,
    set_path,
)
from .optimize import InfeasibleStart, Result, solve

GRADE_YIELD_PSI = {"E-75": 75_000.0, "X-95": 95_000.0, "G-105": 105_000.0, "S-135": 135_000.0}


class PlacementError(ValueError):
    """An optimisation file or starting point that cannot be used."""


@dataclass(frozen=True)
class Limits:
    max_tension_n: float
    max_fluctuation_n: float
    min_spacing_m: float
    bounds_m: tuple[tuple[float, float], ...]   # per shaker (centre bounds)


@dataclass(frozen=True)
class Options:
    fd_step_m: float = 5.0
    max_step_m: float = 400.0
    max_iter: int = 30
    tol_grad_n_per_m: float = 1.0
    tol_step_m: float = 1.0
    global_n: int = 0
    global_best: int = 2
    global_seed: int = 1


@dataclass
class Problem:
    """A placement problem: the base case, its limits and the start layout."""

    name: str
    case: Case
    start_m: np.ndarray
    limits: Limits
    options: Options
    text: str = ""
    resolved: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.start_m.size

    def linear(self) -> tuple[np.ndarray, np.ndarray]:
        """A, b of the linear constraints A x + b >= 0 (rows: bounds low, bounds high, spacing)."""
        n = self.n
        rows, rhs = [], []
        for i, (lo, hi) in enumerate(self.limits.bounds_m):
            e = np.zeros(n)
            e[i] = 1.0
            rows.append(e)
            rhs.append(-lo)
            rows.append(-e)
            rhs.append(hi)
        for i in range(n - 1):
            e = np.zeros(n)
            e[i], e[i + 1] = -1.0, 1.0
            rows.append(e)
            rhs.append(-self.limits.min_spacing_m)
        return np.array(rows), np.array(rhs)

    def with_positions(self, x) -> Case:
        return replace(self.case, tools=replace(self.case.tools, shaker_positions_m=tuple(float(v) for v in x)))

    def lower_upper_m(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-shaker centre bounds (n,), (n,) in metres."""
        b = np.array(self.limits.bounds_m, dtype=float).reshape(self.n, 2)
        return b[:, 0], b[:, 1]

    def nearest_feasible(self, x) -> np.ndarray:
        """A feasible layout near x (when one exists): sorted, pushed apart to D_min from the bit up below the
        high bounds, then from the top down above the low bounds; each pass keeps to its bound, and the second
        never breaks the first (it only moves a shaker deeper, never past the largest feasible depth)."""
        x = np.sort(np.asarray(x, dtype=float))
        lo, hi = self.lower_upper_m()
        d = self.limits.min_spacing_m
        for i in range(self.n - 1, -1, -1):
            x[i] = min(x[i], hi[i], x[i + 1] - d if i < self.n - 1 else np.inf)
        for i in range(self.n):
            x[i] = max(x[i], lo[i], x[i - 1] + d if i else -np.inf)
        return x


def pipe_yield_n(case: Case, grade: str) -> float:
    """Pipe-body tensile yield (N) of the weakest section for an API grade."""
    try:
        y = GRADE_YIELD_PSI[grade] * units.PSI_TO_PA
    except KeyError:
        raise PlacementError(f"optimize.grade {grade!r}: choose one of {', '.join(GRADE_YIELD_PSI)} "
                             "or give optimize.max_tension_n") from None
    return min(s.area_m2 for s in case.string.sections) * y


OPT_KEYS = {"start_m", "grade", "max_tension_n", "fatigue_fraction", "max_fluctuation_n", "min_spacing_m",
            "bounds_m", "fd_step_m", "max_step_m", "max_iter", "tol_grad_n_per_m", "tol_step_m", "global_start"}
TOP_KEYS = ("name", "description", "base", "overrides", "optimize")
_NUMBER_KEYS = {"max_tension_n", "fatigue_fraction", "max_fluctuation_n", "min_spacing_m", "fd_step_m",
                "max_step_m", "tol_grad_n_per_m", "tol_step_m"}
GLOBAL_KEYS = ("n", "best", "seed")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_optimize_types(opt: dict[str, Any]) -> None:
    """PlacementError naming the [optimize] key whose value has the wrong type."""
    quote = " (write numbers without quotes)"
    for k in _NUMBER_KEYS & set(opt):
        if not _is_number(opt[k]):
            raise PlacementError(f"optimize.{k}: expected a number, got {opt[k]!r}"
                                 f"{quote if isinstance(opt[k], str) else ''}")
    if "max_iter" in opt and (not isinstance(opt["max_iter"], int) or isinstance(opt["max_iter"], bool)):
        raise PlacementError(f"optimize.max_iter: expected an integer, got {opt['max_iter']!r}")
    if "grade" in opt and not isinstance(opt["grade"], str):
        raise PlacementError(f"optimize.grade: expected a grade name such as \"G-105\", got {opt['grade']!r}")
    if "start_m" in opt and not (isinstance(opt["start_m"], list) and opt["start_m"]
                                 and all(_is_number(v) for v in opt["start_m"])):
        raise PlacementError(f"optimize.start_m: expected a list of positions in m such as [1740.0, 2945.0], "
                             f"got {opt['start_m']!r}")
    if "bounds_m" in opt and not (isinstance(opt["bounds_m"], list) and all(
            isinstance(b, list) and len(b) == 2 and all(_is_number(v) for v in b) for b in opt["bounds_m"])):
        raise PlacementError("optimize.bounds_m: expected one pair [low, high] (m) per shaker, from the top")
    gs = opt.get("global_start", {})
    if not isinstance(gs, dict):
        raise PlacementError("optimize.global_start must be a table: [optimize.global_start] with n, best, seed")
    for k in gs:
        if k not in GLOBAL_KEYS:
            raise PlacementError(f"unknown key optimize.global_start.{k}; allowed: {', '.join(GLOBAL_KEYS)}")
        if not isinstance(gs[k], int) or isinstance(gs[k], bool) or gs[k] < 0:
            raise PlacementError(f"optimize.global_start.{k}: expected an integer >= 0, got {gs[k]!r}")


def load_problem(path: str | Path | None, sets=(), max_iter: int | None = None) -> Problem:
    """Read an optimisation file (TOML: base, [overrides], [optimize]); `sets` override the base case."""
    from .casefile import apply_overrides

    if path is None:
        raise PlacementError("give an optimisation file (e.g. sweeps/paper/optimize_well_4200.toml)")
    path = Path(path)
    try:
        text, raw = read_toml_text(path, "optimisation file")
    except CaseError as exc:
        raise PlacementError(str(exc)) from None
    for k in raw:
        if k not in TOP_KEYS:
            raise PlacementError(f"unknown key {k!r}; allowed: {', '.join(TOP_KEYS)}")
    base = raw.get("base", "default")
    base_dir = path.resolve().parent
    if base == "default":
        case_raw = default_raw()
    else:
        p = Path(base) if Path(base).is_absolute() else base_dir / base
        try:
            case_raw = read_case_file(p)
        except CaseError as exc:
            raise PlacementError(f"base: {exc}") from None
    for k, v in raw.get("overrides", {}).items():
        set_path(case_raw, k.split("."), v)
    absolute_paths(case_raw, base_dir)  # a file path set in [overrides] is relative to this file
    try:
        case_raw = absolute_paths(apply_overrides(case_raw, list(sets)), Path.cwd())
        res = resolve(copy.deepcopy(case_raw))
        case = build_case(res)
    except CaseError as exc:
        raise PlacementError(str(exc)) from None
    opt = raw.get("optimize", {})
    for k in opt:
        if k not in OPT_KEYS:
            raise PlacementError(f"unknown key optimize.{k}; allowed: {', '.join(sorted(OPT_KEYS))}")
    _check_optimize_types(opt)
    if not case.tools.active:
        raise PlacementError("the base case has no tools: set tools.arrangement and tools.shaker_positions_m")
    start = np.sort(np.asarray(opt.get("start_m", case.tools.shaker_positions_m), dtype=float))
    if start.size != len(case.tools.shaker_positions_m):
        case = replace(case, tools=replace(case.tools, shaker_positions_m=tuple(start)))
    d = case.tools.shaker_length_m
    length = case.length_m
    d_min = float(opt.get("min_spacing_m", 9.0))
    if d_min < d:
        raise PlacementError(f"optimize.min_spacing_m ({d_min:g} m) is below the shaker length ({d:g} m); "
                             "shakers would overlap: raise it")
    n = start.size
    span = length - d
    if (n - 1) * d_min > span:
        raise PlacementError(f"{n} shakers {d_min:g} m apart need {(n - 1) * d_min + d:g} m but the string is "
                             f"{length:g} m long; use fewer shakers or a smaller min_spacing_m")
    bounds = opt.get("bounds_m", [[d / 2, length - d / 2]] * n)
    if len(bounds) != n or not all(isinstance(b, list) and len(b) == 2 for b in bounds):
        raise PlacementError(f"optimize.bounds_m must hold {n} pairs [low, high] (m), one per shaker from the top")
    bounds = tuple((max(float(lo), d / 2), min(float(hi), length - d / 2)) for lo, hi in bounds)
    if any(lo > hi for lo, hi in bounds):
        raise PlacementError("optimize.bounds_m: a low bound exceeds its high bound (or lies outside the string)")
    if "max_tension_n" in opt:
        t_max = float(opt["max_tension_n"])
    else:
        t_max = pipe_yield_n(case, str(opt.get("grade", "G-105")))
    t_fat = float(opt.get("max_fluctuation_n", float(opt.get("fatigue_fraction", 0.3)) * t_max))
    if not (t_max > 0 and t_fat > 0):
        raise PlacementError("optimize.max_tension_n and the fatigue limit must be > 0 N")
    gs = opt.get("global_start", {})
    h = case.length_m / math.ceil(case.length_m / case.numerics.node_spacing_m - 1e-9)
    fd = float(opt.get("fd_step_m", h))
    if not fd > 0:
        raise PlacementError("optimize.fd_step_m must be > 0 m")
    if fd < h - 1e-9:
        raise PlacementError(f"optimize.fd_step_m ({fd:g} m) is below the node spacing ({h:g} m); "
                             "finite differences finer than the grid only see interpolation: use >= h")
    options = Options(
        fd_step_m=fd, max_step_m=float(opt.get("max_step_m", 400.0)),
        max_iter=int(max_iter if max_iter is not None else opt.get("max_iter", 30)),
        tol_grad_n_per_m=float(opt.get("tol_grad_n_per_m", 1.0)), tol_step_m=float(opt.get("tol_step_m", 1.0)),
        global_n=int(gs.get("n", 0)), global_best=int(gs.get("best", 2)), global_seed=int(gs.get("seed", 1)),
    )
    if options.max_step_m <= 0 or options.tol_step_m <= 0 or options.max_iter < 0:
        raise PlacementError("optimize.max_step_m and tol_step_m must be > 0, max_iter >= 0")
    prob = Problem(name=str(raw.get("name", path.stem)), case=case, start_m=start,
                   limits=Limits(t_max, t_fat, d_min, bounds), options=options, text=text, resolved=res)
    check_start(prob, prob.start_m)
    return prob


def check_start(prob: Problem, x: np.ndarray) -> None:
    """Raise PlacementError naming the violated linear constraint, by how much, and the nearest feasible point."""
    A, b = prob.linear()
    slack = A @ x + b
    if np.all(slack >= -1e-9):
        return
    i = int(np.argmin(slack))
    n = prob.n
    if i < 2 * n:
        what = f"shaker {i // 2 + 1} {'below its lower' if i % 2 == 0 else 'above its upper'} bound"
    else:
        j = i - 2 * n
        what = f"shakers {j + 1} and {j + 2} closer than min_spacing_m = {prob.limits.min_spacing_m:g} m"
    near = prob.nearest_feasible(x)
    raise PlacementError(f"infeasible start: {what} by {-slack[i]:.3g} m; nearest feasible start_m = "
                         f"[{', '.join(f'{v:.1f}' for v in near)}]")


def journal_path(record_path: str | Path) -> Path:
    """Where `optimise_and_record` journals the engine calls of the record at `record_path`."""
    p = Path(record_path)
    return p.with_name(p.name + ".journal")


class Journal:
    """The engine calls of an optimisation, one JSON line each (points and their outputs), appended as
    they finish, so an interrupted run replays them instead of simulating them again.

    The engine is deterministic and batch-invariant, so the same points of the same case on the same
    arch give the same outputs: a call is replayed when its points equal the journal's, bit for bit
    (JSON floats round-trip exactly). From the first call that differs, the journal is cut and the run
    goes on live. `key` names what the outputs depend on (resolved case, arch, engine, version); a
    journal with another key, or a torn last line, is not replayed.
    """

    def __init__(self, path: str | Path, key: str):
        self.path, self.key = Path(path), key
        self.calls: list[dict[str, Any]] = []
        if self.path.exists():
            try:
                lines = self.path.read_text().splitlines()
                head = json.loads(lines[0]) if lines else {}
            except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                head = {}
            if isinstance(head, dict) and head.get("key") == key:
                for line in lines[1:]:
                    try:
                        self.calls.append(json.loads(line))
                    except json.JSONDecodeError:  # a line torn by the interruption: stop there
                        break
        self._rewrite()

    def _rewrite(self) -> None:
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        tmp.write_text("".join(json.dumps(r) + "\n" for r in [{"key": self.key}, *self.calls]))
        os.replace(tmp, self.path)

    def replay(self, call: int, X: np.ndarray) -> dict[str, Any] | None:
        """The journalled outputs of call number `call` if it evaluated exactly `X`, else None (and the
        journal is cut there)."""
        if call >= len(self.calls):
            return None
        rec = self.calls[call]
        if np.array_equal(np.asarray(rec["x"], dtype=float).reshape(X.shape), X):
            return rec
        self.calls = self.calls[:call]
        self._rewrite()
        return None

    def append(self, rec: dict[str, Any]) -> None:
        self.calls.append(rec)
        with open(self.path, "a") as fh:
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


ROUND_OFF_M = 1e-6
"""Positions this close outside their bounds are simulated on the bound (optimiser round-off)."""


class Evaluator:
    """Batched objective: points (m, n) -> (-delta_wob (m,), constraint slacks (m, 2)), one engine batch per call.

    With a `journal`, calls it holds are replayed (no engine run) and new ones are appended to it.
    """

    def __init__(self, prob: Problem, engine: str = "taichi", arch: str = "cpu", threads: int | None = None,
                 on_call=None, journal: Journal | None = None):
        self.prob, self.engine, self.arch, self.threads = prob, engine, arch, threads
        self.on_call = on_call  # on_call(calls, points_evaluated, best delta_wob so far (N)) after each batch
        self.journal = journal
        self.records: list[dict[str, Any]] = []   # every evaluated point
        self.calls = 0
        self.replayed = 0                          # calls answered from the journal
        self.seconds = 0.0
        self._baseline_mean: float | None = None

    def _simulate(self, X: np.ndarray) -> dict[str, Any]:
        """One engine batch: the points' wob_mean_n, max_tension_n, max_fluctuation_n (lists, N), with the
        tools-off baseline's mean WOB on the first call."""
        import time

        from .batch import build_batch
        from .outputs import reduce_outputs
        from .simulate import run_raw

        # a step to a bound may overshoot it by round-off (1e-13 m), enough for the case to refuse the layout
        lo, hi = self.prob.lower_upper_m()
        near = (X > lo - ROUND_OFF_M) & (X < hi + ROUND_OFF_M)
        cases = [self.prob.with_positions(x) for x in np.where(near, np.clip(X, lo, hi), X)]
        need_base = self._baseline_mean is None
        if need_base:
            cases.append(tools_off(self.prob.case))
        t0 = time.perf_counter()
        batch = build_batch(cases, [False] * len(X) + [True] * need_base)
        raw = run_raw(batch, self.engine, self.arch, self.threads)
        self.seconds += time.perf_counter() - t0
        red = reduce_outputs(raw, np.arange(len(cases)))
        m = len(X)
        return {"x": X.tolist(), "wob_mean_n": red["wob_mean_n"][:m].tolist(),
                "max_tension_n": red["max_tension_string_n"][:m].tolist(),
                "max_fluctuation_n": red["max_tension_fluctuation_n"][:m].tolist(),
                "baseline_wob_mean_n": float(red["wob_mean_n"][-1]) if need_base else None}

    def __call__(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        rec = self.journal.replay(self.calls, X) if self.journal is not None else None
        if rec is None:
            rec = self._simulate(X)
            if self.journal is not None:
                self.journal.append(rec)
        else:
            self.replayed += 1
        if self._baseline_mean is None:
            self._baseline_mean = float(rec["baseline_wob_mean_n"])
        wob = np.asarray(rec["wob_mean_n"], dtype=float)
        delta = wob - self._baseline_mean
        tmax = np.asarray(rec["max_tension_n"], dtype=float)
        fluct = np.asarray(rec["max_fluctuation_n"], dtype=float)
        lim = self.prob.limits
        G = np.column_stack([lim.max_tension_n - tmax, lim.max_fluctuation_n - fluct])
        for k, x in enumerate(X):
            self.records.append({"call": self.calls, "x": x.copy(), "delta_wob_n": float(delta[k]),
                                 "wob_mean_n": float(wob[k]), "max_tension_n": float(tmax[k]),
                                 "max_fluctuation_n": float(fluct[k])})
        self.calls += 1
        if self.on_call is not None:
            self.on_call(self.calls, len(self.records), max(r["delta_wob_n"] for r in self.records))
        return -delta, G

    @property
    def baseline_wob_mean_n(self) -> float:
        return float("nan") if self._baseline_mean is None else self._baseline_mean


def latin_layouts(prob: Problem, n: int, seed: int) -> np.ndarray:
    """n feasible layouts from a Latin hypercube over the bounds (sorted, pushed apart to D_min)."""
    from scipy.stats import qmc

    lo, hi = prob.lower_upper_m()
    u = qmc.LatinHypercube(d=prob.n, seed=np.random.default_rng(seed)).random(n)
    pts = np.sort(lo + u * (hi - lo), axis=1)  # each shaker within its own bounds
    return np.array([prob.nearest_feasible(p) for p in pts])


@dataclass
class Outcome:
    """Everything `wormti optimize` reports and stores."""

    problem: Problem
    local: Result                     # the paper's local search from its starting point
    globals_: list[Result]            # searches from the best global-start layouts
    population: np.ndarray            # (P, n) global-start layouts evaluated (may be empty)
    population_f: np.ndarray          # (P,) objective F = -delta WOB (N) of each, feasible or not
    population_feasible: np.ndarray   # (P,) bool: every nonlinear constraint holds there
    evaluator: Evaluator

    @property
    def best(self) -> Result:
        return min([self.local, *self.globals_], key=lambda r: r.f)


def optimise(prob: Problem, engine: str = "taichi", arch: str = "cpu", threads: int | None = None,
             starts: np.ndarray | None = None, progress=None, on_call=None,
             journal: Journal | None = None) -> Outcome:
    """Local search from the start layout, plus (optionally) a batched global start and searches from its best.

    progress(kind, Result) after each search; on_call(calls, points, best delta_wob) after each engine batch;
    `journal` replays and records the engine calls (see Journal)."""
    ev = Evaluator(prob, engine, arch, threads, on_call, journal)
    A, b = prob.linear()
    o = prob.options

    def local(x0):
        try:
            return solve(ev, x0, A, b, fd_step=o.fd_step_m, max_iter=o.max_iter, tol_grad=o.tol_grad_n_per_m,
                         tol_step=o.tol_step_m, max_step=o.max_step_m, n_nonlinear=2)
        except InfeasibleStart as exc:
            raise PlacementError(f"infeasible start {np.round(x0, 1).tolist()}: {exc} "
                                 "(a tension limit is exceeded there)") from None

    res_local = local(prob.start_m)
    if progress:
        progress("local", res_local)
    population = np.zeros((0, prob.n))
    pop_f = np.zeros(0)
    pop_ok = np.zeros(0, bool)
    globals_ = []
    if starts is not None and len(starts):
        cand = np.asarray(starts, dtype=float)
    elif o.global_n > 0:
        population = latin_layouts(prob, o.global_n, o.global_seed)
        F, G = ev(population)
        pop_f, pop_ok = np.asarray(F, dtype=float), np.all(G >= 0, axis=1)
        ranked = np.where(pop_ok, pop_f, np.inf)  # infeasible layouts are never a start
        order = np.argsort(ranked)[: o.global_best]
        cand = population[order[np.isfinite(ranked[order])]]
    else:
        cand = np.zeros((0, prob.n))
    for x0 in cand:
        check_start(prob, x0)
        r = local(x0)
        globals_.append(r)
        if progress:
            progress("global", r)
    return Outcome(prob, res_local, globals_, population, pop_f, pop_ok, ev)


def starts_from_store(path, prob: Problem, k: int = 2) -> np.ndarray:
    """The best feasible layouts (by delta_wob) of a sweep store with this problem's number of shakers."""
    from .results import open_results

    r = open_results(path)
    d = r.data
    ok = (d["is_baseline"] == 0) & (d["n_shakers"] == prob.n)
    ok &= (d["max_tension_string_n"] <= prob.limits.max_tension_n)
    ok &= (d["max_tension_fluctuation_n"] <= prob.limits.max_fluctuation_n)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        raise PlacementError(f"{str(path)!r} holds no feasible layout with {prob.n} shakers")
    idx = idx[np.argsort(-d["delta_wob_n"][idx])]
    out = []
    A, b = prob.linear()
    for i in idx:
        x = np.sort(d["shaker_positions_m"][i][: prob.n])
        if np.all(A @ x + b >= -1e-9) and not any(np.allclose(x, y) for y in out):
            out.append(x)
        if len(out) == k:
            break
    if not out:
        raise PlacementError(f"no layout in {str(path)!r} satisfies this problem's bounds and spacing")
    return np.array(out)


def outcome_tables(out: Outcome) -> dict[str, tuple[tuple[str, ...], np.ndarray, str]]:
    """The optimisation record as named tables (dims, values, units) for `write_optimization`."""
    import json

    searches = [out.local, *out.globals_]
    its = [(s, h) for s, r in enumerate(searches) for h in r.history]
    n = out.problem.n
    recs = out.evaluator.records
    t = {
        "iterate_search": (("iterate",), np.array([s for s, _ in its], dtype=np.int32), "1"),
        "iterate_positions_m": (("iterate", "shaker"), np.array([h.x for _, h in its]).reshape(-1, n), "m"),
        "iterate_delta_wob_n": (("iterate",), np.array([-h.f for _, h in its]), "N"),
        "iterate_constraint_slack_n": (("iterate", "constraint"),
                                       np.array([h.g for _, h in its]).reshape(len(its), -1), "N"),
        "iterate_step": (("iterate",), np.array([h.step for _, h in its]), "m2/N"),  # alpha: m per N/m of d
        "iterate_active": (("iterate",), np.array([json.dumps(h.active) for _, h in its], dtype=object), "1"),
        "iterate_released": (("iterate",), np.array([json.dumps(h.released) for _, h in its], dtype=object), "1"),
        "iterate_multipliers": (("iterate",), np.array([json.dumps(np.asarray(h.multipliers).tolist())
                                                        for _, h in its], dtype=object), "1"),
        "iterate_gradient_n_per_m": (("iterate", "shaker"), np.array([-h.gradient for _, h in its]).reshape(-1, n),
                                     "N/m"),
        "evaluation_call": (("evaluation",), np.array([r["call"] for r in recs], dtype=np.int32), "1"),
        "evaluation_positions_m": (("evaluation", "shaker"), np.array([r["x"] for r in recs]).reshape(-1, n), "m"),
        "evaluation_delta_wob_n": (("evaluation",), np.array([r["delta_wob_n"] for r in recs]), "N"),
        "evaluation_max_tension_n": (("evaluation",), np.array([r["max_tension_n"] for r in recs]), "N"),
        "evaluation_max_fluctuation_n": (("evaluation",), np.array([r["max_fluctuation_n"] for r in recs]), "N"),
    }
    if len(out.population):
        t["candidate_positions_m"] = (("candidate", "shaker"), out.population, "m")
        t["candidate_delta_wob_n"] = (("candidate",), -out.population_f, "N")
        t["candidate_feasible"] = (("candidate",), out.population_feasible.astype(np.int8), "1")
    return t


def outcome_summary(out: Outcome, elapsed_s: float) -> dict:
    best = out.best
    loc = out.local
    return {
        "start_m": out.problem.start_m.tolist(),
        "start_delta_wob_n": -loc.history[0].f,
        "final_m": loc.x.tolist(),
        "final_delta_wob_n": -loc.f,
        "iterations": loc.iterations,
        "rejected_steps": loc.rejected,
        "reason": loc.reason,
        "best_m": best.x.tolist(),
        "best_delta_wob_n": -best.f,
        "global_start_improved": bool(best is not loc and best.f < loc.f),
        "global_searches": len(out.globals_),
        "engine_evaluations": len(out.evaluator.records),
        "engine_calls": out.evaluator.calls,
        "replayed_calls": out.evaluator.replayed,
        "baseline_wob_mean_n": out.evaluator.baseline_wob_mean_n,
        "max_tension_limit_n": out.problem.limits.max_tension_n,
        "max_fluctuation_limit_n": out.problem.limits.max_fluctuation_n,
        "elapsed_s": elapsed_s,
    }


def optimise_and_record(prob: Problem, path, provenance: dict, arch: str = "cpu", threads: int | None = None,
                        starts: np.ndarray | None = None, progress=None,
                        extra_attrs: dict | None = None, on_call=None) -> tuple[Outcome, dict]:
    """Optimise, rerun the start and the best layout with full outputs (WOB before/after), and write the
    record to `path` (HDF5). Returns (outcome, summary); the summary is also stored as attribute `summary`.

    The engine calls are journalled next to the record (`journal_path`) while it runs: rerunning an
    interrupted optimisation replays the finished calls. The journal is removed once the record is written.
    """
    import time

    from . import __version__
    from .casefile import case_hash
    from .results import write_optimization
    from .simulate import simulate

    t0 = time.perf_counter()
    key = f"{case_hash(prob.resolved)}:{arch}:taichi:{__version__}"
    journal = Journal(journal_path(path), key)
    try:
        outcome = optimise(prob, arch=arch, threads=threads, starts=starts, progress=progress, on_call=on_call,
                           journal=journal)
    except ValueError:  # bad input (e.g. a start beyond the tension limit): nothing worth resuming
        journal.remove()
        raise
    runs = simulate([prob.with_positions(prob.start_m), prob.with_positions(outcome.best.x)], arch=arch,
                    threads=threads)
    summary = outcome_summary(outcome, time.perf_counter() - t0)
    runs.attrs.update(provenance)
    attrs = {**provenance, "problem_toml": prob.text, "summary": json.dumps(summary), **(extra_attrs or {})}
    write_optimization(path, outcome_tables(outcome), attrs, runs)
    journal.remove()
    return outcome, summary
