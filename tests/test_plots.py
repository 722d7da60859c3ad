"""`wormti plot` and `wormti reproduce` on small real files made here by short runs (module-scoped):
every kind renders, the Figures hold the expected lines and markers, --csv equals the HDF5 data, bad input
gives one line and exit code 2."""

from __future__ import annotations

import csv
import io
import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wormti import analysis as an
from wormti.io.csvfile import write_csv
from wormti.io.results import open_optimization
from wormti.viz.canvas import PlotError, close
from wormti.viz.optimization import optimization_plot
from wormti.viz.profile import profile_plot
from wormti.viz.sweep import sweep_plot
from wormti.viz.well import well_plot
from wormti.viz.wob import wob_plot
from wormti_cli.main import cli
from wormti_paper import claims as pc

SHORT = {"well.td_m": 500.0, "numerics.duration_s": 1.0, "numerics.settle_s": 0.3}
ARR_GRID = """
[[grid]]
keys = ["tools.arrangement", "tools.shaker_positions_m"]
values = [
    ["single", [400.0]],
    ["multi", [150.0, 260.0, 400.0]],
    ["earthworm", [150.0, 260.0, 400.0]],
    ["earthworm", [100.0, 175.0, 250.0, 325.0, 400.0]],
]
"""


def _overrides(extra: dict | None = None, shakers="[150.0, 260.0, 400.0]") -> str:
    kv = {**SHORT, **(extra or {})}
    lines = ["[overrides]"] + [f'"{k}" = {v}' for k, v in kv.items()] + [f'"tools.shaker_positions_m" = {shakers}']
    return "\n".join(lines) + "\n"


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("plots")
    out = {}
    r = invoke("run", "--set", "well.td_m=500", "--set", "numerics.duration_s=1.0", "--set", "numerics.settle_s=0.3",
               "--set", "tools.shaker_positions_m=[150.0,260.0,400.0]", "-o", d / "run.h5", "--no-plot", "--json")
    assert r.exit_code == 0, r.output
    out["run"] = d / "run.h5"
    (d / "arr.toml").write_text(f'name = "tiny_arrangements"\nbase = "default"\n{_overrides()}{ARR_GRID}'
                                '[[grid]]\nkey = "fluid.drag_n_s_m2"\nvalues = [1.0, 50.0]\n')
    r = invoke("sweep", d / "arr.toml", "-o", d / "arr.h5", "--json")
    assert r.exit_code == 0, r.output
    out["sweep"] = d / "arr.h5"
    (d / "mc.toml").write_text(textwrap.dedent(f"""\
        name = "tiny_mc"
        base = "default"
        {_overrides()}
        [monte_carlo]
        n = 4
        seed = 2
        sampling = "latin_hypercube"
        [monte_carlo.params."tools.pressure_amplitude_pa"]
        distribution = "uniform"
        low = 1e6
        high = 4e6
        [monte_carlo.params."tools.frequency_hz"]
        distribution = "uniform"
        low = 10.0
        high = 40.0
        """))
    r = invoke("sweep", d / "mc.toml", "-o", d / "mc.h5", "--json")
    assert r.exit_code == 0, r.output
    out["mc"] = d / "mc.h5"
    (d / "opt.toml").write_text(f'name = "tiny_opt"\nbase = "default"\n{_overrides()}'
                                "[optimize]\nmax_iter = 1\nmax_step_m = 60.0\nmin_spacing_m = 40.0\n")
    r = invoke("optimize", d / "opt.toml", "-o", d / "opt.h5", "--no-global", "--json")
    assert r.exit_code == 0, r.output
    out["opt"] = d / "opt.h5"
    out["dir"] = d
    return out


def read_csv(path_or_text) -> dict[str, np.ndarray]:
    """A CSV written by `write_csv` (a path, or the text itself) back into columns: floats (empty cells NaN), or
    text where a column is not numeric."""
    p = Path(path_or_text) if not str(path_or_text).count("\n") else None
    rows = list(csv.reader(io.StringIO(p.read_text() if p is not None else str(path_or_text))))
    head, body = rows[0], rows[1:]
    out = {}
    for j, h in enumerate(head):
        vals = [r[j] if j < len(r) else "" for r in body]
        try:
            out[h] = np.array([float(v) if v != "" else np.nan for v in vals])
        except ValueError:
            out[h] = np.array(vals, dtype=object)
    return out


def _lines(ax, marker=False):
    return [ln for ln in ax.get_lines() if (ln.get_marker() not in ("None", None, "")) == marker]


# ----------------------------------------------------------------------------- figures


