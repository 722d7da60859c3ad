"""Buckling and yield limits per node (engineering.md §14), NumPy only.

Per node: the bending stiffness EI and buoyed weight w of the section holding it (the pipe body), the radial
clearance r = (D_hole - OD_c)/2 of its hole section (OD_c the section's `tool_joint_od_m` when given, else
its body OD), the critical compressions for sinusoidal and helical buckling, and the pipe-body yield force.
Compression is F = -T (T the node tension, positive in tension). a is the inclination, R the radius of the
hole's curvature in the vertical plane (R = 1/|k_alpha|, the build or drop rate).

Forms (sources and what each was checked against: docs/spec/engineering.md §14.2):
- straight inclined hole, sinusoidal (Dawson & Paslay 1984): F_s = 2 sqrt(E I w sin a / r);
- straight inclined hole, helical (Chen, Lin & Cheatham 1990): F_h = 2 sqrt(2) sqrt(E I w sin a / r);
- build (inclination increasing), sinusoidal (Wu & Juvkam-Wold 1995):
  F_s = (4 E I / (r R)) (1 + sqrt(1 + r R^2 w sin a / (4 E I)));
  it is the root of F^2 = (4 E I / r) (w sin a + 2 F / R): Dawson-Paslay with the curvature's push 2F/R
  added to the lateral load. The helical form (derived here, not from a paper) uses the same lateral load
  with Chen's coefficient,
  F_h = (8 E I / (r R)) (1 + sqrt(1 + r R^2 w sin a / (8 E I))) (-> Chen as R -> inf; F_h / F_s runs from
  sqrt(2) at R -> inf to 2 at R -> 0, not a constant sqrt(2));
- drop (inclination decreasing; derived here alike): the compression pushes the pipe away from the low side,
  the lateral load is w sin a - 2F/R: F_s = (4 E I / (r R)) (sqrt(1 + r R^2 w sin a / (4 E I)) - 1), F_h alike
  with 8 E I; both below the straight-hole values and -> them as R -> inf;
- vertical hole, where the inclined forms vanish: Lubinski's 1.94 (E I w^2)^(1/3) (sinusoidal, Lubinski 1950)
  and 5.55 (E I w^2)^(1/3) (helical, Wu, Juvkam-Wold & Lu 1993) are a floor under every form.
A turn (azimuth change) does not press the pipe with or against gravity and is treated as straight.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.case import Case
from ..model.well import HoleSection
from ..units import G_M_S2
from .discretise import Grid, yield_force_per_node_n

STATES = ("none", "sinusoidal", "helical")
"""Buckling state names, indexed by the integer states of `buckling_state`."""
FLAG_VALUES = np.array([0, 1, 2], dtype=np.int8)
FLAG_MEANINGS = " ".join(STATES)
"""CF-style `flag_values` / `flag_meanings` of a stored `buckling_state`; -1 marks no node (a padded grid)."""
VERTICAL_SINUSOIDAL = 1.94
VERTICAL_HELICAL = 5.55
"""Coefficients of (E I w^2)^(1/3) for the vertical-hole limits (Lubinski 1950; Wu, Juvkam-Wold & Lu 1993)."""
SINUSOIDAL_COEF = 4.0
HELICAL_COEF = 8.0
"""F^2 = (C E I / r) q with q the lateral load per length: C = 4 (Dawson-Paslay), 8 (Chen, Lin & Cheatham)."""


@dataclass(frozen=True)
class BucklingLimits:
    """Per-node limits of one case on one grid; every array (N,), SI units."""

    md_m: np.ndarray
    ei_n_m2: np.ndarray               # bending stiffness E I of the section at the node
    weight_n_m: np.ndarray            # buoyed weight per length w
    clearance_m: np.ndarray           # radial clearance r = (D_hole - OD_c) / 2 (> 0)
    sinusoidal_critical_n: np.ndarray  # compression F_s at which sinusoidal buckling starts
    helical_critical_n: np.ndarray     # compression F_h at which helical buckling starts
    yield_force_n: np.ndarray          # pipe-body yield force sigma_y A
    cell_m: np.ndarray                 # control-volume length of the node

    @property
    def helical_contact_per_n2(self) -> np.ndarray:
        """(N,) 1/N: Mitchell's helical contact force per length r F^2 / (4 E I) times the node's cell length,
        divided by F^2: times F^2 (N^2) it is the node's extra contact force (N) wherever F >= F_h."""
        return self.clearance_m * self.cell_m / (4.0 * self.ei_n_m2)


def section_per_node(case: Case, grid: Grid, attr) -> np.ndarray:
    """(N,) a section property `attr(section)` at each node; a node on a section boundary takes the lower value."""
    out = np.full(grid.n_nodes, np.inf)
    for top, bottom, sec in case.string.boundaries_m(case.length_m):
        inside = (grid.s_m >= top - 1e-9) & (grid.s_m <= bottom + 1e-9)
        out[inside] = np.minimum(out[inside], attr(sec))
    return out


