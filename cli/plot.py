"""`wormti plot`: figures from results, sweep stores and optimisation records."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from .common import fail, handles_errors, units_option

KIND_OPTIONS = {"quantity": ("profile", "broomstick"), "whole_run": ("profile",), "x": ("sweep",), "y": ("sweep",),
                "hue": ("sweep",), "heatmap": ("sweep",)}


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
@click.option("--quantity", type=click.Choice(["velocity", "acceleration", "friction", "rotation", "hook-load",
                                               "torque"]),
              default=None, help="profile: velocity (default), acceleration, effective (axial) friction or, for a "
                                 "turning run, angular velocity (rotation) along the string; broomstick: hook-load "
                                 "(default) or torque (surface torque of the turning modes).")
@click.option("--whole-run", "whole_run", is_flag=True,
              help="profile: statistics over [t_on, t_end] instead of the evaluation window (they include the first "
                   "slip transient, which does not converge with the grid).")
@click.option("--x", "x_key", default=None, metavar="KEY", help="sweep: swept key on the x axis.")
@click.option("--y", "y_key", default="wob_mean_n", show_default=True, metavar="SCALAR",
              help="sweep: wob_mean_n, delta_wob_n, wob_std_n, max_tension_fluctuation_n (or another "
                   "per-instance scalar).")
@click.option("--hue", "hue_key", default=None, metavar="KEY", help="sweep: one line per value of this key.")
@click.option("--heatmap", is_flag=True, help="sweep: a heatmap over --x and --hue.")
@units_option
@handles_errors
def plot(kind, file, output, selects, as_csv, quantity, whole_run, x_key, y_key, hue_key, heatmap, unit_system):
    """Draw KIND from FILE: wob, profile, sweep, optimization, well or broomstick.

    \b
    wob           WOB (kN) against time, baselines dashed, evaluation window shaded
    profile       max and RMS velocity/acceleration/angular velocity, or effective friction, along measured depth
                  over the evaluation window (--whole-run: from t_on), shakers marked
    sweep         a scalar against a swept key (--x, --hue, --heatmap); Monte-Carlo: histogram + scatter
    optimization  WOB before/after, positions and objective against iteration (paper Fig 11)
    well          trajectory (vertical section, plan) with static tension and contact force
    broomstick    hook load (--quantity torque: surface torque) against bit depth per load case and friction
                  factor, measured points overlaid (from a `wormti td -o TD.h5` or `wormti td calibrate --store`
                  store)

    Positions are measured depths of the shaker centres. With --units field the axes (and --csv) are in ft,
    klbf, kft lbf, psi, lbf/ft.
    """
    from wormti.viz.labels import data_in_units
    from wormti.viz.plots import KINDS, PlotOptions, check_source, draw

    if kind not in KINDS:
        fail(f"unknown plot kind {kind!r}; choose one of {', '.join(KINDS)}")
    for opt, kinds in KIND_OPTIONS.items():
        if kind not in kinds and _given({"x": "x_key", "y": "y_key", "hue": "hue_key"}.get(opt, opt)):
            fail(f"--{opt} belongs to `wormti plot {kinds[0]}`, not to {kind}")
    check_source(kind, file, selects)
    fig_path = _figure_path(kind, file, output, as_csv)
    options = PlotOptions(quantity=quantity, window=not whole_run, x=x_key, y=y_key, hue=hue_key, heatmap=heatmap)
    fig, data = draw(kind, file, selects, unit_system, options)
    _write(fig, data_in_units(data, unit_system), fig_path, as_csv)


def _figure_path(kind: str, file: str, output: str | None, as_csv: bool) -> Path | None:
    """The figure's path (-o, or FILE-KIND.png next to FILE; None: only the CSV, to stdout), checked writable with
    its CSV before anything is drawn."""
    from wormti.io.files import check_writable
    from wormti.viz.canvas import FIG_SUFFIXES

    fig_path = None
    if output is not None:
        fig_path = Path(output)
        if fig_path.suffix.lower() not in FIG_SUFFIXES:
            fail(f"-o {output!r}: the figure must end in {', '.join(FIG_SUFFIXES)}")
    elif not as_csv:
        p = Path(file)
        fig_path = p.with_name(f"{p.stem}-{kind}.png")
    if fig_path is not None:
        check_writable(fig_path)
        if as_csv:
            check_writable(fig_path.with_suffix(".csv"))
    return fig_path


def _write(fig, data: dict, fig_path: Path | None, as_csv: bool) -> None:
    """Save the figure (and its data as CSV beside it), naming what was written; no figure path: the CSV to
    stdout and no figure."""
    from wormti.io.csvfile import write_csv
    from wormti.viz.canvas import close, save_figure

    if fig_path is None:
        close(fig)
        write_csv(data, sys.stdout)
        return
    save_figure(fig, fig_path)
    click.echo(f"figure  {fig_path}")
    if as_csv:
        write_csv(data, fig_path.with_suffix(".csv"))
        click.echo(f"data    {fig_path.with_suffix('.csv')}")
