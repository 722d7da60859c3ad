"""The paper's studies under both starting protocols (engineering.md §11): the study files, the variant
stores beside the paper's, and the report's side-by-side tables."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from wormti.analysis import open_store
from wormti.model.casefile import build_case, resolve
from wormti.studies.sweepfile import load_sweep
from wormti_cli.main import cli
from wormti_paper.studies import STUDIES, data_dir, load_study, variant_store


def _case(sw):
    import copy

    return build_case(resolve(copy.deepcopy(sw.base_raw)))


def test_each_study_loads_in_both_protocols_and_the_papers_stay_static_limit():
    """NAME.toml stays the paper's static_limit start; NAME_sliding.toml is the same study drilling ahead with
    20 kN at the bit: the same grid (or the same optimisation problem), only the protocol keys differ."""
    for name, study in STUDIES.items():
        paper, sliding = load_study(data_dir() / f"{name}.toml", [], quick=False)
        assert (paper.suffix, paper.protocol, sliding.suffix, sliding.protocol) == (
            "", "static_limit", "_sliding", "sliding"), name
        if study.optimization:
            a, b = paper.loaded, sliding.loaded
            assert np.array_equal(a.start_m, b.start_m) and a.options == b.options and a.limits == b.limits
            ca, cb = a.case, b.case
        else:
            assert paper.loaded.axes == sliding.loaded.axes, name
            ca, cb = _case(paper.loaded), _case(sliding.loaded)
        assert (ca.drilling.initial_state, ca.drilling.initial_wob_n) == ("static_limit", 0.0), name
        assert (cb.drilling.initial_state, cb.drilling.initial_wob_n) == ("sliding", 20000.0), name
        same = replace(cb, drilling=replace(cb.drilling, initial_state="static_limit", initial_wob_n=0.0))
        assert same.tools == ca.tools and same.drilling == ca.drilling and same.friction == ca.friction, name
        assert same.fluid == ca.fluid and same.numerics == ca.numerics, name


def test_protocol_study_files():
    """The top-force files step around each protocol's own hook load (the exact value at offset 0); the
    converged frequency study reaches 300 Hz under both protocols."""
    for case in ("", "well_4200_"):
        for protocol in ("static_limit", "sliding"):
            sw = load_sweep(data_dir() / f"top_force_{case}{protocol}.toml")
            assert _case(sw).drilling.initial_state == protocol
            forces = np.array([v[0] for v in sw.axes[0].values])
            assert forces.size >= 15 and abs(np.ptp(forces) - 4000.0) < 1e-6
    sw = load_sweep(data_dir() / "frequency_converged.toml")
    states = {v[0] for a in sw.axes if a.keys[0] == "drilling.initial_state" for v in a.values}
    freqs = [v[0] for a in sw.axes if a.keys == ("tools.frequency_hz",) for v in a.values]
    assert states == {"static_limit", "sliding"} and max(freqs) >= 300.0 and 96.0 in freqs


def test_variant_store_names():
    assert variant_store(Path("d/arrangements.h5"), "_sliding") == Path("d/arrangements_sliding.h5")
    assert variant_store(Path("d/arrangements-quick.h5"), "_sliding") == Path("d/arrangements_sliding-quick.h5")
    assert variant_store(Path("d/spacing.h5"), "") == Path("d/spacing.h5")


def test_reproduce_runs_both_protocols_side_by_side(tmp_path):
    """A study folder with NAME.toml and NAME_sliding.toml: both stores, the sliding figures in sliding/, a
    side-by-side table and claims for each protocol; a rerun reuses both stores."""
    src = tmp_path / "studies"
    src.mkdir()
    common = ('base = "default"\n[overrides]\n"well.td_m" = 500.0\n"numerics.duration_s" = 1.0\n'
              '"numerics.settle_s" = 0.3\n"tools.shaker_positions_m" = [150.0, 260.0, 400.0]\n{extra}'
              '[[grid]]\nkey = "tools.pressure_amplitude_pa"\nvalues = [1e6, 2e6, 4e6]\n')
    (src / "amplitude_24hz.toml").write_text('name = "a"\n' + common.format(
        extra='"drilling.initial_state" = "static_limit"\n"drilling.initial_wob_n" = 0.0\n'))
    (src / "amplitude_24hz_sliding.toml").write_text('name = "a_s"\n' + common.format(
        extra='"drilling.initial_state" = "sliding"\n"drilling.initial_wob_n" = 20000.0\n'))
    out = tmp_path / "out"
    args = ["reproduce", "--quick", "--only", "amplitude_24hz", "--studies-dir", str(src), "-o", str(out)]
    r = CliRunner().invoke(cli, [*args, "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert {"fig7a_amplitude.png", "sliding/fig7a_amplitude.png"} <= set(s["figures"])
    assert (out / "sliding" / "fig7a_amplitude.png").is_file()
    assert {c["protocol"] for c in s["claims"]} == {"static_limit", "sliding"}
    assert open_store(out / "amplitude_24hz-quick.h5").strings["initial_state"][0] == "static_limit"
    slide = open_store(out / "amplitude_24hz_sliding-quick.h5")
    assert slide.strings["initial_state"][0] == "sliding"
    base = slide.data["baseline_index"][0]
    assert abs(slide.data["wob_mean_n"][base] - 20e3) < 1.0  # tools off, sliding: WOB_0 held
    md = (out / "report.md").read_text()
    assert "static_limit: delta_wob" in md and "sliding: delta_wob" in md and "### sliding" in md
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(s["figures"])
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0 and "Fig 7A" in r.stdout, r.output
