"""Throughput benchmark: node-updates per second of the Taichi engine and the NumPy reference on one batch.

Full physics: a curved well (vertical, 3 deg/30 m build to horizontal, hold), stick-slip friction, three
earthworm shakers switched on at t = 0, drag; instances differ in friction and amplitude. Both engines
advance the same batch in the same process; compile time is excluded (a warm-up launch first).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..engine import backend
from ..engine.backend import GPU_ARCHS
from ..engine.layout import batch_bytes, block_shape
from ..errors import InputError
from ..model.case import Numerics
from ..model.casefile import load_case
from ..numerics.batch import Batch, build_batch
from .plan import check_fits

DISTINCT = 1024
"""Distinct instances built (discretised, statics solved); a larger batch repeats them (same work per node)."""
OUTPUT_INTERVAL_S = 0.01
"""The bench batch's output interval (as a run's default): its samples count in memory and in the work."""
GPU_INSTANCES = (1024, 8192, 32768)
GPU_NODES = 841
"""`wormti bench --arch cuda` defaults: the 4200 m well at 5 m, from a GPU-filling batch down."""


ROTATIONS = ("fixed", "constant", "rocking")
"""`wormti bench --rotation`: the top drive of the bench batch (engineering.md §18; rocking and constant at the
`[rotation]` defaults: 360 degrees each way every 10 s, `drilling.rpm`)."""


def bench_batch(instances: int = 1024, nodes: int = 601, steps: int = 2000, rotation: str = "fixed") -> Batch:
    """B instances of an N-node curved-well case with three shakers, `steps` steps long, its top `rotation`."""
    if instances < 1 or nodes < 8 or steps < 1:
        raise InputError("bench needs --instances >= 1, --nodes >= 8 and --steps >= 1")
    if rotation not in ROTATIONS:
        raise InputError(f"bench --rotation {rotation!r}: choose {', '.join(ROTATIONS)}")
    if instances > DISTINCT:
        return bench_batch(DISTINCT, nodes, steps, rotation).select(np.arange(instances) % DISTINCT)
    h = Numerics.node_spacing_m  # the defaults: 5 m, 5e-4 s
    td = (nodes - 1) * h
    kick = round(td / 6 / h) * h
    sets = [
        'well.profile="build"', f"well.td_m={td}", f"well.kickoff_m={kick}", "well.build_rate_deg_per_30m=3.0",
        "well.landing_inc_deg=90", 'tools.arrangement="earthworm"',
        f"tools.shaker_positions_m=[{0.25 * td:.1f}, {0.5 * td:.1f}, {0.75 * td:.1f}]",
        "tools.start_s=0", "numerics.settle_s=0", f"numerics.duration_s={steps * Numerics.time_step_s}",
        f"numerics.output_interval_s={OUTPUT_INTERVAL_S}",
        # the paper's start, fixed so timings compare across versions whatever the default protocol
        'drilling.initial_state="static_limit"', "drilling.initial_wob_n=0",
    ]
    if rotation != "fixed":
        sets.append(f'rotation.top="{rotation}"')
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


def time_engine(batch: Batch, block_threads: int | None = None) -> float:
    """Seconds the Taichi engine takes for the batch's steps after a one-sample warm-up (compile excluded)."""
    from ..engine.engine import engine_for

    ti = backend.taichi()
    eng = engine_for(batch.n_instances, batch.n_nodes, batch.n_shakers)
    shared = eng.block_threads
    eng.block_threads = block_threads  # the engine is shared with later runs: its own setting is restored
    try:
        eng.load(batch)
        every = batch.output_every
        eng.advance(0, every)  # compile + warm-up
        ti.sync()
        t0 = time.perf_counter()
        for k, n in eng.chunks(every, batch.n_steps):  # in a run's launches
            eng.advance(k, n)
        ti.sync()
        return time.perf_counter() - t0
    finally:
        eng.block_threads = shared


def time_reference(batch: Batch, steps: int) -> tuple[float, int]:
    """(seconds, instances) of `steps` NumPy reference steps on at most DISTINCT of the batch's instances
    (its rate per node-update does not grow with the batch; a GPU-sized batch would take minutes)."""
    from ..engine.reference import Reference

    if batch.n_instances > DISTINCT:
        batch = batch.select(np.arange(DISTINCT))
    ref = Reference(batch)
    ref.step()
    t0 = time.perf_counter()
    for _ in range(steps):
        ref.step()
    return time.perf_counter() - t0, batch.n_instances


def _engine_runs(base, sizes, nodes: int, steps: int, block_threads: int | None,
                 done: Callable[[int], None]) -> list[dict]:
    """Time the engine on the first B instances of `base` (repeated past its own) for each batch size B; one
    {"instances", "node_updates_per_s", "engine_seconds"} per size, smallest first; done(k) after the k-th."""
    runs = []
    for B in sorted(set(sizes), reverse=True):  # largest first: one engine's fields (and kernels) serve all
        batch = base if B == base.n_instances else base.select(np.arange(B) % base.n_instances)
        t_engine = time_engine(batch, block_threads)
        runs.append({"instances": B, "node_updates_per_s": B * nodes * steps / t_engine,
                     "engine_seconds": t_engine})
        done(len(runs))
    return sorted(runs, key=lambda r: r["instances"])


