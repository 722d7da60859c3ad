"""Buckling and yield per node (engineering.md §14): the critical compressions against hand numbers, the curved
forms' straight-hole limit, states and yield at their thresholds, and where the results appear (statics, td
rows and store, runs, the surface weight to helical buckling)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from wormti.errors import InputError
from wormti.model.casefile import load_case
from wormti.numerics.buckling import (
    STATES,
    buckling_limits,
    buckling_state,
    curved_critical_n,
    straight_critical_n,
    summarise,
)
from wormti.numerics.discretise import discretise
from wormti_cli.main import cli

# the built-in default string: 5 in x 0.1086 m steel pipe, E 210 GPa, 7850 kg/m3, in 1200 kg/m3 mud, 8.5 in hole
SHORT = ["well.td_m=600", "tools.shaker_positions_m=[200.0, 400.0]"]


def test_dawson_paslay_and_chen_against_hand_numbers_in_a_horizontal_hole():
    """Hand arithmetic (5 significant digits):
    I  = pi/64 (0.127^4 - 0.1086^4) = pi/64 (2.6014e-4 - 1.3910e-4) = 5.9419e-6 m4
    EI = 210e9 * 5.9419e-6 = 1.2478e6 N m2
    A  = pi/4 (0.127^2 - 0.1086^2) = 3.4047e-3 m2
    w  = 7850 * 3.4047e-3 * 9.81 * (1 - 1200/7850) = 262.19 * 0.84713 = 222.11 N/m
    r  = (0.2159 - 0.127) / 2 = 0.04445 m
    EI w / r = 1.2478e6 * 222.11 / 0.04445 = 6.2351e9 N2, sqrt = 78963 N
    F_s = 2 * 78963 = 157.93 kN (Dawson & Paslay), F_h = 2 sqrt(2) * 78963 = 223.34 kN (Chen, Lin & Cheatham);
    Lubinski's floor 1.94 (EI w^2)^(1/3) = 1.94 * 3947 = 7.7 kN lies far below."""
    case, _ = load_case(None, SHORT)
    grid = discretise(case)
    lim = buckling_limits(case, grid)
    mid = grid.n_nodes // 2
    # 5 significant digits in the hand numbers: 1e-4 relative
    assert lim.ei_n_m2[mid] == pytest.approx(1.2478e6, rel=1e-4)
    assert lim.weight_n_m[mid] == pytest.approx(222.11, rel=1e-4)
    assert lim.clearance_m[mid] == pytest.approx(0.04445, rel=1e-12)
    assert lim.sinusoidal_critical_n[mid] == pytest.approx(157.93e3, rel=1e-4)
    assert lim.helical_critical_n[mid] == pytest.approx(223.34e3, rel=1e-4)
    # a horizontal hole is straight: the same limits at every node
    assert np.ptp(lim.helical_critical_n) <= 1e-9 * lim.helical_critical_n[mid]
    # pipe-body yield, G-105: 105 000 psi * 6894.76 Pa/psi * 3.4047e-3 m2 = 2464.9 kN
    assert lim.yield_force_n[mid] == pytest.approx(2464.9e3, rel=1e-4)


@pytest.mark.parametrize("coef", [4.0, 8.0])
@pytest.mark.parametrize("build", [True, False])
def test_curved_forms_tend_to_the_straight_ones_like_one_over_r(coef, build):
    """(C EI/(rR)) (sqrt(1 + r R^2 w/(C EI)) +- 1) = F_straight +- C EI/(rR) + O(1/R^2): the relative difference
    times R tends to C EI / (r F_straight), and ten times R gives a tenth of the difference."""
    ei, w, r = 1.2478e6, 222.11, 0.04445
    straight = float(straight_critical_n(coef, ei, w, 1.0, r))
    radii = np.array([1e5, 1e6, 1e7, 1e8])
    rel = np.array([float(curved_critical_n(coef, ei, w, 1.0, r, R, build)) / straight - 1 for R in radii])
    assert np.all(rel > 0) if build else np.all(rel < 0)  # a build holds the pipe down, a drop lifts it
    expected = coef * ei / (r * straight)
    # the next term, (C EI/(rR))^2 / (2 F^2), is 711/(2R) of the first (R in m): 0.4 % at R = 1e5 m (at 1 km the
    # curvature still adds 70 %), hence 1 %
    assert np.abs(rel) * radii == pytest.approx(np.full(4, expected), rel=1e-2)
    assert np.abs(rel[1:] / rel[:-1]) == pytest.approx(np.full(3, 0.1), rel=1e-2)
    assert float(curved_critical_n(coef, ei, w, 1.0, r, np.inf, build)) == straight


