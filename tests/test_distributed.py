"""Sweeps on a Dask LocalCluster: same store as a local run, a killed worker's batch retried, bad addresses."""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from wormti import open_results
from wormti_cli.main import cli

pytest.importorskip("dask.distributed")
import cloudpickle  # noqa: E402 (dask's own dependency)
from distributed import WorkerPlugin  # noqa: E402

SWEEP = """
name = "dist"
base = "default"
[overrides]
"numerics.duration_s" = 0.8
"numerics.settle_s" = 0.2
"well.td_m" = 300.0
"tools.shaker_positions_m" = [100.0, 200.0]
[[grid]]
key = "tools.pressure_amplitude_pa"
values = [1e6, 2e6, 4e6]
[[grid]]
key = "fluid.drag_n_s_m2"
values = [1.0, 50.0]
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dist")
    p = tmp / "s.toml"
    p.write_text(SWEEP)
    local = tmp / "local.h5"
    res = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(local), "--batch-size", "3"])
    assert res.exit_code == 0, res.output
    return tmp, p, local


def _same(a, b):
    ra, rb = open_results(a), open_results(b)
    for k in ra.data:
        np.testing.assert_array_equal(ra[k], rb[k], err_msg=k)
    for k in ra.columns:
        np.testing.assert_array_equal(ra.columns[k], rb.columns[k], err_msg=k)


class KillOnce(WorkerPlugin):
    """A test plugin on every worker: the worker that starts executing the task `key_suffix` first dies at once
    (os._exit: a crash, no cleanup), after leaving `marker` to say it fired."""

    def __init__(self, key_suffix: str, marker: str):
        self.key_suffix, self.marker = key_suffix, marker

    def transition(self, key, start, finish, **kwargs):
        if finish == "executing" and str(key).endswith(self.key_suffix) and not os.path.exists(self.marker):
            with open(self.marker, "w") as fh:
                fh.write(str(os.getpid()))
            os._exit(1)


def test_local_cluster_equals_local_and_survives_a_killed_worker(files, monkeypatch):
    from wormti.studies import dask as dask_runner

    tmp, p, local = files
    marker = tmp / "killed"
    # the worker that first takes batch 1 dies mid-task; Dask reruns the batch on another worker
    connect = dask_runner.connect

    def connect_with_killer(scheduler, *a, **kw):
        client = connect(scheduler, *a, **kw)
        client.register_plugin(KillOnce("-batch-1", str(marker)))
        return client

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import this test module
    monkeypatch.setattr(dask_runner, "connect", connect_with_killer)
    out = tmp / "dist.h5"
    res = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(out), "--batch-size", "3", "--scheduler", "local:2",
                                   "--json"])
    assert res.exit_code == 0, res.output
    assert marker.exists(), "the worker was not killed"
    _same(local, out)
    attrs = open_results(out).attrs
    assert attrs["complete"] == 1
    # each batch's own arch and host are kept (a distributed or resumed sweep may mix machines)
    prov = json.loads(attrs["batch_provenance"])
    assert [p["batch"] for p in prov] == list(range(attrs["n_batches"]))
    assert all(p["arch"] == "cpu" and p["host"] and p["elapsed_s"] > 0 for p in prov)


def test_unreachable_scheduler_fails_fast(files):
    tmp, p, _ = files
    t0 = time.perf_counter()
    res = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(tmp / "x.h5"), "--scheduler", "tcp://127.0.0.1:9"])
    assert res.exit_code == 2, res.output
    assert "cannot reach the Dask scheduler" in res.stderr
    assert time.perf_counter() - t0 < 30
    assert not (tmp / "x.h5").exists() and not (tmp / "x.h5.shards").exists()


def test_interrupted_distributed_driver_resumes(files, tmp_path):
    """Ctrl-C in the driver after the first finished batch: the shards the workers finished stay, and the
    rerun (here on the cluster again) runs only the rest and gives the same store."""
    from wormti.io.shards import shard_dir
    from wormti.studies import runner as study
    from wormti.studies.plan import plan
    from wormti.studies.sweepfile import load_sweep

    _, p, local = files
    sw = load_sweep(p)
    pl = plan(sw, batch_size=3)
    out = tmp_path / "resumed.h5"

    def interrupt(done, total):
        if done > 0:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        study.run_sweep(sw, pl, out, progress=interrupt, scheduler="local:2")
    assert not out.exists()
    kept = sorted(shard_dir(out).glob("batch-*.h5"))
    assert len(kept) >= 1  # (usually fewer than all: the others were cancelled with the client)
    info = study.run_sweep(sw, pl, out, scheduler="local:2")
    assert info["batches_run"] == len(pl.batches) - len(kept)
    _same(local, out)
