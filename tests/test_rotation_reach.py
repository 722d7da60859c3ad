"""The reach with rotation in the dynamics (engineering.md §18): a case's `[rotation]` reaches the dynamic runs of
the reach search (`wormti reach` takes the rotation keys), and the printout and the plan say so."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner
from helpers import REACH_LATERAL

from wormti.limits import ReachRequest, case_at_depth, grids_at, plan_text
from wormti.limits.reach import reach
from wormti.model.casefile import load_case
from wormti_cli.main import cli

ROCKING = ['rotation.top="rocking"', "rotation.rocking_period_s=1"]
NO_TOOLS = ['tools.arrangement="none"', "tools.shaker_positions_m=[]"]
LATERAL = [s for s in REACH_LATERAL if not s.startswith("tools.")] + ["numerics.duration_s=2",
                                                                      "numerics.settle_s=0.7"]
"""The reach tests' short lateral (20 m nodes, 2 ms steps) without its tools, 2 s runs: turning batches run on the
NumPy reference for now."""
WOB = 20e3
"""A target well above the lateral's 5 kN, so that the ceiling D0 (W0 = 0) lies far enough beyond the reach without
tools (1408 m) that the rocking reach is not capped by it."""
REQ = ReachRequest(wob_target_n=WOB, start_m=800, stop_m=6000)


def rocking_lateral(amplitude_deg, *sets):
    case, _ = load_case(None, [*LATERAL, *NO_TOOLS, *ROCKING, f"rotation.rocking_amplitude_deg={amplitude_deg}",
                               *sets])
    return case


def test_rotation_survives_the_trip_and_the_extension_to_a_bit_depth():
    with_tools, _ = load_case(None, [*REACH_LATERAL, *ROCKING, "rotation.rocking_amplitude_deg=45"])
    for case in (rocking_lateral(45), with_tools):
        for depth in (1000.0, 1500.0, 3200.0):  # tripped, at TD, extended
            c = case_at_depth(case, depth)
            assert c.rotation == case.rotation and c.rotation.active
            cs, _ = grids_at([case], [depth], None, tools=True)  # the candidates' cases of the dynamic search
            assert cs[0].rotation == case.rotation


def test_reach_with_zero_rocking_is_the_reach_without_tools():
    """At amplitude 0 no node sticks in the steady sliding start, so the rocking runs are the fixed-top runs
    (engineering.md §18) and the dynamic reach is the sliding march's within the tolerance; the result reports the
    rotation and that the dynamic runs had the rotation alone."""
    res = reach(rocking_lateral(0.0), REQ, engine="reference")
    assert abs(res.gain_m[0]) <= 20.0 and res.limited_by_with == ("hook_load",)
    s = res.summary()
    assert s["rotation"] == {"active": True, "top": "rocking", "bit": "free", "rocking_amplitude_deg": 0.0,
                             "rocking_period_s": 1.0, "start_s": 0.0, "ramp_s": 0.0}
    assert s["dynamic_runs"] == "rotation"
    text = res.lines()
    assert text[1] == ("rotation      rocking +-0 deg every 1 s (bit free): in the dynamic runs (with rocking); "
                       "the march without tools does not turn")
    assert text[3].startswith("with rocking  ")


def test_cli_reach_with_rocking_goes_further(tmp_path):
    """+-20 deg frees the upper string: the reach with rocking lies beyond the reach without tools by more than the
    tolerance (1408 -> 1539 m), still below the ceiling D0."""
    sets = [a for s in [*LATERAL, *NO_TOOLS, *ROCKING, "rotation.rocking_amplitude_deg=20"] for a in ("--set", s)]
    out = tmp_path / "r.json"
    res = CliRunner().invoke(cli, ["reach", *sets, "--wob-target", "20 kN", "--depths", "800:6000", "--engine",
                                   "reference", "--json", "-o", str(out)])
    assert res.exit_code == 0, res.output
    j = json.loads(res.stdout)
    assert j["gain_m"] > 100.0 and not j["capped"]
    assert j["rotation"]["rocking_amplitude_deg"] == 20.0 and j["dynamic_runs"] == "rotation"
    assert json.loads(out.read_text())["rotation"]["top"] == "rocking"


def test_dry_run_and_no_tools_state_the_rotation():
    case = rocking_lateral(20.0)
    plan = plan_text([case], REQ)
    assert any(line.startswith("tools      up to") for line in plan)
    rot = [line for line in plan if line.startswith("rotation")]
    assert len(rot) == 1 and "rocking +-20 deg every 1 s (bit free): in every dynamic run (no tools" in rot[0]
    assert "do not turn" in rot[0]
    off = plan_text([case], REQ, tools=False)
    assert "--no-tools: the reach with rotation is not searched" in " ".join(off) and "unused (--no-tools)" in off[-1]
    res = reach(case, REQ, tools=False)  # the march only: no engine run
    assert not res.tools_searched and np.isnan(res.reach_with_tools_m[0]) and res.batches == 0
    assert "not used (the dynamic reach was not searched: --no-tools)" in res.lines()[1]
    sets = [a for s in [*REACH_LATERAL, *ROCKING, "rotation.rocking_amplitude_deg=20"] for a in ("--set", s)]
    cli_plan = CliRunner().invoke(cli, ["reach", *sets, "--wob-target", "5000", "--depths", "800:6000",
                                        "--dry-run"])
    assert cli_plan.exit_code == 0 and "rotation   rocking +-20 deg" in cli_plan.stdout
    assert "in every dynamic run (with the tools)" in cli_plan.stdout


def test_fixed_top_reach_prints_no_rotation():
    case, _ = load_case(None, REACH_LATERAL)
    assert not any(line.startswith("rotation") for line in plan_text([case], REQ))
    res = reach(case, REQ, tools=False)
    assert "rotation" not in res.summary() and not any(line.startswith("rotation") for line in res.lines())
