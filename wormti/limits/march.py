"""The sliding march of many cases at once (engineering.md §11, §14): mu_d N and the drag C_p ROP uphole, the WOB
at the bit, marched by `numerics.statics.march` for B cases stacked on one node count (or padded to the largest,
each at the bottom of the columns); the hook load, lockup and yield it gives, and the WOB W0 at a given top force.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..model.case import Case
from ..numerics.discretise import Grid, node_friction, yield_force_per_node_n
from ..numerics.ragged import pad_ragged
from ..numerics.statics import HelicalContact, StackedGrid, helical_contact, locked_up, march
from .depth import grids_at, group_candidates, nodes_for


def _bottom_aligned(rows: Sequence[np.ndarray], n: int) -> np.ndarray:
    """(B, n): row i holds rows[i] in its last columns (its bit at n - 1), zeros above."""
    return pad_ragged(rows, n, fill=0.0, dtype=float, align="end")


@dataclass(frozen=True)
class Stacked:
    """B cases on grids of one node count N, for one sliding march of `statics.march` (a `StackedGrid`)."""

    grid: StackedGrid
    drag_n: np.ndarray     # (B, N) C_p ROP per node
    mu: np.ndarray         # (B, N) dynamic friction per node
    sign: np.ndarray       # (B,)
    helical: HelicalContact | None  # per node (B, N), zero where a case has no helical contact; None: none has
    top: np.ndarray | None = None  # (B,) each case's top node: grids of different node counts (`mixed`); None: 0

    @classmethod
    def mixed(cls, cases: Sequence[Case], grids: Sequence[Grid]) -> Stacked:
        """B cases on grids of any node counts, each at the bottom of N = the largest (its bit at N - 1), zeros
        above its top node N - N_i (`statics.march`'s `top_node`): one march for all, each case's values those of
        its own march bit for bit."""
        if len({g.n_nodes for g in grids}) == 1:
            return cls.of(cases, grids)
        n = max(g.n_nodes for g in grids)
        parts = [cls.of([c], [g]) for c, g in zip(cases, grids)]
        helical = None
        if any(p.helical is not None for p in parts):
            helical = HelicalContact(
                critical_n=_bottom_aligned([np.zeros(g.n_nodes) if p.helical is None else p.helical.critical_n[0]
                                            for p, g in zip(parts, grids)], n),
                per_n2=_bottom_aligned([np.zeros(g.n_nodes) if p.helical is None else p.helical.per_n2[0]
                                        for p, g in zip(parts, grids)], n))
        grid = StackedGrid(*(_bottom_aligned([getattr(p.grid, k)[0] for p in parts], n)
                             for k in ("gravity_n", "ka_cell", "kp_cell", "lateral_weight_n")))
        return cls(grid=grid, drag_n=_bottom_aligned([p.drag_n[0] for p in parts], n),
                   mu=_bottom_aligned([p.mu[0] for p in parts], n), sign=np.array([c.friction.sign for c in cases]),
                   helical=helical, top=np.array([n - g.n_nodes for g in grids]))

    @classmethod
    def of(cls, cases: Sequence[Case], grids: Sequence[Grid]) -> Stacked:
        """B cases on grids of one node count."""
        hel = [helical_contact(c, g) for c, g in zip(cases, grids)]
        helical = None
        if any(h is not None for h in hel):
            zero = [np.zeros(g.n_nodes) for g in grids]
            helical = HelicalContact(
                critical_n=np.stack([z if h is None else h.critical_n for h, z in zip(hel, zero)]),
                per_n2=np.stack([z if h is None else h.per_n2 for h, z in zip(hel, zero)]))
        return cls(grid=StackedGrid.of(grids),
                   drag_n=np.stack([c.fluid.drag_n_s_m2 * g.cell_m * c.drilling.rop_m_s for c, g in zip(cases, grids)]),
                   mu=np.stack([node_friction(c, g).mu_d for c, g in zip(cases, grids)]),
                   sign=np.array([c.friction.sign for c in cases]), helical=helical)

    def march(self, wob_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sliding march (mu_d N and the drag uphole, `wob_n` (B,) at the bit) of the B cases at once ->
        element tensions (N-1, B; a case of fewer nodes in its last rows, zeros above) and the top force (B,;
        -inf where it locks up)."""
        wob = np.broadcast_to(np.asarray(wob_n, dtype=float), self.sign.shape)
        te, top = march(self.grid, self.mu, wob, self.sign, self.drag_n, self.helical, self.top)
        if self.top is not None:  # the columns above a case's top node are not its own: zero
            te[np.arange(te.shape[1])[None, :] < self.top[:, None]] = 0.0
        return te.T, top


def march_locked(te: np.ndarray, top: np.ndarray) -> np.ndarray:
    """(B,) True where the march locked up in helical buckling (`statics.locked_up`: its top force is -inf).
    `te` (N-1, B), `top` (B,)."""
    return locked_up(top) | ~np.all(np.isfinite(te), axis=0)


def yielded(te: np.ndarray, cases: Sequence[Case], grids: Sequence[Grid]) -> np.ndarray:
    """(B,) True where |T| of an element (N-1, B) exceeds the pipe-body yield of its upper node's section."""
    out = np.zeros(len(cases), dtype=bool)
    for i, (c, g) in enumerate(zip(cases, grids)):
        y = yield_force_per_node_n(c, g)
        out[i] = bool(np.any(np.abs(te[:, i]) > np.minimum(y[:-1], y[1:])))
    return out


def _marches(cases: Sequence[Case], depths_m: np.ndarray, spacing_ratio: float | None) -> dict[int, list[int]]:
    """The cases of each march: node count -> indices (see `sliding_hook_load_n`)."""
    if spacing_ratio is not None:
        return {n: list(ix) for n, ix in group_candidates(depths_m, cases[0], spacing_ratio)}
    groups: dict[int, list[int]] = {}
    for i, d in enumerate(depths_m):
        groups.setdefault(nodes_for(d, cases[i].numerics.node_spacing_m), []).append(i)
    return groups


def sliding_hook_load_n(cases: Sequence[Case], depths_m: Sequence[float], wob_n: float | Sequence[float],
                        spacing_ratio: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hook load (B,) of sliding with `wob_n` at the bit (the sliding march: mu_d N and the drag C_p ROP
    uphole), each case at its depth, and where it locks up (B,) and yields (B,). `spacing_ratio` None: each on
    its own grid (the case's node spacing, the grid of `wormti td`), cases at one depth or of one node count in
    one march; a ratio r: one march per group of one node count, every spacing in [r h, h] (`group_candidates`)."""
    depths_m = np.asarray(depths_m, dtype=float)
    b = depths_m.size
    wob_all = np.broadcast_to(np.asarray(wob_n, dtype=float), (b,))
    hook, lock, yld = np.zeros(b), np.zeros(b, dtype=bool), np.zeros(b, dtype=bool)
    for n_nodes, ix in _marches(cases, depths_m, spacing_ratio).items():
        cs, gs = [], []
        grid_of: dict[float, tuple] = {}
        for i in ix:  # one grid per depth (the draws differ in friction only)
            d = float(depths_m[i])
            if d not in grid_of:
                grid_of[d] = grids_at([cases[i]], [d], None if spacing_ratio is None else n_nodes, tools=False)
            c1, g1 = grid_of[d]
            cs.append(dataclasses.replace(c1[0], friction=cases[i].friction))
            gs.append(g1[0])
        with np.errstate(over="ignore", invalid="ignore"):
            te, top = Stacked.of(cs, gs).march(wob_all[ix])
        hook[ix] = top + np.array([c.drilling.block_weight_n for c in cs])
        lock[ix] = march_locked(te, top)
        yld[ix] = yielded(te, cs, gs)
    return hook, lock, yld


def tools_off_wob_n(stacked: Stacked, top_force_n: np.ndarray, guess_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bit force W0 (B,) >= 0 at which the sliding march's top force is `top_force_n` (B,) (secant on the
    nearly linear top(W), to 1 mN of top force), and where that march locks up (B,). Where even W0 = 0 needs
    more push than `top_force_n` gives, W0 = 0."""
    f = np.asarray(top_force_n, dtype=float)
    w_a = np.maximum(np.asarray(guess_n, dtype=float), 0.0)
    w_b = w_a + 1e4
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        _, t_a = stacked.march(w_a)
        te, t_b = stacked.march(w_b)
        slope = np.full(f.size, -1.0)
        for _ in range(12):
            dw = w_b - w_a
            new = (dw != 0) & np.isfinite(t_b - t_a)
            slope = np.where(new, (t_b - t_a) / np.where(new, dw, 1.0), slope)
            slope = np.where(np.isfinite(slope) & (slope < 0), slope, -1.0)
            w_c = np.maximum(w_b + (f - t_b) / slope, 0.0)
            w_c = np.where(np.isfinite(w_c), w_c, 0.0)
            if np.all((np.abs(t_b - f) <= 1e-3) | ((w_b == 0) & (t_b <= f)) | ~np.isfinite(t_b)):
                break
            w_a, t_a, w_b = w_b, t_b, w_c
            te, t_b = stacked.march(w_b)
        lock = march_locked(te, t_b)
    return w_b, lock
