"""`wormti reproduce`: the paper's studies (package `wormti_paper`), its figures 4-11 and a report putting each
next to the paper's statement."""

from __future__ import annotations

import time
from pathlib import Path

import click

from wormti_paper.studies import QUICK_MAX_ITER, QUICK_SETS, STUDIES, store_name

from .common import (
    Column,
    case_options,
    engine_options,
    fail,
    handles_errors,
    json_option,
    progress_bar,
    show,
    table_lines,
)

CLAIM_COLUMNS = (Column("figure", "figure", width=7, align="<", gap=0),
                 Column("verdict", "verdict", width=10, align="<", gap=1), Column("finding", "finding", gap=1))
"""The report's verdicts as printed: the paper's figure, the verdict, the finding."""


@click.command()
@click.option("-o", "--output", "outdir", type=click.Path(file_okay=False), default="wormti-reproduce",
              show_default=True, help="Folder for the study stores, the figures and report.md / report.html.")
@click.option("--quick", is_flag=True,
              help=f"Short runs ({', '.join(QUICK_SETS)}), the default drag only, the optimiser with "
                   f"max_iter={QUICK_MAX_ITER} and no global start: minutes, not hours; the verdicts are "
                   "indicative only.")
@click.option("--only", "only", multiple=True, metavar="STUDY",
              help=f"Run only this study (repeatable): {', '.join(STUDIES)}.")
@click.option("--studies-dir", default=None, type=click.Path(), help="Folder of the study files "
              "(default: the installed package's own, wormti_paper/data).")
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
    from wormti_paper.report import reproduce_report
    from wormti_paper.studies import find_studies, load_study, open_study, run_study_optimization, run_study_sweep

    for s in only:
        if s not in STUDIES:
            fail(f"--only {s!r}: not a study; choose from {', '.join(STUDIES)}")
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
        store = out / store_name(s, quick)
        if STUDIES[s].optimization:
            run_study_optimization(loaded[s], store, all_sets, quick, arch, threads, force)
        else:
            with progress_bar(0, s, enabled=not as_json, unit="instance") as update:
                run_study_sweep(loaded[s], store, arch, threads, batch_size, force, update)
        stores[s] = open_study(s, store)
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
    show(as_json, summary, lambda: [*table_lines(CLAIM_COLUMNS, summary["claims"], header=False),
                                    ("report", summary["report_md"]), ("", summary["report_html"])], width=7)
