"""Case -> per-node arrays of the grid (NumPy only, deterministic; spec §2, §3, §6, §7).

Grid: `n_el = ceil(L / h)` equal elements of length `h_eff = L / n_el <= h`, nodes p = 0..N-1 at
`s_p = p h_eff` (0 = top, N-1 = bit). Node p owns the control volume `[s_p - h/2, s_p + h/2]` cut to
the string; element e joins nodes e and e+1.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..model.case import Case, Numerics, check_stability, n_elements
from ..model.tools import attenuation_per_m
from ..units import G_M_S2


class ResolutionWarning(UserWarning):
    """Fewer than 10 nodes per wavelength at the excitation frequency."""


@dataclass(frozen=True)
class Grid:
    """Per-node and per-element arrays of one case. Units in names; shapes (N,) or (N-1,)."""

    s_m: np.ndarray            # (N,) node measured depths
    h_m: float                 # element length
    cell_m: np.ndarray         # (N,) control-volume lengths
    mass_kg: np.ndarray        # (N,) lumped mass
    gravity_n: np.ndarray      # (N,) g^p: buoyant weight component along the axis, per cell
    ea_per_h_n_m: np.ndarray   # (N-1,) element stiffness EA/h
    ka_cell: np.ndarray        # (N,) k_alpha * cell length
    kp_cell: np.ndarray        # (N,) k_phi sin(alpha) * cell length
    lateral_weight_n: np.ndarray  # (N,) g_s sin(alpha) * cell length
    inc_rad: np.ndarray        # (N,) inclination at nodes
    bore_area_m2: np.ndarray   # (N-1,) bore of each element
    inner_diameter_m: np.ndarray  # (N-1,)
    wave_speed_m_s: float      # the fastest section's bar wave speed

    @property
    def n_nodes(self) -> int:
        return self.s_m.size

    @property
    def curved(self) -> np.ndarray:
        return (self.ka_cell != 0) | (self.kp_cell != 0)


WARN_DEPTH = 4
"""The input warnings' stack level: they are given by `batch.build_batch` through `_Pieces.add` and `_Pieces._warn`,
and point at `build_batch` (the plausibility warnings at its caller)."""


def warn_rounding(num: Numerics) -> None:
    """Warn when the output interval or the duration is not a whole number of time steps (it is rounded)."""
    for key, value, steps in (("output_interval_s", num.output_interval_s, num.output_every),
                              ("duration_s", num.duration_s, num.n_steps)):
        used = steps * num.time_step_s
        if abs(used - value) > 1e-9 * value:
            warnings.warn(f"numerics.{key} = {value:g} s is not a whole number of time steps ({num.time_step_s:g} s): "
                          f"{used:.6g} s is used ({steps} steps); make it a multiple of time_step_s",
                          ResolutionWarning, stacklevel=WARN_DEPTH)


class PlausibilityWarning(UserWarning):
    """An input or a result outside what a drill string can do (engineering.md §15); never an error."""


STEPS_PER_PERIOD = 20
"""Fewer time steps per excitation period than this: the pulse is sampled too coarsely (engineering.md §15)."""
SURVEY_OVERRUN = 0.10
"""A survey running more than this fraction past TD: probably the wrong file or TD (engineering.md §15)."""


def warn_plausibility(case: Case) -> None:
    """One line per implausible input: friction above 1, a survey far past TD, a coarsely sampled pulse."""
    f = case.friction
    if max(f.static, f.dynamic) > 1:
        warnings.warn(f"friction coefficients above 1 (static {f.static:g}, dynamic {f.dynamic:g}): steel in a "
                      "wellbore shows ~0.1-0.5; check friction.static / friction.dynamic", PlausibilityWarning,
                      stacklevel=WARN_DEPTH + 1)
    sv = case.well.survey
    if sv is not None and sv.md_m[-1] > (1 + SURVEY_OVERRUN) * case.well.td_m:
        warnings.warn(f"the survey runs to {sv.md_m[-1]:g} m, more than {SURVEY_OVERRUN:.0%} past well.td_m = "
                      f"{case.well.td_m:g} m; check td_m and the survey file", PlausibilityWarning,
                      stacklevel=WARN_DEPTH + 1)
    if case.tools.active:
        per_period = 1.0 / (case.tools.frequency_hz * case.numerics.time_step_s)
        if per_period < STEPS_PER_PERIOD:
            warnings.warn(f"{case.tools.frequency_hz:g} Hz is sampled by only {per_period:.1f} time steps per period "
                          f"(want >= {STEPS_PER_PERIOD}); reduce numerics.time_step_s below "
                          f"{1.0 / (case.tools.frequency_hz * STEPS_PER_PERIOD):.3g} s", PlausibilityWarning,
                          stacklevel=WARN_DEPTH + 1)


def yield_force_per_node_n(case: Case, grid: Grid) -> np.ndarray:
    """(N,) pipe-body yield force of the section holding each node (a boundary node: the weaker)."""
    out = np.full(grid.n_nodes, np.inf)
    for top, bottom, sec in case.string.boundaries_m(case.length_m):
        inside = (grid.s_m >= top - 1e-9) & (grid.s_m <= bottom + 1e-9)
        out[inside] = np.minimum(out[inside], sec.yield_force_n)
    return out


def cell_mean(bounds, length_m: float, grid: Grid, value_of) -> np.ndarray:
    """(N,) the length-weighted mean of `value_of(section)` over each node's control volume (clipped to
    [0, length_m]), for `bounds` the (top, bottom, section) of the string's or the hole's sections; a cell inside
    one section takes its value exactly (no (a b) / b rounding)."""
    lo = np.clip(grid.s_m - grid.h_m / 2, 0.0, length_m)
    hi = np.clip(grid.s_m + grid.h_m / 2, 0.0, length_m)
    out = np.zeros(grid.n_nodes)
    for sec, _lo, _hi, ln in _overlaps(bounds, lo, hi):
        out += value_of(sec) * ln
    out = out / (hi - lo)
    for sec, _lo, _hi, ln in _overlaps(bounds, lo, hi):
        out[ln == hi - lo] = value_of(sec)
    return out


def contact_radius_per_node_m(case: Case, grid: Grid) -> np.ndarray:
    """(N,) the torque's lever arm of each node's control volume (engineering.md §17): its string sections'
    `contact_radius_m` (the tool joint's where given), weighted by length (a cell across a boundary the mean)."""
    return cell_mean(case.string.boundaries_m(case.length_m), case.length_m, grid, lambda sec: sec.contact_radius_m)


def warn_resolution(case: Case) -> None:
    """Warn when the tools' frequency has fewer than 10 nodes per wavelength (none without tools)."""
    if case.tools.active:
        c = min(s.bar_wave_speed_m_s for s in case.string.sections)  # the slowest section is the worst resolved
        h = case.length_m / n_elements(case)
        per_wave = c / case.tools.frequency_hz / h
        if per_wave < 10:
            warnings.warn(
                f"{case.tools.frequency_hz:g} Hz is resolved by only {per_wave:.1f} nodes per wavelength "
                f"(want >= 10); reduce numerics.node_spacing_m below {c / case.tools.frequency_hz / 10:.3g} m",
                ResolutionWarning,
                stacklevel=WARN_DEPTH,
            )


def _overlaps(bounds, a: np.ndarray, b: np.ndarray):
    """Yield (section, lo, hi, length) of each section's overlap with the intervals [a, b]."""
    for top, bottom, sec in bounds:
        lo = np.clip(a, top, bottom)
        hi = np.clip(b, top, bottom)
        yield sec, lo, hi, hi - lo


def discretise(case: Case) -> Grid:
    """Build the grid of `case` (raises StabilityError on an unstable time step). It depends on the well,
    string, mud density, node spacing and time step only (see `batch.build_batch`'s cache)."""
    check_stability(case)
    length = case.length_m
    n_el = n_elements(case)
    h = length / n_el
    s = np.arange(n_el + 1) * h
    s[-1] = length
    bounds = case.string.boundaries_m(length)
    lo_cell = np.clip(s - h / 2, 0.0, length)
    hi_cell = np.clip(s + h / 2, 0.0, length)
    cell = hi_cell - lo_cell
    mass, grav, gs_int = _cell_weights(case, bounds, s, lo_cell, hi_cell)
    ea_per_h, bore, idm = _element_sections(bounds, s, h)
    ka_cell, kp_cell, inc, sin_inc = _cell_curvature(case.well, s, lo_cell, hi_cell)
    lateral = (gs_int / cell) * sin_inc * cell  # the cell's mean buoyed weight per length, times its length
    c = max(sec.bar_wave_speed_m_s for sec in case.string.sections)
    return Grid(
        s_m=s, h_m=h, cell_m=cell, mass_kg=mass, gravity_n=grav, ea_per_h_n_m=ea_per_h,
        ka_cell=ka_cell, kp_cell=kp_cell, lateral_weight_n=lateral, inc_rad=inc,
        bore_area_m2=bore, inner_diameter_m=idm, wave_speed_m_s=c,
    )


def _cell_weights(case: Case, bounds, s, lo_cell, hi_cell):
    """Per control volume (N,): the mass (kg), the buoyed weight's component along the hole g^p (N: the buoyed
    weight per length times the cell's TVD rise) and the buoyed weight per length integrated over the cell (N)."""
    rho_mud = case.fluid.density_kg_m3
    mass = np.zeros_like(s)
    grav = np.zeros_like(s)
    gs_int = np.zeros_like(s)
    for sec, lo, hi, ln in _overlaps(bounds, lo_cell, hi_cell):
        g_s = sec.density_kg_m3 * sec.area_m2 * G_M_S2 * (1 - rho_mud / sec.density_kg_m3)
        mass += sec.density_kg_m3 * sec.area_m2 * ln
        gs_int += g_s * ln
        sel = ln > 0
        if np.any(sel):
            dtvd = np.zeros_like(s)
            dtvd[sel] = case.well.tvd(hi[sel]) - case.well.tvd(lo[sel])
            grav += g_s * dtvd
    return mass, grav, gs_int


def _element_sections(bounds, s, h: float):
    """Per element (N-1,): EA / h (N/m, the sections in series), the bore area (m^2) and the inner diameter (m),
    each the length-weighted mean of the sections the element spans."""
    n_el = s.size - 1
    compliance = np.zeros(n_el)
    bore = np.zeros(n_el)
    idm = np.zeros(n_el)
    for sec, _lo, _hi, ln in _overlaps(bounds, s[:-1], s[1:]):
        compliance += ln / (sec.youngs_modulus_pa * sec.area_m2)
        bore += sec.bore_area_m2 * ln / h
        idm += sec.id_m * ln / h
    return 1.0 / compliance, bore, idm


def _cell_curvature(well, s, lo_cell, hi_cell):
    """The control volumes' curvature (the tangent's change across the cell), projected on the inclination and
    azimuth directions: ka_cell, kp_cell (N,), and the inclination (N,) rad and its sine."""
    t_node = well.tangent(s)
    dt = well.tangent(hi_cell) - well.tangent(lo_cell)
    inc = np.arccos(np.clip(t_node[:, 2], -1.0, 1.0))
    sin_inc = np.sin(inc)
    azi = np.arctan2(t_node[:, 1], t_node[:, 0])
    vertical = sin_inc < 1e-12
    # in vertical hole the azimuth is undefined: take the curvature's own horizontal direction (F is
    # independent of that choice there since sin(alpha) = 0)
    azi = np.where(vertical, np.arctan2(dt[:, 1], dt[:, 0]), azi)
    e_alpha = np.stack([np.cos(inc) * np.cos(azi), np.cos(inc) * np.sin(azi), -sin_inc], axis=-1)
    e_phi = np.stack([-np.sin(azi), np.cos(azi), np.zeros_like(azi)], axis=-1)
    ka_cell = np.einsum("ij,ij->i", dt, e_alpha)
    kp_cell = np.einsum("ij,ij->i", dt, e_phi)
    # a straight hole gives exactly zero (no spurious sqrt / 0-0 noise)
    straight = np.linalg.norm(dt, axis=1) < 1e-14
    ka_cell[straight] = 0.0
    kp_cell[straight] = 0.0
    return ka_cell, kp_cell, inc, sin_inc


@dataclass(frozen=True)
class NodeFriction:
    """Per-node friction of a case's hole sections (engineering.md §13), shapes (N,): each the mean over the
    node's control volume weighted by length (a cell across a section boundary takes its share of each)."""

    mu_s: np.ndarray
    mu_d: np.ndarray
    cased: np.ndarray   # fraction of the cell in cased hole (0 open, 1 cased)


def node_friction(case: Case, grid: Grid) -> NodeFriction:
    """The coefficients of each node's control volume on `grid`. Without `[[well.hole]]`: `[friction]`'s at
    every node (the very same floats, so marches and kernels using them give the results they always did)."""
    n = grid.n_nodes
    f = case.friction
    if not case.well.hole:
        return NodeFriction(np.full(n, f.static), np.full(n, f.dynamic), np.zeros(n))
    bounds, length = case.well.hole_bounds_m(), case.length_m
    return NodeFriction(cell_mean(bounds, length, grid, lambda sec: case.hole_friction(sec)[0]),
                        cell_mean(bounds, length, grid, lambda sec: case.hole_friction(sec)[1]),
                        cell_mean(bounds, length, grid, lambda sec: float(sec.cased)))


def node_rotating_friction(case: Case, grid: Grid) -> np.ndarray:
    """(N,) the friction factor of each node in the rotating load cases (engineering.md §17.6): the hole
    sections' `Case.hole_rotating_friction`, length-weighted over a control volume as `node_friction`; the
    very same floats as `node_friction(...).mu_d` where no rotating factor is given."""
    f = case.friction
    if f.rotating is None and all(h.friction_rotating is None for h in case.well.hole):
        return node_friction(case, grid).mu_d
    if not case.well.hole:
        return np.full(grid.n_nodes, f.rotating)
    return cell_mean(case.well.hole_bounds_m(), case.length_m, grid, case.hole_rotating_friction)


@dataclass(frozen=True)
class ShakerTable:
    """Per-shaker arrays, shape (S,): where each end's force goes and the pulse that reaches it."""

    upper_node: np.ndarray    # int: node j of the upper end; the force splits to j and j+1
    upper_frac: np.ndarray    # weight of node j+1
    lower_node: np.ndarray
    lower_frac: np.ndarray
    force_amplitude_n: np.ndarray  # A_e P0 exp(-beta z)
    delay_s: np.ndarray            # t_on + z / a
    distance_m: np.ndarray         # z, uphole from the generator


def _split(y: float, h: float, n_nodes: int) -> tuple[int, float]:
    j = min(int(math.floor(y / h)), n_nodes - 2)
    return j, y / h - j


def shaker_table(case: Case, grid: Grid) -> ShakerTable:
    """Shakers of `case` on `grid` (empty arrays when the tools are off)."""
    tools = case.tools
    xs = tools.shaker_positions_m if tools.active else ()
    zs = tools.generator_distances_m() if tools.active else ()
    n = grid.n_nodes
    rows = []
    for x, z in zip(xs, zs):
        e = min(int(x / grid.h_m), n - 2)
        area = grid.bore_area_m2[e] if tools.carrying_area_m2 == "bore" else float(tools.carrying_area_m2)
        d_gen = grid.inner_diameter_m[min(int((x + z) / grid.h_m), n - 2)]
        beta = attenuation_per_m(tools.frequency_hz, case.fluid.pulse_speed_m_s, d_gen,
                                 case.fluid.plastic_viscosity_pa_s, case.fluid.density_kg_m3)
        ju, fu = _split(x - tools.shaker_length_m / 2, grid.h_m, n)
        jl, fl = _split(x + tools.shaker_length_m / 2, grid.h_m, n)
        amp = area * tools.pressure_amplitude_pa * math.exp(-beta * z)
        rows.append((ju, fu, jl, fl, amp, tools.start_s + z / case.fluid.pulse_speed_m_s, z))
    cols = list(zip(*rows)) if rows else [()] * 7
    return ShakerTable(
        upper_node=np.array(cols[0], dtype=np.int32), upper_frac=np.array(cols[1], dtype=float),
        lower_node=np.array(cols[2], dtype=np.int32), lower_frac=np.array(cols[3], dtype=float),
        force_amplitude_n=np.array(cols[4], dtype=float), delay_s=np.array(cols[5], dtype=float),
        distance_m=np.array(cols[6], dtype=float),
    )
