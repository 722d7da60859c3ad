"""The axial-torsional kernel (`RotationKernel._advance_rot`, a part of `Engine`): a turning batch (engineering.md §18).

Compiled only for a batch with `Batch.rot` (rotation on, the static choice): the axial kernels and their variants
are untouched by it. Laid out as the CPU kernel (groups of LANES instances, one SIMD lane each; the time and node
loops serial inside a group); a GPU arch runs its GPU shape, `gpu_rotation.py`, on the same fields. Its torsional
node slots live in their own field, allocated at the first turning batch, so an axial engine's memory and node
stride are as before. Same arithmetic, in the same order, as `reference_rotation.py` (bit for bit).

Every node takes the general body (contact force from the tension, helical term, tool force); a node with no
tangential load and no rotation takes model.md §6's axial law itself, so a non-turning instance of a turning batch
gives the axial engine's numbers bit for bit.
"""

import numpy as np

from ..numerics.outputs import RawRotation
from ..numerics.rotation import BIT_CODES, ONE_STEPS, PAIR_STEPS, ROOT_FLOOR, ROOT_TOLERANCE, TOP_CODES
from .backend import taichi
from .layout import (
    I_ROP,
    I_WMAX,
    I_WMIN,
    I_WSUM,
    I_WSUM2,
    I_WSUML,
    J_DIR,
    J_KEV,
    J_KMID,
    J_KON,
    LANES,
    M_MIXED,
    N_CM,
    N_EAH,
    N_F,
    N_HC,
    N_HTHR,
    N_INVD,
    N_KA,
    N_KP,
    N_LATS,
    N_MUD,
    N_MUS,
    N_NF0,
    N_R0,
    N_TN0,
    N_V,
    N_W,
    SAMPLES_PER_CHUNK,
    STICK_FACTOR,
    to_lanes,
)
from .physics import (
    all_lanes,
    any_lanes,
    contact,
    friction_stick_slip_ff,
    helical_force,
    lanes_sin,
    no_lanes,
    sgn,
    vmax,
)
from .step import phase_flags, wob_sums

ti = taichi()

# torsional node slots (each an L-vector)
R_PHI, R_OM, R_GJH, R_M0, R_CTM, R_INVDT, R_RC, R_MA, R_MT, R_OMAX, R_OM2, R_TW0, R_IRC, R_IMT = range(14)
R_SLOTS = 14
# torsional instance slots
(Q_TOP, Q_BIT, Q_OMTOP, Q_AMP, Q_PER, Q_START, Q_RAMP, Q_TOBM, Q_WOBP, Q_MTOP, Q_TSUM, Q_TMAX, Q_TFREF,
 Q_TFEXC) = range(14)
Q_SLOTS = 14
COMPILE_BODIES = 4
"""The turning kernel's compile in axial node-run bodies, for the compile notice's estimate (`compiled.estimate_s`):
11-16 s cold on the 2-core CI machine against ~3 s per axial body."""
ROT_SERIES = ("surface_torque_n_m", "top_rotation_rad", "bit_rotation_rad", "top_omega_rad_s", "bit_omega_rad_s")
"""The torsional series (RawRotation's), held on the device like `layout.SERIES`."""
CONSTANT, ROCKING = float(TOP_CODES["constant"]), float(TOP_CODES["rocking"])
MOTOR, ROTATING = float(BIT_CODES["motor"]), float(BIT_CODES["rotating"])


@ti.func
def vclip(x, lo, hi):
    """np.clip's minimum(maximum(x, lo), hi)."""
    return ti.min(ti.max(x, lo), hi)


