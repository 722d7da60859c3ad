"""Helpers the test modules share (a plain module: no test module imports another, nor conftest): short cases at
the paper's start, and the engine-against-reference tolerance check."""

from __future__ import annotations

import tomllib
import warnings
from contextlib import contextmanager
from dataclasses import fields

import numpy as np
import pytest

from wormti.model.casefile import build_case, resolve
from wormti.numerics.outputs import BIG, RawOutputs

PAPER_START = ('drilling.initial_state="static_limit"', "drilling.initial_wob_n=0")
"""The paper's start (engineering.md §11), which the tests of the paper's set-up were written for; the built-in
default case drills ahead in steady sliding with 20 kN WOB."""


@contextmanager
def recorded_warnings():
    """`warnings.catch_warnings(record=True)` with every warning recorded ("always") -> the list of them; a plain
    Python call in a Taichi kernel stays an error inside it (pyproject.toml's filter, which "always" would override
    for a kernel first compiled here)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.filterwarnings("error", message=".*Calling non-taichi function", category=SyntaxWarning)
        yield caught


SHORT_RUN = pytest.mark.filterwarnings("ignore::wormti.numerics.outputs.UnsteadyWarning")
"""For a test whose runs end before the WOB is steady, on purpose (seconds of CI, not minutes): what it checks (an
identity, a resume, a bound, a figure measured on that same window) is a property of the window it runs, so the
"not steady" warning of a run it does not check says nothing there (a test that checks the warning records it all
the same: `recorded_warnings`)."""

COARSE = pytest.mark.filterwarnings(
    "ignore:.*not a whole number of time steps:wormti.numerics.discretise.ResolutionWarning",
    "ignore:.*nodes per wavelength:wormti.numerics.discretise.ResolutionWarning",
    "ignore:.*time steps per period:wormti.numerics.discretise.PlausibilityWarning")
"""For a test on a deliberately coarse grid or time step (a convergence series' time steps, a short lateral at
20 m and 2 ms under 30 Hz tools): it checks the scheme, not the resolution those warnings ask of a study; every
other resolution and plausibility warning (yield, friction, survey) still shows."""


NO_TOOLS = ("tools.arrangement='none'", "tools.shaker_positions_m=[]")
"""The `--set` overrides that switch the tools off."""


REACH_LATERAL = [  # a short lateral: vertical to 300 m, 10 deg/30 m to horizontal, two earthworm shakers above the bit
    'well.profile="build"', "well.td_m=1500", "well.kickoff_m=300", "well.build_rate_deg_per_30m=10",
    "well.landing_inc_deg=90", 'drilling.initial_state="sliding"', "drilling.initial_wob_n=5000",
    'tools.arrangement="earthworm"', "tools.shaker_above_bit_m=[150, 400]", "tools.frequency_hz=30",
    "tools.pressure_amplitude_pa=2e6", "tools.start_s=0.2", "numerics.node_spacing_m=20", "numerics.time_step_s=2e-3",
    "numerics.duration_s=3", "numerics.settle_s=1", "numerics.output_interval_s=0.02",
]
REACH_WOB = 5000.0
"""The WOB target of the reach tests: the lateral's own `drilling.initial_wob_n`."""


def paper_case(*sets: str):
    """The built-in default at the paper's start, full length, with extra `--set` overrides."""
    from wormti.model.casefile import load_case

    return load_case(None, [*PAPER_START, *sets])[0]


def short_case(*sets: str, base: str | None = None):
    """The built-in default (or a case file) at the paper's start, shortened for tests, with extra `--set`
    overrides (which may switch the start back to sliding)."""
    from wormti.model.casefile import load_case

    case, _ = load_case(base, [*PAPER_START, "numerics.duration_s=2", "numerics.settle_s=0.5", *sets])
    return case


def output_scale(a: np.ndarray) -> np.ndarray:
    """(B,) per-instance magnitude of an output: max |x| over all but the instance axis (sentinels ignored)."""
    a = np.where(np.abs(a) >= BIG, 0.0, np.abs(a.astype(float)))
    return a.reshape(a.shape[0], -1).max(axis=1) if a.ndim > 1 else a


def assert_matches_reference(out: RawOutputs, ref: RawOutputs, what: str = "") -> None:
    """Every raw output of a CPU kernel run against the NumPy reference's, instance by instance.

    Same float64 arithmetic in the same order (observed bit-identical on CPU). rtol 1e-9 leaves room for libm sin
    and FMA contraction (ulps) grown over a few thousand steps; atol = 1e-9 of each instance's own scale of that
    quantity, so a sample near zero (a WOB crossing, a stuck velocity) is judged against its series."""
    ra = dict(ref.arrays())
    assert dict.fromkeys(ra) == dict.fromkeys(name for name, _ in out.arrays()), what
    for name, a in out.arrays():
        r = ra[name]
        assert a.shape == r.shape, (what, name)
        atol = (1e-9 * np.maximum(output_scale(r), 1e-300)).reshape((-1,) + (1,) * (r.ndim - 1))
        bad = np.abs(a - r) > 1e-9 * np.abs(r) + atol
        assert not bad.any(), f"{what}: {name} differs in instances {np.unique(np.nonzero(bad)[0])}"


def assert_identical(a: RawOutputs, b: RawOutputs, what: str = "", rotation: bool = True) -> None:
    """Two runs' raw outputs equal bit for bit (batch invariance: instances never interact); with `rotation`
    their torsional accumulators too (both None, or equal field by field), without it those are not compared (a
    fixed-top instance of a turning batch against the axial model, which has none)."""
    for f in fields(RawOutputs):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "rotation":
            if rotation:
                assert (x is None) == (y is None), (what, f.name)
                for g in fields(x) if x is not None else ():
                    np.testing.assert_array_equal(getattr(x, g.name), getattr(y, g.name),
                                                  err_msg=f"{what}: rotation.{g.name}")
            continue
        assert x.shape == y.shape, (what, f.name)
        np.testing.assert_array_equal(x, y, err_msg=f"{what}: {f.name}")


BUILD_WELL_TOML = """[well]
profile = "build"
td_m = 2000.0
kickoff_m = 500.0
build_rate_deg_per_30m = 3.0
landing_inc_deg = 60.0
[[well.hole]]
bottom_md_m = 800.0
diameter_m = 0.2445
cased = true
friction_dynamic = 0.15
friction_static = 0.2
[[well.hole]]
diameter_m = 0.2159
"""
"""The T&D tests' well: a 2000 m build (kickoff 500 m, 3 deg/30 m to 60 deg), cased to 800 m with its own
friction, then open hole; TOML of the [well] table with its two hole sections."""


TD_TAIL_TOML = """[numerics]
node_spacing_m = 10.0
time_step_s = 5e-4
duration_s = 8.0
[drilling]
block_weight_n = 150000.0
"""
"""The T&D tests' case tail: a 10 m grid and the travelling block's weight; each test's [drilling] keys follow it."""


def case_from_toml(text: str, *edits):
    """(Case, resolved raw) of a case file's TOML `text`, each `edit(raw)` applied to the parsed tables first."""
    raw = tomllib.loads(text)
    for edit in edits:
        edit(raw)
    res = resolve(raw)
    return build_case(res), res


SHORT_CASE = """
base = "default"
[overrides]
"well.td_m" = 500.0
"tools.shaker_positions_m" = [150.0, 260.0, 400.0]
"numerics.duration_s" = 1.2
"numerics.settle_s" = 0.3
"""
"""The short case of the optimisation tests' files (a 500 m string, three shakers, 1.2 s), and of the sweep whose
layouts seed one (they must agree)."""
