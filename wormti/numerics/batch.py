"""Many discretised cases -> one struct-of-arrays with an instance axis (NumPy only).

Static choices shared by the batch: node count N, time step, step count, output interval, friction
law. Everything else is per instance: arrays of shape (B,), (B, N) or (B, S).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError
from ..model.case import FRICTION_LAWS, Case, Fluid, n_elements
from ..model.tools import PULSE_SHAPES, Tools
from .buckling import buckling_limits
from .discretise import (
    Grid,
    discretise,
    node_friction,
    shaker_table,
    warn_plausibility,
    warn_resolution,
    warn_rounding,
)
from .rotation import (
    RotatingState,
    TorsionBatch,
    TorsionGrid,
    rotating_state,
    steady_rotation,
    torsion_batch,
    torsion_grid,
)
from .statics import StaticState, initial_velocity_m_s, solve_initial_state

LAWS = {name: i for i, name in enumerate(FRICTION_LAWS)}
"""The kernels' law template value of each friction law (`model.case.FRICTION_LAWS`, in its order)."""
STICK_SLIP, SEED_LITERAL = LAWS["stick_slip"], LAWS["seed_literal"]
STICK_TOLERANCE = 1e-9
"""Relative tolerance of the stick test |Q| <= mu_s N (1 + tol): the initial state sits exactly on the limit."""


@dataclass
class Batch:
    """Inputs of one engine launch. B instances, N nodes, S shaker slots."""

    cases: list[Case]
    is_baseline: np.ndarray         # (B,) bool
    n_nodes: int
    time_step_s: float
    n_steps: int
    output_every: int
    law: str
    # (B, N) per node
    inv_d: np.ndarray               # 1 / (m/tau + C/2)
    c_minus: np.ndarray             # m/tau - C/2
    r0_n: np.ndarray                # constant force part: T0_e - T0_{e-1} + g^p (- F_top at node 0)
    ea_h: np.ndarray                # (B, N): element p's EA/h in column p (last column unused, 0)
    tn0_n: np.ndarray               # initial node tension
    ka: np.ndarray
    kp: np.ndarray
    lat: np.ndarray
    mass_kg: np.ndarray
    # (B,) per instance
    mu_s: np.ndarray   # (B, N) static friction per node (per hole section)
    mu_d: np.ndarray   # (B, N) dynamic friction per node
    sign: np.ndarray                # +1 physical, -1 seed reading of the contact force
    dirichlet: np.ndarray           # int32: 1 = bit forced to ROP t
    rop_m_s: np.ndarray
    k_on: np.ndarray                # int32: first step of the [t_on, t_end] window
    k_eval: np.ndarray              # int32: first step of the evaluation window
    k_mid: np.ndarray               # int32: first step of the evaluation window's second half
    freq_hz: np.ndarray
    shape: np.ndarray               # int32 index into PULSE_SHAPES
    u0_top_m: np.ndarray            # initial top displacement
    hook_load_n: np.ndarray         # top force of the initial state's march (the default top force)
    top_force_n: np.ndarray         # the top force actually applied
    initial_wob_n: np.ndarray
    v0_m_s: np.ndarray              # initial velocity of every node: the ROP when sliding, else 0
    # (B, S) per shaker slot (amplitude 0 = unused)
    sh_ju: np.ndarray
    sh_fu: np.ndarray
    sh_jl: np.ndarray
    sh_fl: np.ndarray
    sh_amp_n: np.ndarray
    sh_delay_s: np.ndarray
    # (B, N) helical buckling (engineering.md §14): the window's helical fraction counts the steps with
    # -T >= helical_critical_n (always); helical_per_n2 > 0 only with friction.buckling_contact = "helical"
    helical_critical_n: np.ndarray  # F_h of each node (inf where the string fills the hole: it cannot buckle)
    helical_per_n2: np.ndarray      # r cell / (4 E I): the node's helical contact force is this times T^2
    grids: list[Grid] = field(default_factory=list)
    statics: list[StaticState] = field(default_factory=list)
    rot: TorsionBatch | None = None
    """The torsional inputs (engineering.md §18) when some instance turns (`Rotation.active`); None: the axial model,
    nothing torsional is advanced (the static choice rotation off)."""

    @property
    def n_instances(self) -> int:
        return len(self.cases)

    @property
    def n_shakers(self) -> int:
        return self.sh_amp_n.shape[1]

    @property
    def n_samples(self) -> int:
        """Output samples including t = 0."""
        return self.n_steps // self.output_every + 1

    def select(self, idx) -> Batch:
        """A sub-batch of the instances `idx` (same static choices)."""
        idx = np.asarray(idx)
        kw = {}
        for name, val in self.__dict__.items():
            if isinstance(val, np.ndarray):
                kw[name] = val[idx]
            elif name in ("cases", "grids", "statics"):
                kw[name] = [val[int(i)] for i in idx] if val else []
            elif name == "rot":
                kw[name] = None if val is None else val.select(idx)
            else:
                kw[name] = val
        return Batch(**kw)


