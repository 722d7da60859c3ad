"""The calibration of the rotating friction factor from measured surface torques (engineering.md §17.6):
`wormti td calibrate` with a torque column, the case key `friction.rotating` and its use in the load cases."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import TD_TAIL_TOML, case_from_toml

from wormti.analysis.tnd import calibrate, calibrate_case
from wormti.errors import InputError
from wormti.io.measured import read_measured_csv
from wormti.io.tdstore import open_td
from wormti.model.casefile import load_case
from wormti.numerics.discretise import discretise, node_friction
from wormti.numerics.loadcases import RPM_TO_RAD_S, hook_load_table, load_cases, motion, trip
from wormti.units import TO_SI
from wormti_cli.main import cli

CASE = """
name = "tq"
[well]
profile = "build"
td_m = 1500.0
kickoff_m = 300.0
build_rate_deg_per_30m = 3.0
landing_inc_deg = 60.0
[[well.hole]]
bottom_md_m = 600.0
diameter_m = 0.2445
cased = true
[[well.hole]]
diameter_m = 0.2159
[[string.sections]]
tool_joint_od_m = 0.1683
""" + TD_TAIL_TOML + """initial_wob_n = 20000.0
torque_on_bit_n_m = 3000.0
"""
DEPTHS = np.arange(700.0, 1501.0, 100.0)
ROWS = (("pickup", None), ("slackoff", None), ("rotating", None), ("reaming", 40.0), ("drilling", 120.0))
"""The rows of each depth of the synthetic set: the mode and its rpm (None: the case's 60)."""
MU_HOOK, MU_ROT = 0.27, 0.22


def from_toml(text: str = CASE, *edits):
    return case_from_toml(text, *edits)


def synthetic(path, mu_rot=MU_ROT, noise_n_m=0.0, per_kind=None, seed=11, header="surface_torque_n_m",
              to_unit: float = 1.0):
    """Hook loads and surface torques made by the model itself: pick-up and slack-off at MU_HOOK, the rotating
    modes at `mu_rot` (or (cased, open)) and each row's rpm, Gaussian noise on the torques; torques written in
    the header's unit (value / `to_unit`). Returns the case."""
    c, _ = from_toml()
    rng = np.random.default_rng(seed)
    lines = [f"md_m,hook_load_n,mode,{header},rpm"]
    for d in DEPTHS:
        t = trip(c, float(d))
        g = discretise(t)
        cased = node_friction(t, g).cased
        rot = np.full(g.n_nodes, mu_rot) if per_kind is None else cased * per_kind[0] + (1 - cased) * per_kind[1]
        modes = [m for m, _ in ROWS]
        mu = np.stack([rot if m in ("rotating", "reaming", "drilling") else np.full(g.n_nodes, MU_HOOK)
                       for m in modes])
        moves = [motion(t, m) if rpm is None else (motion(t, m)[0], rpm * RPM_TO_RAD_S) for m, rpm in ROWS]
        lc = load_cases(t, g, modes, mu, moves)
        for (m, rpm), h, q in zip(ROWS, lc.hook_load_n, lc.surface_torque_n_m):
            q = q + rng.normal(0.0, noise_n_m) if m != "pickup" and m != "slackoff" else None
            lines.append(f"{float(d)!r},{float(h)!r},{m},{'' if q is None else repr(float(q) / to_unit)},"
                         f"{'' if rpm is None else rpm}")
    path.write_text("\n".join(lines) + "\n")
    return c


def test_noisy_torques_return_the_friction_within_three_standard_errors(tmp_path):
    """Torques made at mu = 0.22 with 300 N m noise: the fit's error is the noise's effect on the estimate, which
    its standard error measures, so |fit - 0.22| < 3 sigma (a 0.3 % chance of failing for a Gaussian estimate;
    the seed is fixed). The RMS torque residual is the noise's size; the hook-load fit is untouched by it."""
    c = synthetic(tmp_path / "m.csv", noise_n_m=300.0)
    cal = calibrate(c, read_measured_csv(tmp_path / "m.csv"))
    mu, se = cal.torque_friction["all"], cal.torque_std_error["all"]
    assert 0 < se < 0.01 and abs(mu - MU_ROT) < 3 * se
    assert 150.0 < cal.torque_rms_n_m < 600.0 and cal.torque_points == 3 * DEPTHS.size
    assert cal.friction["pickup"]["all"] == pytest.approx(MU_HOOK, abs=1e-5)
    assert cal.friction["reaming"] is None and cal.friction["drilling"] is None


def test_exact_torques_return_the_friction_to_round_off(tmp_path):
    """Without noise the fit returns 0.22 (the solver stops at its tolerance, far below any use), the modelled
    torques are the measured ones, and the hook loads of the rotating modes, modelled at the fitted factor,
    too; the per-row rpm (40 and 120 rev/min beside the case's 60) is honoured."""
    c = synthetic(tmp_path / "m.csv")
    meas = read_measured_csv(tmp_path / "m.csv")
    cal = calibrate(c, meas)
    assert cal.torque_friction["all"] == pytest.approx(MU_ROT, abs=1e-9)
    sel = meas.torque_points
    np.testing.assert_allclose(cal.modelled_torque_n_m[sel], meas.surface_torque_n_m[sel], rtol=1e-8)
    assert np.all(np.isnan(cal.modelled_torque_n_m[np.array(meas.mode) == "pickup"]))
    np.testing.assert_allclose(cal.modelled_n, meas.hook_load_n, rtol=1e-8)


def test_per_hole_kind_torques(tmp_path):
    """Cased 0.15, open 0.3 without noise: both returned, and written to the hole sections' friction_rotating."""
    c = synthetic(tmp_path / "m.csv", per_kind=(0.15, 0.3))
    _, res = from_toml()
    r = calibrate_case(c, res, read_measured_csv(tmp_path / "m.csv"), per_hole_kind=True,
                       case_output=tmp_path / "cal.toml")
    assert r.fit.torque_friction["cased"] == pytest.approx(0.15, abs=1e-6)
    assert r.fit.torque_friction["open"] == pytest.approx(0.3, abs=1e-6)
    c2, _ = load_case(tmp_path / "cal.toml")
    assert [h.friction_rotating for h in c2.well.hole] == pytest.approx([0.15, 0.3], abs=1e-6)


@pytest.mark.parametrize("header, unit", [("surface_torque_knm", "kN m"), ("Surface torque (kft lbf)", "kft lbf")])
def test_torque_header_units_equal_the_si_twin(tmp_path, header, unit):
    synthetic(tmp_path / "si.csv")
    synthetic(tmp_path / "u.csv", header=header, to_unit=TO_SI[unit].to_si(1.0))
    si, u = read_measured_csv(tmp_path / "si.csv"), read_measured_csv(tmp_path / "u.csv")
    sel = si.torque_points
    assert np.array_equal(sel, u.torque_points) and sel.size == 3 * DEPTHS.size
    np.testing.assert_allclose(u.surface_torque_n_m[sel], si.surface_torque_n_m[sel], rtol=1e-14)
    assert u.rpm[3] == 40.0 and np.isnan(u.rpm[2])


def test_the_calibrated_case_reproduces_the_measured_torques(tmp_path):
    """`wormti td calibrate -o` writes friction.rotating; `wormti td` with that case gives the measured torques
    back (to the 6 digits the factor is written with), and the store holds measured and fitted torques."""
    synthetic(tmp_path / "m.csv")
    (tmp_path / "c.toml").write_text(CASE)
    cal_toml, store = tmp_path / "cal.toml", tmp_path / "fit.h5"
    r = CliRunner().invoke(cli, ["td", "calibrate", str(tmp_path / "c.toml"), str(tmp_path / "m.csv"), "-o",
                                 str(cal_toml), "--store", str(store), "--json"])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)
    assert obj["torque"]["friction"]["all"] == pytest.approx(MU_ROT, abs=1e-9)
    assert obj["torque"]["key"] == "friction.rotating" and obj["torque"]["points"] == 3 * DEPTHS.size
    assert tomllib.loads(cal_toml.read_text())["friction"]["rotating"] == pytest.approx(MU_ROT, abs=1e-6)
    c2, _ = load_case(cal_toml)
    t = hook_load_table(c2, ("rotating",), (None,), DEPTHS)
    meas = read_measured_csv(tmp_path / "m.csv")
    want = meas.surface_torque_n_m[np.array(meas.mode) == "rotating"]
    np.testing.assert_allclose(t.surface_torque_n_m, want, rtol=1e-5)
    st = open_td(store)
    np.testing.assert_array_equal(st.data["measured_surface_torque_n_m"], meas.surface_torque_n_m)
    rot = np.array(st.strings["mode"]) == "rotating"
    assert st.strings["label"][int(np.flatnonzero(rot)[0])].startswith("fitted torque mu = 0.220")
    assert np.nanmax(np.abs(st.data["measured_torque_residual_n_m"])) < 1e-3
    text = CliRunner().invoke(cli, ["td", "calibrate", str(tmp_path / "c.toml"), str(tmp_path / "m.csv")])
    assert text.exit_code == 0 and "rotating friction all 0.2200 +- " in text.stdout, text.output


