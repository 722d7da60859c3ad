"""An optimisation run and its record: the local search, the batched global start, the HDF5 record."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass

import numpy as np

from .. import units
from ..errors import WormtiError
from ..io.files import exclusive
from ..limits.turning import rotation_json, rotation_text
from ..numerics.outputs import UnsteadyWarning, rocked_window, unsteady_message
from .evaluate import Evaluator
from .journal import Journal, journal_path
from .problem import PlacementError, Problem, check_start
from .solver import InfeasibleStart, Result, solve


def latin_layouts(prob: Problem, n: int, seed: int) -> np.ndarray:
    """n feasible solver points from a Latin hypercube over the bounds (the layouts sorted, pushed apart to D_min;
    the rocking amplitude, where it is a variable, drawn within its bounds as one more dimension)."""
    from scipy.stats import qmc

    lo, hi = prob.variable_bounds()
    u = qmc.LatinHypercube(d=prob.n_vars, seed=np.random.default_rng(seed)).random(n)
    pts = lo + u * (hi - lo)
    pos = np.sort(pts[:, : prob.n], axis=1)  # each shaker within its own bounds
    return np.column_stack([np.array([prob.nearest_feasible(p) for p in pos]), pts[:, prob.n:]])


@dataclass
class Outcome:
    """Everything `wormti optimize` reports and stores."""

    problem: Problem
    local: Result                     # the paper's local search from its starting point
    globals_: list[Result]            # searches from the best global-start layouts
    population: np.ndarray            # (P, n_vars) global-start points evaluated (may be empty)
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
                         tol_step=o.tol_step_m, max_step=o.max_step_m)
        except InfeasibleStart as exc:
            raise PlacementError(infeasible_text(prob, x0, exc)) from None

    res_local = local(prob.x_start)
    if progress:
        progress("local", res_local)
    population = np.zeros((0, prob.n_vars))
    pop_f = np.zeros(0)
    pop_ok = np.zeros(0, bool)
    globals_ = []
    if starts is not None and len(starts):
        cand = prob.with_start_amplitude(starts)
    elif o.global_n > 0:
        population = latin_layouts(prob, o.global_n, o.global_seed)
        F, G = ev(population)
        pop_f, pop_ok = np.asarray(F, dtype=float), np.all(G >= 0, axis=1)
        ranked = np.where(pop_ok, pop_f, np.inf)  # infeasible layouts are never a start
        order = np.argsort(ranked)[: o.global_best]
        cand = population[order[np.isfinite(ranked[order])]]
    else:
        cand = np.zeros((0, prob.n_vars))
    for x0 in cand:
        check_start(prob, x0)
        r = local(x0)
        globals_.append(r)
        if progress:
            progress("global", r)
    return Outcome(prob, res_local, globals_, population, pop_f, pop_ok, ev)


def starts_from_store(path, prob: Problem, k: int = 2) -> np.ndarray:
    """The best feasible layouts (by delta_wob) of a sweep store with this problem's number of shakers."""
    from ..io.results import open_results

    r = open_results(path)
    d = r.data
    ok = (d["is_baseline"] == 0) & (d["n_shakers"] == prob.n)
    # the evaluator's tension is the window's (a sweep's start-up transient is not the search's); a format-1 store
    # has none (NaN): its whole run's
    tension = np.where(np.isnan(d["max_tension_string_eval_n"]), d["max_tension_string_n"],
                       d["max_tension_string_eval_n"])
    ok &= (tension <= prob.limits.max_tension_n)
    ok &= (d["max_tension_fluctuation_n"] <= prob.limits.max_fluctuation_n)
    for _, output, limit in prob.limits.nonlinear[2:]:  # the turning limits, where the store turned
        if output in d:
            ok &= ~(d[output] > limit)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        raise PlacementError(f"{str(path)!r} holds no feasible layout with {prob.n} shakers")
    idx = idx[np.argsort(-d["delta_wob_n"][idx])]
    out = []
    A, b = prob.layout_linear()
    for i in idx:
        x = np.sort(d["shaker_positions_m"][i][: prob.n])
        if np.all(A @ x + b >= -1e-9) and not any(np.allclose(x, y) for y in out):
            out.append(x)
        if len(out) == k:
            break
    if not out:
        raise PlacementError(f"no layout in {str(path)!r} satisfies this problem's bounds and spacing")
    return np.array(out)


