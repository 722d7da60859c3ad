"""Sweeps: expansion, Monte-Carlo reproducibility, shared baselines, the store, resume, sweep files, bad input."""

from __future__ import annotations

import glob
import json
import textwrap

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner
from helpers import SHORT_RUN

from wormti import open_results
from wormti.studies.plan import plan
from wormti.studies.sweepfile import expand, load_sweep, monte_carlo_samples
from wormti_cli.main import cli

SHORT = """
name = "t"
base = "default"
[overrides]
"numerics.duration_s" = 0.9
"numerics.settle_s" = 0.2
"well.td_m" = 400.0
"tools.shaker_positions_m" = [100.0, 200.0, 300.0]
"""


def sweep_file(tmp_path, body, name="s.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(SHORT + body))
    return p


GRID = """
[[grid]]
key = "tools.pressure_amplitude_pa"
values = [1e6, 4e6]
[[grid]]
key = "tools.frequency_hz"
start = 10.0
stop = 40.0
num = 3
"""


def test_grid_expansion_order_and_counts(tmp_path):
    sw = load_sweep(sweep_file(tmp_path, GRID))
    pts = expand(sw)
    assert len(pts) == 6
    # row-major: the first axis varies slowest
    assert [dict(p.values)["tools.pressure_amplitude_pa"] for p in pts] == [1e6] * 3 + [4e6] * 3
    assert [dict(p.values)["tools.frequency_hz"] for p in pts] == [10.0, 25.0, 40.0] * 2
    pl = plan(sw, batch_size=4)
    # frequency and amplitude do not change the baseline: one baseline shared by all six
    assert pl.n_points == 6 and len(pl.cases) == 7
    assert set(pl.baseline_index[:6]) == {6}
    assert [len(b) for b in pl.batches] == [4, 3]


def test_log_axis_zip_axis_and_spacing(tmp_path):
    sw = load_sweep(sweep_file(tmp_path, """
        [[grid]]
        key = "fluid.drag_n_s_m2"
        start = 1.0
        stop = 1000.0
        num = 4
        scale = "log"
        [[grid]]
        keys = ["tools.arrangement", "tools.shaker_positions_m"]
        values = [["earthworm", [300.0]], ["multi", [300.0, 200.0]]]
        [[grid]]
        key = "tools.shaker_spacing_m"
        values = [50.0, 100.0]
        bit_nearest_m = 350.0
        count = 2
    """))
    pts = expand(sw)
    assert len(pts) == 4 * 2 * 2
    np.testing.assert_allclose(sorted({dict(p.values)["fluid.drag_n_s_m2"] for p in pts}), [1, 10, 100, 1000])
    pl = plan(sw)
    c = pl.cases[0]
    # the spacing axis is applied after the zipped layout: positions from bit-nearest, count, spacing
    assert c.tools.shaker_positions_m == (350.0, 300.0)
    # baselines differ by drag only (4 distinct tools-off cases)
    assert len(pl.cases) - pl.n_points == 4


def test_monte_carlo_reproducible_and_bounded(tmp_path):
    body = """
        [monte_carlo]
        n = 8
        seed = 11
        sampling = "{s}"
        [monte_carlo.params."friction.static"]
        distribution = "normal"
        mean = 0.35
        std = 0.05
        low = 0.3
        high = 0.4
        [monte_carlo.params."fluid.drag_n_s_m2"]
        distribution = "lognormal"
        median = 50.0
        sigma = 0.5
    """
    for s in ("random", "latin_hypercube"):
        a = monte_carlo_samples(load_sweep(sweep_file(tmp_path, body.format(s=s))).monte_carlo)
        b = monte_carlo_samples(load_sweep(sweep_file(tmp_path, body.format(s=s), "b.toml")).monte_carlo)
        np.testing.assert_array_equal(a, b)
        assert a.shape == (8, 2) and np.all((a[:, 0] >= 0.3) & (a[:, 0] <= 0.4)) and np.all(a[:, 1] > 0)
    lhs = monte_carlo_samples(load_sweep(sweep_file(tmp_path, body.format(s="latin_hypercube"))).monte_carlo)
    # Latin hypercube: one sample in each of the n equal-probability strata of each key
    from scipy import stats

    u = stats.truncnorm.cdf(lhs[:, 0], -1, 1, loc=0.35, scale=0.05)
    assert sorted(np.floor(u * 8).astype(int)) == list(range(8))


MC_RUN = """
[[grid]]
key = "tools.pressure_amplitude_pa"
values = [2e6, 4e6]
[monte_carlo]
n = 3
seed = 5
[monte_carlo.params."friction.static"]
distribution = "uniform"
low = 0.3
high = 0.4
"""


@pytest.fixture(scope="module")
def mc_store(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mc")
    p = sweep_file(tmp, MC_RUN)
    out = tmp / "a.h5"
    res = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(out), "--batch-size", "64", "--json"])
    assert res.exit_code == 0, res.output
    return p, out, json.loads(res.stdout)


