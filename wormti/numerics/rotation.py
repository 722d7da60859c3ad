"""The string's torsional discretisation and its steady rotating slide (engineering.md §18), NumPy only.

Per node, like the axial grid (model.md §2): the torsional inertia `rho J` over the control volume, the contact
radius `r_c` (the torque's lever arm, §17), the mud's drag on rotation over the cell (the laminar Couette torque
per length `4 pi mu_p r_o^2 r_h^2 / (r_h^2 - r_o^2)` per rad/s, or `fluid.torsional_drag_n_m_s`); per element the
stiffness `G J / h` (the sections' compliances in series, as EA/h).

The steady rotating slide (`top = "constant"` turning from t = 0 while sliding): every node moves at the ROP and
turns at omega_0, the kinetic friction `mu_d N` split along `(ROP, r_c omega_0)` (`loadcases.friction_split`):
its axial share marched for the tension as §11's sliding state, its tangential share times r_c, with the Couette
torque and the bit's torque, marched for the element torques (`loadcases.torque_march`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.case import Case
from ..model.rotation import BIT_MODES, TOP_MODES
from ..units import RPM_TO_RAD_S
from .buckling import hole_diameter_per_node
from .discretise import Grid, _overlaps, cell_mean, contact_radius_per_node_m, node_friction
from .loadcases import friction_split, torque_march
from .statics import StaticState, helical_contact, solve_initial_state, solve_statics

PAIR_STEPS = 8
"""Newton steps at most of the scalar root of the implicit kinetic friction of a node free in both components
(engineering.md §18): from its first-order start five reach round-off for step-mass ratios 0.1 to 10
(tests/test_rotation.py); on the rocking bench one or two."""
ONE_STEPS = 40
"""Newton steps at most of the root with one component prescribed (the top turning, the bit on bottom): its
function has a kink of width |c|, so a cold start far from it needs up to ~20 (two nodes per instance: cheap)."""
ROOT_TOLERANCE = 1e-8
"""An element's root iteration stops after a step below this times its value: Newton converges quadratically, so the
error left after that step is of order its square, below round-off (the residuals measured over random inputs stay
at ~6e-16 with 1e-8, as with 1e-13; 1e-7 leaves 4e-15). Per element, so an instance's numbers do not depend on its
batch."""
ROOT_FLOOR = 1e-150
"""The bracket's lower end is at least this (m/s): a frictionless node at rest (f = 0, |P| = 0) keeps (m_a lam + f)
(m_t lam + f) ~ 1e-290 above underflow, so the iteration forms no 0 * inf (its values are not used there anyway)."""


@dataclass(frozen=True)
class TorsionGrid:
    """Per-node and per-element torsional arrays of one case on its grid; (N,) or (N-1,), SI units."""

    inertia_kg_m2: np.ndarray       # (N,) rho J over the control volume
    gj_per_h_n_m: np.ndarray        # (N-1,) element torsional stiffness G J / h (N m per rad)
    contact_radius_m: np.ndarray    # (N,) r_c
    drag_n_m_s: np.ndarray          # (N,) mud drag on rotation over the cell (N m per rad/s)
    bit_torque_m: float             # bit_torque_factor * D / 3: the bit's torque per newton of WOB (m)


def couette_per_m(viscosity_pa_s, r_o, r_h):
    """The laminar Couette drag on a pipe of radius r_o turning in a hole of radius r_h (N m s per m per rad)."""
    return 4.0 * math.pi * viscosity_pa_s * r_o**2 * r_h**2 / (r_h**2 - r_o**2)


def torsion_grid(case: Case, grid: Grid) -> TorsionGrid:
    """The torsional arrays of `case` on its axial `grid`."""
    length = case.length_m
    bounds = case.string.boundaries_m(length)
    inertia = cell_mean(bounds, length, grid, lambda s: s.density_kg_m3 * s.polar_moment_m4) * grid.cell_m
    compliance = np.zeros(grid.n_nodes - 1)
    for sec, _lo, _hi, ln in _overlaps(bounds, grid.s_m[:-1], grid.s_m[1:]):
        compliance += ln / (sec.shear_modulus_in_use_pa * sec.polar_moment_m4)
    r_h = hole_diameter_per_node(case, grid) / 2
    fl = case.fluid
    if fl.torsional_drag_n_m_s is None:
        r_o = cell_mean(bounds, length, grid, lambda s: s.od_m / 2)
        drag = couette_per_m(fl.plastic_viscosity_pa_s, r_o, r_h) * grid.cell_m
    else:
        drag = fl.torsional_drag_n_m_s * grid.cell_m
    rot = case.rotation
    d_bit = 2 * float(r_h[-1]) if rot.bit_diameter_m is None else rot.bit_diameter_m
    return TorsionGrid(inertia_kg_m2=inertia, gj_per_h_n_m=1.0 / compliance,
                       contact_radius_m=contact_radius_per_node_m(case, grid), drag_n_m_s=drag,
                       bit_torque_m=rot.bit_torque_factor * d_bit / 3.0)


def steady_rotation(case: Case) -> bool:
    """Whether the case starts in the steady rotating slide: sliding, the top turning at drilling.rpm from t = 0."""
    rot = case.rotation
    return (rot.top == "constant" and case.drilling.initial_state == "sliding" and rot.start_s == 0.0
            and rot.ramp_s == 0.0 and case.drilling.rpm > 0.0)  # at 0 rpm the top is held: §11's sliding start


def initial_omega_rad_s(case: Case) -> float:
    """The initial angular velocity of every node: drilling.rpm in the steady rotating slide, else 0."""
    return case.drilling.rpm * RPM_TO_RAD_S if steady_rotation(case) else 0.0


@dataclass(frozen=True)
class RotatingState:
    """The steady rotating slide of one case (its axial part as §11's `StaticState`) and its torsional part."""

    axial: StaticState
    element_torque_n_m: np.ndarray   # (N-1,) torque carried down through each element (> 0: the top leads)
    twist_rad: np.ndarray            # (N,) theta of each node relative to the top's
    surface_torque_n_m: float        # the top drive's torque


def rotating_state(case: Case, grid: Grid, tg: TorsionGrid) -> RotatingState:
    """The exact discrete steady rotating slide (engineering.md §18): v = ROP, omega = omega_0 at every node."""
    dr = case.drilling
    omega = initial_omega_rad_s(case)
    mu_d = node_friction(case, grid).mu_d
    axial_share, turn_share = friction_split("drilling", dr.rop_m_s, omega, tg.contact_radius_m)
    drag = case.fluid.drag_n_s_m2 * grid.cell_m * dr.rop_m_s
    st = solve_statics(grid, mu_d * axial_share, dr.initial_wob_n, case.friction.sign, drag,
                       helical_contact(case, grid))
    tob = tg.bit_torque_m * dr.initial_wob_n if case.rotation.bit != "free" else 0.0
    inc = mu_d * turn_share * st.normal_force_n * tg.contact_radius_m + tg.drag_n_m_s * omega
    qe, q_top = torque_march(inc[None, :], np.array([tob]))
    twist = np.zeros(grid.n_nodes)
    twist[1:] = -np.cumsum(qe[0] / tg.gj_per_h_n_m)
    return RotatingState(axial=st, element_torque_n_m=qe[0], twist_rad=twist, surface_torque_n_m=float(q_top[0]))


def initial_state(case: Case, grid: Grid) -> tuple[StaticState, RotatingState | None]:
    """The case's initial state as its dynamics start from it: the steady rotating slide (its axial part, and itself)
    where `steady_rotation`, else §11's by `drilling.initial_state` (and None)."""
    if steady_rotation(case):
        rs = rotating_state(case, grid, torsion_grid(case, grid))
        return rs.axial, rs
    return solve_initial_state(grid, case), None


TOP_CODES = {name: i for i, name in enumerate(TOP_MODES)}
"""The kernels' top-mode codes."""
BIT_CODES = {name: i for i, name in enumerate(BIT_MODES)}


@dataclass
class TorsionBatch:
    """The torsional inputs of a batch whose instances turn (`Batch.rot`). (B, N) per node, (B,) per instance; an
    instance with `rotation.top = "fixed"` and a free bit has its inertia and stiffness but no torque (it stays at
    rest in torsion, and so takes the axial law at every node)."""

    inv_dt: np.ndarray          # (B, N) 1 / (I / tau + c_t / 2)
    ct_minus: np.ndarray        # (B, N) I / tau - c_t / 2
    gj_h: np.ndarray            # (B, N) element p's G J / h in column p (last column unused, 0)
    m0_n_m: np.ndarray          # (B, N) the constant torque part: the steady state's element torques' balance
    rc_m: np.ndarray            # (B, N) contact radius
    inv_rc: np.ndarray          # (B, N) 1 / r_c
    twist0_rad: np.ndarray      # (B, N) initial rotation of each node relative to the top
    omega0_rad_s: np.ndarray    # (B,) initial angular velocity of every node
    top_code: np.ndarray        # (B,) int32, TOP_CODES
    bit_code: np.ndarray        # (B,) int32, BIT_CODES
    omega_top_rad_s: np.ndarray  # (B,) drilling.rpm in rad/s (constant)
    amplitude_rad: np.ndarray   # (B,) rocking amplitude
    period_s: np.ndarray        # (B,) rocking period
    start_s: np.ndarray         # (B,)
    ramp_s: np.ndarray          # (B,)
    bit_torque_m: np.ndarray    # (B,) the bit's torque per newton of WOB
    surface_torque0_n_m: np.ndarray  # (B,) the initial state's top torque

    def select(self, idx) -> TorsionBatch:
        return TorsionBatch(**{k: v[idx] for k, v in self.__dict__.items()})


def node_torque_balance(element_torque_n_m: np.ndarray) -> np.ndarray:
    """(N,) the constant torque part of each node from the element torques (N-1,): E_{p-1} - E_p, the top node -E_0
    (the top drive's torque is the top's reaction), the bit node E_{N-2} (its own torque is applied by the step)."""
    e = np.asarray(element_torque_n_m, dtype=float)
    out = np.zeros(e.size + 1)
    out[1:] += e
    out[:-1] -= e
    return out


def torsion_batch(cases, grids, tgrids, states, time_step_s: float) -> TorsionBatch:
    """The torsional inputs of B cases; `states[i]` the case's RotatingState (None: starts without rotation)."""
    tau = time_step_s
    B, N = len(cases), grids[0].n_nodes

    def arr(fn):
        return np.ascontiguousarray(np.stack([np.asarray(fn(i), dtype=float) for i in range(B)]))

    inertia, drag = arr(lambda i: tgrids[i].inertia_kg_m2), arr(lambda i: tgrids[i].drag_n_m_s)

    def gj(i):
        out = np.zeros(N)
        out[:-1] = tgrids[i].gj_per_h_n_m
        return out

    zeros = np.zeros(N)
    rot = [c.rotation for c in cases]
    return TorsionBatch(
        inv_dt=1.0 / (inertia / tau + drag / 2), ct_minus=inertia / tau - drag / 2, gj_h=arr(gj),
        m0_n_m=arr(lambda i: zeros if states[i] is None else node_torque_balance(states[i].element_torque_n_m)),
        rc_m=arr(lambda i: tgrids[i].contact_radius_m), inv_rc=1.0 / arr(lambda i: tgrids[i].contact_radius_m),
        twist0_rad=arr(lambda i: zeros if states[i] is None else states[i].twist_rad),
        omega0_rad_s=np.array([initial_omega_rad_s(c) for c in cases]),
        top_code=np.array([TOP_CODES[r.top] for r in rot], dtype=np.int32),
        bit_code=np.array([BIT_CODES[r.bit] for r in rot], dtype=np.int32),
        omega_top_rad_s=np.array([c.drilling.rpm * RPM_TO_RAD_S for c in cases]),
        amplitude_rad=np.array([r.amplitude_rad for r in rot]), period_s=np.array([r.period_s for r in rot]),
        start_s=np.array([r.start_s for r in rot]), ramp_s=np.array([r.ramp_s for r in rot]),
        bit_torque_m=np.array([t.bit_torque_m for t in tgrids]),
        surface_torque0_n_m=np.array([0.0 if s is None else s.surface_torque_n_m for s in states]))


def top_rotation(t, rb: TorsionBatch):
    """(theta (rad), omega (rad/s)) of the top drive at times t (B,) or a number, per instance: fixed 0; constant
    ramped linearly to omega_top over ramp_s from start_s (from t = 0 at once in the steady rotating slide);
    rocking A r(t) sin(2 pi (t - start_s) / P), the amplitude ramped by r over ramp_s. Its omega is the derivative
    (the kernels take the step's omega from the thetas at its ends: the top's rotation is exact)."""
    x = np.maximum(np.asarray(t, dtype=float) - rb.start_s, 0.0)
    ramp = np.where(rb.ramp_s > 0, np.minimum(x / np.where(rb.ramp_s > 0, rb.ramp_s, 1.0), 1.0), 1.0)
    dramp = np.where((rb.ramp_s > 0) & (x < rb.ramp_s), 1.0 / np.where(rb.ramp_s > 0, rb.ramp_s, 1.0), 0.0)
    started = np.asarray(t, dtype=float) >= rb.start_s
    # constant: theta = omega_top (x - ramp_s / 2) after the ramp, omega_top x^2 / (2 ramp_s) on it
    th_c = rb.omega_top_rad_s * np.where(dramp > 0, 0.5 * x * x * dramp, x - 0.5 * rb.ramp_s)
    om_c = rb.omega_top_rad_s * ramp
    k = 2.0 * np.pi / rb.period_s
    th_r = rb.amplitude_rad * ramp * np.sin(k * x)
    om_r = rb.amplitude_rad * (dramp * np.sin(k * x) + ramp * k * np.cos(k * x))
    th = np.where(rb.top_code == TOP_CODES["constant"], th_c, np.where(rb.top_code == TOP_CODES["rocking"], th_r, 0.0))
    om = np.where(rb.top_code == TOP_CODES["constant"], om_c, np.where(rb.top_code == TOP_CODES["rocking"], om_r, 0.0))
    return np.where(started, th, 0.0), np.where(started, om, 0.0)
