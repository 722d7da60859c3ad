"""Batches of different node counts in one engine launch (`engine.run_batches`, `simulate.simulate_many`).

Each batch's groups sit at the top of the launch's node range, left-padded by inert nodes (`Engine.load_many`):
every batch's raw outputs must equal that batch run alone, bit for bit, and the NumPy reference to the engine
cross-check's tolerance. The batches (tests/engine_cases.py) fit the cross-check's engine, so the kernels compiled
there serve these tests too.
"""

from __future__ import annotations

import numpy as np
import pytest
from engine_cases import FEATURES, MIXED_BASE, cases_at, mixed_batches
from helpers import SHORT_RUN, assert_identical, assert_matches_reference

from wormti.model.casefile import load_case
from wormti.numerics.batch import build_batch
from wormti.simulate import run_raw, run_raw_many, simulate, simulate_many


# seed_literal is slow: the mixed-node-count code is law-independent, and that law's update is cross-checked
# against the reference in tests/test_engine_crosscheck.py; here it would compile two variants of its own
@pytest.fixture(scope="module", params=["stick_slip", pytest.param("seed_literal", marks=pytest.mark.slow)])
def mixed(request):
    bs = mixed_batches(request.param)
    return request.param, bs, run_raw_many(bs)


def test_mixed_launch_equals_each_batch_alone(mixed):
    law, bs, outs = mixed
    assert len({b.n_nodes for b in bs}) == len(bs)
    for i, (b, out) in enumerate(zip(bs, outs)):
        assert_identical(out, run_raw(b, "taichi"), f"{law}: batch {i} (N = {b.n_nodes})")
    # the runs are not trivial: the tools moved the strings, friction stuck part of them some of the time
    for out in outs:
        assert out.max_velocity_m_s.max() > 1e-3 and out.stuck_fraction[:, 1:].min() < 1.0


def test_mixed_launch_matches_the_reference(mixed):
    law, bs, outs = mixed
    for i, (b, out) in enumerate(zip(bs, outs)):
        assert_matches_reference(out, run_raw(b, "reference"), f"{law}: batch {i} (N = {b.n_nodes})")


def test_mixed_launch_in_another_order(mixed):
    """Batch order (so each batch's groups and top node) changes nothing; a batch of one alone with a long one."""
    law, bs, outs = mixed
    order = list(range(len(bs)))[::-1]
    for j, out in zip(order, run_raw_many([bs[j] for j in order])):
        assert_identical(out, outs[j], f"{law}: batch {j} reversed")
    if law == "stick_slip":
        one, long = bs[1].select([0]), bs[2]
        a, b = run_raw_many([one, long])
        assert_identical(a, outs[1], "one instance")
        assert_identical(b, outs[2], "five instances")


@SHORT_RUN
def test_simulate_many_equals_simulate():
    """Results of several case lists in one launch (baselines included) are those of simulating each."""
    groups = [cases_at(1000, ("earthworm",)), cases_at(600, ("build", "earthworm"))]
    many = simulate_many(groups)
    for cs, res in zip(groups, many):
        one = simulate(cs)
        for k in ("wob_mean_n", "delta_wob_n", "max_tension_n", "wob_n"):
            np.testing.assert_array_equal(np.asarray(res.data[k]), np.asarray(one.data[k]), err_msg=k)


def test_mixed_launch_refuses_different_time_steps():
    a = build_batch(cases_at(600, ("earthworm",)))
    b = build_batch([load_case(None, [*MIXED_BASE, "well.td_m=1000", *FEATURES["earthworm"](1000),
                                      "numerics.time_step_s=0.00025"])[0]])
    with pytest.raises(ValueError, match="share time step"):
        run_raw_many([a, b])


# ----------------------------------------------------------------------------- reach: one launch per search step