def tools_off(case: Case) -> Case:
    """The same case with the tools switched off (the delta_wob baseline); windows unchanged.

    Keys that only shape the pulse (frequency, amplitude, pulse speed, mud viscosity) are reset to their
    defaults, so cases differing only in those share one baseline; a turning case keeps its viscosity (it sets the
    Couette drag on its rotation, engineering.md §18).
    """
    viscosity = case.fluid.plastic_viscosity_pa_s if case.rotation.active else Fluid.plastic_viscosity_pa_s
    return replace(case, tools=Tools(arrangement="none", start_s=case.tools.start_s),
                   fluid=replace(case.fluid, pulse_speed_m_s=Fluid.pulse_speed_m_s, plastic_viscosity_pa_s=viscosity))


def batch_key(case: Case) -> tuple:
    """What instances of one batch must share (the static choices): node count, time step, step count,
    output interval and friction law. Cases with equal keys can run together."""
    n = case.numerics
    return (n_elements(case) + 1, n.time_step_s, n.n_steps, n.output_every, case.friction.law)


def with_baselines(cases: Sequence[Case]) -> tuple[list[Case], list[bool], np.ndarray]:
    """The cases followed by one tools-off baseline per distinct `tools_off` case.

    Returns (all cases, is_baseline flags, baseline index of every instance: a baseline is its own).
    """
    allc = list(cases)
    index = np.zeros(len(allc), dtype=np.int64)
    seen: dict[Case, int] = {}
    for i, c in enumerate(cases):
        off = tools_off(c)
        if off not in seen:
            seen[off] = len(allc)
            allc.append(off)
        index[i] = seen[off]
    index = np.concatenate([index, np.arange(len(cases), len(allc))])
    return allc, [False] * len(cases) + [True] * (len(allc) - len(cases)), index


