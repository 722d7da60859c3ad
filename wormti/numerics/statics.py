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

from .discretise import Grid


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


def solve_statics(grid: Grid, mu_static: float, initial_wob_n: float = 0.0, sign: float = 1.0,
                  drag_force_n: np.ndarray | None = None) -> StaticState:
    """March the equilibrium `T_{p-1/2} = T_{p+1/2} + g^p - mu N_p - D_p` from the bit to the top (iterating
    each node to round-off). `mu_static` is the friction coefficient acting uphole at every node (mu_s for the
    static limit, mu_d for sliding); `drag_force_n` (N,) the uphole drag D_p = C_p ROP of each node while
    sliding (None: 0, the static limit; subtracting 0.0 leaves every value bit for bit)."""
    n = grid.n_nodes
    d = np.zeros(n) if drag_force_n is None else np.asarray(drag_force_n, dtype=float)
    g = grid.gravity_n
    ka, kp, lat = grid.ka_cell, grid.kp_cell, grid.lateral_weight_n
    te = np.zeros(n - 1)

    def fixed_point(f, x0):
        x = x0
        for _ in range(200):
            x_new = f(x)
            if x_new == x or abs(x_new - x) <= 1e-15 * max(abs(x_new), 1.0):
                return x_new
            x = x_new
        return x

    def n_at(p, t):
        return float(contact_force(t, ka[p], kp[p], lat[p], sign))

    # bit node: -T_last + g - WOB0 - mu N(T_last) - D = 0
    te[-1] = fixed_point(lambda t: g[-1] - initial_wob_n - mu_static * n_at(n - 1, t) - d[-1], -initial_wob_n)
    for p in range(n - 2, 0, -1):
        tp = te[p]
        te[p - 1] = fixed_point(lambda t, tp=tp, p=p: tp + g[p] - mu_static * n_at(p, 0.5 * (tp + t)) - d[p], tp)
    hook = float(te[0] + g[0] - mu_static * n_at(0, te[0]) - d[0])
    tn = node_tension(te)
    normal = contact_force(tn, ka, kp, lat, sign)
    u = np.zeros(n)
    u[:-1] = -np.cumsum((te / grid.ea_per_h_n_m)[::-1])[::-1]
    return StaticState(element_tension_n=te, node_tension_n=tn, normal_force_n=normal, displacement_m=u,
                       hook_load_n=hook)


def solve_initial_state(grid: Grid, case) -> StaticState:
    """The case's initial state by its protocol `drilling.initial_state` (engineering.md §11).

    Sliding: the velocity update keeps `v = ROP` exactly when `R_p = mu_d N_p + C_p ROP` (model.md §6 with
    `v^{k+1/2} = v^{k-1/2} = ROP`), so the march runs with mu_d and the drag of each cell at the ROP; the
    bit then carries `R_b - mu_d N_b - C_b ROP = WOB_0`."""
    dr = case.drilling
    if dr.initial_state == "sliding":
        drag = case.fluid.drag_n_s_m2 * grid.cell_m * dr.rop_m_s
        return solve_statics(grid, case.friction.dynamic, dr.initial_wob_n, case.friction.sign, drag)
    return solve_statics(grid, case.friction.static, dr.initial_wob_n, case.friction.sign)


def initial_velocity_m_s(case) -> float:
    """The initial velocity of every node: the ROP when sliding, 0 at the static limit."""
    return case.drilling.rop_m_s if case.drilling.initial_state == "sliding" else 0.0
