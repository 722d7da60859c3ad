"""Sweeps on a Dask distributed cluster: one task per batch, each writing its shard; the driver assembles.

`scheduler` is a Dask scheduler address (`tcp://host:8786`) or `local[:N]`, which starts a LocalCluster
of N single-threaded worker processes on this machine. Each worker process initialises Taichi once (the
first task) and reuses it. The shard folder must be on a file system the workers share with the driver.
A worker that dies has its batch retried elsewhere (Dask reschedules tasks lost with a worker); an
interrupted driver resumes like a local sweep, since finished shards stay.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

from ..io.shards import shard_path
from .plan import Plan
from .sweepfile import SweepError


def _worker_task(cases, baseline_flags, batch_id, shard_path, sweep_hash, instances, arch, threads):
    """Runs in a worker process: one batch -> one shard. Returns (batch_id, seconds, pid)."""
    from ..io.shards import write_shard
    from ..simulate import run_cases

    t0 = time.perf_counter()
    res = run_cases(cases, baseline_flags, "taichi", arch, threads)
    write_shard(Path(shard_path), res, sweep_hash, batch_id, list(instances))
    return batch_id, time.perf_counter() - t0, os.getpid()


def _local_cluster(LocalCluster, n: int):
    """n single-threaded worker processes here, quiet on the shared terminal: they ignore Ctrl-C (the
    driver stops them; an ignored signal stays ignored in the processes they start) and log errors only
    (the cancelled tasks of an interrupted sweep are expected, not warnings)."""
    import logging
    import signal
    import threading

    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "error")  # read by the worker processes at start
    logging.getLogger("distributed").setLevel(logging.ERROR)      # the scheduler runs in this process
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


def connect(scheduler: str, timeout_s: float = 5.0):
    """A dask.distributed Client for an address or `local[:N]` (the cluster is closed with the client)."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise SweepError('--scheduler needs Dask, an optional extra: pip install "wormti[dask]"') from None
    if scheduler == "local" or scheduler.startswith("local:"):
        n = scheduler.partition(":")[2] or str(os.cpu_count() or 1)
        if not n.isdigit() or int(n) < 1:
            raise SweepError(f"--scheduler {scheduler!r}: use local:N with N >= 1 workers")
        return Client(_local_cluster(LocalCluster, int(n)))
    try:
        return Client(scheduler, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as exc:
        raise SweepError(f"--scheduler {scheduler!r}: cannot reach the Dask scheduler ({str(exc).splitlines()[0]}); "
                         "check the address or start one with `dask scheduler`") from None
    except ValueError as exc:
        raise SweepError(f"--scheduler {scheduler!r}: not a scheduler address ({exc})") from None


def run_batches(client, pl: Plan, sdir: Path, sweep_hash: str, todo: list[int], arch: str = "cpu",
                threads: int | None = 1, on_done: Callable[[int], None] | None = None, retries: int = 3) -> int:
    """Run the batches `todo` of `pl` as Dask tasks writing shards into `sdir`; returns how many ran.

    Closes `client` (and a LocalCluster it started) when done.
    """
    from dask.distributed import as_completed

    ran = 0
    try:
        futures = []
        for b in todo:
            idx = pl.batches[b]
            futures.append(client.submit(
                _worker_task, [pl.cases[i] for i in idx], [pl.points[i] is None for i in idx], b,
                str(shard_path(sdir, b).resolve()), sweep_hash, idx, arch, threads,
                key=f"wormti-{sweep_hash[:12]}-batch-{b}", pure=False, retries=retries))
        for fut in as_completed(futures):
            b, _, _ = fut.result()
            ran += 1
            if on_done:
                on_done(b)
    finally:
        close(client)
    return ran


def close(client) -> None:
    """Close a client and the LocalCluster it started, if any."""
    cluster = getattr(client, "cluster", None)
    client.close()
    if cluster is not None:
        cluster.close()
