"""The rotation's outputs (engineering.md §18) in the results file, `wormti run`'s summary and `--json`, `wormti table`
and the WOB figure; the files, summaries and figures of runs that do not turn stay as they were."""

from __future__ import annotations

import json
import warnings

import h5py
import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner
from helpers import short_case

from wormti import open_results, simulate, write_results
from wormti.analysis.inventory import display_table
from wormti.analysis.turning import rotation_lines, rotation_text
from wormti.io.results import ROTATION_DATASETS, ROTATION_SERIES, ROTATION_SUMMARY, SCHEMA
from wormti.numerics.outputs import UnsteadyWarning
from wormti.units import FT_TO_M, LBF_TO_N
from wormti.viz.canvas import close
from wormti.viz.wob import wob_plot
from wormti_cli.main import cli

SHORT = ("well.td_m=1000", "numerics.node_spacing_m=10", "numerics.duration_s=2", "numerics.settle_s=0.5",
         "tools.shaker_positions_m=[250.0, 500.0, 750.0]")
ROCKING = ("rotation.top='rocking'", "rotation.rocking_amplitude_deg=180", "rotation.rocking_period_s=4")
CLI_SHORT = [a for s in SHORT for a in ("--set", s.replace(" ", ""))]
UNITS = {"surface_torque_n_m": "N m", "top_rotation_rad": "rad", "bit_rotation_rad": "rad", "top_omega_rad_s": "rad/s",
         "bit_omega_rad_s": "rad/s", "max_omega_rad_s": "rad/s", "rms_omega_rad_s": "rad/s",
         "surface_torque_mean_n_m": "N m", "surface_torque_max_n_m": "N m", "toolface_excursion_deg": "deg",
         "rotation_start_s": "s", "rotation_ramp_s": "s"}


@pytest.fixture(scope="module")
def runs():
    """A batch of a fixed-top case and a rocking one (each with its baseline), and a run that does not turn."""
    with warnings.catch_warnings():  # 2 s runs: the means may still drift
        warnings.simplefilter("ignore", UnsteadyWarning)
        mixed = simulate([short_case(*SHORT), short_case(*SHORT, *ROCKING)], engine="reference")
        still = simulate(short_case(*SHORT), engine="reference")
    return mixed, still


def test_the_new_datasets_have_dims_and_units():
    for name, unit in UNITS.items():
        dims = SCHEMA[name][0]
        assert SCHEMA[name][1] == unit, name
        assert dims == (("instance", "time_s") if name in ROTATION_SERIES else ("instance", "md_m")
                        if name in ("max_omega_rad_s", "rms_omega_rad_s") else ("instance",)), name
    assert "axial" in SCHEMA["effective_friction"][2] and "axial" in SCHEMA["effective_friction_string"][2]


def test_only_the_instances_that_turn_have_values(runs):
    mixed, _ = runs
    turning = [mixed.turns(i) for i in range(mixed.n_instances)]
    assert turning == [False, True, False, True]  # the cases, then their baselines
    for name in ROTATION_DATASETS:
        if name == "rotary_speed_rpm":  # a rocking top has none
            assert np.all(np.isnan(mixed[name]))
            continue
        v = mixed[name]
        for i, t in enumerate(turning):
            assert np.all(np.isfinite(v[i])) == t and np.all(np.isnan(v[i])) != t, (name, i)
    assert mixed["rocking_amplitude_deg"][1] == 180.0 and mixed["rocking_period_s"][1] == 4.0
    assert mixed["rotation_start_s"][1] == 0.0 and mixed["rotation_ramp_s"][1] == 0.0  # the defaults
    # the reductions: the window's peak |torque| bounds its mean, the excursion is what the series shows (deg)
    i = 1
    assert abs(mixed["surface_torque_mean_n_m"][i]) <= mixed["surface_torque_max_n_m"][i] > 0
    t, bit = mixed.time_s, mixed["bit_rotation_rad"][i]
    w = t >= mixed["eval_start_s"][i] + 1e-9
    shown = np.degrees(np.max(np.abs(bit[w] - np.interp(mixed["eval_start_s"][i], t, bit))))
    assert 0 < shown <= mixed["toolface_excursion_deg"][i] * (1 + 1e-9) + 1e-9
    assert np.all(mixed["max_omega_rad_s"][i] >= mixed["rms_omega_rad_s"][i] - 1e-12)


