"""wormti's torque and drag against welleng 0.30.0's (docs/td.md "Comparison with welleng").

The well is sweeps/cases/survey_example.toml's survey; the string one section of 5 in drill pipe (0.127 m by
0.1086 m, steel 7850 kg/m3) with 6 5/8 in tool joints (0.1683 m), in 1200 kg/m3 mud, friction 0.25 everywhere,
50 kN WOB and 5 kN m torque on bit. Both codes: the hook loads (pickup, slackoff, rotating off bottom) and the
surface torque (rotating off bottom, drilling); wormti in its "seed" contact-force reading (welleng's) and its
own "physical" one. welleng marches over survey stations, so it is run on the six stations and on a survey
interpolated (minimum curvature) every 1 m and 0.5 m; wormti on node spacings 5 and 1 m.

Then welleng's two-radius bug: its torque march zips the reversed intervals with the forward `radius` array
(`TorqueDrag.get_forces_and_torsion`), so a string of two contact radii takes them mirrored in depth. Two
strings of the same pipe, one with tool joints on the upper half, one on the lower half: welleng's torques swap,
wormti's do not, and welleng with `self.radius[::-1]` in that zip agrees with wormti.

welleng is no dependency of wormti: run it from the repository root with a venv of its own and wormti (and the
project venv's packages) on the path:
    python3 -m venv /tmp/wlvenv && /tmp/wlvenv/bin/pip install welleng==0.30.0
    PYTHONPATH=.:$(echo .venv/lib/python3*/site-packages) /tmp/wlvenv/bin/python scripts/welleng-compare.py
"""

from __future__ import annotations

import dataclasses
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import welleng as we
from welleng import torque_drag as wtd
from welleng.architecture import BHA, WellBore

from wormti.model.casefile import load_case
from wormti.model.drillstring import DrillString, Section
from wormti.model.tools import Tools
from wormti.numerics.discretise import discretise
from wormti.numerics.loadcases import RPM_TO_RAD_S, load_cases
from wormti.units import G_M_S2

warnings.filterwarnings("ignore", message="azimuths are GRID-referenced")  # no projection: grid = true
ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "sweeps" / "cases" / "survey_example.toml"
OD, ID, TJ, RHO, RHO_MUD = 0.127, 0.1086, 0.1683, 7850.0, 1200.0
HOLE, MU, WOB, TOB = 0.2159, 0.25, 50e3, 5e3
TD = 2500.0
MODES = ("pickup", "slackoff", "rotating", "drilling")


def survey_stations():
    """(md m, inc deg, azi deg) of the case's survey CSV."""
    rows = [ln.split(",") for ln in CASE.with_name("survey_example.csv").read_text().splitlines()
            if ln and not ln.startswith("#") and not ln.startswith("md")]
    return np.array(rows, dtype=float).T


def welleng_run(sections, step=None, fix=False):
    """welleng's hook loads (N) and surface torques (N m); `sections` top to bottom as (length, tool joint OD or
    0); `step` interpolates the survey every `step` m; `fix` reverses the radius array in the torque march."""
    md, inc, azi = survey_stations()
    header = we.survey.SurveyHeader(azi_reference="grid", deg=True)
    survey = we.survey.Survey(md=md, inc=inc, azi=azi, header=header, deg=True)
    if step:
        survey = we.survey.interpolate_mds(survey, np.arange(step, TD, step))
        survey = we.survey.Survey(md=survey.md, inc=survey.inc_rad, azi=survey.azi_grid_rad, header=survey.header,
                                  deg=False)
    wellbore = WellBore("hole", top=0.0, bottom=TD, method="top_down")
    wellbore.add_section(id=HOLE, coeff_friction_sliding=MU, bottom=TD)
    string = BHA("string", top=0.0, bottom=TD)  # bottom up: the deepest section first
    unit_weight = RHO * math.pi / 4 * (OD**2 - ID**2) * G_M_S2  # N/m in air; welleng buoys it by (rs - rf)/rs
    for length, tj in reversed(sections):
        string.add_section(length=length, od=OD, id=ID, tooljoint_od=tj or None, unit_weight=unit_weight,
                           density=RHO / 1000.0, name=f"tj {tj}")
    if fix:
        saved = wtd.TorqueDrag.get_forces_and_torsion

        def fixed(self, *a, **k):
            self.radius = self.radius[::-1]
            try:
                return saved(self, *a, **k)
            finally:
                self.radius = self.radius[::-1]

        wtd.TorqueDrag.get_forces_and_torsion = fixed
    try:
        td = wtd.TorqueDrag(survey, wellbore, string, fluid_density=RHO_MUD / 1000.0, wob=WOB, tob=TOB)
    finally:
        if fix:
            wtd.TorqueDrag.get_forces_and_torsion = saved
    return ({m: td.tension[m][0] for m in ("pickup", "slackoff", "rotating")},
            {"rotating": td.torque["rotating"][0], "drilling": td.torque["drilling"][0]})


