"""Per-node physics as Taichi functions (spec §3-§8), shared by the CPU and the GPU kernel.

Elementwise: each works on scalars (the GPU kernel, one thread per node) or on lane vectors (the CPU
kernel, one SIMD lane per instance). Same arithmetic, in the same order, as `reference.py`.
"""

import math

from ..model.tools import OFFSET_25_75, POSITIVE_HALF
from ..numerics.batch import STICK_SLIP
from .backend import taichi
from .layout import LANES, STICK_FACTOR

ti = taichi()

TWO_PI = 2.0 * math.pi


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
def helical_force(tn, hc, on):
    """Mitchell's helical contact force of a node (N, engineering.md §14): hc T^2 where `on` (the compression
    reaches the helical limit), else 0; hc = r cell / (4 E I), 0 with the switch off (an exact zero then)."""
    return ti.select(on, hc * tn * tn, 0.0)


@ti.func
def friction_stick_slip(q, mudn, stickn, v_old, invd):
    """Velocity after the friction decision of spec §4 (stick_slip).

    q: force that would stop the node this step (times invd: its velocity), mudn = mu_d N,
    stickn = mu_s N (1 + tol). Sliding on (sign kept): (q -/+ mu_d N) invd; otherwise stick, or break
    away against q. Equal, bit for bit, to (q - mu_d N sgn(v_old)) invd etc. (sgn = +-1 is exact).
    """
    v_new, _ = friction_stick_slip_ff(q, mudn, stickn, v_old, invd)  # the friction applied is not formed
    return v_new


@ti.func
def friction_stick_slip_ff(q, mudn, stickn, v_old, invd):
    """`friction_stick_slip` and the friction it applied (`friction_force`'s stick_slip value) from its own masks:
    (v_new, Ff). Sliding (kept or broken away) the new motion has the sign of q: a kept a > 0 needs q > mu_d N, a
    kept b < 0 q < -mu_d N, a break-away |q| > mu_s N (1 + tol) >= mu_d N (the cases keep mu_s >= mu_d at every
    node), so Ff = +-mu_d N by q's sign; otherwise v_new = 0 and Ff = q. Equal to `friction_force` of the velocity
    unless (q -+ mu_d N) invd underflows to zero (|q -+ mu_d N| < 1e-300 N)."""
    a = (q - mudn) * invd
    b = (q + mudn) * invd
    # a > 0 implies q > 0 and b >= a (mu_d N >= 0, rounding is monotone), b < 0 implies q < 0: in both
    # cases the kept sliding velocity is select(q > 0, a, b); otherwise break away (same value) or stick
    # keep: v_old > 0 and a > 0, or v_old < 0 and b < 0 (the state is finite: min/max need no NaN care)
    keep = (vmin(v_old, a) > 0.0) | (vmax(v_old, b) < 0.0)
    qpos = q > 0.0
    moving = keep | (ti.abs(q) > stickn)
    return ti.select(moving, ti.select(qpos, a, b), 0.0), ti.select(moving, ti.select(qpos, mudn, -mudn), q)


@ti.func
def friction_literal(q, nf, mus, mud, v_old, invd):
    """Eq 11/21 as printed (seed_literal): no true sticking."""
    mu = ti.select(v_old <= 0.0, mus, mud)
    return (q - sgn(v_old) * mu * nf) * invd


@ti.func
def friction_update(q, nf, mus, mud, v_old, invd, law: ti.template()):
    """Velocity after the friction decision: stick_slip (law 0) or seed_literal (law 1)."""
    v_new = v_old
    if ti.static(law == STICK_SLIP):
        v_new = friction_stick_slip(q, mud * nf, mus * nf * STICK_FACTOR, v_old, invd)
    else:
        v_new = friction_literal(q, nf, mus, mud, v_old, invd)
    return v_new


@ti.func
def friction_force(q, v_new, mudn, nf, mus, mud, v_old, law: ti.template()):
    """The friction the update applied (positive uphole; engineering.md §12), as `reference_law.friction_force`:
    stick_slip Q when stuck, +-mu_d N along the new motion when sliding; seed_literal sgn(v_old) mu N."""
    ff = q
    if ti.static(law == STICK_SLIP):
        ff = ti.select(v_new == 0.0, q, ti.select(v_new > 0.0, mudn, -mudn))
    else:
        ff = sgn(v_old) * ti.select(v_old <= 0.0, mus, mud) * nf
    return ff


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
def node_loads(r, v_old, cm, tn, ka, kp, lats, hel):
    """A node's axial force to stop it and its full contact force, `hel` the helical part (`helical_force`):
    (q, N); in straight hole N is exactly |lat| (the sqrt of an exact square)."""
    return r + cm * v_old, contact(tn, ka, kp, lats) + hel