def test_same_results_whatever_the_batch_size(mc_store, tmp_path):
    p, out, summary = mc_store
    assert summary["instances"] == 6 and summary["batches"] == 1
    out2 = tmp_path / "b.h5"
    res = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(out2), "--batch-size", "2", "--threads", "1"])
    assert res.exit_code == 0, res.output
    a, b = open_results(out), open_results(out2)
    assert b.attrs["n_batches"] > 1
    for k in ("wob_n", "delta_wob_n", "max_velocity_m_s", "friction_static"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_store_opens_in_xarray_and_unstacks(mc_store):
    _, out, _ = mc_store
    ds = xr.open_dataset(out, engine="h5netcdf")
    pts = ds.where(ds.is_baseline == 0, drop=True)
    pts = pts.assign_coords(sample=("instance", np.tile(np.arange(3), 2)))
    grid = pts.set_index(instance=["tools.pressure_amplitude_pa", "sample"]).unstack("instance")
    assert grid["delta_wob_n"].shape == (2, 3)
    assert ds.attrs["complete"] == 1 and "sweep_toml" in ds.attrs
    # every instance's delta refers to its own baseline
    base = ds.baseline_index.values.astype(int)
    np.testing.assert_allclose(ds.delta_wob_n.values, ds.wob_mean_n.values - ds.wob_mean_n.values[base])
    assert (ds.is_baseline.values[base] == 1).all()
    ds.close()


@SHORT_RUN
def test_resume_after_interruption_is_identical(mc_store, tmp_path):
    from wormti.studies import runner as study

    p, out, _ = mc_store
    crashed = tmp_path / "c.h5"

    class Killed(Exception):
        pass

    def die_after_first_batch(done, total):  # an interrupt in the second batch, the first one's shard written
        if done > 3:
            raise Killed

    sw = load_sweep(p)
    pl = plan(sw, batch_size=3)
    with pytest.raises(Killed):
        study.run_sweep(sw, pl, crashed, progress=die_after_first_batch)
    assert not crashed.exists()
    shards = sorted(glob.glob(str(crashed) + ".shards/batch-*.h5"))
    assert len(shards) == 1 and not glob.glob(str(crashed) + ".shards/.*tmp")
    # a damaged index does not cost the finished shard: the shards carry the sweep's hash themselves
    with open(str(crashed) + ".shards/index.json", "w") as fh:
        fh.write('{"sweep_ha')
    info = study.run_sweep(sw, pl, crashed)
    assert info["batches_run"] == len(pl.batches) - 1
    a, b = open_results(out), open_results(crashed)
    for k in a.data:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    # a complete store is not rerun
    assert study.run_sweep(sw, pl, crashed)["batches_run"] == 0


def test_a_swallowed_ctrl_c_still_stops_the_sweep(tmp_path, monkeypatch):
    """Python drops a KeyboardInterrupt raised while a weakref callback runs (seen by a review: the sweep
    went on to the end). The CLI's SIGINT handler remembers it; the next progress update stops the run,
    with the finished batch kept and exit code 130."""
    import signal

    from wormti.studies import runner as study

    real = study.run_batch_results

    def swallowed(*a, **k):
        res = real(*a, **k)
        try:
            signal.getsignal(signal.SIGINT)(signal.SIGINT, None)  # Ctrl-C lands where it is swallowed
        except KeyboardInterrupt:
            pass
        return res

    monkeypatch.setattr(study, "run_batch_results", swallowed)
    p = sweep_file(tmp_path, GRID)
    out = tmp_path / "int.h5"
    before = signal.getsignal(signal.SIGINT)  # Python's default, or SIG_IGN when started in the background
    r = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(out), "--batch-size", "4"])
    assert r.exit_code == 130 and "interrupted" in r.stderr
    assert not out.exists() and len(glob.glob(str(out) + ".shards/batch-*.h5")) == 1
    assert signal.getsignal(signal.SIGINT) is before  # restored


