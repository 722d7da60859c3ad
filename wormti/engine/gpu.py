"""The GPU kernel (`GpuKernel._advance_block`, a part of `Engine`): one thread block per instance.

Runs on cuda and, through Vulkan (float64 shaders), on any Vulkan device (Mesa's lavapipe in the tests). The
per-node physics (`physics.py`) and the per-step work (`step.py`) are the CPU kernel's, on scalars; a GPU thread
takes every node through the full contact force (no per-warp branches), of which the CPU kernel's node runs are
bit-identical shortcuts. One variant per law: the phase masks and the window fold are run-time values here.
A launch is three parts: `block_load` (a thread's nodes into registers), the time loop (`gpu_node` per node, the
shaker forces and neighbours through shared memory), `block_save` (the registers back).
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
from .physics import accumulate, friction_force, helical_force, lane, node_velocity, set_lane, shaker_force
from .step import bit_update, phase_flags, shaker_share, tension_extremes, top_update, window_sums, wob_sums

ti = taichi()

@ti.func
def node_records(vmx, v2s, amx, a2s, vme, v2e, ame, a2e, ffs, nfs, hcnt, tmx, tmn, temx, temn, v_new, v_old, rec, ff,
                 nf, hthr, ton, ev):
    """A node's accumulators after a step, in `block_load`'s order (the CPU kernel's `record`, masked): the steps
    before the window (`ton`) into the first set, the window's (`ev`) into the second (folded on the host)."""
    vmx, v2s, amx, a2s = accumulate(vmx, v2s, amx, a2s, v_new, v_old, ton, True)
    vme, v2e, ame, a2e = accumulate(vme, v2e, ame, a2e, v_new, v_old, ev, True)
    ffs, nfs, hcnt = window_sums(ffs, nfs, hcnt, ff, nf, rec <= hthr, ev)
    tmx, tmn, temx, temn = tension_extremes(tmx, tmn, temx, temn, rec, ton, ev)
    return vmx, v2s, amx, a2s, vme, v2e, ame, a2e, ffs, nfs, hcnt, tmx, tmn, temx, temn


class GpuKernel:
    """The GPU kernel; mixed into `Engine`, whose fields it uses."""

    @ti.func
    def block_load(self, g, ln, t0, n, t, T: ti.template(), NPT: ti.template()):
        """Thread t's nodes t, t + T, ... of instance (g, ln) (n nodes below its top node t0; past the bit, the bit's)
        -> one NPT-vector per slot of BLOCK_LOADED, in its order, then the upper neighbours' EA/h and the nodes' own
        static and dynamic friction (hole sections, engineering.md §13)."""
        zero = ti.Vector([0.0] * NPT)
        w, v, invd, cm, r0, eah, eahl, tn0 = zero, zero, zero, zero, zero, zero, zero, zero
        ka, kp, lats, hthr, hc, mus, mud = zero, zero, zero, zero, zero, zero, zero
        vmx, v2s, amx, a2s, tmx, tmn, temx, temn = zero, zero, zero, zero, zero, zero, zero, zero
        vme, v2e, ame, a2e, ffs, nfs, hcnt = zero, zero, zero, zero, zero, zero, zero
        for j in ti.static(range(NPT)):
            p = ti.min(t + j * T, n - 1)
            q = ti.Vector([g, t0 + p])
            # the registers named in BLOCK_LOADED's order (a static zip: Taichi functions take no generators)
            for x, c in ti.static(zip((w, v, invd, cm, r0, eah, tn0, ka, kp, lats, hthr, hc, vmx, v2s, amx, a2s,
                                       tmx, tmn, temx, temn, ffs, nfs, hcnt, vme, v2e, ame, a2e), BLOCK_LOADED)):
                x[j] = lane(self.nd, q, c, ln)
            eahl[j] = lane(self.nd, ti.Vector([g, t0 + ti.max(p - 1, 0)]), N_EAH, ln)
            mus[j] = lane(self.nd, q, N_MUS, ln)
            mud[j] = lane(self.nd, q, N_MUD, ln)
        return (w, v, invd, cm, r0, eah, tn0, ka, kp, lats, hthr, hc, vmx, v2s, amx, a2s, tmx, tmn, temx, temn, ffs,
                nfs, hcnt, vme, v2e, ame, a2e, eahl, mus, mud)

    @ti.func
    def block_save(self, g, ln, t0, n, t, T: ti.template(), NPT: ti.template(), saved: ti.template(),
                   wob_sums: ti.template()):
        """Write back thread t's nodes: `saved`, one NPT-vector per slot of BLOCK_SAVED in its order; the bit's
        thread also the window's WOB sums (I_WSUM, I_WSUM2, I_WMIN, I_WMAX, I_WSUML)."""
        for j in ti.static(range(NPT)):
            p = t + j * T
            if p < n:
                for c, x in ti.static(zip(BLOCK_SAVED, saved)):
                    set_lane(self.nd, ti.Vector([g, t0 + p]), c, ln, x[j])
            if p == n - 1:
                for c, x in ti.static(zip((I_WSUM, I_WSUM2, I_WMIN, I_WMAX, I_WSUML), wob_sums)):
                    set_lane(self.ins, g, c, ln, x)

    @ti.func
    def block_instance(self, g, ln):
        """Instance (g, ln)'s scalars a launch holds: (ROP, pulse frequency, top offset, k_on, k_eval, k_mid,
        Dirichlet bit, pulse shape, and the window's WOB sum, sum of squares, min, max and late sum)."""
        return (lane(self.ins, g, I_ROP, ln), lane(self.ins, g, I_FREQ, ln), lane(self.ins, g, I_U0, ln),
                lane(self.insi, g, J_KON, ln), lane(self.insi, g, J_KEV, ln), lane(self.insi, g, J_KMID, ln),
                lane(self.insi, g, J_DIR, ln), lane(self.insi, g, J_SHAPE, ln), lane(self.ins, g, I_WSUM, ln),
                lane(self.ins, g, I_WSUM2, ln), lane(self.ins, g, I_WMIN, ln), lane(self.ins, g, I_WMAX, ln),
                lane(self.ins, g, I_WSUML, ln))

    @ti.func
    def block_shakers(self, g, ln, t0, t, S, s_fu: ti.template(), s_fl: ti.template(), s_ju: ti.template(),
                      s_jl: ti.template(), s_on: ti.template(), cnt: ti.template()):
        """Thread t < S takes shaker t of instance (g, ln) into shared memory (its nodes less the top node t0) ->
        (its amplitude, delay); thread 0 clears the stuck count. The caller syncs."""
        amp, delay = 0.0, 0.0
        if t < S:
            gs = ti.Vector([g, t])
            amp, delay = lane(self.sh, gs, H_AMP, ln), lane(self.sh, gs, H_DELAY, ln)
            s_fu[t], s_fl[t] = lane(self.sh, gs, H_FU, ln), lane(self.sh, gs, H_FL, ln)
            s_ju[t], s_jl[t] = lane(self.shi, gs, K_JU, ln) - t0, lane(self.shi, gs, K_JL, ln) - t0
            s_on[t] = ti.select(amp != 0.0, 1, 0)
        if t == 0:
            cnt[0] = 0
        return amp, delay

    @ti.func
    def block_tools(self, n, t, S, T: ti.template(), NPT: ti.template(), s_ju: ti.template(), s_jl: ti.template(),
                    s_on: ti.template()):
        """Per node of thread t (an NPT-vector): 1 where a shaker that is on acts on it."""
        tool = ti.Vector([0] * NPT)
        for j in ti.static(range(NPT)):
            p = ti.min(t + j * T, n - 1)
            for s in range(S):
                if s_on[s] == 1 and (p == s_ju[s] or p == s_ju[s] + 1 or p == s_jl[s] or p == s_jl[s] + 1):
                    tool[j] = 1
        return tool

    @ti.func
    def tool_force(self, p, S, fsh: ti.template(), at, s_fu: ti.template(), s_fl: ti.template(),
                   s_ju: ti.template(), s_jl: ti.template()):
        """Node p's share of the step's shaker forces (fsh[at + s]), in the CPU kernel's order."""
        f = 0.0
        for col, upper, off in ti.static(((0, True, 0), (0, True, 1), (1, False, 0), (1, False, 1))):
            for s in range(S):
                js = s_ju[s] if ti.static(col == 0) else s_jl[s]
                if js + off == p:
                    f = f + shaker_share(fsh[at + s], s_fu[s] if ti.static(upper) else s_fl[s], upper, off == 1)
        return f

    @ti.func
    def block_samples(self, i, s, n, t, T: ti.template(), NPT: ti.template(), v, w0_top, u0, v_top, wob,
                      cnt: ti.template()):
        """Output sample s of instance i: the stuck fraction (counted over the block), the top's velocity and
        displacement (thread 0, `w0_top` its node 0's) and the WOB (the bit's thread)."""
        stuck = 0
        for j in ti.static(range(NPT)):
            if t + j * T < n and v[j] == 0.0:
                stuck += 1
        ti.atomic_add(cnt[0], stuck)
        ti.simt.block.sync()
        if t == 0:
            self.stuck_fraction[i, s] = cnt[0] / n
            self.top_velocity_m_s[i, s] = v_top
            self.top_displacement_m[i, s] = u0 + w0_top
        for j in ti.static(range(NPT)):
            if t + j * T == n - 1:
                self.wob_n[i, s] = wob
        ti.simt.block.sync()
        if t == 0:
            cnt[0] = 0

    @ti.func
    def gpu_node(self, p, n, f, tool, w0, w_up, w_down, v_old, invd, cm, r0, eah, eahl, tn0, ka, kp, lats, hthr, hc,
                 mus, mud, bottom, tau, dirichlet, law: ti.template()):
        """Node p of an instance of n nodes, its neighbours' displacements w_up (p - 1) and w_down (p + 1) ->
        (v_new, tension record: T at the ends and ds inside, friction applied, contact force, WOB at the bit)."""
        v_new, rec, ff, nf, wob = v_old, 0.0, 0.0, 0.0, 0.0
        if p == 0:
            v_new, _, rec, ff, nf = top_update(w0, w_down, eah, tn0, r0, f, v_old, cm, invd, ka, kp, lats, hc, hthr,
                                               mus, mud, law)
        elif p == n - 1:
            v_new, wob, rec, ff, nf = bit_update(w0, eahl * (w0 - w_up), tn0, r0, f, v_old, cm, invd, ka, kp, lats,
                                                 hc, hthr, mus, mud, bottom, tau, dirichlet, law)
        else:
            d_left = eahl * (w0 - w_up)
            d_right = eah * (w_down - w0)
            rec = d_left + d_right
            r = r0 + d_right - d_left
            if tool:
                r = r + f
            tn = tn0 + 0.5 * rec
            q, nf, v_new = node_velocity(r, v_old, cm, invd, tn, ka, kp, lats, helical_force(tn, hc, rec <= hthr),
                                         mus, mud, law)
            ff = friction_force(q, v_new, mud * nf, nf, mus, mud, v_old, law)
        return v_new, rec, ff, nf, wob

    @ti.kernel
    def _advance_block(self, k0: ti.i32, nsteps: ti.i32, s_base: ti.i32, B: ti.i32, N: ti.i32, S: ti.i32,
                       tau: ti.f64, every: ti.i32, fold: ti.i32, law: ti.template(), T: ti.template(),
                       NPT: ti.template(), poly_sin: ti.template()):
        """GPU shape of `_advance`: instance i is thread block i, its T threads own nodes t, t + T, ...
        (NPT each), holding their constants, state and accumulators in registers through the time loop.

        Neighbour displacements pass through block shared memory, double-buffered by step parity so one
        barrier per step suffices (a thread writes buffer k % 2 only after every thread has passed the
        barrier of step k - 1, i.e. finished reading buffer k % 2 at step k - 2). The shaker forces of a
        step are computed once, by threads 0..S-1, into shared memory.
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
            (rop, freq, u0, kon, kev, kmid, dirichlet, shape, wsum, wsum2, wmin, wmax,
             wsuml) = self.block_instance(g, ln)
            amp, delay = self.block_shakers(g, ln, t0, t, S, s_fu, s_fl, s_ju, s_jl, s_on, cnt)
            ti.simt.block.sync()
            # load: every thread its nodes' slots into registers (threads past the bit mirror it, never store)
            (w, v, invd, cm, r0, eah, tn0, ka, kp, lats, hthr, hc, vmx, v2s, amx, a2s, tmx, tmn, temx, temn, ffs, nfs,
             hcnt, vme, v2e, ame, a2e, eahl, mus, mud) = self.block_load(g, ln, t0, n, t, T, NPT)
            tool = self.block_tools(n, t, S, T, NPT, s_ju, s_jl, s_on)
            wob, v_top = 0.0, 0.0
            for kk in range(nsteps):
                # step
                k = k0 + kk
                buf = kk % 2
                _, ev, ton = phase_flags(k, kon, kev, fold)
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
                            f = self.tool_force(p, S, fsh, buf * SC, s_fu, s_fl, s_ju, s_jl)
                        w0, v_old = w[j], v[j]
                        v_new, rec, ff, nf, wob_p = self.gpu_node(
                            p, n, f, tool[j], w0, wsh[buf * M + ti.max(p - 1, 0)], wsh[buf * M + ti.min(p + 1, n - 1)],
                            v_old, invd[j], cm[j], r0[j], eah[j], eahl[j], tn0[j], ka[j], kp[j], lats[j], hthr[j],
                            hc[j], mus[j], mud[j], rop * ((k + 1) * tau), tau, dirichlet, law)
                        if p == 0:
                            v_top = v_new
                        elif p == n - 1:
                            wob = wob_p
                        (vmx[j], v2s[j], amx[j], a2s[j], vme[j], v2e[j], ame[j], a2e[j], ffs[j], nfs[j], hcnt[j],
                         tmx[j], tmn[j], temx[j], temn[j]) = node_records(
                            vmx[j], v2s[j], amx[j], a2s[j], vme[j], v2e[j], ame[j], a2e[j], ffs[j], nfs[j], hcnt[j],
                            tmx[j], tmn[j], temx[j], temn[j], v_new, v_old, rec, ff, nf, hthr[j], ton, ev)
                        v[j] = v_new
                        w[j] = w0 + tau * v_new
                wsum, wsum2, wmin, wmax, wsuml = wob_sums(wsum, wsum2, wmin, wmax, wsuml, wob, ev, k >= kmid, True)
                if (k + 1) % every == 0:
                    self.block_samples(i, (k + 1) // every - s_base - 1, n, t, T, NPT, v, w[0], u0, v_top, wob, cnt)
            # write back: the state and the accumulators, the window's WOB sums by the bit's thread
            self.block_save(g, ln, t0, n, t, T, NPT, (w, v, vmx, v2s, amx, a2s, tmx, tmn, temx, temn, ffs, nfs, hcnt,
                                                      vme, v2e, ame, a2e), (wsum, wsum2, wmin, wmax, wsuml))
