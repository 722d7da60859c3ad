"""Torque and drag against measured hook loads (engineering.md §13): the store of a hook-load table, and the
calibration of the friction factor per load case by least squares on measured points.

Calibration: for each mode with friction (pickup, slackoff, sliding) find `mu` (or `mu_cased`, `mu_open` with
`per_hole_kind`) minimising `sum (hook_model(md_i; mu) - hook_measured_i)^2` over that mode's points, each
model value the load-case march with the string tripped to the point's bit depth. Rotating off bottom has no
axial friction: its points get residuals only (they check the string's buoyed weight and the block weight).

From torque (engineering.md §17.6): the measured surface torques of the rotating modes fit one rotating
friction factor (or one per hole kind) the same way, each model torque the march of the point's mode at its
bit depth and rotary speed; the other rotating modes' hook loads are then modelled at that factor.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..errors import InputError
from ..io.files import atomic_path
from ..io.measured import Measured
from ..io.tdstore import TDStore, write_td
from ..model.case import Case
from ..model.casefile import build_case, case_hash, resolve, resolved_toml
from ..numerics.discretise import discretise, node_friction
from ..numerics.loadcases import (
    DEFAULT_MODES,
    ROTATING,
    RPM_TO_RAD_S,
    HookLoadTable,
    check_bit_depth,
    hook_load_table,
    load_cases,
    motion,
    trip,
)
from ..numerics.ragged import pad_ragged
from ..units import display_unit

FRICTION_MODES = ("pickup", "slackoff", "sliding")
"""Modes whose hook load depends on friction (rotating off bottom does not)."""


def td_store(table: HookLoadTable, attrs: dict[str, Any], measured: Measured | None = None,
             labels: Sequence[str] | None = None, residual_n: np.ndarray | None = None,
             torque_residual_n_m: np.ndarray | None = None) -> TDStore:
    """A `TDStore` of `table` (and the measured points, torques included, with their residuals after a
    calibration)."""
    data = {"friction": table.friction, "bit_depth_m": table.bit_depth_m, "hook_load_n": table.hook_load_n,
            "top_tension_n": table.top_tension_n, "md_m": table.md_m, "tension_n": table.tension_n,
            "normal_force_n_per_m": table.normal_force_n_per_m}
    if table.torque_n_m is not None:
        data.update({"surface_torque_n_m": table.surface_torque_n_m, "torque_n_m": table.torque_n_m})
    if table.buckling_state is not None:
        data.update({"sinusoidal_critical_n": table.sinusoidal_critical_n,
                     "helical_critical_n": table.helical_critical_n, "yield_force_n": table.yield_force_n,
                     "buckling_state": table.buckling_state})
    data.update({k: v for k, v in table.buckling.items()})
    data.update({f"onset_{k}": v for k, v in table.onset.items()})
    strings = {"mode": list(table.mode), "label": list(labels) if labels is not None else [""] * len(table.mode)}
    if measured is not None:
        data["measured_md_m"] = measured.md_m
        data["measured_hook_load_n"] = measured.hook_load_n
        if residual_n is not None:
            data["measured_residual_n"] = residual_n
        if measured.surface_torque_n_m is not None:
            data["measured_surface_torque_n_m"] = measured.surface_torque_n_m
            if torque_residual_n_m is not None:
                data["measured_torque_residual_n_m"] = torque_residual_n_m
        strings["measured_mode"] = list(measured.mode)
    return TDStore(data, strings, dict(attrs))


@dataclass(frozen=True)
class Calibration:
    """Fitted friction factors and the fit's quality. `friction[mode]`: {"all": mu} or {"cased": .., "open": ..}
    (None for rotating); `std_error[mode]` alike (from the Jacobian at the optimum); residuals (P,) in N,
    model minus measured, in the order of the measured points. From torque (None without measured torques):
    `torque_friction` {"all": mu} or {"cased", "open"}, the rotating friction factor, its `torque_std_error`,
    the model's torques and residuals (P,) in N m (NaN at the points without a torque), their RMS."""

    friction: dict[str, dict[str, float] | None]
    std_error: dict[str, dict[str, float] | None]
    modelled_n: np.ndarray
    residual_n: np.ndarray
    rms_n: dict[str, float]
    rms_total_n: float
    per_hole_kind: bool
    points: dict[str, int] = field(default_factory=dict)
    torque_friction: dict[str, float] | None = None
    torque_std_error: dict[str, float] | None = None
    modelled_torque_n_m: np.ndarray | None = None
    torque_residual_n_m: np.ndarray | None = None
    torque_rms_n_m: float | None = None
    torque_points: int = 0