@ti.func
def slide_pair(pa, pt, ma, mt, ima, imt, f, pn, pn2):
    """`reference_rotation.slide_pair`: the implicit kinetic root of a node free in both components."""
    excess = ti.max(pn - f, 0.0)
    lo = ti.max(excess * ti.min(ima, imt), ROOT_FLOOR)
    hi = ti.max(excess * ti.max(ima, imt), ROOT_FLOOR)
    lam = vclip(excess * pn2 / (pa * pa * ma + pt * pt * mt), lo, hi)
    done = no_lanes(pa)
    for _ in range(PAIR_STEPS):
        aa, at = ma * lam + f, mt * lam + f
        xa, xt = pa * at, pt * aa
        xa2, xt2 = xa * xa, xt * xt
        x = xa2 + xt2
        step = (ti.sqrt(x) - aa * at) * (x / (xa2 * (ma * at) + xt2 * (mt * aa)))
        lam = ti.select(done, lam, vclip(lam + step, lo, hi))
        done = done | (ti.abs(step) <= ROOT_TOLERANCE * lam)
        if all_lanes(done):
            break
    aa, at = ma * lam + f, mt * lam + f
    inv = 1.0 / (aa * at)
    return pa * lam * (at * inv), pt * lam * (aa * inv)


@ti.func
def slide_one(p, m, f, c, x0):
    """`reference_rotation.slide_one`: the root with the other component prescribed at c != 0."""
    ap, ac = ti.abs(p), ti.abs(c)
    lo = ti.max(ap / (m + f / ac), (ap - f) / m)
    hi = ap / m
    x = vclip(x0 * sgn(p), lo, hi)
    done = no_lanes(p)
    for _ in range(ONE_STEPS):
        r = ti.sqrt(x * x + c * c)
        g = m * x + f * x / r - ap
        dg = m + f * (c * c) / (r * r * r)
        step = g / dg
        x = ti.select(done, x, vclip(x - step, lo, hi))
        done = done | ti.select(ti.abs(step) > ROOT_TOLERANCE * x, 0, 1)  # a NaN step stops too; no `~`: a
        # comparison's true is -1 on LLVM but 1 on SPIR-V, where ~true is not false
        if all_lanes(done):
            break
    return sgn(p) * x


@ti.func
def friction_pair(pa, pt, ma, mt, imt, f, fs, va_old, vt_old, invd):
    """`reference_rotation.friction_pair` -> (v, r_c omega, axial friction, tangential friction). The axial law and
    the root are formed only where some lane takes them (the other lanes' values are not used); a lane without
    friction takes the step's own velocity `P / m`."""
    one_d = (pt == 0.0) & (vt_old == 0.0)
    v1, f1 = pa, pa
    if any_lanes(one_d):
        v1, f1 = friction_stick_slip_ff(pa, f, fs, va_old, invd)
    pn2 = pa * pa + pt * pt
    pn = ti.sqrt(pn2)
    was = (va_old != 0.0) | (vt_old != 0.0)
    ua, ut = pa * invd, pt * imt  # the lanes without friction (f = 0: no contact, or mu_d = 0) move freely
    if any_lanes((f != 0.0) & ((pt != 0.0) | (vt_old != 0.0)) & ((was & (pn > f)) | (pn > fs))):
        wa, wt = slide_pair(pa, pt, ma, mt, invd, imt, f, pn, pn2)  # some lane turning, in contact, sliding
        ua, ut = ti.select(f == 0.0, ua, wa), ti.select(f == 0.0, ut, wt)
    keep = was & (pn > f) & (ua * va_old + ut * vt_old > 0.0)
    moving = keep | (pn > fs)
    va, vt = ti.select(moving, ua, 0.0), ti.select(moving, ut, 0.0)
    fa, ft = ti.select(moving, pa - ma * ua, pa), ti.select(moving, pt - mt * ut, pt)
    return ti.select(one_d, v1, va), ti.select(one_d, 0.0, vt), ti.select(one_d, f1, fa), ti.select(one_d, 0.0, ft)


@ti.func
def stick_slip_1d(p, kinetic, static, v_old, m):
    """`reference_rotation.stick_slip_1d`."""
    so = sgn(v_old)
    vs = (p - kinetic * so) / m
    keep = (so != 0.0) & (vs * so > 0.0)
    return ti.select(keep, vs, ti.select(ti.abs(p) <= static, 0.0, (p - kinetic * sgn(p)) / m))


