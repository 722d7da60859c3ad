"""Rocking alone (tools off, no baselines): the grid check of one rocking point and the toolface over a long slide,
docs/rotation.md's "1080 degrees every 5 s on finer grids" and "The toolface over a long slide".

    python scripts/rocking-alone.py run CASE -o OUT.h5 --point 1080,5 --point 1080,10 [--set KEY=VALUE ...]
        [--threads 1]
    python scripts/rocking-alone.py table OUT.h5 [--long] [--figure PNG]

`run` simulates CASE without its tools (`tools_off`: a sweep's baseline) and the top rocking at each
`--point AMPLITUDE_DEG,PERIOD_S`, all in one batch and without the tools-off baselines a `wormti run` or `wormti
sweep` adds (the instances are tools-off already: half the cost), writes OUT.h5 (a `wormti run` results file) and
prints the table. `table` prints it from a results file: per instance the window-mean WOB and its gain over the
start's WOB (the held top's, from the sliding start), the peak surface torque (`surface_torque_max_n_m`), the
toolface excursion over the window (`toolface_excursion_deg`) and over the whole run from t = 0 (from
`bit_rotation_rad`), the bit's mean angle over the window's first and last full rocking periods and its drift (the
slope of a line fitted to the per-period means of the bit angle over the window, degrees per minute), how deep
rocking reaches (10 % / 1 % of the top's window max |omega|), `steady` and `wob_drift_n`. `--long`, for an hour's
slide: per rocked instance (any file, `wormti run`'s too: its agitators on or off) the largest period mean and when, the
period means at 1800 s and at the end, the drift over 100-1200 / 1200-2400 / 2400-3600 s, and the largest swing of
the bit within one period after 600 s. --figure draws the bit's rotation over time (and its per-period mean) into PNG.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

FRACTIONS = (0.1, 0.01)


def run(args: argparse.Namespace) -> None:
    from wormti.io.results import write_results
    from wormti.model.casefile import load_case
    from wormti.numerics.batch import tools_off
    from wormti.simulate import provenance, simulate

    cases = []
    for p in args.point:
        a, per = (float(v) for v in p.split(","))
        sets = [*args.set, 'rotation.top="rocking"', f"rotation.rocking_amplitude_deg={a}",
                f"rotation.rocking_period_s={per}"]
        case, res = load_case(args.case, sets)
        cases.append(tools_off(case))  # the sweeps' tools-off baseline of the same rocking: rocking alone
    t0 = time.perf_counter()
    results = simulate(cases, threads=args.threads, baselines=False)
    wall = time.perf_counter() - t0
    write_results(args.output, results, provenance(res, "cpu"))
    print(f"{len(cases)} instance(s), {wall:.0f} s wall", file=sys.stderr)
    table(xr.open_dataset(args.output, engine="h5netcdf"))


def period_means(ds: xr.Dataset, i: int) -> tuple[np.ndarray, np.ndarray]:
    """(mid-times, means) of the bit's rotation (degrees) over each full rocking period inside the window."""
    t = ds.time_s.values
    b = np.degrees(ds.bit_rotation_rad.values[i])
    per = float(ds.rocking_period_s.values[i])
    t0 = float(ds.eval_start_s.values[i])
    edges = np.arange(t0, t[-1] + 1e-9, per)
    mids, means = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (t >= lo) & (t < hi)
        mids.append(0.5 * (lo + hi))
        means.append(b[m].mean())
    return np.array(mids), np.array(means)


def rocked(ds: xr.Dataset) -> list[int]:
    """The rocked instances of `ds` (a rocking period); the others are said on stderr and left out of the tables."""
    per = ds.rocking_period_s.values
    keep = [i for i in range(ds.sizes["instance"]) if np.isfinite(per[i])]
    if len(keep) < len(per):
        print(f"({len(per) - len(keep)} instance(s) not rocked: left out)", file=sys.stderr)
    return keep


def _shared_cells(ds: xr.Dataset, i: int) -> tuple[np.ndarray, str]:
    """Instance i's bit rotation (degrees, per sample) and the cells both tables print: the window-mean WOB and its
    gain over the start's (the held top's, from the sliding start), the peak surface torque and the toolface
    excursion over the window and over the whole run."""
    wob, held = float(ds.wob_mean_n[i]), float(ds.wob_n.values[i][0])
    b = np.degrees(ds.bit_rotation_rad.values[i])
    return b, (f"{wob / 1e3:.1f} / {(wob - held) / 1e3:+.1f} | {float(ds.surface_torque_max_n_m[i]) / 1e3:.2f} "
               f"| {float(ds.toolface_excursion_deg[i]):.3g} / {np.abs(b - b[0]).max():.3g}")