class _Depth:
    """One bit depth's tripped case, grid and cased fraction per node (built once, marched many times)."""

    def __init__(self, case: Case, depth: float):
        self.case = trip(case, depth)
        self.grid = discretise(self.case)
        self.cased = node_friction(self.case, self.grid).cased

    def hooks(self, mode: str, mu_cased: np.ndarray, mu_open: np.ndarray) -> np.ndarray:
        """Hook loads (K,) of `mode` for K pairs of friction factors, in one batched march."""
        mu = self.cased[None, :] * mu_cased[:, None] + (1.0 - self.cased[None, :]) * mu_open[:, None]
        return load_cases(self.case, self.grid, (mode,) * mu.shape[0], mu).hook_load_n

    def turning_hook(self, mode: str, omega: float, mu: tuple[float, float] | None) -> float:
        """The hook load of rotating `mode` turning at `omega` (rad/s), friction factors (cased, open) `mu`
        (None: the case's own)."""
        nodes = None if mu is None else self.cased * mu[0] + (1.0 - self.cased) * mu[1]
        move = [(motion(self.case, mode)[0], omega)]
        return float(load_cases(self.case, self.grid, (mode,), nodes, move).hook_load_n[0])

    def torques(self, modes: Sequence[str], omegas: Sequence[float], mu_cased: np.ndarray,
                mu_open: np.ndarray) -> np.ndarray:
        """Surface torques (K, P) of P points (their modes, rotations in rad/s) for K pairs of friction factors,
        in one batched march."""
        mu = self.cased[None, :] * mu_cased[:, None] + (1.0 - self.cased[None, :]) * mu_open[:, None]
        k, p = mu.shape[0], len(modes)
        moves = [(motion(self.case, m)[0], om) for m, om in zip(modes, omegas)] * k
        rows = np.repeat(mu, p, axis=0)  # row k * P + i: parameter vector k, point i
        return load_cases(self.case, self.grid, list(modes) * k, rows, moves).surface_torque_n_m.reshape(k, p)


DIFF_STEP = 1e-6
"""Forward-difference step of the friction factor for the Jacobian: far above the march's round-off (1e-15
relative to loads of 1e5 N gives 1e-10 N against a change of ~1e-1 N), far below any friction of interest."""


def _check_points(case: Case, measured: Measured, per_hole_kind: bool) -> None:
    if measured.md_m.size == 0:
        raise InputError("calibration: no measured points")
    if per_hole_kind:
        kinds = {h.cased for _, _, h in case.well.hole_bounds_m()}
        if kinds != {True, False}:
            raise InputError("--per-hole-kind needs both cased and open hole in [[well.hole]] (cased = true on the "
                             "cased sections); without them fit one friction factor per mode")
    for d in measured.md_m:
        check_bit_depth(case, float(d))


def _fit(model: Callable[[np.ndarray], np.ndarray], meas: np.ndarray, k: int):
    """The k friction factors minimising `model`'s residuals against `meas` (N) -> (factors (k,), the model's hook
    loads there (P,), their standard errors (k,), from the Jacobian at the optimum; NaN where it is singular)."""
    from scipy.optimize import least_squares

    cache: dict = {}

    def value_and_jac(x):
        """Residuals (kN) at x and their forward-difference Jacobian, from one batched march."""
        key = tuple(x)
        if key not in cache:
            cache.clear()
            h = model(np.vstack([x, x + DIFF_STEP * np.eye(k)])) / 1e3
            cache[key] = (h[0] - meas / 1e3, ((h[1:] - h[0]) / DIFF_STEP).T)
        return cache[key]

    fit = least_squares(lambda x: value_and_jac(x)[0], x0=np.full(k, 0.25), jac=lambda x: value_and_jac(x)[1],
                        bounds=(0.0, 2.0), x_scale=0.1, xtol=1e-7, ftol=1e-10)
    hooks = model(fit.x)[0]
    resid = hooks - meas
    jac = value_and_jac(fit.x)[1] * 1e3
    try:
        cov = np.linalg.inv(jac.T @ jac) * float(resid @ resid) / max(meas.size - k, 1)
        se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        se = np.full(k, np.nan)
    return fit.x, hooks, se


