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