def table(ds: xr.Dataset) -> None:
    print("| amplitude (deg) | period (s) | WOB / gain (kN) | peak torque (kN m) | toolface window / run (deg) "
          "| bit mean angle, first / last period (deg) | drift (deg/min) | reached 10 % / 1 % (m MD) "
          "| steady (drift, kN) |")
    print("|---|---|---|---|---|---|---|---|---|")
    md = ds.md_m.values
    for i in rocked(ds):
        b, shared = _shared_cells(ds, i)
        om = ds.max_omega_rad_s.values[i]
        reach = [md[np.flatnonzero(om >= f * om[0]).max()] for f in FRACTIONS]
        mids, means = period_means(ds, i)
        drift = np.polyfit(mids / 60.0, means, 1)[0] if len(mids) > 1 else float("nan")
        print(f"| {float(ds.rocking_amplitude_deg[i]):g} | {float(ds.rocking_period_s[i]):g} | {shared} "
              f"| {means[0]:.3g} / {means[-1]:.3g} | {drift:+.3g} | {reach[0]:.0f} / {reach[1]:.0f} "
              f"| {'yes' if int(ds.steady[i]) == 1 else 'no'} ({float(ds.wob_drift_n[i]) / 1e3:.2f}) |")


SEGMENTS_S = ((100.0, 1200.0), (1200.0, 2400.0), (2400.0, 3600.0))
"""The long table's drift segments (s)."""
SWING_AFTER_S = 600.0


def long_table(ds: xr.Dataset) -> None:
    """docs/rotation.md's "toolface over a long slide" columns, from each instance's `bit_rotation_rad`."""
    print("| amplitude (deg) | period (s) | agitators | WOB / gain (kN) | peak torque (kN m) | excursion, window / run "
          "(deg) | largest mean (deg, at) | mean at 1800 s / in the last full period (deg) | drift " + " / ".join(
              f"{a:.0f}-{b:.0f}" for a, b in SEGMENTS_S) + " s (deg/min) | swing within a period after "
          f"{SWING_AFTER_S:.0f} s (deg) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    t = ds.time_s.values
    for i in rocked(ds):
        b, shared = _shared_cells(ds, i)
        per = float(ds.rocking_period_s[i])
        mids, means = period_means(ds, i)
        k = int(np.argmax(np.abs(means)))
        upto = np.flatnonzero(mids - per / 2 < 1800.0)  # the period that holds 1800 s (or ends there)
        at_1800 = means[upto.max()] if t[-1] >= 1800.0 and upto.size else float("nan")
        drifts = []
        for lo, hi in SEGMENTS_S:
            m = (mids >= lo) & (mids < hi)
            drifts.append(np.polyfit(mids[m] / 60.0, means[m], 1)[0] if m.sum() > 1 else float("nan"))
        swing = max((np.ptp(b[(t >= m - per / 2) & (t < m + per / 2)]) for m in mids if m - per / 2 >= SWING_AFTER_S),
                    default=float("nan"))
        tools = "off (its baseline)" if int(ds.is_baseline[i]) else "on" if int(ds.n_shakers[i]) else "off"
        print(f"| {float(ds.rocking_amplitude_deg[i]):g} | {per:g} | {tools} | {shared} "
              f"| {means[k]:+.3g} ({mids[k]:.0f} s) | {at_1800:+.2f} / {means[-1]:+.2f} "
              f"| {' / '.join(f'{d:+.3f}' for d in drifts)} | under {swing:.3g} |")


def figure(ds: xr.Dataset, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=100)
    t = ds.time_s.values
    for i in range(ds.sizes["instance"]):
        lab = f"{float(ds.rocking_amplitude_deg[i]):g} deg / {float(ds.rocking_period_s[i]):g} s"
        ax.plot(t, np.degrees(ds.bit_rotation_rad.values[i]), lw=0.5, label=f"bit, {lab}")
        mids, means = period_means(ds, i)
        ax.plot(mids, means, "k.-", ms=3, lw=0.8, label="mean over each period" if i == 0 else None)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("bit rotation (deg)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    print(f"figure {path}", file=sys.stderr)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("case")
    r.add_argument("-o", "--output", required=True)
    r.add_argument("--point", action="append", required=True, help="AMPLITUDE_DEG,PERIOD_S (repeatable)")
    r.add_argument("--set", action="append", default=[], help="SECTION.KEY=VALUE (repeatable)")
    r.add_argument("--threads", type=int, default=None)
    t = sub.add_parser("table")
    t.add_argument("store")
    t.add_argument("--long", action="store_true", help="the long slide's columns (docs/rotation.md)")
    for p in (r, t):
        p.add_argument("--figure", default=None, help="draw the bit's rotation over time into this PNG")
    args = ap.parse_args()
    if args.cmd == "run":
        run(args)
        path = args.output
    else:
        path = args.store
        (long_table if args.long else table)(xr.open_dataset(path, engine="h5netcdf"))
    if args.figure:
        figure(xr.open_dataset(path, engine="h5netcdf"), args.figure)


if __name__ == "__main__":
    if not Path("wormti").is_dir():
        print("run from the repository root", file=sys.stderr)
    main()
