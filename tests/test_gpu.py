"""CPU-vs-GPU agreement of the engine. Skipped, with the reason printed, where no CUDA GPU is present.

Runs in a subprocess: Taichi has one runtime per process and the test session holds the CPU one.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

PROBE = "import taichi as ti; ti.init(arch=ti.cuda, enable_fallback=False, log_level=ti.ERROR)"

SCRIPT = textwrap.dedent("""
    import numpy as np
    from wormti import backend
    from wormti.casefile import load_case
    from wormti.simulate import with_baselines, run_raw
    from wormti.batch import build_batch
    sets = ["numerics.duration_s=1.5", "numerics.settle_s=0.3", 'well.profile="build"', "well.kickoff_m=300",
            "well.td_m=1500", "tools.shaker_positions_m=[500, 1000, 1400]"]
    cases = [load_case(None, sets + [f"friction.static={m}"])[0] for m in (0.3, 0.35, 0.4)]
    allc, flags, _ = with_baselines(cases)
    batch = build_batch(allc, flags)
    gpu = run_raw(batch, "taichi", "cuda")
    ref = run_raw(batch, "reference")
    worst = 0.0
    for name in ("wob_n", "top_velocity_m_s", "max_velocity_m_s", "rms_velocity_m_s", "max_tension_n", "final_w"):
        a, b = getattr(gpu, name), getattr(ref, name)
        scale = np.max(np.abs(b)) or 1.0
        worst = max(worst, float(np.max(np.abs(a - b)) / scale))
    print("WORST", worst)
""")


def _cuda_available() -> tuple[bool, str]:
    r = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120)
    if r.returncode == 0:
        return True, ""
    tail = (r.stderr.strip().splitlines() or ["no output"])[-1]
    return False, tail[:160]


def test_cuda_engine_agrees_with_the_reference():
    ok, why = _cuda_available()
    if not ok:
        pytest.skip(f"no CUDA GPU here ({why}); the CPU/GPU agreement check needs one")
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    worst = float(r.stdout.split("WORST")[-1])
    # float64 on both; the GPU's sin and fused multiply-add may differ in the last ulp, and a stick/slip
    # decision that flips on such a difference would show up as a large jump: 1e-9 of each quantity's scale
    assert worst < 1e-9, worst
