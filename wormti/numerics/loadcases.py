"""Torque-and-drag load cases on the discrete grid (engineering.md §13, §17): hook loads and torques against bit depth.

Each load case is the statics march of `statics.march` (model.md §5: the same `g^p`, contact force and node
tension rule as the dynamics) with the node's T&D friction factor `mu` acting against the string's sliding
velocity `w = (v, r_c omega)` (engineering.md §17: axial speed `v`, positive downhole, and the wall speed of
rotation at the contact radius `r_c`): its axial part `mu N v/|w|` enters the tension march, its tangential part
`mu N r_c omega/|w|` times `r_c` the torque march, both from the bit up.

- `pickup` / `slackoff`: moving up / down at `drilling.trip_speed_m_s`, not turning, off bottom;
- `rotating`: turning off bottom (v = 0): all friction in torque, the free-hanging hook load;
- `sliding`: drilling ahead at the ROP, not turning, `drilling.initial_wob_n` at the bit;
- `drilling`: as sliding, turning at `drilling.rpm`, `drilling.torque_on_bit_n_m` at the bit;
- `reaming` / `backreaming`: running in / pulling out at the trip speed while turning, off bottom.

The friction factor of a node is its hole section's dynamic coefficient (`node_friction(...).mu_d`), in the
rotating modes `friction.rotating` where set (`case_friction`, engineering.md §17.6), unless a value is given.
The hook load is the top tension plus `drilling.block_weight_n` (positive = tension); torque is
positive in the sense of rotation. NumPy only; the modes and friction factors of one bit depth share one
batched march.

With `friction.buckling_contact = "helical"` the march adds Mitchell's helical contact where a node's compression
reaches its helical limit (engineering.md §14); a load case that locks up has a top tension and hook load of -inf
(`LoadCases.locked_up`, `statics.locked_up`), non-finite tensions from the lockup point up and a NaN torque.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..model.case import Case
from ..model.drillstring import DrillString
from ..model.tools import Tools
from ..model.well import Survey
from ..units import RPM_TO_RAD_S
from .buckling import SUMMARY_KEYS, BucklingLimits, buckling_limits, buckling_state, summarise
from .discretise import Grid, contact_radius_per_node_m, discretise, node_friction, node_rotating_friction
from .ragged import pad_ragged
from .statics import contact_force, helical_contact, helical_term, locked_up, march, node_tension
from .torsion import BOOL_KEYS, TORSION_KEYS, summarise_torsion, torsion_limits

MODES = ("pickup", "slackoff", "rotating", "sliding", "drilling", "reaming", "backreaming")
DEFAULT_MODES = ("pickup", "slackoff", "rotating")
DIRECTION = {"pickup": -1.0, "slackoff": 1.0, "rotating": 0.0, "sliding": 1.0, "drilling": 1.0, "reaming": 1.0,
             "backreaming": -1.0}
"""Sign of the string's axial motion, and so of the axial friction in the march: +1 moving down (friction
uphole), -1 moving up (friction downhole), 0 none."""
ROTATING = ("rotating", "drilling", "reaming", "backreaming")
"""The modes turning at `drilling.rpm`; the others have no torque."""
ON_BOTTOM = ("sliding", "drilling")
"""The modes on bottom: WOB `drilling.initial_wob_n` at the bit, moving at the ROP."""
LIMIT_KEYS = (*SUMMARY_KEYS, *TORSION_KEYS)
"""The per-row limit scalars of a hook-load table (`HookLoadTable.buckling`): buckling and yield (§14), torsion
and combined load (§17.5)."""
LIMIT_BOOL_KEYS = ("yielded", *BOOL_KEYS)


def check_modes(modes: Sequence[str]) -> tuple[str, ...]:
    for m in modes:
        if m not in MODES:
            raise InputError(f"load case {m!r} is not one of {', '.join(MODES)}")
    return tuple(modes)


def bit_wob_n(case: Case, mode: str) -> float:
    """The force on the bit in `mode`: `drilling.initial_wob_n` on bottom (sliding, drilling), else 0."""
    return case.drilling.initial_wob_n if mode in ON_BOTTOM else 0.0


def bit_torque_n_m(case: Case, mode: str) -> float:
    """The torque on the bit in `mode`: `drilling.torque_on_bit_n_m` when drilling, else 0 (off bottom)."""
    return case.drilling.torque_on_bit_n_m if mode == "drilling" else 0.0


def motion(case: Case, mode: str) -> tuple[float, float]:
    """(v, omega) of `mode`: the axial speed (m/s, positive downhole) and the rotation (rad/s)."""
    dr = case.drilling
    speed = dr.rop_m_s if mode in ON_BOTTOM else dr.trip_speed_m_s
    omega = dr.rpm * RPM_TO_RAD_S if mode in ROTATING else 0.0
    return DIRECTION[mode] * speed, omega


def case_friction(case: Case, grid: Grid, modes: Sequence[str]) -> np.ndarray:
    """(B, N) the case's own friction factor per node of each of `modes` (B,): the rotating modes'
    (`node_rotating_friction`, `friction.rotating` where set) or the others' dynamic coefficient."""
    dyn = node_friction(case, grid).mu_d
    rot = node_rotating_friction(case, grid) if any(m in ROTATING for m in modes) else dyn
    return np.stack([rot if m in ROTATING else dyn for m in modes]) if modes else np.zeros((0, grid.n_nodes))