def _omegas(case: Case, measured: Measured, sel: np.ndarray, check: bool = True) -> np.ndarray:
    """The rotation (rad/s) of the points `sel`: the row's rpm, else the case's `drilling.rpm`; `check`:
    InputError when that is none (a torque point)."""
    rpm = np.full(sel.size, np.nan) if measured.rpm is None else measured.rpm[sel]
    rpm = np.where(np.isnan(rpm), case.drilling.rpm, rpm)
    if check and np.any(rpm <= 0):
        i = int(sel[np.flatnonzero(rpm <= 0)[0]])
        raise InputError(f"measured point {i + 1} ({measured.mode[i]} at {measured.md_m[i]:g} m) has a torque but "
                         f"no rotation (drilling.rpm = {case.drilling.rpm:g}); give its rpm in an rpm column or set "
                         "drilling.rpm > 0")
    return rpm * RPM_TO_RAD_S


def _torque_fit(case: Case, measured: Measured, depths: dict[float, _Depth], names: tuple[str, ...]):
    """The rotating friction factors fitted to the measured torques -> (factors, standard errors, modelled
    torques (P,), NaN off the torque points), or None without torques."""
    sel = measured.torque_points
    if sel.size == 0:
        return None
    omegas = _omegas(case, measured, sel)
    md, modes, meas = measured.md_m[sel], [measured.mode[i] for i in sel], measured.surface_torque_n_m[sel]
    at_depth = {d: np.flatnonzero(md == d) for d in np.unique(md).tolist()}

    def model(xs):
        """Surface torques (K, torque points) for K parameter vectors: every depth marched once for all K."""
        xs = np.atleast_2d(np.asarray(xs, dtype=float))
        mc, mo = (xs[:, 0], xs[:, 1]) if len(names) == 2 else (xs[:, 0], xs[:, 0])
        out = np.empty((xs.shape[0], sel.size))
        for d, idx in at_depth.items():
            out[:, idx] = depths[d].torques([modes[i] for i in idx], omegas[idx], mc, mo)
        return out

    x, fitted, se = _fit(model, meas, len(names))
    modelled = np.full(measured.md_m.size, np.nan)
    modelled[sel] = fitted
    return {n: float(v) for n, v in zip(names, x)}, {n: float(v) for n, v in zip(names, se)}, modelled


def calibrate(case: Case, measured: Measured, per_hole_kind: bool = False) -> Calibration:
    """Least-squares friction factor per mode of `measured` (scipy.optimize.least_squares, bounds 0..2), and the
    rotating friction factor from its torques where it has them."""
    _check_points(case, measured, per_hole_kind)
    depths = {float(d): _Depth(case, float(d)) for d in np.unique(measured.md_m)}
    names = ("cased", "open") if per_hole_kind else ("all",)
    tq = _torque_fit(case, measured, depths, names)
    modes = np.array(measured.mode)
    modelled = np.full(measured.md_m.size, np.nan)
    friction: dict[str, dict[str, float] | None] = {}
    std: dict[str, dict[str, float] | None] = {}
    rms: dict[str, float] = {}
    points: dict[str, int] = {}
    for mode in dict.fromkeys(measured.mode):
        sel = np.flatnonzero(modes == mode)
        md, meas = measured.md_m[sel], measured.hook_load_n[sel]
        points[mode] = int(sel.size)

        def model(xs, mode=mode, md=md):
            """Hook loads (K, points) for K parameter vectors: every depth marched once for all K."""
            xs = np.atleast_2d(np.asarray(xs, dtype=float))
            mc, mo = (xs[:, 0], xs[:, 1]) if per_hole_kind else (xs[:, 0], xs[:, 0])
            at = {d: depths[d].hooks(mode, mc, mo) for d in sorted(set(md.tolist()))}
            return np.stack([at[d] for d in md.tolist()], axis=1)

        if mode not in FRICTION_MODES:  # turning: at the rotating factor fitted to the torques, else the case's
            mu = None if tq is None else (tq[0][names[0]], tq[0][names[-1]])
            modelled[sel] = [depths[float(d)].turning_hook(mode, om, mu)
                             for d, om in zip(md, _omegas(case, measured, sel, check=False))]
            friction[mode] = std[mode] = None
        else:
            x, modelled[sel], se = _fit(model, meas, len(names))
            friction[mode] = {n: float(v) for n, v in zip(names, x)}
            std[mode] = {n: float(v) for n, v in zip(names, se)}
        rms[mode] = float(math.sqrt(np.mean((modelled[sel] - meas)**2)))
    residual = modelled - measured.hook_load_n
    torque: dict[str, Any] = {}
    if tq is not None:
        t_res = tq[2] - measured.surface_torque_n_m
        torque = {"torque_friction": tq[0], "torque_std_error": tq[1], "modelled_torque_n_m": tq[2],
                  "torque_residual_n_m": t_res, "torque_rms_n_m": float(math.sqrt(np.nanmean(t_res**2))),
                  "torque_points": int(measured.torque_points.size)}
    return Calibration(friction=friction, std_error=std, modelled_n=modelled, residual_n=residual, rms_n=rms,
                       rms_total_n=float(math.sqrt(np.mean(residual**2))), per_hole_kind=per_hole_kind,
                       points=points, **torque)


