"""Units at the edges (spec §16): quantity strings in every file and --set, field-unit output, CSV headers with
units, and the well-plan vocabulary (positions above the bit, a filling section anywhere, pipe by weight)."""

from __future__ import annotations

import json
import math
import textwrap

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import SHORT_RUN

from wormti import units
from wormti.errors import InputError
from wormti.model.casefile import CaseError, case_hash, load_case, resolved_toml
from wormti_cli.main import cli

LBF_N = 4.4482216152605  # the pound-force, exactly (0.45359237 kg x 9.80665 m/s2)


def write(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.mark.parametrize("text, kind, si", [
    ("1 ft", "length", 0.3048),
    ("1 in", "length", 0.0254),
    ("1 lbf", "force", LBF_N),
    ("1 klbf", "force", 1000 * LBF_N),
    ("1 psi", "pressure", LBF_N / 0.0254**2),        # 6894.757293168 Pa
    ("1 ppg", "density", 0.45359237 / 3.785411784e-3),  # 119.826427 kg/m3 (US gallon)
    ("1 lb/ft", "weight per length", 0.45359237 / 0.3048),  # 1.48816394 kg/m
    ("1 deg/100ft", "build rate", 30 / 30.48),        # deg/30m per deg/100ft
    ("60 ft/h", "speed", 60 * 0.3048 / 3600),
    ("20 cP", "viscosity", 0.02),
    ("18Hz", "frequency", 18.0),
])
def test_each_oilfield_unit_against_its_definition(text, kind, si):
    assert math.isclose(units.quantity(text, units.KINDS[kind], "k"), si, rel_tol=1e-14)


def test_the_hand_constants_agree_with_the_definitions():
    k = units.KINDS
    assert units.quantity("1 ft", k["length"], "k") == units.FT_TO_M
    assert math.isclose(units.quantity("1 psi", k["pressure"], "k"), units.PSI_TO_PA, rel_tol=1e-12)
    assert math.isclose(units.quantity("1 ppg", k["density"], "k"), units.PPG_TO_KG_M3, rel_tol=1e-8)
    assert math.isclose(units.quantity("1 lbf", k["force"], "k"), units.LBF_TO_N, rel_tol=1e-14)


def test_the_table_of_fixed_conversions_agrees_with_pint():
    """`units.TO_SI` (case keys in deg, measured CSV headers) says what pint says of the same units."""
    for unit, conv in units.TO_SI.items():
        pint_unit = {"deg/30m": "deg/(30 m)"}.get(unit, unit)
        assert math.isclose(conv.to_si(1.0), units.factor(pint_unit, conv.si_unit),
                            rel_tol=1e-14), unit
        assert math.isclose(conv.from_si(conv.to_si(7.25)), 7.25, rel_tol=1e-15), unit


def test_angles_in_degrees_reach_the_well_in_radians():
    """The [well] keys in deg and deg/30m are the Well's radians: through the one table, in the file and back for
    the defaults."""
    case, res = load_case(None, ["well.profile=\"build\"", "well.td_m=3000", "well.landing_inc_deg=60",
                                 "well.azimuth_deg=45", "well.build_rate_deg_per_30m=2.5"])
    assert case.well.landing_inc_rad == math.radians(60) and case.well.azimuth_rad == math.radians(45)
    assert math.isclose(case.well.build_rate_rad_per_m, math.radians(2.5) / 30, rel_tol=1e-15)
    default, raw = load_case(None)
    assert raw["well"]["build_rate_deg_per_30m"] == 3.0 and raw["well"]["azimuth_deg"] == 0.0
    assert default.well.build_rate_rad_per_m == units.deg_per_30m_to_rad_per_m(3.0)


def test_a_field_unit_measured_csv_equals_its_si_twin(tmp_path):
    """Measured hook loads with depths in ft and loads in klbf (or kN) read as the same points in m and N."""
    from wormti.io.measured import read_measured_csv

    (tmp_path / "field.csv").write_text("MD (ft);Hook load [klbf];Mode\n3280,84;120,5;PU\n6561,68;98;slack-off\n")
    (tmp_path / "kn.csv").write_text("bit_depth_m,hkld_kn,operation\n1000.0,536.0,pickup\n2000.0,435.9,so\n")
    (tmp_path / "si.csv").write_text(f"md_m,hook_load_n,mode\n{3280.84 * 0.3048!r},{120.5e3 * LBF_N!r},pickup\n"
                                     f"{6561.68 * 0.3048!r},{98e3 * LBF_N!r},slackoff\n")
    field, kn, si = (read_measured_csv(tmp_path / f"{n}.csv") for n in ("field", "kn", "si"))
    assert field.mode == si.mode == kn.mode == ("pickup", "slackoff")
    np.testing.assert_allclose(field.md_m, si.md_m, rtol=1e-15)
    np.testing.assert_allclose(field.hook_load_n, si.hook_load_n, rtol=1e-15)
    np.testing.assert_allclose(field.md_m, [1000.0, 2000.0], rtol=1e-6)  # 3280.84 ft is 1000 m
    np.testing.assert_array_equal(kn.hook_load_n, [536.0e3, 435.9e3])


def test_key_units_are_read_off_the_suffix():
    assert units.kind_of_key("well.build_rate_deg_per_30m").name == "build rate"
    assert units.kind_of_key("fluid.plastic_viscosity_pa_s").name == "viscosity"
    assert units.kind_of_key("string.sections.0.weight_kg_per_m").name == "weight per length"
    assert units.kind_of_key("tools.shaker_positions_m[2]").name == "length"
    assert units.kind_of_key("friction.static") is None
    assert units.unit_of_key("fluid.drag_n_s_m2") == "N s/m2"


FIELD = """
    name = "twin"
    [well]
    profile = "build"
    td_m = "2000 ft"
    kickoff_m = "500 ft"
    build_rate_deg_per_30m = "10 deg/100ft"
    [[string.sections]]
    od_m = "5 in"
    id_m = "4.276 in"
    [fluid]
    density_kg_m3 = "10 ppg"
    [drilling]
    initial_wob_n = "2 klbf"
    [tools]
    arrangement = "earthworm"
    shaker_positions_m = ["1000 ft", "1500 ft"]
    pressure_amplitude_pa = "4 MPa"
    frequency_hz = "18 Hz"
    [numerics]
    duration_s = "800 ms"
    settle_s = 0.1
    start_s = 0.2
"""
SI = """
    name = "twin"
    [well]
    profile = "build"
    td_m = 609.6
    kickoff_m = 152.4
    build_rate_deg_per_30m = {rate!r}
    [[string.sections]]
    od_m = 0.127
    id_m = 0.1086104
    [fluid]
    density_kg_m3 = {density!r}
    [drilling]
    initial_wob_n = {wob!r}
    [tools]
    arrangement = "earthworm"
    shaker_positions_m = [304.8, 457.2]
    pressure_amplitude_pa = 4e6
    frequency_hz = 18.0
    [numerics]
    duration_s = 0.8
    settle_s = 0.1
    start_s = 0.2
"""


@SHORT_RUN
def test_a_field_unit_case_and_its_si_twin_are_the_same_case_and_give_the_same_results(tmp_path):
    from wormti.simulate import simulate

    field = FIELD.replace("    start_s = 0.2\n", "").replace("[tools]\n", "[tools]\n    start_s = 0.2\n")
    si = SI.replace("    start_s = 0.2\n", "").replace("[tools]\n", "[tools]\n    start_s = 0.2\n")
    cf, rf = load_case(write(tmp_path, field, "field.toml"))
    rate, density, wob = (rf["well"]["build_rate_deg_per_30m"], rf["fluid"]["density_kg_m3"],
                          rf["drilling"]["initial_wob_n"])
    # the SI numbers are the definitions' (within the last digit of a float)
    assert math.isclose(rate, 10 * 30 / 30.48, rel_tol=1e-14)
    assert math.isclose(density, 10 * 0.45359237 / 3.785411784e-3, rel_tol=1e-14)
    assert math.isclose(wob, 2000 * LBF_N, rel_tol=1e-14)
    cs, rs = load_case(write(tmp_path, si.format(rate=rate, density=density, wob=wob), "si.toml"))
    assert rf == rs and resolved_toml(rf) == resolved_toml(rs) and case_hash(rf) == case_hash(rs)
    assert cf == cs
    a, b = simulate(cf), simulate(cs)
    for name in ("wob_n", "max_velocity_m_s", "static_tension_n"):
        assert np.array_equal(a.data[name], b.data[name])


@pytest.mark.parametrize("sets, fragment", [
    (['well.td_m="10 psi"'], "well.td_m: '10 psi' is not a length (it is a pressure); give a length in m"),
    (["tools.frequency_hz=18 m"], "tools.frequency_hz: '18 m' is not a frequency"),
    (['well.td_m="10 percent"'], "well.td_m: '10 percent' is not a length (it is dimensionless (%))"),
    (['fluid.density_kg_m3="10 blorbs"'], "fluid.density_kg_m3: cannot read '10 blorbs' (unknown unit 'blorbs')"),
    (['tools.shaker_positions_m=["750 m", "1500 s", 2250]'], "tools.shaker_positions_m[1]: '1500 s' is not a length"),
    (['string.sections.0.od_m="5 lbf"'], "string.sections[0].od_m: '5 lbf' is not a length (it is a force)"),
    (["frequency_hz=18"], "did you mean 'tools.frequency_hz'?"),
    (["friction.frequency_hz=18"], "unknown key friction.frequency_hz (did you mean 'tools.frequency_hz'?)"),
    (['string.sections.0.weight_kg_per_m="1000 lb/ft"'], "weight of a solid bar"),
])
def test_a_wrong_quantity_is_named(sets, fragment):
    with pytest.raises(CaseError) as exc:
        load_case(None, sets)
    assert fragment in str(exc.value) and "\n" not in str(exc.value)


def test_set_takes_quantities():
    case, res = load_case(None, ["tools.frequency_hz=18Hz", "well.td_m=10000 ft", "drilling.rop_m_s=60 ft/h",
                                 "tools.shaker_positions_m=[\"2500 ft\", \"5000 ft\", 2000]"])
    assert res["tools"]["frequency_hz"] == 18.0 and res["well"]["td_m"] == 3048.0
    assert case.tools.shaker_positions_m == (762.0, 1524.0, 2000.0)
    assert math.isclose(case.drilling.rop_m_s, 60 * 0.3048 / 3600)


def test_a_wrong_dimension_on_the_command_line_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "r.h5"
    r = CliRunner().invoke(cli, ["run", "--set", "well.td_m=10 psi", "-o", str(out)])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert r.stderr.strip().splitlines() == [
        "error: well.td_m: '10 psi' is not a length (it is a pressure); give a length in m or with its unit, "
        "e.g. \"15000 ft\""]
    assert not out.exists() and not out.with_suffix(".png").exists()


def test_sweep_axes_ranges_and_distributions_take_quantities(tmp_path):
    from wormti.studies.sweepfile import expand, load_sweep

    sw = load_sweep(write(tmp_path, """
        base = "default"
        [overrides]
        "well.td_m" = "10000 ft"
        [[grid]]
        key = "tools.pressure_amplitude_pa"
        values = ["290 psi", "4 MPa", 5e6]
        [[grid]]
        key = "fluid.density_kg_m3"
        start = "9 ppg"
        stop = "11 ppg"
        num = 3
        [[grid]]
        keys = ["tools.arrangement", "tools.shaker_positions_m"]
        values = [["single", ["7000 ft"]]]
        [monte_carlo]
        n = 4
        [monte_carlo.params."drilling.initial_wob_n"]
        distribution = "uniform"
        low = "1 klbf"
        high = "2 klbf"
        [monte_carlo.params."fluid.drag_n_s_m2"]
        distribution = "lognormal"
        median = 50.0
        sigma = 0.2
    """, "s.toml"))
    amp, dens, lay = sw.axes
    assert math.isclose(amp.values[0][0], 290 * LBF_N / 0.0254**2) and amp.values[1][0] == 4e6
    assert math.isclose(dens.values[0][0], 9 * 0.45359237 / 3.785411784e-3, rel_tol=1e-14)
    assert math.isclose(dens.values[2][0], 11 * 0.45359237 / 3.785411784e-3, rel_tol=1e-14)
    assert lay.values[0][1] == [7000 * 0.3048]
    assert sw.monte_carlo.params[0][1].params == pytest.approx({"low": 1000 * LBF_N, "high": 2000 * LBF_N})
    points = expand(sw)
    assert len(points) == 3 * 3 * 4
    w = [dict(p.values)["drilling.initial_wob_n"] for p in points]
    assert min(w) >= 1000 * LBF_N and max(w) <= 2000 * LBF_N


def test_sweep_refuses_a_wrong_dimension(tmp_path):
    from wormti.studies.sweepfile import SweepError, load_sweep

    with pytest.raises(SweepError, match=r"grid\[0\].values\[1\]: '3 psi' is not a length"):
        load_sweep(write(tmp_path, """
            [[grid]]
            key = "tools.shaker_spacing_m"
            values = [500.0, "3 psi"]
            bit_nearest_m = "7000 ft"
            count = 2
        """, "s.toml"))


def test_an_optimisation_file_in_field_units(tmp_path):
    from wormti.placement.problem import PlacementError, load_problem

    text = """
        base = "default"
        [overrides]
        "numerics.duration_s" = 2.0
        "numerics.settle_s" = 0.5
        [optimize]
        start_m = ["2500 ft", "5000 ft", "7000 ft"]
        max_tension_n = "500 klbf"
        min_spacing_m = "30 ft"
        bounds_m = [["100 ft", "9000 ft"], [100.0, 2900.0], ["100 ft", "9800 ft"]]
        fd_step_m = "25 m"
    """
    prob = load_problem(write(tmp_path, text, "o.toml"))
    assert list(prob.start_m) == [762.0, 1524.0, 7000 * 0.3048]
    assert math.isclose(prob.limits.max_tension_n, 500e3 * LBF_N) and prob.limits.min_spacing_m == 9.144
    assert prob.limits.bounds_m[0] == pytest.approx((30.48, 9000 * 0.3048), rel=1e-15)
    with pytest.raises(PlacementError, match="optimize.min_spacing_m: '30 psi' is not a length"):
        load_problem(write(tmp_path, text.replace('"30 ft"', '"30 psi"'), "o.toml"))


@pytest.mark.parametrize("text", [
    "md_ft,inc_deg,azi_deg\n0,0,0\n1000,0,0\n3000,60,10\n",
    "MD (ft),Inc (deg),Azi (deg)\n0,0,0\n1000,0,0\n3000,60,10\n",
    "MD [ft]\tInc [deg]\tAzimuth [deg]\n0\t0\t0\n1000\t0\t0\n3000\t60\t10\n",
    "# exported survey\nMD (ft);Inclination (deg);Azi (°)\n0;0;0\n1000,0;0;0\n3000,0;60;10\n",
    "md_m,inc_rad,azi_rad\n0,0,0\n304.8,0,0\n914.4000000000001,1.0471975511965976,0.17453292519943295\n",
])
def test_survey_headers_with_units_and_separators(tmp_path, text):
    from wormti.model.well import read_survey_csv

    (tmp_path / "s.csv").write_text(text)
    s = read_survey_csv(tmp_path / "s.csv")
    assert s.md_m == (0.0, 304.8, 3000 * 0.3048)
    assert s.inc_rad == (0.0, 0.0, math.radians(60)) and s.azi_rad == (0.0, 0.0, math.radians(10))


def test_survey_messages_speak_the_files_units(tmp_path):
    from wormti.model.well import read_survey_csv

    (tmp_path / "s.csv").write_text("MD (ft),Inc (deg),Azi (deg)\n0,0,0\n4700,10,0\n4700,20,0\n")
    with pytest.raises(InputError, match=r"station 3: 4700 ft after 4700 ft"):
        read_survey_csv(tmp_path / "s.csv")
    (tmp_path / "s.csv").write_text("MD (ft),Inc (psi),Azi (deg)\n0,0,0\n")
    with pytest.raises(InputError, match=r"column 'Inc \(psi\)': 'psi' is not a unit of angle"):
        read_survey_csv(tmp_path / "s.csv")
    (tmp_path / "s.csv").write_text("MD (ft),Inc (deg),Azi (deg)\n0,0,0\n1000,0,0\n3000,60,10\n")
    case = write(tmp_path, f"""
        [well]
        profile = "survey"
        td_m = "3100 ft"
        survey_csv = "{tmp_path / 's.csv'}"
    """)
    with pytest.raises(CaseError, match=r"beyond the last survey station \(914.4 m = 3000 ft\)"):
        load_case(case)


def test_positions_above_the_bit_equal_their_measured_depth_twins():
    above, _ = load_case(None, ["tools.shaker_above_bit_m=[750, \"4000 ft\"]"])
    assert above.tools.shaker_positions_m == (2250.0, 3000 - 1219.2)
    exact, res = load_case(None, ["tools.shaker_above_bit_m=[2250, 1500, 750]"])
    default, _ = load_case(None)
    assert exact == default  # 3000 m string: 750 / 1500 / 2250 m above the bit are at 2250 / 1500 / 750 m MD
    assert res["tools"]["shaker_above_bit_m"] == [2250.0, 1500.0, 750.0] and res["tools"]["shaker_positions_m"] == []


def test_above_the_bit_is_sweepable_and_exclusive(tmp_path):
    from wormti.studies.sweepfile import expand, load_sweep, point_case

    sw = load_sweep(write(tmp_path, """
        [[grid]]
        key = "tools.shaker_above_bit_m"
        values = [[100.0, 600.0], ["1000 ft", "3000 ft"]]
    """, "s.toml"))
    cases = [point_case(sw, p) for p in expand(sw)]
    assert cases[0].tools.shaker_positions_m == (2900.0, 2400.0)
    assert cases[1].tools.shaker_positions_m == (3000 - 304.8, 3000 - 914.4)
    with pytest.raises(CaseError, match="say the same thing; give one of them"):
        load_case(write(tmp_path, """
            [well]
            profile = "horizontal"
            td_m = 3000.0
            [tools]
            arrangement = "multi"
            shaker_positions_m = [1000.0]
            shaker_above_bit_m = [100.0]
        """))


def test_any_one_section_fills_to_td_and_a_pipe_by_weight(tmp_path):
    case, res = load_case(write(tmp_path, """
        [well]
        profile = "horizontal"
        td_m = "10000 ft"
        [[string.sections]]            # drill pipe: fills to TD
        od_m = "5 in"
        weight_kg_per_m = "19.5 lb/ft"
        [[string.sections]]            # the bottom 600 ft of heavy pipe
        length_m = "600 ft"
        od_m = "5 in"
        id_m = "3 in"
    """))
    (t0, b0, dp), (t1, b1, hw) = case.string.boundaries_m(case.well.td_m)
    assert (t0, b0, t1, b1) == (0.0, 3048.0 - 182.88, 3048.0 - 182.88, 3048.0)
    w = 19.5 * 0.45359237 / 0.3048
    assert math.isclose(dp.id_m, math.sqrt(0.127**2 - 4 * w / (math.pi * 7850.0)))
    assert math.isclose(dp.area_m2 * dp.density_kg_m3, w)  # the section weighs its stated weight per length
    assert "id_m" not in res["string"]["sections"][0]
    well = '[well]\nprofile = "horizontal"\ntd_m = 100.0\n'
    with pytest.raises(CaseError, match="only one section may"):
        load_case(write(tmp_path, well + "[[string.sections]]\n[[string.sections]]\n"))
    with pytest.raises(CaseError, match="give id_m or weight_kg_per_m"):
        load_case(write(tmp_path, well + "[[string.sections]]\nid_m = 0.1\nweight_kg_per_m = 29.0\n"))
    with pytest.raises(CaseError, match="leaving nothing for section 0"):
        load_case(write(tmp_path, well + "[[string.sections]]\n[[string.sections]]\nlength_m = 100.0\n"))
    # a later layer saying it the other way replaces the earlier
    c, r = load_case(None, ['string.sections.0.weight_kg_per_m="19.5 lb/ft"'])
    assert "id_m" not in r["string"]["sections"][0] and math.isclose(c.string.sections[0].id_m, dp.id_m)


def test_display_units():
    assert units.display_unit("N", "field") == ("klbf", pytest.approx(1 / (1000 * LBF_N), rel=1e-14))
    assert units.display_unit("N", "si") == ("kN", 1e-3)
    assert units.display_unit("m/s", "field", "drilling.rop_m_s") == ("ft/h", pytest.approx(3600 / 0.3048))
    assert units.display_unit("deg/30m", "field") == ("deg/100ft", pytest.approx(30.48 / 30))
    assert units.display_unit("kg/m3", "field")[0] == "ppg"
    assert units.display_unit("Pa", "field") == ("psi", pytest.approx(0.0254**2 / LBF_N))
    assert units.display_key("delta_wob_n", 4448.2216152605, "field") == ("delta_wob (klbf)", pytest.approx(1.0))


SHORT = ["--set", "numerics.duration_s=1.2", "--set", "numerics.settle_s=0.2", "--set", "well.td_m=600",
         "--set", "tools.shaker_positions_m=[150, 300, 450]"]


def test_statics_in_field_units_shows_klbf_and_feet():
    r = CliRunner().invoke(cli, ["statics", "--units", "field"])
    js = CliRunner().invoke(cli, ["statics", "--json", "--units", "field"])
    assert r.exit_code == 0 and js.exit_code == 0, r.output
    hook_n = json.loads(js.stdout)["hook_load_n"]  # --json stays SI
    line = next(x for x in r.output.splitlines() if x.startswith("hook load"))
    assert line.split()[2] == f"{hook_n / (1000 * LBF_N):.1f}" and line.split()[3].startswith("klbf")
    assert "every 16.4042 ft" in r.output and "md (ft)" in r.output and "contact force (lbf/ft)" in r.output


def test_run_table_info_and_plot_in_field_units(tmp_path):
    from wormti import open_results

    runner = CliRunner()
    out = tmp_path / "r.h5"
    r = runner.invoke(cli, ["run", *SHORT, "-o", str(out), "--units", "field"])
    assert r.exit_code == 0, r.output
    res = open_results(out)
    dw = float(res["delta_wob_n"][0])
    line = next(x for x in r.output.splitlines() if x.startswith("delta WOB"))
    assert line.split()[2] == f"{dw / (1000 * LBF_N):.1f}" and line.split()[3] == "klbf"
    assert "case_hash" in res.attrs and res.attrs["case_toml"].count("td_m = 600.0") == 1  # stored in SI
    i = runner.invoke(cli, ["info", str(out), "--units", "field"])
    assert i.exit_code == 0 and "duration (s)" in i.output
    p = runner.invoke(cli, ["plot", "wob", str(out), "--units", "field", "--csv"])
    assert p.exit_code == 0, p.output
    head = p.stdout.splitlines()[0].split(",")
    assert head[0] == "time_s" and head[1] == "wob_klbf[0]"
    assert float(p.stdout.splitlines()[1].split(",")[1]) == pytest.approx(res["wob_n"][0][0] / (1000 * LBF_N))
    from wormti.viz.canvas import close
    from wormti.viz.well import well_plot
    from wormti.viz.wob import wob_plot

    fig, _ = wob_plot(res, units="field")
    ax = fig.axes[0]
    assert ax.get_ylabel() == "weight on bit (klbf)" and res.attrs["case_hash"][:10] not in ax.get_title()
    assert "at MD [492, 984, 1476] ft" in ax.get_legend_handles_labels()[1][0]
    close(fig)
    fig, _ = well_plot(res, units="field")
    assert fig.axes[2].get_xlabel() == "measured depth (ft)" and fig.axes[2].get_ylabel() == "static tension (klbf)"
    close(fig)


def test_table_in_field_units(tmp_path):
    runner = CliRunner()
    sweep = write(tmp_path, """
        [overrides]
        "numerics.duration_s" = 1.2
        "numerics.settle_s" = 0.2
        "well.td_m" = 600.0
        "tools.shaker_positions_m" = [150.0, 300.0, 450.0]
        [[grid]]
        key = "tools.pressure_amplitude_pa"
        values = ["290 psi", "580 psi"]
    """, "s.toml")
    store = tmp_path / "s.h5"
    r = runner.invoke(cli, ["sweep", str(sweep), "-o", str(store), "--no-plot"])
    assert r.exit_code == 0, r.output
    si = runner.invoke(cli, ["table", str(store), "--csv"])
    field = runner.invoke(cli, ["table", str(store), "--csv", "--units", "field"])
    assert si.exit_code == 0 and field.exit_code == 0, field.output
    sh, *srows = [x.split(",") for x in si.stdout.splitlines()]
    fh, *frows = [x.split(",") for x in field.stdout.splitlines()]
    assert "wob_mean_kn" in sh and "wob_mean_klbf" in fh and "tools.pressure_amplitude_pa [psi]" in fh
    assert [float(r[fh.index("tools.pressure_amplitude_pa [psi]")]) for r in frows] == pytest.approx([290, 580])
    k, f = sh.index("wob_mean_kn"), fh.index("wob_mean_klbf")
    for a, b in zip(srows, frows):
        assert float(b[f]) == pytest.approx(float(a[k]) * 1e3 / (1000 * LBF_N), rel=1e-5)


def test_figure_data_in_field_units():
    from wormti.viz.labels import data_in_units

    data = {"md_m": np.array([0.0, 304.8]), "wob_n[2]": np.array([1000 * LBF_N]), "count": np.array([3]),
            "tools.shaker_positions_m": np.array(["[304.8, 609.6]", "single"], dtype=object),
            "tools.pressure_amplitude_pa": np.array([LBF_N / 0.0254**2], dtype=object)}
    out = data_in_units(data, "field")
    assert list(out) == ["md_ft", "wob_klbf[2]", "count", "tools.shaker_positions_ft", "tools.pressure_amplitude_psi"]
    assert out["md_ft"] == pytest.approx([0.0, 1000.0]) and out["wob_klbf[2]"] == pytest.approx([1.0])
    assert json.loads(out["tools.shaker_positions_ft"][0]) == pytest.approx([1000.0, 2000.0])
    assert out["tools.shaker_positions_ft"][1] == "single"
    assert out["tools.pressure_amplitude_psi"][0] == pytest.approx(1)
    assert data_in_units(data, "si") == data
