"""The Taichi engine against the NumPy reference, and batch invariance (instances are independent).

Every batch here has <= 8 instances, <= 256 nodes and <= 4 shakers, so one compiled engine serves them all
(the kernel compiles once per friction law).
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from wormti.model.casefile import load_case
from wormti.numerics.batch import build_batch
from wormti.numerics.outputs import BIG, RawOutputs, reduce_outputs
from wormti.simulate import run_raw

BASE = ('drilling.initial_state="static_limit"', "drilling.initial_wob_n=0",  # the paper's start unless set
        "well.td_m=1000", "numerics.duration_s=1.0", "numerics.settle_s=0.2", "tools.start_s=0.1",
        "numerics.output_interval_s=0.0015")  # every 3 steps: 667 samples, 3 engine chunks, a partial last one
# one instance per feature; all share N = 201 nodes, tau, duration and output interval
VARIANTS = {
    "earthworm": ("tools.shaker_positions_m=[250.0, 500.0, 750.0]",),
    "multi_lowfric_60hz": ("tools.arrangement='multi'", "tools.shaker_positions_m=[300.0, 610.3, 880.0]",
                           "friction.static=0.2", "friction.dynamic=0.15", "tools.frequency_hz=60"),
    "single_dirichlet": ("tools.arrangement='single'", "tools.shaker_positions_m=[707.7]",
                         "tools.pressure_amplitude_pa=1e6", "drilling.bit_bc='dirichlet'", "drilling.rop_m_s=0.01"),
    "build_offset_wob0": ("well.profile='build'", "well.kickoff_m=200", "tools.pulse_shape='offset_25_75'",
                          "tools.shaker_positions_m=[400.0, 702.5, 997.5]", "drilling.initial_wob_n=2e4"),
    "build_seed_halfsine_push": ("well.profile='build'", "well.kickoff_m=100", "friction.normal_force_sign='seed'",
                                 "tools.pulse_shape='positive_half'", "tools.shaker_positions_m=[600.0, 900.0]",
                                 "drilling.top_force_n=-1e5", "fluid.drag_n_s_m2=20"),
    "no_tools_push": ("tools.arrangement='none'", "tools.shaker_positions_m=[]", "drilling.top_force_n=-3e5"),
    # a later generator and a longer settle: instances enter the on / evaluation windows at different steps;
    # a shaker on the top node, two sharing a node (centres exactly one shaker length apart)
    "late_start_earthworm": ("tools.shaker_positions_m=[2.5, 500.0, 505.0]", "tools.start_s=0.3",
                             "numerics.settle_s=0.35", "tools.frequency_hz=11", "drilling.rop_m_s=0.002"),
    # the sliding start (engineering.md §11): every node moving at the ROP from t = 0, curved and straight hole
    "sliding_build_wob0": ("drilling.initial_state='sliding'", "drilling.initial_wob_n=2e4", "well.profile='build'",
                           "well.kickoff_m=200", "tools.shaker_positions_m=[400.0, 702.5, 997.5]"),
    "sliding_dirichlet_single": ("drilling.initial_state='sliding'", "drilling.bit_bc='dirichlet'",
                                 "tools.arrangement='single'", "tools.shaker_positions_m=[807.7]"),
    # helical contact (engineering.md §14) with the tools on: 220 kN on the bit of a build-and-hold string, the
    # compression near the horizontal part's F_h (~223 kN), so nodes go in and out of helical buckling; its group
    # runs every node through the general body, the other lanes of that group included (batch invariance below)
    "helical_build_tools": ("drilling.initial_state='sliding'", "drilling.initial_wob_n=2.2e5", "well.profile='build'",
                            "well.kickoff_m=200", "well.build_rate_deg_per_30m=6",
                            "tools.shaker_positions_m=[400.0, 702.5, 997.5]", "friction.buckling_contact='helical'"),
}
LAWS = ("stick_slip", "seed_literal")


# Each (law, accumulator phase) pair is a separately compiled kernel variant (~20-30 s cold on 2 cores).
# stick_slip covers all four phases (off, on, eval, mixed windows); seed_literal runs with one shared window
# (settle 0: off and eval only), the window code being law-independent.
LAW_SETS = {"stick_slip": (), "seed_literal": ("tools.start_s=0.1", "numerics.settle_s=0")}


def batch_for(law):
    cases = [load_case(None, [*BASE, *v, f"friction.law='{law}'", *LAW_SETS[law]])[0] for v in VARIANTS.values()]
    return build_batch(cases), cases


@pytest.fixture(scope="module", params=LAWS)
def law_runs(request):
    b, cases = batch_for(request.param)
    return request.param, b, cases, run_raw(b, "taichi"), run_raw(b, "reference")


def _scale(a: np.ndarray) -> np.ndarray:
    """Per-instance magnitude of an output: max |x| over all but the instance axis (sentinels ignored)."""
    a = np.where(np.abs(a) >= BIG, 0.0, np.abs(a.astype(float)))
    return a.reshape(a.shape[0], -1).max(axis=1) if a.ndim > 1 else a


def test_taichi_matches_reference(law_runs):
    law, b, cases, tai, ref = law_runs
    # the batch covers what it claims: curved hole, Dirichlet bit, seed reading, staggered windows, a shaker on
    # the top node and two shakers sharing a node
    assert np.any(b.grids[3].curved) and b.dirichlet[2] == 1 and b.sign[4] == -1.0
    if law == "stick_slip":
        assert len(set(b.k_on.tolist())) > 1 and len(set(b.k_eval.tolist())) > 1
    assert b.sh_ju[6, 0] == 0 and b.sh_jl[6, 1] == b.sh_ju[6, 2]
    for f in fields(RawOutputs):
        a, r = getattr(tai, f.name), getattr(ref, f.name)
        assert a.shape == r.shape, f.name
        # Same float64 arithmetic in the same order (observed bit-identical on CPU). rtol 1e-9 leaves room for
        # libm sin and FMA contraction (ulps) grown over 2000 steps; atol = 1e-9 of each instance's own scale of
        # that quantity, so a sample near zero (a WOB crossing, a stuck velocity) is judged against its series
        atol = 1e-9 * np.maximum(_scale(r), 1e-300)
        atol = atol.reshape((-1,) + (1,) * (r.ndim - 1))
        bad = np.abs(a - r) > 1e-9 * np.abs(r) + atol
        assert not bad.any(), f"{law}: {f.name} differs in instances {np.unique(np.nonzero(bad)[0])}"
    # the runs are not trivial: the tools moved the string and friction stuck part of it some of the time
    assert np.all(ref.max_velocity_m_s.max(axis=1) > 1e-3)
    assert ref.stuck_fraction[:, 1:].min() < 1.0


def test_helical_fraction_of_the_kernel_is_the_references(law_runs):
    """The window's helical fraction (engineering.md §14): the kernel's count is the reference's exactly; 1 on nodes
    whose window maximum tension stays at or beyond -F_h, 0 where the window minimum stays above it, in between
    only where the window's range straddles it."""
    law, b, cases, tai, ref = law_runs
    i = list(VARIANTS).index("helical_build_tools")
    assert b.helical_per_n2[i].min() > 0 and np.all(np.delete(b.helical_per_n2, i, axis=0) == 0.0)
    np.testing.assert_array_equal(tai.helical_steps, ref.helical_steps)
    frac = reduce_outputs(tai, np.arange(b.n_instances))["helical_fraction"]
    fh = b.helical_critical_n
    always = -tai.max_tension_eval_n >= fh
    never = -tai.min_tension_eval_n < fh
    assert np.all(frac[always] == 1.0) and np.all(frac[never] == 0.0)
    between = ~always & ~never
    assert np.all((frac[between] > 0) & (frac[between] < 1))
    # the helical instance covers all three (in straight hole: the build's curvature raises its F_h out of reach;
    # tests/test_helical.py lowers it to run the helical contact in curved hole)
    assert always[i].any() and never[i].any() and between[i].any()


