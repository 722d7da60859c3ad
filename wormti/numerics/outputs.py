"""What an engine run returns (raw accumulators) and the per-instance reduction of spec §8. NumPy only."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

BIG = 1e300
"""Sentinel for running min/max (finite: the kernels compile with no-infs assumptions)."""
STEADY_REL, STEADY_ABS_N = 0.02, 500.0
"""An instance is steady when |wob_drift_n| <= max(STEADY_REL |wob_mean_n|, STEADY_ABS_N) (engineering.md §11)."""
STEADY_BAND = f"max({STEADY_REL * 100:g} %, {STEADY_ABS_N:g} N)"
"""The band in words, for messages and the stored variable's description."""


class UnsteadyWarning(UserWarning):
    """Means reported while the WOB still drifts over the evaluation window."""


def steady_mask(drift_n: np.ndarray, mean_n: np.ndarray) -> np.ndarray:
    """(B,) True where the WOB drift over the window is within the §11 band (NaN drift: False)."""
    return np.abs(drift_n) <= np.maximum(STEADY_REL * np.abs(mean_n), STEADY_ABS_N)


ROCKED_BUILDUP_S = 100.0
"""How long after the rocking starts a rocked string's WOB keeps building up (60-100 s in docs/rotation.md's
studies; engineering.md §18): a window that opens earlier drifts however long it is."""
ROCKED_WINDOW_S = 120.0
"""The window (s) the rocking studies average over once the build-up is past (docs/rotation.md)."""


def rocked_window(tools_start_s, eval_start_s, rotation_start_s) -> tuple[float, float] | None:
    """The (numerics.settle_s, numerics.duration_s) that open the window ROCKED_BUILDUP_S after the rocking starts
    and keep it ROCKED_WINDOW_S, for the drifting rocked instances given (arrays, s; the latest of them), or None
    where each window already opens after the build-up (then only a longer run helps)."""
    ton, ev, rot = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (tools_start_s, eval_start_s, rotation_start_s))
    early = ev < rot + ROCKED_BUILDUP_S
    if not np.any(early):
        return None
    settle = float(np.max(rot[early] + ROCKED_BUILDUP_S - ton[early]))
    return settle, float(np.max(ton[early])) + settle + ROCKED_WINDOW_S


def unsteady_message(steady: np.ndarray, duration_s: float, what: str = "instance(s)",
                     rocked: tuple[float, float] | None = None) -> str | None:
    """One line for the instances that are not steady (None when all are): their count and what to try, a longer
    run (`duration_s` doubled) or, `rocked` = `rocked_window(...)`, the window a rocked string needs."""
    bad = int(np.count_nonzero(~np.asarray(steady, dtype=bool)))
    if not bad:
        return None
    head = (f"{bad} of {np.size(steady)} {what} not steady: the mean WOB of the evaluation window's second half "
            f"differs from its first half's by more than {STEADY_BAND} (wob_drift_n); the means still drift")
    if rocked is None:
        return f"{head}, try numerics.duration_s = {2 * duration_s:g} or more"
    return (f"{head}: a rocked string's WOB builds up for 60-{ROCKED_BUILDUP_S:g} s after the rocking starts, so open "
            f"the window after it (numerics.settle_s = {rocked[0]:g}, numerics.duration_s = {rocked[1]:g}; "
            "docs/rotation.md)")


