"""The exact discrete initial states (model.md §5, Eq 17; engineering.md §11) and the top force they imply.

`"static_limit"`, impending slack-off: friction `mu_s N_p` acts uphole at every node, the bit carries
`WOB_0`, `u = 0` at the bit, `v = 0`. `"sliding"`, steady drilling: every node moves downhole at the
ROP, friction `mu_d N_p` and drag `C_p ROP` act uphole, the bit carries `WOB_0`. Tensions are marched
from the bit to the top through every control volume with the same `g^p`, `N_p` and node-tension rule as
the engine, so an unexcited run stays at rest (or in steady translation) to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .discretise import Grid, node_friction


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


def march(grid: Grid, mu: np.ndarray, wob_n: np.ndarray, sign: float = 1.0,
          drag_force_n: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The discrete equilibrium `T_{p-1/2} = T_{p+1/2} + g^p - mu_p N_p - D_p`, marched from the bit to the top
    for B instances on one grid at once (iterating each node to round-off where N_p depends on T).

    `mu` (B, N): the friction coefficient of each node, signed by the direction it acts in (> 0 uphole: the
    string moving down; < 0 downhole: moving up; 0: none). `wob_n` (B,): the force on the bit (> 0 pushes;
    < 0 a pull). `drag_force_n` (N,): an uphole drag D_p per node (None: 0). Returns the element tensions
    (B, N-1) and the top force (B,). Every instance takes exactly the arithmetic of a march of its own (the
    iteration of an instance that has converged is frozen), so batching changes no value."""
    n = grid.n_nodes
    mu = np.asarray(mu, dtype=float)
    wob = np.asarray(wob_n, dtype=float)
    d = np.zeros(n) if drag_force_n is None else np.asarray(drag_force_n, dtype=float)
    g = grid.gravity_n
    ka, kp, lat = grid.ka_cell, grid.kp_cell, grid.lateral_weight_n
    te = np.zeros((wob.size, n - 1))

    def fixed_point(f, x0):
        x = np.array(x0, dtype=float)
        out = done = None  # instances frozen at their own convergence, once some (not all) have converged
        for _ in range(200):
            x_new = f(x)
            conv = (x_new == x) | (np.abs(x_new - x) <= 1e-15 * np.maximum(np.abs(x_new), 1.0))
            if done is None:
                if conv.all():
                    return x_new
                if conv.any():
                    out, done = x_new.copy(), conv
                x = x_new
                continue
            new = conv & ~done
            out[new] = x_new[new]
            done = done | new
            if done.all():
                return out
            x = np.where(done, x, x_new)
        if done is None:
            return x_new
        out[~done] = x_new[~done]
        return out

    def n_at(p, t):
        return contact_force(t, ka[p], kp[p], lat[p], sign)

    # a straight cell's N does not depend on T (T * 0 drops out exactly): the fixed point is f(x0) itself, the
    # value the iteration returns on its second step, so it is taken at once
    straight = (ka == 0) & (kp == 0)

    def solve(p, f, x0):
        return f(x0) if straight[p] else fixed_point(f, x0)

    # bit node: -T_last + g - WOB0 - mu N(T_last) - D = 0
    te[:, -1] = solve(n - 1, lambda t: g[-1] - wob - mu[:, -1] * n_at(n - 1, t) - d[-1], -wob)
    for p in range(n - 2, 0, -1):
        tp = te[:, p]
        te[:, p - 1] = solve(p, lambda t, tp=tp, p=p: tp + g[p] - mu[:, p] * n_at(p, 0.5 * (tp + t)) - d[p], tp)
    top = te[:, 0] + g[0] - mu[:, 0] * n_at(0, te[:, 0]) - d[0]
    return te, top


def solve_statics(grid: Grid, mu_static: float | np.ndarray, initial_wob_n: float = 0.0, sign: float = 1.0,
                  drag_force_n: np.ndarray | None = None) -> StaticState:
    """The march of `march` for one instance. `mu_static` (a number or (N,) per node) is the friction
    coefficient acting uphole (mu_s for the static limit, mu_d for sliding); `drag_force_n` (N,) the uphole
    drag D_p = C_p ROP of each node while sliding (None: 0, the static limit; subtracting 0.0 leaves every
    value bit for bit)."""
    mu = np.broadcast_to(np.asarray(mu_static, dtype=float), (grid.n_nodes,))[None, :]
    te2, top = march(grid, mu, np.array([float(initial_wob_n)]), sign, drag_force_n)
    te = te2[0]
    tn = node_tension(te)
    normal = contact_force(tn, grid.ka_cell, grid.kp_cell, grid.lateral_weight_n, sign)
    u = np.zeros(grid.n_nodes)
    u[:-1] = -np.cumsum((te / grid.ea_per_h_n_m)[::-1])[::-1]
    return StaticState(element_tension_n=te, node_tension_n=tn, normal_force_n=normal, displacement_m=u,
                       hook_load_n=float(top[0]))


def solve_initial_state(grid: Grid, case) -> StaticState:
    """The case's initial state by its protocol `drilling.initial_state` (engineering.md §11).

    Sliding: the velocity update keeps `v = ROP` exactly when `R_p = mu_d N_p + C_p ROP` (model.md §6 with
    `v^{k+1/2} = v^{k-1/2} = ROP`), so the march runs with mu_d and the drag of each cell at the ROP; the
    bit then carries `R_b - mu_d N_b - C_b ROP = WOB_0`."""
    dr = case.drilling
    mu = node_friction(case, grid)  # per hole section (engineering.md §13); [friction]'s without [[well.hole]]
    if dr.initial_state == "sliding":
        drag = case.fluid.drag_n_s_m2 * grid.cell_m * dr.rop_m_s
        return solve_statics(grid, mu.mu_d, dr.initial_wob_n, case.friction.sign, drag)
    return solve_statics(grid, mu.mu_s, dr.initial_wob_n, case.friction.sign)


def initial_velocity_m_s(case) -> float:
    """The initial velocity of every node: the ROP when sliding, 0 at the static limit."""
    return case.drilling.rop_m_s if case.drilling.initial_state == "sliding" else 0.0
