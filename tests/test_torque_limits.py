"""Torsional and combined limits of the load cases (engineering.md §17.5) and the torque broomstick.

Pipe-body torsional yield against a hand computation, von Mises' two limits, the make-up torque flag against the
linear torque profile of a straight hole, the field-unit twin, the keys of `--json` and the store, the printed
table and the figures. Small grids (<= 200 nodes)."""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from wormti import units
from wormti.io.tdstore import open_td
from wormti.model.casefile import build_case, resolve
from wormti.model.drillstring import Section
from wormti.model.well import Survey
from wormti.numerics.discretise import discretise
from wormti.numerics.loadcases import hook_load_table, load_cases
from wormti.numerics.torsion import TORSION_KEYS, summarise_torsion, torsion_limits, torsion_ratio, von_mises_ratio
from wormti.viz.broomstick import broomstick_plot
from wormti_cli.main import cli

CASE = """
name = "torque-limits"
[well]
profile = "build"
td_m = 2000.0
kickoff_m = 500.0
build_rate_deg_per_30m = 3.0
landing_inc_deg = 60.0
[[string.sections]]
tool_joint_od_m = 0.1683
make_up_torque_n_m = MAKE_UP
[[string.sections]]
length_m = 300.0
od_m = 0.127
id_m = 0.0762
[numerics]
node_spacing_m = 20.0
time_step_s = 5e-4
duration_s = 8.0
[drilling]
rpm = 80.0
"""
IN = 0.0254
FT_LBF = units.FT_TO_M * units.LBF_TO_N


def case_with(make_up: str = "40000.0"):
    return build_case(resolve(tomllib.loads(CASE.replace("MAKE_UP", make_up))))


def straight(inc_deg: float = 60.0, length: float = 1000.0, make_up: float | None = None):
    """One 5 in section in a straight hole at `inc_deg` from the surface, 10 m nodes."""
    c = case_with()
    a = math.radians(inc_deg)
    well = dataclasses.replace(c.well, profile="survey", td_m=length, survey=Survey((0.0, length), (a, a), (0.0, 0.0)))
    string = dataclasses.replace(c.string, sections=(dataclasses.replace(c.string.sections[0],
                                                                         make_up_torque_n_m=make_up),))
    return dataclasses.replace(c, well=well, string=string,
                               numerics=dataclasses.replace(c.numerics, node_spacing_m=10.0))


# ----------------------------------------------------------------------------- closed forms


def test_torsional_yield_of_5in_19_5_g105_by_hand():
    """5 in x 4.276 in G-105 (API's 5 in 19.5 lb/ft body): by hand in inches, J = pi/32 (5^4 - 4.276^4) =
    28.54 in^4 and Q_y = (105 000 psi / sqrt 3) J / 2.5 in. The code works in SI: the two agree to 1e-12 (the
    inch, lbf and psi factors are exact, so only round-off differs). API RP 7G's formula 0.096167 J Y / D ft*lbf
    (its 0.577 for 1/sqrt 3) gives 57 634 ft*lbf, 6e-4 below (1e-3 covers that rounding)."""
    sec = Section(od_m=5 * IN, id_m=4.276 * IN, grade="G-105")
    j_in4 = math.pi / 32 * (5**4 - 4.276**4)
    q_ft_lbf = 105_000 / math.sqrt(3) * j_in4 / 2.5 / 12
    assert j_in4 == pytest.approx(28.539, abs=1e-3)
    assert sec.polar_moment_m4 == pytest.approx(j_in4 * IN**4, rel=1e-12)
    assert sec.torsional_yield_n_m / FT_LBF == pytest.approx(q_ft_lbf, rel=1e-12)
    assert sec.torsional_yield_n_m / FT_LBF == pytest.approx(0.096167 * j_in4 * 105_000 / 5, rel=1e-3)
    assert 0.096167 * j_in4 * 105_000 / 5 == pytest.approx(57_634, abs=1)


def test_von_mises_reduces_to_each_load_alone():
    """At zero torque sigma_vm / Y is |T| / (Y A), at zero tension Q / Q_y: hypot(x, 0) = |x| in IEEE arithmetic,
    so both hold exactly. With both loads the code's sqrt((T/(YA))^2 + (Q/Q_y)^2) is the outer-fibre stress
    sqrt((T/A)^2 + 3 (Q OD/(2J))^2) / Y of the spec to 1e-12 (the same algebra in another order)."""
    c = straight()
    lim = torsion_limits(c, discretise(c))
    sec = c.string.sections[0]
    t = np.linspace(-2e5, 1.5e6, lim.md_m.size)
    q = np.linspace(0.0, 6e4, lim.md_m.size)
    zero = np.zeros_like(t)
    assert np.array_equal(von_mises_ratio(t, zero, lim), np.abs(t) / (sec.yield_stress_pa * sec.area_m2))
    assert np.array_equal(von_mises_ratio(zero, q, lim), q / sec.torsional_yield_n_m)
    assert np.array_equal(torsion_ratio(-q, lim), torsion_ratio(q, lim))  # the sense of rotation does not matter
    stress = np.sqrt((t / sec.area_m2) ** 2 + 3 * (q * sec.od_m / (2 * sec.polar_moment_m4)) ** 2)
    assert np.allclose(von_mises_ratio(t, q, lim), stress / sec.yield_stress_pa, rtol=1e-12, atol=0)