def hole_diameter_per_node(case: Case, grid: Grid) -> np.ndarray:
    """(N,) the hole diameter at each node (no `[[well.hole]]`: HoleSection's default); a node on a boundary
    takes the smaller."""
    if not case.well.hole:
        return np.full(grid.n_nodes, HoleSection.diameter_m)
    out = np.full(grid.n_nodes, np.inf)
    for top, bottom, sec in case.well.hole_bounds_m():
        inside = (grid.s_m >= top - 1e-9) & (grid.s_m <= bottom + 1e-9)
        out[inside] = np.minimum(out[inside], sec.diameter_m)
    return out


def straight_critical_n(coef: float, ei, w, sin_a, r):
    """sqrt(coef E I w sin a / r): coef 4 Dawson-Paslay's sinusoidal, 8 Chen's helical (N)."""
    return np.sqrt(coef * ei * np.maximum(w, 0.0) * np.abs(sin_a) / r)


def curved_critical_n(coef: float, ei, w, sin_a, r, radius_m, build: bool | np.ndarray = True):
    """The curved-hole critical compression (N): the positive root of F^2 = (coef E I / r)(w sin a +- 2F/R),
    + in a build, - in a drop: (coef E I/(r R)) (sqrt(1 + r R^2 w sin a/(coef E I)) +- 1). R = inf: the
    straight form."""
    ei, w, sin_a, r, radius = (np.asarray(x, dtype=float) for x in (ei, w, sin_a, r, radius_m))
    q = np.maximum(w, 0.0) * np.abs(sin_a)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a = coef * ei / (r * radius)
        root = np.sqrt(1.0 + r * radius**2 * q / (coef * ei))
        curved = a * (root + np.where(build, 1.0, -1.0))
        # a drop's difference of two near-equal terms, in the cancellation-free form: a x / (root + 1),
        # x = r R^2 q / (coef E I)
        drop = coef * ei / (r * radius) * (r * radius**2 * q / (coef * ei)) / (root + 1.0)
        curved = np.where(build, curved, drop)
    return np.where(np.isfinite(radius), curved, straight_critical_n(coef, ei, w, sin_a, r))


def buckling_limits(case: Case, grid: Grid) -> BucklingLimits:
    """The per-node limits of `case` on `grid` (engineering.md §14)."""
    ei = section_per_node(case, grid, lambda s: s.youngs_modulus_pa * math.pi * (s.od_m**4 - s.id_m**4) / 64)
    # the larger contact OD (the smaller clearance): the tool joint's where given
    od = section_per_node(case, grid, lambda s: -s.clearance_od_m) * -1.0
    rho_mud = case.fluid.density_kg_m3
    w = section_per_node(case, grid, lambda s: s.density_kg_m3 * s.area_m2 * G_M_S2 * (1 - rho_mud / s.density_kg_m3))
    r = (hole_diameter_per_node(case, grid) - od) / 2
    if np.any(r <= 0):
        at = float(grid.s_m[np.argmax(r <= 0)])
        raise InputError(f"the string's OD fills the hole at {at:g} m MD (radial clearance {r.min():.4g} m): give a "
                         "well.hole diameter_m larger than the section's od_m (and tool_joint_od_m)")
    sin_a = np.sin(grid.inc_rad)
    ka = grid.ka_cell / grid.cell_m  # d alpha / ds (1/m): > 0 building, < 0 dropping
    with np.errstate(divide="ignore"):
        radius = np.where(ka != 0, 1.0 / np.abs(ka), np.inf)
    build = ka > 0
    f_s = curved_critical_n(SINUSOIDAL_COEF, ei, w, sin_a, r, radius, build)
    f_h = curved_critical_n(HELICAL_COEF, ei, w, sin_a, r, radius, build)
    lub = np.cbrt(ei * np.maximum(w, 0.0) ** 2)
    f_s = np.maximum(f_s, VERTICAL_SINUSOIDAL * lub)
    f_h = np.maximum(f_h, VERTICAL_HELICAL * lub)
    return BucklingLimits(md_m=grid.s_m.copy(), ei_n_m2=ei, weight_n_m=w, clearance_m=r, sinusoidal_critical_n=f_s,
                          helical_critical_n=f_h, yield_force_n=yield_force_per_node_n(case, grid),
                          cell_m=grid.cell_m.copy())


def buckling_state(tension_n: np.ndarray, limits: BucklingLimits) -> np.ndarray:
    """Integer state per node (0 none, 1 sinusoidal, 2 helical; names in STATES) of the tensions (..., N):
    helical where F = -T >= F_h, sinusoidal where F_s <= F < F_h. A NaN tension (no node) gives -1."""
    t = np.asarray(tension_n, dtype=float)
    f = -t
    st = np.where(f >= limits.helical_critical_n, 2, np.where(f >= limits.sinusoidal_critical_n, 1, 0))
    return np.where(np.isnan(t), -1, st).astype(np.int8)