@ti.func
def top_theta(t, top, omtop, amp, per, start, ramp_s, poly_sin: ti.template()):
    """`numerics.rotation.top_rotation`'s theta at time t and, for a constant top, its omega (rocking's is 0 here: the
    kernel takes a rocking step's speed from the thetas at its ends) (lane vectors, or scalars: the GPU shape)."""
    x = ti.max(t - start, 0.0)
    pos = ramp_s > 0.0
    rs = ti.select(pos, ramp_s, 1.0)
    ramp = ti.select(pos, ti.min(x / rs, 1.0), 1.0)
    dramp = ti.select(pos & (x < ramp_s), 1.0 / rs, 0.0)
    th_c = omtop * ti.select(dramp > 0.0, 0.5 * x * x * dramp, x - 0.5 * ramp_s)
    om_c = omtop * ramp
    k = 2.0 * np.pi / per
    th_r = amp * ramp * lanes_sin(k * x, poly_sin)
    th = ti.select(top == CONSTANT, th_c, ti.select(top == ROCKING, th_r, 0.0))
    om = ti.select(top == CONSTANT, om_c, 0.0)
    started = t >= start
    return ti.select(started, th, 0.0), ti.select(started, om, 0.0)


@ti.func
def top_turn(k, tau, q, nf, qt, v_old, mus, mud, invd, rc, irc, ma, invdt, top, omt, amp, per, start, ramp,
             poly_sin: ti.template()):
    """The top node of both turning kernels, its rotation prescribed (step k), from its axial force to stop it `q`,
    contact force `nf` and torque to stop it `qt` -> (v, omega, axial friction, the top drive's torque)."""
    fk, fs = mud * nf, mus * nf * STICK_FACTOR
    th0, _ = top_theta(k * tau, top, omt, amp, per, start, ramp, poly_sin)
    th1, _ = top_theta((k + 1) * tau, top, omt, amp, per, start, ramp, poly_sin)
    _, om_mid = top_theta((k + 0.5) * tau, top, omt, amp, per, start, ramp, poly_sin)
    om_top = ti.select(top == CONSTANT, om_mid, (th1 - th0) / tau)
    s0 = rc * om_top
    v1, f1 = friction_stick_slip_ff(q, fk, fs, v_old, invd)
    x = slide_one(q, ma, fk, s0, v_old)
    ft0 = fk * s0 / ti.sqrt(x * x + s0 * s0)
    turning = s0 != 0.0
    va, fa, ft = ti.select(turning, x, v1), ti.select(turning, q - ma * x, f1), ti.select(turning, ft0, 0.0)
    return va, s0 * irc, fa, om_top / invdt - qt + rc * ft


@ti.func
def bit_turn(q, nf, ptb, vt_old, wb, v_old, mus, mud, invd, ma, mt, imt, irc, bitc, tb, bottom, tau, dirichlet):
    """The bit of both turning kernels against the hole bottom at `bottom` (`reference_rotation.bit_on_bottom`),
    from its `q`, `nf`, tangential force to stop it `ptb` and old wall speed `vt_old`; `tb` the bit's torque
    -> (v, omega, axial friction, WOB)."""
    fb, fsb = mud * nf, mus * nf * STICK_FACTOR
    va_f, vt_f, fa_f, _ = friction_pair(q, ptb, ma, mt, imt, fb, fsb, v_old, vt_old, invd)
    vc = (bottom - wb) / tau
    fbit = ti.select(bitc == ROTATING, tb * irc, 0.0)
    s_still = stick_slip_1d(ptb, fb + fbit, fsb + fbit, vt_old, mt)
    hold = mus * nf  # the wall's static disk, the bit's turning first (reference_rotation.bit_on_bottom)
    ftw = ti.min(ti.max(ti.abs(ptb) - fbit, 0.0), hold)
    cap = ti.sqrt(ti.max(hold * hold - ftw * ftw, 0.0))
    fa_still = ti.select(s_still == 0.0, vclip(q, -cap, cap), 0.0)
    held = ti.abs(ptb) <= fbit
    s_mov = ti.select(held, 0.0, slide_one(ptb - fbit * sgn(ptb), mt, fb, vc, vt_old))
    fa_mov = ti.select(s_mov == 0.0, fb * sgn(vc), fb * vc / ti.sqrt(vc * vc + s_mov * s_mov))
    s = ti.select(vc == 0.0, s_still, s_mov)
    fc = ti.select(vc == 0.0, fa_still, fa_mov)
    wob_c = q - fc - vc / invd
    contact_on = (dirichlet == 1) | (wb + tau * va_f > bottom)
    wob = ti.select(contact_on, ti.select(dirichlet == 1, wob_c, ti.max(wob_c, 0.0)), 0.0)
    vt = ti.select(contact_on, s, vt_f)
    return ti.select(contact_on, vc, va_f), vt * irc, ti.select(contact_on, fc, fa_f), wob