def test_wob_plot_lines_and_window(files):
    res = an.open_store(files["sweep"])
    fig, data = wob_plot(res)
    ax = fig.axes[0]
    lines = ax.get_lines()
    assert len(lines) == res.n_instances == 10                       # 8 tools-on + 2 baselines
    assert sum(ln.get_linestyle() == "--" for ln in lines) == 2
    assert ax.get_xlabel() == "time (s)" and "kN" in ax.get_ylabel()
    assert len(ax.patches) == 1                                       # the evaluation window
    assert "tiny_arrangements" in ax.get_title()
    np.testing.assert_array_equal(data["wob_n[3]"], res.data["wob_n"][3])
    np.testing.assert_allclose(lines[3].get_ydata(), res.data["wob_n"][3] * 1e-3)
    close(fig)


def test_profile_plot_marks_shakers(files):
    res = an.open_store(files["sweep"])
    inst = an.select_instances(res, ["fluid.drag_n_s_m2=50"])
    assert len(inst) == 4
    for q in ("velocity", "acceleration"):
        fig, data = profile_plot(res, inst, q)
        top, bottom = fig.axes[:2]
        for ax in (top, bottom):
            assert len(_lines(ax)) == 4
            marks = _lines(ax, marker=True)
            assert [len(m.get_xdata()) for m in marks] == [1, 3, 3, 5]  # one marker per shaker
        assert "m/s" in top.get_ylabel() and bottom.get_xlabel() == "measured depth (m)"
        close(fig)
    fig, data = profile_plot(res, inst, "velocity")  # the evaluation window by default (engineering.md §15)
    np.testing.assert_array_equal(data[f"rms_velocity_eval_m_s[{inst[1]}]"],
                                  res.data["rms_velocity_eval_m_s"][inst[1]])
    close(fig)
    fig, data = profile_plot(res, inst, "velocity", window=False)
    np.testing.assert_array_equal(data[f"rms_velocity_m_s[{inst[1]}]"], res.data["rms_velocity_m_s"][inst[1]])
    close(fig)
    fig, data = profile_plot(res, inst, "friction")  # one panel, mu_d dotted
    assert len(fig.axes) == 1 and len(_lines(fig.axes[0], marker=True)) == 4
    np.testing.assert_array_equal(data[f"effective_friction[{inst[0]}]"], res.data["effective_friction"][inst[0]])
    close(fig)
    with pytest.raises(PlotError, match="quantity"):
        profile_plot(res, inst, "jerk")


def test_sweep_plot_lines_hue_and_heatmap(files):
    res = an.open_store(files["sweep"])
    # x = drag (the numeric key), hue = the zipped arrangement/layout group: one line per BHA
    fig, data = sweep_plot(res, "wob_mean_n")
    ax = fig.axes[0]
    assert len(ax.get_lines()) == 4 and all(len(ln.get_xdata()) == 2 for ln in ax.get_lines())
    assert "N s/m2" in ax.get_xlabel() and ax.get_ylabel() == "mean WOB (kN)"
    assert "mean over" not in ax.get_title()
    assert list(data) == ["fluid.drag_n_s_m2", "tools.arrangement+tools.shaker_positions_m", "wob_mean_n", "count"]
    assert set(data["count"]) == {1}
    close(fig)
    fig, data = sweep_plot(res, "delta_wob_n", x="tools.arrangement", hue="fluid.drag_n_s_m2")
    assert len(fig.axes[0].get_lines()) == 2 and len(fig.axes[0].get_xticklabels()) == 4
    close(fig)
    fig, data = sweep_plot(res, "wob_std_n", x="fluid.drag_n_s_m2", hue="tools.arrangement", heatmap=True)
    assert len(fig.axes[0].images) == 1 and fig.axes[0].images[0].get_array().shape == (4, 2)
    close(fig)
    # one drag only: x = the group, no hue
    fig, _ = sweep_plot(res, "wob_mean_n", instances=an.select_instances(res, ["fluid.drag_n_s_m2=1"]))
    assert len(fig.axes[0].get_lines()) == 1
    close(fig)
    with pytest.raises(PlotError, match="varies together"):
        sweep_plot(res, x="tools.arrangement", hue="tools.shaker_positions_m")


def test_monte_carlo_plot(files):
    res = an.open_store(files["mc"])
    assert an.monte_carlo_keys(res) == ["tools.pressure_amplitude_pa", "tools.frequency_hz"]
    fig, data = sweep_plot(res, "delta_wob_n")
    assert len(fig.axes) == 3                                         # histogram + one scatter per sampled key
    assert sum(p.get_height() for p in fig.axes[0].patches) == 4
    assert fig.axes[1].collections[0].get_offsets().shape == (4, 2)
    assert "MPa" in fig.axes[1].get_xlabel() and "Hz" in fig.axes[2].get_xlabel()
    close(fig)


