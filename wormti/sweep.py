"""Sweeps: grid and Monte-Carlo studies expanded into instances, run in batches into one results store.

A sweep file (TOML) names a base case and what varies:

    name = "amplitude_24hz"
    base = "../cases/horizontal_3000.toml"     # or "default" (the built-in case); relative to the file
    [overrides]                                # dotted case keys applied to the base
    "numerics.duration_s" = 50.0
    [[grid]]                                   # full factorial over all [[grid]] tables
    key = "tools.pressure_amplitude_pa"
    values = [1e6, 2e6, 4e6]                   # or start, stop, num, scale = "linear" | "log"
    [[grid]]                                   # several keys varying together (zipped)
    keys = ["tools.arrangement", "tools.shaker_positions_m"]
    values = [["single", [2250.0]], ["earthworm", [2250.0, 1500.0, 750.0]]]
    [[grid]]                                   # generated layouts: bit-nearest, count, spacing
    key = "tools.shaker_spacing_m"
    values = [500.0, 750.0]
    bit_nearest_m = 2250.0
    count = 3
    [monte_carlo]                              # n samples (crossed with the grid, if any)
    n = 64
    seed = 7
    sampling = "latin_hypercube"               # or "random"
    [monte_carlo.params."friction.static"]
    distribution = "uniform"                   # uniform(low, high) | normal(mean, std[, low, high])
    low = 0.25                                 # | lognormal(median, sigma)
    high = 0.45

Instances are grouped into batches of compatible static choices (node count, time step, duration,
output interval, friction law); tools-off baselines are added once per distinct tools-off case.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .batch import tools_off
from .case import Case
from .casefile import (
    SCHEMA,
    SECTION_SCHEMA,
    CaseError,
    absolute_paths,
    apply_overrides,
    build_case,
    case_hash,
    default_raw,
    read_case_file,
    read_toml_text,
    resolve,
)

SPACING_KEY = "tools.shaker_spacing_m"
SAMPLINGS = ("random", "latin_hypercube")
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("median", "sigma")}
OPTIONAL_DIST_KEYS = {"normal": ("low", "high")}
TOP_KEYS = ("name", "description", "base", "overrides", "grid", "monte_carlo")


class SweepError(ValueError):
    """A sweep file that cannot be used; the message names the key and the fix."""


@dataclass(frozen=True)
class Axis:
    """One grid axis: `keys` vary together through `values` (a list of tuples, one entry per key)."""

    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    bit_nearest_m: float | None = None
    count: int | None = None


@dataclass(frozen=True)
class Distribution:
    kind: str
    params: dict[str, float]

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Quantile function: uniform(0,1) numbers -> samples."""
        from scipy import stats

        p = self.params
        if self.kind == "uniform":
            return p["low"] + u * (p["high"] - p["low"])
        if self.kind == "normal":
            lo = (p.get("low", -np.inf) - p["mean"]) / p["std"]
            hi = (p.get("high", np.inf) - p["mean"]) / p["std"]
            return stats.truncnorm.ppf(u, lo, hi, loc=p["mean"], scale=p["std"])
        return stats.lognorm.ppf(u, s=p["sigma"], scale=p["median"])


@dataclass(frozen=True)
class MonteCarlo:
    n: int
    seed: int
    sampling: str
    params: tuple[tuple[str, Distribution], ...]


@dataclass(frozen=True)
class Sweep:
    name: str
    base_raw: dict = field(hash=False, compare=False)
    axes: tuple[Axis, ...] = ()
    monte_carlo: MonteCarlo | None = None
    text: str = ""
    description: str = ""

    @functools.cached_property  # read per batch while a sweep runs; resolving and hashing the case is not free
    def sweep_hash(self) -> str:
        """sha256 of the sweep file's text and of the resolved base case (its file and --set overrides), so a
        store or its shards are only reused for the same study of the same case."""
        h = hashlib.sha256(self.text.encode())
        h.update(case_hash(resolve(copy.deepcopy(self.base_raw))).encode())
        return h.hexdigest()

    @property
    def swept_keys(self) -> tuple[str, ...]:
        keys = [k for a in self.axes for k in a.keys]
        if self.monte_carlo:
            keys += [k for k, _ in self.monte_carlo.params]
        return tuple(keys)