def friction_split(mode: str, v: float, omega: float, r_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The shares of the friction `mu N` along the sliding velocity `w = (v, r_c omega)`, each (N,): axial
    `v/|w|` (signed, > 0 moving down) and tangential `r_c |omega|/|w|` (>= 0). Without rotation the axial share
    is the sign of `v` exactly (the march of §13); at rest (v = omega = 0) a mode is on the verge of its motion:
    a rotating one of turning (all friction in torque), another of its axial direction (`DIRECTION`)."""
    r_c = np.asarray(r_c, dtype=float)
    if v == 0.0 and omega == 0.0:
        if mode in ROTATING:
            return np.zeros(r_c.shape), np.ones(r_c.shape)
        return np.full(r_c.shape, DIRECTION[mode]), np.zeros(r_c.shape)
    if omega == 0.0:
        return np.full(r_c.shape, math.copysign(1.0, v)), np.zeros(r_c.shape)
    if v == 0.0:
        return np.zeros(r_c.shape), np.ones(r_c.shape)
    turn = r_c * abs(omega)
    w = np.hypot(v, turn)
    return v / w, turn / w


@dataclass(frozen=True)
class LoadCases:
    """B load cases on one grid: row i is `modes[i]` with the per-node friction factors `mu[i]`."""

    modes: tuple[str, ...]       # (B,)
    md_m: np.ndarray             # (N,) node measured depths
    mu: np.ndarray               # (B, N) friction factor of each node (unsigned)
    tension_n: np.ndarray        # (B, N) node tension, positive in tension
    normal_force_n: np.ndarray   # (B, N) contact force N_p of each control volume
    top_tension_n: np.ndarray    # (B,) the top force of the march
    hook_load_n: np.ndarray      # (B,) top tension + block weight (-inf: locked up)
    torque_n_m: np.ndarray | None = None        # (B, N) node torque, positive in the sense of rotation
    surface_torque_n_m: np.ndarray | None = None  # (B,) the torque at the top (NaN: locked up)

    @property
    def locked_up(self) -> np.ndarray:
        """(B,) bool: the load case locked up (helical contact; its required push grows without bound)."""
        return locked_up(self.top_tension_n)


def torque_march(inc_n_m: np.ndarray, bit_n_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Element torques (B, N-1) and top torque (B,) of the march `Q_{p-1/2} = Q_{p+1/2} + dQ_p` from the bit
    torque `bit_n_m` (B,), with the node increments `inc_n_m` (B, N) (the bit's and the top's half cells
    included, as the tension march's)."""
    below = np.cumsum(inc_n_m[:, ::-1], axis=1)[:, ::-1]  # below[:, p] = sum of the increments of nodes >= p
    return bit_n_m[:, None] + below[:, 1:], bit_n_m + below[:, 0]


def load_cases(case: Case, grid: Grid, modes: Sequence[str], mu: np.ndarray | None = None,
               motions: Sequence[tuple[float, float]] | None = None) -> LoadCases:
    """March `modes` (B,) on `grid`, tension and torque; `mu` (B, N) or (N,) the friction factor per node (None:
    the case's, `case_friction`); `motions` (B,) (v m/s, omega rad/s) per row in place of the
    case's (`motion`)."""
    modes = check_modes(modes)
    n = grid.n_nodes
    mu_n = case_friction(case, grid, modes) if mu is None else np.asarray(mu, dtype=float)
    mu_b = np.array(np.broadcast_to(mu_n, (len(modes), n)), dtype=float)
    r_c = contact_radius_per_node_m(case, grid)
    moves = [motion(case, m) for m in modes] if motions is None else list(motions)
    split = [friction_split(m, v, om, r_c) for m, (v, om) in zip(modes, moves)]
    axial = np.stack([a for a, _ in split])
    tangential = np.stack([t for _, t in split])
    signed = mu_b * axial
    wob = np.array([bit_wob_n(case, m) for m in modes])
    sign = case.friction.sign
    hel = helical_contact(case, grid)  # None unless friction.buckling_contact = "helical"
    te, top = march(grid, signed, wob, sign, helical=hel)
    tn = node_tension(te)
    with np.errstate(invalid="ignore"):  # a locked-up row's -inf tensions give NaN contact forces above the lockup
        normal = contact_force(tn, grid.ka_cell, grid.kp_cell, grid.lateral_weight_n, sign)
        if hel is not None:
            normal = normal + helical_term(tn, hel.critical_n, hel.per_n2)
        qe, q_top = torque_march(mu_b * tangential * normal * r_c, np.array([bit_torque_n_m(case, m) for m in modes]))
    q_top = np.where(locked_up(top), np.nan, q_top)
    return LoadCases(modes=modes, md_m=grid.s_m, mu=mu_b, tension_n=tn, normal_force_n=normal, top_tension_n=top,
                     hook_load_n=top + case.drilling.block_weight_n, torque_n_m=node_tension(qe),
                     surface_torque_n_m=q_top)


def check_bit_depth(case: Case, bit_depth_m: float) -> None:
    """InputError unless the string can be tripped to `bit_depth_m`: one node spacing to TD."""
    td = case.length_m
    if not (case.numerics.node_spacing_m <= bit_depth_m <= td + 1e-9):
        raise InputError(f"bit depth {bit_depth_m:g} m is outside the well: give depths from "
                         f"numerics.node_spacing_m ({case.numerics.node_spacing_m:g} m) to TD ({td:g} m)")


def trip(case: Case, bit_depth_m: float) -> Case:
    """The case with its string tripped to `bit_depth_m` (engineering.md §13): the lower string sections keep
    their lengths and the top section absorbs the change (when it is used up, the cut goes on from the top of
    the next). The hole and trajectory stay (the hole below the bit holds no node); the tools are taken off."""
    check_bit_depth(case, bit_depth_m)
    td = case.length_m
    if abs(bit_depth_m - td) <= 1e-9:
        return dataclasses.replace(case, tools=Tools(start_s=case.tools.start_s))  # the window stays valid
    lengths = [bottom - top for top, bottom, _ in case.string.boundaries_m(td)]
    cut = td - bit_depth_m
    secs = list(case.string.sections)
    while cut > 0:
        if lengths[0] > cut:
            lengths[0] -= cut
            cut = 0.0
        else:
            cut -= lengths.pop(0)
            secs.pop(0)
    new = [dataclasses.replace(sec, length_m=ln) for sec, ln in zip(secs[:-1], lengths[:-1])]
    new.append(dataclasses.replace(secs[-1], length_m=None))  # the last fills to the new TD
    well = case.well
    changes: dict = {"td_m": float(bit_depth_m)}
    if well.profile == "build" and well.kickoff_m >= bit_depth_m:  # the bit above the kick-off: vertical hole
        changes.update(profile="survey", survey=Survey((0.0, float(bit_depth_m)), (0.0, 0.0),
                                                       (well.azimuth_rad, well.azimuth_rad), source="vertical"))
    return dataclasses.replace(case, well=dataclasses.replace(well, **changes), string=DrillString(tuple(new)),
                               tools=Tools(start_s=case.tools.start_s))


ONSET_REL_TOL = 1e-9
"""Relative tolerance on the WOB of `helical_onset`: far below any load of interest, far above round-off."""


def helical_onset(case: Case, grid: Grid, mu: np.ndarray, limits: BucklingLimits | None = None,
                  rel_tol: float = ONSET_REL_TOL, points: int = 16) -> tuple[float, float, float]:
    """Slacking off on bottom (the sliding load case, friction `mu` (N,) uphole) with a growing WOB: the
    smallest WOB at which the compression first reaches F_h at some node, found by a bracketed search that
    marches `points` WOBs of the bracket in one batch per step (a bisection with `points` + 1 parts).
    Returns (wob_n, hook_load_n, max F/F_h at that WOB): 0 WOB when the string is helical already off bottom."""
    lim = buckling_limits(case, grid) if limits is None else limits
    mu = np.asarray(mu, dtype=float)
    sign = case.friction.sign

    def ratio(wobs):
        wobs = np.atleast_1d(np.asarray(wobs, dtype=float))
        te, top = march(grid, np.broadcast_to(mu, (wobs.size, grid.n_nodes)), wobs, sign)
        return np.max(-node_tension(te) / lim.helical_critical_n, axis=1), top

    r0, top0 = ratio(0.0)
    if r0[0] >= 1.0:
        return 0.0, float(top0[0] + case.drilling.block_weight_n), float(r0[0])
    lo, hi = 0.0, 1.5 * float(lim.helical_critical_n[-1]) + 1.0
    r_hi, top_hi = ratio(hi)
    while r_hi[0] < 1.0:
        lo, hi = hi, 2.0 * hi
        r_hi, top_hi = ratio(hi)
        if hi > 1e12:
            raise InputError("no WOB up to 1e12 N buckles the string helically; check the string and hole")
    best = (hi, float(top_hi[0]), float(r_hi[0]))
    while hi - lo > rel_tol * max(hi, 1.0):
        w = np.linspace(lo, hi, points + 2)[1:-1]
        r, top = ratio(w)
        above = np.flatnonzero(r >= 1.0)
        if above.size:
            k = int(above[0])
            hi, best = float(w[k]), (float(w[k]), float(top[k]), float(r[k]))
            lo = float(w[k - 1]) if k else lo
        else:
            lo = float(w[-1])
    wob, top, r = best
    return wob, top + case.drilling.block_weight_n, r


@dataclass(frozen=True)
class HookLoadTable:
    """Hook loads against bit depth, one row per (bit depth, mode, friction factor); profiles padded with NaN
    (states with -1) to the deepest grid's N nodes. `buckling`: SUMMARY_KEYS and TORSION_KEYS -> (R,) each row's
    limit summary (`numerics.buckling.summarise`, `numerics.torsion.summarise_torsion`). `onset`: the surface
    weight to helical buckling (`helical_onset`), keys
    friction, bit_depth_m, wob_n, hook_load_n, max_compression_ratio -> (K,) (empty unless asked for)."""

    mode: list[str]              # (R,)
    friction: np.ndarray         # (R,) the friction factor given (NaN: the case's own, per hole section)
    bit_depth_m: np.ndarray      # (R,)
    hook_load_n: np.ndarray      # (R,)
    top_tension_n: np.ndarray    # (R,)
    md_m: np.ndarray             # (R, N)
    tension_n: np.ndarray        # (R, N)
    normal_force_n_per_m: np.ndarray  # (R, N) contact force per length
    sinusoidal_critical_n: np.ndarray | None = None  # (R, N)
    helical_critical_n: np.ndarray | None = None     # (R, N)
    yield_force_n: np.ndarray | None = None          # (R, N)
    buckling_state: np.ndarray | None = None         # (R, N) int8, STATES index (-1: no node)
    buckling: dict[str, np.ndarray] = field(default_factory=dict)
    onset: dict[str, np.ndarray] = field(default_factory=dict)
    surface_torque_n_m: np.ndarray | None = None   # (R,) torque at the top (engineering.md §17; NaN: locked up)
    torque_n_m: np.ndarray | None = None           # (R, N) node torque
    torque_limit_n_m: float | None = None          # drilling.top_drive_torque_limit_n_m (None: not given)

    def rows(self) -> list[dict]:
        """One dict per row (SI); `surface_torque_n_m` None where locked up, `over_torque_limit` None without a
        top-drive limit."""
        q = np.full(len(self.mode), np.nan) if self.surface_torque_n_m is None else self.surface_torque_n_m
        lim = self.torque_limit_n_m
        out = [{"mode": m, "friction": None if np.isnan(f) else float(f), "bit_depth_m": float(d),
                "hook_load_n": float(h), "surface_torque_n_m": None if np.isnan(t) else float(t),
                "over_torque_limit": None if lim is None or np.isnan(t) else bool(t > lim)}
               for m, f, d, h, t in zip(self.mode, self.friction, self.bit_depth_m, self.hook_load_n, q)]
        for i, row in enumerate(out):
            for k in LIMIT_KEYS:
                if k in self.buckling:
                    v = self.buckling[k][i]
                    row[k] = bool(v) if k in LIMIT_BOOL_KEYS else (None if np.isnan(v) else float(v))
        return out

    def onset_rows(self) -> list[dict]:
        """The surface-weight-to-helical points, one dict each (SI)."""
        o = self.onset
        return [{"friction": None if np.isnan(o["friction"][k]) else float(o["friction"][k]),
                 **{key: float(o[key][k]) for key in ("bit_depth_m", "wob_n", "hook_load_n",
                                                       "max_compression_ratio")}}
                for k in range(len(o.get("bit_depth_m", [])))]


def limit_flags(row: dict) -> list[str]:
    """The limits a `HookLoadTable.rows()` row exceeds (engineering.md §14, §17.5): YIELD (axial or von Mises),
    MAKE-UP (a joint's make-up torque), TOP-DRIVE (the top drive's torque limit); [] when none."""
    vm = row.get("max_von_mises_ratio")
    return [name for name, on in (("YIELD", row.get("yielded") or (vm is not None and vm > 1.0)),
                                  ("MAKE-UP", row.get("make_up_torque_exceeded")),
                                  ("TOP-DRIVE", row.get("over_torque_limit"))) if on]


def hook_load_table(case: Case, modes: Sequence[str] = DEFAULT_MODES, frictions: Sequence[float | None] = (None,),
                    bit_depths_m: Sequence[float] | None = None, progress=None,
                    onset: bool = False) -> HookLoadTable:
    """The load cases `modes` x `frictions` (None: the case's per-section coefficients; a number: that friction
    factor everywhere) at each of `bit_depths_m` (None: TD), the string tripped to each depth (`trip`), with
    each row's torque profile, buckling state and summary; with `onset`, also the surface weight to helical
    buckling of each depth and friction (`helical_onset`). `progress(done, total)` is called after each depth."""
    modes = check_modes(modes)
    depths = [case.length_m] if bit_depths_m is None else [float(d) for d in bit_depths_m]
    for f in frictions:
        if f is not None and not (f >= 0):
            raise InputError(f"friction factor {f:g} must be >= 0")
    for depth in depths:  # all refused before any is computed
        check_bit_depth(case, depth)
    out: dict[str, list] = {k: [] for k in ("mode", "friction", "depth", "hook", "top", "md", "t", "fn", "fs",
                                             "fh", "fy", "state", "q", "q_top")}
    bk: dict[str, list] = {k: [] for k in LIMIT_KEYS}
    on: dict[str, list] = {k: [] for k in ("friction", "bit_depth_m", "wob_n", "hook_load_n",
                                           "max_compression_ratio")}
    for k, depth in enumerate(depths):
        _append_depth(trip(case, depth), depth, modes, frictions, out, bk, on if onset else None)
        if progress is not None:
            progress(k + 1, len(depths))
    width = max(a.size for a in out["md"])

    def pad(arrs, fill=np.nan, dtype=float):
        return pad_ragged(arrs, width, fill, dtype)

    return HookLoadTable(mode=out["mode"], friction=np.array(out["friction"]), bit_depth_m=np.array(out["depth"]),
                         hook_load_n=np.array(out["hook"]), top_tension_n=np.array(out["top"]), md_m=pad(out["md"]),
                         tension_n=pad(out["t"]), normal_force_n_per_m=pad(out["fn"]),
                         sinusoidal_critical_n=pad(out["fs"]), helical_critical_n=pad(out["fh"]),
                         yield_force_n=pad(out["fy"]), buckling_state=pad(out["state"], -1, np.int8),
                         buckling={k: np.array(v, dtype=bool if k in LIMIT_BOOL_KEYS else float)
                                   for k, v in bk.items()},
                         onset={k: np.array(v, dtype=float) for k, v in on.items()} if onset else {},
                         surface_torque_n_m=np.array(out["q_top"]), torque_n_m=pad(out["q"]),
                         torque_limit_n_m=case.drilling.top_drive_torque_limit_n_m)


def _append_depth(c: Case, depth: float, modes, frictions, out: dict, bk: dict, on: dict | None) -> None:
    """Append the rows of one bit depth (the case `c` tripped to it) to `hook_load_table`'s columns: `out` the
    per-row profiles and loads, `bk` the buckling and torsion summaries, `on` (None: not asked) the helical onset
    per friction."""
    grid = discretise(c)
    lim = buckling_limits(c, grid)
    combos = [(m, f) for f in frictions for m in modes]
    case_mu = dict(zip(modes, case_friction(c, grid, modes)))
    mu = np.stack([case_mu[m] if f is None else np.full(grid.n_nodes, float(f)) for m, f in combos])
    lc = load_cases(c, grid, [m for m, _ in combos], mu)
    states = buckling_state(lc.tension_n, lim)
    summ = summarise(lc.tension_n, lim, states=states)
    tors = summarise_torsion(lc.tension_n, lc.torque_n_m, torsion_limits(c, grid))
    for key in SUMMARY_KEYS:
        bk[key].extend(np.asarray(getattr(summ, key)).tolist())
    for key in TORSION_KEYS:
        bk[key].extend(np.asarray(getattr(tors, key)).tolist())
    if on is not None:
        dyn = node_friction(c, grid).mu_d
        for f in frictions:
            own = dyn if f is None else np.full(grid.n_nodes, float(f))
            wob, hook, r = helical_onset(c, grid, own, lim)
            for key, v in zip(on, (np.nan if f is None else float(f), depth, wob, hook, r)):
                on[key].append(v)
    for i, (m, f) in enumerate(combos):
        for key, v in (("fs", lim.sinusoidal_critical_n), ("fh", lim.helical_critical_n),
                       ("fy", lim.yield_force_n), ("state", states[i]), ("mode", m),
                       ("friction", np.nan if f is None else float(f)), ("depth", depth),
                       ("hook", lc.hook_load_n[i]), ("top", lc.top_tension_n[i]), ("md", grid.s_m),
                       ("t", lc.tension_n[i]), ("q", lc.torque_n_m[i]), ("q_top", lc.surface_torque_n_m[i]),
                       ("fn", lc.normal_force_n[i] / grid.cell_m)):
            out[key].append(v)


def parse_depths(text: str) -> list[float]:
    """`START:STOP:STEP` (m, STOP included when on the step) -> bit depths; InputError naming the form."""
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise InputError(f"--depths {text!r}: expected START:STOP:STEP in m, e.g. 500:3000:100") from None
    if not (step > 0 and stop >= start):
        raise InputError(f"--depths {text!r}: expected START:STOP:STEP with STEP > 0 and STOP >= START "
                         "(e.g. 500:3000:100)")
    n = int(np.floor((stop - start) / step + 1e-9)) + 1
    return [start + i * step for i in range(n)]
