"""Torque and drag (engineering.md §13): hole sections, the load cases against their closed forms, tripping.

Small grids (<= 300 nodes): the marches are exact discrete equilibria, so most checks hold to round-off; the
capstan arc is the one with a discretisation error, checked with its order.
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from helpers import BUILD_WELL_TOML, TD_TAIL_TOML
from helpers import case_from_toml as from_toml

from wormti.errors import InputError
from wormti.model.casefile import CaseError, build_case, case_hash, default_raw, load_case, resolve, resolved_toml
from wormti.model.well import Survey
from wormti.numerics.batch import build_batch
from wormti.numerics.discretise import discretise, node_friction
from wormti.numerics.loadcases import hook_load_table, load_cases, parse_depths, trip
from wormti.numerics.statics import march, solve_initial_state, solve_statics
from wormti.units import G_M_S2

OD, ID, RHO, RHO_MUD = 0.127, 0.1086, 7850.0, 1200.0
G_S = RHO * math.pi / 4 * (OD**2 - ID**2) * G_M_S2 * (1 - RHO_MUD / RHO)

HOLE = """
name = "td"
""" + BUILD_WELL_TOML + """[[string.sections]]
""" + TD_TAIL_TOML + """initial_wob_n = 20000.0
"""


def straight_case(inc_deg: float, length: float = 1000.0, h: float = 10.0, **fluid):
    """A straight hole at `inc_deg` from the surface (a two-station survey)."""
    c, _ = from_toml(HOLE.replace('profile = "build"', 'profile = "horizontal"'))
    a = math.radians(inc_deg)
    well = c.well.__class__(profile="survey", td_m=length, survey=Survey((0.0, length), (a, a), (0.0, 0.0)))
    import dataclasses

    num = dataclasses.replace(c.numerics, node_spacing_m=h)
    fl = dataclasses.replace(c.fluid, **fluid)
    return dataclasses.replace(c, well=well, numerics=num, fluid=fl)


# ----------------------------------------------------------------------------- hole sections in the case


def test_no_hole_resolves_as_before():
    """Without [[well.hole]] or block_weight_n the resolved form has neither key (so hashes do not move)."""
    res = resolve(default_raw())
    assert "hole" not in res["well"] and "block_weight_n" not in res["drilling"]
    c = build_case(res)
    assert c.well.hole == () and c.drilling.block_weight_n == 0.0


def test_hole_resolves_and_round_trips():
    c, res = from_toml(HOLE)
    assert len(c.well.hole) == 2 and c.well.hole[0].cased and not c.well.hole[1].cased
    assert c.well.hole[1].bottom_md_m is None and c.well.hole[1].friction_dynamic is None
    assert res["well"]["hole"][1] == {"diameter_m": 0.2159, "cased": False}  # optional keys stay absent
    again = build_case(resolve(tomllib.loads(resolved_toml(res))))
    assert again == c and case_hash(resolve(tomllib.loads(resolved_toml(res)))) == case_hash(res)
    assert c.drilling.block_weight_n == 150000.0


@pytest.mark.parametrize("edit, match", [
    (lambda r: r["well"]["hole"][0].update(bottom_md_m=-1.0), "bottom_md_m must be > 0"),
    (lambda r: r["well"]["hole"].insert(1, {"bottom_md_m": 700.0}), "not below the section above"),
    (lambda r: r["well"]["hole"][1].update(bottom_md_m=1500.0), "above TD"),
    (lambda r: r["well"]["hole"][0].pop("bottom_md_m"), "only the last hole section may omit it"),
    (lambda r: r["well"]["hole"][0].update(friction_dynamic=0.3), "exceeds static friction"),
    (lambda r: r["well"]["hole"][1].update(friction_dynamic=0.5), "exceeds static friction"),
    (lambda r: r["well"]["hole"][0].update(cased=1), "cased: expected bool"),
    (lambda r: r["well"]["hole"][0].update(diameter=0.2), "did you mean 'diameter_m'"),
    (lambda r: r["well"].update(hole=[]), "at least one"),
    (lambda r: r["drilling"].update(block_weight_n=-5.0), "block_weight_n"),
])
def test_hole_validation(edit, match):
    with pytest.raises(CaseError, match=match):
        from_toml(HOLE, edit)


def test_hole_below_td_is_allowed():
    """A hole deeper than the string (the string tripped out) is valid: sections below the bit hold no node."""
    c, _ = from_toml(HOLE, lambda r: r["well"]["hole"][1].update(bottom_md_m=5000.0))
    assert c.well.hole_bounds_m()[-1][1] == 2000.0


def test_node_friction_per_section():
    """Each node takes its section's coefficients; the cell across the 800 m shoe the length-weighted mean."""
    c, _ = from_toml(HOLE.replace("bottom_md_m = 800.0", "bottom_md_m = 803.0"))
    g = discretise(c)
    nf = node_friction(c, g)
    above, below = g.s_m + g.h_m / 2 <= 803.0, g.s_m - g.h_m / 2 >= 803.0
    assert np.all(nf.mu_d[above] == pytest.approx(0.15, abs=1e-15)) and np.all(nf.mu_d[below] == 0.25)
    assert np.all(nf.mu_s[above] == pytest.approx(0.2, abs=1e-15)) and np.all(nf.mu_s[below] == 0.35)
    (k,) = np.flatnonzero(~above & ~below)  # node at 800 m: 8 m of its 10 m cell is cased
    assert nf.mu_d[k] == pytest.approx(0.8 * 0.15 + 0.2 * 0.25, rel=1e-14)
    assert nf.cased[k] == pytest.approx(0.8, rel=1e-14) and np.all(nf.cased[above] == 1)
    no_hole = node_friction(*[(x, discretise(x)) for x in [from_toml(HOLE, lambda r: r["well"].pop("hole"))[0]]][0])
    assert np.all(no_hole.mu_s == 0.35) and np.all(no_hole.mu_d == 0.25)