WRITE_BACK_ORDER = ("sliding", "slackoff", "pickup")
"""The mode whose fitted friction a calibrated case takes as its dynamic coefficient: the dynamics slide the
string down, so slack-off (or sliding) first."""


def _with_rotating(raw: dict[str, Any], cal: Calibration) -> dict[str, Any]:
    """`raw` with the rotating friction fitted to the torques written in (`friction.rotating`, or each hole
    section's `friction_rotating` by kind), if there is one."""
    fit = cal.torque_friction
    if fit is None:
        return raw
    if not cal.per_hole_kind:
        raw["friction"]["rotating"] = round(fit["all"], 6)
        for h in raw["well"].get("hole", []):  # the fitted value holds everywhere
            h.pop("friction_rotating", None)
    else:
        for h in raw["well"]["hole"]:
            h["friction_rotating"] = round(fit["cased" if h["cased"] else "open"], 6)
    return raw


def calibrated_raw(res: dict[str, Any], cal: Calibration) -> tuple[dict[str, Any], str | None]:
    """The resolved case dict with the fitted friction written in (`[friction].dynamic`, or each hole section's
    `friction_dynamic` by kind; the torque fit's as `friction.rotating`, or `friction_rotating` by kind), and
    the mode the dynamic coefficient came from (None: only a torque fit). A static coefficient below the new
    dynamic one is raised to it (dynamic <= static)."""
    mode = next((m for m in WRITE_BACK_ORDER if cal.friction.get(m)), None)
    if mode is None and cal.torque_friction is None:
        raise InputError("calibration: no pickup, slackoff or sliding points and no torques, so no friction factor "
                         "to write back")
    out = _with_rotating(copy.deepcopy(res), cal)
    if mode is None:
        return out, None
    fit = cal.friction[mode]
    assert fit is not None
    fr = out["friction"]
    if not cal.per_hole_kind:
        fr["dynamic"] = round(fit["all"], 6)
        fr["static"] = max(fr["static"], fr["dynamic"])
        for h in out["well"].get("hole", []):  # the fitted value holds everywhere
            h.pop("friction_dynamic", None)
            if h.get("friction_static", math.inf) < fr["dynamic"]:
                h["friction_static"] = fr["dynamic"]
        return out, mode
    for h in out["well"]["hole"]:
        mu = round(fit["cased" if h["cased"] else "open"], 6)
        h["friction_dynamic"] = mu
        if h.get("friction_static", fr["static"]) < mu:
            h["friction_static"] = mu
    return out, mode


def td_attrs(case: Case, res: dict[str, Any]) -> dict[str, Any]:
    """The attributes of a torque-and-drag store of `case` (resolved dict `res`): its provenance and the
    constants a reader needs (block weight, the sign of the normal force)."""
    return {"case_toml": resolved_toml(res), "case_hash": case_hash(res), "wormti_version": __version__,
            "case_name": case.name, "block_weight_n": case.drilling.block_weight_n,
            "normal_force_sign": case.friction.normal_force_sign}


def _units(unit_system: str) -> tuple[tuple[str, float], tuple[str, float]]:
    """(force unit, factor), (length unit, factor) of the display unit system."""
    return display_unit("N", unit_system), display_unit("m", unit_system)


