"""`wormti reach`: the deepest bit depth a sliding string reaches with a target WOB, without and with its tools."""

from __future__ import annotations

import math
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


def _mc_block(path: str):
    """The `[monte_carlo]` block of a TOML file (a sweep file, say), parsed as `wormti sweep` does."""
    from wormti.model.casefile import read_toml_text
    from wormti.studies.sweepfile import _monte_carlo

    _, raw = read_toml_text(Path(path), "Monte-Carlo file")
    if "monte_carlo" not in raw:
        fail(f"--monte-carlo {path!r}: no [monte_carlo] table in the file")
    return _monte_carlo(raw["monte_carlo"])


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
          frictions, seed, planned_td, no_tools, plot, output, dry_run, engine, arch, threads, unit_system, as_json):
    """The reach of CASE_FILE (default: the built-in case): the deepest bit depth at which sliding with the
    target WOB still needs a hook load >= the minimum, with no helical lockup or yield (engineering.md §14).

    Without tools: the sliding march (quasi-static). With the case's tools: dynamic runs in the sliding
    protocol at the minimum hook load, the candidate depths of each search step in one batch; reach = the
    deepest depth whose window-mean WOB reaches the target. Tools keep their distances above the bit.
    """
    from wormti.io.files import atomic_path, check_writable
    from wormti.limits.reach import ReachRequest, friction_draws, monte_carlo_cases, plan_text, with_friction
    from wormti.limits.reach import reach as search
    from wormti.model.casefile import load_case
    from wormti.units import display_unit

    case, _ = load_case(case_file, list(sets))
    start, stop = _depths(depths) if depths else (None, None)
    req = ReachRequest(wob_target_n=_force(wob_target, "--wob-target"),
                       min_hook_load_n=_force(min_hook_load, "--min-hook-load"), start_m=start, stop_m=stop,
                       tolerance_m=_length(tolerance, "--tolerance") if tolerance else None,
                       candidates=candidates, max_steps=max_steps)
    td_plan = _length(planned_td, "--planned-td") if planned_td else None
    if sum(map(bool, (friction_mc, mc_file, frictions))) > 1:
        fail("give one of --friction-mc, --monte-carlo and --friction")
    if frictions:
        cases = [with_friction(case, mu) for mu in frictions]
    elif friction_mc:
        n, mean, std = _friction_mc(friction_mc)
        cases = friction_draws(case, n, mean, std, seed)
    elif mc_file:
        cases = monte_carlo_cases(case, _mc_block(mc_file))
    else:
        cases = [case]
    for path, kinds in ((plot, (".png", ".svg", ".pdf")), (output, (".json",))):
        if path is not None:
            if Path(path).suffix.lower() not in kinds:
                fail(f"{path!r}: the file must end in {', '.join(kinds)}")
            check_writable(path)
    if dry_run:
        lu, lf = display_unit("m", unit_system)
        lines = plan_text(cases, req, lambda m: f"{m * lf:.6g} {lu}")
        if as_json:
            emit_json({"dry_run": True, "plan": lines})
        else:
            for line in lines:
                click.echo(line)
        return
    with progress_bar(max_steps, "reach", enabled=not as_json, unit="search step") as update:
        res = search(cases, req, tools=not no_tools, engine=engine, arch=arch, threads=threads,
                     progress=lambda k, n, note: update(k, n, note))
    import numpy as np

    mc = len(cases) > 1 and not frictions
    pick = (lambda x: float(np.median(x))) if mc else (lambda x: float(x[0]))  # noqa: E731

    tools_run = not no_tools and case.tools.active
    r0 = pick(res.reach_without_tools_m)
    r1 = pick(res.reach_with_tools_m) if tools_run else math.nan
    lim = (res.limited_by_with if tools_run else res.limited_by_without)
    out = {
        "case": case.name, "wob_target_n": req.wob_target_n, "min_hook_load_n": req.min_hook_load_n,
        "reach_without_tools_m": r0, "reach_with_tools_m": r1, "gain_m": r1 - r0 if tools_run else None,
        "limited_by": max(set(lim), key=lim.count), "limited_by_without_tools": max(set(res.limited_by_without),
                                                                                   key=res.limited_by_without.count),
        "capped": bool(res.capped.any()), "search_range_m": list(res.search_range_m),
        "tolerance_m": res.tolerance_m, "draws": len(cases), "batches": res.batches, "instances": res.instances,
        "elapsed_s": res.elapsed_s,
    }
    if len(cases) > 1 or frictions:
        out["draw"] = {"friction_dynamic": res.friction_dynamic, "friction_static": res.friction_static,
                       "reach_without_tools_m": res.reach_without_tools_m,
                       "reach_with_tools_m": res.reach_with_tools_m, "limited_by_without_tools":
                       list(res.limited_by_without), "limited_by_with_tools": list(res.limited_by_with),
                       "capped": res.capped, "gain_m": res.gain_m}
    if frictions:
        for key in ("reach_without_tools_m", "reach_with_tools_m", "gain_m"):
            out[key] = out["draw"][key]
        out["friction_dynamic"] = list(frictions)
        out["limited_by"] = out["draw"]["limited_by_with_tools"] if tools_run else out["draw"][
            "limited_by_without_tools"]
        out["limited_by_without_tools"] = out["draw"]["limited_by_without_tools"]
        out["capped"] = out["draw"]["capped"]
    if mc:
        out["statistic"] = "P50 over the friction draws"
        out["percentiles"] = res.percentiles(td_plan)
        if not tools_run:
            out["percentiles"] = {k: v for k, v in out["percentiles"].items() if "with_tools" not in k
                                  and k != "gain" or "without" in k}
    elif td_plan is not None and not frictions:
        out["planned_td_m"] = td_plan
        out["reaches_planned_td_without_tools"] = bool(r0 >= td_plan)
        out["reaches_planned_td_with_tools"] = bool(r1 >= td_plan) if tools_run else None
    if plot is not None:
        from wormti.viz.canvas import save_figure
        from wormti.viz.reach import reach_figure

        wu, wf = display_unit("N", unit_system)
        fig, _ = reach_figure(res.reach_without_tools_m, res.reach_with_tools_m, td_plan, unit_system,
                              title=f"{case.name}: reach with WOB {req.wob_target_n * wf:.4g} {wu}")
        save_figure(fig, plot)
        out["figure"] = str(plot)
    if output is not None:
        import json

        from .common import _clean, _jsonable

        full = dict(out, steps=list(res.steps))
        with atomic_path(output) as tmp:
            Path(tmp).write_text(json.dumps(_clean(full), default=_jsonable, allow_nan=False, indent=1))
        out["output"] = str(output)
    if as_json:
        emit_json(out)
        return
    lu, lf = display_unit("m", unit_system)
    fu, ff = display_unit("N", unit_system)
    start = res.search_range_m[0] * lf

    def depth(x_m: float, width: int = 0) -> str:  # NaN: not even the search's first depth is reached
        return f"{x_m * lf:{width}.0f}" if math.isfinite(x_m) else f"{'none':>{width}}"

    click.echo(f"case          {case.name}: sliding with WOB {req.wob_target_n * ff:g} {fu}, hook load >= "
               f"{req.min_hook_load_n * ff:g} {fu}{f', {len(cases)} friction draws' if mc else ''}")
    if frictions:
        click.echo(f"   mu_d   {'without tools (' + lu + ')':>20}   {'with tools (' + lu + ')':>18}   "
                   f"{'gain (' + lu + ')':>10}   limited by")
        for i, mu in enumerate(frictions):
            a, b = res.reach_without_tools_m[i], res.reach_with_tools_m[i]
            cap = " (capped)" if res.capped[i] else ""
            click.echo(f"   {mu:<6g} {depth(a, 20)}   {depth(b, 18)}   {depth(b - a, 10)}   "
                       f"{res.limited_by_with[i] if tools_run else res.limited_by_without[i]}{cap}")
        click.echo(f"search        {res.batches} batches, {res.instances} instances, {res.elapsed_s:.0f} s")
        for label, path in (("figure", plot), ("result", output)):
            if path is not None:
                click.echo(f"{label:<13} {path}")
        return
    what = "P50 " if mc else ""
    click.echo(f"without tools {what}{depth(r0)} {lu}  (limited by {out['limited_by_without_tools']})")
    if tools_run:
        cap = "; at the depth where the string cannot slide without tools: a lower bound" if out["capped"] else ""
        click.echo(f"with tools    {what}{depth(r1)} {lu}  (limited by {out['limited_by']}{cap})")
        click.echo(f"gain          {what}{depth(r1 - r0)} {lu}  ({res.batches} batches, {res.instances} "
                   f"instances, {res.elapsed_s:.0f} s)")
    else:
        click.echo("with tools    not searched (" + ("--no-tools" if no_tools else "the case has no tools") + ")")
    if not (math.isfinite(r0) and (math.isfinite(r1) or not tools_run)):
        click.echo(f"note          'none': not even the search's first depth ({start:.0f} {lu}) is reached "
                   f"({out['limited_by_without_tools']}); give a shallower --depths START, a lower --wob-target "
                   "or a negative --min-hook-load (push from surface)")
    if not mc and td_plan is not None:
        yes = {True: "reached", False: "not reached", None: "not searched"}
        click.echo(f"planned TD    {td_plan * lf:.0f} {lu}: {yes[out['reaches_planned_td_without_tools']]} without "
                   f"tools, {yes[out['reaches_planned_td_with_tools']]} with")
    if mc:
        for key, label in (("without_tools", "without tools"), ("with_tools", "with tools"), ("gain", "gain"))[
                :3 if tools_run else 1]:
            p = out["percentiles"][key]
            click.echo(f"{label:<13} P10 / P50 / P90 {p['p10_m'] * lf:.0f} / {p['p50_m'] * lf:.0f} / "
                       f"{p['p90_m'] * lf:.0f} {lu}")
        if td_plan is not None:
            p = out["percentiles"]
            with_ = f", {p['p_reach_planned_td_with_tools']:.2f} with" if tools_run else ""
            click.echo(f"planned TD    {td_plan * lf:.0f} {lu}: P(reach) {p['p_reach_planned_td_without_tools']:.2f} "
                       f"without tools{with_}")
    if plot is not None:
        click.echo(f"figure        {plot}")
    if output is not None:
        click.echo(f"result        {output}")