def test_dry_run_counts_the_work_and_runs_nothing(tmp_path):
    p = sweep_file(tmp_path, GRID)
    out = tmp_path / "dry.h5"
    r = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(out), "--dry-run", "--json", "--batch-size", "4",
                                 "--threads", "2"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["instances"] == 6 and d["baselines"] == 1 and d["batch_sizes"] == [4, 3]
    # 400 m at the default 5 m cells: 81 nodes; 0.9 s at the default 5e-4 s steps: 1800 steps; 7 instances
    sw = load_sweep(p)
    c = plan(sw, 4).cases[0]
    assert (c.numerics.n_steps, d["node_updates"]) == (1800, 7 * 81 * 1800)
    assert d["estimated_seconds"] == pytest.approx(d["node_updates"] / (2.0e8 * 2))
    assert d["peak_batch_bytes"] > 0 and not out.exists() and not glob.glob(str(tmp_path / "dry.h5*"))
    g = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(out), "--dry-run", "--json", "--arch", "vulkan"])
    assert g.exit_code == 0 and json.loads(g.stdout)["estimated_seconds"] is None  # no GPU rate measured


def test_store_of_another_sweep_is_refused(mc_store, tmp_path):
    _, out, _ = mc_store
    other = sweep_file(tmp_path, GRID, "other.toml")
    res = CliRunner().invoke(cli, ["sweep", str(other), "-o", str(out)])
    assert res.exit_code == 2 and "not written by this sweep file" in res.stderr
    assert open_results(out).attrs["sweep_hash"]  # untouched


def test_info_and_table(mc_store):
    _, out, _ = mc_store
    r = CliRunner().invoke(cli, ["info", str(out), "--json"])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)
    assert obj["kind"] == "sweep" and obj["complete"] and "friction.static" in obj["swept_keys"]
    t = CliRunner().invoke(cli, ["table", str(out), "--by", "tools.pressure_amplitude_pa", "--csv"])
    assert t.exit_code == 0, t.output
    lines = t.stdout.strip().splitlines()
    assert lines[0].startswith("tools.pressure_amplitude_pa,wob_mean_kn") and len(lines) == 3
    bad = CliRunner().invoke(cli, ["table", str(out), "--by", "nope"])
    assert bad.exit_code == 2 and "not a swept key" in bad.stderr
    # the library's table: group means are the plain means of their members; the CLI shows them in kN
    from wormti.analysis import TABLE_SCALARS, scalar_table

    res = open_results(out)
    head, rows = scalar_table(res, ["tools.pressure_amplitude_pa"])
    real = res.data["is_baseline"] == 0
    amp = res.columns["tools.pressure_amplitude_pa"]
    assert sum(row[-1] for row in rows) == int(real.sum())
    for row in rows:
        members = real & (amp == row[0])
        for j, c in enumerate(TABLE_SCALARS, start=1):
            np.testing.assert_allclose(row[j], np.nanmean(res.data[c][members]), rtol=1e-15)
    csv_first = [float(x) for x in lines[1].split(",")]
    np.testing.assert_allclose(csv_first[1], rows[0][1] * 1e-3, rtol=1e-5)  # printed to 6 digits
    head_all, rows_all = scalar_table(res, baselines=True)
    assert head_all[0] == "instance" and len(rows_all) == res.n_instances


