"""Torque and drag against measured hook loads (engineering.md §13): the store of a hook-load table, and the
calibration of the friction factor per load case by least squares on measured points.

Calibration: for each mode with friction (pickup, slackoff, sliding) find `mu` (or `mu_cased`, `mu_open` with
`per_hole_kind`) minimising `sum (hook_model(md_i; mu) - hook_measured_i)^2` over that mode's points, each
model value the load-case march with the string tripped to the point's bit depth. Rotating off bottom has no
axial friction: its points get residuals only (they check the string's buoyed weight and the block weight).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..io.measured import Measured
from ..io.tdstore import TDStore
from ..model.case import Case
from ..numerics.discretise import discretise, node_friction
from ..numerics.loadcases import HookLoadTable, check_bit_depth, load_cases, trip

FRICTION_MODES = ("pickup", "slackoff", "sliding")
"""Modes whose hook load depends on friction (rotating off bottom does not)."""


def td_store(table: HookLoadTable, attrs: dict[str, Any], measured: Measured | None = None,
             labels: Sequence[str] | None = None, residual_n: np.ndarray | None = None) -> TDStore:
    """A `TDStore` of `table` (and the measured points, with their residuals after a calibration)."""
    data = {"friction": table.friction, "bit_depth_m": table.bit_depth_m, "hook_load_n": table.hook_load_n,
            "top_tension_n": table.top_tension_n, "md_m": table.md_m, "tension_n": table.tension_n,
            "normal_force_n_per_m": table.normal_force_n_per_m}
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
        strings["measured_mode"] = list(measured.mode)
    return TDStore(data, strings, dict(attrs))


@dataclass(frozen=True)
class Calibration:
    """Fitted friction factors and the fit's quality. `friction[mode]`: {"all": mu} or {"cased": .., "open": ..}
    (None for rotating); `std_error[mode]` alike (from the Jacobian at the optimum); residuals (P,) in N,
    model minus measured, in the order of the measured points."""

    friction: dict[str, dict[str, float] | None]
    std_error: dict[str, dict[str, float] | None]
    modelled_n: np.ndarray
    residual_n: np.ndarray
    rms_n: dict[str, float]
    rms_total_n: float
    per_hole_kind: bool
    points: dict[str, int] = field(default_factory=dict)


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


DIFF_STEP = 1e-6
"""Forward-difference step of the friction factor for the Jacobian: far above the march's round-off (1e-15
relative to loads of 1e5 N gives 1e-10 N against a change of ~1e-1 N), far below any friction of interest."""


def calibrate(case: Case, measured: Measured, per_hole_kind: bool = False) -> Calibration:
    """Least-squares friction factor per mode of `measured` (scipy.optimize.least_squares, bounds 0..2)."""
    from scipy.optimize import least_squares

    if measured.md_m.size == 0:
        raise InputError("calibration: no measured points")
    if per_hole_kind:
        kinds = {h.cased for _, _, h in case.well.hole_bounds_m()}
        if kinds != {True, False}:
            raise InputError("--per-hole-kind needs both cased and open hole in [[well.hole]] (cased = true on the "
                             "cased sections); without them fit one friction factor per mode")
    for d in measured.md_m:
        check_bit_depth(case, float(d))
    depths: dict[float, _Depth] = {}
    for d in np.unique(measured.md_m):
        depths[float(d)] = _Depth(case, float(d))
    modes = np.array(measured.mode)
    modelled = np.full(measured.md_m.size, np.nan)
    friction: dict[str, dict[str, float] | None] = {}
    std: dict[str, dict[str, float] | None] = {}
    rms: dict[str, float] = {}
    points: dict[str, int] = {}
    for mode in dict.fromkeys(measured.mode):
        sel = np.flatnonzero(modes == mode)
        md = measured.md_m[sel]
        meas = measured.hook_load_n[sel]
        points[mode] = int(sel.size)
        uniq = sorted(set(md.tolist()))

        def model(xs, mode=mode, uniq=uniq, md=md):
            """Hook loads (K, points) for K parameter vectors: every depth marched once for all K."""
            xs = np.atleast_2d(np.asarray(xs, dtype=float))
            mc, mo = (xs[:, 0], xs[:, 1]) if per_hole_kind else (xs[:, 0], xs[:, 0])
            at = {d: depths[d].hooks(mode, mc, mo) for d in uniq}
            return np.stack([at[d] for d in md.tolist()], axis=1)

        if mode not in FRICTION_MODES:
            modelled[sel] = model([0.0, 0.0])[0]
            friction[mode] = std[mode] = None
        else:
            k = 2 if per_hole_kind else 1
            cache: dict = {}

            def value_and_jac(x, model=model, meas=meas, k=k, cache=cache):
                """Residuals (kN) at x and their forward-difference Jacobian, from one batched march."""
                key = tuple(x)
                if key not in cache:
                    cache.clear()
                    xs = np.vstack([x, x + DIFF_STEP * np.eye(k)])
                    h = model(xs) / 1e3
                    cache[key] = (h[0] - meas / 1e3, ((h[1:] - h[0]) / DIFF_STEP).T)
                return cache[key]

            fit = least_squares(lambda x, f=value_and_jac: f(x)[0], x0=np.full(k, 0.25),
                                jac=lambda x, f=value_and_jac: f(x)[1], bounds=(0.0, 2.0), x_scale=0.1,
                                xtol=1e-7, ftol=1e-10)
            modelled[sel] = model(fit.x)[0]
            resid = modelled[sel] - meas
            dof = max(sel.size - k, 1)
            jac = value_and_jac(fit.x)[1] * 1e3
            try:
                cov = np.linalg.inv(jac.T @ jac) * float(resid @ resid) / dof
                se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
            except np.linalg.LinAlgError:
                se = np.full(k, np.nan)
            names = ("cased", "open") if per_hole_kind else ("all",)
            friction[mode] = {n: float(v) for n, v in zip(names, fit.x)}
            std[mode] = {n: float(v) for n, v in zip(names, se)}
        r = modelled[sel] - meas
        rms[mode] = float(math.sqrt(np.mean(r**2)))
    residual = modelled - measured.hook_load_n
    return Calibration(friction=friction, std_error=std, modelled_n=modelled, residual_n=residual, rms_n=rms,
                       rms_total_n=float(math.sqrt(np.mean(residual**2))), per_hole_kind=per_hole_kind,
                       points=points)


WRITE_BACK_ORDER = ("sliding", "slackoff", "pickup")
"""The mode whose fitted friction a calibrated case takes as its dynamic coefficient: the dynamics slide the
string down, so slack-off (or sliding) first."""


def calibrated_raw(res: dict[str, Any], cal: Calibration) -> tuple[dict[str, Any], str]:
    """The resolved case dict with the fitted friction written in (`[friction].dynamic`, or each hole section's
    `friction_dynamic` by kind), and the mode it came from. A static coefficient below the new dynamic one is
    raised to it (dynamic <= static)."""
    mode = next((m for m in WRITE_BACK_ORDER if cal.friction.get(m)), None)
    if mode is None:
        raise InputError("calibration: no pickup, slackoff or sliding points, so no friction factor to write back")
    fit = cal.friction[mode]
    assert fit is not None
    out = copy.deepcopy(res)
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