def test_optimization_plot(files):
    tables, attrs, runs = open_optimization(files["opt"])
    fig, data = optimization_plot(tables, attrs, runs, paper_positions_m=[200, 300, 450])
    a, b, c = fig.axes
    assert len(a.get_lines()) == 3 and sum(ln.get_linestyle() == "--" for ln in a.get_lines()) == 1
    n_it = int(np.sum(tables["iterate_search"] == 0))
    pos_lines = [ln for ln in b.get_lines() if ln.get_linestyle() == "-"]
    assert len(b.get_lines()) == 6                                    # 3 shakers + the paper's 3 positions
    assert len(pos_lines) == 3 and all(len(ln.get_xdata()) == n_it for ln in pos_lines)
    assert len(c.get_lines()) == 1 and "kN" in c.get_ylabel()
    np.testing.assert_array_equal(data["iterate_positions_m[1]"], tables["iterate_positions_m"][:, 1])
    close(fig)


def test_well_plot(files):
    res = an.open_store(files["run"])
    fig, data = well_plot(res)
    vs, plan, ten, fn = fig.axes[:4]
    for ax in (vs, plan, ten, fn):
        marks = _lines(ax, marker=True)
        assert len(marks) == 1 and len(marks[0].get_xdata()) == 3
    assert ten.get_ylabel() == "static tension (kN)" and fn.get_ylabel() == "static contact force (N/m)"
    np.testing.assert_allclose(data["tvd_m"], 0.0, atol=1e-9)         # the default well is horizontal
    np.testing.assert_array_equal(data["static_tension_n[0]"], res.data["static_tension_n"][0])
    close(fig)


# ----------------------------------------------------------------------------- the command


@pytest.mark.parametrize("kind, key, extra", [
    ("wob", "run", []), ("profile", "sweep", ["--quantity", "acceleration", "--select", "fluid.drag_n_s_m2=50"]),
    ("sweep", "sweep", ["--y", "delta_wob_n", "--x", "tools.arrangement", "--hue", "fluid.drag_n_s_m2"]),
    ("sweep", "mc", []), ("optimization", "opt", []), ("well", "opt", []), ("wob", "opt", []),
])
def test_every_kind_renders(files, tmp_path, kind, key, extra):
    fig = tmp_path / f"{kind}.png"
    r = invoke("plot", kind, files[key], "-o", fig, *extra)
    assert r.exit_code == 0, r.output
    assert fig.stat().st_size > 5000 and fig.read_bytes()[:4] == b"\x89PNG"
    assert r.stdout.strip() == f"figure  {fig}"


def test_svg_pdf_and_default_name(files, tmp_path):
    for ext in ("svg", "pdf"):
        r = invoke("plot", "wob", files["run"], "-o", tmp_path / f"w.{ext}")
        assert r.exit_code == 0 and (tmp_path / f"w.{ext}").stat().st_size > 1000
    r = invoke("plot", "well", files["run"])
    default = files["run"].with_name("run-well.png")
    assert r.exit_code == 0 and default.is_file()


def test_csv_equals_the_hdf5_data(files, tmp_path):
    res = an.open_store(files["sweep"])
    fig = tmp_path / "w.png"
    r = invoke("plot", "wob", files["sweep"], "-o", fig, "--csv", "--select", "fluid.drag_n_s_m2=50")
    assert r.exit_code == 0, r.output
    back = read_csv(tmp_path / "w.csv")
    inst = an.select_instances(res, ["fluid.drag_n_s_m2=50"])
    assert list(back) == ["time_s", *[f"wob_n[{i}]" for i in inst]]
    np.testing.assert_array_equal(back["time_s"], res.time_s)
    for i in inst:
        np.testing.assert_array_equal(back[f"wob_n[{i}]"], res.data["wob_n"][i])
    # to stdout when no -o is given
    r = invoke("plot", "sweep", files["sweep"], "--csv", "--x", "tools.shaker_positions_m",
               "--hue", "fluid.drag_n_s_m2", "--select", "tools.arrangement=earthworm")
    assert r.exit_code == 0, r.output
    back = read_csv(r.stdout)
    ew = an.select_instances(res, ["tools.arrangement=earthworm"])
    assert len(back["wob_mean_n"]) == len(ew) == 4
    np.testing.assert_array_equal(np.sort(back["wob_mean_n"]), np.sort(res.data["wob_mean_n"][ew]))
    assert set(back["tools.arrangement+tools.shaker_positions_m"]) == {"earthworm [150, 260, 400]",
                                                                         "earthworm [100, 175, 250, 325, 400]"}
    r = invoke("plot", "profile", files["run"], "--csv")
    back = read_csv(r.stdout)
    np.testing.assert_array_equal(back["md_m"], an.open_store(files["run"]).md_m)
    np.testing.assert_array_equal(back["max_velocity_eval_m_s[0]"],
                                  an.open_store(files["run"]).data["max_velocity_eval_m_s"][0])
    np.testing.assert_array_equal(back["shaker_positions_m[0]"][:3], [150, 260, 400])