@dataclass
class RawOutputs:
    """Accumulators of one batch run. Shapes: (B, S) time series, (B, N) along the string, (B,) scalars."""

    wob_n: np.ndarray
    top_velocity_m_s: np.ndarray
    top_displacement_m: np.ndarray
    stuck_fraction: np.ndarray
    max_velocity_m_s: np.ndarray
    sum_v2: np.ndarray
    max_acceleration_m_s2: np.ndarray
    sum_a2: np.ndarray
    max_tension_n: np.ndarray
    min_tension_n: np.ndarray
    max_tension_eval_n: np.ndarray
    min_tension_eval_n: np.ndarray
    max_velocity_eval_m_s: np.ndarray       # (B, N) the same four over the evaluation window (engineering.md §15)
    sum_v2_eval: np.ndarray
    max_acceleration_eval_m_s2: np.ndarray
    sum_a2_eval: np.ndarray
    sum_friction_n: np.ndarray              # (B, N) friction applied, summed over the window's steps (+ uphole)
    sum_normal_n: np.ndarray                # (B, N) contact force N_p, summed over the window's steps
    helical_steps: np.ndarray               # (B, N) the window's steps with -T >= F_h (engineering.md §14), a count
    wob_sum: np.ndarray
    wob_sum2: np.ndarray
    wob_min: np.ndarray
    wob_max: np.ndarray
    wob_sum_late: np.ndarray        # (B,) WOB sum over the second half of the evaluation window
    n_late: np.ndarray              # (B,) steps in that half
    n_on: np.ndarray
    n_eval: np.ndarray
    final_w: np.ndarray
    final_v: np.ndarray
    rotation: RawRotation | None = None
    """The torsional accumulators of a turning batch; None: the axial model."""

    @classmethod
    def empty(cls, B: int, N: int, S: int) -> RawOutputs:
        z = lambda *s: np.zeros(s)  # noqa: E731
        return cls(
            wob_n=z(B, S), top_velocity_m_s=z(B, S), top_displacement_m=z(B, S), stuck_fraction=z(B, S),
            max_velocity_m_s=z(B, N), sum_v2=z(B, N), max_acceleration_m_s2=z(B, N), sum_a2=z(B, N),
            max_tension_n=np.full((B, N), -BIG), min_tension_n=np.full((B, N), BIG),
            max_tension_eval_n=np.full((B, N), -BIG), min_tension_eval_n=np.full((B, N), BIG),
            max_velocity_eval_m_s=z(B, N), sum_v2_eval=z(B, N), max_acceleration_eval_m_s2=z(B, N),
            sum_a2_eval=z(B, N), sum_friction_n=z(B, N), sum_normal_n=z(B, N),
            helical_steps=z(B, N),
            wob_sum=z(B), wob_sum2=z(B), wob_min=np.full(B, BIG), wob_max=np.full(B, -BIG),
            wob_sum_late=z(B), n_late=np.zeros(B, dtype=np.int64),
            n_on=np.zeros(B, dtype=np.int64), n_eval=np.zeros(B, dtype=np.int64), final_w=z(B, N), final_v=z(B, N),
        )

    def scale_accelerations(self, time_step_s: float) -> None:
        """The engines accumulate max|dv| and sum dv^2 per node (dv = the step's velocity change): to max|a| and
        sum a^2 (in place, before `fold_window`). max|dv| / tau is max|a| exactly (scaling is monotone as
        rounded); the sums differ from sum (dv / tau)^2 by round-off."""
        inv = 1.0 / time_step_s
        self.max_acceleration_m_s2 = self.max_acceleration_m_s2 * inv
        self.max_acceleration_eval_m_s2 = self.max_acceleration_eval_m_s2 * inv
        self.sum_a2 = self.sum_a2 * (inv * inv)
        self.sum_a2_eval = self.sum_a2_eval * (inv * inv)

    def fold_window(self) -> None:
        """[t_on, t_end] statistics from those of the steps before the window and of the window (in place)."""
        self.max_velocity_m_s = np.maximum(self.max_velocity_m_s, self.max_velocity_eval_m_s)
        self.max_acceleration_m_s2 = np.maximum(self.max_acceleration_m_s2, self.max_acceleration_eval_m_s2)
        self.sum_v2 = self.sum_v2 + self.sum_v2_eval
        self.sum_a2 = self.sum_a2 + self.sum_a2_eval
        self.max_tension_n = np.maximum(self.max_tension_n, self.max_tension_eval_n)
        self.min_tension_n = np.minimum(self.min_tension_n, self.min_tension_eval_n)

    def straight_normal(self, lat: np.ndarray, ka: np.ndarray, kp: np.ndarray,
                        helical_per_n2: np.ndarray | None = None) -> None:
        """In straight hole (ka = kp = 0) without helical contact (`helical_per_n2` = 0; None: none anywhere) the
        contact force is the constant |lat| (spec §3): its window sum is n_eval |lat| (in place; the CPU kernel
        does not accumulate it there). (B, N) inputs of the batch."""
        straight = (np.asarray(ka) == 0.0) & (np.asarray(kp) == 0.0)
        if helical_per_n2 is not None:
            straight = straight & (np.asarray(helical_per_n2) == 0.0)
        self.sum_normal_n = np.where(straight, self.n_eval.astype(float)[:, None] * np.abs(lat), self.sum_normal_n)

    def arrays(self):
        """(name, array) of every output, the torsional ones (when present) as "rotation.<name>"."""
        for f in fields(self):
            if f.name != "rotation":
                yield f.name, getattr(self, f.name)
        if self.rotation is not None:
            for f in fields(self.rotation):
                yield f"rotation.{f.name}", getattr(self.rotation, f.name)

    def select(self, idx) -> RawOutputs:
        rot = None if self.rotation is None else self.rotation.select(idx)
        return RawOutputs(**{f.name: rot if f.name == "rotation" else getattr(self, f.name)[idx] for f in fields(self)})