@pytest.mark.parametrize("body, fragment", [
    ('[[grid]]\nkey = "friction.nope"\nvalues = [1]\n', "not a case key"),
    ('[[grid]]\nkey = "friction.static"\nvalues = []\n', "empty"),
    ('[[grid]]\nkey = "friction.static"\nvalues = [0.3]\nbogus = 1\n', "unknown key grid[0].bogus"),
    ('[monte_carlo]\nn = 4\n[monte_carlo.params."friction.static"]\ndistribution = "uniform"\nlow = 0.5\n'
     'high = 0.4\n', "low < high"),
    ('[monte_carlo]\nn = 4\n[monte_carlo.params."friction.static"]\ndistribution = "weibull"\n', "distribution"),
    ('[monte_carlo]\nn = 0\n', "monte_carlo.n"),
    ('[nonsense]\nx = 1\n', "unknown sweep key"),
    ('[[grid]]\nkey = "friction.dynamic"\nvalues = [0.2, 0.5]\n', "must not exceed friction.static"),
    # an unstable point is refused while planning, before any batch runs
    ('[[grid]]\nkey = "numerics.time_step_s"\nvalues = [5e-4, 2e-3]\n', "beyond the stability limit"),
    ('"tools.shaker_spacing_m" = 30.0\n', "belongs to a [[grid]] axis"),
    ('[monte_carlo]\nn = 4\n[monte_carlo.params."tools.shaker_spacing_m"]\ndistribution = "uniform"\n'
     'low = 10\nhigh = 20\n', "belongs to a [[grid]] axis"),
])
def test_bad_sweep_files(tmp_path, body, fragment):
    p = sweep_file(tmp_path, body)
    res = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(tmp_path / "x.h5")])
    assert res.exit_code == 2, res.output
    assert fragment in res.stderr and len(res.stderr.strip().splitlines()) == 1  # one line, no traceback
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.parametrize("top, fragment", [("grid = [1]", "grid[0] must be a table"),
                                           ("monte_carlo = 3", "monte_carlo must be a table")])
def test_sweep_tables_of_the_wrong_type(tmp_path, top, fragment):
    p = tmp_path / "s.toml"
    p.write_text(f'name = "t"\nbase = "default"\n{top}\n')
    res = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(tmp_path / "x.h5")])
    assert res.exit_code == 2 and isinstance(res.exception, SystemExit), res.output
    assert fragment in res.stderr and not (tmp_path / "x.h5").exists()


def test_units_of_swept_keys():
    from wormti.units import unit_of_key as _units_of

    assert _units_of("fluid.plastic_viscosity_pa_s") == "Pa s" and _units_of("fluid.drag_n_s_m2") == "N s/m2"
    assert _units_of("well.build_rate_deg_per_30m") == "deg/30m" and _units_of("tools.carrying_area_m2") == "m2"
    assert _units_of("numerics.time_step_s") == "s" and _units_of("friction.static") == "1"


def test_memory_refusal_suggests_batch_size(tmp_path, monkeypatch):
    from wormti.studies import plan as sweep_mod

    monkeypatch.setattr(sweep_mod, "available_memory_bytes", lambda: 100_000)
    p = sweep_file(tmp_path, GRID)
    res = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(tmp_path / "x.h5")])
    assert res.exit_code == 2 and "--batch-size" in res.stderr


STUDY_FILES = sorted(glob.glob("sweeps/**/*.toml", recursive=True)
                     + glob.glob("wormti_paper/data/**/*.toml", recursive=True))


@pytest.mark.parametrize("path", STUDY_FILES)
def test_every_study_and_case_file_loads(path):
    """Case files load as cases, optimisation files as problems, the rest as sweeps."""
    from pathlib import Path

    from wormti.model.casefile import load_case
    from wormti.placement.problem import load_problem

    name = Path(path).name
    if "/cases/" in path:
        case, _ = load_case(path)
        assert case.name == Path(path).stem
    elif name.startswith("optimize_"):
        assert load_problem(path).n >= 1
    else:
        sw = load_sweep(path)
        pl = plan(sw)
        assert pl.n_points >= 4 and sw.description


def test_a_paper_sweep_runs_shortened(tmp_path):
    out = tmp_path / "arr.h5"
    res = CliRunner().invoke(cli, ["sweep", "wormti_paper/data/arrangements.toml", "-o", str(out), "--set",
                                   "numerics.duration_s=0.8", "--set", "numerics.settle_s=0.1", "--json"])
    assert res.exit_code == 0, res.output
    r = open_results(out)
    assert r.n_instances == 15 and np.all(np.isfinite(r["delta_wob_n"]))


def test_case_level_sweep_over_td_runs_as_separate_batches(tmp_path):
    p = sweep_file(tmp_path, """
        [[grid]]
        key = "well.td_m"
        values = [350.0, 400.0]
        [[grid]]
        key = "numerics.duration_s"
        values = [0.8, 0.9]
    """)
    pl = plan(load_sweep(p))
    assert len(pl.batches) == 4  # node count and step count differ: four static configurations
    out = tmp_path / "td.h5"
    res = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(out)])
    assert res.exit_code == 0, res.output
    r = open_results(out)
    assert r.md_m.ndim == 2  # per-instance node depths, NaN-padded
    n_nodes = np.sum(np.isfinite(r.md_m), axis=1)
    pts = r["is_baseline"] == 0
    np.testing.assert_array_equal(np.nanmax(r.md_m, axis=1)[pts], r.columns["well.td_m"][pts])
    assert set(n_nodes) == {71, 81}
    # shorter runs are NaN-padded in time
    assert np.isnan(r["wob_n"][r.columns["numerics.duration_s"] == 0.8][:, -1]).all()
    ds = xr.open_dataset(out, engine="h5netcdf")
    assert ds["max_velocity_m_s"].dims == ("instance", "node") and "node_md_m" in ds
    ds.close()