class RotationKernel:
    """The axial-torsional kernel and its host side; mixed into `Engine`, whose axial fields and helpers it uses."""

    def _rotation_fields(self) -> None:
        """The torsional fields, at the engine's capacity, allocated at the first turning batch."""
        if getattr(self, "rt", None) is not None:
            return
        L, f64 = LANES, ti.f64
        self.rt = ti.Matrix.field(R_SLOTS, L, f64)
        fb = ti.FieldsBuilder()
        fb.dense(ti.i, self.cap_g).dense(ti.j, self.cap_n).place(self.rt)
        self._rt_tree = fb.finalize()
        # the node slots in two nested dense levels as the axial ones (engine.py); the rest plain fields
        self.rins = ti.Matrix.field(Q_SLOTS, L, f64, shape=self.cap_g)
        for name in ROT_SERIES:
            setattr(self, "rs_" + name, ti.field(f64, shape=(self.cap_g * L, SAMPLES_PER_CHUNK)))

    def _load_rotation(self, batch, pad: np.ndarray, G: int) -> None:
        """The torsional slots of one turning batch (its instances in groups 0 .. G-1, top node 0)."""
        self._rotation_fields()
        rb = batch.rot
        N = batch.n_nodes
        rt = np.zeros((G, N, R_SLOTS, LANES))
        omega0 = np.repeat(rb.omega0_rad_s[:, None], N, axis=1)
        for slot, a in ((R_OM, omega0), (R_GJH, rb.gj_h), (R_M0, rb.m0_n_m), (R_CTM, rb.ct_minus),
                        (R_INVDT, rb.inv_dt), (R_RC, rb.rc_m), (R_IRC, rb.inv_rc), (R_MA, 1.0 / batch.inv_d),
                        (R_MT, 1.0 / (rb.rc_m * rb.rc_m * rb.inv_dt)), (R_IMT, rb.rc_m * rb.rc_m * rb.inv_dt),
                        (R_TW0, rb.twist0_rad)):
            rt[:, :, slot] = to_lanes(a, pad, G)
        self._put_rt(rt)
        q = np.zeros(self.rins.shape + (Q_SLOTS, LANES))
        for slot, a in ((Q_TOP, rb.top_code), (Q_BIT, rb.bit_code), (Q_OMTOP, rb.omega_top_rad_s),
                        (Q_AMP, rb.amplitude_rad), (Q_PER, rb.period_s), (Q_START, rb.start_s), (Q_RAMP, rb.ramp_s),
                        (Q_TOBM, rb.bit_torque_m), (Q_WOBP, batch.initial_wob_n),
                        (Q_MTOP, rb.surface_torque0_n_m)):
            q[:G, slot] = to_lanes(np.asarray(a, dtype=float), pad, G)
        self.rins.from_numpy(q)

    def _read_rotation(self, batch, rr: RawRotation, rows: np.ndarray) -> None:
        """The torsional accumulators of the loaded turning batch (its slots `rows`)."""
        G, N = self._groups, batch.n_nodes
        rt = np.empty((G, N, R_SLOTS, LANES))
        self._get_rt(rt)

        def per_instance(x):  # (G, N, L) -> (B, N)
            return np.ascontiguousarray(np.moveaxis(x, -1, 1).reshape(G * LANES, N)[rows])

        rr.max_omega_eval_rad_s = per_instance(rt[:, :, R_OMAX])
        rr.sum_omega2_eval = per_instance(rt[:, :, R_OM2])
        q = np.moveaxis(self.rins.to_numpy()[:G], -1, 1).reshape(G * LANES, Q_SLOTS)[rows]
        rr.torque_sum_n_m, rr.torque_max_abs_n_m = q[:, Q_TSUM].copy(), q[:, Q_TMAX].copy()
        rr.toolface_ref_rad, rr.toolface_excursion_rad = q[:, Q_TFREF].copy(), q[:, Q_TFEXC].copy()

    def _read_rotation_series(self, rr: RawRotation, rows: np.ndarray, s0: int, ns: int) -> None:
        for name in ROT_SERIES:
            getattr(rr, name)[:, s0:s0 + ns] = getattr(self, "rs_" + name).to_numpy()[rows, :ns]

    @ti.kernel
    def _put_rt(self, a: ti.types.ndarray(dtype=ti.f64, ndim=4)):
        for g, p in ti.ndrange(a.shape[0], a.shape[1]):
            for c in ti.static(range(R_SLOTS)):
                for ln in ti.static(range(LANES)):
                    self.rt[g, p][c, ln] = a[g, p, c, ln]

    @ti.kernel
    def _get_rt(self, a: ti.types.ndarray(dtype=ti.f64, ndim=4)):
        for g, p in ti.ndrange(a.shape[0], a.shape[1]):
            for c in ti.static(range(R_SLOTS)):
                for ln in ti.static(range(LANES)):
                    a[g, p, c, ln] = self.rt[g, p][c, ln]

    @ti.func
    def lr(self, g, p, c: ti.template()):
        return ti.Vector([self.rt[g, p][c, ln] for ln in ti.static(range(LANES))])

    @ti.func
    def sr(self, g, p, c: ti.template(), x):
        for ln in ti.static(range(LANES)):
            self.rt[g, p][c, ln] = x[ln]

    @ti.func
    def lq(self, g, c: ti.template()):
        return ti.Vector([self.rins[g][c, ln] for ln in ti.static(range(LANES))])

    @ti.func
    def sq(self, g, c: ti.template(), x):
        for ln in ti.static(range(LANES)):
            self.rins[g][c, ln] = x[ln]

    @ti.func
    def axial_loads(self, g, p, r, tn, rec, hthr_rec):
        """The node's axial force to stop it and contact force: (q, N, v_old). Straight hole without helical
        contact in every lane: the constant |lat| (the contact force's sqrt gives it exactly there)."""
        v_old = self.ld(g, p, N_V)
        ka, kp, hc = self.ld(g, p, N_KA), self.ld(g, p, N_KP), self.ld(g, p, N_HC)
        nf = self.ld(g, p, N_NF0)
        if not all_lanes((ka == 0.0) & (kp == 0.0) & (hc == 0.0)):
            nf = contact(tn, ka, kp, self.ld(g, p, N_LATS)) + helical_force(tn, hc, rec <= hthr_rec)
        return r + self.ld(g, p, N_CM) * v_old, nf, v_old

    @ti.func
    def torsion_loads(self, g, p, nf, rtq):
        """Node p's torque to stop it `qt`, its tangential force at r_c `pt`, friction limits and wall speed:
        (qt, pt, mu_d N, mu_s N (1 + tol), r_c omega_old)."""
        rc = self.lr(g, p, R_RC)
        qt = rtq + self.lr(g, p, R_CTM) * self.lr(g, p, R_OM)
        f, fs = self.ld(g, p, N_MUD) * nf, self.ld(g, p, N_MUS) * nf * STICK_FACTOR
        return qt, qt * self.lr(g, p, R_IRC), f, fs, rc * self.lr(g, p, R_OM)

    @ti.func
    def node_friction(self, g, p, q, pt, f, fs, v_old, vt_old):
        """`friction_pair` with node p's step masses -> (v, r_c omega, axial friction)."""
        va, vt, fa, _ = friction_pair(q, pt, self.lr(g, p, R_MA), self.lr(g, p, R_MT), self.lr(g, p, R_IMT), f, fs,
                                      v_old, vt_old, self.ld(g, p, N_INVD))
        return va, vt, fa

    @ti.func
    def record_omega(self, g, p, om, ev):
        self.sr(g, p, R_OMAX, ti.select(ev, vmax(self.lr(g, p, R_OMAX), ti.abs(om)), self.lr(g, p, R_OMAX)))
        self.sr(g, p, R_OM2, self.lr(g, p, R_OM2) + ti.select(ev, om * om, 0.0))

    @ti.func
    def move_node(self, g, p, w0, v_new, phi0, om_new, tau):
        self.st(g, p, N_V, v_new)
        self.st(g, p, N_W, w0 + tau * v_new)
        self.sr(g, p, R_OM, om_new)
        self.sr(g, p, R_PHI, phi0 + tau * om_new)

    @ti.func
    def rot_top(self, g, k, tau, ton, ev, mode: ti.template()):
        """The top node: its rotation prescribed -> (v, element 0's tension and torque increments)."""
        w0, phi0 = self.ld(g, 0, N_W), self.lr(g, 0, R_PHI)
        d_right = self.ld(g, 0, N_EAH) * (self.ld(g, 1, N_W) - w0)
        t_right = self.lr(g, 0, R_GJH) * (self.lr(g, 1, R_PHI) - phi0)
        tn = self.ld(g, 0, N_TN0) + d_right
        q, nf, v_old = self.axial_loads(g, 0, self.ld(g, 0, N_R0) + d_right + self.ld(g, 0, N_F), tn, tn,
                                        self.ld(g, 0, N_HTHR))
        qt = self.lr(g, 0, R_M0) + t_right + self.lr(g, 0, R_CTM) * self.lr(g, 0, R_OM)
        va, om_new, fa, mtop = top_turn(
            k, tau, q, nf, qt, v_old, self.ld(g, 0, N_MUS), self.ld(g, 0, N_MUD), self.ld(g, 0, N_INVD),
            self.lr(g, 0, R_RC), self.lr(g, 0, R_IRC), self.lr(g, 0, R_MA), self.lr(g, 0, R_INVDT), self.lq(g, Q_TOP),
            self.lq(g, Q_OMTOP), self.lq(g, Q_AMP), self.lq(g, Q_PER), self.lq(g, Q_START), self.lq(g, Q_RAMP), False)
        self.sq(g, Q_MTOP, mtop)
        self.move_node(g, 0, w0, va, phi0, om_new, tau)
        self.record_omega(g, 0, om_new, ev)
        self.record(g, 0, va, v_old, tn, fa, nf, ton, ev, mode, True)
        return va, d_right, t_right

    @ti.func
    def rot_interior(self, g, p, d_left, t_left, w0, phi0, tau, ton, ev, mode: ti.template()):
        """Interior node p in place (w0, phi0 its old values, carried) -> (element p's increments, old w, phi of
        p + 1). A node at rest in every lane that stays stuck (|P| within static friction) only records its friction
        and tension (its motion and rotation records would add exact zeros), as the axial kernel's held nodes."""
        w1, phi1 = self.ld(g, p + 1, N_W), self.lr(g, p + 1, R_PHI)
        d_right = self.ld(g, p, N_EAH) * (w1 - w0)
        t_right = self.lr(g, p, R_GJH) * (phi1 - phi0)
        ds = d_left + d_right
        r = self.ld(g, p, N_R0) + d_right - d_left + self.ld(g, p, N_F)
        q, nf, v_old = self.axial_loads(g, p, r, self.ld(g, p, N_TN0) + 0.5 * ds, ds, self.ld(g, p, N_HTHR))
        rtq = self.lr(g, p, R_M0) + t_right - t_left
        qt, pt, f, fs, vt_old = self.torsion_loads(g, p, nf, rtq)
        if all_lanes((pt == 0.0) & (vt_old == 0.0)):  # no torsion in any lane: the axial law (friction_pair's)
            va, fa = friction_stick_slip_ff(q, f, fs, v_old, self.ld(g, p, N_INVD))
            self.st(g, p, N_V, va)
            self.st(g, p, N_W, w0 + tau * va)
            self.record(g, p, va, v_old, ds, fa, nf, ton, ev, mode, True)
        elif all_lanes((v_old == 0.0) & (vt_old == 0.0) & (ti.sqrt(q * q + pt * pt) <= fs)):
            self.record_friction(g, p, q, nf, ev, mode, True)
            self.record_tension(g, p, ds, ton, ev, mode)
        else:
            va, vt, fa = self.node_friction(g, p, q, pt, f, fs, v_old, vt_old)
            om_new = vt * self.lr(g, p, R_IRC)
            self.move_node(g, p, w0, va, phi0, om_new, tau)
            self.record_omega(g, p, om_new, ev)
            self.record(g, p, va, v_old, ds, fa, nf, ton, ev, mode, True)
        return d_right, t_right, w1, phi1

    @ti.func
    def rot_bit(self, g, b, d_left, t_left, bottom, tau, dirichlet, ton, ev, mode: ti.template()):
        """The bit node against the hole bottom (`reference_rotation.bit_on_bottom`) -> the WOB."""
        wb, phi0 = self.ld(g, b, N_W), self.lr(g, b, R_PHI)
        tn = self.ld(g, b, N_TN0) + d_left
        q, nf, v_old = self.axial_loads(g, b, self.ld(g, b, N_R0) - d_left + self.ld(g, b, N_F), tn, tn,
                                        self.ld(g, b, N_HTHR))
        bitc = self.lq(g, Q_BIT)
        tb = self.lq(g, Q_TOBM) * ti.max(self.lq(g, Q_WOBP), 0.0)  # no bit torque from a pull (Dirichlet)
        rtq = self.lr(g, b, R_M0) - t_left - ti.select(bitc == MOTOR, tb, 0.0)
        _, ptb, _, _, vt_old = self.torsion_loads(g, b, nf, rtq)
        v_new, om_new, fa, wob = bit_turn(
            q, nf, ptb, vt_old, wb, v_old, self.ld(g, b, N_MUS), self.ld(g, b, N_MUD), self.ld(g, b, N_INVD),
            self.lr(g, b, R_MA), self.lr(g, b, R_MT), self.lr(g, b, R_IMT), self.lr(g, b, R_IRC), bitc, tb, bottom,
            tau, dirichlet)
        self.move_node(g, b, wb, v_new, phi0, om_new, tau)
        self.sq(g, Q_WOBP, wob)
        self.record_omega(g, b, om_new, ev)
        self.record(g, b, v_new, v_old, tn, fa, nf, ton, ev, mode, True)
        return wob

    @ti.func
    def rot_window(self, g, b, ev):
        """The window's surface torque sum and peak |M| and the toolface excursion, after a step."""
        m = self.lq(g, Q_MTOP)
        self.sq(g, Q_TSUM, self.lq(g, Q_TSUM) + ti.select(ev, m, 0.0))
        self.sq(g, Q_TMAX, ti.select(ev, vmax(self.lq(g, Q_TMAX), ti.abs(m)), self.lq(g, Q_TMAX)))
        exc = ti.abs(self.lr(g, b, R_TW0) + self.lr(g, b, R_PHI) - self.lq(g, Q_TFREF))
        self.sq(g, Q_TFEXC, ti.select(ev, vmax(self.lq(g, Q_TFEXC), exc), self.lq(g, Q_TFEXC)))

    @ti.func
    def rot_samples(self, g, s, b):
        m = self.lq(g, Q_MTOP)
        for ln in ti.static(range(LANES)):
            i = g * LANES + ln
            self.rs_surface_torque_n_m[i, s] = m[ln]
            self.rs_top_rotation_rad[i, s] = self.rt[g, 0][R_TW0, ln] + self.rt[g, 0][R_PHI, ln]
            self.rs_bit_rotation_rad[i, s] = self.rt[g, b][R_TW0, ln] + self.rt[g, b][R_PHI, ln]
            self.rs_top_omega_rad_s[i, s] = self.rt[g, 0][R_OM, ln]
            self.rs_bit_omega_rad_s[i, s] = self.rt[g, b][R_OM, ln]

    @ti.func
    def rot_group(self, g, k0, nsteps, s_base, N, S, tau, every, fold, mode: ti.template()):
        """Steps k0 .. k0 + nsteps - 1 of group g."""
        kon, kev, kmid = self.ld_insi(g, J_KON), self.ld_insi(g, J_KEV), self.ld_insi(g, J_KMID)
        dirichlet, rop = self.ld_insi(g, J_DIR), self.ld_ins(g, I_ROP)
        wsum, wsum2 = self.ld_ins(g, I_WSUM), self.ld_ins(g, I_WSUM2)
        wmin, wmax, wsuml = self.ld_ins(g, I_WMIN), self.ld_ins(g, I_WMAX), self.ld_ins(g, I_WSUML)
        for kk in range(nsteps):
            k = k0 + kk
            _, ev, ton = phase_flags(k, kon, kev, fold)
            self.sq(g, Q_TFREF, ti.select(k == kev, self.lr(g, N - 1, R_TW0) + self.lr(g, N - 1, R_PHI),
                                          self.lq(g, Q_TFREF)))
            self.tool_forces(g, k * tau, S)
            v_top, d_left, t_left = self.rot_top(g, k, tau, ton, ev, mode)
            w_c, phi_c = self.ld(g, 1, N_W), self.lr(g, 1, R_PHI)
            for p in range(1, N - 1):
                d_left, t_left, w_c, phi_c = self.rot_interior(g, p, d_left, t_left, w_c, phi_c, tau, ton, ev, mode)
            wob = self.rot_bit(g, N - 1, d_left, t_left, rop * ((k + 1) * tau), tau, dirichlet, ton, ev, mode)
            self.clear_tool_forces(g, S)
            self.rot_window(g, N - 1, ev)
            wsum, wsum2, wmin, wmax, wsuml = wob_sums(wsum, wsum2, wmin, wmax, wsuml, wob, ev, k >= kmid,
                                                      mode == M_MIXED)
            if (k + 1) % every == 0:
                s = (k + 1) // every - s_base - 1
                self.samples(g, s, 0, N, wob, v_top)
                self.rot_samples(g, s, N - 1)
        for c, x in ti.static(zip((I_WSUM, I_WSUM2, I_WMIN, I_WMAX, I_WSUML), (wsum, wsum2, wmin, wmax, wsuml))):
            self.st_ins(g, c, x)

    @ti.kernel
    def _advance_rot(self, k0: ti.i32, nsteps: ti.i32, s_base: ti.i32, G: ti.i32, N: ti.i32, S: ti.i32, tau: ti.f64,
                     every: ti.i32, fold: ti.i32, mode: ti.template()):
        """Steps k0 .. k0 + nsteps - 1 of every group of a turning batch (one node count, top node 0) on the CPU: one
        group per task (block_dim 1, as the axial kernel). A GPU arch runs `_advance_block_rot` (gpu_rotation.py)."""
        ti.loop_config(block_dim=1)
        for g in range(G):
            self.rot_group(g, k0, nsteps, s_base, N, S, tau, every, fold, mode)
