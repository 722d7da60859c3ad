"""The sliding start (engineering.md §11): an exact steady translation of the discrete scheme, and a tool gain
that is continuous in the top force (the static limit's is not)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from helpers import SHORT_RUN

from wormti.engine.reference_law import friction_force
from wormti.model.casefile import load_case
from wormti.numerics.batch import build_batch
from wormti.numerics.discretise import discretise
from wormti.numerics.outputs import reduce_outputs
from wormti.numerics.statics import solve_initial_state
from wormti.simulate import run_raw, simulate

OD, ID, RHO, RHO_MUD = 0.127, 0.1086, 7850.0, 1200.0
G_S = RHO * math.pi / 4 * (OD**2 - ID**2) * 9.81 * (1 - RHO_MUD / RHO)
SHORT = ("well.td_m=600", "numerics.duration_s=1.0", "numerics.settle_s=0.2", "tools.start_s=0.1",
         "tools.arrangement='none'", "tools.shaker_positions_m=[]", "numerics.output_interval_s=0.0005")
PROFILES = {"straight": ("well.profile='horizontal'",),
            "curved": ("well.profile='build'", "well.kickoff_m=100", "well.build_rate_deg_per_30m=6")}


def test_sliding_hook_load_closed_form():
    # horizontal string: every node carries mu_d g_s h of friction and c h ROP of drag uphole, the bit WOB_0
    c, _ = load_case(None, ['drilling.initial_state="sliding"', "drilling.initial_wob_n=2e4", "fluid.drag_n_s_m2=50"])
    st = solve_initial_state(discretise(c), c)
    expect = -2e4 - c.friction.dynamic * G_S * c.length_m - 50.0 * c.length_m * c.drilling.rop_m_s
    assert st.hook_load_n == pytest.approx(expect, rel=1e-10)  # a sum of 601 terms: round-off only


@pytest.mark.parametrize("law", ["stick_slip", "seed_literal"])
def test_sliding_state_is_a_steady_translation(law):
    """Tools off: v = ROP at every node and WOB = WOB_0 at every step, straight and curved hole, both bit
    conditions, with and without WOB_0 (the reference; the kernels equal it bit for bit, test_engine_crosscheck)."""
    cases = [load_case(None, [*SHORT, *prof, f"drilling.bit_bc='{bc}'", f"drilling.initial_wob_n={w}",
                              f"friction.law='{law}'", 'drilling.initial_state="sliding"'])[0]
             for prof in PROFILES.values() for bc in ("unilateral", "dirichlet") for w in (0.0, 2e4)]
    b = build_batch(cases)
    assert np.all(b.v0_m_s == 1e-3) and np.any(b.grids[-1].curved)
    raw = run_raw(b, "reference")
    # round-off: each step recomputes v = (q - mu_d N) / d with |q| ~ 1e3 N, i.e. ~1e-13 relative, and the
    # deviations stay bounded (a damped system); 1e-9 leaves four orders of headroom over the 2000 steps
    assert np.abs(raw.final_v / 1e-3 - 1.0).max() < 1e-9
    assert np.abs(raw.max_velocity_m_s / 1e-3 - 1.0).max() < 1e-9
    assert raw.stuck_fraction.max() == 0.0  # no node ever at rest
    # every output sample of the WOB at WOB_0: 1e-12 of the string's force scale (~|hook load| + WOB_0)
    scale = np.abs(b.hook_load_n) + b.initial_wob_n + np.array([g.gravity_n.sum() for g in b.grids])
    err = np.abs(raw.wob_n - b.initial_wob_n[:, None]).max(axis=1)
    assert np.all(err <= 1e-12 * scale), err / scale
    # the hole bottom moved ROP t and the string with it, unchanged in shape
    np.testing.assert_allclose(raw.final_w, 1e-3 * 1.0, rtol=1e-9)
    # effective friction (§12) with the tools off while sliding: mu_d at every node and for the string; each step
    # adds mu_d N_k to a sum of N_k, so the ratio is mu_d to the sums' round-off (~1e-16 per step, 1600 steps)
    red = reduce_outputs(raw, np.arange(b.n_instances))
    ef = red["effective_friction"]
    assert np.array_equal(np.isnan(ef), raw.sum_normal_n == 0)  # undefined only without contact (vertical hole)
    np.testing.assert_allclose(ef[np.isfinite(ef)], 0.25, rtol=1e-12)
    np.testing.assert_allclose(red["effective_friction_string"], 0.25, rtol=1e-12)


@SHORT_RUN
def test_sliding_gain_is_continuous_in_the_top_force():
    """3 earthworm shakers, 4 MPa, 24 Hz, horizontal 3000 m, WOB_0 = 20 kN (the default case), top force moved
    by +-300 N: the gain stays at the +17.7 kN an independent implementation measured (§11). The static limit's
    tools-off baseline jumps from 0 to ~80 kN with 300 N more push (the knife edge)."""
    gains = {}
    for proto, extra in (("sliding", ()), ("static_limit", ("drilling.initial_wob_n=0",))):
        c = load_case(None, [f"drilling.initial_state='{proto}'", *extra, "numerics.duration_s=20"])[0]
        hook = build_batch([c]).hook_load_n[0]
        cs = [replace(c, drilling=replace(c.drilling, top_force_n=float(hook + d))) for d in (-300.0, 0.0, 300.0)]
        r = simulate(cs)
        gains[proto] = r["delta_wob_n"][:3], r["baseline_wob_mean_n"][:3]
    d, base = gains["sliding"]
    assert d[1] == pytest.approx(17.7e3, abs=0.1e3)
    assert np.abs(d - d[1]).max() < 0.01 * d[1]  # 300 N of surface load moves the gain by < 1 %
    np.testing.assert_allclose(base - base[1], [300.0, 0.0, -300.0], atol=5.0)  # the baseline follows the load
    _, base_sl = gains["static_limit"]
    assert base_sl[1] == 0.0 and base_sl[0] > 50e3  # hung up at the boundary; 300 N more push frees it


@pytest.mark.parametrize("ratio", [0.0, 0.3, 0.7, 1.0, 1.5])
def test_effective_friction_of_an_imposed_oscillation_is_the_arcsin_law(ratio):
    """A body sliding at v0 + V sin(wt) (§12): the friction the update applies (stick_slip: +-mu_d N along the
    motion) averages to mu_d N (2/pi) arcsin(v0/V) for V >= v0, mu_d N for V < v0."""
    mu_d, n_force, v = 0.25, 1000.0, 0.01
    v0 = ratio * v
    steps = 200_000  # one period; a sign change falls between samples: error O(1/steps)
    t = (np.arange(steps) + 0.5) / steps
    v_new = v0 + v * np.sin(2 * np.pi * t)
    q = np.where(v_new > 0, 1.0, -1.0) * 2 * n_force  # any Q the motion would break away with
    ff = friction_force(q, v_new, n_force, 0.35, mu_d, v_new, 0)
    eff = ff.sum() / (n_force * steps)
    expect = mu_d * (2 / np.pi) * np.arcsin(min(v0 / v, 1.0))
    assert eff == pytest.approx(expect, abs=2 * mu_d / steps)