def test_without_rotation_von_mises_is_the_yield_ratio():
    """Pick-up and slack-off turn no torque: the row's max von Mises ratio is its axial yield ratio (to 1e-15,
    the same quotient reached two ways), the torsion ratio 0 and no md to point to."""
    rows = hook_load_table(case_with(), ("pickup", "slackoff", "rotating")).rows()
    for r in rows[:2]:
        assert r["max_von_mises_ratio"] == pytest.approx(r["max_yield_ratio"], rel=1e-15)
        assert r["max_torsion_ratio"] == 0.0 and r["max_torsion_md_m"] is None
        assert r["make_up_torque_exceeded"] is False and r["deepest_make_up_exceeded_md_m"] is None
    # rotating: the torque is largest, and constant (no contact force), in the vertical hole above the kick-off at
    # 500 m; the md names the deepest node of that maximum
    assert rows[2]["max_torsion_ratio"] > 0 and 0.0 < rows[2]["max_torsion_md_m"] < 500.0


def test_a_make_up_torque_below_the_surface_torque_is_exceeded_down_to_the_right_md():
    """Rotating off bottom in a straight hole the torque falls linearly from Q_top at surface to 0 at the bit
    (§17.4): a make-up torque of 0.555 Q_top is exceeded above s = 0.445 L = 445 m, so the deepest node
    exceeding it (10 m nodes) is at 440 m; 445 sits mid-way between nodes, far from round-off."""
    q_top = load_cases(straight(), discretise(straight()), ("rotating",)).surface_torque_n_m[0]
    c = straight(make_up=0.555 * q_top)
    (row,) = hook_load_table(c, ("rotating",)).rows()
    assert row["surface_torque_n_m"] == pytest.approx(q_top, rel=1e-14)
    assert row["make_up_torque_exceeded"] is True and row["deepest_make_up_exceeded_md_m"] == 440.0
    (ok,) = hook_load_table(straight(make_up=1.01 * q_top), ("rotating",)).rows()
    assert ok["make_up_torque_exceeded"] is False and ok["deepest_make_up_exceeded_md_m"] is None


def test_a_boundary_node_takes_the_weaker_section():
    """The node at the 1700 m section boundary of the build case takes the smaller torsional yield and make-up
    torque of the two sections (the second has no make-up torque: inf)."""
    c = case_with()
    g = discretise(c)
    lim = torsion_limits(c, g)
    top, bottom = (s.torsional_yield_n_m for s in c.string.sections)
    k = int(np.argmin(np.abs(g.s_m - 1700.0)))
    assert lim.torsional_yield_n_m[k] == min(top, bottom) and lim.torsional_yield_n_m[-1] == bottom
    assert lim.make_up_torque_n_m[k] == 40000.0 and math.isinf(lim.make_up_torque_n_m[-1])
    s = summarise_torsion(np.full((2, g.n_nodes), np.nan), np.full((2, g.n_nodes), np.nan), lim)
    assert np.all(np.isnan(s.max_von_mises_ratio)) and not s.make_up_torque_exceeded.any()  # no nodes: nothing


def test_field_unit_twin_gives_the_same_limits():
    """A make-up torque in kft*lbf is its SI number (pint's factor against the constants': 1e-14), and every torsional
    key of the rows agrees to 1e-12 (those last bits carried through the march)."""
    f = case_with('"3 kft*lbf"')
    s = case_with(repr(3e3 * FT_LBF))
    assert f.string.sections[0].make_up_torque_n_m == pytest.approx(3e3 * FT_LBF, rel=1e-14)
    a = hook_load_table(f, ("rotating", "drilling")).rows()
    b = hook_load_table(s, ("rotating", "drilling")).rows()
    for x, y in zip(a, b):
        for k in TORSION_KEYS:
            assert x[k] == (pytest.approx(y[k], rel=1e-12) if isinstance(y[k], float) else y[k]), k
    assert a[0]["make_up_torque_exceeded"] is True  # 3 kft*lbf (4.07 kN m) is below the rotating 7.56 kN m


# ----------------------------------------------------------------------------- keys, table, store, figures


@pytest.fixture(scope="module")
def td_run(tmp_path_factory):
    """`wormti td` of the build case with a 3 kft*lbf (4.07 kN m) make-up torque at bit depths 1000, 1500 and
    2000 m (rotating: 1.88, 4.40 and 7.56 kN m at surface): --json, the store, a plot."""
    d = tmp_path_factory.mktemp("tl")
    path = d / "case.toml"
    path.write_text(CASE.replace("MAKE_UP", '"3 kft*lbf"'))
    runner = CliRunner()
    r = runner.invoke(cli, ["td", str(path), "--depths", "1000:2000:500", "--mode", "pickup", "--mode", "rotating",
                            "--json", "-o", str(d / "td.h5"), "--plot", str(d / "td.png"), "--no-helical-onset"])
    assert r.exit_code == 0, r.output
    return d, path, json.loads(r.stdout)


