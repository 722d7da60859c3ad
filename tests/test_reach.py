"""Reach without and with tools (engineering.md §14): wormti.limits.reach and `wormti reach`."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import COARSE, SHORT_RUN
from helpers import REACH_LATERAL as LATERAL
from helpers import REACH_WOB as WOB

from wormti.errors import InputError
from wormti.limits import (
    ReachRequest,
    case_at_depth,
    dynamic_reach,
    friction_draws,
    quasi_static_reach,
    with_friction,
)
from wormti.limits.reach import reach
from wormti.model.casefile import load_case
from wormti.numerics.loadcases import hook_load_table
from wormti_cli.main import cli


def lateral(*sets):
    case, _ = load_case(None, [*LATERAL, *sets])
    return case


def sliding_hook(case, depth, wob):
    c = dataclasses.replace(case, drilling=dataclasses.replace(case.drilling, initial_wob_n=wob))
    return float(hook_load_table(c, ("sliding",), (None,), [depth]).hook_load_n[0])


@pytest.mark.parametrize("h_min", [0.0, 20e3])
def test_quasi_static_reach_brackets_the_td_hook_load(h_min):
    """Without mud drag the sliding march is the T&D sliding load case: its hook load at the reach -+ one node
    spacing is just above / just below the minimum."""
    case = lateral("fluid.drag_n_s_m2=0", "well.td_m=6000")  # T&D trips the string up from TD
    req = ReachRequest(wob_target_n=WOB, min_hook_load_n=h_min, start_m=800, stop_m=6000)
    r, lim = quasi_static_reach([case], req)
    assert lim == ("hook_load",)
    h = case.numerics.node_spacing_m
    assert sliding_hook(case, r[0] - h, WOB) >= h_min > sliding_hook(case, r[0] + h, WOB)


def test_quasi_static_reach_search_range_and_yield():
    case = lateral()
    r, lim = quasi_static_reach([case], ReachRequest(wob_target_n=WOB, start_m=800, stop_m=1200))
    assert lim == ("search_range",) and r[0] == 1200
    r, lim = quasi_static_reach([case], ReachRequest(wob_target_n=WOB, min_hook_load_n=1e9, start_m=800,
                                                     stop_m=2000))
    assert np.isnan(r[0])
    r_ok, _ = quasi_static_reach([case], ReachRequest(wob_target_n=WOB, start_m=800, stop_m=6000))
    sec = dataclasses.replace(case.string.sections[0], yield_strength_pa=2.18e7)  # ~74 kN pipe-body yield
    weak = dataclasses.replace(case, string=dataclasses.replace(case.string, sections=(sec,)))
    r, lim = quasi_static_reach([weak], ReachRequest(wob_target_n=WOB, start_m=800, stop_m=6000))
    assert lim == ("yield",) and 800 < r[0] < r_ok[0]


def test_case_at_depth_keeps_the_tools_above_the_bit():
    case = lateral()
    for d in (1000.0, 1500.0, 3200.0):
        c = case_at_depth(case, d)
        assert c.length_m == d
        assert sorted(d - x for x in c.tools.shaker_positions_m) == [150.0, 400.0]
        assert not case_at_depth(case, d, tools=False).tools.active
    with pytest.raises(InputError, match="too shallow"):
        case_at_depth(case, 300.0)
    survey, _ = load_case("sweeps/cases/survey_example.toml")
    last = float(survey.well.survey.md_m[-1])
    with pytest.raises(InputError, match="last station"):
        case_at_depth(survey, last + 100)


@COARSE
def test_dynamic_reach_with_silent_tools_is_the_quasi_static_reach():
    """Steady sliding is the sliding march: with the tools at zero amplitude the dynamic search finds the
    reach without tools within the tolerance."""
    case = lateral("tools.pressure_amplitude_pa=0")
    req = ReachRequest(wob_target_n=WOB, start_m=800, stop_m=6000)
    r0, _ = quasi_static_reach([case], req)
    r1, lim, capped, steps = dynamic_reach([case], req, r0, engine="reference")
    assert abs(r1[0] - r0[0]) <= case.numerics.node_spacing_m
    assert lim == ("hook_load",) and not capped[0]
    assert len(steps) <= req.max_steps


@SHORT_RUN
@COARSE
def test_dynamic_reach_grows_with_the_tool_amplitude():
    req = ReachRequest(wob_target_n=WOB, start_m=800, stop_m=6000)
    out = []
    for amp in (0.0, 1e6, 3e6):
        res = reach(lateral(f"tools.pressure_amplitude_pa={amp}"), req, engine="reference")
        out.append(res.reach_with_tools_m[0])
    tol = lateral().numerics.node_spacing_m
    assert out[1] >= out[0] - tol and out[2] >= out[1] - tol
    assert out[2] > out[0] + tol


@SHORT_RUN
@COARSE
def test_one_batch_per_search_step():
    res = reach(lateral(), ReachRequest(wob_target_n=WOB, start_m=800, stop_m=6000), engine="reference")
    assert all(len(s["batches"]) == 1 for s in res.steps)
    assert res.batches == len(res.steps) <= 6


def test_monte_carlo_percentiles_reproducible_with_a_seed():
    case = lateral()
    req = ReachRequest(wob_target_n=WOB, start_m=800, stop_m=8000)
    a = friction_draws(case, 6, 0.25, 0.05, seed=3)
    b = friction_draws(case, 6, 0.25, 0.05, seed=3)
    assert [c.friction for c in a] == [c.friction for c in b]
    assert all(abs(c.friction.static / c.friction.dynamic - 0.35 / 0.25) < 1e-12 for c in a)
    pa = reach(a, req, tools=False).percentiles(2500.0)
    pb = reach(b, req, tools=False).percentiles(2500.0)
    assert pa["without_tools"] == pb["without_tools"]
    other = reach(friction_draws(case, 6, 0.25, 0.05, seed=4), req, tools=False).percentiles()
    assert other["without_tools"] != pa["without_tools"]
    assert 0.0 <= pa["p_reach_planned_td_without_tools"] <= 1.0


def test_cli_reach_json_and_figure(tmp_path):
    sets = [a for s in LATERAL for a in ("--set", s)]
    fig, out = tmp_path / "reach.png", tmp_path / "reach.json"
    res = CliRunner().invoke(cli, ["reach", *sets, "--wob-target", "5 kN", "--depths", "800:6000", "--engine",
                                   "reference", "--json", "--plot", str(fig), "-o", str(out)])
    assert res.exit_code == 0, res.output
    j = json.loads(res.stdout)
    assert {"reach_without_tools_m", "reach_with_tools_m", "gain_m", "limited_by"} <= set(j)
    assert j["gain_m"] == pytest.approx(j["reach_with_tools_m"] - j["reach_without_tools_m"])
    assert fig.stat().st_size > 0 and json.loads(out.read_text())["steps"]


def test_cli_reach_monte_carlo_field_units():
    sets = [a for s in LATERAL for a in ("--set", s)]
    args = ["reach", *sets, "--wob-target", "1.1 klbf", "--depths", "800:8000", "--no-tools", "--friction-mc",
            "5:0.25:0.05", "--seed", "2", "--planned-td", "8000 ft"]
    a = CliRunner().invoke(cli, [*args, "--json"])
    b = CliRunner().invoke(cli, [*args, "--json"])
    assert a.exit_code == 0, a.output
    ja, jb = json.loads(a.stdout), json.loads(b.stdout)
    assert ja["percentiles"] == jb["percentiles"] and len(ja["draw"]["friction_dynamic"]) == 5
    text = CliRunner().invoke(cli, [*args, "--units", "field"])
    assert text.exit_code == 0 and " ft" in text.stdout and "P10 / P50 / P90" in text.stdout


@pytest.mark.parametrize("args, msg", [
    (["--wob-target", "5 m"], "not a force"),
    (["--wob-target", "5000", "--depths", "100"], "START:STOP"),
    (["--wob-target", "5000", "--friction-mc", "3:0.2"], "N:MEAN:STD"),
    (["--wob-target", "5000", "--depths", "800:6000", "-o", "OUT/x.txt"], ".json"),
    (["--wob-target", "0"], "--wob-target"),
])
def test_cli_reach_bad_input_one_line(tmp_path, args, msg):
    sets = [a for s in LATERAL for a in ("--set", s)]
    args = [a.replace("OUT", str(tmp_path)) for a in args]
    res = CliRunner().invoke(cli, ["reach", *sets, *args])
    assert res.exit_code == 2
    assert msg in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not list(tmp_path.rglob("x.txt"))


def test_cli_reach_dry_run_runs_nothing():
    sets = [a for s in LATERAL for a in ("--set", s)]
    res = CliRunner().invoke(cli, ["reach", *sets, "--wob-target", "5000", "--depths", "800:6000", "--dry-run",
                                   "--friction-mc", "8:0.25:0.05"])
    assert res.exit_code == 0 and "32 instances" in res.stdout and "3 x the draws" in res.stdout


def test_cli_reach_friction_list_shares_the_batches():
    sets = [a for s in LATERAL for a in ("--set", s)]
    res = CliRunner().invoke(cli, ["reach", *sets, "--wob-target", "5 kN", "--depths", "800:6000", "--engine",
                                   "reference", "--friction", "0.2", "--friction", "0.3", "--json"])
    assert res.exit_code == 0, res.output
    j = json.loads(res.stdout)
    assert len(j["reach_without_tools_m"]) == 2 and j["reach_without_tools_m"][0] > j["reach_without_tools_m"][1]
    assert j["batches"] >= 1 and len(j["limited_by"]) == 2
    one = CliRunner().invoke(cli, ["reach", *sets, "--wob-target", "5 kN", "--depths", "800:6000", "--no-tools",
                                   "--friction", "0.2", "--json"])
    assert one.exit_code == 0, one.output
    assert json.loads(one.stdout)["reach_without_tools_m"][0] == pytest.approx(j["reach_without_tools_m"][0], abs=1.0)


def test_groups_of_one_node_count_keep_the_spacing():
    from wormti.limits.depth import group_candidates

    case = lateral()
    depths = np.array([900.0, 1000.0, 1700.0, 2000.0, 5000.0])
    groups = group_candidates(depths, case, 0.85)
    assert sorted(np.concatenate([ix for _, ix in groups]).tolist()) == list(range(5))
    for n, ix in groups:
        h = depths[ix] / (n - 1)
        assert np.all(h <= case.numerics.node_spacing_m + 1e-9) and np.all(h >= 0.85 * case.numerics.node_spacing_m)
    assert [n for n, _ in groups] == sorted((n for n, _ in groups), reverse=True)  # deepest first


def test_quasi_static_reach_ends_at_helical_lockup():
    """With helical contact and any push allowed, 300 kN on the bit of the lateral (F_h ~ 223 kN: helical from the
    bit) locks up ~1.4 km of horizontal hole above it (Mitchell's blow-up): the reach is limited by lockup, the T&D
    sliding march finite one node spacing shallower and locked up (-inf) one deeper."""
    strong = "string.sections.0.yield_strength_pa=1e12"  # out of the way: G-105 yields ~180 m before lockup
    case = lateral('friction.buckling_contact="helical"', "fluid.drag_n_s_m2=0", "well.td_m=4000", strong)
    wob = 3e5
    req = ReachRequest(wob_target_n=wob, min_hook_load_n=-1e12, start_m=800, stop_m=4000)
    r, lim = quasi_static_reach([case], req)
    assert lim == ("helical_lockup",)
    h = case.numerics.node_spacing_m
    assert np.isfinite(sliding_hook(case, r[0] - h, wob)) and sliding_hook(case, r[0] + h, wob) == -np.inf
    # with the pipe's own yield the compression running up to lockup (F ~ tan) passes yield first, shallower
    ry, limy = quasi_static_reach([lateral('friction.buckling_contact="helical"', "fluid.drag_n_s_m2=0",
                                           "well.td_m=4000")], req)
    assert limy == ("yield",) and ry[0] < r[0]
    # without the helical contact the same string slides on (friction linear in the contact force)
    r0, lim0 = quasi_static_reach([lateral("fluid.drag_n_s_m2=0", "well.td_m=4000")], req)
    assert lim0 == ("search_range",) and r0[0] > r[0]


@SHORT_RUN
@COARSE
def test_monte_carlo_candidates_of_a_step_share_one_batch():
    """Draws of similar reach: step 1 runs draws x K candidates as one engine launch."""
    cases = [with_friction(lateral(), mu) for mu in (0.25, 0.26)]
    res = reach(cases, ReachRequest(wob_target_n=WOB, start_m=800, stop_m=6000), engine="reference")
    first = res.steps[0]
    assert len(first["batches"]) == 1 and first["instances"] == 2 * 4
    assert np.all(res.reach_with_tools_m >= res.reach_without_tools_m)


def test_cli_says_none_when_not_even_the_first_depth_is_reached():
    """The default case is horizontal from the surface: sliding with 20 klbf needs a push at every depth, so with
    no push allowed there is no reach; the text says 'none' and what to change, not 'nan'."""
    r = CliRunner().invoke(cli, ["reach", "--wob-target", "20 klbf", "--no-tools", "--units", "field"])
    assert r.exit_code == 0, r.output
    assert "without tools none ft" in r.stdout and "nan" not in r.stdout.lower()
    assert "negative --min-hook-load" in r.stdout


@pytest.mark.parametrize("n, tools, scan", [(1, False, 5), (1, True, 5), (2, False, 5), (2, True, 33),
                                            (3, False, 33)])
def test_dry_run_states_the_scan_the_search_runs(monkeypatch, n, tools, scan):
    """--dry-run's scan count is the one the search runs: one row (a draw) or two (two draws, or one draw and its
    ceiling with tools) scan 5 common depths, more rows 33; --dry-run --no-tools plans no search with tools."""
    import importlib
    import re

    search_mod = importlib.import_module("wormti.limits.search")
    reach_mod = importlib.import_module("wormti.limits.reach")
    marched = []
    real = search_mod.sliding_hook_load_n

    def spy(cases, depths, wob, ratio=None):
        marched.append([float(d) for d in depths])
        return real(cases, depths, wob, ratio)

    def no_engine(cases, *args, **kwargs):  # the scan without tools is what is counted: no dynamic runs
        m = len(cases)
        return np.full(m, np.nan), ("",) * m, np.zeros(m, dtype=bool), []

    monkeypatch.setattr(search_mod, "sliding_hook_load_n", spy)
    monkeypatch.setattr(reach_mod, "dynamic_reach", no_engine)
    mus = [0.2 + 0.05 * i for i in range(n)]
    sets = [a for s in LATERAL for a in ("--set", s)]
    args = ["reach", *sets, "--wob-target", "5000", "--depths", "800:6000", "--dry-run",
            *[a for mu in mus for a in ("--friction", str(mu))], *([] if tools else ["--no-tools"])]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    planned = int(re.search(r"a scan of (\d+) depths", res.stdout).group(1))
    assert ("not searched" in res.stdout) == (not tools)
    case = lateral()
    reach([with_friction(case, mu) for mu in mus], ReachRequest(wob_target_n=WOB, start_m=800, stop_m=6000),
          tools=tools)
    # the scan: every row at one common depth per march, from the start to the stop (which no refining march
    # reaches: it probes inside brackets)
    ran = next(k for k, depths in enumerate(marched) if depths[0] == 6000.0) + 1
    assert all(len(d) == n * (2 if tools else 1) and len(set(d)) == 1 for d in marched[:ran])
    assert marched[0][0] == 800.0 and planned == ran == scan


MC_FILE = """[monte_carlo]
n = 4
seed = 2
[monte_carlo.params."friction.dynamic"]
distribution = "normal"
mean = 0.25
std = 0.05
low = 0.01
"""


def test_cli_monte_carlo_file_draws_as_friction_mc(tmp_path):
    """A [monte_carlo] table of mu_d ~ normal truncated at 0.01 draws what --friction-mc N:MEAN:STD does with the
    same seed (the sweep's sampler): the same draws, the same reaches."""
    (tmp_path / "mc.toml").write_text(MC_FILE)
    sets = [a for s in LATERAL for a in ("--set", s)]
    base = ["reach", *sets, "--wob-target", "5 kN", "--depths", "800:6000", "--no-tools", "--json"]
    a = CliRunner().invoke(cli, [*base, "--monte-carlo", str(tmp_path / "mc.toml")])
    b = CliRunner().invoke(cli, [*base, "--friction-mc", "4:0.25:0.05", "--seed", "2"])
    assert a.exit_code == 0 and b.exit_code == 0, a.output + b.output
    ja, jb = json.loads(a.stdout), json.loads(b.stdout)
    assert ja["draw"] == jb["draw"] and ja["percentiles"] == jb["percentiles"] and ja["draws"] == 4


def test_cli_draws_bad_input_one_line(tmp_path):
    sets = [a for s in LATERAL for a in ("--set", s)]
    (tmp_path / "none.toml").write_text('name = "no draws here"\n')
    for args, msg in ((["--friction", "0.2", "--friction-mc", "3:0.2:0.05"], "give one of"),
                      (["--monte-carlo", str(tmp_path / "none.toml")], "no [monte_carlo] table")):
        res = CliRunner().invoke(cli, ["reach", *sets, "--wob-target", "5000", "--depths", "800:6000", *args])
        assert res.exit_code == 2 and msg in res.stderr and len(res.stderr.strip().splitlines()) == 1


def made_result(without, with_, limited, draws, planned_td_m=None, tools=True):
    """A ReachResult of given reaches (no search run)."""
    from wormti.limits import ReachResult

    m = len(without)
    return ReachResult(
        friction_dynamic=np.linspace(0.2, 0.3, m), friction_static=np.linspace(0.3, 0.4, m),
        reach_without_tools_m=np.array(without, dtype=float), reach_with_tools_m=np.array(with_, dtype=float),
        limited_by_without=tuple(limited), limited_by_with=tuple(limited), capped=np.zeros(m, dtype=bool),
        search_range_m=(800.0, 6000.0), tolerance_m=20.0, batches=1, instances=4, elapsed_s=1.0,
        request=ReachRequest(wob_target_n=WOB, planned_td_m=planned_td_m), case_name="c", draws=draws,
        tools_asked=tools, case_has_tools=True)


def test_result_summary_of_monte_carlo_draws():
    """The summary of draws: the P50 of each reach, the most common limit (the first in draw order among equals),
    P(reach >= the planned TD); without the tools searched no entry of the tools; NaN as null in the JSON."""
    res = made_result([1000, 1400, 1200, 1800], [1100, 1500, 1300, 2000], ["yield", "hook_load", "hook_load",
                                                                         "yield"], "monte_carlo", 1250.0)
    s = res.summary()
    assert s["reach_without_tools_m"] == 1300.0 and s["reach_with_tools_m"] == 1400.0 and s["gain_m"] == 100.0
    assert s["limited_by"] == "yield" and s["draws"] == 4 and s["statistic"].startswith("P50")
    assert s["percentiles"]["p_reach_planned_td_without_tools"] == 0.5
    assert s["percentiles"]["p_reach_planned_td_with_tools"] == 0.75
    off = made_result([1000, 1400, 1200], [np.nan] * 3, ["hook_load"] * 3, "monte_carlo", 1250.0, tools=False)
    s = off.summary()
    assert set(s["percentiles"]) == {"without_tools", "planned_td_m", "p_reach_planned_td_without_tools"}
    assert s["gain_m"] is None and "with tools    not searched (--no-tools)" in off.lines()
    full = json.loads(off.to_json(figure="f.png"))
    assert full["reach_with_tools_m"] is None and full["draw"]["gain_m"] == [None] * 3 and full["figure"] == "f.png"
    assert "steps" in full


def test_result_lines_of_a_friction_list_in_field_units():
    res = made_result([1000.0, 800.0], [1200.0, np.nan], ["hook_load", "yield"], "list")
    lines = res.lines("field")
    assert lines[1].split()[:2] == ["mu_d", "without"] and "(ft)" in lines[1]
    assert lines[2].split() == ["0.2", f"{1000 / 0.3048:.0f}", f"{1200 / 0.3048:.0f}", f"{200 / 0.3048:.0f}",
                                "hook_load"]
    assert lines[3].split() == ["0.3", f"{800 / 0.3048:.0f}", "none", "none", "yield"]
    assert res.summary()["limited_by"] == ["hook_load", "yield"]
