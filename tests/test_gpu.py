"""The GPU kernel (one thread block per instance, `Engine._advance_block`) against the NumPy reference.

Each GPU arch runs in a subprocess (Taichi has one runtime per process; the test session holds the CPU
one) and is skipped, with the reason printed, where it is not present:
- vulkan: any Vulkan device with float64 shaders, Mesa's lavapipe on a plain CPU included
  (`apt install mesa-vulkan-drivers`): it checks the kernel's threads, shared memory and barriers;
- cuda: an NVIDIA GPU (the CPU/GPU agreement check: the CPU engine equals the reference bit for
  bit, tests/test_engine_crosscheck.py).
The float64 sine the Vulkan path needs (GLSL's Sin is 32-bit only) is checked on the CPU here.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent

PROBE = textwrap.dedent("""
    import taichi as ti
    ti.init(arch=ti.{arch}, enable_fallback=False, default_fp=ti.f64, log_level=ti.ERROR)
    x = ti.field(ti.f64, shape=2)
    @ti.kernel
    def k():
        x[0] = ti.sqrt(x[1] + 2.0)  # float64 arithmetic must compile on the device
    k()
    assert abs(x[0] - 2.0 ** 0.5) < 1e-15
""")

# the engine cross-check's batch (one instance per feature, both laws; helical contact and the helical fraction
# included), run on the GPU kernel with the default block shape and, for stick_slip, with several nodes per
# thread; then the batch reversed
SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    from dataclasses import fields
    from wormti.engine import backend
    from wormti.engine import engine as kernels
    from wormti.simulate import run_raw
    from engine_cases import VARIANTS, batch_for
    arch = {arch!r}
    backend.init(arch)
    tools_off = list(VARIANTS).index("no_tools_push")
    report = {{"device": backend.device_name(), "checks": []}}
    for law, shapes in (("stick_slip", (None, 64)), ("seed_literal", (None,))):
        b, _ = batch_for(law)
        ref = run_raw(b, "reference")
        eng = kernels.engine_for(b.n_instances, b.n_nodes, b.n_shakers)
        for bt in shapes:
            eng.block_threads = bt
            gpu = run_raw(b, "taichi", arch)
            worst, exact = 0.0, True
            helical = bool(np.array_equal(gpu.helical_steps, ref.helical_steps))
            for f in fields(gpu):
                a, r = getattr(gpu, f.name), getattr(ref, f.name)
                if not isinstance(a, np.ndarray) or a.dtype.kind != "f":
                    continue
                scale = np.max(np.abs(r[np.abs(r) < 1e299]), initial=0.0) or 1.0
                worst = max(worst, float(np.max(np.abs(a - r)) / scale))
                exact = exact and bool(np.array_equal(a[tools_off], r[tools_off]))
            report["checks"].append({{"law": law, "block": list(kernels.block_shape(b.n_nodes, bt)),
                                      "worst": worst, "tools_off_identical": exact,
                                      "helical_steps_identical": helical}})
        eng.block_threads = None  # `gpu` came from the last shape: equality below also spans block shapes
        perm = np.arange(b.n_instances)[::-1]
        flipped = run_raw(b.select(perm), "taichi", arch)
        alone = run_raw(b.select([2]), "taichi", arch)  # instance 2 in a batch of one
        arrays = [f.name for f in fields(gpu) if isinstance(getattr(gpu, f.name), np.ndarray)
                  and getattr(gpu, f.name).ndim]
        report["checks"].append({{"law": law, "permutation_identical": all(
            np.array_equal(getattr(flipped, n), np.asarray(getattr(gpu, n))[perm]) for n in arrays),
            "alone_identical": all(np.array_equal(getattr(alone, n)[0], getattr(gpu, n)[2]) for n in arrays)}})
    # batches of different node counts in one launch (tests/test_mixed_nodes.py): each as its batch alone
    from wormti.simulate import run_raw_many
    from engine_cases import mixed_batches
    bs = mixed_batches("stick_slip")
    many = run_raw_many(bs, "taichi", arch)
    report["checks"].append({{"mixed_identical": all(
        np.array_equal(getattr(m, f.name), getattr(run_raw(x, "taichi", arch), f.name))
        for m, x in zip(many, bs) for f in fields(m))}})
    # `wormti run` end to end on this arch (results file, provenance), against the reference's summary
    import tempfile
    from click.testing import CliRunner
    from wormti.model.casefile import load_case
    from wormti.io.results import open_results
    from wormti.simulate import simulate
    from wormti_cli.main import cli
    from engine_cases import BASE
    sets = [*BASE, *VARIANTS["earthworm"]]
    with tempfile.TemporaryDirectory() as tmp:
        args = ["run", "--arch", arch, "--no-plot", "--json", "-o", tmp + "/run.h5"]
        out = CliRunner().invoke(cli, [*args, *[a for s in sets for a in ("--set", s)]])
        assert out.exit_code == 0, out.output
        back = open_results(tmp + "/run.h5")
        ref = simulate(load_case(None, sets)[0], engine="reference")
        report["run"] = {{"arch": back.attrs["arch"], "delta": max(
            abs(float(back[k][0]) - float(ref[k][0])) / max(abs(float(ref[k][0])), 1.0)
            for k in ("wob_mean_n", "delta_wob_n", "wob_std_n"))}}
    print("REPORT" + json.dumps(report))
""")