def infeasible_text(prob: Problem, x0: np.ndarray, exc: InfeasibleStart) -> str:
    """The one-line error of a start beyond a limit: the start (with its rocking amplitude), the output and the
    limit it exceeds, in the limit's unit."""
    amp = prob.amplitude_deg(x0)
    amp = None if amp is None else float(amp)
    start = f"infeasible start {layout_text(prob.positions_m(x0), 'si', amp)}"
    if exc.nonlinear is None or exc.slacks is None:
        return f"{start}: {exc} (a spacing or bound)"
    over = []
    for (key, output, limit), slack in zip(prob.limits.nonlinear, exc.slacks):
        if slack < 0:  # each exceeded limit, in its own unit (the slacks of different limits do not compare)
            unit = units.unit_of_key(key)
            over.append(f"its {output} {limit - slack:.4g} {unit} exceeds optimize.{key} = {limit:.4g} {unit}"
                        f"{LIMIT_SOURCES.get(key, '')}")
    return f"{start}: {'; '.join(over)}"


SLACK_TABLES = {"max_surface_torque_n_m": "iterate_surface_torque_slack_n_m",
                "max_toolface_excursion_deg": "iterate_toolface_slack_deg"}
"""The record's table of each turning limit's slack at the iterates (`Limits.nonlinear`'s columns past the two
tension ones, whose slacks are `iterate_constraint_slack_n`)."""
LIMIT_SOURCES = {"max_tension_n": " (or the grade's yield where not given)",
                 "max_fluctuation_n": " (or fatigue_fraction times the tension limit where not given)"}


def outcome_tables(out: Outcome) -> dict[str, tuple[tuple[str, ...], np.ndarray, str]]:
    """The optimisation record as named tables (dims, values, units) for `write_optimization`."""
    import json

    searches = [out.local, *out.globals_]
    its = [(s, h) for s, r in enumerate(searches) for h in r.history]
    prob = out.problem
    n = prob.n
    recs = out.evaluator.records
    xi = np.array([h.x for _, h in its]).reshape(-1, prob.n_vars)
    xe = np.array([r["x"] for r in recs]).reshape(-1, prob.n_vars)
    gi = np.array([-h.gradient for _, h in its]).reshape(-1, prob.n_vars)
    slack = np.array([h.g for _, h in its]).reshape(len(its), -1)
    t = {
        "iterate_search": (("iterate",), np.array([s for s, _ in its], dtype=np.int32), "1"),
        "iterate_positions_m": (("iterate", "shaker"), xi[:, :n], "m"),
        "iterate_delta_wob_n": (("iterate",), np.array([-h.f for _, h in its]), "N"),
        "iterate_constraint_slack_n": (("iterate", "constraint"), slack[:, :2], "N"),  # tension, fluctuation
        "iterate_step": (("iterate",), np.array([h.step for _, h in its]), "m2/N"),  # alpha: m per N/m of d
        "iterate_active": (("iterate",), np.array([json.dumps(h.active) for _, h in its], dtype=object), "1"),
        "iterate_released": (("iterate",), np.array([json.dumps(h.released) for _, h in its], dtype=object), "1"),
        "iterate_multipliers": (("iterate",), np.array([json.dumps(np.asarray(h.multipliers).tolist())
                                                        for _, h in its], dtype=object), "1"),
        "iterate_gradient_n_per_m": (("iterate", "shaker"), gi[:, :n], "N/m"),
        "evaluation_call": (("evaluation",), np.array([r["call"] for r in recs], dtype=np.int32), "1"),
        "evaluation_positions_m": (("evaluation", "shaker"), xe[:, :n], "m"),
        "evaluation_delta_wob_n": (("evaluation",), np.array([r["delta_wob_n"] for r in recs]), "N"),
        "evaluation_max_tension_n": (("evaluation",), np.array([r["max_tension_n"] for r in recs]), "N"),
        "evaluation_max_fluctuation_n": (("evaluation",), np.array([r["max_fluctuation_n"] for r in recs]), "N"),
        "evaluation_wob_drift_n": (("evaluation",), np.array([r["wob_drift_n"] for r in recs]), "N"),
        "evaluation_steady": (("evaluation",), np.array([r["steady"] for r in recs]), "1"),
    }
    for j, (key, _, _) in enumerate(prob.limits.nonlinear[2:], start=2):  # a turning limit's slack, its own unit
        t[SLACK_TABLES[key]] = (("iterate",), slack[:, j], units.unit_of_key(key))
    if prob.case.rotation.active:  # the turning outputs the limits may bound (engineering.md §18)
        t["evaluation_surface_torque_max_n_m"] = (("evaluation",), np.array([r["surface_torque_max_n_m"]
                                                                             for r in recs]), "N m")
        t["evaluation_toolface_excursion_deg"] = (("evaluation",), np.array([r["toolface_excursion_deg"]
                                                                             for r in recs]), "deg")
    if prob.amplitude is not None:  # the rocking amplitude's column, in degrees (its gradient per degree)
        t["iterate_rocking_amplitude_deg"] = (("iterate",), prob.amplitude_deg(xi), "deg")
        t["iterate_gradient_n_per_deg"] = (("iterate",), gi[:, n] * prob.amplitude.scale_m_per_deg, "N/deg")
        t["evaluation_rocking_amplitude_deg"] = (("evaluation",), prob.amplitude_deg(xe), "deg")
    if len(out.population):
        t["candidate_positions_m"] = (("candidate", "shaker"), out.population[:, :n], "m")
        if prob.amplitude is not None:
            t["candidate_rocking_amplitude_deg"] = (("candidate",), prob.amplitude_deg(out.population), "deg")
        t["candidate_delta_wob_n"] = (("candidate",), -out.population_f, "N")
        t["candidate_feasible"] = (("candidate",), out.population_feasible.astype(np.int8), "1")
    return t


