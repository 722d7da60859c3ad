"""Run a planned sweep into one results store: one shard per batch, resumable, then assembled.

While running, the store's shard folder (`io.shards`) holds one finished shard per batch; when every batch
is done the shards are joined into `STUDY.h5` (again via a temporary name) and the folder is removed.
Interrupting loses at most the batches in flight. One process writes a store at a time (`io.files.exclusive`).
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..io.files import exclusive
from ..io.results import SCHEMA, Results, ResultsError, read_attrs, write_results
from ..io.shards import (
    read_index,
    read_shard,
    remove_temporaries,
    shard_dir,
    shard_hashes,
    shard_ok,
    shard_path,
    write_index,
    write_shard,
)
from ..numerics.ragged import pad_ragged
from ..simulate import run_cases, warn_unsteady
from .plan import Plan, param_columns
from .sweepfile import Sweep, SweepError


def run_batch_results(pl: Plan, batch_id: int, engine: str = "taichi", arch: str = "cpu",
                      threads: int | None = None, progress: Callable[[int, int], None] | None = None) -> Results:
    """Results of batch `batch_id` of the plan."""
    idx = pl.batches[batch_id]
    return run_cases([pl.cases[i] for i in idx], [pl.points[i] is None for i in idx], engine, arch, threads,
                     progress)


def _own_attrs(store: Path, sweep: Sweep) -> dict | None:
    """The attributes of `store` where it is a readable store written by this sweep (complete or not), else None."""
    try:
        attrs = read_attrs(store) if store.exists() else None
    except ResultsError:
        return None
    return attrs if attrs is not None and attrs.get("sweep_hash") == sweep.sweep_hash else None


def store_of(store: Path, sweep: Sweep) -> bool:
    """Whether `store` is a readable store written by this sweep (complete or not)."""
    return _own_attrs(store, sweep) is not None


def started_batch_size(store: str | Path, sweep: Sweep) -> int | None:
    """The batch size of an interrupted run of this sweep into `store` whose shard folder holds finished
    batches (None otherwise): a rerun planned with it reuses them."""
    info = read_index(shard_dir(store))
    if not info or info.get("sweep_hash") != sweep.sweep_hash or not info.get("done"):
        return None
    size = info.get("batch_size")
    return size if isinstance(size, int) and size >= 1 else None


def prepare(store: Path, sweep: Sweep, pl: Plan, force: bool = False) -> Path:
    """Check the store and shard folder belong to this sweep (or clear them with `force`); returns the folder.

    Finished shards of this sweep made with another batch size cannot be reused (their instance lists
    differ): refused in one line naming the batch size to resume with, or discarded with `force`.
    """
    sdir = shard_dir(store)
    same = store_of(store, sweep)
    if store.exists() and not same and not force:
        raise SweepError(f"{str(store)!r} exists and was not written by this sweep file; "
                         "choose another -o or pass --force to overwrite it")
    if sdir.exists():
        info = read_index(sdir)
        # a damaged index: the shards carry the sweep's hash too, so they tell whose they are
        owner = (info or {}).get("sweep_hash") if info is not None else (
            sweep.sweep_hash if shard_hashes(sdir) <= {sweep.sweep_hash} else None)
        if owner != sweep.sweep_hash:
            if not force:
                raise SweepError(f"{str(sdir)!r} holds shards of a different sweep file; "
                                 "choose another -o or pass --force to discard them")
            shutil.rmtree(sdir)
        elif info and info.get("done") and info.get("batch_size") not in (None, pl.batch_size):
            if not force:
                raise SweepError(
                    f"{str(sdir)!r} holds {len(info['done'])} finished batch(es) of this sweep run with "
                    f"--batch-size {info['batch_size']}; rerun with --batch-size {info['batch_size']} to reuse "
                    f"them, or pass --force to discard them and start again with {pl.batch_size}")
            shutil.rmtree(sdir)
    if force and store.exists() and not same:
        store.unlink()
    sdir.mkdir(exist_ok=True)
    remove_temporaries(sdir)
    write_index(sdir, sweep.sweep_hash, pl.batch_size, len(pl.batches), _done(sdir, sweep, pl))
    return sdir


def _done(sdir: Path, sweep: Sweep, pl: Plan) -> list[int]:
    return [b for b, idx in enumerate(pl.batches) if shard_ok(shard_path(sdir, b), sweep.sweep_hash, idx)]


def run_sweep(sweep: Sweep, pl: Plan, store: str | Path, engine: str = "taichi", arch: str = "cpu",
              threads: int | None = None, force: bool = False,
              progress: Callable[[float, int], None] | None = None, provenance: dict | None = None,
              scheduler: str | None = None) -> dict:
    """Run the missing batches of `pl` into shards (here, or on a Dask cluster), then assemble `store`.

    The store is locked for the whole run: a second process writing it is refused (FileError)."""
    store = Path(store)
    with exclusive(store, "sweep store"):
        return _run_sweep(sweep, pl, store, engine, arch, threads, force, progress, provenance, scheduler)


def _complete(store: Path, sweep: Sweep) -> bool:
    """True where `store` already holds this sweep, complete (a store that cannot be read is not)."""
    return (_own_attrs(store, sweep) or {}).get("complete") == 1


def _write_store(store: Path, sdir: Path, sweep: Sweep, pl: Plan, done: list[int], provenance) -> Results:
    """Assemble the shards in `sdir` into the sweep's store (marked complete), then remove them."""
    results = assemble(sdir, sweep, pl)
    attrs = {**(provenance or {}), "sweep_toml": sweep.text, "sweep_hash": sweep.sweep_hash, "sweep_name": sweep.name,
             "complete": 1, "n_batches": len(pl.batches), "batches_done": json.dumps(done),
             "n_points": pl.n_points, "swept_keys": json.dumps(list(sweep.swept_keys))}
    write_results(store, results, attrs, param_columns(sweep, pl))
    shutil.rmtree(sdir, ignore_errors=True)
    return results


