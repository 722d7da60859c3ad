"""The Taichi engine: per-node physics as @ti.func, kernels that advance B instances many steps.

Two kernel shapes over the same fields and host code, calling the same per-node @ti.func physics:
`Engine._advance` for the CPU (below) and `Engine._advance_block` for GPUs (cuda, vulkan: a thread block per
instance, nodes across its threads, see there). `Engine.advance` picks by the initialised arch.

CPU: parallel over groups of LANES instances (outermost loop), the time loop and the node loop serial inside,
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
  samples, the tool forces (one sin per shaker and step) computed once per step.
"""

import math

import numpy as np

from . import backend
from .backend import taichi
from .batch import LAWS, STICK_TOLERANCE, Batch
from .outputs import BIG, RawOutputs

ti = taichi()

TWO_PI = 2.0 * math.pi
SAMPLES_PER_CHUNK = 256
LANES = 4
"""Instances per SIMD group (4 doubles = one AVX2 register)."""
GPU_ARCHS = backend.GPU_ARCHS
"""Arches that run the block-per-instance kernel (`Engine._advance_block`)."""
MAX_BLOCK_THREADS = 512
"""Default cap on threads per block: each thread holds ~21 float64 per node in registers (65536 32-bit
registers per block leave 128 per thread at 512 threads, the cap `backend` gives ptxas on CUDA)."""
STICK_FACTOR = 1.0 + STICK_TOLERANCE
HELD_MARGIN = 1.0 - 1e-12
"""Curved hole, node at rest: Q^2 <= (mu_s (1 + tol))^2 F^2 HELD_MARGIN proves |Q| <= mu_s F (1 + tol) as
computed (round-off is ~1e-15 relative) without the sqrt; inside the margin the exact test decides."""
HELD_MIN_SQ = 1e-250

# ----------------------------------------------------------------------------- per-node physics
# Elementwise: each works on scalars (a future one-thread-per-node CUDA kernel) or on lane vectors.


@ti.func
def sgn(x):
    return ti.select(x > 0, 1.0, 0.0) - ti.select(x < 0, 1.0, 0.0)


@ti.func
def contact_sq(tn, ka, kp, lat_s):
    """Square of the contact force per length (spec §3), lat_s = sign * lateral weight."""
    return (tn * ka - lat_s) ** 2 + (tn * kp) ** 2


@ti.func
def contact(tn, ka, kp, lat_s):
    """Contact force per length (spec §3). Straight hole (ka = kp = 0): exactly |lat|."""
    return ti.sqrt(contact_sq(tn, ka, kp, lat_s))


@ti.func
def friction_stick_slip(q, mudn, stickn, v_old, invd):
    """Velocity after the friction decision of spec §4 (stick_slip).

    q: force that would stop the node this step (times invd: its velocity), mudn = mu_d N,
    stickn = mu_s N (1 + tol). Sliding on (sign kept): (q -/+ mu_d N) invd; otherwise stick, or break
    away against q. Equal, bit for bit, to (q - mu_d N sgn(v_old)) invd etc. (sgn = +-1 is exact).
    """
    a = (q - mudn) * invd
    b = (q + mudn) * invd
    # a > 0 implies q > 0 and b >= a (mu_d N >= 0, rounding is monotone), b < 0 implies q < 0: in both
    # cases the kept sliding velocity is select(q > 0, a, b); otherwise break away (same value) or stick
    # keep: v_old > 0 and a > 0, or v_old < 0 and b < 0 (the state is finite: min/max need no NaN care)
    keep = (vmin(v_old, a) > 0.0) | (vmax(v_old, b) < 0.0)
    vb = ti.select(q > 0.0, a, b)
    return ti.select(keep | (ti.abs(q) > stickn), vb, 0.0)


@ti.func
def friction_literal(q, nf, mus, mud, v_old, invd):
    """Eq 11/21 as printed (seed_literal): no true sticking."""
    mu = ti.select(v_old <= 0.0, mus, mud)
    return (q - sgn(v_old) * mu * nf) * invd


@ti.func
def friction_update(q, nf, mus, mud, v_old, invd, law: ti.template()):
    """Velocity after the friction decision: stick_slip (law 0) or seed_literal (law 1)."""
    v_new = v_old
    if ti.static(law == 0):
        v_new = friction_stick_slip(q, mud * nf, mus * nf * STICK_FACTOR, v_old, invd)
    else:
        v_new = friction_literal(q, nf, mus, mud, v_old, invd)
    return v_new


@ti.func
def vmax(a, b):
    """max without NaN handling (one maxpd; the state is finite): equal to ti.max up to the sign of zero."""
    return ti.select(a > b, a, b)


@ti.func
def vmin(a, b):
    return ti.select(a < b, a, b)


@ti.func
def pulse(shape, phase):
    return pulse_of(shape, ti.sin(phase))


@ti.func
def node_velocity(r, v_old, cm, invd, tn, ka, kp, lats, mus, mud, law: ti.template()):
    """Any node with its full contact force (the end nodes on the CPU, every node on the GPU): (q, N, v_new)."""
    q = r + cm * v_old
    nf = contact(tn, ka, kp, lats)
    return q, nf, friction_update(q, nf, mus, mud, v_old, invd, law)


