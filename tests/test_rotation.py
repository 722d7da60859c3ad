"""Rotation in the dynamics (engineering.md §18), the NumPy reference: the steady rotating slide against §17's
drilling march, the axial share of the friction, the free torsional oscillation, the limit of a vanishing rocking
amplitude, the energy balance of a rocked string, the implicit kinetic direction's roots, the bit's modes and batch
invariance.

Short strings (500-1000 m, h = 5-10 m) and a few thousand steps per run. A vertical hole is a two-station survey
(no contact force anywhere: a frictionless string); fluid.torsional_drag_n_m_s = 0 removes the mud's drag on
rotation."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import fields

import numpy as np
import pytest
from helpers import NO_TOOLS, assert_identical, output_scale
from scipy.optimize import brentq

import wormti.engine.reference_rotation as rrot
from wormti.engine.reference import Reference
from wormti.engine.reference_rotation import slide_one, slide_pair
from wormti.model.casefile import load_case
from wormti.model.well import Survey
from wormti.numerics.batch import STICK_SLIP, build_batch
from wormti.numerics.buckling import hole_diameter_per_node
from wormti.numerics.loadcases import load_cases
from wormti.numerics.outputs import RawOutputs, RawRotation, reduce_rotation
from wormti.numerics.rotation import PAIR_STEPS, torsion_grid
from wormti.units import RPM_TO_RAD_S

ROP = 1e-3  # the default drilling.rop_m_s
SLIDE = ('drilling.initial_state="sliding"', "drilling.initial_wob_n=2e4", *NO_TOOLS)
"""The steady sliding start with the tools off: every node moves at the ROP from t = 0, no node ever sticks."""
SHORT = ("well.td_m=1000", "numerics.node_spacing_m=10", "numerics.duration_s=1", "numerics.settle_s=0.2")
BUILD = ('well.profile="build"', "well.kickoff_m=200", "well.build_rate_deg_per_30m=6")  # vertical, then 6 deg/30 m
HORIZONTAL = ('well.profile="horizontal"',)
TURNING = ('rotation.top="constant"', "drilling.rpm=60")


def case(*sets):
    return load_case(None, list(sets))[0]


def vertical(length_m: float, *sets):
    """A case in a vertical hole of depth `length_m`: no contact force anywhere, so no friction."""
    c = case(f"well.td_m={length_m}", *sets)
    well = dataclasses.replace(c.well, profile="survey", td_m=length_m,
                               survey=Survey((0.0, length_m), (0.0, 0.0), (0.0, 0.0)))
    return dataclasses.replace(c, well=well)


def drilling_march(c, grid, tob):
    """§17's drilling load case of `c` with the dynamics' bit torque `tob`: (top tension, surface torque)."""
    dc = dataclasses.replace(c, drilling=dataclasses.replace(c.drilling, torque_on_bit_n_m=tob))
    lc = load_cases(dc, grid, ["drilling"])
    return lc.top_tension_n[0], lc.surface_torque_n_m[0]


# ----------------------------------------------------------------------------- the steady rotating slide

STEADY = {  # the top turning at 60 rpm from t = 0 while sliding: no axial mud drag, so §17's march is the same sum
    "build_free": (*BUILD, 'rotation.bit="free"', "fluid.drag_n_s_m2=0"),
    "build_rotating": (*BUILD, 'rotation.bit="rotating"', "fluid.drag_n_s_m2=0"),
    "build_motor_20rpm": (*BUILD, 'rotation.bit="motor"', "fluid.drag_n_s_m2=0", "drilling.rpm=20"),
    "horizontal_free": (*HORIZONTAL, 'rotation.bit="free"', "fluid.drag_n_s_m2=0"),
    "horizontal_rotating_1rpm": (*HORIZONTAL, 'rotation.bit="rotating"', "fluid.drag_n_s_m2=0", "drilling.rpm=1"),
    # the axial mud drag c h ROP per node: the hook load less c L ROP; in straight hole N (so the torque) unchanged
    "horizontal_drag": (*HORIZONTAL, 'rotation.bit="free"', "fluid.drag_n_s_m2=50"),
}


@pytest.fixture(scope="module")
def steady():
    cases = [case(*SLIDE, *SHORT, *TURNING, *v) for v in STEADY.values()]
    b = build_batch(cases)
    return cases, b


def test_the_steady_rotating_slide_stays_and_is_the_drilling_march(steady):
    """v = ROP and omega = omega_0 at every node, WOB and surface torque constant at every step; the WOB, hook
    load and surface torque those of §17's drilling march (bit torque: the dynamics' TOB, 0 for a free bit) plus the
    laminar Couette torque drag * omega_0 summed over the nodes. The build exercises the curved hole's contact
    force (N from the tension)."""
    cases, b = steady
    ref = Reference(b)
    om0 = b.rot.omega0_rad_s[:, None]
    dv = dom = dwob = dm = 0.0
    m_first = None
    for _ in range(b.n_steps):
        v, _, _, wob, _, _ = ref.step()
        dv = np.maximum(dv, np.abs(v / ROP - 1.0).max(axis=1))
        dom = np.maximum(dom, np.abs(ref.rot.om / om0 - 1.0).max(axis=1))
        dwob = np.maximum(dwob, np.abs(wob - b.initial_wob_n))
        m = ref.rot.surface_torque
        m_first = m.copy() if m_first is None else m_first
        dm = np.maximum(dm, np.abs(m - m_first))
    # each step recomputes v and r_c omega from forces ~1e4-1e5 N over step masses: ~1e-13 relative per step,
    # bounded (observed <= 2e-12 over 2000 steps); 1e-10 leaves fifty-fold headroom
    assert np.all(dv < 1e-10), dv
    assert np.all(dom < 1e-10), dom
    # WOB within 1e-12 of the string's force scale (the hook load ~1e5 N; observed <= 3e-10 N), torque within
    # 1e-12 of its own (observed <= 1.1e-9 N m on ~3e3 N m: 4e-13)
    assert np.all(dwob <= 1e-12 * np.abs(b.hook_load_n)), dwob
    assert np.all(dm <= 1e-12 * np.abs(m_first)), dm / np.abs(m_first)
    for i, (name, c) in enumerate(zip(STEADY, cases)):
        g = b.grids[i]
        tg = torsion_grid(c, g)
        tob = 0.0 if c.rotation.bit == "free" else tg.bit_torque_m * c.drilling.initial_wob_n
        top, torque = drilling_march(c, g, tob)
        couette = float(np.sum(tg.drag_n_m_s)) * c.drilling.rpm * RPM_TO_RAD_S
        assert couette > 0.0
        # the same sums in another order (a march of 101 increments, and the Couette torque added at the end):
        # 1e-13 relative is a hundred times their round-off (observed <= 3e-15)
        assert m_first[i] == pytest.approx(torque + couette, rel=1e-13), name
        drag = c.fluid.drag_n_s_m2 * c.length_m * ROP
        assert b.top_force_n[i] == pytest.approx(top - drag, rel=1e-12), name  # the one march: equal (observed)
    # a rotating bit or a motor adds its TOB = factor WOB D / 3 to the surface torque, the same string otherwise
    d_bit = hole_diameter_per_node(cases[1], b.grids[1])[-1]  # bit_diameter_m not given: the hole's at TD
    tob = cases[1].rotation.bit_torque_factor * 2e4 * d_bit / 3
    assert m_first[1] - m_first[0] == pytest.approx(tob, rel=1e-11)  # a difference of two ~3e3 N m sums


def test_the_axial_friction_is_split_by_the_velocity_ratio(steady):
    """The window mean of the friction applied at every node (top and bit included) is mu_d N ROP / sqrt(ROP^2 +
    (r_c omega)^2), N the window mean contact force: r_c omega / ROP from 6.6 (1 rpm) to 400 (60 rpm)."""
    _, b = steady
    raw = Reference(b).run()
    n = raw.n_eval[:, None].astype(float)
    fa, nf = raw.sum_friction_n / n, raw.sum_normal_n / n
    w_t = b.rot.rc_m * b.rot.omega0_rad_s[:, None]
    expect = b.mu_d * nf * ROP / np.sqrt(ROP**2 + w_t**2)
    assert np.all(raw.stuck_fraction == 0.0)
    # window sums of 1600 equal terms: ~1e-13 relative (observed <= 9e-15 of the largest mu_d N); N = 0 in the
    # build's vertical part, where both are 0
    scale = (b.mu_d * nf).max(axis=1, keepdims=True)
    assert np.all(np.abs(fa - expect) <= 1e-12 * scale), (np.abs(fa - expect) / scale).max(axis=1)
    assert (w_t / ROP).max() > 300 and (w_t / ROP).min() < 7  # the split spans nearly all axial to nearly none
    # the torsional outputs of the steady slide: every node at omega_0, the torque constant, the bit turned by
    # omega_0 times the window; the same round-off as the state's (1e-10)
    red = reduce_rotation(raw.rotation, raw.n_eval)
    om0 = b.rot.omega0_rad_s
    for key in ("max_omega_rad_s", "rms_omega_rad_s"):
        np.testing.assert_allclose(red[key], np.broadcast_to(om0[:, None], red[key].shape), rtol=1e-10, atol=0)
    m0 = raw.rotation.surface_torque_n_m[:, 0]
    np.testing.assert_allclose(red["surface_torque_mean_n_m"], m0, rtol=1e-10, atol=0)
    np.testing.assert_allclose(red["surface_torque_max_n_m"], m0, rtol=1e-10, atol=0)
    turned = np.degrees(om0 * raw.n_eval * b.time_step_s)
    np.testing.assert_allclose(red["toolface_excursion_deg"], turned, rtol=1e-10, atol=0)


# ----------------------------------------------------------------------------- free torsional oscillation


def test_free_torsional_oscillation_has_the_period_4L_over_ct():
    """A frictionless vertical string fixed at the top, free at the bit, released from rest in its first mode
    shape sin(pi s / 2 L): the bit's rotation crosses zero every half period 4 L / c_t. The lumped chain's first mode
    is that very shape with omega = (2 c_t / h) sin(pi h / 4 L), and the leapfrog step's sin(Omega tau / 2) =
    omega tau / 2: together 9.2e-6 longer than 4 L / c_t at h = 5 m (dispersion 1.0e-5, time step -1.1e-6)."""
    length, h, tau = 500.0, 5.0, 5e-4
    c = vertical(length, *SLIDE, 'rotation.bit="motor"', "rotation.bit_torque_factor=0",  # active, the top fixed
                 "fluid.torsional_drag_n_m_s=0", f"numerics.node_spacing_m={h}", f"numerics.time_step_s={tau}",
                 "numerics.duration_s=2.2", "numerics.settle_s=0", f"numerics.output_interval_s={tau}")
    b = build_batch([c])
    assert b.rot.top_code[0] == 0 and np.all(b.lat == 0.0) and np.all(b.ka == 0.0)  # fixed top, no contact
    ref = Reference(b)
    amp = 0.01
    ref.rot.phi[:] = amp * np.sin(np.pi * b.grids[0].s_m / (2 * length))
    ref.rot.om[:] = 0.0
    raw = ref.run()
    th = raw.rotation.bit_rotation_rad[0]
    t = np.arange(th.size) * tau
    i = np.nonzero(np.sign(th[:-1]) * np.sign(th[1:]) < 0)[0]
    crossing = t[i] - th[i] * tau / (th[i + 1] - th[i])  # linear: the series is straight at its inflections
    period = 2 * np.diff(crossing)
    assert period.size >= 5
    ct = c.string.sections[0].torsional_wave_speed_m_s
    assert ct == pytest.approx(math.sqrt(c.string.sections[0].youngs_modulus_pa / 2.6 / 7850.0), rel=1e-12)
    exact = 4 * length / ct
    assert np.all(np.abs(period / exact - 1) < 5e-3)  # the spec's 0.5 %
    omega = 2 * ct / h * math.sin(math.pi * h / (4 * length))
    discrete = 2 * math.pi * tau / (2 * math.asin(omega * tau / 2))
    # the discrete scheme's own period to 1e-7 (observed 3e-9: the crossings' interpolation), so the 9.2e-6 above
    # 4 L / c_t is the grid's dispersion and nothing else; the mode stays a mode: the amplitude holds to 1e-5
    assert np.all(np.abs(period / discrete - 1) < 1e-7), period / discrete - 1
    assert np.abs(th).max() == pytest.approx(amp, rel=1e-5)
    assert np.abs(raw.rotation.top_rotation_rad).max() == 0.0  # the top held


# ----------------------------------------------------------------------------- the rocking limit


def test_a_vanishing_rocking_amplitude_tends_to_the_fixed_top_run():
    """The steady sliding start in a build (no node sticks), rocked at 1e-2, 1e-3, 1e-4 deg: every output differs
    from the fixed-top run by at most a tenth as much per decade of amplitude (the axial ones by a hundredth: the
    friction's axial share is 1 - (r_c omega / ROP)^2 / 2). The implicit kinetic direction: slow axial sliding
    under a small rotation stays a small perturbation, not a stiff viscous coupling (an explicit direction moved
    the WOB by 142 N at 1e-6 deg)."""
    amps = (1e-2, 1e-3, 1e-4)
    base = (*SLIDE, *BUILD, *SHORT, "numerics.duration_s=1.5", "numerics.output_interval_s=0.005")
    cases = [case(*base)] + [case(*base, 'rotation.top="rocking"', f"rotation.rocking_amplitude_deg={a}",
                                  "rotation.rocking_period_s=0.5") for a in amps]
    b = build_batch(cases)
    raw = Reference(b).run()
    assert raw.stuck_fraction.max() == 0.0  # no node ever sticks
    outs = [(f.name, getattr(raw, f.name)) for f in fields(RawOutputs) if f.name != "rotation"]
    outs += [(f"rotation.{f.name}", getattr(raw.rotation, f.name)) for f in fields(RawRotation)]
    for name, x in outs:
        x = np.asarray(x, dtype=float)
        d = [np.abs(np.where(np.abs(x[0]) >= 1e300, 0.0, x[i] - x[0])).max() for i in range(1, 4)]
        # a floor of round-off: 1e-12 of the quantity's scale across the batch (sum of a^2 ~ 1e-21 is its own)
        floor = 1e-12 * output_scale(x).max()
        for k in (1, 2):
            # at least linear: a tenth per decade, 10 % slack (observed: 0.100 for the rotation's, 0.010 axial)
            assert d[k] <= 0.11 * d[k - 1] + floor, (name, d)
    wob = raw.wob_n
    assert np.abs(wob[3] - wob[0]).max() < 1e-3  # 1e-4 deg moves the WOB by < 1 mN (observed 4e-5 N)
    assert raw.rotation.torque_max_abs_n_m[1] > 0.1  # the rocking does reach the string (0.5 N m at 1e-2 deg)


def test_where_nodes_stick_the_rocking_limit_has_a_kinetic_top_node():
    """The paper's start pushed by 200 kN (nodes stick and slip): as the amplitude falls the rocked runs tend to the
    fixed-top run whose top node has mu_s = mu_d (a turning node slides: at a vanishing tangential speed its axial
    friction is kinetic), not to the plain fixed-top run, whose friction sums stay ~600 N away. The stuck fraction
    is the exception: the rocked top node is never at rest (its axial speed ~ q r_c omega / (mu_d N - |q|) -> 0),
    so it differs by that one node."""
    base = ('drilling.initial_state="static_limit"', "drilling.initial_wob_n=0", *NO_TOOLS, "well.td_m=600",
            "numerics.node_spacing_m=10", "numerics.duration_s=1", "numerics.settle_s=0.2", "tools.start_s=0.1",
            "drilling.top_force_n=-2e5")
    amps = (1e-2, 1e-3, 1e-4)
    cases = [case(*base)] * 2 + [case(*base, 'rotation.top="rocking"', f"rotation.rocking_amplitude_deg={a}",
                                      "rotation.rocking_period_s=0.5") for a in amps]
    b = build_batch(cases)
    b.mu_s[1, 0] = b.mu_d[1, 0]  # instance 1: the top node's static friction replaced by kinetic
    raw = Reference(b).run()
    assert raw.stuck_fraction[1].max() > 0.5  # sticking indeed
    for f in fields(RawOutputs):
        if f.name == "rotation":
            continue
        x = np.asarray(getattr(raw, f.name), dtype=float)
        d = [np.abs(np.where(np.abs(x[1]) >= 1e300, 0.0, x[i] - x[1])).max() for i in (2, 3, 4)]
        if f.name == "stuck_fraction":
            assert max(d) <= 1.0 / b.n_nodes + 1e-15  # the top node only
            continue
        floor = 1e-12 * output_scale(x).max()
        # pre-asymptotic in the first decade (observed ratios <= 0.42), linear in the second (<= 0.134)
        assert d[1] <= 0.5 * d[0] + floor and d[2] <= 0.2 * d[1] + floor, (f.name, d)
    plain = [np.abs(raw.sum_friction_n[i] - raw.sum_friction_n[0]).max() for i in (3, 4)]
    assert plain[1] > 0.5 * plain[0] and plain[1] > 100.0  # the plain fixed top is not the limit (observed 617 N)


# ----------------------------------------------------------------------------- energy of a rocked string


def _rocked_energy(tau: float):
    """A frictionless vertical 500 m string rocked at the top (30 deg, 0.4 s, the amplitude ramped over 0.2 s from
    rest) for 0.6 s: (work of the top torque at the step's mean speed, the scheme's conserved energy, the work at
    the top's speed over the step, the energy at t_{n+1/2} from phi there, the energy at t_{n+1})."""
    c = vertical(500.0, *SLIDE, 'rotation.top="rocking"', "rotation.rocking_amplitude_deg=30",
                 "rotation.rocking_period_s=0.4", "rotation.ramp_s=0.2", "fluid.torsional_drag_n_m_s=0",
                 "numerics.node_spacing_m=5", f"numerics.time_step_s={tau}", "numerics.duration_s=0.6",
                 "numerics.settle_s=0", "numerics.output_interval_s=0.01")
    b = build_batch([c])
    tg = torsion_grid(c, b.grids[0])
    inertia, k = tg.inertia_kg_m2, tg.gj_per_h_n_m
    ref = Reference(b)
    w_mid = w_step = 0.0
    om_old = ref.rot.om[0].copy()
    for _ in range(b.n_steps):
        phi_old = ref.rot.phi[0].copy()
        ref.step()
        m, om = ref.rot.surface_torque[0], ref.rot.om[0]
        w_mid += m * 0.5 * (om[0] + om_old[0]) * tau
        w_step += m * om[0] * tau
        om_old = om.copy()
    d1, d0 = np.diff(ref.rot.phi[0]), np.diff(phi_old)
    kinetic = 0.5 * np.sum(inertia * om * om)  # the top node's inertia included: its torque is in M
    dmid = 0.5 * (d0 + d1)
    return (w_mid, kinetic + 0.5 * np.sum(k * d1 * d0), w_step, kinetic + 0.5 * np.sum(k * dmid * dmid),
            kinetic + 0.5 * np.sum(k * d1 * d1))


def test_the_work_of_the_top_drive_is_the_strings_energy():
    """Frictionless, no drag: the scheme conserves 1/2 sum I omega_{n+1/2}^2 + 1/2 phi_{n+1} K phi_n exactly, so the
    top's work sum M_k (omega_{k-1/2} + omega_{k+1/2}) / 2 tau equals it to round-off. That energy is the string's
    kinetic and strain energy at t_{n+1/2} up to tau^2 / 8 omega K omega: the mismatch falls 4x as tau halves.
    Taking the top's speed over the step (omega_{k+1/2}) for the work and the strain at t_{n+1} is first order
    (2x, 3 % at tau = 5e-4 s)."""
    runs = [_rocked_energy(tau) for tau in (5e-4, 2.5e-4, 1.25e-4)]
    for w_mid, conserved, *_ in runs:
        # ~1e-16 per step over <= 4800 steps (observed <= 6e-13)
        assert abs(w_mid - conserved) <= 1e-11 * w_mid
    assert runs[0][0] > 1e3  # 1.4 kJ put in: a real exchange
    second = [abs(r[0] - r[3]) / r[0] for r in runs]
    first = [abs(r[2] - r[4]) / r[2] for r in runs]
    assert 1e-6 < second[0] < 1e-4  # observed 2.6e-5
    for k in (1, 2):
        assert 3.5 < second[k - 1] / second[k] < 4.5, second  # observed 4.00, 4.00
        assert 1.8 < first[k - 1] / first[k] < 2.2, first  # observed 2.03, 2.02


# ----------------------------------------------------------------------------- the roots


def _root_inputs(n: int, seed: int):
    """Random nodes: axial step mass 0.1-1000 kg, tangential / axial 0.1-10, mu_d N 1-1e4 N, |P| / (mu_d N) from
    1 + 1e-10 to 1e3, P at any angle."""
    rng = np.random.default_rng(seed)
    ma = 10 ** rng.uniform(-1, 3, n)
    mt = ma * 10 ** rng.uniform(-1, 1, n)
    f = 10 ** rng.uniform(0, 4, n)
    pn = f * (1 + 10 ** rng.uniform(-10, math.log10(999), n))
    ang = rng.uniform(0, 2 * np.pi, n)
    return ma, mt, f, pn * np.cos(ang), pn * np.sin(ang), rng


def test_slide_pair_solves_the_implicit_kinetic_friction(monkeypatch):
    """P = m w + mu_d N w / |w| componentwise: the residual is round-off of |P|, and w equals brentq's root of
    sum (P_i / (m_i lam + f))^2 = 1 to the root's conditioning (|dw| <= |dP| / min m: the Jacobian m + f (I - e e^T)
    / |w| has no eigenvalue below min m), over mass ratios 0.1-10. Five Newton steps from the first-order start already
    reach round-off (PAIR_STEPS = 8)."""
    ma, mt, f, pa, pt, _ = _root_inputs(2000, 1)
    pn2 = pa * pa + pt * pt
    pn = np.sqrt(pn2)

    def residual(wa, wt):
        lam = np.hypot(wa, wt)
        return np.hypot(pa - ma * wa - f * wa / lam, pt - mt * wt - f * wt / lam) / pn

    wa, wt = slide_pair(pa, pt, ma, mt, 1 / ma, 1 / mt, f, pn, pn2)
    assert residual(wa, wt).max() < 4e-15  # a few roundings of |P| (observed 5e-16)
    lam = np.empty_like(pa)
    for i in range(pa.size):
        lo, hi = (pn[i] - f[i]) / max(ma[i], mt[i]), (pn[i] - f[i]) / min(ma[i], mt[i])
        lam[i] = brentq(lambda x, i=i: (pa[i] / (ma[i] * x + f[i])) ** 2 + (pt[i] / (mt[i] * x + f[i])) ** 2 - 1,
                        lo * (1 - 1e-12), hi * (1 + 1e-12), xtol=1e-300, rtol=1e-15, maxiter=500)
    ea, et = pa * lam / (ma * lam + f) - wa, pt * lam / (mt * lam + f) - wt
    bound = np.finfo(float).eps * pn / np.minimum(ma, mt)
    assert np.all(np.hypot(ea, et) <= 8 * bound)  # observed 1.6 eps |P| / min m
    assert PAIR_STEPS >= 5
    monkeypatch.setattr(rrot, "PAIR_STEPS", 5)
    assert residual(*rrot.slide_pair(pa, pt, ma, mt, 1 / ma, 1 / mt, f, pn, pn2)).max() < 4e-15
    # equal masses: the root is linear in lam, exact in one step: w = P (|P| - f) / (m |P|)
    w1 = rrot.slide_pair(pa, pt, ma, ma, 1 / ma, 1 / ma, f, pn, pn2)
    np.testing.assert_allclose(w1[0], pa * (pn - f) / (ma * pn), rtol=1e-14, atol=0)


@pytest.mark.parametrize("k", [-160, -80, -20, 20, 80, 120])
def test_slide_pair_is_exact_over_any_force_scale(k):
    """Forces P, mu_d N scaled by 2^k (masses kept): every operation of the root is homogeneous (its Newton step
    forms |P|^4 and m |P|^5), so w scales by 2^k bit for bit while nothing under- or overflows: |P| here from 1e-48
    to 1e43 N, far beyond any string's (<= 1e8 N)."""
    ma, mt, f, pa, pt, _ = _root_inputs(2000, 3)
    pn2 = pa * pa + pt * pt
    s = 2.0**k
    w = slide_pair(pa, pt, ma, mt, 1 / ma, 1 / mt, f, np.sqrt(pn2), pn2)
    ps, fs = pa * s, f * s
    pn2s = ps * ps + (pt * s) ** 2
    ws = slide_pair(ps, pt * s, ma, mt, 1 / ma, 1 / mt, fs, np.sqrt(pn2s), pn2s)
    np.testing.assert_array_equal(ws[0], w[0] * s)
    np.testing.assert_array_equal(ws[1], w[1] * s)


def test_a_node_without_contact_moves_freely():
    """No contact force (the vertical hole): no friction, the step's own velocity w = P / m exactly in both
    components whatever the old velocity (friction_pair takes it without the root; the root would leave round-off),
    and a friction of round-off only (m (P / m) - P, a rounding or two of |P|)."""
    ma, mt, _, pa, pt, rng = _root_inputs(500, 3)
    zero = np.zeros_like(pa)
    va_old, vt_old = rng.normal(0, 1, pa.size), rng.normal(0, 1, pa.size)
    va, vt, fa, ft = rrot.friction_pair(pa, pt, ma, mt, 1 / mt, zero, zero, va_old, vt_old, 1 / ma, zero + 0.3,
                                        zero + 0.25, zero, STICK_SLIP)
    np.testing.assert_array_equal(va, pa * (1 / ma))
    np.testing.assert_array_equal(vt, pt * (1 / mt))
    assert np.all(np.abs(fa) <= 4 * np.finfo(float).eps * np.abs(pa))
    assert np.all(np.abs(ft) <= 4 * np.finfo(float).eps * np.abs(pt))


def test_slide_one_solves_the_prescribed_component_root():
    """m x + f x / sqrt(x^2 + c^2) = p with c the prescribed component (1e-8 to 10 m/s, either sign), p either
    sign, from x0 = 0: residual round-off of |p|, x brentq's root to eps |p| / m (the function's slope is >= m)."""
    ma, _, f, pa, pt, rng = _root_inputs(2000, 2)
    p = np.hypot(pa, pt) * rng.choice([-1.0, 1.0], pa.size)
    c = 10 ** rng.uniform(-8, 1, pa.size) * rng.choice([-1.0, 1.0], pa.size)
    x = slide_one(p, ma, f, c, np.zeros_like(p))
    assert (np.abs(ma * x + f * x / np.hypot(x, c) - p) / np.abs(p)).max() < 4e-15  # observed 4e-16
    xb = np.array([brentq(lambda y, i=i: ma[i] * y + f[i] * y / math.hypot(y, c[i]) - p[i], -abs(p[i]) / ma[i],
                          abs(p[i]) / ma[i], xtol=1e-300, rtol=1e-15, maxiter=1000) for i in range(p.size)])
    assert np.all(np.abs(x - xb) <= 8 * np.finfo(float).eps * np.abs(p) / ma)  # observed 2 eps |p| / m
    # a warm start (the last step's root) returns the root too
    assert np.all(np.abs(slide_one(p, ma, f, c, x) - x) <= 8 * np.finfo(float).eps * np.abs(p) / ma)


# ----------------------------------------------------------------------------- the bit


def test_a_motor_winds_the_string_up_against_a_fixed_top():
    """bit = "motor": the reactive torque TOB = factor WOB D / 3 acts left-hand on the bit; with the top held and
    the string frictionless (vertical) and damped (torsional drag 2 N m s/m, about critical for the first mode) it
    settles to the static twist theta(s) = -TOB sum_{elements above s} h / (G J), the top drive holding +TOB."""
    c = vertical(500.0, *SLIDE, 'rotation.bit="motor"', "rotation.bit_torque_factor=0.25",
                 "rotation.bit_diameter_m=0.2", "fluid.torsional_drag_n_m_s=2", "numerics.node_spacing_m=10",
                 "numerics.time_step_s=1e-3", "numerics.duration_s=4", "numerics.settle_s=2")
    b = build_batch([c])
    tg = torsion_grid(c, b.grids[0])
    ref = Reference(b)
    raw = ref.run()
    tob = 0.25 * 2e4 * 0.2 / 3
    assert tg.bit_torque_m * 2e4 == pytest.approx(tob, rel=1e-15)
    twist = -tob * np.concatenate([[0.0], np.cumsum(1.0 / tg.gj_per_h_n_m)])
    # the first mode decays as exp(-zeta omega_1 t), zeta ~ 1 at 4 s: observed 9e-13 of the bit's twist left
    assert np.abs(ref.rot.theta(b)[0] - twist).max() <= 1e-9 * abs(twist[-1])
    assert raw.rotation.bit_rotation_rad[0, -1] == pytest.approx(-tob * np.sum(1.0 / tg.gj_per_h_n_m), rel=1e-9)
    assert raw.rotation.surface_torque_n_m[0, -1] == pytest.approx(tob, rel=1e-9)
    assert np.ptp(raw.wob_n) < 1e-8  # the axial slide undisturbed: the string is frictionless


# ----------------------------------------------------------------------------- batch invariance

MIXED = {  # rocking with the tools on (nodes stick and slip), constant (steady start), a motor under a fixed top
    "rocking_tools": (*BUILD, 'drilling.initial_state="sliding"', "drilling.initial_wob_n=2e4",
                      'rotation.top="rocking"', "rotation.rocking_amplitude_deg=90", "rotation.rocking_period_s=0.5",
                      "tools.shaker_positions_m=[300.0, 500.0]"),
    "constant": (*SLIDE, *HORIZONTAL, *TURNING, 'rotation.bit="rotating"'),
    "constant_ramped": (*BUILD, *NO_TOOLS, 'rotation.top="constant"', "drilling.rpm=30", "rotation.ramp_s=0.3",
                        "rotation.start_s=0.1"),
    "motor": (*SLIDE, *BUILD, 'rotation.bit="motor"'),
    "fixed": (*BUILD, 'drilling.initial_state="sliding"', "drilling.initial_wob_n=2e4",
              "tools.shaker_positions_m=[300.0, 500.0]"),
}
INVARIANCE = ("well.td_m=600", "numerics.node_spacing_m=10", "numerics.duration_s=0.6", "numerics.settle_s=0.2",
              "tools.start_s=0.1", "numerics.output_interval_s=0.005")


def pick(raw: RawOutputs, idx) -> RawOutputs:
    """The instances `idx` of a run's raw outputs, the torsional ones included (`RawOutputs.select` indexes the
    RawRotation itself: test_select_keeps_the_rotation)."""
    rot = None if raw.rotation is None else raw.rotation.select(idx)
    return RawOutputs(**{f.name: rot if f.name == "rotation" else getattr(raw, f.name)[idx]
                         for f in fields(RawOutputs)})


def test_select_keeps_the_rotation():
    raw = RawOutputs.empty(3, 4, 2)
    raw.rotation = RawRotation.empty(3, 4, 2)
    raw.rotation.torque_sum_n_m[:] = [1.0, 2.0, 3.0]
    assert raw.select([1]).rotation.torque_sum_n_m.tolist() == [2.0]


def test_an_instance_is_the_same_alone_and_in_a_mixed_batch_and_a_fixed_top_is_the_axial_model():
    """Every instance of a batch mixing fixed, constant (steady and ramped), rocking and motor instances gives its
    raw outputs bit for bit alone; the fixed-top instance of that turning batch (batch.rot not None) gives the
    axial-only batch's (batch.rot None) bit for bit: it takes model.md §6's law itself."""
    cases = [case(*INVARIANCE, *v) for v in MIXED.values()]
    b = build_batch(cases)
    assert b.rot is not None and b.rot.top_code.tolist() == [2, 1, 1, 0, 0]
    together = Reference(b).run()
    for i, name in enumerate(MIXED):
        alone = Reference(build_batch([cases[i]])).run()
        assert (alone.rotation is None) == (name == "fixed")
        assert_identical(pick(together, [i]), alone, name, rotation=name != "fixed")
    assert together.stuck_fraction[0].max() > 0 and together.stuck_fraction[4].max() > 0  # stick-slip exercised
    assert np.all(together.rotation.surface_torque_n_m[4] == 0.0) and np.all(together.rotation.top_rotation_rad[4]
                                                                               == 0.0)


PULLED = [*NO_TOOLS, "well.td_m=600", "numerics.node_spacing_m=10", "numerics.duration_s=1.0", "numerics.settle_s=0.2",
          "tools.start_s=0", "drilling.initial_wob_n=0", 'drilling.bit_bc="dirichlet"', "drilling.rop_m_s=0",
          "drilling.top_force_n=2e5",
          'drilling.initial_state="static_limit"', 'rotation.top="rocking"', "rotation.rocking_amplitude_deg=90",
          "rotation.rocking_period_s=1", "rotation.bit_torque_factor=2"]


def test_a_pulled_bit_takes_no_bit_torque():
    """A Dirichlet bit pulled off its load (WOB < 0) has no bit torque: TOB = factor max(WOB, 0) D / 3, so a rotating
    bit and a motor give exactly the free bit's run (before, the negative TOB drove the bit to ~6000 rpm)."""
    cases = [load_case(None, [*PULLED, f'rotation.bit="{bit}"'])[0] for bit in ("free", "rotating", "motor")]
    raw = Reference(build_batch(cases)).run()
    assert raw.wob_n.max() <= 0.0 and raw.wob_n.min() < -1e5  # pulled all along
    for name, x in raw.arrays():
        for i in (1, 2):
            np.testing.assert_array_equal(x[i], x[0], err_msg=f"{name} of bit {cases[i].rotation.bit}")


def test_a_constant_top_at_zero_rpm_starts_sliding_and_stays_the_axial_run():
    """`top = "constant"` at drilling.rpm = 0 is a held top: §11's sliding start (not a rotating slide with all its
    friction in torque), and every axial output is the fixed top's bit for bit (no node ever turns)."""
    from wormti.numerics.rotation import steady_rotation

    sets = [*NO_TOOLS, "well.td_m=600", "numerics.node_spacing_m=10", "numerics.duration_s=0.5",
            "numerics.settle_s=0.2", "tools.start_s=0"]
    held = load_case(None, [*sets, 'rotation.top="constant"', "drilling.rpm=0"])[0]
    assert held.rotation.active and not steady_rotation(held)
    turning = Reference(build_batch([held])).run()
    axial = Reference(build_batch([load_case(None, sets)[0]])).run()
    assert_identical(turning, axial, "rpm 0", rotation=False)
    assert np.all(turning.rotation.surface_torque_n_m == 0.0)


def test_statics_shows_the_state_the_dynamics_start_from():
    """`wormti statics` of a case turning at constant speed from t = 0 reports the steady rotating slide (its hook load
    and surface torque), the very state the batch starts from; a held top's stays §11's."""
    from wormti.numerics.initial import initial_profile

    sets = [*NO_TOOLS, "well.td_m=800", "numerics.node_spacing_m=10", "numerics.duration_s=0.5",
            "numerics.settle_s=0.2", "tools.start_s=0"]
    for top in ("constant", "fixed"):
        case = load_case(None, [*sets, f'rotation.top="{top}"'])[0]
        p, b = initial_profile(case), build_batch([case])
        assert p.state.hook_load_n == b.hook_load_n[0]  # the same march, bit for bit
        np.testing.assert_array_equal(p.state.node_tension_n, b.tn0_n[0])
        if top == "constant":
            assert p.rotation.surface_torque_n_m == b.rot.surface_torque0_n_m[0] > 0
        else:
            assert p.rotation is None


def test_the_root_iterations_never_reach_their_cap(monkeypatch):
    """Each element's root iteration stops at its own tolerance, and a stopped element never changes: if no element
    ever ran into PAIR_STEPS or ONE_STEPS, more steps allowed change no value. Over the engine tests' turning batch
    (every top and bit mode, shakers, helical contact, a Dirichlet bit) and a rocked, shaken string that breaks
    loose from the static limit, the runs with 4x the caps equal the runs as built bit for bit."""
    from engine_cases import rotation_batch

    from wormti.studies.bench import bench_batch

    for b in (rotation_batch()[0], bench_batch(4, 101, 1500, "rocking")):
        base = Reference(b).run()
        monkeypatch.setattr(rrot, "PAIR_STEPS", 4 * rrot.PAIR_STEPS)
        monkeypatch.setattr(rrot, "ONE_STEPS", 4 * rrot.ONE_STEPS)
        more = Reference(b).run()
        monkeypatch.undo()
        assert_identical(base, more, "4x the root caps")
