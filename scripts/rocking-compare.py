"""Rocking against agitators from a sweep store: the tables and figures of docs/rotation.md's "Rocking against
agitators".

    wormti sweep sweeps/rocking_vs_agitator.toml -o rocking_4200.h5 --threads 2
    python scripts/rocking-compare.py rocking_4200.h5 [--figures DIR --name NAME] [--grid-check COARSE.h5]

STORE is a `wormti sweep` store of a rocking sweep (sweeps/rocking_*.toml): every point a rocked (or, at amplitude
0, held) top with the case's agitators, each with its tools-off baseline (the same rocking, no agitators). Every
point starts in the same steady sliding state at the same top force, so "gain" is the window-mean WOB against the
held top without tools. Prints one markdown row per point: the peak top speed, the WOB and gain of rocking alone
and with the agitators, what the agitators add, the surface torque (mean and peak |M|), the toolface excursion at
the bit (over the window, `toolface_excursion_deg`, and over the whole run from t = 0), how deep rocking reaches
(the deepest node whose window max |omega| is at least 10 % of the top's, and 1 %), the effective friction along
the string (engineering.md §12) and whether both runs are steady (their `steady` flag, and the larger
|wob_drift_n|).

--figures DIR draws into DIR: NAME-gain.png (the WOB gain against the amplitude, one line per period, rocking
alone and with the agitators, the agitators alone as a level) and NAME-reach.png (the per-node max |omega| over the
top's against MD for each amplitude at one period, --reach-period). --grid-check COARSE.h5 prints, per point, the
gains of STORE and of COARSE (the same sweep on another grid) and their difference.

The sweep files hold 8 points (amplitudes at 10 s, periods at 360 degrees); docs/rotation.md's tables cross every
amplitude with every period. `--factorial SWEEP.toml` prints that sweep file with its grid replaced by the held top
and AMPLITUDES x PERIODS (`--amplitudes`, `--periods`; its base case made an absolute path, so it runs from
anywhere); each point's numbers do not depend on its batch, so the 8 points come out as the sweep file's:

    python scripts/rocking-compare.py --factorial sweeps/rocking_vs_agitator.toml > rocking_4200_full.toml
    wormti sweep rocking_4200_full.toml -o rocking_4200_full.h5 --threads 2
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np
import xarray as xr

REACH_FRACTIONS = (0.1, 0.01)
"""A node is reached by rocking when its window max |omega| is at least this fraction of the top node's."""

A_KEY, P_KEY = "rotation.rocking_amplitude_deg", "rotation.rocking_period_s"


def points(ds: xr.Dataset) -> list[dict]:
    """One dict per swept point: amplitude, period, and the instance (with agitators) and its baseline (without)."""
    out = []
    for i in np.flatnonzero(ds.is_baseline.values == 0):
        out.append({"a": float(ds[A_KEY][i]), "p": float(ds[P_KEY][i]), "with": int(i),
                    "alone": int(ds.baseline_index[i])})
    out.sort(key=lambda q: (q["a"] > 0, q["p"], q["a"]))
    return out


def reach(ds: xr.Dataset, i: int) -> list[float] | None:
    om = ds.max_omega_rad_s.values[i]
    if not om[0] > 0:
        return None
    md = ds.md_m.values
    return [float(md[np.flatnonzero(om >= f * om[0]).max()]) for f in REACH_FRACTIONS]


def run_toolface(ds: xr.Dataset, i: int) -> float:
    """The largest swing of the bit's rotation from where it was at t = 0, over the whole run (degrees): the
    toolface lost since the slide began (`toolface_excursion_deg` counts from the window's start)."""
    b = ds.bit_rotation_rad.values[i]
    return float(np.degrees(np.abs(b - b[0]).max()))


def held_ref(ds: xr.Dataset, pts: list[dict]) -> float:
    """The window-mean WOB of the held top without tools."""
    held = [q for q in pts if q["a"] == 0]
    return float(ds.wob_mean_n.values[held[0]["alone"]]) if held else float("nan")


