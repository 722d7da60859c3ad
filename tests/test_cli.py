"""`wormti run / statics / bench` end to end through click's test runner, and their bad-input behaviour."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from wormti import open_results
from wormti_cli.main import cli

SHORT = ["--set", "numerics.duration_s=1.2", "--set", "numerics.settle_s=0.2", "--set", "well.td_m=600",
         "--set", "tools.shaker_positions_m=[150, 300, 450]"]


@pytest.fixture()
def runner():
    return CliRunner()


def test_run_writes_results_and_figure(runner, tmp_path):
    out = tmp_path / "r.h5"
    res = runner.invoke(cli, ["run", *SHORT, "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "delta WOB" in res.output and str(out) in res.output
    assert out.exists() and out.with_suffix(".png").exists()
    r = open_results(out)
    assert r.n_instances == 2 and list(r["is_baseline"]) == [0, 1]
    assert "case_toml" in r.attrs and len(r.attrs["case_hash"]) == 64


def test_run_json_is_the_only_stdout(runner, tmp_path):
    out = tmp_path / "r.h5"
    res = runner.invoke(cli, ["run", *SHORT, "-o", str(out), "--json", "--no-plot"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    for key in ("hook_load_n", "wob_mean_n", "wob_min_n", "wob_max_n", "wob_std_n", "delta_wob_n",
                "baseline_wob_mean_n", "elapsed_s", "arch", "output", "wob_drift_n", "steady", "effective_friction",
                "initial_state", "top_force_n"):
        assert key in obj
    assert obj["output"] == str(out) and obj["arch"] == "cpu"
    r = open_results(out)
    assert np.isclose(obj["delta_wob_n"], r["delta_wob_n"][0])
    assert np.isclose(obj["delta_wob_n"], obj["wob_mean_n"] - obj["baseline_wob_mean_n"])


def test_run_case_file(runner, tmp_path):
    res = runner.invoke(cli, ["run", "wormti_paper/data/cases/well_4200.toml", "--set", "numerics.duration_s=0.8",
                              "--set", "numerics.settle_s=0.1", "-o", str(tmp_path / "w.h5"), "--json",
                              "--no-plot"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["hook_load_n"] > 0  # a vertical section: the hook carries weight


def test_statics_json(runner):
    res = runner.invoke(cli, ["statics", "--json", "--set", 'drilling.initial_state="static_limit"', "--set",
                              "drilling.initial_wob_n=0"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    assert obj["initial_state"] == "static_limit" and abs(obj["hook_load_n"] + 233.2e3) < 0.05e3
    assert abs(obj["top_displacement_m"] - 0.489) < 5e-4
    assert len(obj["md_m"]) == len(obj["tension_n"]) == len(obj["normal_force_n_per_m"]) == 601


def test_statics_reports_the_protocols_hook_load(runner):
    # the default slides: mu_d g_s L + c L ROP of friction and drag plus the 20 kN WOB pushed from the top
    obj = json.loads(runner.invoke(cli, ["statics", "--json"]).stdout)
    assert obj["initial_state"] == "sliding"
    assert obj["hook_load_n"] == pytest.approx(-2e4 - 0.25 * 222.11 * 3000 - 50 * 3000 * 1e-3, abs=20.0)


def test_run_summary_names_the_protocol_and_the_applied_top_force(runner, tmp_path):
    res = runner.invoke(cli, ["run", *SHORT, "--no-plot", "-o", str(tmp_path / "r.h5"),
                              "--set", "drilling.top_force_n=-1.5e5"])
    assert res.exit_code == 0, res.output
    assert "sliding" in res.output and "-150.0 kN" in res.output and "hang-up" not in res.output
    res = runner.invoke(cli, ["run", *SHORT, "--no-plot", "-o", str(tmp_path / "r.h5"),
                              "--set", 'drilling.initial_state="static_limit"'])
    assert res.exit_code == 0, res.output
    assert sum("hang-up boundary" in ln for ln in res.output.splitlines()) == 1


def test_bench_json_small(runner):
    res = runner.invoke(cli, ["bench", "--instances", "4", "--nodes", "41", "--steps", "50", "--json"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    for key in ("node_updates_per_s", "reference_node_updates_per_s", "speedup", "instances", "nodes", "steps",
                "arch", "threads"):
        assert key in obj
    assert obj["instances"] == 4 and obj["nodes"] == 41 and obj["node_updates_per_s"] > 0


def test_bench_longer_than_one_launch(runner):
    # 6000 steps at an output every 20 steps: 300 samples, more than one launch's series fields hold
    res = runner.invoke(cli, ["bench", "--instances", "4", "--nodes", "41", "--steps", "6000",
                              "--reference-steps", "5", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["node_updates_per_s"] > 0


def test_engine_refuses_a_launch_with_more_samples_than_its_fields_hold():
    from wormti.engine import engine as kernels
    from wormti.studies.bench import bench_batch

    b = bench_batch(4, 41, 10)
    eng = kernels.engine_for(4, 41, b.n_shakers)
    eng.load(b)
    every = b.output_every
    with pytest.raises(ValueError, match="advance in chunks"):
        eng.advance(0, (kernels.SAMPLES_PER_CHUNK + 1) * every)


def test_bench_several_batch_sizes(runner):
    res = runner.invoke(cli, ["bench", "--instances", "9", "--instances", "3", "--nodes", "41", "--steps", "20",
                              "--json"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    assert [r["instances"] for r in obj["runs"]] == [3, 9]
    assert obj["instances"] == 9 and obj["reference_instances"] == 9
    assert all(r["node_updates_per_s"] > 0 and r["speedup"] > 0 for r in obj["runs"])


@pytest.mark.parametrize("args, fragment", [
    (["run", "--set", "friction.statik=0.3"], "unknown key friction.statik"),
    (["run", "--set", "numerics.time_step_s=0.002"], "largest allowed"),
    (["run", "--set", "tools.shaker_positions_m=[10, 3000]"], "outside the string"),
    (["run", "--set", "string.sections.0.id_m=0.2"], "id_m"),
    (["run", "--set", "well.td_m=-1"], "td_m"),
    (["bench", "--block-threads", "64"], "--block-threads applies to the GPU kernel"),
    (["run", "--set", "friction.dynamic=0.9"], "friction.dynamic"),
    (["run", "missing.toml"], "cannot read case file"),
    (["statics", "--set", "numerics.node_spacing_m=-5"], "node_spacing_m"),
    (["run", "--set", 'well.td_m="600"'], "expected number, got '600' (write numbers without quotes)"),
    (["run", "--set", 'name="../x"'], "must be a plain name"),
    (["run", "--set", "string.sections.od_m=0.13"], "(e.g. string.sections.0.od_m)"),
    (["bench", "--instances", "100000", "--nodes", "100000", "--steps", "1"], "more than half the available memory"),
])
def test_bad_input_one_line_exit_2_no_file(runner, tmp_path, args, fragment):
    out = tmp_path / "bad.h5"
    res = runner.invoke(cli, [*args, "-o", str(out)] if args[0] == "run" else args)
    assert res.exit_code == 2, res.output
    assert fragment in res.stderr
    assert res.stderr.strip().count("\n") == 0 and isinstance(res.exception, SystemExit)  # one line, handled
    assert not out.exists()
    assert not list(tmp_path.iterdir())


def test_binary_case_file(runner, tmp_path):
    case = tmp_path / "b.toml"
    case.write_bytes(bytes(range(128, 256)))
    res = runner.invoke(cli, ["run", str(case), "-o", str(tmp_path / "b.h5")])
    assert res.exit_code == 2 and "is not a text (UTF-8) TOML file" in res.stderr
    assert res.stderr.strip().count("\n") == 0 and not (tmp_path / "b.h5").exists()


def test_unwritable_output(runner, tmp_path):
    res = runner.invoke(cli, ["run", *SHORT, "-o", str(tmp_path / "no" / "such" / "dir.h5")])
    assert res.exit_code == 2 and "does not exist" in res.stderr


def test_run_replaces_its_own_results_but_not_other_files(runner, tmp_path):
    out = tmp_path / "r.h5"
    assert runner.invoke(cli, ["run", *SHORT, "-o", str(out), "--no-plot"]).exit_code == 0
    assert runner.invoke(cli, ["run", *SHORT, "-o", str(out), "--no-plot"]).exit_code == 0  # a rerun replaces it
    foreign = tmp_path / "mine.h5"
    foreign.write_bytes(b"someone's data")
    res = runner.invoke(cli, ["run", *SHORT, "-o", str(foreign), "--no-plot"])
    assert res.exit_code == 2 and "not written by wormti" in res.stderr and foreign.read_bytes() == b"someone's data"
    blocked = tmp_path / "fig"
    (blocked.with_suffix(".png")).mkdir()
    res = runner.invoke(cli, ["run", *SHORT, "-o", str(blocked.with_suffix(".h5"))])
    assert res.exit_code == 2 and "the figure" in res.stderr and "--no-plot" in res.stderr
    assert not blocked.with_suffix(".h5").exists()  # refused before running


def test_a_ctrl_c_dropped_by_python_prints_no_traceback(capsys):
    """Python reports an exception raised in __del__ / a weakref callback instead of raising it; for a
    Ctrl-C that report (a traceback) is suppressed while a command runs: the interrupt is remembered."""
    import gc

    from wormti_cli import common

    class Dropped:
        def __del__(self):
            raise KeyboardInterrupt

    @common.handles_errors
    def command():
        Dropped()
        gc.collect()
        return common._INTERRUPT["seen"]

    command()
    assert "Traceback" not in capsys.readouterr().err


def test_debug_env_shows_the_traceback(runner, tmp_path, monkeypatch):
    from wormti.model.casefile import CaseError
    from wormti_cli.common import DEBUG_ENV

    monkeypatch.setenv(DEBUG_ENV, "1")
    res = runner.invoke(cli, ["statics", "--set", "well.td_m=-5"])
    assert res.exit_code != 2 and isinstance(res.exception, CaseError) and "td_m" in str(res.exception)


def test_cuda_refused_without_gpu(runner, tmp_path):
    from wormti.engine import backend

    try:
        res = runner.invoke(cli, ["run", *SHORT, "--arch", "cuda", "-o", str(tmp_path / "c.h5")])
        if res.exit_code == 0:
            pytest.skip("a CUDA GPU is present")
        assert res.exit_code == 2 and "cuda" in res.stderr
        assert not (tmp_path / "c.h5").exists()
    finally:
        backend.init("cpu", 2)


def test_bench_lines_name_each_batch_size_and_the_reference():
    from wormti.studies.bench import bench_lines

    r = {"nodes": 41, "steps": 50, "arch": "cpu", "threads": 2, "instances": 9, "node_updates_per_s": 3.0e8,
         "speedup": 12.34, "reference_node_updates_per_s": 2.5e7, "reference_steps": 50, "reference_instances": 9,
         "device": "x86_64", "runs": [{"instances": 3, "node_updates_per_s": 1.0e8, "speedup": 4.0},
                                      {"instances": 9, "node_updates_per_s": 3.0e8, "speedup": 12.34}]}
    assert bench_lines(r) == [
        ("batch", "B x 41 nodes, curved well, stick-slip, 3 shakers, 50 steps, cpu (2 threads)"),
        ("engine", "B =      3: 1.000e+08 node-updates/s  (4.0x the reference)"),
        ("engine", "B =      9: 3.000e+08 node-updates/s  (12.3x the reference)"),
        ("reference", "2.500e+07 node-updates/s  (50 steps on 9 instances, NumPy)"), ("device", "x86_64")]
    gpu = {**r, "threads": None, "block_threads": 512, "nodes_per_thread": 2, "arch": "cuda"}
    del gpu["runs"]
    assert bench_lines(gpu)[0][1].endswith("cuda (512 threads x 2 nodes per instance block)")
    assert [label for label, _ in bench_lines(gpu)] == ["batch", "engine", "reference", "device"]
