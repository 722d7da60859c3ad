"""`wormti sweep`, `wormti info`, `wormti table`."""

from __future__ import annotations

import json

import click
import numpy as np

from wormti.results import open_results

from .common import case_options, emit_json, engine_options, fail, handles_errors, json_option, progress_bar

ASSUMED_RATE = 2.0e8
"""Node-updates/s per CPU thread assumed by --dry-run's time estimate (see README, Performance)."""


@click.command()
@click.argument("sweep_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True, help="The results store (HDF5).")
@case_options
@click.option("--batch-size", type=click.IntRange(min=1), default=None,
              help="Instances per engine launch (default 512 on the CPU, 4096 on a GPU arch).")
@engine_options
@click.option("--dry-run", is_flag=True, help="Print instances, batches and estimates; run nothing.")
@click.option("--force", is_flag=True, help="Overwrite a store or shards written by a different sweep file.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run the batches on a Dask cluster: a scheduler address (tcp://host:8786) or local[:N] "
                   "(N single-threaded worker processes here).")
@json_option
@handles_errors
def sweep(sweep_file, output, sets, batch_size, arch, threads, dry_run, force, scheduler, as_json):
    """Run the grid / Monte-Carlo study SWEEP_FILE into one results store (resumes an interrupted run)."""
    from wormti import backend
    from wormti.results import check_writable
    from wormti.sweep import bytes_per_instance, check_memory, default_batch_size, load_sweep, plan, sweep_summary

    batch_size = batch_size or default_batch_size(arch)
    sw = load_sweep(sweep_file, list(sets))
    pl = plan(sw, batch_size)
    summary = sweep_summary(sw, pl)
    check_memory(pl, batch_size)
    if dry_run:
        thr = threads or __import__("os").cpu_count() or 1
        # no GPU rate has been measured yet (README, Performance): no time estimate there
        est_s = summary["node_updates"] / (ASSUMED_RATE * thr) if arch == "cpu" else None
        mem = max(sum(bytes_per_instance(pl.cases[i]) for i in b) for b in pl.batches)
        summary.update(estimated_seconds=est_s, peak_batch_bytes=mem, output=str(output))
        if as_json:
            emit_json(summary)
            return
        click.echo(f"sweep       {sw.name}: {summary['instances']} instances + {summary['baselines']} baselines")
        click.echo(f"swept keys  {', '.join(summary['swept_keys']) or '(none)'}")
        click.echo(f"batches     {summary['batches']} (sizes {summary['batch_sizes']})")
        where = (f"{est_s:.3g} s on {thr} CPU thread(s) at {ASSUMED_RATE:.1e} node-updates/s each"
                 if est_s is not None else f"{summary['node_updates']:.3g} node-updates on {arch}")
        click.echo(f"estimate    {where}; peak batch memory {mem / 2**20:.0f} MiB")
        return
    from wormti.study import run_sweep

    out = check_writable(output)
    # the bar counts every instance run, tools-off baselines included (len(pl.cases))
    update, close = progress_bar(len(pl.cases), f"sweep {sw.name}", enabled=not as_json, unit="instance")
    try:
        if not scheduler:
            backend.init(arch, threads)
        from wormti.simulate import sweep_provenance

        prov = sweep_provenance(sw, arch)
        info = run_sweep(sw, pl, out, arch=arch, threads=threads, force=force, progress=update,
                         provenance=prov, scheduler=scheduler)
    finally:
        close()
    if as_json:
        emit_json(info)
        return
    how = "already complete" if info["batches_run"] == 0 else f"ran {info['batches_run']} of {info['batches']} batches"
    click.echo(f"sweep       {sw.name}: {info['instances']} instances + {summary['baselines']} baselines ({how})")
    click.echo(f"elapsed     {info['elapsed_s']:.1f} s")
    click.echo(f"store       {info['output']}")


@click.command()
@click.argument("store", type=click.Path(dir_okay=False))
@json_option
@handles_errors
def info(store, as_json):
    """What is inside a results file, sweep store or optimisation record."""
    from wormti.results import OPT_FORMAT, file_format, open_optimization

    if file_format(store) == OPT_FORMAT:
        _, attrs, runs = open_optimization(store)
        summary = json.loads(attrs.get("summary", "{}"))
        out = {"path": str(store), "kind": "optimization", "name": attrs.get("case_name", ""), **summary,
               "arch": attrs.get("arch", ""), "wormti_version": attrs.get("wormti_version", ""),
               "hash": attrs.get("case_hash", "")}
        if as_json:
            emit_json(out)
        else:
            for k, v in out.items():
                click.echo(f"{k:24s} {v}")
        return
    r = open_results(store)
    a = r.attrs
    out = {
        "path": str(store),
        "kind": "sweep" if "sweep_hash" in a else "run",
        "name": a.get("sweep_name", a.get("case_name", "")),
        "instances": int(r.n_instances),
        "baselines": int(np.sum(r.data["is_baseline"])),
        "swept_keys": json.loads(a.get("swept_keys", "[]")),
        "complete": bool(a.get("complete", 1)),
        "batches": int(a.get("n_batches", 1)),
        "samples": int(r.time_s.size),
        "duration_s": float(r.time_s[-1]),
        "nodes": int(np.shape(r.md_m)[-1]),
        "arch": a.get("arch", ""),
        "wormti_version": a.get("wormti_version", ""),
        "taichi_version": a.get("taichi_version", ""),
        "hash": a.get("sweep_hash", a.get("case_hash", "")),
    }
    if as_json:
        emit_json(out)
        return
    for k, v in out.items():
        click.echo(f"{k:15s} {v}")
    if "case_toml" in a:
        click.echo("\n# resolved case\n" + a["case_toml"])
    if "sweep_toml" in a:
        click.echo("\n# sweep file\n" + a["sweep_toml"])


TABLE_COLUMNS = ("wob_mean_n", "delta_wob_n", "wob_std_n", "max_tension_fluctuation_n", "max_acceleration_string_m_s2")


@click.command()
@click.argument("store", type=click.Path(dir_okay=False))
@click.option("--by", "by", multiple=True, help="Swept key(s) to group by (repeatable); default: all swept keys.")
@click.option("--csv", "as_csv", is_flag=True, help="Comma-separated output.")
@click.option("--baselines", is_flag=True, help="Include the tools-off baseline instances.")
@handles_errors
def table(store, by, as_csv, baselines):
    """Per-instance scalars (mean WOB, delta WOB, fluctuation, max acceleration), grouped by swept keys.

    Values in kN and m/s2. With --by, rows with equal values of those keys are averaged.
    """
    r = open_results(store)
    cols = dict(r.columns)
    keys = list(by) or list(cols)
    for k in keys:
        if k not in cols:
            fail(f"--by {k!r}: not a swept key of this store (swept: {', '.join(cols) or 'none'})")
    keep = np.ones(r.n_instances, bool) if baselines else r.data["is_baseline"] == 0
    from wormti.analysis import display_values

    # layouts show as their positions, not as an index into the axis
    values = {k: [("-" if v is None else "/".join(f"{x:g}" for x in v) if isinstance(v, tuple) else v)
                  for v in display_values(r, k)] for k in keys}
    groups: dict[tuple, list[int]] = {}
    for i in np.flatnonzero(keep):
        groups.setdefault(tuple(values[k][i] for k in keys) if by else (i,), []).append(int(i))
    head = (list(keys) if by else ["instance", *keys]) + [c.replace("_n", "_kn") if c.endswith("_n") else c
                                                           for c in TABLE_COLUMNS] + (["count"] if by else [])
    rows = []
    for g, members in groups.items():
        nums = [float(np.nanmean(r.data[c][members])) * (1e-3 if c.endswith("_n") else 1.0) for c in TABLE_COLUMNS]
        label = list(g) if by else [g[0], *[values[k][g[0]] for k in keys]]
        rows.append([*label, *nums] + ([len(members)] if by else []))
    if as_csv:
        import csv
        import sys

        w = csv.writer(sys.stdout)
        w.writerow(head)
        for row in rows:
            w.writerow([f"{x:.6g}" if isinstance(x, float) else x for x in row])
        return
    fmt = [str(x) if not isinstance(x, float) else f"{x:.4g}" for x in head]
    widths = [max(len(str(h)), 10) for h in fmt]
    click.echo("  ".join(h.rjust(w) for h, w in zip(fmt, widths)))
    for row in rows:
        cells = [f"{x:.4g}" if isinstance(x, float) else str(x) for x in row]
        click.echo("  ".join(c.rjust(w) for c, w in zip(cells, widths)))
