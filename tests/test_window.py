"""Window statistics (engineering.md §15): every per-node statistic also over the evaluation window."""

from __future__ import annotations

import numpy as np
from helpers import short_case

from wormti.numerics.batch import build_batch
from wormti.numerics.outputs import reduce_outputs
from wormti.simulate import run_raw

TOOLS = ("well.td_m=600", "tools.shaker_positions_m=[150, 300, 450]", "numerics.duration_s=0.6")
PAIRS = {"max_velocity_m_s": "max_velocity_eval_m_s", "rms_velocity_m_s": "rms_velocity_eval_m_s",
         "max_acceleration_m_s2": "max_acceleration_eval_m_s2", "rms_acceleration_m_s2": "rms_acceleration_eval_m_s2",
         "max_tension_n": "max_tension_eval_n", "min_tension_n": "min_tension_eval_n"}


def test_window_statistics_equal_the_whole_run_ones_when_the_window_is_the_whole_run():
    b = build_batch([short_case(*TOOLS, "tools.start_s=0", "numerics.settle_s=0")])
    assert b.k_on[0] == b.k_eval[0] == 0
    for engine in ("reference", "taichi"):
        red = reduce_outputs(run_raw(b, engine), np.array([0]))
        for whole, window in PAIRS.items():
            # the whole-run statistic is folded from the steps before the window (none) and the window's: exact
            np.testing.assert_array_equal(red[whole], red[window], err_msg=f"{engine}: {window}")


def test_window_statistics_exclude_the_start_and_fold_to_the_whole_run():
    b = build_batch([short_case(*TOOLS, "tools.start_s=0.1", "numerics.settle_s=0.2")])
    raw = run_raw(b, "taichi")
    ref = run_raw(b, "reference")
    want = dict(ref.arrays())
    for name, x in raw.arrays():  # the CPU kernel equals the reference bit for bit, new outputs included
        np.testing.assert_array_equal(x, want[name], err_msg=name)
    red = reduce_outputs(raw, np.array([0]))
    assert np.all(red["max_velocity_eval_m_s"] <= red["max_velocity_m_s"])
    assert np.all(red["max_tension_eval_n"] <= red["max_tension_n"])
    assert np.all(red["min_tension_eval_n"] >= red["min_tension_n"])
    # the first slip front lies before the window here: the whole-run maxima exceed the window's somewhere
    assert np.any(red["max_acceleration_eval_m_s2"] < red["max_acceleration_m_s2"])
    # the window's sums are part of the whole run's: sum_v2 (whole) = before + window
    assert np.all(raw.sum_v2 >= raw.sum_v2_eval)
