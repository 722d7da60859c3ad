"""The paper's studies, in one table: each study's file (package data), its figures and its verdicts, and
how `wormti reproduce` runs (or reuses) its stores. Adding a study: its TOML in `data/` and a row in STUDIES.

Each study runs under every starting protocol (engineering.md §11) its folder has a file for: `NAME.toml`
(the paper's, `static_limit`) and, where present, `NAME_sliding.toml` (the same study drilling ahead in
steady sliding), into `NAME.h5` and `NAME_sliding.h5`.
"""

from __future__ import annotations

import copy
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

VARIANTS = ("", "_sliding")
"""File-name suffixes of a study's protocol variants, in the report's order: the paper's file first."""


@dataclass(frozen=True)
class Variant:
    """One protocol variant of a study: its file suffix, its starting protocol (the resolved
    `drilling.initial_state`) and what `load_study` read (a Sweep or a placement Problem)."""

    suffix: str
    protocol: str
    loaded: Any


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


def variant_store(store: Path, suffix: str) -> Path:
    """The store of a study's variant beside the paper's: `NAME.h5` -> `NAME_sliding.h5`, `NAME-quick.h5` ->
    `NAME_sliding-quick.h5`."""
    name = store.name
    cut = name.find("-quick") if "-quick" in name else len(name) - len(store.suffix)
    return store.with_name(name[:cut] + suffix + name[cut:])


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


def _load_one(path: Path, study: Study | None, sets, quick: bool, quick_max_iter: int):
    from wormti.model.casefile import build_case, resolve
    from wormti.placement.problem import load_problem
    from wormti.studies.sweepfile import load_sweep

    if study is not None and study.optimization:
        prob = load_problem(path, list(sets), quick_max_iter if quick else None)
        prob = replace(prob, options=replace(prob.options, global_n=0)) if quick else prob
        return prob, prob.case.drilling.initial_state
    sw = load_sweep(path, list(sets))
    case = build_case(resolve(copy.deepcopy(sw.base_raw)))
    return (only_default_drag(sw) if quick else sw), case.drilling.initial_state


def load_study(path: Path, sets, quick: bool, quick_max_iter: int = QUICK_MAX_ITER) -> tuple[Variant, ...]:
    """The study file at `path` and its protocol variants beside it (`NAME_sliding.toml`), each with the
    overrides `sets`: a Sweep (with --quick, its drag axis cut to the default), or for an optimisation study a
    placement Problem (with --quick, `quick_max_iter` iterations and no global start). Raises the loaders'
    one-line errors."""
    path = Path(path)
    study = STUDIES.get(path.stem)
    out = []
    for suffix in VARIANTS:
        p = path.with_name(path.stem + suffix + path.suffix)
        if suffix and not p.is_file():
            continue
        loaded, protocol = _load_one(p, study, sets, quick, quick_max_iter)
        out.append(Variant(suffix, protocol, loaded))
    return tuple(out)


def run_study_sweep(variants: tuple[Variant, ...], out: Path, arch: str = "cpu", threads: int | None = None,
                    batch_size: int | None = None, force: bool = False,
                    progress: Callable[..., None] | None = None) -> dict:
    """Run (or reuse, where a store holds the same sweep) each variant of one sweep study (from `load_study`)
    into `out` and its variant stores beside it: {protocol: run_sweep's summary}. Every store is checked
    before anything runs; `progress(done, total)` counts the instances of all variants."""
    from wormti.engine import backend
    from wormti.simulate import sweep_provenance
    from wormti.studies.plan import default_batch_size, plan
    from wormti.studies.runner import run_sweep, started_batch_size, store_of

    jobs = []
    for v in variants:
        store = variant_store(out, v.suffix)
        pl = plan(v.loaded, batch_size or started_batch_size(store, v.loaded) or default_batch_size(arch))
        _refuse_other(store, store_of(store, v.loaded), force)
        jobs.append((v, store, pl))
    backend.init(arch, threads)
    total = sum(len(pl.cases) for _, _, pl in jobs)
    summaries, offset = {}, 0
    for v, store, pl in jobs:

        def step(n, _total=None, *note, _offset=offset):
            if progress is not None:
                progress(_offset + n, total, *note)

        summaries[v.protocol] = run_sweep(v.loaded, pl, store, arch=arch, threads=threads, force=force,
                                          progress=step, provenance=sweep_provenance(v.loaded, arch))
        offset += len(pl.cases)
    return summaries


def run_study_optimization(variants: tuple[Variant, ...], out: Path, sets, quick: bool, arch: str = "cpu",
                           threads: int | None = None, force: bool = False) -> dict:
    """Run (or reuse, where a record holds the same problem and settings) each variant of an optimisation
    study (from `load_study` with the same `sets` and `quick`) into `out` and its variant records beside it."""
    from wormti.engine import backend
    from wormti.io.results import ResultsError, read_attrs
    from wormti.placement.record import optimise_and_record
    from wormti.simulate import provenance

    settings = json.dumps({"sets": list(sets), "quick": bool(quick)})
    todo = []
    for v in variants:
        store = variant_store(out, v.suffix)
        same = False
        if store.exists():
            try:
                attrs = read_attrs(store, optimization=True)
                same = attrs.get("problem_toml") == v.loaded.text and attrs.get("reproduce_settings") == settings
            except ResultsError:
                same = False
        _refuse_other(store, same, force)
        if not same:
            todo.append((v, store))
    result = {}
    if todo:
        backend.init(arch, threads)
    for v in variants:
        result[v.protocol] = {"output": str(variant_store(out, v.suffix)), "reused": True, "elapsed_s": 0.0}
    for v, store in todo:
        _, summary = optimise_and_record(v.loaded, store, provenance(v.loaded.resolved, arch), arch, threads,
                                         extra_attrs={"reproduce_settings": settings,
                                                      "reproduce_protocol": v.protocol})
        result[v.protocol] = {"output": str(store), "reused": False, "elapsed_s": summary["elapsed_s"]}
    return result


def open_study(study: str, store: Path) -> dict[str, Any]:
    """A study's stores opened for its figures and verdicts, {protocol: store} in VARIANTS order (the
    paper's store and each variant store found beside it): Results, or (tables, attrs, runs)."""
    from wormti.analysis import open_store
    from wormti.io.results import open_optimization

    out: dict[str, Any] = {}
    for suffix in VARIANTS:
        path = variant_store(Path(store), suffix)
        if suffix and not path.exists():
            continue
        obj = open_optimization(path) if STUDIES[study].optimization else open_store(path)
        out.setdefault(protocol_of(obj, "static_limit" if not suffix else suffix.lstrip("_")), obj)
    return out


def protocol_of(obj, default: str) -> str:
    """The starting protocol of a sweep store (Results) or an optimisation record (tables, attrs, runs)."""
    from wormti.io.results import Results

    if isinstance(obj, Results):
        states = set(obj.strings.get("initial_state", []))
        return states.pop() if len(states) == 1 else default
    attrs = obj[1]
    if attrs.get("reproduce_protocol"):
        return str(attrs["reproduce_protocol"])
    return protocol_of(obj[2], default) if obj[2] is not None else default
