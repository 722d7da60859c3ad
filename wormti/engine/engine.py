"""The host side of the Taichi engine: fields sized for a batch, loading, chunked runs, reading back.

`Engine` holds the fields and mixes in the kernels over them: `CpuKernel._advance` (cpu.py) and
`GpuKernel._advance_block` (gpu.py, cuda and vulkan), and for a turning batch `RotationKernel._advance_rot`
(rotation.py) and `GpuRotationKernel._advance_block_rot` (gpu_rotation.py). One launch may hold several batches
of different node counts (`run_batches`, `Engine.run_many`): each instance at the bottom of the launch's nodes
below its own top node, each batch's outputs those of the batch alone. An engine is built for the runtime's arch
(`backend.RUNTIME`), which also keeps the compiled engines (`engine_for`). No I/O here.
"""

from collections.abc import Sequence
from types import SimpleNamespace

import numpy as np

from ..numerics.batch import LAWS, Batch
from ..numerics.outputs import BIG, RawOutputs, RawRotation
from . import backend, compiled
from .backend import GPU_ARCHS, taichi
from .cpu import CpuKernel
from .gpu import GpuKernel
from .gpu_rotation import GpuRotationKernel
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
    M_MIXED,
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
    SLOT_UNROLL,
    STICK_FACTOR,
    Packing,
    block_shape,
    engine_capacity,
    helical_threshold,
    tension_extreme,
)
from .rotation import COMPILE_BODIES, ROT_SERIES, RotationKernel
from .step import StepWork

ti = taichi()

NODE_LOADS = (
    (N_INVD, lambda b: b.inv_d), (N_CM, lambda b: b.c_minus), (N_R0, lambda b: b.r0_n), (N_EAH, lambda b: b.ea_h),
    (N_TN0, lambda b: b.tn0_n), (N_KA, lambda b: b.ka), (N_KP, lambda b: b.kp),
    (N_LATS, lambda b: b.sign[:, None] * b.lat), (N_NF0, lambda b: np.abs(b.lat)),
    (N_MUDN, lambda b: b.mu_d * np.abs(b.lat)), (N_STKN, lambda b: b.mu_s * np.abs(b.lat) * STICK_FACTOR),
    (N_MUS, lambda b: b.mu_s), (N_MUD, lambda b: b.mu_d),
    (N_HTHR, lambda b: helical_threshold(b.tn0_n, b.helical_critical_n)),
    (N_C2M, lambda b: (b.mu_s * STICK_FACTOR) * (b.mu_s * STICK_FACTOR) * HELD_MARGIN),
    (N_HC, lambda b: b.helical_per_n2),
    (N_V, lambda b: np.repeat(np.asarray(b.v0_m_s, dtype=float)[:, None], b.n_nodes, axis=1)))
"""The node slots a batch loads, each from its (instances, nodes) array; the others start at zero."""
INSTANCE_LOADS = (  # the per-instance slots keep the top node's coefficients (the kernels read the per-node ones)
    (I_MUS, lambda b: b.mu_s[:, 0]), (I_MUD, lambda b: b.mu_d[:, 0]), (I_ROP, lambda b: b.rop_m_s),
    (I_FREQ, lambda b: b.freq_hz), (I_U0, lambda b: b.u0_top_m))
"""The per-instance float64 slots a batch loads, each from its (instances,) array."""
INSTANCE_INT_LOADS = ((J_KON, lambda b: b.k_on), (J_KEV, lambda b: b.k_eval), (J_KMID, lambda b: b.k_mid),
                      (J_DIR, lambda b: b.dirichlet), (J_SHAPE, lambda b: b.shape))
"""The per-instance int32 slots (step indices, bit condition, pulse shape)."""
SHAKER_LOADS = ((H_FU, lambda b: b.sh_fu), (H_FL, lambda b: b.sh_fl), (H_AMP, lambda b: b.sh_amp_n),
                (H_DELAY, lambda b: b.sh_delay_s))