@dataclass
class RawRotation:
    """The torsional accumulators of a turning batch (engineering.md §18): (B, S) series, (B, N) per node over the
    evaluation window, (B,) window scalars. Rotations in rad (theta = twist + rotation since t = 0)."""

    surface_torque_n_m: np.ndarray
    top_rotation_rad: np.ndarray
    bit_rotation_rad: np.ndarray
    top_omega_rad_s: np.ndarray
    bit_omega_rad_s: np.ndarray
    max_omega_eval_rad_s: np.ndarray
    sum_omega2_eval: np.ndarray
    torque_sum_n_m: np.ndarray
    torque_max_abs_n_m: np.ndarray
    toolface_ref_rad: np.ndarray
    toolface_excursion_rad: np.ndarray

    @classmethod
    def empty(cls, B: int, N: int, S: int) -> RawRotation:
        z = lambda *s: np.zeros(s)  # noqa: E731
        return cls(surface_torque_n_m=z(B, S), top_rotation_rad=z(B, S), bit_rotation_rad=z(B, S),
                   top_omega_rad_s=z(B, S), bit_omega_rad_s=z(B, S), max_omega_eval_rad_s=z(B, N),
                   sum_omega2_eval=z(B, N), torque_sum_n_m=z(B), torque_max_abs_n_m=z(B), toolface_ref_rad=z(B),
                   toolface_excursion_rad=z(B))

    def select(self, idx) -> RawRotation:
        return RawRotation(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})


ROTATION_KEYS = ("surface_torque_mean_n_m", "surface_torque_max_n_m", "toolface_excursion_deg", "max_omega_rad_s",
                 "rms_omega_rad_s")
"""The reduced outputs of a turning batch (`reduce_rotation`)."""


def reduce_rotation(rr: RawRotation, n_eval: np.ndarray) -> dict[str, np.ndarray]:
    """The window's surface torque (mean, peak |M|), the toolface excursion at the bit (degrees) and the per-node
    max and RMS angular velocity (engineering.md §18)."""
    n = np.asarray(n_eval, dtype=float)
    has = n > 0
    return {"surface_torque_mean_n_m": _div(rr.torque_sum_n_m, n),
            "surface_torque_max_n_m": np.where(has, rr.torque_max_abs_n_m, np.nan),
            "toolface_excursion_deg": np.where(has, np.degrees(rr.toolface_excursion_rad), np.nan),
            "max_omega_rad_s": np.where(has[:, None], rr.max_omega_eval_rad_s, np.nan),
            "rms_omega_rad_s": np.sqrt(_div(rr.sum_omega2_eval, n[:, None]))}