def _available(arch: str, tmp: Path) -> tuple[bool, str]:
    probe = tmp / f"probe_{arch}.py"  # Taichi reads a kernel's source: a file, not `python -c`
    probe.write_text(PROBE.format(arch=arch))
    try:
        r = subprocess.run([sys.executable, str(probe)], capture_output=True, text=True, timeout=180)
    except subprocess.TimeoutExpired:
        return False, "the probe timed out"
    if r.returncode == 0:
        return True, ""
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()] or ["no output"]
    return False, lines[-1][:160]


WHY = {"vulkan": "no Vulkan device with float64 shaders ({why}); `apt install mesa-vulkan-drivers` gives one "
                 "on the CPU (lavapipe)",
       "cuda": "no CUDA GPU here ({why}); the CPU/GPU agreement check needs one"}


# lavapipe compiles the GPU kernel's shaders on one core: several minutes since the kernel holds 34 node slots, so
# the Vulkan run is `slow` (pytest -m slow); on a CUDA machine the check runs by default (scripts/gpu-check.sh)
@pytest.mark.parametrize("arch", [pytest.param("vulkan", marks=pytest.mark.slow), "cuda"])
def test_gpu_kernel_agrees_with_the_reference(arch, tmp_path):
    ok, why = _available(arch, tmp_path)
    if not ok:
        pytest.skip(WHY[arch].format(why=why))
    r = subprocess.run([sys.executable, "-c", SCRIPT.format(tests=str(TESTS), arch=arch)], capture_output=True,
                       text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads(r.stdout.split("REPORT")[-1])
    print(json.dumps(report, indent=1))
    assert report["run"]["arch"] == arch and report["run"]["delta"] < 1e-9, report["run"]
    for check in report["checks"]:
        if "worst" in check:
            # float64 on both. The pulse's sine differs from NumPy's in the last ulp on ~3 % of phases (the
            # Vulkan polynomial, CUDA's libdevice), and Taichi's CUDA backend marks kernels unsafe-fp-math, so
            # multiply-adds fuse even with fast_math off. Such differences grow to ~1e-11 of each output's
            # scale over this batch's run: measured 6e-12 on lavapipe, and perturbing every node's inv_d, ea_h
            # or c_minus by one ulp in the reference moves its outputs by at most 7e-12. A stick/slip decision
            # flipped by one would jump by ~1e-3; a wrong kernel by O(1). 1e-9 lies between, with margin.
            assert check["worst"] < 1e-9, check
            # the window's helical step counts (engineering.md §14): a count one off would be 6e-4 of its scale
            assert check["helical_steps_identical"], check
            if "llvmpipe" in report["device"]:
                # lavapipe neither fuses nor reorders, and the tools-off instance uses no sine: the kernel does
                # the reference's arithmetic in its order, bit for bit
                assert check["tools_off_identical"], check
        elif "mixed_identical" in check:  # node counts mixed in one launch: each batch as alone
            assert check["mixed_identical"], check
        else:  # blocks are independent: batch invariance
            assert check["permutation_identical"] and check["alone_identical"], check


# the turning batch of tests/test_rotation_engine.py (every top and bit mode, helical contact, a Dirichlet bit,
# per-hole friction, both accumulator phases) on the arch, against the reference, per output and instance
ROTATION_SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    from wormti.engine import backend
    from wormti.simulate import run_raw
    from engine_cases import ROT_VARIANTS, rotation_batch
    arch = {arch!r}
    backend.init(arch)
    b, _ = rotation_batch()
    ref = dict(run_raw(b, "reference").arrays())
    report = {{"device": backend.device_name(), "names": list(ROT_VARIANTS), "worst": {{}}, "identical": {{}}}}
    got = dict(run_raw(b, "taichi", arch).arrays())
    for name, a in got.items():
        r = ref[name]
        report["identical"][name] = [bool(np.array_equal(a[i], r[i])) for i in range(b.n_instances)]
        if a.dtype.kind == "f":
            scale = np.max(np.abs(r[np.abs(r) < 1e299]), initial=0.0) or 1.0
            report["worst"][name] = float(np.max(np.where(np.abs(r) < 1e299, np.abs(a - r), 0.0)) / scale)
    # three nodes per thread (32 threads for 81 nodes; the bit's node on thread 16), against the reference too
    from wormti.engine.engine import engine_for
    eng = engine_for(b.n_instances, b.n_nodes, b.n_shakers)
    eng.block_threads = 32
    npt3 = dict(run_raw(b, "taichi", arch).arrays())
    eng.block_threads = None
    report["worst_npt3"] = max(float(np.max(np.where(np.abs(ref[k]) < 1e299, np.abs(a - ref[k]), 0.0))
                                     / (np.max(np.abs(ref[k][np.abs(ref[k]) < 1e299]), initial=0.0) or 1.0))
                               for k, a in npt3.items() if a.dtype.kind == "f")
    # blocks are independent: a permuted batch permutes the outputs, an instance alone is itself in the batch
    perm = np.array([4, 0, 8, 2, 6, 1, 7, 3, 5])
    permuted = dict(run_raw(b.select(perm), "taichi", arch).arrays())
    alone = dict(run_raw(b.select([6]), "taichi", arch).arrays())
    report["permutation_identical"] = all(np.array_equal(permuted[k], a[perm]) for k, a in got.items())
    report["alone_identical"] = all(np.array_equal(alone[k][0], a[6]) for k, a in got.items())
    print("REPORT" + json.dumps(report))
""")


class DispatchRefused(AssertionError):
    """The rotation kernel's launch refused by the device (`Dispatch error : RhiResult(not_supported)`)."""


@pytest.mark.parametrize("arch", [pytest.param("vulkan", marks=pytest.mark.slow), "cuda"])
def test_rotation_kernel_on_a_gpu_arch_agrees_with_the_reference(arch, tmp_path):
    """The turning kernel's GPU shape (gpu_rotation.py: a thread block per instance, groups of different instances)
    against the reference. cuda: never run yet (no GPU lent to a session so far); scripts/gpu-check.sh selects it."""
    ok, why = _available(arch, tmp_path)
    if not ok:
        pytest.skip(WHY[arch].format(why=why))
    r = subprocess.run([sys.executable, "-c", ROTATION_SCRIPT.format(tests=str(TESTS), arch=arch)],
                       capture_output=True, text=True, timeout=1800)
    if r.returncode != 0 and "Dispatch error : RhiResult(not_supported)" in r.stderr:
        raise DispatchRefused(r.stderr[-600:])
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads(r.stdout.split("REPORT")[-1])
    print(json.dumps(report, indent=1))
    # The CPU engine equals the reference bit for bit (tests/test_rotation_engine.py), so this is the CPU/Vulkan
    # agreement. The axial Vulkan test's tolerance, for its reason: the Vulkan path's float64 sine (`sin_f64`, in the
    # tools' pulse and the rocking top's rotation) differs from the C library's in the last ulp on ~3 % of phases;
    # grown over the run such differences stay near 1e-11 of each output's scale, a stick/slip decision flipped by
    # one would jump by ~1e-3, a wrong kernel by O(1).
    bad = {name: w for name, w in report["worst"].items() if not w < 1e-9}
    assert not bad, bad
    assert report["permutation_identical"] and report["alone_identical"]  # batch invariance, bit for bit
    assert report["worst_npt3"] < 1e-9  # three nodes per thread, the same tolerance for the same reason
    # the window's counts exactly (a count one off would be 1e-3 of its scale)
    for name in ("helical_steps", "n_late", "n_on", "n_eval"):
        assert all(report["identical"][name]), name
    if "llvmpipe" in report["device"]:
        # lavapipe neither fuses nor reorders, and the steady rotating slide (tools off, constant top) takes no
        # sine: the kernel does the reference's arithmetic in its order, bit for bit
        steady = report["names"].index("steady")
        assert all(ident[steady] for ident in report["identical"].values()), report["identical"]


def test_float64_sine_of_the_vulkan_path_is_within_one_ulp():
    """`sin_f64` (fdlibm's reduction and kernels) against the C library's sine, on the CPU backend."""
    from wormti.engine import backend
    from wormti.engine.physics import sin_f64

    ti = backend.taichi()
    rng = np.random.default_rng(5)
    # phases 2 pi f t of the pulses: up to ~1e6 rad (30 Hz for an hour), and the quadrant boundaries
    x = np.concatenate([np.linspace(0.0, 10.0, 20001), rng.uniform(0, 2e5, 20000), rng.uniform(0, 1e6, 20000),
                        np.arange(1, 4000) * (np.pi / 2), np.arange(1, 4000) * (np.pi / 2) + 1e-9])
    xf, yf = ti.field(ti.f64, x.size), ti.field(ti.f64, x.size)
    xf.from_numpy(x)

    @ti.kernel
    def evaluate():
        for i in xf:
            yf[i] = sin_f64(xf[i])

    evaluate()
    y, s = yf.to_numpy(), np.sin(x)
    big = np.abs(s) > 1e-290  # np.spacing of tinier values is flushed to zero under Taichi's FTZ
    ulps = np.abs(y - s)[big] / np.spacing(np.abs(s[big]))
    assert ulps.max() <= 1.0  # fdlibm's bound: error < 1 ulp, so at most one ulp from the rounded value
    assert np.max(np.abs(y - s)[~big], initial=0.0) < 1e-300
    assert np.mean(y == s) > 0.95  # and mostly the same double (measured 97 %)


def test_block_shape_covers_the_nodes_in_whole_warps():
    from wormti.engine.layout import block_shape

    for N in (8, 41, 201, 601, 841, 1024, 1025, 3001, 6001):
        for cap in (None, 32, 100, 256, 512, 1000, 1024):
            T, npt = block_shape(N, cap)
            limit = (cap or 512) // 32 * 32
            assert T % 32 == 0 and 32 <= T <= limit, (N, cap, T)
            assert T * npt >= N and npt == -(-N // limit), (N, cap, T, npt)  # fewest nodes per thread
            assert T - 32 < -(-N // npt), (N, cap, T, npt)  # no idle warp
    with pytest.raises(ValueError, match="block threads"):
        block_shape(841, 2048)


def test_bench_batch_repeats_its_distinct_instances():
    from wormti.studies.bench import DISTINCT, bench_batch

    small = bench_batch(3, 41, 10)
    big = bench_batch(DISTINCT + 5, 41, 10)
    assert big.n_instances == DISTINCT + 5
    np.testing.assert_array_equal(big.mu_s[DISTINCT:], big.mu_s[:5])
    np.testing.assert_array_equal(big.sh_amp_n[DISTINCT:], big.sh_amp_n[:5])
    assert small.n_instances == 3
