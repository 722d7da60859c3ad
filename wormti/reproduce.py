"""The paper's studies as one job: run (or reuse) each study's store for `wormti reproduce`.

The figures and the report are drawn by `wormti.plots.reproduce_report`; the verdicts come from
`wormti.analysis`. This module only runs studies.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from .analysis import DEFAULT_DRAG, DRAG_KEY


class ReproduceError(ValueError):
    """A study folder or store that cannot be used; the message says what to do."""


def find_studies(given: str | Path | None = None) -> Path:
    """The folder of the paper's study files: `given`, else sweeps/paper of the source tree or the CWD."""
    if given:
        p = Path(given)
        if not p.is_dir():
            raise ReproduceError(f"--studies-dir {str(given)!r} is not a folder")
        return p
    for p in (Path(__file__).resolve().parent.parent / "sweeps" / "paper", Path("sweeps") / "paper"):
        if p.is_dir():
            return p
    raise ReproduceError("cannot find sweeps/paper; run from the wormti source tree or give --studies-dir")


def only_default_drag(sw):
    """The sweep with its drag axis cut to the default drag (50 N s/m2), its text marked so the store never
    passes for the full study's."""
    axes = []
    cut = False
    for a in sw.axes:
        if a.keys == (DRAG_KEY,) and len(a.values) > 1:
            keep = tuple(v for v in a.values if abs(float(v[0]) - DEFAULT_DRAG) < 1e-9) or (
                a.values[len(a.values) // 2],)
            a = replace(a, values=keep)
            cut = True
        axes.append(a)
    if not cut:
        return sw
    return replace(sw, axes=tuple(axes), text=sw.text + f"\n# reproduce --quick: {DRAG_KEY} cut to the default")


def _refuse_other(out: Path, same: bool, force: bool) -> None:
    if out.exists() and not same and not force:
        raise ReproduceError(f"{str(out)!r} exists and was not written with these settings; choose another -o "
                             "or pass --force to overwrite it")


OPTIMIZATION_STUDY = "optimize_well_4200"
"""The placement study; every other study file is a sweep."""


def load_study(path: Path, sets, quick: bool, quick_max_iter: int = 2):
    """The study file at `path` with the overrides `sets`: a Sweep (with --quick, its drag axis cut to the
    default), or for OPTIMIZATION_STUDY a placement Problem (with --quick, `quick_max_iter` iterations and
    no global start). Raises the loaders' one-line errors."""
    from .placement import load_problem
    from .sweep import load_sweep

    if Path(path).stem == OPTIMIZATION_STUDY:
        prob = load_problem(path, list(sets), quick_max_iter if quick else None)
        return replace(prob, options=replace(prob.options, global_n=0)) if quick else prob
    sw = load_sweep(path, list(sets))
    return only_default_drag(sw) if quick else sw


def run_study_sweep(sw, out: Path, arch: str = "cpu", threads: int | None = None,
                    batch_size: int | None = None, force: bool = False,
                    progress: Callable[[float, int], None] | None = None) -> dict:
    """Run (or reuse, when `out` holds the same sweep) one sweep study (from `load_study`) into `out`."""
    from . import backend
    from .simulate import sweep_provenance
    from .study import run_sweep, store_of
    from .sweep import default_batch_size, plan

    pl = plan(sw, batch_size or default_batch_size(arch))
    _refuse_other(out, store_of(out, sw), force)
    backend.init(arch, threads)
    return run_sweep(sw, pl, out, arch=arch, threads=threads, force=force, progress=progress,
                     provenance=sweep_provenance(sw, arch))


def run_study_optimization(prob, out: Path, sets, quick: bool, arch: str = "cpu",
                           threads: int | None = None, force: bool = False) -> dict:
    """Run (or reuse, when `out` holds the same problem and settings) the placement study (from
    `load_study` with the same `sets` and `quick`)."""
    from . import backend
    from .placement import optimise_and_record
    from .results import ResultsError, read_attrs
    from .simulate import provenance

    settings = json.dumps({"sets": list(sets), "quick": bool(quick)})
    same = False
    if out.exists():
        try:
            attrs = read_attrs(out, optimization=True)
            same = attrs.get("problem_toml") == prob.text and attrs.get("reproduce_settings") == settings
        except ResultsError:
            same = False
        if same:
            return {"output": str(out), "reused": True, "elapsed_s": 0.0}
    _refuse_other(out, same, force)
    backend.init(arch, threads)
    _, summary = optimise_and_record(prob, out, provenance(prob.resolved, arch), arch, threads,
                                     extra_attrs={"reproduce_settings": settings})
    return {"output": str(out), "reused": False, "elapsed_s": summary["elapsed_s"]}
