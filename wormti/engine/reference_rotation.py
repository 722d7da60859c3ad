"""The axial-torsional update (engineering.md §18) in plain NumPy, vectorised over (instance, node): the
cross-check of the kernels' rotation and the baseline. `Reference` (reference.py) calls it when a batch turns.

Friction acts on the node's velocity `w = (v, r_c omega)` against the wall. Forces are in newtons at the contact
radius: the axial `P_a = Q` and tangential `P_t = Q_t / r_c` that would stop the node in the step, the step masses
`m_a = 1 / invd`, `m_t = 1 / (r_c^2 invd_t)`. Stuck: `w = 0` while `|P| <= mu_s N`; sliding: `P = m w + mu_d N
w / |w|` (the kinetic direction implicit, the new velocity's), one scalar root per node (`slide_pair`); a node
kept sliding when its new velocity does not turn against the old one. Where one component is prescribed (the top's
rotation, the bit's axial motion on bottom) the other is the root of `slide_one`. A node with no tangential load
and no rotation takes model.md §6's axial law itself, so an instance that does not turn gives the axial engine's
numbers bit for bit.
"""

from __future__ import annotations

import numpy as np

from ..numerics.rotation import BIT_CODES, ONE_STEPS, PAIR_STEPS, ROOT_FLOOR, ROOT_TOLERANCE, TOP_CODES, top_rotation
from .layout import STICK_FACTOR
from .reference_law import _sgn, friction_force, friction_update