def test_a_figure_is_saved_whole_in_its_suffixs_format_or_not_at_all(tmp_path):
    from wormti.errors import FileError
    from wormti.viz.canvas import pyplot, save_figure

    plt = pyplot()
    for name, magic in (("f.png", b"\x89PNG"), ("f.pdf", b"%PDF"), ("f.svg", b"<?xml")):
        fig, ax = plt.subplots()
        ax.plot([0, 1], [0, 1])
        assert save_figure(fig, tmp_path / name).read_bytes().startswith(magic)  # written via a .tmp name
    old = (tmp_path / "f.svg").read_bytes()

    def broken(path, **kw):  # the disk fills half-way through
        Path(path).write_text("half")
        raise OSError(28, "No space left on device")

    fig, _ = plt.subplots()
    fig.savefig = broken
    with pytest.raises(FileError, match=r"cannot write the figure .* \(No space left on device\)"):
        save_figure(fig, tmp_path / "f.svg")
    assert (tmp_path / "f.svg").read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.pdf", "f.png", "f.svg"]
    with pytest.raises(FileError, match="choose another path"):
        save_figure(plt.subplots()[0], tmp_path / "missing" / "f.png")


def test_write_csv_pads_short_columns():
    buf = io.StringIO()
    write_csv({"a": np.array([1.0, 2.0, 3.0]), "b": np.array([0.5]), "c": np.array(["x", "y"], dtype=object)},
                    buf)
    assert buf.getvalue() == "a,b,c\n1.0,0.5,x\n2.0,,y\n3.0,,\n"


@pytest.mark.parametrize("args, fragment", [
    (["optimization", "{sweep}"], "not an optimisation record"),
    (["sweep", "{run}"], "not a sweep store"),
    (["sweep", "{opt}"], "not a sweep store"),
    (["wob", "{sweep}", "--select", "arrangement=nope"], "matches no instance"),
    (["wob", "{sweep}", "--select", "fluid.drag_n_s_m2=7"], "matches no instance"),
    (["wob", "{sweep}", "--select", "bogus=1"], "no such key"),
    (["wob", "{sweep}", "--select", "nokey"], "key=value"),
    (["wob", "{dir}/missing.h5"], "does not exist"),
    (["wob", "{dir}/arr.toml"], "not a readable HDF5 file"),
    (["bars", "{run}"], "unknown plot kind"),
    (["wob", "{run}", "-o", "{dir}/no/such/dir/x.png"], "does not exist"),
    (["wob", "{run}", "-o", "{dir}/x.jpg"], "must end in"),
    (["wob", "{run}", "--quantity", "velocity"], "belongs to"),
    (["sweep", "{sweep}", "--x", "nope"], "not a swept key"),
    (["sweep", "{sweep}", "--y", "wob_n"], "per-instance scalar"),
    (["sweep", "{sweep}", "--heatmap", "--select", "instance=0", "--select", "instance=1", "--x",
      "fluid.drag_n_s_m2"], "needs two varying keys"),
    (["optimization", "{opt}", "--select", "instance=0"], "does not apply"),
    (["well", "{sweep}", "--select", "instance=99"], "matches no instance"),
])
def test_bad_input_one_line_exit_2(files, args, fragment):
    args = [a.format(**{k: str(v) for k, v in files.items()}) for a in args]
    r = invoke("plot", *args)
    assert r.exit_code == 2, r.output
    assert fragment in r.stderr and len(r.stderr.strip().splitlines()) == 1  # one line, no traceback
    assert len(r.stderr.strip().splitlines()) == 1


