"""The GPU kernel (`GpuKernel._advance_block`, a part of `Engine`): one thread block per instance.

Runs on cuda and, through Vulkan (float64 shaders), on any Vulkan device (Mesa's lavapipe in the tests).
Same per-node physics (`physics.py`) as the CPU kernel, on scalars.
"""

from .backend import taichi
from .layout import (
    BLOCK_LOADED,
    BLOCK_SAVED,
    H_AMP,
    H_DELAY,
    H_FL,
    H_FU,
    I_FREQ,
    I_ROP,
    I_U0,
    I_WMAX,
    I_WMIN,
    I_WSUM,
    I_WSUM2,
    I_WSUML,
    J_DIR,
    J_KEV,
    J_KMID,
    J_KON,
    J_SHAPE,
    K_JL,
    K_JU,
    LANES,
    N_EAH,
    N_MUD,
    N_MUS,
)
from .physics import (
    accumulate,
    bit_contact,
    friction_force,
    helical_force,
    lane,
    node_velocity,
    set_lane,
    shaker_force,
    vmax,
    vmin,
)

ti = taichi()


class GpuKernel:
    """The GPU kernel; mixed into `Engine`, whose fields it uses."""

    @ti.kernel
    def _advance_block(self, k0: ti.i32, nsteps: ti.i32, s_base: ti.i32, B: ti.i32, N: ti.i32, S: ti.i32,
                       tau: ti.f64, every: ti.i32, law: ti.template(), fold: ti.template(), T: ti.template(),
                       NPT: ti.template(), poly_sin: ti.template()):
        """GPU shape of `_advance`: instance i is thread block i, its T threads own nodes t, t + T, ...
        (NPT each), holding their constants, state and accumulators in registers through the time loop.

        Neighbour displacements pass through block shared memory, double-buffered by step parity so one
        barrier per step suffices (a thread writes buffer k % 2 only after every thread has passed the
        barrier of step k - 1, i.e. finished reading buffer k % 2 at step k - 2). The shaker forces of a
        step are computed once, by threads 0..S-1, into shared memory. Per-node physics: the same @ti.func
        as the CPU kernel, on scalars, always with the full contact force (no per-warp branches); the CPU
        kernel's stuck short path and straight-hole constants are bit-identical shortcuts of it. The helical
        contact (engineering.md §14) is always added (an exact zero with the switch off: its coefficient is 0),
        and the window's helical step count tests the tension record against the node's threshold as the CPU
        kernel does.
        """
        M = ti.static(T * NPT)
        SC = ti.static(self.cap_s)
        ti.loop_config(block_dim=T)
        for i, t in ti.ndrange(B, T):
            wsh = ti.simt.block.SharedArray((2 * M,), ti.f64)
            fsh = ti.simt.block.SharedArray((2 * SC,), ti.f64)
            s_fu = ti.simt.block.SharedArray((SC,), ti.f64)
            s_fl = ti.simt.block.SharedArray((SC,), ti.f64)
            s_ju = ti.simt.block.SharedArray((SC,), ti.i32)
            s_jl = ti.simt.block.SharedArray((SC,), ti.i32)
            s_on = ti.simt.block.SharedArray((SC,), ti.i32)
            cnt = ti.simt.block.SharedArray((1,), ti.i32)
            g = i // LANES
            ln = i % LANES
            t0 = self.top_l[g, ln]  # the instance's top node: nodes below it are a shorter batch's inert padding
            n = N - t0  # its node count; p below is its own node index, t0 + p the engine's
            rop, freq, u0 = lane(self.ins, g, I_ROP, ln), lane(self.ins, g, I_FREQ, ln), lane(self.ins, g, I_U0, ln)
            kon, kev = lane(self.insi, g, J_KON, ln), lane(self.insi, g, J_KEV, ln)
            dirichlet, shape = lane(self.insi, g, J_DIR, ln), lane(self.insi, g, J_SHAPE, ln)
            wsum, wsum2 = lane(self.ins, g, I_WSUM, ln), lane(self.ins, g, I_WSUM2, ln)
            wmin, wmax = lane(self.ins, g, I_WMIN, ln), lane(self.ins, g, I_WMAX, ln)
            wsuml, kmid = lane(self.ins, g, I_WSUML, ln), lane(self.insi, g, J_KMID, ln)
            amp, delay = 0.0, 0.0
            if t < S:
                gs = ti.Vector([g, t])
                amp, delay = lane(self.sh, gs, H_AMP, ln), lane(self.sh, gs, H_DELAY, ln)
                s_fu[t], s_fl[t] = lane(self.sh, gs, H_FU, ln), lane(self.sh, gs, H_FL, ln)
                s_ju[t], s_jl[t] = lane(self.shi, gs, K_JU, ln) - t0, lane(self.shi, gs, K_JL, ln) - t0
                s_on[t] = ti.select(amp != 0.0, 1, 0)
            if t == 0:
                cnt[0] = 0
            ti.simt.block.sync()
            zero = ti.Vector([0.0] * NPT)
            w, v, invd, cm, r0, eah, eahl, tn0 = zero, zero, zero, zero, zero, zero, zero, zero
            ka, kp, lats, hthr, hc = zero, zero, zero, zero, zero
            mus, mud = zero, zero  # per node (hole sections, engineering.md §13)
            vmx, v2s, amx, a2s, tmx, tmn, temx, temn = zero, zero, zero, zero, zero, zero, zero, zero
            vme, v2e, ame, a2e, ffs, nfs, hcnt = zero, zero, zero, zero, zero, zero, zero
            tool = ti.Vector([0] * NPT)
            for j in ti.static(range(NPT)):
                p = ti.min(t + j * T, n - 1)  # threads past the bit mirror it and never store
                # (a tuple bound to a name would copy the vectors: the zips name them in place)
                for c, x in ti.static(zip(BLOCK_LOADED, (w, v, invd, cm, r0, eah, tn0, ka, kp, lats, hthr, hc, vmx,
                                                         v2s, amx, a2s, tmx, tmn, temx, temn, ffs, nfs, hcnt, vme,
                                                         v2e, ame, a2e))):
                    x[j] = lane(self.nd, ti.Vector([g, t0 + p]), c, ln)
                eahl[j] = lane(self.nd, ti.Vector([g, t0 + ti.max(p - 1, 0)]), N_EAH, ln)
                mus[j] = lane(self.nd, ti.Vector([g, t0 + p]), N_MUS, ln)
                mud[j] = lane(self.nd, ti.Vector([g, t0 + p]), N_MUD, ln)
                for s in range(S):
                    if s_on[s] == 1 and (p == s_ju[s] or p == s_ju[s] + 1 or p == s_jl[s] or p == s_jl[s] + 1):
                        tool[j] = 1
            wob, v_top = 0.0, 0.0
            for kk in range(nsteps):
                k = k0 + kk
                buf = kk % 2
                on = k >= kon
                ev = k >= kev
                ton = on
                if ti.static(fold):
                    ton = on & (k < kev)
                if t < S:
                    fsh[buf * SC + t] = shaker_force(amp, k * tau - delay, shape, freq, poly_sin)
                for j in ti.static(range(NPT)):
                    wsh[buf * M + t + j * T] = w[j]
                ti.simt.block.sync()
                for j in ti.static(range(NPT)):
                    p = t + j * T
                    if p < n:
                        f = 0.0
                        if tool[j]:
                            # node p's share of the shaker forces, in the CPU kernel's (and reference's) order:
                            # upper j, upper j + 1, lower j, lower j + 1, each over the shakers
                            for s in range(S):
                                if s_ju[s] == p:
                                    f = f + -fsh[buf * SC + s] * (1.0 - s_fu[s])
                            for s in range(S):
                                if s_ju[s] + 1 == p:
                                    f = f + -fsh[buf * SC + s] * s_fu[s]
                            for s in range(S):
                                if s_jl[s] == p:
                                    f = f + fsh[buf * SC + s] * (1.0 - s_fl[s])
                            for s in range(S):
                                if s_jl[s] + 1 == p:
                                    f = f + fsh[buf * SC + s] * s_fl[s]
                        w0 = w[j]
                        d_left = eahl[j] * (w0 - wsh[buf * M + ti.max(p - 1, 0)])
                        d_right = eah[j] * (wsh[buf * M + ti.min(p + 1, n - 1)] - w0)
                        v_old = v[j]
                        v_new = v_old
                        rec = 0.0  # the tension record: ds for interior nodes, the tension at the ends
                        ff, nf = 0.0, 0.0  # the friction applied and the contact force
                        # the helical test on the tension record (T at the ends, ds inside: layout.helical_threshold)
                        hon = False
                        if p == 0:
                            tn = tn0[j] + d_right
                            hon = tn <= hthr[j]
                            q, nf, v_new = node_velocity(r0[j] + d_right + f, v_old, cm[j], invd[j], tn, ka[j],
                                                         kp[j], lats[j], helical_force(tn, hc[j], hon), mus[j],
                                                         mud[j], law)
                            ff = friction_force(q, v_new, mud[j] * nf, nf, mus[j], mud[j], v_old, law)
                            rec = tn
                            v_top = v_new
                        elif p == n - 1:
                            tn = tn0[j] + d_left
                            hon = tn <= hthr[j]
                            q, nfb, vfree = node_velocity(r0[j] - d_left + f, v_old, cm[j], invd[j], tn, ka[j],
                                                          kp[j], lats[j], helical_force(tn, hc[j], hon), mus[j],
                                                          mud[j], law)
                            v_new, wob, ff = bit_contact(q, nfb, mus[j], mud[j], vfree, v_old, invd[j], w0,
                                                         rop * ((k + 1) * tau), tau, dirichlet, law)
                            nf = nfb
                            rec = tn
                        else:
                            ds = d_left + d_right
                            r = r0[j] + d_right - d_left
                            if tool[j]:
                                r = r + f
                            tn = tn0[j] + 0.5 * ds
                            hon = ds <= hthr[j]
                            q, nf, v_new = node_velocity(r, v_old, cm[j], invd[j], tn, ka[j], kp[j], lats[j],
                                                         helical_force(tn, hc[j], hon), mus[j], mud[j], law)
                            ff = friction_force(q, v_new, mud[j] * nf, nf, mus[j], mud[j], v_old, law)
                            rec = ds
                        # before the window into the first set, the window into the second (folded on the host)
                        vmx[j], v2s[j], amx[j], a2s[j] = accumulate(vmx[j], v2s[j], amx[j], a2s[j], v_new, v_old,
                                                                    ton, True)
                        vme[j], v2e[j], ame[j], a2e[j] = accumulate(vme[j], v2e[j], ame[j], a2e[j], v_new, v_old,
                                                                    ev, True)
                        ffs[j] = ffs[j] + ti.select(ev, ff, 0.0)
                        nfs[j] = nfs[j] + ti.select(ev, nf, 0.0)
                        hcnt[j] = hcnt[j] + ti.select(ev & hon, 1.0, 0.0)
                        tmx[j] = ti.select(ton, vmax(tmx[j], rec), tmx[j])
                        tmn[j] = ti.select(ton, vmin(tmn[j], rec), tmn[j])
                        temx[j] = ti.select(ev, vmax(temx[j], rec), temx[j])
                        temn[j] = ti.select(ev, vmin(temn[j], rec), temn[j])
                        v[j] = v_new
                        w[j] = w0 + tau * v_new
                if ev:
                    wsum = wsum + wob
                    wsum2 = wsum2 + wob * wob
                    wmin = ti.min(wmin, wob)
                    wmax = ti.max(wmax, wob)
                wsuml = wsuml + ti.select(k >= kmid, wob, 0.0)
                if (k + 1) % every == 0:
                    s = (k + 1) // every - s_base - 1
                    stuck = 0
                    for j in ti.static(range(NPT)):
                        if t + j * T < n and v[j] == 0.0:
                            stuck += 1
                    ti.atomic_add(cnt[0], stuck)
                    ti.simt.block.sync()
                    if t == 0:
                        self.stuck_fraction[i, s] = cnt[0] / n
                        self.top_velocity_m_s[i, s] = v_top
                        self.top_displacement_m[i, s] = u0 + w[0]
                    for j in ti.static(range(NPT)):
                        if t + j * T == n - 1:
                            self.wob_n[i, s] = wob
                    ti.simt.block.sync()
                    if t == 0:
                        cnt[0] = 0
            for j in ti.static(range(NPT)):
                p = t + j * T
                if p < n:
                    for c, x in ti.static(zip(BLOCK_SAVED, (w, v, vmx, v2s, amx, a2s, tmx, tmn, temx, temn, ffs, nfs,
                                                            hcnt, vme, v2e, ame, a2e))):
                        set_lane(self.nd, ti.Vector([g, t0 + p]), c, ln, x[j])
                if p == n - 1:
                    for c, x in ti.static(zip((I_WSUM, I_WSUM2, I_WMIN, I_WMAX, I_WSUML),
                                              (wsum, wsum2, wmin, wmax, wsuml))):
                        set_lane(self.ins, g, c, ln, x)



