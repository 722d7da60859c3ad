"""`wormti verify`: grid convergence of a case (Roache's GCI, engineering.md §15)."""

from __future__ import annotations

import click

from .common import Column, case_options, engine_options, handles_errors, json_option, progress_bar, show, table_lines

GCI_COLUMNS = (Column("scalar", get=lambda s: s[0], width=34, align="<", gap=0),
               *(Column(name, get=lambda s, k=k: s[1]["values"][k], fmt=".5g", width=12, gap=1)
                 for k, name in enumerate(("finest", "middle", "coarsest"))),
               Column("order", get=lambda s: s[1]["observed_order"], fmt=".3g", width=7, gap=1),
               Column("GCI", get=lambda s: s[1]["gci_fine"], fmt=".2%", width=8, gap=1),
               Column("ratio", get=lambda s: s[1]["asymptotic_ratio"], fmt=".3g", width=6, gap=1),
               Column("converged", get=lambda s: "yes" if s[1]["converged"] else "NO: " + s[1]["reason"], align="<",
                      gap=2))
"""The convergence table of `wormti verify`: one row per (scalar, its grid-convergence record)."""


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
    from wormti.studies.verify import grid_plan, grids_line
    from wormti.studies.verify import verify as run_verify

    case, _ = load_case(case_file, list(sets))
    plan = grid_plan(case, ratio)
    if dry_run:
        show(as_json, plan.to_json, plan.lines)
        return
    with progress_bar(sum(plan.node_updates), f"verifying {case.name}", enabled=not as_json, unit="node") as update:
        out = run_verify(case, ratio, arch=arch, threads=threads, progress=lambda d, t: update(d, t))
    show(as_json, out, lambda: [grids_line(out), *table_lines(GCI_COLUMNS, out["scalars"].items())])
