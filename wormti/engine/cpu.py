"""The CPU kernel (`CpuKernel._advance`, a part of `Engine`): B instances advanced many steps in one launch.

Parallel over groups of LANES instances (the outermost loop, the only one Taichi parallelises), the time and node
loops serial inside, so a group's state stays in cache. Every quantity is an L-vector, one lane per instance
(`ti.Matrix.field(slot, lane)` per node), which LLVM turns into SIMD instructions. Same arithmetic, in the same
order, as `reference.py` (bit for bit).

The interior loop runs over runs of nodes of one kind (`layout.RUN_BODIES`: straight, curved, tool, frictionless,
helical), so a body has no per-lane branches and straight hole skips the contact force's sqrt; a node at rest in
every lane that stays stuck only records its tension. A launch compiles the bodies its runs use, the mixed-count
code only when its lanes differ in node count, and the masked accumulator record only when its instances differ
in their phase steps: one large kernel per body set is most of a cold start, so nothing unused is compiled.

Several node counts in one launch (`Engine.load_many`): every lane's instance sits at the bottom of the launch's N
nodes below its top node `top_l`; a lane whose top node lies below its group's has that node updated at its own
index and kept aside in `keep` while the interior loop passes it. No I/O here; Taichi must be initialised first.
"""

import numpy as np

from ..numerics.batch import SEED_LITERAL, STICK_SLIP
from ..numerics.outputs import BIG
from .backend import taichi
from .layout import (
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
    M_EVAL,
    M_MIXED,
    N_A2,
    N_A2E,
    N_AMAX,
    N_AMAXE,
    N_C2M,
    N_CM,
    N_EAH,
    N_F,
    N_FFS,
    N_HC,
    N_HCNT,
    N_HTHR,
    N_INVD,
    N_KA,
    N_KP,
    N_LATS,
    N_MUD,
    N_MUDN,
    N_MUS,
    N_NF0,
    N_NS,
    N_R0,
    N_SLOTS,
    N_STKN,
    N_TEMAX,
    N_TEMIN,
    N_TMAX,
    N_TMIN,
    N_TN0,
    N_V,
    N_V2,
    N_V2E,
    N_VMAX,
    N_VMAXE,
    N_W,
    RUN_BODIES,
    SLOT_UNROLL,
    STICK_FACTOR,
    kinds_mask,
    runs,
    to_lanes,
)
from .physics import (
    accumulate,
    all_lanes,
    any_lanes,
    contact_sq,
    friction_force,
    friction_literal,
    friction_stick_slip_ff,
    helical_force,
    shaker_force,
    vmax,
    vmin,
)
from .step import bit_update, phase_flags, shaker_share, tension_extremes, top_update, wob_sums

ti = taichi()

HELD_MIN_SQ = 1e-250
"""Curved hole: the squared held test is trusted only above this contact force squared (far from underflow)."""


