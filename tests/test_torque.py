"""Torque in the torque-and-drag load cases (engineering.md §17): the velocity split of the friction, the torque
march against its closed forms and limits, the keys, their units and the command line.

Small grids (<= 300 nodes). The torque march is a running sum of the increments `mu N r_c r_c omega/|w|`, so the
closed forms hold to the round-off of a sum of a few hundred terms (1e-12 relative is 100x that)."""

from __future__ import annotations

import dataclasses
import json
import math

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from helpers import BUILD_WELL_TOML, NO_TOOLS, TD_TAIL_TOML, case_from_toml

from wormti import units
from wormti.model.casefile import CaseError, build_case, default_raw, load_case, resolve
from wormti.model.well import Survey
from wormti.numerics.discretise import contact_radius_per_node_m, discretise
from wormti.numerics.loadcases import (
    DIRECTION,
    MODES,
    RPM_TO_RAD_S,
    friction_split,
    hook_load_table,
    load_cases,
    motion,
    trip,
)
from wormti.units import G_M_S2
from wormti_cli.main import cli

OD, ID, RHO, RHO_MUD = 0.127, 0.1086, 7850.0, 1200.0
G_S = RHO * math.pi / 4 * (OD**2 - ID**2) * G_M_S2 * (1 - RHO_MUD / RHO)
TJ = 0.1683  # 6 5/8 in tool joints on 5 in pipe
ROTATING = ("rotating", "drilling", "reaming", "backreaming")

CASE = """
name = "torque"
""" + BUILD_WELL_TOML + """[[string.sections]]
tool_joint_od_m = 0.1683
make_up_torque_n_m = 40000.0
[[string.sections]]
length_m = 300.0
od_m = 0.127
id_m = 0.0762
""" + TD_TAIL_TOML + """initial_wob_n = 40000.0
torque_on_bit_n_m = 5000.0
rpm = 80.0
trip_speed_m_s = 0.25
rop_m_s = 0.01
"""


def from_toml(text: str = CASE, *edits):
    return case_from_toml(text, *edits)[0]


def straight(inc_deg: float, length: float = 1000.0, h: float = 10.0):
    """The case's string in a straight hole at `inc_deg` from the surface (a two-station survey), one section."""
    c = from_toml(CASE, lambda r: r["string"]["sections"].pop())
    a = math.radians(inc_deg)
    well = dataclasses.replace(c.well, profile="survey", td_m=length, survey=Survey((0.0, length), (a, a), (0.0, 0.0)))
    return dataclasses.replace(c, well=well, numerics=dataclasses.replace(c.numerics, node_spacing_m=h))


def march(case, modes, mu=None, motions=None):
    return load_cases(case, discretise(case), modes, mu, motions)


# ----------------------------------------------------------------------------- the velocity split


def test_the_split_is_a_unit_vector_along_the_sliding_velocity():
    r = np.array([0.05, 0.08])
    a, t = friction_split("reaming", 0.3, 2.0, r)
    assert np.allclose(a**2 + t**2, 1.0, rtol=1e-15, atol=0)  # a unit vector, to one rounding
    assert np.allclose(t / a, r * 2.0 / 0.3, rtol=1e-15)
    assert [friction_split(m, 0.0, 0.0, r)[0][0] for m in ("pickup", "slackoff", "sliding")] == [-1.0, 1.0, 1.0]
    assert friction_split("rotating", 0.0, 0.0, r)[1].tolist() == [1.0, 1.0]  # impending rotation
    assert friction_split("reaming", -0.3, 0.0, r)[0].tolist() == [-1.0, -1.0]  # the sign of v, not the mode's
    v, om = motion(from_toml(), "backreaming")
    assert v == -0.25 and om == pytest.approx(80 * 2 * math.pi / 60, rel=1e-15)
    assert motion(from_toml(), "drilling") == (0.01, 80 * RPM_TO_RAD_S) and motion(from_toml(), "pickup")[1] == 0.0


def test_modes_without_rotation_have_no_torque_and_the_hook_loads_of_before():
    """pickup, slackoff, sliding: torque 0 at every node; their axial friction is `DIRECTION` times mu N exactly,
    the march of §13 (so their hook loads are bit for bit those before torque was added)."""
    from wormti.numerics.statics import march as raw_march
    from wormti.numerics.statics import node_tension

    c = from_toml()
    g = discretise(c)
    modes = ("pickup", "slackoff", "sliding")
    lc = load_cases(c, g, modes)
    assert np.all(lc.torque_n_m == 0.0) and np.all(lc.surface_torque_n_m == 0.0)
    mu = lc.mu * np.array([DIRECTION[m] for m in modes])[:, None]
    te, top = raw_march(g, mu, np.array([0.0, 0.0, c.drilling.initial_wob_n]), c.friction.sign)
    assert np.array_equal(lc.top_tension_n, top) and np.array_equal(lc.tension_n, node_tension(te))