def test_stick_slip_and_seed_literal_differ():
    """The two laws are different physics (guards against the template switch being ignored)."""
    b, _ = batch_for("stick_slip")
    bs, _ = batch_for("seed_literal")
    a, s = run_raw(b.select([0]), "reference"), run_raw(bs.select([0]), "reference")
    assert abs(a.wob_sum[0] - s.wob_sum[0]) > 1e-3 * abs(a.wob_sum[0])


# ----------------------------------------------------------------------------- 9. batch invariance


@pytest.mark.parametrize("engine", ["taichi", "reference"])
def test_instance_alone_equals_instance_in_batch(engine, law_runs):
    law, b, cases, tai, ref = law_runs
    if law != "stick_slip" and engine == "taichi":
        pytest.skip("lanes and windows are law-independent code; saves compiling another seed_literal variant")
    full = tai if engine == "taichi" else ref
    # every instance on the engine (alone: lane 0 of its own group; in the batch: lanes 0-3 of two groups);
    # two on the slower reference
    for i in (range(b.n_instances) if engine == "taichi" else (1, 4)):
        for alone_batch in (b.select([i]), build_batch([cases[i]])):  # sub-batch, and a batch of its own
            alone = run_raw(alone_batch, engine)
            for f in fields(RawOutputs):
                # instances never interact: exactly equal (one shaker slot or three changes nothing either)
                np.testing.assert_array_equal(getattr(alone, f.name)[0], getattr(full, f.name)[i],
                                              err_msg=f"{law}/{engine}: instance {i} {f.name}")


def test_permuted_batch_permutes_results(law_runs):
    law, b, cases, tai, ref = law_runs
    perm = np.array([4, 1, 6, 5, 0, 3, 2])
    out = run_raw(b.select(perm), "taichi")
    for f in fields(RawOutputs):
        np.testing.assert_array_equal(getattr(out, f.name), getattr(tai, f.name)[perm], err_msg=f"{law}: {f.name}")
    # and a batch built from the permuted cases (its own shaker-slot layout) gives the same
    out2 = run_raw(build_batch([cases[j] for j in perm]), "taichi")
    for f in fields(RawOutputs):
        np.testing.assert_array_equal(getattr(out2, f.name), getattr(tai, f.name)[perm], err_msg=f"{law}: {f.name}")
