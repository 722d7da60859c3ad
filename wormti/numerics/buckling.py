"""Buckling and yield limits per node (engineering.md §14), NumPy only.

Per node: the bending stiffness EI and buoyed weight w of the section holding it, the radial clearance
r = (D_hole - OD)/2 of its hole section, the critical compressions for sinusoidal and helical buckling, and
the pipe-body yield force. Compression is F = -T (T the node tension, positive in tension).

Forms (the sources are cited in docs/model.md, "Buckling"):
- straight inclined hole, sinusoidal (Dawson & Paslay 1984): F_s = 2 sqrt(E I w sin a / r);
- straight inclined hole, helical (Chen, Lin & Cheatham 1990): F_h = 2 sqrt(2) sqrt(E I w sin a / r);
- curved hole (radius R), the building side: F_s = (4 E I / (r R)) (1 + sqrt(1 + r R^2 w sin a / (4 E I))),
  which tends to Dawson-Paslay as R -> inf; F_h = sqrt(2) F_s there (Chen's ratio);
- near-vertical hole, where the inclined forms vanish: Lubinski's 1.94 (E I w^2)^(1/3) (sinusoidal) and
  5.55 (E I w^2)^(1/3) (helical) are the floor.
"""

from __future__ import annotations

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
VERTICAL_SINUSOIDAL = 1.94
VERTICAL_HELICAL = 5.55
"""Coefficients of (E I w^2)^(1/3) for the vertical-hole limits (Lubinski 1950; Wu, Juvkam-Wold & Lu 1993)."""


@dataclass(frozen=True)
class BucklingLimits:
    """Per-node limits of one case on one grid; every array (N,), SI units."""

    md_m: np.ndarray
    ei_n_m2: np.ndarray               # bending stiffness E I of the section at the node
    weight_n_m: np.ndarray            # buoyed weight per length w
    clearance_m: np.ndarray           # radial clearance r = (D_hole - OD) / 2 (> 0)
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


def buckling_limits(case: Case, grid: Grid) -> BucklingLimits:
    """The per-node limits of `case` on `grid` (engineering.md §14)."""
    ei = section_per_node(case, grid, lambda s: s.youngs_modulus_pa * math.pi * (s.od_m**4 - s.id_m**4) / 64)
    od = section_per_node(case, grid, lambda s: -s.od_m) * -1.0  # the larger OD (the smaller clearance)
    rho_mud = case.fluid.density_kg_m3
    w = section_per_node(case, grid, lambda s: s.density_kg_m3 * s.area_m2 * G_M_S2 * (1 - rho_mud / s.density_kg_m3))
    r = (hole_diameter_per_node(case, grid) - od) / 2
    if np.any(r <= 0):
        at = float(grid.s_m[np.argmax(r <= 0)])
        raise InputError(f"the string's OD fills the hole at {at:g} m MD (radial clearance {r.min():.4g} m): give a "
                         "well.hole diameter_m larger than the section's od_m")
    sin_a = np.abs(np.sin(grid.inc_rad))
    wr = np.maximum(w, 0.0)
    straight_s = 2.0 * np.sqrt(ei * wr * sin_a / r)
    # curvature of the cell (1/m) and its sign: > 0 building (inclination increasing)
    kappa = np.hypot(grid.ka_cell, grid.kp_cell) / grid.cell_m
    building = (grid.ka_cell > 0) & (kappa > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rad = np.where(building, 1.0 / kappa, np.inf)
        curved_s = 4 * ei / (r * rad) * (1 + np.sqrt(1 + r * rad**2 * wr * sin_a / (4 * ei)))
    f_s = np.where(building, curved_s, straight_s)
    f_h = math.sqrt(2.0) * f_s
    lub = np.cbrt(ei * wr**2)
    f_s = np.maximum(f_s, VERTICAL_SINUSOIDAL * lub)
    f_h = np.maximum(f_h, VERTICAL_HELICAL * lub)
    return BucklingLimits(md_m=grid.s_m.copy(), ei_n_m2=ei, weight_n_m=w, clearance_m=r, sinusoidal_critical_n=f_s,
                          helical_critical_n=f_h, yield_force_n=yield_force_per_node_n(case, grid),
                          cell_m=grid.cell_m.copy())


def buckling_state(tension_n: np.ndarray, limits: BucklingLimits) -> np.ndarray:
    """Integer state per node (0 none, 1 sinusoidal, 2 helical; names in STATES) of the tensions (..., N)."""
    f = -np.asarray(tension_n, dtype=float)
    return np.where(f >= limits.helical_critical_n, 2, np.where(f >= limits.sinusoidal_critical_n, 1, 0))
