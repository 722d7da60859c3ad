"""The exact discrete initial states (model.md §5, Eq 17; engineering.md §11) and the top force they imply.

`"static_limit"`, impending slack-off: friction `mu_s N_p` acts uphole at every node, the bit carries
`WOB_0`, `u = 0` at the bit, `v = 0`. `"sliding"`, steady drilling: every node moves downhole at the
ROP, friction `mu_d N_p` and drag `C_p ROP` act uphole, the bit carries `WOB_0`. Tensions are marched
from the bit to the top through every control volume with the same `g^p`, `N_p` and node-tension rule as
the engine, so an unexcited run stays at rest (or in steady translation) to round-off.

With `friction.buckling_contact = "helical"` (engineering.md §14) a node whose compression `F = -T` reaches its
helical critical compression F_h adds Mitchell's helical contact force `r F^2 / (4 E I)` per length (times its
cell) to `N_p`. That can make the march diverge (lockup: the push the string needs grows without bound): the
march then returns a top force of -inf (`locked_up`), and `solve_statics` raises `LockupError`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .buckling import buckling_limits
from .discretise import Grid, node_friction

HELICAL_ITERATIONS = 2000
"""Fixed-point iterations per node with helical contact before a node that has not converged counts as locked up:
with the contact force growing as T^2 the iteration's contraction factor mu r cell F / (4 E I) tends to 1 where
the root disappears, so a node that needs more lies within a cell of the lockup point (the "none" march keeps 200:
its contact force is at most linear in T)."""


class LockupError(InputError):
    """The string locks up: with helical contact (engineering.md §14) the required push grows without bound."""


@dataclass(frozen=True)
class HelicalContact:
    """Mitchell's helical contact per node (engineering.md §14), (N,) each: where the compression -T >= critical_n
    the node's contact force N_p gains per_n2 * T^2 (N; per_n2 = r cell / (4 E I), 1/N)."""

    critical_n: np.ndarray
    per_n2: np.ndarray


def helical_contact(case, grid: Grid) -> HelicalContact | None:
    """The case's helical contact on `grid` when `friction.buckling_contact = "helical"`, else None."""
    if case.friction.buckling_contact != "helical":
        return None
    lim = buckling_limits(case, grid)
    return HelicalContact(critical_n=lim.helical_critical_n, per_n2=lim.helical_contact_per_n2)


def locked_up(top_force_n) -> np.ndarray:
    """(B,) bool: True where a march (`march`, `loadcases.load_cases`) locked up: its top force is not finite
    (-inf: no finite push from surface moves the string)."""
    return ~np.isfinite(np.asarray(top_force_n, dtype=float))


def lockup_md_m(grid: Grid, element_tension_n: np.ndarray) -> np.ndarray:
    """(B,) the measured depth (m) of the deepest element whose tension the march could not reach (the lockup
    point: every element above it is -inf too); NaN where every element is finite (no lockup, or one at the top node
    itself, which shows in the top force only). `element_tension_n` (B, N-1)."""
    bad = ~np.isfinite(np.atleast_2d(element_tension_n))
    deepest = bad.shape[1] - 1 - np.argmax(bad[:, ::-1], axis=1)
    mid = 0.5 * (grid.s_m[:-1] + grid.s_m[1:])
    return np.where(bad.any(axis=1), mid[deepest], np.nan)


@dataclass(frozen=True)
class StaticState:
    element_tension_n: np.ndarray   # (N-1,) T_e, positive in tension
    node_tension_n: np.ndarray      # (N,) mean of adjacent elements (ends: their one element)
    normal_force_n: np.ndarray      # (N,) contact force N_p of each control volume
    displacement_m: np.ndarray      # (N,) u0, 0 at the bit, positive downhole
    hook_load_n: float              # the top force of the same march (negative = a push at the top)

    @property
    def top_displacement_m(self) -> float:
        return float(self.displacement_m[0])