def test_json_rows_and_the_store_carry_the_torsional_keys(td_run):
    d, _, obj = td_run
    rows = obj["rows"]
    assert all(set(TORSION_KEYS) <= set(r) for r in rows)
    rot = [r for r in rows if r["mode"] == "rotating"]
    assert [r["make_up_torque_exceeded"] for r in rot] == [False, True, True]  # 1.88 < 4.07 < 4.40 kN m
    assert rot[0]["deepest_make_up_exceeded_md_m"] is None and rot[1]["deepest_make_up_exceeded_md_m"] >= 0
    st = open_td(d / "td.h5")
    assert np.array_equal(st.data["max_von_mises_ratio"], [r["max_von_mises_ratio"] for r in rows])
    assert st.data["make_up_torque_exceeded"].tolist() == [int(r["make_up_torque_exceeded"]) for r in rows]
    with h5py.File(d / "td.h5") as f:
        assert f["max_torsion_md_m"].attrs["units"] == "m" and f["max_torsion_ratio"].attrs["units"] == "1"


def test_the_table_shows_von_mises_and_the_make_up_flag(td_run):
    _, path, _ = td_run
    r = CliRunner().invoke(cli, ["td", str(path), "--mode", "rotating", "--mode", "pickup"])
    assert r.exit_code == 0, r.output
    head = next(line for line in r.output.splitlines() if "vm util" in line)
    assert "limits" in head
    rot, pick = (next(line for line in r.output.splitlines() if line.strip().startswith(m))
                 for m in ("rotating", "pickup"))
    assert "MAKE-UP" in rot and pick.rstrip().endswith("ok")


def test_td_plot_draws_hook_load_and_torque_panels(td_run):
    d, _, _ = td_run
    assert (d / "td.png").stat().st_size > 0
    st = open_td(d / "td.h5")
    fig, data = broomstick_plot(st, quantity="both")
    assert [ax.get_xlabel() for ax in fig.axes] == ["hook load (kN)", "surface torque (kN m)"]
    fig, data = broomstick_plot(st, quantity="torque", units="field")
    assert [ax.get_xlabel() for ax in fig.axes] == ["surface torque (kft lbf)"]
    assert len(fig.axes[0].get_lines()) == 1  # only rotating turns; pick-up has no torque line
    assert np.array_equal(data["surface_torque_n_m"], st.data["surface_torque_n_m"])
    fig, _ = broomstick_plot(st)
    assert [ax.get_xlabel() for ax in fig.axes] == ["hook load (kN)"]  # the default, as before


def test_plot_broomstick_quantity_torque(td_run, tmp_path):
    d, path, _ = td_run
    runner = CliRunner()
    out = tmp_path / "q.png"
    r = runner.invoke(cli, ["plot", "broomstick", str(d / "td.h5"), "--quantity", "torque", "-o", str(out),
                            "--units", "field", "--csv"])
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 0 and "surface_torque" in out.with_suffix(".csv").read_text().splitlines()[0]
    bad = runner.invoke(cli, ["plot", "broomstick", str(d / "td.h5"), "--quantity", "velocity"])
    assert bad.exit_code == 2 and "does not apply to broomstick" in bad.output and "Traceback" not in bad.output
    runner.invoke(cli, ["td", str(path), "--depths", "1000:2000:500", "--mode", "pickup", "-o",
                        str(tmp_path / "p.h5")])
    none = runner.invoke(cli, ["plot", "broomstick", str(tmp_path / "p.h5"), "--quantity", "torque"])
    assert none.exit_code == 2 and "no torque of a turning mode" in none.output


def test_statics_reports_the_turning_states_torque_and_limits():
    """`wormti statics`: beside the (non-turning) initial state, the string turning off and on bottom at TD: the
    rows of the T&D table itself (the same numbers, not a second computation), in the JSON and one line each."""
    from click.testing import CliRunner

    from wormti.model.casefile import load_case
    from wormti.numerics.loadcases import hook_load_table
    from wormti_cli.main import cli

    r = CliRunner().invoke(cli, ["statics", "--json"])
    assert r.exit_code == 0, r.output
    got = json.loads(r.stdout)["rotating"]
    want = hook_load_table(load_case(None)[0], ("rotating", "drilling")).rows()
    assert [g["mode"] for g in got] == ["rotating", "drilling"]
    assert [g["surface_torque_n_m"] for g in got] == [w["surface_torque_n_m"] for w in want]
    assert all(g["surface_torque_n_m"] > 0 and g["max_von_mises_ratio"] > 0 for g in got)
    text = CliRunner().invoke(cli, ["statics"]).stdout.splitlines()
    assert [line.split()[0] for line in text[-2:]] == ["rotating", "drilling"] and "surface torque" in text[-1]