LATERAL = ['well.profile="build"', "well.td_m=1500", "well.kickoff_m=300", "well.build_rate_deg_per_30m=10",
           "well.landing_inc_deg=90", 'drilling.initial_state="sliding"', "drilling.initial_wob_n=5000",
           'tools.arrangement="earthworm"', "tools.shaker_above_bit_m=[150, 400]", "tools.frequency_hz=30",
           "tools.pressure_amplitude_pa=2e6", "tools.start_s=0.2", "numerics.node_spacing_m=20",
           "numerics.time_step_s=2e-3", "numerics.duration_s=3", "numerics.settle_s=1",
           "numerics.output_interval_s=0.02"]


@pytest.mark.parametrize("helical", [False, True])
def test_stacked_march_of_different_node_counts_is_each_own_march(helical):
    """`Stacked.mixed`: one sliding march of grids of different node counts, each case's top force and element
    tensions those of its own march bit for bit (helical contact included)."""
    from wormti.limits import Stacked, grids_at, with_friction

    sets = [*LATERAL, 'friction.buckling_contact="helical"'] if helical else LATERAL
    case = load_case(None, sets)[0]
    depths = [1500.0, 1515.0, 2400.0, 900.0, 2400.0]
    draws = [with_friction(case, mu) for mu in (0.2, 0.25, 0.3, 0.2, 0.35)]
    cs, gs = [], []
    for c, d in zip(draws, depths):
        c1, g1 = grids_at([c], [d], None, tools=True)
        cs.append(c1[0])
        gs.append(g1[0])
    assert len({g.n_nodes for g in gs}) == 4
    wob = np.array([5e3, 2e4, 1e3, 3e5, 8e3])
    st = Stacked.mixed(cs, gs)
    te, top = st.march(wob)
    for i in range(len(cs)):
        te1, top1 = Stacked.of([cs[i]], [gs[i]]).march(wob[i:i + 1])
        np.testing.assert_array_equal(top[i], top1[0])
        np.testing.assert_array_equal(te[te.shape[0] - te1.shape[0]:, i], te1[:, 0])


@pytest.mark.slow  # ~25 s on 2 cores; tests/test_reach.py checks one launch per step in the default suite
def test_reach_runs_each_search_step_as_one_launch():
    """Four draws of different reach: every search step is one launch, its candidates on their own grids (several
    node counts, each spacing at most the case's), and the reaches within one node spacing (20 m, the search's
    tolerance) of those of a search whose steps run as batches of one node count (spacings within 0.85-1.0 of the
    case's: 2971.4, 2210.8, 1762.7, 1456.6 m): the two put the candidates on different grids, which moves a
    window-mean WOB by up to ~1 kN and a reach by up to about one spacing (docs/reach.md, the fixed node count
    check). Measured: 2971.4, 2213.8, 1762.7, 1456.6 m."""
    from wormti.limits import ReachRequest, with_friction
    from wormti.limits.reach import reach

    case = load_case(None, LATERAL)[0]
    cases = [with_friction(case, mu) for mu in (0.15, 0.2, 0.25, 0.3)]
    res = reach(cases, ReachRequest(wob_target_n=5000.0, start_m=800, stop_m=8000), engine="reference")
    assert res.batches == len(res.steps) >= 2
    h = case.numerics.node_spacing_m
    for step in res.steps:
        (rec,) = step["batches"]
        assert rec["node_counts"] > 1 and rec["nodes"][0] < rec["nodes"][1]
        assert 0.97 * h < rec["spacing_m"][0] <= rec["spacing_m"][1] <= h + 1e-9  # D / ceil(D / h), D > 1 km
    first = res.steps[0]
    assert first["instances"] + first["batches"][0]["skipped"] == 4 * 4
    np.testing.assert_allclose(res.reach_with_tools_m, [2971.4, 2210.8, 1762.7, 1456.6], rtol=0, atol=h)
    np.testing.assert_allclose(res.reach_without_tools_m, [2826.6, 2103.4, 1677.7, 1400.3], rtol=0, atol=0.1)
    assert np.all(res.reach_with_tools_m >= res.reach_without_tools_m)
