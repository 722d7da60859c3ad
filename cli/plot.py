"""`wormti plot` (figures from results, sweep stores and optimisation records) and `wormti reproduce`
(the paper's studies, its figures 4-11 and a report putting each next to the paper's statement)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from .common import case_options, emit_json, engine_options, fail, handles_errors, json_option, progress_bar

KINDS = ("wob", "profile", "sweep", "optimization", "well")
KIND_OPTIONS = {"quantity": ("profile",), "x": ("sweep",), "y": ("sweep",), "hue": ("sweep",),
                "heatmap": ("sweep",)}


def _given(name: str) -> bool:
    from click.core import ParameterSource

    return click.get_current_context().get_parameter_source(name) == ParameterSource.COMMANDLINE


@click.command()
@click.argument("kind", metavar="KIND")
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Figure file (.png, .svg or .pdf). Default: FILE-KIND.png next to FILE "
                   "(with --csv and no -o: the CSV goes to stdout and no figure is drawn).")
@click.option("--select", "selects", multiple=True, metavar="KEY=VALUE",
              help="Keep the instances with KEY=VALUE (repeatable; different keys: all must match, the same key "
                   "twice: either). KEY: a swept key (e.g. fluid.drag_n_s_m2), instance, arrangement, is_baseline.")
@click.option("--csv", "as_csv", is_flag=True, help="Also write the data behind the figure: FIG.csv, or stdout.")
@click.option("--quantity", type=click.Choice(["velocity", "acceleration"]), default="velocity", show_default=True,
              help="profile: velocity or acceleration along the string.")
@click.option("--x", "x_key", default=None, metavar="KEY", help="sweep: swept key on the x axis.")
@click.option("--y", "y_key", default="wob_mean_n", show_default=True, metavar="SCALAR",
              help="sweep: wob_mean_n, delta_wob_n, wob_std_n, max_tension_fluctuation_n (or another "
                   "per-instance scalar).")
@click.option("--hue", "hue_key", default=None, metavar="KEY", help="sweep: one line per value of this key.")
@click.option("--heatmap", is_flag=True, help="sweep: a heatmap over --x and --hue.")
@handles_errors
def plot(kind, file, output, selects, as_csv, quantity, x_key, y_key, hue_key, heatmap):
    """Draw KIND from FILE: wob, profile, sweep, optimization or well.

    \b
    wob           WOB (kN) against time, baselines dashed, evaluation window shaded
    profile       max and RMS velocity/acceleration along measured depth, shakers marked
    sweep         a scalar against a swept key (--x, --hue, --heatmap); Monte-Carlo: histogram + scatter
    optimization  WOB before/after, positions and objective against iteration (paper Fig 11)
    well          trajectory (vertical section, plan) with static tension and contact force
    """
    from wormti import analysis as an
    from wormti import plots
    from wormti.results import OPT_FORMAT, check_writable, file_format, open_optimization

    if kind not in KINDS:
        fail(f"unknown plot kind {kind!r}; choose one of {', '.join(KINDS)}")
    for opt, kinds in KIND_OPTIONS.items():
        if kind not in kinds and _given({"x": "x_key", "y": "y_key", "hue": "hue_key"}.get(opt, opt)):
            fail(f"--{opt} belongs to `wormti plot {kinds[0]}`, not to {kind}")
    fmt = file_format(file)
    fig_path = None
    if output is not None:
        fig_path = Path(output)
        if fig_path.suffix.lower() not in plots.FIG_SUFFIXES:
            fail(f"-o {output!r}: the figure must end in {', '.join(plots.FIG_SUFFIXES)}")
    elif not as_csv:
        p = Path(file)
        fig_path = p.with_name(f"{p.stem}-{kind}.png")
    if fig_path is not None:
        check_writable(fig_path)
        if as_csv:
            check_writable(fig_path.with_suffix(".csv"))

    if kind == "optimization":
        if fmt != OPT_FORMAT:
            fail(f"{file!r} is a results/sweep file, not an optimisation record; `wormti plot optimization` needs "
                 "the output of `wormti optimize` (try wob, profile, sweep or well)")
        if selects:
            fail("--select does not apply to optimization plots")
        tables, attrs, runs = open_optimization(file)
        fig, data = plots.optimization_plot(tables, attrs, runs)
    else:
        if fmt == OPT_FORMAT:
            if kind == "sweep":
                fail(f"{file!r} is an optimisation record, not a sweep store; try `wormti plot optimization`")
            _, _, res = open_optimization(file)
            if res is None:
                fail(f"{file!r} holds no WOB runs; try `wormti plot optimization`")
        else:
            res = an.open_store(file)
        inst = list(an.select_instances(res, list(selects))) if selects else None
        if kind == "wob":
            fig, data = plots.wob_plot(res, inst)
        elif kind == "profile":
            fig, data = plots.profile_plot(res, inst, quantity)
        elif kind == "well":
            fig, data = plots.well_plot(res, inst)
        else:
            fig, data = plots.sweep_plot(res, y_key, x_key, hue_key, heatmap, inst)
    if fig_path is None:
        plots.close(fig)
        plots.write_csv(data, sys.stdout)
        return
    plots.save_figure(fig, fig_path)
    click.echo(f"figure  {fig_path}")
    if as_csv:
        plots.write_csv(data, fig_path.with_suffix(".csv"))
        click.echo(f"data    {fig_path.with_suffix('.csv')}")


# ----------------------------------------------------------------------------- reproduce

QUICK_SETS = ("numerics.duration_s=3.5", "numerics.settle_s=1.0")
QUICK_MAX_ITER = 2




@click.command()
@click.option("-o", "--output", "outdir", type=click.Path(file_okay=False), default="wormti-reproduce",
              show_default=True, help="Folder for the study stores, the figures and report.md / report.html.")
@click.option("--quick", is_flag=True,
              help=f"Short runs ({', '.join(QUICK_SETS)}), the default drag only, the optimiser with "
                   f"max_iter={QUICK_MAX_ITER} and no global start: minutes, not hours; the verdicts are "
                   "indicative only.")
@click.option("--only", "only", multiple=True, metavar="STUDY",
              help="Run only this study (repeatable): arrangements, amplitude_24hz, frequency_2mpa, wriggle, "
                   "spacing, phase_lag, optimize_well_4200.")
@click.option("--studies-dir", default=None, type=click.Path(), help="Folder of the study files "
              "(default: sweeps/paper of the source tree).")
@case_options
@click.option("--batch-size", type=click.IntRange(min=1), default=None,
              help="Instances per engine launch (default 512 on the CPU, 4096 on a GPU arch).")
@click.option("--force", is_flag=True, help="Overwrite study stores in the folder written with other settings.")
@engine_options
@json_option
@handles_errors
def reproduce(outdir, quick, only, studies_dir, sets, batch_size, force, arch, threads, as_json):
    """Run the paper's studies, draw its figures 4-11 and write a report of where wormti agrees.

    Study stores are kept in the output folder (STUDY.h5, or STUDY-quick.h5 with --quick): a rerun with
    the same settings reuses them and only redraws the report.
    """
    from wormti.analysis import open_store
    from wormti.plots import STUDIES, reproduce_report
    from wormti.results import open_optimization

    for s in only:
        if s not in STUDIES:
            fail(f"--only {s!r}: not a study; choose from {', '.join(STUDIES)}")
    from wormti.reproduce import OPTIMIZATION_STUDY, find_studies, load_study, run_study_optimization, run_study_sweep

    src = find_studies(studies_dir)
    chosen = [s for s in STUDIES if not only or s in only]
    missing = [s for s in chosen if not (src / f"{s}.toml").is_file()]
    if missing:
        fail(f"{src} lacks {', '.join(m + '.toml' for m in missing)}; give --studies-dir or --only")
    all_sets = [*(QUICK_SETS if quick else ()), *sets]
    # every study file with these settings loads before anything is created or run
    loaded = {s: load_study(src / f"{s}.toml", all_sets, quick, QUICK_MAX_ITER) for s in chosen}
    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        fail(f"cannot create {str(out)!r}: {exc.strerror}")
    stores, timings = {}, {}
    t_all = time.perf_counter()
    for s in chosen:
        t0 = time.perf_counter()
        store = out / f"{s}{'-quick' if quick else ''}.h5"
        if s == OPTIMIZATION_STUDY:
            run_study_optimization(loaded[s], store, all_sets, quick, arch, threads, force)
            stores[s] = open_optimization(store)
        else:
            with progress_bar(0, s, enabled=not as_json, unit="instance") as update:
                run_study_sweep(loaded[s], store, arch, threads, batch_size, force, update)
            stores[s] = open_store(store)
        timings[s] = time.perf_counter() - t0
        if not as_json:
            click.echo(f"study   {s:20s} {timings[s]:7.1f} s   {store}", err=True)
    notes = {
        "mode": "quick (indicative only: short runs, default drag, 2 optimiser iterations)" if quick else "full",
        "case overrides": ", ".join(all_sets) or "none",
        "studies": ", ".join(chosen),
        "run time": ", ".join(f"{k} {v:.0f} s" for k, v in timings.items()) + f"; total "
                    f"{time.perf_counter() - t_all:.0f} s",
        "engine": f"{arch}, {threads or 'all'} thread(s)",
    }
    summary = reproduce_report(stores, out, notes)
    summary["elapsed_s"] = time.perf_counter() - t_all
    if as_json:
        emit_json(summary)
        return
    for c in summary["claims"]:
        click.echo(f"{c['figure']:7s} {c['verdict']:10s} {c['finding']}")
    click.echo(f"report  {summary['report_md']}")
    click.echo(f"        {summary['report_html']}")