def test_rotating_friction_changes_the_rotating_modes_only():
    """friction.rotating = 0.4: the rotating modes' torques (and reaming's hook load) are those at friction 0.4;
    pick-up, slack-off and sliding hook loads are bit for bit the case's."""
    modes = ("pickup", "slackoff", "sliding", "rotating", "drilling", "reaming", "backreaming")
    base = hook_load_table(from_toml()[0], modes, (None,), [1200.0])
    with_rot = from_toml(CASE, lambda r: r.setdefault("friction", {}).update(rotating=0.4))[0]
    rot = hook_load_table(with_rot, modes, (None,), [1200.0])
    at = hook_load_table(from_toml()[0], modes, (0.4,), [1200.0])
    np.testing.assert_array_equal(rot.hook_load_n[:3], base.hook_load_n[:3])
    np.testing.assert_array_equal(rot.surface_torque_n_m[3:], at.surface_torque_n_m[3:])
    np.testing.assert_array_equal(rot.hook_load_n[3:], at.hook_load_n[3:])
    assert np.all(rot.surface_torque_n_m[3:] > base.surface_torque_n_m[3:])
    # a hole section's friction_rotating holds there, over friction.rotating
    both = from_toml(CASE, lambda r: r.setdefault("friction", {}).update(rotating=0.4),
                     lambda r: [h.update(friction_rotating=0.4) for h in r["well"]["hole"]])[0]
    np.testing.assert_array_equal(hook_load_table(both, modes, (None,), [1200.0]).surface_torque_n_m,
                                  rot.surface_torque_n_m)


