"""`wormti optimize`: shaker placement by gradient projection (paper Eqs 27-32)."""

from __future__ import annotations

import click

from .common import (
    ARRANGEMENTS_EPILOG,
    case_options,
    echo_above,
    engine_options,
    handles_errors,
    json_option,
    progress_bar,
    show,
    units_option,
)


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
    from wormti.placement.record import place, search_line, starts_from_store
    from wormti.units import display_unit

    fu, kn = display_unit("N", unit_system)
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
                echo_above(search_line(kind, r, unit_system, prob))

        r = place(prob, out, arch, threads, starts, progress, on_call)
    show(as_json, r.to_json, lambda: r.lines(unit_system), width=7)