def _against_axial(runs: list[dict], base, sizes, nodes: int, steps: int, block_threads) -> None:
    """Time the axial engine on the bench batch with its top fixed and the turning `base` again (alternated:
    turning, axial, turning; the better turning run kept), and add the axial rate and the time ratio to `runs`."""
    axial = _engine_runs(bench_batch(min(max(sizes), DISTINCT), nodes, steps), sizes, nodes, steps,
                         block_threads, lambda k: None)
    again = _engine_runs(base, sizes, nodes, steps, block_threads, lambda k: None)
    for r, a, r2 in zip(runs, axial, again):
        r["engine_seconds"] = min(r["engine_seconds"], r2["engine_seconds"])
        r["node_updates_per_s"] = r["instances"] * nodes * steps / r["engine_seconds"]
        r["axial_node_updates_per_s"] = a["node_updates_per_s"]
        r["rotation_time_ratio"] = a["node_updates_per_s"] / r["node_updates_per_s"]


def run_bench(instances: int | tuple[int, ...] | None = None, nodes: int | None = None, steps: int = 2000,
              arch: str = "cpu", threads: int | None = None, reference_steps: int | None = None,
              block_threads: int | None = None, progress: Callable[[int, int], None] | None = None,
              rotation: str = "fixed") -> dict:
    """Measure the engine on one or several batch sizes and the reference once; `wormti bench --json`.

    progress(done, total) after building the batch, after each size and after the reference. With a turning
    `rotation` the axial engine is timed on the same batch with its top fixed too, alternated with the turning one
    (`rotation_time_ratio`: the turning run's time per node-update over the axial run's).

    Defaults: B = 1024, N = 601 on the CPU; B in GPU_INSTANCES, N = GPU_NODES on a GPU arch. With one
    batch size the figures are top-level keys; with several, `runs` lists one entry per size and the
    top-level figures are those of the largest.
    """
    gpu = arch in GPU_ARCHS
    sizes = (instances,) if isinstance(instances, int) else tuple(instances or (GPU_INSTANCES if gpu else (1024,)))
    nodes = nodes or (GPU_NODES if gpu else 601)
    if block_threads is not None and not gpu:
        raise InputError("--block-threads applies to the GPU kernel: use it with --arch cuda or vulkan")
    if min(sizes) < 1:
        raise InputError("bench needs --instances >= 1")
    cfg = backend.init(arch, threads)  # an unavailable arch fails here, before the batch is built
    need = batch_bytes(max(sizes), nodes, steps // round(OUTPUT_INTERVAL_S / Numerics.time_step_s) + 1, 3)
    check_fits(need, need / max(sizes), f"a bench of {max(sizes)} instances x {nodes} nodes", "--instances")
    # the distinct instances are built once (discretisation and statics take ~15 ms each); each size takes
    # the first B of them, repeated when B exceeds them
    total = len(set(sizes)) + 2

    def done(k: int) -> None:
        if progress is not None:
            progress(k, total)

    base = bench_batch(min(max(sizes), DISTINCT), nodes, steps, rotation)
    done(1)
    runs = _engine_runs(base, sizes, nodes, steps, block_threads, lambda k: done(1 + k))
    if rotation != "fixed":
        _against_axial(runs, base, sizes, nodes, steps, block_threads)
    k_ref = reference_steps or max(5, min(steps, 200))
    t_ref, b_ref = time_reference(base, k_ref)
    done(total)
    rate_ref = b_ref * nodes * k_ref / t_ref
    for r in runs:
        r["speedup"] = r["node_updates_per_s"] / rate_ref
    top = max(runs, key=lambda r: r["instances"])
    out = {
        **top,
        "reference_node_updates_per_s": rate_ref,
        "nodes": nodes,
        "steps": steps,
        "reference_steps": k_ref,
        "reference_instances": b_ref,
        "reference_seconds": t_ref,
        "rotation": rotation,
        "arch": cfg.arch,
        "threads": backend.threads_in_use() if cfg.arch == "cpu" else None,
    }
    if gpu:
        T, npt = block_shape(nodes, block_threads)
        out.update(block_threads=T, nodes_per_thread=npt)
    out["device"] = backend.device_name()
    if len(runs) > 1:
        out["runs"] = runs
    return out


def bench_lines(r: dict) -> list[tuple[str, str]]:
    """The (label, text) lines of `wormti bench` for `run_bench`'s result `r` (label width 10): the batch, each
    batch size's engine rate and speed-up, the reference's rate, the device."""
    where = f"{r['threads']} threads" if r["threads"] else \
        f"{r['block_threads']} threads x {r['nodes_per_thread']} nodes per instance block"
    top = "" if r.get("rotation", "fixed") == "fixed" else f", top {r['rotation']}"
    return [("batch", f"B x {r['nodes']} nodes, curved well, stick-slip, 3 shakers{top}, {r['steps']} steps, "
                      f"{r['arch']} ({where})"),
            *(("engine", f"B = {run['instances']:6d}: {run['node_updates_per_s']:.3e} node-updates/s  "
                         f"({run['speedup']:.1f}x the reference)") for run in r.get("runs", [r])),
            *(("axial", f"B = {run['instances']:6d}: {run['axial_node_updates_per_s']:.3e} node-updates/s with the "
                        f"top fixed: the turning run takes {run['rotation_time_ratio']:.2f}x its time per node-update")
              for run in r.get("runs", [r]) if "rotation_time_ratio" in run),
            ("reference", f"{r['reference_node_updates_per_s']:.3e} node-updates/s  ({r['reference_steps']} steps on "
                          f"{r['reference_instances']} instances, NumPy)"),
            ("device", r["device"])]
