"""Shaker placement as an optimisation problem over a Case (spec §9): maximise delta_wob subject to the
string's limits, solved by `wormti.optimize.solve` with every batch of points run as one engine batch.

Variables: the shaker centres x (m, ascending). Constraints (all as `>= 0`):
  linear      x_1 - d/2 - lo_1 >= 0, hi_n - d/2 - x_n >= 0 (inside the string / user bounds), user bounds
              per shaker, x_{i+1} - x_i - D_min >= 0 (spacing);
  nonlinear   T_max - max T(x) >= 0, T_fat_max - max fluctuation(x) >= 0 (linearised by finite differences).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import units
from ..errors import InputError
from ..model.case import Case, n_elements
from ..model.casefile import (
    STUDY_KEYS,
    CaseError,
    build_case,
    read_toml_text,
    resolve,
    study_base,
)
from ..model.drillstring import GRADE_YIELD_PSI


class PlacementError(InputError):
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
TOP_KEYS = (*STUDY_KEYS, "optimize")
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


def _opt_value(key: str, v: Any, where: str) -> Any:
    if isinstance(v, list):  # a bounds_m pair
        return [units.key_value(key, x, f"{where}[{j}]") for j, x in enumerate(v)]
    return units.key_value(key, v, where)


def load_problem(path: str | Path | None, sets=(), max_iter: int | None = None) -> Problem:
    """Read an optimisation file (TOML: base, [overrides], [optimize]); `sets` override the base case."""
    if path is None:
        raise PlacementError("give an optimisation file (the example in docs/placement.md)")
    path = Path(path)
    try:
        text, raw = read_toml_text(path, "optimisation file")
    except CaseError as exc:
        raise PlacementError(str(exc)) from None
    for k in raw:
        if k not in TOP_KEYS:
            raise PlacementError(f"unknown key {k!r}; allowed: {', '.join(TOP_KEYS)}")
    try:
        res = resolve(study_base(raw, path.resolve().parent, sets))
        case = build_case(res)
    except CaseError as exc:
        raise PlacementError(str(exc)) from None
    opt = raw.get("optimize", {})
    if not isinstance(opt, dict):
        raise PlacementError("[optimize] must be a table (start_m, grade, bounds_m, ...)")
    for k in opt:
        if k not in OPT_KEYS:
            raise PlacementError(f"unknown key optimize.{k}; allowed: {', '.join(sorted(OPT_KEYS))}")
    try:  # quantity strings ("40 ft", "500 klbf") -> the keys' units, once, here
        opt = {k: ([_opt_value(k, b, f"optimize.{k}[{i}]") for i, b in enumerate(v)] if isinstance(v, list)
                   else _opt_value(k, v, f"optimize.{k}")) for k, v in opt.items()}
    except InputError as exc:
        raise PlacementError(str(exc)) from None
    _check_optimize_types(opt)
    if not case.tools.active:
        raise PlacementError("the base case has no tools: set tools.arrangement and tools.shaker_positions_m")
    start = np.sort(np.asarray(opt.get("start_m", case.tools.shaker_positions_m), dtype=float))
    if start.size != len(case.tools.shaker_positions_m):
        case = replace(case, tools=replace(case.tools, shaker_positions_m=tuple(start)))
    prob = Problem(name=str(raw.get("name", path.stem)), case=case, start_m=start,
                   limits=_limits(case, opt, start.size), options=_options(case, opt, max_iter), text=text,
                   resolved=res)
    check_start(prob, prob.start_m)
    return prob


def _limits(case: Case, opt: dict[str, Any], n: int) -> Limits:
    """[optimize]'s constraints for n shakers: spacing, bounds, tension and fatigue limits."""
    d = case.tools.shaker_length_m
    length = case.length_m
    d_min = float(opt.get("min_spacing_m", 9.0))
    if d_min < d:
        raise PlacementError(f"optimize.min_spacing_m ({d_min:g} m) is below the shaker length ({d:g} m); "
                             "shakers would overlap: raise it")
    if (n - 1) * d_min > length - d:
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
    return Limits(t_max, t_fat, d_min, bounds)


def _options(case: Case, opt: dict[str, Any], max_iter: int | None) -> Options:
    """[optimize]'s solver settings (`max_iter` from the command line wins over the file's)."""
    gs = opt.get("global_start", {})
    h = case.length_m / n_elements(case)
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
    return options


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