# ----------------------------------------------------------------------------- parsing


def _check_case_key(key: str, where: str, spacing: bool = False) -> None:
    """A case key (or, where `spacing` allows, the generated-layout key SPACING_KEY of a grid axis)."""
    if key == SPACING_KEY:
        if spacing:
            return
        raise SweepError(f"{where}: {SPACING_KEY} generates layouts and belongs to a [[grid]] axis with "
                         "bit_nearest_m and count")
    parts = key.split(".")
    if len(parts) == 1 and parts[0] == "name":
        return
    if len(parts) == 2 and parts[0] in SCHEMA and parts[1] in SCHEMA[parts[0]]:
        return
    if len(parts) == 4 and parts[:2] == ["string", "sections"] and parts[2].isdigit() and parts[3] in SECTION_SCHEMA:
        return
    import difflib

    known = [f"{sec}.{k}" for sec in SCHEMA for k in SCHEMA[sec]] + [f"string.sections.0.{k}" for k in SECTION_SCHEMA]
    match = difflib.get_close_matches(key, known, n=1)
    hint = f"did you mean {match[0]!r}? " if match else ""
    raise SweepError(f"{where}: {key!r} is not a case key ({hint}use section.key, e.g. friction.static, "
                     "or string.sections.0.od_m)")


def _axis(i: int, t: dict) -> Axis:
    where = f"grid[{i}]"
    if not isinstance(t, dict):
        raise SweepError(f"{where} must be a table ([[grid]] with key = ... and values = [...])")
    allowed = {"key", "keys", "values", "start", "stop", "num", "scale", "bit_nearest_m", "count"}
    for k in t:
        if k not in allowed:
            raise SweepError(f"unknown key {where}.{k}; allowed: {', '.join(sorted(allowed))}")
    if ("key" in t) == ("keys" in t):
        raise SweepError(f"{where}: give either key = \"section.key\" or keys = [...]")
    keys = (t["key"],) if "key" in t else tuple(t["keys"])
    if not keys or not all(isinstance(k, str) for k in keys):
        raise SweepError(f"{where}.keys must be a non-empty list of case keys")
    for k in keys:
        _check_case_key(k, where, spacing=True)
    if "values" in t:
        if any(k in t for k in ("start", "stop", "num")):
            raise SweepError(f"{where}: give values or start/stop/num, not both")
        vals = t["values"]
        if not isinstance(vals, list) or not vals:
            raise SweepError(f"{where}.values is empty; give at least one value")
        if len(keys) > 1:
            if not all(isinstance(v, list) and len(v) == len(keys) for v in vals):
                raise SweepError(f"{where}.values: each entry must be a list of {len(keys)} values, one per key")
            values = tuple(tuple(v) for v in vals)
        else:
            values = tuple((v,) for v in vals)
    else:
        try:
            start, stop, num = float(t["start"]), float(t["stop"]), int(t["num"])
        except (KeyError, TypeError, ValueError):
            raise SweepError(f"{where}: give values = [...] or numbers start, stop and num") from None
        if num < 1:
            raise SweepError(f"{where}.num must be >= 1")
        scale = t.get("scale", "linear")
        if scale == "linear":
            arr = np.linspace(start, stop, num)
        elif scale == "log":
            if start <= 0 or stop <= 0:
                raise SweepError(f"{where}: a log axis needs start > 0 and stop > 0")
            arr = np.geomspace(start, stop, num)
        else:
            raise SweepError(f"{where}.scale must be \"linear\" or \"log\"")
        if len(keys) > 1:
            raise SweepError(f"{where}: start/stop/num takes a single key")
        values = tuple((float(v),) for v in arr)
    bit, count = t.get("bit_nearest_m"), t.get("count")
    if SPACING_KEY in keys:
        if not isinstance(bit, (int, float)) or not isinstance(count, int) or count < 1:
            raise SweepError(f"{where}: a {SPACING_KEY} axis needs bit_nearest_m (m) and count (>= 1)")
        for v in values:
            s = v[keys.index(SPACING_KEY)]
            if not isinstance(s, (int, float)) or s <= 0:
                raise SweepError(f"{where}: shaker spacings must be > 0 m (got {s!r})")
    elif bit is not None or count is not None:
        raise SweepError(f"{where}: bit_nearest_m and count belong to a {SPACING_KEY} axis")
    return Axis(keys, values, None if bit is None else float(bit), count)


