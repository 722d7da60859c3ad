"""`wormti sweep`, `wormti info`, `wormti table`."""

from __future__ import annotations

import click

from wormti.io.results import open_results

from .common import (
    ARRANGEMENTS_EPILOG,
    Column,
    case_options,
    echo_lines,
    engine_options,
    fail,
    handles_errors,
    json_option,
    output_lines,
    progress_bar,
    show,
    table_lines,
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
    from wormti.io.files import check_writable
    from wormti.studies.sweep import dry_run as estimate
    from wormti.studies.sweep import plan_sweep, run_planned

    planned = plan_sweep(sweep_file, sets, output, batch_size, arch)
    if dry_run:
        d = estimate(planned, output, arch, threads)
        show(as_json, d.to_json, d.lines)
        return
    out = check_writable(output)
    fig_path = _figure_path(out) if plot else None
    # the bar counts every instance run, tools-off baselines included (len(pl.cases))
    with progress_bar(len(planned.plan.cases), f"sweep {planned.sweep.name}", enabled=not as_json,
                      unit="instance") as update:
        r = run_planned(planned, out, arch, threads, force, update, scheduler)
    figure = _draw(out, fig_path, unit_system) if plot else None
    shown = None if figure is None else f"{figure}  (others: wormti plot sweep {out} --x KEY --hue KEY)"
    show(as_json, lambda: r.to_json(figure), lambda: [*r.lines(), *output_lines(figure=shown)])


def _figure_path(out):
    """The default sweep figure next to the store, refused before the run (not after) if it cannot be written."""
    from wormti.errors import WormtiError
    from wormti.io.files import check_writable

    fig_path = out.with_name(f"{out.stem}-sweep.png")
    try:
        check_writable(fig_path)
    except WormtiError as exc:
        fail(f"the figure: {exc}; or run with --no-plot")
    return fig_path


def _draw(out, fig_path, unit_system: str) -> str | None:
    """Draw the default sweep figure of the store `out`; a warning, not an error, if it cannot be drawn (the
    store is complete whatever the figure does)."""
    from wormti.analysis import open_store
    from wormti.errors import WormtiError
    from wormti.viz.canvas import save_figure
    from wormti.viz.sweep import sweep_plot

    try:
        return str(save_figure(sweep_plot(open_store(out), units=unit_system)[0], fig_path))
    except WormtiError as exc:
        click.echo(f"warning: no figure ({str(exc).splitlines()[0]}); try `wormti plot sweep {out}`", err=True)
        return None


@click.command()
@click.argument("store", type=click.Path(dir_okay=False), required=False)
@click.option("--engine", "engine", is_flag=True,
              help="Instead of a store: the compiled engine's cache folder (set it with WORMTI_CACHE_DIR), "
                   "Taichi's version and the variants this machine has compiled.")
@units_option
@json_option
@handles_errors
def info(store, engine, unit_system, as_json):
    """What is inside a results file, sweep store or optimisation record (the resolved case is shown as
    stored, in SI); with --engine, where the compiled engine is cached."""
    from wormti.analysis.inventory import store_info

    if engine or store is None:
        from wormti.engine.compiled import engine_info

        if store is not None:
            fail("give either a STORE or --engine, not both")
        if not engine:
            fail("give a STORE to describe (a results file, sweep store or optimisation record), or --engine")
        e = engine_info()
        show(as_json, e.to_json, e.lines)
        return
    r = store_info(store)
    show(as_json, r.fields, lambda: r.lines(unit_system), r.label_width)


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
    from wormti.analysis.inventory import display_table

    head, rows = display_table(open_results(store), by, baselines, unit_system)
    if as_csv:
        import csv
        import sys

        w = csv.writer(sys.stdout)
        w.writerow(head)
        for row in rows:
            w.writerow([f"{x:.6g}" if isinstance(x, float) else x for x in row])
        return
    heads = [f"{h:.4g}" if isinstance(h, float) else str(h) for h in head]
    columns = [Column(h, width=max(len(h), 10), gap=2 if i else 0, get=lambda row, i=i: _cell(row[i]))
               for i, h in enumerate(heads)]
    echo_lines(table_lines(columns, rows))


def _cell(x) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)
