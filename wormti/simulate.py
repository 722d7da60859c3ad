"""Run cases end to end: build the batch (each case with its tools-off baseline), advance it, reduce to Results.

The layer between the engine and the studies: it imports the model, numerics, engine and io."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from .engine import backend
from .errors import InputError
from .io.results import Results
from .model.case import Case
from .numerics.batch import Batch, build_batch, with_baselines
from .numerics.discretise import PlausibilityWarning, yield_force_per_node_n
from .numerics.outputs import RawOutputs, UnsteadyWarning, rocked_window, unsteady_message

ProgressFn = Callable[[int, int], None]
"""progress(steps_done, steps_total)."""


def run_raw(batch: Batch, engine: str = "taichi", arch: str = "cpu", threads: int | None = None,
            progress: ProgressFn | None = None) -> RawOutputs:
    """Advance a batch on the Taichi engine or the NumPy reference."""
    cb = None if progress is None else (lambda k: progress(k, batch.n_steps))
    if engine == "reference":
        from .engine.reference import Reference

        return Reference(batch).run(cb)
    if engine != "taichi":
        raise InputError(f"engine {engine!r}: choose taichi or reference")
    backend.init(arch, threads)
    from .engine.engine import run_batch

    return run_batch(batch, cb)


def run_raw_many(batches: Sequence[Batch], engine: str = "taichi", arch: str = "cpu", threads: int | None = None,
                 progress: ProgressFn | None = None) -> list[RawOutputs]:
    """Advance batches that share time step, step count, output interval and law (`engine.launch_key`) but may
    differ in node count, in one Taichi engine launch (per output chunk) -> one RawOutputs per batch, each that of
    `run_raw` of the batch alone, bit for bit. The reference runs them one by one."""
    batches = list(batches)
    if not batches:
        return []
    n_steps = batches[0].n_steps
    cb = None if progress is None else (lambda k: progress(k, n_steps))
    if engine == "reference":
        return [run_raw(b, engine, arch, threads, progress) for b in batches]
    if engine != "taichi":
        raise InputError(f"engine {engine!r}: choose taichi or reference")
    backend.init(arch, threads)
    from .engine.engine import run_batches

    return run_batches(batches, cb)


def _batch_of(cases: list[Case], baselines: bool) -> tuple[Batch, np.ndarray]:
    """The batch of `cases` (followed by their tools-off baselines if `baselines`) and each instance's baseline."""
    if baselines:
        allc, flags, index = with_baselines(cases)
    else:
        allc, flags, index = cases, [False] * len(cases), np.arange(len(cases))
    return build_batch(allc, flags), index


def simulate(cases: Case | Sequence[Case], engine: str = "taichi", arch: str = "cpu", threads: int | None = None,
             progress: ProgressFn | None = None, baselines: bool = True) -> Results:
    """Simulate one or many cases in one batch (plus baselines) -> Results with an `instance` axis."""
    cases = [cases] if isinstance(cases, Case) else list(cases)
    batch, index = _batch_of(cases, baselines)
    t0 = time.perf_counter()
    raw = run_raw(batch, engine, arch, threads, progress)
    elapsed = time.perf_counter() - t0
    res = Results.from_raw(batch, raw, index, elapsed_s=elapsed, arch=arch if engine == "taichi" else "numpy-reference")
    warn_unsteady(res)
    warn_yield(res, batch)
    return res


def simulate_many(groups: Sequence[Sequence[Case]], engine: str = "taichi", arch: str = "cpu",
                  threads: int | None = None, progress: ProgressFn | None = None, baselines: bool = True
                  ) -> list[Results]:
    """`simulate` of each list of cases in `groups` (each one batch: one node count), the batches that share time
    step, step count, output interval and law in one engine launch -> one Results per group, each equal to
    `simulate(group)` (bit for bit; `elapsed_s` is that of the launch)."""
    from .engine.engine import launch_key

    built = []
    for cases in groups:
        built.append(_batch_of(list(cases), baselines))
    launches: dict[tuple, list[int]] = {}
    for i, (b, _) in enumerate(built):
        launches.setdefault(launch_key(b), []).append(i)
    out: list[Results | None] = [None] * len(built)
    label = arch if engine == "taichi" else "numpy-reference"
    for ix in launches.values():
        t0 = time.perf_counter()
        raws = run_raw_many([built[i][0] for i in ix], engine, arch, threads, progress)
        elapsed = time.perf_counter() - t0
        for i, raw in zip(ix, raws):
            batch, index = built[i]
            res = Results.from_raw(batch, raw, index, elapsed_s=elapsed, arch=label)
            warn_yield(res, batch)
            out[i] = res
        warn_unsteady(*[out[i] for i in ix])  # one warning for the launch: its batches share the duration
    return out


