"""Shaker placement with rotation in the dynamics (engineering.md §18): a rocking base case, and the rocking
amplitude as a variable of the search (`[optimize] rocking_amplitude_deg = [low, high]`)."""

from __future__ import annotations

import json
import textwrap
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import SHORT_CASE

from wormti.io.results import open_optimization
from wormti.numerics.batch import tools_off
from wormti.placement.problem import PlacementError, load_problem
from wormti.placement.record import Placement, latin_layouts, optimise, outcome_summary
from wormti_cli.main import cli

ROCKING_CASE = SHORT_CASE + """"numerics.node_spacing_m" = 10.0
"rotation.top" = "{top}"
{amplitude}
"""
"""The short case of tests/test_optimize.py, rocking: at +-5 deg (period 0.45 s, two periods in the window) the
top part of the 500 m string turns and its tools-off WOB rises from 20 kN (fixed top) to about 31 kN; at 20 deg
to about 47 kN, nearly the whole string sliding free."""
ROCKING = '"rotation.rocking_amplitude_deg" = 5.0\n"rotation.rocking_period_s" = 0.45'
SEARCH = "max_iter = 1\nmax_step_m = 60.0\nmin_spacing_m = 40.0"


def opt_file(tmp_path, extra="", top="rocking", amplitude=ROCKING, name="opt.toml"):
    p = tmp_path / name
    p.write_text('name = "rocking"' + textwrap.dedent(ROCKING_CASE.format(top=top, amplitude=amplitude))
                 + f"[optimize]\n{SEARCH}\n{extra}\n")
    return p


def test_baseline_turns_and_keeps_the_mud_that_drags_the_rotation(tmp_path):
    prob = load_problem(opt_file(tmp_path, "rocking_amplitude_deg = [2.0, 20.0]"))
    case = replace(prob.case, fluid=replace(prob.case.fluid, plastic_viscosity_pa_s=0.05))
    off = tools_off(case)
    assert not off.tools.active and off.rotation == case.rotation
    assert off.fluid.plastic_viscosity_pa_s == 0.05  # the Couette drag of the turning string is the case's
    fixed = replace(case, rotation=replace(case.rotation, top="fixed", rocking_amplitude_deg=None,
                                           rocking_period_s=None))
    assert tools_off(fixed).fluid.plastic_viscosity_pa_s != 0.05  # not turning: the pulse-only key is reset


def test_rocking_case_optimises_on_turning_runs_and_bounds_a_a_fix_the_amplitude(tmp_path):
    """A rocking base case: every layout and the tools-off baseline rock (the baseline's WOB is the rocking one,
    well above the fixed top's 20 kN); bounds [a, a] on the case's amplitude a are the fixed-amplitude search, point
    for point."""
    prob = load_problem(opt_file(tmp_path))
    assert prob.amplitude is None and prob.n_vars == 3
    out = optimise(prob)
    assert out.local.calls >= 2 and out.local.f < out.local.history[0].f + 1e-9
    assert out.evaluator.baseline_wob_mean_n > 25e3  # fixed top, tools off: 20 kN (the steady start's WOB)
    s = outcome_summary(out, 0.0)
    assert s["rotation"]["top"] == "rocking" and s["rocking_amplitude_bounds_deg"] is None
    assert s["start_rocking_amplitude_deg"] == s["best_rocking_amplitude_deg"] == 5.0
    lines = dict(Placement(out, s, "o.h5").lines())
    assert lines["rotation"].startswith("rocking +-5 deg every 0.45 s (bit free)")
    assert lines["start"].startswith("[150, 260, 400] m, rocking +-5 deg   delta WOB")

    same = load_problem(opt_file(tmp_path, "rocking_amplitude_deg = [5.0, 5.0]", name="aa.toml"))
    assert same.amplitude is None
    out_aa = optimise(same)
    assert out_aa.evaluator.baseline_wob_mean_n == out.evaluator.baseline_wob_mean_n
    np.testing.assert_array_equal(out_aa.local.x, out.local.x)
    assert out_aa.local.f == out.local.f
    assert [r["x"].tolist() for r in out_aa.evaluator.records] == [r["x"].tolist() for r in out.evaluator.records]


