"""`wormti sweep`, `wormti info`, `wormti table`."""

from __future__ import annotations

import json

import click
import numpy as np

from wormti.io.results import open_results

from .common import (
    ARRANGEMENTS_EPILOG,
    case_options,
    emit_json,
    engine_options,
    fail,
    handles_errors,
    json_option,
    progress_bar,
    units_option,
)


@click.command(epilog=ARRANGEMENTS_EPILOG)
@click.argument("sweep_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True, help="The results store (HDF5).")
@case_options
@click.option("--batch-size", type=click.IntRange(min=1), default=None,
              help="Instances per engine launch (default 512 on the CPU, 4096 on a GPU arch).")
@engine_options
@click.option("--dry-run", is_flag=True, help="Print instances, batches and estimates; run nothing.")
@click.option("--force", is_flag=True, help="Overwrite a store or shards written by a different sweep file.")
@click.option("--plot/--no-plot", default=True, show_default=True,
              help="Also draw the default sweep figure next to the store (STUDY-sweep.png, as `wormti plot sweep`).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run the batches on a Dask cluster: a scheduler address (tcp://host:8786) or local[:N] "
                   "(N single-threaded worker processes here).")
@units_option
@json_option
@handles_errors
def sweep(sweep_file, output, sets, batch_size, arch, threads, dry_run, force, plot, scheduler, unit_system, as_json):
    """Run the grid / Monte-Carlo study SWEEP_FILE into one results store (resumes an interrupted run)."""
    from wormti.engine import backend
    from wormti.errors import WormtiError
    from wormti.io.files import check_writable
    from wormti.studies.plan import check_memory, default_batch_size, dry_run_estimate, plan, sweep_summary
    from wormti.studies.runner import started_batch_size
    from wormti.studies.sweepfile import load_sweep

    sw = load_sweep(sweep_file, list(sets))
    # an interrupted run is resumed with its own batch size (its finished batches are reused)
    batch_size = batch_size or started_batch_size(output, sw) or default_batch_size(arch)
    pl = plan(sw, batch_size)
    summary = sweep_summary(sw, pl)
    check_memory(pl, batch_size)
    if dry_run:
        est = dry_run_estimate(pl, arch, threads)
        summary.update(estimated_seconds=est["estimated_seconds"], peak_batch_bytes=est["peak_batch_bytes"],
                       output=str(output))
        if as_json:
            emit_json(summary)
            return
        click.echo(f"sweep       {sw.name}: {summary['instances']} instances + {summary['baselines']} baselines")
        click.echo(f"swept keys  {', '.join(summary['swept_keys']) or '(none)'}")
        click.echo(f"batches     {summary['batches']} (sizes {summary['batch_sizes']})")
        where = (f"{est['estimated_seconds']:.3g} s on {est['threads']} CPU thread(s) at "
                 f"{est['assumed_rate_per_thread']:.1e} node-updates/s each" if est["estimated_seconds"] is not None
                 else f"{est['node_updates']:.3g} node-updates on {arch} (no measured rate to time them)")
        click.echo(f"estimate    {where}; peak batch memory {est['peak_batch_bytes'] / 2**20:.0f} MiB")
        return
    from wormti.studies.runner import run_sweep

    out = check_writable(output)
    fig_path = out.with_name(f"{out.stem}-sweep.png")
    if plot:
        try:  # refuse before running, not after
            check_writable(fig_path)
        except WormtiError as exc:
            fail(f"the figure: {exc}; or run with --no-plot")
    # the bar counts every instance run, tools-off baselines included (len(pl.cases))
    with progress_bar(len(pl.cases), f"sweep {sw.name}", enabled=not as_json, unit="instance") as update:
        if not scheduler:
            backend.init(arch, threads)
        from wormti.simulate import sweep_provenance

        prov = sweep_provenance(sw, arch)
        info = run_sweep(sw, pl, out, arch=arch, threads=threads, force=force, progress=update,
                         provenance=prov, scheduler=scheduler)
    info["figure"] = None
    if plot:
        from wormti.analysis import open_store
        from wormti.viz.canvas import save_figure
        from wormti.viz.sweep import sweep_plot

        try:
            info["figure"] = str(save_figure(sweep_plot(open_store(out), units=unit_system)[0], fig_path))
        except WormtiError as exc:  # the store is complete whatever the figure does
            click.echo(f"warning: no figure ({str(exc).splitlines()[0]}); try `wormti plot sweep {out}`", err=True)
    if as_json:
        emit_json(info)
        return
    how = "already complete" if info["batches_run"] == 0 else f"ran {info['batches_run']} of {info['batches']} batches"
    click.echo(f"sweep       {sw.name}: {info['instances']} instances + {summary['baselines']} baselines ({how})")
    click.echo(f"elapsed     {info['elapsed_s']:.1f} s")
    click.echo(f"store       {info['output']}")
    if info["figure"]:
        click.echo(f"figure      {info['figure']}  (others: wormti plot sweep {out} --x KEY --hue KEY)")


@click.command()
@click.argument("store", type=click.Path(dir_okay=False))
@units_option
@json_option
@handles_errors
def info(store, unit_system, as_json):
    """What is inside a results file, sweep store or optimisation record (the resolved case is shown as
    stored, in SI)."""
    from wormti.io.results import OPT_FORMAT, file_format, file_kind, open_optimization
    from wormti.units import display_key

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
                if unit_system != "si":
                    k, v = display_key(k, v, unit_system)
                    v = _shown(v)
                click.echo(f"{k:24s} {v}")
        return
    r = open_results(store)
    a = r.attrs
    out = {
        "path": str(store),
        "kind": file_kind(store),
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
        if unit_system != "si":
            k, v = display_key(k, v, unit_system)
            v = _shown(v)
        click.echo(f"{k:15s} {v}")
    if "case_toml" in a:
        click.echo("\n# resolved case\n" + a["case_toml"])
    if "sweep_toml" in a:
        click.echo("\n# sweep file\n" + a["sweep_toml"])


def _scaled(x, f: float):
    """A table cell in display units: a number, or a layout written "750/1500/2250" (m)."""
    if isinstance(x, float):
        return x * f
    if isinstance(x, str) and "/" in x:
        try:
            return "/".join(f"{float(v) * f:.6g}" for v in x.split("/"))
        except ValueError:
            return x
    return x


def _shown(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list) and v and all(isinstance(x, float) for x in v):
        return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
    return v


@click.command()
@click.argument("store", type=click.Path(dir_okay=False))
@click.option("--by", "by", multiple=True, help="Swept key(s) to group by (repeatable); default: all swept keys.")
@click.option("--csv", "as_csv", is_flag=True, help="Comma-separated output.")
@click.option("--baselines", is_flag=True, help="Include the tools-off baseline instances.")
@units_option
@handles_errors
def table(store, by, as_csv, baselines, unit_system):
    """Per-instance scalars (mean WOB, delta WOB, fluctuation, max acceleration), grouped by swept keys.

    Values in kN and m/s2 (--units field: klbf and ft/s2, the swept keys' numbers in field units too). With
    --by, rows with equal values of those keys are averaged.
    """
    from wormti.analysis import TABLE_SCALARS, scalar_table
    from wormti.units import display_unit, kind_of_key

    head, rows = scalar_table(open_results(store), by, baselines)
    # the library's table is SI: the scalars' unit suffix becomes the display unit's (wob_mean_n -> wob_mean_kn),
    # and in field units a numeric swept key's values are converted, its header naming the unit
    scale: dict[int, float] = {}
    for i, c in enumerate(head):
        kind = kind_of_key(c)
        if kind is None or (c not in TABLE_SCALARS and unit_system == "si"):
            continue
        unit, f = display_unit(kind.unit, unit_system, c)
        if unit == kind.unit:
            continue
        scale[i] = f
        tag = unit.replace("/", "_per_").replace(" ", "_").lower()
        head[i] = f"{c.rsplit('_', 2 if kind.unit == 'm/s2' else 1)[0]}_{tag}" if c in TABLE_SCALARS \
            else f"{c} [{unit}]"
    rows = [[_scaled(x, scale[i]) if i in scale else x for i, x in enumerate(row)] for row in rows]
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
