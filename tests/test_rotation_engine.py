"""Rotation in the dynamics on the Taichi engine (engineering.md §18): `RotationKernel._advance_rot` against the NumPy
reference (`reference_rotation.py`), batch invariance, output chunks, what a turning batch compiles, and the launch
rules (a turning batch is launched alone). The physics is tested on the reference (tests/test_rotation.py).

One turning batch (tests/engine_cases.py `rotation_batch`: 9 instances of 81 nodes, 1200 steps) serves the module:
its staggered windows make it run both accumulator phases, the two `_advance_rot` variants every other turning run
here reuses (each a cold compile of ~10-15 s on 2 cores), so the module compiles nothing else but the axial variant
of its fixed-top instance alone (and, in the `slow` fresh-process count, one `_advance_rot` variant).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from engine_cases import ROT_VARIANTS, rotation_batch, rotation_case

from wormti.engine import engine as kernels
from wormti.engine.layout import M_EVAL, M_MIXED, SAMPLES_PER_CHUNK
from wormti.numerics.batch import build_batch
from wormti.numerics.rotation import BIT_CODES, TOP_CODES
from wormti.simulate import run_raw

TESTS = Path(__file__).resolve().parent
NAMES = list(ROT_VARIANTS)
FIXED = NAMES.index("fixed")


@pytest.fixture(scope="module")
def runs():
    b, cases = rotation_batch()
    return b, cases, run_raw(b, "taichi"), run_raw(b, "reference")


def assert_same(out, want, what="", axial_only=False):
    """Every raw output of `out` equals `want`'s bit for bit (`RawOutputs.arrays()`: the torsional ones too, unless
    `axial_only`)."""
    got, exp = dict(out.arrays()), dict(want.arrays())
    if axial_only:
        got = {n: a for n, a in got.items() if not n.startswith("rotation.")}
        exp = {n: a for n, a in exp.items() if not n.startswith("rotation.")}
    assert list(got) == list(exp), what
    for name, a in got.items():
        np.testing.assert_array_equal(a, exp[name], err_msg=f"{what}: {name}")


def codes(table, names):
    return [float(table[n]) for n in names]


# ----------------------------------------------------------------------------- 1. the engine is the reference


def test_the_engine_equals_the_reference_bit_for_bit(runs):
    b, cases, tai, ref = runs
    # the batch covers what it claims: every top mode, every bit mode, curved hole, helical contact, a Dirichlet
    # bit, per-hole friction, the steady rotating slide, staggered windows (both phases of the kernel)
    rb = b.rot
    assert rb.top_code.tolist() == codes(TOP_CODES, ["fixed", "constant", "constant", "rocking", "rocking", "fixed",
                                                     "rocking", "constant", "rocking"])
    assert rb.bit_code.tolist() == codes(BIT_CODES, ["free"] * 4 + ["rotating", "motor"] + ["free"] * 3)
    i = NAMES.index
    assert np.any(b.grids[i("rocking_rotating_build")].curved) and not np.any(b.grids[i("rocking_tools")].curved)
    assert b.helical_per_n2[i("helical_rocking")].max() > 0 and b.dirichlet[i("dirichlet_constant")] == 1
    hole_mu = b.mu_d[i("holes_rocking")]
    assert hole_mu[0] == 0.15 and hole_mu[-1] != 0.15  # cased to 400 m with its own friction, then open hole
    assert rb.omega0_rad_s[i("steady")] > 0 and np.ptp(rb.twist0_rad[i("steady")]) > 0  # turning from t = 0
    assert rb.start_s[i("ramped")] > 0 and rb.ramp_s[i("ramped")] > 0
    assert len(set(b.k_eval.tolist())) > 1  # the steps before the last window run masked per lane (M_MIXED)
    names = [n for n, _ in tai.arrays()]
    assert sum(n.startswith("rotation.") for n in names) == 11 and names == [n for n, _ in ref.arrays()]
    assert_same(tai, ref, "engine vs reference")
    # the run is not trivial: nodes stick and slip, the top drives turn the string, part of the string is in helical
    # contact (each of its nodes the whole window)
    assert ref.stuck_fraction[:, 1:].max() > 0.3 and ref.stuck_fraction[i("rocking_tools"), 1:].max() > 0
    turning = np.arange(b.n_instances) != FIXED
    assert np.all(np.abs(ref.rotation.bit_rotation_rad[turning]).max(axis=1) > 1e-3)
    assert np.all(ref.rotation.surface_torque_n_m[FIXED] == 0.0) and np.all(ref.rotation.top_rotation_rad[FIXED] == 0)
    steps = ref.helical_steps[i("helical_rocking")]
    assert steps.max() == ref.n_eval[i("helical_rocking")] and steps.min() == 0


# ----------------------------------------------------------------------------- 2. batch invariance


def test_an_instance_alone_equals_it_in_the_turning_batch(runs):
    """Alone (a batch of one: its own window, one phase) as in the batch; the fixed-top instance in a batch of its own
    has no rotation (batch.rot None: the axial kernel) and gives the turning batch's axial outputs bit for bit."""
    b, cases, tai, _ = runs
    for i, name in enumerate(NAMES):
        want = tai.select([i])
        assert_same(run_raw(b.select([i]), "taichi"), want, f"{name}: sub-batch")  # a turning batch of one
        own = build_batch([cases[i]])
        assert (own.rot is None) == (name == "fixed")
        assert_same(run_raw(own, "taichi"), want, f"{name}: batch of its own", axial_only=name == "fixed")


