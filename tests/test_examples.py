"""The example studies in sweeps/ run as their headers say: every `wormti sweep` / `wormti reach` command written in a
file's header comment is run with --dry-run, and the plan it prints is the one the file describes; every case in
sweeps/cases/ loads and its statics solve."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wormti.model.casefile import load_case
from wormti_cli.main import cli

ROOT = Path(__file__).resolve().parent.parent
SWEEPS = sorted((ROOT / "sweeps").glob("*.toml"))
CASES = sorted((ROOT / "sweeps" / "cases").glob("*.toml"))
OPTIMIZATIONS = sorted((ROOT / "sweeps" / "optimize").glob("*.toml"))

PLANS = {
    # 32 friction draws: each changes the tools-off case too, so each has its own baseline
    "friction_monte_carlo": {"instances": 32, "baselines": 32, "batches": 1,
                             "swept_keys": ["friction.static", "friction.dynamic"]},
    # 4 amplitudes x 4 frequencies share one tools-off case: one baseline
    "amplitude_frequency": {"instances": 16, "baselines": 1, "batches": 1,
                            "swept_keys": ["tools.pressure_amplitude_pa", "tools.frequency_hz"]},
    "spacing": {"instances": 5, "baselines": 1, "batches": 1, "swept_keys": ["tools.shaker_spacing_m"]},
    "reach_well_4200": {"instances": 64, "baselines": 64, "batches": 1, "swept_keys": ["friction.dynamic"]},
    # 8 rocking points, each with the agitators and without them (the tools-off baseline keeps the rocking)
    "rocking_vs_agitator": {"instances": 8, "baselines": 8, "batches": 1,
                            "swept_keys": ["rotation.rocking_amplitude_deg", "rotation.rocking_period_s"]},
    "rocking_horizontal_3000": {"instances": 8, "baselines": 8, "batches": 1,
                                "swept_keys": ["rotation.rocking_amplitude_deg", "rotation.rocking_period_s"]},
}
"""The plan `wormti sweep FILE --dry-run` prints for each example study."""


def header_commands(path: Path) -> list[list[str]]:
    """The `wormti ...` commands in a file's leading comment (a trailing `# ...` dropped, `\\` continues a line),
    each split into its arguments without the leading `wormti`."""
    lines = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        lines.append(line[1:].strip())
    text = re.sub(r"\\\n\s*", " ", "\n".join(lines))
    cmds = [re.split(r"\s{2,}#", ln)[0] for ln in text.splitlines() if ln.startswith("wormti ")]
    return [shlex.split(c)[1:] for c in cmds]


def dry_run(args: list[str], tmp_path: Path, monkeypatch) -> dict:
    """The command run from the repository root with --dry-run --json (any -o redirected into tmp_path)."""
    monkeypatch.chdir(ROOT)
    args = list(args)
    if "-o" in args:
        args[args.index("-o") + 1] = str(tmp_path / Path(args[args.index("-o") + 1]).name)
    r = CliRunner().invoke(cli, [*args, "--dry-run", "--json"])
    assert r.exit_code == 0, (args, r.output)
    return json.loads(r.stdout)


def test_every_example_study_is_checked_and_says_how_to_run_it():
    assert {p.stem for p in SWEEPS} == set(PLANS)
    for path in SWEEPS:
        cmds = header_commands(path)
        assert any(c[:2] == ["sweep", f"sweeps/{path.name}"] for c in cmds), f"{path.name}: no `wormti sweep` line"
        text = path.read_text()
        assert "?" in text.split("\nname =")[0], f"{path.name}: the header names no question"
        assert "Cost:" in text, f"{path.name}: the header says nothing of the run time"


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_sweep_commands_plan_what_the_file_says(path, tmp_path, monkeypatch):
    for args in header_commands(path):
        if args[0] != "sweep":
            continue
        plan = dry_run(args, tmp_path, monkeypatch)
        want = PLANS[path.stem]
        assert plan["name"] == path.stem
        assert {k: plan[k] for k in want} == want, plan
        assert len(plan["batch_sizes"]) == plan["batches"]
        assert sum(plan["batch_sizes"]) == plan["instances"] + plan["baselines"]
        assert not list(tmp_path.iterdir()), "a dry run wrote files"


@pytest.mark.parametrize("path", OPTIMIZATIONS, ids=lambda p: p.stem)
def test_optimisation_examples_load_and_say_how_to_run_them(path):
    """Each sweeps/optimize file names its `wormti optimize` command and cost and loads into a problem whose start
    layout lies on its string, one position per shaker (then the rocking amplitude, where it is a variable)."""
    from wormti.placement.problem import load_problem

    cmds = header_commands(path)
    assert any(c[:2] == ["optimize", f"sweeps/optimize/{path.name}"] for c in cmds), f"{path.name}: no command"
    assert "Cost:" in path.read_text(), f"{path.name}: the header says nothing of the run time"
    prob = load_problem(path)
    td = prob.case.well.td_m
    n = len(prob.case.tools.shaker_positions_m)
    assert n >= 1 and len(prob.x_start) == n + (prob.amplitude is not None)
    assert all(0.0 < x < td for x in prob.x_start[:n]), (prob.x_start, td)


def test_reach_command_plans_the_monte_carlo_search(tmp_path, monkeypatch):
    """The reach study's header command: 64 draws from its [monte_carlo] table, over the depths it names, the first
    search step one batch of 4 candidates per draw."""
    (args,) = [c for c in header_commands(ROOT / "sweeps" / "reach_well_4200.toml") if c[0] == "reach"]
    plan = "\n".join(dry_run(args, tmp_path, monkeypatch)["plan"])
    assert "2500 m .. 16000 m" in plan and "64 friction draw(s)" in plan, plan
    assert "4 candidates x 64 draws = 256 instances" in plan, plan


@pytest.mark.parametrize("path", CASES, ids=lambda p: p.stem)
def test_example_cases_solve_their_statics(path, monkeypatch):
    """Each case loads (its relative paths, e.g. a survey CSV, resolved) and its statics solve: a finite hook load,
    the profile from the top to the string's length, the string in tension at the top."""
    monkeypatch.chdir(ROOT)
    r = CliRunner().invoke(cli, ["statics", str(path.relative_to(ROOT)), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    md = np.asarray(out["md_m"])
    assert md[0] == 0.0 and md[-1] == pytest.approx(load_case(str(path))[0].length_m) and np.all(np.diff(md) > 0)
    assert np.isfinite(out["hook_load_n"]) and out["hook_load_n"] > 0 and out["tension_n"][0] > 0