def wormti_run(sections, sign, h=5.0):
    """wormti's hook loads (N) and surface torques (N m) of the same string (drilling at v = 0, as welleng)."""
    case, _ = load_case(CASE, [f'friction.normal_force_sign="{sign}"', f"numerics.node_spacing_m={h}",
                               "numerics.time_step_s=1e-4", f"drilling.initial_wob_n={WOB}",
                               f"drilling.torque_on_bit_n_m={TOB}", f"fluid.density_kg_m3={RHO_MUD}"])
    secs = [Section(od_m=OD, id_m=ID, density_kg_m3=RHO, length_m=ln, tool_joint_od_m=tj) for ln, tj in sections]
    secs[-1] = dataclasses.replace(secs[-1], length_m=None)
    case = dataclasses.replace(case, string=DrillString(sections=tuple(secs)), tools=Tools())
    grid = discretise(case)
    om = case.drilling.rpm * RPM_TO_RAD_S
    lc = load_cases(case, grid, MODES, np.full(grid.n_nodes, MU), motions=[(-0.3, 0.0), (0.3, 0.0), (0.0, om),
                                                                           (0.0, om)])
    return ({m: lc.hook_load_n[i] for i, m in enumerate(MODES[:3])},
            {"rotating": lc.surface_torque_n_m[2], "drilling": lc.surface_torque_n_m[3]})


def main() -> int:
    print(f"welleng {we.__version__}; survey_example, 5 in DP with 6 5/8 in tool joints, mu {MU}, mud {RHO_MUD:g} "
          f"kg/m3, WOB {WOB / 1e3:g} kN, TOB {TOB / 1e3:g} kN m")
    one = [(TD, TJ)]
    runs = {"welleng stations": welleng_run(one), "welleng 1 m": welleng_run(one, step=1.0),
            "welleng 0.5 m": welleng_run(one, step=0.5)}
    # welleng's march is first order in the station spacing (each interval's contact force from the tension at
    # its bottom): Richardson's 2 w(0.5) - w(1) takes out the first-order error
    runs["welleng extrapolated"] = tuple({m: 2 * b[m] - a[m] for m in a}
                                         for a, b in zip(runs["welleng 1 m"], runs["welleng 0.5 m"]))
    for h in (5.0, 1.0):
        runs[f"wormti seed h={h:g}"] = wormti_run(one, "seed", h)
    runs["wormti physical h=5"] = wormti_run(one, "physical", 5.0)
    print(f"{'run':22s} {'PU kN':>9s} {'SO kN':>9s} {'ROT kN':>9s} {'Q rot kN m':>11s} {'Q drill kN m':>12s}")
    for name, (hook, q) in runs.items():
        print(f"{name:22s} " + " ".join(f"{hook[m] / 1e3:9.3f}" for m in ("pickup", "slackoff", "rotating"))
              + f" {q['rotating'] / 1e3:11.4f} {q['drilling'] / 1e3:12.4f}")
    for against in ("welleng 1 m", "welleng extrapolated"):
        ref = runs[against]
        print(f"relative to {against} (%):")
        for name, (hook, q) in runs.items():
            rel = [hook[m] / ref[0][m] - 1 for m in ("pickup", "slackoff", "rotating")]
            rel += [q[m] / ref[1][m] - 1 for m in ("rotating", "drilling")]
            print(f"{name:22s} " + " ".join(f"{100 * r:+9.4f}" for r in rel))

    half = TD / 2
    upper, lower = [(half, TJ), (half, 0.0)], [(half, 0.0), (half, TJ)]
    print("\ntwo contact radii (same pipe; tool joints on the upper or the lower half), surface torque kN m "
          "rotating / drilling:")
    for label, secs in (("tool joints upper half", upper), ("tool joints lower half", lower)):
        w = welleng_run(secs, step=1.0)[1]
        f = welleng_run(secs, step=1.0, fix=True)[1]
        s = wormti_run(secs, "seed", 1.0)[1]
        print(f"{label:24s} welleng {w['rotating'] / 1e3:7.3f} / {w['drilling'] / 1e3:7.3f}   welleng radius[::-1] "
              f"{f['rotating'] / 1e3:7.3f} / {f['drilling'] / 1e3:7.3f}   wormti seed h=1 {s['rotating'] / 1e3:7.3f} "
              f"/ {s['drilling'] / 1e3:7.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
