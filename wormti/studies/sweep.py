"""`wormti sweep` in the library: a sweep file planned for running (batch size, memory check), its dry-run
estimate, and its run into a results store, each with what it reports."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..engine import backend
from ..simulate import sweep_provenance
from .plan import Plan, check_memory, default_batch_size, dry_run_estimate, plan, sweep_summary
from .runner import run_sweep, started_batch_size
from .sweepfile import Sweep, load_sweep


@dataclass(frozen=True)
class PlannedSweep:
    """A sweep file's sweep, its plan and the plan's summary (`sweep_summary`)."""

    sweep: Sweep
    plan: Plan
    summary: dict[str, Any]


def plan_sweep(path: str | Path, sets: Sequence[str] = (), store: str | Path | None = None,
               batch_size: int | None = None, arch: str = "cpu") -> PlannedSweep:
    """Load the sweep file at `path` (with `--set` overrides) and plan it in batches of `batch_size` (default:
    that of an interrupted run into `store`, whose finished batches are then reused, else the arch's default);
    refuse batches that would not fit in memory."""
    sw = load_sweep(path, list(sets))
    size = batch_size or (started_batch_size(store, sw) if store is not None else None) or default_batch_size(arch)
    pl = plan(sw, size)
    summary = sweep_summary(sw, pl)
    check_memory(pl, size)
    return PlannedSweep(sw, pl, summary)


@dataclass(frozen=True)
class DryRun:
    """What a planned sweep would run and cost (`dry_run`), nothing run."""

    summary: dict[str, Any]
    estimate: dict[str, Any]   # `dry_run_estimate`
    arch: str
    output: str

    def to_json(self) -> dict[str, Any]:
        """The JSON object of `wormti sweep --dry-run --json`: the plan's summary with the estimate."""
        e = self.estimate
        return {**self.summary, "estimated_seconds": e["estimated_seconds"], "peak_batch_bytes": e["peak_batch_bytes"],
                "output": self.output}

    def lines(self) -> list[tuple[str, str]]:
        """(label, text) lines: instances, swept keys, batches, the time (on the CPU) and peak memory."""
        s, e = self.summary, self.estimate
        where = (f"{e['estimated_seconds']:.3g} s on {e['threads']} CPU thread(s) at "
                 f"{e['assumed_rate_per_thread']:.1e} node-updates/s each" if e["estimated_seconds"] is not None
                 else f"{e['node_updates']:.3g} node-updates on {self.arch} (no measured rate to time them)")
        return [("sweep", f"{s['name']}: {s['instances']} instances + {s['baselines']} baselines"),
                ("swept keys", ", ".join(s["swept_keys"]) or "(none)"),
                ("batches", f"{s['batches']} (sizes {s['batch_sizes']})"),
                ("estimate", f"{where}; peak batch memory {e['peak_batch_bytes'] / 2**20:.0f} MiB")]


def dry_run(planned: PlannedSweep, output: str | Path, arch: str = "cpu", threads: int | None = None) -> DryRun:
    """The dry run of `planned` into `output` on `arch` with `threads` CPU threads."""
    return DryRun(planned.summary, dry_run_estimate(planned.plan, arch, threads), arch, str(output))


@dataclass(frozen=True)
class SweepRun:
    """A sweep run into its store (`run_planned`): `info` is `runner.run_sweep`'s record of it."""

    name: str
    info: dict[str, Any]

    def to_json(self, figure: str | None = None) -> dict[str, Any]:
        """The JSON object of `wormti sweep --json`: the run's record and the figure drawn (or None)."""
        return {**self.info, "figure": figure}

    def lines(self) -> list[tuple[str, str]]:
        """(label, text) lines: instances and batches run (or already complete), elapsed time, the store."""
        i = self.info
        how = "already complete" if i["batches_run"] == 0 else f"ran {i['batches_run']} of {i['batches']} batches"
        return [("sweep", f"{self.name}: {i['instances']} instances + {i['baselines']} baselines ({how})"),
                ("elapsed", f"{i['elapsed_s']:.1f} s"), ("store", str(i["output"]))]


def run_planned(planned: PlannedSweep, store: str | Path, arch: str = "cpu", threads: int | None = None,
                force: bool = False, progress: Callable[[float, int], None] | None = None,
                scheduler: str | None = None) -> SweepRun:
    """Run the missing batches of `planned` into `store` (here on `arch`, or on the Dask cluster `scheduler`),
    with the sweep's provenance; `progress(instances done, total)`."""
    if not scheduler:
        backend.init(arch, threads)
    info = run_sweep(planned.sweep, planned.plan, store, arch=arch, threads=threads, force=force, progress=progress,
                     provenance=sweep_provenance(planned.sweep, arch), scheduler=scheduler)
    return SweepRun(planned.sweep.name, info)