def helical_per_node(case: Case, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """(F_h (N,), helical contact coefficient (N,), 0 unless friction.buckling_contact = "helical") of a case.
    A string that fills the hole somewhere (no radial clearance) has no buckling limit: F_h = inf there, unless
    the helical contact is switched on (buckling_limits' InputError names the node)."""
    try:
        lim = buckling_limits(case, grid)
    except InputError:
        if case.friction.buckling_contact == "helical":
            raise
        return np.full(grid.n_nodes, np.inf), np.zeros(grid.n_nodes)
    per = lim.helical_contact_per_n2 if case.friction.buckling_contact == "helical" else np.zeros(grid.n_nodes)
    return lim.helical_critical_n, per


class _Pieces:
    """The discretised pieces of a batch's cases, each computed once per distinct key: a grid depends on the
    geometry and numerics only, its static state also on friction and initial WOB, its helical limits on the grid
    and the buckling contact; with rotation the torsional grid also on the mud and the bit, the steady rotating
    slide on both. Each warning is given once per batch: rounding per numerics, resolution per grid and
    frequency, plausibility per well, friction and tools."""

    def __init__(self, turning: bool):
        self.turning = turning
        self.grids, self.statics, self.frictions, self.helicals, self.tables = [], [], [], [], []
        self.tgrids, self.rstates = [], []
        self._grid: dict[tuple, Grid] = {}
        self._static: dict[tuple, StaticState] = {}
        self._helical: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._tgrid: dict[tuple, TorsionGrid] = {}
        self._rstate: dict[tuple, RotatingState] = {}
        self._warned: set[tuple] = set()

    def add(self, c: Case) -> None:
        key = (c.well, c.string, c.fluid.density_kg_m3, c.numerics.node_spacing_m, c.numerics.time_step_s)
        steady = steady_rotation(c)
        skey = (key, c.friction, c.drilling, c.fluid.drag_n_s_m2)
        g = _cached(self._grid, key, lambda: discretise(c))
        if self.turning:
            tkey = (key, c.fluid, c.rotation.bit, c.rotation.bit_torque_factor, c.rotation.bit_diameter_m)
            tg = _cached(self._tgrid, tkey, lambda: torsion_grid(c, g))
            self.tgrids.append(tg)
            self.rstates.append(_cached(self._rstate, (skey, tkey), lambda: rotating_state(c, g, tg)) if steady
                                else None)
        static = self.rstates[-1].axial if steady else _cached(self._static, skey, lambda: solve_initial_state(g, c))
        self._warn(c, key)
        self.helicals.append(_cached(self._helical, (key, c.friction.buckling_contact), lambda: helical_per_node(c, g)))
        self.grids.append(g)
        self.statics.append(static)
        self.frictions.append(node_friction(c, g))  # per hole section (engineering.md §13), as the initial state
        self.tables.append(shaker_table(c, g))

    def _warn(self, c: Case, key: tuple) -> None:
        for what, warn, arg in (((c.numerics,), warn_rounding, c.numerics),
                                ((key, c.tools.active, c.tools.frequency_hz), warn_resolution, c),
                                (("plausible", c.well, c.friction, c.tools.active, c.tools.frequency_hz,
                                  c.numerics.time_step_s), warn_plausibility, c)):
            if what not in self._warned:
                warn(arg)
                self._warned.add(what)


def _cached(cache: dict, key, make):
    """cache[key], made by `make()` the first time."""
    if key not in cache:
        cache[key] = make()
    return cache[key]


def build_batch(cases: list[Case], baseline: list[bool] | None = None) -> Batch:
    """Discretise `cases` (all sharing node count, time step, duration, output interval and law)."""
    if not cases:
        raise InputError("a batch needs at least one case")
    if len({batch_key(c) for c in cases}) != 1:  # refused before any case is discretised
        raise InputError("instances of one batch must share node count, time step, duration, output interval "
                         "and friction law; split them into separate batches")
    baseline = baseline or [False] * len(cases)
    pieces = _Pieces(turning=any(c.rotation.active for c in cases))
    for c in cases:
        pieces.add(c)
    grids, stats, frictions, helicals, tables = (pieces.grids, pieces.statics, pieces.frictions, pieces.helicals,
                                                 pieces.tables)
    tgrids, rstates = pieces.tgrids, pieces.rstates
    N = grids[0].n_nodes
    B = len(cases)
    S = max([len(t.force_amplitude_n) for t in tables] + [1])
    tau = cases[0].numerics.time_step_s

    def arr(fn, dtype=float):
        return np.ascontiguousarray(np.stack([fn(i) for i in range(B)]).astype(dtype))

    mass = arr(lambda i: grids[i].mass_kg)
    damp = arr(lambda i: cases[i].fluid.drag_n_s_m2 * grids[i].cell_m)
    top = np.array([st.hook_load_n if isinstance(c.drilling.top_force_n, str) else c.drilling.top_force_n
                    for c, st in zip(cases, stats)])

    def r0(i):
        te = stats[i].element_tension_n
        r = grids[i].gravity_n.copy()
        r[:-1] += te
        r[1:] -= te
        r[0] -= top[i]
        return r

    def ea(i):
        out = np.zeros(N)
        out[:-1] = grids[i].ea_per_h_n_m
        return out

    sh = np.zeros((6, B, S))
    for i, t in enumerate(tables):
        n = len(t.force_amplitude_n)
        sh[:, i, :n] = [t.upper_node, t.upper_frac, t.lower_node, t.lower_frac, t.force_amplitude_n, t.delay_s]
    steps = lambda t_s: math.ceil(t_s / tau - 1e-9)  # noqa: E731
    n_steps = cases[0].numerics.n_steps
    k_eval = np.array([steps(c.eval_start_s) for c in cases], dtype=np.int32)
    return Batch(
        cases=list(cases), is_baseline=np.array(baseline, dtype=bool), n_nodes=N, time_step_s=tau,
        n_steps=cases[0].numerics.n_steps, output_every=cases[0].numerics.output_every,
        law=cases[0].friction.law,
        inv_d=1.0 / (mass / tau + damp / 2), c_minus=mass / tau - damp / 2, r0_n=arr(r0), ea_h=arr(ea),
        tn0_n=arr(lambda i: stats[i].node_tension_n), ka=arr(lambda i: grids[i].ka_cell),
        kp=arr(lambda i: grids[i].kp_cell), lat=arr(lambda i: grids[i].lateral_weight_n), mass_kg=mass,
        mu_s=arr(lambda i: frictions[i].mu_s), mu_d=arr(lambda i: frictions[i].mu_d),
        sign=np.array([c.friction.sign for c in cases]),
        dirichlet=np.array([c.drilling.bit_bc == "dirichlet" for c in cases], dtype=np.int32),
        rop_m_s=np.array([c.drilling.rop_m_s for c in cases]),
        k_on=np.array([steps(c.tools.start_s) for c in cases], dtype=np.int32),
        k_eval=k_eval, k_mid=(k_eval + np.maximum(n_steps - k_eval, 0) // 2).astype(np.int32),
        freq_hz=np.array([c.tools.frequency_hz for c in cases]),
        shape=np.array([PULSE_SHAPES.index(c.tools.pulse_shape) for c in cases], dtype=np.int32),
        u0_top_m=np.array([st.top_displacement_m for st in stats]),
        hook_load_n=np.array([st.hook_load_n for st in stats]), top_force_n=top,
        initial_wob_n=np.array([c.drilling.initial_wob_n for c in cases]),
        v0_m_s=np.array([initial_velocity_m_s(c) for c in cases]),
        sh_ju=sh[0].astype(np.int32), sh_fu=sh[1], sh_jl=sh[2].astype(np.int32), sh_fl=sh[3],
        sh_amp_n=sh[4], sh_delay_s=sh[5], helical_critical_n=arr(lambda i: helicals[i][0]),
        helical_per_n2=arr(lambda i: helicals[i][1]), grids=grids, statics=stats,
        rot=torsion_batch(cases, grids, tgrids, rstates, tau) if tgrids else None,
    )

