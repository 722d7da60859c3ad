"""Steady-state check of engineering.md §11: wob_drift_n (second half minus first half of the window), steady."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import SHORT_RUN, recorded_warnings, short_case

from wormti.numerics.batch import build_batch
from wormti.numerics.outputs import (
    RawOutputs,
    UnsteadyWarning,
    reduce_outputs,
    rocked_window,
    steady_mask,
    unsteady_message,
)
from wormti.simulate import run_raw, simulate, simulate_many


def test_drift_of_a_ramp_and_the_band():
    # a WOB rising by 1 N per step over a 100-step window: the halves' means differ by 50 N exactly
    raw = RawOutputs.empty(1, 3, 2)
    wob = np.arange(100.0)
    raw.wob_sum[:], raw.wob_sum_late[:] = wob.sum(), wob[50:].sum()
    raw.n_eval[:], raw.n_late[:] = 100, 50
    red = reduce_outputs(raw, np.array([0]))
    assert red["wob_drift_n"][0] == 50.0 and red["steady"][0] == 1.0  # within 500 N
    # the band: max(2 % |mean|, 500 N)
    assert steady_mask(np.array([999.0, 1001.0, 500.0, 501.0]), np.array([5e4, 5e4, 0.0, 0.0])).tolist() == [
        True, False, True, False]


def test_window_halves_follow_the_steps_and_the_engine_equals_the_reference():
    c = short_case("well.td_m=600", "tools.shaker_positions_m=[150, 300, 450]", "numerics.duration_s=1.0",
                   "numerics.settle_s=0.2", "tools.start_s=0.1")
    b = build_batch([c])
    n_eval = b.n_steps - b.k_eval[0]
    assert b.k_mid[0] == b.k_eval[0] + n_eval // 2
    ref, tai = run_raw(b, "reference"), run_raw(b, "taichi")
    assert tai.wob_sum_late[0] == ref.wob_sum_late[0] and ref.n_late[0] == b.n_steps - b.k_mid[0]
    # the late half's WOB sum from the output series, sampled every step here, equals the accumulator
    c1 = short_case("well.td_m=600", "tools.shaker_positions_m=[150, 300, 450]", "numerics.duration_s=1.0",
                    "numerics.settle_s=0.2", "tools.start_s=0.1",
                    f"numerics.output_interval_s={c.numerics.time_step_s}")
    b1 = build_batch([c1])
    r1 = run_raw(b1, "reference")
    late = r1.wob_n[0, 1:][b1.k_mid[0]:]  # sample s + 1 is the WOB of step s
    assert r1.wob_sum_late[0] == pytest.approx(late.sum(), rel=1e-12)  # one sum, two orders: round-off


@SHORT_RUN
def test_unsteady_runs_warn_with_count_and_duration():
    # the paper's start, 2 s: the tools are still freeing the string, the WOB climbs through the window
    c = short_case()
    with recorded_warnings() as caught:
        res = simulate(c)
    msgs = [str(w.message) for w in caught if issubclass(w.category, UnsteadyWarning)]
    assert res["steady"][0] == 0 and abs(res["wob_drift_n"][0]) > 500.0
    assert len(msgs) == 1 and msgs[0].startswith("1 of 1 instance(s) not steady") and "duration_s = 4" in msgs[0]
    assert "max(2 %, 500 N)" in msgs[0]  # the band steady_mask applies (test_drift_of_a_ramp_and_the_band)
    assert "rocked" not in msgs[0]  # nothing rocks
    # several case lists in one launch: one warning counting the tools-on instances of all of them
    with recorded_warnings() as caught:
        simulate_many([[c], [c]])
    msgs = [str(w.message) for w in caught if issubclass(w.category, UnsteadyWarning)]
    assert len(msgs) == 1 and msgs[0].startswith("2 of 2 instance(s) not steady"), msgs
    # sliding with the tools off: the WOB is WOB_0 throughout, no drift
    s = short_case('drilling.initial_state="sliding"', "drilling.initial_wob_n=2e4")
    res = simulate(s)
    base = int(res["baseline_index"][0])
    assert res["steady"][base] == 1 and abs(res["wob_drift_n"][base]) < 1e-6


def test_a_drifting_rocked_run_says_where_to_open_the_window():
    """A rocked string's WOB builds up for 60-100 s (docs/rotation.md): its unsteady warning says to open the window
    there, not only to double the duration (the NumPy reference: 2 s of the default case, rocked)."""
    c = short_case('rotation.top="rocking"')
    with recorded_warnings() as caught:
        res = simulate(c, engine="reference")
    msgs = [str(w.message) for w in caught if issubclass(w.category, UnsteadyWarning)]
    assert res["steady"][0] == 0
    assert len(msgs) == 1 and "a rocked string's WOB builds up" in msgs[0], msgs
    # the rocking starts at 0 and the tools at 0.5 s: the window opens 100 s after the start and lasts 120 s; the
    # doubled duration (which cannot help a window that opens inside the build-up) is not offered beside it
    assert msgs[0].endswith("(numerics.settle_s = 99.5, numerics.duration_s = 220; docs/rotation.md)")
    assert "duration_s = 4" not in msgs[0]


def test_the_rocked_window_follows_the_rocking_start_and_only_where_the_window_opens_inside_the_build_up():
    """`rocked_window` from each drifting rocked instance's timing (s): the latest start wins; an instance whose
    window already opens past the build-up asks for nothing (only a longer run can help it)."""
    assert rocked_window([0.5], [2.0], [0.0]) == (99.5, 220.0)
    assert rocked_window([0.5], [2.0], [30.0]) == (129.5, 250.0)  # rotation.start_s = 30
    assert rocked_window([0.5, 0.5], [2.0, 2.0], [0.0, 30.0]) == (129.5, 250.0)
    assert rocked_window([0.5], [150.0], [0.0]) is None
    assert rocked_window([0.5, 0.5], [150.0, 2.0], [0.0, 10.0]) == (109.5, 230.0)  # only the early one counts
    late = unsteady_message(np.array([False]), 250.0, rocked=rocked_window([0.5], [150.0], [0.0]))
    assert late.endswith("try numerics.duration_s = 500 or more") and "rocked" not in late


def test_a_version_1_file_opens_with_the_new_datasets_nan(tmp_path):
    import h5py

    from wormti.io.results import ADDED, open_results, write_results

    res = simulate(short_case("numerics.duration_s=1.0", "numerics.settle_s=0.2", "well.td_m=600",
                              "tools.shaker_positions_m=[300]",
                              "tools.arrangement='single'"))
    path = write_results(tmp_path / "r.h5", res)
    with h5py.File(path, "a") as f:
        for k in ADDED:
            del f[k]
        f.attrs["format_version"] = 1
    back = open_results(path)
    for k in ADDED:
        assert back[k].shape == res[k].shape and np.all(np.isnan(back[k]))
    assert back.summary(0)["steady"] is False and np.isnan(back.summary(0)["wob_drift_n"])
