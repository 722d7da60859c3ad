"""The turning kernel's GPU shape (`GpuRotationKernel._advance_block_rot`, a part of `Engine`): one thread block per
instance, as the axial GPU kernel (`gpu.py`), each node's rotation beside its displacement (engineering.md §18).

The per-node physics is the CPU turning kernel's (`rotation.py`: the kinetic roots, the 2-D friction, the top's
rotation), its lane functions on scalars; every node takes the general body (the CPU kernel's shortcuts are
bit-identical to it). A thread holds its nodes' state, constants and accumulators in registers through a launch;
neighbour displacements and rotations pass through block shared memory (one array), double-buffered by step parity
(one barrier per step, `gpu.py`'s argument). Thread 0 (node 0) holds the top drive's torque and the window's torque
sums, the bit's thread the toolface reference and excursion and the last WOB (a motor's torque comes from it). A
turning batch has one node count and top node 0.
"""

from .backend import taichi
from .gpu import node_records
from .layout import (
    LANES,
    STICK_FACTOR,
)
from .physics import (
    helical_force,
    lane,
    node_loads,
    set_lane,
    shaker_force,
    vmax,
)
from .rotation import (
    MOTOR,
    Q_AMP,
    Q_BIT,
    Q_MTOP,
    Q_OMTOP,
    Q_PER,
    Q_RAMP,
    Q_START,
    Q_TFEXC,
    Q_TFREF,
    Q_TMAX,
    Q_TOBM,
    Q_TOP,
    Q_TSUM,
    Q_WOBP,
    R_CTM,
    R_GJH,
    R_IMT,
    R_INVDT,
    R_IRC,
    R_M0,
    R_MA,
    R_MT,
    R_OM,
    R_OM2,
    R_OMAX,
    R_PHI,
    R_RC,
    R_TW0,
    bit_turn,
    friction_pair,
    top_turn,
)
from .step import phase_flags, wob_sums

ti = taichi()

ROT_LOADED = (R_PHI, R_OM, R_GJH, R_M0, R_CTM, R_RC, R_IRC, R_MA, R_MT, R_IMT, R_TW0, R_OMAX, R_OM2)
"""The torsional node slots a thread holds in registers, in `block_load_rot`'s order (then p - 1's GJ/h)."""
ROT_SAVED = (R_PHI, R_OM, R_OMAX, R_OM2)
"""Those it writes back: the rotation, its speed and the window's max |omega| and sum of omega^2."""


@ti.func
def interior_rot(w0, w_up, w_dn, phi0, ph_up, ph_dn, v_old, om_old, f, eah, eahl, r0, tn0, ka, kp, lats, hc, hthr, cm,
                 invd, mus, mud, gjh, gjhl, m0, ctm, rc, irc, ma, mt, imt):
    """`RotationKernel.rot_interior`'s general body -> (v, omega, tension record ds, axial friction, N)."""
    d_left, d_right = eahl * (w0 - w_up), eah * (w_dn - w0)
    t_left, t_right = gjhl * (phi0 - ph_up), gjh * (ph_dn - phi0)
    ds = d_left + d_right
    tn = tn0 + 0.5 * ds
    q, nf = node_loads(r0 + d_right - d_left + f, v_old, cm, tn, ka, kp, lats, helical_force(tn, hc, ds <= hthr))
    qt = m0 + t_right - t_left + ctm * om_old
    va, vt, fa, _ = friction_pair(q, qt * irc, ma, mt, imt, mud * nf, mus * nf * STICK_FACTOR, v_old, rc * om_old,
                                  invd)
    return va, vt * irc, ds, fa, nf


@ti.func
def top_rot(k, tau, w0, w_dn, phi0, ph_dn, v_old, om_old, f, eah, r0, tn0, ka, kp, lats, hc, hthr, cm, invd, mus, mud,
            gjh, m0, ctm, rc, irc, ma, invdt, top, omt, amp, per, start, ramp, poly_sin: ti.template()):
    """`RotationKernel.rot_top`: the top node, its rotation prescribed -> (v, omega, T, axial friction, N, the top
    drive's torque)."""
    d_right, t_right = eah * (w_dn - w0), gjh * (ph_dn - phi0)
    tn = tn0 + d_right
    q, nf = node_loads(r0 + d_right + f, v_old, cm, tn, ka, kp, lats, helical_force(tn, hc, tn <= hthr))
    va, om_new, fa, mtop = top_turn(k, tau, q, nf, m0 + t_right + ctm * om_old, v_old, mus, mud, invd, rc, irc, ma,
                                    invdt, top, omt, amp, per, start, ramp, poly_sin)
    return va, om_new, tn, fa, nf, mtop


