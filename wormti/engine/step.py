"""The per-step work both kernels share, as Taichi functions: phase flags, end nodes, tool-force shares,
accumulator updates, the WOB window sums and the output samples.

Elementwise like `physics.py`: on scalars (the GPU kernel, one thread per node) or on lane vectors (the CPU
kernel, one SIMD lane per instance). Same arithmetic, in the same order, as `reference.py`.
"""

from .backend import taichi
from .physics import bit_contact, friction_force, helical_force, node_velocity, vmax, vmin

ti = taichi()


@ti.func
def phase_flags(k, kon, kev, fold):
    """(on, ev, ton) of step k: tools on, inside the evaluation window, recorded into the pre-window set (with
    `fold` != 0 a window step goes to the window's set only; the host folds both at the end). `fold` is a
    run-time value, the same for a whole launch: a branch per step, not a kernel variant."""
    on = k >= kon
    ev = k >= kev
    ton = on
    if fold != 0:
        ton = on & (k < kev)
    return on, ev, ton


@ti.func
def top_update(w0, w1, eah, tn0, r0, f, v_old, cm, invd, ka, kp, lats, hc, hthr, mus, mud, law: ti.template()):
    """The top node (spec §5) with its full contact force -> (v_new, d_right, T, friction applied, N)."""
    d_right = eah * (w1 - w0)
    tn = tn0 + d_right
    q, nf, v_new = node_velocity(r0 + d_right + f, v_old, cm, invd, tn, ka, kp, lats,
                                 helical_force(tn, hc, tn <= hthr), mus, mud, law)
    return v_new, d_right, tn, friction_force(q, v_new, mud * nf, nf, mus, mud, v_old, law), nf


@ti.func
def bit_update(w0, d_left, tn0, r0, f, v_old, cm, invd, ka, kp, lats, hc, hthr, mus, mud, bottom, tau, dirichlet,
               law: ti.template()):
    """The bit node against the hole bottom at `bottom` (spec §5, §8) -> (v_new, WOB, T, friction applied, N)."""
    tn = tn0 + d_left
    q, nf, vfree = node_velocity(r0 - d_left + f, v_old, cm, invd, tn, ka, kp, lats,
                                 helical_force(tn, hc, tn <= hthr), mus, mud, law)
    v_new, wob, ff = bit_contact(q, nf, mus, mud, vfree, v_old, invd, w0, bottom, tau, dirichlet, law)
    return v_new, wob, tn, ff, nf


@ti.func
def shaker_share(force, frac, upper: ti.template(), second: ti.template()):
    """A shaker's force on one node of its pair (spec §6): the upper pair pulls uphole (-), the lower pushes; node
    j + 1 (`second`) takes the fraction `frac` of the cell, node j the rest."""
    part = 1.0 - frac
    if ti.static(second):
        part = frac
    share = force * part
    if ti.static(upper):
        share = -force * part
    return share


@ti.func
def tension_extremes(tmx, tmn, temx, temn, rec, ton, ev):
    """The max/min tension records of the pre-window steps (`ton`) and of the window's (`ev`), masked."""
    return (ti.select(ton, vmax(tmx, rec), tmx), ti.select(ton, vmin(tmn, rec), tmn),
            ti.select(ev, vmax(temx, rec), temx), ti.select(ev, vmin(temn, rec), temn))


@ti.func
def window_sums(ffs, nfs, hcnt, ff, nf, hon, ev):
    """The window's sums of friction applied and contact force, and its count of steps at the helical limit
    (engineering.md §12, §14), masked by `ev`."""
    return ffs + ti.select(ev, ff, 0.0), nfs + ti.select(ev, nf, 0.0), hcnt + ti.select(ev & hon, 1.0, 0.0)


@ti.func
def wob_sums(wsum, wsum2, wmin, wmax, wsuml, wob, ev, late, masked: ti.template()):
    """The window's WOB sum, sum of squares, min and max (masked by `ev`, or every step when not `masked`) and the
    sum over the window's second half (`late`, the steady-state drift, engineering.md §11)."""
    s, s2, lo, hi = wsum + wob, wsum2 + wob * wob, ti.min(wmin, wob), ti.max(wmax, wob)
    if ti.static(masked):
        s, s2 = wsum + ti.select(ev, wob, 0.0), wsum2 + ti.select(ev, wob * wob, 0.0)
        lo, hi = ti.select(ev, lo, wmin), ti.select(ev, hi, wmax)
    return s, s2, lo, hi, wsuml + ti.select(late, wob, 0.0)


class StepWork:
    """The output samples both kernels write; mixed into `Engine`, whose series fields it fills."""

    @ti.func
    def write_sample(self, i, s, wob, v_top, top_displacement, stuck_fraction):
        self.wob_n[i, s] = wob
        self.top_velocity_m_s[i, s] = v_top
        self.top_displacement_m[i, s] = top_displacement
        self.stuck_fraction[i, s] = stuck_fraction
