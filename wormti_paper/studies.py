"""The paper's studies, in one table: each study's file (package data), its figures and its verdicts, and
how `wormti reproduce` runs (or reuses) its store. Adding a study: its TOML in `data/` and a row in STUDIES.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from wormti.errors import InputError

from . import claims, figures
from .claims import DEFAULT_DRAG, DRAG_KEY


class ReproduceError(InputError):
    """A study folder or store that cannot be used; the message says what to do."""


@dataclass(frozen=True)
class Study:
    """One of the paper's studies: `data/NAME.toml` (a sweep, or an optimisation when `optimization`), the
    figures drawn from its store and the claims judged on it."""

    name: str
    figures: Callable[[Any, Path], list[tuple[str, str]]]
    verdicts: Callable[..., list[claims.Claim]]
    optimization: bool = False


STUDIES: dict[str, Study] = {s.name: s for s in (
    Study("arrangements", figures.arrangements, claims.verdict_arrangements),
    Study("amplitude_24hz", figures.amplitude, claims.verdict_amplitude),
    Study("frequency_2mpa", figures.frequency, claims.verdict_frequency),
    Study("wriggle", figures.wriggle, claims.verdict_wriggle),
    Study("spacing", figures.spacing, claims.verdict_spacing),
    Study("phase_lag", figures.phase_lag, claims.verdict_phase_lag),
    Study("optimize_well_4200", figures.optimization, lambda record: claims.verdict_optimization(*record),
          optimization=True),
)}
"""The studies in the report's order."""

QUICK_SETS = ("numerics.duration_s=3.5", "numerics.settle_s=1.0")
QUICK_MAX_ITER = 2
"""`wormti reproduce --quick`: short runs, the default drag only, two optimiser iterations, no global start."""


def data_dir() -> Path:
    """The installed study files (package data `wormti_paper/data`)."""
    return Path(str(resources.files(__package__) / "data"))


def find_studies(given: str | Path | None = None) -> Path:
    """The folder of the study files: `given`, else the package's own."""
    if given:
        p = Path(given)
        if not p.is_dir():
            raise ReproduceError(f"--studies-dir {str(given)!r} is not a folder")
        return p
    return data_dir()


def store_name(study: str, quick: bool) -> str:
    return f"{study}{'-quick' if quick else ''}.h5"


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


def load_study(path: Path, sets, quick: bool, quick_max_iter: int = QUICK_MAX_ITER):
    """The study file at `path` with the overrides `sets`: a Sweep (with --quick, its drag axis cut to the
    default), or for an optimisation study a placement Problem (with --quick, `quick_max_iter` iterations and
    no global start). Raises the loaders' one-line errors."""
    from wormti.placement.problem import load_problem
    from wormti.studies.sweepfile import load_sweep

    study = STUDIES.get(Path(path).stem)
    if study is not None and study.optimization:
        prob = load_problem(path, list(sets), quick_max_iter if quick else None)
        return replace(prob, options=replace(prob.options, global_n=0)) if quick else prob
    sw = load_sweep(path, list(sets))
    return only_default_drag(sw) if quick else sw


def run_study_sweep(sw, out: Path, arch: str = "cpu", threads: int | None = None,
                    batch_size: int | None = None, force: bool = False,
                    progress: Callable[[float, int], None] | None = None) -> dict:
    """Run (or reuse, when `out` holds the same sweep) one sweep study (from `load_study`) into `out`."""
    from wormti.engine import backend
    from wormti.simulate import sweep_provenance
    from wormti.studies.plan import default_batch_size, plan
    from wormti.studies.runner import run_sweep, started_batch_size, store_of

    pl = plan(sw, batch_size or started_batch_size(out, sw) or default_batch_size(arch))
    _refuse_other(out, store_of(out, sw), force)
    backend.init(arch, threads)
    return run_sweep(sw, pl, out, arch=arch, threads=threads, force=force, progress=progress,
                     provenance=sweep_provenance(sw, arch))


def run_study_optimization(prob, out: Path, sets, quick: bool, arch: str = "cpu",
                           threads: int | None = None, force: bool = False) -> dict:
    """Run (or reuse, when `out` holds the same problem and settings) an optimisation study (from
    `load_study` with the same `sets` and `quick`)."""
    from wormti.engine import backend
    from wormti.io.results import ResultsError, read_attrs
    from wormti.placement.record import optimise_and_record
    from wormti.simulate import provenance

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


def open_study(study: str, store: Path):
    """A study's store opened for its figures and verdicts: Results, or (tables, attrs, runs)."""
    from wormti.analysis import open_store
    from wormti.io.results import open_optimization

    return open_optimization(store) if STUDIES[study].optimization else open_store(store)