# ----------------------------------------------------------------------------- closed forms


def test_no_friction_gives_the_torque_on_bit_everywhere():
    """mu = 0: every increment is 0 * N exactly, so every node carries the bit's torque (drilling) or none."""
    c = from_toml()
    lc = march(c, ROTATING, mu=np.zeros(discretise(c).n_nodes))
    assert np.all(lc.torque_n_m[1] == 5000.0) and lc.surface_torque_n_m[1] == 5000.0
    assert np.all(lc.torque_n_m[[0, 2, 3]] == 0.0)


def test_a_vertical_hole_gives_the_torque_on_bit():
    """A straight vertical hole has no contact force (no curvature, no lateral weight: N = 0 exactly), so the
    torque is the bit's at every node, whatever the friction."""
    c = straight(0.0)
    lc = march(c, ROTATING, mu=np.full(discretise(c).n_nodes, 0.4))
    assert np.all(lc.normal_force_n == 0.0)
    assert np.all(lc.torque_n_m[1] == 5000.0) and np.all(lc.torque_n_m[[0, 2, 3]] == 0.0)


@pytest.mark.parametrize("inc", [30.0, 60.0, 90.0])
def test_a_straight_inclined_stretch_adds_mu_w_l_sin_r(inc):
    """Rotating off bottom in a straight hole at `a`: N per length is g_s sin a (independent of T), so the
    torque at depth s is mu g_s (L - s) sin a r_c (r_c the tool joint's radius), at the surface mu g_s L sin a r_c.
    1e-12 relative: a sum of 100 increments, each one rounding. Reaming takes the tangential share of it."""
    c = straight(inc)
    g = discretise(c)
    mu, a, r = 0.3, math.radians(inc), TJ / 2
    lc = march(c, ("rotating", "reaming", "drilling"), mu=np.full(g.n_nodes, mu))
    expect = mu * G_S * 1000.0 * math.sin(a) * r
    assert lc.surface_torque_n_m[0] == pytest.approx(expect, rel=1e-12)
    inner = slice(1, -1)  # interior nodes: the mean of the two elements beside them
    assert np.allclose(lc.torque_n_m[0, inner], mu * G_S * (1000.0 - g.s_m[inner]) * math.sin(a) * r,
                       rtol=1e-12, atol=1e-9)
    om = 80 * RPM_TO_RAD_S
    share = r * om / math.hypot(0.25, r * om)
    assert lc.surface_torque_n_m[1] == pytest.approx(expect * share, rel=1e-12)
    assert lc.surface_torque_n_m[2] == pytest.approx(5000.0 + expect * r * om / math.hypot(0.01, r * om), rel=1e-12)


def test_rotating_hook_load_is_the_free_hanging_one():
    """All friction goes into torque: the rotating tensions are those of the march with mu = 0."""
    c = from_toml()
    rot = march(c, ("rotating",))
    free = march(c, ("pickup",), mu=np.zeros(discretise(c).n_nodes))
    assert np.array_equal(rot.tension_n, free.tension_n) and rot.surface_torque_n_m[0] > 0


@pytest.mark.parametrize("mode, axial, v", [("reaming", "slackoff", 0.25), ("backreaming", "pickup", -0.25)])
def test_reaming_between_rotating_and_tripping(mode, axial, v):
    """Reaming tends to rotating off bottom as r_c omega / v -> inf (the axial share v/|w| -> 0, first order
    in v/(r_c omega)) and to slack-off (backreaming: pick-up) as omega -> 0 (the axial share 1 - O(omega^2)); at
    omega = 0 it is the tripping case exactly."""
    c = from_toml()
    ref = march(c, ("rotating", axial))
    rot_hook, trip_hook = ref.hook_load_n
    gap = abs(trip_hook - rot_hook)
    errs = []
    for om in (1e2, 1e3, 1e4):
        lc = march(c, (mode,), motions=[(v, om)])
        errs.append(abs(lc.hook_load_n[0] - rot_hook) / gap)
        assert lc.surface_torque_n_m[0] == pytest.approx(ref.surface_torque_n_m[0], rel=10 * errs[-1])
    # first order in v/(r omega): the error about that ratio (3e-4 at omega = 1e4 rad/s) and 10x less per decade
    assert errs[-1] < 1e-3 and errs[0] / errs[1] == pytest.approx(10, rel=0.05)
    slow = march(c, (mode,), motions=[(v, 1e-4)])
    assert abs(slow.hook_load_n[0] - trip_hook) / gap < 1e-6  # second order: (r omega / v)^2 / 2 ~ 1e-9
    still = march(c, (mode,), motions=[(v, 0.0)])
    assert still.hook_load_n[0] == trip_hook and still.surface_torque_n_m[0] == 0.0


