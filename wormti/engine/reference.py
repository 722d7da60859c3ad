"""The engine's update in plain NumPy, vectorised over (instance, node): the cross-check and the baseline.

Same arithmetic, in the same order, as the kernels `cpu.py` and `gpu.py` (docs/spec/model.md §4-§8), one Python
step per time step.
"""

from __future__ import annotations

import numpy as np

from ..model.tools import pulse_of
from ..numerics.batch import LAWS, STICK_SLIP, Batch
from ..numerics.outputs import RawOutputs, RawRotation
from .reference_law import _sgn, contact, friction_force, friction_update, helical_on
from .reference_rotation import RotationState, record_rotation, rotation_step, sample_rotation

TWO_PI = 2.0 * np.pi


class Reference:
    """State of a batch advanced step by step. `w` is the deviation from the static state, `v` = v^{k-1/2}."""

    def __init__(self, batch: Batch):
        self.b = batch
        B, N = batch.n_instances, batch.n_nodes
        self.w = np.zeros((B, N))
        self.v = np.repeat(np.asarray(batch.v0_m_s, dtype=float)[:, None], N, axis=1)  # sliding: ROP, else 0
        self.k = 0
        self.helical = np.zeros((B, N), dtype=bool)
        self.rot = None
        if batch.rot is not None:
            self.rot = RotationState(batch)

    def tool_forces(self, t: float) -> np.ndarray:
        """Nodal tool forces (B, N) at time t: each shaker's pair spread by linear interpolation."""
        b = self.b
        f = np.zeros((b.n_instances, b.n_nodes))
        tl = t - b.sh_delay_s
        val = pulse_of(b.shape[:, None], np.sin(TWO_PI * b.freq_hz[:, None] * tl))
        force = np.where((tl >= 0) & (b.sh_amp_n != 0), b.sh_amp_n * val, 0.0)
        rows = np.broadcast_to(np.arange(b.n_instances)[:, None], force.shape)
        np.add.at(f, (rows, b.sh_ju), -force * (1 - b.sh_fu))
        np.add.at(f, (rows, b.sh_ju + 1), -force * b.sh_fu)
        np.add.at(f, (rows, b.sh_jl), force * (1 - b.sh_fl))
        np.add.at(f, (rows, b.sh_jl + 1), force * b.sh_fl)
        return f

    def element_dtension(self):
        return self.b.ea_h[:, :-1] * (self.w[:, 1:] - self.w[:, :-1])

    def step(self):
        """Advance one step; returns (v_new, v_old, node tension used, wob, friction applied, contact force);
        `self.helical` is then the step's (B, N) mask of nodes at or beyond their helical limit."""
        b = self.b
        k = self.k
        t = k * b.time_step_s
        fext = self.tool_forces(t)
        dte = self.element_dtension()
        B, N = self.w.shape
        dl = np.zeros((B, N))
        dr = np.zeros((B, N))
        dl[:, 1:] = dte
        dr[:, :-1] = dte
        r = b.r0_n + dr - dl + fext
        tn = b.tn0_n + 0.5 * (dl + dr)
        tn[:, 0] = b.tn0_n[:, 0] + dr[:, 0]
        tn[:, -1] = b.tn0_n[:, -1] + dl[:, -1]
        hel = helical_on(tn, b.helical_critical_n)
        # Mitchell's helical contact (engineering.md §14); 0 * T^2 = 0 with the switch off adds an exact zero
        nf = contact(tn, b.ka, b.kp, b.lat, b.sign[:, None]) + np.where(hel, b.helical_per_n2 * tn * tn, 0.0)
        q = r + b.c_minus * self.v
        law = LAWS[b.law]
        if self.rot is not None:
            v_new, wob, ff = rotation_step(self, k, q, nf, b.time_step_s, b.rop_m_s * ((k + 1) * b.time_step_s), law)
            return self._advance_state(v_new, tn, wob, ff, nf, hel)
        v_new = friction_update(q, nf, b.mu_s, b.mu_d, self.v, b.inv_d, law)
        ff = friction_force(q, v_new, nf, b.mu_s, b.mu_d, self.v, law)
        # the bit node against the hole bottom
        qb, nb, wb = q[:, -1], nf[:, -1], self.w[:, -1]
        vfree = v_new[:, -1]
        bottom = b.rop_m_s * ((k + 1) * b.time_step_s)
        vc = (bottom - wb) / b.time_step_s
        if law == STICK_SLIP:  # stick_slip: against the motion the bottom imposes, held by up to mu_s N when none
            mus_b, mud_b = b.mu_s[:, -1], b.mu_d[:, -1]
            fc = np.where(vc == 0, np.clip(qb, -mus_b * nb, mus_b * nb), mud_b * nb * _sgn(vc))
        else:  # seed_literal: Eq 11/21 as printed, from the previous step's motion
            vo = self.v[:, -1]
            fc = _sgn(vo) * np.where(vo <= 0, b.mu_s[:, -1], b.mu_d[:, -1]) * nb
        wob_c = qb - fc - vc / b.inv_d[:, -1]
        contact_on = (b.dirichlet == 1) | (wb + b.time_step_s * vfree > bottom)
        v_new[:, -1] = np.where(contact_on, vc, vfree)
        ff[:, -1] = np.where(contact_on, fc, ff[:, -1])
        wob = np.where(contact_on, np.where(b.dirichlet == 1, wob_c, np.maximum(wob_c, 0.0)), 0.0)
        return self._advance_state(v_new, tn, wob, ff, nf, hel)

    def _advance_state(self, v_new, tn, wob, ff, nf, hel):
        b = self.b
        self.w = self.w + b.time_step_s * v_new
        v_old = self.v
        self.v = v_new
        self.k += 1
        self.helical = hel
        return v_new, v_old, tn, wob, ff, nf

    def run(self, progress=None) -> RawOutputs:
        """Run the whole batch and reduce exactly as the Taichi engine does."""
        b = self.b
        B, N = self.w.shape
        out = RawOutputs.empty(B, N, b.n_samples)
        out.wob_n[:, 0] = b.initial_wob_n
        out.top_displacement_m[:, 0] = b.u0_top_m
        out.stuck_fraction[:, 0] = np.asarray(b.v0_m_s) == 0.0
        tau = b.time_step_s
        fold = bool(np.all(np.asarray(b.k_eval) >= np.asarray(b.k_on)))  # always, for cases (t_eval >= t_on)
        rr = None
        if self.rot is not None:
            rr = out.rotation = RawRotation.empty(B, N, b.n_samples)
            sample_rotation(self, rr, 0)
        s = 1
        for k in range(b.n_steps):
            if rr is not None:
                rr.toolface_ref_rad = np.where(k == b.k_eval, self.rot.theta(b)[:, -1], rr.toolface_ref_rad)
            v_new, v_old, tn, wob, ff, nf = self.step()
            if rr is not None:
                record_rotation(self, rr, k >= b.k_eval)
            self._accumulate(out, k, fold, v_new, v_old, tn, wob, ff, nf)
            if (k + 1) % b.output_every == 0:
                self._sample(out, s, v_new, wob)
                if rr is not None:
                    sample_rotation(self, rr, s)
                s += 1
                if progress is not None:
                    progress(k + 1)
        out.n_on = np.maximum(b.n_steps - b.k_on, 0)
        out.n_eval = np.maximum(b.n_steps - b.k_eval, 0)
        out.n_late = np.maximum(b.n_steps - b.k_mid, 0)
        out.scale_accelerations(tau)
        if fold:
            out.fold_window()
        out.straight_normal(b.lat, b.ka, b.kp, b.helical_per_n2)
        out.final_w = self.w.copy()
        out.final_v = self.v.copy()
        return out

    def _accumulate(self, out: RawOutputs, k: int, fold: bool, v_new, v_old, tn, wob, ff, nf) -> None:
        """Step k's node statistics (B, N) and WOB statistics (B,) into `out`, as the kernels accumulate them."""
        b = self.b
        acc = v_new - v_old  # dv: scaled to the acceleration at the end, as the kernels' accumulators are
        on = (k >= b.k_on)[:, None]
        ev = (k >= b.k_eval)[:, None]
        # the [t_on, t_end] statistics hold the steps before the window (`ton`), folded with the window's at
        # the end, as the kernels do (model.md §8, engineering.md §15)
        ton = on & ~ev if fold else on
        av, aa = np.abs(v_new), np.abs(acc)
        out.max_velocity_m_s = np.where(ton, np.maximum(out.max_velocity_m_s, av), out.max_velocity_m_s)
        out.sum_v2 += np.where(ton, v_new * v_new, 0.0)
        out.max_acceleration_m_s2 = np.where(ton, np.maximum(out.max_acceleration_m_s2, aa),
                                             out.max_acceleration_m_s2)
        out.sum_a2 += np.where(ton, acc * acc, 0.0)
        out.max_velocity_eval_m_s = np.where(ev, np.maximum(out.max_velocity_eval_m_s, av),
                                             out.max_velocity_eval_m_s)
        out.sum_v2_eval += np.where(ev, v_new * v_new, 0.0)
        out.max_acceleration_eval_m_s2 = np.where(ev, np.maximum(out.max_acceleration_eval_m_s2, aa),
                                                  out.max_acceleration_eval_m_s2)
        out.sum_a2_eval += np.where(ev, acc * acc, 0.0)
        out.sum_friction_n += np.where(ev, ff, 0.0)
        out.sum_normal_n += np.where(ev, nf, 0.0)
        out.helical_steps += np.where(ev & self.helical, 1.0, 0.0)
        out.max_tension_n = np.where(ton, np.maximum(out.max_tension_n, tn), out.max_tension_n)
        out.min_tension_n = np.where(ton, np.minimum(out.min_tension_n, tn), out.min_tension_n)
        out.max_tension_eval_n = np.where(ev, np.maximum(out.max_tension_eval_n, tn), out.max_tension_eval_n)
        out.min_tension_eval_n = np.where(ev, np.minimum(out.min_tension_eval_n, tn), out.min_tension_eval_n)
        e1 = ev[:, 0]
        out.wob_sum += np.where(e1, wob, 0.0)
        out.wob_sum2 += np.where(e1, wob * wob, 0.0)
        out.wob_min = np.where(e1, np.minimum(out.wob_min, wob), out.wob_min)
        out.wob_max = np.where(e1, np.maximum(out.wob_max, wob), out.wob_max)
        out.wob_sum_late += np.where(k >= b.k_mid, wob, 0.0)

    def _sample(self, out: RawOutputs, s: int, v_new, wob) -> None:
        """Sample s of the series (B,): WOB, the top's velocity and displacement, the stuck fraction."""
        b = self.b
        out.wob_n[:, s] = wob
        out.top_velocity_m_s[:, s] = v_new[:, 0]
        out.top_displacement_m[:, s] = b.u0_top_m + self.w[:, 0]
        out.stuck_fraction[:, s] = np.count_nonzero(v_new == 0, axis=1) / v_new.shape[1]