# ----------------------------------------------------------------------------- `wormti td`: hook loads


@dataclass(frozen=True)
class HookLoads:
    """The hook loads of a case by load case, friction factor and bit depth (`hook_loads`), with their store."""

    case_name: str
    block_weight_n: float
    modes: tuple[str, ...]
    frictions: tuple[float | None, ...]   # None: the case's own coefficients
    table: HookLoadTable
    store: TDStore
    onset: bool                           # the surface weight to helical buckling was searched

    def to_json(self, store: str | Path | None = None, figure: str | Path | None = None) -> dict[str, Any]:
        """The JSON object of `wormti td --json` (SI)."""
        return {"case": self.case_name, "block_weight_n": self.block_weight_n, "modes": list(self.modes),
                "frictions": list(self.frictions), "bit_depths_m": sorted(set(self.table.bit_depth_m.tolist())),
                "rows": self.table.rows(), "helical_onset": self.table.onset_rows() if self.onset else None,
                "store": None if store is None else str(store), "figure": None if figure is None else str(figure)}

    def headline(self, unit_system: str = "si") -> tuple[str, str]:
        """The summary's first line, (label, text): the case and what the hook load is."""
        (fu, ff), _ = _units(unit_system)
        return ("case", f"{self.case_name}: hook load = top tension + block weight {self.block_weight_n * ff:g} {fu} "
                        "(positive = tension); torque at surface, 0 without rotation")


def hook_loads(case: Case, res: dict[str, Any], modes: Sequence[str] = (), frictions: Sequence[float] = (),
               bit_depths_m: Sequence[float] | None = None, measured: Measured | None = None, onset: bool = False,
               output: str | Path | None = None, progress: Callable[[int, int], None] | None = None) -> HookLoads:
    """The load cases `modes` (default `DEFAULT_MODES`) x friction factors `frictions` (default: the case's own)
    at `bit_depths_m` (default: TD) of `case` (resolved dict `res`), with the measured points in the store;
    the store written to `output` (HDF5) if given. `onset`: also the surface weight to helical buckling."""
    modes = tuple(dict.fromkeys(modes)) or DEFAULT_MODES
    fr = tuple(dict.fromkeys(frictions)) or (None,)
    table = hook_load_table(case, modes, fr, bit_depths_m, progress=progress, onset=onset)
    store = td_store(table, td_attrs(case, res), measured)
    if output is not None:
        write_td(output, store)
    return HookLoads(case.name, case.drilling.block_weight_n, modes, fr, table, store, onset)


# ----------------------------------------------------------------------------- `wormti td calibrate`


