"""The Taichi engine: per-node physics as @ti.func, one kernel that advances B instances many steps.

Parallel over instances (outermost loop), the time loop and the node loop serial inside, so each
instance's state stays in cache (see shared/notes/taichi-facts.md). Same arithmetic, in the same order,
as `reference.py`. No I/O here; Taichi must be initialised by `backend.init` first.
"""


import math

import numpy as np

from .backend import taichi
from .batch import LAWS, STICK_TOLERANCE, Batch
from .outputs import BIG, RawOutputs

ti = taichi()

TWO_PI = 2.0 * math.pi
SAMPLES_PER_CHUNK = 256

# ----------------------------------------------------------------------------- per-node physics


@ti.func
def sgn(x):
    return ti.select(x > 0, 1.0, 0.0) - ti.select(x < 0, 1.0, 0.0)


@ti.func
def contact(tn, ka, kp, lat, sign):
    """Contact force of a control volume (spec §3); straight hole skips the sqrt."""
    nf = ti.abs(lat)
    if ka != 0.0 or kp != 0.0:
        nf = ti.sqrt((tn * ka - sign * lat) ** 2 + (tn * kp) ** 2)
    return nf


@ti.func
def friction_update(q, nf, mus, mud, v_old, invd, law: ti.template()):
    """Velocity after the friction decision: spec §4 stick_slip (law 0) or Eq 11/21 as printed (law 1)."""
    v_new = 0.0
    if ti.static(law == 0):
        so = sgn(v_old)
        vs = (q - mud * nf * so) * invd
        keep = (so != 0.0) and (vs * so > 0.0)
        vb = (q - mud * nf * sgn(q)) * invd
        stick = ti.abs(q) <= mus * nf * (1.0 + STICK_TOLERANCE)
        v_new = ti.select(keep, vs, ti.select(stick, 0.0, vb))
    else:
        mu = ti.select(v_old <= 0.0, mus, mud)
        v_new = (q - sgn(v_old) * mu * nf) * invd
    return v_new


@ti.func
def pulse(shape, phase):
    s = ti.sin(phase)
    out = s
    if shape == 1:
        out = ti.max(s, 0.0)
    elif shape == 2:
        out = 0.5 + s
    return out


# ----------------------------------------------------------------------------- the engine

_PER_NODE = ("inv_d", "c_minus", "r0_n", "ea_h", "tn0_n", "ka", "kp", "lat")
_PER_INSTANCE_F = ("mu_s", "mu_d", "sign", "rop_m_s", "freq_hz")
_PER_INSTANCE_I = ("dirichlet", "k_on", "k_eval", "shape")
_PER_SHAKER_F = ("sh_fu", "sh_fl", "sh_amp_n", "sh_delay_s")
_PER_SHAKER_I = ("sh_ju", "sh_jl")
_ACC_NODE = ("max_velocity_m_s", "sum_v2", "max_acceleration_m_s2", "sum_a2", "max_tension_n", "min_tension_n",
             "max_tension_eval_n", "min_tension_eval_n")
_ACC_INST = ("wob_sum", "wob_sum2", "wob_min", "wob_max")
_SERIES = ("wob_n", "top_velocity_m_s", "top_displacement_m", "stuck_fraction")
# slots of the per-node records: one cache line of constants, one of accumulators, state alongside.
# Array-of-structs, because 19 separate (B, N) arrays at power-of-two strides thrash the L1 sets.
C_INVD, C_CM, C_R0, C_EAH, C_TN0, C_KA, C_KP, C_LAT = range(8)
A_VMAX, A_V2, A_AMAX, A_A2, A_TMAX, A_TMIN, A_TEMAX, A_TEMIN = range(8)
S_W, S_V, S_F = range(3)


