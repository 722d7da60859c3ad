"""The Taichi engine against the NumPy reference, and batch invariance (instances are independent).

The batch (tests/engine_cases.py) fits one compiled engine: the kernel compiles once per friction law.
"""

from __future__ import annotations

import numpy as np
import pytest
from engine_cases import LAWS, VARIANTS, batch_for
from helpers import assert_matches_reference

from wormti.numerics.batch import build_batch
from wormti.numerics.outputs import reduce_outputs
from wormti.simulate import run_raw


@pytest.fixture(scope="module", params=LAWS)
def law_runs(request):
    b, cases = batch_for(request.param)
    return request.param, b, cases, run_raw(b, "taichi"), run_raw(b, "reference")


def test_taichi_matches_reference(law_runs):
    law, b, cases, tai, ref = law_runs
    # the batch covers what it claims: curved hole, Dirichlet bit, seed reading, staggered windows, a shaker on
    # the top node and two shakers sharing a node
    assert np.any(b.grids[3].curved) and b.dirichlet[2] == 1 and b.sign[4] == -1.0
    if law == "stick_slip":
        assert len(set(b.k_on.tolist())) > 1 and len(set(b.k_eval.tolist())) > 1
    assert b.sh_ju[6, 0] == 0 and b.sh_jl[6, 1] == b.sh_ju[6, 2]
    assert_matches_reference(tai, ref, law)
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
            full_arrays = dict(full.arrays())
            for name, x in alone.arrays():
                # instances never interact: exactly equal (one shaker slot or three changes nothing either)
                np.testing.assert_array_equal(x[0], full_arrays[name][i],
                                              err_msg=f"{law}/{engine}: instance {i} {name}")


def test_permuted_batch_permutes_results(law_runs):
    law, b, cases, tai, ref = law_runs
    # every instance, regrouped (no group keeps its lanes): the groups' node runs change but the batch keeps the
    # same set of run kinds and phases, so this runs the variant the cross-check compiled (no compile of its own)
    perm = np.array([4, 1, 6, 9, 5, 0, 8, 3, 7, 2])
    assert sorted(perm) == list(range(b.n_instances))
    out = run_raw(b.select(perm), "taichi")
    want = dict(tai.arrays())
    for name, x in out.arrays():
        np.testing.assert_array_equal(x, want[name][perm], err_msg=f"{law}: {name}")
    # and a batch built from the permuted cases (its own shaker-slot layout) gives the same
    out2 = run_raw(build_batch([cases[j] for j in perm]), "taichi")
    for name, x in out2.arrays():
        np.testing.assert_array_equal(x, want[name][perm], err_msg=f"{law}: {name}")