def test_initial_state_uses_the_sections_friction():
    """The sliding initial state marches with each node's mu_d: a cased section with mu 0 adds no friction."""
    c, _ = from_toml(HOLE, lambda r: r["well"]["hole"][0].update(friction_dynamic=0.0, friction_static=0.0))
    g = discretise(c)
    st = solve_initial_state(g, c)
    mu = node_friction(c, g).mu_d
    drag = c.fluid.drag_n_s_m2 * g.cell_m * c.drilling.rop_m_s
    assert st.hook_load_n == solve_statics(g, mu, c.drilling.initial_wob_n, 1.0, drag).hook_load_n
    assert np.all(mu[g.s_m + g.h_m / 2 <= 800.0] == 0.0)


DYN = """
name = "dyn"
[well]
profile = "horizontal"
td_m = 400.0
[[well.hole]]
bottom_md_m = 200.0
diameter_m = 0.2445
cased = true
friction_static = 0.0
friction_dynamic = 0.0
[[well.hole]]
diameter_m = 0.2159
[[string.sections]]
[numerics]
node_spacing_m = 10.0
time_step_s = 1e-3
duration_s = 0.3
settle_s = 0.0
output_interval_s = 0.01
[tools]
start_s = 0.05
[drilling]
initial_state = "sliding"
initial_wob_n = 10000.0
"""


def test_dynamics_use_the_sections_friction():
    """Steady sliding with the tools off on a hole whose cased half has friction 0: every node keeps v = ROP,
    the WOB stays WOB_0, and the friction each node applies is mu_d N of its own section (0 in the casing),
    to round-off, in the reference and the Taichi kernel alike."""
    from wormti.engine.reference import Reference
    from wormti.simulate import run_raw

    c, _ = from_toml(DYN)
    b = build_batch([c])
    assert b.mu_d.shape == (1, b.n_nodes) and b.mu_d[0, 0] == 0.0 and b.mu_d[0, -1] == 0.25
    ref = Reference(b)
    for _ in range(50):
        v_new, _, _, wob, ff, nf = ref.step()
    assert np.allclose(v_new, c.drilling.rop_m_s, rtol=1e-9, atol=0) and wob[0] == pytest.approx(1e4, rel=1e-9)
    cased = b.grids[0].s_m + 5.0 <= 200.0
    assert np.all(ff[0, cased] == 0.0)
    assert np.allclose(ff[0], b.mu_d[0] * nf[0], rtol=1e-9, atol=0)  # uphole, mu_d N of the node's own
    assert np.all(b.mu_d[0, ~cased][1:] == 0.25) and b.mu_d[0, ~cased][0] == 0.125  # the shoe's cell: half cased
    raw = run_raw(b, "taichi")
    ref_raw = Reference(b).run()
    assert np.allclose(raw.final_v, ref_raw.final_v, rtol=1e-12, atol=1e-15)
    assert np.allclose(raw.wob_n, 1e4, rtol=1e-9)