def _monte_carlo(t: dict) -> MonteCarlo:
    if not isinstance(t, dict):
        raise SweepError("monte_carlo must be a table ([monte_carlo] with n = ... and [[monte_carlo.params]])")
    allowed = {"n", "seed", "sampling", "params"}
    for k in t:
        if k not in allowed:
            raise SweepError(f"unknown key monte_carlo.{k}; allowed: {', '.join(sorted(allowed))}")
    n, seed = t.get("n"), t.get("seed", 0)
    if not isinstance(n, int) or n < 1:
        raise SweepError("monte_carlo.n must be an integer >= 1")
    if not isinstance(seed, int) or seed < 0:
        raise SweepError("monte_carlo.seed must be an integer >= 0")
    sampling = t.get("sampling", "random")
    if sampling not in SAMPLINGS:
        raise SweepError(f"monte_carlo.sampling must be one of {', '.join(SAMPLINGS)}")
    params = t.get("params", {})
    if not isinstance(params, dict) or not params:
        raise SweepError('monte_carlo.params is empty; add e.g. [monte_carlo.params."friction.static"]')
    out = []
    for key, d in params.items():
        where = f"monte_carlo.params.{key!r}"
        _check_case_key(key, where)
        if not isinstance(d, dict) or d.get("distribution") not in DISTRIBUTIONS:
            raise SweepError(f"{where}.distribution must be one of {', '.join(DISTRIBUTIONS)}")
        kind = d["distribution"]
        need = DISTRIBUTIONS[kind]
        opt = OPTIONAL_DIST_KEYS.get(kind, ())
        for k in d:
            if k != "distribution" and k not in need + opt:
                raise SweepError(f"unknown key {where}.{k}; {kind} takes {', '.join(need + opt)}")
        try:
            p = {k: float(d[k]) for k in need + opt if k in d}
        except (TypeError, ValueError):
            raise SweepError(f"{where}: parameters must be numbers") from None
        missing = [k for k in need if k not in p]
        if missing:
            raise SweepError(f"{where}: {kind} needs {', '.join(missing)}")
        if kind == "uniform" and not p["low"] < p["high"]:
            raise SweepError(f"{where}: uniform needs low < high")
        if kind == "normal" and (p["std"] <= 0 or p.get("low", -np.inf) >= p.get("high", np.inf)):
            raise SweepError(f"{where}: normal needs std > 0 and low < high")
        if kind == "lognormal" and (p["median"] <= 0 or p["sigma"] <= 0):
            raise SweepError(f"{where}: lognormal needs median > 0 and sigma > 0")
        out.append((key, Distribution(kind, p)))
    return MonteCarlo(n, seed, sampling, tuple(out))


def load_sweep(path: str | Path, sets: list[str] | tuple[str, ...] = ()) -> Sweep:
    """Read and check a sweep file; `sets` override the base case (as `wormti run --set`)."""
    path = Path(path)
    try:
        text, raw = read_toml_text(path, "sweep file")
    except CaseError as exc:
        raise SweepError(str(exc)) from None
    return parse_sweep(raw, text + "".join(f"\n#--set {s}" for s in sets), path.resolve().parent, sets)