def test_round_trip_and_xarray(runs, tmp_path):
    mixed, still = runs
    for res, name in ((mixed, "mixed.h5"), (still, "still.h5")):
        path = write_results(tmp_path / name, res)
        back = open_results(path)
        for k in (*ROTATION_DATASETS, "effective_friction"):
            np.testing.assert_array_equal(back[k], res[k], err_msg=k)
        assert back.strings["rotation_top"] == res.strings["rotation_top"]
        assert [back.turns(i) for i in range(back.n_instances)] == [res.turns(i) for i in range(res.n_instances)]
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            for k, unit in UNITS.items():
                assert ds[k].attrs["units"] == unit and ds[k].dims == SCHEMA[k][0], k
                np.testing.assert_array_equal(ds[k].values, res[k], err_msg=k)
            assert list(ds["rotation_top"].values) == res.strings["rotation_top"]
    # nothing turns: the datasets are there, NaN, and take no room in the file
    with h5py.File(tmp_path / "still.h5") as f:
        for k in ROTATION_DATASETS:
            assert f[k].id.get_storage_size() == 0 and "units" in f[k].attrs, k
    assert still.strings["rotation_top"] == ["fixed", "fixed"] and not still.turns(0)


def test_a_file_from_before_the_rotation_opens_with_it_nan(runs, tmp_path):
    _, still = runs
    path = write_results(tmp_path / "old.h5", still)
    with h5py.File(path, "a") as f:
        for k in (*ROTATION_DATASETS, "rotation_top", "rotation_bit"):
            del f[k]
        f.attrs["format_version"] = 3
    back = open_results(path)
    for k in ROTATION_DATASETS:
        assert back[k].shape == still[k].shape and np.all(np.isnan(back[k])), k
    assert back.strings["rotation_top"] == ["fixed", "fixed"] and back.summary(0) == still.summary(0)
    xr.open_dataset(path, engine="h5netcdf").close()


def test_summary_and_its_lines(runs):
    mixed, still = runs
    s = mixed.summary(1)
    assert s["rotation_top"] == "rocking" and s["rotation_bit"] == "free"
    for k in ROTATION_SUMMARY:
        assert s[k] == pytest.approx(float(mixed[k][1]))
    assert rotation_text(s) == "rocking +-180 deg every 4 s (bit free)"
    assert rotation_text({"rotation_top": "constant", "rotary_speed_rpm": 60.0, "rotation_bit": "free"}) == \
        "turning at 60 rpm (bit free)"
    assert rotation_text({"rotation_top": "fixed", "rotation_bit": "motor"}) == "top fixed (mud motor at the bit)"
    assert "rotation_top" not in mixed.summary(0) and set(still.summary(0)) == set(mixed.summary(0))
    assert rotation_lines(still.summary(0)) == []
    si, field = dict(rotation_lines(s)), dict(rotation_lines(s, "field"))
    assert list(si) == ["rotation", "torque", "toolface"] and s["held_top_wob_n"] is None  # the paper's start
    assert si["torque"].split()[:2] == [f"{s['surface_torque_mean_n_m'] * 1e-3:.2f}", "kN"]
    kft_lbf = 1e3 * FT_TO_M * LBF_TO_N
    assert field["torque"].split()[:3] == [f"{s['surface_torque_mean_n_m'] / kft_lbf:.2f}", "kft", "lbf"]
    assert f"peak |torque| {s['surface_torque_max_n_m'] / kft_lbf:.2f} kft lbf" in field["torque"]
    assert si["toolface"].split()[:2] == [f"{s['toolface_excursion_deg']:.1f}", "deg"]


def test_the_table_shows_the_rotation_scalars(runs):
    mixed, still = runs
    head, rows = display_table(mixed, baselines=True)
    assert head[-3:] == ["surface_torque_mean_kn_m", "surface_torque_max_kn_m", "toolface_excursion_deg"]
    assert rows[1][-3] == pytest.approx(mixed["surface_torque_mean_n_m"][1] * 1e-3)
    assert np.isnan(rows[0][-1]) and rows[1][-1] == pytest.approx(mixed["toolface_excursion_deg"][1])
    head_f, rows_f = display_table(mixed, baselines=True, unit_system="field")
    assert head_f[-3:-1] == ["surface_torque_mean_kft_lbf", "surface_torque_max_kft_lbf"]
    assert rows_f[1][-2] == pytest.approx(mixed["surface_torque_max_n_m"][1] / (1e3 * FT_TO_M * LBF_TO_N))
    assert not any("torque" in h or "toolface" in h for h in display_table(still, baselines=True)[0])