def outcome_summary(out: Outcome, elapsed_s: float) -> dict:
    best = out.best
    loc = out.local
    prob = out.problem
    return {
        "start_m": prob.start_m.tolist(),
        "start_delta_wob_n": -loc.history[0].f,
        "final_m": prob.positions_m(loc.x).tolist(),
        "final_delta_wob_n": -loc.f,
        "iterations": loc.iterations,
        "rejected_steps": loc.rejected,
        "reason": loc.reason,
        "best_m": prob.positions_m(best.x).tolist(),
        "best_delta_wob_n": -best.f,
        "global_start_improved": bool(best is not loc and best.f < loc.f),
        "global_searches": len(out.globals_),
        "engine_evaluations": len(out.evaluator.records),
        "unsteady_evaluations": sum(r["steady"] == 0 for r in out.evaluator.records),
        "engine_calls": out.evaluator.calls,
        "replayed_calls": out.evaluator.replayed,
        "baseline_wob_mean_n": out.evaluator.baseline_wob_mean_n,
        "max_tension_limit_n": out.problem.limits.max_tension_n,
        "max_fluctuation_limit_n": out.problem.limits.max_fluctuation_n,
        "elapsed_s": elapsed_s,
        **rotation_summary(prob, loc.x, best.x),
    }


def rotation_summary(prob: Problem, final_x: np.ndarray, best_x: np.ndarray) -> dict:
    """The summary's rotation entries: the base case's rotation (`rotation`), the turning limits (None: not set)
    and, where it rocks, the rocking amplitude (degrees) at the start, the local search's end and the best point,
    and whether it was a variable (with its bounds). Nothing where the base case does not turn."""
    rot = prob.case.rotation
    if not rot.active:
        return {}
    out: dict = {"rotation": rotation_json(rot), "max_surface_torque_limit_n_m": prob.limits.max_surface_torque_n_m,
                 "max_toolface_excursion_limit_deg": prob.limits.max_toolface_excursion_deg}
    if rot.top == "rocking":
        a = prob.amplitude
        out.update(start_rocking_amplitude_deg=float(prob.amplitude_deg(prob.x_start)),
                   final_rocking_amplitude_deg=float(prob.amplitude_deg(final_x)),
                   best_rocking_amplitude_deg=float(prob.amplitude_deg(best_x)),
                   rocking_amplitude_bounds_deg=None if a is None else [a.low_deg, a.high_deg])
    return out