def parse_sweep(raw: dict, text: str, base_dir: Path | None, sets=()) -> Sweep:
    for k in raw:
        if k not in TOP_KEYS:
            raise SweepError(f"unknown sweep key {k!r}; allowed: {', '.join(TOP_KEYS)}")
    base = raw.get("base", "default")
    if not isinstance(base, str):
        raise SweepError('base must be a case file path or "default"')
    if base == "default":
        base_raw = default_raw()
    else:
        p = Path(base)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        try:
            base_raw = read_case_file(p)
        except CaseError as exc:
            raise SweepError(f"base: {exc}") from None
    overrides = raw.get("overrides", {})
    if not isinstance(overrides, dict):
        raise SweepError("[overrides] must be a table of \"section.key\" = value")
    for k, v in overrides.items():
        _check_case_key(k, "overrides")
        base_raw = _set(base_raw, k, v)
    if base_dir is not None:
        absolute_paths(base_raw, base_dir)  # a file path set in [overrides] is relative to the sweep file
    try:
        base_raw = absolute_paths(apply_overrides(base_raw, sets), Path.cwd())
    except CaseError as exc:
        raise SweepError(str(exc)) from None
    grid = raw.get("grid", [])
    if not isinstance(grid, list):
        raise SweepError("grid must be an array of tables ([[grid]])")
    axes = tuple(_axis(i, t) for i, t in enumerate(grid))
    mc = _monte_carlo(raw["monte_carlo"]) if "monte_carlo" in raw else None
    seen = [k for a in axes for k in a.keys] + ([k for k, _ in mc.params] if mc else [])
    dup = {k for k in seen if seen.count(k) > 1}
    if dup:
        raise SweepError(f"key(s) {', '.join(sorted(dup))} swept twice; sweep each key in one place")
    name = raw.get("name", "sweep")
    sweep = Sweep(name=str(name), base_raw=base_raw, axes=axes, monte_carlo=mc, text=text,
                  description=str(raw.get("description", "")))
    # the base case itself must be valid
    try:
        build_case(resolve(copy.deepcopy(base_raw)))
    except CaseError as exc:
        raise SweepError(f"base case: {exc}") from None
    return sweep


def _set(raw: dict, key: str, value: Any) -> dict:
    from .casefile import set_path

    out = copy.deepcopy(raw)
    set_path(out, key.split("."), value)
    return out


# ----------------------------------------------------------------------------- expansion


@dataclass(frozen=True)
class Point:
    """One instance of the sweep: the value of every swept key."""

    values: tuple[tuple[str, Any], ...]


def expand(sweep: Sweep) -> list[Point]:
    """Grid points (row-major: the first axis varies slowest), each crossed with the Monte-Carlo samples."""
    grid_points = [()]
    for axis in sweep.axes:
        grid_points = [gp + tuple(zip(axis.keys, v)) for gp in grid_points for v in axis.values]
    if sweep.monte_carlo is None:
        return [Point(gp) for gp in grid_points]
    samples = monte_carlo_samples(sweep.monte_carlo)
    keys = [k for k, _ in sweep.monte_carlo.params]
    return [Point(gp + tuple(zip(keys, (float(x) for x in row)))) for gp in grid_points for row in samples]


def monte_carlo_samples(mc: MonteCarlo) -> np.ndarray:
    """(n, d) samples; the same seed gives the same numbers whatever the batching."""
    d = len(mc.params)
    rng = np.random.default_rng(np.random.SeedSequence(mc.seed))
    if mc.sampling == "latin_hypercube":
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=d, seed=rng).random(mc.n)
    else:
        u = rng.random((mc.n, d))
    return np.column_stack([dist.ppf(u[:, j]) for j, (_, dist) in enumerate(mc.params)])


def point_case(sweep: Sweep, point: Point, axes_by_key: dict[str, Axis] | None = None) -> Case:
    """The Case of one sweep point."""
    axes_by_key = axes_by_key or {k: a for a in sweep.axes for k in a.keys}
    raw = copy.deepcopy(sweep.base_raw)
    from .casefile import set_path

    for key, val in point.values:
        if key == SPACING_KEY:
            a = axes_by_key[key]
            set_path(raw, ["tools", "shaker_positions_m"], [a.bit_nearest_m - i * val for i in range(a.count)])
        else:
            set_path(raw, key.split("."), val)
    try:
        return build_case(resolve(raw))
    except CaseError as exc:
        desc = ", ".join(f"{k}={v!r}" for k, v in point.values)
        raise SweepError(f"sweep point ({desc}): {exc}") from None


