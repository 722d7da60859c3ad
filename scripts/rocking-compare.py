"""Rocking against agitators on one case: the numbers of docs/rotation.md's "Rocking against agitators" tables.

    python scripts/rocking-compare.py [CASE.toml] [--set KEY=VALUE ...] [--rock AMPLITUDE_DEG:PERIOD_S ...]

Runs, in one batch on the NumPy reference (the path turning batches take until the kernels have rotation), the
case with its top held (`rotation.top = "fixed"`) and rocked at each `--rock` amplitude and period, each with the
case's tools and with them off. Without a case file: the built-in 3000 m horizontal case. `--set` overrides apply
to every point (numerics, `rotation.ramp_s`, the start). Prints one markdown row per point: the window-mean WOB, its
gain over the held, tools-off point (the same surface load: every point starts in the same initial state), the WOB
drift, the effective friction of the string (engineering.md §12), the surface torque (mean and peak |M|), the
toolface excursion at the bit, and how deep rocking reaches: the deepest node whose window max |omega| is at least
10 % of the top's, and 1 % of it.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from wormti.model.casefile import load_case
from wormti.numerics.batch import build_batch, with_baselines
from wormti.numerics.discretise import discretise
from wormti.numerics.outputs import reduce_outputs, reduce_rotation
from wormti.simulate import run_raw

REACH_FRACTIONS = (0.1, 0.01)
"""A node is reached by rocking when its window max |omega| is at least this fraction of the top node's."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", nargs="?", default=None)
    ap.add_argument("--set", dest="sets", action="append", default=[])
    ap.add_argument("--rock", action="append", default=[], metavar="A_DEG:P_S")
    args = ap.parse_args()
    points = [("fixed", [])]
    for spec in args.rock:
        a, p = spec.split(":")
        points.append((f"rock {a} deg / {p} s", ["rotation.top=rocking", f"rotation.rocking_amplitude_deg={a}",
                                                 f"rotation.rocking_period_s={p}"]))
    cases = [load_case(args.case, [*args.sets, *extra])[0] for _, extra in points]
    allc, flags, index = with_baselines(cases)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batch = build_batch(allc, flags)
    t0 = time.perf_counter()
    raw = run_raw(batch, engine="reference")
    wall = time.perf_counter() - t0
    out = reduce_outputs(raw, index)
    rot = reduce_rotation(raw.rotation, raw.n_eval) if raw.rotation is not None else None
    md = discretise(cases[0]).s_m
    c0 = cases[0]
    print(f"case {c0.name}: {batch.n_instances} instances x {batch.n_nodes} nodes x {batch.n_steps} steps, "
          f"{wall:.0f} s on the NumPy reference ({wall / batch.n_steps * 1e3:.2f} ms per step); window "
          f"{c0.eval_start_s:g}-{c0.numerics.duration_s:g} s")
    print("| top | tools | WOB mean (kN) | gain (kN) | WOB drift (kN) | friction | torque mean (kN m) | "
          "torque peak (kN m) | toolface (deg) | reached 10 % / 1 % (m MD) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    ref = int(index[0])  # the held top's tools-off baseline
    for i in range(len(allc)):
        name = points[i if i < len(points) else int(np.flatnonzero(index[:len(points)] == i)[0])][0]
        tools = "off" if flags[i] else allc[i].tools.arrangement
        w = out["wob_mean_n"][i]
        row = [name, tools, f"{w / 1e3:.2f}", f"{(w - out['wob_mean_n'][ref]) / 1e3:+.2f}",
               f"{out['wob_drift_n'][i] / 1e3:+.2f}", f"{out['effective_friction_string'][i]:.3f}"]
        if rot is None or allc[i].rotation.top == "fixed" or not rot["max_omega_rad_s"][i][0] > 0:
            row += ["0", "0", "0", "—"]
        else:
            om = rot["max_omega_rad_s"][i]
            reach = [md[np.flatnonzero(om >= f * om[0]).max()] for f in REACH_FRACTIONS]
            row += [f"{rot['surface_torque_mean_n_m'][i] / 1e3:.2f}", f"{rot['surface_torque_max_n_m'][i] / 1e3:.2f}",
                    f"{rot['toolface_excursion_deg'][i]:.2g}", " / ".join(f"{r:.0f}" for r in reach)]
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
