"""Plausibility warnings (engineering.md §15): one line each, never an error."""

from __future__ import annotations

import pytest
from helpers import recorded_warnings, short_case

from wormti.model.casefile import CaseError, load_case
from wormti.numerics.batch import build_batch
from wormti.numerics.discretise import PlausibilityWarning, discretise, yield_force_per_node_n
from wormti.simulate import simulate
from wormti.units import PSI_TO_PA


def _plausibility(fn):
    with recorded_warnings() as caught:
        out = fn()
    return out, [str(w.message) for w in caught if issubclass(w.category, PlausibilityWarning)]


def test_friction_above_one_and_a_coarse_pulse_warn_once_each():
    c = short_case("friction.static=3", "friction.dynamic=2", "tools.frequency_hz=200")
    _, msgs = _plausibility(lambda: build_batch([c, c]))
    assert len(msgs) == 2  # once per batch, not per instance
    assert any("friction coefficients above 1" in m for m in msgs)
    # 1 / (200 Hz x 5e-4 s) = 10 steps per period
    assert any("10.0 time steps per period" in m and "2.5e-04" in m.replace("0.00025", "2.5e-04") for m in msgs)
    _, msgs = _plausibility(lambda: build_batch([short_case()]))
    assert msgs == []  # the paper's case is plausible


def test_a_survey_far_past_td_warns(tmp_path):
    csv = tmp_path / "s.csv"
    csv.write_text("md_m,inc_deg,azi_deg\n0,0,0\n500,30,0\n1000,60,0\n")
    toml = tmp_path / "c.toml"
    toml.write_text(f'[well]\nprofile = "survey"\nsurvey_csv = "{csv}"\ntd_m = 800.0\n[tools]\narrangement = "none"\n'
                    "shaker_positions_m = []\n")
    _, msgs = _plausibility(lambda: build_batch([load_case(toml)[0]]))
    assert len(msgs) == 1 and "runs to 1000 m" in msgs[0]


def test_yield_per_node_and_the_warning_beyond_it():
    c = short_case()
    y = yield_force_per_node_n(c, discretise(c))
    # G-105 pipe body of the 127 x 108.6 mm pipe: 105 ksi x A
    assert y[0] == pytest.approx(105e3 * PSI_TO_PA * c.string.sections[0].area_m2, rel=1e-12)
    ok, msgs = _plausibility(lambda: simulate(c))
    assert msgs == []
    # a 1e12 Pa pulse: tensions of ~1e7 kN
    _, msgs = _plausibility(lambda: simulate(short_case("tools.pressure_amplitude_pa=1e12", "numerics.duration_s=1",
                                                        "numerics.settle_s=0.2")))
    assert len(msgs) == 1 and msgs[0].startswith("1 of 2 instance(s) load the pipe beyond its body yield")
    with pytest.raises(CaseError, match="grade"):
        load_case(None, ["string.sections.0.grade='Z-1'"])