def test_rocking_amplitude_variable_stays_in_its_bounds_and_moves_the_objective(tmp_path):
    """The amplitude as a variable: the search moves it up (more rocking frees more of the string: the WOB rises)
    within [2, 20] deg, the objective improves, and the record and summary carry it."""
    out = tmp_path / "o.h5"
    res = CliRunner().invoke(cli, ["optimize", str(opt_file(tmp_path, "rocking_amplitude_deg = [2.0, 20.0]")),
                                   "-o", str(out), "--json", "--no-global"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    assert s["rocking_amplitude_bounds_deg"] == [2.0, 20.0] and s["start_rocking_amplitude_deg"] == 5.0
    assert 5.0 < s["best_rocking_amplitude_deg"] <= 20.0
    assert s["final_delta_wob_n"] > s["start_delta_wob_n"] + 1e3
    assert len(s["final_m"]) == 3
    tables, _, runs = open_optimization(out)
    amps = tables["evaluation_rocking_amplitude_deg"]
    assert np.all((amps >= 2.0 - 1e-9) & (amps <= 20.0 + 1e-9)) and np.ptp(amps) > 0
    assert tables["evaluation_positions_m"].shape == (len(amps), 3)
    assert tables["iterate_rocking_amplitude_deg"][0] == pytest.approx(5.0)
    assert tables["iterate_gradient_n_per_deg"][0] > 0  # the WOB rises with the amplitude here
    # the start and best layouts rerun at their own amplitudes, each with its own tools-off baseline
    assert runs.n_instances == 4


def test_a_torque_limit_holds_the_amplitude_below_where_it_would_go(tmp_path):
    """The top drive's torque limit as a constraint: free, the amplitude climbs from 5 deg to about 9 deg in the
    one iteration, the window's peak surface torque from 641 to about 800 N m; limited to 700 N m (a quantity
    string), the accepted point keeps to the limit as the run measures it (the linearised step lands short of it:
    676 N m observed) with the amplitude still above its start, and the record and summary carry the limit and
    every evaluation's peak torque."""
    out = tmp_path / "o.h5"
    res = CliRunner().invoke(cli, ["optimize", str(opt_file(tmp_path, 'rocking_amplitude_deg = [2.0, 20.0]\n'
                                                                      'max_surface_torque_n_m = "0.7 kN*m"')),
                                   "-o", str(out), "--json", "--no-global"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    assert s["max_surface_torque_limit_n_m"] == pytest.approx(700.0) and s["max_toolface_excursion_limit_deg"] is None
    assert 5.0 < s["final_rocking_amplitude_deg"] < 8.0  # free: ~9 deg (tests/test_rotation_optimize.py above)
    tables, _, _ = open_optimization(out)
    torque, amps = tables["evaluation_surface_torque_max_n_m"], tables["evaluation_rocking_amplitude_deg"]
    final = np.isclose(amps, s["final_rocking_amplitude_deg"]) & np.all(
        np.isclose(tables["evaluation_positions_m"], s["final_m"]), axis=1)
    assert final.any() and np.all(torque[final] <= 700.0)
    assert torque[0] == pytest.approx(641.0, rel=0.02) and torque.max() > 700.0  # a candidate beyond was refused
    assert tables["iterate_surface_torque_slack_n_m"][0] == pytest.approx(700.0 - torque[0])
    from types import SimpleNamespace

    lines = dict(Placement(SimpleNamespace(evaluator=SimpleNamespace(records=[0] * 9)), s, str(out)).lines())
    assert lines["limits"] == "at most peak surface torque 0.7 kN m over the window"


@pytest.mark.parametrize("extra, top, amplitude, fragment", [
    ("max_surface_torque_n_m = 5000.0", "fixed", "", "optimize.max_surface_torque_n_m limits a turning run"),
    ("max_toolface_excursion_deg = -1.0", "rocking", ROCKING, "optimize.max_toolface_excursion_deg (-1) must be > 0"),
    ('max_surface_torque_n_m = "5 kN"', "rocking", ROCKING, "max_surface_torque_n_m"),
])
def test_bad_turning_limit_one_line(tmp_path, extra, top, amplitude, fragment):
    p = opt_file(tmp_path, extra, top=top, amplitude=amplitude)
    res = CliRunner().invoke(cli, ["optimize", str(p), "-o", str(tmp_path / "o.h5")])
    assert res.exit_code == 2, res.output
    assert fragment in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o.h5").exists()


def test_a_start_beyond_the_torque_limit_is_one_error_naming_it(tmp_path):
    """Found at the first engine call (the start's peak torque is 641 N m, its toolface excursion 0.025 deg): the
    last line names each output beyond its key, in its own unit, with the start's amplitude; exit 2, no record."""
    p = opt_file(tmp_path, "max_surface_torque_n_m = 500.0\nmax_toolface_excursion_deg = 0.01")
    res = CliRunner().invoke(cli, ["optimize", str(p), "-o", str(tmp_path / "o.h5")])
    assert res.exit_code == 2, res.output
    last = res.stderr.strip().splitlines()[-1].split("\r")[-1].strip()
    assert last.startswith("error: infeasible start [150, 260, 400] m, rocking +-5 deg: its surface_torque_max_n_m 64")
    assert "N m exceeds optimize.max_surface_torque_n_m = 500 N m; its toolface_excursion_deg 0.02" in last
    assert last.endswith("deg exceeds optimize.max_toolface_excursion_deg = 0.01 deg")
    assert not (tmp_path / "o.h5").exists()


def test_global_start_draws_the_amplitude_within_its_bounds(tmp_path):
    prob = load_problem(opt_file(tmp_path, "rocking_amplitude_deg = [2.0, 20.0]"))
    pts = latin_layouts(prob, 8, 1)
    assert pts.shape == (8, 4)
    amps = prob.amplitude_deg(pts)
    assert np.all((amps >= 2.0) & (amps <= 20.0)) and len(set(np.round(amps, 6))) == 8
    A, b = prob.linear()
    assert np.all(pts @ A.T + b >= -1e-9)


@pytest.mark.parametrize("extra, top, amplitude, fragment", [
    ("rocking_amplitude_deg = [90.0, 1080.0]", "fixed", "", 'needs a rocking base case: set rotation.top = "rocking"'),
    ("rocking_amplitude_deg = [20.0, 2.0]", "rocking", ROCKING, "expected [low, high] with 0 <= low <= high"),
    ("rocking_amplitude_deg = [-5.0, 20.0]", "rocking", ROCKING, "expected [low, high] with 0 <= low <= high"),
    ("rocking_amplitude_deg = 90.0", "rocking", ROCKING, "optimize.rocking_amplitude_deg: expected bounds [low, high]"),
    ('rocking_amplitude_deg = ["90", 180.0]', "rocking", ROCKING, "expected bounds [low, high] in degrees"),
    ("rocking_amplitude_deg = [10.0, 20.0]", "rocking", ROCKING, "rotation.rocking_amplitude_deg (5 deg) lies outside"),
    ("rocking_amplitude_deg = [2.0, 20.0]\nrocking_fd_step_deg = 30.0", "rocking", ROCKING,
     "rocking_fd_step_deg (30 deg) must be > 0 and at most the bounds' width (18 deg)"),
    ("rocking_fd_step_deg = 3.0", "rocking", ROCKING, "rocking_fd_step_deg is given without"),
])
def test_bad_rocking_input_one_line(tmp_path, extra, top, amplitude, fragment):
    p = opt_file(tmp_path, extra, top=top, amplitude=amplitude)
    with pytest.raises(PlacementError):
        load_problem(p)
    res = CliRunner().invoke(cli, ["optimize", str(p), "-o", str(tmp_path / "o.h5")])
    assert res.exit_code == 2, res.output
    assert fragment in res.stderr and len(res.stderr.strip().splitlines()) == 1  # one line, no traceback
    assert not (tmp_path / "o.h5").exists()


def test_placement_lines_report_the_amplitude_variable():
    from types import SimpleNamespace

    s = {"start_m": [150.0, 260.0, 400.0], "start_delta_wob_n": 11e3, "final_m": [150.0, 274.0, 420.0],
         "final_delta_wob_n": 16e3, "iterations": 1, "rejected_steps": 0, "reason": "iteration limit",
         "best_m": [150.0, 274.0, 420.0], "best_delta_wob_n": 16e3, "global_start_improved": False,
         "global_searches": 0, "engine_calls": 3, "replayed_calls": 0, "elapsed_s": 1.0,
         "rotation": {"active": True, "top": "rocking", "bit": "free", "rocking_amplitude_deg": 5.0,
                      "rocking_period_s": 0.45, "start_s": 0.0, "ramp_s": 0.0},
         "start_rocking_amplitude_deg": 5.0, "final_rocking_amplitude_deg": 14.8, "best_rocking_amplitude_deg": 14.8,
         "rocking_amplitude_bounds_deg": [2.0, 20.0]}
    lines = dict(Placement(SimpleNamespace(evaluator=SimpleNamespace(records=[0] * 15)), s, "o.h5").lines())
    assert lines["rotation"] == ("rocking +-5 deg every 0.45 s (bit free); the amplitude a variable in [2, 20] deg; "
                                 "delta WOB over the base case without tools (rocking at the start amplitude)")
    assert lines["local"].startswith("[150, 274, 420] m, rocking +-15 deg   delta WOB 16.0 kN")
