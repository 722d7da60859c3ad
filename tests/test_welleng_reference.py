"""wormti's torque and drag against welleng 0.30.0's numbers (docs/td.md "Comparison with welleng"), no welleng needed.

The constants come from `scripts/welleng-compare.py` run with welleng 0.30.0 on 2026-12-24: survey_example's
survey interpolated every 1 m and 0.5 m (minimum curvature, `welleng.survey.interpolate_mds`), one string section
of 5 in drill pipe (0.127 m x 0.1086 m, 7850 kg/m3) with 0.1683 m tool joints, mud 1.2 SG, friction 0.25, WOB 50 kN,
torque on bit 5 kN m. wormti runs live in the "seed" contact-force reading (welleng's) on the case's 5 m grid.

Tolerances: welleng's march is first order in the station spacing (each interval's contact force from the tension
below it): halving the step halves its difference to wormti (pickup -1.1e-4 at 1 m, -5.4e-5 at 0.5 m; torque
-2.1e-4, -1.0e-4). Richardson's 2 w(0.5 m) - w(1 m) removes that; what is left (a second-order remainder and
wormti's own grid error, 2e-6 between h = 5 m and 1 m) measured <= 2e-6, pinned at 1e-5. Against the 1 m numbers
themselves wormti must lie within welleng's first-order error estimate 2 |w(1) - w(0.5)|, with 25 % margin.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from wormti.model.casefile import load_case
from wormti.model.drillstring import DrillString, Section
from wormti.model.tools import Tools
from wormti.numerics.discretise import discretise
from wormti.numerics.loadcases import RPM_TO_RAD_S, load_cases

CASE = Path(__file__).resolve().parents[1] / "sweeps" / "cases" / "survey_example.toml"
OD, ID, TJ, RHO, RHO_MUD, MU, WOB, TOB, TD = 0.127, 0.1086, 0.1683, 7850.0, 1200.0, 0.25, 50e3, 5e3, 2500.0
KEYS = ("pickup", "slackoff", "rotating", "torque rotating", "torque drilling")
# welleng 0.30.0, TorqueDrag(...).tension[mode][0] and .torque[mode][0] (N, N m)
WELLENG_1M = dict(zip(KEYS, (425716.68382708676, 192606.34740352162, 276927.4377149426, 9354.11179736102,
                             12739.098578659887)))
WELLENG_05M = dict(zip(KEYS, (425739.86745180463, 192597.799002341, 276927.426005806, 9355.083818303565,
                              12740.13668826378)))
# two sections of the same pipe, 1250 m each, tool joints on the upper or the lower one (1 m stations): welleng's
# surface torques (rotating, drilling) with its radius array in the forward order (the 0.30.0 code)
WELLENG_TJ_UPPER = (8516.907947221174, 12190.60439502812)
WELLENG_TJ_LOWER = (7895.862188017728, 11388.4556779265)


def wormti(sections, sign="seed"):
    """Hook loads and surface torques (KEYS) of `sections` (top to bottom: (length m, tool joint OD m or 0)); the
    drilling mode at v = 0 as welleng's (its axial share at 1 mm/s would be 2.5e-3, its torque effect ~1e-6)."""
    case, _ = load_case(CASE, [f'friction.normal_force_sign="{sign}"', f"drilling.initial_wob_n={WOB}",
                               f"drilling.torque_on_bit_n_m={TOB}", f"fluid.density_kg_m3={RHO_MUD}"])
    secs = [Section(od_m=OD, id_m=ID, density_kg_m3=RHO, length_m=ln, tool_joint_od_m=tj) for ln, tj in sections]
    secs[-1] = dataclasses.replace(secs[-1], length_m=None)
    case = dataclasses.replace(case, string=DrillString(sections=tuple(secs)), tools=Tools())
    grid = discretise(case)
    om = case.drilling.rpm * RPM_TO_RAD_S
    lc = load_cases(case, grid, ("pickup", "slackoff", "rotating", "drilling"), np.full(grid.n_nodes, MU),
                    motions=[(-0.3, 0.0), (0.3, 0.0), (0.0, om), (0.0, om)])
    return dict(zip(KEYS, (*lc.hook_load_n[:3], lc.surface_torque_n_m[2], lc.surface_torque_n_m[3])))


@pytest.mark.parametrize("key", KEYS)
def test_seed_reading_matches_welleng(key):
    ours = wormti([(TD, TJ)])[key]
    extrapolated = 2 * WELLENG_05M[key] - WELLENG_1M[key]
    assert ours == pytest.approx(extrapolated, rel=1e-5)
    first_order = 2 * abs(WELLENG_1M[key] - WELLENG_05M[key])
    assert abs(ours - WELLENG_1M[key]) <= 1.25 * first_order + 1e-9 * abs(ours)


def test_physical_reading_differs_where_tension_meets_a_build():
    """The default reading lifts the tensioned build off the low side: pickup 14.6 % and the rotating torque
    24.5 % under welleng's; the rotating hook load (free-hanging, no friction axially) is the same."""
    phys = wormti([(TD, TJ)], "physical")
    assert phys["pickup"] / WELLENG_1M["pickup"] - 1 == pytest.approx(-0.146, abs=0.005)
    assert phys["torque rotating"] / WELLENG_1M["torque rotating"] - 1 == pytest.approx(-0.245, abs=0.005)
    assert phys["rotating"] == pytest.approx(WELLENG_1M["rotating"], rel=1e-6)


def test_welleng_two_radius_torques_are_mirrored():
    """welleng 0.30.0 pairs the radii with the intervals in reverse order: its torque of tool joints on the upper
    half is wormti's of tool joints on the lower half, and the other way round (5e-4: 2x welleng's 1 m
    first-order torque error); wormti's own two torques differ by 7.8 % (rotating) and 7.0 % (drilling)."""
    half = TD / 2
    upper = wormti([(half, TJ), (half, 0.0)])
    lower = wormti([(half, 0.0), (half, TJ)])
    for i, key in enumerate(("torque rotating", "torque drilling")):
        assert lower[key] == pytest.approx(WELLENG_TJ_UPPER[i], rel=5e-4)
        assert upper[key] == pytest.approx(WELLENG_TJ_LOWER[i], rel=5e-4)
        assert lower[key] / upper[key] - 1 > 0.06