@ti.func
def node_velocity(r, v_old, cm, invd, tn, ka, kp, lats, hel, mus, mud, law: ti.template()):
    """Any node with its full contact force (the end nodes on the CPU, every node on the GPU), `hel` its helical
    part (`helical_force`): (q, N, v_new)."""
    q, nf = node_loads(r, v_old, cm, tn, ka, kp, lats, hel)
    return q, nf, friction_update(q, nf, mus, mud, v_old, invd, law)


@ti.func
def bit_contact(q, nf, mus, mud, vfree, v_old, invd, wb, bottom, tau, dirichlet, law: ti.template()):
    """The bit node against the hole bottom (spec §5, §8): (velocity, WOB, friction applied).

    Its friction in contact follows the law: stick_slip against the motion the bottom imposes (held by up
    to mu_s N when that is none); seed_literal as Eq 11/21 print it, from the previous step's motion."""
    vc = (bottom - wb) / tau
    fc = q  # declared with q's type (lanes on the CPU, a scalar on the GPU)
    if ti.static(law == STICK_SLIP):
        fc = ti.select(vc == 0.0, ti.min(ti.max(q, -mus * nf), mus * nf), mud * nf * sgn(vc))
    else:
        fc = sgn(v_old) * ti.select(v_old <= 0.0, mus, mud) * nf
    wob_c = q - fc - vc / invd
    contact_on = (dirichlet == 1) | (wb + tau * vfree > bottom)
    v_new = ti.select(contact_on, vc, vfree)
    wob = ti.select(contact_on, ti.select(dirichlet == 1, wob_c, ti.max(wob_c, 0.0)), 0.0)
    ff = ti.select(contact_on, fc, friction_force(q, vfree, mud * nf, nf, mus, mud, v_old, law))
    return v_new, wob, ff


@ti.func
def accumulate(vm, v2, am, a2, v_new, v_old, on, masked: ti.template()):
    """One step of the velocity / velocity-change accumulators of spec §8: (max|v|, sum v^2, max|dv|, sum dv^2),
    dv = v_new - v_old; the host scales the last two by 1/tau and 1/tau^2 (`RawOutputs.scale_accelerations`: one
    multiply less per node and step). `masked`: only lanes with `on` set count this step."""
    a = v_new - v_old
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
    if shape == POSITIVE_HALF:
        out = ti.max(s, 0.0)
    elif shape == OFFSET_25_75:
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


def width(x) -> int:
    """A Taichi value's lanes when its function is compiled: a vector's length (the CPU kernels), 0 for a scalar (the
    GPU kernels' one node per thread), so the functions below serve both."""
    try:
        shape = x.get_shape()
    except ti.TaichiCompilationError:  # "Getting shape of non-tensor type": a scalar
        return 0
    return shape[0] if shape else 0


@ti.func
def all_lanes(mask):
    if ti.static(width(mask) == 0):
        return mask
    else:
        out = mask[0]
        for ln in ti.static(range(1, width(mask))):
            out = out & mask[ln]
        return out


@ti.func
def any_lanes(mask):
    if ti.static(width(mask) == 0):
        return mask
    else:
        out = mask[0]
        for ln in ti.static(range(1, width(mask))):
            out = out | mask[ln]
        return out


@ti.func
def no_lanes(x):
    """An integer mask of x's shape, every lane false (0)."""
    if ti.static(width(x) == 0):
        return 0
    else:
        return ti.Vector([0] * ti.static(width(x)))


@ti.func
def lanes_sin(x, poly_sin: ti.template()):
    """sin of each lane of x (or of the scalar x): `sin_f64` where `poly_sin` (Vulkan), else Taichi's."""
    if ti.static(width(x) == 0 and poly_sin):
        return sin_f64(x)
    elif ti.static(width(x) == 0):
        return ti.sin(x)
    else:
        out = ti.Vector([0.0] * ti.static(width(x)))
        for ln in ti.static(range(width(x))):
            if ti.static(poly_sin):
                out[ln] = sin_f64(x[ln])
            else:
                out[ln] = ti.sin(x[ln])
        return out
