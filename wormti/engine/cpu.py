"""The CPU kernel (`CpuKernel._advance`, a part of `Engine`): B instances advanced many steps in one launch.

 parallel over groups of LANES instances (outermost loop), the time loop and the node loop serial inside,
so a group's state stays in cache (see shared/notes/taichi-facts.md). Within a group every quantity is
an L-vector, one component per instance, stored innermost (`ti.Matrix.field(slot, lane)` per node):
the per-node @ti.func work elementwise on scalars or on such vectors, and LLVM's SLP vectoriser turns
the lane-unrolled chains into SIMD instructions. Same arithmetic, in the same order, as `reference.py`
(bit-for-bit). No I/O here; Taichi must be initialised by `backend.init` first.

Speed measures (each keeps the result bit-identical):
- SIMD across instances: LANES = 4 instances per group, one AVX2 register per quantity;
- the interior node loop runs in runs of nodes of one kind (straight hole / curved hole or tool node)
  so the loop bodies have no per-lane branches; the straight hole skips the contact-force sqrt and uses
  the per-node constants `mu_d N` and `mu_s N (1 + tol)`;
- a node at rest in every lane of its group that stays stuck (the usual case under stick-slip) takes a
  short path: only its tension is recorded (v, w and the other accumulators cannot change). In curved
  hole that test runs on the squared contact force with a 1e-12 margin, so the sqrt is only taken when
  a lane may slide;
- helical contact (engineering.md §14, friction.buckling_contact = "helical"): a node with a helical coefficient
  in some lane takes the general body (curved, tool and helical contact: RUN_ALL), whose contact force varies
  with T in straight hole too; with the switch off no run has that kind and the other bodies are as before. The
  window's helical step count tests the tension record against a per-node threshold (`layout.helical_threshold`),
  so straight hole still forms no node tension;
- the accumulator record is specialised by phase: inside the evaluation window (M_EVAL) the max/min
  tension goes to the eval pair only and the [t_on, t_end] extremes are max/min of both pairs at the
  end; before it (M_MIXED, a few percent of a run) per-lane masks; so a run compiles two kernels;
- an interior node records the extremes of ds = d_left + d_right, not of its tension tn = tn0 + 0.5 ds: that
  map is monotone as rounded, so the host's tn0 + 0.5 ds_max after the run is the extreme tension bit for
  bit (two flops less per node and step; straight hole never forms tn);
- the stuck short path tests "v_old = 0 in every lane" first, so a node moving in some lane skips the force
  test; friction_stick_slip in 15 vector ops (min/max for the sign tests, one select for the kept/broken
  away velocity, see there);
- max/min of the accumulators as a plain compare-select (no NaN fix-up), the stuck count only at output
  samples, the tool forces (one sin per shaker and step) computed once per step;
- vertical hole (no contact force in any lane of a group: RUN_FREE) takes a frictionless body, v = Q invd, with no
  friction decision and no friction sum (both exact there, see `interior`);
- the friction applied comes from the stick-slip decision's own masks (`friction_stick_slip_ff`), the window's
  helical step count is loaded and stored only when some lane reaches the limit, the acceleration accumulators
  hold the velocity change (scaled by 1/tau on the host), and a curved node's held test reads its
  (mu_s (1 + tol))^2 margin from a slot (N_C2M);
- the node field is two nested dense levels (`Engine.__init__`), so a node's address is a pointer step, not a
  32-bit index times the node stride (five instructions less per node); the two loops LLVM would then vectorise
  across nodes, with gathers that are far slower here (the frictionless body, the stuck count), are kept scalar.

Several node counts in one launch (`Engine.load_many`): every lane's instance sits at the bottom of the launch's N
nodes (the bit at N - 1) below its top node `top_l` (inert zero nodes above it); a group starts at its lanes'
smallest top `top[g]`. A lane whose top node lies deeper (a shorter string packed with longer ones) has that node
updated by the top-node code at its own index, kept aside in `keep` while the interior loop passes it (the loop's
carry out of it, d_right and the old w, is the top node's own) and put back after the loop: bit for bit its batch
alone. A group of one node count (every batch alone) skips all of that on one scalar test per step.
"""

import numpy as np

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
    RUN_CURVED,
    RUN_FREE,
    RUN_TOOL,
    STICK_FACTOR,
    runs,
    to_lanes,
)
from .physics import (
    accumulate,
    all_lanes,
    any_lanes,
    bit_contact,
    contact_sq,
    friction_force,
    friction_literal,
    friction_stick_slip_ff,
    helical_force,
    node_velocity,
    shaker_force,
    vmax,
    vmin,
)

