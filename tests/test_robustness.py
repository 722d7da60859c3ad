"""One error base, one loader for study files, one writer per output, resumes across batch sizes, Dask optional."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wormti import open_results
from wormti_cli.main import cli

ROOT = Path(__file__).resolve().parent.parent
SWEEP = """
name = "rb"
base = "default"
[overrides]
"numerics.duration_s" = 0.8
"numerics.settle_s" = 0.2
"well.td_m" = 300.0
"tools.shaker_positions_m" = [100.0, 200.0]
[[grid]]
key = "tools.pressure_amplitude_pa"
values = [1e6, 2e6, 3e6, 4e6]
"""


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def one_line_exit_2(res, fragment: str) -> None:
    assert res.exit_code == 2, (res.exit_code, res.output, res.exception)
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and fragment in lines[0], res.stderr
    assert "Traceback" not in res.output


@pytest.mark.parametrize("kind", ["sweep", "optimize"])
@pytest.mark.parametrize("overrides, fragment", [("overrides = [1]", "[overrides] must be a table"),
                                                 ('base = 3', "base must be a case file path"),
                                                 ('[overrides]\n"friction.statc" = 0.3', "did you mean")])
def test_study_files_share_one_loader(tmp_path, kind, overrides, fragment):
    """Sweep and optimisation files read base and [overrides] the same way: the same one-line errors (with two
    loaders, a malformed [overrides] could reach code that assumes a table and end in a traceback)."""
    extra = ('[optimize]\nstart_m = [1000.0]\n' if kind == "optimize"
             else '[[grid]]\nkey = "friction.static"\nvalues = [0.3]\n')
    p = tmp_path / "f.toml"
    p.write_text(f'name = "x"\n{overrides}\n{extra}')
    one_line_exit_2(invoke(kind, p, "-o", tmp_path / "o.h5"), fragment)
    assert not (tmp_path / "o.h5").exists()


def test_a_bug_stays_a_traceback(tmp_path, monkeypatch):
    """Only WormtiError becomes a one-line message: a plain ValueError from inside the library is a bug."""
    import importlib

    sim = importlib.import_module("wormti.simulate")  # the module (the package exports its function)

    def broken(*a, **kw):
        raise ValueError("a bug, not bad input")

    monkeypatch.setattr(sim, "simulate", broken)
    res = invoke("run", "--set", "numerics.duration_s=0.8", "--set", "numerics.settle_s=0.1", "-o", tmp_path / "r.h5",
                 "--no-plot")
    assert res.exit_code == 1 and isinstance(res.exception, ValueError)
    assert "error:" not in res.stderr


def test_every_library_error_is_a_wormti_error():
    import wormti.errors as E
    from wormti.analysis import AnalysisError
    from wormti.engine.backend import BackendError
    from wormti.io.results import ResultsError
    from wormti.model.case import StabilityError
    from wormti.model.casefile import CaseError
    from wormti.placement.problem import PlacementError
    from wormti.placement.solver import InfeasibleStart
    from wormti.studies.sweepfile import SweepError
    from wormti.viz.canvas import PlotError
    from wormti_paper.studies import ReproduceError

    for cls in (CaseError, StabilityError, SweepError, PlacementError, InfeasibleStart, AnalysisError, PlotError,
                ReproduceError):
        assert issubclass(cls, E.InputError) and issubclass(cls, ValueError), cls
    assert issubclass(ResultsError, E.FileError) and issubclass(BackendError, E.EngineError)
    assert all(issubclass(c, E.WormtiError) for c in (E.InputError, E.FileError, E.EngineError))


def _interrupted_store(tmp_path, batch_size: int):
    """A sweep interrupted after its first batch (an exception in the progress callback, as Ctrl-C)."""
    from wormti.studies.plan import plan
    from wormti.studies.runner import run_sweep
    from wormti.studies.sweepfile import load_sweep

    p = tmp_path / "s.toml"
    p.write_text(textwrap.dedent(SWEEP))
    out = tmp_path / "s.h5"
    sw = load_sweep(p)
    pl = plan(sw, batch_size)

    def stop(done, total):
        if done > batch_size:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, pl, out, progress=stop)
    return p, out, pl


def test_a_resume_reuses_the_batch_size_it_was_started_with(tmp_path):
    p, out, pl = _interrupted_store(tmp_path, 2)
    n_batches = len(pl.batches)
    # another --batch-size would throw the finished batch away: refused, naming the size that reuses it
    one_line_exit_2(invoke("sweep", p, "-o", out, "--batch-size", "3", "--no-plot"), "--batch-size 2")
    assert not out.exists() and len(list((tmp_path / "s.h5.shards").glob("batch-*.h5"))) == 1
    # no --batch-size: the started one, and only the rest runs
    res = invoke("sweep", p, "-o", out, "--no-plot", "--json")
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["batches"] == n_batches and info["batches_run"] == n_batches - 1
    # the resumed store is complete (that it equals an uninterrupted run is test_sweep's resume test)
    assert open_results(out).attrs["complete"] == 1 and np.all(np.isfinite(open_results(out)["wob_mean_n"]))


def test_force_discards_the_finished_batches_of_another_batch_size(tmp_path):
    p, out, _ = _interrupted_store(tmp_path, 2)
    res = invoke("sweep", p, "-o", out, "--batch-size", "3", "--force", "--no-plot", "--json")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["batches_run"] == json.loads(res.stdout)["batches"]


def test_a_second_writer_is_refused_and_the_first_completes(tmp_path):
    """Two processes writing one sweep store: the second is refused in one line naming the store (exit 2) while
    the first runs, and the first completes undisturbed."""
    p = tmp_path / "s.toml"
    p.write_text(textwrap.dedent(SWEEP).replace('"numerics.duration_s" = 0.8', '"numerics.duration_s" = 3.0'))
    out = tmp_path / "s.h5"
    first = subprocess.Popen([sys.executable, "-m", "wormti_cli.main", "sweep", str(p), "-o", str(out),
                              "--batch-size", "1", "--no-plot", "--json", "--threads", "1"],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        shards = tmp_path / "s.h5.shards"
        t0 = time.time()
        while not shards.exists() and first.poll() is None and time.time() - t0 < 120:
            time.sleep(0.05)
        assert first.poll() is None, first.communicate()
        second = invoke("sweep", p, "-o", out, "--no-plot")
        one_line_exit_2(second, "is being written by another wormti process")
        assert str(out) in second.stderr
        stdout, stderr = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0, stderr
    info = json.loads(stdout)
    assert info["batches_run"] == info["batches"] == 5  # 4 points + 1 shared baseline, one per batch
    assert open_results(out).attrs["complete"] == 1


def test_a_missing_dask_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # as if the extra were not installed
    p = tmp_path / "s.toml"
    p.write_text(textwrap.dedent(SWEEP))
    one_line_exit_2(invoke("sweep", p, "-o", tmp_path / "x.h5", "--scheduler", "local:1"), 'pip install "wormti[dask]"')
    assert not (tmp_path / "x.h5").exists()
