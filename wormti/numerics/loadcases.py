"""Torque-and-drag load cases on the discrete grid (engineering.md §13): hook loads against bit depth.

Each load case is the statics march of `statics.march` (model.md §5: the same `g^p`, contact force and node
tension rule as the dynamics) with the node's T&D friction factor `mu` acting against the string's motion:

- `slackoff`: moving down, friction uphole, WOB 0;
- `pickup`: moving up, friction downhole, WOB 0;
- `rotating`: off bottom, rotation takes the axial friction away: no friction, WOB 0;
- `sliding`: slack-off on bottom with `drilling.initial_wob_n` at the bit.

The friction factor of a node is its hole section's dynamic coefficient (`node_friction(...).mu_d`) unless a
value is given. The hook load is the top tension plus `drilling.block_weight_n` (positive = tension).
NumPy only; the modes and friction factors of one bit depth share one batched march.

With `friction.buckling_contact = "helical"` the march adds Mitchell's helical contact where a node's compression
reaches its helical limit (engineering.md §14); a load case that locks up has a top tension and hook load of -inf
(`LoadCases.locked_up`, `statics.locked_up`) and non-finite tensions from the lockup point up.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..model.case import Case
from ..model.drillstring import DrillString
from ..model.tools import Tools
from ..model.well import Survey
from .buckling import SUMMARY_KEYS, BucklingLimits, buckling_limits, buckling_state, summarise
from .discretise import Grid, discretise, node_friction
from .statics import contact_force, helical_contact, helical_term, locked_up, march, node_tension

MODES = ("pickup", "slackoff", "rotating", "sliding")
DEFAULT_MODES = ("pickup", "slackoff", "rotating")
DIRECTION = {"pickup": -1.0, "slackoff": 1.0, "rotating": 0.0, "sliding": 1.0}
"""Sign of the friction in the march: +1 uphole (moving down), -1 downhole (moving up), 0 none."""


def check_modes(modes: Sequence[str]) -> tuple[str, ...]:
    for m in modes:
        if m not in MODES:
            raise InputError(f"load case {m!r} is not one of {', '.join(MODES)}")
    return tuple(modes)


def bit_wob_n(case: Case, mode: str) -> float:
    """The force on the bit in `mode`: `drilling.initial_wob_n` when sliding on bottom, else 0 (off bottom)."""
    return case.drilling.initial_wob_n if mode == "sliding" else 0.0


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

    @property
    def locked_up(self) -> np.ndarray:
        """(B,) bool: the load case locked up (helical contact; its required push grows without bound)."""
        return locked_up(self.top_tension_n)


def load_cases(case: Case, grid: Grid, modes: Sequence[str], mu: np.ndarray | None = None) -> LoadCases:
    """March `modes` (B,) on `grid`; `mu` (B, N) or (N,) the friction factor per node (None: each hole
    section's dynamic coefficient)."""
    modes = check_modes(modes)
    n = grid.n_nodes
    mu_n = node_friction(case, grid).mu_d if mu is None else np.asarray(mu, dtype=float)
    mu_b = np.array(np.broadcast_to(mu_n, (len(modes), n)), dtype=float)
    signed = mu_b * np.array([DIRECTION[m] for m in modes])[:, None]
    wob = np.array([bit_wob_n(case, m) for m in modes])
    sign = case.friction.sign
    hel = helical_contact(case, grid)  # None unless friction.buckling_contact = "helical"
    te, top = march(grid, signed, wob, sign, helical=hel)
    tn = node_tension(te)
    with np.errstate(invalid="ignore"):  # a locked-up row's -inf tensions give NaN contact forces above the lockup
        normal = contact_force(tn, grid.ka_cell, grid.kp_cell, grid.lateral_weight_n, sign)
        if hel is not None:
            normal = normal + helical_term(tn, hel.critical_n, hel.per_n2)
    return LoadCases(modes=modes, md_m=grid.s_m, mu=mu_b, tension_n=tn, normal_force_n=normal, top_tension_n=top,
                     hook_load_n=top + case.drilling.block_weight_n)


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
        return dataclasses.replace(case, tools=Tools())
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
                               tools=Tools())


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
    (states with -1) to the deepest grid's N nodes. `buckling`: SUMMARY_KEYS -> (R,) each row's summary
    (`numerics.buckling.summarise`). `onset`: the surface weight to helical buckling (`helical_onset`), keys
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

    def rows(self) -> list[dict]:
        out = [{"mode": m, "friction": None if np.isnan(f) else float(f), "bit_depth_m": float(d),
                "hook_load_n": float(h)} for m, f, d, h in zip(self.mode, self.friction, self.bit_depth_m,
                                                                self.hook_load_n)]
        for i, row in enumerate(out):
            for k in SUMMARY_KEYS:
                if k in self.buckling:
                    v = self.buckling[k][i]
                    row[k] = bool(v) if k == "yielded" else (None if np.isnan(v) else float(v))
        return out

    def onset_rows(self) -> list[dict]:
        """The surface-weight-to-helical points, one dict each (SI)."""
        o = self.onset
        return [{"friction": None if np.isnan(o["friction"][k]) else float(o["friction"][k]),
                 **{key: float(o[key][k]) for key in ("bit_depth_m", "wob_n", "hook_load_n",
                                                       "max_compression_ratio")}}
                for k in range(len(o.get("bit_depth_m", [])))]