def test_hole_with_the_cases_own_friction_changes_nothing():
    """Hole sections that repeat [friction]'s coefficients give the very same batch as no hole (the per-node
    coefficients are the same floats), so the dynamics are bit for bit those of the case without them."""
    with_hole, _ = from_toml(DYN.replace("friction_static = 0.0\nfriction_dynamic = 0.0\n", ""))
    without, _ = from_toml(DYN, lambda r: r["well"].pop("hole"))
    a, b = build_batch([with_hole]), build_batch([without])
    for name in ("mu_s", "mu_d", "r0_n", "tn0_n", "hook_load_n", "u0_top_m"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_batched_march_is_the_single_march():
    """`march` over a batch gives every instance exactly the values of its own march."""
    c, _ = from_toml(HOLE)
    g = discretise(c)
    mu = np.stack([np.full(g.n_nodes, m) for m in (0.1, -0.3, 0.0, 0.25)])
    wob = np.array([0.0, 1e4, -3e4, 2e4])
    te, top = march(g, mu, wob)
    for i in range(4):
        te1, top1 = march(g, mu[i:i + 1], wob[i:i + 1])
        assert np.array_equal(te[i], te1[0]) and top[i] == top1[0]


# ----------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("text", [HOLE, HOLE.replace('profile = "build"', 'profile = "horizontal"')])
def test_frictionless_hook_load_is_the_buoyed_weight(text):
    """mu = 0 on any path: hook load = g_s * TVD + block weight, to round-off (the g^p sum telescopes)."""
    c, _ = from_toml(text)
    tab = hook_load_table(c, ("pickup", "slackoff", "rotating"), (0.0,))
    expected = G_S * float(c.well.tvd(np.array(c.length_m))) + c.drilling.block_weight_n
    assert tab.hook_load_n == pytest.approx(expected, rel=1e-12, abs=1e-6)
    # rotating takes no friction whatever the friction factor
    assert hook_load_table(c, ("rotating",), (None, 0.4)).hook_load_n == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("inc_deg", [0.0, 35.0, 90.0])
def test_straight_inclined_stretch(inc_deg):
    """Straight hole at a: T changes by g_s L (cos a -+ mu sin a) (pick-up +, slack-off -), to round-off: on a
    straight hole N = g_s sin a per cell exactly, whatever the tension."""
    mu, length = 0.3, 1000.0
    c = straight_case(inc_deg, length)
    g = discretise(c)
    lc = load_cases(c, g, ("pickup", "slackoff", "rotating"), np.full(g.n_nodes, mu))
    a = math.radians(inc_deg)
    w = G_S * length
    assert lc.top_tension_n == pytest.approx(
        [w * (math.cos(a) + mu * math.sin(a)), w * (math.cos(a) - mu * math.sin(a)), w * math.cos(a)],
        rel=1e-12, abs=1e-6)
    # pick-up and slack-off symmetric about rotating, exactly where N does not depend on T
    assert lc.top_tension_n[0] - lc.top_tension_n[2] == pytest.approx(lc.top_tension_n[2] - lc.top_tension_n[1],
                                                                      rel=1e-12, abs=1e-6)


def capstan_error(h: float, mu: float = 0.3, pull: float = 1e5) -> tuple[float, float]:
    """Relative error of pick-up and slack-off through a weightless 90 deg arc against F exp(+-mu theta)."""
    c, _ = from_toml(HOLE.replace("kickoff_m = 500.0", "kickoff_m = 0.0").replace("landing_inc_deg = 60.0",
                                                                                 "landing_inc_deg = 90.0")
                     .replace("td_m = 2000.0", "td_m = 900.0")
                     .replace("node_spacing_m = 10.0", f"node_spacing_m = {h}"),
                     lambda r: r["well"].pop("hole"), lambda r: r.setdefault("fluid", {}).update(density_kg_m3=RHO))
    g = discretise(c)
    assert np.all(g.gravity_n == 0) and np.all(g.lateral_weight_n == 0)  # weightless
    theta = math.pi / 2
    _, top = march(g, np.stack([np.full(g.n_nodes, -mu), np.full(g.n_nodes, mu)]), np.array([-pull, -pull]))
    return (top[0] / (pull * math.exp(mu * theta)) - 1, top[1] / (pull * math.exp(-mu * theta)) - 1)


def test_capstan_arc():
    """A weightless arc pulled with F at the bit: T_top = F exp(+-mu theta). The discrete march integrates
    dT/ds = -+mu kappa T with a trapezoid-like rule on cells whose curvature is the chord of the tangent change
    (2 sin(kappa h / 2) instead of kappa h), so the error is O((kappa h)^2): measured 1e-6 at h = 10 m
    (kappa h = 0.017) and 4x smaller at h = 5 m (second order)."""
    e10 = capstan_error(10.0)
    e5 = capstan_error(5.0)
    for a, b in zip(e10, e5):
        assert abs(a) < 1e-5 and abs(b) < 1e-5
        assert abs(a) / abs(b) == pytest.approx(4.0, rel=0.1)


def test_sliding_mode_is_the_slide_march_without_drag():
    """`sliding` = slack-off with initial_wob_n at the bit: the march of the sliding state, no mud drag."""
    c, _ = from_toml(HOLE)
    g = discretise(c)
    mu = node_friction(c, g).mu_d
    lc = load_cases(c, g, ("sliding", "slackoff"))
    assert lc.top_tension_n[0] == solve_statics(g, mu, 2e4, 1.0).hook_load_n
    assert lc.hook_load_n[0] == lc.top_tension_n[0] + 150000.0
    assert lc.top_tension_n[0] < lc.top_tension_n[1]  # the WOB is taken off the hook


# ----------------------------------------------------------------------------- tripping


def test_trip_equals_the_string_built_there():
    """Tripping to a bit depth shortens the top section; below it, the cut goes on from the top."""
    two = HOLE.replace("[[string.sections]]\n", "[[string.sections]]\nlength_m = 1400.0\n[[string.sections]]\n"
                       "od_m = 0.1397\nid_m = 0.0762\n")
    c, _ = from_toml(two)
    for depth, lengths in ((1500.0, (900.0,)), (500.0, ())):
        t = trip(c, depth)
        secs = "".join(f"[[string.sections]]\nlength_m = {ln}\n" for ln in lengths)
        built_text = two.replace("td_m = 2000.0", f"td_m = {depth}").replace(
            "[[string.sections]]\nlength_m = 1400.0\n", secs)
        if depth <= 500:  # bit at the kick-off: a vertical hole
            built_text = built_text.replace('profile = "build"', 'profile = "horizontal"')
        built, _ = from_toml(built_text)
        assert t.string == built.string
        a = hook_load_table(c, ("pickup", "slackoff"), (None, 0.3), [depth])
        b = hook_load_table(built, ("pickup", "slackoff"), (None, 0.3))
        if depth <= 500:  # vertical (no contact, no friction): the lower section's buoyed weight + the block
            hwdp = RHO * G_M_S2 * (1 - RHO_MUD / RHO) * math.pi / 4 * (0.1397**2 - 0.0762**2) * depth
            assert a.hook_load_n == pytest.approx(hwdp + 150000.0, rel=1e-12)
        else:
            assert np.array_equal(a.hook_load_n, b.hook_load_n)


@pytest.mark.parametrize("depth", [0.0, 5.0, 2000.5, -10.0])
def test_impossible_depths(depth):
    c, _ = from_toml(HOLE)
    with pytest.raises(InputError, match="outside the well"):
        hook_load_table(c, bit_depths_m=[depth])


def test_parse_depths():
    assert parse_depths("500:1000:250") == [500.0, 750.0, 1000.0]
    assert parse_depths("500:900:250") == [500.0, 750.0]
    for bad in ("500:1000", "a:b:c", "1000:500:10", "0:10:0"):
        with pytest.raises(InputError, match="START:STOP:STEP"):
            parse_depths(bad)


def test_existing_case_unchanged_by_block_weight_default():
    c, res = load_case(None)
    c2, res2 = load_case(None, ["drilling.block_weight_n=0"])
    assert c == c2 and "block_weight_n" in res2["drilling"] and "block_weight_n" not in res["drilling"]


# ----------------------------------------------------------------------------- measured CSV, store, CLI, calibration

from click.testing import CliRunner  # noqa: E402

from wormti.analysis.tnd import calibrate  # noqa: E402
from wormti.io.measured import read_measured_csv  # noqa: E402
from wormti.io.tdstore import open_td  # noqa: E402
from wormti_cli.main import cli  # noqa: E402

SMALL = HOLE.replace("td_m = 2000.0", "td_m = 1500.0").replace("kickoff_m = 500.0", "kickoff_m = 300.0").replace(
    "bottom_md_m = 800.0", "bottom_md_m = 600.0").replace("friction_dynamic = 0.15\nfriction_static = 0.2\n", "")
KLBF = 4448.2216152605


def synthetic_csv(path, mu=0.27, noise_n=1500.0, per_kind=None, seed=7):
    """Hook loads made by the model itself at friction `mu` (or {cased, open}) plus Gaussian noise, in ft/klbf."""
    c, _ = from_toml(SMALL)
    depths = np.arange(700.0, 1501.0, 100.0)
    rng = np.random.default_rng(seed)
    rows = ["MD (ft)\tHook load (klbf)\tMode"]
    for d in depths:
        t = trip(c, d)
        g = discretise(t)
        nf = node_friction(t, g)
        m = np.full(g.n_nodes, mu) if per_kind is None else nf.cased * per_kind[0] + (1 - nf.cased) * per_kind[1]
        lc = load_cases(t, g, ("pickup", "slackoff", "rotating"), m)
        for mode, h in zip(lc.modes, lc.hook_load_n):
            rows.append(f"{float(d) / 0.3048!r}\t{float(h + rng.normal(0.0, noise_n)) / KLBF!r}\t{mode}")
    path.write_text("\n".join(rows) + "\n")
    return c


def test_calibration_recovers_the_friction(tmp_path):
    """Points made at mu = 0.27 with 1.5 kN noise: the fit returns 0.27 within 3 standard errors (the noise's
    effect on the estimate), and the RMS residual is the noise's size."""
    c = synthetic_csv(tmp_path / "m.csv")
    meas = read_measured_csv(tmp_path / "m.csv")
    assert meas.md_m[0] == pytest.approx(700.0, rel=1e-14) and set(meas.mode) == {"pickup", "slackoff", "rotating"}
    cal = calibrate(c, meas)
    for mode in ("pickup", "slackoff"):
        mu, se = cal.friction[mode]["all"], cal.std_error[mode]["all"]
        assert 0 < se < 0.01 and abs(mu - 0.27) < 3 * se
        assert 500.0 < cal.rms_n[mode] < 3000.0
    assert cal.friction["rotating"] is None
    assert np.allclose(cal.residual_n, cal.modelled_n - meas.hook_load_n)


def test_calibration_per_hole_kind(tmp_path):
    """Cased 0.15, open 0.3 without noise: both returned to the solver's tolerance."""
    c = synthetic_csv(tmp_path / "m.csv", per_kind=(0.15, 0.3), noise_n=0.0)
    cal = calibrate(c, read_measured_csv(tmp_path / "m.csv"), per_hole_kind=True)
    assert cal.friction["slackoff"]["cased"] == pytest.approx(0.15, abs=1e-4)
    assert cal.friction["slackoff"]["open"] == pytest.approx(0.3, abs=1e-4)
    with pytest.raises(InputError, match="needs both cased and open"):
        calibrate(from_toml(SMALL, lambda r: r["well"].pop("hole"))[0], read_measured_csv(tmp_path / "m.csv"), True)


@pytest.mark.parametrize("text, match", [
    ("md_m,weight_kn,mode\n1000,100,pickup\n", "no a hook-load column"),
    ("depth,hook_load_kn,mode\n1000,100,pickup\n", "no a depth column"),
    ("md_m;hook_load_kn\n1000;100\n", "no mode"),
    ("md_m,hook_load_kn,mode\n1000,abc,pickup\n", "row 2: expected numbers"),
    ("md_m,hook_load_kn,mode\n1000,100,tripping\n", "mode 'tripping' is not one of"),
    ("md_m,hook_load_kn,mode\n", "no data rows"),
])
def test_bad_measured_csv(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        read_measured_csv(p)


def test_measured_csv_units(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("# rig data\nHook Load [kN];Bit depth (m);Operation\n100;1000;PU\n50;1000;slack-off\n")
    m = read_measured_csv(p)
    assert list(m.hook_load_n) == [1e5, 5e4] and list(m.md_m) == [1000.0, 1000.0]
    assert m.mode == ("pickup", "slackoff")


def test_cli_td_json_store_and_broomstick(tmp_path):
    import xarray as xr

    case = tmp_path / "c.toml"
    case.write_text(SMALL)
    synthetic_csv(tmp_path / "m.csv")
    out, fig = tmp_path / "td.h5", tmp_path / "b.png"
    r = CliRunner().invoke(cli, ["td", str(case), "--friction", "0.2", "--friction", "0.3", "--depths",
                                 "1000:1500:250", "--measured", str(tmp_path / "m.csv"), "-o", str(out), "--plot",
                                 str(fig), "--json"])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)
    assert len(obj["rows"]) == 3 * 2 * 3 and set(obj["rows"][0]) == {
        "mode", "friction", "bit_depth_m", "hook_load_n", "sinusoidal_length_m", "helical_length_m",
        "deepest_helical_md_m", "max_compression_ratio", "max_yield_ratio", "yielded", "surface_torque_n_m",
        "over_torque_limit", "max_torsion_ratio", "max_torsion_md_m", "max_von_mises_ratio", "max_von_mises_md_m",
        "make_up_torque_exceeded", "deepest_make_up_exceeded_md_m"}
    st = open_td(out)
    assert np.array_equal(st.data["hook_load_n"], [row["hook_load_n"] for row in obj["rows"]])
    ds = xr.open_dataset(out, engine="h5netcdf")
    assert ds["tension_n"].dims == ("row", "node") and ds["tension_n"].attrs["units"] == "N"
    assert ds["torque_n_m"].dims == ("row", "node") and ds["torque_n_m"].attrs["units"] == "N m"
    assert ds["measured_hook_load_n"].dims == ("point",) and fig.exists()
    # profiles padded with NaN past each row's bit: the 1000 m rows are shorter than the 1500 m ones
    assert np.isnan(ds["md_m"].values[0, -1]) and not np.isnan(ds["md_m"].values[-1, -1])
    ds.close()
    r = CliRunner().invoke(cli, ["plot", "broomstick", str(out), "-o", str(tmp_path / "b2.png")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "b2.png").exists()
    # the default: pickup, slackoff, rotating at TD with the case's friction
    r = CliRunner().invoke(cli, ["td", str(case), "--json"])
    assert [row["mode"] for row in json.loads(r.stdout)["rows"]] == ["pickup", "slackoff", "rotating"]


def test_cli_calibrate_writes_a_case(tmp_path):
    case = tmp_path / "c.toml"
    case.write_text(SMALL)
    synthetic_csv(tmp_path / "m.csv")
    cal_toml = tmp_path / "cal.toml"
    r = CliRunner().invoke(cli, ["td", "calibrate", str(case), str(tmp_path / "m.csv"), "-o", str(cal_toml),
                                 "--plot", str(tmp_path / "cal.png"), "--json"])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)
    assert len(obj["points"]) == 27 and obj["written_mode"] == "slackoff"
    c2, _ = load_case(cal_toml)
    assert c2.friction.dynamic == pytest.approx(obj["friction"]["slackoff"]["all"], abs=1e-6)
    assert (tmp_path / "cal.png").exists()


@pytest.mark.parametrize("args, match", [
    (["--depths", "0:100:50"], "outside the well"),
    (["--depths", "1000"], "START:STOP:STEP"),
    (["--measured", "nope.csv"], "cannot read"),
    (["--plot", "x.txt"], "must end in"),
    (["--mode", "tripping"], "tripping"),
])
def test_cli_td_bad_input(tmp_path, args, match):
    case = tmp_path / "c.toml"
    case.write_text(SMALL)
    r = CliRunner().invoke(cli, ["td", str(case), *args, "-o", str(tmp_path / "t.h5")])
    assert r.exit_code == 2 and match in r.output and not (tmp_path / "t.h5").exists()


def test_the_docs_torque_and_drag_example(tmp_path):
    """The [[well.hole]] case of docs/td.md is real input, and its measured-CSV example reads."""
    import re
    from pathlib import Path

    text = Path("docs/td.md").read_text()
    block = next(b for b in re.findall(r"```toml\n(.*?)```", text, flags=re.S) if b.startswith('name = "td_example"'))
    (tmp_path / "c.toml").write_text(block)
    c, _ = load_case(tmp_path / "c.toml")
    assert c.well.hole[0].cased and c.drilling.block_weight_n == 350000.0
    csv_block = re.search(r"\n```\n(MD \(ft\).*?)```", text, flags=re.S).group(1)
    (tmp_path / "m.csv").write_text(csv_block)
    assert read_measured_csv(tmp_path / "m.csv").mode == ("pickup", "slackoff", "rotating")


def test_cli_calibrate_bad_depth_is_refused_first(tmp_path):
    case = tmp_path / "c.toml"
    case.write_text(SMALL)
    (tmp_path / "m.csv").write_text("md_m,hook_load_kn,mode\n1000,300,pickup\n1600,300,pickup\n")
    r = CliRunner().invoke(cli, ["td", "calibrate", str(case), str(tmp_path / "m.csv"), "-o", str(tmp_path / "c.toml2"
                                                                                                   ".toml")])
    assert r.exit_code == 2 and "1600 m is outside the well" in r.output


def test_td_in_field_units():
    """`wormti td --units field` prints feet and klbf (the --json rows stay SI)."""
    args = ["td", "--set", "well.td_m=600", "--set", "tools.shaker_positions_m=[200.0, 400.0]", "--mode", "pickup"]
    si = CliRunner().invoke(cli, [*args, "--json"])
    field = CliRunner().invoke(cli, [*args, "--units", "field"])
    assert si.exit_code == 0 and field.exit_code == 0, (si.output, field.output)
    row = json.loads(si.stdout)["rows"][0]
    line = next(ln for ln in field.stdout.splitlines() if ln.strip().startswith("pickup"))
    depth_ft, hook_klbf = (float(x) for x in line.split()[2:4])
    assert "bit depth (ft)" in field.stdout and "hook load (klbf)" in field.stdout
    assert depth_ft == pytest.approx(row["bit_depth_m"] / 0.3048, abs=0.05)  # printed to 0.1 ft
    assert hook_klbf == pytest.approx(row["hook_load_n"] / 4448.2216152605, abs=0.05)  # printed to 0.1 klbf


def test_concatenated_tables_keep_each_rows_profile_padded_to_the_widest():
    """Tables at different bit depths joined: every row's values and profile as in its own table, the shorter
    profiles padded with NaN (buckling states with -1) past their bit."""
    from wormti.analysis.tnd import concat_tables

    c, _ = from_toml(SMALL)
    a = hook_load_table(c, ("pickup",), (0.2,), [1000.0])
    b = hook_load_table(c, ("slackoff", "rotating"), (0.3,), [1500.0])
    t = concat_tables([a, b])
    na, nb = a.md_m.shape[1], b.md_m.shape[1]
    assert na < nb and t.md_m.shape == (3, nb) and t.mode == ["pickup", "slackoff", "rotating"]
    np.testing.assert_array_equal(t.hook_load_n, np.r_[a.hook_load_n, b.hook_load_n])
    np.testing.assert_array_equal(t.tension_n[:1, :na], a.tension_n)
    np.testing.assert_array_equal(t.tension_n[1:], b.tension_n)
    assert np.all(np.isnan(t.tension_n[0, na:])) and np.all(t.buckling_state[0, na:] == -1)
    assert t.rows() == a.rows() + b.rows()


def test_calibration_result_reports_what_it_fitted(tmp_path):
    """`calibrate_case`: the summary names each mode's fit and the written case takes the slack-off friction."""
    from wormti.analysis.tnd import calibrate_case

    c, res = from_toml(SMALL)
    synthetic_csv(tmp_path / "m.csv")
    meas = read_measured_csv(tmp_path / "m.csv")
    r = calibrate_case(c, res, meas, case_output=tmp_path / "cal.toml", source="m.csv")
    assert r.store is None and r.written_mode == "slackoff"
    assert load_case(tmp_path / "cal.toml")[0].friction.dynamic == pytest.approx(
        r.fit.friction["slackoff"]["all"], abs=1e-6)
    lines = dict(r.summary())
    assert lines["case"] == "td: 27 measured points from m.csv" and lines["rotating"].startswith("no axial friction")
    mu = r.fit.friction["pickup"]["all"]
    assert lines["pickup"].startswith(f"friction all {mu:.4f} +- ")
    assert [p["residual_n"] for p in r.points()] == pytest.approx(list(r.fit.residual_n), rel=0, abs=0)
    assert r.written() == [("calibrated", f"{tmp_path / 'cal.toml'}  (slackoff friction as the dynamic coefficient)")]