ti = taichi()

HELD_MIN_SQ = 1e-250


class CpuKernel:
    """The CPU kernel and its host-side preparation; mixed into `Engine`, whose fields it uses."""

    def _load_runs(self, batch, pad: np.ndarray, G: int, N: int, top: np.ndarray) -> None:
        """The CPU kernel's node runs per group: curved hole in any lane, a tool force in any lane, helical contact
        in any lane. `batch`: the launch's per-instance arrays (a Batch, or `Engine.load_many`'s bottom-aligned
        (B, N) node arrays and shifted shaker nodes); `top` (G,): each group's top node, its interior runs over
        nodes top + 1 .. N - 2."""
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

    def _segments(self, k0: int, n: int):
        """Split steps [k0, k0+n) into spans of one accumulator phase: (start, count, mode).

        M_EVAL (every lane inside the evaluation window) is the fast one; everything before it runs with
        per-lane masks (M_MIXED), a few percent of a run, so one run compiles at most two kernels.
        """
        on_hi, ev_hi = self._phase[1], self._phase[3]
        start = max(ev_hi, on_hi) if self._fold else k0 + n
        cut = min(max(start, k0), k0 + n)
        return [(a, b - a, m) for a, b, m in ((k0, cut, M_MIXED), (cut, k0 + n, M_EVAL)) if b > a]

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
    def tool_forces(self, g, t, S):
        """Nodal tool forces at time t, scattered in the reference's order (upper j, upper j+1, lower j,
        lower j+1, each over the shakers); a shaker not yet reached adds an exact zero."""
        for s in range(S):
            for ln in ti.static(range(LANES)):
                self.frc[g, s][ln] = shaker_force(self.sh[g, s][H_AMP, ln], t - self.sh[g, s][H_DELAY, ln],
                                                  self.insi[g][J_SHAPE, ln], self.ins[g][I_FREQ, ln], False)
        for s in range(S):
            for ln in ti.static(range(LANES)):
                j = self.shi[g, s][K_JU, ln]
                self.nd[g, j][N_F, ln] = self.nd[g, j][N_F, ln] + -self.frc[g, s][ln] * (1.0 - self.sh[g, s][H_FU, ln])
        for s in range(S):
            for ln in ti.static(range(LANES)):
                j = self.shi[g, s][K_JU, ln] + 1
                self.nd[g, j][N_F, ln] = self.nd[g, j][N_F, ln] + -self.frc[g, s][ln] * self.sh[g, s][H_FU, ln]
        for s in range(S):
            for ln in ti.static(range(LANES)):
                j = self.shi[g, s][K_JL, ln]
                self.nd[g, j][N_F, ln] = self.nd[g, j][N_F, ln] + self.frc[g, s][ln] * (1.0 - self.sh[g, s][H_FL, ln])
        for s in range(S):
            for ln in ti.static(range(LANES)):
                j = self.shi[g, s][K_JL, ln] + 1
                self.nd[g, j][N_F, ln] = self.nd[g, j][N_F, ln] + self.frc[g, s][ln] * self.sh[g, s][H_FL, ln]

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
    def record(self, g, p, v_new, v_old, tn, ff, nf, ton, ev, mode: ti.template(),
               with_n: ti.template()):
        """Per-node accumulators of spec §8 and engineering.md §12, §15 for this step (phase `mode`): the
        steps before the window (`ton`) into the first set, the window's (`ev`) into the second (M_EVAL: every
        lane in the window, only the second, unmasked); folded on the host."""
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
            self.st(g, p, N_TMAX, ti.select(ton, vmax(self.ld(g, p, N_TMAX), tn), self.ld(g, p, N_TMAX)))
            self.st(g, p, N_TMIN, ti.select(ton, vmin(self.ld(g, p, N_TMIN), tn), self.ld(g, p, N_TMIN)))
            self.st(g, p, N_TEMAX, ti.select(ev, vmax(self.ld(g, p, N_TEMAX), tn), self.ld(g, p, N_TEMAX)))
            self.st(g, p, N_TEMIN, ti.select(ev, vmin(self.ld(g, p, N_TEMIN), tn), self.ld(g, p, N_TEMIN)))
        else:
            self.st(g, p, N_TEMAX, vmax(self.ld(g, p, N_TEMAX), tn))
            self.st(g, p, N_TEMIN, vmin(self.ld(g, p, N_TEMIN), tn))

    @ti.func
    def slide(self, g, p, r, tn, w0, v_old, nf, stickn, mus, mud, tau, on, ton, ev, curved: ti.template(),
              mode: ti.template(), law: ti.template()):
        """The full update of an interior node: friction decision, record, new v and w."""
        q = r + self.ld(g, p, N_CM) * v_old
        invd = self.ld(g, p, N_INVD)
        v_new = v_old
        ff = q
        if ti.static(law == 1):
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
    def interior(self, g, p, d_left, w0, tau, on, ton, ev, curved: ti.template(),
                 tool: ti.template(), helical: ti.template(), mode: ti.template(), law: ti.template(),
                 free: ti.template() = False):
        """Node p (0 < p < N-1), in place: element p's tension uses w[p], w[p+1] before either moves.

        w0 = w[p] (carried from the previous node). Returns (element p's tension increment, old w[p+1]).
        A node that is stuck in every lane and stays stuck (|Q| within static friction) only records its
        tension: its velocity, displacement and the other accumulators do not change (bit for bit).
        `helical` (with curved and tool): the contact force gains the helical term (engineering.md §14), so the
        stuck test needs the contact force itself: it takes the sqrt and the exact test |Q| <= mu_s N (1 + tol).
        `free` (straight hole, no contact force in any lane: vertical hole): friction cannot act, so either law's
        update is v = Q invd (equal to the reference's up to the sign of a zero velocity) and the friction sum
        stays 0 (the reference's adds +-0: the friction applied is +-mu_d 0, or Q = 0 at rest).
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
        elif ti.static(helical):
            tn = self.ld(g, p, N_TN0) + 0.5 * ds
            x = contact_sq(tn, self.ld(g, p, N_KA), self.ld(g, p, N_KP), self.ld(g, p, N_LATS))
            nf = ti.sqrt(x) + helical_force(tn, self.ld(g, p, N_HC), ds <= self.ld(g, p, N_HTHR))
            if ti.static(law == 0):
                stickn = mus * nf * STICK_FACTOR
                held = all_lanes(v_old == 0.0)
                if held:
                    held = all_lanes(ti.abs(r) <= stickn)  # Q = r exactly when v_old = 0: slide's own test
                if held:
                    self.record_friction(g, p, r, nf, ev, mode, True)
                    self.record_tension(g, p, ds, ton, ev, mode)
                else:
                    self.slide(g, p, r, ds, w0, v_old, nf, stickn, mus, mud, tau, on, ton, ev, curved, mode,
                               law)
            else:
                self.slide(g, p, r, ds, w0, v_old, nf, nf, mus, mud, tau, on, ton, ev, curved, mode, law)
        elif ti.static(curved):
            tn = self.ld(g, p, N_TN0) + 0.5 * ds
            x = contact_sq(tn, self.ld(g, p, N_KA), self.ld(g, p, N_KP), self.ld(g, p, N_LATS))
            if ti.static(law == 0):
                held = all_lanes(v_old == 0.0)  # a node that moved in a lane slides: skip the rest of the test
                if held:
                    held = all_lanes((r * r <= self.ld(g, p, N_C2M) * x) & (x >= HELD_MIN_SQ))
                if held:  # friction Q = r (v_old = 0), the contact force needs its sqrt here only
                    self.record_friction(g, p, r, ti.sqrt(x), ev, mode, True)
                    self.record_tension(g, p, ds, ton, ev, mode)
                else:
                    nf = ti.sqrt(x)
                    self.slide(g, p, r, ds, w0, v_old, nf, mus * nf * STICK_FACTOR, mus, mud, tau, on, ton,
                               ev, curved, mode, law)
            else:
                nf = ti.sqrt(x)
                self.slide(g, p, r, ds, w0, v_old, nf, nf, mus, mud, tau, on, ton, ev, curved, mode, law)
        elif ti.static(law == 0):
            stickn = self.ld(g, p, N_STKN)
            held = all_lanes(v_old == 0.0)
            if held:
                held = all_lanes(ti.abs(r) <= stickn)  # Q = r + c v_old = r exactly when v_old = 0
            if held:
                self.record_friction(g, p, r, r, ev, mode, False)
                self.record_tension(g, p, ds, ton, ev, mode)
            else:
                self.slide(g, p, r, ds, w0, v_old, stickn, stickn, mus, mud, tau, on, ton, ev, curved, mode,
                           law)
        else:
            nf = self.ld(g, p, N_NF0)
            self.slide(g, p, r, ds, w0, v_old, nf, nf, mus, mud, tau, on, ton, ev, curved, mode, law)
        return d_right, w1

    @ti.func
    def ld_keep(self, g, ln, c: ti.template()):
        return ti.Vector([self.keep[g, ln][c, j] for j in ti.static(range(LANES))])

    @ti.func
    def top_node(self, g, t0, tau, ton, ev, mode: ti.template(), law: ti.template()):
        """The top node t0 of every lane, in place -> (its velocity, element t0's tension increment)."""
        w0 = self.ld(g, t0, N_W)
        d_right = self.ld(g, t0, N_EAH) * (self.ld(g, t0 + 1, N_W) - w0)
        tn = self.ld(g, t0, N_TN0) + d_right
        r = self.ld(g, t0, N_R0) + d_right + self.ld(g, t0, N_F)
        v_old = self.ld(g, t0, N_V)
        mus, mud = self.ld(g, t0, N_MUS), self.ld(g, t0, N_MUD)
        hel = helical_force(tn, self.ld(g, t0, N_HC), tn <= self.ld(g, t0, N_HTHR))  # exact 0 when off
        q0, nf0, v_top = node_velocity(r, v_old, self.ld(g, t0, N_CM), self.ld(g, t0, N_INVD), tn,
                                       self.ld(g, t0, N_KA), self.ld(g, t0, N_KP), self.ld(g, t0, N_LATS),
                                       hel, mus, mud, law)
        ff0 = friction_force(q0, v_top, mud * nf0, nf0, mus, mud, v_old, law)
        self.record(g, t0, v_top, v_old, tn, ff0, nf0, ton, ev, mode, True)
        self.st(g, t0, N_V, v_top)
        self.st(g, t0, N_W, w0 + tau * v_top)
        return v_top, d_right

    @ti.kernel
    def _advance(self, k0: ti.i32, nsteps: ti.i32, s_base: ti.i32, G: ti.i32, N: ti.i32, S: ti.i32, tau: ti.f64,
                 every: ti.i32, law: ti.template(), mode: ti.template(), fold: ti.template()):
        ti.loop_config(block_dim=1)
        for g in range(G):
            kon, kev = self.ld_insi(g, J_KON), self.ld_insi(g, J_KEV)
            dirichlet, rop = self.ld_insi(g, J_DIR), self.ld_ins(g, I_ROP)
            wsum, wsum2 = self.ld_ins(g, I_WSUM), self.ld_ins(g, I_WSUM2)
            wmin, wmax = self.ld_ins(g, I_WMIN), self.ld_ins(g, I_WMAX)
            wsuml, kmid = self.ld_ins(g, I_WSUML), self.ld_insi(g, J_KMID)
            nrun = self.n_runs[g]
            t0 = self.top[g]  # the group's top node (0 unless a launch of several node counts)
            tl = ti.Vector([self.top_l[g, ln] for ln in ti.static(range(LANES))])  # each lane's
            lane = ti.Vector([ln for ln in ti.static(range(LANES))])
            shorter = False
            for ln in ti.static(range(LANES)):
                shorter = shorter | (tl[ln] > t0)
            b = N - 1
            for kk in range(nsteps):
                k = k0 + kk
                on = k >= kon
                ev = k >= kev
                ton = on
                if ti.static(fold):
                    ton = on & (k < kev)  # eval steps go to the eval pair only; folded at the end
                t = k * tau
                self.tool_forces(g, t, S)
                # top node: node t0, the group's; a lane whose instance is shorter (a launch of several node
                # counts) has inert pad nodes above its own top node, which the interior loop passes
                v_top, d_right = self.top_node(g, t0, tau, ton, ev, mode, law)
                if shorter:
                    for ln in range(LANES):
                        p = self.top_l[g, ln]
                        if p > t0:  # its top node's update, kept aside while the interior loop passes it
                            old = self.nd[g, p]
                            v_l, _ = self.top_node(g, p, tau, ton, ev, mode, law)
                            self.keep[g, ln] = self.nd[g, p]
                            self.nd[g, p] = old
                            v_top = ti.select(lane == ln, v_l, v_top)
                d_left = d_right
                w_c = self.ld(g, t0 + 1, N_W)
                # interior nodes, run by run
                for ri in range(nrun):
                    p0, p1, kind = self.run_start[g, ri], self.run_start[g, ri + 1], self.run_kind[g, ri]
                    if kind == 0:
                        for p in range(p0, p1):
                            d_left, w_c = self.interior(g, p, d_left, w_c, tau, on, ton, ev,
                                                        False, False, False, mode, law)
                    elif kind == RUN_CURVED:
                        for p in range(p0, p1):
                            d_left, w_c = self.interior(g, p, d_left, w_c, tau, on, ton, ev,
                                                        True, False, False, mode, law)
                    elif kind == RUN_CURVED | RUN_TOOL:
                        for p in range(p0, p1):
                            d_left, w_c = self.interior(g, p, d_left, w_c, tau, on, ton, ev,
                                                        True, True, False, mode, law)
                    elif kind == RUN_FREE:
                        # its bound re-read from memory, so LLVM cannot count the loop: it would vectorise the
                        # branch-free body across nodes, with gathers (4 lanes x 4 nodes), far slower
                        p = p0
                        while p < self.run_start[g, ri + 1]:
                            d_left, w_c = self.interior(g, p, d_left, w_c, tau, on, ton, ev,
                                                        False, False, False, mode, law, True)
                            p += 1
                    else:  # RUN_ALL: helical contact (engineering.md §14)
                        for p in range(p0, p1):
                            d_left, w_c = self.interior(g, p, d_left, w_c, tau, on, ton, ev,
                                                        True, True, True, mode, law)
                if shorter:  # the lanes' own top nodes (the interior loop took them for interior nodes)
                    for ln in range(LANES):
                        p = self.top_l[g, ln]
                        if p > t0:
                            m = lane == ln
                            for c0 in ti.static(range(0, N_SLOTS, 16)):  # unrolled in pieces (as _put_nodes)
                                for c in ti.static(range(c0, min(c0 + 16, N_SLOTS))):
                                    self.st(g, p, c, ti.select(m, self.ld_keep(g, ln, c), self.ld(g, p, c)))
                # bit node against the hole bottom (spec §5, §8)
                tn = self.ld(g, b, N_TN0) + d_left
                wb = self.ld(g, b, N_W)
                r = self.ld(g, b, N_R0) - d_left + self.ld(g, b, N_F)
                v_old = self.ld(g, b, N_V)
                invd = self.ld(g, b, N_INVD)
                mus, mud = self.ld(g, b, N_MUS), self.ld(g, b, N_MUD)
                hel = helical_force(tn, self.ld(g, b, N_HC), tn <= self.ld(g, b, N_HTHR))
                q, nf, vfree = node_velocity(r, v_old, self.ld(g, b, N_CM), invd, tn, self.ld(g, b, N_KA),
                                             self.ld(g, b, N_KP), self.ld(g, b, N_LATS), hel, mus, mud, law)
                v_new, wob, ffb = bit_contact(q, nf, mus, mud, vfree, v_old, invd, wb, rop * ((k + 1) * tau), tau,
                                              dirichlet, law)
                self.record(g, b, v_new, v_old, tn, ffb, nf, ton, ev, mode, True)
                self.st(g, b, N_V, v_new)
                self.st(g, b, N_W, wb + tau * v_new)
                self.clear_tool_forces(g, S)
                if ti.static(mode == M_EVAL):
                    wsum = wsum + wob
                    wsum2 = wsum2 + wob * wob
                    wmin = ti.min(wmin, wob)
                    wmax = ti.max(wmax, wob)
                elif ti.static(mode == M_MIXED):
                    wsum = wsum + ti.select(ev, wob, 0.0)
                    wsum2 = wsum2 + ti.select(ev, wob * wob, 0.0)
                    wmin = ti.select(ev, ti.min(wmin, wob), wmin)
                    wmax = ti.select(ev, ti.max(wmax, wob), wmax)
                wsuml = wsuml + ti.select(k >= kmid, wob, 0.0)  # kmid >= kev: inside the window in any mode
                if (k + 1) % every == 0:
                    s = (k + 1) // every - s_base - 1
                    stuck = ti.Vector([0.0] * LANES)  # a float sum (exact here) is an ordered reduction: LLVM keeps
                    for p in range(t0, N):  # this loop scalar, not vectorised across nodes with gathers
                        stuck += ti.select((self.ld(g, p, N_V) == 0.0) & (p >= tl), 1.0, 0.0)
                    for ln in ti.static(range(LANES)):
                        i = g * LANES + ln
                        self.wob_n[i, s] = wob[ln]
                        self.top_velocity_m_s[i, s] = v_top[ln]
                        self.top_displacement_m[i, s] = self.ins[g][I_U0, ln] + self.nd[g, tl[ln]][N_W, ln]
                        self.stuck_fraction[i, s] = stuck[ln] / (N - tl[ln])
            for ln in ti.static(range(LANES)):
                self.ins[g][I_WSUM, ln] = wsum[ln]
                self.ins[g][I_WSUM2, ln] = wsum2[ln]
                self.ins[g][I_WMIN, ln] = wmin[ln]
                self.ins[g][I_WMAX, ln] = wmax[ln]
                self.ins[g][I_WSUML, ln] = wsuml[ln]


