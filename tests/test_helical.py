"""Helical buckling contact (engineering.md §14, `friction.buckling_contact = "helical"`) and the window's helical
fraction: the statics march against Mitchell's closed form, lockup, the unchanged "none" march, the initial states
kept to round-off by the kernels, and the CPU kernel against the reference."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from engine_cases import BASE, VARIANTS
from helpers import NO_TOOLS, assert_matches_reference

from wormti.model.casefile import load_case
from wormti.numerics.batch import build_batch
from wormti.numerics.buckling import buckling_limits
from wormti.numerics.discretise import discretise
from wormti.numerics.loadcases import load_cases
from wormti.numerics.outputs import reduce_outputs
from wormti.numerics.statics import (
    HelicalContact,
    LockupError,
    helical_contact,
    locked_up,
    lockup_md_m,
    march,
    solve_initial_state,
)
from wormti.simulate import run_raw

HELICAL = "friction.buckling_contact='helical'"


def horizontal(td_m: float, h: float = 5.0, *extra: str):
    c, _ = load_case(None, ["well.profile='horizontal'", f"well.td_m={td_m}", *NO_TOOLS,
                            f"numerics.node_spacing_m={h}", f"numerics.time_step_s={h * 5e-5}", *extra])
    return c, discretise(c)


def mitchell(case, grid):
    """(w, a = r / (4 E I)) of a one-section horizontal string: dF/ds = mu (w + a F^2) where helical."""
    lim = buckling_limits(case, grid)
    return float(lim.weight_n_m[0]), float(lim.clearance_m[0] / (4 * lim.ei_n_m2[0]))


def test_march_follows_mitchells_closed_form_to_second_order():
    """Horizontal, slack-off with mu = 0.3 and 300 kN on the bit (above F_h ~ 223 kN, so helical everywhere):
    F(s) = sqrt(w/a) tan(mu sqrt(a w) s + atan(F0 sqrt(a/w))), s from the bit, 1000 m up to F ~ 2.5 MN."""
    mu, f0, errors = 0.3, 3e5, []
    hs = (2.5, 1.25, 0.625)
    for h in hs:
        c, g = horizontal(1000.0, h, HELICAL)
        hel = helical_contact(c, g)
        assert np.all(hel.critical_n < f0)
        w, a = mitchell(c, g)
        _, top = march(g, np.full((1, g.n_nodes), mu), np.array([f0]), 1.0, None, hel)
        exact = math.sqrt(w / a) * math.tan(mu * math.sqrt(a * w) * c.length_m + math.atan(f0 * math.sqrt(a / w)))
        errors.append(abs(-top[0] - exact) / exact)
    # the node tension is the mean of its two elements (a midpoint rule): second order, the error quarters per
    # halving (measured 1.9e-6, 5.5e-7, 1.5e-7: observed orders 1.8, 1.9; coarser grids are pre-asymptotic)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 1.6) & (orders < 2.3)), (errors, orders)
    assert errors[-1] < 3e-7, errors


def test_lockup_is_detected_near_the_closed_form_blow_up():
    """400 kN on the bit of a 3000 m horizontal string: Mitchell's F(s) blows up ~891 m above the bit; the march
    returns -inf from there up instead of looping, and every caller can tell."""
    mu, f0, h = 0.25, 4e5, 5.0
    c, g = horizontal(3000.0, h, HELICAL, "drilling.initial_state='sliding'", f"drilling.initial_wob_n={f0}",
                      f"friction.dynamic={mu}", "fluid.drag_n_s_m2=0")
    hel = helical_contact(c, g)
    w, a = mitchell(c, g)
    blow_up_md = c.length_m - (math.pi / 2 - math.atan(f0 * math.sqrt(a / w))) / (mu * math.sqrt(a * w))
    te, top = march(g, np.full((2, g.n_nodes), mu), np.array([f0, 2e4]), 1.0, None, hel)
    assert locked_up(top).tolist() == [True, False] and top[0] == -np.inf and np.isfinite(top[1])
    at = lockup_md_m(g, te)
    # the discrete march locks up where its per-node fixed point loses its root, mu r cell F / (4 E I) -> 1: within
    # a cell and a half below the continuous blow-up (measured 3.7 m at h = 5 m, 2.5 m at h = 2.5 m)
    assert 0.0 < at[0] - blow_up_md < 1.5 * h and np.isnan(at[1])
    mid = 0.5 * (g.s_m[:-1] + g.s_m[1:])  # the elements' centres
    assert np.all(np.isneginf(te[0, mid <= at[0]])) and np.all(np.isfinite(te[0, mid > at[0]]))
    with pytest.raises(LockupError, match="locks up"):  # an InputError: the CLI reports it in one line
        solve_initial_state(g, c)
    lc = load_cases(c, g, ["pickup", "slackoff", "rotating", "sliding"], np.full(g.n_nodes, mu))
    assert lc.locked_up.tolist() == [False, False, False, True]
    assert lc.hook_load_n[3] == -np.inf
    # without the helical contact the same push is finite (linear friction)
    c0 = replace(c, friction=replace(c.friction, buckling_contact="none"))
    assert np.isfinite(solve_initial_state(g, c0).hook_load_n)


@pytest.mark.parametrize("profile", [("well.profile='horizontal'",),
                                     ("well.profile='build'", "well.kickoff_m=200", "well.build_rate_deg_per_30m=6")])
def test_none_and_never_helical_leave_the_march_bit_for_bit(profile):
    c, _ = load_case(None, [*profile, "well.td_m=1000", *NO_TOOLS])
    g = discretise(c)
    assert helical_contact(c, g) is None  # the default: "none"
    mu = np.stack([np.full(g.n_nodes, m) for m in (0.3, -0.3, 0.0, 0.25)])
    wob = np.array([0.0, 0.0, 0.0, 5e4])
    te0, top0 = march(g, mu, wob)
    lim = buckling_limits(c, g)
    # helical contact that never switches on (limits out of reach, or a zero coefficient) changes no value: the
    # fixed point of a straight cell is its first iterate, and 0 * T^2 adds an exact zero
    for hel in (HelicalContact(np.full(g.n_nodes, 1e12), lim.helical_contact_per_n2),
                HelicalContact(lim.helical_critical_n, np.zeros(g.n_nodes))):
        te, top = march(g, mu, wob, helical=hel)
        np.testing.assert_array_equal(te, te0)
        np.testing.assert_array_equal(top, top0)
    b = build_batch([c])
    assert np.all(b.helical_per_n2 == 0.0) and np.all(b.helical_critical_n == lim.helical_critical_n)


# a horizontal 1000 m string pushed with 200 kN on the bit: its upper 600-700 m is compressed beyond F_h (~223 kN)
PUSHED = ("well.profile='horizontal'", "well.td_m=1000", *NO_TOOLS, "numerics.duration_s=0.5",
          "numerics.settle_s=0.1", "tools.start_s=0.1", "numerics.output_interval_s=0.0005", HELICAL,
          "drilling.initial_wob_n=2e5")


@pytest.mark.parametrize("engine", ["taichi", "reference"])
def test_initial_states_with_helical_contact_hold_to_round_off(engine):
    """Tools off: the static limit stays at rest and the sliding state in steady translation (§11) with part of
    the string helically buckled; the helical fraction is 1 there and 0 below F_h."""
    # the static limit with a hole bottom that does not move (rop 0), the sliding state at the default ROP
    cases = [load_case(None, [*PUSHED, "drilling.initial_state='static_limit'", "drilling.rop_m_s=0"])[0],
             load_case(None, [*PUSHED, "drilling.initial_state='sliding'"])[0]]
    b = build_batch(cases)
    for st, fh in zip(b.statics, b.helical_critical_n):
        hel = -st.node_tension_n >= fh
        assert 0.3 < hel.mean() < 0.9  # part of the string helical, part not
    raw = run_raw(b, engine)
    # static limit: nothing moves (stuck exactly, as in test_dynamics: the march's contact force is the kernels' to
    # round-off and the stick test has a 1e-9 tolerance); the WOB is the residual of an exact balance of ~5e5 N
    assert raw.stuck_fraction[0].min() == 1.0 and np.all(raw.final_v[0] == 0.0) and np.all(raw.final_w[0] == 0.0)
    np.testing.assert_allclose(raw.wob_n[0], 2e5, rtol=0, atol=1e-9 * (abs(b.hook_load_n[0]) + 2e5))
    # sliding: v = ROP at every node, WOB = WOB_0; round-off as in test_sliding (~1e-13 relative per step, bounded)
    assert np.abs(raw.final_v[1] / 1e-3 - 1.0).max() < 1e-9 and raw.stuck_fraction[1].max() == 0.0
    scale = abs(b.hook_load_n[1]) + 2e5
    assert np.abs(raw.wob_n[1] - 2e5).max() <= 1e-12 * scale
    red = reduce_outputs(raw, np.arange(2))
    for i, st in enumerate(b.statics):
        f, fh = -st.node_tension_n, b.helical_critical_n[i]
        # a node held away from F_h (by more than the run's round-off) is helical at every step or at none
        far = np.abs(f - fh) > 1e-6 * fh
        np.testing.assert_array_equal(red["helical_fraction"][i][far], (f >= fh)[far].astype(float))
    # the helical contact is in the contact force the run applies: sliding friction is still mu_d N (§12)
    np.testing.assert_allclose(red["effective_friction"][1], cases[1].friction.dynamic, rtol=1e-12)
    assert np.all(raw.sum_normal_n[1] > raw.n_eval[1] * np.abs(b.lat[1]) * (1 - 1e-12))


def test_helical_contact_raises_the_hook_load_push():
    """The same pushed string, helical contact on against off: more friction, a larger push at the top."""
    on = solve_initial_state(discretise(c := load_case(None, [*PUSHED, "drilling.initial_state='sliding'"])[0]), c)
    c0 = replace(c, friction=replace(c.friction, buckling_contact="none"))
    off = solve_initial_state(discretise(c0), c0)
    assert on.hook_load_n < off.hook_load_n - 1e3
    assert np.all(on.normal_force_n >= off.normal_force_n)


def test_kernel_matches_reference_with_helical_contact_in_curved_hole():
    """The cross-check's helical instance (tools on) with its build's F_h replaced (the curvature puts the real one
    out of reach), so the helical contact also acts in curved hole, next to a "none" instance in the same SIMD group
    (which then runs the general body too): the CPU kernel against the reference at the cross-check's tolerance,
    the counts exactly."""
    c = load_case(None, [*BASE, *VARIANTS["helical_build_tools"]])[0]
    c0 = replace(c, friction=replace(c.friction, buckling_contact="none"))
    b = build_batch([c, c0])
    curved = np.stack([g.curved for g in b.grids])
    # curved nodes: F_h at the initial compression on every other node (the tools take them in and out of helical
    # buckling) and at half of it on the others (helical throughout); independent of numerics.buckling's forms
    f0 = np.maximum(-b.tn0_n, 1.0)
    alt = (np.arange(b.n_nodes) % 2 == 0)[None, :]
    b.helical_critical_n = np.where(curved, np.where(alt, 1.0, 0.5) * f0, b.helical_critical_n)
    assert np.all(-b.tn0_n[0][curved[0]] > 1e4)  # the build is in compression (a pushed string)
    tai, ref = run_raw(b, "taichi"), run_raw(b, "reference")
    assert_matches_reference(tai, ref, "helical contact in curved hole")  # the cross-check's tolerance
    np.testing.assert_array_equal(tai.helical_steps, ref.helical_steps)
    frac = reduce_outputs(tai, np.arange(2))["helical_fraction"]
    assert np.any(curved[0] & (frac[0] > 0) & (frac[0] < 1)) and np.any(curved[0] & (frac[0] == 1))
    # the helical contact acted: the curved nodes' contact force exceeds the "none" instance's
    assert np.all(tai.sum_normal_n[0][curved[0]] >= tai.sum_normal_n[1][curved[0]])
    assert np.any(tai.sum_normal_n[0][curved[0]] > 1.01 * tai.sum_normal_n[1][curved[0]])


def test_kernel_threshold_is_the_references_helical_test():
    """The kernels test `record <= threshold` (layout.helical_threshold) in place of the reference's -T >= F_h, with
    T = tn0 + 0.5 ds inside (as rounded) and T itself at the ends: the same answer for every double, so the counts
    agree exactly. Checked at the threshold, one ulp either side and on random records around it."""
    from wormti.engine.layout import helical_threshold

    rng = np.random.default_rng(7)
    tn0 = rng.normal(0.0, 3e5, (40, 60)) * rng.choice([1e-6, 1.0, 1e3], (40, 60))
    fh = np.abs(rng.normal(2e5, 1e5, (40, 60)))
    thr = helical_threshold(tn0, fh)
    t0, f, d = tn0[:, 1:-1], fh[:, 1:-1], thr[:, 1:-1]
    for ds in (d, np.nextafter(d, np.inf), np.nextafter(d, -np.inf), d * (1 + rng.normal(0, 1e-12, d.shape)),
               2 * (-f - t0) + rng.normal(0, 1.0, d.shape)):
        np.testing.assert_array_equal(ds <= d, -(t0 + 0.5 * ds) >= f)
    assert np.all(-(t0 + 0.5 * d) >= f) and not np.any(-(t0 + 0.5 * np.nextafter(d, np.inf)) >= f)
    np.testing.assert_array_equal(thr[:, [0, -1]], -fh[:, [0, -1]])  # the ends record T: -T >= F_h is T <= -F_h
    # no limit (a string filling the hole): never helical, and finite for the kernels
    assert helical_threshold(tn0[:1], np.full((1, 60), np.inf)).max() < -1e298
