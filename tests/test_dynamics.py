"""Dynamics against analytic results: rest state, wave speed, convergence, discrete energy, stick-slip period,
force pairs and momentum (spec §4-§7). Small grids and short runs; the Taichi kernel compiles once per session."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import COARSE, NO_TOOLS
from helpers import paper_case as case

from wormti.engine.reference import Reference
from wormti.model.case import max_stable_time_step_s
from wormti.numerics.batch import build_batch, tools_off
from wormti.simulate import run_raw

C_BAR = math.sqrt(210e9 / 7850)
FRICTIONLESS = ("friction.static=0", "friction.dynamic=0", "fluid.drag_n_s_m2=0")


def bar_case(h, cfl, *sets, length=1000.0, duration=1.0):
    """Frictionless, drag-free horizontal bar at a fixed CFL number (tau = cfl h / c), tools off."""
    tau = cfl * h / C_BAR
    return case(*NO_TOOLS, *FRICTIONLESS, "drilling.rop_m_s=0", f"well.td_m={length}",
                f"numerics.node_spacing_m={h}", f"numerics.time_step_s={tau}", f"numerics.output_interval_s={tau}",
                f"numerics.duration_s={duration}", "numerics.settle_s=0", "tools.start_s=0", *sets)


# ----------------------------------------------------------------------------- 3. the initial state is at rest

REST_WELLS = {
    "horizontal": ("well.profile='horizontal'", "well.td_m=1000"),
    "build": ("well.profile='build'", "well.kickoff_m=200", "well.td_m=1000"),  # vertical, kick-off, curved
}


@pytest.fixture(scope="module")
def rest_batch():
    cases = []
    for sign in ("physical", "seed"):  # 8 instances: two lane groups of the engine
        for wob in (0.0, 5e4):
            for sets in REST_WELLS.values():
                cases.append(case(*NO_TOOLS, *sets, "drilling.rop_m_s=0", f"drilling.initial_wob_n={wob}",
                                  f"friction.normal_force_sign='{sign}'",
                                  "numerics.duration_s=0.5", "numerics.settle_s=0.1", "tools.start_s=0.1",
                                  "numerics.output_interval_s=5e-4"))  # every step sampled
    return build_batch(cases)


@pytest.mark.parametrize("engine", ["taichi", "reference"])
def test_unexcited_string_stays_at_rest(rest_batch, engine):
    b = rest_batch
    assert np.any(b.grids[1].curved) and not np.any(b.grids[0].curved)
    raw = run_raw(b, engine)
    u_scale = np.abs(np.stack([s.displacement_m for s in b.statics])).max()
    # "to round-off": the march puts every node exactly on its static limit, and the 1e-9 stick tolerance
    # absorbs the residual, so nothing moves at all (observed exactly 0); 1e-12 of the static displacement
    assert np.abs(raw.final_w).max() <= 1e-12 * u_scale
    assert np.abs(raw.final_v).max() == 0.0
    assert np.all(raw.stuck_fraction == 1.0)
    # every WOB sample at WOB0: the bit reaction is the residual of an exact balance (round-off of ~1e5 N sums)
    f_scale = np.abs(b.hook_load_n).max() + b.initial_wob_n.max()
    np.testing.assert_allclose(raw.wob_n, np.broadcast_to(b.initial_wob_n[:, None], raw.wob_n.shape),
                               rtol=0, atol=1e-9 * f_scale)
    np.testing.assert_allclose(raw.wob_min, b.initial_wob_n, rtol=0, atol=1e-9 * f_scale)
    np.testing.assert_allclose(raw.wob_max, b.initial_wob_n, rtol=0, atol=1e-9 * f_scale)
    np.testing.assert_allclose(raw.top_displacement_m[:, -1], b.u0_top_m, rtol=0, atol=1e-12 * u_scale)


# ----------------------------------------------------------------------------- 4. frictionless wave

PUSH_N = 1e5


@pytest.mark.parametrize("h,cfl", [(5.0, 0.5), (5.0, 0.8), (2.5, 0.5)])
def test_step_front_travels_at_bar_speed(h, cfl):
    """A step push at the top: behind the front v = F/Z, so w(s, T) = (F/Z)(T - t_arrival(s)).

    The displacement is the time integral of the front, so t_a = T - w/(F/Z) is the front's centroid: it
    moves at the speed of the long waves even where the discrete front is dispersed (Airy ripples).
    """
    tau = cfl * h / C_BAR
    n = int(round(0.1 / tau))
    T = n * tau  # the front reaches 517 m, the 600 m bar's bit is not reached (N <= 256: one compiled engine)
    c = bar_case(h, cfl, "drilling.top_force_n=-1e5", "drilling.bit_bc='dirichlet'", length=600.0, duration=T)
    b = build_batch([c])
    assert b.n_steps == n
    raw = run_raw(b, "taichi")
    s = b.grids[0].s_m
    impedance = b.mass_kg[0, 1] / b.grids[0].h_m * C_BAR  # rho A c
    t_a = T - raw.final_w[0] / (PUSH_N / impedance)
    behind = (s >= 100) & (s <= C_BAR * T - 100)  # away from the top and the front's ripples
    # each arrival within one time step of s/c (observed -0.3..-0.7 tau: the push starts half a step early)
    assert np.abs(t_a - s / C_BAR)[behind].max() < tau
    # front speed from the slope of t_a(s): within 2e-4 of sqrt(E/rho) (observed <= 5e-5); an added-mass or
    # wrong-EA error would be percent level
    slope = np.polyfit(s[behind], t_a[behind], 1)[0]
    assert 1 / slope == pytest.approx(C_BAR, rel=2e-4)
    assert raw.final_v[0, 20] / (PUSH_N / impedance) == pytest.approx(1.0, abs=0.1)  # v = F/Z behind the front


def test_step_front_exact_at_cfl_one():
    """At CFL = 1 the scheme is exact for a uniform bar: t_a is s/c to round-off on every other node."""
    h = 5.0
    tau = h / C_BAR
    n = 155
    c = bar_case(h, 1.0, "drilling.top_force_n=-1e5", "drilling.bit_bc='dirichlet'", duration=n * tau)
    b = build_batch([c])
    raw = run_raw(b, "taichi")
    s = b.grids[0].s_m
    t_a = n * tau - raw.final_w[0] / (PUSH_N / (b.mass_kg[0, 1] / h * C_BAR))
    dev = (t_a - s / C_BAR) / tau
    # the half-mass top node makes a period-2 pattern: dev is exactly 0 or -1 step (1e-9: round-off over n steps)
    behind = slice(1, n - 1)
    assert np.all(np.minimum(np.abs(dev[behind]), np.abs(dev[behind] + 1)) < 1e-9)
    assert np.all(np.abs(dev[1:n - 1:2] + 1) < 1e-9) or np.all(np.abs(dev[2:n - 1:2] + 1) < 1e-9)


@COARSE
def test_second_order_convergence_dalembert():
    """A smooth right-going Gaussian, w(s, t) = f(s - ct), at fixed CFL 0.5 while h halves: error ratio 4."""
    sig, s0, amp = 40.0, 300.0, 1e-3
    f = lambda s: amp * np.exp(-0.5 * ((s - s0) / sig) ** 2)  # noqa: E731
    fp = lambda s: -amp * (s - s0) / sig**2 * np.exp(-0.5 * ((s - s0) / sig) ** 2)  # noqa: E731
    cfl, n_coarse, errors = 0.5, 62, []
    for refine, h in enumerate((10.0, 5.0, 2.5)):
        b = build_batch([bar_case(h, cfl, "drilling.bit_bc='dirichlet'")])
        ref = Reference(b)
        tau = b.time_step_s
        s = b.grids[0].s_m
        ref.w[0] = f(s)
        ref.v[0] = -C_BAR * fp(s + C_BAR * tau / 2)  # v^{-1/2} of the exact travelling wave
        n = n_coarse * 2**refine
        for _ in range(n):
            ref.step()
        on_coarse = np.isclose(np.mod(s + 1e-9, 10.0), 0.0, atol=1e-6)
        errors.append(np.abs(ref.w[0] - f(s - C_BAR * n * tau))[on_coarse].max())
    errors = np.array(errors)
    ratios = errors[:-1] / errors[1:]
    # second order: 4.09, 4.03 observed (O(h^4) remainder at h = 10 m); +-8 % excludes first order (2) and
    # accidental exactness (large ratios)
    assert np.all((ratios > 3.7) & (ratios < 4.3)), ratios
    assert errors[-1] < 2e-3 * amp  # 1.3e-3 of the amplitude at h = 2.5 m, 40 m wide pulse


@pytest.mark.parametrize("well", [(), ("well.profile='build'", "well.kickoff_m=100")], ids=["horizontal", "build"])
@COARSE
def test_discrete_energy_conserved(well):
    """Leapfrog on M dv/dt = -K w + f conserves E^k = 1/2 v^{k-1/2} M v^{k+1/2} + 1/2 w K w - f w exactly.

    E^{k+1} - E^k = 1/2 v^{k+1/2} M (v^{k+3/2} - v^{k-1/2}) + 1/2 (w^{k+1} K w^{k+1} - w^k K w^k) - f (w^{k+1} - w^k)
    and M (v^{k+3/2} - v^{k-1/2}) = -tau K (w^{k+1} + w^k) + 2 tau f, tau v^{k+1/2} = w^{k+1} - w^k: it cancels.
    """
    c = bar_case(10.0, 0.9, "drilling.bit_bc='dirichlet'", "drilling.top_force_n=-5e4", *well, length=500.0)
    b = build_batch([c])
    ref = Reference(b)
    s = b.grids[0].s_m
    ref.w[0] = 1e-3 * np.exp(-0.5 * ((s - 200) / 30) ** 2)
    ref.w[0, -1] = 0.0  # the Dirichlet bit stays at 0: its reaction does no work
    m, ea, f = b.mass_kg, b.ea_h[:, :-1], b.r0_n  # r0: constant nodal force (step top force, T0, g^p)
    energy, scale = [], 0.0
    for _ in range(3000):
        wk, vo = ref.w.copy(), ref.v.copy()
        ref.step()
        ek = 0.5 * np.sum(m * vo * ref.v)
        ep = 0.5 * np.sum(ea * np.diff(wk, axis=1) ** 2)
        ew = -np.sum(f * wk)
        energy.append(ek + ep + ew)
        scale = max(scale, abs(ek) + ep + abs(ew))
    energy = np.array(energy)
    assert scale > 100 * abs(energy[0])  # the run exchanges much more energy than the invariant holds
    # exact up to round-off accumulated over 3000 steps (observed 2e-14)
    assert np.abs(energy - energy[0]).max() <= 1e-10 * scale


# ----------------------------------------------------------------------------- 5. single-mass stick-slip


def test_single_mass_stick_slip_period():
    """2 nodes: the top node (m = rho A h/2) on a spring k = EA/h whose far end (the Dirichlet bit) moves at V.

    The top starts on its static limit Fs = mu_s N0. Slip: z = Delta cos(wt) + (kV/w) sin(wt) (net force),
    velocity V (1 - cos wt) + (Delta w/k) sin wt, ending at theta = 2 (pi - atan(Delta w / (k V))) with
    z_end = -Delta; then stick for (Delta - z_end)/(k V) = 2 Delta/(k V).
    """
    h, tau, V, dur = 10.0, 1e-5, 1e-3, 0.1
    c = case(*NO_TOOLS, "fluid.drag_n_s_m2=0", f"drilling.rop_m_s={V}", "drilling.bit_bc='dirichlet'",
             f"well.td_m={h}", f"numerics.node_spacing_m={h}", f"numerics.time_step_s={tau}",
             f"numerics.output_interval_s={tau}", f"numerics.duration_s={dur}", "numerics.settle_s=0",
             "tools.start_s=0")
    assert tau <= max_stable_time_step_s(c) == pytest.approx(h / 5172.2, rel=1e-5)  # CFL (Eq 26)
    b = build_batch([c])
    g = b.grids[0]
    assert b.n_nodes == 2
    area = math.pi / 4 * (0.127**2 - 0.1086**2)
    m, k = b.mass_kg[0, 0], b.ea_h[0, 0]
    assert m == pytest.approx(7850 * area * h / 2, rel=1e-12)
    assert k == pytest.approx(210e9 * area / h, rel=1e-12)
    n0 = g.lateral_weight_n[0]
    fs, fk = c.friction.static * n0, c.friction.dynamic * n0
    delta, w = fs - fk, math.sqrt(k / m)
    theta = 2 * (math.pi - math.atan(delta * w / (k * V)))
    z_end = delta * math.cos(theta) + k * V / w * math.sin(theta)
    assert z_end == pytest.approx(-delta, rel=1e-9)
    t_slip = theta / w
    t_stick = (fs - fk - z_end) / (k * V)
    period = t_slip + t_stick
    assert period / tau > 500  # many steps per cycle; (w tau)^2 = 5e-5
    assert b.r0_n[0, 0] == pytest.approx(fs, rel=1e-12)  # the top node starts exactly on its static limit

    raw = run_raw(b, "taichi")
    v = raw.top_velocity_m_s[0]
    moving = v != 0.0
    starts = np.flatnonzero(moving[1:] & ~moving[:-1]) + 1
    ends = np.flatnonzero(~moving[1:] & moving[:-1]) + 1
    assert len(starts) >= 8
    periods = np.diff(starts) * tau
    # the discrete omega differs by O((w tau)^2) = 5e-5 (0.5 us per period) and each transition is resolved to
    # one step: every measured period within 2 tau of the analytic one (observed +0.5 tau)
    assert np.abs(periods - period).max() <= 2 * tau
    slips = (ends[: len(starts)] - starts[: len(ends)]) * tau
    assert np.abs(slips - t_slip).max() <= 2 * tau
    # peak slip velocity V (1 + sqrt(1 + (z0 w / kV)^2)) with z0 = Delta. The discrete break-away happens at the
    # first step past the limit, so z0 lies in [Delta, Delta + k V tau] (0.64 % here): bracket the peak by those
    # two values, with 1e-4 for the discrete omega and sampling a flat maximum
    peak = lambda z0: V * (1 + math.sqrt(1 + (z0 * w / (k * V)) ** 2))  # noqa: E731
    assert peak(delta) * (1 - 1e-4) <= v.max() <= peak(delta + k * V * tau) * (1 + 1e-4)
    assert v.min() == 0.0  # never slides back uphole


# ----------------------------------------------------------------------------- 7. force pairs

PULSE = {"sine": lambda s: s, "positive_half": lambda s: max(s, 0.0), "offset_25_75": lambda s: 0.5 + s}
"""P/P0 of each pulse shape from s = sin(phase) (spec §7), written out here so the force pairs are checked against
the spec's shapes, not the reference's own `pulse_of`."""


def test_tool_forces_are_pairs():
    rng = np.random.default_rng(7)
    cases = []
    for shape in ("sine", "positive_half", "offset_25_75"):
        for _ in range(3):
            xs = np.sort(rng.uniform(3.0, 997.0, 3))
            if np.min(np.diff(xs)) < 6.0:
                xs = np.array([100.3, 450.7, 996.0])
            cases.append(case(f"tools.pulse_shape='{shape}'", "well.td_m=1000",
                              f"tools.shaker_positions_m={[float(x) for x in xs]}",
                              f"tools.arrangement='{rng.choice(['earthworm', 'multi'])}'",
                              f"tools.frequency_hz={rng.uniform(5, 90)}", "numerics.duration_s=1.0",
                              "numerics.settle_s=0.1"))
    b = build_batch(cases)
    ref = Reference(b)
    s = np.stack([g.s_m for g in b.grids])
    d = cases[0].tools.shaker_length_m
    n_live = 0
    for t in rng.uniform(0.4, 3.0, 40):
        f = ref.tool_forces(t)
        scale = np.abs(b.sh_amp_n).max(axis=1) * 1.5  # largest possible force (offset shape: 1.5 P0)
        # sum of four interpolated terms per shaker: round-off of the amplitude only
        assert np.all(np.abs(f.sum(axis=1)) <= 1e-9 * scale)
        # the pair's moment: -F (x - d/2) + F (x + d/2) = F d, kept exactly by the linear split (continuous x)
        tl = t - b.sh_delay_s
        force = np.where(tl >= 0, b.sh_amp_n * np.array(
            [[PULSE[c.tools.pulse_shape](math.sin(2 * math.pi * c.tools.frequency_hz * x)) for x in row]
             for c, row in zip(cases, tl)]), 0.0)
        # (round-off of positions up to 1000 m times forces: 1e-9 of amplitude x length)
        assert np.all(np.abs((f * s).sum(axis=1) - force.sum(axis=1) * d) <= 1e-9 * scale * 1000.0)
        # and the pairs are not trivially zero once a pulse has arrived
        live = np.abs(force).max(axis=1) > 0
        assert np.all(np.abs(f).max(axis=1)[live] > 0)
        n_live += live.sum()
    assert n_live > 200  # most of the 9 x 40 samples had a pulse on


def test_momentum_unchanged_by_tools():
    """Frictionless, drag-free string pulled off the hole bottom: sum m v is the same with the tools on and off."""
    on = case(*FRICTIONLESS, "well.td_m=500", "drilling.rop_m_s=0", "drilling.top_force_n=2e5",
              "tools.arrangement='earthworm'", "tools.shaker_positions_m=[120.3, 251.7, 377.0]",
              "tools.start_s=0.15", "numerics.settle_s=0.05", "numerics.duration_s=0.4")
    b = build_batch([on, tools_off(on)])
    assert b.dirichlet[0] == 0  # unilateral bit: it lifts off and carries no reaction
    ref = Reference(b)
    p_scale = 0.0
    for k in range(b.n_steps):
        _, _, _, wob, _, _ = ref.step()
        assert np.all(wob == 0.0), f"bit touched the bottom at step {k}"
        p = np.sum(b.mass_kg * ref.v, axis=1)
        p_scale = max(p_scale, np.sum(np.abs(b.mass_kg * ref.v), axis=1).max())
        # the tool pairs add nothing: equal to round-off of the sum (1e-12 of sum |m v|; observed ~1e-15)
        assert abs(p[0] - p[1]) <= 1e-12 * p_scale + 1e-300
    # momentum changes only by the impulse of the pull (the horizontal g^p are round-off: 1e-9)
    assert p[1] == pytest.approx(-2e5 * b.n_steps * b.time_step_s, rel=1e-9)
    # the tools did act: the two instances' velocities differ by far more than round-off
    assert np.abs(ref.v[0] - ref.v[1]).max() > 1e-3
    # the Taichi engine conserves it the same way (final state; the bit never touched: every WOB sample 0)
    raw = run_raw(b, "taichi")
    assert np.all(raw.wob_n == 0.0)
    p_t = np.sum(b.mass_kg * raw.final_v, axis=1)
    assert abs(p_t[0] - p_t[1]) <= 1e-12 * p_scale