def optimise_and_record(prob: Problem, path, provenance: dict, arch: str = "cpu", threads: int | None = None,
                        starts: np.ndarray | None = None, progress=None,
                        extra_attrs: dict | None = None, on_call=None) -> tuple[Outcome, dict]:
    """Optimise, rerun the start and the best layout with full outputs (WOB before/after), and write the
    record to `path` (HDF5). Returns (outcome, summary); the summary is also stored as attribute `summary`.

    The engine calls are journalled next to the record (`journal_path`) while it runs: rerunning an
    interrupted optimisation replays the finished calls. The journal is removed once the record is written.
    """
    import time

    from .._version import __version__
    from ..engine.compiled import engine_digest
    from ..io.results import write_optimization
    from ..model.casefile import case_hash
    from ..simulate import simulate

    with exclusive(path, "optimisation record"):
        t0 = time.perf_counter()
        # the engine's source digest too: a journal of another engine's numbers (or one recorded before the
        # turning outputs) is not replayed
        key = f"{case_hash(prob.resolved)}:{arch}:taichi:{__version__}:{engine_digest()}"
        journal = Journal(journal_path(path), key)
        try:
            outcome = optimise(prob, arch=arch, threads=threads, starts=starts, progress=progress, on_call=on_call,
                               journal=journal)
        except WormtiError:  # bad input (e.g. a start beyond the tension limit): nothing worth resuming
            journal.remove()
            raise
        runs = simulate([prob.case_at(prob.x_start), prob.case_at(outcome.best.x)], arch=arch, threads=threads)
        summary = outcome_summary(outcome, time.perf_counter() - t0)
        c = prob.case  # every layout shares its timing and its rotation
        steady = np.array([r["steady"] != 0 for r in outcome.evaluator.records])
        window = (rocked_window(c.tools.start_s, c.eval_start_s, c.rotation.start_s)
                  if c.rotation.top == "rocking" and not steady.all() else None)
        msg = unsteady_message(steady, c.numerics.duration_s, "evaluated layouts", rocked=window)
        if msg:
            warnings.warn(msg, UnsteadyWarning, stacklevel=2)
        runs.attrs.update(provenance)
        attrs = {**provenance, "problem_toml": prob.text, "summary": json.dumps(summary), **(extra_attrs or {})}
        write_optimization(path, outcome_tables(outcome), attrs, runs)
        journal.remove()
    return outcome, summary


def plural(k: int, noun: str) -> str:
    """"1 move", "2 moves"."""
    return f"{k} {noun}{'' if k == 1 else 's'}"


def layout_text(xs, unit_system: str = "si", amplitude_deg: float | None = None) -> str:
    """Shaker positions (m) as printed: "[150, 260, 400] m", in the display length unit; with `amplitude_deg`,
    the rocking amplitude after them: "[150, 260, 400] m, rocking +-360 deg"."""
    from ..units import display_unit

    lu, lf = display_unit("m", unit_system)
    rock = "" if amplitude_deg is None else f", rocking +-{amplitude_deg:.0f} deg"
    return f"[{', '.join(f'{v * lf:.0f}' for v in xs)}] {lu}{rock}"


def search_line(kind: str, r: Result, unit_system: str = "si", prob: Problem | None = None) -> str:
    """One line on a finished search (`kind`: local or global): its moves, delta WOB, layout (and, with `prob`,
    the rocking amplitude where it is a variable) and why it stopped."""
    from ..units import display_unit

    fu, kn = display_unit("N", unit_system)
    xs, amp = (r.x, None) if prob is None else (prob.positions_m(r.x), None if prob.amplitude is None
                                                else float(prob.amplitude_deg(r.x)))
    return (f"{kind:6s} search: {plural(r.iterations, 'move')} ({plural(r.rejected, 'rejected step')}), "
            f"delta WOB {-r.f * kn:.1f} {fu} at {layout_text(xs, unit_system, amp)} ({r.reason})")


