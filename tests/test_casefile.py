"""Case files: strict keys, layered defaults, overrides, provenance, and every bad input of the engine issue."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest
from helpers import recorded_warnings

from wormti.model.casefile import CaseError, case_hash, load_case, resolved_toml

CASES = "sweeps/cases"
PAPER_CASES = "wormti_paper/data/cases"


def write(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_default_case_is_the_papers_earthworm():
    case, res = load_case(None)
    assert case.well.profile == "horizontal" and case.well.td_m == 3000.0
    assert case.tools.arrangement == "earthworm"
    assert sorted(case.tools.shaker_positions_m) == [750.0, 1500.0, 2250.0]
    assert case.tools.pressure_amplitude_pa == 4e6 and case.tools.frequency_hz == 24.0
    assert case.numerics.duration_s == 50.0
    # spec defaults
    assert case.fluid.drag_n_s_m2 == 50.0 and case.friction.law == "stick_slip"
    assert case.drilling.top_force_n == "static" and case.tools.start_s == 0.5


def test_minimal_case_gets_spec_defaults(tmp_path):
    p = write(tmp_path, """
        [well]
        profile = "horizontal"
        td_m = 500
    """)
    case, res = load_case(p)
    assert case.tools.arrangement == "none"
    assert case.numerics.node_spacing_m == 5.0 and case.numerics.time_step_s == 5e-4
    assert res["fluid"]["density_kg_m3"] == 1200.0


def test_overrides_and_resolved_roundtrip(tmp_path):
    case, res = load_case(None, ["friction.static=0.4", "tools.frequency_hz=30", 'friction.law="seed_literal"',
                                 "string.sections.0.od_m=0.13"])
    assert case.friction.static == 0.4 and case.tools.frequency_hz == 30.0
    assert case.friction.law == "seed_literal" and case.string.sections[0].od_m == 0.13
    p = write(tmp_path, resolved_toml(res), "resolved.toml")
    case2, res2 = load_case(p)
    assert case2 == case
    assert case_hash(res2) == case_hash(res)
    _, res3 = load_case(None, ["friction.static=0.41"])
    assert case_hash(res3) != case_hash(res)


def test_build_rate_converted_at_the_edge():
    case, _ = load_case(f"{PAPER_CASES}/well_4200.toml")
    assert math.isclose(case.well.build_rate_rad_per_m * 30, 0.0524, rel_tol=1e-4)


@pytest.mark.parametrize("sets, fragment", [
    (["friction.statik=0.3"], "unknown key friction.statik"),
    (["bogus.key=1"], "unknown case key 'bogus'"),
    (["friction.static=\"high\""], "friction.static: expected number"),
    (["well.td_m=-5"], "well.td_m must be > 0"),
    (["numerics.node_spacing_m=0"], "numerics.node_spacing_m must be > 0"),
    (["string.sections.0.id_m=0.2"], "id_m < od_m"),
    (["friction.dynamic=0.5"], "must not exceed friction.static"),
    (["tools.shaker_positions_m=[750, 1500, 2999]"], "outside the string"),
    (["tools.shaker_positions_m=[750, 752, 2250]"], "overlap"),
    (["numerics.time_step_s=1e-3"], "largest allowed"),
    (['tools.arrangement="wiggle"'], "tools.arrangement"),
    (['friction.normal_force_sign="upside"'], "normal_force_sign"),
    (["numerics.duration_s=3"], "no evaluation window"),
    (["drilling.top_force_n=\"hook\""], "top_force_n"),
])
def test_bad_input_names_the_key(sets, fragment):
    with pytest.raises(CaseError) as err:
        load_case(None, sets)
    msg = str(err.value)
    assert fragment in msg
    assert "\n" not in msg


def test_unstable_time_step_names_largest_allowed():
    with pytest.raises(CaseError, match=r"9\.667e-04|0\.0009667"):
        load_case(None, ["numerics.time_step_s=1e-3"])


def test_survey_csv_units_and_errors(tmp_path):
    case, _ = load_case(f"{CASES}/survey_example.toml")
    assert case.well.survey is not None and len(case.well.survey.md_m) == 6
    (tmp_path / "ft.csv").write_text("md_ft,inc_deg,azi_deg\n0,0,0\n1000,0,0\n3000,60,10\n")
    (tmp_path / "bad.csv").write_text("md,inclination\n0,0\n100,10\n")
    (tmp_path / "dec.csv").write_text("md_m,inc_deg,azi_deg\n0,0,0\n500,10,0\n400,20,0\n")
    base = """
        [well]
        profile = "survey"
        td_m = {td}
        survey_csv = "{csv}"
    """
    c, _ = load_case(write(tmp_path, base.format(td=900, csv="ft.csv")))
    assert math.isclose(c.well.survey.md_m[-1], 3000 * 0.3048)
    with pytest.raises(CaseError, match="lacks column"):
        load_case(write(tmp_path, base.format(td=90, csv="bad.csv")))
    with pytest.raises(CaseError, match="increase strictly"):
        load_case(write(tmp_path, base.format(td=90, csv="dec.csv")))
    with pytest.raises(CaseError, match="cannot read"):
        load_case(write(tmp_path, base.format(td=90, csv="missing.csv")))


def test_relative_survey_paths_follow_the_file_that_set_them(tmp_path, monkeypatch):
    """A case file's survey path is relative to the case file; in a sweep's or optimisation file's
    [overrides], to that file; in --set, to the working directory. The resolved case (stored in every
    results file) holds the absolute path, so it loads from anywhere."""
    from pathlib import Path

    from wormti.placement.problem import load_problem
    from wormti.studies.sweepfile import load_sweep

    src = (Path(CASES) / "survey_example.csv").read_text()
    (tmp_path / "cases").mkdir()
    (tmp_path / "studies").mkdir()
    (tmp_path / "cases" / "s.csv").write_text(src)
    (tmp_path / "studies" / "other.csv").write_text(src)
    (tmp_path / "cwd.csv").write_text(src)
    case = write(tmp_path / "cases", 'name = "s"\n[well]\nprofile = "survey"\ntd_m = 2500.0\nsurvey_csv = "s.csv"\n')
    monkeypatch.chdir(tmp_path / "studies")  # neither the case's folder nor the sweep's
    _, res = load_case(case)
    assert res["well"]["survey_csv"] == str((tmp_path / "cases" / "s.csv").resolve())
    _, res = load_case(case, ["well.survey_csv=../cwd.csv"])
    assert Path(res["well"]["survey_csv"]) == (tmp_path / "cwd.csv").resolve()
    sweep = write(tmp_path / "studies", f'''
        name = "sv"
        base = "{case}"
        [[grid]]
        key = "friction.static"
        values = [0.2, 0.3]
    ''', "sweep.toml")
    monkeypatch.chdir(tmp_path)
    sw = load_sweep(sweep)
    assert sw.base_raw["well"]["survey_csv"] == str((tmp_path / "cases" / "s.csv").resolve())
    opt = write(tmp_path / "studies", '''
        base = "../cases/case.toml"
        [overrides]
        "well.survey_csv" = "other.csv"
        "tools.arrangement" = "earthworm"
        "tools.shaker_positions_m" = [1500.0, 2000.0, 2400.0]
        [optimize]
        min_spacing_m = 40.0
    ''', "opt.toml")
    prob = load_problem(opt)
    assert Path(prob.resolved["well"]["survey_csv"]) == (tmp_path / "studies" / "other.csv").resolve()


def test_not_toml(tmp_path):
    with pytest.raises(CaseError, match="not valid TOML"):
        load_case(write(tmp_path, "[well\nprofile="))
    with pytest.raises(CaseError, match="cannot read case file"):
        load_case(tmp_path / "nope.toml")


@pytest.mark.parametrize("path", [f"{PAPER_CASES}/horizontal_3000.toml", f"{PAPER_CASES}/well_4200.toml",
                                  f"{CASES}/survey_example.toml"])
def test_every_case_file_loads(path):
    case, _ = load_case(path)
    assert case.name == Path(path).stem


def test_the_docs_case_and_sweep_examples_load(tmp_path):
    """Every TOML example of README.md and docs/ is real input: the case files of docs/cases.md load, the sweep
    file of docs/sweeps.md plans (with its base beside it) and its spacing axis loads as a sweep of its own, and
    the optimisation file of docs/placement.md loads."""
    import re
    import shutil
    from pathlib import Path

    from wormti.studies.plan import plan
    from wormti.studies.sweepfile import load_sweep

    docs = [Path("README.md"), *sorted(Path("docs").rglob("*.md"))]
    blocks = [b for d in docs for b in re.findall(r"```toml\n(.*?)```", d.read_text(), flags=re.S)]
    case = next(b for b in blocks if b.startswith('name = "my_well"'))
    sweep = next(b for b in blocks if b.startswith('name = "amplitude_24hz"'))
    spacing = next(b for b in blocks if b.startswith("[[grid]]\nkey = \"tools.shaker_spacing_m\""))
    c, _ = load_case(write(tmp_path, case))
    assert c.name == "my_well"
    (tmp_path / "cases").mkdir()
    (tmp_path / "paper").mkdir()
    shutil.copy(f"{PAPER_CASES}/horizontal_3000.toml", tmp_path / "cases")
    sw = load_sweep(write(tmp_path / "paper", sweep, "s.toml"))
    assert len(plan(sw, 512).batches) >= 1 and sw.monte_carlo.n == 64
    sp = load_sweep(write(tmp_path / "paper", 'base = "../cases/horizontal_3000.toml"\n' + spacing, "sp.toml"))
    assert len(plan(sp, 512).cases) >= 2
    # the field-unit case (units section) and the optimisation file
    from wormti.placement.problem import load_problem

    field = next(b for b in blocks if b.startswith('name = "erd_field"'))
    fc, fres = load_case(write(tmp_path, field, "field.toml"))
    assert fres["well"]["td_m"] == 4572.0 and fc.tools.shaker_positions_m == (4572.0 - 457.2, 4572.0 - 1219.2,
                                                                            4572.0 - 1981.2)
    assert fc.string.boundaries_m(fc.well.td_m)[1][:2] == (4572.0 - 182.88, 4572.0)
    opt = next(b for b in blocks if b.startswith('name = "optimize_erd"'))
    prob = load_problem(write(tmp_path, opt, "opt.toml"))
    assert list(prob.start_m) == [1219.2, 2133.6, 3048.0] and prob.limits.min_spacing_m == 9.144
    rocking = next(b for b in blocks if b.startswith('[overrides]\n"rotation.top" = "rocking"'))
    overrides, keys = rocking.split("[optimize]\n")  # a fragment of the optimisation file above
    rock = opt.replace("[overrides]\n", overrides).replace("[optimize]\n", "[optimize]\n" + keys)
    rprob = load_problem(write(tmp_path, rock, "rock.toml"))
    assert rprob.case.rotation.top == "rocking"
    limits = next(b for b in blocks if b.startswith("[optimize]\nmax_surface_torque_n_m"))
    lprob = load_problem(write(tmp_path, rock.replace("[optimize]\n", limits), "limits.toml"))
    assert lprob.limits.max_surface_torque_n_m == pytest.approx(30e3 * 1.3558179483314004)  # 30 kft lbf in N m
    assert lprob.limits.max_toolface_excursion_deg == 5.0
    assert len(blocks) == 8  # every TOML block of the docs is loaded: above, and the [[well.hole]] case in test_td


def test_numerics_warnings_come_once_with_the_run():
    """An under-resolved excitation and an output interval that is not a whole number of steps are each
    warned about once per run (by the batch; loading the case only refuses what cannot run)."""

    from wormti.numerics.discretise import ResolutionWarning
    from wormti.simulate import simulate

    sets = ["well.td_m=300", "tools.shaker_positions_m=[100.0, 200.0]", "tools.frequency_hz=200",
            "numerics.time_step_s=3e-4", "numerics.duration_s=0.06", "numerics.settle_s=0", "tools.start_s=0.01"]
    with recorded_warnings() as caught:
        case, _ = load_case(None, sets)
        assert not caught  # loading warns about nothing
        simulate(case)
    msgs = [str(w.message) for w in caught if issubclass(w.category, ResolutionWarning)]
    assert sum("nodes per wavelength" in m for m in msgs) == 1
    assert sum("output_interval_s = 0.01 s is not a whole number of time steps" in m for m in msgs) == 1
    assert not any("duration_s" in m for m in msgs)  # 0.06 s is 200 steps of 3e-4 s
