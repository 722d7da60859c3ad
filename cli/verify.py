"""`wormti verify`: grid convergence of a case (Roache's GCI, engineering.md §15)."""

from __future__ import annotations

import click

from .common import case_options, emit_json, engine_options, handles_errors, json_option, progress_bar


@click.command()
@click.argument("case_file", required=False, type=click.Path(dir_okay=False))
@case_options
@click.option("--ratio", type=float, default=2.0, show_default=True,
              help="Refinement ratio r: the case runs at h, h/r and h/r^2 (tau scaled with h).")
@click.option("--dry-run", is_flag=True, help="Print the three grids and their cost, run nothing.")
@engine_options
@json_option
@handles_errors
def verify(case_file, sets, ratio, dry_run, arch, threads, as_json):
    """Grid convergence of CASE_FILE (default: the built-in case): the window-mean and standard deviation of
    WOB, delta WOB, the effective friction and the window maxima at h, h/r, h/r^2, with Roache's observed
    order, GCI (fine grid) and asymptotic ratio. `converged` is false, with the reason, where they are not
    trustworthy (oscillatory convergence, an order outside 0.5..4, a ratio far from 1)."""
    from wormti.model.casefile import load_case
    from wormti.studies.verify import cost, levels
    from wormti.studies.verify import verify as run_verify

    case, _ = load_case(case_file, list(sets))
    cases = levels(case, ratio)
    work = cost(cases)
    if dry_run:
        plan = {"ratio": ratio, "levels": [{"node_spacing_m": c.numerics.node_spacing_m,
                                            "time_step_s": c.numerics.time_step_s, "node_updates": w}
                                           for c, w in zip(cases, work)],
                "node_updates": sum(work), "finest_over_coarsest": work[0] / work[-1]}
        if as_json:
            emit_json(plan)
            return
        for lv in plan["levels"]:
            click.echo(f"h = {lv['node_spacing_m']:8.4g} m   tau = {lv['time_step_s']:.4g} s   "
                       f"{lv['node_updates']:.3e} node-updates")
        click.echo(f"total {plan['node_updates']:.3e} node-updates; the finest grid costs "
                   f"{plan['finest_over_coarsest']:.3g}x the coarsest (nodes x steps)")
        return
    with progress_bar(sum(work), f"verifying {case.name}", enabled=not as_json, unit="node") as update:
        out = run_verify(case, ratio, arch=arch, threads=threads, progress=lambda d, t: update(d, t))
    if as_json:
        emit_json(out)
        return
    hs = " / ".join(f"{lv['node_spacing_m']:g}" for lv in out["levels"])
    click.echo(f"grids       h = {hs} m (finest first), r = {ratio:g}")
    click.echo(f"{'scalar':34s} {'finest':>12s} {'middle':>12s} {'coarsest':>12s} {'order':>7s} {'GCI':>8s} "
               f"{'ratio':>6s}  converged")
    for name, g in out["scalars"].items():
        v = g["values"]
        click.echo(f"{name:34s} {v[0]:12.5g} {v[1]:12.5g} {v[2]:12.5g} {g['observed_order']:7.3g} "
                   f"{g['gci_fine']:8.2%} {g['asymptotic_ratio']:6.3g}  "
                   f"{'yes' if g['converged'] else 'NO: ' + g['reason']}")