def node_tension(element_tension: np.ndarray) -> np.ndarray:
    """Node tension: mean of the two adjacent elements; an end node takes its one element. (..., N-1) -> (..., N)."""
    te = element_tension
    out = np.empty(te.shape[:-1] + (te.shape[-1] + 1,))
    out[..., 1:-1] = 0.5 * (te[..., :-1] + te[..., 1:])
    out[..., 0] = te[..., 0]
    out[..., -1] = te[..., -1]
    return out


def contact_force(t_node, ka_cell, kp_cell, lateral, sign):
    """N_p = sqrt((T ka - sign*lateral)^2 + (T kp)^2) per control volume (sign +1 physical, -1 seed)."""
    return np.sqrt((t_node * ka_cell - sign * lateral) ** 2 + (t_node * kp_cell) ** 2)


def helical_term(t_node, critical_n, per_n2):
    """The helical contact force (N) of control volumes with node tensions `t_node`: per_n2 T^2 where -T >=
    critical_n, else 0 (the engine's arithmetic: (per_n2 * T) * T)."""
    return np.where(-t_node >= critical_n, per_n2 * t_node * t_node, 0.0)


@dataclass(frozen=True)
class StackedGrid:
    """The march's view of B grids of one node count N (strings of different lengths, one march): the per-node
    arrays `march` reads, each (B, N)."""

    gravity_n: np.ndarray
    ka_cell: np.ndarray
    kp_cell: np.ndarray
    lateral_weight_n: np.ndarray

    @property
    def n_nodes(self) -> int:
        return self.gravity_n.shape[1]

    @classmethod
    def of(cls, grids) -> StackedGrid:
        if len({g.n_nodes for g in grids}) != 1:
            raise ValueError("stacked grids must share the node count")
        return cls(*(np.stack([getattr(g, k) for g in grids]) for k in
                     ("gravity_n", "ka_cell", "kp_cell", "lateral_weight_n")))