@dataclass(frozen=True)
class CaseCalibration:
    """A calibration of a case against measured hook loads (`calibrate_case`): the fit, the calibrated case
    written (if any) and the store of fitted lines (if asked for); the torque fit's, where measured, in `fit`."""

    case_name: str
    source: str                          # where the measured points came from
    measured: Measured
    fit: Calibration
    calibrated_case: str | None = None   # the calibrated case file written
    written_mode: str | None = None      # the mode whose friction it took as the dynamic coefficient
    store: TDStore | None = None         # the fitted lines, measured points and residuals

    def points(self) -> list[dict[str, Any]]:
        """One dict per measured point (SI): mode, bit depth, measured and modelled hook load, residual, and
        the measured and modelled surface torque and its residual (None without a measured torque)."""
        m, c = self.measured, self.fit
        nan = np.full(m.md_m.size, np.nan)
        tq = [nan if a is None else a for a in (m.surface_torque_n_m, c.modelled_torque_n_m, c.torque_residual_n_m)]
        return [{"mode": mode, "bit_depth_m": float(d), "measured_n": float(h), "modelled_n": float(x),
                 "residual_n": float(r), **{k: None if np.isnan(v) else float(v) for k, v in zip(
                     ("measured_torque_n_m", "modelled_torque_n_m", "torque_residual_n_m"), (q, qx, qr))}}
                for mode, d, h, x, r, q, qx, qr in zip(m.mode, m.md_m, m.hook_load_n, c.modelled_n, c.residual_n,
                                                       *tq)]

    def torque_points(self) -> list[dict[str, Any]]:
        """The points of `points` with a measured torque."""
        return [p for p in self.points() if p["measured_torque_n_m"] is not None]

    def to_json(self, store: str | Path | None = None, figure: str | Path | None = None) -> dict[str, Any]:
        """The JSON object of `wormti td calibrate --json` (SI)."""
        c = self.fit
        return {"case": self.case_name, "per_hole_kind": c.per_hole_kind, "friction": c.friction,
                "std_error": c.std_error, "rms_n": c.rms_n, "rms_total_n": c.rms_total_n,
                "torque": None if c.torque_friction is None else {
                    "friction": c.torque_friction, "std_error": c.torque_std_error, "rms_n_m": c.torque_rms_n_m,
                    "points": c.torque_points, "key": "friction.rotating"}, "points": self.points(),
                "calibrated_case": self.calibrated_case, "written_mode": self.written_mode, "store": store,
                "figure": figure}

    def summary(self, unit_system: str = "si") -> list[tuple[str, str]]:
        """(label, text) lines: the case, each mode's fitted friction (+- its standard error) and RMS error, the
        RMS error over all points, and the rotating friction from torque, in the display units."""
        (fu, ff), _ = _units(unit_system)
        c = self.fit
        out = [("case", f"{self.case_name}: {self.measured.md_m.size} measured points from {self.source}")]
        for mode, fit in c.friction.items():
            rms = f"RMS {c.rms_n[mode] * ff:.2f} {fu} over {c.points[mode]} points"
            if fit is None:
                why = "no axial friction off bottom" if mode == "rotating" else (
                    "hook load at the rotating friction" + (" fitted to the torques" if c.torque_friction else ""))
                out.append((mode, f"{why}; {rms}"))
                continue
            se = c.std_error[mode]
            out.append((mode, "friction " + ", ".join(f"{k} {v:.4f} +- {se[k]:.4f}" for k, v in fit.items())
                        + f"; {rms}"))
        out.append(("RMS error", f"{c.rms_total_n * ff:.2f} {fu} (all points)"))
        if c.torque_friction is not None:
            qu, qf = display_unit("N m", unit_system)
            se = c.torque_std_error
            out.append(("torque", "rotating friction " + ", ".join(f"{k} {v:.4f} +- {se[k]:.4f}"
                                                                   for k, v in c.torque_friction.items())
                        + f"; RMS {c.torque_rms_n_m * qf:.2f} {qu} over {c.torque_points} torques"))
        return out

    def written(self) -> list[tuple[str, str]]:
        """The (label, text) line of the calibrated case written, if one was."""
        if self.calibrated_case is None:
            return []
        took = [f"{self.written_mode} friction as the dynamic coefficient"] if self.written_mode else []
        if self.fit.torque_friction is not None:
            took.append("the torque fit as friction.rotating")
        return [("calibrated", f"{self.calibrated_case}  ({'; '.join(took)})")]


def calibrate_case(case: Case, res: dict[str, Any], measured: Measured, per_hole_kind: bool = False,
                   case_output: str | Path | None = None, store_output: str | Path | None = None,
                   lines: bool = False, source: str = "") -> CaseCalibration:
    """Fit `case`'s friction factor per load case to `measured` (`calibrate`); write the calibrated case to
    `case_output` (TOML) and the fitted lines to `store_output` (HDF5) if given. `lines`: form the store of
    fitted lines even when none is written (to draw it). `source`: the measured file, named in the case."""
    cal = calibrate(case, measured, per_hole_kind)
    mode = None
    if case_output is not None:
        mode = write_calibrated(case_output, res, cal, source)
    store = fitted_store(case, res, measured, cal) if lines or store_output is not None else None
    if store_output is not None:
        write_td(store_output, store)
    return CaseCalibration(case.name, source, measured, cal, None if case_output is None else str(case_output),
                           mode, store)


def write_calibrated(path: str | Path, res: dict[str, Any], cal: Calibration, source: str = "") -> str | None:
    """Write the calibrated case (`calibrated_raw`) to `path` (TOML, atomically; checked to build first) and
    return the mode whose friction it took as the dynamic coefficient (None: only the torque fit)."""
    raw, mode = calibrated_raw(res, cal)
    build_case(resolve(raw))  # valid before it is written
    took = [f"the {mode} friction factor as the dynamic coefficient"] if mode else []
    if cal.torque_friction is not None:
        took.append("the friction factor fitted to the torques as friction.rotating")
    with atomic_path(path) as tmp:
        tmp.write_text(f"# calibrated by `wormti td calibrate` from {source}: {'; '.join(took)}\n"
                       + resolved_toml(raw))
    return mode