@ti.data_oriented
class Engine:
    """Fields for up to `cap_b` instances, `cap_n` nodes and `cap_s` shakers; reused between batches."""

    def __init__(self, cap_b: int, cap_n: int, cap_s: int):
        self.cap_b, self.cap_n, self.cap_s = cap_b, cap_n, cap_s
        f64, i32 = ti.f64, ti.i32
        self.par = ti.field(f64, shape=(cap_b, cap_n, 8))
        self.acc = ti.field(f64, shape=(cap_b, cap_n, 8))
        self.st = ti.field(f64, shape=(cap_b, cap_n, 4))
        for name in (*_PER_INSTANCE_F, "u0_top_m", *_ACC_INST):
            setattr(self, name, ti.field(f64, shape=cap_b))
        for name in _PER_INSTANCE_I:
            setattr(self, name, ti.field(i32, shape=cap_b))
        for name in _PER_SHAKER_F:
            setattr(self, name, ti.field(f64, shape=(cap_b, cap_s)))
        for name in _PER_SHAKER_I:
            setattr(self, name, ti.field(i32, shape=(cap_b, cap_s)))
        for name in _SERIES:
            setattr(self, name, ti.field(f64, shape=(cap_b, SAMPLES_PER_CHUNK)))

    def fits(self, B: int, N: int, S: int) -> bool:
        return B <= self.cap_b and N <= self.cap_n and S <= self.cap_s

    # -- host side ----------------------------------------------------------------------------
    def load(self, batch: Batch) -> None:
        B, N, S = batch.n_instances, batch.n_nodes, batch.n_shakers

        def put(field, arr, dtype):
            buf = np.zeros(field.shape, dtype=dtype)
            buf[tuple(slice(0, n) for n in arr.shape)] = arr
            field.from_numpy(buf)

        par = np.zeros(self.par.shape)
        for c, name in enumerate(_PER_NODE):
            par[:B, :N, c] = getattr(batch, name)
        self.par.from_numpy(par)
        acc = np.zeros(self.acc.shape)
        acc[..., [A_TMAX, A_TEMAX]] = -BIG
        acc[..., [A_TMIN, A_TEMIN]] = BIG
        self.acc.from_numpy(acc)
        self.st.fill(0.0)
        for name in (*_PER_INSTANCE_F, "u0_top_m"):
            put(getattr(self, name), getattr(batch, name), np.float64)
        for name in _PER_INSTANCE_I:
            put(getattr(self, name), getattr(batch, name), np.int32)
        for name in _PER_SHAKER_F:
            put(getattr(self, name), getattr(batch, name), np.float64)
        for name in _PER_SHAKER_I:
            put(getattr(self, name), getattr(batch, name), np.int32)
        for name in ("wob_sum", "wob_sum2"):
            getattr(self, name).fill(0.0)
        self.wob_min.fill(BIG)
        self.wob_max.fill(-BIG)
        self._dims = (B, N, S)

    def run(self, batch: Batch, progress=None) -> RawOutputs:
        """Advance the loaded batch to its end, in chunks of SAMPLES_PER_CHUNK output samples."""
        self.load(batch)
        B, N, S = self._dims
        out = RawOutputs.empty(B, N, batch.n_samples)
        out.wob_n[:, 0] = batch.initial_wob_n
        out.top_displacement_m[:, 0] = batch.u0_top_m
        out.stuck_fraction[:, 0] = 1.0
        every = batch.output_every
        chunk = SAMPLES_PER_CHUNK * every
        k = 0
        law = LAWS[batch.law]
        while k < batch.n_steps:
            n = min(chunk, batch.n_steps - k)
            self.advance(k, n, B, N, S, batch.time_step_s, every, law)
            s0 = k // every + 1
            ns = (k + n) // every - k // every
            for name in _SERIES:
                getattr(out, name)[:, s0 : s0 + ns] = getattr(self, name).to_numpy()[:B, :ns]
            k += n
            if progress is not None:
                progress(k)
        acc = self.acc.to_numpy()[:B, :N]
        for c, name in enumerate(_ACC_NODE):
            setattr(out, name, acc[..., c].copy())
        for name in _ACC_INST:
            setattr(out, name, getattr(self, name).to_numpy()[:B])
        out.n_on = np.maximum(batch.n_steps - batch.k_on, 0).astype(np.int64)
        out.n_eval = np.maximum(batch.n_steps - batch.k_eval, 0).astype(np.int64)
        st = self.st.to_numpy()[:B, :N]
        out.final_w = st[..., S_W].copy()
        out.final_v = st[..., S_V].copy()
        return out

    # -- device side --------------------------------------------------------------------------
    @ti.func
    def add_force(self, i, j, f):
        self.st[i, j, S_F] = self.st[i, j, S_F] + f

    @ti.func
    def tool_forces(self, i, t, S):
        for s in range(S):
            amp = self.sh_amp_n[i, s]
            tl = t - self.sh_delay_s[i, s]
            if amp != 0.0 and tl >= 0.0:
                force = amp * pulse(self.shape[i], TWO_PI * self.freq_hz[i] * tl)
                ju, fu = self.sh_ju[i, s], self.sh_fu[i, s]
                jl, fl = self.sh_jl[i, s], self.sh_fl[i, s]
                self.add_force(i, ju, -force * (1.0 - fu))
                self.add_force(i, ju + 1, -force * fu)
                self.add_force(i, jl, force * (1.0 - fl))
                self.add_force(i, jl + 1, force * fl)

    @ti.func
    def clear_tool_forces(self, i, S):
        for s in range(S):
            ju, jl = self.sh_ju[i, s], self.sh_jl[i, s]
            self.st[i, ju, S_F] = 0.0
            self.st[i, ju + 1, S_F] = 0.0
            self.st[i, jl, S_F] = 0.0
            self.st[i, jl + 1, S_F] = 0.0

    @ti.func
    def record(self, i, p, v_new, v_old, tn, inv_tau, on, ev):
        if on:
            acc = (v_new - v_old) * inv_tau
            self.acc[i, p, A_VMAX] = ti.max(self.acc[i, p, A_VMAX], ti.abs(v_new))
            self.acc[i, p, A_V2] = self.acc[i, p, A_V2] + v_new * v_new
            self.acc[i, p, A_AMAX] = ti.max(self.acc[i, p, A_AMAX], ti.abs(acc))
            self.acc[i, p, A_A2] = self.acc[i, p, A_A2] + acc * acc
            self.acc[i, p, A_TMAX] = ti.max(self.acc[i, p, A_TMAX], tn)
            self.acc[i, p, A_TMIN] = ti.min(self.acc[i, p, A_TMIN], tn)
            if ev:
                self.acc[i, p, A_TEMAX] = ti.max(self.acc[i, p, A_TEMAX], tn)
                self.acc[i, p, A_TEMIN] = ti.min(self.acc[i, p, A_TEMIN], tn)

    @ti.func
    def node(self, i, p, r, tn, sign, mus, mud, law: ti.template()):
        """Friction decision and update of node p given its non-friction force sum r; returns (v_new, v_old)."""
        v_old = self.st[i, p, S_V]
        q = r + self.par[i, p, C_CM] * v_old
        nf = contact(tn, self.par[i, p, C_KA], self.par[i, p, C_KP], self.par[i, p, C_LAT], sign)
        return friction_update(q, nf, mus, mud, v_old, self.par[i, p, C_INVD], law), v_old, q, nf

    @ti.kernel
    def advance(self, k0: ti.i32, nsteps: ti.i32, B: ti.i32, N: ti.i32, S: ti.i32, tau: ti.f64,
                every: ti.i32, law: ti.template()):
        ti.loop_config(block_dim=1)
        for i in range(B):
            inv_tau = 1.0 / tau
            mus, mud, sign = self.mu_s[i], self.mu_d[i], self.sign[i]
            kon, kev = self.k_on[i], self.k_eval[i]
            dirichlet, rop = self.dirichlet[i], self.rop_m_s[i]
            wsum, wsum2, wmin, wmax = self.wob_sum[i], self.wob_sum2[i], self.wob_min[i], self.wob_max[i]
            for kk in range(nsteps):
                k = k0 + kk
                on = k >= kon
                ev = k >= kev
                self.tool_forces(i, k * tau, S)
                stuck = 0
                # top node
                d_right = self.par[i, 0, C_EAH] * (self.st[i, 1, S_W] - self.st[i, 0, S_W])
                tn = self.par[i, 0, C_TN0] + d_right
                r = self.par[i, 0, C_R0] + d_right + self.st[i, 0, S_F]
                v_new, v_old, q, nf = self.node(i, 0, r, tn, sign, mus, mud, law)
                self.record(i, 0, v_new, v_old, tn, inv_tau, on, ev)
                self.st[i, 0, S_V] = v_new
                self.st[i, 0, S_W] = self.st[i, 0, S_W] + tau * v_new
                stuck += ti.select(v_new == 0.0, 1, 0)
                v_top = v_new
                d_left = d_right
                # interior nodes, in place: element p's tension uses w[p], w[p+1] before either moves
                for p in range(1, N - 1):
                    d_right = self.par[i, p, C_EAH] * (self.st[i, p + 1, S_W] - self.st[i, p, S_W])
                    tn = self.par[i, p, C_TN0] + 0.5 * (d_left + d_right)
                    r = self.par[i, p, C_R0] + d_right - d_left + self.st[i, p, S_F]
                    v_new, v_old, q, nf = self.node(i, p, r, tn, sign, mus, mud, law)
                    self.record(i, p, v_new, v_old, tn, inv_tau, on, ev)
                    self.st[i, p, S_V] = v_new
                    self.st[i, p, S_W] = self.st[i, p, S_W] + tau * v_new
                    stuck += ti.select(v_new == 0.0, 1, 0)
                    d_left = d_right
                # bit node against the hole bottom (spec §5, §8)
                b = N - 1
                tn = self.par[i, b, C_TN0] + d_left
                wb = self.st[i, b, S_W]
                r = self.par[i, b, C_R0] - d_left + self.st[i, b, S_F]
                vfree, v_old, q, nf = self.node(i, b, r, tn, sign, mus, mud, law)
                bottom = rop * ((k + 1) * tau)
                vc = (bottom - wb) / tau
                fc = mud * nf * sgn(vc)
                if vc == 0.0:
                    fc = ti.min(ti.max(q, -mus * nf), mus * nf)
                wob_c = q - fc - vc / self.par[i, b, C_INVD]
                wob = 0.0
                v_new = vfree
                if dirichlet == 1:
                    v_new = vc
                    wob = wob_c
                elif wb + tau * vfree > bottom:
                    v_new = vc
                    wob = ti.max(wob_c, 0.0)
                self.record(i, b, v_new, v_old, tn, inv_tau, on, ev)
                self.st[i, b, S_V] = v_new
                self.st[i, b, S_W] = wb + tau * v_new
                stuck += ti.select(v_new == 0.0, 1, 0)
                self.clear_tool_forces(i, S)
                if ev:
                    wsum += wob
                    wsum2 += wob * wob
                    wmin = ti.min(wmin, wob)
                    wmax = ti.max(wmax, wob)
                if (k + 1) % every == 0:
                    s = (k + 1) // every - k0 // every - 1
                    self.wob_n[i, s] = wob
                    self.top_velocity_m_s[i, s] = v_top
                    self.top_displacement_m[i, s] = self.u0_top_m[i] + self.st[i, 0, S_W]
                    self.stuck_fraction[i, s] = stuck / N
            self.wob_sum[i], self.wob_sum2[i], self.wob_min[i], self.wob_max[i] = wsum, wsum2, wmin, wmax


_engines: dict[tuple[int, int, int], Engine] = {}


def _cap(n: int, lo: int) -> int:
    return max(lo, 1 << max(0, (n - 1)).bit_length())


def engine_for(B: int, N: int, S: int) -> Engine:
    """An engine whose fields fit (B, N, S); reused across batches to avoid recompiling."""
    for eng in _engines.values():
        if eng.fits(B, N, S):
            return eng
    key = (_cap(B, 8), _cap(N, 256), _cap(S, 4))
    eng = Engine(*key)
    _engines[key] = eng
    return eng


def drop_engines() -> None:
    _engines.clear()


def run_batch(batch: Batch, progress=None) -> RawOutputs:
    """Run `batch` on the Taichi engine (backend must be initialised)."""
    eng = engine_for(batch.n_instances, batch.n_nodes, batch.n_shakers)
    return eng.run(batch, progress)
