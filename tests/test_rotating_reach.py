"""The rotating reach (engineering.md §14.6): wormti.limits.rotating and `wormti reach --rotating`.

The checks evaluate the limits independently of the search, on `wormti td`'s drilling load case
(`numerics.loadcases.hook_load_table`), at the depth found and one tolerance step deeper."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import COARSE, SHORT_RUN
from helpers import REACH_LATERAL as LATERAL
from helpers import REACH_WOB as WOB

from wormti.limits import ReachRequest, draws_of, friction_draws, rotating_reach
from wormti.limits.reach import reach
from wormti.model.casefile import load_case
from wormti.numerics.loadcases import hook_load_table
from wormti_cli.main import cli

TD = 6000.0
REQ = ReachRequest(wob_target_n=WOB, start_m=800, stop_m=TD)
TOL = 20.0
"""The search's tolerance: the case's node spacing (LATERAL's 20 m). The reach is the deepest depth checked that
passes and its bracket is within the tolerance, so one tolerance step deeper fails (the limits grow with depth)."""


def lateral(*sets, **section):
    """LATERAL drilled to TD (so `hook_load_table` trips to every depth searched), its one section changed."""
    case, _ = load_case(None, [*LATERAL, f"well.td_m={TD}", *sets])
    if section:
        sec = dataclasses.replace(case.string.sections[0], **section)
        case = dataclasses.replace(case, string=dataclasses.replace(case.string, sections=(sec,)))
    return case


def drilling(case, depth):
    """The drilling load case at `depth` (WOB and torque on bit of the case) -> (surface torque N m, node tension
    (N,), node torque (N,))."""
    t = hook_load_table(case, ("drilling",), (None,), [depth])
    keep = np.isfinite(t.md_m[0])
    return float(t.surface_torque_n_m[0]), t.tension_n[0][keep], t.torque_n_m[0][keep]


def von_mises_outer_fibre_pa(tension_n, torque_n_m, od_m, id_m):
    """The spec's combined stress written out independently of the library (`numerics.torsion.von_mises_ratio`,
    which the reach uses, is the same quantity divided by the yield strength): the check's own yardstick."""
    area = math.pi / 4 * (od_m**2 - id_m**2)
    polar = math.pi / 32 * (od_m**4 - id_m**4)
    shear = np.asarray(torque_n_m, dtype=float) * od_m / (2 * polar)
    return np.sqrt((np.asarray(tension_n, dtype=float) / area) ** 2 + 3 * shear**2)


def test_von_mises_hand_numbers():
    """Pure tension: T / A; pure torque: sqrt(3) Q (OD/2) / J (5 in x 4.276 in pipe, 100 kN, 30 kN m by hand)."""
    od, idm = 0.127, 0.1086
    a = math.pi / 4 * (od**2 - idm**2)
    j = math.pi / 32 * (od**4 - idm**4)
    assert von_mises_outer_fibre_pa(1e5, 0.0, od, idm) == pytest.approx(1e5 / a, rel=1e-12)
    assert von_mises_outer_fibre_pa(0.0, 3e4, od, idm) == pytest.approx(math.sqrt(3) * 3e4 * od / 2 / j, rel=1e-12)
    assert von_mises_outer_fibre_pa(-1e5, -3e4, od, idm) == von_mises_outer_fibre_pa(1e5, 3e4, od, idm)


def test_top_drive_limit_is_where_the_surface_torque_meets_it():
    limit = 12e3
    case = lateral(f"drilling.top_drive_torque_limit_n_m={limit}", yield_strength_pa=1e12)
    r, lim, q = rotating_reach([case], REQ)
    assert lim == ("top_drive_torque",) and 800 < r[0] < TD - TOL
    at, _, _ = drilling(case, r[0])
    deeper, _, _ = drilling(case, r[0] + TOL)
    assert at <= limit < deeper
    assert q[0] == pytest.approx(at, rel=1e-12)  # the same march as `wormti td`'s drilling row


