"""wormti.analysis on synthetic arrays with known answers: steady state, stick-slip, action distance,
friction released, selection, and the paper-agreement verdicts."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from wormti import analysis as an
from wormti.io.results import Results
from wormti_paper import claims as pc

# ----------------------------------------------------------------------------- series


def test_running_mean_trailing_window():
    t = np.arange(6.0)
    x = np.array([0.0, 2.0, 4.0, 6.0, 8.0, 10.0])
    # window 2 s: samples in (t - 2, t] -> the last two
    np.testing.assert_allclose(an.running_mean(t, x, 2.0), [0, 1, 3, 5, 7, 9])
    np.testing.assert_allclose(an.running_mean(t, x, 100.0), np.cumsum(x) / np.arange(1, 7))


def test_steady_state_of_an_exponential_approach():
    t = np.linspace(0, 20, 2001)
    x = 100.0 * (1 - np.exp(-t / 2.0)) + 0.5 * np.sin(2 * np.pi * 24 * t)
    st = an.steady_state(t, x, final_window_s=4.0, rel_tol=0.05, smooth_s=1.0)
    assert st.reached
    assert abs(st.final_mean - 100.0) < 0.2
    assert st.band == pytest.approx(0.05 * st.final_mean)
    # trailing 1 s mean of 100(1 - e^{-t/2}) is within 5 % of 100 from about t = 6.9 s on
    assert 6.0 < st.time_s < 8.0


def test_steady_state_never_reached_on_a_ramp():
    t = np.linspace(0, 10, 1001)
    st = an.steady_state(t, t.copy(), final_window_s=2.0)
    # running mean over 2 s is t - 1; the band around 9 is +-0.45: entered at 9.55 s, after the window starts
    assert not st.reached
    assert st.time_s == pytest.approx(9.55, abs=0.02)


def test_steady_state_constant_and_bad_input():
    t = np.linspace(0, 1, 11)
    st = an.steady_state(t, np.full(11, 3.0))
    assert st.reached and st.time_s == 0.0
    with pytest.raises(an.AnalysisError):
        an.steady_state(t, np.ones(5))
    with pytest.raises(an.AnalysisError):
        an.steady_state(t, np.ones(11), final_window_s=5.0)


def test_stick_slip_cycles_counts_breakaways():
    v = np.array([0, 0, 0.1, 0.2, 0, 0, -0.3, 0, 0, 1e-9])
    assert an.stick_slip_cycles(v, tol_m_s=1e-6) == 2
    assert an.stick_slip_cycles(np.ones(5)) == 0


def test_oscillation_cycles_of_a_sine_and_noise():
    t = np.linspace(0, 1, 2001)
    assert an.oscillation_cycles(np.sin(2 * np.pi * 5 * t), 0.5) == 5
    rng = np.random.default_rng(0)
    noisy = 10 + 0.01 * rng.standard_normal(500)
    assert an.oscillation_cycles(noisy, 0.5) == 0          # noise below the hysteresis is ignored
    sawtooth = np.tile(np.r_[np.linspace(0, 1, 20), 0.0], 7)
    assert an.oscillation_cycles(sawtooth, 0.3) == 7


def test_fluctuation():
    assert an.fluctuation([1.0, 3.0]) == pytest.approx(0.5)
    assert np.isnan(an.fluctuation([0.0, 0.0]))


# ----------------------------------------------------------------------------- along the string


def test_cell_lengths_half_cells_at_ends():
    np.testing.assert_allclose(an.cell_lengths([0, 5, 10, 15]), [2.5, 5, 5, 2.5])
    np.testing.assert_allclose(an.cell_lengths([0, 5, np.nan]), [2.5, 2.5, 0])
    assert an.cell_lengths([0, 5, 10]).sum() == 10


def test_action_distances():
    md = np.arange(0.0, 101.0, 10.0)                       # 0..100 m
    rms = np.zeros(md.size)
    rms[(md >= 20) & (md <= 50)] = 0.01
    rms[(md >= 70) & (md <= 90)] = 0.005
    rop = 0.001
    r = an.action_distances(md, rms, [30.0, 82.0, 60.0, np.nan], rop)
    np.testing.assert_array_equal(r[0], [20, 50])
    np.testing.assert_array_equal(r[1], [70, 90])          # 82 m -> nearest node 80 m
    assert np.all(np.isnan(r[2])) and np.all(np.isnan(r[3]))
    # overlapping ranges merge: both shakers report the same range
    rms[:] = 0.01
    r = an.action_distances(md, rms, [30.0, 80.0], rop)
    np.testing.assert_array_equal(r, [[0, 100], [0, 100]])


def test_friction_released():
    md = np.linspace(0, 100, 21)                           # 5 m cells, 100 m in all
    fn = np.full(md.size, 200.0)                           # N/m
    assert an.friction_released(md, fn, 0.35, 0.25) == pytest.approx(0.1 * 200 * 100)
    half = md <= 50                                        # nodes 0..50 m: cells 2.5 + 10 * 5 = 52.5 m
    assert an.friction_released(md, fn, 0.35, 0.25, half) == pytest.approx(0.1 * 200 * 52.5)
    # the paper's quasi-static figure for horizontal_3000: (mu_s - mu_d) g_s L = 0.1 * 222.11 * 3000 = 66.6 kN
    md = np.linspace(0, 3000, 601)
    assert an.friction_released(md, np.full(601, 222.11), 0.35, 0.25) == pytest.approx(66633, rel=1e-4)


# ----------------------------------------------------------------------------- synthetic Results


CASE_TOML = 'name = "synthetic"\n[well]\nprofile = "horizontal"\ntd_m = 100.0\n[drilling]\nrop_m_s = 0.002\n'


def fake(n: int, *, columns=None, wob_mean=None, arrangement=None, n_shakers=None, baseline=None, drag=None,
         column_values=None, t_end=4.0, positions=None, wob_max=None, wob_std=None, wob_min=None, delta=None):
    """A Results with n instances on 21 nodes (0..100 m) and 41 samples, all datasets the verdicts read."""
    t = np.linspace(0, t_end, 41)
    md = np.linspace(0, 100, 21)
    base = np.zeros(n, np.int8) if baseline is None else np.asarray(baseline, np.int8)
    wm = np.arange(n, dtype=float) * 1e3 if wob_mean is None else np.asarray(wob_mean, float)
    pos = np.full((n, 3), np.nan) if positions is None else np.asarray(positions, float)
    rng = np.random.default_rng(1)
    data = {
        "wob_n": wm[:, None] + 10 * rng.standard_normal((n, t.size)),
        "top_velocity_m_s": np.zeros((n, t.size)), "stuck_fraction": np.where(base[:, None] == 1, 1.0, 0.5)
        * np.ones((n, t.size)),
        "max_velocity_m_s": np.ones((n, md.size)), "rms_velocity_m_s": np.ones((n, md.size)) * 0.01,
        "rms_acceleration_m_s2": np.ones((n, md.size)), "max_acceleration_m_s2": np.ones((n, md.size)),
        "static_normal_force_n_per_m": np.full((n, md.size), 200.0),
        "wob_mean_n": wm, "wob_max_n": wm + 5 if wob_max is None else np.asarray(wob_max, float),
        "wob_min_n": wm - 5 if wob_min is None else np.asarray(wob_min, float),
        "wob_std_n": np.ones(n) if wob_std is None else np.asarray(wob_std, float),
        "delta_wob_n": wm if delta is None else np.asarray(delta, float),
        "is_baseline": base, "n_shakers": np.asarray(n_shakers if n_shakers is not None else [3] * n),
        "shaker_positions_m": pos, "eval_start_s": np.full(n, 1.0), "start_s": np.full(n, 0.5),
        "friction_static": np.full(n, 0.35), "friction_dynamic": np.full(n, 0.25),
        "drag_n_s_m2": np.full(n, 50.0) if drag is None else np.asarray(drag, float),
        "frequency_hz": np.full(n, 24.0),
    }
    strings = {"arrangement": list(arrangement) if arrangement is not None else ["earthworm"] * n}
    attrs = {"case_toml": CASE_TOML, "sweep_name": "syn", "sweep_hash": "abcdef0123456789"}
    cols = {k: np.asarray(v) for k, v in (columns or {}).items()}
    attrs["swept_keys"] = json.dumps(list(cols))
    return Results(time_s=t, md_m=md, data=data, strings=strings, attrs=attrs, columns=cols,
                   column_values=dict(column_values or {}))


def test_select_instances_by_keys_lists_and_baselines():
    r = fake(5, arrangement=["single", "multi", "earthworm", "earthworm", "none"], baseline=[0, 0, 0, 0, 1],
             columns={"fluid.drag_n_s_m2": [1.0, 50.0, 50.0, 1.0, np.nan],
                      "tools.shaker_positions_m": [0, 1, 1, 2, -1]},
             column_values={"tools.shaker_positions_m": [[80.0], [20.0, 50.0, 80.0], [10.0, 50.0, 90.0]]})
    np.testing.assert_array_equal(an.select_instances(r, ["fluid.drag_n_s_m2=50"]), [1, 2])
    np.testing.assert_array_equal(an.select_instances(r, ["fluid.drag_n_s_m2=50", "arrangement=multi"]), [1])
    np.testing.assert_array_equal(an.select_instances(r, ["instance=0", "instance=3"]), [0, 3])
    np.testing.assert_array_equal(an.select_instances(r, ["is_baseline=1"]), [4])
    np.testing.assert_array_equal(an.select_instances(r, ["is_baseline=false"]), [0, 1, 2, 3])
    np.testing.assert_array_equal(an.select_instances(r, ["tools.shaker_positions_m=1"]), [1, 2])
    np.testing.assert_array_equal(an.select_instances(r, ["tools.shaker_positions_m=[10, 50, 90]"]), [3])
    np.testing.assert_array_equal(an.select_instances(r, ["frequency_hz=24"]), [0, 1, 2, 3, 4])
    with pytest.raises(an.AnalysisError, match="matches no instance"):
        an.select_instances(r, ["arrangement=single", "fluid.drag_n_s_m2=50"])
    with pytest.raises(an.AnalysisError, match="no such key"):
        an.select_instances(r, ["nope=1"])
    with pytest.raises(an.AnalysisError, match="key=value"):
        an.select_instances(r, ["instance"])
    assert an.display_values(r, "tools.shaker_positions_m")[3] == (10.0, 50.0, 90.0)
    assert an.display_values(r, "fluid.drag_n_s_m2")[4] is None


def test_stick_slip_and_shaker_measures_of_a_results():
    r = fake(2, positions=[[20.0, 50.0, np.nan], [np.nan] * 3], wob_mean=[10e3, 20e3])
    r.data["top_velocity_m_s"][0, 10:] = np.tile([0.0, 0.0, 0.1, 0.1], 8)[:31]
    s = an.stick_slip(r, 0)
    assert s["stuck_fraction_mean"] == 0.5
    assert s["top_stick_slip_cycles"] == 8                 # window t >= 1 s: 31 samples, onsets at 2, 6, .. 30
    assert s["wob_fluctuation"] == pytest.approx(np.std(r.data["wob_n"][0][10:]) / np.mean(r.data["wob_n"][0][10:]))
    assert an.rop_of(r) == 0.002
    m = an.shaker_measures(r, 0)
    np.testing.assert_array_equal(m["action_ranges_m"], [[0, 100], [0, 100]])
    assert m["friction_released_n"] == pytest.approx(0.1 * 200 * 100)
    assert m["sliding_fraction"] == 1.0
    with pytest.raises(an.AnalysisError, match="does not exist"):
        an.stick_slip(r, 5)


def test_steady_summary_counts_instances():
    r = fake(3, baseline=[0, 0, 1], wob_mean=[10e3, 20e3, 0])
    s = an.steady_summary(r)
    assert s["instances"] == 2 and s["steady"] == 2


# ----------------------------------------------------------------------------- verdicts

ARR = ["single", "earthworm", "multi", "earthworm", "none"]
NSH = [1, 3, 3, 5, 0]


def test_verdict_arrangements_order():
    good = fake(5, arrangement=ARR, n_shakers=NSH, wob_mean=[10e3, 20e3, 30e3, 40e3, 0], baseline=[0, 0, 0, 0, 1])
    claims = pc.verdict_arrangements(good)
    assert claims[0].figure == "Fig 4" and claims[0].verdict == pc.AGREES
    assert claims[0].numbers["drag (n/a)"]["order_worst_to_best"][0] == "BHA-1 single"
    assert claims[1].verdict == pc.AGREES                  # stuck fraction 0.5 < baseline's 1.0
    bad = fake(5, arrangement=ARR, n_shakers=NSH, wob_mean=[40e3, 30e3, 20e3, 10e3, 0], baseline=[0, 0, 0, 0, 1])
    assert pc.verdict_arrangements(bad)[0].verdict == pc.DISAGREES
    # per drag: one drag in order, one not -> partly
    two = fake(10, arrangement=ARR * 2, n_shakers=NSH * 2, baseline=[0, 0, 0, 0, 1] * 2,
               wob_mean=[10e3, 20e3, 30e3, 40e3, 0, 40e3, 30e3, 20e3, 10e3, 0],
               columns={"fluid.drag_n_s_m2": [1.0] * 4 + [np.nan] + [50.0] * 4 + [np.nan]},
               drag=[1.0] * 5 + [50.0] * 5)
    assert pc.verdict_arrangements(two)[0].verdict == pc.PARTLY


def test_verdict_amplitude_monotonic():
    amps = [1e6, 2e6, 4e6]
    r = fake(3, columns={"tools.pressure_amplitude_pa": amps}, wob_mean=[10e3, 20e3, 30e3])
    for k, fl in enumerate([0.3, 0.2, 0.1]):
        r.data["wob_n"][k] = r.data["wob_mean_n"][k] * (1 + fl * np.sign(np.sin(np.arange(41))))
        r.data["stuck_fraction"][k] = 0.5 - 0.1 * k
    c = pc.verdict_amplitude(r)[0]
    assert c.verdict == pc.AGREES and c.numbers["drag (n/a)"]["amplitude_mpa"] == [1, 2, 4]
    assert "fall at 1 of 1" in c.finding
    r = fake(3, columns={"tools.pressure_amplitude_pa": amps}, wob_mean=[10e3, 30e3, 20e3])
    assert pc.verdict_amplitude(r)[0].verdict == pc.DISAGREES


def test_verdict_frequency_interior_optimum():
    f = [12.0, 48.0, 96.0, 192.0]
    r = fake(4, columns={"tools.frequency_hz": f}, wob_mean=[1e3, 3e3, 4e3, 2e3])
    c = pc.verdict_frequency(r)[0]
    assert c.verdict == pc.AGREES and c.numbers["drag (n/a)"]["optimum_hz"] == 96.0
    r = fake(4, columns={"tools.frequency_hz": f}, wob_mean=[1e3, 2e3, 3e3, 4e3])
    c = pc.verdict_frequency(r)[0]
    assert c.verdict == pc.DISAGREES and "192 Hz" in c.finding


def test_verdict_wriggle():
    fs, amps = [2.0, 6.0, 10.0], [1e6, 4e6]
    F, A = np.meshgrid(fs, amps, indexing="ij")
    r = fake(6, columns={"tools.frequency_hz": F.ravel(), "tools.pressure_amplitude_pa": A.ravel()},
             delta=(F * A * 1e-3).ravel())
    assert pc.verdict_wriggle(r)[0].verdict == pc.AGREES
    r.data["delta_wob_n"] = (A / F * 1e-3).ravel()        # rises with amplitude, falls with frequency
    assert pc.verdict_wriggle(r)[0].verdict == pc.PARTLY


def test_verdict_spacing_and_action_distance():
    r = fake(3, columns={"tools.shaker_spacing_m": [10.0, 20.0, 30.0]}, wob_max=[30e3, 20e3, 10e3],
             wob_std=[3e3, 2e3, 1e3], positions=[[80, 70, 60], [80, 60, 40], [80, 50, 20]])
    c, act = pc.verdict_spacing(r)
    assert c.verdict == pc.AGREES
    # RMS v above the ROP everywhere: each range is the whole string, no finite action distance
    assert act.verdict == pc.DISAGREES and act.numbers["drag (n/a)"]["10 m"]["action_ranges_m"][0] == [0, 100]
    md = r.md_m
    for k, pos in enumerate(r.data["shaker_positions_m"]):
        near = np.min(np.abs(md[:, None] - pos[None, :]), axis=1) <= 5.0
        r.data["rms_velocity_m_s"][k] = np.where(near, 0.01, 0.0)
        r.data["rms_acceleration_m_s2"][k] = np.where(near, 2.0, 0.5)
    c, act = pc.verdict_spacing(r)
    assert act.verdict == pc.AGREES
    n = act.numbers["drag (n/a)"]
    assert n["30 m"]["action_ranges_m"] == [[75, 85], [45, 55], [15, 25]]
    assert n["30 m"]["rms_acceleration_half_ranges_m"] == [[75, 85], [45, 55], [15, 25]]
    assert n["30 m"]["friction_released_kn"] == pytest.approx(0.1 * 200 * 45 * 1e-3, abs=0.01)  # 9 nodes of 5 m
    r.data["wob_std_n"] = np.array([1e3, 2e3, 3e3])
    assert pc.verdict_spacing(r)[0].verdict == pc.DISAGREES


def test_verdict_phase_lag_little_effect():
    r = fake(4, columns={"fluid.pulse_speed_m_s": [1171.875, 1153.8, 1136.4, 1119.4]},
             wob_mean=[50e3, 50.5e3, 49.8e3, 50.2e3])
    assert pc.verdict_phase_lag(r)[0].verdict == pc.AGREES
    r.data["wob_mean_n"] = np.array([50e3, 60e3, 50e3, 40e3])
    assert pc.verdict_phase_lag(r)[0].verdict == pc.DISAGREES


def test_verdict_optimization():
    tables = {"iterate_search": np.array([0, 0, 0, 1]),
              "iterate_positions_m": np.array([[1740, 2945, 3700], [2200, 3100, 3800], [2684, 3300, 3921],
                                               [100, 200, 300.0]]),
              "iterate_delta_wob_n": np.array([40e3, 60e3, 70e3, 0.0]),
              "iterate_step": np.array([0.0, 0.5, 0.25, 0.0])}
    gain, close = pc.verdict_optimization(tables, {"summary": json.dumps({"reason": "stationary"})})
    assert gain.verdict == pc.AGREES and gain.numbers["gain_kn"] == 30.0
    assert gain.numbers["iterations"] == 2  # accepted moves of search 0
    assert gain.numbers["final_m"] == [2684, 3300, 3921]
    assert close.verdict == pc.AGREES
    tables["iterate_positions_m"][2] = [1000, 2000, 3800]
    gain, close = pc.verdict_optimization(tables, {})
    assert gain.verdict == pc.PARTLY and close.verdict == pc.DISAGREES


def test_verdict_needs_the_swept_key():
    with pytest.raises(an.AnalysisError, match="does not sweep"):
        pc.verdict_frequency(fake(2))


def _paper_text() -> str | None:
    here = Path(__file__).resolve().parents[1]
    for p in (here / "shared" / "paper", here.parent / "shared" / "paper"):
        f = p / "earthworm-like-vibration-drilling.txt"
        if f.is_file():
            return f.read_text()
    return None


def test_quotes_are_the_papers_sentences():
    text = _paper_text()
    if text is None:
        pytest.skip("the paper's text is not available here")
    flat = re.sub(r"\s+", " ", text)
    for name, q in pc.QUOTES.items():
        assert re.sub(r"\s+", " ", q) in flat, name
