"""The host side of the Taichi engine: fields sized for a batch, loading, chunked runs, reading back.

`Engine` holds the fields and mixes in the two kernels over them: `CpuKernel._advance` (cpu.py) and
`GpuKernel._advance_block` (gpu.py, cuda and vulkan). An engine is built for the runtime's arch
(`backend.RUNTIME`), which also keeps the compiled engines (`engine_for`). No I/O here.
"""

import numpy as np

from ..numerics.batch import LAWS, Batch
from ..numerics.outputs import BIG, RawOutputs
from . import backend
from .backend import GPU_ARCHS, taichi
from .cpu import CpuKernel
from .gpu import GpuKernel
from .layout import (
    ACCUMULATORS,
    H_AMP,
    H_DELAY,
    H_FL,
    H_FU,
    HELD_MARGIN,
    I_FREQ,
    I_MUD,
    I_MUS,
    I_ROP,
    I_SLOTS,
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
    J_SLOTS,
    K_JL,
    K_JU,
    LANES,
    N_C2M,
    N_CM,
    N_EAH,
    N_HC,
    N_HTHR,
    N_INVD,
    N_KA,
    N_KP,
    N_LATS,
    N_MUD,
    N_MUDN,
    N_MUS,
    N_NF0,
    N_R0,
    N_SLOTS,
    N_STKN,
    N_TEMAX,
    N_TEMIN,
    N_TMAX,
    N_TMIN,
    N_TN0,
    N_V,
    N_W,
    SAMPLES_PER_CHUNK,
    SERIES,
    STICK_FACTOR,
    block_shape,
    engine_capacity,
    helical_threshold,
    tension_extreme,
    to_lanes,
)

ti = taichi()

SLOT_UNROLL = 16
"""Node slots copied per unrolled piece in `_put_nodes` / `_get_nodes` (the same code as one loop of N_SLOTS)."""