def test_make_up_torque_bounds_every_node():
    """The joints' make-up torque below the top drive's limit: it binds, at the largest node torque."""
    mu_t = 10e3
    case = lateral("drilling.top_drive_torque_limit_n_m=30000", make_up_torque_n_m=mu_t, yield_strength_pa=1e12)
    r, lim, _ = rotating_reach([case], REQ)
    assert lim == ("make_up_torque",) and 800 < r[0] < TD - TOL
    _, _, q_at = drilling(case, r[0])
    _, _, q_deeper = drilling(case, r[0] + TOL)
    assert np.max(np.abs(q_at)) <= mu_t < np.max(np.abs(q_deeper))


def test_no_torque_limits_and_strong_pipe_end_at_the_search_range():
    r, lim, q = rotating_reach([lateral(yield_strength_pa=1e12)], REQ)
    assert lim == ("search_range",) and r[0] == TD
    assert q[0] == pytest.approx(drilling(lateral(yield_strength_pa=1e12), TD)[0], rel=1e-12)


def test_weak_grade_yields_under_combined_load():
    """A weak pipe body (120 MPa) yields by von Mises where tension alone would still pass: torsion binds."""
    y = 120e6
    case = lateral("drilling.torque_on_bit_n_m=3000", yield_strength_pa=y)
    r, lim, _ = rotating_reach([case], REQ)
    assert lim == ("combined_yield",) and 800 < r[0] < TD - TOL
    sec = case.string.sections[0]
    _, t_at, q_at = drilling(case, r[0])
    _, t_deeper, q_deeper = drilling(case, r[0] + TOL)
    assert np.max(von_mises_outer_fibre_pa(t_at, q_at, sec.od_m, sec.id_m)) <= y
    assert np.max(von_mises_outer_fibre_pa(t_deeper, q_deeper, sec.od_m, sec.id_m)) > y
    assert np.max(np.abs(t_deeper)) / sec.area_m2 < y  # the axial stress alone is within yield


def test_monte_carlo_percentiles_ordered_and_reproducible():
    case = lateral("drilling.top_drive_torque_limit_n_m=12000", yield_strength_pa=1e12)
    req = dataclasses.replace(REQ, planned_td_m=3000.0)
    p = [reach(friction_draws(case, 8, 0.25, 0.05, seed=s), req, tools=False, rotating=True) for s in (3, 3, 4)]
    rot = [x.percentiles(3000.0)["rotating"] for x in p]
    assert rot[0] == rot[1] and rot[0] != rot[2]
    assert rot[0]["p10_m"] <= rot[0]["p50_m"] <= rot[0]["p90_m"]
    # more friction, more torque: the reach does not grow with mu_d (to the tolerance: each is within one step)
    order = np.argsort(p[0].friction_dynamic)
    assert np.all(np.diff(p[0].rotating_reach_m[order]) <= TOL)
    s = p[0].summary()
    assert s["rotating_reach_m"] == pytest.approx(rot[0]["p50_m"], rel=1e-12)  # the headline is the P50
    p_td = s["percentiles"]["p_reach_planned_td_rotating"]
    assert p_td == np.mean(p[0].rotating_reach_m >= 3000.0)
    assert any(x.startswith("rotating      P10 / P50 / P90") for x in p[0].lines())


def _sets(*extra):
    return [a for s in (*LATERAL, f"well.td_m={TD}", *extra) for a in ("--set", s)]


def test_cli_json_sets_the_rotating_reach_beside_the_sliding_one():
    res = CliRunner().invoke(cli, ["reach", *_sets("drilling.top_drive_torque_limit_n_m=12000"), "--wob-target",
                                   "5 kN", "--depths", f"800:{TD:g}", "--no-tools", "--rotating", "--json"])
    assert res.exit_code == 0, res.output
    j = json.loads(res.stdout)
    assert {"reach_without_tools_m", "reach_with_tools_m", "rotating_reach_m", "rotating_limited_by",
            "rotating_surface_torque_n_m"} <= set(j)
    assert j["rotating_limited_by"] == "top_drive_torque" and j["rotating_surface_torque_n_m"] <= 12000
    assert j["reach_with_tools_m"] is None  # --no-tools