def table(ds: xr.Dataset) -> None:
    pts = points(ds)
    ref = held_ref(ds, pts)
    w = ds.wob_mean_n.values
    print(f"held top, tools off: {ref / 1e3:.2f} kN; window {float(ds.eval_start_s[0]):g} s to the end; "
          f"{ds.sizes['md_m']} nodes")
    print("| amplitude (deg) | period (s) | peak top speed (rpm) | rocking alone: WOB / gain (kN) | "
          "with agitators: WOB / gain (kN) | agitators add (kN) | torque mean / peak (kN m) | toolface alone: "
          "window / run (deg) | toolface with agitators: window / run (deg) | reached 10 % / 1 % (m MD) | "
          "friction alone / with | steady (max drift, kN) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for q in pts:
        i, b = q["with"], q["alone"]
        rpm = q["a"] * 2 * np.pi / q["p"] / 360 * 60 if q["a"] > 0 else 0.0
        drift = max(abs(float(ds.wob_drift_n[i])), abs(float(ds.wob_drift_n[b]))) / 1e3
        steady = bool(ds.steady[i]) and bool(ds.steady[b])
        r = reach(ds, b)
        row = [f"{q['a']:g}" if q["a"] > 0 else "0 (held)", f"{q['p']:g}" if q["a"] > 0 else "—", f"{rpm:.0f}",
               f"{w[b] / 1e3:.1f} / {(w[b] - ref) / 1e3:+.1f}", f"{w[i] / 1e3:.1f} / {(w[i] - ref) / 1e3:+.1f}",
               f"{(w[i] - w[b]) / 1e3:+.1f}"]
        if q["a"] > 0:
            row += [f"{float(ds.surface_torque_mean_n_m[i]) / 1e3:.2f} / "
                    f"{float(ds.surface_torque_max_n_m[i]) / 1e3:.2f}",
                    f"{float(ds.toolface_excursion_deg[b]):.2g} / {run_toolface(ds, b):.2g}",
                    f"{float(ds.toolface_excursion_deg[i]):.2g} / {run_toolface(ds, i):.2g}",
                    " / ".join(f"{x:.0f}" for x in r) if r else "—"]
        else:
            row += ["0", "0", "0", "—"]
        row += [f"{float(ds.effective_friction_string[b]):.3f} / {float(ds.effective_friction_string[i]):.3f}",
                f"{'yes' if steady else 'NO'} ({drift:.2f})"]
        print("| " + " | ".join(row) + " |")


def grid_check(fine: xr.Dataset, coarse: xr.Dataset) -> None:
    pf, pc = points(fine), points(coarse)
    rf, rc = held_ref(fine, pf), held_ref(coarse, pc)
    cmap = {(q["a"], q["p"]): q for q in pc}
    print(f"| amplitude (deg) | period (s) | gain alone {fine.sizes['md_m']} / {coarse.sizes['md_m']} nodes (kN) | "
          "difference | gain with agitators (kN) | difference | agitators add (kN) | difference |")
    print("|---|---|---|---|---|---|---|---|")
    for q in pf:
        c = cmap.get((q["a"], q["p"]))
        if c is None:
            continue
        ga = (float(fine.wob_mean_n[q["alone"]]) - rf) / 1e3, (float(coarse.wob_mean_n[c["alone"]]) - rc) / 1e3
        gw = (float(fine.wob_mean_n[q["with"]]) - rf) / 1e3, (float(coarse.wob_mean_n[c["with"]]) - rc) / 1e3
        dd = (float(fine.delta_wob_n[q["with"]]) / 1e3, float(coarse.delta_wob_n[c["with"]]) / 1e3)
        print(f"| {q['a']:g} | {q['p']:g} | {ga[0]:+.1f} / {ga[1]:+.1f} | {ga[1] - ga[0]:+.1f} | "
              f"{gw[0]:+.1f} / {gw[1]:+.1f} | {gw[1] - gw[0]:+.1f} | {dd[0]:+.1f} / {dd[1]:+.1f} | "
              f"{dd[1] - dd[0]:+.1f} |")


def figures(ds: xr.Dataset, out: Path, name: str, title: str, reach_period: float) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = points(ds)
    ref = held_ref(ds, pts)
    w = ds.wob_mean_n.values
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=90)
    periods = sorted({q["p"] for q in pts if q["a"] > 0})
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    held = [q for q in pts if q["a"] == 0]
    for k, p in enumerate(periods):
        qs = held + sorted([q for q in pts if q["p"] == p and q["a"] > 0], key=lambda q: q["a"])
        a = [q["a"] for q in qs]
        ax.plot(a, [(w[q["with"]] - ref) / 1e3 for q in qs], "o-", color=colors[k], label=f"{p:g} s, with agitators")
        ax.plot(a, [(w[q["alone"]] - ref) / 1e3 for q in qs], "s--", color=colors[k], mfc="none",
                label=f"{p:g} s, rocking alone")
    if held:
        ax.axhline((w[held[0]["with"]] - ref) / 1e3, color="k", lw=0.8, ls=":", label="agitators alone")
    ax.set_xlabel("rocking amplitude (deg each way)")
    ax.set_ylabel("WOB gain over the held top, no tools (kN)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths.append(out / f"{name}-gain.png")
    fig.savefig(paths[-1])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=90)
    md = ds.md_m.values
    for k, q in enumerate(sorted([q for q in pts if q["p"] == reach_period and q["a"] > 0], key=lambda q: q["a"])):
        om = ds.max_omega_rad_s.values[q["alone"]]
        ax.semilogy(md, np.maximum(om / om[0], 1e-6), color=colors[k], label=f"{q['a']:g} deg")
    for f in REACH_FRACTIONS:
        ax.axhline(f, color="k", lw=0.6, ls=":")
    ax.set_ylim(1e-4, 1.5)
    ax.set_xlabel("measured depth (m)")
    ax.set_ylabel("window max |omega| / top's")
    ax.set_title(f"{title}: how far rocking reaches ({reach_period:g} s period, no agitators)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / f"{name}-reach.png")
    fig.savefig(paths[-1])
    plt.close(fig)
    return paths


def factorial(sweep: Path, amplitudes: list[float], periods: list[float]) -> str:
    """The rocking sweep file `sweep` with its grid the held top and every amplitude at every period."""
    text = sweep.read_text()
    pairs = [[0.0, 10.0]] + [[a, p] for p in periods for a in amplitudes]
    cells = [f"[{float(a)!r}, {float(p)!r}]" for a, p in pairs]
    rows = ",\n          ".join(", ".join(cells[k:k + 5]) for k in range(0, len(cells), 5))
    text, n = re.subn(r"(?ms)^values = \[\[.*\]\]\s*$", f"values = [{rows}]\n", text)
    if n != 1:
        raise SystemExit(f"{sweep}: no single `values = [[...]]` grid at the end")
    m = re.search(r'(?m)^base = "([^"]+)"', text)
    if m and m.group(1) != "default" and not Path(m.group(1)).is_absolute():
        text = text.replace(m.group(0), f'base = "{(sweep.parent / m.group(1)).resolve()}"')
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("store", nargs="?")
    ap.add_argument("--factorial", type=Path, default=None, metavar="SWEEP.toml")
    ap.add_argument("--amplitudes", type=float, nargs="+", default=[90.0, 180.0, 360.0, 720.0, 1080.0])
    ap.add_argument("--periods", type=float, nargs="+", default=[5.0, 10.0, 20.0, 30.0])
    ap.add_argument("--figures", type=Path, default=None, metavar="DIR")
    ap.add_argument("--name", default="rocking")
    ap.add_argument("--title", default=None)
    ap.add_argument("--reach-period", type=float, default=10.0)
    ap.add_argument("--grid-check", default=None, metavar="COARSE.h5")
    args = ap.parse_args()
    if args.factorial:
        sys.stdout.write(factorial(args.factorial, args.amplitudes, args.periods))
        return
    if not args.store:
        ap.error("a sweep store (or --factorial SWEEP.toml)")
    ds = xr.open_dataset(args.store, engine="h5netcdf")
    table(ds)
    if args.grid_check:
        print()
        grid_check(ds, xr.open_dataset(args.grid_check, engine="h5netcdf"))
    if args.figures:
        for p in figures(ds, args.figures, args.name, args.title or str(ds.attrs.get("name", args.name)),
                         args.reach_period):
            print(f"figure {p}")


if __name__ == "__main__":
    main()
