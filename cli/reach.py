"""`wormti reach`: the deepest bit depth a sliding string reaches with a target WOB, without and with its tools."""

from __future__ import annotations

from pathlib import Path

import click

from .common import (
    case_options,
    emit_json,
    engine_options,
    fail,
    handles_errors,
    json_option,
    progress_bar,
    units_option,
)


def _force(text: str, what: str) -> float:
    from wormti.units import KINDS, quantity

    return quantity(text, KINDS["force"], what)


def _length(text: str, what: str) -> float:
    from wormti.units import KINDS, quantity

    return quantity(text, KINDS["length"], what)


def _depths(text: str) -> tuple[float, float]:
    parts = text.split(":")
    if len(parts) != 2:
        fail(f"--depths {text!r}: expected START:STOP (m, or with a unit: \"10000 ft:30000 ft\")")
    return _length(parts[0], "--depths START"), _length(parts[1], "--depths STOP")


def _friction_mc(text: str) -> tuple[int, float, float]:
    parts = text.split(":")
    try:
        n, mean, std = int(parts[0]), float(parts[1]), float(parts[2])
        if len(parts) != 3:
            raise ValueError
    except (ValueError, IndexError):
        fail(f"--friction-mc {text!r}: expected N:MEAN:STD, e.g. 64:0.25:0.05 (mu_d ~ normal, truncated >= 0.01)")
    return n, mean, std


@click.command()
@click.argument("case_file", required=False, type=click.Path(dir_okay=False))
@case_options
@click.option("--wob-target", required=True, metavar="WOB",
              help='The WOB to keep while sliding: N, or with a unit ("20 klbf", "90 kN").')
@click.option("--min-hook-load", default="0", show_default=True, metavar="FORCE",
              help="The least hook load allowed (0: no push from surface; negative: that much push).")
@click.option("--depths", default=None, metavar="START:STOP",
              help="Bit depths searched, m or with a unit (default: TD/2 to 3 TD, a survey to its last station).")
@click.option("--tolerance", default=None, metavar="LENGTH", help="Depth tolerance (default: the node spacing).")
@click.option("--candidates", type=click.IntRange(min=2), default=4, show_default=True,
              help="Candidate depths per friction draw in each search step with tools (one batch per step).")
@click.option("--max-steps", type=click.IntRange(min=1), default=6, show_default=True,
              help="Search steps (batches) with tools at most.")
@click.option("--friction-mc", default=None, metavar="N:MEAN:STD",
              help="Monte-Carlo over friction: N draws of mu_d ~ normal(MEAN, STD) truncated >= 0.01, mu_s keeping "
                   "the case's mu_s/mu_d.")
@click.option("--monte-carlo", "mc_file", default=None, type=click.Path(dir_okay=False),
              help="Monte-Carlo over friction from the [monte_carlo] table of this file (the sweep file syntax; "
                   "friction.dynamic and/or friction.static).")
@click.option("--friction", "frictions", multiple=True, type=click.FloatRange(min=0.0, min_open=True), metavar="MU",
              help="Search at this dynamic friction (repeatable; mu_s keeps the case's mu_s/mu_d): every friction's "
                   "candidates share the batches; one line each.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of --friction-mc.")
@click.option("--planned-td", default=None, metavar="LENGTH", help="Planned TD: the probability of reaching it.")
@click.option("--no-tools", is_flag=True, help="Only the reach without tools (quasi-static, no engine run).")
@click.option("--rotating", is_flag=True,
              help="Also the rotating reach: rotating on bottom (the drilling load case) within the top-drive "
                   "torque limit, make-up torques and combined yield (quasi-static, no engine run).")
@click.option("--plot", default=None, type=click.Path(dir_okay=False),
              help="Figure of the reach distributions with and without tools (.png, .svg, .pdf).")
@click.option("-o", "--output", default=None, type=click.Path(dir_okay=False),
              help="Write the result (every draw and search step) as JSON here.")