@ti.func
def bit_contact(q, nf, mus, mud, vfree, v_old, invd, wb, bottom, tau, dirichlet, law: ti.template()):
    """The bit node against the hole bottom (spec §5, §8): (velocity, WOB).

    Its friction in contact follows the law: stick_slip against the motion the bottom imposes (held by up
    to mu_s N when that is none); seed_literal as Eq 11/21 print it, from the previous step's motion."""
    vc = (bottom - wb) / tau
    fc = q  # declared with q's type (lanes on the CPU, a scalar on the GPU)
    if ti.static(law == 0):
        fc = ti.select(vc == 0.0, ti.min(ti.max(q, -mus * nf), mus * nf), mud * nf * sgn(vc))
    else:
        fc = sgn(v_old) * ti.select(v_old <= 0.0, mus, mud) * nf
    wob_c = q - fc - vc / invd
    contact_on = (dirichlet == 1) | (wb + tau * vfree > bottom)
    v_new = ti.select(contact_on, vc, vfree)
    wob = ti.select(contact_on, ti.select(dirichlet == 1, wob_c, ti.max(wob_c, 0.0)), 0.0)
    return v_new, wob


@ti.func
def accumulate(vm, v2, am, a2, v_new, v_old, inv_tau, on, masked: ti.template()):
    """One step of the velocity / acceleration accumulators of spec §8: (max|v|, sum v^2, max|a|, sum a^2).
    `masked`: only lanes with `on` set count this step."""
    a = (v_new - v_old) * inv_tau
    vm1 = vmax(vm, ti.abs(v_new))
    am1 = vmax(am, ti.abs(a))
    v21 = v2 + v_new * v_new
    a21 = a2 + a * a
    if ti.static(masked):
        vm1 = ti.select(on, vm1, vm)
        v21 = v2 + ti.select(on, v_new * v_new, 0.0)
        am1 = ti.select(on, am1, am)
        a21 = a2 + ti.select(on, a * a, 0.0)
    return vm1, v21, am1, a21


@ti.func
def shaker_force(amp, tl, shape, freq, poly_sin: ti.template()):
    """One shaker's axial force at local time tl (exact zero before its pulse arrives or when unused)."""
    force = 0.0
    if amp != 0.0 and tl >= 0.0:
        phase = TWO_PI * freq * tl
        if ti.static(poly_sin):
            force = amp * pulse_of(shape, sin_f64(phase))
        else:
            force = amp * pulse(shape, phase)
    return force


@ti.func
def pulse_of(shape, s):
    out = s
    if shape == 1:
        out = ti.max(s, 0.0)
    elif shape == 2:
        out = 0.5 + s
    return out


# fdlibm / musl sin in float64 for backends without a float64 sine (Vulkan's GLSL.std.450 Sin is 32-bit only):
# Cody-Waite reduction by pi/2 in three parts (accurate for |x| < 2^20 pi/2), then the kernels __sin / __cos
_INVPIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_2, _PIO2_2T = 6.07710050630396597660e-11, 2.02226624879595063154e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@ti.func
def sin_f64(x):
    fn = ti.floor(x * _INVPIO2 + 0.5)
    n = ti.cast(fn, ti.i32)
    t = x - fn * _PIO2_1  # the product is exact: _PIO2_1 has 33 significant bits and fn < 2^20
    w = fn * _PIO2_2
    r = t - w
    w = fn * _PIO2_2T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    z = y0 * y0
    zz = z * z
    # __sin(y0, y1, 1)
    rs = _S2 + z * (_S3 + z * _S4) + z * zz * (_S5 + z * _S6)
    vs = z * y0
    sn = y0 - ((z * (0.5 * y1 - vs * rs) - y1) - vs * _S1)
    # __cos(y0, y1)
    rc = z * (_C1 + z * (_C2 + z * _C3)) + zz * zz * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    wc = 1.0 - hz
    cs = wc + (((1.0 - wc) - hz) + (z * rc - y0 * y1))
    q = n & 3
    out = sn
    if q == 1:
        out = cs
    elif q == 2:
        out = -sn
    elif q == 3:
        out = -cs
    return out


@ti.func
def lane(m: ti.template(), idx, c: ti.template(), ln):
    """Lane ln of slot c of the matrix field m at idx (a scalar or a vector index). Lanes are picked with
    static indices: Vulkan cannot index a matrix field dynamically (the GPU kernel does this only at a
    launch's start and end)."""
    out = m[idx][c, 0]
    for lc in ti.static(range(1, LANES)):
        if ln == lc:
            out = m[idx][c, lc]
    return out


@ti.func
def set_lane(m: ti.template(), idx, c: ti.template(), ln, x):
    for lc in ti.static(range(LANES)):
        if ln == lc:
            m[idx][c, lc] = x


@ti.func
def all_lanes(mask):
    out = mask[0]
    for ln in ti.static(range(1, LANES)):
        out = out & mask[ln]
    return out


# ----------------------------------------------------------------------------- layout

# per-node slots (each an L-vector): hot ones first
(N_W, N_V, N_F, N_INVD, N_CM, N_R0, N_EAH, N_TN0, N_MUDN, N_STKN,
 N_VMAX, N_V2, N_AMAX, N_A2, N_TMAX, N_TMIN, N_TEMAX, N_TEMIN,
 N_KA, N_KP, N_LATS, N_NF0) = range(22)
