"""The `[rotation]` keys of engineering.md §18 in case files: bad values refused with a one-line message naming
the key and the fix, a case without the table resolving and hashing as before, the keys round-tripping and
sweepable."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from wormti.engine.reference import Reference
from wormti.errors import InputError
from wormti.model.casefile import TYPES, case_hash, check_case_key, default_raw, load_case, resolve, resolved_toml
from wormti.model.rotation import ROCKING_AMPLITUDE_DEG, ROCKING_PERIOD_S
from wormti.numerics.batch import build_batch

BAD = {  # --set overrides -> words the message must carry (the key and what to do)
    "negative period": (('rotation.top="rocking"', "rotation.rocking_period_s=-1"),
                        ("rotation.rocking_period_s", "> 0")),
    "zero period": (('rotation.top="rocking"', "rotation.rocking_period_s=0"), ("rotation.rocking_period_s",)),
    "amplitude without rocking": (("rotation.rocking_amplitude_deg=10",),
                                  ("rotation.rocking_amplitude_deg", 'rotation.top = "rocking"')),
    "period without rocking": (('rotation.top="constant"', "rotation.rocking_period_s=5"),
                               ("rotation.rocking_period_s", "constant")),
    "negative amplitude": (('rotation.top="rocking"', "rotation.rocking_amplitude_deg=-5"),
                           ("rotation.rocking_amplitude_deg", ">= 0")),
    "rotation with seed_literal": (('rotation.top="constant"', 'friction.law="seed_literal"'),
                                   ("stick_slip", "seed_literal")),
    "motor with seed_literal": (('rotation.bit="motor"', 'friction.law="seed_literal"'), ("stick_slip",)),
    "unknown top": (('rotation.top="spin"',), ("rotation.top", "fixed, constant, rocking")),
    "unknown bit": (('rotation.bit="drill"',), ("rotation.bit", "free, motor, rotating")),
    "negative ramp": (('rotation.top="constant"', "rotation.ramp_s=-1"), ("rotation.ramp_s", ">= 0")),
    "negative start": (("rotation.start_s=-2",), ("rotation.start_s", ">= 0")),
    "negative bit torque factor": (("rotation.bit_torque_factor=-0.1",), ("rotation.bit_torque_factor",)),
    "zero bit diameter": (("rotation.bit_diameter_m=0",), ("rotation.bit_diameter_m", "> 0")),
    "unknown key": (("rotation.tob=1",), ("rotation.tob", "top")),
    "negative torsional drag": (("fluid.torsional_drag_n_m_s=-1",), ("fluid.torsional_drag_n_m_s", ">= 0")),
    "negative shear modulus": (("string.sections.0.shear_modulus_pa=-1",), ("shear_modulus_pa", "> 0")),
}


@pytest.mark.parametrize("name", BAD)
def test_a_bad_rotation_value_is_refused_in_one_line(name):
    sets, words = BAD[name]
    with pytest.raises(InputError) as err:
        load_case(None, list(sets))
    msg = str(err.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_a_case_without_rotation_resolves_and_hashes_as_before():
    """No `[rotation]` in the resolved form (so nothing new in its TOML or hash); an empty table is no table; the
    default is the axial model (nothing torsional advanced: batch.rot None)."""
    c, res = load_case(None, [])
    assert "rotation" not in res and "[rotation]" not in resolved_toml(res)
    raw = default_raw()
    raw["rotation"] = {}
    assert resolve(raw) == res and case_hash(resolve(raw)) == case_hash(res)
    assert not c.rotation.active and c.rotation.top == "fixed" and c.rotation.bit == "free"
    assert c.fluid.torsional_drag_n_m_s is None and all(s.shear_modulus_pa is None for s in c.string.sections)
    short = load_case(None, ["well.td_m=600", "tools.arrangement='none'", "tools.shaker_positions_m=[]"])[0]
    assert build_batch([short]).rot is None
    # a key given is written (and hashed), and only that one
    _, given = load_case(None, ['rotation.top="rocking"'])
    assert given["rotation"] == {"top": "rocking"} and case_hash(given) != case_hash(res)


def test_the_rotation_keys_round_trip_and_are_sweepable():
    sets = ['rotation.top="rocking"', "rotation.rocking_amplitude_deg=90", "rotation.rocking_period_s=8",
            "rotation.ramp_s=2", "rotation.start_s=0.5", 'rotation.bit="motor"', "rotation.bit_torque_factor=0.3",
            "rotation.bit_diameter_m=0.2", "fluid.torsional_drag_n_m_s=0.01", "string.sections.0.shear_modulus_pa=8e10"]
    c, res = load_case(None, sets)
    again = resolve(tomllib.loads(resolved_toml(res)))
    assert again == res and case_hash(again) == case_hash(res)
    r = c.rotation
    assert r.amplitude_rad == pytest.approx(math.pi / 2, rel=1e-15) and r.period_s == 8.0 and r.active
    assert c.string.sections[0].shear_modulus_in_use_pa == 8e10
    # defaults of a rocking top: a turn each way in ten seconds
    d = load_case(None, ['rotation.top="rocking"'])[0].rotation
    assert d.amplitude_rad == pytest.approx(math.radians(ROCKING_AMPLITUDE_DEG)) and d.period_s == ROCKING_PERIOD_S
    sec = load_case(None, [])[0].string.sections[0]
    assert sec.shear_modulus_in_use_pa == pytest.approx(sec.youngs_modulus_pa / 2.6, rel=1e-15)  # G = E / (2 (1 + 0.3))
    for key in TYPES["rotation"]:
        check_case_key(f"rotation.{key}", "sweep")  # sweepable: no CaseError
    check_case_key("fluid.torsional_drag_n_m_s", "sweep")
    with pytest.raises(InputError, match="rotation.nope"):
        check_case_key("rotation.nope", "sweep")


def test_a_time_step_beyond_the_torsional_limit_is_refused():
    """A shear modulus above E (a typo: 6e11 Pa) makes c_t = 8700 m/s > c_a = 5200 m/s; a tau within the axial
    limit (1.93 ms at h = 10 m), 1.66 times the torsional one (1.14 ms), must be refused, not blow up (today: NaN
    torque within 0.57 s; at 1.09 times the limit the wall friction's implicit damping still holds it)."""
    sets = ['drilling.initial_state="sliding"', "drilling.initial_wob_n=2e4", "tools.arrangement='none'",
            "tools.shaker_positions_m=[]", "well.td_m=500", "numerics.node_spacing_m=10", "numerics.duration_s=0.57",
            "numerics.settle_s=0.1", "tools.start_s=0.1", "numerics.time_step_s=1.9e-3",
            "numerics.output_interval_s=0.019", 'rotation.top="rocking"', "rotation.rocking_amplitude_deg=10",
            "rotation.rocking_period_s=1",
            "string.sections.0.shear_modulus_pa=6e11"]
    try:
        c = load_case(None, sets)[0]
    except InputError:
        return
    with np.errstate(all="ignore"):
        raw = Reference(build_batch([c])).run()
    assert np.all(np.isfinite(raw.rotation.surface_torque_n_m))