def test_torque_is_symmetric_in_the_sense_of_rotation():
    """Turning the other way gives the same tensions and torques (torque is taken in the sense of rotation)."""
    c = from_toml()
    moves = [motion(c, m) for m in ROTATING]
    a = march(c, ROTATING, motions=moves)
    b = march(c, ROTATING, motions=[(v, -om) for v, om in moves])
    assert np.array_equal(a.tension_n, b.tension_n) and np.array_equal(a.torque_n_m, b.torque_n_m)


def test_a_locked_up_row_has_no_torque():
    """Helical lockup on bottom with 400 kN (as tests/test_helical.py), drilling at 0 rev/min (sliding): the
    hook load is -inf, the torque NaN (None in --json, nan in the table), the other rows unchanged. Turning at
    60 rev/min the same WOB does not lock up: the rotation takes nearly all the friction out of the axial
    direction (the axial share ROP/|w| = 0.001/0.4)."""
    sets = ["well.profile='horizontal'", "well.td_m=3000", *NO_TOOLS, "numerics.node_spacing_m=10",
            "friction.buckling_contact='helical'", "drilling.initial_wob_n=4e5", "drilling.rpm=0"]
    case, _ = load_case(None, sets)
    lc = march(case, ("drilling", "rotating", "sliding"))
    assert lc.locked_up.tolist() == [True, False, True] and np.isnan(lc.surface_torque_n_m[0])
    assert np.isfinite(lc.surface_torque_n_m[1])
    turning = march(dataclasses.replace(case, drilling=dataclasses.replace(case.drilling, rpm=60.0)), ("drilling",))
    assert not turning.locked_up[0] and np.isfinite(turning.surface_torque_n_m[0])
    r = CliRunner().invoke(cli, ["td", "--mode", "drilling", "--mode", "rotating", *[f"--set={x}" for x in sets]])
    assert r.exit_code == 0, r.output
    assert "-inf" in r.output and "nan" in r.output
    rows = hook_load_table(case, ("drilling",)).rows()
    assert rows[0]["surface_torque_n_m"] is None and rows[0]["over_torque_limit"] is None


def test_the_contact_radius_is_the_tool_joints_else_the_body():
    c = from_toml()
    g = discretise(c)
    r = contact_radius_per_node_m(c, g)
    assert r[0] == TJ / 2 and r[-1] == OD / 2  # the heavy pipe at the bottom has no tool joint given
    k = np.flatnonzero(g.s_m == 1700.0)[0]  # the node on the section boundary: half its cell each
    assert r[k] == pytest.approx((TJ + OD) / 4, rel=1e-15)


def test_a_trip_is_the_string_built_at_that_depth():
    """The string tripped to 1500 m (`trip`) is the case written with td_m = 1500: the same well and sections
    (the filling one written the other way), so the same tensions and torques, every mode, bit for bit."""
    deep = from_toml()
    here = from_toml(CASE, lambda r: r["well"].update(td_m=1500.0))
    tripped = trip(deep, 1500.0)
    assert tripped.well == here.well and tripped.string.sections[0].tool_joint_od_m == TJ
    assert [(a, b) for a, b, _ in tripped.string.boundaries_m(1500.0)] == [(0.0, 1200.0), (1200.0, 1500.0)]
    assert [(a, b) for a, b, _ in here.string.boundaries_m(1500.0)] == [(0.0, 1200.0), (1200.0, 1500.0)]
    a, b = march(tripped, MODES), march(here, MODES)
    assert np.array_equal(a.tension_n, b.tension_n) and np.array_equal(a.torque_n_m, b.torque_n_m)
    assert np.array_equal(a.surface_torque_n_m, b.surface_torque_n_m)