def test_a_build_raises_the_limits_and_a_drop_lowers_them():
    case, _ = load_case(None, ["well.profile=\"build\"", "well.td_m=1500", "well.kickoff_m=300",
                               "well.build_rate_deg_per_30m=3", "well.landing_inc_deg=60", "tools.arrangement=\"none\"",
                               "tools.shaker_positions_m=[]"])
    grid = discretise(case)
    lim = buckling_limits(case, grid)
    ka = grid.ka_cell / grid.cell_m
    building = np.flatnonzero(ka > 1e-6)
    p = building[len(building) // 2]
    straight = straight_critical_n(4.0, lim.ei_n_m2[p], lim.weight_n_m[p], math.sin(grid.inc_rad[p]),
                                   lim.clearance_m[p])
    assert lim.sinusoidal_critical_n[p] > straight
    rad = 1 / ka[p]  # 3 deg / 30 m: R = 573 m
    x = lim.clearance_m[p] * rad**2 * lim.weight_n_m[p] * math.sin(grid.inc_rad[p]) / (4 * lim.ei_n_m2[p])
    assert lim.sinusoidal_critical_n[p] == pytest.approx(4 * lim.ei_n_m2[p] / (lim.clearance_m[p] * rad)
                                                         * (1 + math.sqrt(1 + x)), rel=1e-12)


def test_states_switch_exactly_at_the_limits_and_yield_flags():
    case, _ = load_case(None, SHORT)
    grid = discretise(case)
    lim = buckling_limits(case, grid)
    fs, fh = lim.sinusoidal_critical_n, lim.helical_critical_n
    below = np.nextafter(fs, 0.0)  # the largest compression under F_s
    assert np.all(buckling_state(-below, lim) == 0)
    assert np.all(buckling_state(-fs, lim) == 1)
    assert np.all(buckling_state(-np.nextafter(fh, 0.0), lim) == 1)
    assert np.all(buckling_state(-fh, lim) == 2)
    assert np.all(buckling_state(fh, lim) == 0)  # tension never buckles
    assert buckling_state(np.full(grid.n_nodes, np.nan), lim)[0] == -1  # no node
    assert [STATES[s] for s in (0, 1, 2)] == ["none", "sinusoidal", "helical"]
    # half the string helical, the rest sinusoidal: lengths from the cells, the deepest helical node
    t = np.where(grid.s_m <= 300.0, -fh, -fs)
    s = summarise(t, lim)
    assert float(s.helical_length_m) == pytest.approx(float(grid.cell_m[grid.s_m <= 300.0].sum()), rel=1e-12)
    assert float(s.helical_length_m + s.sinusoidal_length_m) == pytest.approx(600.0, rel=1e-12)
    assert float(s.deepest_helical_md_m) == 300.0 and float(s.max_compression_ratio) == pytest.approx(1.0)
    y = lim.yield_force_n
    assert not summarise(np.nextafter(y, 0.0), lim).yielded and summarise(y * (1 + 1e-12), lim).yielded
    assert summarise(-y * (1 + 1e-12), lim).yielded  # compression beyond yield too


def test_tool_joint_sets_the_clearance_and_is_checked():
    case, _ = load_case(None, [*SHORT, "string.sections.0.tool_joint_od_m=\"6.5 in\""])
    lim = buckling_limits(case, discretise(case))
    assert lim.clearance_m[0] == pytest.approx((0.2159 - 6.5 * 0.0254) / 2, rel=1e-12)
    # smaller clearance, stiffer against buckling: F ~ r^(-1/2)
    assert lim.sinusoidal_critical_n[5] == pytest.approx(157.93e3 * math.sqrt(0.04445 / lim.clearance_m[5]),
                                                         rel=1e-4)
    with pytest.raises(InputError, match="tool_joint_od_m"):
        load_case(None, [*SHORT, "string.sections.0.tool_joint_od_m=0.1"])
    with pytest.raises(InputError, match="fills the hole"):  # refused when the case is built, before any run
        load_case(None, [*SHORT, "string.sections.0.tool_joint_od_m=0.22"])


def test_statics_json_arrays_aligned_and_valid():
    r = CliRunner().invoke(cli, ["statics", "--set", "well.td_m=600", "--set", "tools.shaker_positions_m=[200.0]",
                                 "--set", "tools.arrangement=\"single\"", "--set", "drilling.initial_wob_n=250e3",
                                 "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    n = len(d["md_m"])
    for k in ("sinusoidal_critical_n", "helical_critical_n", "buckling_state", "yield_force_n"):
        assert len(d[k]) == n, k
    assert set(d["buckling_state"]) <= set(STATES)
    t, fs, fh = (np.array(d[k]) for k in ("tension_n", "sinusoidal_critical_n", "helical_critical_n"))
    assert np.all((0 < fs) & (fs < fh))
    expect = np.where(-t >= fh, "helical", np.where(-t >= fs, "sinusoidal", "none"))
    assert d["buckling_state"] == expect.tolist() and "helical" in d["buckling_state"]  # 250 kN WOB > F_h
    assert d["buckling"]["helical_length_m"] > 0 and d["buckling"]["deepest_helical_md_m"] == 600.0
    text = CliRunner().invoke(cli, ["statics", "--set", "well.td_m=600", "--set", "tools.shaker_positions_m=[200.0]",
                                    "--set", "tools.arrangement=\"single\"", "--set", "drilling.initial_wob_n=250e3",
                                    "--units", "field"])
    assert text.exit_code == 0 and "deepest helical at 1968.5 ft MD" in text.stdout  # 600 m


def test_td_rows_store_and_surface_weight_to_helical(tmp_path):
    from wormti.io.tdstore import open_td

    out = tmp_path / "td.h5"
    r = CliRunner().invoke(cli, ["td", *sum([["--set", s] for s in SHORT], []), "--depths", "300:600:300",
                                 "--mode", "slackoff", "--mode", "sliding", "--helical-onset", "-o", str(out),
                                 "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    for row in d["rows"]:
        assert {"sinusoidal_length_m", "helical_length_m", "max_compression_ratio", "yielded"} <= set(row)
    st = open_td(out)
    assert st.data["buckling_state"].dtype == np.int8 and st.data["buckling_state"].shape == st.data["md_m"].shape
    assert st.data["buckling_state"][0, -1] == -1  # the 300 m row has no node at 600 m
    # each onset point buckles helically to the search tolerance (1e-9 of the WOB: the ratio to ~1e-8)
    assert [p["max_compression_ratio"] for p in d["helical_onset"]] == pytest.approx([1.0, 1.0], abs=1e-6)
    assert len(st.data["onset_hook_load_n"]) == 2


def test_helical_onset_is_where_the_max_ratio_reaches_one():
    from wormti.numerics.discretise import node_friction
    from wormti.numerics.loadcases import helical_onset, load_cases

    case, _ = load_case(None, ["well.profile=\"build\"", "well.td_m=1500", "well.kickoff_m=300",
                               "well.build_rate_deg_per_30m=3", "well.landing_inc_deg=80", "tools.arrangement=\"none\"",
                               "tools.shaker_positions_m=[]", "drilling.initial_wob_n=0"])
    grid = discretise(case)
    lim = buckling_limits(case, grid)
    mu = node_friction(case, grid).mu_d
    wob, hook, ratio = helical_onset(case, grid, mu, lim)
    assert wob > 0 and ratio == pytest.approx(1.0, abs=1e-6)  # 1e-9 relative in WOB
    import dataclasses

    def at(w):
        c = dataclasses.replace(case, drilling=dataclasses.replace(case.drilling, initial_wob_n=w))
        lc = load_cases(c, grid, ["sliding"], mu)
        return float(np.max(-lc.tension_n[0] / lim.helical_critical_n)), float(lc.hook_load_n[0])

    r_at, h_at = at(wob)
    assert r_at >= 1.0 and h_at == pytest.approx(hook, rel=1e-12)
    assert at(wob * (1 - 1e-6))[0] < 1.0  # just below: not yet helical anywhere


def test_run_results_carry_buckling_from_the_window_min_tension(monkeypatch, tmp_path):
    """A run on the NumPy reference; `helical_fraction` injected into the reduced outputs as the engine's (another
    change adds it there) reaches the results file."""
    import wormti.numerics.outputs as outputs
    from wormti.io.results import open_results, write_results
    from wormti.simulate import simulate

    real = outputs.reduce_outputs

    def with_fraction(raw, base):
        red = real(raw, base)
        red["helical_fraction"] = np.full(red["min_tension_eval_n"].shape, 0.25)
        return red

    monkeypatch.setattr(outputs, "reduce_outputs", with_fraction)
    case, _ = load_case(None, ["well.td_m=300", "tools.shaker_positions_m=[150.0]", "tools.arrangement=\"single\"",
                               "numerics.duration_s=1.2", "numerics.settle_s=0.1", "tools.start_s=0.5",
                               "drilling.initial_wob_n=200e3"])
    res = simulate(case, engine="reference")
    lim = buckling_limits(case, discretise(case))
    for i in range(res.n_instances):
        assert np.array_equal(res.data["buckling_state"][i], buckling_state(res.data["min_tension_eval_n"][i], lim))
    assert res.data["buckling_state"].dtype == np.int8 and np.any(res.data["buckling_state"] == 2)
    s = res.summary(0)
    assert s["helical_length_m"] > 0 and s["max_compression_ratio"] > 1 and s["max_helical_fraction"] == 0.25
    path = write_results(tmp_path / "r.h5", res)
    back = open_results(path)
    assert np.array_equal(back.data["buckling_state"], res.data["buckling_state"])
    assert np.all(back.data["helical_fraction"] == 0.25)
    import h5py

    with h5py.File(path) as f:
        assert f["buckling_state"].attrs["flag_meanings"] == "none sinusoidal helical"
        assert list(f["buckling_state"].attrs["flag_values"]) == [0, 1, 2]