def state_names(states: np.ndarray) -> list[str]:
    """The STATES names of integer states (N,) ("" for -1, no node)."""
    return [STATES[int(s)] if s >= 0 else "" for s in np.asarray(states).ravel()]


@dataclass(frozen=True)
class BucklingSummary:
    """Scalars of one tension profile against its limits (each (...,) over the leading axes of the tensions)."""

    sinusoidal_length_m: np.ndarray   # length of string in the sinusoidal state (not helical)
    helical_length_m: np.ndarray      # length of string in the helical state
    deepest_helical_md_m: np.ndarray  # deepest helical node (NaN: none)
    max_compression_ratio: np.ndarray  # max over nodes of F / F_h (F = -T; <= 0 where all in tension)
    max_yield_ratio: np.ndarray       # max over nodes of |T| / yield force
    yielded: np.ndarray               # max_yield_ratio > 1

    def row(self, i=()) -> dict:
        """The scalars of one profile as plain Python numbers (JSON): floats (None for NaN), `yielded` a bool."""
        def f(k):
            v = np.asarray(getattr(self, k))[i]
            return bool(v) if k == "yielded" else None if math.isnan(float(v)) else float(v)
        return {k: f(k) for k in SUMMARY_KEYS}


SUMMARY_KEYS = tuple(f.name for f in dataclasses.fields(BucklingSummary))
"""The buckling and yield scalars of a profile (`BucklingSummary`'s fields, in order): one per T&D row
(`loadcases.HookLoadTable.buckling`) and per run instance (the results datasets of the same names)."""


def summarise(tension_n: np.ndarray, limits: BucklingLimits, max_tension_n: np.ndarray | None = None,
              states: np.ndarray | None = None) -> BucklingSummary:
    """Buckling and yield scalars of tensions (..., N) (NaN past a string's end): the state from `tension_n`
    (or `states` given), yield from the larger of |tension_n| and `max_tension_n` (a run's window maximum)."""
    t = np.asarray(tension_n, dtype=float)
    st = buckling_state(t, limits) if states is None else np.asarray(states)
    cell, md = limits.cell_m, limits.md_m
    sinus = np.sum(np.where(st == 1, cell, 0.0), axis=-1)
    hel = np.sum(np.where(st == 2, cell, 0.0), axis=-1)
    deepest = np.max(np.where(st == 2, md, -np.inf), axis=-1)
    deepest = np.where(np.isfinite(deepest), deepest, np.nan)
    ratio = np.nanmax(np.where(np.isnan(t), -np.inf, -t / limits.helical_critical_n), axis=-1)
    load = np.abs(t) if max_tension_n is None else np.fmax(np.abs(t), np.asarray(max_tension_n, dtype=float))
    yr = np.max(np.where(np.isnan(load), 0.0, load / limits.yield_force_n), axis=-1)
    return BucklingSummary(sinusoidal_length_m=sinus, helical_length_m=hel, deepest_helical_md_m=deepest,
                           max_compression_ratio=ratio, max_yield_ratio=yr, yielded=yr > 1.0)


def buckling_data(batch, red: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The buckling datasets of a batch (`numerics.batch`, its `cases` and `grids`) from its reduced outputs
    (`numerics.outputs.reduce_outputs`): the state per node (B, N) at the evaluation window's minimum tension
    (`min_tension_eval_n`), the limits (B, N), the engine's `helical_fraction` (B, N), and the SUMMARY_KEYS
    scalars (B,) (yield from the window's max |T|)."""
    limits: dict[int, BucklingLimits] = {}  # one per grid: the batch's instances share its cached grids
    for c, g in zip(batch.cases, batch.grids):
        if id(g) not in limits:
            limits[id(g)] = buckling_limits(c, g)
    lims = [limits[id(g)] for g in batch.grids]
    t_min, t_max = red["min_tension_eval_n"], red["max_tension_eval_n"]
    states = [buckling_state(t_min[i], lim) for i, lim in enumerate(lims)]
    summ = [summarise(t_min[i], lim, max_tension_n=t_max[i], states=st)
            for i, (lim, st) in enumerate(zip(lims, states))]
    data = {"buckling_state": np.stack(states).astype(np.int8),
            **{k: np.stack([getattr(lim, k) for lim in lims])
               for k in ("sinusoidal_critical_n", "helical_critical_n", "yield_force_n")},
            **{k: np.array([getattr(x, k) for x in summ]) for k in SUMMARY_KEYS},
            "helical_fraction": np.asarray(red["helical_fraction"], dtype=float)}
    data["yielded"] = data["yielded"].astype(np.int8)
    return data