def fitted_store(case: Case, res: dict[str, Any], measured: Measured, cal: Calibration) -> TDStore:
    """The fitted hook-load line of every mode (the model's where the mode has no friction; a rotating mode's at
    the rotating friction fitted to the torques, with its fitted torques) at the measured depths and TD, with
    the measured points, torques and residuals, as one torque-and-drag store."""
    depths = np.unique(np.r_[measured.md_m, case.length_m])
    depths = depths[depths >= case.numerics.node_spacing_m]
    tables, labels = [], []
    tq = cal.torque_friction
    for mode, fit in cal.friction.items():
        if fit is None and tq is not None and mode in ROTATING:
            if not cal.per_hole_kind:
                t, lab = hook_load_table(case, (mode,), (tq["all"],), depths), f"fitted torque mu = {tq['all']:.3f}"
            else:
                only = dataclasses.replace(cal, friction={})  # so the case takes the torque fit only
                t = hook_load_table(build_case(resolve(calibrated_raw(res, only)[0])), (mode,), (None,), depths)
                lab = f"fitted torque cased {tq['cased']:.3f}, open {tq['open']:.3f}"
        elif fit is None:
            t, lab = hook_load_table(case, (mode,), (None,), depths), "model"
        elif not cal.per_hole_kind:
            t, lab = hook_load_table(case, (mode,), (fit["all"],), depths), f"fitted mu = {fit['all']:.3f}"
        else:
            only = dataclasses.replace(cal, friction={mode: fit}, torque_friction=None)  # this mode's friction only
            t = hook_load_table(build_case(resolve(calibrated_raw(res, only)[0])), (mode,), (None,), depths)
            lab = f"fitted cased {fit['cased']:.3f}, open {fit['open']:.3f}"
        tables.append(t)
        labels += [lab] * len(t.mode)
    return td_store(concat_tables(tables), td_attrs(case, res), measured, labels, cal.residual_n,
                    cal.torque_residual_n_m)


def _stacked(parts: Sequence[np.ndarray], width: int, fill: float = np.nan) -> np.ndarray:
    """Row blocks (R_i, N_i) stacked into one (sum R_i, width) array, each padded with `fill` past its N_i."""
    return pad_ragged(parts, width, fill, parts[0].dtype)


def concat_tables(tables: Sequence[HookLoadTable]) -> HookLoadTable:
    """The rows of several hook-load tables as one, profiles padded to the widest (NaN; states -1); the
    buckling limits only where every table has them, the summaries by the keys they share."""
    width = max(t.md_m.shape[1] for t in tables)

    def cat(get, fill=np.nan):
        parts = [get(t) for t in tables]
        return None if any(p is None for p in parts) else _stacked(parts, width, fill)

    def joined(get):
        return np.concatenate([get(t) for t in tables])

    keys = set.intersection(*(set(t.buckling) for t in tables))
    okeys = set.intersection(*(set(t.onset) for t in tables))
    return HookLoadTable(mode=[m for t in tables for m in t.mode], friction=joined(lambda t: t.friction),
                         bit_depth_m=joined(lambda t: t.bit_depth_m), hook_load_n=joined(lambda t: t.hook_load_n),
                         top_tension_n=joined(lambda t: t.top_tension_n), md_m=cat(lambda t: t.md_m),
                         tension_n=cat(lambda t: t.tension_n),
                         normal_force_n_per_m=cat(lambda t: t.normal_force_n_per_m),
                         sinusoidal_critical_n=cat(lambda t: t.sinusoidal_critical_n),
                         helical_critical_n=cat(lambda t: t.helical_critical_n),
                         yield_force_n=cat(lambda t: t.yield_force_n),
                         buckling_state=cat(lambda t: t.buckling_state, -1),
                         buckling={k: np.concatenate([t.buckling[k] for t in tables]) for k in sorted(keys)},
                         onset={k: np.concatenate([t.onset[k] for t in tables]) for k in sorted(okeys)},
                         surface_torque_n_m=None if any(t.surface_torque_n_m is None for t in tables)
                         else joined(lambda t: t.surface_torque_n_m), torque_n_m=cat(lambda t: t.torque_n_m),
                         torque_limit_n_m=tables[0].torque_limit_n_m)
