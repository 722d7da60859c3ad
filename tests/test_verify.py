"""Grid verification (engineering.md §15): Roache's GCI on functions of known order, and `wormti verify`."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

from wormti.studies.verify import gci
from wormti_cli.main import cli


@pytest.mark.parametrize("order", [1.0, 2.0, 3.0])
@pytest.mark.parametrize("ratio", [2.0, 1.5])
def test_gci_recovers_a_known_order(order, ratio):
    # f(h) = 3 + 0.7 h^p on h = 1, r, r^2: the observed order is p, the error estimate exact, ratio 1
    h1 = 0.1
    f = [3 + 0.7 * (h1 * ratio**k) ** order for k in range(3)]
    g = gci(*f, ratio)
    assert g["observed_order"] == pytest.approx(order, rel=1e-9)  # round-off of differences of O(1) values
    # Richardson: the fine-grid error f1 - f(0) = (f2 - f1) / (r^p - 1), so GCI = 1.25 |f1 - f(0)| / |f1|
    assert g["gci_fine"] == pytest.approx(1.25 * 0.7 * h1**order / f[0], rel=1e-9)
    # GCI_23 / (r^p GCI_12) = f1 / f2 exactly when the error is a pure power (|f3 - f2| = r^p |f2 - f1|)
    assert g["asymptotic_ratio"] == pytest.approx(f[0] / f[1], rel=1e-9)
    assert g["converged"] and g["reason"] == ""


def test_gci_flags_oscillation_and_implausible_orders():
    g = gci(1.0, 1.1, 0.95, 2.0)
    assert not g["converged"] and "oscillatory" in g["reason"]
    g = gci(1.0, 1.001, 1.5, 2.0)  # p = ln(499) / ln 2 ~ 9
    assert not g["converged"] and "outside" in g["reason"]
    assert gci(2.0, 2.0, 2.0, 2.0)["converged"]
    assert not gci(2.0, 2.0, 2.5, 2.0)["converged"]
    assert not gci(math.nan, 1.0, 1.0, 2.0)["converged"]


def test_verify_cli_dry_run_and_a_small_run():
    runner = CliRunner()
    sets = ["--set", "well.td_m=300", "--set", "numerics.node_spacing_m=20", "--set", "numerics.time_step_s=2e-3",
            "--set", "numerics.duration_s=2", "--set", "numerics.settle_s=0.5", "--set", "tools.start_s=0.2",
            "--set", "numerics.output_interval_s=0.02", "--set", "tools.shaker_positions_m=[100, 200]",
            "--set", "tools.frequency_hz=5"]
    r = runner.invoke(cli, ["verify", *sets, "--dry-run", "--json"])
    assert r.exit_code == 0, r.output
    plan = json.loads(r.stdout)
    assert [lv["node_spacing_m"] for lv in plan["levels"]] == [5.0, 10.0, 20.0]
    # nodes and steps both double per level: (61 x 4000) / (16 x 1000)
    assert plan["finest_over_coarsest"] == pytest.approx(61 * 4000 / (16 * 1000))
    r = runner.invoke(cli, ["verify", *sets, "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["ratio"] == 2.0 and [lv["time_step_s"] for lv in out["levels"]] == [5e-4, 1e-3, 2e-3]
    for g in out["scalars"].values():
        assert set(g) >= {"values", "observed_order", "gci_fine", "asymptotic_ratio", "converged"}
        assert len(g["values"]) == 3
    r = runner.invoke(cli, ["verify", *sets])
    assert r.exit_code == 0 and "wob_mean_n" in r.output and "converged" in r.output
