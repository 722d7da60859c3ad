"""Shaker placement as an optimisation problem over a Case (spec §9): maximise delta_wob subject to the
string's limits, solved by `wormti.optimize.solve` with every batch of points run as one engine batch.

Variables: the shaker centres x (m, ascending) and, with `[optimize] rocking_amplitude_deg = [low, high]` on a
rocking base case (engineering.md §18), the top drive's rocking amplitude as one more coordinate, scaled to
`fd_step_m / rocking_fd_step_deg` m per degree so that its finite-difference step is the positions' (`Amplitude`).
Constraints (all as `>= 0`):
  linear      x_1 - d/2 - lo_1 >= 0, hi_n - d/2 - x_n >= 0 (inside the string / user bounds), user bounds
              per shaker, x_{i+1} - x_i - D_min >= 0 (spacing); the amplitude's bounds;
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
    """The search's constraints. The nonlinear ones (`nonlinear`) are linearised by finite differences; the
    turning ones (the top drive's peak torque, the toolface excursion at the bit over the window) only where asked
    for, and only on a turning base case."""

    max_tension_n: float
    max_fluctuation_n: float
    min_spacing_m: float
    bounds_m: tuple[tuple[float, float], ...]   # per shaker (centre bounds)
    max_surface_torque_n_m: float | None = None
    max_toolface_excursion_deg: float | None = None

    def __post_init__(self) -> None:
        for key in TURNING_LIMITS:
            v = getattr(self, key)
            if v is not None and not v > 0.0:
                raise PlacementError(f"optimize.{key} ({v:g}) must be > 0")

    @property
    def nonlinear(self) -> tuple[tuple[str, str, float], ...]:
        """([optimize] key, output, limit) of each nonlinear constraint `limit - output(x) >= 0`, in the slacks'
        column order."""
        out = [("max_tension_n", "max_tension_n", self.max_tension_n),
               ("max_fluctuation_n", "max_fluctuation_n", self.max_fluctuation_n)]
        return tuple(out + [(key, output, getattr(self, key)) for key, output in TURNING_LIMITS.items()
                            if getattr(self, key) is not None])


TURNING_LIMITS = {"max_surface_torque_n_m": "surface_torque_max_n_m",
                  "max_toolface_excursion_deg": "toolface_excursion_deg"}
"""[optimize]'s limits on a turning run's outputs (engineering.md §18) -> the output each bounds: the window's peak
|surface torque| (the top drive's torque limit) and the toolface excursion at the bit."""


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


@dataclass(frozen=True)
class Amplitude:
    """The rocking amplitude (degrees) as a variable of the search: its bounds, its start (the base case's
    `rotation.rocking_amplitude_deg`) and finite-difference step. The solver's coordinate is the amplitude times
    `scale_m_per_deg` (= fd_step_m / fd_step_deg): its finite-difference step equals the positions', and the
    step limit and tolerances (in m, N/m) apply to it in those units."""

    low_deg: float
    high_deg: float
    start_deg: float
    fd_step_deg: float
    scale_m_per_deg: float

    START_SLACK_DEG = 1e-9
    """A start this far outside the bounds (the case's amplitude through radians and back) is the bound."""

    def __post_init__(self) -> None:
        lo, hi, start, fd = self.low_deg, self.high_deg, self.start_deg, self.fd_step_deg
        if not 0.0 <= lo <= hi:
            raise PlacementError(f"optimize.rocking_amplitude_deg [{lo:g}, {hi:g}]: expected [low, high] with "
                                 "0 <= low <= high (degrees)")
        if not lo - self.START_SLACK_DEG <= start <= hi + self.START_SLACK_DEG:
            raise PlacementError(f"the base case's rotation.rocking_amplitude_deg ({start:g} deg) lies outside "
                                 f"optimize.rocking_amplitude_deg [{lo:g}, {hi:g}]: it is the search's start; set it "
                                 "within the bounds")
        if not self.fixed and not 0.0 < fd <= hi - lo:
            raise PlacementError(f"optimize.rocking_fd_step_deg ({fd:g} deg) must be > 0 and at most the bounds' "
                                 f"width ({hi - lo:g} deg)")
        if not self.scale_m_per_deg > 0.0:
            raise PlacementError(f"the amplitude's scale ({self.scale_m_per_deg:g} m/deg) must be > 0: "
                                 "optimize.fd_step_m must be > 0")
        object.__setattr__(self, "start_deg", min(max(start, lo), hi))

    @property
    def fixed(self) -> bool:
        """Bounds [a, a]: the amplitude is the case's, not a variable."""
        return self.high_deg == self.low_deg


@dataclass
class Problem:
    """A placement problem: the base case, its limits and the start layout (and, optionally, the rocking
    amplitude as one more variable: `amplitude`)."""

    name: str
    case: Case
    start_m: np.ndarray
    limits: Limits
    options: Options
    text: str = ""
    resolved: dict = field(default_factory=dict)
    amplitude: Amplitude | None = None

    @property
    def n(self) -> int:
        """The number of shakers."""
        return self.start_m.size

    @property
    def n_vars(self) -> int:
        """The solver's coordinates: the shakers' positions, then the rocking amplitude where it is a variable."""
        return self.n + (self.amplitude is not None)

    @property
    def x_start(self) -> np.ndarray:
        """The solver's start point (the start layout; the scaled start amplitude where it is a variable)."""
        a = self.amplitude
        return self.start_m.copy() if a is None else np.append(self.start_m, a.start_deg * a.scale_m_per_deg)

    def with_start_amplitude(self, positions) -> np.ndarray:
        """Shaker positions (m, n) -> solver points (m, n_vars): the start amplitude appended where it is a
        variable (a layout from elsewhere, a global start's, a sweep's)."""
        p = np.atleast_2d(np.asarray(positions, dtype=float))
        if self.amplitude is None:
            return p
        return np.column_stack([p, np.full(len(p), self.x_start[-1])])

    def positions_m(self, x) -> np.ndarray:
        """The shaker positions (m) of solver point(s) x."""
        return np.asarray(x, dtype=float)[..., : self.n]

    def amplitude_deg(self, x) -> float | np.ndarray | None:
        """The rocking amplitude (degrees) of solver point(s) x: the variable's value, the case's where it is not
        one, None where the case does not rock."""
        if self.amplitude is not None:
            return np.asarray(x, dtype=float)[..., self.n] / self.amplitude.scale_m_per_deg
        rot = self.case.rotation
        return math.degrees(rot.amplitude_rad) if rot.top == "rocking" else None

    def linear(self) -> tuple[np.ndarray, np.ndarray]:
        """A, b of the linear constraints A x + b >= 0 over the solver's coordinates (rows: bounds low, bounds high,
        spacing; then the amplitude's low and high bound where it is a variable)."""
        A, b = self.layout_linear()
        a = self.amplitude
        if a is None:
            return A, b
        A = np.column_stack([A, np.zeros(len(A))]) if len(A) else np.zeros((0, self.n + 1))
        e = np.zeros(self.n + 1)
        e[-1] = 1.0
        return (np.vstack([A, e, -e]),
                np.concatenate([b, [-a.low_deg * a.scale_m_per_deg, a.high_deg * a.scale_m_per_deg]]))

    def variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-coordinate bounds of the solver's points (n_vars,), (n_vars,)."""
        lo, hi = self.lower_upper_m()
        a = self.amplitude
        if a is None:
            return lo, hi
        return np.append(lo, a.low_deg * a.scale_m_per_deg), np.append(hi, a.high_deg * a.scale_m_per_deg)

    def case_at(self, x) -> Case:
        """The base case at solver point x: the shakers at its positions, rocking at its amplitude."""
        case = self.with_positions(self.positions_m(x))
        if self.amplitude is None:
            return case
        return replace(case, rotation=replace(case.rotation, rocking_amplitude_deg=float(self.amplitude_deg(x))))

    def layout_linear(self) -> tuple[np.ndarray, np.ndarray]:
        """A, b of the layout's linear constraints A x + b >= 0 over the positions (rows: bounds low, bounds high,
        spacing)."""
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
            "bounds_m", "fd_step_m", "max_step_m", "max_iter", "tol_grad_n_per_m", "tol_step_m", "global_start",
            "rocking_amplitude_deg", "rocking_fd_step_deg", *TURNING_LIMITS}
TOP_KEYS = (*STUDY_KEYS, "optimize")
_NUMBER_KEYS = {"max_tension_n", "fatigue_fraction", "max_fluctuation_n", "min_spacing_m", "fd_step_m",
                "max_step_m", "tol_grad_n_per_m", "tol_step_m", "rocking_fd_step_deg", *TURNING_LIMITS}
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
    if "rocking_amplitude_deg" in opt and not (isinstance(opt["rocking_amplitude_deg"], list)
                                               and len(opt["rocking_amplitude_deg"]) == 2
                                               and all(_is_number(v) for v in opt["rocking_amplitude_deg"])):
        raise PlacementError(f"optimize.rocking_amplitude_deg: expected bounds [low, high] in degrees such as "
                             f"[90.0, 1080.0], got {opt['rocking_amplitude_deg']!r}")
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
    options = _options(case, opt, max_iter)
    prob = Problem(name=str(raw.get("name", path.stem)), case=case, start_m=start,
                   limits=_limits(case, opt, start.size), options=options, text=text, resolved=res,
                   amplitude=_amplitude(case, opt, options.fd_step_m))
    check_start(prob, prob.start_m)
    return prob


def _limits(case: Case, opt: dict[str, Any], n: int) -> Limits:
    """[optimize]'s constraints for n shakers: spacing, bounds, tension and fatigue limits, the turning limits."""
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
    turning = {k: float(opt[k]) for k in TURNING_LIMITS if k in opt}
    if turning and not case.rotation.active:
        raise PlacementError(f"optimize.{next(iter(turning))} limits a turning run: the base case does not turn "
                             "(set rotation.top = \"rocking\" or \"constant\") or remove the key")
    return Limits(t_max, t_fat, d_min, bounds, **turning)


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


def _amplitude(case: Case, opt: dict[str, Any], fd_step_m: float) -> Amplitude | None:
    """[optimize]'s rocking amplitude variable (None: not asked for, or bounds [a, a]: the case's amplitude a, fixed).
    Its start is the base case's `rotation.rocking_amplitude_deg` (checked by `Amplitude`)."""
    if "rocking_amplitude_deg" not in opt:
        if "rocking_fd_step_deg" in opt:
            raise PlacementError("optimize.rocking_fd_step_deg is given without optimize.rocking_amplitude_deg "
                                 "(the amplitude's bounds [low, high], degrees)")
        return None
    rot = case.rotation
    if rot.top != "rocking":
        raise PlacementError(f"optimize.rocking_amplitude_deg needs a rocking base case: set rotation.top = "
                             f"\"rocking\" (it is {rot.top!r}) or remove the key")
    lo, hi = (float(v) for v in opt["rocking_amplitude_deg"])
    fd = float(opt.get("rocking_fd_step_deg", (hi - lo) / 20))
    amp = Amplitude(lo, hi, math.degrees(rot.amplitude_rad), fd, fd_step_m / fd if fd > 0.0 else 1.0)
    return None if amp.fixed else amp  # fixed: the search over the positions alone


def check_start(prob: Problem, x: np.ndarray) -> None:
    """Raise PlacementError naming the violated linear constraint, by how much, and the nearest feasible point."""
    A, b = prob.layout_linear()
    x = prob.positions_m(x)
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