def test_the_wob_figure_has_the_torque_and_toolface_panels(runs):
    mixed, still = runs
    fig, data = wob_plot(mixed, units="field")
    assert len(fig.axes) == 4
    wob_ax, torque_ax, toolface_ax, top_ax = fig.axes            # the top drive on the toolface panel's twin axis
    assert "kft lbf" in torque_ax.get_ylabel() and "deg" in toolface_ax.get_ylabel() and "deg" in top_ax.get_ylabel()
    assert len(torque_ax.get_lines()) == 2                       # the rocking case and its baseline
    assert len(toolface_ax.get_lines()) == 2 + 2                 # the bit of each, and the two legend keys
    assert len(top_ax.get_lines()) == 2                          # the top of each, on its own scale
    np.testing.assert_allclose(torque_ax.get_lines()[0].get_ydata(),
                               mixed["surface_torque_n_m"][1] / (1e3 * FT_TO_M * LBF_TO_N))
    bit = data["bit_rotation_rel_rad[1]"]
    assert np.interp(mixed["eval_start_s"][1], mixed.time_s, bit) == pytest.approx(0.0, abs=1e-12)
    # the top drive since t = 0: the rocking angle itself, +-180 deg about 0 (this case's amplitude)
    np.testing.assert_array_equal(top_ax.get_lines()[0].get_ydata(), np.degrees(mixed["top_rotation_rad"][1]))
    assert np.max(np.abs(top_ax.get_lines()[0].get_ydata())) <= 180.0 * (1 + 1e-9)
    assert "surface_torque_n_m[0]" not in data and "surface_torque_n_m[1]" in data
    close(fig)
    fig, data = wob_plot(still)
    assert len(fig.axes) == 1 and list(data) == ["time_s", "wob_n[0]", "wob_n[1]"]
    close(fig)
    fig, _ = wob_plot(mixed, instances=[0, 2])                   # only the fixed-top instances: as before
    assert len(fig.axes) == 1
    close(fig)


def _run(tmp_path, name, *extra):
    out = tmp_path / f"{name}.h5"
    r = CliRunner().invoke(cli, ["run", *CLI_SHORT, *extra, "-o", str(out)])
    assert r.exit_code == 0, r.output
    return out, r.stdout


def test_run_json_and_summary(tmp_path):
    keys = {"rotation_top", "rotation_bit", "rocking_amplitude_deg", "rocking_period_s", *ROTATION_SUMMARY}
    rock = [a for s in ROCKING for a in ("--set", s)]
    _, text = _run(tmp_path, "rock-json", *rock, "--json", "--no-plot")
    obj = json.loads(text)
    assert keys <= set(obj) and obj["rotation_top"] == "rocking" and obj["surface_torque_max_n_m"] > 0
    _, text = _run(tmp_path, "still-json", "--json", "--no-plot")
    obj = json.loads(text)
    assert not keys & set(obj)
    out, text = _run(tmp_path, "rock", *rock, "--set", "rotation.start_s=0.25", "--set", "rotation.ramp_s=1",
                     "--units", "field")
    lines = {ln[:12].strip(): ln[12:] for ln in text.splitlines()}
    assert lines["rotation"] == "rocking +-180 deg every 4 s, from 0.25 s, ramped over 1 s (bit free)"
    assert "kft lbf" in lines["torque"]
    assert "deg" in lines["toolface"] and "axial friction" in lines["friction"]
    assert out.with_suffix(".png").is_file()
    _, text = _run(tmp_path, "still", "--no-plot")
    assert not any(ln.startswith(("rotation", "torque", "toolface")) for ln in text.splitlines())
    assert "(friction / contact force" in text
    t = CliRunner().invoke(cli, ["table", str(out), "--baselines", "--csv"])
    assert t.exit_code == 0 and t.stdout.splitlines()[0].endswith(
        "surface_torque_mean_kn_m,surface_torque_max_kn_m,toolface_excursion_deg")


def test_a_rocked_sliding_start_states_the_rotation_s_own_gain():
    """From the sliding start a held top keeps its WOB exactly (tools off, the same surface load): the summary says
    what the rotation alone adds over it (the tools-off run's WOB over the start's), and the held top's run shows it
    is the held WOB (steady to round-off)."""
    sliding = ("drilling.initial_state='sliding'", "drilling.initial_wob_n=20000")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnsteadyWarning)
        res = simulate([short_case(*SHORT, *sliding), short_case(*SHORT, *sliding, *ROCKING)], engine="reference")
    held, rocked = res.summary(0), res.summary(1)
    assert rocked["held_top_wob_n"] == 20000.0
    assert abs(held["baseline_wob_mean_n"] - 20000.0) < 1e-6  # the held top's tools-off run stays there
    line = dict(rotation_lines(rocked))["turning gain"]
    assert line.split()[:2] == [f"{(rocked['baseline_wob_mean_n'] - 20000.0) * 1e-3:.1f}", "kN"]
    assert rocked["baseline_wob_mean_n"] > 20000.0  # rocking frees the upper string: more WOB at the same load