def test_the_fixed_top_instance_is_the_axial_model(runs):
    """The fixed-top, free-bit instance of the turning batch and the same case in an axial-only batch (no turning
    instance: batch.rot None, the axial kernel) with two other axial cases: every axial output bit for bit."""
    b, cases, tai, _ = runs
    axial = build_batch([rotation_case("fixed", "tools.frequency_hz=40"), cases[FIXED],
                         rotation_case("fixed", "drilling.initial_wob_n=5e4", "friction.dynamic=0.2")])
    assert axial.rot is None
    assert_same(run_raw(axial, "taichi").select([1]), tai.select([FIXED]), "fixed top", axial_only=True)


def test_a_permuted_batch_permutes_the_results(runs):
    b, cases, tai, _ = runs
    perm = np.array([4, 7, 0, 8, 2, 6, 1, 5, 3])  # every group's lanes change
    assert sorted(perm) == list(range(b.n_instances))
    assert_same(run_raw(b.select(perm), "taichi"), tai.select(perm), "selected")
    assert_same(run_raw(build_batch([cases[j] for j in perm]), "taichi"), tai.select(perm), "rebuilt")


# ----------------------------------------------------------------------------- 3. output chunks


def test_the_run_spans_chunks_and_a_chunking_of_its_own_gives_the_same(runs, monkeypatch):
    """The batch's 1200 samples take five launches (SAMPLES_PER_CHUNK each); the tools start and both windows open
    inside one. Launched in chunks of other, uneven lengths (a boundary inside each phase, one at the window's first
    step) the run is the same bit for bit, the torsional series across every boundary included."""
    b, cases, tai, _ = runs
    every = b.output_every
    assert every == 1 and b.n_samples - 1 > 4 * SAMPLES_PER_CHUNK
    chunk = SAMPLES_PER_CHUNK * every
    for k in (*b.k_on.tolist(), *b.k_eval.tolist()):
        assert k % chunk != 0
    eng = kernels.engine_for(b.n_instances, b.n_nodes, b.n_shakers)
    cuts = sorted({0, 1, 97, 256, 300, 399, 400, 401, 549, 550, 800, 1055, 1199, b.n_steps})
    assert set(b.k_eval.tolist()) <= set(cuts) and np.all(np.diff(cuts) <= SAMPLES_PER_CHUNK)
    monkeypatch.setattr(eng, "chunks", lambda k0, n: list(zip(cuts[:-1], np.diff(cuts).tolist())))
    assert_same(eng.run(b), tai, "uneven chunks")


def test_samples_every_third_step_across_chunks_equal_the_reference():
    """A sample every 3 steps: 768 steps per launch, the second one partial, and the window opening inside it (step
    900) with no launch boundary there (the host moves the window's sets mid-launch)."""
    sub = ["steady", "ramped", "rocking_tools", "motor_fixed_top", "dirichlet_constant"]
    b, _ = rotation_batch("numerics.output_interval_s=3e-3", "numerics.settle_s=0.8")
    b = b.select([NAMES.index(n) for n in sub])
    assert b.output_every == 3 and b.n_steps == 1200 and set(b.k_eval.tolist()) == {900}
    assert SAMPLES_PER_CHUNK * 3 < b.n_steps < 2 * SAMPLES_PER_CHUNK * 3 and 900 > SAMPLES_PER_CHUNK * 3
    out, ref = run_raw(b, "taichi"), run_raw(b, "reference")
    assert_same(out, ref, "every 3 steps")
    assert np.ptp(ref.rotation.bit_rotation_rad[:, 255:258]) > 0  # the series moves across the first boundary