def test_cli_field_units_text():
    args = ["reach", *_sets("drilling.top_drive_torque_limit_n_m=12000"), "--wob-target", "5 kN", "--depths",
            f"800:{TD:g}", "--no-tools", "--rotating"]
    j = json.loads(CliRunner().invoke(cli, [*args, "--json"]).stdout)
    out = CliRunner().invoke(cli, [*args, "--units", "field"]).output
    line = next(x for x in out.splitlines() if x.startswith("rotating"))
    # whole feet, and the torque in kft lbf to one decimal (12 kN m = 8.85 kft lbf at most)
    assert f"{j['rotating_reach_m'] / 0.3048:.0f} ft" in line and "top_drive_torque" in line
    assert f"{j['rotating_surface_torque_n_m'] / 1355.8179483314004:.1f} kft lbf" in line


def test_cli_dry_run_states_the_rotating_plan():
    res = CliRunner().invoke(cli, ["reach", *_sets("drilling.top_drive_torque_limit_n_m=12000"), "--wob-target",
                                   "5000", "--depths", f"800:{TD:g}", "--dry-run", "--rotating"])
    assert res.exit_code == 0, res.output
    line = next(x for x in res.output.splitlines() if x.startswith("rotating"))
    assert "top drive 12000 N m" in line and "scan of 5 depths" in line and "combined yield" in line


@pytest.mark.parametrize("dry", [[], ["--dry-run"]])
def test_cli_rotating_without_rpm_is_one_line(dry):
    res = CliRunner().invoke(cli, ["reach", *_sets("drilling.rpm=0"), "--wob-target", "5000", "--depths",
                                   f"800:{TD:g}", "--no-tools", "--rotating", *dry])
    assert res.exit_code == 2
    assert "drilling.rpm" in res.output and len(res.output.strip().splitlines()) == 1


@SHORT_RUN
@COARSE
def test_rotating_beside_the_reach_with_tools():
    """--rotating leaves the sliding searches as they are (without and with the tools) and adds the rotating
    reach, which here lies deeper than both (rotation takes the axial friction off)."""
    case, _ = load_case(None, LATERAL)
    req = ReachRequest(wob_target_n=WOB, start_m=800, stop_m=TD)
    plain = reach(case, req, engine="reference")
    both = reach(case, req, engine="reference", rotating=True)
    s, p = both.summary(), plain.summary()
    assert {k: s[k] for k in ("reach_without_tools_m", "reach_with_tools_m")} == \
        {k: p[k] for k in ("reach_without_tools_m", "reach_with_tools_m")}
    assert "rotating_reach_m" not in p
    assert s["rotating_reach_m"] > s["reach_with_tools_m"] > s["reach_without_tools_m"]
    assert any(x.startswith("rotating ") for x in both.lines())


def test_friction_list_gives_a_rotating_column():
    """--friction MU...: one row per friction, the rotating reach and its limit in their own columns and lists."""
    case = lateral("drilling.top_drive_torque_limit_n_m=12000", yield_strength_pa=1e12)
    res = reach(draws_of(case, (0.2, 0.3)), REQ, tools=False, rotating=True)
    s = res.summary()
    assert len(s["rotating_reach_m"]) == 2 and s["rotating_limited_by"] == ["top_drive_torque"] * 2
    assert s["rotating_reach_m"][0] > s["rotating_reach_m"][1]  # more friction, more torque per metre
    lines = res.lines("field")
    assert "rotating (ft)" in lines[1] and all("top_drive_torque" in x for x in lines[2:4])
