"""A sweep planned for running: every instance (points, then baselines), batched by static choices, and
what it will cost (memory, node-updates, time) and store (parameter columns)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..engine.backend import GPU_ARCHS
from ..engine.layout import batch_bytes
from ..model.case import Case, n_elements
from ..numerics.batch import batch_key, with_baselines
from ..units import unit_of_key
from .sweepfile import Point, Sweep, SweepError, expand, point_case


@dataclass
class Plan:
    """Every instance (sweep points first, then baselines) and how they are batched."""

    cases: list[Case]
    points: list[Point | None]          # None for a baseline
    baseline_index: np.ndarray          # (I,) global index of each instance's baseline
    batches: list[list[int]]            # global instance indices per batch
    batch_size: int = 0                 # the most instances per batch the plan was made with

    @property
    def n_points(self) -> int:
        return sum(p is not None for p in self.points)


BATCH_SIZE = {"cpu": 512, "gpu": 4096}
"""Default instances per engine launch: a CPU batch of 512 keeps both cores busy; a GPU wants thousands of
thread blocks (one per instance) in flight."""


def default_batch_size(arch: str) -> int:
    return BATCH_SIZE["gpu" if arch in GPU_ARCHS else "cpu"]


def plan(sweep: Sweep, batch_size: int = BATCH_SIZE["cpu"]) -> Plan:
    """Expand, add one baseline per distinct tools-off case, group into batches of compatible instances."""
    if batch_size < 1:
        raise SweepError("--batch-size must be >= 1")
    points = expand(sweep)
    axes_by_key = {k: a for a in sweep.axes for k in a.keys}
    cases = [point_case(sweep, p, axes_by_key) for p in points]
    if len({c.numerics.output_interval_s for c in cases}) > 1:
        raise SweepError("numerics.output_interval_s must be the same for every instance of a sweep")
    all_cases, flags, base_idx = with_baselines(cases)
    all_points: list[Point | None] = list(points) + [None] * (len(all_cases) - len(points))
    groups: dict[Any, list[int]] = {}
    for i, c in enumerate(all_cases):
        groups.setdefault(batch_key(c), []).append(i)
    batches = [idx[s : s + batch_size] for idx in groups.values() for s in range(0, len(idx), batch_size)]
    return Plan(all_cases, all_points, base_idx, batches, batch_size)


# ----------------------------------------------------------------------------- estimates


def n_samples(case: Case) -> int:
    """Output samples of a case's run, t = 0 included."""
    return case.numerics.n_steps // case.numerics.output_every + 1


def plan_batch_bytes(pl: Plan, batch: list[int]) -> int:
    """`engine.layout.batch_bytes` of one batch of the plan (its instances share nodes and samples)."""
    c = pl.cases[batch[0]]
    shakers = max(len(pl.cases[i].tools.shaker_positions_m) for i in batch)
    return batch_bytes(len(batch), n_elements(c) + 1, n_samples(c), max(shakers, 1))


def available_memory_bytes() -> int:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def peak_batch_bytes(pl: Plan) -> int:
    """The memory of the plan's largest batch (bytes, an upper estimate)."""
    return max(plan_batch_bytes(pl, b) for b in pl.batches)


def check_fits(need_bytes: float, per_instance_bytes: float, what: str, option: str, fraction: float = 0.5) -> None:
    """SweepError when `what` (needing `need_bytes`) exceeds `fraction` of the available memory, naming the
    value of `option` (instances) that fits."""
    avail = available_memory_bytes() * fraction
    if need_bytes > avail:
        raise SweepError(f"{what} needs about {need_bytes / 2**30:.1f} GiB, more than half the available memory "
                         f"({avail / 2**30:.1f} GiB); use {option} {max(1, int(avail // per_instance_bytes))}")


def check_memory(pl: Plan, batch_size: int) -> None:
    """Refuse a batch size whose batches would not fit in half the available memory."""
    big = max(pl.batches, key=lambda b: plan_batch_bytes(pl, b))
    need = plan_batch_bytes(pl, big)
    check_fits(need, need / len(big), f"a batch of {batch_size} instances", "--batch-size")


ASSUMED_CPU_RATE = 2.0e8
"""Node-updates/s per CPU thread assumed by `dry_run_estimate` (about 2.2e8 per core measured on the 2-core CI
machine: docs/performance.md)."""


ASSUMED_TURNING_COST = 11.0
"""The cost of a turning node-update (engineering.md §18) in axial ones, for `dry_run_estimate`: 9-12x measured on
the rocking sweeps (sweeps/rocking_*.toml, 16 instances at 5 m, 2-core AMD EPYC, 2026-12-24: well_4200 133-137 s and
the horizontal 125 s, against this estimate's 163 and 116 s; `wormti bench --rotation rocking` gives ~5x on its
shorter, stuck-start batch: docs/performance.md)."""


def dry_run_estimate(pl: Plan, arch: str = "cpu", threads: int | None = None) -> dict:
    """What a sweep would cost: {'node_updates', 'estimated_seconds' (None off the CPU: no GPU rate has been
    measured; a turning case's node-updates count ASSUMED_TURNING_COST each), 'threads', 'assumed_rate_per_thread',
    'peak_batch_bytes'}."""
    thr = threads or os.cpu_count() or 1
    work = node_updates(pl)
    turning = float(sum((n_elements(pl.cases[i]) + 1) * pl.cases[i].numerics.n_steps for b in pl.batches
                        if any(pl.cases[i].rotation.active for i in b) for i in b))  # a turning batch: all of it
    cost = work + (ASSUMED_TURNING_COST - 1.0) * turning
    return {
        "node_updates": work,
        "estimated_seconds": cost / (ASSUMED_CPU_RATE * thr) if arch == "cpu" else None,
        "threads": thr if arch == "cpu" else None,
        "assumed_rate_per_thread": ASSUMED_CPU_RATE if arch == "cpu" else None,
        "peak_batch_bytes": peak_batch_bytes(pl),
    }


def node_updates(pl: Plan) -> float:
    return float(sum((n_elements(c) + 1) * c.numerics.n_steps for c in pl.cases))


def param_columns(sweep: Sweep, pl: Plan) -> dict[str, tuple[np.ndarray, str, dict]]:
    """One 1-D column per swept key along `instance`: name -> (values, units, attrs). Baselines: NaN / ''."""
    cols = {}
    n_inst = len(pl.cases)
    for key in sweep.swept_keys:
        vals = [None if p is None else dict(p.values)[key] for p in pl.points]
        sample = next(v for v in vals if v is not None)
        units = unit_of_key(key)
        if isinstance(sample, str):
            cols[key] = (np.array(["" if v is None else v for v in vals], dtype=object), "1", {})
        elif isinstance(sample, list):
            uniq = []
            for v in vals:
                if v is not None and v not in uniq:
                    uniq.append(v)
            idx = np.array([-1 if v is None else uniq.index(v) for v in vals], dtype=np.int64)
            cols[key] = (idx, "1", {"values": json.dumps(uniq), "long_name": f"index into the values of {key}"})
        else:
            cols[key] = (np.array([np.nan if v is None else float(v) for v in vals]), units, {})
        assert cols[key][0].shape == (n_inst,)
    return cols


def sweep_summary(sweep: Sweep, pl: Plan) -> dict:
    return {
        "name": sweep.name,
        "instances": pl.n_points,
        "baselines": len(pl.cases) - pl.n_points,
        "batches": len(pl.batches),
        "batch_sizes": [len(b) for b in pl.batches],
        "swept_keys": list(sweep.swept_keys),
        "node_updates": node_updates(pl),
    }
