"""Gradient projection on problems with known answers, and shaker placement on a short real simulation."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import SHORT_CASE, SHORT_RUN

from wormti.placement.solver import InfeasibleStart, fd_points, gradient_from, multipliers, projector, solve
from wormti_cli.main import cli

# x >= 0, x0 + x1 <= 2
A = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]])
B = np.array([0.0, 0.0, 2.0])


def quad(c):
    c = np.asarray(c, float)

    def ev(X):
        return np.sum((X - c) ** 2, axis=1), np.zeros((len(X), 0))

    return ev


# forward differences on a quadratic are off by the step (1e-7): the optimum is found to ~1e-5
TOL = 1e-4


def test_quadratic_with_active_constraint():
    r = solve(quad([2.0, 1.0]), [0.2, 0.2], A, B, fd_step=1e-7, max_iter=60, tol_grad=1e-5, tol_step=1e-10)
    np.testing.assert_allclose(r.x, [1.5, 0.5], atol=TOL)  # projection of (2, 1) on x0 + x1 = 2
    assert r.reason.startswith("stationary")
    final = r.history[-1]
    assert 2 in final.active and final.multipliers.size and np.all(final.multipliers >= 0)
    # iterations count accepted moves only; a rejected line search leaves x and records a zero step
    steps = np.array([h.step for h in r.history[1:]])
    assert r.rejected > 0 and r.iterations == np.sum(steps > 0) and r.rejected == np.sum(steps == 0)
    assert r.iterations + r.rejected == len(r.history) - 1


def test_quadratic_with_inactive_constraints():
    r = solve(quad([0.7, 0.4]), [0.1, 0.1], A, B, fd_step=1e-7, max_iter=60, tol_grad=1e-5, tol_step=1e-10)
    np.testing.assert_allclose(r.x, [0.7, 0.4], atol=TOL)
    assert r.history[-1].active == []


def test_release_by_negative_multiplier():
    # start on x0 + x1 = 2 and on x1 = 0 ... the optimum (0.5, 0.2) is interior: both must be released
    r = solve(quad([0.5, 0.2]), [2.0, 0.0], A, B, fd_step=1e-7, max_iter=60, tol_grad=1e-5, tol_step=1e-10)
    np.testing.assert_allclose(r.x, [0.5, 0.2], atol=TOL)
    first = r.history[0]
    assert set(first.released) and np.min(first.multipliers) < 0


def test_projection_properties():
    rng = np.random.default_rng(0)
    M = rng.normal(size=(2, 5))
    P = projector(M)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)        # projecting twice changes nothing
    np.testing.assert_allclose(M @ P, 0, atol=1e-12)        # directions keep active constraints satisfied
    g = rng.normal(size=5)
    d = -P @ g
    assert d @ g <= 1e-12                                  # a descent direction
    lam = multipliers(M, g)
    np.testing.assert_allclose(M.T @ lam + P @ g, g, atol=1e-12)  # g = M^T lambda + P g


def test_finite_difference_gradient():
    def f(X):
        return np.sin(X[:, 0]) * np.exp(0.3 * X[:, 1])

    x = np.array([0.4, 1.2])
    for h in (1e-2, 1e-3):
        pts, signed = fd_points(x, np.full(2, h), np.zeros((0, 2)), np.zeros(0))
        g = gradient_from(f(pts), signed)
        exact = np.array([np.cos(0.4) * np.exp(0.36), 0.3 * np.sin(0.4) * np.exp(0.36)])
        # forward differences are first order: error <= |f''| h / 2 (|f''| < 1.5 here)
        assert np.max(np.abs(g - exact)) < 0.75 * h


def test_fd_points_step_backwards_at_a_bound():
    pts, D = fd_points(np.array([1.0, 0.5]), np.array([0.1, 0.1]), A, B)
    np.testing.assert_array_equal(D, np.diag([0.1, 0.1]))  # inside: forward
    pts, D = fd_points(np.array([1.5, 0.45]), np.array([0.1, 0.1]), A, B)
    np.testing.assert_array_equal(D, np.diag([-0.1, -0.1]))  # forward would cross x0 + x1 = 2: backward
    assert np.all(pts @ A.T + B >= -1e-12)


def test_fd_points_carry_a_neighbour_when_pinned():
    """Shakers at the minimum spacing with the deeper one on its bound (found by a review: the backward
    point was closer than the shaker length, and the case was refused). The pinned shaker's point carries
    its neighbour along; the gradient is still exact for a linear F."""
    from types import SimpleNamespace

    from wormti.placement.problem import Problem

    prob = Problem.__new__(Problem)
    object.__setattr__(prob, "start_m", np.zeros(2))
    object.__setattr__(prob, "limits", SimpleNamespace(bounds_m=((2.5, 297.5),) * 2, min_spacing_m=9.0))
    A_, b_ = prob.linear()
    x = np.array([288.5, 297.5])
    pts, D = fd_points(x, np.array([5.0, 5.0]), A_, b_)
    assert np.all(pts @ A_.T + b_ >= -1e-9)  # every point feasible: spacing >= 9 m, inside the bounds
    np.testing.assert_array_equal(D, [[-5.0, 0.0], [-5.0, -5.0]])  # shaker 2 moves up with shaker 1
    c = np.array([3.0, -7.0])
    np.testing.assert_allclose(gradient_from(pts @ c, D), c, rtol=1e-12)
    # on x0 + x1 = 2 and x1 = 0, x1 moves up only with x0 moving down (the sum is kept)
    pts, D = fd_points(np.array([2.0, 0.0]), np.array([0.1, 0.1]), A, B)
    np.testing.assert_array_equal(D, [[-0.1, 0.0], [-0.1, 0.1]])
    with pytest.raises(ValueError, match="pinned"):  # a feasible set of one point: no room at all
        fd_points(np.array([0.0]), np.array([0.1]), np.array([[1.0], [-1.0]]), np.zeros(2))


def test_infeasible_start():
    with pytest.raises(InfeasibleStart, match="linear constraint 2 violated by 1"):
        solve(quad([0, 0]), [1.5, 1.5], A, B, fd_step=1e-3)


OPT = 'name = "short"' + SHORT_CASE + """[optimize]
{extra}
"""


def opt_file(tmp_path, extra="max_iter = 2\nmax_step_m = 60.0\nmin_spacing_m = 40.0"):
    p = tmp_path / "opt.toml"
    p.write_text(textwrap.dedent(OPT.format(extra=extra)))
    return p


def test_optimize_cli_runs_batches_keeps_spacing_and_records(tmp_path):
    """One short CLI optimisation (local search only): batched calls, D_min kept at every evaluated
    layout (finite-difference points included), and a complete record."""
    from wormti.io.results import open_optimization
    from wormti.placement.problem import load_problem

    out = tmp_path / "o.h5"
    res = CliRunner().invoke(cli, ["optimize", str(opt_file(tmp_path)), "-o", str(out), "--json", "--no-global"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    for key in ("start_m", "final_m", "start_delta_wob_n", "final_delta_wob_n", "iterations", "rejected_steps",
                "engine_evaluations", "elapsed_s"):
        assert key in s
    assert s["final_delta_wob_n"] >= s["start_delta_wob_n"]
    tables, attrs, runs = open_optimization(out)
    assert tables["iterate_positions_m"].shape[1] == 3 and runs.n_instances == 3
    np.testing.assert_allclose(tables["iterate_positions_m"][0], [150, 260, 400])
    # each call is one engine batch: n+1 gradient points or the line-search candidates
    prob = load_problem(opt_file(tmp_path))
    sizes = np.bincount(tables["evaluation_call"])
    assert set(sizes[sizes > 0]) <= {prob.n + 1, 5} and s["engine_calls"] == len(sizes[sizes > 0])
    A_, b_ = prob.linear()
    for x in tables["evaluation_positions_m"]:
        assert np.all(np.diff(x) >= 40.0 - 1e-9)  # never closer than D_min
        assert np.all(A_ @ x + b_ >= -1e-9)
    for x in tables["iterate_positions_m"]:
        assert np.all(np.diff(x) >= 40.0 - 1e-9)
    assert s["iterations"] == int(np.sum(tables["iterate_step"] > 0))


@pytest.mark.parametrize("extra, fragment", [
    ("start_m = [150.0, 170.0, 400.0]\nmin_spacing_m = 40.0", "nearest feasible start_m = [130.0, 170.0, 400.0]"),
    ("start_m = [50.0, 100.0, 150.0, 200.0, 250.0, 300.0]\nmin_spacing_m = 100.0", "use fewer shakers"),
    ("min_spacing_m = 3.0", "below the shaker length"),
    ("fd_step_m = 0.0", "fd_step_m must be > 0"),
    ("fd_step_m = 1.0", "below the node spacing"),
    ("bogus = 1", "unknown key optimize.bogus"),
    ('start_m = "150,260,400"', "optimize.start_m: expected a list of positions"),
    ('min_spacing_m = "40"', "optimize.min_spacing_m: expected a number, got '40' (write numbers without quotes)"),
    ("max_iter = 2.5", "optimize.max_iter: expected an integer"),
    ("[optimize.global_start]\nn = 4\nsize = 2", "unknown key optimize.global_start.size"),
])
def test_bad_optimisation_input(tmp_path, extra, fragment):
    res = CliRunner().invoke(cli, ["optimize", str(opt_file(tmp_path, extra)), "-o", str(tmp_path / "o.h5")])
    assert res.exit_code == 2, res.output
    assert fragment in res.stderr and len(res.stderr.strip().splitlines()) == 1  # one line, no traceback
    assert not (tmp_path / "o.h5").exists()


def test_paper_optimisation_file_loads():
    from wormti.placement.problem import load_problem

    prob = load_problem("wormti_paper/data/optimize_well_4200.toml")
    np.testing.assert_array_equal(prob.start_m, [1740, 2945, 3700])
    assert prob.limits.min_spacing_m == 9.0
    assert np.isclose(prob.limits.max_fluctuation_n, 0.3 * prob.limits.max_tension_n)


def test_start_from_a_sweep_store(tmp_path):
    """A spacing sweep feeds the optimiser: its best feasible layouts become extra starting points."""
    from wormti.placement.problem import load_problem
    from wormti.placement.record import starts_from_store

    sweep = tmp_path / "sp.toml"
    sweep.write_text('name = "sp"' + SHORT_CASE + textwrap.dedent('''
        [[grid]]
        key = "tools.shaker_spacing_m"
        values = [60.0, 120.0]
        bit_nearest_m = 450.0
        count = 3
    '''))
    store = tmp_path / "sp.h5"
    r = CliRunner().invoke(cli, ["sweep", str(sweep), "-o", str(store)])
    assert r.exit_code == 0, r.output
    prob = load_problem(opt_file(tmp_path, "max_iter = 1\nmax_step_m = 30.0\nmin_spacing_m = 40.0"))
    starts = starts_from_store(store, prob)
    assert starts.shape == (2, 3)
    assert {tuple(s) for s in starts} == {(210.0, 330.0, 450.0), (330.0, 390.0, 450.0)}
    out = tmp_path / "o.h5"
    res = CliRunner().invoke(cli, ["optimize", str(opt_file(tmp_path, "max_iter = 1\nmax_step_m = 30.0\n"
                                                            "min_spacing_m = 40.0")),
                                   "-o", str(out), "--start-from", str(store), "--no-global", "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    assert s["global_searches"] == 2 and s["best_delta_wob_n"] >= s["final_delta_wob_n"]


def test_store_starts_judge_the_tension_on_the_window(tmp_path, monkeypatch):
    """A stored layout is filtered on the window's max tension, as the evaluator judges the search's points: a
    start-up peak above the limit before the window does not drop it (was: the whole run's maximum)."""
    from types import SimpleNamespace

    import wormti.io.results as results
    from wormti.placement.problem import load_problem
    from wormti.placement.record import starts_from_store

    prob = load_problem(opt_file(tmp_path, "max_iter = 1\nmin_spacing_m = 40.0"))
    t_max = prob.limits.max_tension_n
    positions = np.array([[210.0, 330.0, 450.0], [330.0, 390.0, 450.0], [150.0, 270.0, 450.0]])
    data = {"is_baseline": np.zeros(3, int), "n_shakers": np.full(3, 3), "delta_wob_n": np.array([3.0, 2.0, 1.0]),
            "shaker_positions_m": positions, "max_tension_fluctuation_n": np.zeros(3),
            "max_tension_string_n": np.array([1.5, 0.5, 0.5]) * t_max,  # the first peaks above before the window
            "max_tension_string_eval_n": np.array([0.9, 0.5, 1.2]) * t_max}  # the third exceeds it in the window
    monkeypatch.setattr(results, "open_results", lambda path: SimpleNamespace(data=data))
    np.testing.assert_array_equal(starts_from_store("store.h5", prob), positions[:2])
    # a format-1 store has no window tension (NaN as it opens): the whole run's then
    data["max_tension_string_eval_n"] = np.full(3, np.nan)
    np.testing.assert_array_equal(starts_from_store("store.h5", prob), positions[1:])


def test_nearest_feasible_stays_within_the_bounds():
    """Pushing shakers apart must not leave the bounds when a feasible layout exists (was: [-12, -3, 6])."""
    from types import SimpleNamespace

    from wormti.placement.problem import Problem

    prob = Problem.__new__(Problem)
    object.__setattr__(prob, "start_m", np.zeros(3))
    object.__setattr__(prob, "limits", SimpleNamespace(bounds_m=((4.5, 4195.5),) * 3, min_spacing_m=9.0))
    x = prob.nearest_feasible([4.5, 5.0, 6.0])
    A, b = prob.linear()
    assert np.all(A @ x + b >= -1e-9), x
    np.testing.assert_allclose(x, [4.5, 13.5, 22.5])
    y = prob.nearest_feasible([4190.0, 4195.0, 4195.5])
    assert np.all(A @ y + b >= -1e-9), y
    np.testing.assert_allclose(y, [4177.5, 4186.5, 4195.5])


def test_global_start_population_is_one_batch_and_recorded(tmp_path):
    """The Latin-hypercube start: P feasible-by-construction layouts in one engine call, the best feasible
    `best` of them searched from, every candidate stored with its own objective and feasibility."""
    from wormti.placement.problem import load_problem
    from wormti.placement.record import optimise, outcome_tables

    prob = load_problem(opt_file(tmp_path, "max_iter = 1\nmax_step_m = 60.0\nmin_spacing_m = 40.0\n"
                                           "[optimize.global_start]\nn = 6\nbest = 1\nseed = 3"))
    out = optimise(prob)
    assert out.population.shape == (6, 3)
    lo, hi = prob.lower_upper_m()
    A_, b_ = prob.linear()
    for x in out.population:
        assert np.all(A_ @ x + b_ >= -1e-9) and np.all(x >= lo - 1e-9) and np.all(x <= hi + 1e-9)
    # the population is evaluated in one call, right after the local search
    calls = np.array([r["call"] for r in out.evaluator.records])
    first_global = out.local.calls
    assert np.sum(calls == first_global) == 6
    assert len(out.globals_) == min(1, int(out.population_feasible.sum()))
    if out.globals_:  # it starts from the best feasible candidate
        f_ok = np.where(out.population_feasible, out.population_f, np.inf)
        np.testing.assert_array_equal(out.globals_[0].history[0].x, out.population[np.argmin(f_ok)])
    t = outcome_tables(out)
    np.testing.assert_array_equal(t["candidate_delta_wob_n"][1], -out.population_f)
    assert np.all(np.isfinite(t["candidate_delta_wob_n"][1]))
    np.testing.assert_array_equal(t["candidate_feasible"][1], out.population_feasible)


@SHORT_RUN
def test_interrupted_optimisation_resumes_from_its_journal(tmp_path):
    """Ctrl-C after the third engine call keeps the finished calls in the journal; the rerun replays them
    (no engine run), goes on live, and writes the record an uninterrupted run writes."""
    from wormti.io.results import open_optimization
    from wormti.placement.journal import journal_path
    from wormti.placement.problem import load_problem
    from wormti.placement.record import optimise_and_record

    prob = load_problem(opt_file(tmp_path))
    full = tmp_path / "full.h5"
    _, s_full = optimise_and_record(prob, full, {})
    assert not journal_path(full).exists()  # removed once the record is written

    out = tmp_path / "cut.h5"

    def stop_after_3(calls, points, best):
        if calls == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        optimise_and_record(prob, out, {}, on_call=stop_after_3)
    assert not out.exists()
    lines = journal_path(out).read_text().splitlines()
    assert len(lines) == 1 + 3  # the key, then one line per finished call
    _, s_cut = optimise_and_record(prob, out, {})
    assert s_cut["replayed_calls"] == 3 and s_cut["engine_calls"] == s_full["engine_calls"]
    assert not journal_path(out).exists()
    a, b = open_optimization(full)[0], open_optimization(out)[0]
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)  # deterministic engine: bit-identical
    for k in ("final_m", "final_delta_wob_n", "iterations", "reason"):
        assert s_cut[k] == s_full[k]


