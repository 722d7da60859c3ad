"""The engine's data layout, in plain Python: slots, lanes, block shape, capacities, memory (no Taichi).

The engine keeps B instances in groups of LANES (one SIMD vector per quantity on the CPU); each node holds
N_SLOTS float64 slots per lane, each instance I_SLOTS float64 and J_SLOTS int32 slots, each shaker slot 4
float64 and 2 int32. The memory estimate of a batch is derived from these numbers, not written apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..numerics.batch import STICK_TOLERANCE

BIG_THRESHOLD = 1e299
"""The helical threshold of a node without a limit (below every tension a run can have; finite for the kernels)."""

SAMPLES_PER_CHUNK = 256
"""Output samples held on the device between two read-backs (one kernel launch advances at most these)."""
LANES = 4
"""Instances per SIMD group (4 doubles = one AVX2 register)."""
SLOT_UNROLL = 16
"""Node slots copied per statically unrolled piece (the node copies of `engine.py` and `cpu.py`): Taichi warns past
32 statements in one unrolled loop."""
MAX_BLOCK_THREADS = 512
"""Default cap on threads per block: each thread holds ~26 float64 per node in registers (65536 32-bit
registers per block leave 128 per thread at 512 threads, the cap `backend` gives ptxas on CUDA). The two per-node
friction coefficients of §13 added two, the helical limit, coefficient and step count of §14 three more (from
~23): neither addition has been timed on a CUDA device; at two nodes per thread (N > 512) ptxas may now spill."""
STICK_FACTOR = 1.0 + STICK_TOLERANCE
MIN_CAPACITY = (32, 1024, 8)
"""An engine's smallest (instances, nodes, shakers): generous, so one engine (one set of compiled kernels)
serves most batches."""

# per-node slots (each an L-vector): hot ones first
(N_W, N_V, N_R0, N_EAH, N_STKN, N_HTHR, N_TEMAX, N_TEMIN, N_FFS, N_HCNT,
 N_TN0, N_KA, N_KP, N_LATS, N_NS, N_C2M,
 N_CM, N_INVD, N_MUDN, N_MUD, N_VMAXE, N_V2E, N_AMAXE, N_A2E, N_F, N_NF0,
 N_VMAX, N_V2, N_AMAX, N_A2, N_TMAX, N_TMIN, N_HC, N_MUS) = range(34)
N_SLOTS = 34
"""Slot order: the slots a held straight node touches first (N_W .. N_HCNT: five 64-byte lines of a line-aligned
field), then those of a held curved node, then the sliding ones. N_VMAX .. N_A2 hold the steps of [t_on, t_end]
before the evaluation window, N_VMAXE .. N_A2E the window's (folded on the host); the acceleration pair holds the
velocity change (max |dv|, sum dv^2; `RawOutputs.scale_accelerations`). N_FFS, N_NS: the window's sums of friction
and contact force (engineering.md §12, §15). In straight hole the contact force is the constant |lat|: its sum is
n_eval |lat| on the host (`outputs.straight_normal`) and the CPU kernel skips it. N_HCNT counts the window's steps at
or beyond the helical limit (engineering.md §14), tested on the tension record against N_HTHR (`helical_threshold`:
exact, so straight hole needs no node tension); N_HC is the helical contact coefficient r cell / (4 E I) (0 with
friction.buckling_contact = "none"); N_C2M the held test's (mu_s (1 + tol))^2 HELD_MARGIN of a curved node. An even
slot count keeps a node's stride a whole number of 64-byte lines. In the engine's instruction mix the order
mattered little (alternated engine-only timings: within the shared machine's noise)."""
ACCUMULATORS = {"max_velocity_m_s": N_VMAX, "sum_v2": N_V2, "max_acceleration_m_s2": N_AMAX, "sum_a2": N_A2,
                "max_velocity_eval_m_s": N_VMAXE, "sum_v2_eval": N_V2E, "max_acceleration_eval_m_s2": N_AMAXE,
                "sum_a2_eval": N_A2E, "sum_friction_n": N_FFS, "sum_normal_n": N_NS, "helical_steps": N_HCNT}
BLOCK_CONSTANTS = (N_INVD, N_CM, N_R0, N_EAH, N_TN0, N_KA, N_KP, N_LATS, N_HTHR, N_HC)
BLOCK_SAVED = (N_W, N_V, N_VMAX, N_V2, N_AMAX, N_A2, N_TMAX, N_TMIN, N_TEMAX, N_TEMIN, N_FFS, N_NS, N_HCNT,
               N_VMAXE, N_V2E, N_AMAXE, N_A2E)
BLOCK_LOADED = BLOCK_SAVED[:2] + BLOCK_CONSTANTS + BLOCK_SAVED[2:]
"""Node slots the GPU kernel holds in registers (the state, its constants, the accumulators), and those it
writes back (the state and the accumulators)."""
# per-instance slots
I_MUS, I_MUD, I_ROP, I_FREQ, I_U0, I_WSUM, I_WSUM2, I_WMIN, I_WMAX, I_WSUML = range(10)
I_SLOTS = 10
"""I_WSUML: WOB sum over the second half of the evaluation window (the steady-state drift, engineering.md §11)."""
J_KON, J_KEV, J_DIR, J_SHAPE, J_KMID = range(5)
J_SLOTS = 5
# per-shaker slots
H_FU, H_FL, H_AMP, H_DELAY = range(4)
K_JU, K_JL = range(2)
SERIES = ("wob_n", "top_velocity_m_s", "top_displacement_m", "stuck_fraction")
# node-run kinds: bit 0 curved hole (contact-force sqrt), bit 1 tool force present, bit 2 helical contact (its
# runs take all three: one more loop body, not four); RUN_FREE: straight hole without contact force in every lane
# (vertical hole: lat = 0), where friction cannot act
RUN_CURVED, RUN_TOOL, RUN_HELICAL, RUN_FREE = 1, 2, 4, 8
RUN_ALL = RUN_CURVED | RUN_TOOL | RUN_HELICAL
RUN_BODIES = ((0, False, False, False, False), (RUN_CURVED, True, False, False, False),
              (RUN_CURVED | RUN_TOOL, True, True, False, False), (RUN_FREE, False, False, False, True),
              (RUN_ALL, True, True, True, False))
"""The CPU kernel's node-loop bodies: (run kind, curved, tool, helical, free). A launch compiles the bodies of the
kinds its node runs have (`kinds_mask`), each expanded from this one table."""
HELD_MARGIN = 1.0 - 1e-12
"""Curved hole, node at rest: Q^2 <= (mu_s (1 + tol))^2 F^2 HELD_MARGIN (the slot N_C2M holds the factor before F^2)
proves |Q| <= mu_s F (1 + tol) as computed (round-off is ~1e-15 relative) without the sqrt; inside the margin the
exact test decides."""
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


def runs(curved: np.ndarray, tool: np.ndarray, N: int, helical: np.ndarray | None = None,
         free: np.ndarray | None = None):
    """Run starts and kinds over the interior nodes 1..N-2 of one group. `helical` (N,): nodes with a helical
    contact coefficient in some lane (None: none); they take the general body (RUN_ALL), whose contact force
    varies with T even in straight hole. `free` (N,): nodes without contact force in every lane (None: none);
    those that are neither curved nor tool nodes take the frictionless body (RUN_FREE)."""
    # a tool node takes the curved body (exact in straight hole too: sqrt(lat^2) = |lat|): three bodies, not four
    kind = (curved[1:N - 1] | tool[1:N - 1]).astype(np.int32) * RUN_CURVED | tool[1:N - 1].astype(np.int32) * RUN_TOOL
    if free is not None:
        kind = np.where(free[1:N - 1] & (kind == 0), RUN_FREE, kind).astype(np.int32)
    if helical is not None:
        # the tool force N_F is 0.0 where no shaker acts and r + 0.0 = r: the general body is exact for every node
        kind = np.where(helical[1:N - 1], RUN_ALL, kind).astype(np.int32)
    if kind.size == 0:
        return np.array([1, 1], np.int32), np.zeros(0, np.int32)
    cut = np.flatnonzero(np.diff(kind)) + 1
    starts = np.concatenate([[0], cut, [kind.size]]) + 1
    return starts.astype(np.int32), kind[starts[:-1] - 1].astype(np.int32)


def kinds_mask(kinds: np.ndarray) -> int:
    """The bit set of RUN_BODIES rows whose kind occurs in `kinds` (a template value: one compiled variant per set)."""
    present = set(np.unique(np.asarray(kinds)).tolist())
    unknown = present - {row[0] for row in RUN_BODIES}
    if unknown:
        raise ValueError(f"node-run kinds {sorted(unknown)} have no body")
    return sum(1 << i for i, row in enumerate(RUN_BODIES) if row[0] in present)


def helical_threshold(tn0: np.ndarray, critical_n: np.ndarray) -> np.ndarray:
    """(B, N) the kernels' helical test `record <= threshold`, equal to -T >= F_h as the reference computes T.

    The end nodes record their tension T: threshold -F_h. An interior node records ds, its tension being
    T = tn0 + 0.5 ds as rounded (monotone in ds): the threshold is the largest double ds with fl(tn0 + 0.5 ds)
    <= -F_h, found by bisection over the doubles' order, so straight hole never forms T. -BIG where F_h is
    not finite (no limit: the kernels assume finite values)."""
    tn0 = np.asarray(tn0, dtype=float)
    c = -np.asarray(critical_n, dtype=float)
    out = np.where(np.isfinite(c), c, -BIG_THRESHOLD)
    t0, ci = tn0[:, 1:-1], out[:, 1:-1]

    def key(x):  # doubles -> int64 keys in the doubles' order (-0.0 and +0.0 adjacent, which is harmless here)
        i = np.asarray(x, dtype=np.float64).view(np.int64)
        return np.where(i < 0, np.int64(-0x8000000000000000) - i - 1, i)

    def unkey(k):
        return np.where(k < 0, np.int64(-0x8000000000000000) - k - 1, k).view(np.float64)

    def ok(k):  # fl(tn0 + 0.5 ds) <= -F_h for the ds of key k
        return t0 + 0.5 * unkey(k) <= ci

    with np.errstate(over="ignore", invalid="ignore"):
        lo = key(np.full(t0.shape, -BIG_THRESHOLD))  # ok: the tension there is ~-5e299
        hi = key(np.full(t0.shape, BIG_THRESHOLD))   # not ok unless F_h <= -5e299: never
        for _ in range(66):  # bisection on the keys: 2^64 of them
            mid = (lo >> 1) + (hi >> 1) + (lo & hi & 1)  # floor((lo + hi) / 2) without int64 overflow
            good = ok(mid)
            lo, hi = np.where(good, mid, lo), np.where(good, hi, mid)
        inner = np.where(np.isfinite(c[:, 1:-1]), unkey(lo), -BIG_THRESHOLD)
    out[:, 1:-1] = inner
    return out


def to_lanes(a, pad: np.ndarray, G: int) -> np.ndarray:
    """(B, ...) -> (G, ..., LANES): instances padded to whole groups (`pad` indexes them), lanes innermost."""
    a = np.asarray(a)[pad]
    return np.moveaxis(a.reshape(G, LANES, *a.shape[1:]), 1, -1)


@dataclass(frozen=True, eq=False)  # arrays: no field-wise == or hash
class Packing:
    """Where a launch's batches sit in the engine: instance i (in batch order) in slot `slot_of[i]` = group, lane;
    its nodes at the bottom of the launch's N, below its top node `top_i[i]` = N - N_b; `pad` the instance in
    each of the G * LANES slots (the last group's dummy lanes copy its first member, never read back)."""

    batches: tuple
    N: int
    S: int
    G: int
    offs: np.ndarray    # (len(batches) + 1,) the first instance of each batch
    top_i: np.ndarray   # (B,) int64
    pad: np.ndarray     # (G * LANES,) int64
    slot_of: np.ndarray  # (B,) int64

    @classmethod
    def of(cls, batches) -> Packing:
        """One batch: its instances in order, top 0. Several: packed by node count, deepest first, so a group's
        lanes differ little in N."""
        N = max(b.n_nodes for b in batches)
        offs = np.concatenate([[0], np.cumsum([b.n_instances for b in batches])]).astype(int)
        B = int(offs[-1])
        G = (B + LANES - 1) // LANES
        top_i = np.concatenate([np.full(b.n_instances, N - b.n_nodes, dtype=np.int64) for b in batches])
        order = np.arange(B) if len(batches) == 1 else np.argsort(top_i, kind="stable")
        pad = np.concatenate([order, np.full(G * LANES - B, order[(G - 1) * LANES], dtype=np.int64)])
        slot_of = np.empty(B, dtype=np.int64)
        slot_of[order] = np.arange(B)
        return cls(tuple(batches), N, max(b.n_shakers for b in batches), G, offs, top_i, pad, slot_of)

    @property
    def B(self) -> int:
        return int(self.offs[-1])

    def lanes(self, a) -> np.ndarray:
        """(B, ...) -> (G, ..., LANES)."""
        return to_lanes(a, self.pad, self.G)

    def nodes(self, get) -> np.ndarray:
        """(B, N): every instance's node array `get(batch)` at the bottom, zeros above its top."""
        if len(self.batches) == 1:
            return np.asarray(get(self.batches[0]))
        out = np.zeros((self.B, self.N))
        for b, o in zip(self.batches, self.offs):
            out[o:o + b.n_instances, self.N - b.n_nodes:] = get(b)
        return out

    def flat(self, get) -> np.ndarray:
        """(B, ...): the per-instance arrays `get(batch)` of every batch, concatenated."""
        return np.concatenate([np.asarray(get(b)) for b in self.batches])

    def shakers(self, get, fill=0.0) -> np.ndarray:
        """(B, S): every instance's shaker slots `get(batch)`, unused ones `fill`."""
        out = np.full((self.B, self.S), fill, dtype=np.asarray(get(self.batches[0])).dtype)
        for b, o in zip(self.batches, self.offs):
            out[o:o + b.n_instances, :b.n_shakers] = get(b)
        return out


def tension_extreme(x: np.ndarray, tn0: np.ndarray, init: float) -> np.ndarray:
    """A tension extreme (B, N) from its slot's values per instance (B, N, its own nodes): the interior nodes hold
    the extreme of ds = d_left + d_right, whose tension tn0 + 0.5 ds (the kernel's arithmetic, monotone in ds) is
    the extreme tension bit for bit; the end nodes hold the tension itself; `init` marks no step recorded."""
    x = np.array(x, dtype=float)
    N = x.shape[1]
    inner = x[:, 1:N - 1]
    x[:, 1:N - 1] = np.where(inner == init, init, tn0[:, 1:N - 1] + 0.5 * inner)
    return x


def capacity(n: int, lo: int) -> int:
    """The engine capacity that holds n: the next power of two, at least lo."""
    return max(lo, 1 << max(0, (n - 1)).bit_length())


def engine_capacity(B: int, N: int, S: int) -> tuple[int, int, int]:
    """(instances, nodes, shakers) of the engine built for a batch of this size."""
    return tuple(capacity(n, lo) for n, lo in zip((B, N, S), MIN_CAPACITY))


HOST_NODE_ARRAYS = 48
"""Float64 arrays of one node per instance on the host while a batch runs: the batch's inputs (11), the raw
outputs (17), the reduced profiles (16), and slack for the grid and temporaries."""
HOST_SERIES_COPIES = 2
"""Each output series is held twice on the host: the raw outputs and the results."""


def batch_bytes(n_instances: int, n_nodes: int, n_samples: int, n_shakers: int = 8) -> int:
    """Memory (bytes, an upper estimate) of a batch: the engine's fields at its capacity, the host's staging
    copies of the node slots (load and read-back), and the host's arrays of inputs and outputs."""
    cap_b, cap_n, cap_s = engine_capacity(n_instances, n_nodes, n_shakers)
    groups = -(-cap_b // LANES) * LANES
    # node slots, the CPU kernel's node runs (2 int32 ~ 1 float64 per node), instance and shaker slots, series,
    # and for launches of several node counts each lane's top node and its node slots kept aside (`Engine.keep`)
    per_instance = (N_SLOTS * cap_n + cap_n + I_SLOTS + J_SLOTS + 7 * cap_s + len(SERIES) * SAMPLES_PER_CHUNK
                    + N_SLOTS + 1)
    engine = 8 * groups * per_instance
    staging = 2 * 8 * N_SLOTS * n_nodes
    host = 8 * (HOST_NODE_ARRAYS * n_nodes + HOST_SERIES_COPIES * len(SERIES) * n_samples)
    return engine + n_instances * (staging + host)