def test_unwritable_output(files, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        r = invoke("plot", "wob", files["run"], "-o", ro / "x.png")
        import os

        if os.geteuid() == 0:   # root writes anywhere: the check cannot fail here
            assert r.exit_code == 0
        else:
            assert r.exit_code == 2 and "cannot write" in r.stderr
    finally:
        ro.chmod(0o700)
    r = invoke("plot", "wob", files["run"], "-o", tmp_path)
    assert r.exit_code == 2 and "is a directory" in r.stderr


# ----------------------------------------------------------------------------- reproduce

TINY_STUDIES = {
    "arrangements": ARR_GRID + '[[grid]]\nkey = "fluid.drag_n_s_m2"\nvalues = [1.0, 50.0, 1000.0]\n',
    "amplitude_24hz": '[[grid]]\nkey = "tools.pressure_amplitude_pa"\nvalues = [1e6, 2e6, 4e6]\n',
    "frequency_2mpa": '[[grid]]\nkey = "tools.frequency_hz"\nvalues = [12.0, 24.0, 48.0]\n',
    "wriggle": '[[grid]]\nkey = "tools.frequency_hz"\nvalues = [2.0, 6.0]\n'
               '[[grid]]\nkey = "tools.pressure_amplitude_pa"\nvalues = [2e6, 4e6]\n',
    "spacing": '[[grid]]\nkey = "tools.shaker_spacing_m"\nvalues = [60.0, 120.0]\nbit_nearest_m = 400.0\ncount = 3\n',
    "phase_lag": '[[grid]]\nkey = "fluid.pulse_speed_m_s"\nvalues = [1171.875, 1119.4]\n',
}


def test_reproduce_smoke_on_tiny_studies(tmp_path):
    """The whole reproduce path (studies, figures 4-11, report) on tiny stand-ins for the paper's studies."""
    src = tmp_path / "studies"
    src.mkdir()
    for name, body in TINY_STUDIES.items():
        (src / f"{name}.toml").write_text(f'name = "{name}"\nbase = "default"\n{_overrides()}{body}')
    (src / "optimize_well_4200.toml").write_text(
        f'name = "tiny_opt"\nbase = "default"\n{_overrides()}[optimize]\nmax_step_m = 60.0\nmin_spacing_m = 40.0\n')
    out = tmp_path / "out"
    args = ["reproduce", "--quick", "--studies-dir", src, "-o", out, "--set", "numerics.duration_s=1.0",
            "--set", "numerics.settle_s=0.3"]
    r = invoke(*args, "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    figs = {"fig4_wob_arrangements.png", "fig5_velocity.png", "fig6_acceleration.png", "fig7a_amplitude.png",
            "fig7b_frequency.png", "fig8_wriggle.png", "fig9a_wob.png", "fig9bc_acceleration.png", "fig10a_wob.png",
            "fig11_optimization.png"}
    assert figs <= set(s["figures"])
    for f in figs:
        assert (out / f).stat().st_size > 5000
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    for q in (pc.QUOTES["fig4"], pc.QUOTES["fig7b"], pc.QUOTES["fig11"]):
        assert q in md
    assert html.count("data:image/png;base64,") == len(s["figures"])
    assert "quick" in md
    assert {c["figure"] for c in s["claims"]} >= {"Fig 4", "Fig 5", "Fig 6", "Fig 7A", "Fig 7B", "Fig 8", "Fig 9",
                                                   "Fig 10", "Fig 11"}
    assert sum(s["verdicts"].values()) == len(s["claims"])
    # quick mode keeps only the default drag: 4 arrangements + 1 baseline
    assert an.open_store(out / "arrangements-quick.h5").n_instances == 5
    # a rerun reuses the stores and only redraws
    r = invoke(*args, "--only", "arrangements", "--only", "optimize_well_4200")
    assert r.exit_code == 0, r.output
    assert "Fig 4" in r.stdout and "report" in r.stdout
    # other settings into the same folder: refused (one line, exit 2) unless --force
    for study in ("arrangements", "optimize_well_4200"):
        r = invoke(*args, "--only", study, "--set", "friction.static=0.4")
        assert r.exit_code == 2 and "--force" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.output


def test_reproduce_bad_input(tmp_path):
    r = invoke("reproduce", "--only", "nope", "-o", tmp_path)
    assert r.exit_code == 2 and "not a study" in r.stderr
    r = invoke("reproduce", "--studies-dir", tmp_path, "-o", tmp_path / "o")
    assert r.exit_code == 2 and "lacks" in r.stderr
    # a bad --set is found in every study before the output folder is created
    r = invoke("reproduce", "--quick", "--only", "arrangements", "--set", "friction.statc=0.3", "-o", tmp_path / "rep")
    assert r.exit_code == 2 and "did you mean 'static'" in r.stderr and not (tmp_path / "rep").exists()


@pytest.mark.slow
def test_reproduce_quick_paper_studies(tmp_path):
    """`wormti reproduce --quick` on the paper's own study files, end to end."""
    r = invoke("reproduce", "--quick", "-o", tmp_path, "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert len(s["figures"]) >= 10 and (tmp_path / "report.html").stat().st_size > 100_000