def _div(a, n):
    n = np.asarray(n, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, a / np.where(n > 0, n, 1.0), np.nan)


def reduce_outputs(raw: RawOutputs, baseline_index: np.ndarray) -> dict[str, np.ndarray]:
    """Per-instance and per-node statistics of spec §8. `baseline_index[i]`: the tools-off instance of i."""
    n_eval = raw.n_eval.astype(float)
    mean = _div(raw.wob_sum, n_eval)
    var = np.maximum(_div(raw.wob_sum2, n_eval) - mean**2, 0.0)
    n_on = raw.n_on[:, None]
    out = {
        "wob_mean_n": mean,
        "wob_std_n": np.sqrt(var),
        "wob_min_n": np.where(n_eval > 0, raw.wob_min, np.nan),
        "wob_max_n": np.where(n_eval > 0, raw.wob_max, np.nan),
        "max_velocity_m_s": raw.max_velocity_m_s,
        "rms_velocity_m_s": np.sqrt(_div(raw.sum_v2, n_on)),
        "max_acceleration_m_s2": raw.max_acceleration_m_s2,
        "rms_acceleration_m_s2": np.sqrt(_div(raw.sum_a2, n_on)),
        "max_tension_n": np.where(n_on > 0, raw.max_tension_n, np.nan),
        "min_tension_n": np.where(n_on > 0, raw.min_tension_n, np.nan),
        "tension_fluctuation_n": np.where(n_eval[:, None] > 0, raw.max_tension_eval_n - raw.min_tension_eval_n,
                                          np.nan),
    }
    n_late = raw.n_late.astype(float)
    late = _div(raw.wob_sum_late, n_late)
    early = _div(raw.wob_sum - raw.wob_sum_late, n_eval - n_late)
    out["wob_drift_n"] = late - early
    out["steady"] = np.where(np.isfinite(out["wob_drift_n"]), steady_mask(out["wob_drift_n"], mean), np.nan)
    n_ev = n_eval[:, None]
    out.update({
        "max_velocity_eval_m_s": np.where(n_ev > 0, raw.max_velocity_eval_m_s, np.nan),
        "rms_velocity_eval_m_s": np.sqrt(_div(raw.sum_v2_eval, n_ev)),
        "max_acceleration_eval_m_s2": np.where(n_ev > 0, raw.max_acceleration_eval_m_s2, np.nan),
        "rms_acceleration_eval_m_s2": np.sqrt(_div(raw.sum_a2_eval, n_ev)),
        "max_tension_eval_n": np.where(n_ev > 0, raw.max_tension_eval_n, np.nan),
        "min_tension_eval_n": np.where(n_ev > 0, raw.min_tension_eval_n, np.nan),
        # engineering.md §12: friction applied over contact force, per node and for the whole string
        "effective_friction": _div(raw.sum_friction_n, raw.sum_normal_n),
        "effective_friction_string": _div(raw.sum_friction_n.sum(axis=1), raw.sum_normal_n.sum(axis=1)),
        # engineering.md §14: the fraction of the window's steps each node spends at or beyond its helical limit
        "helical_fraction": _div(raw.helical_steps, n_ev),
    })
    out["baseline_wob_mean_n"] = mean[baseline_index]
    out["delta_wob_n"] = mean - mean[baseline_index]
    out["max_tension_string_n"] = out["max_tension_n"].max(axis=1)
    out["max_tension_fluctuation_n"] = out["tension_fluctuation_n"].max(axis=1)
    out["max_acceleration_string_m_s2"] = out["max_acceleration_m_s2"].max(axis=1)
    out["max_tension_string_eval_n"] = out["max_tension_eval_n"].max(axis=1)
    out["max_acceleration_string_eval_m_s2"] = out["max_acceleration_eval_m_s2"].max(axis=1)
    return out