@ti.func
def bit_rot(wb, w_up, phi0, ph_up, v_old, om_old, f, eahl, r0, tn0, ka, kp, lats, hc, hthr, cm, invd, mus, mud, gjhl,
            m0, ctm, rc, irc, ma, mt, imt, bitc, tobm, wobp, bottom, tau, dirichlet):
    """`RotationKernel.rot_bit`: the bit against the hole bottom -> (v, omega, T, axial friction, N, WOB)."""
    d_left, t_left = eahl * (wb - w_up), gjhl * (phi0 - ph_up)
    tn = tn0 + d_left
    q, nf = node_loads(r0 - d_left + f, v_old, cm, tn, ka, kp, lats, helical_force(tn, hc, tn <= hthr))
    tb = tobm * ti.max(wobp, 0.0)  # no bit torque from a pull (Dirichlet)
    qt = m0 - t_left - ti.select(bitc == MOTOR, tb, 0.0) + ctm * om_old
    v_new, om_new, fa, wob = bit_turn(q, nf, qt * irc, rc * om_old, wb, v_old, mus, mud, invd, ma, mt, imt, irc, bitc,
                                      tb, bottom, tau, dirichlet)
    return v_new, om_new, tn, fa, nf, wob


class GpuRotationKernel:
    """The turning kernel's GPU shape; mixed into `Engine` (its axial fields, `GpuKernel.block_load` / `block_save`
    and `RotationKernel`'s torsional fields)."""

    @ti.func
    def block_load_rot(self, g, ln, n, t, T: ti.template(), NPT: ti.template()):
        """Thread t's nodes' torsional slots (ROT_LOADED, one NPT-vector each, in its order), then the upper
        neighbours' GJ/h."""
        zero = ti.Vector([0.0] * NPT)
        phi, om, gjh, m0, ctm, rc, irc, ma, mt, imt, tw0, omx, om2, gjhl = (zero, zero, zero, zero, zero, zero, zero,
                                                                           zero, zero, zero, zero, zero, zero, zero)
        for j in ti.static(range(NPT)):
            p = ti.min(t + j * T, n - 1)
            q = ti.Vector([g, p])
            for x, c in ti.static(zip((phi, om, gjh, m0, ctm, rc, irc, ma, mt, imt, tw0, omx, om2), ROT_LOADED)):
                x[j] = lane(self.rt, q, c, ln)
            gjhl[j] = lane(self.rt, ti.Vector([g, ti.max(p - 1, 0)]), R_GJH, ln)
        return phi, om, gjh, m0, ctm, rc, irc, ma, mt, imt, tw0, omx, om2, gjhl

    @ti.kernel
    def _advance_block_rot(self, k0: ti.i32, nsteps: ti.i32, s_base: ti.i32, B: ti.i32, N: ti.i32, S: ti.i32,
                           tau: ti.f64, every: ti.i32, fold: ti.i32, T: ti.template(), NPT: ti.template(),
                           poly_sin: ti.template()):
        """GPU shape of `_advance_rot`: instance i is thread block i, its T threads own nodes t, t + T, ... (NPT
        each), as `_advance_block`."""
        M = ti.static(T * NPT)
        SC = ti.static(self.cap_s)
        ti.loop_config(block_dim=T)
        for i, t in ti.ndrange(B, T):
            # displacements [0, 2M) and rotations [2M, 4M) in one array: Taichi's CUDA backend makes a single array
            # over 48 KiB dynamic shared memory (up to the device's limit), while two static ones must share 48 KiB
            # (some 1500 nodes)
            nsh = ti.simt.block.SharedArray((4 * M,), ti.f64)
            fsh = ti.simt.block.SharedArray((2 * SC,), ti.f64)
            s_fu = ti.simt.block.SharedArray((SC,), ti.f64)
            s_fl = ti.simt.block.SharedArray((SC,), ti.f64)
            s_ju = ti.simt.block.SharedArray((SC,), ti.i32)
            s_jl = ti.simt.block.SharedArray((SC,), ti.i32)
            s_on = ti.simt.block.SharedArray((SC,), ti.i32)
            cnt = ti.simt.block.SharedArray((1,), ti.i32)
            g = i // LANES
            ln = i % LANES
            n = N
            (rop, freq, u0, kon, kev, kmid, dirichlet, shape, wsum, wsum2, wmin, wmax,
             wsuml) = self.block_instance(g, ln)
            top, bitc = lane(self.rins, g, Q_TOP, ln), lane(self.rins, g, Q_BIT, ln)
            omt, amp = lane(self.rins, g, Q_OMTOP, ln), lane(self.rins, g, Q_AMP, ln)
            per, start = lane(self.rins, g, Q_PER, ln), lane(self.rins, g, Q_START, ln)
            ramp = lane(self.rins, g, Q_RAMP, ln)
            tobm, invdt = lane(self.rins, g, Q_TOBM, ln), lane(self.rt, ti.Vector([g, 0]), R_INVDT, ln)
            wobp, mtop = lane(self.rins, g, Q_WOBP, ln), lane(self.rins, g, Q_MTOP, ln)
            tsum, tmax = lane(self.rins, g, Q_TSUM, ln), lane(self.rins, g, Q_TMAX, ln)
            tfref, tfexc = lane(self.rins, g, Q_TFREF, ln), lane(self.rins, g, Q_TFEXC, ln)
            amp_s, delay = self.block_shakers(g, ln, 0, t, S, s_fu, s_fl, s_ju, s_jl, s_on, cnt)
            ti.simt.block.sync()
            (w, v, invd, cm, r0, eah, tn0, ka, kp, lats, hthr, hc, vmx, v2s, amx, a2s, tmx, tmn, temx, temn, ffs, nfs,
             hcnt, vme, v2e, ame, a2e, eahl, mus, mud) = self.block_load(g, ln, 0, n, t, T, NPT)
            (phi, om, gjh, m0, ctm, rc, irc, ma, mt, imt, tw0, omx, om2,
             gjhl) = self.block_load_rot(g, ln, n, t, T, NPT)
            tool = self.block_tools(n, t, S, T, NPT, s_ju, s_jl, s_on)
            wob, v_top = 0.0, 0.0
            for kk in range(nsteps):
                k = k0 + kk
                buf = kk % 2
                _, ev, ton = phase_flags(k, kon, kev, fold)
                if t < S:
                    fsh[buf * SC + t] = shaker_force(amp_s, k * tau - delay, shape, freq, poly_sin)
                for j in ti.static(range(NPT)):
                    nsh[buf * M + t + j * T] = w[j]
                    nsh[2 * M + buf * M + t + j * T] = phi[j]
                ti.simt.block.sync()
                for j in ti.static(range(NPT)):
                    p = t + j * T
                    if p < n:
                        f = 0.0
                        if tool[j]:
                            f = self.tool_force(p, S, fsh, buf * SC, s_fu, s_fl, s_ju, s_jl)
                        w0, v_old, phi0, om_old = w[j], v[j], phi[j], om[j]
                        up, dn = buf * M + ti.max(p - 1, 0), buf * M + ti.min(p + 1, n - 1)
                        w_up, w_dn, ph_up, ph_dn = nsh[up], nsh[dn], nsh[2 * M + up], nsh[2 * M + dn]
                        v_new, om_new, rec, ff, nf = v_old, om_old, 0.0, 0.0, 0.0
                        if p == 0:
                            v_new, om_new, rec, ff, nf, mtop = top_rot(
                                k, tau, w0, w_dn, phi0, ph_dn, v_old, om_old, f, eah[j], r0[j], tn0[j], ka[j],
                                kp[j], lats[j], hc[j], hthr[j], cm[j], invd[j], mus[j], mud[j], gjh[j], m0[j], ctm[j],
                                rc[j], irc[j], ma[j], invdt, top, omt, amp, per, start, ramp, poly_sin)
                            v_top = v_new
                            tsum = tsum + ti.select(ev, mtop, 0.0)
                            tmax = ti.select(ev, vmax(tmax, ti.abs(mtop)), tmax)
                        elif p == n - 1:
                            if k == kev:  # the toolface's reference: the bit's rotation as the window opens
                                tfref = tw0[j] + phi0
                            v_new, om_new, rec, ff, nf, wob = bit_rot(
                                w0, w_up, phi0, ph_up, v_old, om_old, f, eahl[j], r0[j], tn0[j], ka[j], kp[j],
                                lats[j], hc[j], hthr[j], cm[j], invd[j], mus[j], mud[j], gjhl[j], m0[j], ctm[j], rc[j],
                                irc[j], ma[j], mt[j], imt[j], bitc, tobm, wobp, rop * ((k + 1) * tau), tau, dirichlet)
                            wobp = wob
                        else:
                            v_new, om_new, rec, ff, nf = interior_rot(
                                w0, w_up, w_dn, phi0, ph_up, ph_dn, v_old, om_old, f, eah[j], eahl[j], r0[j],
                                tn0[j], ka[j], kp[j], lats[j], hc[j], hthr[j], cm[j], invd[j], mus[j], mud[j], gjh[j],
                                gjhl[j], m0[j], ctm[j], rc[j], irc[j], ma[j], mt[j], imt[j])
                        (vmx[j], v2s[j], amx[j], a2s[j], vme[j], v2e[j], ame[j], a2e[j], ffs[j], nfs[j], hcnt[j],
                         tmx[j], tmn[j], temx[j], temn[j]) = node_records(
                            vmx[j], v2s[j], amx[j], a2s[j], vme[j], v2e[j], ame[j], a2e[j], ffs[j], nfs[j], hcnt[j],
                            tmx[j], tmn[j], temx[j], temn[j], v_new, v_old, rec, ff, nf, hthr[j], ton, ev)
                        omx[j] = ti.select(ev, vmax(omx[j], ti.abs(om_new)), omx[j])
                        om2[j] = om2[j] + ti.select(ev, om_new * om_new, 0.0)
                        v[j], w[j] = v_new, w0 + tau * v_new
                        om[j], phi[j] = om_new, phi0 + tau * om_new
                        if p == n - 1:
                            tfexc = ti.select(ev, vmax(tfexc, ti.abs(tw0[j] + phi[j] - tfref)), tfexc)
                wsum, wsum2, wmin, wmax, wsuml = wob_sums(wsum, wsum2, wmin, wmax, wsuml, wob, ev, k >= kmid, True)
                if (k + 1) % every == 0:
                    s = (k + 1) // every - s_base - 1
                    self.block_samples(i, s, n, t, T, NPT, v, w[0], u0, v_top, wob, cnt)
                    if t == 0:
                        self.rs_surface_torque_n_m[i, s] = mtop
                        self.rs_top_rotation_rad[i, s] = tw0[0] + phi[0]
                        self.rs_top_omega_rad_s[i, s] = om[0]
                    for j in ti.static(range(NPT)):
                        if t + j * T == n - 1:
                            self.rs_bit_rotation_rad[i, s] = tw0[j] + phi[j]
                            self.rs_bit_omega_rad_s[i, s] = om[j]
            self.block_save(g, ln, 0, n, t, T, NPT, (w, v, vmx, v2s, amx, a2s, tmx, tmn, temx, temn, ffs, nfs, hcnt,
                                                     vme, v2e, ame, a2e), (wsum, wsum2, wmin, wmax, wsuml))
            for j in ti.static(range(NPT)):
                p = t + j * T
                if p < n:
                    for c, x in ti.static(zip(ROT_SAVED, (phi, om, omx, om2))):
                        set_lane(self.rt, ti.Vector([g, p]), c, ln, x[j])
            if t == 0:
                for c, x in ti.static(zip((Q_MTOP, Q_TSUM, Q_TMAX), (mtop, tsum, tmax))):
                    set_lane(self.rins, g, c, ln, x)
            if t == (n - 1) % T:
                for c, x in ti.static(zip((Q_WOBP, Q_TFREF, Q_TFEXC), (wobp, tfref, tfexc))):
                    set_lane(self.rins, g, c, ln, x)