def test_a_damaged_shard_is_not_taken_as_finished(mc_store, tmp_path):
    import h5py

    from wormti.io.shards import shard_ok, write_shard

    _, out, _ = mc_store
    res = open_results(out)
    shard = tmp_path / "batch-0000.h5"
    write_shard(shard, res, "h", 0, list(range(res.n_instances)))
    assert shard_ok(shard, "h", list(range(res.n_instances)))
    assert not shard_ok(shard, "other", list(range(res.n_instances)))
    with h5py.File(shard, "a") as f:
        del f["wob_mean_n"]
    assert not shard_ok(shard, "h", list(range(res.n_instances)))  # rerun, not assembled into a broken store


def test_leftovers_of_an_interrupt_are_cleared(mc_store, tmp_path):
    """An interrupt between writing the store and removing the shards leaves the folder: the rerun (which
    finds the store complete) removes it. A shard half-written by a killed worker is removed on resume."""
    import shutil

    from wormti.io.shards import shard_dir
    from wormti.studies import runner as study

    p, out, _ = mc_store
    copy = tmp_path / "a.h5"
    shutil.copy(out, copy)
    (shard_dir(copy)).mkdir()
    (shard_dir(copy) / "batch-0000.h5").write_bytes(b"left over")
    sw = load_sweep(p)
    assert study.run_sweep(sw, plan(sw, 64), copy)["batches_run"] == 0
    assert not shard_dir(copy).exists()
    fresh = tmp_path / "b.h5"
    sdir = study.prepare(fresh, sw, plan(sw, 64))
    (sdir / ".batch-0000.h5.123.tmp").write_bytes(b"\x89HDF truncated")
    study.prepare(fresh, sw, plan(sw, 64))
    assert not list(sdir.glob(".*.tmp"))


def test_a_sweep_draws_its_default_figure(mc_store, tmp_path):
    from pathlib import Path

    _, out, summary = mc_store
    assert summary["figure"] == str(out.with_name("a-sweep.png")) and Path(summary["figure"]).stat().st_size > 0
    p = sweep_file(tmp_path, GRID)
    r = CliRunner().invoke(cli, ["sweep", str(p), "-o", str(tmp_path / "g.h5"), "--no-plot", "--json"])
    assert r.exit_code == 0 and json.loads(r.stdout)["figure"] is None and not (tmp_path / "g-sweep.png").exists()


def test_dry_run_text_states_what_the_json_does(tmp_path):
    p = sweep_file(tmp_path, GRID)
    args = ["sweep", str(p), "-o", str(tmp_path / "dry.h5"), "--dry-run", "--batch-size", "4", "--threads", "2"]
    d = json.loads(CliRunner().invoke(cli, [*args, "--json"]).stdout)
    text = CliRunner().invoke(cli, args).stdout.splitlines()
    assert text[0] == f"sweep       t: {d['instances']} instances + {d['baselines']} baselines"
    assert text[1] == "swept keys  tools.pressure_amplitude_pa, tools.frequency_hz"
    assert text[2] == "batches     2 (sizes [4, 3])"
    assert text[3].startswith(f"estimate    {d['estimated_seconds']:.3g} s on 2 CPU thread(s)")


def test_info_text_shows_the_sources_and_field_units(mc_store):
    from wormti.analysis.inventory import store_info

    _, out, _ = mc_store
    info = store_info(out)
    assert [title for title, _ in info.sources] == ["sweep file"]  # a sweep store keeps its base case apart
    field = dict(line for line in info.lines("field") if not isinstance(line, str))
    assert field["duration (s)"] == "0.9" and field["instances"] == 9
    r = CliRunner().invoke(cli, ["info", str(out)])
    assert r.exit_code == 0 and "\n# sweep file\n" in r.stdout and r.stdout.startswith(f"path            {out}\n")