def _run_sweep(sweep, pl, store, engine, arch, threads, force, progress, provenance, scheduler) -> dict:
    t0 = time.perf_counter()
    summary = {"output": str(store), "instances": pl.n_points, "baselines": len(pl.cases) - pl.n_points,
               "batches": len(pl.batches)}
    if not force and _complete(store, sweep):
        # an interrupt between writing the store and removing the shards leaves the folder
        shutil.rmtree(shard_dir(store), ignore_errors=True)
        return {**summary, "batches_run": 0, "elapsed_s": 0.0, "resumed": True}
    client = None
    if scheduler:
        from .dask import connect

        client = connect(scheduler)  # fail fast, before anything is written
    try:
        sdir = prepare(store, sweep, pl, force)
    except BaseException:
        if client is not None:
            from .dask import close

            close(client)
        raise
    done = set(_done(sdir, sweep, pl))
    total = len(pl.cases)
    state = {"finished": sum(len(pl.batches[b]) for b in done)}
    if progress:
        progress(state["finished"], total)

    def finished(b: int) -> None:
        done.add(b)
        state["finished"] += len(pl.batches[b])
        write_index(sdir, sweep.sweep_hash, pl.batch_size, len(pl.batches), sorted(done))
        if progress:
            progress(state["finished"], total)

    todo = [b for b in range(len(pl.batches)) if b not in done]
    if client is not None:
        from .dask import run_batches

        ran = run_batches(client, pl, sdir, sweep.sweep_hash, todo, arch, threads or 1, finished)
    else:
        for b in todo:
            idx = pl.batches[b]
            n_steps = pl.cases[idx[0]].numerics.n_steps

            def cb(k, _n, base=state["finished"], size=len(idx), n_steps=n_steps):
                if progress:
                    progress(base + size * k / n_steps, total)

            res = run_batch_results(pl, b, engine, arch, threads, cb)
            write_shard(shard_path(sdir, b), res, sweep.sweep_hash, b, idx)
            finished(b)
        ran = len(todo)
    results = _write_store(store, sdir, sweep, pl, sorted(done), provenance)
    warn_unsteady(results)
    cases = results.data["is_baseline"] == 0
    return {**summary, "unsteady_instances": int(np.count_nonzero(results.data["steady"][cases] == 0)),
            "batches_run": ran, "elapsed_s": time.perf_counter() - t0, "resumed": ran < len(pl.batches)}


def assemble(sdir: Path, sweep: Sweep, pl: Plan) -> Results:
    """Join the shards in global instance order; compute delta_wob against each instance's own baseline."""
    parts = []
    for b, idx in enumerate(pl.batches):
        path = shard_path(sdir, b)
        if not shard_ok(path, sweep.sweep_hash, idx):
            raise SweepError(f"shard {str(path)!r} is missing or incomplete; rerun the sweep to finish it")
        parts.append((idx, read_shard(path)))
    order = np.argsort(np.concatenate([np.array(idx) for idx, _ in parts]), kind="stable")
    n_time = max(r.time_s.size for _, r in parts)
    time_s = max((r.time_s for _, r in parts), key=len)
    shared = all(np.array_equal(r.md_m, parts[0][1].md_m) for _, r in parts)
    n_node = max(r.md_m.shape[-1] for _, r in parts)
    data = {}
    for name in parts[0][1].data:
        dims = SCHEMA[name][0]
        arrs = [r.data[name] for _, r in parts]
        if len(dims) == 2 and dims[1] in ("time_s", "md_m"):
            width = n_time if dims[1] == "time_s" else n_node
            data[name] = pad_ragged(arrs, width)[order]
        elif name == "shaker_positions_m":
            data[name] = pad_ragged(arrs)[order]
        else:
            data[name] = np.concatenate(arrs)[order]
    strings = {k: list(np.concatenate([np.array(r.strings[k], dtype=object) for _, r in parts])[order])
               for k in parts[0][1].strings}
    base = pl.baseline_index
    data["baseline_index"] = base
    data["baseline_wob_mean_n"] = data["wob_mean_n"][base]
    data["delta_wob_n"] = data["wob_mean_n"] - data["wob_mean_n"][base]
    if shared:
        md = parts[0][1].md_m
    else:
        md = pad_ragged([np.broadcast_to(r.md_m, (r.n_instances, r.md_m.shape[-1])) for _, r in parts], n_node)[order]
    per_batch = ("batch_id", "instances", "elapsed_s", "arch", "host")
    attrs = {k: v for k, v in parts[0][1].attrs.items() if k not in per_batch}
    attrs["elapsed_s"] = float(sum(r.attrs.get("elapsed_s", 0.0) for _, r in parts))
    # where and how each batch ran (a resumed or distributed sweep may mix machines and archs)
    attrs["batch_provenance"] = json.dumps([
        {"batch": b, "arch": str(r.attrs.get("arch", "")), "host": str(r.attrs.get("host", "")),
         "elapsed_s": float(r.attrs.get("elapsed_s", 0.0))} for b, (_, r) in enumerate(parts)])
    return Results(time_s=time_s, md_m=md, data=data, strings=strings, attrs=attrs)
