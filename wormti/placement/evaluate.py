"""The objective of shaker placement: a batch of layouts -> (-delta WOB, constraint slacks), one engine batch.

With rotation (engineering.md §18: a `[rotation]` table in the base case) every layout runs turning, and so does the
tools-off baseline (`numerics.batch.tools_off`, turning as the case turns); with the rocking amplitude as a variable,
the baseline is the base case's own (at the start amplitude), so delta WOB is the gain over the base case without
tools: the tools' and the amplitude's change together."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..numerics.batch import tools_off
from .journal import Journal
from .problem import Problem

ROUND_OFF_M = 1e-6
"""Positions this close outside their bounds are simulated on the bound (optimiser round-off)."""


class Evaluator:
    """Batched objective: points (m, n_vars) -> (-delta_wob (m,), constraint slacks (m, k): `Limits.nonlinear`'s),
    one engine batch per call.

    With a `journal`, calls it holds are replayed (no engine run) and new ones are appended to it.
    """

    def __init__(self, prob: Problem, engine: str = "taichi", arch: str = "cpu", threads: int | None = None,
                 on_call=None, journal: Journal | None = None):
        self.prob, self.engine, self.arch, self.threads = prob, engine, arch, threads
        self.on_call = on_call  # on_call(calls, points_evaluated, best delta_wob so far (N)) after each batch
        self.journal = journal
        self.records: list[dict[str, Any]] = []   # every evaluated point
        self.calls = 0
        self.replayed = 0                          # calls answered from the journal
        self.seconds = 0.0
        self._baseline_mean: float | None = None

    def _simulate(self, X: np.ndarray) -> dict[str, Any]:
        """One engine batch: the points' wob_mean_n, max_tension_n, max_fluctuation_n (lists, N), with the
        tools-off baseline's mean WOB on the first call."""
        import time

        from ..numerics.batch import build_batch
        from ..numerics.outputs import reduce_outputs, reduce_rotation
        from ..simulate import run_raw

        # a step to a bound may overshoot it by round-off (1e-13 m), enough for the case to refuse the layout
        lo, hi = self.prob.variable_bounds()
        near = (X > lo - ROUND_OFF_M) & (X < hi + ROUND_OFF_M)
        cases = [self.prob.case_at(x) for x in np.where(near, np.clip(X, lo, hi), X)]
        need_base = self._baseline_mean is None
        if need_base:
            cases.append(tools_off(self.prob.case))
        t0 = time.perf_counter()
        batch = build_batch(cases, [False] * len(X) + [True] * need_base)
        raw = run_raw(batch, self.engine, self.arch, self.threads)
        self.seconds += time.perf_counter() - t0
        red = reduce_outputs(raw, np.arange(len(cases)))
        m = len(X)
        rot = {} if raw.rotation is None else reduce_rotation(raw.rotation, raw.n_eval)
        turning = {k: rot[k][:m].tolist() for k in ("surface_torque_max_n_m", "toolface_excursion_deg") if k in rot}
        return {**turning,"x": X.tolist(), "wob_mean_n": red["wob_mean_n"][:m].tolist(),
                # the window's maximum (engineering.md §15): the first slip transient does not converge with h
                "max_tension_n": red["max_tension_string_eval_n"][:m].tolist(),
                "max_fluctuation_n": red["max_tension_fluctuation_n"][:m].tolist(),
                "wob_drift_n": red["wob_drift_n"][:m].tolist(), "steady": red["steady"][:m].tolist(),
                "baseline_wob_mean_n": float(red["wob_mean_n"][-1]) if need_base else None}

    def __call__(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        rec = self.journal.replay(self.calls, X) if self.journal is not None else None
        if rec is None:
            rec = self._simulate(X)
            if self.journal is not None:
                self.journal.append(rec)
        else:
            self.replayed += 1
        if self._baseline_mean is None:
            self._baseline_mean = float(rec["baseline_wob_mean_n"])
        wob = np.asarray(rec["wob_mean_n"], dtype=float)
        delta = wob - self._baseline_mean
        nan = [float("nan")] * len(X)  # a journal written before the steady check: not recorded
        G = np.column_stack([limit - np.asarray(rec[out], dtype=float) for _, out, limit in self.prob.limits.nonlinear])
        drift, steady = rec.get("wob_drift_n", nan), rec.get("steady", nan)
        outputs = ("max_tension_n", "max_fluctuation_n", "surface_torque_max_n_m", "toolface_excursion_deg")
        for k, x in enumerate(X):
            self.records.append({"call": self.calls, "x": x.copy(), "delta_wob_n": float(delta[k]),
                                 "wob_mean_n": float(wob[k]), **{o: float(rec.get(o, nan)[k]) for o in outputs},
                                 "wob_drift_n": float(drift[k]), "steady": float(steady[k])})
        self.calls += 1
        if self.on_call is not None:
            self.on_call(self.calls, len(self.records), max(r["delta_wob_n"] for r in self.records))
        return -delta, G

    @property
    def baseline_wob_mean_n(self) -> float:
        return float("nan") if self._baseline_mean is None else self._baseline_mean