def rotation_lines(summary: dict, unit_system: str = "si") -> list[tuple[str, str]]:
    """The summary's rotation as (label, text) lines: the base case's rotation, whether the amplitude was a variable
    (its bounds), and what the baseline is; none where the base case does not turn."""
    if "rotation" not in summary:
        return []
    from ..model.rotation import Rotation
    from ..units import display_unit

    r = summary["rotation"]
    rot = Rotation(top=r["top"], bit=r["bit"], start_s=r["start_s"], ramp_s=r["ramp_s"],
                   rocking_amplitude_deg=r.get("rocking_amplitude_deg"), rocking_period_s=r.get("rocking_period_s"))
    bounds = summary.get("rocking_amplitude_bounds_deg")
    if bounds:
        what = (f"; the amplitude a variable in [{bounds[0]:g}, {bounds[1]:g}] deg; delta WOB over the base case "
                "without tools (rocking at the start amplitude)")
    else:
        what = "; delta WOB over the tools-off run turning the same"
    lines = [("rotation", f"{rotation_text(rot)}{what}")]
    torque, toolface = summary.get("max_surface_torque_limit_n_m"), summary.get("max_toolface_excursion_limit_deg")
    limits = []
    if torque is not None:
        qu, qf = display_unit("N m", unit_system)
        limits.append(f"peak surface torque {torque * qf:.4g} {qu}")
    if toolface is not None:
        limits.append(f"toolface excursion {toolface:g} deg")
    if limits:
        lines.append(("limits", "at most " + " and ".join(limits) + " over the window"))
    return lines


@dataclass(frozen=True)
class Placement:
    """An optimisation run and its record (`place`): the outcome, its summary (`outcome_summary`), the record."""

    outcome: Outcome
    summary: dict
    output: str

    def to_json(self) -> dict:
        """The JSON object of `wormti optimize --json`: the summary and the record's path."""
        return {**self.summary, "output": self.output}

    def lines(self, unit_system: str = "si") -> list[tuple[str, str]]:
        """(label, text) lines: the start, the local search's end, the global start's best, the engine's work."""
        from ..units import display_unit

        fu, kn = display_unit("N", unit_system)
        s = self.summary

        def at(key: str) -> str:
            amp = s.get(f"{key}_rocking_amplitude_deg")
            return (f"{layout_text(s[key + '_m'], unit_system, amp)}   delta WOB {s[key + '_delta_wob_n'] * kn:.1f} "
                    f"{fu}")

        out = [*rotation_lines(s, unit_system), ("start", at("start")),
               ("local", f"{at('final')}   ({plural(s['iterations'], 'move')}, "
                         f"{plural(s['rejected_steps'], 'rejected step')}, {s['reason']})")]
        if s["global_searches"]:
            better = "better than" if s["global_start_improved"] else "not better than"
            out.append(("global", f"{at('best')}   ({better} the local search)"))
        replayed = f" ({s['replayed_calls']} replayed from an interrupted run)" if s["replayed_calls"] else ""
        return out + [("engine", f"{s['engine_calls']} batched calls{replayed}, "
                                 f"{len(self.outcome.evaluator.records)} evaluations, {s['elapsed_s']:.1f} s"),
                      ("output", self.output)]


def place(prob: Problem, path, arch: str = "cpu", threads: int | None = None, starts: np.ndarray | None = None,
          progress=None, on_call=None) -> Placement:
    """`optimise_and_record` with the problem's provenance: the optimisation of `prob` recorded at `path`."""
    from ..simulate import provenance

    outcome, summary = optimise_and_record(prob, path, provenance(prob.resolved, arch), arch, threads, starts=starts,
                                           progress=progress, on_call=on_call)
    return Placement(outcome, summary, str(path))