N_SLOTS = 22
_ACC = {"max_velocity_m_s": N_VMAX, "sum_v2": N_V2, "max_acceleration_m_s2": N_AMAX, "sum_a2": N_A2}
BLOCK_LOADED = (N_W, N_V, N_INVD, N_CM, N_R0, N_EAH, N_TN0, N_KA, N_KP, N_LATS,
                N_VMAX, N_V2, N_AMAX, N_A2, N_TMAX, N_TMIN, N_TEMAX, N_TEMIN)
"""Node slots the GPU kernel holds in registers, and those it writes back."""
BLOCK_SAVED = BLOCK_LOADED[:2] + BLOCK_LOADED[-8:]
# per-instance slots
I_MUS, I_MUD, I_ROP, I_FREQ, I_U0, I_WSUM, I_WSUM2, I_WMIN, I_WMAX = range(9)
I_SLOTS = 9
J_KON, J_KEV, J_DIR, J_SHAPE = range(4)
J_SLOTS = 4
# per-shaker slots
H_FU, H_FL, H_AMP, H_DELAY = range(4)
K_JU, K_JL = range(2)
_SERIES = ("wob_n", "top_velocity_m_s", "top_displacement_m", "stuck_fraction")
# node-run kinds: bit 0 curved hole (contact-force sqrt), bit 1 tool force present
RUN_CURVED, RUN_TOOL = 1, 2
# accumulator phases
M_EVAL, M_MIXED = range(2)


def block_shape(N: int, max_threads: int | None = None) -> tuple[int, int]:
    """GPU kernel shape for N nodes: (threads per block T, nodes per thread NPT), T a multiple of 32."""
    cap = max_threads or MAX_BLOCK_THREADS
    if cap < 32 or cap > 1024:
        raise ValueError(f"block threads {cap}: choose 32 ... 1024")
    cap = cap // 32 * 32  # whole warps, so rounding T up to a warp stays within the cap
    npt = math.ceil(N / cap)
    T = 32 * math.ceil(math.ceil(N / npt) / 32)
    return T, npt


def _runs(curved: np.ndarray, tool: np.ndarray, N: int):
    """Run starts and kinds over the interior nodes 1..N-2 of one group."""
    # a tool node takes the curved body (exact in straight hole too: sqrt(lat^2) = |lat|): three bodies, not four
    kind = (curved[1:N - 1] | tool[1:N - 1]).astype(np.int32) * RUN_CURVED | tool[1:N - 1].astype(np.int32) * RUN_TOOL
    if kind.size == 0:
        return np.array([1, 1], np.int32), np.zeros(0, np.int32)
    cut = np.flatnonzero(np.diff(kind)) + 1
    starts = np.concatenate([[0], cut, [kind.size]]) + 1
    return starts.astype(np.int32), kind[starts[:-1] - 1].astype(np.int32)


def _to_lanes(a, pad: np.ndarray, G: int) -> np.ndarray:
    """(B, ...) -> (G, ..., LANES): instances padded to whole groups (`pad` indexes them), lanes innermost."""
    a = np.asarray(a)[pad]
    return np.moveaxis(a.reshape(G, LANES, *a.shape[1:]), 1, -1)


def _tension(x: np.ndarray, tn0: np.ndarray, B: int, init: float) -> np.ndarray:
    """A tension extreme (B, N) from its slot (G, N, L): the interior nodes hold the extreme of
    ds = d_left + d_right, whose tension tn0 + 0.5 ds (the kernel's arithmetic, monotone in ds) is the
    extreme tension bit for bit; the end nodes hold the tension itself; `init` marks no step recorded."""
    G, N, L = x.shape
    x = np.ascontiguousarray(np.moveaxis(x, -1, 1).reshape(G * L, N)[:B])
    inner = x[:, 1:N - 1]
    x[:, 1:N - 1] = np.where(inner == init, init, tn0[:, 1:N - 1] + 0.5 * inner)
    return x