@dataclass
class Plan:
    """Every instance (sweep points first, then baselines) and how they are batched."""

    cases: list[Case]
    points: list[Point | None]          # None for a baseline
    baseline_index: np.ndarray          # (I,) global index of each instance's baseline
    batches: list[list[int]]            # global instance indices per batch

    @property
    def n_points(self) -> int:
        return sum(p is not None for p in self.points)


def _static_key(c: Case):
    from .discretise import n_elements

    n = c.numerics
    return (n_elements(c), n.time_step_s, n.n_steps, n.output_every, c.friction.law)


BATCH_SIZE = {"cpu": 512, "gpu": 4096}
"""Default instances per engine launch: a CPU batch of 512 keeps both cores busy; a GPU wants thousands of
thread blocks (one per instance) in flight."""


def default_batch_size(arch: str) -> int:
    from .backend import GPU_ARCHS

    return BATCH_SIZE["gpu" if arch in GPU_ARCHS else "cpu"]


def plan(sweep: Sweep, batch_size: int = BATCH_SIZE["cpu"]) -> Plan:
    """Expand, add one baseline per distinct tools-off case, group into batches of compatible instances."""
    if batch_size < 1:
        raise SweepError("--batch-size must be >= 1")
    points = expand(sweep)
    axes_by_key = {k: a for a in sweep.axes for k in a.keys}
    cases = [point_case(sweep, p, axes_by_key) for p in points]
    out_intervals = {c.numerics.output_interval_s for c in cases}
    if len(out_intervals) > 1:
        raise SweepError("numerics.output_interval_s must be the same for every instance of a sweep")
    all_cases: list[Case] = list(cases)
    all_points: list[Point | None] = list(points)
    seen: dict[Case, int] = {}
    base_idx = []
    for c in cases:
        off = tools_off(c)
        if off not in seen:
            seen[off] = len(all_cases)
            all_cases.append(off)
            all_points.append(None)
        base_idx.append(seen[off])
    base_idx += list(range(len(cases), len(all_cases)))
    groups: dict[Any, list[int]] = {}
    for i, c in enumerate(all_cases):
        groups.setdefault(_static_key(c), []).append(i)
    batches = []
    for idx in groups.values():
        for s in range(0, len(idx), batch_size):
            batches.append(idx[s : s + batch_size])
    return Plan(all_cases, all_points, np.array(base_idx, dtype=np.int64), batches)


# ----------------------------------------------------------------------------- estimates


def instance_bytes(n_nodes: int, n_samples: int) -> int:
    """Memory of one instance of n_nodes nodes and n_samples output samples in a batch: engine fields, host
    copies, outputs (bytes, an upper estimate)."""
    cap_n = 1 << (n_nodes - 1).bit_length()
    engine = 8 * 20 * cap_n
    host = 8 * (30 * n_nodes + 4 * n_samples) * 2
    return engine + host