class CpuKernel:
    """The CPU kernel and its host-side preparation; mixed into `Engine`, whose fields it uses."""

    def _load_runs(self, batch, pad: np.ndarray, G: int, N: int, top: np.ndarray) -> None:
        """The CPU kernel's node runs per group: curved hole in any lane, a tool force in any lane, helical contact
        in any lane. `batch`: the launch's per-instance arrays (a Batch, or `Engine.load_many`'s bottom-aligned
        (B, N) node arrays and shifted shaker nodes); `top` (G,): each group's top node, its interior runs over
        nodes top + 1 .. N - 2. Sets `_kinds`, the bodies the launch compiles."""
        L = LANES
        curved = to_lanes((batch.ka != 0.0) | (batch.kp != 0.0), pad, G).any(axis=-1)  # (G, N)
        hel = np.asarray(batch.helical_per_n2) != 0.0
        helical = to_lanes(hel, pad, G).any(axis=-1) if hel.any() else None
        free = to_lanes(np.asarray(batch.lat) == 0.0, pad, G).all(axis=-1)  # no contact force: no friction
        tool = np.zeros((G, N), dtype=bool)
        gi = np.repeat(np.arange(G), L)
        rows, slots = np.nonzero(np.asarray(batch.sh_amp_n)[pad] != 0.0)
        for col in (np.asarray(batch.sh_ju)[pad], np.asarray(batch.sh_jl)[pad]):
            for off in (0, 1):
                tool[gi[rows], np.minimum(col[rows, slots] + off, N - 1)] = True
        rs = np.zeros(self.run_start.shape, dtype=np.int32)
        rk = np.zeros(self.run_kind.shape, dtype=np.int32)
        nr = np.zeros(self.n_runs.shape, dtype=np.int32)
        for g in range(G):
            t0 = int(top[g])
            starts, kinds = runs(curved[g, t0:], tool[g, t0:], N - t0, None if helical is None else helical[g, t0:],
                                 free[g, t0:])
            rs[g, :starts.size] = starts + t0
            rk[g, :kinds.size] = kinds
            nr[g] = kinds.size
        self.run_start.from_numpy(rs)
        self.run_kind.from_numpy(rk)
        self.n_runs.from_numpy(nr)
        self._kinds = kinds_mask(np.concatenate([rk[g, :nr[g]] for g in range(G)]))

    def _segments(self, k0: int, n: int):
        """Steps [k0, k0+n) as spans of one accumulator phase: (start, count, mode, set move before it).

        Instances that share their phase steps (t_on, t_eval the same for all, the window not before t_on) run every
        step unmasked (M_EVAL) into the window's set: the host clears that set before t_on and, before t_eval, moves
        it into the pre-window set (`_move_sets`; move None: nothing, False: clear, True: move and clear), which
        gives the masked record's sums and extremes bit for bit with one compiled phase. Otherwise the steps before
        the window run masked per lane (M_MIXED)."""
        kon, kon_hi, kev, kev_hi = self._phase
        if not self._fold or kon != kon_hi or kev != kev_hi:
            cut = min(max(max(kev_hi, kon_hi) if self._fold else k0 + n, k0), k0 + n)
            return [(a, b - a, m, None) for a, b, m in ((k0, cut, M_MIXED), (cut, k0 + n, M_EVAL)) if b > a]
        ops = {kon: False}
        if kev > kon:
            ops[kev] = True
        cuts = sorted({k0, k0 + n, *(c for c in ops if k0 < c < k0 + n)})
        return [(a, b - a, M_EVAL, ops.get(a)) for a, b in zip(cuts[:-1], cuts[1:])]

    @ti.func
    def ld(self, g, p, c: ti.template()):
        return ti.Vector([self.nd[g, p][c, ln] for ln in ti.static(range(LANES))])

    @ti.func
    def st(self, g, p, c: ti.template(), x):
        for ln in ti.static(range(LANES)):
            self.nd[g, p][c, ln] = x[ln]

    @ti.func
    def ld_ins(self, g, c: ti.template()):
        return ti.Vector([self.ins[g][c, ln] for ln in ti.static(range(LANES))])

    @ti.func
    def ld_insi(self, g, c: ti.template()):
        return ti.Vector([self.insi[g][c, ln] for ln in ti.static(range(LANES))])

    @ti.func
    def st_ins(self, g, c: ti.template(), x):
        for ln in ti.static(range(LANES)):
            self.ins[g][c, ln] = x[ln]

    @ti.kernel
    def _move_sets(self, G: ti.i32, N: ti.i32, keep: ti.template()):
        """The window's set cleared (at t_on, or at t_eval after `keep` moves it into the pre-window set)."""
        for g, p in ti.ndrange(G, N):
            if ti.static(keep):
                for src, dst in ti.static(((N_VMAXE, N_VMAX), (N_V2E, N_V2), (N_AMAXE, N_AMAX), (N_A2E, N_A2),
                                           (N_TEMAX, N_TMAX), (N_TEMIN, N_TMIN))):
                    self.st(g, p, dst, self.ld(g, p, src))
            for c, x in ti.static(((N_VMAXE, 0.0), (N_V2E, 0.0), (N_AMAXE, 0.0), (N_A2E, 0.0), (N_FFS, 0.0),
                                   (N_NS, 0.0), (N_HCNT, 0.0), (N_TEMAX, -BIG), (N_TEMIN, BIG))):
                self.st(g, p, c, ti.Vector([x] * LANES))
            if p == 0:
                for c, x in ti.static(((I_WSUM, 0.0), (I_WSUM2, 0.0), (I_WMIN, BIG), (I_WMAX, -BIG))):
                    self.st_ins(g, c, ti.Vector([x] * LANES))

    @ti.func
    def tool_forces(self, g, t, S):
        """Nodal tool forces at time t, scattered in the reference's order (upper j, upper j+1, lower j,
        lower j+1, each over the shakers); a shaker not yet reached adds an exact zero."""
        for s in range(S):
            for ln in ti.static(range(LANES)):
                self.frc[g, s][ln] = shaker_force(self.sh[g, s][H_AMP, ln], t - self.sh[g, s][H_DELAY, ln],
                                                  self.insi[g][J_SHAPE, ln], self.ins[g][I_FREQ, ln], False)
        for col, frac, upper, off in ti.static(((K_JU, H_FU, True, 0), (K_JU, H_FU, True, 1),
                                                (K_JL, H_FL, False, 0), (K_JL, H_FL, False, 1))):
            for s in range(S):
                for ln in ti.static(range(LANES)):
                    j = self.shi[g, s][col, ln] + off
                    self.nd[g, j][N_F, ln] = self.nd[g, j][N_F, ln] + shaker_share(
                        self.frc[g, s][ln], self.sh[g, s][frac, ln], upper, off == 1)

    @ti.func
    def clear_tool_forces(self, g, S):
        for s in range(S):
            for ln in ti.static(range(LANES)):
                ju, jl = self.shi[g, s][K_JU, ln], self.shi[g, s][K_JL, ln]
                self.nd[g, ju][N_F, ln] = 0.0
                self.nd[g, ju + 1][N_F, ln] = 0.0
                self.nd[g, jl][N_F, ln] = 0.0
                self.nd[g, jl + 1][N_F, ln] = 0.0

    @ti.func
    def record(self, g, p, v_new, v_old, tn, ff, nf, ton, ev, mode: ti.template(), with_n: ti.template()):
        """Per-node accumulators of spec §8 and engineering.md §12, §15 for this step (phase `mode`): the steps
        before the window (`ton`) into the first set, the window's (`ev`) into the second (M_EVAL: every step into
        the second, unmasked; `_segments` moves the sets); folded on the host."""
        self.record_motion(g, p, v_new, v_old, ton, ev, mode)
        self.record_friction(g, p, ff, nf, ev, mode, with_n)
        self.record_tension(g, p, tn, ton, ev, mode)

    @ti.func
    def record_motion(self, g, p, v_new, v_old, ton, ev, mode: ti.template()):
        """The velocity and acceleration accumulators of `record`."""
        if ti.static(mode == M_MIXED):
            vm, v2, am, a2 = accumulate(self.ld(g, p, N_VMAX), self.ld(g, p, N_V2), self.ld(g, p, N_AMAX),
                                        self.ld(g, p, N_A2), v_new, v_old, ton, True)
            self.st(g, p, N_VMAX, vm)
            self.st(g, p, N_V2, v2)
            self.st(g, p, N_AMAX, am)
            self.st(g, p, N_A2, a2)
        vm, v2, am, a2 = accumulate(self.ld(g, p, N_VMAXE), self.ld(g, p, N_V2E), self.ld(g, p, N_AMAXE),
                                    self.ld(g, p, N_A2E), v_new, v_old, ev, mode == M_MIXED)
        self.st(g, p, N_VMAXE, vm)
        self.st(g, p, N_V2E, v2)
        self.st(g, p, N_AMAXE, am)
        self.st(g, p, N_A2E, a2)

    @ti.func
    def record_friction(self, g, p, ff, nf, ev, mode: ti.template(), with_n: ti.template()):
        """The window's sums of friction applied and contact force (engineering.md §12); `with_n` False in
        straight hole, whose sum of the constant contact force the host forms (`outputs.straight_normal`)."""
        if ti.static(mode == M_MIXED):
            self.st(g, p, N_FFS, self.ld(g, p, N_FFS) + ti.select(ev, ff, 0.0))
            if ti.static(with_n):
                self.st(g, p, N_NS, self.ld(g, p, N_NS) + ti.select(ev, nf, 0.0))
        else:
            self.st(g, p, N_FFS, self.ld(g, p, N_FFS) + ff)
            if ti.static(with_n):
                self.st(g, p, N_NS, self.ld(g, p, N_NS) + nf)

    @ti.func
    def record_tension(self, g, p, tn, ton, ev, mode: ti.template()):
        """The tension extremes (of the record `tn`: ds for an interior node, T at the ends) and the window's count
        of steps at or beyond the helical limit (engineering.md §14: record <= N_HTHR is -T >= F_h exactly)."""
        hon = tn <= self.ld(g, p, N_HTHR)
        if ti.static(mode == M_MIXED):
            hon = ev & hon
        if any_lanes(hon):  # rare (a compression at the helical limit): the count's load and store only then
            self.st(g, p, N_HCNT, self.ld(g, p, N_HCNT) + ti.select(hon, 1.0, 0.0))
        if ti.static(mode == M_MIXED):
            tmx, tmn, temx, temn = tension_extremes(self.ld(g, p, N_TMAX), self.ld(g, p, N_TMIN),
                                                    self.ld(g, p, N_TEMAX), self.ld(g, p, N_TEMIN), tn, ton, ev)
            self.st(g, p, N_TMAX, tmx)
            self.st(g, p, N_TMIN, tmn)
            self.st(g, p, N_TEMAX, temx)
            self.st(g, p, N_TEMIN, temn)
        else:
            self.st(g, p, N_TEMAX, vmax(self.ld(g, p, N_TEMAX), tn))
            self.st(g, p, N_TEMIN, vmin(self.ld(g, p, N_TEMIN), tn))

    @ti.func
    def held(self, g, p, v_old, r, stickn, x, curved: ti.template()):
        """True when the node is at rest in every lane and stays stuck: |Q| within static friction, Q = r exactly
        at v_old = 0. Curved hole tests Q^2 against the squared bound with a margin (`layout.HELD_MARGIN`), so the
        contact force's sqrt is taken only when some lane may slide; a node that moved in a lane skips the test."""
        out = all_lanes(v_old == 0.0)
        if out:
            if ti.static(curved):
                out = all_lanes((r * r <= self.ld(g, p, N_C2M) * x) & (x >= HELD_MIN_SQ))
            else:
                out = all_lanes(ti.abs(r) <= stickn)
        return out

    @ti.func
    def slide(self, g, p, r, tn, w0, v_old, nf, stickn, mus, mud, tau, ton, ev, curved: ti.template(),
              mode: ti.template(), law: ti.template()):
        """The full update of an interior node: friction decision, record, new v and w."""
        q = r + self.ld(g, p, N_CM) * v_old
        invd = self.ld(g, p, N_INVD)
        v_new = v_old
        ff = q
        if ti.static(law == SEED_LITERAL):
            v_new = friction_literal(q, nf, mus, mud, v_old, invd)
            ff = friction_force(q, v_new, nf, nf, mus, mud, v_old, law)
        elif ti.static(curved):
            v_new, ff = friction_stick_slip_ff(q, mud * nf, stickn, v_old, invd)
        else:
            v_new, ff = friction_stick_slip_ff(q, self.ld(g, p, N_MUDN), stickn, v_old, invd)
        self.record(g, p, v_new, v_old, tn, ff, nf, ton, ev, mode, curved)
        self.st(g, p, N_V, v_new)
        self.st(g, p, N_W, w0 + tau * v_new)

    @ti.func
    def interior(self, g, p, d_left, w0, tau, ton, ev, curved: ti.template(), tool: ti.template(),
                 helical: ti.template(), free: ti.template(), mode: ti.template(), law: ti.template()):
        """Node p (0 < p < N-1), in place: element p's tension uses w[p], w[p+1] before either moves.

        w0 = w[p] (carried from the previous node). Returns (element p's tension increment, old w[p+1]).
        `curved`: the contact force from the tension (a tool node takes this body in straight hole too:
        sqrt(lat^2) = |lat|); `helical` adds the helical term (engineering.md §14); `free` (no contact force in
        any lane: vertical hole) has no friction, so either law's update is v = Q invd (the reference's up to the
        sign of a zero velocity) and the friction sum stays 0. Straight hole reads the constants mu_d N and
        mu_s N (1 + tol) from their slots.
        """
        w1 = self.ld(g, p + 1, N_W)
        mus, mud = self.ld(g, p, N_MUS), self.ld(g, p, N_MUD)  # the node's own (its hole section's, §13)
        d_right = self.ld(g, p, N_EAH) * (w1 - w0)
        ds = d_left + d_right  # tn = tn0 + 0.5 ds is monotone in ds: the extremes of ds are recorded
        r = self.ld(g, p, N_R0) + d_right - d_left
        if ti.static(tool):
            r = r + self.ld(g, p, N_F)
        v_old = self.ld(g, p, N_V)
        if ti.static(free):
            v_new = (r + self.ld(g, p, N_CM) * v_old) * self.ld(g, p, N_INVD)
            self.record_motion(g, p, v_new, v_old, ton, ev, mode)
            self.record_tension(g, p, ds, ton, ev, mode)
            self.st(g, p, N_V, v_new)
            self.st(g, p, N_W, w0 + tau * v_new)
        else:
            x = ti.Vector([0.0] * LANES)  # the squared contact force (curved hole)
            nf = self.ld(g, p, N_NF0)  # straight hole: the constant |lat|
            if ti.static(curved):
                x = contact_sq(self.ld(g, p, N_TN0) + 0.5 * ds, self.ld(g, p, N_KA), self.ld(g, p, N_KP),
                               self.ld(g, p, N_LATS))
            if ti.static(helical):
                nf = ti.sqrt(x) + helical_force(self.ld(g, p, N_TN0) + 0.5 * ds, self.ld(g, p, N_HC),
                                                ds <= self.ld(g, p, N_HTHR))
            stickn = nf
            if ti.static(law == STICK_SLIP):
                stickn = mus * nf * STICK_FACTOR if ti.static(helical) else self.ld(g, p, N_STKN)
            is_held = False
            if ti.static(law == STICK_SLIP):
                is_held = self.held(g, p, v_old, r, stickn, x, curved and not helical)
            if is_held:
                n_rec = r  # straight hole records no contact force (`record_friction`)
                if ti.static(curved):
                    n_rec = nf if ti.static(helical) else ti.sqrt(x)
                self.record_friction(g, p, r, n_rec, ev, mode, curved)
                self.record_tension(g, p, ds, ton, ev, mode)
            else:
                if ti.static(curved and not helical):
                    nf = ti.sqrt(x)
                    stickn = nf
                    if ti.static(law == STICK_SLIP):
                        stickn = mus * nf * STICK_FACTOR
                self.slide(g, p, r, ds, w0, v_old, nf, stickn, mus, mud, tau, ton, ev, curved, mode, law)
        return d_right, w1

    @ti.func
    def run_nodes(self, g, ri, d_left, w_c, tau, ton, ev, body: ti.template(), mode: ti.template(),
                  law: ti.template()):
        """The interior nodes of run ri with the body `body` (a row of RUN_BODIES) -> the carry (d_left, w_c)."""
        curved, tool, helical, free = ti.static(body[1], body[2], body[3], body[4])
        dl, wc = d_left, w_c
        if ti.static(free):
            # the bound re-read from memory, so LLVM cannot count the loop: it would vectorise this branch-free
            # body across nodes with gathers, far slower here than the lane vectors
            p = self.run_start[g, ri]
            while p < self.run_start[g, ri + 1]:
                dl, wc = self.interior(g, p, dl, wc, tau, ton, ev, curved, tool, helical, free, mode, law)
                p += 1
        else:
            for p in range(self.run_start[g, ri], self.run_start[g, ri + 1]):
                dl, wc = self.interior(g, p, dl, wc, tau, ton, ev, curved, tool, helical, free, mode, law)
        return dl, wc

    @ti.func
    def top_node(self, g, t0, tau, ton, ev, mode: ti.template(), law: ti.template()):
        """The top node t0 of every lane, in place -> (its velocity, element t0's tension increment)."""
        w0 = self.ld(g, t0, N_W)
        v_old = self.ld(g, t0, N_V)
        v_top, d_right, tn, ff, nf = top_update(
            w0, self.ld(g, t0 + 1, N_W), self.ld(g, t0, N_EAH), self.ld(g, t0, N_TN0), self.ld(g, t0, N_R0),
            self.ld(g, t0, N_F), v_old, self.ld(g, t0, N_CM), self.ld(g, t0, N_INVD), self.ld(g, t0, N_KA),
            self.ld(g, t0, N_KP), self.ld(g, t0, N_LATS), self.ld(g, t0, N_HC), self.ld(g, t0, N_HTHR),
            self.ld(g, t0, N_MUS), self.ld(g, t0, N_MUD), law)
        self.record(g, t0, v_top, v_old, tn, ff, nf, ton, ev, mode, True)
        self.st(g, t0, N_V, v_top)
        self.st(g, t0, N_W, w0 + tau * v_top)
        return v_top, d_right

    @ti.func
    def lane_tops(self, g, t0, v_top, tau, ton, ev, mode: ti.template(), law: ti.template()):
        """Lanes whose top node lies below the group's (a shorter string): that node's update, kept aside in
        `keep` while the interior loop passes it as an inert node -> the lanes' top velocities."""
        lane = ti.Vector([ln for ln in ti.static(range(LANES))])
        out = v_top
        for ln in range(LANES):
            p = self.top_l[g, ln]
            if p > t0:
                old = self.nd[g, p]
                v_l, _ = self.top_node(g, p, tau, ton, ev, mode, law)
                self.keep[g, ln] = self.nd[g, p]
                self.nd[g, p] = old
                out = ti.select(lane == ln, v_l, out)
        return out

    @ti.func
    def restore_lane_tops(self, g, t0):
        """Put back the lanes' own top nodes that `lane_tops` kept aside (column `lane` of each slot)."""
        lane = ti.Vector([ln for ln in ti.static(range(LANES))])
        for ln in range(LANES):
            p = self.top_l[g, ln]
            if p > t0:
                m = lane == ln
                for c0 in ti.static(range(0, N_SLOTS, SLOT_UNROLL)):
                    for c in ti.static(range(c0, min(c0 + SLOT_UNROLL, N_SLOTS))):
                        keep = ti.Vector([self.keep[g, ln][c, j] for j in ti.static(range(LANES))])
                        self.st(g, p, c, ti.select(m, keep, self.ld(g, p, c)))

    @ti.func
    def bit_node(self, g, b, d_left, bottom, tau, dirichlet, ton, ev, mode: ti.template(), law: ti.template()):
        """The bit node against the hole bottom (spec §5, §8), in place -> the WOB."""
        wb = self.ld(g, b, N_W)
        v_old = self.ld(g, b, N_V)
        v_new, wob, tn, ff, nf = bit_update(
            wb, d_left, self.ld(g, b, N_TN0), self.ld(g, b, N_R0), self.ld(g, b, N_F), v_old, self.ld(g, b, N_CM),
            self.ld(g, b, N_INVD), self.ld(g, b, N_KA), self.ld(g, b, N_KP), self.ld(g, b, N_LATS),
            self.ld(g, b, N_HC), self.ld(g, b, N_HTHR), self.ld(g, b, N_MUS), self.ld(g, b, N_MUD), bottom, tau,
            dirichlet, law)
        self.record(g, b, v_new, v_old, tn, ff, nf, ton, ev, mode, True)
        self.st(g, b, N_V, v_new)
        self.st(g, b, N_W, wb + tau * v_new)
        return wob

    @ti.func
    def samples(self, g, s, t0, N, wob, v_top):
        """Output sample s of the group's lanes; the stuck count over each lane's own nodes."""
        tl = ti.Vector([self.top_l[g, ln] for ln in ti.static(range(LANES))])
        stuck = ti.Vector([0.0] * LANES)  # a float sum (exact here) is an ordered reduction: LLVM keeps this
        for p in range(t0, N):  # loop scalar, not vectorised across nodes with gathers
            stuck += ti.select((self.ld(g, p, N_V) == 0.0) & (p >= tl), 1.0, 0.0)
        for ln in ti.static(range(LANES)):
            top_w = self.nd[g, tl[ln]][N_W, ln]
            self.write_sample(g * LANES + ln, s, wob[ln], v_top[ln], self.ins[g][I_U0, ln] + top_w,
                              stuck[ln] / (N - tl[ln]))

    @ti.kernel
    def _advance(self, k0: ti.i32, nsteps: ti.i32, s_base: ti.i32, G: ti.i32, N: ti.i32, S: ti.i32, tau: ti.f64,
                 every: ti.i32, fold: ti.i32, law: ti.template(), mode: ti.template(), kinds: ti.template(),
                 mixed_tops: ti.template()):
        """Steps k0 .. k0 + nsteps - 1 of every group; `fold` != 0: the window statistics fold (a run-time flag).
        Templates: the friction law, the accumulator phase, the bit set of node-run bodies present
        (`layout.kinds_mask`), and whether lanes differ in node count."""
        ti.loop_config(block_dim=1)
        for g in range(G):
            kon, kev, kmid = self.ld_insi(g, J_KON), self.ld_insi(g, J_KEV), self.ld_insi(g, J_KMID)
            dirichlet, rop = self.ld_insi(g, J_DIR), self.ld_ins(g, I_ROP)
            wsum, wsum2 = self.ld_ins(g, I_WSUM), self.ld_ins(g, I_WSUM2)
            wmin, wmax, wsuml = self.ld_ins(g, I_WMIN), self.ld_ins(g, I_WMAX), self.ld_ins(g, I_WSUML)
            nrun = self.n_runs[g]
            t0 = self.top[g]  # the group's top node (0 unless a launch of several node counts)
            for kk in range(nsteps):
                k = k0 + kk
                _, ev, ton = phase_flags(k, kon, kev, fold)
                self.tool_forces(g, k * tau, S)
                v_top, d_left = self.top_node(g, t0, tau, ton, ev, mode, law)
                if ti.static(mixed_tops):
                    v_top = self.lane_tops(g, t0, v_top, tau, ton, ev, mode, law)
                w_c = self.ld(g, t0 + 1, N_W)
                for ri in range(nrun):
                    kind = self.run_kind[g, ri]
                    for i in ti.static(range(len(RUN_BODIES))):
                        if ti.static(kinds >> i & 1):
                            if kind == RUN_BODIES[i][0]:
                                d_left, w_c = self.run_nodes(g, ri, d_left, w_c, tau, ton, ev, RUN_BODIES[i], mode,
                                                             law)
                if ti.static(mixed_tops):
                    self.restore_lane_tops(g, t0)
                wob = self.bit_node(g, N - 1, d_left, rop * ((k + 1) * tau), tau, dirichlet, ton, ev, mode, law)
                self.clear_tool_forces(g, S)
                wsum, wsum2, wmin, wmax, wsuml = wob_sums(wsum, wsum2, wmin, wmax, wsuml, wob, ev, k >= kmid,
                                                          mode == M_MIXED)
                if (k + 1) % every == 0:
                    self.samples(g, (k + 1) // every - s_base - 1, t0, N, wob, v_top)
            for c, x in ti.static(zip((I_WSUM, I_WSUM2, I_WMIN, I_WMAX, I_WSUML), (wsum, wsum2, wmin, wmax, wsuml))):
                self.st_ins(g, c, x)