def warn_yield(res: Results, batch: Batch) -> None:
    """One PlausibilityWarning when a node's max tension or compression exceeds its section's pipe-body yield
    (engineering.md §15): the linear-elastic string no longer holds there."""
    worst, count = None, 0
    for i, (case, grid) in enumerate(zip(batch.cases, batch.grids)):
        y = yield_force_per_node_n(case, grid)
        load = np.maximum(res.data["max_tension_n"][i], -res.data["min_tension_n"][i])
        ratio = np.where(np.isfinite(load), load / y, 0.0)
        p = int(np.argmax(ratio))
        if ratio[p] > 1:
            count += 1
            if worst is None or ratio[p] > worst[0]:
                worst = (ratio[p], load[p], grid.s_m[p], y[p])
    if worst:
        warnings.warn(f"{count} of {len(batch.cases)} instance(s) load the pipe beyond its body yield: up to "
                      f"{worst[1] * 1e-3:.6g} kN at {worst[2]:.0f} m against {worst[3] * 1e-3:.6g} kN "
                      "(string.sections grade / yield_strength_pa); the elastic model does not hold there",
                      PlausibilityWarning, stacklevel=3)


def warn_unsteady(*res: Results) -> None:
    """One UnsteadyWarning for the non-baseline instances of `res` (runs of one duration) whose WOB still drifts
    (engineering.md §11)."""
    own = [r.data["is_baseline"] == 0 for r in res]

    def column(key):  # (instances of all res,) without the baselines
        return np.concatenate([np.asarray(r.data[key])[o] for r, o in zip(res, own)])

    steady = column("steady") != 0
    tops = np.concatenate([np.asarray(r.strings["rotation_top"])[o] for r, o in zip(res, own)])
    late = (tops == "rocking") & ~steady
    window = rocked_window(column("start_s")[late], column("eval_start_s")[late],
                           column("rotation_start_s")[late]) if late.any() else None
    msg = unsteady_message(steady, float(res[0].time_s[-1]), rocked=window)
    if msg:
        warnings.warn(msg, UnsteadyWarning, stacklevel=3)


def provenance(res: dict, arch: str) -> dict:
    """Attributes stored with every results file: the resolved case (TOML), its hash, versions, arch."""
    from ._version import __version__
    from .model.casefile import case_hash, resolved_toml

    ti = backend.taichi()
    return {
        "case_toml": resolved_toml(res),
        "case_hash": case_hash(res),
        "case_name": res["name"],
        "wormti_version": __version__,
        "taichi_version": ".".join(map(str, ti.__version__)),
        "arch": arch,
        "threads": backend.threads_in_use(),
    }


def sweep_provenance(sweep, arch: str) -> dict:
    """Provenance of a sweep store: the base case as `base_case_toml` / `base_case_hash`, versions, arch."""
    prov = provenance({"name": sweep.name, **sweep.base_raw}, arch)
    prov.pop("case_name")
    prov["base_case_toml"] = prov.pop("case_toml")
    prov["base_case_hash"] = prov.pop("case_hash")
    return prov


def run_cases(cases, baseline_flags, engine: str = "taichi", arch: str = "cpu", threads: int | None = None,
              progress: Callable[[int, int], None] | None = None) -> Results:
    """Results of one batch of cases as given, baselines flagged (a sweep's batch, here or in a Dask worker);
    `delta_wob` is filled in when the sweep's store is assembled (baselines may sit in other batches)."""
    batch = build_batch(list(cases), list(baseline_flags))
    t0 = time.perf_counter()
    raw = run_raw(batch, engine, arch, threads, progress)
    res = Results.from_raw(batch, raw, np.arange(len(cases)), elapsed_s=time.perf_counter() - t0, arch=arch)
    warn_yield(res, batch)
    return res