def test_a_case_without_rotating_friction_resolves_as_before():
    _, res = from_toml()
    assert "rotating" not in res["friction"] and all("friction_rotating" not in h for h in res["well"]["hole"])


@pytest.mark.parametrize("edit, match", [
    (lambda r: r.setdefault("friction", {}).update(rotating=2.5), "friction.rotating must be from 0 to 2"),
    (lambda r: r.setdefault("friction", {}).update(rotating=-0.1), "friction.rotating must be from 0 to 2"),
    (lambda r: r["well"]["hole"][0].update(friction_rotating=-1.0), "well.hole.friction_rotating must be"),
])
def test_bad_rotating_friction(edit, match):
    with pytest.raises(InputError, match=match):
        from_toml(CASE, edit)


@pytest.mark.parametrize("rows, sets, match", [
    ("1000,300000,pickup,5000,\n", [], "a torque in mode pickup (no rotation); give torques only in rows of"),
    ("1000,300000,sliding,5000,\n", [], "a torque in mode sliding"),
    ("1000,300000,rotating,5000,0\n", [], "a torque with rpm 0 (no rotation)"),
    ("1000,300000,rotating,5000,\n", ["--set", "drilling.rpm=0"], "has a torque but no rotation"),
    ("1000,300000,rotating,5 kNm,\n", [], "expected a number or a blank for the torque"),
])
def test_bad_torque_rows_are_one_line_errors(tmp_path, rows, sets, match):
    (tmp_path / "c.toml").write_text(CASE)
    (tmp_path / "m.csv").write_text("md_m,hook_load_n,mode,surface_torque_n_m,rpm\n" + rows)
    r = CliRunner().invoke(cli, ["td", "calibrate", str(tmp_path / "c.toml"), str(tmp_path / "m.csv"), *sets,
                                 "-o", str(tmp_path / "cal.toml")])
    assert r.exit_code == 2 and match in r.output and len(r.output.strip().splitlines()) == 1, r.output
    assert not (tmp_path / "cal.toml").exists()


def test_the_docs_torque_example():
    """docs/td.md's example: docs/td/torque_calibration.csv on well_4200 gives the numbers the manual prints,
    0.22 within three standard errors."""
    from pathlib import Path

    c, res = load_case("wormti_paper/data/cases/well_4200.toml")
    r = calibrate_case(c, res, read_measured_csv("docs/td/torque_calibration.csv"), source="x")
    mu, se = r.fit.torque_friction["all"], r.fit.torque_std_error["all"]
    assert abs(mu - MU_ROT) < 3 * se
    line = dict(r.summary("field"))["torque"]  # the manual wraps it: compare with single spaces
    assert " ".join(line.split()) in " ".join(Path("docs/td.md").read_text().split())