def bytes_per_instance(case: Case) -> int:
    """`instance_bytes` of a case."""
    from .discretise import n_elements

    return instance_bytes(n_elements(case) + 1, case.numerics.n_steps // case.numerics.output_every + 1)


def available_memory_bytes() -> int:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def peak_batch_bytes(pl: Plan) -> int:
    """`bytes_per_instance` summed over the plan's largest batch."""
    return max(sum(bytes_per_instance(pl.cases[i]) for i in b) for b in pl.batches)


def check_fits(need_bytes: float, per_instance_bytes: float, what: str, option: str, fraction: float = 0.5) -> None:
    """SweepError when `what` (needing `need_bytes`) exceeds `fraction` of the available memory, naming the
    value of `option` (instances) that fits."""
    avail = available_memory_bytes() * fraction
    if need_bytes > avail:
        raise SweepError(f"{what} needs about {need_bytes / 2**30:.1f} GiB, more than half the available memory "
                         f"({avail / 2**30:.1f} GiB); use {option} {max(1, int(avail // per_instance_bytes))}")


def check_memory(pl: Plan, batch_size: int) -> None:
    """Refuse a batch size whose batches would not fit in half the available memory."""
    check_fits(peak_batch_bytes(pl), max(bytes_per_instance(c) for c in pl.cases),
               f"a batch of {batch_size} instances", "--batch-size")


ASSUMED_CPU_RATE = 2.0e8
"""Node-updates/s per CPU thread assumed by `dry_run_estimate` (measured 2.2e8 per core: README, Performance)."""


def dry_run_estimate(pl: Plan, arch: str = "cpu", threads: int | None = None) -> dict:
    """What a sweep would cost: {'node_updates', 'estimated_seconds' (None off the CPU: no GPU rate has been
    measured), 'threads', 'assumed_rate_per_thread', 'peak_batch_bytes'}."""
    thr = threads or os.cpu_count() or 1
    work = node_updates(pl)
    return {
        "node_updates": work,
        "estimated_seconds": work / (ASSUMED_CPU_RATE * thr) if arch == "cpu" else None,
        "threads": thr if arch == "cpu" else None,
        "assumed_rate_per_thread": ASSUMED_CPU_RATE if arch == "cpu" else None,
        "peak_batch_bytes": peak_batch_bytes(pl),
    }


def node_updates(pl: Plan) -> float:
    from .discretise import n_elements

    return float(sum((n_elements(c) + 1) * c.numerics.n_steps for c in pl.cases))


# ----------------------------------------------------------------------------- running and the store


def shard_dir(store: Path) -> Path:
    return store.with_name(store.name + ".shards")


def _atomic_json(path: Path, obj: Any) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump(obj, fh, indent=1)
    os.replace(tmp, path)


def param_columns(sweep: Sweep, pl: Plan) -> dict[str, tuple[np.ndarray, str, dict]]:
    """One 1-D column per swept key along `instance`: name -> (values, units, attrs). Baselines: NaN / ''."""
    cols = {}
    n_inst = len(pl.cases)
    for key in sweep.swept_keys:
        vals = [None if p is None else dict(p.values)[key] for p in pl.points]
        sample = next(v for v in vals if v is not None)
        units = _units_of(key)
        if isinstance(sample, str):
            cols[key] = (np.array(["" if v is None else v for v in vals], dtype=object), "1", {})
        elif isinstance(sample, list):
            uniq = []
            for v in vals:
                if v is not None and v not in uniq:
                    uniq.append(v)
            idx = np.array([-1 if v is None else uniq.index(v) for v in vals], dtype=np.int64)
            cols[key] = (idx, "1", {"values": json.dumps(uniq), "long_name": f"index into the values of {key}"})
        else:
            cols[key] = (np.array([np.nan if v is None else float(v) for v in vals]), units, {})
        assert cols[key][0].shape == (n_inst,)
    return cols


def _units_of(key: str) -> str:
    name = key.split(".")[-1]
    # longer suffixes first (_pa_s before _s, _n_s_m2 before _m2)
    for suffix, unit in (("_deg_per_30m", "deg/30m"), ("_n_s_m2", "N s/m2"), ("_pa_s", "Pa s"),
                         ("_kg_m3", "kg/m3"), ("_m_s", "m/s"),
                         ("_pa", "Pa"), ("_hz", "Hz"), ("_deg", "deg"), ("_m2", "m2"), ("_m", "m"), ("_s", "s"),
                         ("_n", "N")):
        if name.endswith(suffix):
            return unit
    return "1"


def sweep_summary(sweep: Sweep, pl: Plan) -> dict:
    return {
        "name": sweep.name,
        "instances": pl.n_points,
        "baselines": len(pl.cases) - pl.n_points,
        "batches": len(pl.batches),
        "batch_sizes": [len(b) for b in pl.batches],
        "swept_keys": list(sweep.swept_keys),
        "node_updates": node_updates(pl),
    }


__all__ = [
    "Axis", "Distribution", "MonteCarlo", "Plan", "Point", "Sweep", "SweepError", "check_memory", "dry_run_estimate",
    "expand",
    "load_sweep", "monte_carlo_samples", "param_columns", "plan", "point_case", "shard_dir", "sweep_summary",
]