@ti.data_oriented
class Engine:
    """Fields for up to `cap_b` instances, `cap_n` nodes and `cap_s` shakers; reused between batches."""

    def __init__(self, cap_b: int, cap_n: int, cap_s: int):
        self.cap_b, self.cap_n, self.cap_s = cap_b, cap_n, cap_s
        self.block_threads: int | None = None
        """GPU kernel: threads per block (instance) at most; None = MAX_BLOCK_THREADS."""
        L = LANES
        self.cap_g = cap_g = (cap_b + L - 1) // L
        f64, i32 = ti.f64, ti.i32
        self.nd = ti.Matrix.field(N_SLOTS, L, f64, shape=(cap_g, cap_n))
        self.ins = ti.Matrix.field(I_SLOTS, L, f64, shape=cap_g)
        self.insi = ti.Matrix.field(J_SLOTS, L, i32, shape=cap_g)
        self.sh = ti.Matrix.field(4, L, f64, shape=(cap_g, cap_s))
        self.shi = ti.Matrix.field(2, L, i32, shape=(cap_g, cap_s))
        self.frc = ti.Vector.field(L, f64, shape=(cap_g, cap_s))
        self.run_start = ti.field(i32, shape=(cap_g, cap_n + 1))
        self.run_kind = ti.field(i32, shape=(cap_g, cap_n))
        self.n_runs = ti.field(i32, shape=cap_g)
        for name in _SERIES:
            setattr(self, name, ti.field(f64, shape=(cap_g * L, SAMPLES_PER_CHUNK)))

    def fits(self, B: int, N: int, S: int) -> bool:
        return B <= self.cap_b and N <= self.cap_n and S <= self.cap_s

    # -- host side ----------------------------------------------------------------------------
    def load(self, batch: Batch) -> None:
        B, N, S = batch.n_instances, batch.n_nodes, batch.n_shakers
        L, G = LANES, (B + LANES - 1) // LANES
        # pad to whole groups with copies of instance 0 (never read back)
        pad = np.concatenate([np.arange(B), np.zeros(G * L - B, dtype=np.int64)])

        def lanes(a):
            return _to_lanes(a, pad, G)

        law = LAWS[batch.law]
        nf0 = np.abs(batch.lat)
        nd = np.zeros((G, N, N_SLOTS, L))  # only the used part: an engine may be far larger than the batch
        for slot, arr in ((N_INVD, batch.inv_d), (N_CM, batch.c_minus), (N_R0, batch.r0_n), (N_EAH, batch.ea_h),
                          (N_TN0, batch.tn0_n), (N_KA, batch.ka), (N_KP, batch.kp),
                          (N_LATS, batch.sign[:, None] * batch.lat), (N_NF0, nf0),
                          (N_MUDN, batch.mu_d[:, None] * nf0),
                          (N_STKN, batch.mu_s[:, None] * nf0 * STICK_FACTOR)):
            nd[:G, :N, slot] = lanes(arr)
        nd[..., [N_TMAX, N_TMIN, N_TEMAX, N_TEMIN], :] = np.array([-BIG, BIG, -BIG, BIG])[:, None]
        self._put_nodes(nd)

        ins = np.zeros(self.ins.shape + (I_SLOTS, L))
        for slot, arr in ((I_MUS, batch.mu_s), (I_MUD, batch.mu_d), (I_ROP, batch.rop_m_s),
                          (I_FREQ, batch.freq_hz), (I_U0, batch.u0_top_m)):
            ins[:G, slot] = lanes(arr)
        ins[:, I_WMIN], ins[:, I_WMAX] = BIG, -BIG
        self.ins.from_numpy(ins)
        insi = np.zeros(self.insi.shape + (J_SLOTS, L), dtype=np.int32)
        for slot, arr in ((J_KON, batch.k_on), (J_KEV, batch.k_eval), (J_DIR, batch.dirichlet),
                          (J_SHAPE, batch.shape)):
            insi[:G, slot] = lanes(arr)
        self.insi.from_numpy(insi)

        sh = np.zeros(self.sh.shape + (4, L))
        shi = np.zeros(self.shi.shape + (2, L), dtype=np.int32)
        for slot, arr in ((H_FU, batch.sh_fu), (H_FL, batch.sh_fl), (H_AMP, batch.sh_amp_n),
                          (H_DELAY, batch.sh_delay_s)):
            sh[:G, :S, slot] = lanes(arr)
        shi[:G, :S, K_JU] = lanes(batch.sh_ju)
        shi[:G, :S, K_JL] = lanes(batch.sh_jl)
        self.sh.from_numpy(sh)
        self.shi.from_numpy(shi)

        if backend.current_arch() not in GPU_ARCHS:  # the GPU kernel has no node runs
            self._load_runs(batch, pad, G, N)

        self._dims = (B, N, S)
        self._law = law
        self._tau, self._every = float(batch.time_step_s), int(batch.output_every)
        kon, kev = np.asarray(batch.k_on), np.asarray(batch.k_eval)
        # the max/min tension of [t_on, t_end] is folded from both pairs when every eval step is an on step
        self._fold = bool(np.all(kev >= kon))
        self._phase = (int(kon.min()), int(kon.max()), int(kev.min()), int(kev.max()))

    def _load_runs(self, batch: Batch, pad: np.ndarray, G: int, N: int) -> None:
        """The CPU kernel's node runs per group: curved hole in any lane, a tool force in any lane."""
        L = LANES
        curved = _to_lanes((batch.ka != 0.0) | (batch.kp != 0.0), pad, G).any(axis=-1)  # (G, N)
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
            starts, kinds = _runs(curved[g], tool[g], N)
            rs[g, :starts.size] = starts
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

    def advance(self, k0: int, nsteps: int) -> None:
        """Advance the loaded batch by steps k0 .. k0+nsteps-1; series samples go to rows from k0 // every
        (at most SAMPLES_PER_CHUNK of them: the series fields hold no more, and kernels check no bounds)."""
        (B, N, S), tau, every, law = self._dims, self._tau, self._every, self._law
        if (k0 + nsteps) // every - k0 // every > SAMPLES_PER_CHUNK:
            raise ValueError(f"advance: {nsteps} steps hold more than {SAMPLES_PER_CHUNK} output samples; "
                             "advance in chunks")
        arch = backend.current_arch()
        if arch in GPU_ARCHS:
            T, npt = block_shape(N, self.block_threads)
            if S > T:  # threads 0..S-1 load the shakers and compute their forces
                raise ValueError(f"the GPU kernel takes at most {T} shakers per instance at {T} threads per block")
            try:
                self._advance_block(k0, nsteps, k0 // every, B, N, S, tau, every, law, self._fold, T, npt,
                                    arch == "vulkan")
            except RuntimeError as exc:  # compile or launch failure (e.g. too many registers for the block)
                raise backend.BackendError(
                    f"the GPU kernel failed on {arch} with {T} threads x {npt} nodes per block "
                    f"({str(exc).strip().splitlines()[0][:160]}); `wormti bench --block-threads` tries other "
                    "block sizes") from exc
            return
        G = (B + LANES - 1) // LANES
        for a, n, mode in self._segments(k0, nsteps):
            self._advance(a, n, k0 // every, G, N, S, tau, every, law, mode, self._fold)

    def run(self, batch: Batch, progress=None) -> RawOutputs:
        """Advance the loaded batch to its end, in chunks of SAMPLES_PER_CHUNK output samples."""
        self.load(batch)
        B, N, S = self._dims
        L = LANES
        out = RawOutputs.empty(B, N, batch.n_samples)
        out.wob_n[:, 0] = batch.initial_wob_n
        out.top_displacement_m[:, 0] = batch.u0_top_m
        out.stuck_fraction[:, 0] = 1.0
        every = batch.output_every
        chunk = SAMPLES_PER_CHUNK * every
        k = 0
        while k < batch.n_steps:
            n = min(chunk, batch.n_steps - k)
            self.advance(k, n)
            s0 = k // every + 1
            ns = (k + n) // every - k // every
            for name in _SERIES:
                getattr(out, name)[:, s0 : s0 + ns] = getattr(self, name).to_numpy()[:B, :ns]
            k += n
            if progress is not None:
                progress(k)
        G = (B + L - 1) // L
        nd = np.empty((G, N, N_SLOTS, L))
        self._get_nodes(nd)

        def per_instance(x):  # (G, N, L) -> (B, N)
            return np.ascontiguousarray(np.moveaxis(x, -1, 1).reshape(G * L, N)[:B])

        for name, slot in _ACC.items():
            setattr(out, name, per_instance(nd[:, :, slot]))
        tn0 = np.asarray(batch.tn0_n)
        tmax, tmin = _tension(nd[:, :, N_TMAX], tn0, B, -BIG), _tension(nd[:, :, N_TMIN], tn0, B, BIG)
        temax, temin = _tension(nd[:, :, N_TEMAX], tn0, B, -BIG), _tension(nd[:, :, N_TEMIN], tn0, B, BIG)
        if self._fold:
            tmax, tmin = np.maximum(tmax, temax), np.minimum(tmin, temin)
        out.max_tension_n, out.min_tension_n = tmax, tmin
        out.max_tension_eval_n, out.min_tension_eval_n = temax, temin
        ins = np.moveaxis(self.ins.to_numpy()[:G], -1, 1).reshape(G * L, I_SLOTS)[:B]
        out.wob_sum, out.wob_sum2 = ins[:, I_WSUM].copy(), ins[:, I_WSUM2].copy()
        out.wob_min, out.wob_max = ins[:, I_WMIN].copy(), ins[:, I_WMAX].copy()
        out.n_on = np.maximum(batch.n_steps - batch.k_on, 0).astype(np.int64)
        out.n_eval = np.maximum(batch.n_steps - batch.k_eval, 0).astype(np.int64)
        out.final_w = per_instance(nd[:, :, N_W])
        out.final_v = per_instance(nd[:, :, N_V])
        return out

    # -- device side --------------------------------------------------------------------------
    @ti.kernel
    def _put_nodes(self, a: ti.types.ndarray(dtype=ti.f64, ndim=4)):
        """Node slots of the first G groups and N nodes from a (G, N, slot, lane) array."""
        for g, p in ti.ndrange(a.shape[0], a.shape[1]):
            for c in ti.static(range(N_SLOTS)):
                for ln in ti.static(range(LANES)):
                    self.nd[g, p][c, ln] = a[g, p, c, ln]

    @ti.kernel
    def _get_nodes(self, a: ti.types.ndarray(dtype=ti.f64, ndim=4)):
        for g, p in ti.ndrange(a.shape[0], a.shape[1]):
            for c in ti.static(range(N_SLOTS)):
                for ln in ti.static(range(LANES)):
                    a[g, p, c, ln] = self.nd[g, p][c, ln]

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
    def record(self, g, p, v_new, v_old, tn, inv_tau, on, ton, ev, mode: ti.template()):
        """Per-node accumulators of spec §8 for this step (phase `mode`; per-lane masks for M_MIXED: `on`
        for velocity and acceleration, `ton` and `ev` for the two tension pairs)."""
        vm, v2, am, a2 = accumulate(self.ld(g, p, N_VMAX), self.ld(g, p, N_V2), self.ld(g, p, N_AMAX),
                                    self.ld(g, p, N_A2), v_new, v_old, inv_tau, on, mode == M_MIXED)
        self.st(g, p, N_VMAX, vm)
        self.st(g, p, N_V2, v2)
        self.st(g, p, N_AMAX, am)
        self.st(g, p, N_A2, a2)
        self.record_tension(g, p, tn, ton, ev, mode)

    @ti.func
    def record_tension(self, g, p, tn, ton, ev, mode: ti.template()):
        if ti.static(mode == M_MIXED):
            self.st(g, p, N_TMAX, ti.select(ton, vmax(self.ld(g, p, N_TMAX), tn), self.ld(g, p, N_TMAX)))
            self.st(g, p, N_TMIN, ti.select(ton, vmin(self.ld(g, p, N_TMIN), tn), self.ld(g, p, N_TMIN)))
            self.st(g, p, N_TEMAX, ti.select(ev, vmax(self.ld(g, p, N_TEMAX), tn), self.ld(g, p, N_TEMAX)))
            self.st(g, p, N_TEMIN, ti.select(ev, vmin(self.ld(g, p, N_TEMIN), tn), self.ld(g, p, N_TEMIN)))
        else:
            self.st(g, p, N_TEMAX, vmax(self.ld(g, p, N_TEMAX), tn))
            self.st(g, p, N_TEMIN, vmin(self.ld(g, p, N_TEMIN), tn))

    @ti.func
    def slide(self, g, p, r, tn, w0, v_old, nf, stickn, mus, mud, inv_tau, tau, on, ton, ev, curved: ti.template(),
              mode: ti.template(), law: ti.template()):
        """The full update of an interior node: friction decision, record, new v and w."""
        q = r + self.ld(g, p, N_CM) * v_old
        invd = self.ld(g, p, N_INVD)
        v_new = v_old
        if ti.static(law == 1):
            v_new = friction_literal(q, nf, mus, mud, v_old, invd)
        elif ti.static(curved):
            v_new = friction_stick_slip(q, mud * nf, stickn, v_old, invd)
        else:
            v_new = friction_stick_slip(q, self.ld(g, p, N_MUDN), stickn, v_old, invd)
        self.record(g, p, v_new, v_old, tn, inv_tau, on, ton, ev, mode)
        self.st(g, p, N_V, v_new)
        self.st(g, p, N_W, w0 + tau * v_new)

    @ti.func
    def interior(self, g, p, d_left, w0, mus, mud, c2m, inv_tau, tau, on, ton, ev, curved: ti.template(),
                 tool: ti.template(), mode: ti.template(), law: ti.template()):
        """Node p (0 < p < N-1), in place: element p's tension uses w[p], w[p+1] before either moves.

        w0 = w[p] (carried from the previous node). Returns (element p's tension increment, old w[p+1]).
        A node that is stuck in every lane and stays stuck (|Q| within static friction) only records its
        tension: its velocity, displacement and the other accumulators do not change (bit for bit).
        """
        w1 = self.ld(g, p + 1, N_W)
        d_right = self.ld(g, p, N_EAH) * (w1 - w0)
        ds = d_left + d_right  # tn = tn0 + 0.5 ds is monotone in ds: the extremes of ds are recorded
        r = self.ld(g, p, N_R0) + d_right - d_left
        if ti.static(tool):
            r = r + self.ld(g, p, N_F)
        v_old = self.ld(g, p, N_V)
        if ti.static(curved):
            tn = self.ld(g, p, N_TN0) + 0.5 * ds
            x = contact_sq(tn, self.ld(g, p, N_KA), self.ld(g, p, N_KP), self.ld(g, p, N_LATS))
            if ti.static(law == 0):
                held = all_lanes(v_old == 0.0)  # a node that moved in a lane slides: skip the rest of the test
                if held:
                    held = all_lanes((r * r <= c2m * x) & (x >= HELD_MIN_SQ))
                if held:
                    self.record_tension(g, p, ds, ton, ev, mode)
                else:
                    nf = ti.sqrt(x)
                    self.slide(g, p, r, ds, w0, v_old, nf, mus * nf * STICK_FACTOR, mus, mud, inv_tau, tau, on, ton,
                               ev, curved, mode, law)
            else:
                nf = ti.sqrt(x)
                self.slide(g, p, r, ds, w0, v_old, nf, nf, mus, mud, inv_tau, tau, on, ton, ev, curved, mode, law)
        elif ti.static(law == 0):
            stickn = self.ld(g, p, N_STKN)
            held = all_lanes(v_old == 0.0)
            if held:
                held = all_lanes(ti.abs(r) <= stickn)  # Q = r + c v_old = r exactly when v_old = 0
            if held:
                self.record_tension(g, p, ds, ton, ev, mode)
            else:
                self.slide(g, p, r, ds, w0, v_old, stickn, stickn, mus, mud, inv_tau, tau, on, ton, ev, curved, mode,
                           law)
        else:
            nf = self.ld(g, p, N_NF0)
            self.slide(g, p, r, ds, w0, v_old, nf, nf, mus, mud, inv_tau, tau, on, ton, ev, curved, mode, law)
        return d_right, w1

    @ti.kernel
    def _advance(self, k0: ti.i32, nsteps: ti.i32, s_base: ti.i32, G: ti.i32, N: ti.i32, S: ti.i32, tau: ti.f64,
                 every: ti.i32, law: ti.template(), mode: ti.template(), fold: ti.template()):
        ti.loop_config(block_dim=1)
        for g in range(G):
            inv_tau = 1.0 / tau
            mus, mud = self.ld_ins(g, I_MUS), self.ld_ins(g, I_MUD)
            c2m = (mus * STICK_FACTOR) * (mus * STICK_FACTOR) * HELD_MARGIN
            kon, kev = self.ld_insi(g, J_KON), self.ld_insi(g, J_KEV)
            dirichlet, rop = self.ld_insi(g, J_DIR), self.ld_ins(g, I_ROP)
            wsum, wsum2 = self.ld_ins(g, I_WSUM), self.ld_ins(g, I_WSUM2)
            wmin, wmax = self.ld_ins(g, I_WMIN), self.ld_ins(g, I_WMAX)
            nrun = self.n_runs[g]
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
                # top node
                w0 = self.ld(g, 0, N_W)
                d_right = self.ld(g, 0, N_EAH) * (self.ld(g, 1, N_W) - w0)
                tn = self.ld(g, 0, N_TN0) + d_right
                r = self.ld(g, 0, N_R0) + d_right + self.ld(g, 0, N_F)
                v_old = self.ld(g, 0, N_V)
                _q, _nf, v_top = node_velocity(r, v_old, self.ld(g, 0, N_CM), self.ld(g, 0, N_INVD), tn,
                                                   self.ld(g, 0, N_KA), self.ld(g, 0, N_KP), self.ld(g, 0, N_LATS),
                                                   mus, mud, law)
                self.record(g, 0, v_top, v_old, tn, inv_tau, on, ton, ev, mode)
                self.st(g, 0, N_V, v_top)
                self.st(g, 0, N_W, w0 + tau * v_top)
                d_left = d_right
                w_c = self.ld(g, 1, N_W)
                # interior nodes, run by run
                for ri in range(nrun):
                    p0, p1, kind = self.run_start[g, ri], self.run_start[g, ri + 1], self.run_kind[g, ri]
                    if kind == 0:
                        for p in range(p0, p1):
                            d_left, w_c = self.interior(g, p, d_left, w_c, mus, mud, c2m, inv_tau, tau, on, ton, ev,
                                                        False, False, mode, law)
                    elif kind == RUN_CURVED:
                        for p in range(p0, p1):
                            d_left, w_c = self.interior(g, p, d_left, w_c, mus, mud, c2m, inv_tau, tau, on, ton, ev,
                                                        True, False, mode, law)
                    else:
                        for p in range(p0, p1):
                            d_left, w_c = self.interior(g, p, d_left, w_c, mus, mud, c2m, inv_tau, tau, on, ton, ev,
                                                        True, True, mode, law)
                # bit node against the hole bottom (spec §5, §8)
                tn = self.ld(g, b, N_TN0) + d_left
                wb = self.ld(g, b, N_W)
                r = self.ld(g, b, N_R0) - d_left + self.ld(g, b, N_F)
                v_old = self.ld(g, b, N_V)
                invd = self.ld(g, b, N_INVD)
                q, nf, vfree = node_velocity(r, v_old, self.ld(g, b, N_CM), invd, tn, self.ld(g, b, N_KA),
                                                 self.ld(g, b, N_KP), self.ld(g, b, N_LATS), mus, mud, law)
                v_new, wob = bit_contact(q, nf, mus, mud, vfree, v_old, invd, wb, rop * ((k + 1) * tau), tau,
                                         dirichlet, law)
                self.record(g, b, v_new, v_old, tn, inv_tau, on, ton, ev, mode)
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
                if (k + 1) % every == 0:
                    s = (k + 1) // every - s_base - 1
                    stuck = ti.Vector([0] * LANES)
                    for p in range(N):
                        stuck += ti.select(self.ld(g, p, N_V) == 0.0, 1, 0)
                    w_top = self.ld(g, 0, N_W)
                    for ln in ti.static(range(LANES)):
                        i = g * LANES + ln
                        self.wob_n[i, s] = wob[ln]
                        self.top_velocity_m_s[i, s] = v_top[ln]
                        self.top_displacement_m[i, s] = self.ins[g][I_U0, ln] + w_top[ln]
                        self.stuck_fraction[i, s] = stuck[ln] / N
            for ln in ti.static(range(LANES)):
                self.ins[g][I_WSUM, ln] = wsum[ln]
                self.ins[g][I_WSUM2, ln] = wsum2[ln]
                self.ins[g][I_WMIN, ln] = wmin[ln]
                self.ins[g][I_WMAX, ln] = wmax[ln]


    # -- GPU kernel: one thread block per instance --------------------------------------------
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
        kernel's stuck short path and straight-hole constants are bit-identical shortcuts of it.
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
            inv_tau = 1.0 / tau
            mus, mud = lane(self.ins, g, I_MUS, ln), lane(self.ins, g, I_MUD, ln)
            rop, freq, u0 = lane(self.ins, g, I_ROP, ln), lane(self.ins, g, I_FREQ, ln), lane(self.ins, g, I_U0, ln)
            kon, kev = lane(self.insi, g, J_KON, ln), lane(self.insi, g, J_KEV, ln)
            dirichlet, shape = lane(self.insi, g, J_DIR, ln), lane(self.insi, g, J_SHAPE, ln)
            wsum, wsum2 = lane(self.ins, g, I_WSUM, ln), lane(self.ins, g, I_WSUM2, ln)
            wmin, wmax = lane(self.ins, g, I_WMIN, ln), lane(self.ins, g, I_WMAX, ln)
            amp, delay = 0.0, 0.0
            if t < S:
                gs = ti.Vector([g, t])
                amp, delay = lane(self.sh, gs, H_AMP, ln), lane(self.sh, gs, H_DELAY, ln)
                s_fu[t], s_fl[t] = lane(self.sh, gs, H_FU, ln), lane(self.sh, gs, H_FL, ln)
                s_ju[t], s_jl[t] = lane(self.shi, gs, K_JU, ln), lane(self.shi, gs, K_JL, ln)
                s_on[t] = ti.select(amp != 0.0, 1, 0)
            if t == 0:
                cnt[0] = 0
            ti.simt.block.sync()
            zero = ti.Vector([0.0] * NPT)
            w, v, invd, cm, r0, eah, eahl, tn0 = zero, zero, zero, zero, zero, zero, zero, zero
            ka, kp, lats = zero, zero, zero
            vmx, v2s, amx, a2s, tmx, tmn, temx, temn = zero, zero, zero, zero, zero, zero, zero, zero
            tool = ti.Vector([0] * NPT)
            for j in ti.static(range(NPT)):
                p = ti.min(t + j * T, N - 1)  # threads past the bit mirror it and never store
                # (a tuple bound to a name would copy the vectors: the zips name them in place)
                for c, x in ti.static(zip(BLOCK_LOADED, (w, v, invd, cm, r0, eah, tn0, ka, kp, lats, vmx, v2s, amx,
                                                         a2s, tmx, tmn, temx, temn))):
                    x[j] = lane(self.nd, ti.Vector([g, p]), c, ln)
                eahl[j] = lane(self.nd, ti.Vector([g, ti.max(p - 1, 0)]), N_EAH, ln)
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
                    if p < N:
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
                        d_right = eah[j] * (wsh[buf * M + ti.min(p + 1, N - 1)] - w0)
                        v_old = v[j]
                        v_new = v_old
                        rec = 0.0  # the tension record: ds for interior nodes, the tension at the ends
                        if p == 0:
                            tn = tn0[j] + d_right
                            _q, _nf, v_new = node_velocity(r0[j] + d_right + f, v_old, cm[j], invd[j], tn, ka[j],
                                                           kp[j], lats[j], mus, mud, law)
                            rec = tn
                            v_top = v_new
                        elif p == N - 1:
                            tn = tn0[j] + d_left
                            q, nf, vfree = node_velocity(r0[j] - d_left + f, v_old, cm[j], invd[j], tn, ka[j],
                                                         kp[j], lats[j], mus, mud, law)
                            v_new, wob = bit_contact(q, nf, mus, mud, vfree, v_old, invd[j], w0,
                                                     rop * ((k + 1) * tau), tau, dirichlet, law)
                            rec = tn
                        else:
                            ds = d_left + d_right
                            r = r0[j] + d_right - d_left
                            if tool[j]:
                                r = r + f
                            _q, _nf, v_new = node_velocity(r, v_old, cm[j], invd[j], tn0[j] + 0.5 * ds, ka[j],
                                                           kp[j], lats[j], mus, mud, law)
                            rec = ds
                        vmx[j], v2s[j], amx[j], a2s[j] = accumulate(vmx[j], v2s[j], amx[j], a2s[j], v_new, v_old,
                                                                    inv_tau, on, True)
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
                if (k + 1) % every == 0:
                    s = (k + 1) // every - s_base - 1
                    stuck = 0
                    for j in ti.static(range(NPT)):
                        if t + j * T < N and v[j] == 0.0:
                            stuck += 1
                    ti.atomic_add(cnt[0], stuck)
                    ti.simt.block.sync()
                    if t == 0:
                        self.stuck_fraction[i, s] = cnt[0] / N
                        self.top_velocity_m_s[i, s] = v_top
                        self.top_displacement_m[i, s] = u0 + w[0]
                    for j in ti.static(range(NPT)):
                        if t + j * T == N - 1:
                            self.wob_n[i, s] = wob
                    ti.simt.block.sync()
                    if t == 0:
                        cnt[0] = 0
            for j in ti.static(range(NPT)):
                p = t + j * T
                if p < N:
                    for c, x in ti.static(zip(BLOCK_SAVED, (w, v, vmx, v2s, amx, a2s, tmx, tmn, temx, temn))):
                        set_lane(self.nd, ti.Vector([g, p]), c, ln, x[j])
                if p == N - 1:
                    for c, x in ti.static(zip((I_WSUM, I_WSUM2, I_WMIN, I_WMAX), (wsum, wsum2, wmin, wmax))):
                        set_lane(self.ins, g, c, ln, x)

_engines: dict[tuple[int, int, int], Engine] = {}


def _cap(n: int, lo: int) -> int:
    return max(lo, 1 << max(0, (n - 1)).bit_length())


def engine_for(B: int, N: int, S: int) -> Engine:
    """An engine whose fields fit (B, N, S); reused across batches to avoid recompiling."""
    for eng in _engines.values():
        if eng.fits(B, N, S):
            return eng
    # generous minimum capacities: one engine (one set of compiled kernels) serves most batches
    key = (_cap(B, 32), _cap(N, 1024), _cap(S, 8))
    eng = Engine(*key)
    _engines[key] = eng
    return eng


def drop_engines() -> None:
    _engines.clear()


def run_batch(batch: Batch, progress=None) -> RawOutputs:
    """Run `batch` on the Taichi engine (backend must be initialised)."""
    eng = engine_for(batch.n_instances, batch.n_nodes, batch.n_shakers)
    return eng.run(batch, progress)