FIELD = (CASE.replace("tool_joint_od_m = 0.1683", 'tool_joint_od_m = "6.625 in"')
         .replace("make_up_torque_n_m = 40000.0", 'make_up_torque_n_m = "30 kft*lbf"')
         .replace("torque_on_bit_n_m = 5000.0", 'torque_on_bit_n_m = "4 kft·lbf"')
         .replace("trip_speed_m_s = 0.25", 'trip_speed_m_s = "50 ft/min"')
         .replace("[drilling]", '[drilling]\ntop_drive_torque_limit_n_m = "40 kN*m"'))
SI = (CASE.replace("make_up_torque_n_m = 40000.0", f"make_up_torque_n_m = {30e3 * units.FT_TO_M * units.LBF_TO_N!r}")
      .replace("torque_on_bit_n_m = 5000.0", f"torque_on_bit_n_m = {4e3 * units.FT_TO_M * units.LBF_TO_N!r}")
      .replace("trip_speed_m_s = 0.25", f"trip_speed_m_s = {50 * units.FT_TO_M / 60!r}")
      .replace("[drilling]", "[drilling]\ntop_drive_torque_limit_n_m = 40000.0"))


def test_field_unit_twins_of_a_torque_case_are_their_si_case():
    """ft*lbf, kft·lbf, kN*m and in convert to the SI numbers (to 1e-14: pint's factors and the constants'
    products differ in the last bits at most), and the load cases agree to 1e-12 (those bits carried through)."""
    f, s = from_toml(FIELD), from_toml(SI)
    assert f.drilling.torque_on_bit_n_m == pytest.approx(s.drilling.torque_on_bit_n_m, rel=1e-14)
    assert f.string.sections[0].make_up_torque_n_m == pytest.approx(30e3 * 1.3558179483314004, rel=1e-14)
    assert f.string.sections[0].tool_joint_od_m == pytest.approx(TJ, rel=1e-3)  # 6.625 in = 0.168275 m
    s = dataclasses.replace(s, string=f.string)  # the same tool joint: 0.1683 m is the rounded 6 5/8 in
    assert f.drilling.top_drive_torque_limit_n_m == 40000.0
    a, b = march(f, MODES), march(s, MODES)
    assert np.allclose(a.torque_n_m, b.torque_n_m, rtol=1e-12, atol=1e-9)
    assert np.allclose(a.tension_n, b.tension_n, rtol=1e-12, atol=1e-6)


# ----------------------------------------------------------------------------- keys, tables, units, CLI


def test_new_keys_leave_the_resolved_case_as_before():
    """Cases without the torque keys resolve (and hash) as before: the drilling keys and the make-up torque are
    written only when given."""
    res = resolve(default_raw())
    assert not {"torque_on_bit_n_m", "rpm", "trip_speed_m_s", "top_drive_torque_limit_n_m"} & set(res["drilling"])
    assert "make_up_torque_n_m" not in res["string"]["sections"][0]
    d = build_case(res).drilling
    assert (d.torque_on_bit_n_m, d.rpm, d.trip_speed_m_s, d.top_drive_torque_limit_n_m) == (0.0, 60.0, 0.3, None)


@pytest.mark.parametrize("edit, match", [
    (lambda r: r["drilling"].update(rpm=-1.0), "drilling.rpm must be"),
    (lambda r: r["drilling"].update(torque_on_bit_n_m=-1.0), "drilling.torque_on_bit_n_m must be"),
    (lambda r: r["drilling"].update(trip_speed_m_s=-0.1), "drilling.trip_speed_m_s must be"),
    (lambda r: r["drilling"].update(top_drive_torque_limit_n_m=-5.0), "top_drive_torque_limit_n_m must be"),
    (lambda r: r["string"]["sections"][0].update(make_up_torque_n_m=-5.0), "make_up_torque_n_m must be"),
    (lambda r: r["string"]["sections"][0].update(tool_joint_od_m=0.1), "tool_joint_od_m must be at least od_m"),
    (lambda r: r["drilling"].update(torque_on_bit_n_m="5 klbf"), "is not a torque .it is a force"),
    (lambda r: r["drilling"].update(torque_on_bit_n_m="5 ft"), "is not a torque"),
    (lambda r: r["drilling"].update(rpm="fast"), "drilling.rpm: expected number"),
])
def test_torque_key_validation(edit, match):
    with pytest.raises(CaseError, match=match) as exc:
        from_toml(CASE, edit)
    assert "\n" not in str(exc.value)