@ti.data_oriented
class Engine(CpuKernel, GpuKernel):
    """Fields for up to `cap_b` instances, `cap_n` nodes and `cap_s` shakers on `arch`; reused between batches."""

    def __init__(self, cap_b: int, cap_n: int, cap_s: int, arch: str = "cpu"):
        self.cap_b, self.cap_n, self.cap_s = cap_b, cap_n, cap_s
        self.arch = arch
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
        for name in SERIES:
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
            return to_lanes(a, pad, G)

        law = LAWS[batch.law]
        nf0 = np.abs(batch.lat)
        nd = np.zeros((G, N, N_SLOTS, L))  # only the used part: an engine may be far larger than the batch
        for slot, arr in ((N_INVD, batch.inv_d), (N_CM, batch.c_minus), (N_R0, batch.r0_n), (N_EAH, batch.ea_h),
                          (N_TN0, batch.tn0_n), (N_KA, batch.ka), (N_KP, batch.kp),
                          (N_LATS, batch.sign[:, None] * batch.lat), (N_NF0, nf0),
                          (N_MUDN, batch.mu_d * nf0), (N_STKN, batch.mu_s * nf0 * STICK_FACTOR),
                          (N_MUS, batch.mu_s), (N_MUD, batch.mu_d),
                          (N_C2M, (batch.mu_s * STICK_FACTOR) * (batch.mu_s * STICK_FACTOR) * HELD_MARGIN),
                          (N_HTHR, helical_threshold(batch.tn0_n, batch.helical_critical_n)),
                          (N_HC, batch.helical_per_n2)):
            nd[:G, :N, slot] = lanes(arr)
        nd[:G, :N, N_V] = lanes(np.repeat(np.asarray(batch.v0_m_s, dtype=float)[:, None], N, axis=1))
        nd[..., [N_TMAX, N_TMIN, N_TEMAX, N_TEMIN], :] = np.array([-BIG, BIG, -BIG, BIG])[:, None]
        self._put_nodes(nd)

        ins = np.zeros(self.ins.shape + (I_SLOTS, L))
        # the per-instance slots keep the top node's coefficients (the kernels read the per-node ones)
        for slot, arr in ((I_MUS, batch.mu_s[:, 0]), (I_MUD, batch.mu_d[:, 0]), (I_ROP, batch.rop_m_s),
                          (I_FREQ, batch.freq_hz), (I_U0, batch.u0_top_m)):
            ins[:G, slot] = lanes(arr)
        ins[:, I_WMIN], ins[:, I_WMAX] = BIG, -BIG
        self.ins.from_numpy(ins)
        insi = np.zeros(self.insi.shape + (J_SLOTS, L), dtype=np.int32)
        for slot, arr in ((J_KON, batch.k_on), (J_KEV, batch.k_eval), (J_KMID, batch.k_mid),
                          (J_DIR, batch.dirichlet), (J_SHAPE, batch.shape)):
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

        if self.arch not in GPU_ARCHS:  # the GPU kernel has no node runs
            self._load_runs(batch, pad, G, N)

        self._dims = (B, N, S)
        self._law = law
        self._tau, self._every = float(batch.time_step_s), int(batch.output_every)
        kon, kev = np.asarray(batch.k_on), np.asarray(batch.k_eval)
        # the max/min tension of [t_on, t_end] is folded from both pairs when every eval step is an on step
        self._fold = bool(np.all(kev >= kon))
        self._phase = (int(kon.min()), int(kon.max()), int(kev.min()), int(kev.max()))

    def advance(self, k0: int, nsteps: int) -> None:
        """Advance the loaded batch by steps k0 .. k0+nsteps-1; series samples go to rows from k0 // every
        (at most SAMPLES_PER_CHUNK of them: the series fields hold no more, and kernels check no bounds)."""
        (B, N, S), tau, every, law = self._dims, self._tau, self._every, self._law
        if (k0 + nsteps) // every - k0 // every > SAMPLES_PER_CHUNK:
            raise ValueError(f"advance: {nsteps} steps hold more than {SAMPLES_PER_CHUNK} output samples; "
                             "advance in chunks")
        arch = self.arch
        if arch in GPU_ARCHS:
            T, npt = block_shape(N, self.block_threads)
            if S > T:  # threads 0..S-1 load the shakers and compute their forces
                raise backend.BackendError(f"the GPU kernel takes at most {T} shakers per instance at {T} threads "
                                           "per block")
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

    def chunks(self, k0: int, n_steps: int):
        """(first step, steps) of the launches advancing the loaded batch from step k0 by n_steps: each holds
        at most SAMPLES_PER_CHUNK output samples (the series fields hold no more)."""
        chunk = SAMPLES_PER_CHUNK * self._every
        for k in range(k0, k0 + n_steps, chunk):
            yield k, min(chunk, k0 + n_steps - k)

    def run(self, batch: Batch, progress=None) -> RawOutputs:
        """Advance the loaded batch to its end, in chunks of SAMPLES_PER_CHUNK output samples."""
        self.load(batch)
        B, N, S = self._dims
        L = LANES
        out = RawOutputs.empty(B, N, batch.n_samples)
        out.wob_n[:, 0] = batch.initial_wob_n
        out.top_displacement_m[:, 0] = batch.u0_top_m
        out.stuck_fraction[:, 0] = np.asarray(batch.v0_m_s) == 0.0
        every = batch.output_every
        for k, n in self.chunks(0, batch.n_steps):
            self.advance(k, n)
            s0 = k // every + 1
            ns = (k + n) // every - k // every
            for name in SERIES:
                getattr(out, name)[:, s0 : s0 + ns] = getattr(self, name).to_numpy()[:B, :ns]
            if progress is not None:
                progress(k + n)
        G = (B + L - 1) // L
        nd = np.empty((G, N, N_SLOTS, L))
        self._get_nodes(nd)

        def per_instance(x):  # (G, N, L) -> (B, N)
            return np.ascontiguousarray(np.moveaxis(x, -1, 1).reshape(G * L, N)[:B])

        for name, slot in ACCUMULATORS.items():
            setattr(out, name, per_instance(nd[:, :, slot]))
        tn0 = np.asarray(batch.tn0_n)
        tmax, tmin = tension_extreme(nd[:, :, N_TMAX], tn0, B, -BIG), tension_extreme(nd[:, :, N_TMIN], tn0, B, BIG)
        temax = tension_extreme(nd[:, :, N_TEMAX], tn0, B, -BIG)
        temin = tension_extreme(nd[:, :, N_TEMIN], tn0, B, BIG)
        out.max_tension_n, out.min_tension_n = tmax, tmin
        out.max_tension_eval_n, out.min_tension_eval_n = temax, temin
        out.scale_accelerations(batch.time_step_s)
        if self._fold:  # the [t_on, t_end] statistics from the steps before the window and the window's
            out.fold_window()
        ins = np.moveaxis(self.ins.to_numpy()[:G], -1, 1).reshape(G * L, I_SLOTS)[:B]
        out.wob_sum, out.wob_sum2 = ins[:, I_WSUM].copy(), ins[:, I_WSUM2].copy()
        out.wob_min, out.wob_max = ins[:, I_WMIN].copy(), ins[:, I_WMAX].copy()
        out.wob_sum_late = ins[:, I_WSUML].copy()
        out.n_late = np.maximum(batch.n_steps - batch.k_mid, 0).astype(np.int64)
        out.n_on = np.maximum(batch.n_steps - batch.k_on, 0).astype(np.int64)
        out.n_eval = np.maximum(batch.n_steps - batch.k_eval, 0).astype(np.int64)
        out.straight_normal(batch.lat, batch.ka, batch.kp, batch.helical_per_n2)
        out.final_w = per_instance(nd[:, :, N_W])
        out.final_v = per_instance(nd[:, :, N_V])
        return out

    # -- device side --------------------------------------------------------------------------
    @ti.kernel
    def _put_nodes(self, a: ti.types.ndarray(dtype=ti.f64, ndim=4)):
        """Node slots of the first G groups and N nodes from a (G, N, slot, lane) array."""
        for g, p in ti.ndrange(a.shape[0], a.shape[1]):
            for c0 in ti.static(range(0, N_SLOTS, SLOT_UNROLL)):  # unrolled in pieces: Taichi warns past 32
                for c in ti.static(range(c0, min(c0 + SLOT_UNROLL, N_SLOTS))):
                    for ln in ti.static(range(LANES)):
                        self.nd[g, p][c, ln] = a[g, p, c, ln]

    @ti.kernel
    def _get_nodes(self, a: ti.types.ndarray(dtype=ti.f64, ndim=4)):
        for g, p in ti.ndrange(a.shape[0], a.shape[1]):
            for c0 in ti.static(range(0, N_SLOTS, SLOT_UNROLL)):
                for c in ti.static(range(c0, min(c0 + SLOT_UNROLL, N_SLOTS))):
                    for ln in ti.static(range(LANES)):
                        a[g, p, c, ln] = self.nd[g, p][c, ln]


def engine_for(B: int, N: int, S: int, runtime: backend.Runtime | None = None) -> Engine:
    """An engine of the runtime (default: the process's) whose fields fit (B, N, S); engines are kept by the
    runtime and reused across batches to avoid recompiling. The runtime must be initialised."""
    rt = runtime or backend.RUNTIME
    cfg = rt.require()
    for eng in rt.engines.values():
        if eng.fits(B, N, S):
            return eng
    key = engine_capacity(B, N, S)
    eng = rt.engines[key] = Engine(*key, arch=cfg.arch)
    return eng


def run_batch(batch: Batch, progress=None, runtime: backend.Runtime | None = None) -> RawOutputs:
    """Run `batch` on the Taichi engine of the (initialised) runtime."""
    return engine_for(batch.n_instances, batch.n_nodes, batch.n_shakers, runtime).run(batch, progress)