"""The shaker slots' float64 values, each from its (instances, shakers) array; their nodes are loaded apart."""


@ti.data_oriented
class Engine(CpuKernel, GpuKernel, RotationKernel, GpuRotationKernel, StepWork):
    """Fields for up to `cap_b` instances, `cap_n` nodes and `cap_s` shakers on `arch`; reused between batches."""

    def __init__(self, cap_b: int, cap_n: int, cap_s: int, arch: str = "cpu"):
        self.cap_b, self.cap_n, self.cap_s = cap_b, cap_n, cap_s
        self.arch = arch
        self._launched: set[tuple] = set()
        """Kernel variants compiled in this process (`_compiled`)."""
        self.block_threads: int | None = None
        """GPU kernel: threads per block (instance) at most; None = MAX_BLOCK_THREADS."""
        L = LANES
        self.cap_g = cap_g = (cap_b + L - 1) // L
        f64, i32 = ti.f64, ti.i32
        # two nested dense levels (groups, then nodes), not one of shape (G, N): a 2-D dense linearises g N + p in
        # 32 bits, which costs the CPU kernel a sign extension and a multiply per node address; at the node level
        # the index is the loop's own, so LLVM steps a pointer. The memory layout is the same.
        self.nd = ti.Matrix.field(N_SLOTS, L, f64)
        fields = ti.FieldsBuilder()
        fields.dense(ti.i, cap_g).dense(ti.j, cap_n).place(self.nd)
        self._nd_tree = fields.finalize()
        self.ins = ti.Matrix.field(I_SLOTS, L, f64, shape=cap_g)
        self.insi = ti.Matrix.field(J_SLOTS, L, i32, shape=cap_g)
        self.sh = ti.Matrix.field(4, L, f64, shape=(cap_g, cap_s))
        self.shi = ti.Matrix.field(2, L, i32, shape=(cap_g, cap_s))
        self.frc = ti.Vector.field(L, f64, shape=(cap_g, cap_s))
        self.run_start = ti.field(i32, shape=(cap_g, cap_n + 1))
        self.run_kind = ti.field(i32, shape=(cap_g, cap_n))
        self.n_runs = ti.field(i32, shape=cap_g)
        self.top_l = ti.field(i32, shape=(cap_g, L))
        """Per lane: its top node, the launch's node count N less its batch's N_b (0 for a batch alone)."""
        self.top = ti.field(i32, shape=cap_g)
        """Per group: the smallest of its lanes' top nodes (where its interior runs start)."""
        self.keep = ti.Matrix.field(N_SLOTS, L, f64, shape=(cap_g, L))
        """CPU kernel: the top node of a lane below its group's top, updated (column `lane`) while the interior
        loop passes that node (`_advance`)."""
        for name in SERIES:
            setattr(self, name, ti.field(f64, shape=(cap_g * L, SAMPLES_PER_CHUNK)))

    def fits(self, B: int, N: int, S: int) -> bool:
        return B <= self.cap_b and N <= self.cap_n and S <= self.cap_s

    # -- host side ----------------------------------------------------------------------------
    def load(self, batch: Batch) -> None:
        """Load one batch (its instances in groups 0 .. G-1, lanes in instance order)."""
        self.load_many([batch])

    def load_many(self, batches: Sequence[Batch]) -> None:
        """Load several batches of one launch (`launch_key` equal: time step, steps, output interval, law, fold)
        that may differ in node count and shaker slots. Every instance's nodes sit at the bottom of the engine's
        N = max N_b nodes (the bit at N - 1), left-padded by top = N - N_b inert nodes (zeros; `top_l` per lane,
        `top` the group's smallest); its shaker nodes shift by top. Several batches: the instances are packed by
        node count, deepest first, so a group's lanes differ little in N (the pad nodes of a shorter lane run
        through the interior loop as inert nodes); dummy lanes copy a member of their group. One batch: the
        layout of a batch alone (instances in order, top 0): `layout.Packing`."""
        batches = list(batches)
        if not batches:
            raise ValueError("load_many: no batch")
        keys = {launch_key(b) for b in batches}
        if len(keys) != 1:
            raise ValueError("batches of one launch must share time step, step count, output interval, friction "
                             f"law and window fold (got {sorted(keys)})")
        self._rot = any(b.rot is not None for b in batches)
        if self._rot and len(batches) > 1:
            raise ValueError("a turning batch (rotation) is launched alone")
        pk = Packing.of(batches)
        if pk.G > self.cap_g or pk.N > self.cap_n or pk.S > self.cap_s:
            raise ValueError(f"load_many: {pk.G} groups x {pk.N} nodes x {pk.S} shakers exceed the engine's "
                             f"{self.cap_g} x {self.cap_n} x {self.cap_s}")
        self._load_nodes(pk)
        self._load_instances(pk)
        ju, jl = self._load_shakers(pk)
        tl, tg = self._load_tops(pk)
        if self.arch not in GPU_ARCHS:  # the GPU kernel has no node runs
            self._load_runs(SimpleNamespace(ka=pk.nodes(lambda b: b.ka), kp=pk.nodes(lambda b: b.kp),
                                            lat=pk.nodes(lambda b: b.lat),
                                            helical_per_n2=pk.nodes(lambda b: b.helical_per_n2),
                                            sh_amp_n=pk.shakers(lambda b: b.sh_amp_n), sh_ju=ju, sh_jl=jl),
                            pk.pad, pk.G, pk.N, tg[:pk.G])
        self._rows = [pk.slot_of[o:o + b.n_instances] for b, o in zip(batches, pk.offs)]
        self._tops = [pk.N - b.n_nodes for b in batches]
        self._groups = G = pk.G
        # instances (GPU blocks) to advance: every slot up to the last instance
        self._dims = (pk.B if len(batches) == 1 else G * LANES, pk.N, pk.S)
        self._law = LAWS[batches[0].law]
        self._tau, self._every = float(batches[0].time_step_s), int(batches[0].output_every)
        kon, kev = pk.flat(lambda b: b.k_on), pk.flat(lambda b: b.k_eval)
        # the max/min tension of [t_on, t_end] is folded from both pairs when every eval step is an on step
        self._fold = next(iter(keys))[-1]  # launch_key's fold: every batch of the launch has the same
        self._phase = (int(kon.min()), int(kon.max()), int(kev.min()), int(kev.max()))
        self._mixed_tops = bool((tl[:G] != tg[:G, None]).any())  # some lane shorter than its group's top node
        if self._rot:
            self._load_rotation(batches[0], pk.pad, G)

    def _load_nodes(self, pk: Packing) -> None:
        nd = np.zeros((pk.G, pk.N, N_SLOTS, LANES))  # only the used part: an engine may be far larger than the batch
        for slot, get in NODE_LOADS:
            nd[:, :, slot] = pk.lanes(pk.nodes(get))
        nd[..., [N_TMAX, N_TMIN, N_TEMAX, N_TEMIN], :] = np.array([-BIG, BIG, -BIG, BIG])[:, None]
        self._put_nodes(nd)

    def _load_instances(self, pk: Packing) -> None:
        ins = np.zeros(self.ins.shape + (I_SLOTS, LANES))
        for slot, get in INSTANCE_LOADS:
            ins[:pk.G, slot] = pk.lanes(pk.flat(get))
        ins[:, I_WMIN], ins[:, I_WMAX] = BIG, -BIG
        self.ins.from_numpy(ins)
        insi = np.zeros(self.insi.shape + (J_SLOTS, LANES), dtype=np.int32)
        for slot, get in INSTANCE_INT_LOADS:
            insi[:pk.G, slot] = pk.lanes(pk.flat(get))
        self.insi.from_numpy(insi)

    def _load_shakers(self, pk: Packing) -> tuple[np.ndarray, np.ndarray]:
        """-> the shakers' upper and lower nodes (B, S), below each instance's top."""
        G, S = pk.G, pk.S
        sh = np.zeros(self.sh.shape + (4, LANES))
        shi = np.zeros(self.shi.shape + (2, LANES), dtype=np.int32)
        for slot, get in SHAKER_LOADS:
            sh[:G, :S, slot] = pk.lanes(pk.shakers(get))
        # unused slots (amplitude 0: an exact zero force) on the instance's top node
        ju = pk.shakers(lambda b: b.sh_ju, 0) + pk.top_i[:, None]
        jl = pk.shakers(lambda b: b.sh_jl, 0) + pk.top_i[:, None]
        shi[:G, :S, K_JU] = pk.lanes(ju)
        shi[:G, :S, K_JL] = pk.lanes(jl)
        self.sh.from_numpy(sh)
        self.shi.from_numpy(shi)
        return ju, jl

    def _load_tops(self, pk: Packing) -> tuple[np.ndarray, np.ndarray]:
        """-> each lane's top node (cap_g, LANES) and each group's smallest (cap_g,)."""
        tl = np.zeros(self.top_l.shape, dtype=np.int32)
        tl[:pk.G] = pk.lanes(pk.top_i)
        self.top_l.from_numpy(tl)
        tg = np.zeros(self.top.shape, dtype=np.int32)
        tg[:pk.G] = tl[:pk.G].min(axis=1)
        self.top.from_numpy(tg)
        return tl, tg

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
            # the turning kernel's GPU shape (gpu_rotation.py) for a turning batch; its friction law is stick-slip
            kernel, templates = (("_advance_block_rot", (T, npt, arch == "vulkan")) if self._rot else
                                 ("_advance_block", (law, T, npt, arch == "vulkan")))
            launch = getattr(self, kernel)
            fold = int(self._fold)
            try:
                self._compiled(kernel, templates, COMPILE_BODIES if self._rot else 4, lambda: launch(
                    k0, 0, k0 // every, B, N, S, tau, every, fold, *templates))
                launch(k0, nsteps, k0 // every, B, N, S, tau, every, fold, *templates)
            except RuntimeError as exc:  # compile or launch failure (e.g. too many registers for the block)
                # the block's shared arrays: f64 node and shaker buffers, i32 shaker indices and the count
                kib = (((4 if self._rot else 2) * T * npt + 4 * self.cap_s) * 8 + (3 * self.cap_s + 1) * 4) / 1024
                raise backend.BackendError(
                    f"the GPU kernel failed on {arch} with {T} threads x {npt} nodes per block and {kib:.0f} KiB of "
                    f"shared memory ({str(exc).strip().splitlines()[0][:160]}); if registers ran out, try other "
                    "block sizes (`wormti bench --block-threads`); if shared memory did (CUDA: 48 KiB static per "
                    "block, more only where the device allows), take fewer nodes (a larger numerics.node_spacing_m) "
                    "or --arch cpu") from exc
            return
        G, fold = self._groups, int(self._fold)
        for a, n, mode, move in self._segments(k0, nsteps):
            if move is not None:
                self._move_sets(G, N, move)
            if self._rot:  # the axial-torsional kernel (rotation.py)
                rt = (mode,)
                self._compiled("_advance_rot", rt, COMPILE_BODIES, lambda a=a, rt=rt: self._advance_rot(
                    a, 0, k0 // every, G, N, S, tau, every, fold, *rt))
                self._advance_rot(a, n, k0 // every, G, N, S, tau, every, fold, *rt)
                continue
            templates = (law, mode, self._kinds, self._mixed_tops)
            bodies = bin(self._kinds).count("1") * (2 if mode == M_MIXED else 1)
            self._compiled("_advance", templates, bodies, lambda a=a, tp=templates: self._advance(
                a, 0, k0 // every, G, N, S, tau, every, fold, *tp))
            self._advance(a, n, k0 // every, G, N, S, tau, every, fold, *templates)

    def _compiled(self, kernel: str, templates: tuple, bodies: int, launch_empty) -> None:
        """Compile a kernel variant before its first launch in this process by an empty launch (no steps: its
        stores write back what it loaded), announced when this machine has not compiled it before."""
        if (kernel, templates) in self._launched:
            return
        where = "this CPU" if self.arch not in GPU_ARCHS else f"this GPU ({self.arch})"
        with compiled.compiling(kernel, templates, bodies, where):
            launch_empty()
        self._launched.add((kernel, templates))

    def chunks(self, k0: int, n_steps: int):
        """(first step, steps) of the launches advancing the loaded batch from step k0 by n_steps: each holds
        at most SAMPLES_PER_CHUNK output samples (the series fields hold no more)."""
        chunk = SAMPLES_PER_CHUNK * self._every
        for k in range(k0, k0 + n_steps, chunk):
            yield k, min(chunk, k0 + n_steps - k)

    def run(self, batch: Batch, progress=None) -> RawOutputs:
        """Advance the loaded batch to its end, in chunks of SAMPLES_PER_CHUNK output samples."""
        return self.run_many([batch], progress)[0]

    def run_many(self, batches: Sequence[Batch], progress=None) -> list[RawOutputs]:
        """Several batches of one `launch_key` (differing in node count and shakers) in one launch per chunk ->
        one RawOutputs per batch, each bit-identical to running that batch alone (instances never interact)."""
        batches = list(batches)
        self.load_many(batches)
        L = LANES
        outs = []
        for batch in batches:
            out = RawOutputs.empty(batch.n_instances, batch.n_nodes, batch.n_samples)
            out.wob_n[:, 0] = batch.initial_wob_n
            out.top_displacement_m[:, 0] = batch.u0_top_m
            out.stuck_fraction[:, 0] = np.asarray(batch.v0_m_s) == 0.0
            if batch.rot is not None:
                out.rotation = initial_rotation(batch)
            outs.append(out)
        rows = self._rows
        one = len(batches) == 1 and np.array_equal(rows[0], np.arange(batches[0].n_instances))
        batch0 = batches[0]
        every = batch0.output_every
        for k, n in self.chunks(0, batch0.n_steps):
            self.advance(k, n)
            s0 = k // every + 1
            ns = (k + n) // every - k // every
            for name in SERIES:
                x = getattr(self, name).to_numpy()
                for out, r in zip(outs, rows):
                    getattr(out, name)[:, s0 : s0 + ns] = x[: r.size, :ns] if one else x[r, :ns]
            if self._rot:
                self._read_rotation_series(outs[0].rotation, rows[0], s0, ns)
            if progress is not None:
                progress(k + n)
        G, N = self._groups, self._dims[1]
        nd = np.empty((G, N, N_SLOTS, L))
        self._get_nodes(nd)
        ins_all = np.moveaxis(self.ins.to_numpy()[:G], -1, 1).reshape(G * L, I_SLOTS)
        for batch, out, r, t0 in zip(batches, outs, rows, self._tops):
            self._read_back(batch, out, nd, ins_all, r, t0)
            if batch.rot is not None:
                self._read_rotation(batch, out.rotation, r)
        return outs

    def _read_back(self, batch: Batch, out: RawOutputs, nd: np.ndarray, ins_all: np.ndarray, rows: np.ndarray,
                   t0: int) -> None:
        """Batch `batch`'s accumulators (its slots `rows`, its nodes from t0) from the node and instance slots."""
        G, N, _, L = nd.shape
        B = batch.n_instances

        def per_instance(x):  # (G, N, L) -> (B, N_b): the batch's slots, its own nodes
            x = np.moveaxis(x, -1, 1).reshape(G * L, N)
            return np.ascontiguousarray(x[:B] if t0 == 0 and np.array_equal(rows, np.arange(B)) else x[rows, t0:])

        for name, slot in ACCUMULATORS.items():
            setattr(out, name, per_instance(nd[:, :, slot]))
        tn0 = np.asarray(batch.tn0_n)
        out.max_tension_n = tension_extreme(per_instance(nd[:, :, N_TMAX]), tn0, -BIG)
        out.min_tension_n = tension_extreme(per_instance(nd[:, :, N_TMIN]), tn0, BIG)
        out.max_tension_eval_n = tension_extreme(per_instance(nd[:, :, N_TEMAX]), tn0, -BIG)
        out.min_tension_eval_n = tension_extreme(per_instance(nd[:, :, N_TEMIN]), tn0, BIG)
        out.scale_accelerations(batch.time_step_s)
        if self._fold:  # the [t_on, t_end] statistics from the steps before the window and the window's
            out.fold_window()
        ins = ins_all[rows]
        out.wob_sum, out.wob_sum2 = ins[:, I_WSUM].copy(), ins[:, I_WSUM2].copy()
        out.wob_min, out.wob_max = ins[:, I_WMIN].copy(), ins[:, I_WMAX].copy()
        out.wob_sum_late = ins[:, I_WSUML].copy()
        out.n_late = np.maximum(batch.n_steps - batch.k_mid, 0).astype(np.int64)
        out.n_on = np.maximum(batch.n_steps - batch.k_on, 0).astype(np.int64)
        out.n_eval = np.maximum(batch.n_steps - batch.k_eval, 0).astype(np.int64)
        out.straight_normal(batch.lat, batch.ka, batch.kp, batch.helical_per_n2)
        out.final_w = per_instance(nd[:, :, N_W])
        out.final_v = per_instance(nd[:, :, N_V])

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


def initial_rotation(batch: Batch) -> RawRotation:
    """A turning batch's torsional accumulators with the series' first sample (t = 0) filled in."""
    rb = batch.rot
    rr = RawRotation.empty(batch.n_instances, batch.n_nodes, batch.n_samples)
    for name, x in zip(ROT_SERIES, (rb.surface_torque0_n_m, rb.twist0_rad[:, 0], rb.twist0_rad[:, -1],
                                    rb.omega0_rad_s, rb.omega0_rad_s)):
        getattr(rr, name)[:, 0] = x
    return rr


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


def launch_key(batch: Batch) -> tuple:
    """What the batches of one launch must share: time step, step count, output interval, friction law and
    whether the window statistics fold (`Engine.load_many`); node count and shakers may differ."""
    fold = bool(np.all(np.asarray(batch.k_eval) >= np.asarray(batch.k_on)))
    return (float(batch.time_step_s), int(batch.n_steps), int(batch.output_every), batch.law, fold)


def launch_slots(batches: Sequence[Batch]) -> int:
    """Instance slots of one launch of `batches`: their instances packed in whole groups of LANES."""
    return (sum(b.n_instances for b in batches) + LANES - 1) // LANES * LANES


def run_batches(batches: Sequence[Batch], progress=None, runtime: backend.Runtime | None = None
                ) -> list[RawOutputs]:
    """Run batches of one `launch_key` (node counts may differ) in one engine launch per chunk -> one RawOutputs
    per batch, each bit-identical to `run_batch` of that batch alone."""
    batches = list(batches)
    if any(b.rot is not None for b in batches):  # a turning batch is launched alone (and sized by run_batch)
        return [run_batch(b, progress, runtime) for b in batches]
    eng = engine_for(launch_slots(batches), max(b.n_nodes for b in batches), max(b.n_shakers for b in batches),
                     runtime)
    return eng.run_many(batches, progress)
