"""Torsional and combined limits per node (engineering.md §17.5), NumPy only.

Per node, from the string section holding it (the pipe body): the torsional yield `Q_y = (Y / sqrt 3) J / (OD/2)`
(`Section.torsional_yield_n_m`, `J = pi (OD^4 - ID^4)/32`), the axial yield force `Y A` and the joints' make-up
torque. The combined load is von Mises' equivalent stress on the outer fibre,
`sigma_vm = sqrt((T/A)^2 + 3 (Q OD/(2 J))^2)`; divided by `Y` it is `sqrt((T/(Y A))^2 + (Q/Q_y)^2)`, the form
used here (the shear yield `Y/sqrt 3` makes the two ratios the same measure). A node on a section boundary takes
the weaker section's value of each (as `buckling.section_per_node`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..model.case import Case
from .buckling import section_per_node
from .discretise import Grid, yield_force_per_node_n


@dataclass(frozen=True)
class TorsionLimits:
    """Per-node torsional limits of one case on one grid; every array (N,), SI units."""

    md_m: np.ndarray
    torsional_yield_n_m: np.ndarray   # pipe-body torsional yield Q_y
    yield_force_n: np.ndarray         # pipe-body axial yield force Y A
    make_up_torque_n_m: np.ndarray    # the joints' make-up torque (inf: not given)


def torsion_limits(case: Case, grid: Grid) -> TorsionLimits:
    """The per-node torsional limits of `case` on `grid` (engineering.md §17.5)."""
    return TorsionLimits(
        md_m=grid.s_m.copy(),
        torsional_yield_n_m=section_per_node(case, grid, lambda s: s.torsional_yield_n_m),
        yield_force_n=yield_force_per_node_n(case, grid),
        make_up_torque_n_m=section_per_node(
            case, grid, lambda s: math.inf if s.make_up_torque_n_m is None else s.make_up_torque_n_m))


def torsion_ratio(torque_n_m: np.ndarray, limits: TorsionLimits) -> np.ndarray:
    """|Q| / Q_y of torques (..., N) (NaN stays NaN)."""
    return np.abs(np.asarray(torque_n_m, dtype=float)) / limits.torsional_yield_n_m


def von_mises_ratio(tension_n: np.ndarray, torque_n_m: np.ndarray, limits: TorsionLimits) -> np.ndarray:
    """sigma_vm / Y on the outer fibre of tensions and torques (..., N): sqrt((T/(Y A))^2 + (Q/Q_y)^2)."""
    return np.hypot(np.asarray(tension_n, dtype=float) / limits.yield_force_n, torsion_ratio(torque_n_m, limits))


@dataclass(frozen=True)
class TorsionSummary:
    """Scalars of one tension and torque profile against its torsional limits (each (...,) over the leading
    axes); an md is NaN where there is nothing to report."""

    max_torsion_ratio: np.ndarray            # max over nodes of |Q| / Q_y
    max_torsion_md_m: np.ndarray             # where (the deepest node of the maximum; NaN: no torque)
    max_von_mises_ratio: np.ndarray          # max over nodes of sigma_vm / Y
    max_von_mises_md_m: np.ndarray           # where
    make_up_torque_exceeded: np.ndarray      # some node's |Q| above its section's make-up torque
    deepest_make_up_exceeded_md_m: np.ndarray  # the deepest such node (NaN: none)


TORSION_KEYS = tuple(f.name for f in dataclasses.fields(TorsionSummary))
"""The torsional scalars of a profile (`TorsionSummary`'s fields, in order): one per T&D row
(`loadcases.HookLoadTable.buckling`, beside `buckling.SUMMARY_KEYS`)."""
BOOL_KEYS = ("make_up_torque_exceeded",)


def _max_where(ratio: np.ndarray, md: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(max over the last axis ignoring NaN, the md of the deepest node at that max): NaN both where all NaN, the
    md NaN where the max is 0 (no load, nowhere to point to)."""
    r = np.where(np.isnan(ratio), -np.inf, ratio)
    top = np.max(r, axis=-1)
    # the deepest node at the maximum: argmax of the reversed profile
    k = r.shape[-1] - 1 - np.argmax(r[..., ::-1] == top[..., None], axis=-1)
    none = top == -np.inf
    return np.where(none, np.nan, top), np.where(none | (top == 0), np.nan, md[k])


def summarise_torsion(tension_n: np.ndarray, torque_n_m: np.ndarray, limits: TorsionLimits) -> TorsionSummary:
    """Torsional and combined scalars of tensions and torques (..., N) (NaN past a string's end, or above a
    lockup: ignored)."""
    q = np.asarray(torque_n_m, dtype=float)
    md = limits.md_m
    tr, tr_md = _max_where(torsion_ratio(q, limits), md)
    vm, vm_md = _max_where(von_mises_ratio(tension_n, q, limits), md)
    over = np.abs(q) > limits.make_up_torque_n_m  # NaN compares False
    deepest = np.max(np.where(over, md, -np.inf), axis=-1)
    return TorsionSummary(max_torsion_ratio=tr, max_torsion_md_m=tr_md, max_von_mises_ratio=vm,
                          max_von_mises_md_m=vm_md, make_up_torque_exceeded=np.any(over, axis=-1),
                          deepest_make_up_exceeded_md_m=np.where(np.isfinite(deepest), deepest, np.nan))