def test_journal_is_cut_where_the_run_differs(tmp_path):
    from wormti.placement.journal import Journal

    j = Journal(tmp_path / "j", "k1")
    X = np.array([[1.0, 2.0], [3.0, 4.0]])
    for c in range(3):
        j.append({"x": (X + c).tolist(), "v": c})
    with open(tmp_path / "j", "a") as fh:
        fh.write('{"x": [[1.0')  # a line torn by the interruption
    j = Journal(tmp_path / "j", "k1")
    assert len(j.calls) == 3 and j.replay(0, X)["v"] == 0 and j.replay(1, X + 1)["v"] == 1
    assert j.replay(2, X + 0.5) is None and len(j.calls) == 2  # differs: cut there, and go on live
    assert len(Journal(tmp_path / "j", "k1").calls) == 2
    assert Journal(tmp_path / "j", "another case").calls == []  # another key is not replayed


def test_placement_summary_lines():
    """The printed summary: the global line only after a global start, replayed calls named, lengths in the
    display unit."""
    from types import SimpleNamespace

    from wormti.placement.record import Placement

    s = {"start_m": [150.0, 260.0, 400.0], "start_delta_wob_n": 16e3, "final_m": [152.4, 229.0, 399.0],
         "final_delta_wob_n": 19.4e3, "iterations": 1, "rejected_steps": 2, "reason": "iteration limit",
         "best_m": [152.4, 229.0, 399.0], "best_delta_wob_n": 19.4e3, "global_start_improved": False,
         "global_searches": 0, "engine_calls": 5, "replayed_calls": 0, "elapsed_s": 1.3}
    p = Placement(SimpleNamespace(evaluator=SimpleNamespace(records=[0] * 22)), s, "o.h5")
    assert p.lines() == [("start", "[150, 260, 400] m   delta WOB 16.0 kN"),
                         ("local", "[152, 229, 399] m   delta WOB 19.4 kN   (1 move, 2 rejected steps, "
                                   "iteration limit)"),
                         ("engine", "5 batched calls, 22 evaluations, 1.3 s"), ("output", "o.h5")]
    p = Placement(p.outcome, {**s, "global_searches": 2, "replayed_calls": 3}, "o.h5")
    labels = dict(p.lines("field"))
    assert labels["global"] == "[500, 751, 1309] ft   delta WOB 4.4 klbf   (not better than the local search)"
    assert labels["engine"].startswith("5 batched calls (3 replayed from an interrupted run), 22 evaluations")
    assert p.to_json()["output"] == "o.h5" and p.to_json()["engine_calls"] == 5
