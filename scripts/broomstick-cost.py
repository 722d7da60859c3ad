"""Seconds of a torque-and-drag broomstick: 100 bit depths x 10 friction factors x the given modes, best of 3.

    python scripts/broomstick-cost.py pickup,slackoff,rotating,drilling

On `sweeps/cases/reach_well_4200.toml`. To compare two trees, run each with its own `PYTHONPATH` (a `git worktree`
of the older commit), alternated, and take the ratio of the printed seconds.
"""

import sys
import time

import numpy as np

from wormti.model.casefile import load_case
from wormti.numerics.loadcases import hook_load_table


def main() -> None:
    modes = sys.argv[1].split(",")
    case = load_case("sweeps/cases/reach_well_4200.toml")[0]
    depths = list(np.linspace(500.0, case.well.td_m, 100))
    frictions = list(np.linspace(0.15, 0.4, 10))
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        hook_load_table(case, modes, frictions, depths)
        best = min(best, time.perf_counter() - t0)
    print(f"{best:.3f}")


if __name__ == "__main__":
    main()
