"""What the engine compiles: only the variant a launch runs, and the notice and registry around a cold compile.

The count runs in a fresh process (the suite's own process has compiled every variant its other tests need), with the
suite's kernel cache: a cached kernel is still counted, as Taichi materialises it per process.
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys

import pytest

from wormti.engine import compiled
from wormti.engine.layout import M_EVAL, RUN_BODIES, RUN_CURVED, RUN_TOOL, kinds_mask
from wormti.numerics.batch import LAWS

PROBE = """
import json, tempfile
from pathlib import Path
import wormti_paper
from wormti.engine.engine import Engine
from wormti.model.casefile import load_case
from wormti.simulate import simulate
from wormti.studies.plan import plan
from wormti.studies.runner import run_sweep
from wormti.studies.sweepfile import load_sweep

def compiled():
    kernels = {n: getattr(Engine, n) for n in dir(Engine) if hasattr(getattr(Engine, n, None), "_primal")}
    # a kernel's template mapper holds one entry per compiled instance: the features of its arguments
    return {n: [[repr(a) for a in key] for key in f._primal.mapper.mapping] for n, f in kernels.items()}

out = {}
simulate(load_case(None, ["numerics.duration_s=6"])[0])
out["default"] = compiled()
sw = load_sweep(Path(wormti_paper.__file__).parent / "data" / "arrangements.toml", ["numerics.duration_s=6"])
with tempfile.TemporaryDirectory() as d:
    run_sweep(sw, plan(sw), Path(d) / "s.h5")
out["sweep"] = compiled()
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def probed():
    r = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _templates(kernels: dict, name: str = "_advance") -> list[list[str]]:
    """Per compiled instance of kernel `name`, its template values (the last four arguments of `_advance`: law,
    accumulator phase, body set, mixed tops), as repr strings."""
    return [key[-4:] for key in kernels[name]]


DEFAULT_VARIANT = [repr(v) for v in (LAWS["stick_slip"], M_EVAL, kinds_mask([0, RUN_CURVED | RUN_TOOL]), False)]
"""The default case: stick-slip; every instance shares its phase steps (one phase, the host moves the sets); two
bodies (straight hole, curved hole with tools; of the five in RUN_BODIES); one node count. (The window fold is a
run-time value.)"""


def test_the_default_run_compiles_one_variant_with_its_two_bodies(probed):
    assert len(RUN_BODIES) == 5 and DEFAULT_VARIANT[2] == repr(0b101)
    assert _templates(probed["default"]) == [DEFAULT_VARIANT]
    assert probed["default"]["_advance_rot"] == []  # no turning instance: the rotation kernel is not compiled
    # the other engine kernels have no templates but the set move's (clear at t_on, move at t_eval: both run)
    assert {n: len(v) for n, v in probed["default"].items() if v} == {"_advance": 1, "_get_nodes": 1,
                                                                      "_move_sets": 2, "_put_nodes": 1}


def test_a_sweep_of_the_paper_arrangements_compiles_no_other_variant(probed):
    """The four arrangements x three drags and the tools-off baselines in one batch: the same single variant (tools
    off in a lane is a zero force in the same body), nothing else compiled."""
    assert probed["sweep"] == probed["default"]


def test_a_cold_compile_is_announced_once_and_recorded(tmp_path, monkeypatch, caplog):
    """The registry: an unknown variant logs the notice with an estimate and is recorded with its seconds; the
    same variant again is silent."""
    monkeypatch.setenv(compiled.backend.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(compiled, "variant_key", lambda kernel, templates: f"k|{kernel}|{templates}")
    with caplog.at_level(logging.INFO, logger="wormti.engine"):
        with compiled.compiling("_advance", (1, 2), 2, "this CPU"):
            pass
        with compiled.compiling("_advance", (1, 2), 2, "this CPU"):
            pass
    notices = [r.getMessage() for r in caplog.records if r.name == "wormti.engine"]
    assert len(notices) == 1 and notices[0].startswith("compiling the engine for this CPU (first run only, about")
    assert compiled.compiled_variants() == ["k|_advance|(1, 2)"]
    assert f"{2 * compiled.SECONDS_PER_BODY:.0f} s" in notices[0]  # no compile recorded before: the default


def test_info_engine_reports_the_cache_and_its_variants(tmp_path, monkeypatch):
    """`wormti info --engine`: the folder WORMTI_CACHE_DIR names, and this engine's recorded variants apart from
    an older engine's (a registry key from other sources)."""
    from click.testing import CliRunner

    from wormti_cli.main import cli

    monkeypatch.setenv(compiled.backend.CACHE_ENV, str(tmp_path))
    key = "|".join([compiled.engine_digest(), "1.7.4", "cpu", "x86_64", "CPU", "_advance", "(0, 0, 5, False)"])
    (tmp_path / compiled.REGISTRY).write_text(json.dumps({key: {"seconds": 3.4, "bodies": 2},
                                                          key.replace(compiled.engine_digest(), "0" * 16):
                                                          {"seconds": 9.0, "bodies": 2}}))
    r = CliRunner().invoke(cli, ["info", "--engine", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["cache_dir"] == str(tmp_path) and d["cache_env"] == "WORMTI_CACHE_DIR"
    assert [(v["templates"], v["current"]) for v in d["variants"]] == [("(0, 0, 5, False)", False),
                                                                        ("(0, 0, 5, False)", True)]
    text = CliRunner().invoke(cli, ["info", "--engine"]).stdout
    assert "1 variant(s) of today's engine, 1 older" in text and "_advance (0, 0, 5, False)" in text
    both = CliRunner().invoke(cli, ["info", "x.h5", "--engine"])
    assert both.exit_code == 2 and "not both" in both.stderr


def test_cold_start_times_each_pair_in_a_fresh_cache(tmp_path):
    """`bench --cold`'s timing: each cold run sees an empty WORMTI_CACHE_DIR of its own, the warm run right after
    it the same folder; a failing command is an error naming its last line."""
    from wormti.studies.coldstart import cold_lines, cold_start

    probe = ("import os, pathlib; c = pathlib.Path(os.environ['WORMTI_CACHE_DIR']); "
             "print(c.exists() and any(c.iterdir())); c.mkdir(parents=True, exist_ok=True); (c / 'x').touch()")
    log = tmp_path / "seen"
    cmd = [sys.executable, "-c", f"{probe}; open({str(log)!r}, 'a').write(str(c) + '\\n')"]
    r = cold_start(cmd, repeats=2)
    assert len(r["cold_s"]) == len(r["warm_s"]) == 2 and r["ratio"] > 0 and r["variants_compiled"] == 0
    seen = log.read_text().split()
    assert len(seen) == 4 and seen[0] == seen[1] and seen[2] == seen[3] and seen[0] != seen[2]
    assert [label for label, _ in cold_lines(r)] == ["command", "cold", "warm", "ratio"]
    with pytest.raises(RuntimeError, match="boom"):
        cold_start([sys.executable, "-c", "import sys; sys.exit('boom')"])


def test_cold_command_runs_the_default_case_with_its_top_drive():
    from wormti.studies.coldstart import cold_command

    assert cold_command("py") == ["py", "-m", "wormti_cli.main", "run", "--json", "--no-plot", "--arch", "cpu"]
    assert cold_command("py", "cpu", 2, "rocking")[-4:] == ["--threads", "2", "--set", 'rotation.top="rocking"']
