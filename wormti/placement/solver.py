"""Rosen's gradient projection with batched finite differences (paper Eqs 27-32, spec §9).

Independent of the simulator: the problem is

    minimise F(x)   subject to   A x + b >= 0   (linear)   and   g(x) >= 0   (nonlinear)

and `evaluate(X)` takes a batch of points X (m, n) and returns (F (m,), g (m, q)) in one call — one
engine launch when F is a simulation. Each iteration costs two calls: the n+1 points of a
forward-difference gradient (and of the nonlinear constraints' Jacobian), and the candidate steps of
the line search along the projected direction.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

Evaluate = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass
class Iterate:
    """One accepted iterate of the search."""

    x: np.ndarray
    f: float
    g: np.ndarray                 # nonlinear constraint values at x
    active: list[int]             # rows of the linearised system kept active at x (after releases)
    multipliers: np.ndarray       # KKT multipliers of the rows active at x, before any release
    released: list[int]           # rows released at x for a negative multiplier
    step: float                   # the accepted alpha (0 for the start)
    direction: np.ndarray
    gradient: np.ndarray


@dataclass
class Result:
    x: np.ndarray
    f: float
    iterations: int               # accepted moves
    evaluations: int              # points evaluated
    calls: int                    # batched evaluate() calls
    reason: str
    history: list[Iterate] = field(default_factory=list)
    rejected: int = 0             # line searches that found no improvement (the step was shrunk)


class InfeasibleStart(InputError):
    """The starting point violates a constraint (`nonlinear`: the most negative column of G, None for a linear
    constraint; `slacks`: every nonlinear constraint's slack there, each in its own units)."""

    def __init__(self, message: str, nonlinear: int | None = None, slacks: np.ndarray | None = None):
        super().__init__(message)
        self.nonlinear, self.slacks = nonlinear, slacks


def projector(M: np.ndarray) -> np.ndarray:
    """P = I - M^T (M M^T)^-1 M for active rows M (k, n); identity when k = 0."""
    n = M.shape[1]
    if M.shape[0] == 0:
        return np.eye(n)
    return np.eye(n) - M.T @ np.linalg.solve(M @ M.T, M)


def multipliers(M: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """lambda = (M M^T)^-1 M grad: KKT multipliers of the active rows (>= 0 at a minimum of F)."""
    if M.shape[0] == 0:
        return np.zeros(0)
    return np.linalg.solve(M @ M.T, M @ grad)


def _fd_direction(x: np.ndarray, j: int, sign: float, step: float, A: np.ndarray, b: np.ndarray,
                  tol: float = 1e-9) -> np.ndarray | None:
    """A displacement that moves x_j by sign * step and keeps A x + b >= 0, or None.

    Coordinate j alone first; where that breaks a row, the row's other coordinates are carried along by
    the same step, each in the direction that grows the row (a shaker pushing its neighbour at the
    minimum spacing), as often as needed. None when a broken row has nothing left to carry (a bound)."""
    n = x.size
    d = np.zeros(n)
    d[j] = sign * step
    for _ in range(n):
        if not A.size:
            return d
        bad = np.flatnonzero(A @ (x + d) + b < -tol)
        if bad.size == 0:
            return d
        free = (A[bad] != 0) & (d == 0)
        if not free.any():
            return None
        rows, cols = np.nonzero(free)
        d[cols] = np.sign(A[bad][rows, cols]) * step
    return None


def fd_points(x: np.ndarray, steps: np.ndarray, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Finite-difference points inside the linear feasible set -> (points (n+1, n), displacements D (n, n)).

    Point 0 is x; point j+1 is x + D[j], where D[j] is, in order of preference, +s_j e_j (forward), -s_j e_j
    (backward), or either one carrying the coordinates it would otherwise push through a constraint
    (so D may be non-diagonal; `gradient_from` solves for the gradient). ValueError when no direction
    of x_j stays feasible (the layout is pinned)."""
    n = x.size
    D = np.zeros((n, n))

    def plain(d):
        return d is not None and np.count_nonzero(d) == 1

    for j in range(n):
        fwd = _fd_direction(x, j, 1.0, steps[j], A, b)
        bwd = None if plain(fwd) else _fd_direction(x, j, -1.0, steps[j], A, b)
        d = fwd if plain(fwd) else bwd if plain(bwd) else fwd if fwd is not None else bwd
        if d is None:
            raise InputError(f"no finite-difference point for coordinate {j} inside the constraints at "
                             f"{np.round(x, 6).tolist()}: the layout is pinned (loosen the bounds or spacing)")
        D[j] = d
    return np.vstack([x, x + D]), D


def gradient_from(values: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Differences (Eq 30) from values at [x, x + D[0], ...] -> gradient (n,) or Jacobian (q, n).

    D diagonal (plain forward / backward steps): (f_j - f_0) / D[j, j]; otherwise D g = f - f_0 is solved."""
    dv = values[1:] - values[0]
    if np.count_nonzero(D - np.diag(np.diag(D))) == 0:
        s = np.diag(D)
        return (dv / s[:, None]).T if values.ndim == 2 else dv / s
    g = np.linalg.lstsq(D, dv, rcond=None)[0]  # = solve(D, dv) when D is regular, as it is unless pinned
    return g.T if values.ndim == 2 else g


def projected_direction(grad: np.ndarray, A_all: np.ndarray, slack: np.ndarray, active_tol: float,
                        tol_grad: float) -> tuple[np.ndarray, list[int], np.ndarray, list[int]]:
    """The descent direction d = -P grad on the active constraints (Eqs 29-30), after releasing those with
    negative multipliers (moving off them lowers F at first order). Returns (d (zero when |d| <= tol_grad),
    the active set, the multipliers of the touching set, the released constraints)."""
    n = grad.size
    norms = np.linalg.norm(A_all, axis=1) if A_all.size else np.zeros(0)
    active = [i for i in range(len(slack)) if norms[i] > 0 and slack[i] <= active_tol * max(1.0, norms[i])]
    lam0 = multipliers(A_all[active], grad) if active else np.zeros(0)
    touching = list(active)
    while True:
        M = A_all[active] if active else np.zeros((0, n))
        lam = multipliers(M, grad)
        if lam.size == 0 or lam.min() >= -1e-12 * max(1.0, np.abs(lam).max()):
            break
        active.pop(int(np.argmin(lam)))
    d = -projector(M) @ grad
    if np.linalg.norm(d) <= tol_grad:
        d = np.zeros(n)
    return d, active, lam0, [i for i in touching if i not in active]


def step_limit(d: np.ndarray, A_all: np.ndarray, slack: np.ndarray, active: list[int], max_step: float) -> float:
    """The longest alpha before an inactive linearised constraint becomes active, at most max_step / |d|."""
    ad = A_all @ d if A_all.size else np.zeros(0)
    inactive = [i for i in range(len(slack)) if i not in active and ad[i] < 0]
    alpha_max = min([slack[i] / -ad[i] for i in inactive], default=np.inf)
    return min(alpha_max, max_step / np.linalg.norm(d))


def line_search(evaluate: Evaluate, x: np.ndarray, d: np.ndarray, alpha_max: float, A: np.ndarray, b: np.ndarray,
                line_fractions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The candidates x + f alpha_max d (one batched call) -> (candidates, F (inf where infeasible), G)."""
    cands = np.array([x + a * alpha_max * d for a in line_fractions])
    Fc, Gc = evaluate(cands)
    Fc = np.asarray(Fc, dtype=float)
    Gc = np.asarray(Gc, dtype=float).reshape(len(cands), -1)
    feas = np.all(Gc >= 0, axis=1) if Gc.shape[1] else np.ones(len(cands), bool)
    feas &= np.all(cands @ A.T + b >= -1e-9, axis=1) if A.size else True
    return cands, np.where(feas, Fc, np.inf), Gc


def solve(evaluate: Evaluate, x0, A: np.ndarray, b: np.ndarray, *, fd_step, max_iter: int = 30,
          tol_grad: float = 1e-6, tol_step: float = 1e-3, max_step: float = 1.0,
          line_fractions=(0.0625, 0.125, 0.25, 0.5, 1.0), active_tol: float = 1e-7) -> Result:
    """Minimise F from the feasible x0 by gradient projection on the constraints linearised at each iterate.

    fd_step: finite-difference step per coordinate (scalar or (n,)); max_step: the longest move per iteration
    (length of alpha d); tol_grad: stop when |P grad| <= tol_grad and every multiplier >= 0; tol_step: stop
    when the accepted move is shorter than this.
    """
    x, A, b, steps = _checked_start(x0, A, b, fd_step)
    calls = evals = 0
    history: list[Iterate] = []
    reason = "iteration limit"
    f_x = np.nan
    last_move = 0.0
    moves = rejected = 0
    cached: tuple | None = None
    for it in range(max_iter + 1):
        if cached is None or not np.array_equal(cached[0], x):
            cached, k = _finite_differences(evaluate, x, steps, A, b)
            calls += 1
            evals += k
        _, F, G, D = cached  # a rejected line search leaves x unchanged: its gradient is still valid
        f_x, g_x = float(F[0]), G[0]
        if it == 0 and np.any(g_x < 0):
            i = int(np.argmin(g_x))
            raise InfeasibleStart(f"nonlinear constraint {i} violated by {-g_x[i]:.6g} at the starting point",
                                  nonlinear=i, slacks=np.asarray(g_x, dtype=float).copy())
        grad = gradient_from(F, D)
        A_all, b_all = _linearised(A, b, G, D, g_x, x)
        slack = A_all @ x + b_all
        d, active, lam0, released = projected_direction(grad, A_all, slack, active_tol, tol_grad)
        history.append(Iterate(x.copy(), f_x, g_x.copy(), list(active), lam0, released, last_move, d.copy(),
                               grad.copy()))
        if not np.any(d):
            reason = "stationary (small projected gradient, multipliers >= 0)"
            break
        if it == max_iter:
            break
        alpha_max = step_limit(d, A_all, slack, active, max_step)
        cands, Fc, Gc = line_search(evaluate, x, d, alpha_max, A, b, line_fractions)
        calls += 1
        evals += len(cands)
        k = int(np.argmin(Fc))
        if not Fc[k] < f_x:
            # no improvement along d within this step: shrink the trust region, stop when it is tiny
            max_step = 0.25 * min(max_step, alpha_max * np.linalg.norm(d) * line_fractions[0])
            last_move = 0.0
            rejected += 1
            if max_step < tol_step:
                reason = "small step (no improvement along the projected direction)"
                break
            continue
        move = line_fractions[k] * alpha_max
        last_move = float(move)
        moves += 1
        x = cands[k]
        if np.linalg.norm(move * d) < tol_step:
            reason = "small step"
            # re-evaluate nothing: the last accepted point is the answer
            history.append(Iterate(x.copy(), float(Fc[k]), Gc[k].copy(), [], np.zeros(0), [], move, d.copy(),
                                   grad.copy()))
            f_x = float(Fc[k])
            break
    return Result(x=x, f=f_x, iterations=moves, evaluations=evals, calls=calls, reason=reason,
                  history=history, rejected=rejected)


def _checked_start(x0, A, b, fd_step):
    """x0 (n,), A (m, n), b (m,) and the finite-difference steps (n,) as floats; ValueError for a step <= 0,
    InfeasibleStart where x0 breaks a linear constraint (beyond 1e-9: round-off of a start on a bound)."""
    x = np.asarray(x0, dtype=float).copy()
    n = x.size
    A = np.asarray(A, dtype=float).reshape(-1, n)
    b = np.asarray(b, dtype=float).reshape(-1)
    steps = np.broadcast_to(np.asarray(fd_step, dtype=float), (n,)).copy()
    if np.any(steps <= 0):
        raise ValueError("the finite-difference step must be > 0")
    lin = A @ x + b
    if np.any(lin < -1e-9):
        i = int(np.argmin(lin))
        raise InfeasibleStart(f"linear constraint {i} violated by {-lin[i]:.6g} at the starting point")
    return x, A, b, steps


def _finite_differences(evaluate: Evaluate, x, steps, A, b) -> tuple[tuple, int]:
    """One call of `evaluate` at x and its n finite-difference points -> ((x, F (n+1,), G (n+1, m), D (n, n)),
    the number of points evaluated)."""
    pts, D = fd_points(x, steps, A, b)
    F, G = evaluate(pts)
    return (x.copy(), np.asarray(F, dtype=float), np.asarray(G, dtype=float).reshape(len(pts), -1), D), len(pts)


def _linearised(A, b, G, D, g_x, x):
    """The linear and the linearised nonlinear constraints as one system A_all x + b_all >= 0 at x (Eqs 31-32);
    G (n+1, m) the nonlinear constraints at the finite-difference points D, g_x (m,) their values at x."""
    if not G.shape[1]:
        return A, b
    J = gradient_from(G, D)  # (m, n) their Jacobian
    return np.vstack([A, J]), np.concatenate([b, g_x - J @ x])