def slide_pair(pa, pt, ma, mt, ima, imt, f, pn, pn2):
    """Both components free: w_i = P_i lam / (m_i lam + f), lam = |w| the root of S(lam) = sum (P_i / (m_i lam +
    f))^2 = 1; `ima`, `imt` the reciprocal masses, `pn`, `pn2` |P| and |P|^2. Newton on S^(-1/2) - 1 (linear in lam
    when m_a = m_t) from the root to first order in the masses' spread, (|P| - f) / m with m = (P_a^2 m_a + P_t^2
    m_t) / |P|^2 (exact when they are equal or one component vanishes), clipped to the root's bracket [(|P| - f) /
    max m, (|P| - f) / min m]; an element stops once its step is below ROOT_TOLERANCE (its own sequence only:
    batching changes no value) -> (w_a, w_t). Every operation is homogeneous in the forces (the step forms |P|^4 and
    m |P|^5): exact for |P| from ~1e-48 to ~1e43 N (tests/test_rotation.py), a string's below 1e8 N."""
    excess = np.maximum(pn - f, 0.0)
    lo = np.maximum(excess * np.minimum(ima, imt), ROOT_FLOOR)
    hi = np.maximum(excess * np.maximum(ima, imt), ROOT_FLOOR)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.clip(excess * pn2 / (pa * pa * ma + pt * pt * mt), lo, hi)
    done = np.zeros(np.shape(lam), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(PAIR_STEPS):
            aa, at = ma * lam + f, mt * lam + f
            xa, xt = pa * at, pt * aa
            xa2, xt2 = xa * xa, xt * xt
            x = xa2 + xt2  # S = X / (a_a a_t)^2, so the step -(S^-1/2 - 1) / (S^-1/2)' = (sqrt X - a_a a_t) X / D,
            step = (np.sqrt(x) - aa * at) * (x / (xa2 * (ma * at) + xt2 * (mt * aa)))  # D = sum P_i^2 m_i a_j^3
            new = np.clip(lam + step, lo, hi)
            lam = np.where(done, lam, new)
            done = done | (np.abs(step) <= ROOT_TOLERANCE * lam)
            if done.all():
                break
    aa, at = ma * lam + f, mt * lam + f
    inv = 1.0 / (aa * at)  # one division for both
    return pa * lam * (at * inv), pt * lam * (aa * inv)


def slide_one(p, m, f, c, x0):
    """One component free, the other prescribed at c != 0: the root x of m x + f x / sqrt(x^2 + c^2) = p (monotone;
    concave for x > 0), Newton on |x| from x0 clipped to [max(|p| / (m + f / |c|), (|p| - f) / m), |p| / m], each
    element until its step is below ROOT_TOLERANCE."""
    ap, ac = np.abs(p), np.abs(c)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.maximum(ap / (m + f / ac), (ap - f) / m)
        hi = ap / m
        x = np.clip(x0 * _sgn(p), lo, hi)
        done = np.zeros(np.shape(x), dtype=bool)
        for _ in range(ONE_STEPS):
            r = np.sqrt(x * x + c * c)
            g = m * x + f * x / r - ap
            dg = m + f * (c * c) / (r * r * r)
            step = g / dg
            x = np.where(done, x, np.clip(x - step, lo, hi))
            done = done | ~(np.abs(step) > ROOT_TOLERANCE * x)
            if done.all():
                break
    return _sgn(p) * x


def friction_pair(pa, pt, ma, mt, imt, f, fs, va_old, vt_old, invd, mus, mud, nf, law):
    """Both components free -> (v, r_c omega, axial friction, tangential friction) of engineering.md §18."""
    one_d = (pt == 0.0) & (vt_old == 0.0)
    v1 = friction_update(pa, nf, mus, mud, va_old, invd, law)
    f1 = friction_force(pa, v1, nf, mus, mud, va_old, law)
    pn2 = pa * pa + pt * pt
    pn = np.sqrt(pn2)
    ua, ut = slide_pair(pa, pt, ma, mt, invd, imt, f, pn, pn2)
    free = f == 0.0  # no friction (no contact, or mu_d = 0): the step's own velocity P / m (the kernels skip the root)
    ua, ut = np.where(free, pa * invd, ua), np.where(free, pt * imt, ut)
    keep = ((va_old != 0.0) | (vt_old != 0.0)) & (pn > f) & (ua * va_old + ut * vt_old > 0.0)
    moving = keep | (pn > fs)
    va, vt = np.where(moving, ua, 0.0), np.where(moving, ut, 0.0)
    fa, ft = np.where(moving, pa - ma * ua, pa), np.where(moving, pt - mt * ut, pt)
    return np.where(one_d, v1, va), np.where(one_d, 0.0, vt), np.where(one_d, f1, fa), np.where(one_d, 0.0, ft)


def top_omega(b, k: int):
    """(B,) the top's prescribed angular velocity over step k: constant at the step's midpoint (exact for the ramp,
    exactly omega_0 when held), rocking from the rotation at the step's ends (so the top's rotation is exact)."""
    rb, tau = b.rot, b.time_step_s
    th0, _ = top_rotation(k * tau, rb)
    th1, _ = top_rotation((k + 1) * tau, rb)
    _, om_mid = top_rotation((k + 0.5) * tau, rb)
    return np.where(rb.top_code == TOP_CODES["constant"], om_mid, (th1 - th0) / tau)


class RotationState:
    """The torsional state of a batch: phi (B, N) the rotation since t = 0 (theta = twist0 + phi), omega (B, N)."""

    def __init__(self, b):
        rb = b.rot
        B, N = b.n_instances, b.n_nodes
        self.phi = np.zeros((B, N))
        self.om = np.repeat(rb.omega0_rad_s[:, None], N, axis=1)
        self.wob_prev = np.asarray(b.initial_wob_n, dtype=float).copy()
        self.surface_torque = np.asarray(rb.surface_torque0_n_m, dtype=float).copy()

    def theta(self, b):
        return b.rot.twist0_rad + self.phi


def rotation_step(ref, k, q, nf, tau, bottom, law):
    """The friction decision of step k for every node of a turning batch; `q` (B, N) the axial force that would stop
    each node, `nf` its contact force. Updates the torsional state and returns (v_new, wob, axial friction)."""
    b, rs = ref.b, ref.rot
    rb = b.rot
    dte = rb.gj_h[:, :-1] * (rs.phi[:, 1:] - rs.phi[:, :-1])
    rt = rb.m0_n_m.copy()
    rt[:, :-1] += dte
    rt[:, 1:] -= dte
    # the bit's torque from the last step's WOB (explicit), none from a pull (a Dirichlet bit's WOB may be < 0)
    tb = rb.bit_torque_m * np.maximum(rs.wob_prev, 0.0)
    rt[:, -1] -= np.where(rb.bit_code == BIT_CODES["motor"], tb, 0.0)
    qt = rt + rb.ct_minus * rs.om
    rc = rb.rc_m
    pt = qt * rb.inv_rc
    ma, mt = 1.0 / b.inv_d, 1.0 / (rc * rc * rb.inv_dt)
    f, fs = b.mu_d * nf, b.mu_s * nf * STICK_FACTOR
    vt_old = rc * rs.om
    imt = rc * rc * rb.inv_dt
    va, vt, fa, ft = friction_pair(q, pt, ma, mt, imt, f, fs, ref.v, vt_old, b.inv_d, b.mu_s, b.mu_d, nf, law)
    # the top: rotation prescribed
    om_top = top_omega(b, k)
    s0 = rc[:, 0] * om_top
    v1 = friction_update(q[:, 0], nf[:, 0], b.mu_s[:, 0], b.mu_d[:, 0], ref.v[:, 0], b.inv_d[:, 0], law)
    f1 = friction_force(q[:, 0], v1, nf[:, 0], b.mu_s[:, 0], b.mu_d[:, 0], ref.v[:, 0], law)
    x = slide_one(q[:, 0], ma[:, 0], f[:, 0], s0, ref.v[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        ft0 = f[:, 0] * s0 / np.sqrt(x * x + s0 * s0)
    turning = s0 != 0.0
    va[:, 0] = np.where(turning, x, v1)
    fa[:, 0] = np.where(turning, q[:, 0] - ma[:, 0] * x, f1)
    ft[:, 0] = np.where(turning, ft0, 0.0)
    vt[:, 0] = s0
    rs.surface_torque = om_top / rb.inv_dt[:, 0] - qt[:, 0] + rc[:, 0] * ft[:, 0]
    v_new, wob, fa_b, vt_b = bit_on_bottom(ref, q[:, -1], pt[:, -1], ma[:, -1], mt[:, -1], f[:, -1], fs[:, -1],
                                           nf[:, -1], va[:, -1], vt[:, -1], fa[:, -1], vt_old[:, -1], tb, bottom, tau)
    va[:, -1], fa[:, -1], vt[:, -1] = v_new, fa_b, vt_b
    om_new = vt * rb.inv_rc
    rs.phi = rs.phi + tau * om_new
    rs.om = om_new
    rs.wob_prev = wob
    return va, wob, fa


def stick_slip_1d(p, kinetic, static, v_old, m):
    """model.md §6's law on one component: force p that would stop it, friction limits, old velocity, step mass."""
    so = _sgn(v_old)
    vs = (p - kinetic * so) / m
    keep = (so != 0) & (vs * so > 0)
    return np.where(keep, vs, np.where(np.abs(p) <= static, 0.0, (p - kinetic * _sgn(p)) / m))


def bit_on_bottom(ref, qb, ptb, mab, mtb, fb, fsb, nb, va_f, vt_f, fa_f, vt_old, tb, bottom, tau):
    """The bit node: free (its pair update) unless on bottom, where the bottom prescribes its axial motion and its
    turning is the root of `slide_one` against the wall and, with `bit = "rotating"`, the bit's torque (held while
    it does not turn). -> (v, WOB, axial friction, r_c omega)."""
    b = ref.b
    rb = b.rot
    wb = ref.w[:, -1]
    vc = (bottom - wb) / tau
    fbit = np.where(rb.bit_code == BIT_CODES["rotating"], tb * rb.inv_rc[:, -1], 0.0)
    mus_b = b.mu_s[:, -1]
    # held axially (vc = 0): the tangential one-dimensional law with the wall's and the bit's friction
    s_still = stick_slip_1d(ptb, fb + fbit, fsb + fbit, vt_old, mtb)
    # held in both: the wall's static friction is a disk of radius mu_s N; what the bit's turning needs of it
    # (beyond the bit's own torque) leaves the rest to hold it axially (no turning load: mu_s N exactly)
    hold = mus_b * nb
    ftw = np.minimum(np.maximum(np.abs(ptb) - fbit, 0.0), hold)
    cap = np.sqrt(np.maximum(hold * hold - ftw * ftw, 0.0))
    fa_still = np.where(s_still == 0.0, np.clip(qb, -cap, cap), 0.0)
    # moving axially: the bit's torque holds it, or it turns against wall and bit
    held = np.abs(ptb) <= fbit
    s_mov = np.where(held, 0.0, slide_one(ptb - fbit * _sgn(ptb), mtb, fb, vc, vt_old))
    with np.errstate(divide="ignore", invalid="ignore"):
        fa_mov = np.where(s_mov == 0.0, fb * _sgn(vc), fb * vc / np.sqrt(vc * vc + s_mov * s_mov))
    s = np.where(vc == 0.0, s_still, s_mov)
    fc = np.where(vc == 0.0, fa_still, fa_mov)
    wob_c = qb - fc - vc / b.inv_d[:, -1]
    contact_on = (b.dirichlet == 1) | (wb + tau * va_f > bottom)
    v_new = np.where(contact_on, vc, va_f)
    wob = np.where(contact_on, np.where(b.dirichlet == 1, wob_c, np.maximum(wob_c, 0.0)), 0.0)
    return v_new, wob, np.where(contact_on, fc, fa_f), np.where(contact_on, s, vt_f)


def record_rotation(ref, rr, ev) -> None:
    """The window's torsional accumulators after a step; `ev` (B,) the instances inside the window."""
    rs, b = ref.rot, ref.b
    ev2 = ev[:, None]
    om = np.abs(rs.om)
    rr.max_omega_eval_rad_s = np.where(ev2, np.maximum(rr.max_omega_eval_rad_s, om), rr.max_omega_eval_rad_s)
    rr.sum_omega2_eval = rr.sum_omega2_eval + np.where(ev2, rs.om * rs.om, 0.0)
    m = rs.surface_torque
    rr.torque_sum_n_m = rr.torque_sum_n_m + np.where(ev, m, 0.0)
    rr.torque_max_abs_n_m = np.where(ev, np.maximum(rr.torque_max_abs_n_m, np.abs(m)), rr.torque_max_abs_n_m)
    exc = np.abs(rs.theta(b)[:, -1] - rr.toolface_ref_rad)
    rr.toolface_excursion_rad = np.where(ev, np.maximum(rr.toolface_excursion_rad, exc), rr.toolface_excursion_rad)


def sample_rotation(ref, rr, s: int) -> None:
    """Output sample s of the torsional series."""
    rs, b = ref.rot, ref.b
    th = rs.theta(b)
    rr.surface_torque_n_m[:, s] = rs.surface_torque
    rr.top_rotation_rad[:, s] = th[:, 0]
    rr.bit_rotation_rad[:, s] = th[:, -1]
    rr.top_omega_rad_s[:, s] = rs.om[:, 0]
    rr.bit_omega_rad_s[:, s] = rs.om[:, -1]