@click.option("--dry-run", is_flag=True, help="Print the planned search (range, batches, instances); run nothing.")
@click.option("--engine", type=click.Choice(["taichi", "reference"]), default="taichi", hidden=True)
@engine_options
@units_option
@json_option
@handles_errors
def reach(case_file, sets, wob_target, min_hook_load, depths, tolerance, candidates, max_steps, friction_mc, mc_file,
          frictions, seed, planned_td, no_tools, rotating, plot, output, dry_run, engine, arch, threads, unit_system,
          as_json):
    """The reach of CASE_FILE (default: the built-in case): the deepest bit depth at which sliding with the
    target WOB still needs a hook load >= the minimum, with no helical lockup or yield (engineering.md §14).

    Without tools: the sliding march (quasi-static). With the case's tools: dynamic runs in the sliding
    protocol at the minimum hook load, the candidate depths of each search step in one batch; reach = the
    deepest depth whose window-mean WOB reaches the target. Tools keep their distances above the bit.
    --rotating: also the deepest depth the string can be rotated on bottom (engineering.md §14.6).
    A case's [rotation] (e.g. rotation.top = "rocking") turns every dynamic run; without tools it is searched alone.
    """
    from wormti.limits import ReachRequest, draws_of, plan_text
    from wormti.limits.reach import reach as search
    from wormti.model.casefile import load_case

    case, _ = load_case(case_file, list(sets))
    start, stop = _depths(depths) if depths else (None, None)
    req = ReachRequest(wob_target_n=_force(wob_target, "--wob-target"),
                       min_hook_load_n=_force(min_hook_load, "--min-hook-load"), start_m=start, stop_m=stop,
                       tolerance_m=_length(tolerance, "--tolerance") if tolerance else None,
                       candidates=candidates, max_steps=max_steps,
                       planned_td_m=_length(planned_td, "--planned-td") if planned_td else None)
    draws = draws_of(case, frictions, _friction_mc(friction_mc) if friction_mc else None, mc_file, seed)
    _check_outputs(plot, output)
    if dry_run:
        _echo(plan_text(draws, req, _length_shown(unit_system), tools=not no_tools, rotating=rotating),
              {"dry_run": True}, "plan", as_json)
        return
    with progress_bar(max_steps, "reach", enabled=not as_json, unit="search step") as update:
        res = search(draws, req, tools=not no_tools, engine=engine, arch=arch, threads=threads,
                     progress=lambda k, n, note: update(k, n, note), rotating=rotating)
    out = res.summary()
    files = {}
    if plot is not None:
        _plot(res, plot, unit_system)
        out["figure"] = files["figure"] = str(plot)
    if output is not None:
        _write(res, output, files)
        out["output"] = files["result"] = str(output)
    if as_json:
        emit_json(out)
        return
    for line in res.lines(unit_system) + [f"{label:<13} {path}" for label, path in files.items()]:
        click.echo(line)


def _check_outputs(plot: str | None, output: str | None) -> None:
    """Refuse a figure or result path of the wrong kind, or one that cannot be written, before any work."""
    from wormti.io.files import check_writable

    for path, kinds in ((plot, (".png", ".svg", ".pdf")), (output, (".json",))):
        if path is not None:
            if Path(path).suffix.lower() not in kinds:
                fail(f"{path!r}: the file must end in {', '.join(kinds)}")
            check_writable(path)


def _length_shown(unit_system: str):
    from wormti.units import display_unit

    lu, lf = display_unit("m", unit_system)
    return lambda m: f"{m * lf:.6g} {lu}"


def _echo(lines: list[str], head: dict, key: str, as_json: bool) -> None:
    """Lines as text, or as the list `key` of one JSON object after `head`."""
    if as_json:
        emit_json({**head, key: lines})
        return
    for line in lines:
        click.echo(line)


def _plot(res, path: str, unit_system: str) -> None:
    from wormti.units import display_unit
    from wormti.viz.canvas import save_figure
    from wormti.viz.reach import reach_figure

    wu, wf = display_unit("N", unit_system)
    fig, _ = reach_figure(res.reach_without_tools_m, res.reach_with_tools_m, res.request.planned_td_m, unit_system,
                          title=f"{res.case_name}: reach with WOB {res.request.wob_target_n * wf:.4g} {wu}")
    save_figure(fig, path)


def _write(res, path: str, files: dict) -> None:
    """The full record (every draw and search step) as JSON, written whole or not at all."""
    from wormti.io.files import atomic_path

    with atomic_path(path) as tmp:
        Path(tmp).write_text(res.to_json(**files))