# ----------------------------------------------------------------------------- 4. what a turning batch compiles


def launched_variants(monkeypatch, batch):
    """(kernel, templates) of every kernel launch a run of `batch` makes (`Engine._compiled` precedes each one: what
    a fresh process compiles)."""
    seen = []
    orig = kernels.Engine._compiled

    def spy(self, kernel, templates, bodies, launch_empty):
        seen.append((kernel, templates))
        return orig(self, kernel, templates, bodies, launch_empty)

    with monkeypatch.context() as m:
        m.setattr(kernels.Engine, "_compiled", spy)
        run_raw(batch, "taichi")
    return set(seen)


def test_a_turning_batch_launches_one_rotation_variant_per_phase_and_no_axial_kernel(runs, monkeypatch):
    b, cases, _, _ = runs
    assert launched_variants(monkeypatch, b) == {("_advance_rot", (M_MIXED,)), ("_advance_rot", (M_EVAL,))}
    one_window = b.select([i for i in range(b.n_instances) if b.k_eval[i] == b.k_eval[0]])
    assert launched_variants(monkeypatch, one_window) == {("_advance_rot", (M_EVAL,))}
    axial = launched_variants(monkeypatch, build_batch([cases[FIXED]]))  # no turning instance
    assert axial and {k for k, _ in axial} == {"_advance"}


PROBE = """
import json, sys
sys.path.insert(0, {tests!r})
from engine_cases import ROT_VARIANTS, rotation_batch, rotation_case
from wormti.engine.engine import Engine
from wormti.simulate import run_raw

def compiled():
    kernels = {{n: getattr(Engine, n) for n in dir(Engine) if hasattr(getattr(Engine, n, None), "_primal")}}
    return {{n: [[repr(a) for a in key] for key in f._primal.mapper.mapping] for n, f in kernels.items()}}

b, _ = rotation_batch()
names = list(ROT_VARIANTS)
run_raw(b.select([names.index("steady"), names.index("rocking_tools"), names.index("fixed")]), "taichi")
print(json.dumps(compiled()))
"""


@pytest.mark.slow  # a cold compile of its own in the fresh process (~20 s on 2 cores); the launch spy above is cheap
def test_a_fresh_process_compiles_one_rotation_variant_and_no_axial_one():
    """In a fresh process (the suite's has compiled much else), a turning batch with one window compiles one
    `_advance_rot` variant (M_EVAL, the CPU's sine and block size) and neither axial kernel. (The axial default run
    compiles no `_advance_rot`: tests/test_compiled.py.)"""
    r = subprocess.run([sys.executable, "-c", PROBE.format(tests=str(TESTS))], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert [key[-3:] for key in got["_advance_rot"]] == [[repr(M_EVAL), "False", "False"]]
    assert got["_advance"] == [] and got["_advance_block"] == []


# ----------------------------------------------------------------------------- 6. launch rules


def test_a_turning_batch_among_others_in_one_run_batches_call_is_launched_alone(runs):
    b, cases, tai, _ = runs
    first, second = b.select([1, 3, 5]), b.select([7, 8])
    axial = build_batch([cases[FIXED]])
    outs = kernels.run_batches([first, axial, second])
    assert_same(outs[0], tai.select([1, 3, 5]), "first turning batch")
    assert_same(outs[1], tai.select([FIXED]), "axial batch", axial_only=True)
    assert outs[1].rotation is None
    assert_same(outs[2], tai.select([7, 8]), "second turning batch")


def test_load_many_refuses_two_turning_batches(runs):
    b, cases, _, _ = runs
    eng = kernels.engine_for(b.n_instances, b.n_nodes, b.n_shakers)
    with pytest.raises(ValueError, match="turning batch .* launched alone"):
        eng.load_many([b.select([1, 2]), b.select([3, 4])])
    with pytest.raises(ValueError, match="turning batch .* launched alone"):
        eng.load_many([b.select([1]), build_batch([cases[FIXED]])])
    assert_same(eng.run(b.select([2])), runs[2].select([2]), "after the refusal")