def test_torque_keys_read_as_torques():
    """A key ending in _n_m is a torque, not a length (the _m suffix); `--set` takes quantity strings."""
    assert units.kind_of_key("drilling.torque_on_bit_n_m").name == "torque"
    assert units.kind_of_key("string.sections.0.make_up_torque_n_m").name == "torque"
    assert units.kind_of_key("string.sections.0.tool_joint_od_m").name == "length"
    assert units.kind_of_key("x.normal_force_n_per_m").name == "force per length"
    case, _ = load_case(None, ["drilling.torque_on_bit_n_m=12000 ft*lbf", "drilling.top_drive_torque_limit_n_m=50kN*m"])
    assert case.drilling.torque_on_bit_n_m == pytest.approx(12000 * units.FT_TO_M * units.LBF_TO_N, rel=1e-14)
    assert case.drilling.top_drive_torque_limit_n_m == 50000.0
    assert units.display_unit("N m", "si") == ("kN m", 1e-3)
    assert units.display_unit("N m", "field") == ("kft lbf", pytest.approx(1 / (1e3 * units.FT_TO_M * units.LBF_TO_N),
                                                                             rel=1e-14))


def test_the_table_carries_torque_over_depths_and_frictions():
    """Surface torque against bit depth per mode and friction factor: more friction, more torque; deeper, more
    torque (the build's contact force grows with the string below it); 0 in the modes without rotation."""
    c = from_toml()
    t = hook_load_table(c, ("rotating", "pickup", "drilling"), (0.1, 0.3), [1000.0, 1500.0, 2000.0])
    rows = t.rows()
    assert t.torque_n_m.shape == t.tension_n.shape and len(rows) == 18
    q = {(r["mode"], r["friction"], r["bit_depth_m"]): r["surface_torque_n_m"] for r in rows}
    for d in (1000.0, 1500.0, 2000.0):
        assert q["rotating", 0.3, d] > q["rotating", 0.1, d] > 0 and q["pickup", 0.3, d] == 0.0
        assert q["drilling", 0.1, d] > 5000.0
    assert q["rotating", 0.3, 1000.0] < q["rotating", 0.3, 1500.0] < q["rotating", 0.3, 2000.0]
    assert {r["over_torque_limit"] for r in rows} == {None}
    low = hook_load_table(dataclasses.replace(c, drilling=dataclasses.replace(c.drilling,
                                                                              top_drive_torque_limit_n_m=6000.0)),
                          ("rotating", "drilling"), (0.3,))
    assert [r["over_torque_limit"] for r in low.rows()] == [r["surface_torque_n_m"] > 6000.0 for r in low.rows()]


def test_td_prints_stores_and_overrides_the_torque(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(CASE)
    out = tmp_path / "td.h5"
    runner = CliRunner()
    r = runner.invoke(cli, ["td", str(path), "--mode", "drilling", "--mode", "reaming", "--mode", "pickup",
                            "--rpm", "120", "--trip-speed", "1 ft/s", "--json", "-o", str(out)])
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)["rows"]
    c = from_toml(CASE, lambda raw: raw["drilling"].update(rpm=120.0, trip_speed_m_s=units.FT_TO_M))
    lc = march(c, ("drilling", "reaming", "pickup"))
    assert [x["surface_torque_n_m"] for x in rows] == pytest.approx(lc.surface_torque_n_m.tolist(), rel=1e-14)
    with h5py.File(out) as f:
        assert f["torque_n_m"].attrs["units"] == "N m" and f["torque_n_m"].shape == f["tension_n"].shape
        assert f["surface_torque_n_m"].attrs["units"] == "N m"
        assert np.allclose(f["torque_n_m"][0, :lc.torque_n_m.shape[1]], lc.torque_n_m[0], rtol=1e-14)
    field = runner.invoke(cli, ["td", str(path), "--mode", "rotating", "--units", "field"])
    assert field.exit_code == 0 and "torque (kft lbf)" in field.output
    bad = runner.invoke(cli, ["td", str(path), "--rpm", "-5"])
    assert bad.exit_code == 2 and "drilling.rpm must be" in bad.output and "Traceback" not in bad.output
    unit = runner.invoke(cli, ["td", str(path), "--set", "drilling.torque_on_bit_n_m=3 klbf"])
    assert unit.exit_code == 2 and "is not a torque" in unit.output