def hook_load_table(case: Case, modes: Sequence[str] = DEFAULT_MODES, frictions: Sequence[float | None] = (None,),
                    bit_depths_m: Sequence[float] | None = None, progress=None,
                    onset: bool = False) -> HookLoadTable:
    """The load cases `modes` x `frictions` (None: the case's per-section coefficients; a number: that friction
    factor everywhere) at each of `bit_depths_m` (None: TD), the string tripped to each depth (`trip`), with
    each row's buckling state and summary; with `onset`, also the surface weight to helical buckling of each
    depth and friction (`helical_onset`). `progress(done, total)` is called after each depth."""
    modes = check_modes(modes)
    depths = [case.length_m] if bit_depths_m is None else [float(d) for d in bit_depths_m]
    for f in frictions:
        if f is not None and not (f >= 0):
            raise InputError(f"friction factor {f:g} must be >= 0")
    for depth in depths:  # all refused before any is computed
        check_bit_depth(case, depth)
    out: dict[str, list] = {k: [] for k in ("mode", "friction", "depth", "hook", "top", "md", "t", "fn", "fs",
                                             "fh", "fy", "state")}
    bk: dict[str, list] = {k: [] for k in SUMMARY_KEYS}
    on: dict[str, list] = {k: [] for k in ("friction", "bit_depth_m", "wob_n", "hook_load_n",
                                           "max_compression_ratio")}
    for k, depth in enumerate(depths):
        c = trip(case, depth)
        grid = discretise(c)
        lim = buckling_limits(c, grid)
        own = node_friction(c, grid).mu_d
        combos = [(m, f) for f in frictions for m in modes]
        mu = np.stack([own if f is None else np.full(grid.n_nodes, float(f)) for _, f in combos])
        lc = load_cases(c, grid, [m for m, _ in combos], mu)
        states = buckling_state(lc.tension_n, lim)
        summ = summarise(lc.tension_n, lim, states=states)
        for key in SUMMARY_KEYS:
            bk[key].extend(np.asarray(getattr(summ, key)).tolist())
        if onset:
            for f in frictions:
                wob, hook, r = helical_onset(c, grid, own if f is None else np.full(grid.n_nodes, float(f)), lim)
                for key, v in zip(on, (np.nan if f is None else float(f), depth, wob, hook, r)):
                    on[key].append(v)
        for i, (m, f) in enumerate(combos):
            out["fs"].append(lim.sinusoidal_critical_n)
            out["fh"].append(lim.helical_critical_n)
            out["fy"].append(lim.yield_force_n)
            out["state"].append(states[i])
            out["mode"].append(m)
            out["friction"].append(np.nan if f is None else float(f))
            out["depth"].append(depth)
            out["hook"].append(lc.hook_load_n[i])
            out["top"].append(lc.top_tension_n[i])
            out["md"].append(grid.s_m)
            out["t"].append(lc.tension_n[i])
            out["fn"].append(lc.normal_force_n[i] / grid.cell_m)
        if progress is not None:
            progress(k + 1, len(depths))
    width = max(a.size for a in out["md"])

    def pad(arrs, fill=np.nan, dtype=float):
        res = np.full((len(arrs), width), fill, dtype=dtype)
        for i, a in enumerate(arrs):
            res[i, :a.size] = a
        return res

    return HookLoadTable(mode=out["mode"], friction=np.array(out["friction"]), bit_depth_m=np.array(out["depth"]),
                         hook_load_n=np.array(out["hook"]), top_tension_n=np.array(out["top"]), md_m=pad(out["md"]),
                         tension_n=pad(out["t"]), normal_force_n_per_m=pad(out["fn"]),
                         sinusoidal_critical_n=pad(out["fs"]), helical_critical_n=pad(out["fh"]),
                         yield_force_n=pad(out["fy"]), buckling_state=pad(out["state"], -1, np.int8),
                         buckling={k: np.array(v, dtype=bool if k == "yielded" else float) for k, v in bk.items()},
                         onset={k: np.array(v, dtype=float) for k, v in on.items()} if onset else {})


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
