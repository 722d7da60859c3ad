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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import units
from ..errors import InputError
from ..model.case import Case
from ..model.casefile import (
    STUDY_KEYS,
    CaseError,
    build_case,
    case_hash,
    check_case_key,
    read_toml_text,
    resolve,
    study_base,
)

SPACING_KEY = "tools.shaker_spacing_m"
SAMPLINGS = ("random", "latin_hypercube")
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("median", "sigma")}
OPTIONAL_DIST_KEYS = {"normal": ("low", "high")}
TOP_KEYS = (*STUDY_KEYS, "grid", "monte_carlo")


class SweepError(InputError):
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
    try:
        check_case_key(key, where)
    except CaseError as exc:
        raise SweepError(str(exc)) from None


def _value(key: str, value: Any, where: str) -> Any:
    """A value for case key `key` (lists element-wise) with its quantity strings converted to the key's unit."""
    try:
        if isinstance(value, list):
            return [units.key_value(key, x, f"{where}[{j}]") for j, x in enumerate(value)]
        return units.key_value(key, value, where)
    except InputError as exc:
        raise SweepError(str(exc)) from None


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
            values = tuple(tuple(_value(k, x, f"{where}.values[{j}]") for k, x in zip(keys, v))
                           for j, v in enumerate(vals))
        else:
            values = tuple((_value(keys[0], v, f"{where}.values[{j}]"),) for j, v in enumerate(vals))
    else:
        try:
            start = float(_value(keys[0], t["start"], f"{where}.start"))
            stop = float(_value(keys[0], t["stop"], f"{where}.stop"))
            num = int(t["num"])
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
    bit, count = _value("bit_nearest_m", t.get("bit_nearest_m"), f"{where}.bit_nearest_m"), t.get("count")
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


def parse_monte_carlo(t: dict) -> MonteCarlo:
    """A `[monte_carlo]` table (as read from TOML) -> its checked `MonteCarlo`; SweepError naming the bad key."""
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
            # every parameter is in the key's unit but lognormal's sigma (of the log, dimensionless)
            p = {k: float(_value(key if k != "sigma" else "", d[k], f"{where}.{k}")) for k in need + opt if k in d}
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
    overrides = raw.get("overrides", {})
    if isinstance(overrides, dict) and SPACING_KEY in overrides:
        _check_case_key(SPACING_KEY, "overrides")  # generated layouts belong to a grid axis
    try:
        base_raw = study_base(raw, base_dir, sets)
    except CaseError as exc:
        raise SweepError(str(exc)) from None
    grid = raw.get("grid", [])
    if not isinstance(grid, list):
        raise SweepError("grid must be an array of tables ([[grid]])")
    axes = tuple(_axis(i, t) for i, t in enumerate(grid))
    mc = parse_monte_carlo(raw["monte_carlo"]) if "monte_carlo" in raw else None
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
    from ..model.casefile import set_path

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
