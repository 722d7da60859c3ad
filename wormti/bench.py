"""Throughput benchmark: node-updates per second of the Taichi engine and the NumPy reference on one batch.

Full physics: a curved well (vertical, 3 deg/30 m build to horizontal, hold), stick-slip friction, three
earthworm shakers switched on at t = 0, drag; instances differ in friction and amplitude. Both engines
advance the same batch in the same process; compile time is excluded (a warm-up launch first).
"""

from __future__ import annotations

import time

import numpy as np

from . import backend
from .batch import Batch, build_batch
from .casefile import load_case


def bench_batch(instances: int = 1024, nodes: int = 601, steps: int = 2000) -> Batch:
    """B instances of an N-node curved-well case with three shakers, `steps` steps long."""
    if instances < 1 or nodes < 8 or steps < 1:
        raise ValueError("bench needs --instances >= 1, --nodes >= 8 and --steps >= 1")
    h = 5.0
    td = (nodes - 1) * h
    kick = round(td / 6 / h) * h
    sets = [
        'well.profile="build"', f"well.td_m={td}", f"well.kickoff_m={kick}", "well.build_rate_deg_per_30m=3.0",
        "well.landing_inc_deg=90", 'tools.arrangement="earthworm"',
        f"tools.shaker_positions_m=[{0.25 * td:.1f}, {0.5 * td:.1f}, {0.75 * td:.1f}]",
        "tools.start_s=0", "numerics.settle_s=0", f"numerics.duration_s={steps * 5e-4}",
        "numerics.output_interval_s=0.01",
    ]
    base, _ = load_case(None, sets)
    from dataclasses import replace

    rng = np.random.default_rng(1234)
    mus = rng.uniform(0.30, 0.40, instances)
    amps = rng.uniform(2e6, 6e6, instances)
    cases = [
        replace(base, friction=replace(base.friction, static=float(m), dynamic=float(m) - 0.1),
                tools=replace(base.tools, pressure_amplitude_pa=float(a)))
        for m, a in zip(mus, amps)
    ]
    return build_batch(cases)


def run_bench(instances: int = 1024, nodes: int = 601, steps: int = 2000, arch: str = "cpu",
              threads: int | None = None, reference_steps: int | None = None) -> dict:
    """Measure both engines on the same batch; returns the figures of `wormti bench --json`."""
    batch = bench_batch(instances, nodes, steps)
    cfg = backend.init(arch, threads)
    from . import kernels

    B, N, S = batch.n_instances, batch.n_nodes, batch.n_shakers
    eng = kernels.engine_for(B, N, S)
    eng.load(batch)
    every = batch.output_every
    eng.advance(0, every, B, N, S, batch.time_step_s, every, 0)  # compile + warm-up
    kernels.ti.sync()
    t0 = time.perf_counter()
    eng.advance(every, steps, B, N, S, batch.time_step_s, every, 0)
    kernels.ti.sync()
    t_engine = time.perf_counter() - t0

    from .reference import Reference

    ref = Reference(batch)
    k_ref = reference_steps or max(5, min(steps, 200))
    ref.step()
    t0 = time.perf_counter()
    for _ in range(k_ref):
        ref.step()
    t_ref = time.perf_counter() - t0
    rate = B * N * steps / t_engine
    rate_ref = B * N * k_ref / t_ref
    return {
        "node_updates_per_s": rate,
        "reference_node_updates_per_s": rate_ref,
        "speedup": rate / rate_ref,
        "instances": B,
        "nodes": N,
        "steps": steps,
        "reference_steps": k_ref,
        "arch": cfg.arch,
        "threads": backend.threads_in_use() if cfg.arch == "cpu" else None,
        "engine_seconds": t_engine,
        "reference_seconds": t_ref,
    }
