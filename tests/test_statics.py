"""Statics, grid and tool-table physics against the spec's public numbers and closed forms (spec §2, §3, §5, §7, §10).

No time stepping here: discretise / solve_statics / shaker_table only.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import NO_TOOLS
from helpers import paper_case as case

from wormti.model.case import max_stable_time_step_s
from wormti.model.tools import attenuation_per_m
from wormti.numerics.discretise import discretise, shaker_table
from wormti.numerics.statics import solve_statics
from wormti.units import G_M_S2

# pipe of the reference cases (spec §10)
OD, ID, RHO, E, RHO_MUD = 0.127, 0.1086, 7850.0, 210e9, 1200.0
AREA = math.pi / 4 * (OD**2 - ID**2)
G_S = RHO * AREA * G_M_S2 * (1 - RHO_MUD / RHO)


# ----------------------------------------------------------------------------- 1. horizontal_3000


@pytest.fixture(scope="module")
def horizontal_3000():
    c = case()  # the built-in default is horizontal_3000 (with its tools, irrelevant to statics)
    g = discretise(c)
    st = solve_statics(g, c.friction.static, c.drilling.initial_wob_n, 1.0)
    return c, g, st


def test_horizontal_3000_buoyant_weight(horizontal_3000):
    c, g, _ = horizontal_3000
    p = g.n_nodes // 2
    g_s = g.lateral_weight_n[p] / g.cell_m[p]
    # spec prints 222.11: half a unit of its last digit
    assert g_s == pytest.approx(222.11, abs=0.005)
    # and the defining formula rho A g (1 - rho_mud/rho) to round-off (a horizontal well: sin(alpha) = 1)
    assert g_s == pytest.approx(G_S, rel=1e-12)


def test_horizontal_3000_hook_load(horizontal_3000):
    c, g, st = horizontal_3000
    # spec prints -233.2 kN (a push): half a unit of its last digit
    assert st.hook_load_n == pytest.approx(-233.2e3, abs=50.0)
    # discrete march on a horizontal string: the top pushes the full static friction mu_s g_s L (round-off only)
    assert st.hook_load_n == pytest.approx(-c.friction.static * G_S * c.length_m, rel=1e-10)


def test_horizontal_3000_top_displacement(horizontal_3000):
    c, g, st = horizontal_3000
    # spec prints 0.489 m: half a unit of its last digit
    assert st.top_displacement_m == pytest.approx(0.489, abs=5e-4)
    # element tensions are linear in s, so the midpoint sum is exact: mu_s g_s L^2 / (2 EA) to round-off
    assert st.top_displacement_m == pytest.approx(c.friction.static * G_S * c.length_m**2 / (2 * E * AREA), rel=1e-10)
    assert st.displacement_m[-1] == 0.0  # u = 0 at the bit (Eq 17)


def test_horizontal_3000_wave_speed_and_stable_step(horizontal_3000):
    c, g, _ = horizontal_3000
    # spec prints 5172.2 m/s and 9.667e-4 s: half a unit of the last printed digit
    assert g.wave_speed_m_s == pytest.approx(5172.2, abs=0.05)
    assert c.string.sections[0].bar_wave_speed_m_s == pytest.approx(math.sqrt(E / RHO), rel=1e-14)
    assert max_stable_time_step_s(c) == pytest.approx(9.667e-4, abs=5e-8)
    assert max_stable_time_step_s(c) == pytest.approx(5.0 / math.sqrt(E / RHO), rel=1e-14)


def _tvd_build(kickoff, k, landing, s):
    """Closed-form TVD of vertical-to-kickoff, constant build, hold."""
    end = kickoff + landing / k
    if s <= kickoff:
        return s
    if s <= end:
        return kickoff + math.sin(k * (s - kickoff)) / k
    return kickoff + math.sin(landing) / k + (s - end) * math.cos(landing)


@pytest.mark.parametrize("h", [50.0, 13.3, 7.0, 5.0, 2.9])
def test_gravity_sums_to_axial_weight_on_build_well(h):
    """sum g^p = G_t exactly (telescoping control volumes), any h, two sections with a boundary off the grid."""
    kickoff, td, rate, landing = 1290.0, 2600.0, 3.0, 90.0
    c = case(*NO_TOOLS, "well.profile='build'", f"well.kickoff_m={kickoff}", f"well.td_m={td}",
             f"well.build_rate_deg_per_30m={rate}", f"well.landing_inc_deg={landing}",
             f"numerics.node_spacing_m={h}", "numerics.time_step_s=1e-4",
             "string.sections=[{length_m=1777.7}, {od_m=0.165, id_m=0.0714}]")
    g = discretise(c)
    k = rate * math.pi / 180 / 30
    tvd = lambda s: _tvd_build(kickoff, k, landing * math.pi / 180, s)  # noqa: E731
    weight = 0.0
    for top, bottom, sec in c.string.boundaries_m(td):
        g_s = sec.density_kg_m3 * sec.area_m2 * G_M_S2 * (1 - RHO_MUD / sec.density_kg_m3)
        weight += g_s * (tvd(bottom) - tvd(top))
    # "exactly": a telescoping sum of ~N terms of a few 1e4 N, so round-off only (1e-12 relative)
    assert g.gravity_n.sum() == pytest.approx(weight, rel=1e-12)


# ----------------------------------------------------------------------------- 2. build arc, closed form

BUILD_TD = 800.0
BUILD_RATE = 3.0  # deg / 30 m: alpha(L) = 80 deg, still in the build


def _build_case(h, wob, sign):
    return case(*NO_TOOLS, "well.profile='build'", "well.kickoff_m=0", f"well.td_m={BUILD_TD}",
                f"well.build_rate_deg_per_30m={BUILD_RATE}", f"numerics.node_spacing_m={h}",
                "numerics.time_step_s=1e-4", f"drilling.initial_wob_n={wob}",
                f"friction.normal_force_sign='{sign}'")


def closed_form_tension(s, length, k, g, mu, wob, lam):
    """T(s) of dT/ds = lam T + g (mu sin ks - cos ks), T(L) = -WOB0.

    Particular solution T_p = a sin(ks) + b cos(ks): matching cos and sin terms gives
    k a = lam b - g and -k b = lam a + g mu, so b = (lam g - g mu k) / (k^2 + lam^2), a = (lam b - g) / k;
    plus C exp(lam s) with C fixed by the bit condition.
    """
    b = (lam * g - g * mu * k) / (k * k + lam * lam)
    a = (lam * b - g) / k
    tp = lambda x: a * np.sin(k * x) + b * np.cos(k * x)  # noqa: E731
    c = (-wob - tp(length)) * math.exp(-lam * length)
    return tp(s) + c * np.exp(lam * s)


# physical: WOB0 large enough that the whole string is in compression, so g_s sin(a) - T k > 0 everywhere;
# seed: small WOB0 so the string hangs in tension above a short compressed bottom, T k + g_s sin(a) > 0.
READINGS = [("physical", 3e5, -1.0), ("seed", 2e4, +1.0)]


@pytest.mark.parametrize("sign,wob,lam_sign", READINGS, ids=[r[0] for r in READINGS])
def test_build_arc_statics_closed_form(sign, wob, lam_sign):
    k = BUILD_RATE * math.pi / 180 / 30
    errors = []
    for h in (4.0, 2.0, 1.0):
        c = _build_case(h, wob, sign)
        g = discretise(c)
        mu = c.friction.static
        st = solve_statics(g, mu, wob, 1.0 if sign == "physical" else -1.0)
        lam = lam_sign * mu * k
        s = g.s_m
        T = closed_form_tension(s, BUILD_TD, k, G_S, mu, wob, lam)
        # the closed form is only valid on one branch of |.|: check it holds along the whole string
        alpha = k * s
        branch = G_S * np.sin(alpha) - T * k if sign == "physical" else T * k + G_S * np.sin(alpha)
        assert branch.min() > 50.0, f"{sign}: closed form left its branch (min {branch.min():g} N/m)"
        # the discrete contact force sits on the same branch: N_p = g_s sin(a) cell -+ T k cell without the |.|
        signed = (g.lateral_weight_n - st.node_tension_n * g.ka_cell if sign == "physical"
                  else g.lateral_weight_n + st.node_tension_n * g.ka_cell)
        np.testing.assert_allclose(st.normal_force_n, signed, rtol=1e-12, atol=1e-9)
        # interior nodes at common positions (every 4 m); end nodes take their one element (O(h) offset)
        common = np.isclose(np.mod(s, 4.0), 0.0) | np.isclose(np.mod(s, 4.0), 4.0)
        common[[0, -1]] = False
        e_node = np.abs(st.node_tension_n - T)[common].max()
        mid = s[:-1] + g.h_m / 2
        e_elem = np.abs(st.element_tension_n - closed_form_tension(mid, BUILD_TD, k, G_S, mu, wob, lam)).max()
        e_hook = abs(st.hook_load_n - T[0])
        errors.append((e_node, e_elem, e_hook))
    errors = np.array(errors)
    scale = np.abs(T).max()
    # second order: the error ratio when h halves is 4 (observed 3.997..4.000); +-5 % leaves room for the
    # O(h^4) remainder at h = 4 m
    ratios = errors[:-1] / errors[1:]
    assert np.all((ratios > 3.8) & (ratios < 4.2)), ratios
    # and small in absolute terms: at h = 1 m below 1e-6 of the largest tension (observed 7e-8)
    assert errors[-1].max() < 1e-6 * scale


def test_build_arc_statics_seed_and_physical_differ():
    """On a curved well the two readings of Eq 10 give different hook loads (straight wells agree)."""
    hooks = {}
    for sign in ("physical", "seed"):
        c = _build_case(4.0, 2e4, sign)
        st = solve_statics(discretise(c), c.friction.static, 2e4, 1.0 if sign == "physical" else -1.0)
        hooks[sign] = st.hook_load_n
    assert abs(hooks["physical"] - hooks["seed"]) > 100.0  # 612 N here: the readings must not coincide
    c = case(*NO_TOOLS, "well.td_m=1000")
    g = discretise(c)
    a = solve_statics(g, 0.35, 2e4, 1.0)
    b = solve_statics(g, 0.35, 2e4, -1.0)
    np.testing.assert_array_equal(a.element_tension_n, b.element_tension_n)  # straight: |lat| either way


# ----------------------------------------------------------------------------- 6. pulse attenuation and delay

BETA_HAND = 5.4403e-4
"""Eq 14 for the default case by hand: 2/(1200 * 0.1086) * sqrt(pi * 0.02 * 24 / 1200) = 5.44031e-4 1/m."""


def test_attenuation_coefficient_by_hand():
    beta = attenuation_per_m(24.0, 1200.0, 0.1086, 0.02, 1200.0)
    assert beta == pytest.approx(BETA_HAND, rel=1e-5)  # hand value printed to 5 digits
    assert beta == pytest.approx(2 / (1200 * 0.1086) * math.sqrt(math.pi * 0.02 * 24 / 1200), rel=1e-14)


@pytest.mark.parametrize("arrangement", ["earthworm", "multi", "single"])
def test_shaker_table_amplitude_delay_and_split(arrangement):
    xs = [2250.0, 751.3, 1500.0] if arrangement != "single" else [1234.56]
    c = case(f"tools.arrangement='{arrangement}'", f"tools.shaker_positions_m={xs}")
    g = discretise(c)
    t = shaker_table(c, g)
    a_e = math.pi / 4 * ID**2
    p0, t_on, a = 4e6, 0.5, 1200.0
    if arrangement == "earthworm":
        z = np.array([max(xs) - x for x in xs])  # one generator, at the bit-nearest shaker
    else:
        z = np.zeros(len(xs))  # a generator at every shaker
    beta = 2 / (a * ID) * math.sqrt(math.pi * 0.02 * 24 / 1200)
    # products and exponentials of exact inputs: round-off only
    np.testing.assert_allclose(t.distance_m, z, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t.force_amplitude_n, a_e * p0 * np.exp(-beta * z), rtol=1e-12)
    np.testing.assert_allclose(t.delay_s, t_on + z / a, rtol=1e-14)
    # each end of the shaker (x -+ d/2) is split linearly between nodes j, j+1 with weights (1-f, f)
    d = c.tools.shaker_length_m
    np.testing.assert_allclose((t.upper_node + t.upper_frac) * g.h_m, np.array(xs) - d / 2, rtol=1e-13)
    np.testing.assert_allclose((t.lower_node + t.lower_frac) * g.h_m, np.array(xs) + d / 2, rtol=1e-13)
    assert np.all((t.upper_frac >= 0) & (t.upper_frac <= 1) & (t.lower_frac >= 0) & (t.lower_frac <= 1))
    if arrangement == "earthworm":
        # the farthest shaker (1498.7 m uphole) gets exp(-0.8154) = 0.4425 of the generator's force
        assert t.force_amplitude_n[1] / t.force_amplitude_n[0] == pytest.approx(math.exp(-BETA_HAND * 1498.7), rel=1e-4)
