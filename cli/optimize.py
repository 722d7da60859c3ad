"""`wormti optimize`: shaker placement by gradient projection (paper Eqs 27-32)."""

from __future__ import annotations

import click

from wormti.simulate import provenance

from .common import (
    ARRANGEMENTS_EPILOG,
    case_options,
    echo_above,
    emit_json,
    engine_options,
    handles_errors,
    json_option,
    progress_bar,
    units_option,
)


def _n(k: int, noun: str) -> str:
    return f"{k} {noun}{'' if k == 1 else 's'}"


@click.command(epilog=ARRANGEMENTS_EPILOG)
@click.argument("opt_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True, help="Optimisation record (HDF5).")
@case_options
@click.option("--max-iter", type=click.IntRange(min=0), default=None, help="Iteration limit (overrides the file).")
@click.option("--start-from", type=click.Path(dir_okay=False), default=None,
              help="Also start from the best feasible layouts of this sweep store.")
@click.option("--global/--no-global", "use_global", default=True, show_default=True,
              help="Run the batched Latin-hypercube global start given in [optimize.global_start].")
@engine_options
@units_option
@json_option
@handles_errors
def optimize(opt_file, output, sets, max_iter, start_from, use_global, arch, threads, unit_system, as_json):
    """Place the shakers of OPT_FILE's case to maximise delta_wob within the string's limits."""
    from dataclasses import replace

    from wormti.engine import backend
    from wormti.io.files import check_writable
    from wormti.io.results import check_replaceable
    from wormti.placement.problem import load_problem
    from wormti.placement.record import optimise_and_record, starts_from_store
    from wormti.units import display_unit

    (fu, kn), (lu, lf) = display_unit("N", unit_system), display_unit("m", unit_system)

    def at(xs) -> str:
        return f"[{', '.join(f'{v * lf:.0f}' for v in xs)}] {lu}"

    prob = load_problem(opt_file, list(sets), max_iter)
    if not use_global:
        prob = replace(prob, options=replace(prob.options, global_n=0))
    out = check_writable(output)
    check_replaceable(out, "optimization")
    starts = starts_from_store(start_from, prob) if start_from else None
    backend.init(arch, threads)

    with progress_bar(0, "optimising", enabled=not as_json, unit="engine call") as update:

        def on_call(calls, points, best):
            update(calls, 0, f"{points} layouts, best delta WOB {best * kn:.1f} {fu}")

        def progress(kind, r):
            if not as_json:
                echo_above(f"{kind:6s} search: {_n(r.iterations, 'move')} ({_n(r.rejected, 'rejected step')}), "
                           f"delta WOB {-r.f * kn:.1f} {fu} at {at(r.x)} "
                           f"({r.reason})")

        outcome, summary = optimise_and_record(prob, out, provenance(prob.resolved, arch), arch, threads,
                                               starts=starts, progress=progress, on_call=on_call)
    elapsed = summary["elapsed_s"]
    summary["output"] = str(out)
    if as_json:
        emit_json(summary)
        return
    click.echo(f"start   {at(summary['start_m'])}   delta WOB {summary['start_delta_wob_n'] * kn:.1f} {fu}")
    click.echo(f"local   {at(summary['final_m'])}   "
               f"delta WOB {summary['final_delta_wob_n'] * kn:.1f} {fu}   ({_n(summary['iterations'], 'move')}, "
               f"{_n(summary['rejected_steps'], 'rejected step')}, {summary['reason']})")
    if summary["global_searches"]:
        better = "better than" if summary["global_start_improved"] else "not better than"
        click.echo(f"global  {at(summary['best_m'])}   "
                   f"delta WOB {summary['best_delta_wob_n'] * kn:.1f} {fu}   ({better} the local search)")
    replayed = f" ({summary['replayed_calls']} replayed from an interrupted run)" if summary["replayed_calls"] else ""
    click.echo(f"engine  {summary['engine_calls']} batched calls{replayed}, {len(outcome.evaluator.records)} "
               f"evaluations, {elapsed:.1f} s")
    click.echo(f"output  {out}")