def fixed_point(f: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, iterations: int = 200,
                freeze_infinite: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Iterate x <- f(x) per element (B,) to round-off -> (x, converged (B,)); each element frozen at its own
    convergence, so batching changes no value. `freeze_infinite`: a non-finite iterate is frozen too (helical
    lockup; it cannot converge)."""
    x = np.array(x0, dtype=float)
    out = done = None  # instances frozen at their own convergence, once some (not all) have converged
    for _ in range(iterations):
        x_new = f(x)
        conv = (x_new == x) | (np.abs(x_new - x) <= 1e-15 * np.maximum(np.abs(x_new), 1.0))
        if freeze_infinite:
            conv = conv | ~np.isfinite(x_new)
        if done is None:
            if conv.all():
                return x_new, conv
            if conv.any():
                out, done = x_new.copy(), conv
            x = x_new
            continue
        new = conv & ~done
        out[new] = x_new[new]
        done = done | new
        if done.all():
            return out, done
        x = np.where(done, x, x_new)
    if done is None:
        return x_new, np.zeros(x_new.shape, dtype=bool)
    out[~done] = x_new[~done]
    return out, done


def march(grid: Grid | StackedGrid, mu: np.ndarray, wob_n: np.ndarray, sign: float | np.ndarray = 1.0,
          drag_force_n: np.ndarray | None = None,
          helical: HelicalContact | None = None, top_node: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The discrete equilibrium `T_{p-1/2} = T_{p+1/2} + g^p - mu_p N_p - D_p`, marched from the bit to the top
    for B instances on one grid (or on B grids of one node count, `StackedGrid`) at once (iterating each node to
    round-off where N_p depends on T). Every per-node input is (N,) or (B, N), `sign` a number or (B,).

    `mu` (B, N): the friction coefficient of each node, signed by the direction it acts in (> 0 uphole: the
    string moving down; < 0 downhole: moving up; 0: none). `wob_n` (B,): the force on the bit (> 0 pushes;
    < 0 a pull). `drag_force_n` (N,): an uphole drag D_p per node (None: 0). Returns the element tensions
    (B, N-1) and the top force (B,). Every instance takes exactly the arithmetic of a march of its own (the
    iteration of an instance that has converged is frozen), so batching changes no value.

    `helical` (None: no helical contact, the march as before bit for bit): Mitchell's helical contact added to
    N_p where a node's compression reaches its critical value. An instance whose march locks up (a node's
    fixed point runs off to -inf, or does not converge in HELICAL_ITERATIONS) gets -inf for every element from
    there up and for its top force: test with `locked_up(top)`, locate with `lockup_md_m`.

    `top_node` (B,) int (None: 0): grids of different node counts, each at the bottom of the N columns (the bit at
    N - 1) below top_node[i] unused columns (zeros): instance i's top force is taken at its node top_node[i], its
    element tensions are te[i, top_node[i]:], each as its own march's, bit for bit (the columns above are not
    meaningful)."""
    m = _March(grid, mu, np.asarray(wob_n, dtype=float), sign, drag_force_n, helical)
    te = np.zeros((m.b, m.n - 1))
    # bit node: -T_last + g - WOB0 - mu N(T_last) - D = 0
    n, g, mu, d = m.n, m.g, m.mu, m.d
    te[:, -1] = m.solve(n - 1, lambda t: g[-1] - m.wob - mu[-1] * m.n_at(n - 1, t) - d[-1], -m.wob)
    tops = None if top_node is None else np.asarray(top_node)
    early = np.zeros(m.b)  # the top force of an instance whose top node is p > 0
    early_locked = np.zeros(m.b, dtype=bool)
    for p in range(n - 2, 0, -1):
        if tops is not None and np.any(tops == p):
            here = tops == p
            early[here] = m.top_force(te[:, p], p)[here]
            early_locked[here] = m.locked[here]
        tp = m.ahead(te[:, p])
        te[:, p - 1] = m.solve(p, lambda t, tp=tp, p=p: tp + g[p] - mu[p] * m.n_at(p, 0.5 * (tp + t)) - d[p], tp)
    top = m.top_force(te[:, 0], 0)
    if tops is not None and np.any(tops > 0):
        top = np.where(tops > 0, early, top)
        m.locked[:] = np.where(tops > 0, early_locked, m.locked)
    if m.hc is not None:
        top = np.where(m.locked | ~np.isfinite(top), -np.inf, top)
    return te, top


class _March:
    """What `march` reads per node, each (N, B) (row p holds node p of every instance), and the instances that have
    locked up so far (B,) bool."""

    def __init__(self, grid, mu, wob, sign, drag_force_n, helical):
        self.n, self.b, self.wob = grid.n_nodes, wob.size, wob
        rows = self._nodes_first
        self.mu = rows(mu)
        self.d = rows(0.0 if drag_force_n is None else drag_force_n)
        self.g, self.ka, self.kp, self.lat = (rows(a) for a in (grid.gravity_n, grid.ka_cell, grid.kp_cell,
                                                                grid.lateral_weight_n))
        self.sign = np.broadcast_to(np.asarray(sign, dtype=float), (self.b,))
        self.fh = self.hc = None
        if helical is not None:
            self.fh, self.hc = rows(helical.critical_n), rows(helical.per_n2)
        self.locked = np.zeros(self.b, dtype=bool)
        # a straight cell's N does not depend on T (T * 0 drops out exactly): the fixed point is f(x0) itself, the
        # value the iteration returns on its second step, so it is taken at once (not with helical contact: T^2)
        flat = (self.ka == 0) & (self.kp == 0)
        if self.hc is not None:
            flat = flat & (self.hc == 0.0)
        self.straight = np.all(flat, axis=1)  # (N,): straight in every instance

    def _nodes_first(self, a):  # (N,) or (B, N) -> (N, B): the same floats
        return np.broadcast_to(np.asarray(a, dtype=float), (self.b, self.n)).T

    def n_at(self, p, t):
        """N_p (B,) at node tensions t (B,)."""
        nf = contact_force(t, self.ka[p], self.kp[p], self.lat[p], self.sign)
        if self.hc is not None and np.any(self.hc[p] != 0.0):
            nf = nf + helical_term(t, self.fh[p], self.hc[p])
        return nf

    def solve(self, p, f, x0):
        """Node p's fixed point of f from x0 (B,); with helical contact an instance that locks up gets -inf."""
        if self.straight[p]:
            return f(x0)
        if self.hc is None:
            return fixed_point(f, x0)[0]
        # a locked-up instance is carried as 0 through the arithmetic (instances do not mix) and set to -inf
        with np.errstate(over="ignore", invalid="ignore"):
            x, conv = fixed_point(f, np.where(self.locked, 0.0, x0), HELICAL_ITERATIONS, freeze_infinite=True)
        self.locked[:] = self.locked | ~np.isfinite(x) | ~conv
        return np.where(self.locked, -np.inf, x)

    def ahead(self, tp):
        """The tension below, a locked-up instance's as 0 (its result is -inf whatever it is)."""
        return tp if self.hc is None else np.where(self.locked, 0.0, tp)

    def top_force(self, t_below, p):
        """The top force (B,) were node p the top, from the element tension below it."""
        with np.errstate(over="ignore", invalid="ignore"):
            t0 = self.ahead(t_below)
            return t0 + self.g[p] - self.mu[p] * self.n_at(p, t0) - self.d[p]


def solve_statics(grid: Grid, mu_static: float | np.ndarray, initial_wob_n: float = 0.0, sign: float = 1.0,
                  drag_force_n: np.ndarray | None = None, helical: HelicalContact | None = None) -> StaticState:
    """The march of `march` for one instance. `mu_static` (a number or (N,) per node) is the friction
    coefficient acting uphole (mu_s for the static limit, mu_d for sliding); `drag_force_n` (N,) the uphole
    drag D_p = C_p ROP of each node while sliding (None: 0, the static limit; subtracting 0.0 leaves every
    value bit for bit); `helical` the helical contact (None: none). LockupError where the march locks up."""
    mu = np.broadcast_to(np.asarray(mu_static, dtype=float), (grid.n_nodes,))[None, :]
    te2, top = march(grid, mu, np.array([float(initial_wob_n)]), sign, drag_force_n, helical)
    if locked_up(top)[0]:
        at = float(lockup_md_m(grid, te2)[0]) if not np.all(np.isfinite(te2)) else float(grid.s_m[0])
        raise LockupError(f"the string locks up in helical buckling near {at:g} m MD: the push it needs grows without "
                          "bound (friction.buckling_contact = \"helical\"); lower drilling.initial_wob_n or the "
                          "friction, or shorten the string")
    te = te2[0]
    tn = node_tension(te)
    normal = contact_force(tn, grid.ka_cell, grid.kp_cell, grid.lateral_weight_n, sign)
    if helical is not None:
        normal = normal + helical_term(tn, helical.critical_n, helical.per_n2)
    u = np.zeros(grid.n_nodes)
    u[:-1] = -np.cumsum((te / grid.ea_per_h_n_m)[::-1])[::-1]
    return StaticState(element_tension_n=te, node_tension_n=tn, normal_force_n=normal, displacement_m=u,
                       hook_load_n=float(top[0]))


def solve_initial_state(grid: Grid, case) -> StaticState:
    """The case's initial state by its protocol `drilling.initial_state` (engineering.md §11), with the case's
    helical contact (`friction.buckling_contact`; LockupError where the string locks up).

    Sliding: the velocity update keeps `v = ROP` exactly when `R_p = mu_d N_p + C_p ROP` (model.md §6 with
    `v^{k+1/2} = v^{k-1/2} = ROP`), so the march runs with mu_d and the drag of each cell at the ROP; the
    bit then carries `R_b - mu_d N_b - C_b ROP = WOB_0`."""
    dr = case.drilling
    mu = node_friction(case, grid)  # per hole section (engineering.md §13); [friction]'s without [[well.hole]]
    hel = helical_contact(case, grid)
    if dr.initial_state == "sliding":
        drag = case.fluid.drag_n_s_m2 * grid.cell_m * dr.rop_m_s
        return solve_statics(grid, mu.mu_d, dr.initial_wob_n, case.friction.sign, drag, hel)
    return solve_statics(grid, mu.mu_s, dr.initial_wob_n, case.friction.sign, None, hel)


def initial_velocity_m_s(case) -> float:
    """The initial velocity of every node: the ROP when sliding, 0 at the static limit."""
    return case.drilling.rop_m_s if case.drilling.initial_state == "sliding" else 0.0
